"""One fixed round post in the world touching a body of width, and the closed-cycle objective
(issue 13). Model, integration and rules: docs/gait_design.md.

The body is the chain of links as capsules (half width w/2) and the post a disc of radius R;
the post stays where it is in the world. The material contact point is the foot of the post
on the body's midline: it slides along a link, rolls over a joint or a tip (the capsule's
round end) and can pass to the next link; a post wedged on the inner side of a bend touches
two links at once. The contact is frictionless and unilateral: the post pushes (force >= 0)
and the body may leave it, decided by the force balance with the contact, not by a rule.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from oal_description.arena import load_arena
from oal_description.chain import closest_on_segments, link_poses, link_segments
from oal_description.modes import joint_angles
from oal_description.robot import load_robot
from oal_gait.mechanics.balance import BalanceError, GroundTerms, force_scales, solve_body_velocity
from oal_gait.mechanics.connection import Model
from oal_gait.mechanics.reconstruction import (
    TWO_PI,
    GaitPath,
    gauss_nodes,
    magnus_steps,
    se2_compose,
    se2_exp,
)
from oal_gait.mechanics.rft import CoulombFriction
from oal_gait.obstacles.post_model import check_side, contact_frame

#: The turning rule of the closed-cycle objective (rad per cycle).
MAX_TURN_RAD = 0.1

#: Normalised residual of the constrained force balance (forces / (body length x friction)).
BALANCE_TOL = 1e-10
_NEWTON_ITER = 40
#: Residual accepted where the line search finds no descent left (the objective's rounding floor).
STALL_TOL = 1e-8
#: Feet within this clearance (m) of the post take part in a contact step's constraint.
NEAR_M = 0.01


class CycleError(ValueError):
    """The closed-cycle objective cannot be evaluated (the message says why)."""


@dataclass(frozen=True)
class ClosedCycle:
    """One closed cycle with a post met at ``contact_phase`` (see module doc)."""

    forward_bl: float
    lateral_bl: float
    turn_rad: float
    contact_phase: float
    contact_fraction: float  # all contact steps of the cycle (the body can meet the post again)
    end: str  # why the first contact ended: "released", "head tip", "tail tip" or "cycle end"
    i0: int
    side: str
    t: np.ndarray  # (n + 1,) gait phases (rad) of the step ends, from the contact start
    centroid: np.ndarray  # (n + 1, 3) world poses of the com-mean frame (identity at start)
    s: np.ndarray  # (m + 1,) arc length (m, from the head tip) of the foot through the first contact
    reaction: np.ndarray  # (m,) post force (>= 0, ground-force units) at the midpoints of its steps
    post: np.ndarray  # (2,) world position of the post's centre
    gap: np.ndarray  # (n + 1,) clearance (m) between post and body at the step ends
    in_contact: np.ndarray  # (n,) steps with a post force
    joint_steps: int = 0  # contact steps with the foot at a joint (rolling over it) or wedged on two links

    @property
    def admissible(self) -> bool:
        return abs(self.turn_rad) <= MAX_TURN_RAD

    def as_dict(self) -> dict[str, float | str | int]:
        return {"forward_bl": self.forward_bl, "lateral_bl": self.lateral_bl, "turn_rad": self.turn_rad,
                "contact_phase": self.contact_phase, "contact_fraction": self.contact_fraction,
                "contact_end": self.end, "i0": self.i0, "side": self.side,
                "admissible": self.admissible, "max_turn_rad": MAX_TURN_RAD}


def robot_post_offset() -> float:
    """Post radius (config/arenas/single_post.yaml) + half the body width (config/robot.yaml), m:
    how far the centre of the project's post is from the robot's midline in contact."""
    robot = load_robot()
    return float(load_arena("single_post", robot).post_radius_m + 0.5 * robot.width_m)


def link_starts(model: Model) -> np.ndarray:
    """Arc length (m) from the head tip to the head end of every link, and the body length."""
    return np.concatenate([[0.0], np.cumsum(model.chain.link_lengths)])


def locate(model: Model, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Link index (0-based) and offset d from its midpoint toward the head of arc lengths s."""
    starts = link_starts(model)
    lengths = model.chain.link_lengths
    k = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, lengths.size - 1)
    return k, 0.5 * lengths[k] - (s - starts[k])


