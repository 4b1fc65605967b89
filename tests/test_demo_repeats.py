"""Two simulated trials in a row (`oal demo --repeats 2`): each starts at the arena's start pose (the mock
world's /mock_world/reset), the sidecars record it, and the bags carry TF world -> link_0 and the scene
markers, read back with the `mcap` reader (not the project's own)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from oal_tracking.midline_cloud import unpack_midline

pytestmark = [pytest.mark.ros, pytest.mark.slow]

OAL = Path(sys.executable).with_name("oal")


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("repeats")
    res = subprocess.run([str(OAL), "demo", "--out", str(out), "--name", "run", "--json", "--repeats", "2",
                          "--cycles", "1", "--period", "3", "--ramp", "0.5"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-4000:]
    return json.loads(res.stdout), res.stderr


def _read(bag: Path) -> dict[str, list]:
    msgs: dict[str, list] = {}
    for path in sorted(bag.glob("*.mcap")):
        with open(path, "rb") as fh:
            for _s, channel, message, decoded in make_reader(fh, decoder_factories=[DecoderFactory()]) \
                    .iter_decoded_messages():
                msgs.setdefault(channel.topic, []).append((message.log_time, decoded))
    for v in msgs.values():  # the segment files are read in name order (_10 before _2): time order
        v.sort(key=lambda item: item[0])
    return msgs


def _yaw(q) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def test_two_trials_start_from_the_same_pose(demo):
    summary, log = demo
    bags = [Path(b) for b in summary["bags"]]
    assert len(bags) == 2
    starts = [yaml.safe_load((b / "trial.yaml").read_text())["start_pose"] for b in bags]
    for s in starts:
        assert s["source"] == "mocap/body_pose" and s["reset"].startswith("mock world reset to the start")
    assert math.hypot(starts[1]["x"] - starts[0]["x"], starts[1]["y"] - starts[0]["y"]) < 0.002
    assert abs(math.remainder(starts[1]["heading"] - starts[0]["heading"], 2 * math.pi)) < 0.01
    # ... though the first trial ended far from there (without the reset the second would start there)
    poses = _read(bags[0])["/mocap/body_pose"]
    end = poses[-1][1].pose.position
    assert math.hypot(end.x - starts[0]["x"], end.y - starts[0]["y"]) > 0.05
    # and both in the recorded bags: the first body pose of trial 2 is the start (body_pose: centroid)
    first = _read(bags[1])["/mocap/body_pose"][0][1].pose.position
    assert math.hypot(first.x - starts[0]["x"], first.y - starts[0]["y"]) < 0.002
    assert log.count("mock world reset to the start") >= 2


def test_bag_has_tf_and_scene_markers(demo):
    summary, _ = demo
    bag = Path(summary["bags"][1])
    side = yaml.safe_load((bag / "trial.yaml").read_text())
    posts = np.array(side["arena"]["layout"]["posts"]["centers"])
    msgs = _read(bag)
    tf = msgs["/tf"]
    duration = 3.0 + 2 * 0.5
    assert len(tf) >= 0.6 * 20 * duration  # 20 scene frames per second
    clouds = sorted(((m.header.stamp.sec, m.header.stamp.nanosec), unpack_midline(m))
                    for _, m in msgs["/mocap/midline"])
    stamps = [k for k, _ in clouds]
    for _, m in tf[:: max(1, len(tf) // 10)]:
        (t,) = m.transforms
        assert (t.header.frame_id, t.child_frame_id) == ("world", "link_0")
        # link_0's origin is the head link's midpoint (s = 0.03 m: head tip to joint_1 at 0.06 m), where
        # robot.yaml puts marker 1; within a centimetre, as the fit takes joint_1 from joint_states, which
        # run ahead of the simulated mocap (the mock world shows its markers behind the servos)
        key = (t.header.stamp.sec, t.header.stamp.nanosec)
        ml = clouds[stamps.index(key)][1]
        p = np.array([t.transform.translation.x, t.transform.translation.y])
        assert np.linalg.norm(p - ml.positions[0, :2]) < 0.01
        assert abs(t.transform.rotation.x) < 1e-12 and abs(t.transform.rotation.y) < 1e-12
    arrays = msgs["/scene/markers"]
    assert len(arrays) == len(tf)
    last = {m.ns: m for m in arrays[-1][1].markers if m.ns != "posts"}
    shown_posts = [m for m in arrays[-1][1].markers if m.ns == "posts"]
    assert len(shown_posts) == len(posts)
    np.testing.assert_allclose([[m.pose.position.x, m.pose.position.y] for m in shown_posts], posts)
    assert len(last["midline"].points) == 8 and "contacts" in last
    assert any(len({m.ns: m for m in a.markers}["contacts"].points) for _, a in arrays), "no contact shown"


def test_the_foxglove_layout_shows_topics_the_bag_has(demo):
    import re

    layout = (Path(__file__).resolve().parents[1] / "docs" / "foxglove_trial_layout.json").read_text()
    json.loads(layout)
    named = set(re.findall(r'"(/[a-z_/]+)', layout))
    have = set(_read(Path(demo[0]["bags"][1])))
    assert named and named <= have, named - have
