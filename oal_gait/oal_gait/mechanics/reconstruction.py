"""Gait evaluation: exact displacement on SE(2) and the two area (height-function) estimates.

Magnus integration and the triangle-fan area identity: docs/geometric-mechanics.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from oal_gait.gaits import paths as gaitpaths
from oal_gait.mechanics.connection import Model, body_velocity, connection
from oal_gait.mechanics.height import HeightGrid, height_at, se2_bracket

TWO_PI = 2.0 * math.pi


class GaitError(ValueError):
    """Bad gait path or integration parameters."""


def _loop_points(points: np.ndarray, what: str) -> np.ndarray:
    """Vertices (n, 2) of a closed path, checked, with a repeated last vertex dropped."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise GaitError(f"{what} must be (n, 2), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise GaitError(f"{what} contains NaN or infinite values")
    if p.shape[0] > 1 and np.allclose(p[0], p[-1]):
        p = p[:-1]
    return p


@dataclass(frozen=True, eq=False)
class GaitPath:
    """A closed shape-space path: position(t) and velocity(t) for t in [0, 2 pi), period 2 pi."""

    position: Callable[[np.ndarray], np.ndarray]
    velocity: Callable[[np.ndarray], np.ndarray]
    label: str = "path"

    @classmethod
    def ellipse(cls, amplitude: float, phi: float, theta: float = math.pi / 4,
                center: tuple[float, float] = (0.0, 0.0)) -> GaitPath:
        """The paper's ellipse family (gaitpaths.ellipse convention), optionally moved to a centre.

        For 0 < phi < pi it runs clockwise (negative signed area), see gaitpaths.
        """
        gaitpaths.ellipse(np.zeros(1), amplitude, phi, theta)  # validates the parameters
        c = np.asarray(center, dtype=float)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise GaitError(f"center must be two finite numbers, got {center!r}")
        where = "" if not np.any(c) else f", center=({c[0]:g}, {c[1]:g})"
        return cls(lambda t: c + gaitpaths.ellipse(t, amplitude, phi, theta),
                   lambda t: gaitpaths.ellipse_velocity(t, amplitude, phi, theta),
                   f"ellipse(a={amplitude:g}, phi={phi:g}, theta={theta:g}{where})")

    @classmethod
    def circle(cls, radius: float, center: tuple[float, float] = (0.0, 0.0)) -> GaitPath:
        """Counter-clockwise circle (gaitpaths.circle)."""
        gaitpaths.circle(np.zeros(1), radius, center)
        c = np.asarray(center, dtype=float)

        def vel(t: np.ndarray) -> np.ndarray:
            t = np.asarray(t, dtype=float)
            return radius * np.stack([-np.sin(t), np.cos(t)], axis=-1) + 0.0 * c

        return cls(lambda t: gaitpaths.circle(t, radius, center), vel, f"circle(R={radius:g})")

    @classmethod
    def sampled(cls, points: np.ndarray) -> GaitPath:
        """Closed path through samples (n, 2) (periodic cubic spline, chord-length parameter).

        The last sample may repeat the first; it is dropped. At least 4 distinct samples.
        """
        p = _loop_points(points, "sampled path")
        closed = np.vstack([p, p[:1]])
        seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
        if p.shape[0] < 4 or np.any(seg == 0):
            raise GaitError("sampled path needs at least 4 distinct, consecutive-distinct samples")
        knots = np.concatenate([[0.0], np.cumsum(seg)])
        knots *= TWO_PI / knots[-1]
        spline = CubicSpline(knots, closed, bc_type="periodic")
        deriv = spline.derivative()
        return cls(lambda t: spline(np.mod(t, TWO_PI)), lambda t: deriv(np.mod(t, TWO_PI)),
                   f"sampled({p.shape[0]} points)")

    @classmethod
    def polygon(cls, points: np.ndarray) -> GaitPath:
        """Closed polygon through vertices (n, 2) (closed back to the first), at constant speed:
        phase proportional to arc length. A repeated last vertex is dropped."""
        p = _loop_points(points, "polygon path")
        loop = np.vstack([p, p[:1]])
        seg = np.linalg.norm(np.diff(loop, axis=0), axis=1)
        keep = np.concatenate([[True], seg > 0])
        loop, seg = loop[keep], seg[seg > 0]
        if seg.size < 2:
            raise GaitError("polygon path needs at least 2 distinct vertices")
        knots = np.concatenate([[0.0], np.cumsum(seg)]) * (TWO_PI / seg.sum())
        vel = np.diff(loop, axis=0) / np.diff(knots)[:, None]

        def position(t: np.ndarray) -> np.ndarray:
            u = np.mod(np.asarray(t, dtype=float), TWO_PI)
            return np.stack([np.interp(u, knots, loop[:, 0]), np.interp(u, knots, loop[:, 1])], axis=-1)

        def velocity(t: np.ndarray) -> np.ndarray:
            u = np.mod(np.asarray(t, dtype=float), TWO_PI)
            return np.asarray(vel[np.clip(np.searchsorted(knots, u, side="right") - 1, 0, seg.size - 1)])

        return cls(position, velocity, f"polygon({seg.size} edges)")

    def samples(self, n: int = 200) -> np.ndarray:
        """(n, 2) points at n uniform phases (no repeated endpoint)."""
        return np.asarray(self.position(gaitpaths.phases(n, endpoint=False)))


