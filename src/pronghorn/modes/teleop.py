"""Haptic teleoperation of a foot: device samples in, bounded foot targets out, eq. 12 force back."""

from __future__ import annotations

import numpy as np

from pronghorn.comm.messages import MessageError
from pronghorn.geometry import quat_matrix
from pronghorn.haptics.mapping import HapticMapping, MappingParams
from pronghorn.haptics.network import accept_sample
from pronghorn.model.scaling import Similarity
from pronghorn.planning.manipulation import ManipulationMode, ManipulationParams, ManipulationRefused

__all__ = ["HapticInput", "Teleop", "TeleopLink"]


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
    """Device → bounded mapping → ``ManipulationMode.set_target``; eq. 12 estimate → device.

    ``foot`` is the teleoperated foot's frame, ``hip`` its leg's shoulder frame
    (``RobotDescription.hip_frame``): the mapping bounds the foot's reach from it.
    """

    def __init__(self, device, params: MappingParams, foot: str, hip: str) -> None:
        self.device, self.params, self.foot, self.hip = device, params, foot, hip
        self.mapping: HapticMapping | None = None
        self.t_engaged: float | None = None
        self.last: object = None

    def step(self, kin, mode: ManipulationMode, t: float, q: np.ndarray, dt: float) -> None:
        """One tick while the mode manipulates (the mapping starts at the shank's pose).

        ``kin`` holds the kinematics at q (the controller's ``Kinematics``).
        """
        if self.mapping is None:
            self.mapping = HapticMapping(self.params, mode.target_p, mode.target_R, self.device.max_force_n)
            self.t_engaged = t
        R_WB = quat_matrix(q[3:7])
        foot = np.asarray(kin.frame_pose(self.foot)[0])
        hip = np.asarray(kin.frame_pose(self.hip)[0])
        self.last = self.mapping.update(self.device.read(), t, foot, hip, R_WB)
        mode.set_target(self.last.position, self.last.rotation)
        self.device.send_force(self.mapping.feedback(mode.force_estimate(), R_WB, dt))

    def release(self) -> None:
        """The operator let go (or the mode left teleoperation): render no force."""
        self.device.send_force(np.zeros(3))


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
            self.device, scaled_mapping(body.robot), foot=foot, hip=body.robot.hip_frame(foot)
        )
        self.refusal = ""

    @property
    def active(self) -> bool:
        """Whether a foot is off the ground for teleoperation (or on its way up or down)."""
        return self.mode.state != "stand"

    def update(self, t: float, q: np.ndarray, v: np.ndarray, wanted: bool) -> bool:
        """Run teleoperation this tick (``wanted``: the operator's mode is teleop); False: not active."""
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
            self.link.step(body.kin, mode, t, q, body.dt)
        if not self.active:  # back on four feet: the planner takes over again
            self.link.mapping = None
            body.stand()
        return True
