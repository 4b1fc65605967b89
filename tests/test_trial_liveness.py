"""`oal trial` against a stack missing each component in turn, and streams that stop mid-trial.

The real gait generator and the real recorder run; the driver's and the bridge's streams come
from stand-ins publishing the same topics and types (joint_states, mocap/midline), so that each
can be left out, broken (a marker not valid) or stopped at a chosen moment.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from support.ros import installed_executable, private_node, running, start_oal_trial, workspace_env

pytestmark = pytest.mark.ros


def gait_cmd(tmp_path: Path) -> list[str]:
    pfile = tmp_path / "gait.yaml"
    pfile.write_text(yaml.safe_dump({"gait_generator": {"ros__parameters": {
        "gait": "sparse_ellipse", "period_s": 0.6, "ramp_s": 0.2, "rate_hz": 50.0,
        "allow_below_min_period": True}}}))  # plumbing at a short period
    return [
        str(installed_executable("oal_gait", "gait_generator")),
        "--ros-args",
        "--params-file",
        str(pfile),
    ]


class StandIns:
    """joint_states at 50 Hz (the driver) and mocap/midline at 60 Hz (the bridge), each optional."""

    def __init__(self, driver: bool = True, mocap: bool = True, invalid: tuple[int, ...] = ()) -> None:
        self.driver, self.mocap, self.invalid = driver, mocap, invalid
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def stop_driver(self) -> None:
        self.driver = False

    def __enter__(self) -> StandIns:
        started = threading.Event()

        def spin() -> None:
            from sensor_msgs.msg import JointState, PointCloud2, PointField

            from oal_tracking.midline_cloud import fill_midline_message, make_midline

            with private_node("stand_ins") as (node, executor):
                # a component left out has no publisher at all (as when its node is not running)
                js = node.create_publisher(JointState, "joint_states", 10) if self.driver else None
                ml = node.create_publisher(PointCloud2, "mocap/midline", 10) if self.mocap else None
                names = [f"joint_{k}" for k in range(1, 12)]
                frame = [0]

                def pub_js() -> None:
                    if self.driver and js is not None:
                        js.publish(JointState(name=names, position=[0.0] * 11))

                def pub_ml() -> None:
                    if self.mocap and ml is not None:
                        frame[0] += 1
                        valid = np.ones(8, bool)
                        valid[list(self.invalid)] = False
                        pos = np.column_stack([np.linspace(0, -0.7, 8), np.zeros(8), np.full(8, 0.02)])
                        msg = PointCloud2()
                        msg.header.frame_id = "world"
                        ml.publish(fill_midline_message(msg, make_midline(pos, valid, frame[0]), PointField))

                node.create_timer(0.02, pub_js)
                node.create_timer(1 / 60, pub_ml)
                started.set()
                while not self._stop.is_set():
                    executor.spin_once(timeout_sec=0.02)

        self._thread = threading.Thread(target=spin, daemon=True)
        self._thread.start()
        started.wait(10)
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(10)


def trial(out: Path, *extra: str, timeout: float = 90) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "oal_bringup.cli", "trial", "travelling_wave", "--output-dir", str(out),
           "--cycles", "2", "--repeats", "1", "--settle", "0.1", "--tail", "0.2", *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_trial_needs_driver_mocap_and_recorder(tmp_path):
    out = tmp_path / "bags"
    with running(gait_cmd(tmp_path), env=workspace_env()):
        with StandIns(driver=False, mocap=False):
            none = trial(out)
        with StandIns(driver=False):
            no_driver = trial(out)
        with StandIns(mocap=False):
            no_mocap = trial(out)
        with StandIns(invalid=(4,)):
            bad_marker = trial(out)
        with StandIns():
            blocked = tmp_path / "file"
            blocked.write_text("not a directory")
            no_recorder = trial(blocked)
            ok = trial(out)
    for res in (none, no_driver, no_mocap, bad_marker, no_recorder):
        assert res.returncode == 1 and res.stderr.startswith("oal trial: error: "), res.stderr
        assert "Traceback" not in res.stderr
    assert "not starting trial 1: driver: no joint_states received" in none.stderr
    assert "is ax12_driver running?" in none.stderr and "mocap: no mocap/midline received" in none.stderr
    assert "driver: no joint_states" in no_driver.stderr and "mocap:" not in no_driver.stderr
    assert "mocap: no mocap/midline" in no_mocap.stderr and "driver:" not in no_mocap.stderr
    assert "mocap: 7 of 8 markers valid (not valid: marker 5)" in bad_marker.stderr
    assert "recorder for" in no_recorder.stderr and "did not start" in no_recorder.stderr
    assert ok.returncode == 0, ok.stderr + ok.stdout
    # per-trial progress: start (with what is live), each cycle, done
    lines = [ln for ln in ok.stdout.splitlines() if ln.startswith("trial 1/1")]
    assert (
        lines[0].startswith("trial 1/1: travelling_wave for 2 cycles")
        and "live: driver, mocap, recorder" in lines[0]
    )
    assert "trial 1/1: cycle 1/2" in lines and "trial 1/1: cycle 2/2" in lines
    assert lines[-1].startswith("trial 1/1 done: 2 cycles")
    (bag,) = list(out.iterdir())  # the successful trial's; nothing was recorded for a refused one
    side = yaml.safe_load((bag / "trial.yaml").read_text())
    assert side["complete"] is True and side["aborted"] is None and side["checks_skipped"] == []


@pytest.mark.slow
def test_a_stream_that_stops_aborts_and_marks_the_trial(tmp_path):
    out = tmp_path / "bags"
    with running(gait_cmd(tmp_path), env=workspace_env()), StandIns() as streams:
        proc = start_oal_trial("travelling_wave", out, 30, 2)
        try:
            first = proc.stdout.readline()
            assert first.startswith("trial 1/2: travelling_wave for 30 cycles"), first
            time.sleep(1.0)
            streams.stop_driver()  # the driver dies mid-trial
            sout, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert proc.returncode == 1, err
    assert "trial 1/2 aborted: driver: joint_states stopped" in err and "has ax12_driver died?" in err
    (bag,) = list(out.iterdir())  # trial 2 never started
    side = yaml.safe_load((bag / "trial.yaml").read_text())
    assert side["complete"] is False and "joint_states stopped" in side["aborted"]
    assert side["end_time_ns"] is not None  # the recorder closed the bag


def _children(pid: int) -> list[int]:
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


@pytest.mark.slow
def test_a_recorder_that_dies_aborts_and_marks_the_trial(tmp_path):
    import os
    import signal

    out = tmp_path / "bags"
    with running(gait_cmd(tmp_path), env=workspace_env()), StandIns():
        proc = start_oal_trial("travelling_wave", out, 30, 1)
        try:
            assert proc.stdout.readline().startswith("trial 1/1: travelling_wave for 30 cycles")
            time.sleep(1.0)
            (recorder,) = _children(proc.pid)  # the trial's recorder, started by this oal trial
            os.kill(recorder, signal.SIGKILL)
            _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert proc.returncode == 1, err
    assert "trial 1/1 aborted: recorder exited with -9" in err
    (bag,) = list(out.iterdir())
    side = yaml.safe_load((bag / "trial.yaml").read_text())
    assert side["complete"] is False and side["aborted"].endswith("recorder exited with -9")
