"""Quasi-static force balance of the chain on the ground (paper Eq. 4), in joint-angle space.

The ground wrench W(xi), its cached per-shape form, and the body velocity solving W = 0 with
optional fixed components; equations and signs: docs/geometric-mechanics.md.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from oal_description.chain import Chain, FrameSpec, check_joint_angles, link_shape_velocity
from oal_gait.mechanics.rft import CoulombFriction, GroundModel, ViscousDrag

AXES = ("x", "y", "theta")


class BalanceError(RuntimeError):
    """The force balance could not be solved (message says how many points and how badly)."""


def check_fixed(fixed: Iterable[str] | str) -> tuple[str, ...]:
    """Validate a tuple of fixed body-velocity components (subset of AXES, in any order)."""
    items = (fixed,) if isinstance(fixed, str) else tuple(fixed)
    for f in items:
        if f not in AXES:
            raise ValueError(f"fixed component {f!r} is not one of {AXES}")
    if len(set(items)) != len(items):
        raise ValueError(f"fixed components repeat: {items}")
    return items


@dataclass(frozen=True)
class BalanceSolution:
    """Body velocity and constraint reactions of the balance.

    xi (..., 3): body velocity of the frame (fixed components are exactly 0).
    reaction (..., k): reaction on each fixed component, in the order given in ``fixed``.
    residual (...,): max normalised |W| over the free rows at the solution (forces divided
    by sum(l) max(coefficient), torque additionally by the body length).
    """

    xi: np.ndarray
    reaction: np.ndarray
    fixed: tuple[str, ...] = ()
    residual: np.ndarray | None = None
    converged: np.ndarray | None = None
    iterations: int = 0


@dataclass(frozen=True)
class _Terms:
    """Link-level kinematics of a flat batch of B balance problems, batch axis LAST (so every
    numpy loop runs along the long batch axis).

    Every element of link k has the link's tangential velocity a_k and normal velocity
    b_k + d omega_k (d: its offset from the link midpoint), with (a, b, omega) = G_k xi + h_k,
    G_k = [[c, s, alpha], [-s, c, beta], [0, 0, 1]] (c, s: cos, sin of the link angle;
    alpha = s p_x - c p_y, beta = c p_x + s p_y from the midpoint p), all in the body frame.
    """

    c: np.ndarray  # (L, B)
    s: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    h: np.ndarray  # (3, L, B): a, b, omega at xi = 0
    offsets: np.ndarray  # (L, m, 1) element offsets d from the link midpoint
    lengths: np.ndarray  # (L, m, 1) element lengths

    def take(self, idx: np.ndarray) -> _Terms:
        return _Terms(self.c[:, idx], self.s[:, idx], self.alpha[:, idx], self.beta[:, idx], self.h[..., idx],
                      self.offsets, self.lengths)

    @property
    def size(self) -> int:
        return int(self.c.shape[1])


def _element_terms(chain: Chain, r: np.ndarray, rdot: np.ndarray, frame: str | FrameSpec,
                   offset: np.ndarray | None = None) -> tuple[_Terms, tuple[int, ...]]:
    poses, v, omega = link_shape_velocity(chain, r, rdot, frame)
    batch = poses.x.shape[:-1]
    n, nl = int(np.prod(batch, dtype=int)), chain.n_links

    def flat(x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(x.reshape(n, nl).T)

    ang = flat(poses.angle)
    c, s = np.cos(ang), np.sin(ang)
    px, py, vx, vy = flat(poses.x), flat(poses.y), flat(v[..., 0]), flat(v[..., 1])
    if offset is not None:  # origin moved along the frame's x axis (rigidly: velocities unchanged)
        px = px - np.broadcast_to(offset, batch).reshape(1, n)
    h = np.stack([c * vx + s * vy, c * vy - s * vx, flat(omega)])
    m = chain.elements_per_link
    d = chain.element_offsets.reshape(nl, m, 1)
    lengths = chain.element_lengths.reshape(nl, m, 1)
    return _Terms(c, s, s * px - c * py, c * px + s * py, h, d, lengths), batch


def _wrench(ground: GroundModel, t: _Terms, xi: np.ndarray, jacobian: bool = True
            ) -> tuple[np.ndarray, np.ndarray | None]:
    """W (B, 3) and, with jacobian, dW/dxi (B, 3, 3) for xi (B, 3).

    Element forces are summed per link into (F_t, F_n, tau about the link midpoint)
    = sum_e (f_t, f_n, d f_n), the link Jacobian d(F_t, F_n, tau)/d(a, b, omega) from the
    element Jacobians' moments in d; then W = sum_k G_k^T F_k, dW = sum_k G_k^T J_k G_k.
    """
    c, s, al, be = t.c, t.s, t.alpha, t.beta
    vx, vy, om = xi[:, 0], xi[:, 1], xi[:, 2]
    a = c * vx + s * vy + al * om + t.h[0]
    b = c * vy - s * vx + be * om + t.h[1]
    omega = om + t.h[2]
    d = t.offsets
    un = b[:, None, :] + d * omega[:, None, :]  # (L, m, B)
    comps = ground.force_components(a[:, None, :], un, t.lengths, jacobian)
    f_t = np.broadcast_to(comps[0], un.shape).sum(axis=1)
    f_n = comps[1].sum(axis=1)
    tau = (comps[1] * d).sum(axis=1)
    w = np.stack([(c * f_t - s * f_n).sum(axis=0), (s * f_t + c * f_n).sum(axis=0),
                  (al * f_t + be * f_n + tau).sum(axis=0)], axis=-1)
    if not jacobian:
        return w, None
    j00, j01, j10, j11 = comps[2:]
    jd01, jd10, jd11 = j01 * d, j10 * d, j11 * d
    jl = (
        (np.broadcast_to(j00, un.shape).sum(axis=1), j01.sum(axis=1), jd01.sum(axis=1)),
        (j10.sum(axis=1), j11.sum(axis=1), jd11.sum(axis=1)),
        (jd10.sum(axis=1), jd11.sum(axis=1), (jd11 * d).sum(axis=1)),
    )
    # M = J_link G (rows p = a, b, omega; columns x, y, theta)
    mm = [(row[0] * c - row[1] * s, row[0] * s + row[1] * c, row[0] * al + row[1] * be + row[2])
          for row in jl]
    dw = np.empty((xi.shape[0], 3, 3))
    for j in range(3):
        dw[:, 0, j] = (c * mm[0][j] - s * mm[1][j]).sum(axis=0)
        dw[:, 1, j] = (s * mm[0][j] + c * mm[1][j]).sum(axis=0)
        dw[:, 2, j] = (al * mm[0][j] + be * mm[1][j] + mm[2][j]).sum(axis=0)
    return w, dw


def ground_wrench(
    chain: Chain,
    ground: GroundModel,
    r: np.ndarray,
    rdot: np.ndarray,
    xi: np.ndarray,
    frame: str | FrameSpec = "com-mean",
) -> tuple[np.ndarray, np.ndarray]:
    """Total ground wrench (..., 3) on the body and its Jacobian d wrench / d xi (..., 3, 3).

    The wrench is (F_x, F_y, torque about the frame origin) in the frame, for body velocity
    xi (..., 3) of that frame at shape r and joint velocity rdot (all broadcast together).
    """
    xi = np.asarray(xi, dtype=float)
    if xi.ndim == 0 or xi.shape[-1] != 3:
        raise ValueError(f"body velocity xi must be (..., 3) = (v_x, v_y, omega), got shape {xi.shape}")
    if not np.all(np.isfinite(xi)):
        raise ValueError("body velocity xi contains NaN or infinite values")
    r = check_joint_angles(chain, r)
    rdot = check_joint_angles(chain, rdot, "joint velocities")
    batch = np.broadcast_shapes(r.shape[:-1], rdot.shape[:-1], xi.shape[:-1])
    n = chain.n_joints
    t, _ = _element_terms(chain, np.broadcast_to(r, batch + (n,)), np.broadcast_to(rdot, batch + (n,)), frame)
    w, dw = _wrench(ground, t, np.broadcast_to(xi, batch + (3,)).reshape(-1, 3))
    assert dw is not None
    return w.reshape(batch + (3,)), dw.reshape(batch + (3, 3))


@dataclass(frozen=True)
class LinkRows:
    """Per-link velocity terms of one shape (L,) each: the link midpoint moves with (a, b)
    along its (tangent, normal) axes and the link turns at omega when xi = 0; per unit xi the
    midpoint adds (c, s, alpha) . xi along the tangent and (-s, c, beta) . xi along the normal."""

    c: np.ndarray
    s: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    a: np.ndarray
    b: np.ndarray
    omega: np.ndarray


class GroundTerms:
    """The ground wrench W(xi) and dW/dxi at one shape r and joint rate rdot, cached for repeated xi.

    The element rows of :func:`ground_wrench`'s link terms (one kinematics): element e at
    offset d on link k moves in its own axes with u_e = G_e xi + h_e, G_e = [[c, s, alpha],
    [-s, c, beta + d]], h_e = (a_k, b_k + d omega_k); W = sum_e G_e^T f_e(u_e). Built once
    per step, each evaluation costs only the force law (``ground.force_components``).
    """

    def __init__(
        self,
        chain: Chain,
        ground: GroundModel,
        r: np.ndarray,
        rdot: np.ndarray,
        frame: str | FrameSpec = "com-mean",
    ) -> None:
        r = check_joint_angles(chain, r)
        rdot = check_joint_angles(chain, rdot, "joint velocities")
        if r.ndim != 1 or rdot.ndim != 1:
            raise ValueError(
                f"GroundTerms takes one shape: r and rdot of shape ({chain.n_joints},), "
                f"got {r.shape} and {rdot.shape}"
            )
        t, _ = _element_terms(chain, r[None], rdot[None], frame)
        self._fill(chain, ground, t, 0)

    @classmethod
    def many(
        cls, chain: Chain, ground: GroundModel, r: np.ndarray, rdot: np.ndarray,
        frame: str | FrameSpec = "com-mean",
    ) -> list[GroundTerms]:
        """The terms of N shapes r, rdot (N, J) at once (one batched kinematics)."""
        r = check_joint_angles(chain, r)
        rdot = check_joint_angles(chain, rdot, "joint velocities")
        if r.ndim != 2 or rdot.shape != r.shape:
            raise ValueError(f"GroundTerms.many takes (N, {chain.n_joints}) shapes and rates, got {r.shape}, "
                             f"{rdot.shape}")
        t, _ = _element_terms(chain, r, rdot, frame)
        out = []
        for i in range(r.shape[0]):
            terms = cls.__new__(cls)
            terms._fill(chain, ground, t, i)
            out.append(terms)
        return out

    def _fill(self, chain: Chain, ground: GroundModel, t: _Terms, i: int) -> None:
        self.links = LinkRows(t.c[:, i], t.s[:, i], t.alpha[:, i], t.beta[:, i], t.h[0, :, i], t.h[1, :, i],
                              t.h[2, :, i])
        m = chain.elements_per_link
        c, s, al, be = (np.repeat(x[:, i], m) for x in (t.c, t.s, t.alpha, t.beta))
        a, b, om = (np.repeat(x[:, i], m) for x in t.h)
        d = t.offsets.reshape(-1)
        self.gt = np.stack([c, s, al], axis=-1)  # (E, 3): tangential row of G_e
        self.gn = np.stack([-s, c, be + d], axis=-1)  # (E, 3): normal row of G_e
        self.g = np.stack([self.gt, self.gn], axis=1)  # (E, 2, 3)
        self.h = np.stack([a, b + d * om], axis=-1)  # (E, 2)
        self.length = t.lengths.reshape(-1).copy()
        self.ground = ground

    def velocities(self, xi: np.ndarray) -> np.ndarray:
        """(E, 2) element velocities in their own (t, n) axes."""
        return np.asarray(self.g @ xi + self.h)

    def wrench(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """W (3,) and dW/dxi (3, 3) at body velocity xi (3,)."""
        gt, gn = self.gt, self.gn
        ft, fn, j00, j01, j10, j11 = self.ground.force_components(
            gt @ xi + self.h[:, 0], gn @ xi + self.h[:, 1], self.length, True
        )
        w = gt.T @ ft + gn.T @ fn
        dw = gt.T @ (j00[:, None] * gt + j01[:, None] * gn) + gn.T @ (j10[:, None] * gt + j11[:, None] * gn)
        return w, dw

    def viscous_guess(self, j: np.ndarray | None = None, c: np.ndarray | None = None) -> np.ndarray:
        """Body velocity of the balance with linear drag of the same coefficients, optionally
        with the linear constraints j xi + c = 0 (j (k, 3)).

        A start point for Newton's method on dry friction (as :func:`solve_body_velocity` does)."""
        lg = (self.length[:, None] * self.ground.coefficients)[:, :, None] * self.g  # l D G
        k = np.einsum("eki,ekj->ij", self.g, lg)
        f = -np.einsum("eki,ek->i", lg, self.h)
        if j is None or c is None or j.shape[0] == 0:
            return np.asarray(np.linalg.solve(k, f))
        n = j.shape[0]
        kkt = np.zeros((3 + n, 3 + n))
        kkt[:3, :3], kkt[:3, 3:], kkt[3:, :3] = k, j.T, j
        return np.asarray(np.linalg.solve(kkt, np.concatenate([f, -c]))[:3])

    def power(self, xi: np.ndarray) -> float:
        """Power of the ground forces on the body, sum_e f_e . u_e (<= 0: the ground dissipates)."""
        u = self.velocities(xi)
        return float(np.sum(self.ground.force(u, self.length) * u))


