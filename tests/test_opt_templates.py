"""Ellipse fit on exact ellipses, template conversion through gaitpaths, closed tables."""

from __future__ import annotations

import math

import numpy as np
import pytest

from oal_gait.gaits import paths as gaitpaths
from oal_gait.obstacles import lattice as lat
from oal_gait.obstacles import templates as tpl


def _ellipse_points(cx, cy, a, b, ang, t):
    c, s = math.cos(ang), math.sin(ang)
    u, v = a * np.cos(t), b * np.sin(t)
    return np.stack([cx + c * u - s * v, cy + s * u + c * v], axis=-1)


@pytest.mark.parametrize("seed", range(8))
def test_exact_ellipse_is_recovered(seed):
    rng = np.random.default_rng(seed)
    cx, cy = rng.uniform(-2, 2, size=2)
    b, a = np.sort(rng.uniform(0.2, 3.0, size=2))
    ang = rng.uniform(0, math.pi)
    # a random arc of at least half the ellipse, unevenly sampled
    t0 = rng.uniform(0, 2 * math.pi)
    t = t0 + np.sort(rng.uniform(0, rng.uniform(math.pi, 2 * math.pi), size=40))
    fit = tpl.fit_ellipse(_ellipse_points(cx, cy, a, b, ang, t))
    assert fit.center == pytest.approx((cx, cy), abs=1e-8)
    assert fit.long_axis == pytest.approx(a, rel=1e-8)
    assert fit.short_axis == pytest.approx(b, rel=1e-8)
    d = abs(fit.orientation_rad - ang) % math.pi
    assert min(d, math.pi - d) < 1e-8
    assert fit.flatness == pytest.approx(b / a, rel=1e-8)
    # the conic in original coordinates vanishes on the ellipse
    A, B, C, D, E, F = fit.conic
    x, y = _ellipse_points(cx, cy, a, b, ang, np.linspace(0, 6, 17)).T
    np.testing.assert_allclose(A * x * x + B * x * y + C * y * y + D * x + E * y + F, 0, atol=1e-9)


def test_noisy_ellipse_is_close():
    rng = np.random.default_rng(3)
    pts = _ellipse_points(0.1, -0.2, 1.0, 0.5, math.pi / 4, np.linspace(0, 2 * math.pi, 400))
    fit = tpl.fit_ellipse(pts + rng.normal(scale=0.01, size=pts.shape))
    assert fit.flatness == pytest.approx(0.5, abs=0.02)
    assert fit.orientation_rad == pytest.approx(math.pi / 4, abs=0.02)


@pytest.mark.parametrize("phi,theta", [(math.pi / 4, math.pi / 4), (math.pi / 3, 0.45 * math.pi),
                                       (-math.pi / 4, 0.7 * math.pi), (1.2, 0.1)])
def test_template_round_trip_through_the_gaitpaths_family(phi, theta):
    t = gaitpaths.phases(60, endpoint=False)
    pts = gaitpaths.ellipse(t, 0.7, phi, theta)
    fit = tpl.fit_ellipse(pts)
    long_ax, short_ax = gaitpaths.ellipse_axes(0.7, phi)
    assert fit.long_axis == pytest.approx(long_ax, rel=1e-9)
    assert fit.short_axis == pytest.approx(short_ax, rel=1e-9)
    assert fit.flatness == pytest.approx(math.tan(abs(phi) / 2), rel=1e-9)
    clockwise = gaitpaths.signed_area(pts) < 0
    assert clockwise == (phi > 0)
    assert (tpl.turning_sense([pts]) < 0) == clockwise
    templ = tpl.template_from_fit(fit, clockwise=clockwise)
    assert templ.amplitude == pytest.approx(0.7, rel=1e-9)
    assert templ.phi == pytest.approx(phi, rel=1e-9)
    back = gaitpaths.ellipse(t, templ.amplitude, templ.phi, templ.theta)
    # same curve, same direction (up to a phase shift): same fit, same signed area
    refit = tpl.fit_ellipse(back)
    assert refit.orientation_rad == pytest.approx(fit.orientation_rad, abs=1e-9)
    assert gaitpaths.signed_area(back) == pytest.approx(gaitpaths.signed_area(pts), rel=1e-9)


