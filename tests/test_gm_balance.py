"""Resistive forces and the quasi-static force balance: Jacobians, invariances, constraints."""

from __future__ import annotations

import numpy as np
import pytest

from oal_description import chain as ch
from oal_gait.mechanics import balance as bal
from oal_gait.mechanics.rft import CoulombFriction, GroundModelError, ViscousDrag, ground_from_name

RNG = np.random.default_rng(11)
GROUNDS = [ViscousDrag(1.0, 3.0), CoulombFriction(1.0, 2.0), CoulombFriction(0.7, 0.7)]


@pytest.mark.parametrize("ground", GROUNDS)
def test_element_jacobian_matches_finite_differences(ground):
    v = RNG.normal(size=(50, 2))
    length = RNG.uniform(0.1, 1.0, 50)
    f, jac = ground.force_and_jacobian(v, length)
    np.testing.assert_allclose(f, ground.force(v, length))
    h = 1e-7
    for j in range(2):
        dv = np.zeros(2)
        dv[j] = h
        fd = (ground.force(v + dv, length) - ground.force(v - dv, length)) / (2 * h)
        np.testing.assert_allclose(jac[..., :, j], fd, rtol=1e-6, atol=1e-8)


def test_forces_oppose_motion_with_the_stated_laws():
    v = np.array([[0.3, -0.4]])
    np.testing.assert_allclose(ViscousDrag(2.0, 5.0).force(v, np.array([0.5])), [[-0.3, 1.0]])
    f = CoulombFriction(1.0, 2.0, eps=1e-3).force(v, np.array([1.0]))
    s = np.sqrt(0.25 + 1e-6)
    np.testing.assert_allclose(f, [[-0.3 / s, 0.8 / s]])


@pytest.mark.parametrize("ground", GROUNDS)
@pytest.mark.parametrize("frame", ["head", "com-mean", "link:3"])
def test_wrench_jacobian_matches_finite_differences(ground, frame):
    c = ch.Chain.equal(4, elements_per_link=4)
    r = RNG.uniform(-1, 1, (3, 3))
    rdot = RNG.normal(size=(3, 3))
    xi = 0.3 * RNG.normal(size=(3, 3))
    w, dw = bal.ground_wrench(c, ground, r, rdot, xi, frame)
    h = 1e-7
    for j in range(3):
        d = np.zeros(3)
        d[j] = h
        fd = (bal.ground_wrench(c, ground, r, rdot, xi + d, frame)[0]
              - bal.ground_wrench(c, ground, r, rdot, xi - d, frame)[0]) / (2 * h)
        np.testing.assert_allclose(dw[..., :, j], fd, rtol=1e-5, atol=1e-7)


def test_wrench_is_total_force_and_torque_of_element_forces():
    """Independent assembly: sum of element forces and of p x f, from chain.py directly."""
    c = ch.Chain.equal(3, elements_per_link=5)
    g = ViscousDrag(1.0, 2.5)
    r, rdot, xi = np.array([0.4, -0.7]), np.array([1.0, 0.3]), np.array([0.1, -0.2, 0.5])
    pts, vs = ch.element_shape_velocity(c, r, rdot, "head")
    vx = xi[0] - xi[2] * pts.y + vs[:, 0]
    vy = xi[1] + xi[2] * pts.x + vs[:, 1]
    t = np.stack([np.cos(pts.angle), np.sin(pts.angle)], -1)
    n = np.stack([-np.sin(pts.angle), np.cos(pts.angle)], -1)
    vt, vn = vx * t[:, 0] + vy * t[:, 1], vx * n[:, 0] + vy * n[:, 1]
    f = -(2.5 * vn)[:, None] * n * pts.length[:, None] - (1.0 * vt)[:, None] * t * pts.length[:, None]
    expect = [f[:, 0].sum(), f[:, 1].sum(), (pts.x * f[:, 1] - pts.y * f[:, 0]).sum()]
    w, _ = bal.ground_wrench(c, g, r, rdot, xi, "head")
    np.testing.assert_allclose(w, expect, atol=1e-14)


