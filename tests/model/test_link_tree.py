"""LinkTree: the URDF's tf tree (``/tf`` and ``/tf_static``) against Pinocchio's forward kinematics."""

import numpy as np
import pytest

from pronghorn.model.link_tree import LinkTree

BASE = np.array([0.3, -0.2, 0.5, 0.0, 0.0, np.sin(0.2), np.cos(0.2)])


@pytest.fixture(scope="module")
def tree(robot):
    return LinkTree(robot)


def _matrix(tr):
    x, y, z, w = tr.rotation
    out = np.eye(4)
    out[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    out[:3, 3] = tr.translation
    return out


def test_the_transforms_compose_to_every_links_world_pose(tree, robot):
    q_j = np.asarray(robot.q_stand, dtype=float) + 0.1
    edges = {t.child: t for t in tree.static_transforms() + tree.transforms(BASE, q_j)}
    assert set(edges) == set(tree.links)  # every link once: the root from the world
    world = {tree.world: np.eye(4)}

    def pose(link):
        if link not in world:
            world[link] = pose(edges[link].parent) @ _matrix(edges[link])
        return world[link]

    for link, fk in tree.world_poses(BASE, q_j).items():
        np.testing.assert_allclose(pose(link), fk, atol=1e-9, err_msg=link)
    # the static links do not move with the joints
    again = {t.child: t for t in tree.static_transforms()}
    for child, t in again.items():
        assert t == edges[child]
    # the moving links: the root (from the world) and one child link per joint
    moving = {t.child for t in tree.transforms(BASE, q_j)}
    assert len(moving) == 1 + len(robot.joint_names)


def test_bad_configurations_are_refused(tree, robot):
    n = len(robot.joint_names)
    with pytest.raises(ValueError, match="joint positions"):
        tree.transforms(BASE, np.zeros(n - 1))
    with pytest.raises(ValueError, match="non-finite"):
        tree.transforms(BASE, np.full(n, np.nan))
