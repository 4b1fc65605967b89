"""The controller node (issue 20): its decisions codec, its parameters, and the installed node with a real
params file: no perception (and a mocap dropout) -> open loop, said on diagnostics; a valid midline ->
closed loop; a bad post map -> exit 2 with the reason."""

from __future__ import annotations

import subprocess
import time

import numpy as np
import pytest
import yaml

from oal_control.controller_settings import PARAMETERS, settings_from_parameters
from oal_control.decision_codec import (
    KEYS,
    DecisionCodecError,
    DecisionRecord,
    decode_decision,
    encode_decision,
)
from oal_description.arena import load_arena
from oal_description.params import ParameterError
from oal_description.robot import load_robot
from support.ros import installed_executable, private_node, running, spin_until, workspace_env

ROBOT = load_robot()


def test_decision_codec_round_trip_and_refusals() -> None:
    rec = DecisionRecord(12.5, "refined_link1_left", 1.25, -1, "compliant", "post ahead at link 1", "lab",
                         "accepted", "switched to 'refined_link1_left' ...")
    kv = encode_decision(rec)
    assert [k for k, _ in kv] == list(KEYS)
    assert decode_decision(dict(kv)) == rec
    with pytest.raises(DecisionCodecError, match=r"unknown key\(s\) colour"):
        decode_decision({**dict(kv), "colour": "red"})
    with pytest.raises(DecisionCodecError, match=r"phase must be in \[0, 2 pi\)"):
        decode_decision({**dict(kv), "phase": "7.0"})
    with pytest.raises(DecisionCodecError, match="outcome 'maybe'"):
        decode_decision({**dict(kv), "outcome": "maybe"})


def test_settings_need_a_post_map_in_lab_mode_and_check_it() -> None:
    base = {p.name: p.default for p in PARAMETERS}
    with pytest.raises(ParameterError, match="post_map_file: lab mode needs the post map"):
        settings_from_parameters(base, ROBOT)
    with pytest.raises(ParameterError, match="post_map_file: no arena 'nowhere'"):
        settings_from_parameters({**base, "post_map_file": "nowhere"}, ROBOT)
    with pytest.raises(ParameterError, match="mode"):
        settings_from_parameters({**base, "mode": "telepathic", "post_map_file": "sparse_posts"}, ROBOT)
    s = settings_from_parameters({**base, "post_map_file": "sparse_posts", "post_map_seed": 3}, ROBOT)
    assert s.post_map is not None
    np.testing.assert_array_equal(s.post_map.posts, load_arena("sparse_posts", ROBOT, seed=3).posts)
    assert settings_from_parameters({**base, "mode": "proprioceptive"}, ROBOT).post_map is None


def _params(tmp_path, **values) -> str:
    path = tmp_path / "controller.yaml"
    path.write_text(yaml.safe_dump({"controller": {"ros__parameters": values}}))
    return str(path)


def _cmd(params: str) -> list[str]:
    return [str(installed_executable("oal_control", "controller")), "--ros-args", "--params-file", params]


@pytest.mark.ros
@pytest.mark.slow
def test_installed_node_falls_back_to_open_loop_on_a_mocap_dropout_and_says_so(tmp_path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import PointCloud2, PointField

    from oal_tracking.midline_cloud import fill_midline_message, make_midline

    arena = load_arena("sparse_posts", ROBOT)
    params = _params(tmp_path, mode="lab", post_map_file="sparse_posts", stale_s=0.3,
                     diagnostics_period_s=0.1)
    with private_node("controller_test") as (node, executor), \
            running(_cmd(params), env=workspace_env()) as proc:
        diags: list = []
        node.create_subscription(DiagnosticArray, "diagnostics", diags.append, 100)
        pub = node.create_publisher(PointCloud2, "mocap/midline", 10)

        def status():
            for arr in reversed(diags):
                for st in arr.status:
                    if st.name == "controller: lab":
                        return st
            return None

        def says(text: str, level: int) -> bool:
            st = status()
            return st is not None and text in st.message and st.level == bytes([level])

        # 1. nothing sensed yet: open loop, WARN
        assert spin_until(executor, lambda: says("fallback: open loop", 1), 30.0), proc.stdout
        # 2. a valid midline (the straight body at the arena's start) at 60 Hz: closed loop
        from oal_sim.world import World

        xy = World(ROBOT, arena).markers()  # the body at the arena's start, straight
        xyz = np.column_stack([xy, np.zeros(len(xy))])
        s = np.asarray(ROBOT.marker_s_m)

        def publish() -> None:
            msg = fill_midline_message(PointCloud2(), make_midline(xyz, np.ones(len(s), bool), 1), PointField)
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.header.frame_id = "world"
            pub.publish(msg)

        end = time.monotonic() + 20.0
        while time.monotonic() < end and not says("closed loop", 0):
            publish()
            executor.spin_once(timeout_sec=1 / 60)
        assert says("closed loop", 0), status()
        # 3. the mocap goes silent (a dropout): open loop again, said with the age of the last frame
        assert spin_until(executor, lambda: says("fallback: open loop", 1), 5.0), status()
        st = status()
        assert "stale" in st.message, st.message
        assert proc.poll() is None


@pytest.mark.ros
def test_installed_node_refuses_a_post_map_that_does_not_parse(tmp_path) -> None:
    bad = tmp_path / "posts.yaml"
    bad.write_text("posts: [1, 2\n")
    res = subprocess.run(_cmd(_params(tmp_path, mode="lab", post_map_file=str(bad))), env=workspace_env(),
                         capture_output=True, text=True, timeout=60)
    out = res.stdout + res.stderr
    assert res.returncode == 2 and "post_map_file" in out and "not valid YAML" in out, out
