"""Contact forces from a generalized-momentum observer on the whole floating base.

After De Luca and Mattone (2003), as used for contact estimation on ANYmal and HyQ: with
p = M(q) v the generalized momentum, ṗ = Sᵀτ + C(q, v)ᵀ v − g(q) + τ_ext (Ṁ = C + Cᵀ), so the
residual

    r_k = K (p_k − p_0 − Σ_j (Sᵀτ_j + C_jᵀ v_j − g_j + r_j) Δt)

follows the external generalized force τ_ext as a first-order lag of time constant 1/K, with no
acceleration measured. τ_ext = Σ_i J_iᵀ F_i over every contact, the stance feet included, so
the forces are the least-squares solution of the stacked [J_1ᵀ … J_kᵀ] (nv × 3k). Its six base
rows are what make a stretched leg's force observable: along the leg its joints feel nothing
(J_footᵀ loses rank), but the base, held by the other legs whose joints do feel their share,
feels all of it. The dynamics are Pinocchio's of the robot's URDF (the file the simulator uses).

The estimate states its confidence: with the residual's noise ``residual_std`` per coordinate,
Cov(F) = σ² (AᵀA)⁻¹; a contact's directions whose standard deviation is over ``max_std_n`` are
unobservable, reported as such and left out of its force (projected out, never guessed).
Non-finite, mis-sized or stale measured torques make the observer *unavailable*: it says so,
its forces are zero, and it restarts from the next good sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ContactEstimate", "MomentumObserver", "ObserverParams"]


@dataclass
class ObserverParams:
    """Gain, freshness and confidence of a ``MomentumObserver``."""

    # K [1/s]: the residual's bandwidth. Measured on the E-stop press with the EKF's state and
    # noisy torques (0.5 N m), after the 15 Hz feedback filter, while the button's cap was still
    # soft: 15.6 % per-sample error at 40, 14.4 % at 60, 27.6 % unfiltered at 100 (the velocity
    # noise grows with K, the lag shrinks)
    gain: float = 60.0
    torque_timeout_s: float = 0.02  # measured torques older than this: unavailable [s]
    residual_std: float = 2.0  # the residual's noise per coordinate, for the confidence [N, N m]
    # a direction of a contact's force less certain than this is unobservable [N] (a standing
    # ANYmal C's feet: 2.9-6.8 N; the pressing foot at its stretched knee: at most 7.6 N)
    max_std_n: float = 15.0

    def validate(self) -> None:
        """Raise ValueError on a non-positive value."""
        for name in ("gain", "torque_timeout_s", "residual_std", "max_std_n"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"observer {name} must be finite and > 0, got {value}")


@dataclass
class ContactEstimate:
    """The observer's forces on the contacts asked for (world axes, on the robot)."""

    available: bool
    reason: str  # why not available ("" when it is)
    forces: dict[str, np.ndarray]  # name → (3,) [N], the observable part
    std: dict[str, np.ndarray]  # name → (3,) standard deviation along ``axes`` [N]
    axes: dict[str, np.ndarray]  # name → (3, 3) principal directions (columns)
    observable: dict[str, np.ndarray]  # name → (3,) bool per principal direction


