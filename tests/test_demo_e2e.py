"""The closed-loop demo end to end (shortened): every node, a real bag, the analysis.

Checks against independent facts: the bag is read back with the `mcap` reader (not the
project's own), the midline in the bag matches the simulator's ground-truth markers, the
joint commands in the bag are the gait's closed form at their stamps, and the report's
numbers agree with the simulated motion.
"""

from __future__ import annotations

import csv
import json
import math
import re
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
TOPICS = {
    "/joint_commands",
    "/joint_states",
    "/mocap/midline",
    "/mocap/body_pose",
    "/gait_state",
    "/diagnostics",
}


SHORT = ("--cycles", "1", "--period", "3", "--ramp", "0.5")


def _run_demo(out: Path, *args: str) -> dict:
    res = subprocess.run(
        [
            str(OAL),
            "demo",
            "--out",
            str(out),
            "--name",
            "run",
            "--json",
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert res.returncode == 0, res.stderr[-4000:]
    return json.loads(res.stdout)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    # the plumbing checks compare with a robot that moves little in its ramps and rests straight
    # at the end: free ground (among posts the ramps push off posts too)
    return _run_demo(tmp_path_factory.mktemp("demo"), *SHORT, "--arena", "free", "--gait", "sparse_ellipse")


@pytest.fixture(scope="module")
def demo_posts(tmp_path_factory):
    # `make demo`'s own trial (about 35 s): among sparse posts its three cycles show the phenomenon
    # however busy the machine (a shortened one cycle trial moved +0.17 to +0.42 BL: the mocap can
    # lag the gait by up to 1 s where the world falls behind real time, a large part of one cycle).
    # Twice in a row (--repeats 2): the second starts where the first did (the tests at the end);
    # the report's numbers are the first trial's.
    return _run_demo(tmp_path_factory.mktemp("demo_posts"), "--repeats", "2")


def _read_bag(bag: Path):
    messages: dict[str, list] = {}
    for path in sorted(bag.glob("*.mcap")):
        with open(path, "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for _schema, channel, message, decoded in reader.iter_decoded_messages():
                messages.setdefault(channel.topic, []).append((message.log_time, decoded))
    return messages


def test_bag_holds_every_topic_of_the_trial(demo):
    bag = Path(demo["bag"])
    assert (bag / "metadata.yaml").is_file()
    msgs = _read_bag(bag)
    assert set(msgs) >= TOPICS, f"missing {TOPICS - set(msgs)}"
    duration = 3.0 + 2 * 0.5  # one cycle plus ramps
    assert len(msgs["/mocap/midline"]) >= 0.8 * 120 * duration
    assert len(msgs["/joint_commands"]) >= 0.8 * 50 * duration
    names = list(msgs["/joint_commands"][0][1].name)
    assert names == [f"joint_{k}" for k in (1, 3, 5, 7, 9, 11)]


def test_commanded_joints_follow_the_gait_closed_form(demo):
    from oal_description import modes
    from oal_gait.gaits import paths as gaitpaths

    msgs = _read_bag(Path(demo["bag"]))
    states = [{kv.key: kv.value for kv in m.status[0].values} for _, m in msgs["/gait_state"]]
    assert any(s["state"] == "running" for s in states) and states[-1]["state"] == "idle"
    basis = modes.serpenoid_basis(6, 0.5)
    # sparse_ellipse: the paper's sparse-obstacle template phi = theta = pi/4
    phases = np.linspace(0, 2 * math.pi, 721)
    family = gaitpaths.ellipse(phases, 1.0, math.pi / 4, math.pi / 4) @ basis.T
    running = [np.array(m.position) for _, m in msgs["/joint_commands"]]
    peak = max(np.max(np.abs(p)) for p in running)
    # every full-amplitude command lies on the closed-form gait (scaled by its amplitude)
    amp = peak / np.max(np.abs(family))
    dist = [
        np.min(np.linalg.norm(family * amp - p, axis=1)) for p in running if np.max(np.abs(p)) > 0.99 * peak
    ]
    assert dist and max(dist) < 1e-3 * max(peak, 1.0) + 2e-3


def test_mocap_midline_matches_the_simulated_body(demo):
    msgs = _read_bag(Path(demo["bag"]))
    _, last = msgs["/mocap/midline"][-1]
    cloud = unpack_midline(last)
    with open(demo["truth_csv"]) as fh:
        rows = list(csv.DictReader(fh))
    truth = np.array([[float(rows[-1][f"m{k}_{c}"]) for c in "xy"] for k in range(1, 9)])
    assert cloud.valid.all()
    np.testing.assert_allclose(
        cloud.positions[:, :2], truth, atol=2e-3
    )  # the robot rests straight at the end


def test_report_numbers_agree_with_the_simulation(demo):
    assert demo["cycles"] == 1
    with open(demo["truth_csv"]) as fh:
        rows = list(csv.DictReader(fh))
    body_length = 0.72
    start = np.array([float(rows[0]["x"]), float(rows[0]["y"])])
    end = np.array([float(rows[-1]["x"]), float(rows[-1]["y"])])
    sim_bl = np.linalg.norm(end - start) / body_length
    assert math.isfinite(demo["displacement_per_cycle_bl"])
    assert abs(abs(demo["displacement_per_cycle_bl"]) - sim_bl) < 0.05 + 0.5 * sim_bl
    assert Path(demo["report"]).is_file()


#: `oal demo` (defaults) on a busy 2-core machine, 8 runs as the mock world was built: +0.442 to
#: +0.544 BL per cycle with 27 to 32 post contacts (the final code: +0.442, +0.452, +0.453), the
#: same gait on free ground +0.036 (batch): gains 0.406 to 0.509. The test asks for three quarters
#: of the smallest.
GAIN_BL_PER_CYCLE = 0.3


def test_default_demo_shows_obstacle_aided_locomotion(demo_posts):
    # the trial ran to its end (a liveness abort fails `oal demo`), touched posts, and they helped
    assert demo_posts["cycles"] == 3
    assert demo_posts["contacts"] >= 10
    free = demo_posts["free_ground_displacement_per_cycle_bl"]
    assert math.isfinite(free) and free < 0.1
    assert demo_posts["displacement_per_cycle_bl"] > free + GAIN_BL_PER_CYCLE


def test_the_midline_among_posts_is_continuous_and_every_marker_valid(demo_posts):
    # the mock world plays snaps and its own lags back at <= 1.2 m/s (1 cm per 120 FPS frame): the
    # bridge's 4 cm continuity gate never loses a marker (docs/simulator.md, the mock world's markers)
    msgs = _read_bag(Path(demo_posts["bag"]))["/mocap/midline"]
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in msgs])
    order = np.argsort(stamps, kind="stable")  # the bag's files are read one after the other
    stamps = stamps[order]
    clouds = [unpack_midline(msgs[k][1]) for k in order]
    assert all(c.valid.all() for c in clouds)
    xy = np.array([c.positions[:, :2] for c in clouds])
    move = np.linalg.norm(np.diff(xy, axis=0), axis=2).max(axis=1)
    frames = np.maximum(1, np.round(np.diff(stamps) * 120.0))  # a frame the recorder missed
    assert np.all(move <= 0.01 * frames + 1e-4), f"{np.max(move / frames) * 1000:.1f} mm in one frame"


@pytest.mark.parametrize("which", ["demo", "demo_posts"])
def test_joint_states_effort_is_the_simulated_joint_torque(which, request):
    demo = request.getfixturevalue(which)
    # the mock world's torques (truth CSV) reach joint_states through the servos' present load
    # register and the driver's units: each effort sample is one of the last torques the world sent
    # before it (a few bus and driver cycles of lag; the stream can pause on a busy machine), read as
    # the AX-12A reads it (config/servo_load.yaml: 1.5/1023 N m steps, a per-servo offset, read noise
    # and a dead band): within the dead band plus 4 sd of offset and noise of it
    msgs = _read_bag(Path(demo["bag"]))
    states = msgs["/joint_states"]
    t_eff = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in states])
    yaw = [list(states[0][1].name).index(f"joint_{k}") for k in (1, 3, 5, 7, 9, 11)]
    eff = np.array([[m.effort[i] for i in yaw] for _, m in states])  # pitch joints: NaN (not read back)
    with open(demo["truth_csv"]) as fh:
        rows = list(csv.DictReader(fh))
    # when the torques went to the bus: a world behind the servo stream sends those of older readings
    t_truth = np.array([float(r["t_sent"]) for r in rows])
    names = [n for n in rows[0] if n.startswith("tau")]
    tau = np.array([[float(r[n]) for n in names] for r in rows])
    assert len(names) == eff.shape[1] == 6
    inside = np.flatnonzero((t_eff > t_truth[0] + 0.1) & (t_eff < t_truth[-1]))
    assert np.max(np.abs(eff[inside])) > 0.05  # the servos carry load while the gait runs
    from oal_driver.mock.load_register import load_noise

    quantum = 1.5 / 1023
    n = load_noise()
    band = quantum * (n.dead_band_units + 4.0 * (n.offset_sd_units + n.noise_sd_units) + 0.5) + 1e-4
    match = []
    for k in inside:
        last = np.searchsorted(t_truth, t_eff[k], side="right")
        recent = tau[max(0, last - 10) : last]  # the 10 torques sent last (100 ms of a running stream)
        match.append(np.min(np.abs(recent - eff[k]), axis=0) <= band)
    assert np.mean(match) > 0.95, (
        f"{np.mean(match):.2f} of the effort samples match a recent simulated torque"
    )


