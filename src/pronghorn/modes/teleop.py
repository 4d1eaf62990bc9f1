"""Haptic teleoperation of a foot: device samples in, bounded foot targets out, eq. 12 force back."""

from __future__ import annotations

import numpy as np

from pronghorn.comm.messages import MessageError
from pronghorn.estimation.contact_observer import MomentumObserver
from pronghorn.geometry import quat_matrix
from pronghorn.haptics.mapping import HapticMapping, MappingParams, filter_gain
from pronghorn.haptics.network import accept_sample
from pronghorn.model.scaling import Similarity
from pronghorn.planning.manipulation import ManipulationMode, ManipulationParams, ManipulationRefused

__all__ = ["HapticInput", "Teleop", "TeleopLink"]

_UP = np.array([0.0, 0.0, 1.0])  # the state estimate's up, world axes


def scaled_mapping(robot) -> MappingParams:
    """The mapping's defaults (the reference robot's) scaled to ``robot``'s size.

    Its reach and workspace bounds as lengths, its speed limit as a speed (``model.scaling``);
    the device side (its force scale) is the operator's.
    """
    s, d = Similarity.of(robot), MappingParams()
    return MappingParams(
        max_speed_mps=s.scale("speed", d.max_speed_mps),
        max_jump_m=s.scale("length", d.max_jump_m),
        reach_min_m=s.scale("length", d.reach_min_m),
        reach_max_m=s.scale("length", d.reach_max_m),
        reach_band_m=s.scale("length", d.reach_band_m),
        box_lo_m=tuple(s.scale("length", x) for x in d.box_lo_m),
        box_hi_m=tuple(s.scale("length", x) for x in d.box_hi_m),
        max_offset_m=s.scale("length", d.max_offset_m),
        force_scale=0.2,
    )