@pytest.mark.parametrize("ground", GROUNDS)
def test_solution_balances_and_world_motion_is_frame_independent(ground):
    c = ch.Chain.from_robot(elements_per_link=4)
    r = RNG.uniform(-1, 1, (6, c.n_joints))
    rdot = RNG.normal(size=(6, c.n_joints))
    velocities = []
    for frame in ("head", "com-mean", "centre"):
        sol = bal.solve_body_velocity(c, ground, r, rdot, frame)
        assert np.all(sol.converged)
        w, _ = bal.ground_wrench(c, ground, r, rdot, sol.xi, frame)
        np.testing.assert_allclose(w, 0.0, atol=1e-11)
        # velocity of each element over the ground, in its own (t, n) axes, is frame independent
        pts, vs = ch.element_shape_velocity(c, r, rdot, frame)
        vx = sol.xi[:, None, 0] - sol.xi[:, None, 2] * pts.y + vs[..., 0]
        vy = sol.xi[:, None, 1] + sol.xi[:, None, 2] * pts.x + vs[..., 1]
        cs, sn = np.cos(pts.angle), np.sin(pts.angle)
        velocities.append(np.stack([cs * vx + sn * vy, cs * vy - sn * vx], -1))
    np.testing.assert_allclose(velocities[1], velocities[0], atol=1e-9)
    np.testing.assert_allclose(velocities[2], velocities[0], atol=1e-9)


def test_no_shape_change_no_motion():
    c = ch.Chain.equal(5)
    sol = bal.solve_body_velocity(c, CoulombFriction(1, 3), RNG.uniform(-1, 1, 4), np.zeros(4))
    np.testing.assert_allclose(sol.xi, 0.0, atol=1e-12)


def test_coulomb_is_odd_and_rate_independent():
    c = ch.Chain.equal(4)
    r, rdot = RNG.uniform(-1, 1, 3), RNG.normal(size=3)
    g = CoulombFriction(1.0, 2.0, eps=1e-4)
    xi = bal.solve_body_velocity(c, g, r, rdot, "head").xi
    np.testing.assert_allclose(bal.solve_body_velocity(c, g, r, -rdot, "head").xi, -xi, atol=1e-12)
    scaled = bal.solve_body_velocity(c, CoulombFriction(1.0, 2.0, eps=3e-4), r, 3 * rdot, "head").xi
    np.testing.assert_allclose(scaled, 3 * xi, atol=1e-11)


@pytest.mark.parametrize("fixed", [("y",), ("y", "theta"), ("theta", "x"), ("x", "y", "theta")])
@pytest.mark.parametrize("ground", GROUNDS[:2])
def test_fixed_components_take_the_reaction(fixed, ground):
    c = ch.Chain.from_robot(elements_per_link=4)
    r = RNG.uniform(-1, 1, (5, c.n_joints))
    rdot = RNG.normal(size=(5, c.n_joints))
    sol = bal.solve_body_velocity(c, ground, r, rdot, "link:2", fixed)
    idx = [bal.AXES.index(f) for f in fixed]
    free = [i for i in range(3) if i not in idx]
    assert sol.reaction.shape == (5, len(fixed))
    np.testing.assert_array_equal(sol.xi[:, idx], 0.0)
    w, _ = bal.ground_wrench(c, ground, r, rdot, sol.xi, "link:2")
    np.testing.assert_allclose(w[:, free], 0.0, atol=1e-11)
    np.testing.assert_allclose(w[:, idx] + sol.reaction, 0.0, atol=1e-14)  # reaction balances the ground


def test_non_convergence_is_reported_not_nan():
    c = ch.Chain.equal(4)
    g = CoulombFriction(1.0, 5.0, eps=1e-9)
    rng = np.random.default_rng(2)  # its own generator: the draw must not depend on test order (xdist)
    r, rdot = rng.uniform(-1, 1, (200, 3)), rng.normal(size=(200, 3))
    with pytest.raises(bal.BalanceError, match="did not converge"):
        bal.solve_body_velocity(c, g, r, rdot, "head", max_iter=1)
    sol = bal.solve_body_velocity(c, g, r, rdot, "head", max_iter=1, strict=False)
    assert not np.all(sol.converged)
    assert np.all(np.isfinite(sol.xi))


