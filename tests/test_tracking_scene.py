"""The scene a viewer shows: link_0 placed on the markers, checked through the URDF (yourdfpy); contacts;
the TF message's bytes read back by the `mcap` ROS 2 decoder's own CDR reader."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yourdfpy

from oal_description.arena import parse_arena
from oal_description.robot import load_robot
from oal_description.urdf import robot_urdf
from oal_driver.bus import enforced_limits_rad
from oal_tracking.scene import SceneError, SceneModel, rigid_fit_2d
from oal_tracking.scene_msgs import body_markers, post_markers, restamp, tf_cdr


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def urdf(robot, tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "robot.urdf"
    path.write_text(robot_urdf(robot, enforced_limits_rad(robot)))
    return yourdfpy.URDF.load(str(path), load_meshes=False)


def _urdf_markers(robot, urdf, yaw: np.ndarray, link0: tuple[float, float, float]) -> np.ndarray:
    """World xy of the markers with link_0 at ``link0`` (x, y, yaw), by the URDF's forward kinematics."""
    cfg = {j.name: 0.0 for j in robot.joints}
    cfg.update(dict(zip(robot.yaw_joint_names, yaw.tolist(), strict=True)))
    urdf.update_cfg(cfg)
    s = [0.0] + [j.s_m for j in robot.joints] + [robot.body_length_m]
    x, y, a = link0
    world = np.array([[math.cos(a), -math.sin(a), 0, x], [math.sin(a), math.cos(a), 0, y], [0, 0, 1, 0],
                      [0, 0, 0, 1]])
    out = []
    for m in robot.marker_s_m:
        k = int(np.searchsorted(s, m, side="right") - 1)
        front = 0.5 * (s[1] - s[0]) if k == 0 else 0.0  # link_0's frame sits at its midpoint
        p = world @ urdf.get_transform(f"link_{k}", "link_0") @ np.array([front - (m - s[k]), 0, 0, 1])
        out.append(p[:2])
    return np.asarray(out)


def test_link0_from_markers_matches_the_urdf(robot, urdf):
    model = SceneModel.from_robot(robot)
    rng = np.random.default_rng(5)
    n = len(robot.marker_s_m)
    for _ in range(5):
        yaw = rng.uniform(-0.8, 0.8, len(robot.yaw_joints))
        pose = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi))
        xy = _urdf_markers(robot, urdf, yaw, pose)
        got = model.link0_pose(xy, np.ones(n, bool), yaw)
        assert got[:2] == pytest.approx(pose[:2], abs=1e-9)
        assert math.remainder(got[2] - pose[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
        # an occluded marker (NaN) does not move it, nor does a wrong shape of the tail joints
        for hidden in (1, 3):
            seen = xy.copy()
            seen[hidden] = np.nan
            valid = np.ones(n, bool)
            valid[hidden] = False
            assert model.link0_pose(seen, valid, yaw)[:2] == pytest.approx(pose[:2], abs=1e-9)
        lagging = yaw.copy()
        lagging[2:] += 0.3
        assert model.link0_pose(xy, np.ones(n, bool), lagging) == pytest.approx(pose, abs=1e-9)
    with pytest.raises(SceneError, match=">= 2 valid markers"):
        model.link0_pose(xy, np.eye(n, dtype=bool)[0], yaw)


def test_rigid_fit_recovers_a_rotation_and_translation():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(6, 2))
    a, t = 2.5, np.array([0.3, -1.2])
    q = p @ np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]]) + t
    assert rigid_fit_2d(p, q) == pytest.approx((t[0], t[1], a - 2 * math.pi * (a > math.pi)), abs=1e-12)


def test_contacts_are_on_the_posts_the_body_touches(robot):
    r = 0.02
    half = 0.5 * robot.width_m
    centers = [[0.0, half + r + 0.001], [0.0, 0.5]]
    arena = parse_arena({"posts": {"radius": r, "centers": centers}}, robot=robot)
    model = SceneModel.from_robot(robot, arena)
    s = np.asarray(robot.marker_s_m)
    xy = np.column_stack([robot.body_length_m / 2 - s, np.zeros_like(s)])  # straight along x, centre at 0
    idx, pts = model.contact_points(xy, np.ones(len(s), bool))
    assert idx.tolist() == [0]  # the near post touches, the far one not
    np.testing.assert_allclose(pts[0], [0.0, half + 0.001], atol=1e-9)  # on its surface, facing the body


