"""The XML launch files and `oal launch`: the files parse, the subset is exact, the sim file runs."""

from __future__ import annotations

import ast
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml
import yourdfpy

from oal_bringup.launch_xml import LaunchError, PackageIndex, load_launch, parse_arguments
from oal_tracking.natnet.sim import free_udp_port
from support.ros import (
    get_remote_parameters,
    installed_executable,
    private_node,
    running,
    spin_until,
    workspace_env,
)

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "oal_bringup" / "launch"
FILES = ("robot.launch.xml", "sim.launch.xml", "experiment.launch.xml")
PARAMS = ROOT / "config" / "params" / "sparse_posts_ellipse.yaml"


@pytest.fixture(scope="module")
def env():
    return workspace_env()


@pytest.fixture(scope="module")
def share(env):
    return PackageIndex.from_env(env).share("oal_bringup") / "launch"


@pytest.mark.parametrize("name", FILES)
def test_installed_launch_files_are_the_sources(share, name):
    assert (share / name).read_text() == (SOURCE / name).read_text()


def _exe(node):
    return Path(node.cmd[0]).relative_to(Path(node.cmd[0]).parents[3])


def test_robot_launch_file(share, env):
    with pytest.raises(LaunchError, match="launch argument 'params' is required"):
        load_launch(share / "robot.launch.xml", {}, env)
    nodes = load_launch(share / "robot.launch.xml", {"params": str(PARAMS), "output_dir": "/tmp/x"}, env)
    assert [(n.name, str(_exe(n))) for n in nodes] == [
        ("ax12_driver", "oal_driver/lib/oal_driver/ax12_driver"),
        ("mocap_bridge", "oal_tracking/lib/oal_tracking/mocap_bridge"),
        ("gait_generator", "oal_gait/lib/oal_gait/gait_generator"),
        ("trial_recorder", "oal_tracking/lib/oal_tracking/trial_recorder"),
    ]
    desc = PackageIndex.from_env(env).share("oal_description")
    driver, bridge, gait, recorder = (list(n.cmd) for n in nodes)
    assert driver[1:] == ["--ros-args", "-r", "__node:=ax12_driver",
                          "--params-file", str(desc / "config" / "params" / "driver.yaml")]
    assert bridge[-1] == str(desc / "config" / "params" / "mocap.yaml")
    assert gait[-2:] == ["--params-file", str(PARAMS)]  # the experiment's file, through the include
    assert recorder[-6:] == ["-p", "output_dir:='/tmp/x'", "-p", "trial_name:=''", "-p", "arena:=''"]
    no_rec = load_launch(share / "robot.launch.xml", {"params": str(PARAMS), "record": "false"}, env)
    assert [n.name for n in no_rec] == ["ax12_driver", "mocap_bridge", "gait_generator"]


@pytest.mark.ros
def test_the_robot_files_mocap_params_are_the_bridges(env):
    """robot.launch.xml gives the bridge config/params/mocap.yaml: every key one it declares, as written."""
    path = ROOT / "config" / "params" / "mocap.yaml"
    values = yaml.safe_load(path.read_text())["mocap_bridge"]["ros__parameters"]
    cmd = [
        str(installed_executable("oal_tracking", "mocap_bridge")),
        "--ros-args",
        "--params-file",
        str(path),
    ]
    with private_node("mocap_params_test") as (node, executor), running(cmd, env=env):
        assert get_remote_parameters(node, "/mocap_bridge", list(values), executor, timeout=30.0) == values


def test_sim_launch_file(share, env):
    nodes = load_launch(share / "sim.launch.xml", {"tty": "/tmp/t", "seed": "4", "natnet_port": "4000"}, env)
    assert [n.name for n in nodes] == [
        "mockbus",
        "mock_world",
        "ax12_driver",
        "mocap_bridge",
        "gait_generator",
        "trial_recorder",
    ]
    by = {n.name: list(n.cmd) for n in nodes}
    assert by["mockbus"][1:7] == ["--ids", "1-11", "--link", "/tmp/t", "--state-udp", "47011"]
    world = by["mock_world"]
    assert "--seed=4" in world and "--truth-csv=" in world and "--arena-json=" in world
    assert world[world.index("--command-port") + 1] == "4000"
    assert "port:='/tmp/t'" in by["ax12_driver"] and "port_wait_s:=30.0" in by["ax12_driver"]
    assert "command_port:=4000" in by["mocap_bridge"]
    with pytest.raises(LaunchError, match="unknown launch argument ttty; declared: .*tty"):
        load_launch(share / "sim.launch.xml", {"ttty": "/tmp/t"}, env)


