"""Gait-template identification (paper, section "Gait Identification"): effective paths, ellipse fit,
template.

Method and choices: docs/gait-optimizer.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from oal_gait.obstacles.lattice import Dag, best_from_each_start, path_from


class TemplateError(ValueError):
    """Bad input to the ellipse fit or the template conversion."""


@dataclass(frozen=True)
class EllipseFit:
    """An oriented ellipse: centre, semi-axes (long >= short) and long-axis angle in [0, pi)."""

    center: tuple[float, float]
    long_axis: float
    short_axis: float
    orientation_rad: float
    conic: tuple[float, float, float, float, float, float]  # a, b, c, d, e, f (unit norm)

    @property
    def flatness(self) -> float:
        return self.short_axis / self.long_axis

    def points(self, t: np.ndarray) -> np.ndarray:
        """Points (len(t), 2) on the ellipse at parameters t (counter-clockwise)."""
        t = np.asarray(t, dtype=float)
        c, s = math.cos(self.orientation_rad), math.sin(self.orientation_rad)
        u = self.long_axis * np.cos(t)
        v = self.short_axis * np.sin(t)
        return np.stack([self.center[0] + c * u - s * v, self.center[1] + s * u + c * v], axis=-1)


def fit_ellipse(points: np.ndarray) -> EllipseFit:
    """Direct least-squares ellipse through (m, 2) points, >= 5 distinct (Halir & Flusser 1998).

    Every row counts (a repeated point weighs more)."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise TemplateError(f"ellipse fit needs an (m, 2) array of points, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise TemplateError("ellipse fit: points contain non-finite values")
    distinct = np.unique(pts, axis=0).shape[0]
    if distinct < 5:
        raise TemplateError(f"ellipse fit needs at least 5 distinct points, got {distinct}")
    mean = pts.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((pts - mean) ** 2, axis=1))))
    if scale == 0:
        raise TemplateError("ellipse fit: all points coincide")
    x, y = ((pts - mean) / scale).T
    d1 = np.stack([x * x, x * y, y * y], axis=1)
    d2 = np.stack([x, y, np.ones_like(x)], axis=1)
    s1, s2, s3 = d1.T @ d1, d1.T @ d2, d2.T @ d2
    if np.linalg.cond(s3) > 1e12:
        raise TemplateError("ellipse fit: points are (nearly) collinear")
    t = -np.linalg.solve(s3, s2.T)
    m = s1 + s2 @ t
    m = np.stack([m[2] / 2.0, -m[1], m[0] / 2.0])  # C1^-1 M with C1 = [[0,0,2],[0,-1,0],[2,0,0]]
    vals, vecs = np.linalg.eig(m)
    vecs = np.real(vecs)
    cond = 4.0 * vecs[0] * vecs[2] - vecs[1] ** 2
    ok = np.flatnonzero(cond > 0)
    if ok.size == 0:
        raise TemplateError("ellipse fit: the points admit no ellipse (degenerate configuration)")
    a1 = vecs[:, ok[np.argmin(np.abs(np.real(vals[ok])))]]
    conic = np.concatenate([a1, t @ a1])
    return _geometric(conic, mean, scale)