def test_the_demo_trajectory_among_posts_keeps_its_legend_off_the_data(demo_posts):
    # the picture check of issue 23 on a real trial among many posts (bounding boxes, not pixels)
    from test_analysis_report import check_trajectory_figure

    from oal_description.robot import load_robot
    from oal_tracking.trials.analysis import analyze_trial, load_trial, trial_arena
    from oal_tracking.trials.plots import _pyplot, trajectory_figure

    robot = load_robot()
    data = load_trial(Path(demo_posts["bag"]), robot)
    arena = trial_arena(data, None, robot)
    _, res = analyze_trial(data, robot, arena)
    fig = trajectory_figure(data, res, arena, robot.body_length_m)
    ax = check_trajectory_figure(fig, min_points=1000)
    assert len(ax.patches) > 10  # the posts are drawn
    _pyplot().close(fig)


@pytest.fixture(scope="module")
def demo_mujoco(tmp_path_factory):
    # the full stack against dynamics (issue 22): the mock world on MuJoCo, free ground, one cycle of
    # the travelling wave at 2 s (its measured min_period_s, config/gaits/validity.md)
    return _run_demo(tmp_path_factory.mktemp("demo_mujoco"), "--engine", "mujoco", "--cycles", "1",
                     "--period", "2", "--ramp", "0.5", "--arena", "free", "--gait", "travelling_wave")


