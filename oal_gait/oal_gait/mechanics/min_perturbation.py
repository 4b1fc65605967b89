"""Minimum perturbation coordinates (Hatton & Choset): the body frame whose local connection is smallest.

A frame offset beta(w) = (x, y, theta) from the com-mean frame, chosen on a shape-space grid so
that the transformed connection has the least L2 norm (its curl-free part removed, a
Hodge-Helmholtz decomposition), as GeometricSystemPlotter's optimize_coordinate_choice does.
Construction, boundary conditions, rows and what is exact: docs/min-perturbation.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import RectBivariateSpline
from scipy.sparse.linalg import spsolve

from oal_description.chain import Chain
from oal_description.robot import load_robot

#: The frame name of minimum perturbation coordinates (one more value of ``--frame``).
MIN_PERTURBATION = "min-perturbation"
#: Base frame the offset is measured from.
BASE_FRAME = "com-mean"
#: Default grid points per axis of the construction.
DEFAULT_GRID = 21


class FrameError(ValueError):
    """A shape outside the grid of a minimum-perturbation frame, or a bad construction input."""


# ----------------------------------------------------------------------------- the discrete problem

_G = (0.5 - math.sqrt(3.0) / 6.0, 0.5 + math.sqrt(3.0) / 6.0)  # 2-point Gauss-Legendre on [0, 1]


@dataclass(frozen=True)
class _Q1:
    """Bilinear (Q1) elements on a rectilinear grid, with 2x2 Gauss quadrature per cell.

    For each of the 4 quadrature points q: ``val[q]``, ``d1[q]``, ``d2[q]`` (C, N) sparse maps from
    nodal values (N = n1 n2, "ij" order) to the value and the w1-, w2-derivatives in every cell
    (C cells), and ``weight`` (C,) the quadrature weight (cell area / 4).
    """

    val: tuple[sp.csr_matrix, ...]
    d1: tuple[sp.csr_matrix, ...]
    d2: tuple[sp.csr_matrix, ...]
    weight: np.ndarray
    n_nodes: int


def _q1(w1: np.ndarray, w2: np.ndarray) -> _Q1:
    n1, n2 = w1.size, w2.size
    h1, h2 = np.diff(w1), np.diff(w2)
    ii, jj = np.meshgrid(np.arange(n1 - 1), np.arange(n2 - 1), indexing="ij")
    i, j = ii.ravel(), jj.ravel()
    cells = i.size
    corners = np.stack([i * n2 + j, (i + 1) * n2 + j, i * n2 + j + 1, (i + 1) * n2 + j + 1], axis=1)
    rows = np.repeat(np.arange(cells), 4)
    cols = corners.ravel()
    a1, a2 = h1[i], h2[j]
    val, d1, d2 = [], [], []
    for xi in _G:
        for eta in _G:
            n = np.array([(1 - xi) * (1 - eta), xi * (1 - eta), (1 - xi) * eta, xi * eta])
            dxi = np.array([-(1 - eta), 1 - eta, -eta, eta])
            deta = np.array([-(1 - xi), -xi, 1 - xi, xi])
            shape = (cells, n1 * n2)
            val.append(sp.csr_matrix((np.tile(n, cells), (rows, cols)), shape=shape))
            d1.append(sp.csr_matrix(((dxi[None, :] / a1[:, None]).ravel(), (rows, cols)), shape=shape))
            d2.append(sp.csr_matrix(((deta[None, :] / a2[:, None]).ravel(), (rows, cols)), shape=shape))
    return _Q1(tuple(val), tuple(d1), tuple(d2), 0.25 * a1 * a2, n1 * n2)


def _check_grid(w1: np.ndarray, w2: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    w1, w2 = np.asarray(w1, dtype=float), np.asarray(w2, dtype=float)
    a = np.asarray(a, dtype=float)
    for name, v in (("w1", w1), ("w2", w2)):
        if v.ndim != 1 or v.size < 2 or not np.all(np.isfinite(v)) or np.any(np.diff(v) <= 0):
            raise FrameError(f"{name} grid axis must be >= 2 finite, strictly increasing values")
    if a.shape != (w1.size, w2.size, 3, 2):
        raise FrameError(
            f"connection grid must be (n1, n2, 3, 2) = ({w1.size}, {w2.size}, 3, 2), got {a.shape}"
        )
    if not np.all(np.isfinite(a)):
        raise FrameError("connection grid contains NaN or infinite values")
    return w1, w2, a


def _anchor(w1: np.ndarray, w2: np.ndarray) -> np.ndarray:
    """Where the potentials are zeroed: the shape origin if inside the grid, else its centre
    (GeometricSystemPlotter's rule)."""
    return np.array([0.0 if w[0] <= 0.0 <= w[-1] else 0.5 * (w[0] + w[-1]) for w in (w1, w2)])


def _bilinear(w1: np.ndarray, w2: np.ndarray, f: np.ndarray, p: np.ndarray) -> float:
    i = int(np.clip(np.searchsorted(w1, p[0]) - 1, 0, w1.size - 2))
    j = int(np.clip(np.searchsorted(w2, p[1]) - 1, 0, w2.size - 2))
    s = (p[0] - w1[i]) / (w1[i + 1] - w1[i])
    t = (p[1] - w2[j]) / (w2[j + 1] - w2[j])
    return float((1 - s) * (1 - t) * f[i, j] + s * (1 - t) * f[i + 1, j] + (1 - s) * t * f[i, j + 1]
                 + s * t * f[i + 1, j + 1])


def _solve(lhs: sp.csr_matrix, rhs: np.ndarray, pinned: list[int]) -> np.ndarray:
    """Minimise |lhs x + rhs|^2 (normal equations), with the unknowns in ``pinned`` held at 0."""
    n = lhs.shape[1]
    free = np.setdiff1d(np.arange(n), np.asarray(pinned, dtype=int))
    m = lhs[:, free]
    x = np.zeros(n)
    x[free] = spsolve((m.T @ m).tocsc(), -(m.T @ rhs))
    return x


def rotation_potential(w1: np.ndarray, w2: np.ndarray, a_theta: np.ndarray) -> np.ndarray:
    """beta_theta (n1, n2) minimising the L2 norm of a_theta + grad beta_theta over the grid's rectangle.

    a_theta (n1, n2, 2): the rotation row of the connection at the nodes. The minimiser solves
    the Poisson problem lap beta = -div a_theta with the natural (Neumann) boundary condition
    n . (a_theta + grad beta) = 0 (Ritz-Galerkin, bilinear elements); zero at the anchor.
    """
    q = _q1(np.asarray(w1, float), np.asarray(w2, float))
    v = np.asarray(a_theta, dtype=float).reshape(-1, 2)
    blocks, rhs = [], []
    for k in range(4):
        sw = np.sqrt(q.weight)[:, None]
        blocks += [sp.csr_matrix(q.d1[k].multiply(sw)), sp.csr_matrix(q.d2[k].multiply(sw))]
        rhs += [sw[:, 0] * (q.val[k] @ v[:, 0]), sw[:, 0] * (q.val[k] @ v[:, 1])]
    beta = _solve(sp.csr_matrix(sp.vstack(blocks)), np.concatenate(rhs), [0])
    beta = beta.reshape(w1.size, w2.size)
    return beta - _bilinear(w1, w2, beta, _anchor(w1, w2))


def translation_offset(
    w1: np.ndarray, w2: np.ndarray, a_x: np.ndarray, a_y: np.ndarray, a_theta: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(beta_x, beta_y) (n1, n2) minimising the L2 norm of the translation rows of the frame moved
    by (beta_x, beta_y) (in the base frame's axes):

        a_x + grad beta_x - beta_y a_theta,   a_y + grad beta_y + beta_x a_theta

    (exact for a moved origin: the new origin's velocity is v + omega J beta + beta_dot). The
    natural boundary conditions make the normal component of both rows vanish on the boundary.
    With a_theta = 0 everywhere the potentials are only defined up to a constant: zeroed at the anchor.
    """
    q = _q1(np.asarray(w1, float), np.asarray(w2, float))
    vx = np.asarray(a_x, float).reshape(-1, 2)
    vy = np.asarray(a_y, float).reshape(-1, 2)
    vt = np.asarray(a_theta, float).reshape(-1, 2)
    blocks, rhs = [], []
    rot_scale = 0.0
    for k in range(4):
        sw = np.sqrt(q.weight)
        s, d = q.val[k], (q.d1[k], q.d2[k])
        for c in range(2):  # shape-velocity component: w1, w2
            wt = s @ vt[:, c]
            rot_scale = max(rot_scale, float(np.max(np.abs(wt))))
            ws = sp.diags(sw * wt) @ s
            dd = sp.diags(sw) @ d[c]
            blocks.append(sp.hstack([dd, -ws]))  # x row
            rhs.append(sw * (s @ vx[:, c]))
            blocks.append(sp.hstack([ws, dd]))  # y row
            rhs.append(sw * (s @ vy[:, c]))
    lhs = sp.csr_matrix(sp.vstack(blocks))
    n = q.n_nodes
    span = max(w1[-1] - w1[0], w2[-1] - w2[0])
    degenerate = rot_scale * span <= 1e-9  # no rotation: a pure gradient problem per row
    e = _solve(lhs, np.concatenate(rhs), [0, n] if degenerate else [])
    bx, by = e[:n].reshape(w1.size, w2.size), e[n:].reshape(w1.size, w2.size)
    if degenerate:
        p = _anchor(w1, w2)
        bx, by = bx - _bilinear(w1, w2, bx, p), by - _bilinear(w1, w2, by, p)
    return bx, by


def min_perturbation_offset(w1: np.ndarray, w2: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The offset beta (n1, n2, 3) = (x, y, theta) of minimum perturbation coordinates from the
    frame of the connection grid a (n1, n2, 3, 2): rotation row by :func:`rotation_potential`,
    translation rows by :func:`translation_offset` (the rotation by beta_theta does not change
    their norm, so the two minimisations together minimise the whole connection's norm)."""
    w1, w2, a = _check_grid(w1, w2, a)
    bt = rotation_potential(w1, w2, a[:, :, 2, :])
    bx, by = translation_offset(w1, w2, a[:, :, 0, :], a[:, :, 1, :], a[:, :, 2, :])
    return np.stack([bx, by, bt], axis=-1)


# ----------------------------------------------------------------------------- frame change


def transform_connection(a: np.ndarray, h: np.ndarray, dh: np.ndarray) -> np.ndarray:
    """Connection (..., 3, 2) of the frame g h(w), from that of g: A' = Ad_{h^-1} A + h^-1 dh.

    h (..., 3) = (x, y, theta): origin moved by (x, y) in g's axes, then turned by theta;
    dh (..., 3, 2) its derivative in w. Also a body velocity (..., 3) with dh w_dot (..., 3)
    when called with trailing axes of length 1.
    """
    a, h, dh = (np.asarray(v, dtype=float) for v in (a, h, dh))
    om = a[..., 2, :]
    pre_x = a[..., 0, :] + dh[..., 0, :] - h[..., 1, None] * om
    pre_y = a[..., 1, :] + dh[..., 1, :] + h[..., 0, None] * om
    c, s = np.cos(h[..., 2, None]), np.sin(h[..., 2, None])
    return np.stack([c * pre_x + s * pre_y, -s * pre_x + c * pre_y, om + dh[..., 2, :]], axis=-2)


def se2_inverse(g: np.ndarray) -> np.ndarray:
    """Inverse of poses (..., 3) = (x, y, alpha)."""
    g = np.asarray(g, dtype=float)
    c, s = np.cos(g[..., 2]), np.sin(g[..., 2])
    return np.stack([-c * g[..., 0] - s * g[..., 1], s * g[..., 0] - c * g[..., 1], -g[..., 2]], axis=-1)


# ----------------------------------------------------------------------------- the frame as a field


@dataclass(frozen=True, eq=False)
class OffsetField:
    """The offset beta(w) (bicubic interpolant of nodal values) of a frame from its base frame,
    callable on joint angles r through the shape basis (w = pinv(basis) r): a chain FrameOffset."""

    w1: np.ndarray
    w2: np.ndarray
    beta: np.ndarray  # (n1, n2, 3)
    basis: np.ndarray  # (n_joints, 2)
    _splines: tuple[RectBivariateSpline, ...] = field(init=False, repr=False)
    _pinv: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        k1, k2 = min(3, self.w1.size - 1), min(3, self.w2.size - 1)
        splines = tuple(
            RectBivariateSpline(self.w1, self.w2, self.beta[..., i], kx=k1, ky=k2) for i in range(3)
        )
        object.__setattr__(self, "_splines", splines)
        object.__setattr__(self, "_pinv", np.linalg.pinv(np.asarray(self.basis, dtype=float)))

    def at(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(beta (..., 3), d beta / dw (..., 3, 2)) at shapes w (..., 2), inside the grid."""
        w = np.asarray(w, dtype=float)
        flat = w.reshape(-1, 2)
        tol = 1e-9 * max(1.0, float(np.max(np.abs(self.w1))), float(np.max(np.abs(self.w2))))
        out = (
            (flat[:, 0] < self.w1[0] - tol) | (flat[:, 0] > self.w1[-1] + tol)
            | (flat[:, 1] < self.w2[0] - tol) | (flat[:, 1] > self.w2[-1] + tol)
        )
        if np.any(out):
            bad = flat[np.argmax(out)]
            raise FrameError(
                f"shape w = ({bad[0]:.4g}, {bad[1]:.4g}) lies outside the {MIN_PERTURBATION} frame's grid "
                f"[{self.w1[0]:.4g}, {self.w1[-1]:.4g}] x [{self.w2[0]:.4g}, {self.w2[-1]:.4g}] rad; "
                "give a larger --mp-range"
            )
        x, y = flat[:, 0], flat[:, 1]
        h = np.stack([s.ev(x, y) for s in self._splines], axis=-1)
        dh = np.stack(
            [np.stack([s.ev(x, y, dx=1), s.ev(x, y, dy=1)], axis=-1) for s in self._splines], axis=-2
        )
        return h.reshape(w.shape[:-1] + (3,)), dh.reshape(w.shape[:-1] + (3, 2))

    def __call__(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = np.asarray(r, dtype=float)
        h, dh = self.at(r @ self._pinv.T)
        return h, dh @ self._pinv


def default_range(chain: Chain) -> float:
    """Half range of the construction's square: the robot's smallest yaw joint limit for the chain
    of config/robot.yaml (the shape space its gaits live in), pi/2 for any other chain."""
    robot = load_robot()
    lengths = robot.planar_link_lengths()
    same = np.shape(lengths) == chain.link_lengths.shape
    if same and np.allclose(lengths, chain.link_lengths):
        return float(robot.yaw_limits_rad().min())
    return math.pi / 2
