"""`oal optimize`, `oal templates`, `oal reproduce` and the committed optimized gait library."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from oal_description.configdir import config_dir
from oal_description.robot import load_robot
from oal_gait.gaits import library as gaitlib

OAL = Path(sys.executable).with_name("oal")


def _oal(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(OAL), *args], capture_output=True, text=True, timeout=240)


def test_optimize_json_has_the_issue_keys_and_a_valid_path():
    res = _oal("optimize", "--i0", "1", "--side", "left", "--grid", "12", "--ground", "viscous", "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    for key in ("max_displacement_bl", "path", "start", "end", "v2_nonconservative_residual", "seconds"):
        assert key in info
    path = np.asarray(info["path"])
    assert path.shape[1] == 2 and path.shape[0] >= 2
    assert info["start"] == path[0].tolist() and info["end"] == path[-1].tolist()
    # lattice moves only: one axis step of 2 theta_m / n per move
    tm = info["parameters"]["theta_m_rad"]
    steps = np.abs(np.diff(path, axis=0))
    np.testing.assert_allclose(steps.max(axis=1), 2 * tm / 12, rtol=1e-9)
    np.testing.assert_allclose(steps.min(axis=1), 0, atol=1e-12)
    assert info["max_displacement_bl"] == pytest.approx(info["path_line_integral_m"] / 0.72)
    assert 0 <= info["v2_nonconservative_residual"] < 1
    assert info["max_joint_angle_rad"] <= info["joint_limit_rad"] + 1e-9


def test_optimize_json_reports_the_paper_score_and_the_exact_closed_cycle():
    res = _oal("optimize", "--i0", "1", "--side", "left", "--grid", "12", "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert info["paper"]["score_bl"] == info["max_displacement_bl"] and info["paper"]["path"] == info["path"]
    cyc = info["exact_cycle"]
    for key in ("forward_bl", "lateral_bl", "turn_rad", "contact_fraction"):
        assert math.isfinite(cyc[key])
    assert 0.0 < cyc["contact_fraction"] <= 1.0 and 0.0 < cyc["path_fraction"] < 1.0
    assert cyc["admissible"] == (abs(cyc["turn_rad"]) <= cyc["max_turn_rad"])


def test_optimize_paper_algorithm_and_mirror_agree():
    a = json.loads(
        _oal("optimize", "--grid", "8", "--ground", "viscous", "--algorithm", "paper", "--json").stdout
    )
    b = json.loads(_oal("optimize", "--grid", "8", "--ground", "viscous", "--side", "right", "--json").stdout)
    assert a["max_displacement_bl"] == pytest.approx(b["max_displacement_bl"], rel=1e-9)
    np.testing.assert_allclose(np.asarray(b["path"]), -np.asarray(a["path"]), atol=1e-12)


@pytest.mark.parametrize(
    "args,message",
    [
        (["--i0", "0"], "contact link i0 must be an integer in 1..7"),
        (["--i0", "8"], "contact link i0 must be an integer in 1..7"),
        (["--grid", "1"], "grid n must be an integer >= 2"),
        (["--theta-m", "0"], "theta_m must be a finite number > 0"),
        (["--theta-m", "nan"], "theta_m must be a finite number > 0"),
    ],
)
def test_optimize_bad_input_is_a_clear_error(args, message):
    res = _oal("optimize", *args, "--json")
    assert res.returncode == 2
    assert message in res.stderr
    assert "Traceback" not in res.stderr


def test_templates_json(tmp_path):
    res = _oal("templates", "--grid", "16", "--json", "--plot", str(tmp_path))
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert 0 < info["flatness"] <= 1
    assert 0 <= info["orientation_rad"] < math.pi
    counts = info["effective_path_counts"]
    assert set(counts) == {"1", "2", "3"}
    for side_counts in counts.values():
        assert side_counts["left"] == side_counts["right"]  # mirror images
    assert counts["1"]["left"] >= counts["2"]["left"] >= counts["3"]["left"]
    assert all(Path(p).stat().st_size > 10_000 for p in info["plots"])


def test_reproduce_json_is_a_list_of_claims(tmp_path):
    res = _oal("reproduce", "--grid", "16", "--refine-evals", "0", "--json", "--plot", str(tmp_path))
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    assert isinstance(rows, list)
    ids = {r["id"] for r in rows}
    for cid in (
        "best_displacement_i0_1",
        "best_displacement_i0_2",
        "best_displacement_i0_3",
        "ellipse_flatness",
        "ellipse_orientation",
        "fs_largest_curl",
        "dense_optimum_travelling_wave",
    ):
        assert cid in ids
    for cid in (
        "best_displacement_exact_i0_1",
        "displacement_decreases_at_every_theta_m",
        "ellipse_flatness_exact",
        "ellipse_orientation_exact",
    ):
        assert cid in ids
    by_theta = next(r for r in rows if r["id"] == "displacement_decreases_at_every_theta_m")["ours"]
    assert set(by_theta) == {"0.6", "0.8", "1.0", "box"}
    assert all(
        set(v) == {"paper", "exact"} and all(len(x) == 3 for x in v.values()) for v in by_theta.values()
    )
    for r in rows:
        assert set(r) >= {"id", "claim", "paper", "ours", "holds", "parameters"}
        assert isinstance(r["holds"], bool)
        assert r["parameters"]["tuned_to_paper"] is False
    by_id = {r["id"]: r for r in rows}
    p = by_id["best_displacement_i0_1"]
    assert p["holds"] == (abs(p["ours"] - 0.35) <= 0.3 * 0.35)
    assert {f.name for f in tmp_path.iterdir()} >= {
        "fields_i0_1_left.png",
        "optimal_paths_i0_123.png",
        "dense_posts.png",
        "effective_i01.png",
    }


def test_committed_optimized_library_loads_and_is_current():
    path = config_dir() / "gaits" / "optimized.yaml"
    lib = gaitlib.load_library(path)
    names = [g.name for g in lib.gaits]
    assert names[:4] == [
        "head_contact_left_table",
        "head_contact_right_table",
        "head_contact_left_ellipse",
        "head_contact_right_ellipse",
    ]
    assert names[4:10] == [f"refined_link{i0}_{side}" for i0 in (1, 2, 3) for side in ("left", "right")]
    assert all(n.startswith("arena_") for n in names[10:])  # designed over arena distributions (oal design)
    assert {"arena_sparse", "arena_dense"} <= set(names[10:])  # issue 21's names
    every = gaitlib.load_gaits()  # all libraries together: names unique across files
    assert set(names) <= set(every)
    robot = load_robot()
    for g in lib.gaits:
        assert g.source.kind == "optimizer"
        gaitlib.check_gait_for_robot(g, robot.yaw_joint_names, robot.yaw_limits_rad())
    # the tables follow today's optimizer: the left table starts at the optimal path's start,
    # the right one is its mirror image
    from oal_gait.obstacles.reproduce import Study

    study = Study()
    best = study.post(1, "left").optimum.path
    import yaml

    raw = yaml.safe_load(path.read_text())
    left = np.asarray(raw["gaits"][0]["shape"]["table"]["samples"])
    right = np.asarray(raw["gaits"][1]["shape"]["table"]["samples"])
    np.testing.assert_array_equal(left[0], left[-1])
    factor = np.linalg.norm(left[0]) / np.linalg.norm(best.start)  # spline-limit shrink, ~1
    assert factor == pytest.approx(1.0, abs=1e-3)
    np.testing.assert_allclose(left[0], factor * best.start, rtol=1e-12)
    np.testing.assert_allclose(right, -left, atol=1e-9)
    # every table sample lies on the path or on the straight return stroke
    loop = np.vstack([best.shapes, best.shapes[:1]]) * factor
    for q in left:
        a, b = loop[:-1], loop[1:]
        t = np.clip(
            np.sum((q - a) * (b - a), axis=1) / np.maximum(np.sum((b - a) ** 2, axis=1), 1e-300), 0, 1
        )
        assert np.min(np.linalg.norm(a + t[:, None] * (b - a) - q, axis=1)) < 1e-9


def test_committed_refined_gaits_predict_what_the_model_computes_for_their_tables():
    """Every refined gait's stored prediction is the closed cycle of its own table (as the library
    interpolates it) in the design model; right-post gaits are the mirror of left-post ones."""
    from oal_gait.mechanics.connection import Model
    from oal_gait.obstacles.one_post import MAX_TURN_RAD, closed_cycle
    from oal_gait.obstacles.reproduce import table_path

    lib = gaitlib.load_library(config_dir() / "gaits" / "optimized.yaml")
    model = Model.default()
    refined = [g for g in lib.gaits if g.name.startswith("refined_link")]
    assert len(refined) == 6
    by_name = {g.name: g for g in refined}
    for g in refined:
        p = g.prediction
        assert p is not None and p["model"]["ground"] == "coulomb" and p["model"]["fs"] == 0.5
        assert g.name == f"refined_link{p['i0']}_{p['side']}"
        cyc = closed_cycle(
            model,
            table_path(np.asarray(g.shape.samples)),
            p["i0"],
            p["side"],
            p["contact_phase"],
            n_steps=p["model"]["steps_per_cycle"],
            offset=p["model"]["post_offset_m"],
        )
        assert cyc.forward_bl == pytest.approx(p["forward_bl"], abs=1e-5)
        assert cyc.turn_rad == pytest.approx(p["turn_rad"], abs=1e-5)
        # the exported spline table turns within 1e-4 rad of the Fourier curve it samples
        assert abs(p["turn_rad"]) <= MAX_TURN_RAD + 1e-4 and p["forward_bl"] > 0
    for i0 in (1, 2, 3):
        left, right = by_name[f"refined_link{i0}_left"], by_name[f"refined_link{i0}_right"]
        np.testing.assert_allclose(
            np.asarray(right.shape.samples), -np.asarray(left.shape.samples), atol=1e-12
        )
        assert right.prediction["forward_bl"] == pytest.approx(left.prediction["forward_bl"], abs=1e-6)
        assert right.prediction["turn_rad"] == pytest.approx(-left.prediction["turn_rad"], abs=1e-6)
