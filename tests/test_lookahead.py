"""The look-ahead planner (issue 20): contract, controller logic, and that what it predicts happens."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from oal_control.controller import Controller, ControllerError, DecisionSettings
from oal_control.lookahead import Candidate, LookaheadError, PlanState, Prediction
from oal_description.arena import load_arena
from oal_description.robot import load_robot
from oal_gait.gaits.library import find_gait
from oal_gait.gaits.schedule import GaitSchedule, Motion, ScheduleError
from oal_sim.closed_loop import ClosedLoopError, closed_loop_trial
from oal_sim.lookahead import LookaheadSettings
from oal_sim.world import World

ROBOT = load_robot()
BL = ROBOT.body_length_m


def test_running_schedule_is_at_the_published_phase_and_full_amplitude():
    m = Motion.make(find_gait("travelling_wave"), 16.0)
    for d in (1, -1):
        s = GaitSchedule.running(m, 37.3, phase=0.3, direction=d)
        a = s.sample(37.3)
        assert a.state == "running" and a.envelope == 1.0 and a.direction == d
        assert a.gait_phase == pytest.approx(0.3)
        np.testing.assert_allclose(a.positions, m.angles(0.3), atol=1e-12)
        assert s.sample(41.3).gait_phase == pytest.approx((0.3 + d * 0.25) % 1.0)
    with pytest.raises(ScheduleError, match="phase must be a fraction"):
        GaitSchedule.running(m, 0.0, phase=1.5)


def test_bad_lookahead_input_is_one_clear_error():
    with pytest.raises(LookaheadError, match="phase must be in"):
        Candidate("travelling_wave", 1.0)
    with pytest.raises(LookaheadError, match="direction"):
        Candidate("travelling_wave", 0.0, 0)
    with pytest.raises(LookaheadError, match="horizon_cycles"):
        LookaheadSettings(horizon_cycles=0.0)
    with pytest.raises(ControllerError, match="planner must be one of"):
        DecisionSettings(planner="oracle")
    with pytest.raises(ControllerError, match="lookahead_entry"):
        DecisionSettings(lookahead_entry="random")
    arena = load_arena("sparse_posts", ROBOT, seed=1)
    with pytest.raises(ControllerError, match="needs a predictor"):
        Controller(ROBOT, DecisionSettings(planner="lookahead"), arena, "lab")
    with pytest.raises(ClosedLoopError, match="planner must be one of"):
        closed_loop_trial(ROBOT, World(ROBOT, arena), "lab", "travelling_wave", 16.0, 1, 20, 0.0, planner="x")


class _Table:
    """A predictor that answers from a table (the controller's logic under test, not a model)."""

    horizon_cycles = 1.0

    def __init__(self, values: dict[tuple[str, int] | None, float]) -> None:
        self.values = values
        self.asked: list[Candidate | None] = []

    def predict(self, state: PlanState, candidates: list[Candidate | None], *,
                delay_s: float = 0.0) -> list[Prediction]:
        self.asked = list(candidates)
        self.delay_s = delay_s
        return [Prediction(self.values.get(None if c is None else (c.gait, c.direction), 0.0), 0.0, False)
                for c in candidates]


def _decide(pred: _Table, margin: float = 0.01) -> object:
    arena = load_arena("sparse_posts", ROBOT, seed=1)
    st = DecisionSettings(planner="lookahead", lookahead_gaits=("travelling_wave", "refined_link2_left"),
                          lookahead_margin_bl=margin)
    c = Controller(ROBOT, st, arena, "lab", predictor=pred)
    world = World(ROBOT, arena)
    gait = "head_contact_left_ellipse"
    c.on_midline(0.0, world.markers(), True)
    c.on_gait_state(0.0, gait, 0, 0.9, True, gait_phase=0.9, direction=1, period_s=16.0)
    c.on_midline(1.0, world.markers(), True)
    c.on_gait_state(1.0, gait, 1, 0.0, True, gait_phase=0.0, direction=1, period_s=16.0)
    return c.decide(1.0)


def test_lookahead_switches_to_the_best_prediction_only_beyond_the_margin():
    pred = _Table({None: 0.10, ("travelling_wave", 1): 0.30, ("refined_link2_left", 1): 0.20})
    req = _decide(pred)
    assert req is not None and req.gait == "travelling_wave" and "look-ahead" in req.reason
    # staying, both gaits at both entry phases, and the running gait reversed were all asked
    assert pred.asked[0] is None and len(pred.asked) == 1 + 2 * 2 + 1
    assert pred.asked[-1] == Candidate("head_contact_left_ellipse", 0.0, -1)
    assert _decide(_Table({None: 0.295, ("travelling_wave", 1): 0.30}), margin=0.01) is None
    rev = _decide(_Table({None: 0.0, ("head_contact_left_ellipse", -1): 0.1}))
    assert rev is not None and rev.direction == -1


def test_lookahead_candidates_are_the_gaits_valid_at_the_running_period():
    """A gait below its measured min_period_s (issue 22) is no candidate, since the generator would refuse
    it: at 16 s refined_link1_left (min 16 s) is one, arena_dense (no valid period) is not; at 8 s
    neither; with lookahead_allow_below_min_period both are."""
    arena = load_arena("sparse_posts", ROBOT, seed=1)
    world = World(ROBOT, arena)
    gaits = ("refined_link1_left", "arena_dense")
    for period, allow, want in ((16.0, False, {"refined_link1_left"}), (8.0, False, set()),
                                (8.0, True, set(gaits))):
        pred = _Table({})
        st = DecisionSettings(planner="lookahead", lookahead_gaits=gaits, lookahead_phases=(0.5,),
                              lookahead_delay_cycles=0.0, lookahead_allow_below_min_period=allow)
        c = Controller(ROBOT, st, arena, "lab", predictor=pred)
        for t, cycle, phase in ((0.0, 0, 0.9), (1.0, 1, 0.0)):
            c.on_midline(t, world.markers(), True)
            c.on_gait_state(t, "travelling_wave", cycle, phase, True, gait_phase=phase, period_s=period)
        c.decide(1.0)
        asked = {x.gait for x in pred.asked if x is not None and x.direction == 1}
        assert asked == want, (period, allow)


def test_a_lookahead_switch_runs_the_span_it_was_judged_over():
    """After a switch the next look-ahead decision waits lookahead_hold_cycles (the horizon the switch
    was judged over): a half-cycle receding horizon would otherwise re-enter a gait at the phase the
    last switch entered it at, every half cycle, and never run a whole predicted cycle."""
    arena = load_arena("sparse_posts", ROBOT, seed=1)
    world = World(ROBOT, arena)
    for hold, want in ((1.0, [0.0, 24.0, 48.0]), (0.0, [0.0, 8.0, 16.0, 24.0, 32.0])):
        # no planning latency: the loop below switches the gait at the decision point itself
        st = DecisionSettings(planner="lookahead", decisions_per_cycle=2, lookahead_hold_cycles=hold,
                              lookahead_gaits=("travelling_wave",), lookahead_phases=(0.5,),
                              lookahead_delay_cycles=0.0)
        c = Controller(ROBOT, st, arena, "lab", predictor=_Table({("travelling_wave", 1): 0.3}))
        made, gait, gphase = [], "head_contact_left_ellipse", 0.0
        for k in range(-1, 10):  # decision points every half cycle of a 16 s clock
            t = 8.0 * k
            c.on_midline(t, world.markers(), True)
            c.on_gait_state(t, gait, max(k, 0) // 2, 0.5 * (k % 2), True, gait_phase=gphase, direction=1,
                            period_s=16.0)
            req = c.decide(t)
            if req is not None:
                made.append(t)
                gait, gphase = req.gait, req.phase_cycles
            gphase = (gphase + 0.5) % 1.0  # the gait's phase at the next decision point
        # hold 1: at 8 s held; at 16 s the gait is back at the phase it was entered at (nothing to do);
        # at 24 s it is re-entered. Hold 0: re-entered at every decision point.
        assert made[:len(want)] == want
    with pytest.raises(ControllerError, match="lookahead_hold_cycles"):
        DecisionSettings(lookahead_hold_cycles=-1.0)


def test_lookahead_predicts_what_the_simulator_then_does():
    """The batch closed loop follows the schedule the generator runs; the look-ahead rebuilds it from the
    published state: the chosen candidate's predicted cycle is the cycle the simulator then runs."""
    robot, spc = ROBOT, 20
    arena = load_arena("sparse_posts", robot, seed=1)
    st = DecisionSettings(planner="lookahead", lookahead_gaits=("refined_link2_right", "refined_link1_right"),
                          lookahead_phases=(0.0, 0.5), lookahead_margin_bl=0.0,
                          lookahead_delay_cycles=0.0)  # no planning latency: the batch upper bound
    run = closed_loop_trial(robot, World(robot, arena), "lab", "travelling_wave", 16.0, 1, spc, 0.0,
                            settings=st, lookahead=LookaheadSettings(steps_per_cycle=spc))
    first = run.decisions[0]
    assert first.t == pytest.approx(0.0) and first.gait != "travelling_wave"
    predicted = float(first.reason.split("predicts ")[1].split(" ")[0])
    staying = float(first.reason.split("staying ")[1].split(",")[0])
    actual = float(run.record.displacement_per_cycle()[0, 0]) / BL
    assert actual == pytest.approx(predicted, abs=2e-3)
    assert predicted > staying  # and the post helps: the switch beats the open-loop gait there
    assert math.isfinite(run.lookahead_solves) and run.lookahead_solves > 0


def test_the_node_finds_the_predictor_by_name_and_refuses_an_unknown_one():
    from oal_control.controller_settings import settings_from_parameters
    from oal_control.lookahead import empty_post_map, load_predictor
    from oal_sim.lookahead import QuasiStaticPredictor

    s = settings_from_parameters({"planner": "lookahead", "post_map_file": "sparse_posts"}, ROBOT)
    assert s.decision.planner == "lookahead" and s.decision.decisions_per_cycle == 2
    assert s.predictor == "quasistatic"
    assert isinstance(load_predictor("quasistatic", ROBOT, empty_post_map(ROBOT)), QuasiStaticPredictor)
    with pytest.raises(LookaheadError, match="'mujoco' is not installed; installed: quasistatic"):
        load_predictor("mujoco", ROBOT, empty_post_map(ROBOT))


def test_lookahead_goes_home_when_staying_makes_no_progress():
    """lookahead_home: staying predicted to advance less than no_progress_bl with no candidate beating it by
    the margin -> back to the trial's first gait (the home gait), if predicted no worse than staying; never
    when staying advances, when home is worse, or when home is what runs."""
    arena = load_arena("sparse_posts", ROBOT, seed=1)
    world = World(ROBOT, arena)
    home, other = "refined_link2_right", "refined_link1_right"

    def decide(values: dict[tuple[str, int] | None, float], running: str, on: bool = True) -> object:
        st = DecisionSettings(planner="lookahead", lookahead_gaits=(home, other), lookahead_home=on,
                              lookahead_delay_cycles=0.0)
        c = Controller(ROBOT, st, arena, "lab", predictor=_Table(values))
        c.on_midline(0.0, world.markers(), True)
        c.on_gait_state(0.0, home, 0, 0.9, True, gait_phase=0.9, period_s=16.0)  # the trial's first gait
        c.on_midline(1.0, world.markers(), True)
        c.on_gait_state(1.0, running, 1, 0.0, True, gait_phase=0.0, period_s=16.0)
        return c.decide(1.0)

    stuck = {None: 0.005, (home, 1): 0.03, (other, 1): 0.04}  # nothing beats staying by 0.05 BL
    req = decide(stuck, other)
    assert req is not None and req.gait == home and "staying makes no progress: home gait" in req.reason
    assert decide(stuck, other, on=False) is None  # off: the margin rules
    assert decide({**stuck, None: 0.025}, other) is None  # staying advances
    assert decide({**stuck, (home, 1): 0.0}, other) is None  # home predicted worse than staying
    assert decide(stuck, home) is None  # home runs already: no re-entry at another phase


def test_a_plan_made_during_a_blend_starts_from_that_blend():
    """A switch blends out of the old gait over a quarter period or more, and the look-ahead plans right at
    its switches: rebuilt as the new gait at full amplitude, its commands were off by up to 1.8 rad over
    the latency (sparse design seed 1). With BlendFrom the predicted state at t_apply is the one the
    generator's own schedule drives the world to."""
    from oal_control.lookahead import BlendFrom
    from oal_sim.lookahead import QuasiStaticPredictor, step_schedule

    period, t_switch, t, delay = 16.0, 5.0, 6.0, 8.0
    arena = load_arena("sparse_posts", ROBOT, seed=1)
    a, b = (Motion.make(find_gait(g), period) for g in ("arena_sparse", "refined_link2_left"))
    world = World(ROBOT, arena)
    gen = GaitSchedule.running(a, 0.0, phase=0.3, speed_limit_rad_s=world.speed_limit)
    gen.switch(b, t_switch, phase=0.5, direction=1)
    now = gen.sample(t)
    assert 0.0 < now.blend < 1.0  # mid-blend
    world.set_shape(now.positions)
    world.state.t = t
    bf = BlendFrom("arena_sparse", (0.3 + t_switch / period) % 1.0, 1, t_switch)
    state = PlanState(t=t, period_s=period, pose=world.state.pose.copy(), shape=world.state.r.copy(),
                      gait="refined_link2_left", gait_phase=float(now.gait_phase), direction=1,
                      posts=arena.posts, blend_from=bf)
    pred = QuasiStaticPredictor(ROBOT, replace(arena, walls=np.zeros((0, 2, 2))))
    pose, shape, _ = pred.predict_stay(state, delay)
    dt, sb = period / 50, None  # the predictor's 50 steps per cycle
    for k in range(int(round(delay / dt))):
        _, sb = step_schedule(world, gen, t + k * dt, t + (k + 1) * dt, dt, sb)
    np.testing.assert_allclose(pose, world.state.pose, atol=1e-6)  # m: the solver's warm starts differ
    np.testing.assert_allclose(shape, world.state.r, atol=1e-6)
    # without it: the new gait commanded at full amplitude at once
    pose_nb, shape_nb, _ = pred.predict_stay(replace(state, blend_from=None), delay)
    assert float(np.max(np.abs(shape_nb - world.state.r))) > 1e-3 or float(
        np.hypot(*(pose_nb[:2] - world.state.pose[:2]))) > 1e-4


def test_the_controller_dates_the_generators_last_switch():
    """Between two running states a new gait (or direction, or a phase off its clock) is a switch: the plan
    state carries what it switched from, the old gait's phase run on to the switch, for a period."""
    from oal_control.lookahead import BlendFrom

    arena = load_arena("sparse_posts", ROBOT, seed=1)
    world = World(ROBOT, arena)
    pred = _Table({})
    seen: list[PlanState] = []
    orig = pred.predict

    def keep(state: PlanState, candidates: list[Candidate | None], *,
             delay_s: float = 0.0) -> list[Prediction]:
        seen.append(state)
        return orig(state, candidates, delay_s=delay_s)

    pred.predict = keep  # type: ignore[method-assign]
    st = DecisionSettings(planner="lookahead", lookahead_gaits=("travelling_wave",), lookahead_phases=(0.5,),
                          lookahead_delay_cycles=0.0, decisions_per_cycle=2)
    c = Controller(ROBOT, st, arena, "lab", predictor=pred)
    feed = [(0.0, "travelling_wave", 0, 0.9, 0.9), (1.6, "travelling_wave", 1, 0.0, 0.0),
            (6.4, "refined_link2_left", 1, 0.3, 0.7), (8.0, "refined_link2_left", 1, 0.5, 0.8)]
    for t, gait, cycle, phase, gphase in feed:
        c.on_midline(t, world.markers(), True)
        c.on_gait_state(t, gait, cycle, phase, True, gait_phase=gphase, period_s=16.0)
        c.decide(t)
    assert seen[0].blend_from is None  # no switch yet
    bf = seen[-1].blend_from
    assert isinstance(bf, BlendFrom) and bf.gait == "travelling_wave" and bf.direction == 1
    assert bf.t == 6.4 and bf.gait_phase == pytest.approx(0.3)  # 0.0 + 4.8 s / 16 s
    c.on_gait_state(30.0, "refined_link2_left", 2, 0.875, True, gait_phase=0.175, period_s=16.0)
    c.on_midline(32.0, world.markers(), True)
    c.on_gait_state(32.0, "refined_link2_left", 3, 0.0, True, gait_phase=0.3, period_s=16.0)
    c.decide(32.0)
    assert seen[-1].blend_from is None  # a period after the switch: the gait runs on its own