class TeleopLink:
    """Device → bounded mapping → force-limited press → ``ManipulationMode.set_target``; force → device.

    ``foot`` is the teleoperated foot's frame, ``hip`` its leg's shoulder frame
    (``RobotDescription.hip_frame``): the mapping bounds the foot's reach from it.

    The force fed back: with an ``observer`` (``estimation.contact_observer.MomentumObserver``,
    decomposing over ``legs``) the observer's estimate of the foot's force, its unobservable
    directions left out (``unobservable`` counts them; ``reason`` says so); no observer, eq. 12
    (the paper's, ``ManipulationMode.force_estimate``). Measured on the E-stop press (seeds 0-4,
    the EKF's state, 0.5 N m torque noise, after the feedback's 15 Hz filter;
    ``docs/results_estop.md``): the observer's per-sample error 5.7-6.4 % at 0.40 m, eq. 12's
    13.2-14.3 % (eq. 12 loses the force along the stretched leg). Measured torques that are
    NaN, mis-sized or stale make the observer *unavailable*: nothing is fed back (``source``
    ``unavailable``), and it restarts from zero, never with a spike. eq. 12 is kept beside it
    (``force_eq12``) for the reports.
    """

    def __init__(self, device, params: MappingParams, foot: str, hip: str, observer=None, legs=None) -> None:
        self.device, self.params, self.foot, self.hip = device, params, foot, hip
        self.mapping: HapticMapping | None = None
        self.t_engaged: float | None = None
        self.last: object = None
        self.observer, self.legs = observer, list(legs) if legs is not None else None
        if observer is not None and (not self.legs or foot not in self.legs):
            raise ValueError(
                "an observer needs the contacts to decompose into, the teleoperated foot among them"
            )
        self.force = np.zeros(3)  # fed back (world, the environment on the foot) [N]
        self.force_eq12 = np.zeros(3)
        self.source = "eq12" if observer is None else "observer"  # or "unavailable"
        self.unobservable = 0  # directions of the foot's force the observer cannot see, this tick
        self.reason = ""
        self._wall: float | None = None  # the press's wall: (target − _anchor) · _dir at most this [m]
        self._anchor = np.zeros(3)  # the target where the contact began (world)
        self._f_press = np.zeros(3)  # the force the press acts on (filtered)
        self._dir = np.zeros(3)  # the contact's direction (world, the way the foot pushes)
        self.limited = False  # the press was held back this tick

    def step(
        self, kin, mode: ManipulationMode, t: float, q: np.ndarray, dt: float, v=None, frame=None
    ) -> None:
        """One tick while the mode manipulates (the mapping starts at the shank's pose).

        ``kin`` holds the kinematics at q (the controller's ``Kinematics``); ``v`` and ``frame``
        (the ``SensorFrame`` of this tick: its measured torques) feed the observer.
        """
        if self.mapping is None:
            self.mapping = HapticMapping(self.params, mode.target_p, mode.target_R, self.device.max_force_n)
            self.t_engaged = t
        R_WB = quat_matrix(q[3:7])
        foot = np.asarray(kin.frame_pose(self.foot)[0])
        hip = np.asarray(kin.frame_pose(self.hip)[0])
        self.measure(mode, t, q, v, frame)
        self.last = self.mapping.update(self.device.read(), t, foot, hip, R_WB)
        mode.set_target(self._limit_press(self.last.position, dt), self.last.rotation)
        self.device.send_force(self.mapping.feedback(self.force, R_WB, dt))

    def measure(self, mode: ManipulationMode, t: float, q, v, frame) -> None:
        """Estimate the foot's force now: eq. 12, and the observer's from the frame's torques."""
        self.force_eq12 = mode.force_estimate()
        if self.observer is None:
            self.force = self.force_eq12
            return
        ok = False
        if frame is None or v is None:
            self.observer.reset()
            self.reason = "no measured torques"
        else:
            ok = self.observer.update(t, q, v, frame.tau_j, frame.stamp)
            self.reason = self.observer.reason
        # the stance feet stand on ground whose normal is the estimate's up (the manipulation
        # stands on level ground); the teleoperated foot's force acts at its sphere's centre
        up = {leg: _UP for leg in self.legs if leg != self.foot}
        est = self.observer.estimate(self.legs, normals=up) if ok else None
        if est is None or not est.available:
            self.force, self.source, self.unobservable = np.zeros(3), "unavailable", 3
            return
        self.force, self.source = est.forces[self.foot], "observer"
        self.unobservable = int(np.sum(~est.observable[self.foot]))
        self.reason = (
            f"{self.unobservable} direction(s) of the foot's force unobservable" if self.unobservable else ""
        )

    def _limit_press(self, target: np.ndarray, dt: float) -> np.ndarray:
        """The target held behind a moving wall along the contact, so the push settles at the limit.

        At contact the wall starts at the target, across the estimated force's direction (which
        follows the estimate slowly, about the target there, so that it cannot swing the wall). In
        contact it moves by the admittance (deeper while the force is under the limit, back
        while it is over), out of contact it keeps moving in, until the operator's target is
        behind it again; never faster than the mapping's speed, so the target never jumps.
        """
        p = self.params
        # the press acts on the force low-passed as the feedback is: single-tick noise (the
        # observer's reaches 11 N in free air) neither starts a contact nor moves the wall
        alpha = filter_gain(p.force_filter_hz, dt)
        self._f_press = self._f_press + alpha * (self.force - self._f_press)
        force = self._f_press
        f = float(np.linalg.norm(force))
        self.limited = False
        if self.source == "unavailable":
            if self._wall is None:
                return target
            f = p.contact_force_max_n  # no force measured: the wall holds
        elif f >= p.contact_on_n:
            d = -force / f  # the way the foot pushes
            self._dir = d if self._wall is None else _unit(self._dir + 0.05 * (d - self._dir))
        elif self._wall is None:
            return target  # out of contact: the operator's target
        else:
            f = 0.0  # contact left: the wall moves in
        d = self._dir
        if self._wall is None:
            self._wall, self._anchor = 0.0, target.copy()
        s = float((target - self._anchor) @ d)
        fastest = p.contact_speed_mps if f >= p.contact_on_n else p.max_speed_mps
        rate = float(np.clip(p.admittance_mps_per_n * (p.contact_force_max_n - f), -p.max_speed_mps, fastest))
        self._wall += dt * rate
        if s > self._wall:
            self.limited = True
            return target - (s - self._wall) * d
        if f < p.contact_on_n and self.source != "unavailable":
            self._wall = None  # the operator's target is behind the wall: released
        return target

    @property
    def saturated(self) -> bool:
        """The device's force was cut to its limit on the last tick."""
        return self.mapping is not None and self.mapping.saturated

    def release(self) -> None:
        """The operator let go (or the mode left teleoperation): render no force."""
        self.device.send_force(np.zeros(3))
        self._wall, self._f_press = None, np.zeros(3)


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x)