def test_fit_rejects_bad_points():
    with pytest.raises(tpl.TemplateError, match="at least 5 distinct points"):
        tpl.fit_ellipse(np.array([[0, 0], [1, 0], [0, 1], [1, 1], [1, 1]]))
    with pytest.raises(tpl.TemplateError, match="non-finite"):
        tpl.fit_ellipse(np.array([[0, np.nan]] * 6))
    with pytest.raises(tpl.TemplateError, match=r"\(m, 2\)"):
        tpl.fit_ellipse(np.zeros((6, 3)))
    with pytest.raises(tpl.TemplateError, match="collinear|no ellipse|not a real ellipse"):
        tpl.fit_ellipse(np.stack([np.linspace(0, 1, 10), 2 * np.linspace(0, 1, 10)], axis=-1))


def test_closed_table_is_closed_uniform_and_on_the_loop():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    table = tpl.closed_table(path, 41)
    np.testing.assert_array_equal(table[0], table[-1])
    # sample k sits at arc length k L / 40 along path + straight return (written out by hand)
    perimeter = 2 + math.sqrt(2)
    for k, (x, y) in enumerate(table):
        s = k * perimeter / 40
        if s <= 1:
            expected = (s, 0.0)
        elif s <= 2:
            expected = (1.0, s - 1)
        else:
            d = (s - 2) / math.sqrt(2)
            expected = (1 - d, 1 - d)
        assert (x, y) == pytest.approx(expected, abs=1e-12)
    with pytest.raises(tpl.TemplateError, match="zero length"):
        tpl.closed_table(np.zeros((3, 2)), 10)
    with pytest.raises(tpl.TemplateError, match="at least 4 samples"):
        tpl.closed_table(path, 3)


def test_effective_paths_keep_exactly_the_starts_above_threshold():
    n = 8
    w = lat.lattice_axis(n, 1.0)
    g1, g2 = np.meshgrid(w, w, indexing="ij")
    v2 = np.stack([np.ones_like(g1), np.ones_like(g1)], axis=-1)  # arcs +w1, +w2
    v1 = np.stack([np.ones_like(g1), -np.ones_like(g1)], axis=-1)  # right pays 1, up costs 1
    p, _ = lat.fit_potential(w, w, v2)
    dag = lat.build_dag(w, w, v1, p)
    eff = tpl.effective_paths(dag, threshold=1.0)
    # best from (w1, *) runs right to the edge: value 1 - w1, above 1.0 iff w1 < 0
    assert eff.count == 4 * (n + 1)
    np.testing.assert_allclose(sorted(eff.values), sorted(np.repeat(1 - w[w < 0], n + 1)))
    for path, value in zip(eff.paths, eff.values, strict=True):
        assert np.all(path[:, 1] == path[0, 1])
        assert path[-1, 0] == pytest.approx(1.0)
        assert pytest.approx(value) == 1 - path[0, 0]


def test_moment_ellipse_is_the_ellipse_and_defined_for_a_standing_wave():
    """The moment ellipse of an ellipse sampled uniformly in phase is that ellipse (the direct
    least-squares fit agrees); a standing wave's segment has flatness 0 where the conic fit fails."""
    import math

    from oal_gait.mechanics.reconstruction import GaitPath
    from oal_gait.obstacles.templates import TemplateError, fit_ellipse, moment_ellipse

    pts = GaitPath.ellipse(0.8, 0.5, 0.7).samples(200)  # uniform in phase, no repeat
    m, f = moment_ellipse(pts), fit_ellipse(pts)
    assert m.flatness == pytest.approx(f.flatness, abs=1e-9)
    assert m.orientation_rad == pytest.approx(f.orientation_rad, abs=1e-9)
    assert m.long_axis == pytest.approx(f.long_axis, rel=1e-9)
    seg = GaitPath.ellipse(0.8, 0.0, 0.7).samples(200)
    ms = moment_ellipse(seg)
    assert ms.flatness == pytest.approx(0.0, abs=1e-7) and ms.orientation_rad == pytest.approx(0.7)
    with pytest.raises(TemplateError, match="collinear"):
        fit_ellipse(seg)
    assert math.isfinite(ms.long_axis)