def test_the_stack_runs_against_mujoco_and_moves_as_the_batch_engine(demo_mujoco):
    assert demo_mujoco["cycles"] == 1
    log = next(Path(demo_mujoco["logs"]).glob("mock_world*")).read_text()
    assert "engine mujoco" in log and "MuJoCo steps" in log
    with open(demo_mujoco["truth_csv"]) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) > 100  # the world followed the servo stream (100 Hz) through the trial
    # the mocap's displacement per cycle against the same gait in batch on the same engine (+0.021 BL):
    # the travelling wave moves forward on MuJoCo's dry friction through every node
    batch = demo_mujoco["free_ground_displacement_per_cycle_bl"]
    assert 0.01 < batch < 0.03
    assert abs(demo_mujoco["displacement_per_cycle_bl"] - batch) < 0.5 * batch, demo_mujoco


# ----------------------------------------------------------------------------- repeats, TF and markers
# demo_posts runs `make demo`'s trial twice (--repeats 2): each starts at the arena's start pose (the
# mock world's /mock_world/reset), the sidecars record it, and the bags carry TF world -> link_0 and
# the scene markers.


def _read_in_order(bag: Path) -> dict[str, list]:
    msgs: dict[str, list] = {}
    for path in sorted(bag.glob("*.mcap")):
        with open(path, "rb") as fh:
            for _s, channel, message, decoded in make_reader(fh, decoder_factories=[DecoderFactory()]) \
                    .iter_decoded_messages():
                msgs.setdefault(channel.topic, []).append((message.log_time, decoded))
    for v in msgs.values():  # the segment files are read in name order (_10 before _2): time order
        v.sort(key=lambda item: item[0])
    return msgs


