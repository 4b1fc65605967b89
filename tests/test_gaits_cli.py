"""`oal gaits list|show`, `oal gait-node --help`, and the experiment parameter files."""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest
import yaml

from oal_bringup import cli
from oal_description import modes
from oal_description.configdir import config_dir
from oal_description.robot import load_robot
from oal_gait.gaits import paths as gaitpaths
from oal_gait.gaits.schedule import PARAMETERS, settings_from_parameters

ROBOT = load_robot()


def oal(*args: str) -> subprocess.CompletedProcess:
    """Run `oal ARGS` in this process (fast); returns code and captured output like subprocess.run."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(list(args))
        except SystemExit as exc:  # --help
            code = int(exc.code or 0)
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def test_the_oal_executable_runs_the_command():
    out = subprocess.run(
        [sys.executable, "-m", "oal_bringup.cli", "gaits", "list"], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0 and "sparse_ellipse" in out.stdout


def test_list_json_gives_name_description_source_of_every_gait():
    out = oal("gaits", "list", "--json")
    assert out.returncode == 0, out.stderr
    gaits = json.loads(out.stdout)
    by = {g["name"]: g for g in gaits}
    for name in (
        "travelling_wave",
        "standing_wave",
        "sparse_ellipse",
        "ellipse_phi0_theta45",
        "ellipse_phi45_theta126",
        "travelling_wave_fs1p00",
    ):
        assert by[name]["description"] and by[name]["source"]["kind"] == "template"
        assert by[name]["file"].endswith("paper.yaml")
    assert by["sparse_ellipse"]["shape"]["template"]["phi"] == pytest.approx(math.pi / 4)


def test_list_of_one_file_and_its_errors(tmp_path):
    out = oal("gaits", "list", "--file", str(config_dir() / "gaits" / "paper.yaml"), "--json")
    assert out.returncode == 0 and {g["library"] for g in json.loads(out.stdout)} == {"paper"}
    bad = tmp_path / "bad.yaml"
    bad.write_text("library: x\ngaits: []\n")
    out = oal("gaits", "list", "--file", str(bad))
    assert out.returncode == 2 and f"{bad}: gaits: expected a non-empty list" in out.stderr


def test_show_json_gives_the_joint_angles_of_the_definition():
    out = oal(
        "gaits", "show", "ellipse_phi45_theta22p5", "--samples", "9", "--amplitude-scale", "1.2", "--json"
    )
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert info["joint_names"] == list(ROBOT.yaw_joint_names)
    phase = np.asarray(info["phase"])
    np.testing.assert_allclose(phase, np.linspace(0, 1, 9))
    w = 1.2 * gaitpaths.ellipse(2 * math.pi * phase, 0.7, math.pi / 4, math.pi / 8)
    np.testing.assert_allclose(info["shape"], w, atol=1e-12)
    np.testing.assert_allclose(
        info["joint_angles_rad"], modes.joint_angles(modes.serpenoid_basis(6, 0.5), w), atol=1e-12
    )
    assert max(info["peak_abs_rad"]) <= 1.5708


#: the gaits `oal design --write` put into the optimized library (issue 21: arena_sparse, arena_dense)
ARENA_DESIGNED = [
    g["name"]
    for g in yaml.safe_load((config_dir() / "gaits" / "optimized.yaml").read_text())["gaits"]
    if g["name"].startswith("arena_")
]
ARENA_OF = {"arena_sparse": "sparse_posts", "arena_dense": "dense_posts"}


@pytest.mark.parametrize("name", ARENA_DESIGNED)
def test_show_json_gives_an_arena_designed_gaits_test_seed_figures(name):
    """The arena-designed gaits (oal design) carry their test on study seeds apart from the design
    seeds: mean within its interval, and "beats" exactly when the paired interval is above 0."""
    out = oal("gaits", "show", name, "--samples", "3", "--json")
    assert out.returncode == 0, out.stderr
    ev = json.loads(out.stdout)["evaluation"]
    assert ev["arena"] == ARENA_OF.get(name, ev["arena"])
    seeds, design = ev["test_seeds"], ev["design"]["design_seeds"]
    assert len(seeds) >= 50 and max(seeds) < 1000 <= min(design)
    assert ev["ci95"][0] <= ev["mean_bl"] <= ev["ci95"][1]
    for v in ev["against"].values():
        lo, hi = v["difference_ci95"]
        assert lo <= v["difference_bl"] <= hi and v["beats"] == (lo > 0)
    assert ev["beats_all"] == all(v["beats"] for v in ev["against"].values())
    assert "per_seed_bl" not in ev  # the per-seed values stay in the `oal design --out` record


def test_show_errors_are_clear():
    out = oal("gaits", "show", "nope")
    assert out.returncode == 2 and "unknown gait 'nope'" in out.stderr and "sparse_ellipse" in out.stderr
    out = oal("gaits", "show", "sparse_ellipse", "--amplitude-scale", "3")
    assert out.returncode == 2 and "beyond the joint limit 1.5708 rad" in out.stderr
    out = oal("gaits", "show", "sparse_ellipse", "--samples", "1")
    assert out.returncode == 2 and "--samples must be >= 2" in out.stderr


def test_help_of_the_commands():
    for args in (
        ("gaits", "--help"),
        ("gaits", "list", "--help"),
        ("gaits", "show", "--help"),
        ("gait-node", "--help"),
    ):
        out = oal(*args)
        assert out.returncode == 0 and "usage: oal" in out.stdout
    assert "--ros-args" in oal("gait-node", "--help").stdout


# the experiment files: those with gait_generator parameters (config/params/ also holds other nodes' files)
PARAM_FILES = sorted(
    p
    for p in (config_dir() / "params").glob("*.yaml")
    if "gait_generator" in (yaml.safe_load(p.read_text()) or {})
)


def test_there_is_a_parameter_file_per_paper_experiment():
    names = {p.stem for p in PARAM_FILES}
    assert {
        "sparse_posts_ellipse",
        "sparse_posts_phi_sweep",
        "sparse_posts_theta_sweep",
        "dense_posts_travelling_wave",
        "dense_posts_phi_sweep",
        "parallel_walls_fs",
        "beyond_reach_posts_ellipse",
        "single_post_head_contact_left",
        "single_post_head_contact_right",
    } <= names


@pytest.mark.parametrize("path", PARAM_FILES, ids=lambda p: p.stem)
def test_parameter_files_are_valid_settings_for_the_node(path):
    data = yaml.safe_load(path.read_text())
    params = data["gait_generator"]["ros__parameters"]
    assert set(params) <= set(PARAMETERS.names)
    for name, value in params.items():  # the node declares these types
        default = PARAMETERS[name].default
        assert type(value) is type(default), (name, value)
    values = PARAMETERS.defaults() | params
    s = settings_from_parameters(values, ROBOT.yaw_joint_names, ROBOT.yaw_limits_rad())
    assert s.cycles == 3  # the paper's protocol
    arena = path.read_text().split("Arena: config/arenas/")[1].split(".yaml")[0]
    assert (config_dir() / "arenas" / f"{arena}.yaml").is_file()
    # every gait a sweep comment names exists and is valid too
    comments = "\n".join(line for line in path.read_text().splitlines() if line.startswith("#"))
    for name in re.findall(r"(?<![\w/])((?:ellipse_|travelling_wave|standing_wave)\w*)", comments):
        settings_from_parameters(values | {"gait": name}, ROBOT.yaw_joint_names, ROBOT.yaw_limits_rad())
