"""The launch findings of issue 22 (item 5): an explicit "no load port", a sim shutdown in which the
driver exits 0, one policy for a dying node in both runners; and issue 23's launch error line.

There are no `launch`/`launch_ros` wheels here (`pip download ros-jazzy-launch` finds none), so
the files are read by the project's evaluator (oal_bringup/launch_xml.py), which follows
`ros2 launch`'s rules for what they use (docs.ros.org, "Migrating launch files": on_exit="shutdown").
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from oal_bringup import launcher
from oal_bringup.launch_xml import LaunchError, PackageIndex, load_launch, parse_arguments
from oal_driver.mock.options import NO_PORT
from oal_driver.mock.options import add_arguments as mockbus_arguments
from oal_sim.commands.mock_world import add_arguments as world_arguments
from oal_tracking.natnet.sim import free_udp_port
from support.ros import workspace_env

FILES = ("robot.launch.xml", "sim.launch.xml", "experiment.launch.xml")
PARAMS = Path(__file__).resolve().parents[1] / "config" / "params" / "sparse_posts_ellipse.yaml"
OAL = [sys.executable, "-m", "oal_bringup.cli"]


@pytest.fixture(scope="module")
def env():
    return workspace_env()


@pytest.fixture(scope="module")
def share(env):
    return PackageIndex.from_env(env).share("oal_bringup") / "launch"


def _own_args(cmd):
    """A node's own arguments: those before --ros-args."""
    args = list(cmd[1:])
    return args[: args.index("--ros-args")] if "--ros-args" in args else args


def _parse(add, argv):
    p = argparse.ArgumentParser()
    add(p)
    return p.parse_args(argv)


def test_no_load_port_is_the_word_none_in_both_runners(share, env):
    # ros2 launch refuses an empty value on its command line; oal launch refuses it the same way
    with pytest.raises(LaunchError, match=r"malformed launch argument 'load_port:=', expected format"):
        parse_arguments(["load_port:="])
    res = subprocess.run([*OAL, "launch", "oal_bringup", "sim.launch.xml", "load_port:=", "--print"],
                         capture_output=True, text=True, timeout=60, env=env)
    assert res.returncode == 2 and "malformed launch argument 'load_port:='" in res.stderr
    nodes = {n.name: list(n.cmd) for n in load_launch(share / "sim.launch.xml",
                                                      parse_arguments([f"load_port:={NO_PORT}"]), env)}
    bus_args, world = (_own_args(nodes[k]) for k in ("mockbus", "mock_world"))
    assert "--load-udp=none" in bus_args
    assert _parse(mockbus_arguments, bus_args).load_udp is None
    assert "--bus-load-udp=none" in world and _parse(world_arguments, world).bus_load_udp is None
    # a port stays a port; anything else is refused by both
    assert _parse(mockbus_arguments, ["--load-udp=47012"]).load_udp == 47012
    with pytest.raises(SystemExit):
        _parse(world_arguments, ["--state-udp", "1", "--bus-load-udp=nothing"])


def test_demo_passes_none_for_viscous_ground(share, env, tmp_path):
    from oal_bringup.demo import DemoConfig, _sim_nodes

    nodes = _sim_nodes(DemoConfig(ground="viscous"), env, tmp_path, tmp_path / "tty", 1, 2,
                       tmp_path / "a.json", tmp_path / "t.csv", 3)
    by = {n.name: list(n.cmd) for n in nodes}
    assert "--load-udp=none" in by["mockbus"] and "--bus-load-udp=none" in by["mock_world"]


def test_every_node_of_the_files_ends_the_launch_when_it_exits(share, env):
    """robot.launch.xml under ros2 launch does what oal launch does: one node's exit stops them all."""
    for name in FILES:
        args = {"params": str(PARAMS)} if name != "sim.launch.xml" else {}
        nodes = load_launch(share / name, args, env)
        assert nodes and all(n.on_exit == "shutdown" for n in nodes), [(n.name, n.on_exit) for n in nodes]


# ----------------------------------------------------------------------------- oal launch's policy


