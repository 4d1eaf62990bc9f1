"""Robot description files: a quadruped from its URDF and a few lines of YAML (issue 16).

```yaml
name: anymal_c
urdf: example-robot-data:anymal_c_simple_description/urdf/anymal.urdf   # or a path (relative to this file)
base_frame: base
imu_frame: imu_link
feet:                        # four, each at the end of a 3-joint chain from the base
  - {name: LF, frame: LF_FOOT, radius: 0.03, offset: [0, 0, 0.0225]}   # sphere centre in the frame
prongs:                      # optional body-contact points
  - {name: prong_left, frame: base, radius: 0.02, offset: [0.22, 0.09, -0.26]}
q_stand: [...]               # the standing joints, in the model's joint order
cameras:
  - {name: head, frame: ..., width: 640, height: 480, fovy_deg: 40, kind: rgb}
```

Everything else comes from the model, by Pinocchio: the joint order, each foot's leg chain (from
the kinematic tree: it must be three 1-dof joints from the base), the position, velocity and
effort limits, the IMU's place on the base. A key the loader does not know, a missing frame, a
leg that is not a 3-joint chain, a non-positive size, mass or limit are refused at load with one
line naming the file and the key (``RobotFileError``). Shipped descriptions: ``model/robots/``.
"""

from __future__ import annotations

import importlib.metadata
from importlib.resources import files
from pathlib import Path

import numpy as np
import yaml

__all__ = ["RobotFileError", "load_robot_file", "robot_name", "shipped_robots", "TOP_KEYS"]

TOP_KEYS = (
    "name",
    "urdf",
    "base_frame",
    "imu_frame",
    "feet",
    "prongs",
    "standing_height",
    "q_seed",
    "foot_spread",
    "q_stand",
    "effort_limit",
    "velocity_limit",
    "cameras",
)
_REQUIRED = ("name", "urdf", "base_frame", "imu_frame", "feet", "standing_height")
_POINT_KEYS = ("name", "frame", "radius", "offset")
_CAMERA_KEYS = ("name", "frame", "width", "height", "fovy_deg", "kind")
_ERD = "example-robot-data:"


class RobotFileError(ValueError):
    """A robot description that cannot be used (the message names the file and the key)."""


def shipped_robots() -> dict[str, Path]:
    """The descriptions shipped with pronghorn, by name."""
    folder = files("pronghorn").joinpath("model", "robots")
    return {Path(str(p)).stem: Path(str(p)) for p in folder.iterdir() if str(p).endswith(".yaml")}


def _fail(path, key: str, why: str):
    raise RobotFileError(f"{path}: {key}: {why}")


def _keys(path, where: str, d, allowed, required) -> dict:
    if not isinstance(d, dict):
        _fail(path, where, "must be a mapping")
    for k in d:
        if k not in allowed:
            _fail(path, f"{where}.{k}" if where else k, f"unknown key (valid: {', '.join(allowed)})")
    for k in required:
        if k not in d:
            _fail(path, f"{where}.{k}" if where else k, "missing")
    return d


def _vector(path, key: str, value, n: int) -> tuple[float, ...]:
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        _fail(path, key, f"must be {n} numbers")
    if a.shape != (n,) or not np.isfinite(a).all():
        _fail(path, key, f"must be {n} finite numbers")
    return tuple(float(x) for x in a)


