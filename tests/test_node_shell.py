"""The one node pattern: parameter tables (in process), and the installed executables' exit paths.

Installed executables with real params files (config/params/*.yaml with one key misspelt),
a file that is not YAML, an out-of-range -p value, a stop signal; the table validation and
the descriptors without a node.
"""

from __future__ import annotations

import math
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

from oal_description.params import (
    Param,
    ParameterError,
    ParamTable,
    check_overrides,
    check_params_file,
    params_files,
    renames_node,
)
from oal_description.robot import LIMIT_RAD_MAX, load_robot
from oal_driver.protocol.units import MAX_MOVING_SPEED_RAD_S, RAD_S_PER_SPEED_UNIT, SPEED_UNITS_MAX
from support.ros import installed_executable, private_node, running, spin_until, workspace_env

ROOT = Path(__file__).resolve().parents[1]
ROBOT = load_robot()
NODES = {  # node name -> (package, executable)
    "gait_generator": ("oal_gait", "gait_generator"),
    "ax12_driver": ("oal_driver", "ax12_driver"),
    "mocap_bridge": ("oal_tracking", "mocap_bridge"),
    "trial_recorder": ("oal_tracking", "trial_recorder"),
}


def exe(node: str) -> str:
    return str(installed_executable(*NODES[node]))