class HapticInput:
    """The operator's haptic device as the robot sees it: validated samples in, force out."""

    def __init__(self, max_force_n: float = 12.0) -> None:
        self.max_force_n = max_force_n
        self.latest = None
        self.force = np.zeros(3)
        self._seq = -1

    def offer(self, payload: bytes) -> str:
        """Take a ``HapticCommand`` (CDR); returns the reason it was dropped, or ''."""
        try:
            self.latest, self._seq = accept_sample(payload, self._seq)
        except MessageError as err:
            return str(err)
        return ""

    def reset(self) -> None:
        """Forget the sample numbering and the last sample (a new lease)."""
        self._seq, self.latest = -1, None

    def read(self):
        """The newest sample since the last read, or None."""
        out, self.latest = self.latest, None
        return out

    def send_force(self, force_n: np.ndarray) -> None:
        """The force to render on the device [N]."""
        self.force = np.asarray(force_n, dtype=float).copy()


class Teleop:
    """Haptic teleoperation of ``foot`` on three legs (``ManipulationMode`` + ``TeleopLink``).

    ``foot`` defaults to the robot's ``manipulator``.
    """

    def __init__(self, body, foot: str | None = None) -> None:
        self.body = body
        foot = body.robot.manipulator if foot is None else foot
        self.mode = ManipulationMode(
            body.robot,
            body.ctrl,
            body.kin,
            body.planner.tasks,
            foot,
            ManipulationParams(mask=(True,) * 3 + (False,) * 3),
        )
        self.device = HapticInput()
        self.link = TeleopLink(
            self.device,
            scaled_mapping(body.robot),
            foot=foot,
            hip=body.robot.hip_frame(foot),
            observer=MomentumObserver(body.robot),
            legs=body.legs,
        )
        self.refusal = ""
        self._feedback_note = ""

    @property
    def active(self) -> bool:
        """Whether a foot is off the ground for teleoperation (or on its way up or down)."""
        return self.mode.state != "stand"

    def update(self, t: float, q: np.ndarray, v: np.ndarray, wanted: bool, frame=None) -> bool:
        """Run teleoperation this tick (``wanted``: the operator's mode is teleop); False: not active.

        ``frame``: this tick's ``SensorFrame`` (the observer's measured torques).
        """
        body = self.body
        stopped = body.safety.stopped
        if wanted and not self.active and not stopped:
            body.start_when_standing(self, lambda: self.mode.start(t, q, v, body.legs), ManipulationRefused)
        if not self.active:
            return False
        mode = self.mode
        if (not wanted or stopped) and not mode._stop_requested:
            if mode.state not in ("unshift", "stand"):
                mode.stop()
                self.link.release()
        mode.update(t, body.dt, q, v)
        if mode.state == "manipulate" and wanted:
            self.link.step(body.kin, mode, t, q, body.dt, v=v, frame=frame)
            note = self.link.reason or ("saturated at the device's limit" if self.link.saturated else "")
            if note != self._feedback_note:  # the operator is told, once per change
                self._feedback_note = note
                if note:
                    body.warnings.append(f"force feedback: {note}")
        if not self.active:  # back on four feet: the planner takes over again
            self.link.mapping = None
            body.stand()
        return True
