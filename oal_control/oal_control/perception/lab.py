"""Lab (exteroceptive) perception: a measured post map and the mocap midline -> clearances and contacts.

The body is the robot's planar chain fitted to the eight midline markers (oal_tracking.midline.fit_chain:
joint angles and pose, least squares); its links are capsules of the robot's half width, the posts
circles of the map's radius, and the clearance of every post to every link is their surface-to-surface
distance (oal_description.chain.capsule_post_gaps, the simulator's contact geometry). A post touches a
link when that clearance is under ``contact_margin_m`` (the mocap and post-map error, docs/perception.md).
Mocap dropouts: a frame without a usable midline keeps the last percept for ``stale_s``, then the percept
is ``valid=False`` with no contacts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from oal_control.perception.types import Percept, SensedContact
from oal_description.arena import Arena, ArenaConfigError, load_arena
from oal_description.chain import Chain, capsule_post_gaps, link_segments
from oal_description.robot import Robot
from oal_tracking.midline import MidlineError, fit_chain

#: Contact margin on the surface-to-surface clearance (m). A well-tracked OptiTrack marker has a
#: sub-millimetre residual (OptiTrack, "Quick Start Guide: Precision Capture"); the post map is measured
#: with the same system (< 1 mm) and the rigid-chain fit adds its residual: 3 mm covers the three.
CONTACT_MARGIN_M = 0.003
#: A dropout shorter than this keeps the last percept (12 frames at Motive's 120 Hz).
STALE_S = 0.1
#: Posts ahead: centres ahead of the tail tip and within this distance of the body frame (BL).
AHEAD_RANGE_BL = 1.5


class PostMapError(ValueError):
    """A post map that is missing, does not parse, or has unknown keys; the message says which and why."""


class LabPerceptionError(ValueError):
    """Bad input to lab perception (midline shape, time); the message says what is allowed."""


def load_post_map(path: str | Path, robot: Robot | None = None) -> Arena:
    """A lab's post map: an arena file (docs/arenas.md) with the posts measured in the mocap world frame."""
    p = Path(path)
    if not p.is_file():
        raise PostMapError(f"post map {str(path)!r}: no such file (a lab writes its measured posts in the "
                           f"arena file format, docs/arenas.md)")
    try:
        arena = load_arena(p, robot=robot)
    except ArenaConfigError as exc:
        raise PostMapError(f"post map: {exc}") from None
    if arena.n_walls:
        raise PostMapError(f"post map {p}: has {arena.n_walls} walls; a post map holds posts only")
    return arena