def test_two_trials_start_from_the_same_pose(demo_posts):
    summary = demo_posts
    bags = [Path(b) for b in summary["bags"]]
    assert len(bags) == 2
    starts = [yaml.safe_load((b / "trial.yaml").read_text())["start_pose"] for b in bags]
    for s in starts:
        assert s["source"] == "mocap/body_pose" and s["reset"].startswith("mock world reset to the start")
    assert math.hypot(starts[1]["x"] - starts[0]["x"], starts[1]["y"] - starts[0]["y"]) < 0.002
    assert abs(math.remainder(starts[1]["heading"] - starts[0]["heading"], 2 * math.pi)) < 0.01
    # ... though the first trial ended far from there (without the reset the second would start there)
    poses = _read_in_order(bags[0])["/mocap/body_pose"]
    end = poses[-1][1].pose.position
    assert math.hypot(end.x - starts[0]["x"], end.y - starts[0]["y"]) > 0.05
    # and both in the recorded bags: the first body pose of trial 2 is the start (body_pose: centroid)
    first = _read_in_order(bags[1])["/mocap/body_pose"][0][1].pose.position
    assert math.hypot(first.x - starts[0]["x"], first.y - starts[0]["y"]) < 0.002


def test_bag_has_tf_and_scene_markers(demo_posts):
    summary = demo_posts
    bag = Path(summary["bags"][1])
    side = yaml.safe_load((bag / "trial.yaml").read_text())
    posts = np.array(side["arena"]["layout"]["posts"]["centers"])
    msgs = _read_in_order(bag)
    tf = msgs["/tf"]
    clouds = sorted(((m.header.stamp.sec, m.header.stamp.nanosec), unpack_midline(m))
                    for _, m in msgs["/mocap/midline"])
    stamps = [k for k, _ in clouds]
    duration = (stamps[-1][0] - stamps[0][0]) + 1e-9 * (stamps[-1][1] - stamps[0][1])  # of midline time
    assert duration > 3 * 4.0  # the demo's three 4 s cycles, at least
    assert len(tf) >= 0.6 * 20 * duration  # 20 scene frames per second of midline time (gaps skip some)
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
    arrays = [a for _, a in msgs["/scene/markers"]]
    body = [{m.ns: m for m in a.markers} for a in arrays if any(m.ns == "midline" for m in a.markers)]
    fixed = [a.markers for a in arrays if all(m.ns == "posts" for m in a.markers)]
    assert len(body) + len(fixed) == len(arrays) and len(body) == len(tf)
    assert len(fixed) >= 0.6 * duration  # the posts once a second
    for shown in (fixed[0], fixed[-1]):
        np.testing.assert_allclose([[m.pose.position.x, m.pose.position.y] for m in shown], posts)
        diameter = 2 * side["arena"]["layout"]["posts"]["radius"]
        assert [m.scale.x for m in shown] == pytest.approx([diameter] * len(posts))
    assert all(len(b["midline"].points) == 8 for b in body)
    assert any(len(b["contacts"].points) for b in body), "no contact shown"


def test_the_foxglove_layout_shows_topics_the_bag_has(demo_posts):
    layout = (Path(__file__).resolve().parents[1] / "docs" / "foxglove_trial_layout.json").read_text()
    json.loads(layout)
    named = set(re.findall(r'"(/[a-z_/]+)', layout))
    have = set(_read_in_order(Path(demo_posts["bags"][1])))
    assert named and named <= have, named - have