def _positive(path, key: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        _fail(path, key, "must be a number")
    if not (np.isfinite(x) and x > 0.0):
        _fail(path, key, f"must be > 0, got {value}")
    return x


def erd_file(relative: str) -> Path:
    """Locate a file shipped by the ``example-robot-data`` wheel."""
    dist = importlib.metadata.distribution("example-robot-data")
    path = Path(str(dist.locate_file(f"cmeel.prefix/share/example-robot-data/robots/{relative}")))
    if not path.exists():
        raise FileNotFoundError(f"example-robot-data does not ship {relative}")
    return path


def _urdf_file(path: Path, value) -> Path:
    if not isinstance(value, str) or not value:
        _fail(path, "urdf", "must be a path or example-robot-data:RELATIVE")
    if value.startswith(_ERD):
        try:
            return erd_file(value[len(_ERD) :])
        except FileNotFoundError as err:
            _fail(path, "urdf", str(err))
    p = Path(value) if Path(value).is_absolute() else path.parent / value
    if not p.exists():
        _fail(path, "urdf", f"no file {p}")
    return p


def robot_name(path) -> str:
    """The ``name`` a robot file gives (RobotFileError when it cannot be read or has none)."""
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise RobotFileError(f"{path}: cannot be read: {str(err).splitlines()[0]}") from None
    if not isinstance(doc, dict) or "name" not in doc:
        _fail(path, "name", "missing")
    return _name(path, doc["name"])


def load_robot_file(path) -> dict:
    """The checked description ``path``: ``RobotDescription``'s keyword arguments, in part.

    Less the URDF's repair (``description.from_file`` does it); ``urdf_source`` is the URDF's file.
    """
    import pinocchio as pin

    from pronghorn.model.stand import leg_length, leg_reach

    path = Path(path)
    doc, urdf, model = _read(path)
    frames = {f.name for f in model.frames}

    def frame(key: str, name) -> str:
        if not isinstance(name, str) or name not in frames:
            _fail(path, key, f"the URDF has no frame '{name}'")
        on_base = model.frames[model.getFrameId(name)].parentJoint == 1  # 1: the free flyer
        if not on_base and key.startswith(("base_frame", "imu_frame", "cameras")):
            _fail(path, key, f"frame '{name}' is not on the base")
        return name

    base = frame("base_frame", doc["base_frame"])
    if not model.frames[model.getFrameId(base)].placement.isIdentity():
        _fail(path, "base_frame", f"frame '{base}' is not at the URDF's root link (the floating base)")
    feet = _points(path, "feet", doc["feet"], frame)
    if len(feet) != 4:
        _fail(path, "feet", f"a quadruped has 4 feet, got {len(feet)}")
    legs = {foot["name"]: _leg_chain(path, f"feet.{foot['name']}", model, foot["frame"]) for foot in feet}
    prongs = _points(path, "prongs", doc.get("prongs", []), frame)
    joint_names = tuple(model.names[2:])
    used = sorted(j for chain in legs.values() for j in chain)
    if used != sorted(joint_names):
        _fail(
            path, "feet", f"the legs' joints {used} are not the model's actuated joints {list(joint_names)}"
        )
    effort, velocity, lo, hi = _limits(path, doc, model)
    _check_bodies(path, model)
    q_stand = _stand(path, doc, model, base, feet, legs)
    feet = _by_role(path, model, base, feet, q_stand)
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))

    def in_base(name: str):  # a frame's placement in the base frame
        return data.oMf[model.getFrameId(base)].actInv(data.oMf[model.getFrameId(name)])

    imu_B = in_base(frame("imu_frame", doc["imu_frame"])).translation
    return dict(
        name=_name(path, doc["name"]),
        urdf_source=urdf,
        joint_names=joint_names,
        feet=feet,
        prongs=prongs,
        legs=legs,
        joint_frames=_joint_frames(path, model, joint_names),
        leg_reach={f["name"]: leg_reach(model, f, legs[f["name"]]) for f in feet},
        q_stand=q_stand,
        standing_height=float(doc["standing_height"]),
        leg_length=leg_length(model, base, feet, legs, q_stand),
        mass=float(sum(model.inertias[i].mass for i in range(1, model.njoints))),
        base_frame=base,
        effort_limit=effort,
        position_limit=(lo, hi),
        velocity_limit=velocity,
        imu_offset=tuple(float(x) for x in imu_B),
        cameras=_cameras(path, doc.get("cameras", []), frame, in_base),
    )


def _read(path: Path):
    """(the file's mapping, its URDF's path, the URDF's Pinocchio model with a free flyer)."""
    import pinocchio as pin

    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise RobotFileError(f"{path}: cannot be read: {str(err).splitlines()[0]}") from None
    _keys(path, "", doc, TOP_KEYS, _REQUIRED)
    urdf = _urdf_file(path, doc["urdf"])
    try:
        model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    except Exception as err:  # Pinocchio's parser: one line of its message
        raise RobotFileError(
            f"{path}: urdf: Pinocchio cannot read {urdf}: {str(err).splitlines()[0]}"
        ) from None
    return doc, urdf, model


