"""A check shared by the recording tests: every URDF link reaches ``world`` through a tf tree."""

from __future__ import annotations


def assert_links_reach_world(links, static, transforms) -> None:
    """Each of ``links`` walks up to ``world`` through ``static``'s and ``transforms``' parents."""
    parent = {t.child_frame_id: t.header.frame_id for t in [*static.transforms, *transforms]}
    for link in links:
        hops = 0
        while link != "world" and hops <= len(parent):
            link, hops = parent[link], hops + 1
        assert link == "world"
