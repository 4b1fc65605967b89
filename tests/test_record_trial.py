"""`oal trial` against the real gait_generator executable and real recorders."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from oal_tracking.trials.bagio import read_bag
from oal_tracking.trials.runner import (
    GaitStateView,
    TrialError,
    TrialPlan,
    bag_name,
    load_parameter_file,
    make_plan,
    next_index,
)
from support.ros import installed_executable, running, start_oal_trial, workspace_env

ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- pure parts
def test_bag_names_and_numbering_continue_after_existing(tmp_path):
    assert (
        bag_name("20260102", "travelling_wave", "dense_posts", 3) == "20260102_travelling_wave_dense_posts_3"
    )
    assert bag_name("20260102", "a/b c", "", 1) == "20260102_a-b-c_none_1"
    assert next_index(tmp_path, "20260102", "g", "a") == 1
    for n in (1, 4):
        (tmp_path / bag_name("20260102", "g", "a", n)).mkdir()
    (tmp_path / "20260102_g_a_x").mkdir()  # not a number: ignored
    (tmp_path / "20260102_g_ab_9").mkdir()  # another arena
    assert next_index(tmp_path, "20260102", "g", "a") == 5


def test_parameter_file_and_plan(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(
        yaml.safe_dump(
            {
                "gait_generator": {
                    "ros__parameters": {
                        "gait": "sparse_ellipse",
                        "period_s": 4.0,
                        "cycles": 9,
                        "ramp_s": 2.0,
                        "start_on_launch": False,
                    }
                }
            }
        )
    )
    assert load_parameter_file(f) == {"gait": "sparse_ellipse", "period_s": 4.0, "cycles": 9, "ramp_s": 2.0}
    plan = make_plan(tmp_path, params_file=f)
    assert plan.gait == "sparse_ellipse" and (plan.cycles, plan.repeats) == (3, 6)  # paper protocol
    assert plan.generator_parameters() == {
        "gait": "sparse_ellipse",
        "period_s": 4.0,
        "ramp_s": 2.0,
        "cycles": 3,
    }
    assert make_plan(tmp_path, gait="travelling_wave", params_file=f).gait == "travelling_wave"
    shipped = [
        p
        for p in sorted((ROOT / "config" / "params").glob("*.yaml"))
        if "gait_generator" in (yaml.safe_load(p.read_text()) or {})
    ]
    assert shipped
    for path in shipped:
        assert load_parameter_file(path)["gait"]  # every shipped gait parameter file loads


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("gait_generator: [1]", "no `gait_generator: ros__parameters:`"),
        ("other_node: {ros__parameters: {gait: x}}", "top-level keys: ['other_node']"),
        (
            "gait_generator: {ros__parameters: {gait: x, speed: 3}}",
            "unknown gait_generator parameters ['speed']",
        ),
        ("gait_generator: {ros__parameters: {gait: [}", "not valid YAML"),
    ],
)
def test_bad_parameter_files(tmp_path, content, needle):
    f = tmp_path / "bad.yaml"
    f.write_text(content)
    with pytest.raises(TrialError, match=None) as err:
        load_parameter_file(f)
    assert needle in str(err.value) and str(f) in str(err.value)


def test_plan_validation(tmp_path):
    with pytest.raises(TrialError, match="cycles must be an integer >= 1"):
        TrialPlan(gait="g", parameters={}, output_dir=tmp_path, cycles=0)
    with pytest.raises(TrialError, match="repeats"):
        TrialPlan(gait="g", parameters={}, output_dir=tmp_path, repeats=-1)
    with pytest.raises(TrialError, match="no gait given"):
        make_plan(tmp_path)


def test_gait_state_view_counts_cycles():
    v = GaitStateView()
    feed = [("idle", 0), ("ramp_in", 0), ("running", 0), ("running", 1), ("running", 2)]
    for state, cycle in feed:
        v.update({"state": state, "cycle": str(cycle), "phase": "0.5", "period_s": "1.0"})
    assert not v.cycles_done(3) and v.cycles_done(2)  # running cycle 2: two are complete
    v.update({"state": "ramp_out", "cycle": "2"})
    assert v.cycles_done(3) and not v.cycles_done(4)
    v.reset_run()
    assert not v.cycles_done(1)


# ----------------------------------------------------------------------------- against ROS
def gait_node_cmd(tmp_path: Path) -> list[str]:
    pfile = tmp_path / "gait.yaml"
    pfile.write_text(
        yaml.safe_dump(
            {
                "gait_generator": {
                    "ros__parameters": {
                        "gait": "sparse_ellipse",
                        "period_s": 0.6,
                        "allow_below_min_period": True,  # plumbing at a short period
                        "ramp_s": 0.2,
                        "rate_hz": 50.0,
                    }
                }
            }
        )
    )
    return [
        str(installed_executable("oal_gait", "gait_generator")),
        "--ros-args",
        "--params-file",
        str(pfile),
    ]


#: these tests run the gait generator alone: no driver, no mocap bridge
BENCH = ("--allow-missing", "driver", "--allow-missing", "mocap")


def oal_trial(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "oal_bringup.cli", "trial", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=dict(os.environ),
    )


@pytest.mark.ros
@pytest.mark.slow
def test_trials_against_the_gait_generator(tmp_path):
    out = tmp_path / "bags"
    date = time.strftime("%Y%m%d", time.gmtime())
    existing = out / f"{date}_travelling_wave_single_post_1"
    existing.mkdir(parents=True)
    (existing / "keep.txt").write_text("an earlier trial")
    with running(gait_node_cmd(tmp_path), env=workspace_env()) as gait:
        res = oal_trial(
            "travelling_wave",
            "--output-dir",
            str(out),
            "--arena",
            "single_post",
            "--cycles",
            "2",
            "--repeats",
            "2",
            "--settle",
            "0.1",
            "--tail",
            "0.3",
            "--json",
            *BENCH,
        )
        assert res.returncode == 0, res.stderr
        assert gait.poll() is None
    trials = json.loads(res.stdout)["trials"]
    assert [Path(t["bag"]).name for t in trials] == [
        f"{date}_travelling_wave_single_post_{n}" for n in (2, 3)
    ]
    assert (existing / "keep.txt").read_text() == "an earlier trial"
    for t in trials:
        bag = Path(t["bag"])
        contents = read_bag(bag, topics=["gait_state", "joint_commands"])
        states = [
            {kv.key: kv.value for kv in s.values}
            for _, m in contents.messages["/gait_state"]
            for s in m.status
            if s.name == "gait_generator"
        ]
        seq = [s["state"] for s in states]
        # recorded from the straight pose: idle, ramp in, run, ramp out, idle again
        assert seq[0] == "idle" and seq[-1] == "idle"
        assert "ramp_in" in seq and "ramp_out" in seq
        assert {s["gait"] for s in states if s["state"] == "running"} == {"travelling_wave"}
        running_cycles = {int(s["cycle"]) for s in states if s["state"] == "running"}
        # the generator may emit one 'running' sample exactly on the end boundary (cycle 2, phase 0)
        # before its ramp-out; only cycles 0 and 1 ran
        boundary = [s for s in states if s["state"] == "running" and int(s["cycle"]) >= 2]
        assert running_cycles - {2} == {0, 1} and all(float(s["phase"]) == 0.0 for s in boundary), boundary
        assert {float(s["period_s"]) for s in states} == {0.6}
        cmds = contents.messages["/joint_commands"]
        assert len(cmds) > 50 and list(cmds[0][1].name) == [
            "joint_1",
            "joint_3",
            "joint_5",
            "joint_7",
            "joint_9",
            "joint_11",
        ]
        assert max(abs(p) for p in cmds[0][1].position) == 0.0  # straight start pose
        side = yaml.safe_load((bag / "trial.yaml").read_text())
        assert side["gait"]["name"] == "travelling_wave"
        assert side["gait"]["parameters"] == {"gait": "travelling_wave", "cycles": 2}
        assert side["arena"]["name"] == "single_post" and side["end_time_ns"] > side["start_time_ns"]
        assert side["cycles"] == 2 and side["repeat"] == t["repeat"]
        assert side["complete"] is True and side["aborted"] is None
        assert side["checks_skipped"] == ["driver", "mocap"]


@pytest.mark.ros
def test_trial_without_gait_generator_is_a_clear_error(tmp_path):
    res = oal_trial("travelling_wave", "--output-dir", str(tmp_path / "bags"), "--repeats", "1", timeout=60)
    assert res.returncode == 1
    assert "no gait_state from gait_generator within 5 s: is the gait generator running?" in res.stderr
    assert not any((tmp_path / "bags").glob("*")) if (tmp_path / "bags").exists() else True


@pytest.mark.ros
def test_rejected_gait_parameters_stop_before_recording(tmp_path):
    with running(gait_node_cmd(tmp_path), env=workspace_env()):
        res = oal_trial("no_such_gait", "--output-dir", str(tmp_path / "bags"), "--repeats", "1", *BENCH)
    assert res.returncode == 1
    # one atomic set (all of the trial's values or none): the node's reason names the gait
    why = "gait_generator rejected ['cycles', 'gait'] (none applied): unknown gait 'no_such_gait'"
    assert why in res.stderr
    assert not (tmp_path / "bags").exists() or not any((tmp_path / "bags").iterdir())


def test_unknown_arena_is_refused_before_anything_runs(tmp_path):
    res = oal_trial("travelling_wave", "--output-dir", str(tmp_path / "bags"), "--arena", "nope", timeout=60)
    assert res.returncode == 1
    assert "oal trial: error: arena: no arena 'nope'" in res.stderr and "known arenas:" in res.stderr
    assert not (tmp_path / "bags").exists()


@pytest.mark.ros
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_trial_stops_the_gait_and_closes_the_bag(tmp_path, sig):
    out = tmp_path / "bags"
    with running(gait_node_cmd(tmp_path), env=workspace_env()):
        proc = start_oal_trial("travelling_wave", out, 50, 3, *BENCH)
        try:
            first = proc.stdout.readline()  # "trial 1/3: ..." once the recorder receives data
            assert first.startswith("trial 1/3: travelling_wave for 50 cycles"), first
            time.sleep(1.0)  # the gait is running now (ramp 0.2 s, period 0.6 s)
            proc.send_signal(sig)
            sout, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert proc.returncode == 130, err
    assert "trial 1 interrupted" in sout and "is incomplete" in sout and "Traceback" not in err
    (bag,) = list(out.iterdir())  # the first trial only
    contents = read_bag(bag, topics=["gait_state"])
    states = [
        {kv.key: kv.value for kv in s.values}
        for _, m in contents.messages["/gait_state"]
        for s in m.status
        if s.name == "gait_generator"
    ]
    assert "running" in [s["state"] for s in states]
    assert max(int(s["cycle"]) for s in states if s["state"] == "running") < 10  # stopped long before 50
    assert states[-1]["state"] in ("ramp_out", "idle")  # the runner stopped the gait
    side = yaml.safe_load((bag / "trial.yaml").read_text())
    assert side["end_time_ns"] is not None  # the recorder closed the bag
    assert side["complete"] is False and side["aborted"].startswith("interrupted (KeyboardInterrupt")
    assert not (bag / ".partial").exists()
