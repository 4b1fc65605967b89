"""The recorder's view of the trial: from the midline and joint_states it receives, TF and scene markers.

The recorder knows the trial's arena (the exact layout it writes into the sidecar), so it is the
one place where posts, the measured midline and the contacts meet; it publishes them live and
writes them into the bag beside the raw topics (docs/recording.md, "Viewing a trial"). No rclpy
here: messages arrive as CDR bytes and are decoded with the `rosbags` typestore.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any

import numpy as np
from rosbags.serde import SerdeError

from oal_tracking.midline_cloud import MidlineCloudError, unpack_midline
from oal_tracking.scene import SceneError, SceneModel
from oal_tracking.scene_msgs import body_markers, post_markers, restamp, tf_cdr
from oal_tracking.trials.bagio import typestore


@dataclass(frozen=True)
class SceneFrame:
    """One view: its stamp (the midline's), link_0's world pose (None: not placeable) and the messages."""

    t_ns: int
    link0: tuple[float, float, float] | None
    tf: bytes | None  # TFMessage CDR
    markers: list[Any]  # visualization_msgs/MarkerArray: the body's, and the posts' when due
    contacts: int


class SceneTap:
    """Turns received midline/joint_states bytes into scene frames at most ``rate_hz`` times a second.

    The posts do not move: their markers are built once and sent with the first frame and then
    every ``posts_period_s`` (a viewer that joins late, or a bag opened in the middle, gets them).
    """

    def __init__(self, model: SceneModel, yaw_joint_names: list[str], rate_hz: float,
                 posts_period_s: float = 1.0) -> None:
        if not rate_hz > 0:
            raise ValueError(f"scene rate must be > 0 Hz, got {rate_hz}")
        self.model = model
        self.yaw_names = list(yaw_joint_names)
        self.period_ns = int(1e9 / rate_hz)
        self.yaw = np.zeros(len(self.yaw_names))  # straight until joint_states say otherwise
        self.joint_states_seen = False
        self._next_ns = -1
        self._posts = post_markers(0, model.posts, model.post_radius_m) if model.posts.shape[0] else None
        self.posts_period_ns = int(posts_period_s * 1e9)
        self._next_posts_ns = -1
        self.frames = 0
        self.unplaced = 0  # frames whose link_0 could not be placed (too few valid markers)
        self.undecodable = 0  # messages skipped: their bytes do not decode

    def joint_states(self, data: bytes) -> None:
        """Keep the latest measured yaw joint angles (joints missing or NaN keep their last value)."""
        try:
            msg = typestore().deserialize_cdr(data, "sensor_msgs/msg/JointState")
        except SerdeError:
            self.undecodable += 1
            return
        pos = dict(zip(list(msg.name), np.asarray(msg.position, dtype=float).tolist(), strict=False))
        for k, name in enumerate(self.yaw_names):
            v = pos.get(name)
            if v is not None and np.isfinite(v):
                self.yaw[k] = v
                self.joint_states_seen = True

    def midline(self, data: bytes) -> SceneFrame | None:
        """A scene frame for this midline message when one is due (None otherwise, or undecodable)."""
        if len(data) < 12:
            return None
        # header.stamp leads the message: read it from the CDR bytes (4-byte encapsulation header,
        # then int32 sec, uint32 nanosec; byte 1 says little endian), decode only a frame that is due
        sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
        t_ns = sec * 1_000_000_000 + nsec
        if t_ns < self._next_ns:
            return None
        # on a grid of periods, so that a 120 FPS stream gives 20 frames a second, not every 7th
        behind = self._next_ns < 0 or t_ns - self._next_ns >= self.period_ns
        self._next_ns = t_ns + self.period_ns if behind else self._next_ns + self.period_ns
        try:
            ml = unpack_midline(typestore().deserialize_cdr(data, "sensor_msgs/msg/PointCloud2"))
        except (SerdeError, MidlineCloudError):
            self.undecodable += 1
            return None
        xy = ml.positions[:, :2]
        try:
            pose: tuple[float, float, float] | None = self.model.link0_pose(xy, ml.valid, self.yaw)
        except SceneError:
            pose = None
            self.unplaced += 1
        _, contacts = self.model.contact_points(xy, ml.valid)
        self.frames += 1
        markers = [body_markers(t_ns, ml.positions, ml.valid, contacts)]
        if self._posts is not None and t_ns >= self._next_posts_ns:
            self._next_posts_ns = t_ns + self.posts_period_ns
            markers.append(restamp(self._posts, t_ns))
        return SceneFrame(t_ns=t_ns, link0=pose, tf=None if pose is None else tf_cdr(t_ns, pose),
                          markers=markers, contacts=len(contacts))
