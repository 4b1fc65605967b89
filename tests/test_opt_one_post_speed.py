"""The one-post cycle's speed-ups change no result: the shared free-ground solve, the phase grid
rolled from one solve, and the compiled contact kernels against the numpy code they replace."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oal_description.chain import closest_on_segments
from oal_gait.mechanics.balance import GroundTerms, force_scales
from oal_gait.mechanics.connection import Model
from oal_gait.mechanics.reconstruction import GaitPath
from oal_gait.obstacles import contact_kernels as kn
from oal_gait.obstacles import one_post as op

MODEL = Model.default()
PATH = GaitPath.ellipse(0.9, math.pi / 4)
RHO = op.robot_post_offset()


def test_a_given_free_motion_gives_the_same_cycle() -> None:
    free = op.free_motion(MODEL, PATH, 0.25, 64)
    a = op.closed_cycle(MODEL, PATH, 2, "left", 0.25, n_steps=64, offset=RHO)
    b = op.closed_cycle(MODEL, PATH, 2, "left", 0.25, n_steps=64, offset=RHO + 0.002, free=free)
    c = op.closed_cycle(MODEL, PATH, 2, "left", 0.25, n_steps=64, offset=RHO, free=free)
    assert np.array_equal(a.centroid, c.centroid) and a.end == c.end
    assert not np.array_equal(b.centroid, c.centroid)  # the post placement still matters
    with pytest.raises(op.CycleError, match="free motion given is for phase 0.25 with 64 steps"):
        op.closed_cycle(MODEL, PATH, 2, "left", 0.5, n_steps=64, offset=RHO, free=free)


def test_the_phase_grid_is_one_solve_rolled() -> None:
    grid = op.free_motions_on_grid(MODEL, PATH, 4, 64)
    for k, f in enumerate(grid):
        direct = op.free_motion(MODEL, PATH, k / 4, 64)
        assert f.phase == direct.phase
        np.testing.assert_allclose(f.t, direct.t, rtol=0, atol=1e-12)
        np.testing.assert_allclose(f.xi, direct.xi, rtol=0, atol=1e-10 * np.abs(direct.xi).max())
        np.testing.assert_allclose(f.ends.head, direct.ends.head, rtol=0, atol=1e-12)
        a = op.closed_cycle(MODEL, PATH, 1, "right", k / 4, n_steps=64, offset=RHO, free=f)
        b = op.closed_cycle(MODEL, PATH, 1, "right", k / 4, n_steps=64, offset=RHO, free=direct)
        assert abs(a.forward_bl - b.forward_bl) < 1e-9 and abs(a.turn_rad - b.turn_rad) < 1e-9
    with pytest.raises(op.CycleError, match="must be a multiple"):
        op.free_motions_on_grid(MODEL, PATH, 3, 64)


def test_compiled_feet_and_clearances_match_the_segment_geometry() -> None:
    rng = np.random.default_rng(3)
    free = op.free_motion(MODEL, PATH, 0.0, 16)
    ends = free.ends
    starts, lengths = op.link_starts(MODEL), MODEL.chain.link_lengths
    for i in range(5):
        g = rng.normal(0.0, [0.02, 0.02, 0.3])
        post = rng.normal(0.0, 0.05, 2)
        gap, d, s, normal, vertex = kn.feet(ends.head[i], ends.tail[i], ends.angle[i], g, post, RHO, 1.0,
                                            starts, lengths)
        c, sn = math.cos(g[2]), math.sin(g[2])
        rel = post - g[:2]
        p = np.array([c * rel[0] + sn * rel[1], -sn * rel[0] + c * rel[1]])
        t, q = closest_on_segments(p[None, :], ends.head[i], ends.tail[i])
        dist = np.linalg.norm(q[:, 0] - p, axis=1)
        owned = np.append(t[:-1, 0] < 1 - 1e-12, True)
        np.testing.assert_allclose(gap[owned], dist[owned] - RHO, atol=1e-14)
        assert np.all(np.isinf(gap[~owned]))
        np.testing.assert_allclose(s, starts[:-1] + t[:, 0] * lengths, atol=1e-14)
        np.testing.assert_allclose(np.linalg.norm(normal, axis=1), 1.0, atol=1e-12)
        poses = np.array([g, g + 0.001])
        both = kn.free_gaps(ends.head, ends.tail, i, poses, post, RHO)
        assert both[0] == pytest.approx(gap.min(), abs=1e-14)


def test_compiled_constrained_balance_satisfies_the_numpy_balance() -> None:
    """min_dissipation's xi, lam: W(xi) + J^T lam = 0 (GroundTerms.wrench, the numpy code) and
    J xi + c = 0."""
    free = op.free_motion(MODEL, PATH, 0.0, 16)
    (terms,) = GroundTerms.many(MODEL.chain, MODEL.ground, free.mids.r[3:4], free.mids.rd[3:4])
    scale = force_scales(MODEL.chain, MODEL.ground)
    g = MODEL.ground
    one, two = np.array([[0.0, 1.0, 0.05]]), np.array([[0.0, 1.0, 0.05], [1.0, 0.0, -0.02]])
    for j in (np.zeros((0, 3)), one, two):
        c = np.full(j.shape[0], 0.01)
        xi, lam, ok = kn.min_dissipation(terms.gt, terms.gn, terms.h, terms.length, g.mu_t, g.eps, j, c,
                                         np.zeros(3), scale)
        assert ok
        w, _ = terms.wrench(xi)
        assert np.max(np.abs((w + j.T @ lam) / scale)) < 1e-8
        np.testing.assert_allclose(j @ xi + c, 0.0, atol=1e-12)
