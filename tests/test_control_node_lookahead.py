"""The installed controller node with planner lookahead (issue 20): it plans in a worker process, the
request carries its t_apply (the stated latency after the decision), the generator switches there, and
SIGTERM leaves no worker process behind."""

from __future__ import annotations

import os
import re
import signal
import time

import numpy as np
import pytest
import yaml

from oal_description.arena import load_arena
from oal_description.robot import load_robot
from support.ros import installed_executable, private_node, running, spin_until, workspace_env

ROBOT = load_robot()
PERIOD = 6.0
LATENCY_CYCLES = 2.0


def _params(tmp_path, name: str, values: dict) -> str:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump({name: {"ros__parameters": values}}))
    return str(path)


def _node_cmd(pkg: str, exe: str, params: str) -> list[str]:
    return [str(installed_executable(pkg, exe)), "--ros-args", "--params-file", params]


def _reverse_the_wave(node, executor) -> None:
    """The generator's travelling wave played backwards (its ~/switch), before the controller starts."""
    from rcl_interfaces.srv import SetParametersAtomically
    from rclpy.parameter import Parameter

    client = node.create_client(SetParametersAtomically, "gait_generator/switch")
    assert spin_until(executor, client.service_is_ready, 30.0)
    spin_until(executor, lambda: False, 0.5)  # past the ramp-in (0.3 s)
    values = {"gait": "travelling_wave", "phase": 0.0, "direction": -1}
    req = SetParametersAtomically.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                      for k, v in values.items()])
    future = client.call_async(req)
    assert spin_until(executor, future.done, 10.0) and future.result().result.successful


def _values(arr) -> dict[str, str]:
    return {kv.key: kv.value for kv in arr.status[0].values}


def _stamp(arr) -> float:
    return arr.header.stamp.sec + 1e-9 * arr.header.stamp.nanosec


@pytest.mark.ros
@pytest.mark.slow
def test_installed_node_plans_off_its_thread_and_the_generator_switches_at_t_apply(tmp_path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import PointCloud2, PointField

    from oal_control.decision_codec import decode_decision
    from oal_sim.world import World
    from oal_tracking.midline_cloud import fill_midline_message, make_midline

    gen = _params(tmp_path, "gait_generator", {
        "gait": "travelling_wave", "period_s": PERIOD, "cycles": 0, "ramp_s": 0.3, "start_on_launch": True,
        "rate_hz": 50.0, "allow_below_min_period": True})
    # a cheap look-ahead: one candidate gait at one phase (+ staying and the wave reversed), a latency of
    # LATENCY_CYCLES (two cycles: room for a plan on a loaded 2-core machine, where its wall time is a
    # few times its CPU time). The generator plays the wave backwards, so from the straight body at the
    # arena's start (the midline published here) some candidate is predicted >= 0.15 BL better than
    # staying at every gait phase (checked offline with the same predictor at 8 phases)
    ctl = _params(tmp_path, "controller", {
        "mode": "lab", "post_map_file": "sparse_posts", "post_map_seed": 1, "planner": "lookahead",
        "lookahead_gaits": ["head_contact_left_ellipse"], "lookahead_phases": [0.0],
        "lookahead_allow_below_min_period": True,
        "lookahead_delay_cycles": LATENCY_CYCLES, "diagnostics_period_s": 0.2, "stale_s": 1.0})
    xy = World(ROBOT, load_arena("sparse_posts", ROBOT, seed=1)).markers()
    xyz = np.column_stack([xy, np.zeros(len(xy))])
    with private_node("lookahead_test") as (node, executor), \
            running(_node_cmd("oal_gait", "gait_generator", gen), env=workspace_env()) as gen_proc:
        _reverse_the_wave(node, executor)
        decisions: list = []
        states: list = []
        diags: list = []
        node.create_subscription(DiagnosticArray, "controller/decisions", decisions.append, 100)
        node.create_subscription(DiagnosticArray, "gait_state", states.append, 1000)
        node.create_subscription(DiagnosticArray, "diagnostics", diags.append, 1000)
        pub = node.create_publisher(PointCloud2, "mocap/midline", 10)

        def records(outcome: str) -> list:
            return [(arr, r) for arr in decisions for st in arr.status
                    if (r := decode_decision(st.values)).outcome == outcome]

        def last_values() -> dict[str, str]:
            return {kv.key: kv.value for a in diags[-3:] for st in a.status for kv in st.values}

        with running(_node_cmd("oal_control", "controller", ctl), env=workspace_env()) as proc:
            end = time.monotonic() + 60.0
            while time.monotonic() < end and not records("accepted"):
                msg = fill_midline_message(PointCloud2(), make_midline(xyz, np.ones(len(xyz), bool), 1),
                                           PointField)
                msg.header.stamp = node.get_clock().now().to_msg()
                msg.header.frame_id = "world"
                pub.publish(msg)
                executor.spin_once(timeout_sec=1 / 30)
                assert proc.poll() is None and gen_proc.poll() is None
            assert records("accepted"), f"no switch accepted; diagnostics: {last_values()}"
            sent_arr, sent = records("sent")[0]
            assert "look-ahead" in sent.reason and sent.t_apply is not None
            assert sent.t_apply == pytest.approx(sent.t + LATENCY_CYCLES * PERIOD, abs=1e-6)  # stated latency
            tick = 1 / 20.0  # the node's rate_hz: the request goes at the tick within one of t_apply
            assert sent.t_apply - tick - 1e-3 <= _stamp(sent_arr) < sent.t_apply + 1.0
            # the generator switched there: its first state in the requested gait and direction
            def switched() -> list:
                return [a for a in states if _stamp(a) > _stamp(sent_arr) - tick
                        and a.status[0].hardware_id == sent.gait
                        and _values(a).get("direction") == str(sent.direction)]

            assert spin_until(executor, lambda: bool(switched()), 5.0)
            assert _stamp(switched()[0]) >= sent.t_apply - tick - 1e-3
            # diagnostics: the plan's CPU time in the worker, the decision's time on the node's thread
            spin_until(executor, lambda: False, 0.5)
            values = last_values()
            assert float(values["plan_cpu_s"]) > 0 and int(values["plans"]) >= 1
            latency = f"{LATENCY_CYCLES * PERIOD:.3f}"
            assert float(values["decision_ms"]) > 0 and values["planning_latency_s"] == latency
            # SIGTERM: the node stops its worker and exits cleanly
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=20) == 0
            out = proc.stdout.read() if proc.stdout else ""
            found = re.search(r"worker pid (\d+)", out)
            assert found, out
    with pytest.raises(ProcessLookupError):
        os.kill(int(found.group(1)), 0)  # reaped: no process left behind
