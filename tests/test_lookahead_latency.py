"""The look-ahead's stated planning latency (issue 20): the predictor plans for a switch at t_apply from the
state it predicts then, the batch closed loop switches at t_apply, bad latencies are one clear error."""

from __future__ import annotations

import math
import os
import time
from dataclasses import replace

import numpy as np
import pytest

from oal_control.controller import ControllerError, DecisionSettings
from oal_control.controller_settings import PARAMETERS, settings_from_parameters
from oal_control.decision import DecisionError, GaitRequest
from oal_control.decision_codec import DecisionRecord, decode_decision, encode_decision
from oal_control.lookahead import Candidate, LookaheadError, PlanState
from oal_description.arena import load_arena
from oal_description.chain import start_frame_displacement
from oal_description.params import ParameterError
from oal_description.robot import load_robot
from oal_gait.gaits.library import find_gait
from oal_gait.gaits.schedule import GaitSchedule, Motion
from oal_sim.closed_loop import closed_loop_trial
from oal_sim.lookahead import LookaheadSettings, QuasiStaticPredictor, step_schedule
from oal_sim.world import World

ROBOT = load_robot()
BL = ROBOT.body_length_m
PERIOD, SPC = 16.0, 20
SPC_LOOP = 10  # the batch loop test: coarse steps, a cheap trial


def _world_at_decision() -> tuple[World, GaitSchedule, float, float]:
    """A world stepped by the generator's own schedule (ramp, then the gait) to a decision point."""
    arena = load_arena("sparse_posts", ROBOT, seed=1)
    world = World(ROBOT, arena)
    dt = PERIOD / SPC
    n_ramp = SPC // 2
    t0 = -n_ramp * dt
    motion = Motion.make(find_gait("head_contact_left_ellipse"), PERIOD)
    sched = GaitSchedule(motion, cycles=3, ramp_s=n_ramp * dt, speed_limit_rad_s=world.speed_limit)
    sched.switch(motion, t0, phase=0.5, direction=1)
    assert sched.start(t0)[0]
    world.set_shape(sched.sample(t0).positions)
    world.state.t = t0
    k_decide = n_ramp + 3  # three steps into the first cycle
    for k in range(k_decide):
        step_schedule(world, sched, t0 + k * dt, t0 + (k + 1) * dt, dt)
    return world, sched, t0 + k_decide * dt, dt


def test_the_predicted_stay_state_at_t_apply_is_what_the_world_does_and_so_is_a_switch_there():
    world, sched, tk, dt = _world_at_decision()
    world.set_shape(world.state.r.copy())  # the predictor's start: the servos holding the perceived shape
    world.state.xi = np.zeros(3)
    s = sched.sample(tk)
    state = PlanState(t=tk, period_s=PERIOD, pose=world.state.pose.copy(), shape=world.state.r.copy(),
                      gait=s.gait, gait_phase=float(s.gait_phase), direction=s.direction,
                      posts=world.arena.posts.copy())
    delay = 0.5 * PERIOD
    pred = QuasiStaticPredictor(ROBOT, world.arena, LookaheadSettings(steps_per_cycle=SPC))
    pose, r, t_apply = pred.predict_stay(state, delay)
    assert t_apply == pytest.approx(tk + delay)
    # the world itself, stepped on by the generator's schedule (not the rebuilt one) over the latency
    m = round(delay / dt)
    for k in range(m):
        step_schedule(world, sched, tk + k * dt, tk + (k + 1) * dt, dt)
    np.testing.assert_allclose(pose, world.state.pose, atol=1e-6)
    np.testing.assert_allclose(r, world.state.r, atol=1e-6)
    assert float(np.hypot(*(pose[:2] - state.pose[:2]))) > 0.01 * BL  # it did move over the latency
    # a candidate switched in at t_apply: predicted as the world runs the generator's switch there
    cand = Candidate("refined_link2_left", 0.0, 1)
    (p,) = pred.predict(state, [cand], delay_s=delay)
    sched.switch(Motion.make(find_gait(cand.gait), PERIOD), t_apply, phase=cand.phase, direction=1)
    start = world.state.pose.copy()
    for k in range(SPC):
        step_schedule(world, sched, t_apply + k * dt, t_apply + (k + 1) * dt, dt)
    actual = float(start_frame_displacement(start, world.state.pose)[0]) / BL
    assert p.forward_bl == pytest.approx(actual, abs=1e-6)


