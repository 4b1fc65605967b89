"""Run-time switching of the gait schedule (Contract 3): C1 through the switch, every joint within the
AX-12A no-load speed of config/robot.yaml, the new gait / phase / direction on gait_state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oal_description.robot import load_robot
from oal_gait.gaits import library as gaitlib
from oal_gait.gaits.schedule import GaitSchedule, Motion, ScheduleError
from oal_gait.gaits.state_codec import IDLE, RAMP_OUT, RUNNING, decode_gait_state, encode_gait_state

ROBOT = load_robot()
#: the limit the schedule must keep: robot.yaml's no-load speed at the supply (moving speed 0)
LIMIT = ROBOT.actuator.no_load_speed_rad_s * ROBOT.actuator.supply_voltage_v / ROBOT.actuator.rated_voltage_v
GAITS = gaitlib.load_gaits()


def motion(name: str, period: float) -> Motion:
    return Motion.make(GAITS[name], period)


def run_through(
    sch: GaitSchedule, t0: float, t1: float, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    times = np.arange(t0, t1, dt)
    samples = [sch.sample(float(t)) for t in times]  # times in order: the schedule is clock driven
    return times, np.array([s.positions for s in samples]), np.array([s.velocities for s in samples])


def check_c1_and_speed(times: np.ndarray, pos: np.ndarray, vel: np.ndarray) -> float:
    """Numerical derivative of the positions: equals the reported velocities (no jump in either),
    and stays within the robot.yaml limit. Returns the peak numerical rate."""
    dt = times[1] - times[0]
    num = np.diff(pos, axis=0) / dt
    mid = 0.5 * (vel[1:] + vel[:-1])
    np.testing.assert_allclose(num, mid, atol=2e-3 * LIMIT)  # position's slope is the velocity
    jump = np.max(np.abs(np.diff(vel, axis=0)))  # velocity continuous: no step between samples
    assert jump < 50.0 * dt * LIMIT / 0.2, jump
    peak = float(np.max(np.abs(num)))
    assert peak <= LIMIT, (peak, LIMIT)
    return peak


@pytest.mark.parametrize(
    ("old", "new", "phase", "direction"),
    [
        ("sparse_ellipse", "travelling_wave", 0.6, -1),
        ("travelling_wave", "travelling_wave", 0.0, -1),  # the wave reversed in place
        ("head_contact_left_ellipse", "sparse_ellipse", 0.3, 1),
    ],
)
def test_switch_is_c1_and_within_the_speed_limit(old, new, phase, direction):
    period = 2.0
    sch = GaitSchedule(motion(old, period), cycles=0, ramp_s=0.5, speed_limit_rad_s=LIMIT)
    sch.start(0.0)
    t_sw = 0.5 + 1.37 * period
    before = sch.sample(t_sw)
    msg = sch.switch(motion(new, period), t_sw, phase=phase, direction=direction)
    assert f"switched to {new!r}" in msg and ("reversed" if direction < 0 else "forward") in msg
    after = sch.sample(t_sw)
    np.testing.assert_allclose(after.positions, before.positions, atol=1e-12)  # the switch itself: no jump
    np.testing.assert_allclose(after.velocities, before.velocities, atol=1e-9)
    times, pos, vel = run_through(sch, t_sw - 0.3, t_sw + 1.5 * period, 2e-3)
    check_c1_and_speed(times, pos, vel)
    # gait_state: the new gait and direction, the gait entered at `phase`, cycles counted on
    s = sch.sample(t_sw)
    gs = decode_gait_state(encode_gait_state(s.gait_state()))
    assert gs.gait == new and gs.direction == direction and gs.gait_phase == pytest.approx(phase, abs=1e-9)
    assert gs.cycle == before.cycle and gs.phase == pytest.approx(before.phase, abs=1e-9)
    # after the blend: exactly the new gait, its phase running in `direction`
    t = t_sw + 1.5 * period + 0.123
    s = sch.sample(t)
    assert s.blend is None and s.state == RUNNING
    want_phase = (phase + direction * (t - t_sw) / period) % 1.0
    assert s.gait_phase == pytest.approx(want_phase, abs=1e-9)
    ev = GAITS[new].evaluator()
    np.testing.assert_allclose(s.positions, ev.joint_angles(want_phase), atol=1e-12)
    np.testing.assert_allclose(s.velocities, direction * ev.joint_rates(want_phase) / period, atol=1e-12)


def test_the_blend_is_lengthened_to_keep_the_speed_limit():
    """A fast gait and a big jump: a quarter-period blend would exceed the limit; the blend is stretched."""
    period = 0.9
    fast = motion("travelling_wave", period)
    assert fast.peak_rate_rad_s() > 0.5 * LIMIT
    sch = GaitSchedule(fast, cycles=0, ramp_s=0.3, speed_limit_rad_s=LIMIT)
    sch.start(0.0)
    t_sw = 0.3 + 0.25 * period
    sch.switch(fast, t_sw, phase=0.75, direction=-1)  # the wave reversed half a cycle away
    seg_blend = float(sch.sample(t_sw + 0.25 * period).blend or 1.0)
    assert seg_blend < 1.0  # still blending after a quarter period: the blend was lengthened
    times, pos, vel = run_through(sch, t_sw - 0.1, t_sw + 2 * period, 1e-3)
    peak = check_c1_and_speed(times, pos, vel)
    assert peak > 0.8 * LIMIT  # the limit was what set the blend


def test_switch_during_ramp_in_a_blend_and_a_cycle_target():
    sch = GaitSchedule(motion("sparse_ellipse", 2.0), cycles=3, ramp_s=1.0, speed_limit_rad_s=LIMIT)
    sch.start(0.0)
    sch.switch(motion("travelling_wave", 2.0), 0.4, phase=0.2, direction=1)  # during ramp-in
    sch.switch(motion("sparse_ellipse", 2.0), 0.9, phase=0.9, direction=-1)  # during that blend
    times, pos, vel = run_through(sch, 0.0, 6.98, 2e-3)
    check_c1_and_speed(times, pos, vel)
    # the cycle clock is unchanged: 3 cycles after the 1 s ramp-in, then a 1 s ramp-out
    assert sch.sample(6.99).state == RUNNING and sch.sample(7.01).state == RAMP_OUT
    assert sch.sample(8.01).state == IDLE and np.all(sch.sample(8.01).positions == 0.0)


def test_switch_when_idle_enters_the_next_start_at_the_phase():
    sch = GaitSchedule(motion("sparse_ellipse", 2.0), cycles=1, ramp_s=0.5, speed_limit_rad_s=LIMIT)
    assert "selected" in sch.switch(motion("travelling_wave", 2.0), 0.0, phase=0.25, direction=-1)
    sch.start(1.0)
    s = sch.sample(1.5)  # cycle 0 begins: the gait at phase 0.25, running backwards
    assert s.gait == "travelling_wave" and s.direction == -1
    assert s.gait_phase == pytest.approx(0.25, abs=1e-9)
    assert sch.sample(1.6).gait_phase == pytest.approx(0.2, abs=1e-9)


@pytest.mark.parametrize(
    ("phase", "direction", "msg"),
    [
        (3.1, 1, r"phase must be a fraction of a cycle in \[0, 1\), got 3.1 \(radians\?"),
        (-0.1, 1, r"phase must be a fraction of a cycle in \[0, 1\)"),
        (math.nan, 1, r"phase must be a fraction"),
        (0.5, 0, r"direction must be \+1 \(as designed\) or -1 \(reversed\), got 0"),
        (0.5, True, r"direction must be"),
    ],
)
def test_bad_switch_input_is_refused_and_the_running_gait_unchanged(phase, direction, msg):
    sch = GaitSchedule(motion("sparse_ellipse", 2.0), cycles=0, ramp_s=0.5, speed_limit_rad_s=LIMIT)
    sch.start(0.0)
    before = sch.sample(1.0)
    with pytest.raises(ScheduleError, match=msg):
        sch.switch(motion("travelling_wave", 2.0), 1.0, phase=phase, direction=direction)
    after = sch.sample(1.0)
    assert after.gait == "sparse_ellipse" and np.array_equal(after.positions, before.positions)


def test_a_gait_too_fast_for_the_servos_is_refused():
    sch = GaitSchedule(motion("sparse_ellipse", 2.0), cycles=0, speed_limit_rad_s=LIMIT)
    sch.start(0.0)
    with pytest.raises(ScheduleError, match=r"needs .* rad/s, over the joints' speed limit"):
        sch.switch(motion("travelling_wave", 0.2), 2.0, phase=0.0, direction=1)


def test_a_switch_whose_blend_outlasts_the_run_leaves_the_run_as_planned():
    """The speed check looks ahead over the blend; past the run's end it must not end the run early."""
    fast = motion("travelling_wave", 0.9)
    sch = GaitSchedule(fast, cycles=1, ramp_s=0.3, speed_limit_rad_s=LIMIT)
    sch.start(0.0)  # cycle 0.3..1.2, ramp-out 1.2..1.5
    msg = sch.switch(fast, 1.15, phase=0.75, direction=-1)
    assert float(msg.split("blended over ")[1].split(" s")[0]) > 0.35  # the blend reaches past 1.5 s
    assert sch.sample(1.19).state == RUNNING and sch.sample(1.3).state == RAMP_OUT
    assert sch.sample(1.51).state == IDLE