def test_tf_bytes_decode_with_the_mcap_ros2_reader():
    from mcap_ros2._dynamic import generate_dynamic

    from oal_tracking.trials.bagio import typestore

    text, _ = typestore().generate_msgdef("tf2_msgs/msg/TFMessage", ros_version=2)
    decode = generate_dynamic("tf2_msgs/msg/TFMessage", text)["tf2_msgs/msg/TFMessage"]
    msg = decode(tf_cdr(1_500_000_123, (0.25, -0.5, 1.0)))
    (tr,) = msg.transforms
    assert (tr.header.frame_id, tr.child_frame_id) == ("world", "link_0")
    assert (tr.header.stamp.sec, tr.header.stamp.nanosec) == (1, 500_000_123)
    assert (tr.transform.translation.x, tr.transform.translation.y) == (0.25, -0.5)
    q = tr.transform.rotation
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(1.0)


def test_markers_hold_posts_midline_and_contacts():
    posts = np.array([[0.1, 0.2], [0.3, 0.4]])
    midline = np.array([[0.0, 0.0, 0.03], [np.nan, np.nan, np.nan], [0.2, 0.0, 0.03]])
    body = body_markers(10, midline, np.array([True, False, True]), np.array([[0.1, 0.18]]))
    fixed = restamp(post_markers(0, posts, 0.02), 10)
    by_ns: dict[str, list] = {}
    for m in [*body.markers, *fixed.markers]:
        by_ns.setdefault(m.ns, []).append(m)
    assert len(by_ns["posts"]) == 2 and by_ns["posts"][1].pose.position.x == 0.3
    assert by_ns["posts"][0].scale.x == pytest.approx(0.04)
    assert [(p.x, p.y) for p in by_ns["midline"][0].points] == [(0.0, 0.0), (0.2, 0.0)]
    assert [(p.x, p.y) for p in by_ns["contacts"][0].points] == [(0.1, 0.18)]
    shown = [m for ms in by_ns.values() for m in ms]
    assert all(m.header.frame_id == "world" and m.header.stamp.nanosec == 10 for m in shown)


def test_the_recorders_tap_reads_cdr_bytes_at_its_rate_and_sends_posts_now_and_then(robot, urdf):
    from oal_tracking.midline_cloud import Midline, fill_midline_message
    from oal_tracking.trials.bagio import typestore
    from oal_tracking.trials.scene_tap import SceneTap

    store = typestore()
    T = store.types

    def header(sec: int, nsec: int):
        stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id="world")

    arena = parse_arena({"posts": {"radius": 0.02, "centers": [[1.0, 1.0], [2.0, 1.0]]}}, robot=robot)
    tap = SceneTap(SceneModel.from_robot(robot, arena), list(robot.yaw_joint_names), rate_hz=20.0,
                   posts_period_s=1.0)
    yaw = np.linspace(-0.4, 0.4, 6)
    js = T["sensor_msgs/msg/JointState"](header=header(0, 0), name=list(robot.yaw_joint_names), position=yaw,
                                         velocity=np.zeros(0), effort=np.zeros(0))
    tap.joint_states(bytes(store.serialize_cdr(js, "sensor_msgs/msg/JointState")))
    np.testing.assert_allclose(tap.yaw, yaw)
    tap.joint_states(b"\x00\x01\x00\x00junk")  # skipped, counted
    assert tap.undecodable == 1
    pose = (0.3, -0.2, 0.7)
    xy = _urdf_markers(robot, urdf, yaw, pose)
    n = len(xy)
    frames = []
    for k in range(240):  # 2 s of 120 FPS midlines
        msg = T["sensor_msgs/msg/PointCloud2"](header=header(5 + k // 120, (k % 120) * 8_333_333), height=1,
                                               width=0, fields=[], is_bigendian=False, point_step=0,
                                               row_step=0, data=np.zeros(0, np.uint8), is_dense=False)
        ml = Midline(np.column_stack([xy, np.full(n, 0.03)]), np.ones(n, bool), np.arange(n, dtype=np.int32),
                     np.zeros(n, np.float32), 1000 + k)
        fill_midline_message(msg, ml, T["sensor_msgs/msg/PointField"])
        msg.data = np.frombuffer(bytes(msg.data), np.uint8)
        frame = tap.midline(bytes(store.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2")))
        if frame is not None:
            frames.append(frame)
    assert 39 <= len(frames) <= 41  # 20 per second of midline time, from the stamps in the bytes
    assert frames[0].link0 == pytest.approx(pose, abs=1e-6)  # the cloud carries float32
    with_posts = [f for f in frames if len(f.markers) == 2]
    assert len(with_posts) == 2 and len(with_posts[0].markers[1].markers) == 2  # at 0 s and 1 s