@dataclass(frozen=True)
class LabSettings:
    """Thresholds of lab perception (SI)."""

    contact_margin_m: float = CONTACT_MARGIN_M
    stale_s: float = STALE_S
    ahead_range_bl: float = AHEAD_RANGE_BL

    def __post_init__(self) -> None:
        for name in ("contact_margin_m", "stale_s", "ahead_range_bl"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise LabPerceptionError(f"lab settings: {name} must be a finite number >= 0, got {v!r}")


@dataclass
class _Last:
    t: float
    percept: Percept


class LabPerception:
    """``update(t, midline_xy, valid) -> Percept`` from the mocap midline and a post map (or none)."""

    def __init__(self, robot: Robot, post_map: Arena | None, settings: LabSettings | None = None) -> None:
        self.robot = robot
        self.post_map = post_map
        self.settings = settings or LabSettings()
        self.chain = Chain.from_robot(robot)
        self.half_width = 0.5 * robot.width_m
        self.marker_s = np.asarray(robot.marker_s_m, dtype=float)
        self._initial: np.ndarray | None = None
        self._last: _Last | None = None
        self._first_seen: dict[tuple[int, int], float] = {}
        self.pose: np.ndarray | None = None  # the last fitted body frame pose (x, y, heading), com-mean
        self.shape: np.ndarray | None = None  # the last fitted yaw joint angles (rad)

    @property
    def n_links(self) -> int:
        return int(self.chain.n_links)

    def _invalid(self, t: float) -> Percept:
        n = self.post_map.n_posts if self.post_map is not None else 0
        clearance = np.full((n, self.n_links), np.nan) if self.post_map is not None else None
        return Percept(t=t, contacts=(), posts_ahead=np.zeros((0, 2)), clearance=clearance, valid=False,
                       source="lab")

    def update(self, t: float, midline_xy: np.ndarray, valid: bool) -> Percept:
        """The percept at time t (s) of the midline markers (8, 2) m in the world frame, head to tail."""
        if not math.isfinite(t):
            raise LabPerceptionError(f"lab perception: time must be finite, got {t!r}")
        xy = np.asarray(midline_xy, dtype=float)
        n_markers = self.marker_s.size
        if xy.shape != (n_markers, 2):
            raise LabPerceptionError(f"lab perception: midline must be ({n_markers}, 2) m (markers head to "
                                     f"tail), got shape {xy.shape}")
        fit = None
        if valid:
            ok = np.all(np.isfinite(xy), axis=1)
            xyz = np.concatenate([np.where(ok[:, None], xy, 0.0), np.zeros((n_markers, 1))], axis=1)
            try:
                fit = fit_chain(xyz, self.marker_s, self.chain, valid=ok, initial=self._initial)
            except MidlineError:
                fit = None
        if fit is None:
            last = self._last
            if last is not None and t - last.t <= self.settings.stale_s:
                return replace(last.percept, t=t)
            self._first_seen = {}
            return self._invalid(t)
        self._initial = fit.joint_angles
        self.pose, self.shape = fit.pose, fit.joint_angles
        percept = self._percept(t, fit.joint_angles, fit.pose)
        self._last = _Last(t, percept)
        return percept

    def percept_of(self, t: float, r: np.ndarray, pose: np.ndarray) -> Percept:
        """The percept of a known body (yaw angles r, com-mean world pose), without a marker fit."""
        return self._percept(t, np.asarray(r, dtype=float), np.asarray(pose, dtype=float))

    def _percept(self, t: float, r: np.ndarray, pose: np.ndarray) -> Percept:
        pm = self.post_map
        if pm is None or pm.n_posts == 0:
            clearance = None if pm is None else np.zeros((0, self.n_links))
            return Percept(t=t, contacts=(), posts_ahead=np.zeros((0, 2)), clearance=clearance, valid=True,
                           source="lab")
        a, b = link_segments(self.chain, r, frame="com-mean", g=pose)
        tpar, _, gap = capsule_post_gaps(a, b, self.half_width, pm.posts, pm.post_radius_m)  # (L, K)
        touching = gap < self.settings.contact_margin_m
        touching[:-1] &= tpar[:-1] < 1.0 - 1e-12  # a post at a joint: the tail-side link's (as oal_sim)
        links, posts = np.nonzero(touching)
        axis = a - b  # each link's axis, toward the head
        seen: dict[tuple[int, int], float] = {}
        contacts = []
        for k, i in zip(links.tolist(), posts.tolist(), strict=True):
            rel = pm.posts[i] - 0.5 * (a[k] + b[k])
            side = 1 if axis[k, 0] * rel[1] - axis[k, 1] * rel[0] >= 0.0 else -1
            t0 = self._first_seen.get((k, i), t)
            seen[(k, i)] = t0
            contacts.append(SensedContact(link=k, side=side, post=i, t=t0))
        self._first_seen = seen
        contacts.sort(key=lambda c: (c.link, c.post if c.post is not None else -1))
        return Percept(t=t, contacts=tuple(contacts), posts_ahead=self._ahead(pose, r),
                       clearance=gap.T.copy(), valid=True, source="lab")

    def _ahead(self, pose: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Post centres in the body frame (x forward, y left), ahead of the tail tip, nearest first."""
        assert self.post_map is not None
        c, s = math.cos(pose[2]), math.sin(pose[2])
        d = self.post_map.posts - pose[:2]
        body = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
        _, tail = link_segments(self.chain, r, frame="com-mean")
        tail_x = float(tail[-1, 0])
        dist = np.hypot(body[:, 0], body[:, 1])
        keep = (body[:, 0] > tail_x) & (dist <= self.settings.ahead_range_bl * self.robot.body_length_m)
        order = np.argsort(dist[keep], kind="stable")
        out: np.ndarray = body[keep][order]
        return out