@pytest.mark.parametrize("name", ["sim.launch.xml", "robot.launch.xml"])
def test_controller_argument_adds_the_controller_node(share, env, name):
    base = {"params": str(PARAMS), "tty": "/tmp/t"} if name == "sim.launch.xml" else {"params": str(PARAMS)}
    if name == "robot.launch.xml":
        base["post_map"] = "/lab/posts.yaml"
    assert "controller" not in [n.name for n in load_launch(share / name, base, env)]  # none: open loop
    nodes = load_launch(share / name, {**base, "controller": "lab", "post_map_seed": "7"}, env)
    names = [n.name for n in nodes]
    assert names.index("gait_generator") < names.index("controller")
    node = next(n for n in nodes if n.name == "controller")
    cmd = list(node.cmd)
    assert str(_exe(node)) == "oal_control/lib/oal_control/controller"
    post_map = "sparse_posts" if name == "sim.launch.xml" else "/lab/posts.yaml"  # sim: the arena itself
    assert "mode:='lab'" in cmd and f"post_map_file:={post_map!r}" in cmd and "post_map_seed:=7" in cmd, cmd


def test_equals_substitutions(prefix):
    text = """<launch><arg name="c" default="none"/>
      <node pkg="p" exec="a" name="on" if="$(not-equals $(var c) none)"/>
      <node pkg="p" exec="b" name="off" if="$(equals $(var c) none)"/></launch>"""
    assert [n.name for n in _load(prefix, text)] == ["off"]
    assert [n.name for n in _load(prefix, text, {"c": "lab"})] == ["on"]
    with pytest.raises(LaunchError, match=r"\$\(equals A B\) takes two values"):
        _load(prefix, '<launch><node pkg="p" exec="a" if="$(equals x)"/></launch>')


# ----------------------------------------------------------------------------- the subset, on a fake prefix