def check_phase(contact_phase: float) -> float:
    p = float(contact_phase)
    if not (math.isfinite(p) and 0.0 <= p < 1.0):
        raise CycleError(f"contact phase must be a fraction of the cycle in [0, 1), got {contact_phase!r}")
    return p


@dataclass(frozen=True)
class _Shapes:
    """Joint angles, rates and link geometry (com-mean frame) at a set of gait phases."""

    r: np.ndarray  # (N, J)
    rd: np.ndarray  # (N, J) per unit phase
    head: np.ndarray  # (N, L, 2)
    tail: np.ndarray  # (N, L, 2)
    angle: np.ndarray  # (N, L) link angles (x axis toward the head)

    @staticmethod
    def at(model: Model, path: GaitPath, t: np.ndarray) -> _Shapes:
        r = joint_angles(model.basis, np.asarray(path.position(t)))
        rd = np.asarray(path.velocity(t)) @ model.basis.T
        head, tail = link_segments(model.chain, r, "com-mean")
        return _Shapes(r, rd, head, tail, link_poses(model.chain, r, "com-mean").angle)


@dataclass(frozen=True)
class _Feet:
    """The post against every link at one state (index = 0-based link): feet, clearances, normals."""

    gap: np.ndarray  # (L,) clearance of the post to link k's capsule (m); inf: its foot is a joint owned
    d: np.ndarray  # (L,) foot offset from the link midpoint toward the head (m)
    s: np.ndarray  # (L,) foot arc length from the head tip (m)
    normal: np.ndarray  # (L, 2) unit normal post -> body, in the link's (tangent, normal) axes
    vertex: np.ndarray  # (L,) the foot is an end of its link (a joint or a tip)


def _feet(shapes: _Shapes, i: int, g: np.ndarray, post: np.ndarray, rho: float, sign: float,
          starts: np.ndarray, lengths: np.ndarray) -> _Feet:
    """The post's foot on every link at shape i with the com-mean frame at world pose g.

    A joint is one point of two links: it is the head end of the tail-side link, and the
    head-side link whose foot is that joint gets an infinite clearance (not a second contact)."""
    c, s = math.cos(float(g[2])), math.sin(float(g[2]))
    rel = post - g[:2]
    p = np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]])  # post in the body frame
    head, tail = shapes.head[i], shapes.tail[i]
    t, q = closest_on_segments(p[None, :], head, tail)
    t, q = t[:, 0], q[:, 0, :]
    v = q - p[None, :]
    dist = np.hypot(v[:, 0], v[:, 1])
    ang = shapes.angle[i]
    ca, sa = np.cos(ang), np.sin(ang)
    # a post centre on the midline itself: the normal of the post's side (does not happen for rho > 0)
    nb = np.where(dist[:, None] > 1e-12, v / np.maximum(dist, 1e-300)[:, None],
                  -sign * np.stack([-sa, ca], axis=-1))
    nl = np.stack([ca * nb[:, 0] + sa * nb[:, 1], -sa * nb[:, 0] + ca * nb[:, 1]], axis=-1)
    owned = np.ones(t.size, dtype=bool)
    owned[:-1] = t[:-1] < 1.0 - 1e-12
    return _Feet(
        gap=np.where(owned, dist - rho, np.inf),
        d=(0.5 - t) * lengths,
        s=starts[:-1] + t * lengths,
        normal=nl,
        vertex=(t <= 1e-12) | (t >= 1.0 - 1e-12),
    )


