"""The robot's map of its targets: marker sightings fused over frames, carried while out of view.

A site's targets each carry an AprilTag (``MarkerSpec``: the tag's id and printed size, and where
the target is on it: e.g. the E-stop button's face beside the tag on the panel). Sightings, in
the base frame with their covariance (``Sighting``: from the camera's ``TagDetector``, or from the
simulated detector under ``perception.simulated``), go into the estimated world frame at the
estimated base pose of their image, and each target's track fuses them (``MarkerMap``):

- the position by its information (inverse covariance), weighted as measured; the track's own
  covariance grows with the distance the base has walked since (odometry drift, ``drift``: a
  fraction of the path), so the estimator carries it while the target is out of view;
- the axis (the tag's normal, into the target) only from sightings whose normal is known (the
  detector flags the planar ambiguity and normals too uncertain to use), weighted by its σ;
- a sighting that disagrees with its track past the χ² gate (3 dof, 99.9 %) is refused and
  counted; ``inconsistent_limit`` refusals in a row drop the track with the reason: sightings that
  keep moving with the range are a wrong focal length or a wrong tag size (one view cannot show
  it, views from other ranges do). The target then stays out of the map, its sightings refused,
  until ``forget`` (someone who knows the target moved, or the camera was fixed, clears it): a
  new track from the same sightings would be as wrong.

A track is usable (``locate``) once ``confirm`` sightings agree, while its last sighting is at
most ``max_age_s`` old; otherwise ``locate`` gives None and ``why(marker)`` the reason. Nothing
here guesses: no sighting, no target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pronghorn.geometry import quat_matrix

__all__ = ["MarkerSpec", "Sighting", "Track", "MarkerMap", "CHI2_3DOF_999"]

CHI2_3DOF_999 = 16.27  # χ²(3) at 99.9 %


@dataclass(frozen=True)
class MarkerSpec:
    """One target's tag (a site's registry entry).

    ``target_T``: the target point in the tag's frame (OpenCV's tag frame: x right and y up as
    printed, z out of the tag) [m]; the target's axis (into it) is the tag's −z.
    """

    tag_id: int
    size_m: float
    target_T: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not (0 <= int(self.tag_id) < 587):  # tag36h11 has 587 codes
            raise ValueError(f"tag id {self.tag_id} is not a tag36h11 code (0-586)")
        if not (0.01 <= self.size_m <= 2.0):
            raise ValueError(f"tag size {self.size_m} m is outside 0.01-2 m")
        if len(self.target_T) != 3 or not np.isfinite(self.target_T).all():
            raise ValueError("target_T must be 3 finite values")


@dataclass(frozen=True)
class Sighting:
    """A target seen once, base frame: its point [m] with covariance, and its axis when known."""

    point_B: np.ndarray
    cov_B: np.ndarray  # 3 × 3 [m²]
    axis_B: np.ndarray | None = None  # unit, into the target; None: not known from this view
    axis_sigma_rad: float = math.inf
    range_m: float = 0.0


# the corner noise alone (the detector's covariance) is optimistic for a small, far tag: its
# corners' errors are biased, not independent (measured on rendered course frames: up to 7 cm at
# 4 m against 1-2 cm from the covariance); a sighting's position is given at least this σ
FLOOR_M, FLOOR_PER_M = 0.003, 0.008


def sighting_of_tag(spec: MarkerSpec, det) -> Sighting:
    """A ``TagDetection`` as its target's ``Sighting`` (the target's offset through the tag's pose).

    The position's covariance is the detector's, propagated through the offset, plus a floor of
    ``FLOOR_M + FLOOR_PER_M · range`` (1σ, each axis).
    """
    offset = det.R_B @ np.asarray(spec.target_T, dtype=float)
    point = det.p_B + offset
    # the offset turns with the tag: ∂point/∂θ = −[offset]×
    x, y, z = offset
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    J = np.hstack([np.eye(3), -skew])
    cov = J @ det.covariance @ J.T + (FLOOR_M + FLOOR_PER_M * det.range_m) ** 2 * np.eye(3)
    axis = det.normal_B if det.normal_known else None
    return Sighting(point, cov, axis, det.normal_sigma_rad if det.normal_known else math.inf, det.range_m)


@dataclass
class Track:
    """One target's fused estimate in the estimated world frame."""

    point_W: np.ndarray
    cov_W: np.ndarray
    base_at_fusion: np.ndarray  # the base's estimated position at the last fusion
    axis_W: np.ndarray | None = None
    axis_weight: float = 0.0
    sightings: int = 1
    refused_in_a_row: int = 0
    ranges: list[float] = field(default_factory=list)
    last_seen: float = 0.0


