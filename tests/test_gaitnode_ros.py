"""The built `gait_generator` executable, driven through ROS from this process.

Each test runs ros2_ws/install/oal_gait/lib/oal_gait/gait_generator (what `ros2 run` runs)
with `--ros-args --params-file`, subscribes to joint_commands and gait_state here, and checks
the commands against the gait definition computed independently from gaitpaths and modes.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import time

import numpy as np
import pytest
import yaml

from oal_description import modes
from oal_description.robot import load_robot
from oal_gait.gaits import paths as gaitpaths
from support.ros import get_remote_parameters, installed_executable, running, spin_until, workspace_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]

PI = math.pi
ROBOT = load_robot()
YAW = list(ROBOT.yaw_joint_names)
BASIS = modes.serpenoid_basis(6, 0.5)


def rc(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return 0.5 - 0.5 * math.cos(PI * u)


def ellipse_angles(phase, amplitude, phi, theta) -> np.ndarray:
    return modes.joint_angles(BASIS, gaitpaths.ellipse(2 * PI * np.asarray(phase), amplitude, phi, theta))


def params_file(tmp_path, **params) -> str:
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"gait_generator": {"ros__parameters": params}}))
    return str(path)


class Ros:
    """A private rclpy context with one node, an executor and the subscriptions of these tests."""

    def __init__(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("gaitnode_test", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.commands: list = []
        self.states: list = []
        self.node.create_subscription(JointState, "joint_commands", self.commands.append, 1000)
        self.node.create_subscription(DiagnosticArray, "gait_state", self.states.append, 1000)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)

    def spin_until(self, predicate, timeout: float) -> bool:
        return spin_until(self.executor, predicate, timeout)

    def call(self, service: str, timeout: float = 10.0):
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, service)
        assert self.spin_until(client.service_is_ready, timeout), f"{service} not available"
        future = client.call_async(Trigger.Request())
        assert self.spin_until(future.done, timeout), f"{service} did not answer"
        return future.result()

    def set_parameters(self, timeout: float = 10.0, **values):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        client = self.node.create_client(SetParameters, "gait_generator/set_parameters")
        assert self.spin_until(client.service_is_ready, timeout)
        request = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        )
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout)
        return future.result().results

    def switch(self, timeout: float = 10.0, **values):
        from rcl_interfaces.srv import SetParametersAtomically
        from rclpy.parameter import Parameter

        client = self.node.create_client(SetParametersAtomically, "gait_generator/switch")
        assert self.spin_until(client.service_is_ready, timeout)
        request = SetParametersAtomically.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        )
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout)
        return future.result().result

    def state(self, i: int = -1) -> dict:
        s = self.states[i].status[0]
        return {
            "name": s.name,
            "hardware_id": s.hardware_id,
            **{kv.key: kv.value for kv in s.values},
            "stamp_ns": _ns(self.states[i].header.stamp),
        }


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.fixture
def ros():
    r = Ros()
    yield r
    r.close()


def gait_generator(params: str, *extra: str) -> list[str]:
    return [
        str(installed_executable("oal_gait", "gait_generator")),
        "--ros-args",
        "--params-file",
        params,
        *extra,
    ]


def test_a_run_from_a_params_file_commands_exactly_the_gait(ros, tmp_path):
    """Also freezes the node (SIGSTOP) for 0.3 s mid-run: the commands after it still follow the clock."""
    T, R, cycles, scale, rate = 1.0, 0.5, 2, 0.8, 50.0
    amp, phi, theta = 0.7, PI / 4, PI / 8  # ellipse_phi45_theta22p5 of config/gaits/paper.yaml
    params = {
        "gait": "ellipse_phi45_theta22p5",
        "gait_file": "paper.yaml",
        "period_s": T,
        "allow_below_min_period": True,  # plumbing at a short period, not the gait's physics
        "cycles": cycles,
        "rate_hz": rate,
        "amplitude_scale": scale,
        "ramp_s": R,
        "start_on_launch": False,
        "joint_limit_rad": 1.2,
    }
    with running(gait_generator(params_file(tmp_path, **params)), env=workspace_env()) as proc:
        assert ros.spin_until(lambda: len(ros.commands) >= 10, 20.0), proc.stdout
        got = get_remote_parameters(ros.node, "gait_generator", list(params), ros.executor)
        assert got == params
        assert all(np.all(np.asarray(m.position) == 0) for m in ros.commands)  # idle: straight pose
        reply = ros.call("gait_generator/start")
        assert reply.success and "2 cycles of 1 s" in reply.message
        # freeze the node for 0.3 s mid-run: its late callbacks must skip ahead, not stretch the gait
        t_freeze = time.monotonic() + 1.2
        ros.spin_until(lambda: time.monotonic() > t_freeze, 2.0)
        os.kill(proc.pid, signal.SIGSTOP)
        time.sleep(0.3)
        os.kill(proc.pid, signal.SIGCONT)

        def finished() -> bool:  # idle again after a ramp-out, for 0.3 s of commands
            seq = [ros.state(i) for i in range(len(ros.states))]
            out = next((i for i, st in enumerate(seq) if st["state"] == "ramp_out"), None)
            idle = (
                next((st for st in seq[out or 0 :] if st["state"] == "idle"), None)
                if out is not None
                else None
            )
            return idle is not None and _ns(ros.commands[-1].header.stamp) - idle["stamp_ns"] > 0.3e9

        assert ros.spin_until(finished, 15.0)

    msgs = list(ros.commands)
    stamps = np.array([_ns(m.header.stamp) for m in msgs])
    pos = np.array([m.position for m in msgs])
    vel = np.array([m.velocity for m in msgs])
    assert all(list(m.name) == YAW for m in msgs)
    # rate: stamps on the exact 20 ms grid, in order, (almost) none lost on localhost
    steps = np.diff(stamps)
    assert np.all(steps > 0) and np.all(steps % 20_000_000 == 0)
    assert np.median(steps) == 20_000_000
    # (a loaded 2-core CI machine can delay a callback past a sample, which the node then skips
    # rather than stretch the gait; benchmarks/bench_gaitnode.py measures the rate properly)
    assert len(msgs) >= 0.8 * ((stamps[-1] - stamps[0]) / 20e6 + 1)
    assert np.max(steps) >= 280_000_000  # the freeze: samples skipped, the grid kept
    # anchor of the run from one gait_state sample while running: t_g = stamp - (cycle + phase) T
    run = [ros.state(i) for i in range(len(ros.states)) if ros.state(i)["state"] == "running"]
    assert run and all(
        s["gait"] == s["hardware_id"] == "ellipse_phi45_theta22p5"
        and s["running"] == "true"
        and float(s["period_s"]) == T
        and s["name"] == "gait_generator"
        for s in run
    )
    tg = run[0]["stamp_ns"] - round((int(run[0]["cycle"]) + float(run[0]["phase"])) * T * 1e9)
    ts = tg - round(R * 1e9)
    assert (
        abs(((ts - stamps[0]) / 20e6) - round((ts - stamps[0]) / 20e6)) < 1e-3
    )  # the ramp starts on a sample
    assert {int(s["cycle"]) for s in run} == set(range(cycles))
    # every command equals the definition at its stamp: raised-cosine ramps, cycles, straight pose after
    t_end = tg + round((cycles * T + R) * 1e9)
    for stamp, p in zip(stamps, pos, strict=True):
        t = (stamp - tg) * 1e-9
        if stamp < ts or stamp >= t_end:
            e = 0.0
        elif t < 0:
            e = rc((stamp - ts) * 1e-9 / R)
        elif t < cycles * T:
            e = 1.0
        else:
            e = rc(1 - (t - cycles * T) / R)
        np.testing.assert_allclose(p, e * scale * ellipse_angles(t % 1.0, amp, phi, theta), atol=1e-7)
    active = (stamps > ts) & (stamps < t_end)
    assert np.all(np.any(pos[active] != 0, axis=1)) and np.all(pos[~active] == 0)
    assert np.count_nonzero(stamps >= t_end) >= 10 and np.count_nonzero(stamps <= ts) >= 10
    # amplitude: the peak of the definition (closed form r_i = a_i sin t + b_i cos t), scaled
    quarter = ellipse_angles(np.array([0.0, 0.25]), amp, phi, theta)
    peak = scale * np.hypot(quarter[0], quarter[1])
    full = (stamps >= tg) & (stamps < tg + cycles * T * 1e9)
    sampled = np.max(np.abs(pos[full]), axis=0)
    assert np.all(sampled <= peak + 1e-9) and np.all(sampled >= peak * math.cos(PI / 50) - 1e-9)
    # ramp: rises smoothly from the straight pose (first step tiny), envelope reported
    first = np.flatnonzero(stamps == ts + 20_000_000)
    if first.size:  # (unless that very sample was skipped)
        assert np.max(np.abs(pos[first[0]])) < 0.01 * np.max(peak)
    # velocities are the time derivative of the positions (central differences on even 20 ms steps)
    even = np.flatnonzero(active[1:-1] & (stamps[2:] - stamps[:-2] == 40_000_000)) + 1
    fd = (pos[even + 1] - pos[even - 1]) / 0.04
    assert even.size > 100 and np.max(np.abs(vel[even] - fd)) < 0.05 * np.max(np.abs(vel))
    final = ros.state()
    assert final["state"] == "idle" and final["running"] == "false" and int(final["cycle"]) == cycles
    assert proc.returncode == 0 and "Traceback" not in proc.stdout.read()


def test_gait_change_at_a_boundary_rejections_with_reasons_stop_and_sigterm(ros, tmp_path):
    T, R = 1.0, 0.3
    params = {"gait": "sparse_ellipse", "period_s": T, "cycles": 0, "ramp_s": R, "start_on_launch": True,
              "allow_below_min_period": True}  # plumbing at a short period, not the gait's physics
    with running(
        gait_generator(params_file(tmp_path, **params)), env=workspace_env(), stop_signal=signal.SIGTERM
    ) as proc:
        assert ros.spin_until(lambda: ros.states and ros.state()["state"] == "running", 20.0), proc.stdout
        # every invalid change is refused with its reason, and nothing changes
        for change, reason in [
            ({"gait": "nope"}, "unknown gait 'nope'"),
            ({"amplitude_scale": 5.0}, "beyond the joint limit 1.5708 rad"),
            ({"period_s": -1.0}, "Parameter period_s out of range"),  # rclpy, from the declared range
            ({"cycles": -2}, "Parameter cycles out of range"),
            ({"rate_hz": 0.0}, "rate_hz: need 0 < rate_hz <= 1000, got 0.0"),  # the open end: the table
            ({"ramp_s": 0.0}, "ramp_s: need ramp_s > 0"),
            ({"joint_limit_rad": 3.0}, "may only tighten"),
            ({"joint_limit_rad": 0.5}, "beyond the joint limit 0.5000 rad"),
            ({"gait_file": str(tmp_path / "none.yaml")}, "cannot read gait library"),
            # 1 s is below sparse_ellipse's measured min_period_s (>= 2 s, the shortest tested period)
            ({"allow_below_min_period": False}, "below its min_period_s"),
        ]:
            (result,) = ros.set_parameters(**change)
            assert not result.successful and reason in result.reason, (change, result.reason)
        assert "known gaits: " in ros.set_parameters(gait="nope")[0].reason
        assert get_remote_parameters(
            ros.node, "gait_generator", ["gait", "amplitude_scale", "period_s"], ros.executor
        ) == {"gait": "sparse_ellipse", "amplitude_scale": 1.0, "period_s": 1.0}
        # a valid change applies at the next cycle boundary, blended over one cycle
        n_before = len(ros.commands)
        (result,) = ros.set_parameters(gait="travelling_wave")
        assert result.successful
        assert ros.spin_until(
            lambda: any(
                ros.state(i)["hardware_id"] == "travelling_wave" and ros.state(i)["blend"] == ""
                for i in range(len(ros.states))
            ),
            10.0,
        )
        # a rate change re-anchors the sample grid at once: 25 Hz stamps from then on
        n_rate = len(ros.commands)
        assert ros.set_parameters(rate_hz=25.0)[0].successful
        assert ros.spin_until(lambda: len(ros.commands) >= n_rate + 10, 5.0)
        late = np.diff([_ns(m.header.stamp) for m in ros.commands[-5:]])
        assert np.all(late == 40_000_000), late
        reply = ros.call("gait_generator/stop")
        assert reply.success and "ramp-out" in reply.message
        assert ros.spin_until(lambda: ros.state()["state"] == "idle", 5.0)
        t_idle = time.monotonic()
        assert ros.spin_until(lambda: time.monotonic() - t_idle > 0.3, 1.0)
        assert ros.call("gait_generator/stop").success is False
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=10)
        out = proc.stdout.read()
        assert code == 0, out[-3000:]
    assert "Traceback" not in out and "rejected parameter change" in out
    states = [ros.state(i) for i in range(len(ros.states))]
    i_switch = next(i for i, s in enumerate(states) if s["hardware_id"] == "travelling_wave")
    switch, before = states[i_switch], states[i_switch - 1]
    assert switch["blend"] != "" and before["hardware_id"] == "sparse_ellipse" and before["blend"] == ""
    # the switch happens exactly on a cycle boundary of the old gait (phase 0 of a new cycle)
    tg = switch["stamp_ns"] - round(float(switch["phase"]) * T * 1e9)
    old_anchor = before["stamp_ns"] - round((int(before["cycle"]) + float(before["phase"])) * T * 1e9)
    cycles_between = (tg - old_anchor) / (T * 1e9)
    assert abs(cycles_between - round(cycles_between)) < 1e-6 and round(cycles_between) >= 1
    assert int(switch["cycle"]) == int(before["cycle"]) + 1
    cmd = ros.commands[n_before:n_rate]
    stamps = np.array([_ns(m.header.stamp) for m in cmd])
    pos = np.array([m.position for m in cmd])
    a = 0.7
    for stamp, p in zip(stamps, pos, strict=True):
        u = (stamp - tg) * 1e-9
        if u < 0:
            expect = ellipse_angles(u % 1.0, a, PI / 4, PI / 4)
        elif u < T:
            b = rc(u / T)
            expect = (1 - b) * ellipse_angles(u % 1.0, a, PI / 4, PI / 4) + b * ellipse_angles(
                u % 1.0, a, PI / 2, PI / 4
            )
        else:
            break
        np.testing.assert_allclose(p, expect, atol=1e-7)
    step = np.max(np.abs(np.diff(pos, axis=0)), axis=1) / (np.diff(stamps) * 1e-9)
    assert (
        np.max(step) <= np.max(np.abs([m.velocity for m in cmd])) * 1.1
    )  # never a jump (per second of stamps)
    assert np.all(np.asarray(ros.commands[-1].position) == 0)


@pytest.mark.parametrize(
    "params, message",
    [
        ({"gait": "nope"}, "unknown gait 'nope'"),
        ({"period_s": 0.0}, "period_s: need period_s > 0, got 0.0"),
        ({"gait": "five", "gait_file": "FIVE"}, "n_yaw_joints is 5, but the robot has 6 yaw joints"),
        ({"joint_limit_rad": 0.5}, "beyond the joint limit 0.5000 rad"),
        ({"cycles": 2.5}, "cycles"),
    ],
)
def test_bad_settings_at_launch_exit_2_with_the_reason(tmp_path, params, message):
    if params.get("gait_file") == "FIVE":
        lib = tmp_path / "five.yaml"
        lib.write_text(
            yaml.safe_dump(
                {
                    "library": "t",
                    "gaits": [
                        {
                            "name": "five",
                            "description": "five joints",
                            "source": {"kind": "template", "detail": "t"},
                            "n_yaw_joints": 5,
                            "fs": 0.5,
                            "shape": {"template": {"family": "travelling_wave", "amplitude": 0.5}},
                        }
                    ],
                }
            )
        )
        params = {**params, "gait_file": str(lib)}
    out = subprocess.run(
        gait_generator(params_file(tmp_path, **params)),
        env=workspace_env(),
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert out.returncode == 2 and message in out.stdout + out.stderr and "Traceback" not in out.stderr


def test_oal_gait_node_passes_ros_args_through_and_interpolates_a_table_gait(ros, tmp_path):
    """`oal gait-node` (installed) with a params file and -p; the optimizer's table gait,
    spline-interpolated."""
    from scipy.interpolate import CubicSpline

    from oal_description.configdir import config_dir

    T, rate = 2.0, 20.0
    params = {
        "gait": "head_contact_right_table",
        "period_s": 2,
        "allow_below_min_period": True,  # the spline's samples, not the gait's physics
        "rate_hz": rate,
        "ramp_s": 0.5,
        "start_on_launch": True,
    }
    oal = str(installed_executable("oal_bringup", "oal"))
    with running(
        [oal, "gait-node", "--ros-args", "--params-file", params_file(tmp_path, **params), "-p", "cycles:=0"],
        env=workspace_env(),
    ) as proc:
        got = get_remote_parameters(
            ros.node, "gait_generator", [*params, "cycles"], ros.executor, timeout=20.0
        )
        assert got == {**params, "cycles": 0}
        assert ros.spin_until(
            lambda: sum(ros.state(i)["state"] == "running" for i in range(len(ros.states))) >= 12, 20.0
        ), proc.stdout
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0, proc.stdout.read()
    stamps = np.array([_ns(m.header.stamp) for m in ros.commands])
    assert np.all(np.diff(stamps) % 50_000_000 == 0)  # 20 Hz grid
    # the table, read here from the library file, through an independent periodic cubic spline
    lib = yaml.safe_load((config_dir() / "gaits" / "optimized.yaml").read_text())
    entry = next(g for g in lib["gaits"] if g["name"] == "head_contact_right_table")
    table = entry["shape"]["table"]
    samples = np.asarray(table["samples"], dtype=float)
    spline = CubicSpline(np.linspace(0, 1, len(samples)), samples, bc_type="periodic")
    basis = modes.serpenoid_basis(entry["n_yaw_joints"], entry["fs"])
    run = next(ros.state(i) for i in range(len(ros.states)) if ros.state(i)["state"] == "running")
    anchor = run["stamp_ns"] - round((int(run["cycle"]) + float(run["phase"])) * T * 1e9)
    checked = 0
    for m, stamp in zip(ros.commands, stamps, strict=True):
        if stamp >= anchor:  # full amplitude from the first cycle on
            phase = ((stamp - anchor) * 1e-9 / T) % 1.0
            w = spline(phase)
            expect = w if table["space"] == "joints" else w @ basis.T
            np.testing.assert_allclose(m.position, expect, atol=1e-7)
            checked += 1
    assert checked >= 10


def test_switch_at_run_time_is_continuous_within_the_servo_speed_and_bad_requests_change_nothing(
    ros, tmp_path
):
    """~/switch: unknown gait / bad phase refused with the reason (the gait runs on); a reversal of
    another gait at phase 0.5 is C1 and within robot.yaml's no-load speed in the published commands."""
    limit = ROBOT.actuator.speed_limit_rad_s
    params = {"gait": "sparse_ellipse", "period_s": 2.0, "cycles": 0, "ramp_s": 0.3, "start_on_launch": True,
              "rate_hz": 100.0}
    with running(gait_generator(params_file(tmp_path, **params)), env=workspace_env()) as proc:
        assert ros.spin_until(lambda: ros.states and ros.state()["state"] == "running", 20.0), proc.stdout
        for values, reason in (
            ({"gait": "no_such_gait", "phase": 0.5, "direction": 1}, "no_such_gait"),
            ({"gait": "travelling_wave", "phase": 6.0, "direction": 1}, r"phase must be a fraction"),
            ({"gait": "travelling_wave", "phase": 0.5, "direction": 2}, r"direction must be"),
            ({"gait": "travelling_wave", "phase": 0.5}, r"missing direction"),
        ):
            result = ros.switch(**values)
            assert not result.successful and re.search(reason, result.reason), result.reason
        n0 = len(ros.states)
        ros.spin_until(lambda: len(ros.states) > n0 + 3, 5.0)
        assert ros.state()["gait"] == "sparse_ellipse" and ros.state()["direction"] == "1"
        n_before = len(ros.commands)
        result = ros.switch(gait="travelling_wave", phase=0.5, direction=-1)
        assert result.successful and "switched to 'travelling_wave'" in result.reason, result.reason
        assert ros.spin_until(lambda: len(ros.commands) > n_before + 300, 10.0)
        got = get_remote_parameters(ros.node, "gait_generator", ["gait"], ros.executor)
        assert got == {"gait": "travelling_wave"}
    msgs = ros.commands[max(0, n_before - 100):]
    stamps = np.array([_ns(m.header.stamp) for m in msgs]) * 1e-9
    pos = np.array([m.position for m in msgs])
    vel = np.array([m.velocity for m in msgs])
    even = np.flatnonzero(np.isclose(np.diff(stamps), 0.01, atol=1e-6))
    rate = (pos[even + 1] - pos[even]) / 0.01
    assert even.size > 250 and np.max(np.abs(rate)) <= limit  # through the switch, on the wire
    np.testing.assert_allclose(rate, 0.5 * (vel[even] + vel[even + 1]), atol=0.02 * limit)  # C1
    after = [ros.state(i) for i in range(len(ros.states)) if ros.state(i)["gait"] == "travelling_wave"]
    assert after and all(s["direction"] == "-1" and s["version"] == "2" for s in after)
    gp = np.array([float(s["gait_phase"]) for s in after[-5:]])
    assert np.all((np.diff(gp) < 0) | (np.diff(gp) > 0.5))  # the gait's phase runs backwards
