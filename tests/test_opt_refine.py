"""Continuous refinement: the Fourier gait space, the joint-limit projection, and the optimum
against the gait-library templates at their own best contact phase."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from oal_description.modes import joint_angles
from oal_gait.gaits.library import TemplateShape, find_gait
from oal_gait.mechanics.connection import Model
from oal_gait.mechanics.reconstruction import GaitPath
from oal_gait.obstacles import refine as rf
from oal_gait.obstacles.one_post import CycleError, robot_post_offset
from oal_gait.obstacles.reproduce import table_path

OAL = Path(sys.executable).with_name("oal")
MODEL = Model.default()
LIMIT = 1.5708


@pytest.mark.parametrize("phi,theta", [(math.pi / 2, math.pi / 4), (0.0, math.pi / 4), (math.pi / 4, 1.1)])
def test_the_ellipse_family_is_in_the_search_space(phi, theta):
    path = GaitPath.ellipse(0.6, phi, theta)
    g = rf.FourierGait.from_path(path)
    t = np.linspace(0, 2 * math.pi, 37)
    np.testing.assert_allclose(g.position(t), path.position(t), atol=1e-12)
    np.testing.assert_allclose(g.velocity(t), path.velocity(t), atol=1e-12)
    np.testing.assert_allclose(rf.FourierGait.from_vector(g.vector()).vector(), g.vector())


def test_velocity_is_the_derivative_of_the_position():
    g = rf.FourierGait.from_vector(np.random.default_rng(2).normal(scale=0.2, size=2 + 4 * rf.HARMONICS))
    t = np.linspace(0, 6, 50)
    fd = (g.position(t + 1e-6) - g.position(t - 1e-6)) / 2e-6
    np.testing.assert_allclose(g.velocity(t), fd, atol=1e-7)


def test_projection_onto_the_joint_limits():
    g = rf.FourierGait.from_path(GaitPath.ellipse(2.0, math.pi / 2))
    inside = g.within(MODEL.basis, LIMIT)
    assert g.peak_joint_angle(MODEL.basis) > LIMIT >= inside.peak_joint_angle(MODEL.basis)
    t = np.linspace(0, 2 * math.pi, 1001)
    assert np.abs(joint_angles(MODEL.basis, inside.position(t))).max() <= LIMIT + 1e-6
    small = rf.FourierGait.from_path(GaitPath.ellipse(0.3, math.pi / 2))
    assert small.within(MODEL.basis, LIMIT) is small


def test_bad_refinement_input_is_a_clear_error():
    with pytest.raises(CycleError, match="at least one seed"):
        rf.refine(MODEL, 1, "left", LIMIT, [])
    with pytest.raises(CycleError, match="joint limit"):
        rf.refine(MODEL, 1, "left", float("nan"), rf.library_template_seeds())
    with pytest.raises(ValueError, match="contact link i0"):
        rf.refine(MODEL, 9, "left", LIMIT, rf.library_template_seeds())


def _best_over_phases(path: GaitPath, phases: int) -> float:
    """Best design objective over the contact phases (the project's post on the robot; a phase at
    which the body jams on the post scores -inf)."""
    rho = robot_post_offset()
    return max(
        rf.robust_score(MODEL, path, 1, "left", k / phases, rf.FINAL_STEPS, rho)[0] for k in range(phases)
    )


@pytest.mark.slow
def test_refined_gait_beats_each_template_at_its_best_contact_phase():
    res = subprocess.run(
        [str(OAL), "optimize", "--i0", "1", "--side", "left", "--refine", "--budget", "1", "--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    ref = json.loads(res.stdout)["refined"]
    for key in ("forward_bl", "lateral_bl", "turn_rad", "contact_phase", "contact_fraction", "seconds"):
        assert math.isfinite(ref[key])
    assert 0.0 <= ref["contact_phase"] < 1.0 and 0.0 <= ref["contact_fraction"] <= 1.0
    samples = np.asarray(ref["samples"])
    assert samples.shape[1] == 2 and np.allclose(samples[0], samples[-1])
    assert np.abs(joint_angles(MODEL.basis, samples)).max() <= LIMIT + 1e-6
    # the robust objective is the worst of three posts, the nominal one among them
    nominal = ref["forward_bl"] - rf.PENALTY_PER_RAD * max(0.0, abs(ref["turn_rad"]) - rf.MAX_TURN_RAD)
    assert ref["score"] <= nominal + 1e-12
    # the templates, scored here at twice as many contact phases as the optimizer tries
    for name in ("travelling_wave", "standing_wave", "sparse_ellipse"):
        shape = find_gait(name).shape
        assert isinstance(shape, TemplateShape)
        best = _best_over_phases(GaitPath.ellipse(shape.amplitude, shape.phi, shape.theta), 2 * rf.PHASES)
        assert ref["score"] >= best, (name, best, ref["score"])


@pytest.mark.slow
@pytest.mark.parametrize("i0", [1, 2, 3])
def test_committed_refined_gait_beats_each_template_at_its_best_contact_phase(i0):
    """config/gaits/optimized.yaml's refined gait for a left post on link i0 scores at least as
    well as each library template at the template's best of 16 contact phases (twice the
    optimizer's grid), in the same one-post scenario and objective."""
    gait = find_gait(f"refined_link{i0}_left")
    p = gait.prediction
    assert p is not None and p["i0"] == i0
    rho = robot_post_offset()
    ours = rf.robust_score(MODEL, table_path(np.asarray(gait.shape.samples)), i0, "left", p["contact_phase"],
                           rf.FINAL_STEPS, rho)[0]
    for name in ("travelling_wave", "standing_wave", "sparse_ellipse"):
        shape = find_gait(name).shape
        assert isinstance(shape, TemplateShape)
        path = GaitPath.ellipse(shape.amplitude, shape.phi, shape.theta)
        best = max(
            rf.robust_score(MODEL, path, i0, "left", k / (2 * rf.PHASES), rf.FINAL_STEPS, rho)[0]
            for k in range(2 * rf.PHASES)
        )
        assert ours >= best, (name, best, ours)


def test_the_design_objective_is_the_worst_of_three_post_placements():
    """robust_score is the smallest score of the nominal post and the post 2 mm nearer to and
    farther from the midline, and returns the nominal cycle."""
    from oal_gait.obstacles.one_post import closed_cycle

    path = GaitPath.ellipse(0.7, math.pi / 2, math.pi / 4)
    rho = robot_post_offset()
    val, cyc = rf.robust_score(MODEL, path, 2, "left", 0.25, 200, rho)
    scores = [rf.score(closed_cycle(MODEL, path, 2, "left", 0.25, n_steps=200, offset=rho + d))
              for d in (0.0, -rf.ROBUST_M, rf.ROBUST_M)]
    assert val == min(scores) and cyc is not None and rf.score(cyc) == scores[0]
