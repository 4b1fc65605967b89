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
from oal_description.chain import link_poses, link_segments
from oal_description.modes import joint_angles
from oal_description.robot import load_robot
from oal_gait.mechanics.balance import BalanceError, GroundTerms, force_scales, solve_body_velocity
from oal_gait.mechanics.connection import Model
from oal_gait.mechanics.reconstruction import (
    TWO_PI,
    GaitPath,
    gauss_nodes,
    magnus_steps,
)
from oal_gait.mechanics.rft import CoulombFriction
from oal_gait.obstacles import contact_kernels as kernels
from oal_gait.obstacles.contact_kernels import BALANCE_TOL
from oal_gait.obstacles.contact_kernels import NEWTON_ITER as _NEWTON_ITER
from oal_gait.obstacles.post_model import check_side, contact_frame

#: The turning rule of the closed-cycle objective (rad per cycle).
MAX_TURN_RAD = 0.1

# the balance tolerances (BALANCE_TOL, STALL_TOL) and Newton iterations: one place, the kernels'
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

    def take(self, idx: np.ndarray) -> _Shapes:
        return _Shapes(self.r[idx], self.rd[idx], self.head[idx], self.tail[idx], self.angle[idx])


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
    head-side link whose foot is that joint gets an infinite clearance (not a second contact).
    Compiled: :func:`oal_gait.obstacles.contact_kernels.feet`."""
    gap, d, s, normal, vertex = kernels.feet(shapes.head[i], shapes.tail[i], shapes.angle[i],
                                             np.asarray(g, dtype=float), post, rho, sign, starts, lengths)
    return _Feet(gap=gap, d=d, s=s, normal=normal, vertex=vertex)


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
    with an Armijo line search on R (always descends), then lam from J^T lam = -W.
    Compiled: :func:`oal_gait.obstacles.contact_kernels.min_dissipation`."""
    g = terms.ground
    assert isinstance(g, CoulombFriction)
    x, lam, ok = kernels.min_dissipation(terms.gt, terms.gn, terms.h, terms.length, g.mu_t, g.eps,
                                         np.ascontiguousarray(j, dtype=float),
                                         np.ascontiguousarray(c, dtype=float),
                                         np.asarray(xi, dtype=float), scale)
    return x, lam, bool(ok)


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


@dataclass(frozen=True)
class FreeMotion:
    """What a closed cycle needs before the post: the shapes at the step ends and midpoints and the
    free-ground motion (direct balance at the Gauss nodes, Magnus steps) of one path from one start
    phase. It does not depend on the post, so the robust placements share one (docs/gait_design.md)."""

    phase: float
    n_steps: int
    t: np.ndarray  # (n + 1,) gait phases (rad) of the step ends
    ends: _Shapes  # at the step ends (n + 1)
    mids: _Shapes  # at the step midpoints (n)
    r_nodes: np.ndarray  # (n, 2, J) joint angles at the Gauss nodes (the joint-limit check)
    xi: np.ndarray  # (n, 2, 3) free body velocities (com-mean) at the Gauss nodes, per unit phase
    steps: np.ndarray  # (n, 3) free Magnus steps (relative poses)

    def shifted(self, m: int) -> FreeMotion:
        """The same path started m steps later (a start phase on this one's step grid): its
        arrays rolled, nothing solved again."""
        n = self.n_steps
        e, i = np.arange(m, m + n + 1) % n, np.arange(m, m + n) % n
        h = TWO_PI / n
        phase = (self.phase + m / n) % 1.0
        return FreeMotion(phase, n, TWO_PI * phase + h * np.arange(n + 1), self.ends.take(e),
                          self.mids.take(i), self.r_nodes[i], self.xi[i], self.steps[i])


def free_motion(model: Model, path: GaitPath, contact_phase: float = 0.0, n_steps: int = 200) -> FreeMotion:
    """The post-independent part of :func:`closed_cycle` for ``path`` from ``contact_phase``."""
    phase = check_phase(contact_phase)
    if not isinstance(n_steps, int) or isinstance(n_steps, bool) or n_steps < 8:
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
    r_nodes = joint_angles(model.basis, w_nodes)
    try:
        rd_nodes = wd_nodes @ model.basis.T
        free = solve_body_velocity(model.chain, model.ground, r_nodes, rd_nodes, "com-mean").xi
    except BalanceError as e:
        raise CycleError(f"the force balance failed on free ground: {e}") from None
    return FreeMotion(phase, n_steps, t_end, ends, mids, r_nodes, free, magnus_steps(free, h))