class MomentumObserver:
    """The observer on ``robot``'s floating base.

    The state's layout is the controller's: q = [p, quat xyzw, joints], v = [v_B, ω_B, joint
    rates], joints in ``robot.joint_names`` order (Pinocchio's free-flyer convention).

    Args:
        robot: A ``RobotDescription`` (URDF, joints, contact points).
        params: Gain and confidence.
    """

    def __init__(self, robot, params: ObserverParams | None = None) -> None:
        import pinocchio as pin

        self.params = params or ObserverParams()
        self.params.validate()
        self._pin = pin
        model = pin.buildModelFromUrdf(robot.urdf_path, pin.JointModelFreeFlyer())
        self.nq, self.nv = model.nq, model.nv
        n = len(robot.joint_names)
        if self.nv != 6 + n:
            raise ValueError(f"the URDF has {self.nv - 6} joints, the description {n}")
        # the description's joint order in Pinocchio's q and v
        self._iq = np.array([model.joints[model.getJointId(j)].idx_q for j in robot.joint_names])
        self._iv = np.array([model.joints[model.getJointId(j)].idx_v for j in robot.joint_names])
        self._frames, self._radius = {}, {}
        for c in (*robot.feet, *robot.prongs):  # the contact points as frames of their own
            self._radius[c.name] = float(c.radius)
            parent = model.frames[model.getFrameId(c.parent_frame)]
            placement = parent.placement * pin.SE3(np.eye(3), np.asarray(c.offset, dtype=float))
            frame = pin.Frame(f"contact_{c.name}", parent.parentJoint, placement, pin.FrameType.OP_FRAME)
            self._frames[c.name] = model.addFrame(frame)
        self.model, self.data = model, model.createData()
        self.reset()

    def reset(self) -> None:
        """Start over at the next sample (the residual from zero)."""
        self.r = np.zeros(self.nv)
        self._p0 = None
        self._integral = np.zeros(self.nv)
        self._t = None
        self.available = False
        self.reason = "no sample yet"

    def _pinocchio_state(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        qp, vp = np.zeros(self.nq), np.zeros(self.nv)
        qp[0:7], vp[0:6] = q[0:7], v[0:6]
        qp[self._iq], vp[self._iv] = q[7:], v[6:]
        return qp, vp

    def update(self, t: float, q: np.ndarray, v: np.ndarray, tau_j: np.ndarray, tau_stamp: float) -> bool:
        """One sample: the state (estimate), the measured joint torques and when they were measured.

        Returns whether the observer is available; when it is not, ``reason`` says why and the
        next good sample starts it afresh.
        """
        pin = self._pin
        q, v, tau = (np.asarray(x, dtype=float) for x in (q, v, tau_j))
        why = ""
        if tau.shape != (self.nv - 6,) or q.shape != (self.nv + 1,) or v.shape != (self.nv,):
            why = "measured torques or state of the wrong size"
        elif not (np.all(np.isfinite(tau)) and np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            why = "measured torques or state not finite"
        elif not np.isfinite(tau_stamp) or t - tau_stamp > self.params.torque_timeout_s:
            why = f"measured torques {t - tau_stamp:.3f} s old (limit {self.params.torque_timeout_s} s)"
        if why:
            self.reset()
            self.reason = why
            return False
        qp, vp = self._pinocchio_state(q, v)
        model, data = self.model, self.data
        pin.computeAllTerms(model, data, qp, vp)  # M (upper), C, g and the joint Jacobians
        M = np.triu(data.M) + np.triu(data.M, 1).T
        p = M @ vp
        u = np.zeros(self.nv)
        u[self._iv] = tau
        drift = u + data.C.T @ vp - data.g
        if self._p0 is None:
            self._p0, self._t = p, t
            self.r[:] = 0.0
        else:
            dt = t - self._t
            self._t = t
            self._integral += (drift + self.r) * dt
            self.r = self.params.gain * (p - self._p0 - self._integral)
        self.available, self.reason = True, ""
        return True

    def estimate(self, contacts: list[str], normals: dict | None = None) -> ContactEstimate:
        """The forces on ``contacts`` (the robot's contact point names) that explain the residual.

        ``normals``: for a contact named in it, the unit normal (world axes) of the surface it
        touches, pointing to the robot; its force then acts on the sphere's surface point
        (centre − radius · normal), else at the sphere's centre. This matters for friction: the
        stance feet's tangential forces act a radius (3 cm) below the centres, and summed over
        the feet their moment is what the base feels (measured on the E-stop press, with the
        centres: 0.8 N m of pitch read as 1.4 N, +5 %, on the pressing foot).
        """
        k = len(contacts)
        zero = {c: np.zeros(3) for c in contacts}
        if not self.available or k == 0:
            eye, none = {c: np.eye(3) for c in contacts}, {c: np.zeros(3, dtype=bool) for c in contacts}
            inf = {c: np.full(3, np.inf) for c in contacts}
            return ContactEstimate(False, self.reason or "no contacts", zero, inf, eye, none)
        pin = self._pin
        A = np.zeros((self.nv, 3 * k))
        for i, c in enumerate(contacts):
            J = pin.getFrameJacobian(self.model, self.data, self._frames[c], pin.LOCAL_WORLD_ALIGNED)
            n = None if normals is None else normals.get(c)
            if n is None:
                A[:, 3 * i : 3 * i + 3] = J[0:3].T
            else:  # the surface point d = −radius·n from the centre: v = v_c + ω × d
                d = -self._radius.get(c, 0.0) * np.asarray(n, dtype=float)
                A[:, 3 * i : 3 * i + 3] = (J[0:3] - _skew(d) @ J[3:6]).T
        # the residual in the description's order is Pinocchio's (A and r share its v layout)
        # Cov(F) = σ² (AᵀA)⁻¹ over the directions AᵀA sees; the ones it does not are unobservable
        lam, V = np.linalg.eigh(A.T @ A)
        seen = lam > 1e-9 * max(float(lam[-1]), 1e-300)
        Vs, Vu = V[:, seen], V[:, ~seen]
        cov = self.params.residual_std**2 * (Vs / lam[seen]) @ Vs.T
        F = Vs @ ((Vs.T @ (A.T @ self.r)) / lam[seen])
        forces, std, axes, observable = {}, {}, {}, {}
        blocks = np.stack([cov[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] for i in range(k)])
        if Vu.shape[1] == 0:  # every direction seen (the usual case): one batched eigh
            W, Us = np.linalg.eigh(0.5 * (blocks + blocks.transpose(0, 2, 1)))
        for i, c in enumerate(contacts):
            if Vu.shape[1] == 0:
                w, U = W[i], Us[i]
            else:
                w, U = _principal(blocks[i], Vu[3 * i : 3 * i + 3])
            s = np.sqrt(np.maximum(w, 0.0))
            ok = s <= self.params.max_std_n
            f = F[3 * i : 3 * i + 3]
            forces[c] = U[:, ok] @ (U[:, ok].T @ f)
            std[c], axes[c], observable[c] = s, U, ok
        return ContactEstimate(True, "", forces, std, axes, observable)


def _skew(d: np.ndarray) -> np.ndarray:
    """The matrix of d × ·."""
    return np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])


def _principal(block: np.ndarray, unseen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A contact's principal variances and directions (columns).

    The directions its rows of the unseen eigenvectors span have an infinite variance; the rest
    come from its covariance block restricted to their complement.
    """
    if unseen.size == 0 or np.linalg.norm(unseen) < 1e-6:
        return np.linalg.eigh(0.5 * (block + block.T))
    U_all, sv, _ = np.linalg.svd(unseen)
    k = int(np.sum(sv > 1e-6))
    U_seen, U_unseen = U_all[:, k:], U_all[:, :k]
    sub = U_seen.T @ block @ U_seen
    w, R = np.linalg.eigh(0.5 * (sub + sub.T))
    return np.concatenate([w, np.full(k, np.inf)]), np.hstack([U_seen @ R, U_unseen])
