"""One config/ for the venv tools and the installed nodes (colcon --symlink-install), or the mismatch said.

The installed executables are run as `ros2 run` runs them (install/<pkg>/lib/<pkg>/<exe> with the
workspace's environment); what they read is compared with the source tree's files by inode, so an
edit of config/ is what they read. A plain-copy install that differs from its source is reported.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
from pathlib import Path

import pytest

from oal_description import configdir
from support.ros import installed_executable, workspace_env

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "config"


def _share() -> Path:
    return ROOT / "ros2_ws" / "install" / "oal_description" / "share" / "oal_description" / "config"


def test_every_installed_config_file_is_the_source_file():
    files = sorted(p.relative_to(SOURCE) for ext in ("*.yaml", "*.json") for p in SOURCE.rglob(ext))
    assert files, "no config files"
    for rel in files:
        installed = _share() / rel
        assert installed.exists(), f"{installed} missing: build the workspace (make ws)"
        assert os.path.samefile(installed, SOURCE / rel), (
            f"{installed} is a copy, not the source file: build with colcon --symlink-install (make ws)")


def _installed_oal(env: dict[str, str], *args: str) -> dict:
    out = subprocess.run([str(installed_executable("oal_bringup", "oal")), *args], capture_output=True,
                         text=True, env=env, timeout=60, cwd="/")
    assert out.returncode == 0, out.stderr
    assert "differs from the source tree" not in out.stderr
    return json.loads(out.stdout)


def test_installed_tools_read_the_source_robot_description_and_gait_libraries(capsys):
    from oal_bringup.cli import main as oal_main

    env = workspace_env()  # as `source install/setup.bash` leaves it
    robot = _installed_oal(env, "robot", "--json")
    assert os.path.samefile(robot["source"], SOURCE / "robot.yaml")
    assert oal_main(["gaits", "list", "--json"]) == 0  # the venv's tool, in this process
    venv = json.loads(capsys.readouterr().out)
    # the gait generator node looks gaits up in the same files as `oal gaits list` (and `oal templates
    # --export`, which writes config/gaits/optimized.yaml)
    assert _installed_oal(env, "gaits", "list", "--json") == venv


def _fake_workspace(tmp_path: Path, edit: bool) -> Path:
    """<tmp>/repo/{oal_description/package.xml, config/}; <tmp>/ws/{src/oal_description -> repo, install/}."""
    repo = tmp_path / "repo"
    (repo / "oal_description").mkdir(parents=True)
    (repo / "oal_description" / "package.xml").write_text("<package><name>oal_description</name></package>")
    (repo / "config" / "gaits").mkdir(parents=True)
    (repo / "config" / "robot.yaml").write_text("offset: 0\n")
    (repo / "config" / "gaits" / "paper.yaml").write_text("gaits: {}\n")
    ws = tmp_path / "ws"
    (ws / "src").mkdir(parents=True)
    (ws / "src" / "oal_description").symlink_to(repo / "oal_description")
    share = ws / "install" / "oal_description" / "share" / "oal_description" / "config"
    (share / "gaits").mkdir(parents=True)
    (share / "robot.yaml").write_text("offset: 0\n")
    (share / "gaits" / "paper.yaml").write_text("gaits: {}\n")
    if edit:  # measured offsets edited into the source, and a gait exported, after the build
        (repo / "config" / "robot.yaml").write_text("offset: 7\n")
        (repo / "config" / "gaits" / "optimized.yaml").write_text("gaits: {}\n")
    return share


def test_a_plain_copy_equal_to_its_source_says_nothing(tmp_path):
    share = _fake_workspace(tmp_path, edit=False)
    assert configdir.source_config_of(share) == (tmp_path / "repo" / "config").resolve()
    assert configdir.stale_copy(share) is None


def test_a_stale_plain_copy_names_the_files_and_the_rebuild(tmp_path, caplog):
    share = _fake_workspace(tmp_path, edit=True)
    line = configdir.stale_copy(share)
    assert line is not None and "\n" not in line
    assert "robot.yaml" in line and "gaits/optimized.yaml (not installed)" in line
    assert "colcon build --symlink-install" in line and str(tmp_path / "ws") in line
    # config_dir() says it (once) when it has to use that copy
    with caplog.at_level(logging.WARNING, logger="oal_description.configdir"):
        configdir._report_stale_copy(str(share))
        configdir._report_stale_copy(str(share))
    assert [r.getMessage() for r in caplog.records] == [line]


def test_no_source_tree_no_check(tmp_path):
    share = tmp_path / "install" / "oal_description" / "share" / "oal_description" / "config"
    share.mkdir(parents=True)
    (share / "robot.yaml").write_text("x: 1\n")
    assert configdir.source_config_of(share) is None and configdir.stale_copy(share) is None


@pytest.mark.parametrize("name", ["robot.yaml"])
def test_the_source_checkout_is_preferred(name):
    assert (configdir.config_dir() / name).resolve() == (SOURCE / name).resolve()
