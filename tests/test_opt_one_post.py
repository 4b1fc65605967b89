"""One fixed post: the tracked contact point against an independent integration of the centroid,
symmetries, the free cycle, and bad input."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from oal_description.chain import link_poses, link_segments
from oal_description.modes import joint_angles
from oal_gait.mechanics.balance import GroundTerms
from oal_gait.mechanics.connection import Model
from oal_gait.mechanics.reconstruction import GaitPath, reconstruct, se2_compose
from oal_gait.obstacles import one_post as op

MODEL = Model.default()
TRAVELLING = GaitPath.ellipse(0.7, math.pi / 2, math.pi / 4)


SCENARIOS = [(1, "left", 0.25), (2, "left", 0.25), (3, "right", 0.6), (2, "right", 0.75)]


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    u = np.clip(np.sum((p - a) * ab, axis=-1) / np.sum(ab * ab, axis=-1), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + u[:, None] * ab - p, axis=-1)))


@pytest.mark.parametrize("i0, side, phase", SCENARIOS)
def test_post_stays_on_the_body_through_the_contact_and_only_pushes(i0, side, phase):
    """The post's clearance to the body (recomputed here from the poses with a plain segment
    distance) is within 1 mm through every contact step and never below -1 mm; the post force is
    >= 0 and the first contact starts on link i0's midpoint."""
    n = 200
    rho = op.robot_post_offset()
    cyc = op.closed_cycle(MODEL, TRAVELLING, i0, side, phase, n_steps=n)
    assert cyc.contact_fraction > 0.05
    starts = op.link_starts(MODEL)
    assert cyc.s[0] == pytest.approx(starts[i0 - 1] + 0.5 * MODEL.chain.link_lengths[i0 - 1])
    gaps = np.empty(n + 1)
    for k in range(n + 1):
        r = joint_angles(MODEL.basis, TRAVELLING.position(np.array([cyc.t[k]]))[0])
        head, tail = link_segments(MODEL.chain, r, "com-mean", cyc.centroid[k])
        gaps[k] = _segment_distance(cyc.post, head, tail) - rho
    np.testing.assert_allclose(gaps, cyc.gap, atol=1e-12)
    before = np.nonzero(cyc.in_contact)[0]  # the states at the start and end of each contact step
    assert np.abs(gaps[np.concatenate([before, before + 1])]).max() < 1e-3
    assert gaps.min() > -1e-3
    assert np.all(cyc.reaction >= 0.0) and cyc.reaction.shape == (cyc.s.size - 1,)


def test_the_contact_step_is_the_conic_minimiser_of_the_dissipated_power():
    """At a contact state the model's velocity (regularised Coulomb, Newton over the active
    sets) is the minimiser of the dissipated power sum mu l_e |v_e| subject to the post's
    constraint, found by a conic solver (cvxpy with Clarabel, exact Coulomb): equal to the
    regularisation's order, and closer for a smaller eps."""
    import cvxpy  # a requirement (requirements.txt): never skipped
    cyc = op.closed_cycle(MODEL, TRAVELLING, 2, "left", 0.25, n_steps=200)
    k = int(np.nonzero(cyc.in_contact)[0][40])
    t = np.array([cyc.t[k]])
    r = joint_angles(MODEL.basis, TRAVELLING.position(t))
    rd = TRAVELLING.velocity(t) @ MODEL.basis.T
    shapes = op._Shapes(r, rd, *link_segments(MODEL.chain, r, "com-mean"),
                        link_poses(MODEL.chain, r, "com-mean").angle)
    rho = op.robot_post_offset()
    feet = op._feet(shapes, 0, cyc.centroid[k], cyc.post, rho, 1.0, op.link_starts(MODEL),
                    MODEL.chain.link_lengths)
    rate = op._gap_rate(feet.gap, 0.01)
    near = np.nonzero(np.isfinite(rate))[0]
    body = MODEL.chain.body_length
    scale = np.array([body, body, body * body]) * float(np.max(MODEL.ground.coefficients))
    errors = []
    for eps in (1e-4, 1e-5):
        ground = dataclasses.replace(MODEL.ground, eps=eps)
        terms = GroundTerms(MODEL.chain, ground, r[0], rd[0], "com-mean")
        xi, force = op._contact_velocity(terms, feet, rate, np.zeros(3), (), scale)
        j, b = op._rows(terms, feet, near)
        x = cvxpy.Variable(3)
        mu = float(MODEL.ground.coefficients[0])
        v = [terms.g[e] @ x + terms.h[e] for e in range(terms.length.size)]
        cost = sum(mu * terms.length[e] * cvxpy.norm(v[e]) for e in range(terms.length.size))
        cvxpy.Problem(cvxpy.Minimize(cost), [j @ x + b + rate[near] >= 0]).solve(
            solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12
        )
        ref = np.asarray(x.value)
        errors.append(float(np.abs(xi - ref).max()))
        assert force.max() > 0.0  # the post pushes in this state
    vel = float(np.abs(ref[:2]).max())
    assert errors[0] < 1e-2 * vel, errors
    assert errors[1] < errors[0], errors