def _check_n(name: str, n: int, minimum: int) -> int:
    if not isinstance(n, int | np.integer) or n < minimum:
        raise GaitError(f"{name} must be an integer >= {minimum}, got {n!r}")
    return int(n)


def se2_exp(v: np.ndarray) -> np.ndarray:
    """Exponential of se(2) vectors (..., 3) as poses (x, y, alpha) (closed form)."""
    v = np.asarray(v, dtype=float)
    th = v[..., 2]
    small = np.abs(th) < 1e-6
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, th / 2.0 - th**3 / 24.0, (1.0 - np.cos(ths)) / ths)
    return np.stack([a * v[..., 0] - b * v[..., 1], b * v[..., 0] + a * v[..., 1], th], axis=-1)


def se2_compose(g: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Pose product g h of poses (x, y, alpha)."""
    c, s = np.cos(g[..., 2]), np.sin(g[..., 2])
    return np.stack([g[..., 0] + c * h[..., 0] - s * h[..., 1],
                     g[..., 1] + s * h[..., 0] + c * h[..., 1], g[..., 2] + h[..., 2]], axis=-1)


_GAUSS = (0.5 - math.sqrt(3.0) / 6.0, 0.5 + math.sqrt(3.0) / 6.0)

#: Body-velocity models of the reconstruction: the direct balance solve (exact) and A(w) w_dot.
VELOCITIES = ("direct", "connection")


def check_velocity(velocity: str) -> str:
    if velocity not in VELOCITIES:
        raise GaitError(f"velocity must be 'direct' (force-balance solve, exact) or 'connection' "
                        f"(xi = A(w) w_dot, the paper's linearisation), got {velocity!r}")
    return velocity


def gauss_nodes(n_steps: int) -> tuple[np.ndarray, float]:
    """Phases (n_steps, 2) of the two Gauss-Legendre nodes of every step, and the step h."""
    h = TWO_PI / n_steps
    return (np.arange(n_steps)[:, None] + np.array(_GAUSS)[None, :]) * h, h


def _node_velocities(model: Model, path: GaitPath, n_steps: int, fixed: tuple[str, ...] | Iterable[str],
                     velocity: str, xi0: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Body velocities xi (n_steps, 2, 3) at the two Gauss nodes of every step, and the step."""
    check_velocity(velocity)
    t, h = gauss_nodes(n_steps)
    w, wd = np.asarray(path.position(t)), np.asarray(path.velocity(t))
    if velocity == "connection":
        a = connection(model, w, fixed).A
        xi = np.einsum("...ij,...j->...i", a, wd)
    else:
        if xi0 is not None and np.shape(xi0) != (n_steps, 2, 3):
            raise GaitError(f"warm start xi0 must be (n_steps, 2, 3) = ({n_steps}, 2, 3), "
                            f"got {np.shape(xi0)}")
        xi = body_velocity(model, w, wd, fixed, xi0=xi0).xi
    return xi, h


def magnus_steps(xi: np.ndarray, h: float) -> np.ndarray:
    """Relative poses (n, 3) of n 4th-order Magnus steps of length h, xi (n, 2, 3) the body
    velocities at the two Gauss nodes of each step."""
    x1, x2 = xi[:, 0], xi[:, 1]
    # Magnus (g_dot = g xi): Omega = h/2 (xi1 + xi2) + sqrt(3)/12 h^2 [xi1, xi2]
    omega = 0.5 * h * (x1 + x2) + (math.sqrt(3.0) / 12.0) * h * h * se2_bracket(x1, x2)
    return se2_exp(omega)


def magnus_poses(xi: np.ndarray, h: float) -> np.ndarray:
    """Poses (n + 1, 3) from g(0) = identity through n 4th-order Magnus steps of length h,
    xi (n, 2, 3) the body velocities at the two Gauss nodes of each step."""
    steps = magnus_steps(xi, h)
    g = np.zeros((xi.shape[0] + 1, 3))
    for k in range(xi.shape[0]):
        g[k + 1] = se2_compose(g[k], steps[k])
    return g


@dataclass(frozen=True)
class Trajectory:
    """Body-frame poses g (n_steps + 1, 3) = (x, y, alpha) at phases t (n_steps + 1,), and the
    body velocities xi (n_steps, 2, 3) at the Gauss nodes (a warm start for a nearby path)."""

    t: np.ndarray
    g: np.ndarray
    xi: np.ndarray | None = None

    @property
    def displacement(self) -> np.ndarray:
        return np.asarray(self.g[-1])


def reconstruct(
    model: Model,
    path: GaitPath,
    n_steps: int = 256,
    fixed: Iterable[str] = (),
    velocity: str = "direct",
    xi0: np.ndarray | None = None,
) -> Trajectory:
    """Integrate g_dot = T_e L_g xi over one cycle (4th-order Magnus, exact SE(2) exponential).

    velocity="direct" (default, exact) solves the force balance for the actual w_dot at every
    node, optionally started from ``xi0`` (n_steps, 2, 3), e.g. ``Trajectory.xi`` of a nearby
    path; "connection" uses xi = A(w) w_dot (the paper's linearisation, Eq. 5).
    """
    n_steps = _check_n("n_steps", n_steps, 2)
    xi, h = _node_velocities(model, path, n_steps, tuple(fixed), velocity, xi0)
    return Trajectory(np.arange(n_steps + 1) * h, magnus_poses(xi, h), xi)


def exact_displacement(
    model: Model, path: GaitPath, n_steps: int = 256, fixed: Iterable[str] = (), velocity: str = "direct"
) -> np.ndarray:
    """Net displacement g(2 pi) = (x, y, alpha) of the body frame over one cycle
    (direct balance solve by default; velocity="connection" for the linearisation)."""
    return reconstruct(model, path, n_steps, fixed, velocity).displacement


def line_integral(model: Model, path: GaitPath, n_steps: int = 256, fixed: Iterable[str] = ()) -> np.ndarray:
    """Loop integral of A along the path (3,) (two-point Gauss-Legendre per step)."""
    n_steps = _check_n("n_steps", n_steps, 2)
    xi, h = _node_velocities(model, path, n_steps, tuple(fixed), "connection")
    return np.asarray(0.5 * h * xi.sum(axis=(0, 1)))


def area_integral(
    f: Callable[[np.ndarray], np.ndarray],
    path: GaitPath,
    n_t: int = 128,
    n_s: int = 8,
    centre: np.ndarray | None = None,
) -> np.ndarray:
    """Winding-number weighted area integral of f (points (..., 2) -> (..., k)) inside the path."""
    n_t = _check_n("n_t", n_t, 8)
    n_s = _check_n("n_s", n_s, 1)
    t = np.arange(n_t) * (TWO_PI / n_t)
    w, wd = np.asarray(path.position(t)), np.asarray(path.velocity(t))
    c = np.mean(w, axis=0) if centre is None else np.asarray(centre, dtype=float)
    x, wx = np.polynomial.legendre.leggauss(n_s)
    s, ws = 0.5 * (x + 1.0), 0.5 * wx
    rel = w - c
    cross = rel[:, 0] * wd[:, 1] - rel[:, 1] * wd[:, 0]
    pts = c + s[:, None, None] * rel[None, :, :]
    vals = np.asarray(f(pts))
    weight = (ws * s)[:, None] * cross[None, :] * (TWO_PI / n_t)
    return np.asarray(np.einsum("st,st...->...", weight, vals))


@dataclass(frozen=True)
class GaitEstimate:
    """Net displacement over one cycle and its estimates, each (x, y, theta).

    exact: direct force-balance solve; linearised: A(w) w_dot integrated the same way.
    """

    exact: np.ndarray
    curl_estimate: np.ndarray
    DA_estimate: np.ndarray
    line_integral: np.ndarray
    linearised: np.ndarray


def evaluate_gait(
    model: Model,
    path: GaitPath,
    n_steps: int = 256,
    n_t: int = 128,
    n_s: int = 8,
    fixed: Iterable[str] = (),
    heights: HeightGrid | None = None,
) -> GaitEstimate:
    """Exact (direct) and linearised displacement, curl and DA area estimates, loop integral of A.

    Heights come pointwise from :func:`height.height_at` unless a precomputed grid is given
    (then its bicubic interpolants are used; the path must lie inside the grid).
    """
    fixed_t = tuple(fixed)
    exact = exact_displacement(model, path, n_steps, fixed_t, "direct")
    linearised = exact_displacement(model, path, n_steps, fixed_t, "connection")
    loop = line_integral(model, path, n_steps, fixed_t)
    if heights is None:

        def both(points: np.ndarray) -> np.ndarray:
            hp = height_at(model, points, fixed_t)
            return np.concatenate([hp.curl, hp.DA], axis=-1)
    else:
        if heights.fixed != fixed_t:
            raise GaitError(f"height grid was computed with fixed={heights.fixed}, not {fixed_t}")
        samples = path.samples(256)
        if (
            samples[:, 0].min() < heights.w1[0]
            or samples[:, 0].max() > heights.w1[-1]
            or samples[:, 1].min() < heights.w2[0]
            or samples[:, 1].max() > heights.w2[-1]
        ):
            raise GaitError("the gait leaves the height-function grid; use a larger grid")
        curl_f, da_f = heights.interpolator("curl"), heights.interpolator("DA")

        def both(points: np.ndarray) -> np.ndarray:
            return np.concatenate([curl_f(points), da_f(points)], axis=-1)

    est = area_integral(both, path, n_t, n_s)
    return GaitEstimate(exact, est[:3], est[3:], loop, linearised)
