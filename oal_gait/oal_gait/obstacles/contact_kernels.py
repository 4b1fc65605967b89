"""Compiled (numba) hot loops of the one-post cycle's contact steps (oal_gait/obstacles/one_post.py):
the post's foot on every link and the constrained minimum of the isotropic dry-friction dissipation.
The same formulas as the numpy versions they replace there, element by element (docs/gait_design.md,
"speed"); compiled once per machine (cached beside the module).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

#: Normalised residual of the constrained force balance (forces / (body length x friction)).
BALANCE_TOL = 1e-10
#: Residual accepted where the line search finds no descent left (the objective's rounding floor).
STALL_TOL = 1e-8
NEWTON_ITER = 40


@njit(cache=True)
def feet(head: np.ndarray, tail: np.ndarray, angle: np.ndarray, g: np.ndarray, post: np.ndarray,
         rho: float, sign: float, starts: np.ndarray, lengths: np.ndarray) -> tuple[Any, Any, Any, Any, Any]:
    """The post against every link (head, tail (L, 2), link angles (L,)) with the com-mean frame at
    world pose g: clearance, foot offset d from the midpoint toward the head, arc length, unit
    normal post -> body in the link's (tangent, normal) axes, foot at a link end."""
    n = head.shape[0]
    c, s = math.cos(g[2]), math.sin(g[2])
    rx, ry = post[0] - g[0], post[1] - g[1]
    px, py = c * rx + s * ry, -s * rx + c * ry
    gap = np.empty(n)
    d = np.empty(n)
    arc = np.empty(n)
    normal = np.empty((n, 2))
    vertex = np.empty(n, dtype=np.bool_)
    for k in range(n):
        abx, aby = tail[k, 0] - head[k, 0], tail[k, 1] - head[k, 1]
        apx, apy = px - head[k, 0], py - head[k, 1]
        den = max(abx * abx + aby * aby, 1e-12)
        t = min(max((apx * abx + apy * aby) / den, 0.0), 1.0)
        vx, vy = head[k, 0] + t * abx - px, head[k, 1] + t * aby - py
        dist = math.hypot(vx, vy)
        ca, sa = math.cos(angle[k]), math.sin(angle[k])
        if dist > 1e-12:
            nbx, nby = vx / max(dist, 1e-300), vy / max(dist, 1e-300)
        else:  # a post centre on the midline itself: the normal of the post's side
            nbx, nby = -sign * -sa, -sign * ca
        normal[k, 0] = ca * nbx + sa * nby
        normal[k, 1] = -sa * nbx + ca * nby
        owned = k == n - 1 or t < 1.0 - 1e-12  # a joint is the tail-side link's
        gap[k] = dist - rho if owned else np.inf
        d[k] = (0.5 - t) * lengths[k]
        arc[k] = starts[k] + t * lengths[k]
        vertex[k] = t <= 1e-12 or t >= 1.0 - 1e-12
    return gap, d, arc, normal, vertex


@njit(cache=True)
def wrench(gt: np.ndarray, gn: np.ndarray, h: np.ndarray, length: np.ndarray, mu_t: float, mu_n: float,
           eps: float, xi: np.ndarray) -> tuple[Any, Any]:
    """Ground wrench W (3,) and dW/dxi (3, 3) of regularised dry friction at body velocity xi
    (rft.CoulombFriction.force_components summed as balance.GroundTerms.wrench does)."""
    w = np.zeros(3)
    dw = np.zeros((3, 3))
    e2 = eps * eps
    for e in range(gt.shape[0]):
        vt = gt[e, 0] * xi[0] + gt[e, 1] * xi[1] + gt[e, 2] * xi[2] + h[e, 0]
        vn = gn[e, 0] * xi[0] + gn[e, 1] * xi[1] + gn[e, 2] * xi[2] + h[e, 1]
        inv_s = 1.0 / math.sqrt(vn * vn + (vt * vt + e2))
        at, an = vt * inv_s, vn * inv_s
        ft, fn = (-mu_t * length[e]) * at, (-mu_n * length[e]) * an
        k = length[e] * inv_s
        kt, kn = mu_t * k, mu_n * k
        q = at * an
        j00, j01, j10, j11 = kt * (at * at) - kt, kt * q, kn * q, kn * (an * an) - kn
        for a in range(3):
            w[a] += gt[e, a] * ft + gn[e, a] * fn
            ra = j00 * gt[e, a] + j10 * gn[e, a]  # (dW/dxi)[a, b] = G_t[a] (J00 G_t + J01 G_n)[b] + ...
            rb = j01 * gt[e, a] + j11 * gn[e, a]
            for b in range(3):
                dw[a, b] += ra * gt[e, b] + rb * gn[e, b]
    return w, dw


@njit(cache=True)
def _dissipation(gt: np.ndarray, gn: np.ndarray, h: np.ndarray, wl: np.ndarray, e2: float, x: np.ndarray
                 ) -> float:
    r = 0.0
    for e in range(gt.shape[0]):
        vt = gt[e, 0] * x[0] + gt[e, 1] * x[1] + gt[e, 2] * x[2] + h[e, 0]
        vn = gn[e, 0] * x[0] + gn[e, 1] * x[1] + gn[e, 2] * x[2] + h[e, 1]
        r += wl[e] * math.sqrt(vt * vt + vn * vn + e2)
    return r