def test_the_batch_closed_loop_switches_at_t_apply_a_stated_latency_after_the_decision():
    arena = load_arena("sparse_posts", ROBOT, seed=1)
    st = DecisionSettings.for_planner("lookahead")
    assert st.decisions_per_cycle == 2 and st.delay_cycles == 0.5  # the node's defaults
    st = replace(st, lookahead_gaits=("refined_link2_left",), lookahead_phases=(0.0,),
                 lookahead_margin_bl=0.0)
    cheap = LookaheadSettings(horizon_cycles=0.5, steps_per_cycle=SPC_LOOP)
    run = closed_loop_trial(ROBOT, World(ROBOT, arena), "lab", "travelling_wave", PERIOD, 1, SPC_LOOP, 0.0,
                            settings=st, lookahead=cheap)
    assert run.decisions, "no look-ahead decision in a cycle"
    applied = [d for d in run.decisions if d.apply_at <= run.record.t[-1] + 1e-9]
    assert applied and len(run.applied_t) == len(applied)
    for d, ta in zip(applied, run.applied_t, strict=True):
        assert d.t_apply == pytest.approx(d.t + 0.5 * PERIOD)
        assert ta == pytest.approx(d.t_apply, abs=1e-9)  # on the step grid: exactly at t_apply
    summary = run.summary(BL)
    assert summary["decisions"][0]["t_apply"] == pytest.approx(applied[0].t_apply)
    assert summary["switches_applied_t"] == pytest.approx(run.applied_t)
    # the command follows the running gait until t_apply and blends away from it only then
    t = run.record.t
    i_dec = int(np.argmin(np.abs(t - applied[0].t)))
    i_app = int(np.argmin(np.abs(t - applied[0].t_apply)))
    tw = Motion.make(find_gait("travelling_wave"), PERIOD)
    phase0 = float(run.record.t[i_dec] / PERIOD)  # the wave entered at phase 0 at t = 0
    for i in range(i_dec, i_app + 1):
        expected = tw.angles((phase0 + (t[i] - t[i_dec]) / PERIOD) % 1.0)
        np.testing.assert_allclose(run.record.command[i], expected, atol=0.02)
    # a latency of two decision intervals: one look-ahead at a time, the point in between is skipped
    two = closed_loop_trial(ROBOT, World(ROBOT, arena), "lab", "travelling_wave", PERIOD, 1, SPC_LOOP, 0.0,
                            settings=replace(st, lookahead_delay_cycles=1.0), lookahead=cheap)
    assert two.decisions and two.decisions[0].t_apply == pytest.approx(two.decisions[0].t + PERIOD)
    assert two.skipped >= 1 and two.summary(BL)["decision_points_skipped"] == two.skipped
    assert all(b.t >= a.apply_at - 1e-9 for a, b in zip(two.decisions, two.decisions[1:], strict=False))


def test_bad_planning_latencies_are_one_clear_error():
    for bad in (-0.1, math.nan, 2.5, True, "half"):
        with pytest.raises(ControllerError, match="lookahead_delay_cycles must be a number of cycles in"):
            DecisionSettings(planner="lookahead", lookahead_delay_cycles=bad)  # type: ignore[arg-type]
    assert DecisionSettings(lookahead_delay_cycles=0).delay_cycles == 0.0  # the zero-latency upper bound
    assert DecisionSettings(decisions_per_cycle=4).delay_cycles == 0.25  # default: one decision interval
    base = {p.name: p.default for p in PARAMETERS}
    with pytest.raises(ParameterError, match="lookahead_delay_cycles"):
        settings_from_parameters({**base, "post_map_file": "sparse_posts", "lookahead_delay_cycles": -0.5},
                                 ROBOT)
    with pytest.raises(ParameterError, match="lookahead_delay_cycles"):
        settings_from_parameters({**base, "post_map_file": "sparse_posts", "lookahead_delay_cycles": 3.0},
                                 ROBOT)
    with pytest.raises(ParameterError, match="lookahead_gaits: .*unknown gait 'moonwalk'"):
        settings_from_parameters({**base, "post_map_file": "sparse_posts", "lookahead_gaits": ["moonwalk"]},
                                 ROBOT)
    s = settings_from_parameters({**base, "post_map_file": "sparse_posts", "planner": "lookahead",
                                  "lookahead_delay_cycles": 1.0, "lookahead_gaits": ["travelling_wave"],
                                  "lookahead_phases": [0.25]}, ROBOT)
    assert s.decision.delay_cycles == 1.0 and s.decision.lookahead_gaits == ("travelling_wave",)
    assert s.decision.lookahead_phases == (0.25,)
    assert settings_from_parameters({**base, "post_map_file": "sparse_posts", "planner": "lookahead"},
                                    ROBOT).decision.delay_cycles == 0.5
    with pytest.raises(DecisionError, match="t_apply must be finite and >= t"):
        GaitRequest("travelling_wave", 0.0, 1, None, "x", 5.0, t_apply=4.0)
    state = PlanState(t=0.0, period_s=PERIOD, pose=np.zeros(3), shape=np.zeros(len(ROBOT.yaw_joint_names)),
                      gait="travelling_wave", gait_phase=0.0, direction=1, posts=np.zeros((0, 2)))
    pred = QuasiStaticPredictor(ROBOT, load_arena("sparse_posts", ROBOT, seed=1))
    with pytest.raises(LookaheadError, match="delay_s must be a finite number >= 0"):
        pred.predict(state, [None], delay_s=-1.0)