def moment_ellipse(points: np.ndarray) -> EllipseFit:
    """The ellipse with a closed curve's centre and second moments, for (m, 2) points sampled
    uniformly in phase over one cycle (exact for an ellipse so sampled: its covariance is
    diag(a^2, b^2) / 2 in its axes). Defined for every curve, a segment too (flatness 0: a
    standing wave), where the least-squares conic of :func:`fit_ellipse` is not."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 3 or not np.all(np.isfinite(pts)):
        raise TemplateError(
            f"moment ellipse needs an (m >= 3, 2) array of finite points, got shape {pts.shape}"
        )
    mean = pts.mean(axis=0)
    lam, vec = np.linalg.eigh(np.cov((pts - mean).T, bias=True))
    semi = np.sqrt(2.0 * np.maximum(lam, 0.0))
    if semi[1] == 0.0:
        raise TemplateError("moment ellipse: all points coincide")
    direction = vec[:, 1]
    angle = math.atan2(direction[1], direction[0]) % math.pi
    c, s = math.cos(angle), math.sin(angle)
    # (u / a)^2 + (v / b)^2 = 1 in the axes, as b^2 u^2 + a^2 v^2 = a^2 b^2 (a segment: b = 0)
    a2, b2 = float(semi[1] ** 2), float(semi[0] ** 2)
    qa, qb, qc = b2 * c * c + a2 * s * s, 2.0 * (b2 - a2) * c * s, b2 * s * s + a2 * c * c
    mx, my = mean
    coeffs = np.array([qa, qb, qc, -2 * qa * mx - qb * my, -2 * qc * my - qb * mx,
                       qa * mx * mx + qb * mx * my + qc * my * my - a2 * b2])
    coeffs = coeffs / np.linalg.norm(coeffs)
    return EllipseFit(
        center=(float(mx), float(my)),
        long_axis=float(semi[1]),
        short_axis=float(semi[0]),
        orientation_rad=float(angle),
        conic=tuple(float(v) for v in coeffs),  # type: ignore[arg-type]
    )


def _geometric(conic_n: np.ndarray, mean: np.ndarray, scale: float) -> EllipseFit:
    a, b, c, d, e, f = conic_n
    q = np.array([[a, b / 2.0], [b / 2.0, c]])
    centre_n = np.linalg.solve(2.0 * q, -np.array([d, e]))
    f0 = f + 0.5 * (d * centre_n[0] + e * centre_n[1])
    lam, vec = np.linalg.eigh(q)
    if np.any(-f0 / lam <= 0):
        raise TemplateError("ellipse fit: the fitted conic is not a real ellipse")
    semi = np.sqrt(-f0 / lam) * scale
    k_long = int(np.argmax(semi))
    direction = vec[:, k_long]
    angle = math.atan2(direction[1], direction[0]) % math.pi
    centre = centre_n * scale + mean
    # The conic in original coordinates: substitute x_n = (x - mean) / scale.
    mx, my = mean
    s = scale
    A, B, C = a / s**2, b / s**2, c / s**2
    D = d / s - 2 * a * mx / s**2 - b * my / s**2
    E = e / s - 2 * c * my / s**2 - b * mx / s**2
    F = f + a * mx**2 / s**2 + b * mx * my / s**2 + c * my**2 / s**2 - d * mx / s - e * my / s
    coeffs = np.array([A, B, C, D, E, F])
    coeffs = coeffs / np.linalg.norm(coeffs)
    return EllipseFit(
        center=(float(centre[0]), float(centre[1])),
        long_axis=float(semi[k_long]),
        short_axis=float(semi[1 - k_long]),
        orientation_rad=float(angle),
        conic=tuple(float(v) for v in coeffs),  # type: ignore[arg-type]
    )


@dataclass(frozen=True)
class EllipseTemplate:
    """Parameters of :func:`oal_gait.gaits.paths.ellipse` (the gait-library template)."""

    amplitude: float
    phi: float
    theta: float


def template_from_fit(fit: EllipseFit, clockwise: bool) -> EllipseTemplate:
    """The ellipse-family member with the fitted shape and orientation (centre dropped)."""
    phi = 2.0 * math.atan(fit.flatness)
    amp = math.sqrt((fit.long_axis**2 + fit.short_axis**2) / 2.0)
    return EllipseTemplate(amplitude=amp, phi=phi if clockwise else -phi, theta=fit.orientation_rad)


def turning_sense(paths: list[np.ndarray]) -> float:
    """Sum over paths of the signed area swept about the collection's centroid (> 0: CCW)."""
    pts = np.concatenate(paths) if paths else np.zeros((0, 2))
    if pts.size == 0:
        return 0.0
    c = pts.mean(axis=0)
    total = 0.0
    for p in paths:
        q = p - c
        total += 0.5 * float(np.sum(q[:-1, 0] * q[1:, 1] - q[1:, 0] * q[:-1, 1]))
    return total


@dataclass(frozen=True)
class EffectivePaths:
    """The effective-path collection of one lattice (paths as shapes, start first)."""

    paths: list[np.ndarray]
    values: np.ndarray  # the line integral of v1 of each path
    threshold: float

    @property
    def count(self) -> int:
        return len(self.paths)

    def points(self) -> np.ndarray:
        """Every vertex of every path, (sum of path lengths, 2)."""
        if not self.paths:
            return np.zeros((0, 2))
        return np.concatenate(self.paths)


def effective_paths(dag: Dag, threshold: float) -> EffectivePaths:
    """Best path from every start vertex, kept when its value exceeds ``threshold``."""
    if not math.isfinite(threshold):
        raise TemplateError(f"threshold must be finite, got {threshold!r}")
    best, succ = best_from_each_start(dag)
    starts = np.flatnonzero(best > threshold)
    starts = starts[np.argsort(-best[starts], kind="stable")]
    paths = [dag.shape_of(path_from(succ, int(s))) for s in starts]
    return EffectivePaths(paths=paths, values=best[starts], threshold=float(threshold))


def closed_table(path: np.ndarray, samples: int) -> np.ndarray:
    """Close an open path with the straight return stroke, resampled uniformly in arc length.

    The cycle runs along the path from its start to its end, then straight back to the start;
    ``samples`` points, uniform in arc length (so uniform in phase at constant speed), the
    last equal to the first. Straight lines stay inside the convex lattice box, so joint
    limits that hold on the lattice hold on the table.
    """
    p = np.asarray(path, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2:
        raise TemplateError(f"closed_table needs an (L >= 2, 2) path, got shape {p.shape}")
    if samples < 4:
        raise TemplateError(f"closed_table needs at least 4 samples, got {samples}")
    loop = np.vstack([p, p[:1]])
    seg = np.linalg.norm(np.diff(loop, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 0])
    loop = loop[keep]
    s = np.concatenate([[0.0], np.cumsum(seg[seg > 0])])
    if s[-1] == 0:
        raise TemplateError("closed_table: the path has zero length")
    u = np.linspace(0.0, s[-1], samples)
    out = np.stack([np.interp(u, s, loop[:, 0]), np.interp(u, s, loop[:, 1])], axis=-1)
    out[-1] = out[0]
    return out
