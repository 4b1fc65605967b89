"""The built `trial_recorder` executable against a publisher in the test process.

Bags are read back with an independent reader (`mcap` + `mcap-ros2-support`) and
compared, message by message, with what was published.
"""

from __future__ import annotations

import hashlib
import math
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from oal_description.arena import load_arena
from oal_tracking.midline_cloud import make_midline, unpack_midline
from oal_tracking.trials.bagio import read_bag
from support.ros import installed_executable, private_node, running, spin_until, workspace_env

pytestmark = pytest.mark.ros


@pytest.fixture
def ros():
    with private_node("record_test_pub") as pair:
        yield pair


def recorder_cmd(tmp_path: Path, **params) -> list[str]:
    pfile = tmp_path / f"recorder_{time.monotonic_ns()}.yaml"
    pfile.write_text(yaml.safe_dump({"trial_recorder": {"ros__parameters": params}}))
    exe = installed_executable("oal_tracking", "trial_recorder")
    return [str(exe), "--ros-args", "--params-file", str(pfile)]


def run_refused(tmp_path: Path, **params) -> subprocess.CompletedProcess:
    return subprocess.run(recorder_cmd(tmp_path, **params), env=workspace_env(), capture_output=True,
                          text=True, timeout=90)


def tree_digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def mcap_messages(bag: Path) -> dict[str, list]:
    """Every message of the bag, decoded by mcap-ros2-support, files in metadata order."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    out: dict[str, list] = {}
    for rel in meta["relative_file_paths"]:
        with (bag / rel).open("rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for _schema, channel, _message, msg in reader.iter_decoded_messages():
                out.setdefault(channel.topic, []).append(msg)
    return out


def make_publishers(node):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState, PointCloud2

    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    return {
        "/joint_commands": node.create_publisher(JointState, "joint_commands", qos),
        "/joint_states": node.create_publisher(JointState, "joint_states", qos),
        "/mocap/midline": node.create_publisher(PointCloud2, "mocap/midline", qos),
        "/mocap/body_pose": node.create_publisher(PoseStamped, "mocap/body_pose", qos),
        "/gait_state": node.create_publisher(DiagnosticArray, "gait_state", qos),
        "/diagnostics": node.create_publisher(DiagnosticArray, "diagnostics", qos),
    }


def joint_state(i: int, sign: float = 1.0):
    from sensor_msgs.msg import JointState

    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = 100 + i, 1000 * i
    m.name = [f"joint_{k}" for k in (1, 3, 5, 7, 9, 11)]
    m.position = [sign * (0.001 * i + 0.1 * k) for k in range(6)]
    m.velocity = [0.5 * k - i * 1e-3 for k in range(6)]
    m.effort = [float(i % 7)] * 6
    return m


def midline_msg(i: int):
    from sensor_msgs.msg import PointCloud2, PointField

    m = PointCloud2()
    m.header.frame_id = "world"
    m.header.stamp.sec, m.header.stamp.nanosec = 200 + i // 120, (i % 120) * 8_333_333
    pos = np.column_stack(
        [np.linspace(0, -0.66, 8) + 0.01 * i, 0.05 * np.sin(np.arange(8) + i), np.full(8, 0.02)]
    )
    valid = np.ones(8, bool)
    valid[(i % 8)] = i % 3 != 0  # some frames with an occluded marker
    from oal_tracking.midline_cloud import fill_midline_message

    fill_midline_message(
        m,
        make_midline(pos, valid, frame_number=5000 + i, marker_id=np.arange(8), residual=np.full(8, 1e-4)),
        PointField,
    )
    return m


def pose_msg(i: int):
    from geometry_msgs.msg import PoseStamped

    m = PoseStamped()
    m.header.frame_id = "world"
    m.header.stamp.sec = 300 + i
    m.pose.position.x, m.pose.position.y = 0.01 * i, -0.002 * i
    yaw = 0.01 * i
    m.pose.orientation.z, m.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return m


def diag_msg(i: int, name: str):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    m = DiagnosticArray()
    m.header.stamp.sec = 400 + i
    m.status = [
        DiagnosticStatus(
            level=DiagnosticStatus.OK,
            name=name,
            hardware_id="gait_x",
            message=f"m{i}",
            values=[
                KeyValue(key="cycle", value=str(i // 10)),
                KeyValue(key="phase", value=f"{(i % 10) / 10:.3f}"),
            ],
        )
    ]
    return m


def wait_for_subscriber(node, ex, pubs, timeout=40.0):
    assert spin_until(ex, lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()), timeout), (
        "recorder did not subscribe to every topic"
    )


def test_every_message_read_back_equal_by_independent_reader(ros, tmp_path):
    node, ex = ros
    out = tmp_path / "data"
    pubs = make_publishers(node)
    sent: dict[str, list] = {t: [] for t in pubs}
    cmd = recorder_cmd(
        tmp_path,
        output_dir=str(out),
        trial_name="t_equal",
        flush_period_s=0.3,
        trial_info='{"gait": "ellipse_pi4", "gait_parameters": {"phi": 0.785}, "repeat": 2}',
        arena="single_post",
    )
    from visualization_msgs.msg import MarkerArray

    live: list = []  # the scene the recorder publishes while it records (posts, midline, contacts)
    node.create_subscription(MarkerArray, "scene/markers", live.append, 100)
    with running(cmd, env=workspace_env()) as proc:
        wait_for_subscriber(node, ex, pubs)
        for i in range(120):
            for topic, msg in (
                ("/mocap/midline", midline_msg(i)),
                *(
                    (("/joint_commands", joint_state(i)), ("/joint_states", joint_state(i, -1.0)))
                    if i % 2 == 0
                    else ()
                ),
                *((("/mocap/body_pose", pose_msg(i)),) if i % 4 == 0 else ()),
                *((("/gait_state", diag_msg(i, "gait_generator")),) if i % 6 == 0 else ()),
                *((("/diagnostics", diag_msg(i, "ax12_driver: servo 1")),) if i % 30 == 0 else ()),
            ):
                pubs[topic].publish(msg)
                sent[topic].append(msg)
            ex.spin_once(timeout_sec=0.0)
            time.sleep(0.004)
        total = sum(map(len, sent.values()))
        # the recorder's own diagnostics count too; wait until it has at least ours
        bag = out / "t_equal"

        def saved() -> int:
            try:
                meta = yaml.safe_load((bag / "metadata.yaml").read_text())
            except (OSError, yaml.YAMLError):
                return 0
            return meta["rosbag2_bagfile_information"]["message_count"]

        assert spin_until(ex, lambda: saved() >= total, 40.0), f"only {saved()} of {total} flushed"
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=40) == 0, proc.stdout.read()
    got = mcap_messages(bag)
    for topic in ("/joint_commands", "/joint_states"):
        assert len(got[topic]) == len(sent[topic])
        for a, b in zip(sent[topic], got[topic], strict=True):
            assert (b.header.stamp.sec, b.header.stamp.nanosec) == (
                a.header.stamp.sec,
                a.header.stamp.nanosec,
            )
            assert list(b.name) == list(a.name)
            assert list(b.position) == list(a.position)
            assert list(b.velocity) == list(a.velocity)
            assert list(b.effort) == list(a.effort)
    assert len(got["/mocap/midline"]) == len(sent["/mocap/midline"])
    for a, b in zip(sent["/mocap/midline"], got["/mocap/midline"], strict=True):
        assert bytes(b.data) == bytes(a.data)
        assert (b.width, b.point_step, b.header.frame_id) == (a.width, a.point_step, "world")
        ma, mb = unpack_midline(a), unpack_midline(b)
        assert mb.frame_number == ma.frame_number
        np.testing.assert_array_equal(mb.valid, ma.valid)
        np.testing.assert_array_equal(mb.positions, ma.positions)
    assert len(got["/mocap/body_pose"]) == len(sent["/mocap/body_pose"])
    for a, b in zip(sent["/mocap/body_pose"], got["/mocap/body_pose"], strict=True):
        assert (b.pose.position.x, b.pose.position.y) == (a.pose.position.x, a.pose.position.y)
        assert (b.pose.orientation.z, b.pose.orientation.w) == (a.pose.orientation.z, a.pose.orientation.w)
    assert [s.message for m in got["/gait_state"] for s in m.status] == [
        s.message for m in sent["/gait_state"] for s in m.status
    ]
    ours = [m for m in got["/diagnostics"] if not m.status[0].name.startswith("trial_recorder:")]
    assert [(s.name, s.message, [(kv.key, kv.value) for kv in s.values]) for m in ours for s in m.status] == [
        (s.name, s.message, [(kv.key, kv.value) for kv in s.values])
        for m in sent["/diagnostics"]
        for s in m.status
    ]
    # rosbags reads the same bag (all segments, metadata counts right), and the sidecar is complete
    contents = read_bag(bag)
    assert contents.counts["/mocap/midline"] == 120 and not contents.unfinished_segment
    side = yaml.safe_load((bag / "trial.yaml").read_text())
    assert side["gait"] == {"name": "ellipse_pi4", "parameters": {"phi": 0.785}}
    assert side["repeat"] == 2 and side["arena"]["name"] == "single_post"
    assert side["robot"]["name"] == "oal_snake" and side["software_version"]
    assert side["start_time_ns"] < side["end_time_ns"]
    assert side["message_counts"]["/mocap/midline"] == 120
    # the scene, made from the midline stamps (1 s of 120 FPS: 20 frames), live and in the bag
    body = [a for a in got["/scene/markers"] if a.markers[0].ns == "midline"]
    assert 19 <= len(body) <= 21 and len(got["/tf"]) == len(body)
    assert {t.transforms[0].child_frame_id for t in got["/tf"]} == {"link_0"}
    posts = [a for a in got["/scene/markers"] if a.markers[0].ns == "posts"]
    x, y = load_arena("single_post").posts[0]
    assert posts and (posts[0].markers[0].pose.position.x, posts[0].markers[0].pose.position.y) == (x, y)
    assert spin_until(ex, lambda: len(live) >= len(got["/scene/markers"]), 10.0), (len(live), len(got))
    assert [m.ns for a in live for m in a.markers] == [m.ns for a in got["/scene/markers"] for m in a.markers]


def test_sigkill_leaves_bag_readable_up_to_last_flush(ros, tmp_path):
    node, ex = ros
    out = tmp_path / "data"
    pubs = make_publishers(node)
    bag = out / "t_kill"
    cmd = recorder_cmd(
        tmp_path,
        output_dir=str(out),
        trial_name="t_kill",
        flush_period_s=0.2,
        topics=["joint_states", "mocap/midline"],
    )
    proc = subprocess.Popen(
        cmd, env=workspace_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True
    )
    try:
        assert spin_until(
            ex,
            lambda: (
                pubs["/joint_states"].get_subscription_count() >= 1
                and pubs["/mocap/midline"].get_subscription_count() >= 1
            ),
            40.0,
        )
        files = lambda: len(list(bag.glob("*.mcap")))  # noqa: E731
        i = 0
        t_end = time.monotonic() + 40
        while (files() < 4 or i < 200) and time.monotonic() < t_end:
            pubs["/joint_states"].publish(joint_state(i))
            pubs["/mocap/midline"].publish(midline_msg(i))
            i += 1
            time.sleep(0.005)
        assert files() >= 4
        os.killpg(proc.pid, signal.SIGKILL)  # mid-trial: still publishing a moment ago
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    contents = read_bag(bag)  # rosbags opens it as it is
    js = contents.messages["/joint_states"]
    assert 0 < len(js) <= i
    # everything up to the last flush, in order, nothing missing before it
    seq = [round(m.position[0] / 0.001) for _, m in js]
    assert seq == list(range(len(js)))
    ml = contents.messages["/mocap/midline"]
    assert [unpack_midline(m).frame_number for _, m in ml] == [5000 + k for k in range(len(ml))]
    # the segment being written when killed is set apart (the bag's partial folder; a kill between
    # closing one segment and opening the next leaves none): every segment in the bag is closed
    closed = [f.read_bytes()[-8:] == b"\x89MCAP0\r\n" for f in sorted(bag.glob("*.mcap"))]
    assert closed and all(closed)
    # and the independent reader agrees
    got = mcap_messages(bag)
    assert [list(m.position) for m in got["/joint_states"]] == [list(m.position) for _, m in js]
    side = yaml.safe_load((bag / "trial.yaml").read_text())
    assert side["end_time"] is None and side["start_time_ns"] > 0


def test_refuses_existing_bag_and_leaves_it_untouched(tmp_path):
    out = tmp_path / "data"
    bag = out / "t_exists"
    bag.mkdir(parents=True)
    (bag / "metadata.yaml").write_text("precious: true\n")
    (bag / "t_exists_0.mcap").write_bytes(b"\x89MCAP0\r\n precious")
    before = tree_digest(out)
    res = run_refused(tmp_path, output_dir=str(out), trial_name="t_exists")
    assert res.returncode == 1
    assert "exists already" in res.stderr + res.stdout and "refusing to overwrite" in res.stderr + res.stdout
    assert tree_digest(out) == before


def test_refuses_unwritable_output_dir(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    res = run_refused(tmp_path, output_dir=str(blocker / "trials"), trial_name="t1")
    assert res.returncode == 1
    assert f"output directory {blocker / 'trials'} cannot be created" in res.stderr + res.stdout
    assert blocker.read_text() == "not a directory"


def test_refuses_when_disk_lacks_free_space(tmp_path):
    out = tmp_path / "data"
    free_mb = __import__("shutil").disk_usage(tmp_path).free / 1e6
    res = run_refused(tmp_path, output_dir=str(out), trial_name="t1", min_free_mb=free_mb * 10)
    assert res.returncode == 1
    assert "MB free, less than the" in res.stderr + res.stdout
    assert not (out / "t1").exists()


def test_sigterm_closes_bag_and_sidecar(tmp_path):
    out = tmp_path / "data"
    bag = out / "t_term"
    proc = subprocess.Popen(
        recorder_cmd(tmp_path, output_dir=str(out), trial_name="t_term", flush_period_s=0.2),
        env=workspace_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        deadline = time.monotonic() + 40
        while not (bag / "trial.yaml").exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(1.0)  # it records its own diagnostics meanwhile
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=40) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    log = proc.stdout.read()
    assert "Traceback" not in log and "closed " in log
    side = yaml.safe_load((bag / "trial.yaml").read_text())
    assert side["end_time_ns"] > side["start_time_ns"] and side["recorder_error"] is None
    contents = read_bag(bag)
    assert not contents.unfinished_segment and not (bag / ".partial").exists()
    assert contents.counts["/diagnostics"] == side["message_counts"]["/diagnostics"] >= 1


@pytest.mark.parametrize(
    ("params", "needle"),
    [
        ({"flush_period_s": -1.0}, "flush_period_s"),
        ({"topics": ["no_such_topic"]}, "type unknown"),
        ({"output_dir": ""}, "output_dir: required"),
        ({"trial_info": "[1, 2]"}, "trial_info: expected a mapping"),
        ({"topics": ["x:std_msgs/msg/NoSuchType"]}, "not a ROS 2 Jazzy type"),
    ],
)
def test_rejects_bad_parameters(tmp_path, params, needle):
    base = {"output_dir": str(tmp_path / "data"), "trial_name": "t_bad"}
    res = run_refused(tmp_path, **{**base, **params})
    assert res.returncode == 2
    assert needle in res.stderr + res.stdout
    assert not (tmp_path / "data" / "t_bad").exists()