def free_motions_on_grid(model: Model, path: GaitPath, phases: int, n_steps: int) -> list[FreeMotion]:
    """:func:`free_motion` at the start phases k / phases, k = 0 .. phases - 1, from one free-ground
    solve (``n_steps`` a multiple of ``phases``: every start is on the step grid)."""
    if not isinstance(phases, int) or phases < 1 or n_steps % phases:
        raise CycleError(f"n_steps ({n_steps}) must be a multiple of the number of phases ({phases})")
    base = free_motion(model, path, 0.0, n_steps)
    return [base.shifted(k * (n_steps // phases)) for k in range(phases)]


#: Largest run of free steps whose clearances are checked in one batch (runs double from 1 after
#: a contact step up to this).
FREE_BATCH = 64


def closed_cycle(
    model: Model,
    path: GaitPath,
    i0: int,
    side: str,
    contact_phase: float = 0.0,
    n_steps: int = 200,
    joint_limit: float | np.ndarray | None = None,
    offset: float | None = None,
    free: FreeMotion | None = None,
) -> ClosedCycle:
    """The closed cycle of ``path`` with a post touching link i0's midpoint at ``contact_phase``.

    ``offset`` (m): distance from the midline to the post's centre in contact, the post radius
    plus half the body width (default: the project's post and robot, :func:`robot_post_offset`).

    ``joint_limit`` (rad, scalar or per joint): the path must stay within it (checked at the
    integration nodes); a path that leaves it is an error.

    ``free``: this path's :func:`free_motion` from ``contact_phase`` with ``n_steps``, if already
    computed (the robust placements of one candidate share it).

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
    if free is None:
        free = free_motion(model, path, phase, n_steps)
    elif free.n_steps != n_steps or abs(free.phase - phase) > 1e-12:
        raise CycleError(f"the free motion given is for phase {free.phase:g} with {free.n_steps} steps, "
                         f"not phase {phase:g} with {n_steps}")
    h = TWO_PI / n_steps
    ends, mids, t_end = free.ends, free.mids, free.t
    if joint_limit is not None:
        r_all = np.concatenate([free.r_nodes.reshape(-1, free.r_nodes.shape[-1]), ends.r])
        peak = np.abs(r_all).max(axis=0)
        lim = np.broadcast_to(np.asarray(joint_limit, dtype=float), peak.shape)
        bad = np.nonzero(peak > lim + 1e-9)[0]
        if bad.size:
            jj = int(bad[0])
            raise CycleError(
                f"the gait path leaves the joint limits: joint {jj + 1} reaches {peak[jj]:.4f} rad, "
                f"limit {lim[jj]:.4f} rad"
            )
    chain = model.chain
    terms_mid: dict[int, GroundTerms] = {}
    free_xi, free_steps = free.xi, free.steps
    body = float(chain.body_length)
    starts, lengths = link_starts(model), chain.link_lengths
    scale = force_scales(chain, model.ground)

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
    last_xi = free_xi[0, 0]
    k, run = 0, 1
    while k < n_steps:
        # the free motion where it does not reach the post is the motion: a run of steps checked at once
        b = min(run, n_steps - k)
        poses = kernels.compose_steps(cen[k], free_steps[k : k + b])
        gaps = kernels.free_gaps(ends.head, ends.tail, k + 1, poses, post, rho)
        hit = np.nonzero(gaps < 0.0)[0]
        ok = b if hit.size == 0 else int(hit[0])
        if ok:
            cen[k + 1 : k + 1 + ok], gap[k + 1 : k + 1 + ok] = poses[:ok], gaps[:ok]
            prev, last_xi = (), free_xi[k + ok - 1, 1]
            if first_open:
                first_open = False
                end = _end_of(s_first[-1], body) if react else "released"
            k += ok
            run = min(2 * run, FREE_BATCH) if ok == b else 1
            if ok == b:
                continue
        # step k would press into the post: the midpoint rule on the balance with its unilateral constraint
        g = cen[k]
        feet1 = _feet(ends, k, g, post, rho, sign, starts, lengths)
        if k not in terms_mid:  # the contact steps' terms, built for the next block of steps at once
            _build_terms(model, mids, k, terms_mid)
        # the midpoint state predicted with the last velocity (O(h^2), as the midpoint rule needs);
        # the step's end clearance is the start's plus h times the normal velocity at the midpoint
        g_mid = kernels.exp_step(g, 0.5 * h * last_xi)
        feet2 = _feet(mids, k, g_mid, post, rho, sign, starts, lengths)
        xi2, f2 = _contact_velocity(terms_mid[k], feet2, _gap_rate(feet1.gap, h), last_xi, prev, scale)
        cen[k + 1] = kernels.exp_step(g, h * xi2)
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
        k, run = k + 1, 1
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