class MarkerMap:
    """Each target's track, fed with sightings; ``locate`` answers what is known of a target.

    Args:
        specs: The site's targets by name.
        confirm: Agreeing sightings before a track is used.
        max_age_s: A track whose last sighting is older is stale.
        drift: The odometry's drift per metre walked (grows a track's σ while it is carried).
        inconsistent_limit: Refused sightings in a row that drop the track.
    """

    def __init__(
        self,
        specs: dict[str, MarkerSpec],
        confirm: int = 3,
        max_age_s: float = 60.0,
        drift: float = 0.02,
        inconsistent_limit: int = 4,
    ) -> None:
        self.specs = dict(specs)
        self.by_tag = {s.tag_id: name for name, s in self.specs.items()}
        if len(self.by_tag) != len(self.specs):
            raise ValueError("two targets share a tag id")
        self.confirm, self.max_age_s, self.drift = int(confirm), float(max_age_s), float(drift)
        self.inconsistent_limit = int(inconsistent_limit)
        self.tracks: dict[str, Track] = {}
        self.reasons: dict[str, str] = {}  # why a target has no usable track (its last reason)
        self.blocked: set[str] = set()  # dropped as inconsistent: refused until ``forget``
        self.refused = 0  # sightings refused (by the gate, or of a blocked target), all targets
        self.fused = 0

    @property
    def markers(self) -> tuple[str, ...]:
        """The targets' names."""
        return tuple(self.specs)

    def add(self, marker: str, seen: Sighting, q_est: np.ndarray, stamp: float) -> bool:
        """Fuse one sighting made at the estimated base pose ``q_est``; False when refused."""
        if marker not in self.specs:
            raise ValueError(f"unknown marker '{marker}' (known: {', '.join(self.specs) or 'none'})")
        if marker in self.blocked:
            self.refused += 1
            return False
        R = quat_matrix(q_est[3:7])
        base = np.asarray(q_est[0:3], dtype=float)
        p = base + R @ np.asarray(seen.point_B, dtype=float)
        cov = R @ np.asarray(seen.cov_B, dtype=float) @ R.T
        axis = None if seen.axis_B is None else R @ np.asarray(seen.axis_B, dtype=float)
        track = self.tracks.get(marker)
        if track is None:
            self.tracks[marker] = self._new_track(p, cov, base, axis, seen, stamp)
            self.fused += 1
            return True
        walked = float(np.linalg.norm(base - track.base_at_fusion))
        carried = track.cov_W + (self.drift * walked) ** 2 * np.eye(3)
        d = p - track.point_W
        S = carried + cov
        if float(d @ np.linalg.solve(S, d)) > CHI2_3DOF_999:
            self.refused += 1
            track.refused_in_a_row += 1
            if track.refused_in_a_row >= self.inconsistent_limit:
                lo, hi = min(track.ranges), max(track.ranges)
                self.reasons[marker] = (
                    f"marker '{marker}': sightings disagree by {np.linalg.norm(d) * 100:.1f} cm with the "
                    f"track from {lo:.1f}-{hi:.1f} m (now at {seen.range_m:.1f} m): the camera intrinsics "
                    "or the tag size are wrong; track dropped"
                )
                del self.tracks[marker]
                self.blocked.add(marker)
            return False
        info_t, info_s = np.linalg.inv(carried), np.linalg.inv(cov)
        track.cov_W = np.linalg.inv(info_t + info_s)
        track.point_W = track.cov_W @ (info_t @ track.point_W + info_s @ p)
        track.base_at_fusion = base
        if axis is not None:
            w = 1.0 / max(seen.axis_sigma_rad, 1e-3) ** 2
            if track.axis_W is None:
                track.axis_W, track.axis_weight = axis / np.linalg.norm(axis), w
            else:
                mean = track.axis_weight * track.axis_W + w * axis
                track.axis_W, track.axis_weight = mean / np.linalg.norm(mean), track.axis_weight + w
        track.sightings += 1
        track.refused_in_a_row = 0
        track.ranges.append(seen.range_m)
        track.last_seen = stamp
        self.fused += 1
        return True

    def _new_track(self, p, cov, base, axis, seen: Sighting, stamp: float) -> Track:
        unit = None if axis is None else axis / np.linalg.norm(axis)
        w = 0.0 if axis is None else 1.0 / max(seen.axis_sigma_rad, 1e-3) ** 2
        return Track(p, cov, base, unit, w, 1, 0, [seen.range_m], stamp)

    def locate(self, marker: str, now: float, need_axis: bool = True) -> tuple[np.ndarray, np.ndarray] | None:
        """The target's (point, axis) in the estimated world frame; None when not usable (see ``why``)."""
        track = self.tracks.get(marker)
        if track is None:
            return None
        if track.sightings < self.confirm:
            return None
        if now - track.last_seen > self.max_age_s:
            return None
        if need_axis and track.axis_W is None:
            return None
        axis = track.axis_W if track.axis_W is not None else np.full(3, np.nan)
        return track.point_W.copy(), axis.copy()

    def why(self, marker: str, now: float, need_axis: bool = True) -> str:
        """Why ``locate`` gives nothing for the target now (empty when it gives a pose)."""
        track = self.tracks.get(marker)
        if marker in self.blocked or track is None:
            return self.reasons.get(marker, f"marker '{marker}' not seen")
        if track.sightings < self.confirm:
            return f"marker '{marker}' seen {track.sightings} of the {self.confirm} times that confirm it"
        if now - track.last_seen > self.max_age_s:
            return f"marker '{marker}' last seen {now - track.last_seen:.0f} s ago (stale)"
        if need_axis and track.axis_W is None:
            return f"marker '{marker}': its face's direction is not known yet (seen only from afar)"
        return ""

    def forget(self, marker: str) -> None:
        """Drop a target's track and its refusal: the next sightings start afresh.

        For a target that moved (e.g. the box after a push), or a camera recalibrated.
        """
        self.tracks.pop(marker, None)
        self.blocked.discard(marker)
        self.reasons.pop(marker, None)