def _limits(path, doc: dict, model) -> tuple[np.ndarray, ...]:
    """(effort, velocity, lower, upper): the joints' limits, checked."""
    effort = _limit(path, "effort_limit", doc, model.effortLimit[6:])
    velocity = _limit(path, "velocity_limit", doc, model.velocityLimit[6:])
    lo, hi = np.array(model.lowerPositionLimit[7:]), np.array(model.upperPositionLimit[7:])
    for key, values in (("effort", effort), ("velocity", velocity)):
        if not (np.isfinite(values).all() and (values > 0).all()):
            _fail(path, "urdf", f"a joint has no positive {key} limit ({values.tolist()})")
    if not (np.isfinite(lo).all() and np.isfinite(hi).all() and (lo < hi).all()):
        _fail(path, "urdf", "a joint has no position range")
    return effort, velocity, lo, hi


def _joint_frames(path, model, joints) -> dict[str, str]:
    """Each joint's uniquely named frame at it: its child link's (a URDF link's frame is its joint's).

    A link may share its joint's name (then the name alone matches two frames).
    """
    import pinocchio as pin

    names = [f.name for f in model.frames]
    at: dict[str, str] = {}
    for f in model.frames:
        if (
            f.type == pin.FrameType.BODY
            and f.placement.isIdentity()
            and model.frames[f.parentFrame].type == pin.FrameType.JOINT
            and names.count(f.name) == 1
        ):
            at.setdefault(model.names[f.parentJoint], f.name)
    missing = [j for j in joints if j not in at]
    if missing:
        _fail(path, "urdf", f"no uniquely named link at joint(s) {missing}")
    return {j: at[j] for j in joints}


def _limit(path, key: str, doc: dict, from_urdf) -> np.ndarray:
    """A joint limit: the file's (one number, or one per joint) where given, else the URDF's."""
    n = len(from_urdf)
    if key not in doc:
        return np.array(from_urdf, dtype=float)
    value = doc[key]
    if isinstance(value, (int, float)):
        value = [value] * n
    limit = np.array(_vector(path, key, value, n))
    if (limit <= 0.0).any():
        _fail(path, key, "must be > 0")
    return limit


def _check_bodies(path, model) -> None:
    """Every moving body has a positive mass and a positive-definite inertia."""
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        if not inertia.mass > 0.0:
            _fail(path, "urdf", f"the body on joint '{model.names[i]}' has mass {inertia.mass} (must be > 0)")
        if np.linalg.eigvalsh(inertia.inertia)[0] <= 0.0:
            _fail(path, "urdf", f"the body on joint '{model.names[i]}' has a non-positive inertia")


def _stand(path, doc: dict, model, base: str, feet: list[dict], legs: dict) -> np.ndarray:
    """The standing joints: ``q_stand`` as given (checked), else by inverse kinematics."""
    from pronghorn.model.stand import feet_at, stand_ik

    n = model.nq - 7
    lo, hi = np.array(model.lowerPositionLimit[7:]), np.array(model.upperPositionLimit[7:])
    height = _positive(path, "standing_height", doc["standing_height"])
    if "q_stand" in doc:
        q_stand = np.array(_vector(path, "q_stand", doc["q_stand"], n))
        if ((q_stand < lo) | (q_stand > hi)).any():
            _fail(path, "q_stand", "outside the joints' position limits")
        at = feet_at(model, base, feet, q_stand)
        stands = -float(np.mean([at[f["name"]][2] - f["radius"] for f in feet]))
        if abs(stands - height) > 0.02:
            _fail(path, "q_stand", f"stands the base at {stands:.3f} m, not standing_height {height:.3f} m")
        return q_stand
    seed = np.array(_vector(path, "q_seed", doc["q_seed"], n)) if "q_seed" in doc else 0.5 * (lo + hi)
    spread = _vector(path, "foot_spread", doc.get("foot_spread", (0.0, 0.0)), 2)
    q_stand, residual = stand_ik(model, base, feet, legs, height, seed, spread)
    if residual > 1e-3:
        _fail(
            path,
            "standing_height",
            f"the legs cannot stand the base at {height:.3f} m "
            f"(a foot misses its foothold by {residual * 1e3:.0f} mm)",
        )
    return q_stand