def test_bad_input():
    c = ch.Chain.equal(3)
    with pytest.raises(ValueError, match="not one of"):
        bal.solve_body_velocity(c, ViscousDrag(), np.zeros(2), np.ones(2), fixed=("z",))
    with pytest.raises(ValueError, match="repeat"):
        bal.solve_body_velocity(c, ViscousDrag(), np.zeros(2), np.ones(2), fixed=("y", "y"))
    with pytest.raises(ch.ChainError, match="NaN"):
        bal.solve_body_velocity(c, ViscousDrag(), np.zeros(2), np.array([np.nan, 1.0]))
    with pytest.raises(ValueError, match="xi"):
        bal.ground_wrench(c, ViscousDrag(), np.zeros(2), np.ones(2), np.zeros(2))
    with pytest.raises(GroundModelError, match="c_n"):
        ViscousDrag(1.0, 0.0)
    with pytest.raises(GroundModelError, match="unknown ground"):
        ground_from_name("sand")
    with pytest.raises(GroundModelError, match="drag_ratio"):
        ground_from_name("coulomb", drag_ratio=float("nan"))
    assert ground_from_name("coulomb", 2.0) == CoulombFriction(1.0, 2.0)


def _previous_element_form(c, ground, r, rdot, frame, xi):
    """The simulator's former per-element formula (from chain.element_shape_velocity), as reference."""
    pts, v = ch.element_shape_velocity(c, r, rdot, frame)
    co, si = np.cos(pts.angle), np.sin(pts.angle)
    gt = np.stack([co, si, si * pts.x - co * pts.y], axis=-1)
    gn = np.stack([-si, co, co * pts.x + si * pts.y], axis=-1)
    h = np.stack([co * v[:, 0] + si * v[:, 1], -si * v[:, 0] + co * v[:, 1]], axis=-1)
    ft, fn, j00, j01, j10, j11 = ground.force_components(gt @ xi + h[:, 0], gn @ xi + h[:, 1], pts.length,
                                                          True)
    w = gt.T @ ft + gn.T @ fn
    dw = gt.T @ (j00[:, None] * gt + j01[:, None] * gn) + gn.T @ (j10[:, None] * gt + j11[:, None] * gn)
    u = np.stack([gt @ xi + h[:, 0], gn @ xi + h[:, 1]], axis=-1)
    return w, dw, float(np.sum(ground.force(u, pts.length) * u))


@pytest.mark.parametrize("ground", GROUNDS)
def test_cached_ground_terms_equal_the_previous_formula_and_the_batched_wrench(ground):
    """The world's cached form on random states: same W, dW, power as the element formula and
    ground_wrench."""
    rng = np.random.default_rng(5)
    c = ch.Chain(np.array([0.08, 0.1, 0.1, 0.12, 0.1, 0.09, 0.11]), elements_per_link=7)
    for frame in ("com-mean", "head", "link:4", "tail"):
        for _ in range(5):
            r, rd, xi = rng.normal(size=6) * 0.6, rng.normal(size=6), rng.normal(size=3) * 0.2
            terms = bal.GroundTerms(c, ground, r, rd, frame)
            w, dw = terms.wrench(xi)
            w0, dw0, p0 = _previous_element_form(c, ground, r, rd, frame, xi)
            w1, dw1 = bal.ground_wrench(c, ground, r, rd, xi, frame)
            np.testing.assert_allclose(w, w0, rtol=0, atol=1e-13)
            np.testing.assert_allclose(dw, dw0, rtol=0, atol=1e-12)
            np.testing.assert_allclose(w, w1, rtol=0, atol=1e-13)
            np.testing.assert_allclose(dw, dw1, rtol=0, atol=1e-12)
            assert terms.power(xi) == pytest.approx(p0, rel=1e-12, abs=1e-15)
            assert terms.power(xi) <= 0.0  # the ground only dissipates


def test_cached_viscous_guess_solves_the_viscous_balance():
    """viscous_guess is the exact xi of the balance with linear drag of the same coefficients."""
    c = ch.Chain(np.full(7, 0.1), elements_per_link=6)
    r, rd = RNG.normal(size=6) * 0.5, RNG.normal(size=6)
    ground = CoulombFriction(1.0, 2.5)
    xi = bal.GroundTerms(c, ground, r, rd, "com-mean").viscous_guess()
    ref = bal.solve_body_velocity(c, ViscousDrag(1.0, 2.5), r, rd, "com-mean").xi
    np.testing.assert_allclose(xi, ref, rtol=0, atol=1e-12)


def test_cached_ground_terms_take_one_shape():
    c = ch.Chain(np.full(4, 0.1))
    with pytest.raises(ValueError, match="one shape"):
        bal.GroundTerms(c, ViscousDrag(), np.zeros((2, 3)), np.zeros((2, 3)))
