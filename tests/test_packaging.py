"""Every import of every package is declared in its package.xml by a rosdep key that exists, or listed
as pip-only."""

from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = [
    "oal_description", "oal_gait", "oal_driver", "oal_tracking", "oal_control", "oal_sim", "oal_bringup",
]
#: import name -> rosdep key. The python3-* keys were looked up in rosdistro's rosdep/python.yaml
#: (python3-matplotlib excepted: not looked up); the ROS packages are released for Jazzy
#: (dynamixel_sdk: ROBOTIS's ROS 2 package, ros-jazzy-dynamixel-sdk, which installs the Python module).
KEYS = {
    "numpy": "python3-numpy",
    "yaml": "python3-yaml",
    "scipy": "python3-scipy",
    "matplotlib": "python3-matplotlib",
    "serial": "python3-serial",
    "PIL": "python3-pil",
    "pytest": "python3-pytest",
    "dynamixel_sdk": "dynamixel_sdk",
    **{
        m: m
        for m in (
            "rclpy",
            "ament_index_python",
            "rcl_interfaces",
            "builtin_interfaces",
            "sensor_msgs",
            "geometry_msgs",
            "diagnostic_msgs",
            "std_srvs",
            "std_msgs",
            "visualization_msgs",
            "tf2_msgs",
        )
    },
}
#: declared but not imported: pytest's plugin (--timeout), `ros2 launch` for the launch files
#: (ros2launch: ROS 2 core, not looked up here)
NOT_IMPORTED = {"python3-pytest-timeout", "ros2launch"}
#: no rosdep key exists (checked in rosdistro's rosdep/python.yaml): installed with pip
PIP_ONLY = {
    "rosbags": "rosbags",
    "mcap": "mcap",
    "mcap_ros2": "mcap-ros2-support",
    "yourdfpy": "yourdfpy",
    "natnetsdk": "natnetsdk",
    "clarabel": "clarabel",
    "cvxpy": "cvxpy",
    "mujoco": "mujoco-core",
    # issue 21: rosdep keys not looked up (rosdistro is not reachable here): pip, as requirements.txt
    "distributed": "distributed",
    "dask": "dask",  # dask.config (the local cluster's quiet settings), pinned as dask[distributed]
    "tqdm": "tqdm",
    "numba": "numba",
    "cma": "cma",
}


def imports(paths: list[Path]) -> set[str]:
    """Top-level names imported by these files, without the standard library."""
    names: set[str] = set()
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names - set(sys.stdlib_module_names) - {"__future__"}


def manifest(pkg: str) -> tuple[dict[str, set[str]], str]:
    text = (ROOT / pkg / "package.xml").read_text()
    root = ET.fromstring(text)
    deps: dict[str, set[str]] = {}
    for tag in ("depend", "exec_depend", "build_depend", "test_depend"):
        deps[tag] = {e.text.strip() for e in root.findall(tag) if e.text}
    return deps, text


@pytest.mark.parametrize("pkg", PACKAGES)
def test_every_import_is_declared(pkg):
    deps, text = manifest(pkg)
    run = deps["depend"] | deps["exec_depend"]
    used = imports(sorted((ROOT / pkg / pkg).rglob("*.py"))) - {pkg}
    for name in sorted(used):
        if name in PIP_ONLY:
            assert re.search(rf"pip-only[^>]*\b{re.escape(PIP_ONLY[name])}\b", text), (
                f"{pkg}: imports {name} (pip-only): list it in a pip-only comment of package.xml"
            )
        elif name.startswith("oal_"):
            assert name in run, f"{pkg}: imports {name}, package.xml has no <exec_depend>{name}"
        else:
            assert name in KEYS, f"{pkg}: imports {name}: add its rosdep key to this test's table"
            assert KEYS[name] in run, f"{pkg}: imports {name}, package.xml lacks <exec_depend>{KEYS[name]}"


def test_declared_keys_exist_and_the_suite_dependencies_are_declared():
    known = set(KEYS.values()) | set(PACKAGES) | NOT_IMPORTED
    for pkg in PACKAGES:
        deps, _ = manifest(pkg)
        for key in set().union(*deps.values()):
            assert key in known, f"{pkg}/package.xml: {key!r} is not a rosdep key this project checked"
    # the suite runs under `colcon test` of oal_bringup: its test imports are that package's test deps
    deps, text = manifest("oal_bringup")
    have = set().union(*deps.values())
    for pkg in PACKAGES:  # oal_bringup depends on every package, so their run dependencies count
        have |= manifest(pkg)[0]["exec_depend"]
        text += manifest(pkg)[1]
    suite = {"support"} | {p.stem for p in (ROOT / "tests").glob("*.py")}  # the suite's own modules
    used = imports(sorted((ROOT / "tests").rglob("*.py"))) - set(PACKAGES) - suite
    for name in sorted(used):
        if name in PIP_ONLY:
            assert PIP_ONLY[name] in text, f"tests import {name}: list {PIP_ONLY[name]} as pip-only"
        else:
            assert KEYS.get(name) in have, (
                f"tests import {name}: declare {KEYS.get(name, name)} in oal_bringup"
            )


def test_robot_requirements_are_pinned_as_in_requirements_txt():
    def pins(path: Path) -> dict[str, str]:
        out = {}
        for line in path.read_text().splitlines():
            line = line.split("#")[0].strip()
            if line:
                name, _, version = line.partition("==")
                out[re.sub(r"\[.*\]", "", name).lower()] = version
        return out

    robot, main = pins(ROOT / "requirements-robot.txt"), pins(ROOT / "requirements.txt")
    assert robot and all(main.get(name) == v for name, v in robot.items()), (robot, main)
    assert set(PIP_ONLY.values()) <= set(robot)  # every pip-only dependency is in the robot's list
