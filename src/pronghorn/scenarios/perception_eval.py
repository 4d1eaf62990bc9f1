"""The course's perception judged against the truth: every tag the robot found, checked.

``DetectionTruth.record`` keeps the true base pose (and the pushed box's) at each head-camera frame
(the plant's evaluation port); ``metrics`` compares each of the robot's detections
(``Vision.detection_log``: the tag's centre and normal in the base frame) with where that tag
truly was, seen from the true base at that instant:

- ``wrong_detections``: a detection whose id is not one of the course's tags, or whose centre is
  more than 0.1 m + 5 % of its range from its tag (a wrong pose or a wrong id);
- ``marker_error_max_m`` and ``over_target``: the largest centre error, and how many exceed the
  issue's target, 1 cm + 1 % of the range, up to 4 m (``within_4m``: detections up to 4 m;
  ``worst_against_target``: the one with the largest error for its range);
- ``normal_error_max_rad``: the largest normal error of the detections reported with a known
  normal;
- the cost: frames rendered, and the rendering and detection time per frame.
"""

from __future__ import annotations

import numpy as np

from pronghorn.geometry import quat_matrix
from pronghorn.scenarios.course import course_tags

__all__ = ["DetectionTruth"]


class DetectionTruth:
    """The truth at the head camera's frames of one course run."""

    def __init__(self, sim, params) -> None:
        self.sim, self.tags = sim, {t.tag_id: t for t in course_tags(params)}
        self.box = sim.model.body("box").id
        self.at: dict[float, tuple] = {}  # frame stamp → (p, R of the base, p, R of the box)

    def record(self, frame) -> None:
        """Keep the truth when the tick's frame carries a head-camera image."""
        if "head" in frame.images:
            d = self.sim.data
            R = quat_matrix(np.r_[d.qpos[4:7], d.qpos[3]])
            box = (d.xpos[self.box].copy(), d.xmat[self.box].reshape(3, 3).copy())
            self.at[round(frame.images["head"].stamp, 6)] = (d.qpos[0:3].copy(), R, *box)

    def _tag_in_base(self, tag, truth) -> tuple[np.ndarray, np.ndarray]:
        p_B, R_B, p_box, R_box = truth
        centre, R_T = np.asarray(tag.centre, dtype=float), np.asarray(tag.R, dtype=float)
        if tag.body == "box":
            centre, R_T = p_box + R_box @ centre, R_box @ R_T
        return R_B.T @ (centre - p_B), R_B.T @ (-R_T[:, 2])

    def metrics(self, vision, io) -> dict:
        """The detections judged (see the module docstring) and the perception's cost."""
        wrong, errors, over, normals, near = 0, [], 0, [], 0
        worst = (0.0, None)  # the largest error / target, and that detection
        for stamp, tag_id, p, normal, rng in vision.detection_log:
            truth = self.at.get(round(stamp, 6))
            tag = self.tags.get(tag_id)
            if truth is None:
                continue
            if tag is None:
                wrong += 1
                continue
            centre, normal_true = self._tag_in_base(tag, truth)
            err = float(np.linalg.norm(p - centre))
            if err > 0.1 + 0.05 * rng:
                wrong += 1
                continue
            if rng <= 4.0:
                near += 1
                errors.append(err)
                over += err > 0.01 + 0.01 * rng
                if err / (0.01 + 0.01 * rng) > worst[0]:
                    worst = (
                        err / (0.01 + 0.01 * rng),
                        {"tag_id": tag_id, "range_m": round(rng, 3), "error_m": round(err, 4)},
                    )
            if normal is not None:
                normals.append(float(np.degrees(np.arccos(np.clip(normal @ normal_true, -1.0, 1.0)))))
        frames = vision.frames["head"] + vision.frames["thermal"]
        render = getattr(io, "camera_render_s", 0.0)
        stats = vision.stats()
        return {
            "head_frames": vision.frames["head"],
            "thermal_frames": vision.frames["thermal"],
            "detections": len(vision.detection_log),
            "wrong_detections": wrong,
            "within_4m": near,
            "over_target": int(over),
            "marker_error_max_m": round(max(errors), 4) if errors else None,
            "marker_error_median_m": round(float(np.median(errors)), 4) if errors else None,
            "worst_against_target": worst[1],  # the detection nearest (or most past) its target
            "normal_error_max_rad": round(float(np.radians(max(normals))), 4) if normals else None,
            "refused_sightings": stats["refused_sightings"],
            "render_per_frame_s": round(render / frames, 4) if frames else 0.0,
            "detect_per_frame_s": round(stats["detect_ms_per_frame"] / 1e3, 4),
        }