@pytest.fixture
def prefix(tmp_path):
    """An ament prefix with package 'p' (executables 'a' and 'b') and its share directory."""
    root = tmp_path / "prefix"
    (root / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (root / "share" / "ament_index" / "resource_index" / "packages" / "p").write_text("")
    (root / "share" / "p" / "launch").mkdir(parents=True)
    (root / "lib" / "p").mkdir(parents=True)
    for exe in ("a", "b"):
        path = root / "lib" / "p" / exe
        path.write_text("#!/bin/sh\n")
        path.chmod(0o755)
    return root


def _load(prefix, text, arguments=None, env=None, name="t.launch.xml"):
    path = prefix / "share" / "p" / "launch" / name
    path.write_text(text)
    return load_launch(path, arguments or {}, {"AMENT_PREFIX_PATH": str(prefix), **(env or {})})


def test_semantics_of_the_subset(prefix):
    (prefix / "share" / "p" / "launch" / "inner.launch.xml").write_text("""<launch>
      <arg name="who" default="inner-default"/>
      <node pkg="p" exec="b" name="$(var who)" namespace="$(var ns)"/>
    </launch>""")
    (prefix / "share" / "p" / "params.yaml").write_text("b: {ros__parameters: {}}\n")
    nodes = _load(
        prefix,
        """<launch>
      <arg name="ns" default="robot"/>
      <arg name="flag" default="true"/>
      <let name="home" value="$(env OAL_TEST_HOME /nowhere)"/>
      <group>
        <let name="ns" value="scoped"/>
        <node pkg="p" exec="a" name="first" namespace="$(var ns)" output="screen" args="-x '$(var home)/y z'">
          <param from="$(find-pkg-share p)/params.yaml"/>
          <param name="n" value="3"/>
          <param name="s" value="$(var flag)x"/>
          <param name="e" value=""/>
          <remap from="in" to="/$(var ns)/out"/>
        </node>
      </group>
      <node pkg="p" exec="a" name="skipped" if="$(var flag)" unless="true"/>
      <include file="$(find-pkg-share p)/launch/inner.launch.xml">
        <arg name="who" value="from-include"/>
      </include>
      <include file="$(find-pkg-share p)/launch/inner.launch.xml"/>
    </launch>""",
        arguments={"flag": "1"},
    )
    assert [n.name for n in nodes] == ["scoped/first", "robot/from-include", "robot/inner-default"]
    first = nodes[0]
    assert first.output == "screen" and nodes[1].output == "log"
    assert list(first.cmd[1:]) == [
        "-x",
        "/nowhere/y z",
        "--ros-args",
        "-r",
        "__node:=first",
        "-r",
        "__ns:=/scoped",
        "--params-file",
        str(prefix / "share" / "p" / "params.yaml"),
        "-p",
        "n:=3",
        "-p",
        "s:='1x'",
        "-p",
        "e:=''",
        "-r",
        "in:=/scoped/out",
    ]
    env_nodes = _load(
        prefix,
        '<launch><node pkg="p" exec="a" name="$(env OAL_TEST_HOME)"/></launch>',
        env={"OAL_TEST_HOME": "h"},
    )
    assert env_nodes[0].name == "h"
    assert parse_arguments(["a:=1", "b:=x:=", "a:=2"]) == {"a": "2", "b": "x:="}  # ros2 launch's rule
    for bad in ("b:=", "b", ":=1"):  # refused as ros2 launch refuses them (an empty value too)
        with pytest.raises(LaunchError, match=f"malformed launch argument '{bad}', expected format"):
            parse_arguments([bad])


@pytest.mark.parametrize(
    "text, message",
    [
        (
            '<launch><executable cmd="ls"/></launch>',
            r"t.launch.xml:1: <executable> is not supported by oal launch; "
            r"supported tags: launch, arg, let, node",
        ),
        (
            '<launch>\n<node pkg="p" exec="a" respawn="true"/></launch>',
            r"t.launch.xml:2: attribute respawn of <node> is not supported by oal launch",
        ),
        (
            '<launch><node pkg="p" exec="a"><env name="A" value="1"/></node></launch>',
            r"<env> is not supported",
        ),
        (
            '<launch><let name="x" value="$(command ls)"/></launch>',
            r"substitution \$\(command \.\.\.\) is not supported by oal launch; supported: \$\(var\), "
            r"\$\(find-pkg-share\), \$\(env\)",
        ),
        ('<launch><let name="x" value="$(var nope)"/></launch>', r"launch variable 'nope' is not set"),
        ('<launch><let name="x" value="$(env OAL_NO_SUCH_VAR)"/></launch>', r"OAL_NO_SUCH_VAR is not set"),
        ('<launch><let name="x" value="$(var a"/></launch>', r"unbalanced"),
        ('<launch><node pkg="p" exec="a" if="yes"/></launch>', r"condition must be true, false, 1 or 0"),
        (
            '<launch><node pkg="p" exec="a" output="tty"/></launch>',
            r"output='tty'; allowed: screen, log, both",
        ),
        ('<launch><node pkg="p" exec="c"/></launch>', r"no executable 'c' in package 'p' .* it has: a, b"),
        ('<launch><node pkg="q" exec="a"/></launch>', r"package 'q' not found"),
        (
            '<launch><node pkg="p" exec="a"><param from="/no/such.yaml"/></node></launch>',
            r"/no/such.yaml does not exist",
        ),
        ('<launch><node pkg="p" exec="a"/><node pkg="p" exec="a"/></launch>', r"more than one node named a"),
        ('<launch><include file="$(find-pkg-share p)/launch/t.launch.xml"/></launch>', r"includes itself"),
        (
            '<launch><node pkg="p" exec="a">text</node></launch>',
            r"text 'text' inside <node> is not supported",
        ),
        ('<launch><node pkg="p" exec="a"></launch>', r"not well-formed XML"),
        ("<robot/>", r"root element must be <launch>"),
        ('<launch><remap from="a" to="b"/></launch>', r"<remap> is not allowed inside <launch>"),
    ],
)
def test_refuses_what_it_does_not_implement(prefix, text, message):
    with pytest.raises(LaunchError, match=message):
        _load(prefix, text)


# ----------------------------------------------------------------------------- oal launch, for real


def _started_pids(log_text):
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"started (\S+) \(pid (\d+)\)", log_text)}