def test_the_decision_record_carries_t_apply_and_reads_older_records():
    rec = DecisionRecord(12.5, "refined_link1_left", 1.25, 1, "", "look-ahead", "lab", "sent", t_apply=20.5)
    kv = dict(encode_decision(rec))
    assert kv["t_apply"] == "20.5" and decode_decision(kv) == rec
    old = {k: v for k, v in kv.items() if k != "t_apply"}  # a bag recorded before the key existed
    assert decode_decision(old).t_apply is None


def test_a_plan_in_the_worker_process_is_applied_at_t_apply_and_a_late_one_is_dropped_and_said():
    """The node's hand-off (oal_control.plan_worker) with the real worker process and predictor: a plan
    finished before its t_apply is held and due at t_apply; one finished after it is dropped with the
    line the node puts on diagnostics; closing leaves no process behind."""
    from oal_control.controller import Controller
    from oal_control.plan_worker import DeferredLookahead, PlanWorker
    from oal_sim.world import World as _World

    arena = load_arena("sparse_posts", ROBOT, seed=1)
    st = replace(DecisionSettings.for_planner("lookahead"), lookahead_gaits=("head_contact_left_ellipse",),
                 lookahead_phases=(0.0,), lookahead_margin_bl=0.0, lookahead_delay_cycles=1.0,
                 lookahead_allow_below_min_period=True)  # a 4 s period: the plumbing, not the gait
    ctrl = Controller(ROBOT, st, arena, "lab", defer_lookahead=True)
    markers = _World(ROBOT, arena).markers()
    T = 4.0

    def job_at(t: float, phase: float):
        cycle = int(t // T)
        ctrl.on_midline(t - 0.01, markers, True)
        before = (phase - 0.01) % 1.0
        ctrl.on_gait_state(t - 0.01, "travelling_wave", cycle - (phase == 0.0), before, True,
                           gait_phase=before, direction=1, period_s=T)
        ctrl.on_midline(t, markers, True)
        ctrl.on_gait_state(t, "travelling_wave", cycle, phase, True, gait_phase=phase, direction=1,
                           period_s=T)
        assert ctrl.decide(t) is None  # deferred: no request yet, the snapshot waits
        job = ctrl.take_job()
        assert job is not None and job.t_apply == pytest.approx(t + T)
        return job

    worker = PlanWorker("quasistatic", ROBOT, arena)
    pid = worker.pid
    try:
        d = DeferredLookahead(worker, ctrl, tick_s=0.05)
        assert d.hand_off(job_at(8.0, 0.0), 0.0) is None
        assert "still planning" in (d.hand_off(job_at(10.0, 0.5), 0.0) or "") and d.busy_skips == 1
        result_line = None
        for _ in range(600):  # the plan (seconds of CPU) in the other process
            result_line = d.collect(now=10.2)
            if d.job is None:
                break
            time.sleep(0.1)
        assert result_line is None and d.plans == 1 and d.cpu_s > 0
        req = d.ready
        assert req is not None and req.t == 8.0 and req.t_apply == pytest.approx(12.0)
        assert d.due(11.9) is None and d.due(12.0) is req and d.ready is None
        assert ctrl.decisions[-1] is req and "look-ahead" in req.reason
        # the same decision planned again, collected after its t_apply: dropped, said, counted
        assert d.hand_off(job_at(20.0, 0.0), 0.0) is None
        while d.job is not None:
            line = d.collect(now=24.5)
        assert line is not None and line.startswith("look-ahead late by 0.50 s, plan dropped"), line
        assert d.late == 1 and d.ready is None and d.status(T)["plans_late_dropped"] == "1"
        assert d.status(T)["planning_latency_s"] == "4.000"
    finally:
        worker.close()
    assert not worker.alive()
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # reaped: no zombie left