def _rows(terms: GroundTerms, feet: _Feet, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normal velocity of the feet idx: u = J xi + b (J (k, 3), b (k,), per unit phase)."""
    lk = terms.links
    k, d = idx, feet.d[idx]
    gt = np.stack([lk.c[k], lk.s[k], lk.alpha[k]], axis=-1)
    gn = np.stack([-lk.s[k], lk.c[k], lk.beta[k] + d], axis=-1)
    nt, nn = feet.normal[idx, 0], feet.normal[idx, 1]
    j = nt[:, None] * gt + nn[:, None] * gn
    b = nt * lk.a[k] + nn * (lk.b[k] + d * lk.omega[k])
    return j, b


def _kkt_newton(terms: GroundTerms, j: np.ndarray, c: np.ndarray, xi: np.ndarray, scale: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, bool]:
    """Solve W(xi) + J^T lam = 0, J xi + c = 0; returns xi, lam, converged.

    Isotropic dry ground: the constrained minimiser of the dissipation (:func:`_min_dissipation`).
    Otherwise a damped Newton on the residual; where it stalls on the friction's kinks (an element
    near rest, regularised over eps) it restarts from the constrained viscous solution, then on a
    continuation eps x 100, x 10, x 1, each from the last."""
    g = terms.ground
    if isinstance(g, CoulombFriction) and g.mu_t == g.mu_n:
        return _min_dissipation(terms, j, c, xi, scale)
    xi1, lam, ok = _kkt_newton_once(terms, j, c, xi, scale)
    if ok or not isinstance(terms.ground, CoulombFriction):
        return xi1, lam, ok
    try:
        x = terms.viscous_guess(j, c)
    except np.linalg.LinAlgError:
        x = terms.viscous_guess()
    xi1, lam, ok = _kkt_newton_once(terms, j, c, x, scale)
    if ok:
        return xi1, lam, ok
    eps = terms.ground.eps
    staged = copy.copy(terms)
    for factor in (100.0, 10.0, 1.0):
        staged.ground = dataclasses.replace(terms.ground, eps=eps * factor)
        x, lam, ok = _kkt_newton_once(staged, j, c, x, scale)
    return x, lam, ok


def _min_dissipation(terms: GroundTerms, j: np.ndarray, c: np.ndarray, xi: np.ndarray, scale: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, bool]:
    """Isotropic ground: W = -grad R with R = sum mu l_e sqrt(|v_e|^2 + eps^2), so the balance on
    J xi + c = 0 is the minimiser of the convex R there: Newton in the constraint's null space
    with an Armijo line search on R (always descends), then lam from J^T lam = -W."""
    k = j.shape[0]
    g = terms.ground
    assert isinstance(g, CoulombFriction)
    wl = g.mu_t * terms.length
    eps2 = g.eps * g.eps

    def dissipation(x: np.ndarray) -> float:
        v = terms.g @ x + terms.h
        return float(wl @ np.sqrt(np.einsum("ek,ek->e", v, v) + eps2))

    if k:
        u, sv, vt = np.linalg.svd(j)
        if sv[-1] <= 1e-12 * max(sv[0], 1e-300):
            return xi, np.zeros(k), False
        null = vt[k:].T  # (3, 3 - k)
        xi = xi - j.T @ np.linalg.solve(j @ j.T, j @ xi + c)
    else:
        null = np.eye(3)
    r = dissipation(xi)
    stalls = 0
    lam, res = np.zeros(k), np.full(3, np.inf)
    for _ in range(_NEWTON_ITER):
        w, dw = terms.wrench(xi)
        grad = -null.T @ w
        lam = np.linalg.lstsq(j.T, -w, rcond=None)[0] if k else np.zeros(0)
        res = w + j.T @ lam
        if float(np.max(np.abs(res / scale))) <= BALANCE_TOL:
            return xi, lam, True
        if null.shape[1] == 0:
            return xi, lam, False
        hess = -null.T @ dw @ null
        try:
            dz = -np.linalg.solve(hess, grad)
        except np.linalg.LinAlgError:
            return xi, lam, False
        slope = float(grad @ dz)
        if -slope <= 1e-12 * r:  # decrement near R's rounding level: full Newton steps, R cannot judge them
            stalls += 1
            if stalls > 6:
                break
            xi = xi + null @ dz
            r = dissipation(xi)
            continue
        if slope >= 0.0:  # not a descent direction (rounding): steepest descent
            dz, slope = -grad, -float(grad @ grad)
        a = 1.0
        while True:
            xn = xi + a * (null @ dz)
            rn = dissipation(xn)
            if rn <= r + 1e-4 * a * slope or a < 1e-10:
                break
            a *= 0.5
        if a < 1e-10 and rn > r:  # no descent left at rounding level
            break
        xi, r = xn, rn
    return xi, lam, float(np.max(np.abs(res / scale))) <= STALL_TOL


def _kkt_newton_once(terms: GroundTerms, j: np.ndarray, c: np.ndarray, xi: np.ndarray, scale: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, bool]:
    k = j.shape[0]
    vs = float(scale[0] / scale[2])  # a velocity scale (m per unit phase) for the constraint rows
    norm = np.concatenate([scale, np.full(k, vs)])
    lam = np.zeros(k)

    def resid(x: np.ndarray, la: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w, dw = terms.wrench(x)
        return np.concatenate([w + j.T @ la, j @ x + c]), dw

    r, dw = resid(xi, lam)
    for _ in range(_NEWTON_ITER):
        if float(np.max(np.abs(r / norm))) <= BALANCE_TOL:
            return xi, lam, True
        kk = np.zeros((3 + k, 3 + k))
        kk[:3, :3], kk[:3, 3:], kk[3:, :3] = dw, j.T, j
        try:
            step = np.linalg.solve(kk, -r)
        except np.linalg.LinAlgError:
            return xi, lam, False
        a, base = 1.0, float(np.linalg.norm(r / norm))
        while True:
            xn, ln = xi + a * step[:3], lam + a * step[3:]
            rn, dwn = resid(xn, ln)
            if float(np.linalg.norm(rn / norm)) < (1.0 - 1e-4 * a) * base or a < 1e-6:
                break
            a *= 0.5
        xi, lam, r, dw = xn, ln, rn, dwn
    return xi, lam, False


def _contact_velocity(terms: GroundTerms, feet: _Feet, gap_rate: np.ndarray, xi0: np.ndarray,
                      prev: tuple[int, ...], scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body velocity and post forces (K,) of the balance with the unilateral post constraints
    J xi + b + gap_rate >= 0, lam >= 0, complementary: the unique KKT point of the convex
    (regularised) dissipation with the post, found over the active sets."""
    cand = np.nonzero(gap_rate < np.inf)[0]
    j, b = _rows(terms, feet, cand)
    c = b + gap_rate[cand]
    n = cand.size
    vs = float(scale[0] / scale[2])
    tried: list[tuple[int, ...]] = []
    order: list[tuple[int, ...]] = [tuple(i for i in range(n) if cand[i] in prev)] if prev else []
    for size in range(n + 1):
        order.extend(itertools.combinations(range(n), size))
    least = math.inf  # the smallest violation of an active set whose balance converged
    for act in order:
        if act in tried:
            continue
        tried.append(act)
        sel = np.array(act, dtype=int)
        xi, lam, ok = _kkt_newton(terms, j[sel], c[sel], xi0.copy(), scale)
        if not ok:
            continue
        viol = max(0.0, float(-(j @ xi + c).min()) / vs if n else 0.0,
                   float(-lam.min()) / scale[0] if lam.size else 0.0)
        force = np.zeros(feet.gap.size)
        force[cand[sel]] = np.maximum(lam, 0.0)
        if viol <= 1e-9:
            return xi, force
        least = min(least, viol)
    worst = "no active set's balance converged" if least == math.inf else f"least violation {least:.2e}"
    raise CycleError(f"the post contact has no consistent force balance ({n} contacts, {worst}): "
                     "the body is jammed against the post")


