"""Robot descriptions: URDF from example-robot-data, contact points, limits.

One repaired URDF is the single source for both engines: the controller's
Pinocchio model (in the C++ core) and the MuJoCo model (``mjcf.py``) are built
from the same file, so their masses, inertias and kinematics agree.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "CameraMount",
    "ContactPoint",
    "RobotDescription",
    "load_robot",
    "ROBOTS",
    "DEFAULT_ROBOT",
    "repair_inertias",
]


@dataclass(frozen=True)
class ContactPoint:
    """A point that may touch the environment.

    Attributes:
        name: Unique name (``"LF"``, ``"prong_left"`` ...); also the controller frame name.
        parent_frame: URDF frame the point is rigidly attached to.
        offset: Position of the point in ``parent_frame`` [m], shape (3,).
        radius: Radius of the collision sphere in the simulator [m].
        kind: ``"foot"`` or ``"prong"``.
    """

    name: str
    parent_frame: str
    offset: tuple[float, float, float]
    radius: float
    kind: str


@dataclass(frozen=True)
class CameraMount:
    """A camera on the robot: where it is and what it sees.

    Attributes:
        name: The camera's name (its images' key in the ``SensorFrame``).
        frame: URDF frame of its optical axes (OpenCV's: x right, y down, z along the optical
            axis), rigidly attached to the base.
        width, height: Image size [px].
        fovy_deg: Vertical field of view (square pixels, principal point at the centre).
        kind: ``"rgb"`` (8-bit colour) or ``"thermal"`` (radiometric: °C per pixel).
        R_BC, p_BC: The frame's axes (rows of the rotation) and origin in the base frame [m], from
            the URDF at load.
    """

    name: str
    frame: str
    width: int
    height: int
    fovy_deg: float
    kind: str = "rgb"
    R_BC: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    p_BC: tuple[float, ...] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class RobotDescription:
    """Everything the controller and the simulator need to know about one robot.

    Attributes:
        name: Registry name (the description file's ``name``).
        urdf_path: Path of the repaired URDF (shared by Pinocchio and MuJoCo).
        joint_names: Actuated joints in Pinocchio order (n,).
        feet: Foot contact points, in role order: left fore, left hind, right fore, right hind
            (sorted at load by where each foot is at the stand).
        prongs: Body contact points under the torso.
        shank_frames: Foot name → frame used for 6D foot/shank tasks.
        q_stand: Nominal standing joint positions (n,), Pinocchio order.
        standing_height: The base's nominal height over flat ground at the stand [m].
        imu_offset: IMU position in the base frame [m]; the simulated IMU is aligned with the base.
        effort_limit: Joint torque limits [N·m], (n,).
        repairs: Human-readable list of the inertia repairs applied.
        cameras: The cameras on the base.
        legs: Each foot's leg chain (joint names, from the base), from the kinematic tree.
    """

    name: str
    urdf_path: str
    joint_names: tuple[str, ...]
    feet: tuple[ContactPoint, ...]
    prongs: tuple[ContactPoint, ...]
    shank_frames: dict[str, str]
    q_stand: np.ndarray
    effort_limit: np.ndarray
    position_limit: tuple[np.ndarray, np.ndarray]
    velocity_limit: np.ndarray
    standing_height: float = 0.0
    leg_length: float = 0.0  # hip flexion joint to foot at the stand, mean of the legs [m]
    mass: float = 0.0  # the whole robot's [kg]
    base_frame: str = "base"  # the URDF's floating-base link (the controller's ``base`` frame)
    urdf_source: str = ""  # the URDF as given (its meshes' paths are relative to it)
    imu_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    repairs: tuple[str, ...] = field(default=())
    cameras: tuple[CameraMount, ...] = field(default=())
    legs: dict[str, tuple[str, ...]] = field(default_factory=dict)  # foot → its joints, base first
    joint_frames: dict[str, str] = field(default_factory=dict)  # joint → a uniquely named frame at it
    leg_reach: dict[str, float] = field(default_factory=dict)  # foot → hip flexion joint to foot, stretched

    # ---- the legs by role (no robot's names in the code: these are the description's)
    @property
    def foot_names(self) -> tuple[str, ...]:
        """The feet's names in role order: left fore, left hind, right fore, right hind."""
        return tuple(c.name for c in self.feet)

    @property
    def fore(self) -> tuple[str, str]:
        """The fore feet (left, right)."""
        return self.feet[0].name, self.feet[2].name

    @property
    def hind(self) -> tuple[str, str]:
        """The hind feet (left, right)."""
        return self.feet[1].name, self.feet[3].name

    @property
    def manipulator(self) -> str:
        """The foot that manipulates (presses buttons): the left fore."""
        return self.feet[0].name

    def side(self, foot: str) -> float:
        """+1 for a left foot, -1 for a right one."""
        return 1.0 if self.foot_names.index(foot) < 2 else -1.0

    def leg_joints(self, foot: str) -> list[int]:
        """The indices of the foot's leg joints (base first) in ``joint_names``."""
        return [self.joint_names.index(j) for j in self.legs[foot]]

    def knee_joint(self, foot: str) -> str:
        """The leg's last joint (the knee)."""
        return self.legs[foot][2]

    def joint_frame(self, joint: str) -> str:
        """A uniquely named frame at the joint: its child link's (a URDF link's frame is its joint's)."""
        return self.joint_frames[joint]

    def hip_frame(self, foot: str) -> str:
        """The frame at the leg's second joint (hip flexion): the leg's shoulder."""
        return self.joint_frame(self.legs[foot][1])

    @property
    def nq(self) -> int:
        """Configuration size: the base's 7 (position, quaternion) and the joints."""
        return 7 + len(self.joint_names)

    @property
    def contact_points(self) -> tuple[ContactPoint, ...]:
        """All contact points, feet first."""
        return self.feet + self.prongs

    def contact(self, name: str) -> ContactPoint:
        """Return the contact point called ``name`` or raise ``KeyError`` listing the valid names."""
        for c in self.contact_points:
            if c.name == name:
                return c
        valid = ", ".join(c.name for c in self.contact_points)
        raise KeyError(f"unknown contact point '{name}' (valid: {valid})")

    def camera(self, name: str) -> CameraMount:
        """The camera called ``name`` or ``KeyError`` listing the robot's cameras."""
        for c in self.cameras:
            if c.name == name:
                return c
        valid = ", ".join(c.name for c in self.cameras) or "none"
        raise KeyError(f"unknown camera '{name}' (valid: {valid})")

    def camera_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(R_BC, p_BC): the camera's optical axes and centre in the base frame (from the URDF, at load)."""
        mount = self.camera(name)
        return np.array(mount.R_BC), np.array(mount.p_BC)


_INERTIA_RE = re.compile(r"<inertia\s+([^/]*)/>")
_LINK_RE = re.compile(r'(<link\s+name="([^"]+)"\s*>)(.*?)(</link>)', re.S)


def _inertia_is_valid(inertia: np.ndarray) -> bool:
    """Positive definite and satisfying the triangle inequality (what MuJoCo demands)."""
    ev = np.linalg.eigvalsh(inertia)
    return bool(ev[0] > 0.0 and ev[0] + ev[1] >= ev[2] * (1.0 - 1e-9))


def repair_inertias(urdf: str) -> tuple[str, list[str]]:
    """Replace physically invalid link inertias by an isotropic one with the same trace.

    Links with zero mass are left alone (they are massless frames). The trace is kept
    so the repaired body has the same mean rotational inertia as the file claimed.

    Returns:
        The repaired URDF text and one line per repaired link.
    """
    repairs: list[str] = []

    def fix_link(m: re.Match[str]) -> str:
        head, name, body, tail = m.groups()
        mass_m = re.search(r'<mass\s+value="([^"]+)"', body)
        im = _INERTIA_RE.search(body)
        if mass_m is None or im is None or float(mass_m.group(1)) <= 0.0:
            return m.group(0)
        v = {k: float(x) for k, x in re.findall(r'(\w+)="([^"]+)"', im.group(1))}
        inertia = np.array(
            [
                [v["ixx"], v["ixy"], v["ixz"]],
                [v["ixy"], v["iyy"], v["iyz"]],
                [v["ixz"], v["iyz"], v["izz"]],
            ]
        )
        if _inertia_is_valid(inertia):
            return m.group(0)
        d = max(np.trace(inertia) / 3.0, 1e-6)
        new = f'<inertia ixx="{d:.9g}" ixy="0" ixz="0" iyy="{d:.9g}" iyz="0" izz="{d:.9g}"/>'
        repairs.append(f"link '{name}': invalid inertia replaced by diag({d:.3g})")
        return head + body[: im.start()] + new + body[im.end() :] + tail

    return _LINK_RE.sub(fix_link, urdf), repairs


def _cache_dir() -> Path:
    base = os.environ.get("PRONGHORN_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "pronghorn"
    )
    path = Path(base)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        path = Path(tempfile.gettempdir()) / "pronghorn"
        path.mkdir(parents=True, exist_ok=True)
    return path


_WARNED: set[str] = set()


def _repaired_urdf(source: Path) -> tuple[str, list[str]]:
    """Write the repaired URDF once to the cache and return its path (content-addressed)."""
    relative = str(source).split("/robots/", 1)[-1]  # as example-robot-data names it
    text = Path(source).read_text()
    fixed, repairs = repair_inertias(text)
    digest = hashlib.sha256(fixed.encode()).hexdigest()[:12]
    out = _cache_dir() / f"{Path(relative).stem}-{digest}.urdf"
    if not out.exists():
        tmp = out.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(fixed)
        tmp.replace(out)
    if repairs and relative not in _WARNED:
        _WARNED.add(relative)
        print(
            f"pronghorn: warning: repaired {len(repairs)} invalid inertia(s) in {relative} "
            f"(same file feeds Pinocchio and MuJoCo): " + "; ".join(repairs),
            file=sys.stderr,
        )
    return str(out), repairs


def from_file(path) -> RobotDescription:
    """The description in a robot file (``model.robot_file``), its URDF repaired and cached."""
    from pronghorn.model.robot_file import load_robot_file

    d = load_robot_file(path)
    source = Path(d.pop("urdf_source"))
    urdf, repairs = _repaired_urdf(source)
    d["urdf_source"] = str(source)
    feet, prongs = (
        tuple(ContactPoint(f["name"], f["frame"], f["offset"], f["radius"], kind) for f in d.pop(key))
        for key, kind in (("feet", "foot"), ("prongs", "prong"))
    )
    cameras = tuple(CameraMount(**c) for c in d.pop("cameras"))
    return RobotDescription(
        urdf_path=urdf,
        feet=feet,
        prongs=prongs,
        shank_frames={c.name: c.parent_frame for c in feet},
        cameras=cameras,
        repairs=tuple(repairs),
        **d,
    )


def _shipped() -> dict[str, Path]:
    from pronghorn.model.robot_file import shipped_robots

    return shipped_robots()


ROBOTS = tuple(sorted(_shipped()))  # the shipped descriptions' names (``model/robots/*.yaml``)
# the robot a name-less call loads, and whose tunings the others scale from (``model/robots/default``)
DEFAULT_ROBOT = (Path(__file__).parent / "robots" / "default").read_text().strip()


def load_robot(name: str = DEFAULT_ROBOT) -> RobotDescription:
    """The description of a shipped robot (by name) or of a robot file (a ``.yaml`` path).

    Raises:
        KeyError: unknown robot name (the message lists the shipped ones).
        RobotFileError: a description that cannot be used (file and key named).
    """
    if str(name).endswith((".yaml", ".yml")):
        return from_file(name)
    shipped = _shipped()
    if name not in shipped:
        raise KeyError(f"unknown robot '{name}' (valid: {', '.join(sorted(shipped))}, or a .yaml path)")
    return from_file(shipped[name])