@pytest.fixture
def prefix(tmp_path):
    """A fake ament prefix: 'dies' prints an error line and exits 3; 'lives' runs until SIGINT."""
    root = tmp_path / "prefix"
    (root / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (root / "share" / "ament_index" / "resource_index" / "packages" / "p").write_text("")
    (root / "share" / "p" / "launch").mkdir(parents=True)
    (root / "lib" / "p").mkdir(parents=True)
    scripts = {
        "dies": "#!/bin/sh\nsleep 0.3\necho 'starting'\n"
                "echo 'dies: error: --arena: no arena dense_post' >&2\nexit 3\n",
        "lives": "#!/bin/sh\ntrap 'echo stopped; exit 0' INT TERM\nwhile true; do sleep 0.05; done\n",
    }
    for exe, text in scripts.items():
        path = root / "lib" / "p" / exe
        path.write_text(text)
        path.chmod(0o755)
    return root


def _run(prefix, tmp_path, text, wait_s=3.0):
    path = prefix / "share" / "p" / "launch" / "t.launch.xml"
    path.write_text(text)
    env = {"AMENT_PREFIX_PATH": str(prefix), "PATH": os.environ["PATH"]}
    nodes = load_launch(path, {}, env)
    stop = threading.Event()
    lines: list[str] = []
    threading.Timer(wait_s, stop.set).start()
    rc = launcher.run(nodes, env, tmp_path / "logs", stop, out=lines.append)
    stop.set()
    return rc, lines


def test_oal_launch_follows_on_exit_and_shows_a_log_nodes_error_line(prefix, tmp_path):
    t0 = time.monotonic()
    rc, lines = _run(prefix, tmp_path, """<launch>
      <node pkg="p" exec="lives" name="lives" on_exit="shutdown"/>
      <node pkg="p" exec="dies" name="dies" on_exit="shutdown" output="log"/>
    </launch>""", wait_s=20.0)
    assert rc == 1 and time.monotonic() - t0 < 15.0  # ended by the node's exit, not by the timer
    (said,) = [ln for ln in lines if "dies exited with code 3" in ln]
    assert said.endswith(": dies: error: --arena: no arena dense_post; stopping the others")
    assert "'lives': 0" in lines[-1]
    # without on_exit="shutdown" the others go on, as under ros2 launch
    rc, lines = _run(prefix, tmp_path / "2", """<launch>
      <node pkg="p" exec="lives" name="lives" on_exit="shutdown"/>
      <node pkg="p" exec="dies" name="dies" output="screen"/>
    </launch>""", wait_s=2.5)
    (said,) = [ln for ln in lines if "dies exited with code 3" in ln]
    assert said.endswith('the others go on (it has no on_exit="shutdown")')
    assert "no arena dense_post" not in said  # a screen node's line was echoed already, not repeated
    assert sum("no arena dense_post" in ln for ln in lines) == 1
    assert any("stopping every node" in ln for ln in lines) and rc == 1  # a failed node fails the launch


@pytest.mark.ros
def test_oal_launch_shows_the_mock_worlds_own_error(tmp_path, env):
    res = subprocess.run(
        [*OAL, "launch", "oal_bringup", "sim.launch.xml", "arena:=dense_post", f"tty:={tmp_path / 'tty'}",
         f"state_port:={free_udp_port()}", f"natnet_port:={free_udp_port()}", "record:=false",
         "--log-dir", str(tmp_path / "logs")],
        capture_output=True, text=True, timeout=120, env=env,
    )
    assert res.returncode == 1, res.stdout + res.stderr
    (said,) = [ln for ln in res.stdout.splitlines() if "mock_world exited with code 2" in ln]
    assert "oal mock-world: error: --arena: " in said and "dense_post" in said
    assert "Traceback" not in res.stdout


# ----------------------------------------------------------------------------- the sim shutdown order


def _start(cmd, env, log):
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def _wait_text(path: Path, needle: str, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if needle in path.read_text(errors="replace"):
            return True
        time.sleep(0.05)
    return False


@pytest.mark.ros
@pytest.mark.slow
def test_sim_shutdown_the_driver_exits_0_and_a_port_lost_while_running_is_still_an_error(tmp_path, env,
                                                                                        share):
    """ros2 launch signals every node at once; the bus getting it first was the driver's exit 1."""
    def pair(run: str):
        tty = tmp_path / f"tty_{run}"
        nodes = {n.name: list(n.cmd) for n in load_launch(
            share / "sim.launch.xml", {"tty": str(tty), "state_port": str(free_udp_port()),
                                       "load_port": NO_PORT, "record": "false"}, env)}
        logs = {k: tmp_path / f"{k}_{run}.log" for k in ("mockbus", "ax12_driver")}
        handles = {k: open(v, "w") for k, v in logs.items()}  # noqa: SIM115
        bus = _start(nodes["mockbus"], env, handles["mockbus"])
        deadline = time.monotonic() + 20
        while not tty.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        driver = _start(nodes["ax12_driver"], env, handles["ax12_driver"])
        assert _wait_text(logs["ax12_driver"], "torque on, running", 60.0), logs["ax12_driver"].read_text()
        time.sleep(0.5)
        return bus, driver, logs, handles

    def finish(procs, handles):
        codes = []
        for p in procs:
            try:
                codes.append(p.wait(timeout=20))
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                codes.append(p.wait())
        for h in handles.values():
            h.close()
        return codes

    bus, driver, logs, handles = pair("sigint")
    os.killpg(bus.pid, signal.SIGINT)  # the bus first, the driver 20 ms later: the order that failed
    time.sleep(0.02)
    os.killpg(driver.pid, signal.SIGINT)
    bus_rc, driver_rc = finish([bus, driver], handles)
    text = logs["ax12_driver"].read_text()
    assert (driver_rc, bus_rc) == (0, 0), text
    assert f"serial port '{tmp_path / 'tty_sigint'}' lost" not in text
    assert "torque off on every servo (broadcast write)" in text  # the shutdown write reached the bus
    # the adapter pulled while the driver runs (the bus ends at once on SIGTERM): still exit 1
    bus, driver, logs, handles = pair("lost")
    os.killpg(bus.pid, signal.SIGTERM)
    driver_rc, bus_rc = finish([driver, bus], handles)
    assert driver_rc == 1 and bus_rc == 0
    assert f"serial port '{tmp_path / 'tty_lost'}' lost" in logs["ax12_driver"].read_text()