def test_left_and_right_posts_are_mirror_images_half_a_cycle_apart():
    # the travelling wave shifted by half a cycle is its mirror image (w -> -w)
    left = op.closed_cycle(MODEL, TRAVELLING, 1, "left", 0.5, n_steps=100)
    right = op.closed_cycle(MODEL, TRAVELLING, 1, "right", 0.0, n_steps=100)
    assert left.contact_fraction == right.contact_fraction > 0
    assert left.forward_bl == pytest.approx(right.forward_bl, abs=1e-9)
    assert left.lateral_bl == pytest.approx(-right.lateral_bl, abs=1e-9)
    assert left.turn_rad == pytest.approx(-right.turn_rad, abs=1e-9)


@pytest.mark.parametrize("i0, side, phase", [(2, "left", 0.75), (2, "right", 0.25), (4, "right", 0.75)])
def test_a_post_that_is_not_pressed_leaves_the_free_cycle(i0, side, phase):
    """A post the body moves away from at once (and never meets again) leaves the free cycle:
    the engine's exact integration of the gait started at that phase."""
    cyc = op.closed_cycle(MODEL, TRAVELLING, i0, side, phase, n_steps=100)
    assert cyc.contact_fraction == 0.0 and cyc.end == "released" and cyc.s.size == 1
    t0 = 2 * math.pi * phase
    late = GaitPath(lambda t: TRAVELLING.position(np.asarray(t) + t0),
                    lambda t: TRAVELLING.velocity(np.asarray(t) + t0))
    np.testing.assert_allclose(cyc.centroid[-1], reconstruct(MODEL, late, 100).displacement, atol=1e-9)
    assert cyc.gap.min() > 0.0 or cyc.gap[1:].min() > 0.0


def test_contact_ends_at_the_tips_or_by_release():
    assert op.locate(MODEL, np.array([0.0, 0.03, 0.06, 0.719]))[0].tolist() == [0, 0, 1, 6]
    _, d = op.locate(MODEL, np.array([0.03]))
    assert d[0] == pytest.approx(0.0)
    cyc = op.closed_cycle(MODEL, TRAVELLING, 3, "left", 0.75, n_steps=100)
    assert cyc.end in ("released", "head tip", "tail tip", "cycle end")
    g = se2_compose(np.zeros(3), cyc.centroid[-1])
    assert np.all(np.isfinite(g))


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: op.closed_cycle(MODEL, TRAVELLING, 8, "left", 0.0), "contact link i0"),
        (lambda: op.closed_cycle(MODEL, TRAVELLING, 0, "left", 0.0), "contact link i0"),
        (lambda: op.closed_cycle(MODEL, TRAVELLING, 1, "up", 0.0), "post side"),
        (lambda: op.closed_cycle(MODEL, TRAVELLING, 1, "left", 1.0), "contact phase"),
        (lambda: op.closed_cycle(MODEL, TRAVELLING, 1, "left", float("nan")), "contact phase"),
        (
            lambda: op.closed_cycle(MODEL, GaitPath.ellipse(1.5, 1.0), 1, "left", 0.0, joint_limit=1.5708),
            "leaves the joint limits",
        ),
        (lambda: op.closed_cycle(MODEL, TRAVELLING, 1, "left", 0.0, n_steps=3), "n_steps"),
    ],
)
def test_bad_input_is_a_clear_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()
