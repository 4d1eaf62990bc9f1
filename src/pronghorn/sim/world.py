"""MuJoCo world: the robot of ``model.mjcf`` plus a scene, in Pinocchio conventions.

The simulator speaks MuJoCo internally and Pinocchio at its interface:
``q = [p_WB, quat_WB (x y z w), q_j]`` and ``v = [R_WBᵀ v_W, ω_B, q̇_j]`` with
joints in Pinocchio order. MuJoCo's free joint uses the world-frame linear
velocity and the body-frame angular velocity, and quaternions (w x y z).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from pronghorn.model.description import RobotDescription
from pronghorn.model.mjcf import WORLD_CONAFFINITY, WORLD_CONTYPE, SimContactSettings, robot_spec

__all__ = ["Simulator", "SceneBuilder", "flat_ground", "scene_geometry"]

SceneBuilder = Callable[[mujoco.MjSpec], None]


def flat_ground(
    spec: mujoco.MjSpec,
    friction: float = 0.8,
    z: float = 0.0,
    name: str = "floor",
    rgba=(0.6, 0.6, 0.65, 1),
) -> None:
    """A flat floor at height z (20 m each way)."""
    spec.worldbody.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[20, 20, 0.1],
        pos=[0.0, 0.0, z],
        contype=WORLD_CONTYPE,
        conaffinity=WORLD_CONAFFINITY,
        friction=[friction, 0.005, 0.0001],
        rgba=list(rgba),
    )


@dataclass
class _Index:
    qpos: np.ndarray  # MuJoCo qpos address of each Pinocchio joint
    dof: np.ndarray  # MuJoCo dof address of each Pinocchio joint
    act: np.ndarray  # MuJoCo actuator of each Pinocchio joint


class Simulator:
    """MuJoCo physics of one robot in one scene.

    Args:
        robot: Robot description (its repaired URDF is compiled).
        scene: Callables that add world geometry to the spec.
        contact: Physics settings (timestep, noslip, cone, friction).
    """

    def __init__(
        self,
        robot: RobotDescription,
        scene: list[SceneBuilder] | None = None,
        contact: SimContactSettings | None = None,
    ) -> None:
        self.robot = robot
        self.contact = contact or SimContactSettings()
        spec = robot_spec(robot, self.contact)
        for build in scene or [flat_ground]:
            build(spec)
        self._truth_names = _add_truth_sensors(spec, robot)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        names = robot.joint_names
        self._idx = _Index(
            qpos=np.array([m.jnt_qposadr[m.joint(n).id] for n in names]),
            dof=np.array([m.jnt_dofadr[m.joint(n).id] for n in names]),
            act=np.array([m.actuator(n).id for n in names]),
        )
        self.base_body = m.body("base").id
        self.contact_geoms = {c.name: m.geom(f"contact_{c.name}").id for c in robot.contact_points}
        self.contact_sites = {c.name: m.site(f"site_{c.name}").id for c in robot.contact_points}
        first = m.sensor(f"truth_centre_{self._truth_names[0]}").id
        self._truth_adr = int(m.sensor_adr[first])
        self._truth_dim = int(m.sensor_adr[m.nsensor - 1] + m.sensor_dim[m.nsensor - 1]) - self._truth_adr
        assert self._truth_dim == _TRUTH_SIZE * len(self._truth_names), "evaluation sensors not contiguous"
        self._no_sensors = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        self._tau_limit = robot.effort_limit.copy()
        self._ground_cache: np.ndarray | None = None  # (x, y, surface height) under the base

    # ---------------------------------------------------------------- state
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        """Physics step [s]."""
        return float(self.model.opt.timestep)

    def set_state(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Set the simulator state from Pinocchio-convention q (nq) and v (nv)."""
        d = self.data
        d.qpos[0:3] = q[0:3]
        d.qpos[3:7] = [q[6], q[3], q[4], q[5]]
        d.qpos[self._idx.qpos] = q[7:]
        d.qvel[:] = 0.0
        if v is not None:
            R = self.base_rotation()
            d.qvel[0:3] = R @ v[0:3]
            d.qvel[3:6] = v[3:6]
            d.qvel[self._idx.dof] = v[6:]
        mujoco.mj_forward(self.model, d)

    def base_rotation(self) -> np.ndarray:
        """R_WB (3 × 3) from the current qpos."""
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, self.data.qpos[3:7])
        return R.reshape(3, 3)

    def ground_below(self, point: np.ndarray) -> float:
        """Height of the world's surface straight below ``point`` [m]; -inf where there is none.

        A ray down through the robot's own geoms (each of its bodies skipped in turn, as mj_ray
        excludes one body a call) to the first world-body geom it meets.
        """
        m, d = self.model, self.data
        start = np.array(point, dtype=float)
        down = np.array([0.0, 0.0, -1.0])
        geom = np.full(1, -1, dtype=np.int32)
        skip = -1
        for _ in range(m.nbody):
            dist = mujoco.mj_ray(m, d, start, down, None, 1, skip, geom)
            if dist < 0.0:
                return -np.inf
            if m.geom_bodyid[geom[0]] == 0:
                return float(start[2] - dist)
            skip = int(m.geom_bodyid[geom[0]])  # a robot geom: on through its body
            start = start + dist * down
        return -np.inf

    def base_clearance(self) -> float:
        """The base origin's height above the world's surface straight below it [m].

        The surface is cast for again once the base has moved 1 cm across (the world's geoms do not
        move): a ray costs about 16 us, a tenth of a controller tick.
        """
        base = self.data.qpos[0:3]
        cached = self._ground_cache
        if cached is None or np.hypot(*(base[:2] - cached[:2])) > 0.01:
            cached = self._ground_cache = np.array([base[0], base[1], self.ground_below(base)])
        return float(base[2] - cached[2])

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """True state in Pinocchio conventions: (q, v)."""
        d = self.data
        q = np.empty(7 + len(self._idx.qpos))
        q[0:3] = d.qpos[0:3]
        w, x, y, z = d.qpos[3:7]
        quat = np.array([x, y, z, w])
        q[3:7] = quat / np.linalg.norm(quat)
        v = np.empty(6 + len(self._idx.dof))
        q[7:], v[6:] = self.joint_state()
        v[0:3] = self.base_rotation().T @ d.qvel[0:3]
        v[3:6] = d.qvel[3:6]
        return q, v

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The joints' positions and velocities (the robot's joint order)."""
        return self.data.qpos[self._idx.qpos], self.data.qvel[self._idx.dof]

    # ---------------------------------------------------------------- actuation
    def apply(self, tau: np.ndarray) -> None:
        """Joint torques (Pinocchio order), saturated at the effort limits here too."""
        tau = np.asarray(tau, dtype=float)
        if tau.shape != self._tau_limit.shape or not np.all(np.isfinite(tau)):
            raise ValueError(f"torque must be {self._tau_limit.shape[0]} finite values")
        self.data.ctrl[self._idx.act] = np.clip(tau, -self._tau_limit, self._tau_limit)

    def applied_torque(self) -> np.ndarray:
        """Torques the actuators actually apply (Pinocchio order)."""
        return self.data.actuator_force[self._idx.act].copy()

    def push_base(self, force_W: np.ndarray) -> None:
        """External force on the base's centre of mass (world axes) until changed."""
        self.data.xfrc_applied[self.base_body, 0:3] = force_W

    def step(self, n: int = 1) -> None:
        """Advance physics by n steps.

        The sensors are computed in the last one only: their values are read after the call, and
        each step overwrites the one before (no sensor here keeps state across steps).
        """
        m, d = self.model, self.data
        if n > 1:
            flags = m.opt.disableflags
            m.opt.disableflags = flags | self._no_sensors
            try:
                mujoco.mj_step(m, d, nstep=n - 1)
            finally:
                m.opt.disableflags = flags
        mujoco.mj_step(m, d)

    # ---------------------------------------------------------------- measurements
    def site_position(self, contact: str) -> np.ndarray:
        """World position of a contact point's sphere centre."""
        return self.data.site_xpos[self.contact_sites[contact]].copy()

    def site_rotation(self, contact: str) -> np.ndarray:
        """World orientation of the body carrying a contact point's site."""
        return self.data.site_xmat[self.contact_sites[contact]].reshape(3, 3).copy()

    def contact_force(self, contact: str) -> np.ndarray:
        """Total force (world axes) the environment applies on a contact sphere [N]."""
        gid = self.contact_geoms[contact]
        total = np.zeros(3)
        f6 = np.zeros(6)
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            if gid not in (c.geom1, c.geom2):
                continue
            mujoco.mj_contactForce(self.model, self.data, i, f6)
            frame = c.frame.reshape(3, 3)  # rows: normal, tangent1, tangent2 (world)
            f_W = frame.T @ f6[:3]  # force on geom2 by geom1... sign fixed below
            total += f_W if c.geom2 == gid else -f_W
        return total

    def sliding_velocity(self, contact: str) -> np.ndarray | None:
        """Tangential velocity of the contact sphere's material point touching the world [m/s].

        This is the slip a friction cone resists: a sphere rolling without slipping has zero
        here while its centre moves. Uses the first MuJoCo contact of the sphere (its
        position and normal); ``None`` when the sphere touches nothing.
        """
        gid = self.contact_geoms[contact]
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            if gid not in (c.geom1, c.geom2):
                continue
            sid = self.contact_sites[contact]
            vel = np.zeros(6)  # [ω, v] of the site, world axes
            mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, sid, vel, 0)
            w, r = vel[0:3], c.pos - self.data.site_xpos[sid]
            wxr = [w[1] * r[2] - w[2] * r[1], w[2] * r[0] - w[0] * r[2], w[0] * r[1] - w[1] * r[0]]
            v_point = vel[3:6] + np.array(wxr)
            n = c.frame[0:3]
            return v_point - (v_point @ n) * n
        return None

    # ---------------------------------------------------------------- evaluation sensors
    def truth_contacts(self) -> np.ndarray:
        """The evaluation sensors now, one flat row (``decode_truth_contacts`` unpacks a series).

        Per contact point: its sphere centre (world), MuJoCo's contact sensor on its sphere
        (found, normal, first tangent, relative linear velocity in the contact frame) and the net
        force of its contacts, computed by MuJoCo in the step (at the last physics step's start,
        as ``site_xpos``) instead of in Python each tick.
        """
        return self.data.sensordata[self._truth_adr : self._truth_adr + self._truth_dim].copy()

    def truth_view(self) -> np.ndarray:
        """``truth_contacts`` without the copy: a view of MuJoCo's sensor data, valid until the next step."""
        return self.data.sensordata[self._truth_adr : self._truth_adr + self._truth_dim]

    def decode_truth_contacts(
        self, rows: np.ndarray, contacts: Sequence[str]
    ) -> tuple[np.ndarray, np.ndarray]:
        """(sphere centres (N, k, 3), sliding velocities (N, k, 3), NaN where not touching).

        The sliding velocity is the tangential velocity of the sphere's material point at its
        (first) contact relative to what it touches: the contact sensor's velocity of the other
        side relative to the sphere, negated, in the sensor's frame (normal n, tangents t1 and
        t2 = n × t1). Against the static ground it is ``sliding_velocity``'s.
        """
        block = self._truth_block(rows, contacts)
        centre = block[..., 0:3]
        found = block[..., 3] > 0
        n, t1, lin = block[..., 4:7], block[..., 7:10], block[..., 10:13]
        n0, n1, n2, u0, u1, u2 = n[..., 0], n[..., 1], n[..., 2], t1[..., 0], t1[..., 1], t1[..., 2]
        t2 = np.stack((n1 * u2 - n2 * u1, n2 * u0 - n0 * u2, n0 * u1 - n1 * u0), axis=-1)  # n × t1
        slide = -(lin[..., 1:2] * t1 + lin[..., 2:3] * t2)
        slide[~found] = np.nan
        return centre.copy(), slide

    def decode_truth_forces(self, rows: np.ndarray, contacts: Sequence[str]) -> np.ndarray:
        """The total force (world axes) the environment applies on each sphere, (N, k, 3) [N].

        ``contact_force``'s, from the net-force contact sensor (which reports the sphere's force on
        the other side: negated here).
        """
        return -self._truth_block(rows, contacts)[..., 13:16]

    def decode_truth_centres(self, rows: np.ndarray, contacts: Sequence[str]) -> np.ndarray:
        """The spheres' centres (N, k, 3) alone (``decode_truth_contacts``'s first, ``site_position``'s)."""
        return self._truth_block(rows, contacts)[..., 0:3]

    def decode_truth_found(self, rows: np.ndarray, contacts: Sequence[str]) -> np.ndarray:
        """How many contacts each sphere has, (N, k) (its contact sensor's found count)."""
        return self._truth_block(rows, contacts)[..., 3].astype(np.int64)

    def _truth_block(self, rows: np.ndarray, contacts: Sequence[str]) -> np.ndarray:
        """A series of ``truth_contacts`` rows as (N, k, ``_TRUTH_SIZE``), the named contacts' blocks."""
        rows = np.asarray(rows, dtype=float).reshape(len(rows), len(self._truth_names), _TRUTH_SIZE)
        return rows[:, [self._truth_names.index(c) for c in contacts]]

    def contacts_pair_robot_with_world(self) -> bool:
        """Whether every contact MuJoCo can make pairs one robot geom with one world-body geom.

        Robot geoms collide with the world only (``model.mjcf``); with no other body and no
        explicit pairs, ``ncon`` less the spheres' found counts is the other robot geoms' contacts.
        """
        m = self.model
        robot = m.body_rootid[m.geom_bodyid] == m.body_rootid[self.base_body]
        if m.npair or not (robot | (m.geom_bodyid == 0)).all():
            return False
        contype, conaffinity = m.geom_contype[robot], m.geom_conaffinity[robot]
        return not (contype[:, None] & conaffinity[None, :]).any()

    def in_contact(self, contact: str) -> bool:
        """Whether the contact sphere touches anything."""
        gid = self.contact_geoms[contact]
        return any(
            gid in (self.data.contact[i].geom1, self.data.contact[i].geom2) for i in range(self.data.ncon)
        )

    def robot_touches_world_except(self, allowed: set[str]) -> list[str]:
        """Names of robot geoms other than the allowed contact spheres touching the world."""
        allowed_ids = {self.contact_geoms[a] for a in allowed}
        out = []
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            for g in (c.geom1, c.geom2):
                if self.model.geom_bodyid[g] != 0 and g not in allowed_ids:
                    out.append(self.model.geom(g).name or f"geom{g}")
        return out