#: Steps whose ground terms are built together when a contact step needs them.
TERMS_BLOCK = 16


def _build_terms(model: Model, mids: _Shapes, k: int, terms_mid: dict[int, GroundTerms]) -> None:
    """Ground terms of the midpoint shapes of steps k .. k + TERMS_BLOCK in one batch."""
    b = min(k + TERMS_BLOCK, mids.r.shape[0])
    for i, terms in enumerate(GroundTerms.many(model.chain, model.ground, mids.r[k:b], mids.rd[k:b])):
        terms_mid[k + i] = terms


def _gap_rate(gap: np.ndarray, tau: float) -> np.ndarray:
    """Constraint offsets gap / tau for the feet near the post (the end-of-stage clearance >= 0);
    feet farther than :data:`NEAR_M` cannot reach the post within a stage and are left out."""
    return np.where(gap < NEAR_M, gap / tau, np.inf)


def _end_of(s: float, body: float) -> str:
    """How a contact that released with its foot at arc length s ended."""
    if s <= 1e-9:
        return "head tip"
    if s >= body - 1e-9:
        return "tail tip"
    return "released"


def closed_cycle(
    model: Model,
    path: GaitPath,
    i0: int,
    side: str,
    contact_phase: float = 0.0,
    n_steps: int = 200,
    joint_limit: float | np.ndarray | None = None,
    offset: float | None = None,
) -> ClosedCycle:
    """The closed cycle of ``path`` with a post touching link i0's midpoint at ``contact_phase``.

    ``offset`` (m): distance from the midline to the post's centre in contact, the post radius
    plus half the body width (default: the project's post and robot, :func:`robot_post_offset`).

    ``joint_limit`` (rad, scalar or per joint): the path must stay within it (checked at the
    integration nodes); a path that leaves it is an error.

    Steps that do not reach the post are the free motion (4th-order Magnus on the direct
    balance at the Gauss nodes); a step that would press into the post is integrated by the
    midpoint rule on the balance with the post's unilateral constraint (docs/gait_design.md).
    """
    sign = check_side(side)
    contact_frame(model, i0)
    phase = check_phase(contact_phase)
    rho = robot_post_offset() if offset is None else float(offset)
    if not (math.isfinite(rho) and rho > 0.0):
        raise CycleError(
            f"post offset (post radius + half body width) must be finite and > 0 m, got {offset!r}"
        )
    if not isinstance(n_steps, int) or n_steps < 8:
        raise CycleError(f"n_steps must be an integer >= 8, got {n_steps!r}")
    nodes, h = gauss_nodes(n_steps)
    t0 = TWO_PI * phase
    t_end = t0 + h * np.arange(n_steps + 1)
    w_nodes = np.asarray(path.position(t0 + nodes))
    wd_nodes = np.asarray(path.velocity(t0 + nodes))
    if not (np.all(np.isfinite(w_nodes)) and np.all(np.isfinite(wd_nodes))):
        raise CycleError("the gait path is not finite at every phase")
    ends = _Shapes.at(model, path, t_end)
    mids = _Shapes.at(model, path, t_end[:-1] + 0.5 * h)
    if joint_limit is not None:
        r_all = np.concatenate([joint_angles(model.basis, w_nodes.reshape(-1, 2)), ends.r])
        peak = np.abs(r_all).max(axis=0)
        lim = np.broadcast_to(np.asarray(joint_limit, dtype=float), peak.shape)
        bad = np.nonzero(peak > lim + 1e-9)[0]
        if bad.size:
            jj = int(bad[0])
            raise CycleError(
                f"the gait path leaves the joint limits: joint {jj + 1} reaches {peak[jj]:.4f} rad, "
                f"limit {lim[jj]:.4f} rad"
            )
    chain, ground = model.chain, model.ground
    terms_mid: dict[int, GroundTerms] = {}
    try:
        r_nodes = joint_angles(model.basis, w_nodes)
        free = solve_body_velocity(chain, ground, r_nodes, wd_nodes @ model.basis.T, "com-mean").xi
    except BalanceError as e:
        raise CycleError(f"the force balance failed on free ground: {e}") from None
    free_steps = magnus_steps(free, h)
    body = float(chain.body_length)
    starts, lengths = link_starts(model), chain.link_lengths
    scale = force_scales(chain, ground)

    # the post touches link i0's midpoint on its side in the starting shape, frame at the origin
    k0 = i0 - 1
    a0 = float(ends.angle[0, k0])
    mid0 = 0.5 * (ends.head[0, k0] + ends.tail[0, k0])
    post = mid0 + sign * rho * np.array([-math.sin(a0), math.cos(a0)])
    start_feet = _feet(ends, 0, np.zeros(3), post, rho, sign, starts, lengths)
    if np.any(start_feet.gap < -1e-9):
        k = int(np.argmin(start_feet.gap)) + 1
        raise CycleError(f"a post touching link {i0} on the {side} at phase {phase:g} would be "
                         f"{-1000 * start_feet.gap.min():.1f} mm inside link {k}")

    cen = np.zeros((n_steps + 1, 3))
    gap = np.full(n_steps + 1, float(start_feet.gap.min()))
    in_contact = np.zeros(n_steps, dtype=bool)
    s_first = [float(start_feet.s[k0])]
    react: list[float] = []
    first_open, end, joint_steps = True, "cycle end", 0
    prev: tuple[int, ...] = ()
    last_xi = free[0, 0]
    for k in range(n_steps):
        g = cen[k]
        g_free = se2_compose(g, free_steps[k])
        feet_end = _feet(ends, k + 1, g_free, post, rho, sign, starts, lengths)
        pressed = False
        if feet_end.gap.min() >= 0.0:  # the free motion does not reach the post: it is the motion
            cen[k + 1], gap[k + 1], prev, last_xi = g_free, float(feet_end.gap.min()), (), free[k, 1]
        else:  # the midpoint rule on the balance with the post's unilateral constraint
            feet1 = _feet(ends, k, g, post, rho, sign, starts, lengths)
            if k not in terms_mid:  # the contact steps' terms, built for the next block of steps at once
                _build_terms(model, mids, k, terms_mid)
            # the midpoint state predicted with the last velocity (O(h^2), as the midpoint rule needs);
            # the step's end clearance is the start's plus h times the normal velocity at the midpoint
            g_mid = se2_compose(g, se2_exp(0.5 * h * last_xi))
            feet2 = _feet(mids, k, g_mid, post, rho, sign, starts, lengths)
            xi2, f2 = _contact_velocity(terms_mid[k], feet2, _gap_rate(feet1.gap, h), last_xi, prev, scale)
            cen[k + 1] = se2_compose(g, se2_exp(h * xi2))
            gap[k + 1] = float(_feet(ends, k + 1, cen[k + 1], post, rho, sign, starts, lengths).gap.min())
            prev, last_xi = tuple(int(i) for i in np.nonzero(f2 > 0)[0]), xi2
            pressed = bool(f2.max(initial=0.0) > 0.0)
            if pressed:
                main = int(np.argmax(f2))
                if np.count_nonzero(f2 > 0) > 1 or (feet2.vertex[main] and 0.0 < feet2.s[main] < body):
                    joint_steps += 1
                if first_open:
                    s_first.append(float(feet2.s[main]))
                    react.append(float(f2.sum()))
        in_contact[k] = pressed
        if first_open and not pressed:
            first_open = False
            end = _end_of(s_first[-1], body) if react else "released"
    g_last = cen[-1]
    return ClosedCycle(
        forward_bl=float(g_last[0] / body),
        lateral_bl=float(g_last[1] / body),
        turn_rad=float(g_last[2]),
        contact_phase=phase,
        contact_fraction=float(in_contact.sum()) / n_steps,
        end=end,
        i0=int(i0),
        side=side,
        t=t_end,
        centroid=cen,
        s=np.asarray(s_first),
        reaction=np.asarray(react, dtype=float),
        post=post,
        gap=gap,
        in_contact=in_contact,
        joint_steps=joint_steps,
    )


def lattice_cycle(
    model: Model,
    i0: int,
    side: str,
    path: np.ndarray,
    n_steps: int = 400,
    joint_limit: float | np.ndarray | None = None,
    offset: float | None = None,
) -> tuple[ClosedCycle, float]:
    """The closed cycle of a lattice path (vertices (L, 2), start first) closed by the straight
    return stroke at constant shape speed, the post met at the path's start (phase 0).
    Returns the cycle and the fraction of the cycle the open path takes (the paper's
    assumed contact phase)."""
    p = np.asarray(path, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2:
        raise CycleError(f"lattice path must be (L >= 2, 2) shapes, got shape {p.shape}")
    loop = GaitPath.polygon(p)
    open_len = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    total = open_len + float(np.linalg.norm(p[-1] - p[0]))
    return (
        closed_cycle(model, loop, i0, side, 0.0, n_steps=n_steps, joint_limit=joint_limit, offset=offset),
        open_len / total,
    )