def _by_role(path, model, base: str, feet: list[dict], q_stand: np.ndarray) -> list[dict]:
    """The feet in role order (left fore, left hind, right fore, right hind), from the stand."""
    from pronghorn.model.stand import feet_at

    at = feet_at(model, base, feet, q_stand)
    corner = {}
    for f in feet:
        x, y = at[f["name"]][0:2]
        corner.setdefault((y < 0.0, x < 0.0), []).append(f)  # (right, hind)
    order = [(False, False), (False, True), (True, False), (True, True)]
    if any(len(corner.get(c, [])) != 1 for c in order):
        _fail(path, "feet", "the stand does not put one foot at each corner of the base")
    return [corner[c][0] for c in order]


def _name(path, value) -> str:
    if not isinstance(value, str) or not value.replace("_", "").isalnum():
        _fail(path, "name", f"must be a word (letters, digits, _), got {value!r}")
    return value


def _points(path, key: str, items, frame) -> list[dict]:
    if not isinstance(items, list):
        _fail(path, key, "must be a list")
    out, names = [], set()
    for i, item in enumerate(items):
        where = f"{key}[{i}]"
        _keys(path, where, item, _POINT_KEYS, _POINT_KEYS[:3])
        name = item["name"]
        if not isinstance(name, str) or not name or name in names:
            _fail(path, f"{where}.name", f"must be a unique name, got {name!r}")
        names.add(name)
        out.append(
            dict(
                name=name,
                frame=frame(f"{where}.frame", item["frame"]),
                radius=_positive(path, f"{where}.radius", item["radius"]),
                offset=_vector(path, f"{where}.offset", item.get("offset", (0.0, 0.0, 0.0)), 3),
            )
        )
    return out


def _leg_chain(path, key: str, model, foot_frame: str) -> tuple[str, ...]:
    """The joints from the base to the foot (base first); refused unless three 1-dof joints."""
    j = model.frames[model.getFrameId(foot_frame)].parentJoint
    chain = []
    while j > 1:  # 1: the free flyer
        if model.joints[j].nv != 1:
            _fail(path, key, f"joint '{model.names[j]}' on the leg has {model.joints[j].nv} dof, not 1")
        chain.append(model.names[j])
        j = model.parents[j]
    if j != 1 or len(chain) != 3:
        _fail(
            path, key, f"the foot is on a chain of {len(chain)} joints from the base, not 3 ({chain[::-1]})"
        )
    return tuple(reversed(chain))


def _cameras(path, items, frame, in_base) -> list[dict]:
    """The cameras, with their optical axes (``R_BC``, rows) and centre (``p_BC``) in the base frame."""
    if not isinstance(items, list):
        _fail(path, "cameras", "must be a list")
    out = []
    for i, item in enumerate(items):
        where = f"cameras[{i}]"
        _keys(path, where, item, _CAMERA_KEYS, _CAMERA_KEYS[:5])
        kind = item.get("kind", "rgb")
        if kind not in ("rgb", "thermal"):
            _fail(path, f"{where}.kind", f"must be rgb or thermal, got {kind!r}")
        w, h = (
            int(_positive(path, f"{where}.width", item["width"])),
            int(_positive(path, f"{where}.height", item["height"])),
        )
        fovy = _positive(path, f"{where}.fovy_deg", item["fovy_deg"])
        if fovy >= 170.0:
            _fail(path, f"{where}.fovy_deg", f"must be < 170, got {fovy}")
        at = frame(f"{where}.frame", item["frame"])
        pose = in_base(at)
        out.append(
            dict(
                name=str(item["name"]),
                frame=at,
                width=w,
                height=h,
                fovy_deg=fovy,
                kind=kind,
                R_BC=tuple(tuple(float(x) for x in row) for row in pose.rotation),
                p_BC=tuple(float(x) for x in pose.translation),
            )
        )
    return out
