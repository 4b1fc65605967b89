"""Exact motion on dry ground: the direct force-balance reconstruction against independent solves
and the structural facts of the balance (rate independence, nonlinearity of dry friction)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize, root

from oal_description.modes import joint_angles
from oal_gait.mechanics.balance import ground_wrench, solve_body_velocity
from oal_gait.mechanics.connection import Model, body_velocity
from oal_gait.mechanics.reconstruction import GaitPath, evaluate_gait, gauss_nodes, magnus_poses, reconstruct
from oal_gait.mechanics.rft import CoulombFriction, ViscousDrag

RNG = np.random.default_rng(11)
COULOMB = Model.default(ground=CoulombFriction(1.0, 1.0))
TRAVELLING = GaitPath.ellipse(0.7, math.pi / 2, math.pi / 4)


def _scipy_root_velocities(model: Model, path: GaitPath, n_steps: int, fixed=()) -> np.ndarray:
    """One scipy root solve (MINPACK hybrd, finite-difference Jacobian) of the free rows of the
    ground wrench per Gauss node, each from zero: the same balance, none of the engine's solver."""
    t, _ = gauss_nodes(n_steps)
    w, wd = path.position(t).reshape(-1, 2), path.velocity(t).reshape(-1, 2)
    free = [i for i, a in enumerate(("x", "y", "theta")) if a not in fixed]
    out = np.zeros((w.shape[0], 3))
    for k in range(w.shape[0]):
        r, rd = joint_angles(model.basis, w[k]), model.basis @ wd[k]

        def res(x, r=r, rd=rd):
            xi = np.zeros(3)
            xi[free] = x
            return ground_wrench(model.chain, model.ground, r, rd, xi, model.frame)[0][free]

        sol = root(res, np.zeros(len(free)), method="hybr", options={"xtol": 1e-13})
        assert np.abs(res(sol.x)).max() < 1e-12, sol.message
        out[k, free] = sol.x
    return out.reshape(n_steps, 2, 3)


@pytest.mark.parametrize("fixed", [(), ("y", "theta")])
def test_exact_reconstruction_equals_a_per_step_scipy_root_solve(fixed):
    n = 40
    ours = reconstruct(COULOMB, TRAVELLING, n, fixed=fixed)
    xi_ref = _scipy_root_velocities(COULOMB, TRAVELLING, n, fixed)
    _, h = gauss_nodes(n)
    ref = magnus_poses(xi_ref, h)
    assert ours.xi is not None
    np.testing.assert_allclose(ours.xi, xi_ref, atol=1e-8)
    np.testing.assert_allclose(ours.g, ref, atol=1e-8)
    assert abs(ours.displacement[0]) > 1e-3 * COULOMB.chain.body_length


def test_travelling_wave_moves_forward_where_the_linearisation_moves_backward():
    est = evaluate_gait(COULOMB, TRAVELLING, n_steps=200)
    bl = COULOMB.chain.body_length
    # the figures: +0.0245 BL exact (simulator, independent solve) vs -0.0245 linearised
    assert est.exact[0] / bl == pytest.approx(0.0245, abs=5e-4)
    assert est.linearised[0] / bl == pytest.approx(-0.0245, abs=5e-4)


def test_homogeneity_of_degree_one_in_the_shape_velocity():
    w = RNG.uniform(-1.0, 1.0, (40, 2))
    wd = RNG.normal(size=(40, 2))
    base = body_velocity(COULOMB, w, wd).xi
    for c in (0.3, 2.0, 7.5):
        # exact when the regularisation speed scales with the rate (the law is then homogeneous)
        scaled = Model(COULOMB.chain, COULOMB.basis, CoulombFriction(1.0, 1.0, c * COULOMB.ground.eps))
        np.testing.assert_allclose(body_velocity(scaled, w, c * wd).xi, c * base, atol=1e-11)
        # at a fixed regularisation, to its order (eps / element speed)
        np.testing.assert_allclose(
            body_velocity(COULOMB, w, c * wd).xi, c * base, atol=2e-3 * c * np.abs(base).max()
        )
    np.testing.assert_allclose(body_velocity(COULOMB, w, -wd).xi, -base, atol=1e-12)


def test_superposition_fails_on_coulomb_ground_and_holds_on_viscous_ground():
    w = RNG.uniform(-1.0, 1.0, (30, 2))
    a, b = RNG.normal(size=(30, 2)), RNG.normal(size=(30, 2))
    viscous = Model.default(ground=ViscousDrag(1.0, 2.0))
    for model, linear in ((viscous, True), (COULOMB, False)):
        gap = (
            body_velocity(model, w, a + b).xi - body_velocity(model, w, a).xi - body_velocity(model, w, b).xi
        )
        scale = np.abs(body_velocity(model, w, a + b).xi).max()
        if linear:
            np.testing.assert_allclose(gap, 0.0, atol=1e-12 * scale)
        else:
            assert np.abs(gap).max() > 0.05 * scale