@njit(cache=True)
def min_dissipation(gt: np.ndarray, gn: np.ndarray, h: np.ndarray, length: np.ndarray, mu: float, eps: float,
                    j: np.ndarray, c: np.ndarray, xi: np.ndarray, scale: np.ndarray
                    ) -> tuple[Any, Any, bool]:
    """Isotropic dry friction (mu_t = mu_n = mu): the balance on J xi + c = 0 as the minimiser of the
    convex dissipation R = sum mu l_e sqrt(|v_e|^2 + eps^2) there (Newton in the constraint's null
    space, Armijo line search on R), lam from J^T lam = -W; returns xi, lam, converged."""
    k = j.shape[0]
    e2 = eps * eps
    wl = mu * length
    xi = xi.copy()
    if k:
        _, sv, vt = np.linalg.svd(j)
        if sv[sv.size - 1] <= 1e-12 * max(sv[0], 1e-300):
            return xi, np.zeros(k), False
        null = np.ascontiguousarray(vt[k:].T)  # (3, 3 - k)
        xi = xi - j.T @ np.linalg.solve(j @ j.T, j @ xi + c)
    else:
        null = np.eye(3)
    r = _dissipation(gt, gn, h, wl, e2, xi)
    stalls = 0
    lam = np.zeros(k)
    res = np.full(3, np.inf)
    m = null.shape[1]
    for _ in range(NEWTON_ITER):
        w, dw = wrench(gt, gn, h, length, mu, mu, eps, xi)
        grad = -(null.T @ w)
        if k:
            lam = np.linalg.lstsq(np.ascontiguousarray(j.T), -w)[0]
            res = w + j.T @ lam
        else:
            res = w.copy()
        if np.max(np.abs(res / scale)) <= BALANCE_TOL:
            return xi, lam, True
        if m == 0:
            return xi, lam, False
        hess = -(null.T @ dw @ null)
        try:
            dz = -np.linalg.solve(hess, grad)
        except Exception:  # singular (numpy's LinAlgError)
            return xi, lam, False
        slope = float(grad @ dz)
        if -slope <= 1e-12 * r:  # decrement near R's rounding level: full Newton steps, R cannot judge them
            stalls += 1
            if stalls > 6:
                break
            xi = xi + null @ dz
            r = _dissipation(gt, gn, h, wl, e2, xi)
            continue
        if slope >= 0.0:  # not a descent direction (rounding): steepest descent
            dz = -grad
            slope = -float(grad @ grad)
        a = 1.0
        xn = xi + a * (null @ dz)
        rn = _dissipation(gt, gn, h, wl, e2, xn)
        while not (rn <= r + 1e-4 * a * slope or a < 1e-10):
            a *= 0.5
            xn = xi + a * (null @ dz)
            rn = _dissipation(gt, gn, h, wl, e2, xn)
        if a < 1e-10 and rn > r:  # no descent left at rounding level
            break
        xi, r = xn, rn
    return xi, lam, bool(np.max(np.abs(res / scale)) <= STALL_TOL)


@njit(cache=True)
def free_gaps(head: np.ndarray, tail: np.ndarray, first: int, poses: np.ndarray, post: np.ndarray,
              rho: float) -> Any:
    """Clearance (m) of the post to the body at the step ends first .. first + B - 1 (link ends
    head, tail (N, L, 2)), the com-mean frame at world poses (B, 3): :func:`feet`'s smallest
    clearance for a run of states."""
    nb, nl = poses.shape[0], head.shape[1]
    out = np.empty(nb)
    for i in range(nb):
        c, s = math.cos(poses[i, 2]), math.sin(poses[i, 2])
        rx, ry = post[0] - poses[i, 0], post[1] - poses[i, 1]
        px, py = c * rx + s * ry, -s * rx + c * ry
        m = np.inf
        for k in range(nl):
            hx, hy = head[first + i, k, 0], head[first + i, k, 1]
            abx, aby = tail[first + i, k, 0] - hx, tail[first + i, k, 1] - hy
            den = max(abx * abx + aby * aby, 1e-12)
            t = min(max(((px - hx) * abx + (py - hy) * aby) / den, 0.0), 1.0)
            if k == nl - 1 or t < 1.0 - 1e-12:  # a joint is the tail-side link's
                m = min(m, math.hypot(hx + t * abx - px, hy + t * aby - py) - rho)
        out[i] = m
    return out


@njit(cache=True)
def compose_steps(g: np.ndarray, steps: np.ndarray) -> Any:
    """World poses (B, 3) after each of the relative poses ``steps`` (B, 3) taken in turn from g."""
    out = np.empty_like(steps)
    x, y, a = g[0], g[1], g[2]
    for i in range(steps.shape[0]):
        c, s = math.cos(a), math.sin(a)
        sx, sy = steps[i, 0], steps[i, 1]
        x, y, a = x + c * sx - s * sy, y + s * sx + c * sy, a + steps[i, 2]
        out[i, 0], out[i, 1], out[i, 2] = x, y, a
    return out


@njit(cache=True)
def exp_step(g: np.ndarray, v: np.ndarray) -> Any:
    """Pose g exp(v) for a pose g and an se(2) vector v (reconstruction.se2_compose(g, se2_exp(v)))."""
    th = v[2]
    if abs(th) < 1e-6:
        a, b = 1.0 - th**2 / 6.0, th / 2.0 - th**3 / 24.0
    else:
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th
    hx, hy = a * v[0] - b * v[1], b * v[0] + a * v[1]
    c, s = math.cos(g[2]), math.sin(g[2])
    out = np.empty(3)
    out[0], out[1], out[2] = g[0] + c * hx - s * hy, g[1] + s * hx + c * hy, g[2] + th
    return out