def run_node(node: str, *ros_args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([exe(node), "--ros-args", *ros_args], env=workspace_env(), capture_output=True,
                          text=True, timeout=timeout)


def write_params(path: Path, node: str, values: dict) -> str:
    path.write_text(yaml.safe_dump({node: {"ros__parameters": values}}))
    return str(path)


# ------------------------------------------------------------------ the tables, in process

def test_a_row_checks_type_range_and_choices_with_its_name():
    rate = Param("rate_hz", "float", 50.0, "rate", low=0.0, high=1000.0, low_open=True)
    assert rate.check(20) == 20.0 and isinstance(rate.check(20), float)  # an integer is a float here
    for bad, why in [
        (0.0, "need 0 < rate_hz <= 1000, got 0.0"),
        (1e4, "need 0 < rate_hz <= 1000, got 10000.0"),
        (True, "need a number"),
        ("fast", "need a number"),
        (math.nan, "need a finite number"),
    ]:
        with pytest.raises(ParameterError) as err:
            rate.check(bad)
        assert str(err.value).startswith(f"rate_hz: {why}"), str(err.value)
    mode = Param("read_back", "str", "yaw", "mode", choices=("all", "yaw"))
    with pytest.raises(ParameterError, match=r"read_back: 'sideways' is not one of all\|yaw"):
        mode.check("sideways")
    with pytest.raises(ValueError):  # a row whose default it refuses is a programming error
        Param("x", "int", -1, "x", low=0)


def test_unknown_key_names_the_closest_valid_one():
    from oal_gait.gaits.schedule import NODE_PARAMETERS

    with pytest.raises(ParameterError) as err:
        NODE_PARAMETERS.check({"perod_s": 4.0})
    assert str(err.value) == "unknown parameter 'perod_s' for /gait_generator (did you mean 'period_s'?)"
    with pytest.raises(ParameterError,
                       match=r"'zzz' for /gait_generator \(known: allow_below_min_period, amplitude_scale, "
                             r"cycles"):
        NODE_PARAMETERS.check({"zzz": 1})


def test_driver_validation_is_the_pure_table_and_the_robot_rules():
    from oal_driver.settings import node_table, settings_from_parameters

    s = settings_from_parameters({}, ROBOT)
    assert s.port == ROBOT.port and s.max_speed_rad_s == 5.0 and len(s.joints) == len(ROBOT.joints)
    assert [j.servo_id for j in s.joints] == [j.servo_id for j in ROBOT.joints]
    # the AX-12A top moving speed: 1023 register units of 0.111 rpm
    assert MAX_MOVING_SPEED_RAD_S == SPEED_UNITS_MAX * RAD_S_PER_SPEED_UNIT
    assert (
        math.isclose(MAX_MOVING_SPEED_RAD_S, 1023 * 0.111 * 2 * math.pi / 60)
        and 11.8 < MAX_MOVING_SPEED_RAD_S < 11.9
    )
    assert settings_from_parameters({"max_speed_rad_s": MAX_MOVING_SPEED_RAD_S}, ROBOT).max_speed_rad_s > 11.8
    cases = [
        (
            {"max_sped_rad_s": 4.0},
            "unknown parameter 'max_sped_rad_s' for /ax12_driver (did you mean 'max_speed_rad_s'?)",
        ),
        ({"max_speed_rad_s": 12.0}, "max_speed_rad_s: need 0 <= max_speed_rad_s <= 11.8912, got 12.0"),
        ({"startup_speed_rad_s": 0.0}, "startup_speed_rad_s: need 0 < startup_speed_rad_s <= 11.8912"),
        ({"read_back": "sideways"}, "read_back: 'sideways' is not one of all|yaw|rotating|none"),
        ({"latency_timer_ms": 0}, "latency_timer_ms: need 1 <= latency_timer_ms <= 255, got 0"),
        ({"port": ""}, "port: need a non-empty string"),
        (
            {"joint_3.offset_ticks": 600},
            "joint_3.offset_ticks: need -511 <= joint_3.offset_ticks <= 511, got 600",
        ),
        ({"joint_3.direction": 0}, "joint_3.direction: 0 is not one of 1|-1"),
        ({"joint_3.limit_rad": 3.0}, f"joint_3.limit_rad: need 0 < joint_3.limit_rad <= {LIMIT_RAD_MAX:g}"),
        ({"joint_3.servo_id": 1}, "joint parameters: joints: duplicate servo_id [1]"),
        ({"joint_3.sevro_id": 7}, "(did you mean 'joint_3.servo_id'?)"),
    ]
    for values, message in cases:
        with pytest.raises(ParameterError) as err:
            settings_from_parameters(values, ROBOT)
        assert message in str(err.value), (values, str(err.value))
    table = node_table(ROBOT)
    assert table["joint_3.servo_id"].default == ROBOT.joint("joint_3").servo_id
    assert table["port"].default == ROBOT.port


def test_the_joint_rules_are_the_robot_descriptions():
    """The driver's per-joint rows are robot.py's JOINT_SERVO_FIELDS renamed, nothing of its own."""
    from oal_description.robot import JOINT_SERVO_FIELDS
    from oal_driver.settings import node_table

    table = node_table(ROBOT)
    for j in ROBOT.joints:
        for f in JOINT_SERVO_FIELDS:
            row = table[f"{j.name}.{f.name}"]
            assert (row.kind, row.low, row.high, row.low_open, row.choices) == (
                f.kind,
                f.low,
                f.high,
                f.low_open,
                f.choices,
            )


def test_mocap_and_recorder_tables():
    from oal_tracking.mocap_settings import settings_from_parameters as mocap
    from oal_tracking.trials.recorder_settings import settings_from_parameters as recorder

    s = mocap({}, ROBOT)
    assert s.bridge.marker_set == ROBOT.marker_set and s.bridge.expected_marker_count == len(ROBOT.marker_s_m)
    assert mocap({"marker_ids": list(range(1, 9))}, ROBOT).bridge.marker_set == ""
    with pytest.raises(ParameterError, match=r"command_port: need 1 <= command_port <= 65535, got 0"):
        mocap({"command_port": 0}, ROBOT)
    with pytest.raises(ParameterError, match=r"did you mean 'server_address'"):
        mocap({"server_adress": "10.0.0.1"}, ROBOT)
    with pytest.raises(ParameterError, match=r"warning_repeat_s: need >= no_frames_warning_s \(2\), got 1"):
        mocap({"warning_repeat_s": 1.0}, ROBOT)
    r = recorder({"output_dir": "/tmp/x", "min_free_mb": 1})
    assert r.min_free_bytes == 1_000_000 and "/joint_states" in r.topics
    with pytest.raises(ParameterError, match=r"flush_period_s: need 0 < flush_period_s <= 60, got 100.0"):
        recorder({"output_dir": "/tmp/x", "flush_period_s": 100.0})
    with pytest.raises(ParameterError, match=r"output_dir: required"):
        recorder({})


def test_params_file_checks_name_the_file_in_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("gait_generator:\n  ros__parameters:\n    period_s: [1, 2\n")
    with pytest.raises(ParameterError) as err:
        check_params_file(bad)
    assert str(err.value).startswith(f"params file {bad}: not valid YAML at line 4") and "\n" not in str(
        err.value
    )
    with pytest.raises(ParameterError, match="cannot read it"):
        check_params_file(tmp_path / "absent.yaml")
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("just text\n")
    with pytest.raises(ParameterError, match="need a mapping"):
        check_params_file(scalar)
    argv = ["x", "--ros-args", "--params-file", "a.yaml", "-p", "b:=1", "--", "--params-file", "not-ros.yaml"]
    assert params_files(argv) == [Path("a.yaml")]


def test_a_p_value_that_is_not_yaml_is_one_line():
    check_overrides(["x", "--ros-args", "-p", "a:=[1, 2]", "-p", "b:=text", "--", "-p", "c:=[1,"])
    with pytest.raises(ParameterError, match=r"^-p a:=\[1,: the value is not valid YAML"):
        check_overrides(["x", "--ros-args", "-p", "a:=[1,"])
    with pytest.raises(ParameterError, match="need name:=value"):
        check_overrides(["x", "--ros-args", "-p", "a=1"])


def test_a_misspelt_node_section_is_refused_other_nodes_sections_are_not(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("gait_generatr:\n  ros__parameters:\n    period_s: 4.0\n")
    with pytest.raises(ParameterError) as err:
        check_params_file(path, "gait_generator")
    assert (
        str(err.value) == f"params file {path}: section 'gait_generatr' is for no node here; "
        "did you mean 'gait_generator'?"
    )
    check_params_file(path, None)  # a renamed node: not judged
    for text in (
        "gait_generator:\n  ros__parameters: {period_s: 4.0}\n",  # its own section
        "/**:\n  ros__parameters: {use_sim_time: false}\n",  # the wildcard
        "/lab:\n  gait_generator:\n    ros__parameters: {cycles: 3}\n",  # in a namespace
        "ax12_driver:\n  ros__parameters: {rate_hz: 50.0}\n"  # one experiment's file, other nodes
        "trial_recorder:\n  ros__parameters: {min_free_mb: 64.0}\n",
    ):
        path.write_text(text)
        check_params_file(path, "gait_generator")
    assert renames_node(["x", "--ros-args", "-r", "__node:=gait_2"]) and not renames_node(["x", "-p", "a:=1"])


def test_descriptors_carry_the_ranges():
    from oal_description.node_shell import descriptor
    from oal_gait.gaits.schedule import NODE_PARAMETERS

    d = descriptor(NODE_PARAMETERS["rate_hz"])
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.0, 1000.0)
    assert d.additional_constraints == "0 < rate_hz <= 1000" and d.dynamic_typing and not d.read_only
    c = descriptor(NODE_PARAMETERS["cycles"])
    assert c.integer_range[0].from_value == 0 and not c.floating_point_range
    assert descriptor(NODE_PARAMETERS["robot_file"]).read_only


@pytest.mark.parametrize(
    "command, names",
    [
        ("gait-node", ["period_s", "rate_hz", "robot_file", "0 < rate_hz <= 1000"]),
        (
            "driver-node",
            ["max_speed_rad_s", "<joint>.servo_id", "0 <= max_speed_rad_s <= 11.8912", "robot_file"],
        ),
        ("mocap-node", ["server_address", "one of head_to_tail|tail_to_head", "robot_file"]),
        ("record", ["flush_period_s", "0 < flush_period_s <= 60", "robot_file"]),
    ],
)
def test_help_lists_every_row_of_the_table(command, names):
    from oal_bringup.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    text = sub.format_help()
    for name in names:
        assert name in text, (name, text)
    table: ParamTable
    if command == "gait-node":
        from oal_gait.gaits.schedule import NODE_PARAMETERS as table
    elif command == "driver-node":
        from oal_driver.settings import PARAMETERS as table
    elif command == "mocap-node":
        from oal_tracking.mocap_settings import PARAMETERS as table
    else:
        from oal_tracking.trials.recorder_settings import PARAMETERS as table
    assert all(f"  {n} (" in text for n in table.names)


# ------------------------------------------------------------------ the installed executables


def typo_file(tmp_path: Path, node: str, source: str, good: str, bad: str) -> str:
    """A real params file of config/params with one key misspelt."""
    text = (ROOT / "config" / "params" / source).read_text()
    assert f"    {good}:" in text
    path = tmp_path / f"{node}.yaml"
    path.write_text(text.replace(f"    {good}:", f"    {bad}:", 1))
    return str(path)


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize(
    "node, source, good, bad",
    [
        ("gait_generator", "sparse_posts_ellipse.yaml", "period_s", "perod_s"),
        ("ax12_driver", "driver.yaml", "max_speed_rad_s", "max_sped_rad_s"),
    ],
)
def test_installed_node_refuses_a_misspelt_key_in_a_real_params_file(tmp_path, node, source, good, bad):
    res = run_node(node, "--params-file", typo_file(tmp_path, node, source, good, bad))
    out = res.stdout + res.stderr
    assert res.returncode == 2, out
    assert f"unknown parameter '{bad}' for /{node} (did you mean '{good}'?)" in out
    assert "Traceback" not in out and "torque on" not in out  # refused before anything is opened


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize(
    "node, values, message",
    [
        (
            "mocap_bridge",
            {"comand_port": 1510},
            "unknown parameter 'comand_port' for /mocap_bridge (did you mean 'command_port'?)",
        ),
        (
            "trial_recorder",
            {"output_dir": "OUT", "flush_perod_s": 1.0},
            "unknown parameter 'flush_perod_s' for /trial_recorder (did you mean 'flush_period_s'?)",
        ),
    ],
)
def test_installed_bridge_and_recorder_refuse_a_misspelt_key(tmp_path, node, values, message):
    values = {k: str(tmp_path / "data") if v == "OUT" else v for k, v in values.items()}
    res = run_node(node, "--params-file", write_params(tmp_path / "p.yaml", node, values))
    out = res.stdout + res.stderr
    assert res.returncode == 2 and message in out and "Traceback" not in out, out
    assert not (tmp_path / "data").exists()  # the recorder created nothing


@pytest.mark.ros
@pytest.mark.parametrize("node", sorted(NODES))
def test_installed_node_with_a_params_file_that_is_not_yaml_one_line_exit_2(tmp_path, node):
    bad = tmp_path / "broken.yaml"
    bad.write_text(f"{node}:\n  ros__parameters:\n    rate_hz: [50.0\n")
    res = run_node(node, "--params-file", str(bad), timeout=30)
    assert res.returncode == 2
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and f"params file {bad}: not valid YAML at line 4" in lines[0], res.stderr


@pytest.mark.ros
def test_installed_node_refuses_a_params_file_whose_section_is_misspelt(tmp_path):
    path = write_params(tmp_path / "p.yaml", "gait_generatr", {"period_s": 4.0})
    res = run_node("gait_generator", "--params-file", path, timeout=30)
    assert (
        res.returncode == 2
        and "section 'gait_generatr' is for no node here; did you mean 'gait_generator'?" in res.stderr
        and "Traceback" not in res.stderr
    )


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize(
    "node, arg, message",
    [
        ("gait_generator", "rate_hz:=5000.0", "rate_hz: need 0 < rate_hz <= 1000, got 5000.0"),
        (
            "ax12_driver",
            "max_speed_rad_s:=20.0",
            "max_speed_rad_s: need 0 <= max_speed_rad_s <= 11.8912, got 20.0",
        ),
        ("mocap_bridge", "data_port:=70000", "data_port: need 1 <= data_port <= 65535, got 70000"),
        ("trial_recorder", "min_free_mb:=-1.0", "min_free_mb: need min_free_mb >= 0, got -1.0"),
    ],
)
def test_installed_node_refuses_an_out_of_range_value(node, arg, message):
    res = run_node(node, "-p", arg)
    out = res.stdout + res.stderr
    assert res.returncode == 2 and message in out and "Traceback" not in out, out


@pytest.fixture
def ros():
    with private_node("node_shell_test") as pair:
        yield pair


def _wait_for(proc: subprocess.Popen[str], text: str, timeout: float) -> str:
    """Read the process output until ``text`` appears (the lines so far)."""
    seen: list[str] = []
    deadline = time.monotonic() + timeout
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        if text in line:
            return "".join(seen)
    raise AssertionError(f"{text!r} not seen within {timeout} s: {''.join(seen)}")


@pytest.mark.ros
@pytest.mark.slow
def test_gait_node_describes_ranges_refuses_out_of_range_sets_and_logs_its_robot_file(ros, tmp_path):
    from rcl_interfaces.srv import DescribeParameters, SetParameters
    from rclpy.parameter import Parameter

    node, executor = ros
    robot = tmp_path / "my_robot.yaml"
    shutil.copy(ROOT / "config" / "robot.yaml", robot)
    with running(
        [exe("gait_generator"), "--ros-args", "-p", f"robot_file:={robot}"],
        env=workspace_env(),
        stop_signal=signal.SIGTERM,
    ) as proc:
        head = _wait_for(proc, "gait 'sparse_ellipse'", 60.0)
        assert f"robot description: {robot.resolve()}" in head
        describe = node.create_client(DescribeParameters, "/gait_generator/describe_parameters")
        assert spin_until(executor, describe.service_is_ready, 20.0)
        future = describe.call_async(DescribeParameters.Request(names=["rate_hz", "cycles", "robot_file"]))
        assert spin_until(executor, future.done, 10.0)
        rate, cycles, robot_file = future.result().descriptors
        assert (rate.floating_point_range[0].from_value, rate.floating_point_range[0].to_value) == (
            0.0,
            1000.0,
        )
        assert cycles.integer_range[0].from_value == 0 and robot_file.read_only
        assert "Rate of joint_commands" in rate.description
        setp = node.create_client(SetParameters, "/gait_generator/set_parameters")
        assert spin_until(executor, setp.service_is_ready, 10.0)
        future = setp.call_async(
            SetParameters.Request(
                parameters=[
                    Parameter("rate_hz", value=5000.0).to_parameter_msg(),
                    Parameter("cycles", value=-2).to_parameter_msg(),
                    Parameter("robot_file", value="/elsewhere.yaml").to_parameter_msg(),
                ]
            )
        )
        assert spin_until(executor, future.done, 10.0)
        results = future.result().results
        assert not any(r.successful for r in results)
        assert "out of range" in results[0].reason and "out of range" in results[1].reason
        assert "read-only" in results[2].reason or "read only" in results[2].reason
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0 and "SIGTERM received, shutting down" in out and "Traceback" not in out


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_recorder_stops_on_either_signal_exit_0_with_its_bag_closed(tmp_path, sig):
    out_dir = tmp_path / "data"
    cmd = [exe("trial_recorder"), "--ros-args", "-p", f"output_dir:={out_dir}", "-p", "trial_name:=t"]
    with running(cmd, env=workspace_env()) as proc:
        head = _wait_for(proc, "recording ", 60.0)
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, head + out
    assert f"{signal.Signals(sig).name} received, shutting down" in out and "closed " in out
    assert "robot description: " in head and "Traceback" not in head + out
    assert yaml.safe_load((out_dir / "t" / "trial.yaml").read_text())["end_time_ns"] > 0


@pytest.mark.ros
@pytest.mark.slow
def test_driver_logs_the_robot_file_it_was_given_and_a_bad_one_exits_2(tmp_path):
    robot = tmp_path / "robot.yaml"
    shutil.copy(ROOT / "config" / "robot.yaml", robot)
    res = run_node("ax12_driver", "-p", f"robot_file:={robot}", "-p", f"port:={tmp_path / 'absent'}")
    out = res.stdout + res.stderr
    assert (
        res.returncode == 1
        and f"robot description: {robot.resolve()}" in out
        and "cannot open serial port" in out
    )
    broken = tmp_path / "broken_robot.yaml"
    broken.write_text((ROOT / "config" / "robot.yaml").read_text().replace("servo_id: 3", "servo_id: 300", 1))
    res = run_node("ax12_driver", "-p", f"robot_file:={broken}")
    out = res.stdout + res.stderr
    assert (
        res.returncode == 2 and "servo_id: need 0 <= servo_id <= 253, got 300" in out and str(broken) in out
    )


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_driver_signal_as_soon_as_torque_is_requested_exit_0_torque_off_last(tmp_path, sig):
    """A signal during start-up ends it the ordered way: start-up finishes, then one torque-off write."""
    from oal_driver.mock.bus_server import MockBusProcess, read_trace

    torque_off = bytes.fromhex("fffffe04031800e2")  # WRITE(254, 24, 0): the broadcast torque off
    trace = tmp_path / "trace"
    params = write_params(
        tmp_path / "driver.yaml",
        "ax12_driver",
        {"port": str(tmp_path / "bus"), "latency_timer_ms": 16, "command_timeout_s": 1.0},
    )
    cmd = [
        exe("ax12_driver"),
        "--ros-args",
        "--params-file",
        str(ROOT / "config" / "params" / "driver.yaml"),
        "--params-file",
        params,
    ]
    with (
        MockBusProcess(["--ids", "1-11", "--trace", str(trace)], link=tmp_path / "bus") as mock,
        running(cmd, env=workspace_env()) as proc,
    ):
        head = _wait_for(proc, "moving to the straight pose", 60.0)
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=30)
        torque = set(mock.control.state()["state"]["torque_enable"].values())
    assert proc.returncode == 0, head + out
    assert f"{signal.Signals(sig).name} received, shutting down" in out and "Traceback" not in head + out
    packets = read_trace(trace)
    assert packets[-1][1].raw == torque_off and sum(p.raw == torque_off for _, p in packets) == 1
    assert torque == {0}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_tools_stop_signal_is_held_while_inside_rclpy_and_raised_when_it_returns(sig):
    """``oal trial``'s session: a signal never raises inside an rclpy call (that breaks the
    executor), it is raised as KeyboardInterrupt at the end of the block, or at once outside."""
    import os

    from rclpy.context import Context

    from oal_description.node_shell import ClientSession

    session = ClientSession(Context())
    previous = signal.signal(sig, session.on_signal)
    try:
        reached_end_of_block = False
        with pytest.raises(KeyboardInterrupt, match=signal.Signals(sig).name), session.ros():
            with session.ros():  # nested blocks: raised when the outermost returns
                os.kill(os.getpid(), sig)
                time.sleep(0.01)
            reached_end_of_block = True
        assert reached_end_of_block
        with pytest.raises(KeyboardInterrupt):  # outside a block: at once
            os.kill(os.getpid(), sig)
            time.sleep(1.0)
        with session.ros():  # nothing left pending
            pass
    finally:
        signal.signal(sig, previous)
