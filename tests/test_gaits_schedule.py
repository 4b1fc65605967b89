"""The clock-driven gait schedule (no ROS): ramps, cycles, phase from time, gait changes, settings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oal_description import modes
from oal_description.robot import load_robot
from oal_gait.gaits import library as gaitlib
from oal_gait.gaits import paths as gaitpaths
from oal_gait.gaits.schedule import (
    PARAMETERS,
    GaitSchedule,
    Motion,
    ScheduleError,
    SettingsError,
    settings_from_parameters,
)
from oal_gait.gaits.state_codec import IDLE, RAMP_IN, RAMP_OUT, RUNNING

PI = math.pi
ROBOT = load_robot()
BASIS = modes.serpenoid_basis(6, 0.5)
GAITS = gaitlib.load_gaits()


def definition(name: str, phase) -> np.ndarray:
    """Joint angles of a paper ellipse-family gait straight from gaitpaths and modes."""
    s = GAITS[name].shape
    return modes.joint_angles(
        BASIS, gaitpaths.ellipse(2 * PI * np.asarray(phase), s.amplitude, s.phi, s.theta)
    )


def rc(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return 0.5 - 0.5 * math.cos(PI * u)


def expected(t, ts, ramp, period, cycles, scale, name):
    tg, t_stop = ts + ramp, ts + ramp + cycles * period
    if t < ts or t >= t_stop + ramp:
        return np.zeros(6)
    e = rc((t - ts) / ramp) if t < tg else (1.0 if t < t_stop else rc(1 - (t - t_stop) / ramp))
    return e * scale * definition(name, ((t - tg) / period) % 1.0)


def motion(name="sparse_ellipse", period=1.0, scale=1.0) -> Motion:
    return Motion.make(GAITS[name], period, scale)


def test_a_run_follows_the_definition_ramp_cycles_ramp_then_straight():
    ts, ramp, period, cycles, scale = 0.37, 0.6, 1.3, 3, 0.8
    sch = GaitSchedule(motion(period=period, scale=scale), cycles=cycles, ramp_s=ramp)
    assert sch.sample(0.0).state == IDLE and np.all(sch.sample(0.0).positions == 0)
    ok, msg = sch.start(ts)
    assert ok and "3 cycles of 1.3 s" in msg
    times = ts + np.arange(0, 6.5, 0.01)
    states = []
    for t in times:
        s = sch.sample(t)
        np.testing.assert_allclose(
            s.positions, expected(t, ts, ramp, period, cycles, scale, "sparse_ellipse"), atol=1e-12
        )
        states.append(s.state)
        if s.state == RUNNING:
            k = math.floor((t - ts - ramp) / period + 1e-9)
            d = abs(s.phase - ((t - ts - ramp) / period) % 1.0)
            assert s.cycle == k and min(d, 1 - d) < 1e-9
            assert s.envelope == 1.0 and s.running
    edges = [
        (round(times[i], 6), states[i]) for i in range(len(states)) if i == 0 or states[i] != states[i - 1]
    ]
    end = ts + ramp + cycles * period
    assert edges == [
        (ts, RAMP_IN),
        (pytest.approx(ts + ramp), RUNNING),
        (pytest.approx(end), RAMP_OUT),
        (pytest.approx(end + ramp), IDLE),
    ]
    last = sch.sample(times[-1])
    assert last.cycle == cycles and not last.running  # idle reports the completed cycles


def test_velocity_is_the_time_derivative_and_everything_is_smooth_through_a_gait_change():
    sch = GaitSchedule(motion("sparse_ellipse", 1.0, 1.0), cycles=0, ramp_s=0.5)
    sch.start(0.0)
    times = np.arange(0.0, 5.0, 0.0025)
    pos, vel = [], []
    for t in times:
        if abs(t - 1.3) < 1e-9:
            msg = sch.request(motion("travelling_wave", 0.7, 1.3), t)
            assert "next cycle boundary, cycle 1" in msg
        if abs(t - 4.0) < 1e-9:
            assert sch.stop(t)[0]
        s = sch.sample(t)
        pos.append(s.positions)
        vel.append(s.velocities)
    pos, vel = np.array(pos), np.array(vel)
    fd = np.gradient(pos, times, axis=0)
    np.testing.assert_allclose(vel[1:-1], fd[1:-1], atol=0.02 * np.max(np.abs(vel)))
    assert np.max(np.abs(np.diff(pos, axis=0))) < np.max(np.abs(vel)) * 0.0025 * 1.01  # no jumps
    # no velocity jumps: the largest acceleration here (travelling wave, 0.7 s, x1.3) is about
    # 0.91 (2 pi / 0.7)^2 = 94 rad/s^2, i.e. 0.23 rad/s per 2.5 ms step; a jump would be ~1 rad/s
    assert np.max(np.abs(np.diff(vel, axis=0))) < 0.3


def test_gait_change_applies_at_the_next_boundary_through_a_blend():
    t_req, ramp = 1.3, 0.5
    sch = GaitSchedule(motion("sparse_ellipse", 1.0), cycles=0, ramp_s=ramp)
    sch.start(0.0)
    sch.sample(t_req)
    sch.request(motion("standing_wave", 0.8, 0.9), t_req)
    tb = 1.5  # cycle 1 begins at ramp + 1 * period
    for t in np.arange(t_req, tb - 1e-9, 0.01):  # old gait until the boundary
        s = sch.sample(t)
        assert s.gait == "sparse_ellipse" and s.blend is None
        np.testing.assert_allclose(s.positions, definition("sparse_ellipse", (t - ramp) % 1.0), atol=1e-12)
    for t in np.arange(tb, tb + 0.8, 0.01):  # blended over one new cycle
        s = sch.sample(t)
        b = rc((t - tb) / 0.8)
        old = definition("sparse_ellipse", (t - tb) % 1.0)
        new = 0.9 * definition("standing_wave", ((t - tb) / 0.8) % 1.0)
        assert s.gait == "standing_wave" and s.blend == pytest.approx(b) and s.cycle == 1
        np.testing.assert_allclose(s.positions, (1 - b) * old + b * new, atol=1e-12)
    for t in np.arange(tb + 0.8, tb + 3.0, 0.01):  # then the new gait, its phase from the boundary
        s = sch.sample(t)
        assert s.blend is None and s.period_s == 0.8
        assert s.cycle == 1 + math.floor((t - tb) / 0.8 + 1e-9)
        np.testing.assert_allclose(
            s.positions, 0.9 * definition("standing_wave", ((t - tb) / 0.8) % 1.0), atol=1e-12
        )


def test_phase_comes_from_the_time_not_from_the_number_of_samples():
    dense = GaitSchedule(motion(period=0.9), cycles=2, ramp_s=0.4)
    sparse = GaitSchedule(motion(period=0.9), cycles=2, ramp_s=0.4)
    dense.start(10.0)
    sparse.start(10.0)
    t_dense = 10.0 + np.arange(0, 3.0, 0.001)
    by_t = {round(t, 9): dense.sample(t).positions for t in t_dense}
    for t in 10.0 + np.array([0.013, 0.5, 0.517, 1.9, 2.2, 2.201]):  # a sparse, irregular ("late") sequence
        np.testing.assert_allclose(
            sparse.sample(t).positions,
            by_t[round(t, 9)] if round(t, 9) in by_t else dense.sample(t).positions,
            atol=1e-12,
        )
    np.testing.assert_allclose(
        sparse.sample(11.7).positions, expected(11.7, 10.0, 0.4, 0.9, 2, 1.0, "sparse_ellipse"), atol=1e-12
    )


def test_start_stop_rules_and_ramp_out_from_mid_ramp_in():
    sch = GaitSchedule(motion(period=1.0), cycles=0, ramp_s=1.0)
    assert sch.stop(0.0) == (False, "cannot stop: the generator is already idle")
    assert sch.start(0.0)[0]
    assert sch.start(0.2) == (False, "cannot start: the generator is ramp_in")
    ok, msg = sch.stop(0.4)  # envelope rc(0.4): ramps back along the same curve in 0.4 s
    assert ok and "ramp-out 0.4 s" in msg
    assert sch.stop(0.5) == (False, "cannot stop: the generator is already ramping out")
    for t in np.arange(0.4, 0.8, 0.01):
        s = sch.sample(t)
        assert s.state == RAMP_OUT and s.envelope == pytest.approx(rc(0.4 - (t - 0.4)))
    s = sch.sample(0.8)
    assert s.state == IDLE and np.all(s.positions == 0) and s.cycle == 0
    assert sch.start(1.0)[0]  # can run again


def test_cycles_zero_runs_until_stopped_and_lowering_cycles_ends_at_the_next_boundary():
    sch = GaitSchedule(motion(period=1.0), cycles=0, ramp_s=0.5)
    sch.start(0.0)
    assert sch.sample(50.2).state == RUNNING and sch.sample(50.2).cycle == 49
    sch.set_cycles(2, 50.2)  # already past: finish cycle 49 at t = 50.5
    assert sch.sample(50.49).state == RUNNING
    assert sch.sample(50.5).state == RAMP_OUT and sch.sample(51.0).state == IDLE
    assert sch.sample(51.0).cycle == 50


def test_change_while_idle_is_immediate_and_while_stopping_waits_for_the_next_start():
    sch = GaitSchedule(motion("sparse_ellipse", 1.0), cycles=1, ramp_s=0.5)
    assert "selected" in sch.request(motion("standing_wave", 1.0), 0.0)
    assert sch.motion.gait.name == "standing_wave"
    sch.start(0.0)
    sch.sample(1.6)  # ramping out (cycle 0 ends at 1.5)
    assert "next start" in sch.request(motion("travelling_wave", 1.0), 1.6)
    assert sch.sample(1.7).gait == "standing_wave"
    assert sch.sample(2.1).state == IDLE and sch.motion.gait.name == "travelling_wave"


def test_limits_hold_through_blends_and_ramps():
    limit = 0.8
    a = motion("standing_wave", 1.0, 0.8)  # peaks: 0.978 * 0.8 = 0.78 < 0.8
    b = motion("travelling_wave", 0.6, 1.1)  # 0.7 * 1.1 = 0.77 < 0.8
    for m in (a, b):
        gaitlib.check_gait_for_robot(m.gait, ROBOT.yaw_joint_names, limit, m.amplitude_scale)
    sch = GaitSchedule(a, cycles=0, ramp_s=0.3)
    sch.start(0.0)
    peak = 0.0
    for t in np.arange(0, 6, 0.003):
        if abs(t - 1.0) < 1e-9:
            sch.request(b, t)
        if abs(t - 3.0) < 1e-9:
            sch.request(a, t)
        peak = max(peak, float(np.max(np.abs(sch.sample(t).positions))))
    assert 0.7 < peak <= limit


@pytest.mark.parametrize(
    "kwargs, msg",
    [
        ({"period_s": 0.0}, "period_s must be a finite number > 0 s"),
        ({"period_s": -1.0}, "period_s must be a finite number > 0 s"),
        ({"period_s": float("nan")}, "period_s must be a finite number > 0 s"),
        ({"amplitude_scale": 0.0}, "amplitude_scale must be a finite number > 0"),
    ],
)
def test_motion_rejects_bad_period_and_scale(kwargs, msg):
    with pytest.raises(ScheduleError, match=msg):
        Motion.make(GAITS["sparse_ellipse"], **{"period_s": 1.0, "amplitude_scale": 1.0, **kwargs})


def test_schedule_rejects_bad_cycles_and_ramp():
    with pytest.raises(ScheduleError, match="cycles must be an integer >= 0"):
        GaitSchedule(motion(), cycles=-1)
    with pytest.raises(ScheduleError, match="ramp_s must be a finite number > 0 s"):
        GaitSchedule(motion(), ramp_s=0.0)


# ------------------------------------------------------------------ node settings

DEFAULTS = PARAMETERS.defaults()


def settings(**over):
    return settings_from_parameters({**DEFAULTS, **over}, ROBOT.yaw_joint_names, ROBOT.yaw_limits_rad())


def test_default_settings_are_valid_and_integers_are_accepted_for_floats():
    s = settings()
    assert s.gait.name == "sparse_ellipse" and s.rate_hz == 50.0 and s.cycles == 3
    assert settings(period_s=2, rate_hz=100).period_s == 2.0
    np.testing.assert_allclose(s.limits_rad, ROBOT.yaw_limits_rad())
    assert np.all(settings(joint_limit_rad=1.0).limits_rad == 1.0)


@pytest.mark.parametrize(
    "over, msg",
    [
        ({"period_s": 0.0}, r"period_s: need period_s > 0, got 0.0"),
        ({"period_s": -2.0}, r"period_s: need period_s > 0"),
        ({"period_s": "fast"}, r"period_s: need a number, got 'fast'"),
        ({"rate_hz": 0.0}, r"rate_hz: need 0 < rate_hz <= 1000"),
        ({"rate_hz": 5000.0}, r"rate_hz: need 0 < rate_hz <= 1000"),
        ({"period_s": 0.05, "rate_hz": 50.0}, r"2\.5 samples per cycle; need >= 4"),
        ({"cycles": -1}, r"cycles: need cycles >= 0"),
        ({"cycles": 2.5}, r"cycles: need an integer"),
        ({"amplitude_scale": -1.0}, r"amplitude_scale: need amplitude_scale > 0"),
        ({"amplitude_scale": float("inf")}, r"amplitude_scale: need a finite number"),
        (
            {"amplitude_scale": 1.8},
            r"sparse_ellipse': joint_3 reaches 1\.629\d rad with amplitude_scale 1\.8, beyond the "
            r"joint limit 1\.5708 rad",
        ),
        ({"ramp_s": 0.0}, r"ramp_s: need ramp_s > 0"),
        ({"joint_limit_rad": -0.1}, r"joint_limit_rad: need joint_limit_rad >= 0"),
        (
            {"joint_limit_rad": 2.0},
            r"joint_limit_rad 2 exceeds limit_rad 1\.5708 of joint_1 .* may only tighten",
        ),
        ({"joint_limit_rad": 0.5}, r"joint_3 reaches 0\.9053 rad .* beyond the joint limit 0\.5000 rad"),
        ({"gait": "nope"}, r"unknown gait 'nope' in .*; known gaits: .*sparse_ellipse"),
        ({"gait": ""}, r"gait: need a non-empty string"),
        ({"gait_file": "/nonexistent/gaits.yaml"}, r"cannot read gait library /nonexistent/gaits.yaml"),
        ({"start_on_launch": "yes"}, r"start_on_launch: need true or false"),
    ],
)
def test_every_bad_setting_is_rejected_with_its_reason(over, msg):
    with pytest.raises(SettingsError, match=msg):
        settings(**over)


def test_every_parameter_has_a_description():
    assert set(PARAMETERS.names) == {
        "gait",
        "gait_file",
        "period_s",
        "cycles",
        "rate_hz",
        "amplitude_scale",
        "ramp_s",
        "start_on_launch",
        "allow_below_min_period",
        "joint_limit_rad",
    }
    assert DEFAULTS["rate_hz"] == 50.0
    assert all(len(p.description) > 20 for p in PARAMETERS)


def test_a_sample_on_the_stop_boundary_is_not_running_in_the_cycle_after_the_last():
    """Within _EPS of the end of the last cycle the schedule is ramping out, as cycle_phase counts
    the boundary: never 'running' with cycle == cycles (seen at a 20 ms sample on the boundary)."""
    from oal_gait.gaits.schedule import _EPS

    sch = GaitSchedule(motion(period=1.0), cycles=2, ramp_s=0.3)
    assert sch.start(0.1)[0]
    t_stop = 0.1 + 0.3 + 2 * 1.0
    assert sch.sample(t_stop - 1e-3).state == RUNNING
    for dt in (-0.5 * _EPS, -1e-12, 0.0):
        s = sch.sample(t_stop + dt)
        assert s.state == RAMP_OUT, (dt, s.state, s.cycle)
