"""The controller node's reading of the generator's clock (oal_control.generator_clock): its decision
points are the batch loop's, the first at the end of the ramp-in (issue 20: the node's first look-ahead
came a whole cycle late, so ROS and batch planned from different states)."""

from __future__ import annotations

import numpy as np
import pytest

from oal_control.controller import Controller, DecisionSettings
from oal_control.generator_clock import GeneratorClock
from oal_description.arena import load_arena
from oal_description.robot import load_robot
from oal_gait.gaits.library import find_gait
from oal_gait.gaits.schedule import GaitSchedule, Motion
from oal_gait.gaits.state_codec import RAMP_IN, GaitState

ROBOT = load_robot()
PERIOD = 16.0


def _controller() -> Controller:
    arena = load_arena("sparse_posts", ROBOT, seed=1)
    return Controller(ROBOT, DecisionSettings.for_planner("lookahead"), arena, "lab", defer_lookahead=True)


def _decision_points(publish, t_end: float, node_hz: float = 20.0) -> list[float]:
    """The controller's decision points (its clock, cycles) with the node's timer at node_hz reading a
    GeneratorClock fed by ``publish(t) -> [(stamp, GaitState), ...]`` (the messages up to t)."""
    ctrl, clock = _controller(), GeneratorClock()
    points = []
    for now in np.arange(-PERIOD, t_end, 1.0 / node_hz):
        for stamp, gs in publish(now):
            clock.update(stamp, gs)
        c = clock.at(now)
        if c is None:
            continue
        ctrl.on_gait_state(now, c.gait, c.cycle, c.phase, c.running, gait_phase=c.gait_phase,
                           direction=c.direction, period_s=c.period_s)
        if ctrl.skip():  # True: a decision point was due at this tick
            points.append(ctrl.clock_cycles)
    return points


def _generator(rate_hz: float = 50.0, state_hz: float = 10.0, lag_s: float = 0.0):
    """The gait generator's gait_state: its schedule (half-period ramp from t = -8 s, cycle 0 at t = 0)
    sampled at rate_hz, published at state_hz and on every change of state, each ``lag_s`` late."""
    motion = Motion.make(find_gait("head_contact_left_ellipse"), PERIOD)
    sched = GaitSchedule(motion, cycles=3, ramp_s=0.5 * PERIOD)
    sched.switch(motion, -0.5 * PERIOD, phase=0.0, direction=1)
    assert sched.start(-0.5 * PERIOD)[0]
    times = iter(np.arange(-0.5 * PERIOD, 3 * PERIOD, 1.0 / rate_hz))
    state = {"last": -np.inf, "state": "", "next": next(times)}

    def publish(now: float) -> list[tuple[float, GaitState]]:
        out = []
        while state["next"] + lag_s <= now:
            t = float(state["next"])
            s = sched.sample(t)
            if t - state["last"] >= 1.0 / state_hz - 1e-9 or s.state != state["state"]:
                out.append((t, s.gait_state()))
                state["last"], state["state"] = t, s.state
            state["next"] = next(times)
        return out

    return publish


@pytest.mark.parametrize("lag_s", [0.0, 0.03])
def test_the_nodes_decision_points_are_the_batch_loops_from_the_end_of_the_ramp(lag_s: float) -> None:
    points = _decision_points(_generator(lag_s=lag_s), 2.6 * PERIOD)
    # the batch loop decides at clock 0, 0.5, 1, ... (cycle 0 begins at the ramp's end); the node within
    # one of its ticks (plus the message's lag) after each
    want = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5]
    assert len(points) == len(want)
    assert points == pytest.approx(want, abs=(0.05 + lag_s) / PERIOD + 1e-9)


def test_the_ramp_in_is_not_run_on_past_its_end_and_jitter_does_not_take_the_clock_back() -> None:
    clock = GeneratorClock()
    ramp = GaitState(state=RAMP_IN, cycle=0, phase=0.99, period_s=PERIOD, gait="travelling_wave")
    clock.update(10.0, ramp)
    c = clock.at(10.5)  # half a second after: the ramp would be over, its end not yet announced
    assert c is not None and (c.cycle, c.phase) == (0, pytest.approx(1.0, abs=1e-5)) and c.phase < 1.0
    run = GaitState(state="running", cycle=0, phase=0.0, period_s=PERIOD, gait="travelling_wave")
    clock.update(10.16, run)
    c = clock.at(10.2)  # the running cycle 0 from phase 0: the step back of the ramp's end is taken
    assert c is not None and (c.cycle, c.phase) == (0, pytest.approx(0.04 / PERIOD))
    clock.update(10.2, GaitState(state="running", cycle=0, phase=0.001, period_s=PERIOD,
                                 gait="travelling_wave"))
    c = clock.at(10.2)  # a message a little behind the extrapolation: the clock holds
    assert c is not None and c.phase == pytest.approx(0.04 / PERIOD)


def test_warmed_on_the_first_state_the_first_decision_looks_up_no_gait(monkeypatch) -> None:
    """The node warms the controller on the generator's first state (the ramp-in): the candidates'
    validity (about 0.4 s of library and table look-ups) is not paid at the first decision point."""
    import oal_control.controller as controller_module
    from oal_sim.world import World

    ctrl = _controller()
    ctrl.on_gait_state(-1.0, "head_contact_left_ellipse", 0, 0.9, True, gait_phase=0.9, period_s=PERIOD)
    ctrl.warm(PERIOD)

    def no_lookup(*_args, **_kwargs):
        raise AssertionError("a validity look-up at the decision point")

    monkeypatch.setattr(controller_module, "check_period", no_lookup)
    ctrl.on_midline(0.0, World(ROBOT, load_arena("sparse_posts", ROBOT, seed=1)).markers(), True)
    ctrl.on_gait_state(0.0, "head_contact_left_ellipse", 0, 0.0, True, gait_phase=0.0, period_s=PERIOD)
    assert ctrl.decide(0.0) is None  # deferred: the snapshot waits for the worker
    job = ctrl.take_job()
    assert job is not None and job.tick == 0 and len(job.candidates) > 3
