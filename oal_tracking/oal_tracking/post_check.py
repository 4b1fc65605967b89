"""Are the posts where the arena says? Measured post markers (Motive) against the arena's post centres.

A marker is put on top of each post at its centre (or a post is a rigid body). Motive streams
them as unlabeled markers (or rigid bodies) beside the robot's marker set; each frame's
candidates, in the world frame (`frames.py`), are matched to the nearest arena post, and over a
short session each post gets its median offset and the share of frames it was seen within the
tolerance. `oal doctor --arena NAME` reports the posts missing or misplaced (docs/arenas.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oal_tracking.frames import motive_to_ros
from oal_tracking.natnet.types import MARKER_OCCLUDED, MARKER_UNLABELED, Frame

#: How far a post's marker may be from the arena's centre (m): a quarter of the sparse posts' gap.
DEFAULT_TOLERANCE_M = 0.01
#: A candidate this many tolerances from a post is taken as its (misplaced) marker; farther, not seen.
SEARCH_TOLERANCES = 5.0


def post_candidates(frame: Frame, up_axis: str = "y") -> np.ndarray:
    """(M, 2) world xy of what may mark a post: unlabeled markers (flagged so in the labeled list, or the
    legacy unlabeled list) and tracked rigid bodies."""
    lm = frame.labeled_markers
    flags = lm.params.astype(np.int32)
    pick = ((flags & MARKER_UNLABELED) != 0) & ((flags & MARKER_OCCLUDED) == 0)
    parts = [np.asarray(lm.positions, dtype=float)[pick], np.asarray(frame.unlabeled_markers, dtype=float)]
    parts += [np.asarray(rb.position, dtype=float)[None] for rb in frame.rigid_bodies if rb.tracking_valid]
    motive = np.concatenate([p.reshape(-1, 3) for p in parts])
    return np.asarray(motive_to_ros(motive, up_axis)[:, :2])


@dataclass(frozen=True)
class PostOffset:
    """One arena post over a session: median offset of its marker (m; None: never seen near) and the
    share of frames with it within the tolerance."""

    id: int  # 1-based, as `oal arena show` numbers them
    dx_m: float | None
    dy_m: float | None
    offset_m: float | None
    within_fraction: float


@dataclass
class PostMatch:
    """Per arena post, over the frames seen: offsets of the nearest candidate, frames within tolerance."""

    posts: np.ndarray  # (K, 2) arena centres
    tolerance_m: float
    frames: int = 0

    def __post_init__(self) -> None:
        self.posts = np.asarray(self.posts, dtype=float).reshape(-1, 2)
        self._offsets: list[np.ndarray] = []  # per frame (K, 2), NaN: no candidate within the search

    def add(self, candidates: np.ndarray) -> None:
        """One frame's candidates (M, 2)."""
        k = self.posts.shape[0]
        off = np.full((k, 2), np.nan)
        if candidates.shape[0] and k:
            d = candidates[None, :, :] - self.posts[:, None, :]  # (K, M, 2)
            dist = np.hypot(d[..., 0], d[..., 1])
            j = np.argmin(dist, axis=1)
            near = dist[np.arange(k), j] <= SEARCH_TOLERANCES * self.tolerance_m
            off[near] = d[np.arange(k), j][near]
        self._offsets.append(off)
        self.frames += 1

    def summary(self) -> list[PostOffset]:
        """Every post's offset, in the arena's order."""
        out = []
        offs = np.asarray(self._offsets).reshape(self.frames, self.posts.shape[0], 2)
        for i in range(self.posts.shape[0]):
            o = offs[:, i]
            seen = np.all(np.isfinite(o), axis=1)
            dist = np.hypot(o[seen, 0], o[seen, 1])
            within = float(np.count_nonzero(dist <= self.tolerance_m) / self.frames) if self.frames else 0.0
            if seen.any():
                dx, dy = (float(v) for v in np.median(o[seen], axis=0))
                out.append(PostOffset(i + 1, dx, dy, float(np.hypot(dx, dy)), within))
            else:
                out.append(PostOffset(i + 1, None, None, None, within))
        return out
