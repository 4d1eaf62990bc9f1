"""The URDF's link tree as ROS's tf sees it: each link's transform from its parent link.

``/tf`` and ``/tf_static`` (and a recording's tf tree) need the URDF's links and the joint
between each pair, not the controller's reduced model: Foxglove and RViz draw the robot from
``/robot_description`` by looking up every link's frame in tf. The tree is read from the same
URDF the controller uses (``RobotDescription.urdf_path``) with Pinocchio's own parser, so the
transforms are Pinocchio's forward kinematics at the given configuration.

A link rigidly attached to its parent (a fixed joint, e.g. a camera mount) is *static*: its
transform never changes and goes on ``/tf_static`` once; the others move with their joint and
go on ``/tf`` at every published state, with the root link's pose in the world (the estimate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LinkTree", "Transform"]


@dataclass(frozen=True)
class Transform:
    """``child``'s pose in ``parent``: translation [m] and unit quaternion (x, y, z, w)."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


def _transform(parent: str, child: str, placement) -> Transform:
    import pinocchio as pin

    x, y, z, qx, qy, qz, qw = pin.SE3ToXYZQUAT(placement).tolist()  # quaternion (x, y, z, w)
    return Transform(parent, child, (x, y, z), (qx, qy, qz, qw))


class LinkTree:
    """The links of ``robot``'s URDF, their parents and their transforms at a configuration.

    Args:
        robot: A ``RobotDescription`` (its ``urdf_path`` and ``joint_names``).
        world: The frame the root link's pose is given in.
    """

    def __init__(self, robot, world: str = "world") -> None:
        import pinocchio as pin

        self.world = world
        with open(robot.urdf_path) as f:
            self.urdf = f.read()  # the text (``/robot_description``)
        self.model = model = pin.buildModelFromXML(self.urdf, pin.JointModelFreeFlyer())
        self.data = model.createData()
        bodies = [i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY]
        self._parent: dict[int, int | None] = {}
        for i in bodies:
            j = model.frames[i].parentFrame
            while j != 0 and model.frames[j].type != pin.FrameType.BODY:
                j = model.frames[j].parentFrame
            self._parent[i] = j if j != 0 else None
        roots = [i for i in bodies if self._parent[i] is None]
        if len(roots) != 1:
            raise ValueError(f"the URDF has {len(roots)} root links, expected one")
        self._root = roots[0]
        self.root = model.frames[self._root].name
        self.links = [model.frames[i].name for i in bodies]
        # fixed to its parent: no joint between them (both move with the same joint)
        joint_of = {i: model.frames[i].parentJoint for i in bodies}
        self._static = [i for i in bodies if i != self._root and joint_of[i] == joint_of[self._parent[i]]]
        self._moving = [i for i in bodies if i != self._root and i not in self._static]
        # a moving link i in its parent p: (P_M_p)⁻¹ · liMi[J](q) · J_M_i, J its joint, P J's parent
        # joint (p is fixed to P): two constants about the joint's own motion, so a tick costs
        # one forward kinematics pass, not the placements of every frame
        frames = model.frames
        self._moving_terms = [
            (frames[self._parent[i]].placement.inverse(), frames[i].parentJoint, frames[i].placement)
            for i in self._moving
        ]
        for i in self._moving:
            if model.parents[frames[i].parentJoint] != frames[self._parent[i]].parentJoint:
                raise ValueError(f"link {frames[i].name} is not one joint from its parent link")
        self._moving_names = [(frames[self._parent[i]].name, frames[i].name) for i in self._moving]
        self._root_in_joint = frames[self._root].placement
        # the node's joint order (RobotDescription.joint_names) to Pinocchio's q indices
        names = list(robot.joint_names)
        missing = [n for n in names if not model.existJointName(n)]
        if missing:
            raise ValueError(f"joints {missing} are not in {robot.urdf_path}")
        self._q_index = np.array([model.joints[model.getJointId(n)].idx_q for n in names])
        self._n_joints = len(names)
        self._q = pin.neutral(model)

    def parent(self, link: str) -> str:
        """The parent link of ``link`` (the world frame for the root)."""
        i = self.model.getFrameId(link, _body())
        p = self._parent[i]
        return self.world if p is None else self.model.frames[p].name

    def _configuration(self, base_q: np.ndarray, q_joints: np.ndarray) -> np.ndarray:
        base_q = np.asarray(base_q, dtype=float)
        q_joints = np.asarray(q_joints, dtype=float)
        if base_q.shape != (7,) or q_joints.shape != (self._n_joints,):
            raise ValueError(
                f"expected a base pose (7,) and {self._n_joints} joint positions, "
                f"got {base_q.shape} and {q_joints.shape}"
            )
        if not (np.all(np.isfinite(base_q)) and np.all(np.isfinite(q_joints))):
            raise ValueError("the configuration has non-finite entries")
        q = self._q
        q[0:7] = base_q
        q[self._q_index] = q_joints
        return q

    def _placements(self, base_q: np.ndarray, q_joints: np.ndarray):
        import pinocchio as pin

        pin.framesForwardKinematics(self.model, self.data, self._configuration(base_q, q_joints))
        return self.data.oMf

    def static_transforms(self) -> list[Transform]:
        """The links fixed to their parent (``/tf_static``): the same at any configuration."""
        omf = self._placements(np.array([0, 0, 0, 0, 0, 0, 1.0]), np.zeros(self._n_joints))
        return [self._relative(omf, i) for i in self._static]

    def transforms(self, base_q: np.ndarray, q_joints: np.ndarray) -> list[Transform]:
        """The root in the world and every moving link in its parent (``/tf``).

        Args:
            base_q: The root link's pose in the world: position and quaternion (x, y, z, w).
            q_joints: Joint positions in ``robot.joint_names`` order [rad].
        """
        import pinocchio as pin

        q = self._configuration(base_q, q_joints)
        pin.forwardKinematics(self.model, self.data, q)
        out = [_transform(self.world, self.root, self.data.oMi[1] * self._root_in_joint)]
        limi = self.data.liMi
        for (parent, child), (left, joint, right) in zip(self._moving_names, self._moving_terms, strict=True):
            out.append(_transform(parent, child, left * limi[joint] * right))
        return out

    def world_poses(self, base_q: np.ndarray, q_joints: np.ndarray) -> dict[str, np.ndarray]:
        """Every link's pose in the world (4 × 4), straight from forward kinematics (for checks)."""
        omf = self._placements(base_q, q_joints)
        return {self.model.frames[i].name: omf[i].homogeneous.copy() for i in self._parent}

    def _relative(self, omf, i: int) -> Transform:
        p = self._parent[i]
        return _transform(self.model.frames[p].name, self.model.frames[i].name, omf[p].actInv(omf[i]))


def _body():
    import pinocchio as pin

    return pin.FrameType.BODY