def _oal_launch(tmp_path, env, *arguments):
    out = open(tmp_path / "oal_launch.txt", "w")  # noqa: SIM115 - closed with the process
    proc = subprocess.Popen(
        [
            str(installed_executable("oal_bringup", "oal")),
            "launch",
            "oal_bringup",
            "sim.launch.xml",
            f"tty:={tmp_path / 'tty'}",
            f"state_port:={free_udp_port()}",
            f"natnet_port:={free_udp_port()}",
            f"output_dir:={tmp_path / 'bags'}",
            *arguments,
            "--log-dir",
            str(tmp_path / "logs"),
        ],
        env=env,
        stdout=out,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    out.close()
    return proc, lambda: (tmp_path / "oal_launch.txt").read_text()


def _wait_for(predicate, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not predicate():
        time.sleep(0.1)
    return predicate()


def _stop(proc, timeout=30.0):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise


@pytest.mark.ros
@pytest.mark.slow
def test_oal_launch_brings_up_the_simulated_robot(tmp_path, env):
    from sensor_msgs.msg import JointState

    proc, text = _oal_launch(tmp_path, env, "trial_name:=session")
    try:
        with private_node("launch_test") as (node, executor):
            states = []
            node.create_subscription(JointState, "joint_states", states.append, 10)
            assert spin_until(
                executor,
                lambda: (
                    len(states) >= 5 and node.count_publishers("mocap/midline") > 0 or proc.poll() is not None
                ),
                60.0,
            ), text()
            assert proc.poll() is None, text()
            assert list(states[-1].name) == [f"joint_{k}" for k in range(1, 12)]
            # every joint of the installed URDF, each message: robot_state_publisher can place every link
            urdf = yourdfpy.URDF.load(
                str(PackageIndex.from_env(env).share("oal_description") / "urdf" / "robot.urdf"),
                load_meshes=False,
            )
            assert all(list(m.name) == urdf.actuated_joint_names for m in states)
            urdf.update_cfg(dict(zip(states[-1].name, states[-1].position, strict=True)))
            ros_nodes = {
                "ax12_driver",
                "mocap_bridge",
                "gait_generator",
                "trial_recorder",
            }  # mock bus/world: no ROS
            assert spin_until(
                executor, lambda: ros_nodes <= {n for n, _ in node.get_node_names_and_namespaces()}, 10.0
            ), node.get_node_names_and_namespaces()
        assert _wait_for((tmp_path / "bags" / "session" / "metadata.yaml").is_file, 15.0), text()
    finally:
        rc = _stop(proc)
    out = text()
    assert rc == 0, out
    assert set(_started_pids(out)) == {
        "mockbus",
        "mock_world",
        "ax12_driver",
        "mocap_bridge",
        "gait_generator",
        "trial_recorder",
    }
    assert "[ax12_driver]" in out and "torque on, running" in out  # screen output, prefixed
    assert re.search(r"exit codes: \{.*\}", out) and "Traceback" not in out
    codes = re.search(r"exit codes: (\{.*\})", out).group(1)
    assert set(ast.literal_eval(codes).values()) == {0}, codes
    assert (tmp_path / "logs" / "mock_world.log").read_text().count("mock world ready") == 1


@pytest.mark.ros
@pytest.mark.slow
def test_oal_launch_stops_everything_when_a_node_dies(tmp_path, env):
    proc, text = _oal_launch(tmp_path, env, "record:=false")
    try:
        assert _wait_for(lambda: "started gait_generator" in text(), 60.0), text()
        time.sleep(2.0)
        os.kill(_started_pids(text())["mock_world"], signal.SIGKILL)
        rc = proc.wait(timeout=60.0)
    finally:
        _stop(proc)
    out = text()
    assert rc == 1, out
    assert "mock_world exited with code -9" in out and "stopping the others" in out
