"""The ROS-against-batch comparison's plumbing (issue 20): the look-ahead's plan log (node and batch write
one record), the batch's displacement metric measured from a bag's midline, the batch open loop of the
generator's schedule (the comparison's floor: no controller)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from oal_control.controller import DecisionSettings
from oal_control.lookahead import Candidate, LookaheadJob, PlanState, Prediction
from oal_control.plan_log import LoggedPredictor, PlanLog, PlanLogError, compare_plans, read_plan_log
from oal_control.plan_worker import rebase_job
from oal_description.arena import load_arena
from oal_description.chain import Chain, start_frame_displacement
from oal_description.robot import load_robot
from oal_gait.gaits.library import find_gait
from oal_sim.closed_loop import ClosedLoopConfig, closed_loop_trial, run_closed_loop
from oal_sim.lookahead import LookaheadSettings
from oal_sim.world import ShapeDrive, World, simulate_gait
from oal_tracking.midline import markers_on_chain
from oal_tracking.trials.metrics import Cycle, MidlineSeries
from oal_tracking.trials.start_frame import StartFrameError, start_frame_displacement_per_cycle_bl

ROBOT = load_robot()


class _Fixed:
    """A predictor that says the same for every state: candidate k goes k / 10 BL per cycle."""

    horizon_cycles = 1.0

    def predict(self, state: PlanState, candidates: list[Candidate | None], *,
                delay_s: float = 0.0) -> list[Prediction]:
        return [Prediction(forward_bl=0.1 * k, turn_rad=0.0, jammed=False) for k in range(len(candidates))]


def _state(t: float, phase: float) -> PlanState:
    return PlanState(t=t, period_s=16.0, pose=np.array([0.1, -0.2, 0.3]), shape=np.linspace(-0.5, 0.5, 6),
                     gait="travelling_wave", gait_phase=phase, direction=1, posts=np.array([[0.3, 0.1]]))


def test_a_logged_plan_reads_back_with_its_state_candidates_and_predictions(tmp_path: Path) -> None:
    log = PlanLog(tmp_path / "sub" / "plans.jsonl", "batch")
    pred = LoggedPredictor(_Fixed(), log)
    cands: list[Candidate | None] = [None, Candidate("sparse_ellipse", 0.5, 1)]
    got = pred.predict(_state(2.0, 0.125), cands, delay_s=8.0)
    log.close()
    (rec,) = read_plan_log(tmp_path / "sub" / "plans.jsonl")
    assert rec["source"] == "batch" and rec["t"] == 2.0 and rec["t_apply"] == 10.0 and rec["t_decided"] == 2.0
    assert rec["candidates"] == [None, ["sparse_ellipse", 0.5, 1]]
    assert rec["forward_bl"] == [p.forward_bl for p in got] and rec["posts"] == [[0.3, 0.1]]
    assert rec["tick"] == -1 and math.isnan(rec["clock_cycles"])  # no controller attached
    with pytest.raises(PlanLogError, match="written after close"):
        log.write(LookaheadJob(_state(0.0, 0.0), cands, 0.0), got)


def test_plan_log_errors_are_one_line(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(PlanLogError, match="cannot write"):
        PlanLog(tmp_path / "f" / "plans.jsonl", "node")
    (tmp_path / "bad.jsonl").write_text('{"t": 1}\nnot json\n')
    with pytest.raises(PlanLogError, match="line 2: not JSON"):
        read_plan_log(tmp_path / "bad.jsonl")


def test_compare_plans_says_the_phase_pose_and_prediction_differences(tmp_path: Path) -> None:
    log = PlanLog(tmp_path / "p.jsonl", "x")
    cands: list[Candidate | None] = [None, Candidate("sparse_ellipse", 0.0, 1)]
    a, b = _state(100.0, 0.99), replace(_state(0.0, 0.01), pose=np.array([0.1, -0.197, 0.31]))
    log.write(LookaheadJob(a, cands, 8.0), _Fixed().predict(a, cands), t_decided=100.04)
    log.write(LookaheadJob(b, cands, 8.0), _Fixed().predict(b, cands))
    log.close()
    ra, rb = read_plan_log(tmp_path / "p.jsonl")
    d = compare_plans(ra, rb)
    assert d["gait_phase_diff_cycles"] == pytest.approx(-0.02)  # across the wrap
    assert d["pose_diff_mm"] == pytest.approx(3.0) and d["heading_diff_rad"] == pytest.approx(-0.01)
    assert d["sensed_lag_s"] == (pytest.approx(0.04), 0.0)  # decided 40 ms after the perception
    assert d["best"][0] == (["sparse_ellipse", 0.0, 1], pytest.approx(0.1))


def test_a_job_is_dated_when_its_perception_was_measured_and_keeps_its_t_apply() -> None:
    cands: list[Candidate | None] = [None]
    job = LookaheadJob(_state(100.0, 0.001), cands, 8.0, tick=4)
    got = rebase_job(job, 99.968, max_lag_s=0.5)  # the midline 32 ms before the node's tick
    assert got.t == pytest.approx(99.968) and got.t_apply == pytest.approx(job.t_apply)
    assert got.state.gait_phase == pytest.approx(1.0 - 0.032 / 16.0 + 0.001)  # back across the wrap
    assert got.delay_s == pytest.approx(8.032) and got.tick == 4 and got.candidates is cands
    reversed_ = LookaheadJob(replace(_state(100.0, 0.5), direction=-1), cands, 8.0)
    assert rebase_job(reversed_, 99.84, 0.5).state.gait_phase == pytest.approx(0.51)  # runs backwards
    for t_sensed in (None, 100.0, 100.1, 99.0):  # none, not before, after, older than the bound: as it is
        assert rebase_job(job, t_sensed, max_lag_s=0.5) is job


def test_the_batch_closed_loop_logs_each_plan_at_the_controllers_tick_and_clock(tmp_path: Path) -> None:
    arena = load_arena("sparse_posts", ROBOT, seed=1)
    st = replace(DecisionSettings.for_planner("lookahead"), lookahead_gaits=("travelling_wave",),
                 lookahead_phases=(0.0,))
    path = tmp_path / "plans.jsonl"
    run = closed_loop_trial(ROBOT, World(ROBOT, arena), "lab", "travelling_wave", 16.0, 1, 10, 0.0,
                            settings=st, lookahead=LookaheadSettings(steps_per_cycle=8), plan_log=path)
    recs = read_plan_log(path)
    assert recs and len(recs) == len([r for r in recs if r["source"] == "batch"])
    # decision points every half cycle from cycle 0 (the ramp-in sets the clock): tick k at clock k / 2
    for r in recs:
        assert r["clock_cycles"] == pytest.approx(r["tick"] / 2, abs=1e-9)
        assert r["t"] == pytest.approx(16.0 * r["clock_cycles"])
        assert r["t_apply"] == pytest.approx(r["t"] + 8.0)
    assert recs[0]["tick"] == 0 and run.planner == "lookahead"


def test_the_start_frame_metric_from_a_midline_is_the_batch_metric_of_the_same_poses() -> None:
    chain = Chain.from_robot(ROBOT)
    s = np.asarray(ROBOT.marker_s_m)
    r = np.array([0.4, -0.3, 0.2, 0.5, -0.6, 0.1])
    poses = np.array([[0.0, 0.0, 0.3], [0.05, 0.02, 0.5], [0.07, 0.10, 1.4]])
    pts = np.stack([markers_on_chain(chain, r, g, s) for g in poses])
    ml = MidlineSeries(t=np.array([0.0, 16.0, 32.0]), points=pts, marker_s=s)
    cycles = [Cycle(0, 0.0, 16.0), Cycle(1, 16.0, 32.0)]
    got = start_frame_displacement_per_cycle_bl(ml, cycles, ROBOT)
    want = [start_frame_displacement(poses[k], poses[k + 1])[0] / ROBOT.body_length_m for k in range(2)]
    assert got == pytest.approx(want, abs=1e-6)
    with pytest.raises(StartFrameError, match="no midline frame within"):
        start_frame_displacement_per_cycle_bl(ml, [Cycle(0, 0.0, 20.0)], ROBOT)


def test_the_batch_open_loop_is_the_open_loop_trial_of_the_same_gait_and_ramp() -> None:
    """No controller: the generator's schedule (GaitSchedule, its ramp) drives the world as the open-loop
    simulator's own drive (ShapeDrive, simulate_gait: another code path) does."""
    arena = load_arena("free", ROBOT)
    cfg = ClosedLoopConfig(period_s=16.0, cycles=1, steps_per_cycle=16, start_gait="travelling_wave",
                           ramp_s=2.0)
    run = run_closed_loop(World(ROBOT, arena), None, cfg)
    s = run.summary(ROBOT.body_length_m)
    assert run.planner == "none" and s["decisions"] == [] and s["switches"] == []
    assert run.record.t[0] == pytest.approx(-2.0)  # the ramp given, in whole steps of 1 s
    drive = ShapeDrive(find_gait("travelling_wave").evaluator(), 16.0, 1.0, 2.0)
    rec = simulate_gait(World(ROBOT, arena, "coulomb", r0=drive.angles(np.array(-2.0))), drive, 1, 16)
    want = rec.summary(ROBOT.body_length_m)["displacement_per_cycle_bl"]
    assert s["displacement_per_cycle_bl"] == pytest.approx(want, abs=1e-8) and want[0] > 0.01