@pytest.mark.parametrize("fixed", [(), ("y", "theta")])
def test_viscous_ground_exact_equals_linearised(fixed):
    model = Model.default(ground=ViscousDrag(1.0, 3.0), frame="head")
    path = GaitPath.ellipse(0.6, math.pi / 3, 0.5)
    exact = reconstruct(model, path, 64, fixed=fixed).displacement
    linear = reconstruct(model, path, 64, fixed=fixed, velocity="connection").displacement
    np.testing.assert_allclose(exact, linear, atol=1e-12)
    assert np.abs(exact).max() > 1e-3


def test_warm_start_changes_the_iterations_not_the_answer():
    cold = reconstruct(COULOMB, TRAVELLING, 50)
    near = GaitPath.ellipse(0.71, math.pi / 2, math.pi / 4)
    ref = reconstruct(COULOMB, near, 50)
    warm = reconstruct(COULOMB, near, 50, xi0=cold.xi)
    np.testing.assert_allclose(warm.g, ref.g, atol=1e-12)
    t, _ = gauss_nodes(50)
    w, wd = near.position(t), near.velocity(t)
    r, rd = joint_angles(COULOMB.basis, w), wd @ COULOMB.basis.T
    it_cold = solve_body_velocity(COULOMB.chain, COULOMB.ground, r, rd, COULOMB.frame).iterations
    it_warm = solve_body_velocity(COULOMB.chain, COULOMB.ground, r, rd, COULOMB.frame, xi0=cold.xi).iterations
    assert it_warm < it_cold


def _head_frame_elements(model: Model, r: np.ndarray, rd: np.ndarray, dt: float = 1e-7):
    """Element midpoints, tangents and shape-driven velocities in the head frame, from a plain
    forward kinematics written here (velocities by central differences, not chain.py)."""
    lengths = model.chain.link_lengths
    m = model.chain.elements_per_link

    def points(rr):
        th = np.concatenate([[0.0], np.cumsum(rr)])
        front = np.array([lengths[0] / 2.0, 0.0])
        pts, tan = [], []
        for k, lk in enumerate(lengths):
            u = np.array([math.cos(th[k]), math.sin(th[k])])
            for e in range(m):
                pts.append(front - lk * (e + 0.5) / m * u)
                tan.append(u)
            front = front - lk * u
        return np.array(pts), np.array(tan)

    p, t = points(r)
    v = (points(r + dt * rd)[0] - points(r - dt * rd)[0]) / (2 * dt)
    lens = np.repeat(lengths / m, m)
    return p, t, v, lens


def test_isotropic_balance_minimises_the_dissipated_power():
    """Isotropic Coulomb friction: the quasi-static body velocity minimises the dissipated power
    sum_e mu l_e |u_e| (convex in xi). Minimised here with scipy (Nelder-Mead, unregularised law,
    own kinematics); the engine's regularised solve agrees to the regularisation's order."""
    model = Model.default(ground=CoulombFriction(1.0, 1.0, 1e-6), frame="head")
    for _ in range(4):
        w, wd = RNG.uniform(-0.9, 0.9, 2), RNG.normal(size=2)
        r, rd = joint_angles(model.basis, w), model.basis @ wd
        p, _, v, lens = _head_frame_elements(model, r, rd)

        def power(xi, p=p, v=v, lens=lens):
            u = v + xi[:2] + xi[2] * np.stack([-p[:, 1], p[:, 0]], axis=1)
            return float(np.sum(lens * np.hypot(u[:, 0], u[:, 1])))

        best = minimize(
            power,
            np.zeros(3),
            method="Nelder-Mead",
            options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 20000, "maxfev": 40000},
        )
        ours = body_velocity(model, w, wd).xi
        speed = np.abs(v).max()
        assert power(ours) <= best.fun + 1e-6 * speed
        np.testing.assert_allclose(ours, best.x, atol=1e-3 * max(speed, np.abs(ours).max()))


def test_isotropic_balance_is_the_conic_minimiser_of_the_dissipated_power():
    """The same minimum found by a conic solver (cvxpy with Clarabel: exact Coulomb cones, no
    regularisation, this file's own kinematics): the engine's regularised solve agrees to the
    regularisation's order and comes closer as eps shrinks."""
    import cvxpy  # a requirement (requirements.txt): never skipped
    for _ in range(3):
        w, wd = RNG.uniform(-0.9, 0.9, 2), RNG.normal(size=2)
        errors = []
        for eps in (1e-3, 1e-5):
            model = Model.default(ground=CoulombFriction(1.0, 1.0, eps), frame="head")
            r, rd = joint_angles(model.basis, w), model.basis @ wd
            p, _, v, lens = _head_frame_elements(model, r, rd)
            x = cvxpy.Variable(3)
            rows = [v[e] + x[:2] + x[2] * np.array([-p[e, 1], p[e, 0]]) for e in range(lens.size)]
            cost = sum(lens[e] * cvxpy.norm(rows[e]) for e in range(lens.size))
            cvxpy.Problem(cvxpy.Minimize(cost)).solve(
                solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12
            )
            ref = np.asarray(x.value)
            errors.append(float(np.abs(body_velocity(model, w, wd).xi - ref).max()))
        speed = float(np.abs(ref).max())
        assert errors[0] < 1e-3 * speed and errors[1] < errors[0], errors
