"""What a viewer shows of a trial: the URDF's root ``link_0`` placed on the measured markers, and the
posts, midline and contacts (plain numpy; the ROS messages are built in :mod:`oal_tracking.scene_msgs`).

``link_0`` is the URDF's root frame, the chain's "head" frame (the midpoint of the head link,
x toward the head tip; oal_description/urdf.py). Its world pose is the rigid 2-D fit (Kabsch) of
the robot's marker places, in the shape of the measured joint angles, to the valid mocap markers
on the two head links (before the second yaw joint): exact with the shape right, and only the
first joint angles matter, so joint_states lagging the mocap barely move it (every valid marker
is used when fewer than two of those are seen). Contacts are the analysis's own test
(`trials/metrics.contact_track`) on one frame. Design notes: docs/recording.md ("Viewing a trial").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from oal_description.arena import Arena
from oal_description.chain import Chain, frame_pose
from oal_description.robot import Robot
from oal_tracking.midline import markers_on_chain
from oal_tracking.trials.metrics import MidlineSeries, contact_track


class SceneError(ValueError):
    """Markers or joint angles that cannot place the robot (too few, wrong count)."""


def rigid_fit_2d(model: np.ndarray, measured: np.ndarray) -> tuple[float, float, float]:
    """(x, y, angle) of the rigid motion taking model points (K, 2) onto measured (K, 2), least squares."""
    if model.shape != measured.shape or model.shape[0] < 2:
        raise SceneError(f"a rigid fit needs >= 2 matching points, got {model.shape} and {measured.shape}")
    pc, qc = model.mean(axis=0), measured.mean(axis=0)
    p, q = model - pc, measured - qc
    angle = math.atan2(float(np.sum(p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0])), float(np.sum(p * q)))
    c, s = math.cos(angle), math.sin(angle)
    t = qc - np.array([c * pc[0] - s * pc[1], s * pc[0] + c * pc[1]])
    return float(t[0]), float(t[1]), angle


@dataclass(frozen=True)
class SceneModel:
    """The robot's chain and marker places, and the arena's posts (empty without an arena)."""

    chain: Chain
    marker_s_m: np.ndarray  # (N,) arc length of each marker from the head tip
    body_length_m: float
    half_width_m: float
    head_joint_s_m: float
    posts: np.ndarray  # (K, 2)
    post_radius_m: float

    @classmethod
    def from_robot(cls, robot: Robot, arena: Arena | None = None) -> SceneModel:
        return cls(
            chain=Chain.from_robot(robot),
            marker_s_m=np.asarray(robot.marker_s_m, dtype=float),
            body_length_m=robot.body_length_m,
            half_width_m=0.5 * robot.width_m,
            head_joint_s_m=robot.yaw_joints[0].s_m,
            posts=np.zeros((0, 2)) if arena is None else np.asarray(arena.posts, dtype=float).reshape(-1, 2),
            post_radius_m=0.0 if arena is None else float(arena.post_radius_m),
        )

    def link0_pose(self, markers_xy: np.ndarray, valid: np.ndarray,
                   yaw_angles: np.ndarray) -> tuple[float, float, float]:
        """World pose (x, y, yaw) of ``link_0`` from the markers (N, 2) and the yaw joint angles (rad)."""
        r = np.asarray(yaw_angles, dtype=float)
        if r.shape != (self.chain.n_joints,):
            raise SceneError(f"need {self.chain.n_joints} yaw joint angles, got {r.shape}")
        ok = np.asarray(valid, dtype=bool) & np.all(np.isfinite(markers_xy), axis=1)
        if ok.sum() < 2:
            raise SceneError(f"placing link_0 needs >= 2 valid markers, got {int(ok.sum())}")
        head = ok & (self.marker_s_m < float(np.sum(self.chain.link_lengths[:2])))
        ok = head if head.sum() >= 2 else ok
        model = markers_on_chain(self.chain, r, np.zeros(3), self.marker_s_m)  # in the com-mean frame
        x, y, a = rigid_fit_2d(model[ok], np.asarray(markers_xy, dtype=float)[ok])
        hx, hy, ha = (float(v) for v in frame_pose(self.chain, r, "head", relative_to="com-mean"))
        c, s = math.cos(a), math.sin(a)
        return x + c * hx - s * hy, y + s * hx + c * hy, math.atan2(math.sin(a + ha), math.cos(a + ha))

    def contact_points(self, markers_xy: np.ndarray, valid: np.ndarray,
                       tol_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(post indices in contact, (C, 2) contact points on their surfaces) for one midline frame."""
        if not self.posts.shape[0]:
            return np.zeros(0, dtype=int), np.zeros((0, 2))
        pts = np.where(np.asarray(valid, dtype=bool)[:, None], np.asarray(markers_xy, dtype=float), np.nan)
        ml = MidlineSeries(np.zeros(1), pts[None], self.marker_s_m)
        kw = {} if tol_m is None else {"tol_m": tol_m}
        track = contact_track(ml, self.posts, self.post_radius_m, self.body_length_m, self.half_width_m,
                              self.head_joint_s_m, **kw)
        idx = np.flatnonzero(track.in_contact[0])
        return idx, self.posts[idx] + self.post_radius_m * track.normal[0, idx]