def force_scales(chain: Chain, ground: GroundModel) -> np.ndarray:
    """Scales (force, force, torque) of the normalised balance residual: body length x friction."""
    f0 = chain.body_length * float(np.max(ground.coefficients))
    return np.array([f0, f0, f0 * chain.body_length])


def _solve_small(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Batched solve a x = b with a (B, k, k), b (B, k); tiny Tikhonov shift if singular."""
    try:
        return np.linalg.solve(a, b[..., None])[..., 0]
    except np.linalg.LinAlgError:
        tr = np.abs(np.trace(a, axis1=-2, axis2=-1))[:, None, None] / a.shape[-1]
        shift = 1e-12 * (tr + 1e-300) * np.eye(a.shape[-1])
        return np.linalg.solve(a - shift, b[..., None])[..., 0]


def _linear_solve(t: _Terms, coef: np.ndarray, free: list[int]) -> np.ndarray:
    """Exact xi (B, 3) of the linear (viscous) balance with coefficients coef = (c_t, c_n):
    W is affine in xi, so one Newton step from xi = 0 solves it."""
    xi = np.zeros((t.size, 3))
    if not free:
        return xi
    w0, dw = _wrench(ViscousDrag(float(coef[0]), float(coef[1])), t, xi)
    assert dw is not None
    xi[:, free] = _solve_small(dw[:, free][:, :, free], -w0[:, free])
    return xi


def _newton(
    ground: GroundModel,
    t: _Terms,
    xi: np.ndarray,
    free: list[int],
    scale: np.ndarray,
    tol: float,
    max_iter: int,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Damped Newton on the free rows of W(xi) = 0, all points at once. Returns xi, residual, iterations."""
    fs = scale[free]

    def merit(tt: _Terms, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w, dw = _wrench(ground, tt, x)
        assert dw is not None
        res = w[:, free] / fs
        return np.max(np.abs(res), axis=-1), w, dw

    res, w, dw = merit(t, xi)
    res = np.where(np.isfinite(res), res, np.inf)
    iters = 0
    work, tw = np.arange(xi.shape[0]), t  # working set: re-compacted only when it has shrunk
    for iters in range(1, max_iter + 1):  # noqa: B007 - the count is returned
        active = np.nonzero(res > tol)[0]
        if active.size == 0:
            iters -= 1
            break
        if active.size < 0.7 * work.size:
            tw, work = t.take(active), active
        local = np.searchsorted(work, active)
        ta = tw if local.size == work.size else tw.take(local)
        xa = xi[active]
        wa, dwa = w[active], dw[active]
        step = np.zeros_like(xa)
        step[:, free] = _solve_small(dwa[:, free][:, :, free], -wa[:, free])
        m0 = np.sum((wa[:, free] / fs) ** 2, axis=-1)
        alpha = np.ones(active.size)
        pending = np.arange(active.size)
        new_x = xa.copy()
        new_res = res[active].copy()
        new_w, new_dw = wa.copy(), dwa.copy()
        for _ in range(40):
            xt = xa[pending] + alpha[pending, None] * step[pending]
            rt, wt, dwt = merit(ta if pending.size == active.size else ta.take(pending), xt)
            mt = np.sum((wt[:, free] / fs) ** 2, axis=-1)
            ok = np.isfinite(mt) & (mt <= (1.0 - 1e-4 * alpha[pending]) * m0[pending])
            acc = pending[ok]
            new_x[acc], new_res[acc], new_w[acc], new_dw[acc] = xt[ok], rt[ok], wt[ok], dwt[ok]
            pending = pending[~ok]
            if pending.size == 0:
                break
            alpha[pending] *= 0.5
        xi[active], res[active], w[active], dw[active] = new_x, new_res, new_w, new_dw
        # line search stalled for every point: keep them, they are reported unconverged
        if pending.size and np.all(alpha[pending] < 1e-11) and pending.size == active.size:
            break
    return xi, res, iters


def _continuation(
    ground: CoulombFriction,
    t: _Terms,
    xi0: np.ndarray,
    free: list[int],
    scale: np.ndarray,
    tol: float,
    max_iter: int,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Fallback for points where Newton stalls (an element nearly at rest makes the regularised
    friction law very stiff): homotopy in eps, from 10% of the typical element speed down to
    the model's eps by factors of 10, each stage started from the previous solution."""
    speed = float(np.median(np.sqrt(np.mean(t.h[0] ** 2 + t.h[1] ** 2, axis=0))))
    stages = []
    e = ground.eps
    while e < 0.1 * speed:
        stages.append(e)
        e *= 10.0
    stages.append(e)
    xi = _linear_solve(t, ground.coefficients, free)
    iters = 0
    res = np.full(xi.shape[0], np.inf)
    for k, eps in enumerate(reversed(stages)):
        final = k == len(stages) - 1
        g = ground if final else CoulombFriction(ground.mu_t, ground.mu_n, eps)
        xi, res, it = _newton(g, t, xi, free, scale, tol if final else 1e-8, max_iter)
        iters += it
    keep = ~(res <= tol)
    if np.any(keep):  # keep the direct attempt where it was better
        w0, _ = _wrench(ground, t, xi0, jacobian=False)
        r0 = np.max(np.abs(w0[:, free] / scale[free]), axis=-1)
        better = keep & (r0 < res)
        xi[better], res[better] = xi0[better], r0[better]
    return xi, res, iters


def solve_body_velocity(
    chain: Chain,
    ground: GroundModel,
    r: np.ndarray,
    rdot: np.ndarray,
    frame: str | FrameSpec = "com-mean",
    fixed: Iterable[str] | str = (),
    *,
    tol: float = 1e-12,
    max_iter: int = 40,
    strict: bool = True,
    xi0: np.ndarray | None = None,
    offset: np.ndarray | None = None,
) -> BalanceSolution:
    """Body velocity xi (..., 3) of the frame, and reactions on the fixed components (..., k).

    r, rdot (..., L-1) broadcast together. Equations and signs: docs/geometric-mechanics.md.
    ``xi0`` (broadcastable to (..., 3)) is an optional Newton start for the friction model
    (e.g. the solution at a nearby shape); by default the viscous solution is used.
    ``offset`` (broadcastable to (...,), metres): the frame's origin moved by that much along
    its own x axis (rigidly attached to the named frame), e.g. a material point of a link.
    """
    fixed_t = check_fixed(fixed)
    if not isinstance(ground, ViscousDrag | CoulombFriction):
        raise TypeError(f"ground must be ViscousDrag or CoulombFriction, got {type(ground).__name__}")
    r = check_joint_angles(chain, r)
    rdot = check_joint_angles(chain, rdot, "joint velocities")
    if offset is not None:
        offset = np.asarray(offset, dtype=float)
        if not np.all(np.isfinite(offset)):
            raise ValueError("frame offset contains NaN or infinite values")
    t, batch = _element_terms(chain, r, rdot, frame, offset)
    n = int(np.prod(batch, dtype=int))
    free = [i for i, a in enumerate(AXES) if a not in fixed_t]
    fixed_idx = [AXES.index(a) for a in fixed_t]
    scale = force_scales(chain, ground)
    iters = 1
    w: np.ndarray | None = None
    if ground.is_linear or not free:
        xi = _linear_solve(t, ground.coefficients, free)
        w, _ = _wrench(ground, t, xi, jacobian=False)
        res = np.max(np.abs(w[:, free] / scale[free]), axis=-1) if free else np.zeros(n)
    else:
        assert isinstance(ground, CoulombFriction)
        if xi0 is None:  # start from the viscous solution with the same anisotropy
            xi = _linear_solve(t, ground.coefficients, free)
        else:
            start = np.broadcast_to(np.asarray(xi0, dtype=float), batch + (3,)).reshape(n, 3)
            if not np.all(np.isfinite(start)):
                raise ValueError("initial guess xi0 contains NaN or infinite values")
            xi = np.zeros((n, 3))
            xi[:, free] = start[:, free]
        xi, res, iters = _newton(ground, t, xi, free, scale, tol, max_iter)
        stalled = np.nonzero(~(res <= tol))[0]
        if stalled.size:
            xb, rb, it2 = _continuation(ground, t.take(stalled), xi[stalled], free, scale, tol, max_iter)
            xi[stalled], res[stalled], iters = xb, rb, iters + it2
        if fixed_idx:  # the reactions need the fixed rows of W at the solution
            w, _ = _wrench(ground, t, xi, jacobian=False)
    limit = tol if not ground.is_linear else 1e-9
    converged = np.isfinite(res) & (res <= limit) & np.all(np.isfinite(xi), axis=-1)
    if strict and not np.all(converged):
        bad = int(np.count_nonzero(~converged))
        worst = float(np.nanmax(np.where(np.isfinite(res), res, np.inf)))
        raise BalanceError(
            f"force balance did not converge at {bad} of {n} points (worst normalised residual {worst:.3g}, "
            f"tolerance {limit:g}, {iters} Newton iterations); try a larger friction regularisation eps"
        )
    reaction = -w[:, fixed_idx] if w is not None else np.zeros((n, 0))
    return BalanceSolution(
        xi=xi.reshape(batch + (3,)),
        reaction=reaction.reshape(batch + (len(fixed_idx),)),
        fixed=fixed_t,
        residual=res.reshape(batch),
        converged=converged.reshape(batch),
        iterations=iters,
    )