# the evaluation sensors of each contact point: its sphere centre (framepos, 3), the contact
# sensor on its sphere's first contact (found 1, normal 3, first tangent 3, relative linear
# velocity 3) and the net force of all its contacts (3, world axes)
_TRUTH_SIZE = 16
_NO_REDUCTION, _NET_FORCE = 0, 3  # the contact sensor's reductions (MuJoCo's XML: reduce)
_CONTACT_DATA = sum(
    1 << int(f)
    for f in (
        mujoco.mjtConDataField.mjCONDATA_FOUND,
        mujoco.mjtConDataField.mjCONDATA_NORMAL,
        mujoco.mjtConDataField.mjCONDATA_TANGENT,
        mujoco.mjtConDataField.mjCONDATA_LINVEL,
    )
)


def _add_truth_sensors(spec: mujoco.MjSpec, robot: RobotDescription) -> list[str]:
    """The evaluation port's sensors (metrics, never the robot program), after every other sensor."""
    names = []
    for c in robot.contact_points:
        spec.add_sensor(
            name=f"truth_centre_{c.name}",
            type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=f"site_{c.name}",
        )
        sensor = spec.add_sensor(
            name=f"truth_contact_{c.name}",
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_GEOM,
            objname=f"contact_{c.name}",
        )
        sensor.intprm[0], sensor.intprm[1], sensor.intprm[2] = _CONTACT_DATA, _NO_REDUCTION, 1  # 1 slot
        net = spec.add_sensor(
            name=f"truth_force_{c.name}",
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_GEOM,
            objname=f"contact_{c.name}",
        )
        net.intprm[0], net.intprm[1], net.intprm[2] = (
            1 << int(mujoco.mjtConDataField.mjCONDATA_FORCE),
            _NET_FORCE,
            1,
        )
        names.append(c.name)
    return names


def scene_geometry(sim) -> list[dict]:
    """The world's geometry that is not the robot, for the console's 3D view.

    Boxes, cylinders and spheres (the floor plane left out) as {type, name, size (MuJoCo's half
    extents, or radius and half length), pos, quat (w x y z), rgba} at the simulator's pose now.
    """
    m = sim.model
    d = mujoco.MjData(m)
    d.qpos[:] = sim.data.qpos
    mujoco.mj_kinematics(m, d)
    root = m.body_rootid[sim.base_body]
    kinds = {int(mujoco.mjtGeom.mjGEOM_BOX): "box", int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
             int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere"}  # fmt: skip
    out = []
    for g in range(m.ngeom):
        if m.body_rootid[m.geom_bodyid[g]] == root or int(m.geom_type[g]) not in kinds:
            continue
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, d.geom_xmat[g])
        out.append(
            {
                "type": kinds[int(m.geom_type[g])],
                "name": m.geom(g).name or "",
                "size": m.geom_size[g].tolist(),
                "pos": d.geom_xpos[g].tolist(),
                "quat": quat.tolist(),
                "rgba": m.geom_rgba[g].tolist(),
            }
        )
    return out
