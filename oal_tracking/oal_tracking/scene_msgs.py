"""The scene as ROS messages: TF ``world -> link_0`` and ``scene/markers`` (visualization_msgs/MarkerArray).

``/tf`` (tf2_msgs/TFMessage) is what RViz and Foxglove take for transforms. The ROS 2 Jazzy wheels
on PyPI carry no tf2_msgs, so the TF message is serialised here with the `rosbags` Jazzy typestore
(CDR, the bytes a tf2 publisher sends) for the bag, and published live only where rclpy has
tf2_msgs (a system ROS 2, as on the robot). MarkerArray is rclpy's own type, published and recorded.
"""

from __future__ import annotations

import importlib
import math
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from oal_tracking.trials.bagio import typestore

TF_TOPIC = "/tf"
TF_TYPE = "tf2_msgs/msg/TFMessage"
MARKERS_TOPIC = "/scene/markers"
MARKERS_TYPE = "visualization_msgs/msg/MarkerArray"
WORLD_FRAME = "world"
ROOT_LINK = "link_0"
POST_HEIGHT_M = 0.1  # drawn height of a post (the model is planar)
#: How long a viewer keeps the moving markers when no newer array comes (s): a stopped stream fades.
LIFETIME_S = 0.5


def live_tf_class() -> Any | None:
    """rclpy's tf2_msgs/msg/TFMessage where it is installed (system ROS 2), else None (the PyPI wheels)."""
    try:
        return importlib.import_module("tf2_msgs.msg").TFMessage
    except ImportError:
        return None


def _stamp(t_ns: int) -> tuple[int, int]:
    return int(t_ns // 1_000_000_000), int(t_ns % 1_000_000_000)


def tf_cdr(t_ns: int, pose: tuple[float, float, float], parent: str = WORLD_FRAME,
           child: str = ROOT_LINK) -> bytes:
    """The CDR bytes of a TFMessage holding one planar transform parent -> child (x, y, yaw)."""
    store = typestore()
    T = store.types
    sec, nsec = _stamp(t_ns)
    x, y, yaw = pose
    transform = T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                        frame_id=parent),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=0.0),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                       w=math.cos(yaw / 2)),
        ),
    )
    return bytes(store.serialize_cdr(T[TF_TYPE](transforms=[transform]), TF_TYPE))


def live_tf(cls: Any, t_ns: int, pose: tuple[float, float, float]) -> Any:
    """The same transform as an rclpy TFMessage (``cls`` from :func:`live_tf_class`)."""
    from geometry_msgs.msg import TransformStamped

    ts = TransformStamped()
    ts.header.stamp = Time(sec=_stamp(t_ns)[0], nanosec=_stamp(t_ns)[1])
    ts.header.frame_id = WORLD_FRAME
    ts.child_frame_id = ROOT_LINK
    x, y, yaw = pose
    ts.transform.translation.x, ts.transform.translation.y = float(x), float(y)
    ts.transform.rotation.z, ts.transform.rotation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return cls(transforms=[ts])


def _marker(ns: int | str, ident: int, kind: int, stamp: Time, rgba: tuple[float, float, float, float],
            scale: tuple[float, float, float], lifetime_s: float) -> Marker:
    m = Marker()
    m.header.frame_id = WORLD_FRAME
    m.header.stamp = stamp
    m.ns, m.id, m.type, m.action = str(ns), ident, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x, m.scale.y, m.scale.z = scale
    m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    sec = int(lifetime_s)
    m.lifetime = Duration(sec=sec, nanosec=int(round((lifetime_s - sec) * 1e9)))
    return m


def _points(xy: np.ndarray, z: float) -> list[Point]:
    return [Point(x=float(a), y=float(b), z=z) for a, b in np.asarray(xy, dtype=float).reshape(-1, 2)]


def post_markers(t_ns: int, posts: np.ndarray, post_radius_m: float) -> MarkerArray:
    """The posts as cylinders of the arena's radius (kept by a viewer: no lifetime)."""
    stamp = Time(sec=_stamp(t_ns)[0], nanosec=_stamp(t_ns)[1])
    out = MarkerArray()
    for k, (px, py) in enumerate(np.asarray(posts, dtype=float).reshape(-1, 2)):
        d = 2.0 * post_radius_m
        m = _marker("posts", k, Marker.CYLINDER, stamp, (0.55, 0.55, 0.55, 1.0), (d, d, POST_HEIGHT_M), 0.0)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = float(px), float(py), POST_HEIGHT_M / 2
        out.markers.append(m)
    return out


def restamp(arr: MarkerArray, t_ns: int) -> MarkerArray:
    """The same markers with a new stamp (the posts are built once, sent again now and then)."""
    stamp = Time(sec=_stamp(t_ns)[0], nanosec=_stamp(t_ns)[1])
    for m in arr.markers:
        m.header.stamp = stamp
    return arr


def body_markers(t_ns: int, midline: np.ndarray, valid: np.ndarray, contacts: np.ndarray,
                 marker_height_m: float = 0.03) -> MarkerArray:
    """The measured midline (line through the valid markers, spheres at them) and the contact points
    (spheres on the post surfaces), in the world frame, each kept LIFETIME_S."""
    stamp = Time(sec=_stamp(t_ns)[0], nanosec=_stamp(t_ns)[1])
    ok = np.asarray(valid, dtype=bool) & np.all(np.isfinite(midline), axis=1)
    xy = np.asarray(midline, dtype=float)[ok, :2]
    line = _marker("midline", 0, Marker.LINE_STRIP, stamp, (0.12, 0.37, 0.75, 1.0), (0.01, 0.0, 0.0),
                   LIFETIME_S)
    line.points = _points(xy, marker_height_m)
    dots = _marker("mocap_markers", 0, Marker.SPHERE_LIST, stamp, (1.0, 1.0, 1.0, 1.0), (0.02, 0.02, 0.02),
                   LIFETIME_S)
    dots.points = _points(xy, marker_height_m)
    hits = _marker("contacts", 0, Marker.SPHERE_LIST, stamp, (0.85, 0.1, 0.1, 1.0), (0.03, 0.03, 0.03),
                   LIFETIME_S)
    hits.points = _points(contacts, marker_height_m)
    return MarkerArray(markers=[line, dots, hits])
