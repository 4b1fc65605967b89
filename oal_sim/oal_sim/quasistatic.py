"""One quasi-static step of the servo-driven chain on the ground among posts: a convex program.

The body (pose g, actual yaw joint angles q) has no inertia. Over a step dt its body
velocity xi (3) and joint rates qd (J) minimise the incremental potential

    P(xi, qd) = R(v) + [U(e) + C(gap)] / dt,        v_e = G_e xi + H_e qd  (element e),

the time-discrete form of a rate-independent (dry friction) or viscous system:

- R, the ground's dissipation. Dry friction: R = sum_e |C_e v_e| with C_e = w_e l_e
  diag(mu_t, mu_n) (w_e the weight per length, N/m): for isotropic ground this is exactly the
  dissipated power sum mu N_e |v_e| and its minimiser is Coulomb's law (force mu N_e against
  the element's velocity; an element at rest takes any force inside the friction disc). For
  mu_t != mu_n it is the associated (maximum-dissipation) law of the friction ellipse with
  semi-axes mu_t, mu_n: it differs from the resistive-force law f = -D v/|v| of rft.py in
  the direction of the force for oblique motion (same ellipse, different flow rule).
  Viscous: R = 1/2 sum_e v_e^T D_e v_e (Rayleigh), force -D_e v_e.
- U, the servos' stored energy, sum_j U_j(e_j) of the end-of-step error e_j = q_sp,j - q_j -
  dt qd_j from the set point: zero within the compliance margin m, rising as k/2 (|e|-m)^2
  over the slope s (k = tau_max / s), then tau_max (|e| - m - s/2): its derivative, the
  torque, is 0 in the margin, rises linearly over the slope and saturates at the torque limit
  tau_max. Written as the split e = a + tau/k + p, |a| <= m, energy tau^2 / 2k + tau_max |p|,
  so a joint needing more than its limit yields (p != 0) with |tau| = tau_max. With slope 0
  the servo is rigid-plastic (holds exactly below the limit). "Stiff" servos prescribe
  qd (the shape is the command) and the torque is whatever it takes.
- C, the contacts' energy: each frictionless post/wall contact is a stiff spring of
  compliance c (m/N) on the linearised end-of-step gap gap + dt (Gc xi + Hc qd): energy
  c f^2 / 2 with f >= 0 and c f >= -(gap + dt (...)), f the normal force (N). c = 0 gives
  rigid contacts (no penetration; possibly infeasible when the body is jammed).
- Hard joint stops: |q + dt qd| <= limit.

The program is a convex second-order cone program (quadratic cost terms only from the
springs and viscous drag), solved by Clarabel (interior point): one solution, no
regularisation of the Coulomb kink, no active-set search. Rate independence is exact for dry
ground: scaling dt and the command increment together leaves the program unchanged.

Outputs in SI: element forces (N, element axes), contact forces (N), joint torques (N m,
positive = driving the joint angle positive, i.e. CCW on the tail-side link), all from the
KKT multipliers (forces) and the spring split (torques).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import clarabel
import numpy as np
from scipy import sparse


class StepSolveError(RuntimeError):
    """The step's convex program was not solved (status in the message)."""


@dataclass(frozen=True, eq=False)
class ServoLaw:
    """Per-joint servo law: torque limit (N m), compliance margin and slope (rad), punch (N m).

    ``margin_rad`` / ``slope_rad`` act where the servo drives the joint angle positive (set
    point above the angle, error e > 0); ``margin_neg_rad`` / ``slope_neg_rad`` (default: the
    same) where it drives it negative. Beyond the margin the torque jumps to ``punch_nm``
    (default 0) and rises linearly over the slope to the limit (docs/compliance.md).
    ``slope_rad`` 0 means rigid-plastic (no elastic range). ``stiff`` servos prescribe the
    joint rates exactly (unbounded torque): the geometric engine's assumption.
    """

    tau_limit_nm: np.ndarray
    margin_rad: np.ndarray
    slope_rad: np.ndarray
    stiff: bool = False
    margin_neg_rad: np.ndarray | None = None
    slope_neg_rad: np.ndarray | None = None
    punch_nm: np.ndarray | None = None

    @property
    def margins(self) -> tuple[np.ndarray, np.ndarray]:
        """(positive side, negative side) margins (rad)."""
        neg = self.margin_rad if self.margin_neg_rad is None else self.margin_neg_rad
        return np.broadcast_to(self.margin_rad, self.tau_limit_nm.shape), np.broadcast_to(
            neg, self.tau_limit_nm.shape
        )

    @property
    def slopes(self) -> tuple[np.ndarray, np.ndarray]:
        """(positive side, negative side) slopes (rad)."""
        neg = self.slope_rad if self.slope_neg_rad is None else self.slope_neg_rad
        return np.broadcast_to(self.slope_rad, self.tau_limit_nm.shape), np.broadcast_to(
            neg, self.tau_limit_nm.shape
        )

    @property
    def punch(self) -> np.ndarray:
        """The punch (N m), at most just below the limit (a punch above the limit acts as the limit)."""
        if self.punch_nm is None:
            return np.zeros(self.tau_limit_nm.shape)
        out: np.ndarray = np.minimum(
            np.broadcast_to(self.punch_nm, self.tau_limit_nm.shape), PUNCH_CAP * self.tau_limit_nm
        )
        return out

    @property
    def split(self) -> bool:
        """The law needs the two-sided program (asymmetric margins or slopes, or a punch)."""
        (mp, mn), (sp, sn) = self.margins, self.slopes
        return bool(np.any(mp != mn) or np.any(sp != sn) or np.any(self.punch > 0))

    def torque(self, e: np.ndarray) -> np.ndarray:
        """Static servo torque (N m) for set-point errors e (rad): dead zone, punch, rise, saturation."""
        e = np.asarray(e, dtype=float)
        (mp, mn), (sp, sn) = self.margins, self.slopes
        pos = e >= 0
        m, sl = np.where(pos, mp, mn), np.where(pos, sp, sn)
        over = np.maximum(np.abs(e) - m, 0.0)
        punch = self.punch
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(
                sl > 0, np.minimum(over / np.where(sl > 0, sl, 1.0), 1.0), (over > 0).astype(float)
            )
        mag = np.where(over > 0, punch + (self.tau_limit_nm - punch) * frac, 0.0)
        out: np.ndarray = np.sign(e) * mag
        return out


#: a punch is capped just below the torque limit, so the slope keeps a finite stiffness
PUNCH_CAP = 0.999


@dataclass(frozen=True, eq=False)
class StepProblem:
    """The data of one step (arrays in SI, body frame; E elements, J joints, m contacts)."""

    dt: float
    b_link: np.ndarray  # (L, 3, 3 + J) link (tangential, normal, angular) velocity per unit (xi, qd)
    offsets: np.ndarray  # (L, M) element offsets along the link from its midpoint (m)
    coef: np.ndarray  # (L, M, 2) dry: w l (mu_t, mu_n) in N; viscous: w l (c_t, c_n) in N s/m
    viscous: bool
    q: np.ndarray  # (J,) joint angles at the start of the step
    limit: np.ndarray  # (J,) hard stops |q| <= limit
    law: ServoLaw
    target: np.ndarray  # (J,) stiff: the joint rates; else the set point at the end of the step
    g_c: np.ndarray  # (m, 3) contact normal velocity per unit body velocity
    h_c: np.ndarray  # (m, J) contact normal velocity per unit joint rate
    gap: np.ndarray  # (m,) clearance at the start of the step (m)
    compliance: float  # m/N


@dataclass(frozen=True, eq=False)
class StepSolution:
    xi: np.ndarray  # (3,) body velocity
    qd: np.ndarray  # (J,) joint rates
    element_velocity: np.ndarray  # (L, M, 2) element velocity, element axes (m/s)
    element_force: np.ndarray  # (L, M, 2) ground force on each element, element axes (N)
    ground_power: float  # power of the ground forces at the solved velocities (W): -sum |C v| or -v^T D v
    contact_force: np.ndarray  # (m,) normal force of each contact (N), >= 0
    torque: np.ndarray  # (J,) servo torque (N m)
    yielding: np.ndarray  # (J,) bool: the servo is at its torque limit and gives way
    iterations: int


_SETTINGS_TOL = 1e-10
#: contact forces below this fraction of the body's total ground friction are released contacts
FORCE_TOL = 1e-8
#: a servo within this fraction of its torque limit is at the limit (yielding)
YIELD_TOL = 1e-4
#: soft contacts compressed by less than this (m) carry no force
DEPTH_TOL = 1e-7


def _settings() -> clarabel.DefaultSettings:
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = _SETTINGS_TOL
    s.tol_ktratio = 1e-8
    s.max_iter = 100
    s.presolve_enable = False  # (no infinite bounds to presolve; allows data updates of a kept solver)
    # iterative refinement of the KKT solves costs a third of the solve and changes trajectories by < 1e-7 BL
    # (benchmarks/bench_sim.py; the tests against the engine and cvxpy hold without it)
    s.iterative_refinement_enable = False
    return s


def element_velocity_matrix(p: StepProblem) -> np.ndarray:
    """(L, M, 2, 3 + J) element velocity (t, n) per unit (xi, qd): (a_t, a_n + d omega)."""
    bl, d = p.b_link, p.offsets
    out = np.empty(d.shape + (2, bl.shape[2]))
    out[:, :, 0, :] = bl[:, None, 0, :]
    out[:, :, 1, :] = bl[:, None, 1, :] + d[:, :, None] * bl[:, None, 2, :]
    return out


def _servo_kind(law: ServoLaw) -> tuple[bool, bool]:
    """(servo, elastic): the joints are servos (not stiff), with an elastic range (slopes > 0)."""
    servo = not law.stiff
    slopes = np.concatenate(law.slopes)
    elastic = servo and bool(np.all(slopes > 0))
    if servo and not elastic and np.any(slopes > 0):
        raise ValueError("servo slopes must be all > 0 (compliant) or all 0 (rigid-plastic)")
    return servo, elastic


def _layout(p: StepProblem, programs: Programs) -> tuple[object, ...]:
    """What fixes the program's sparsity: numbers of links, elements, joints, contacts; ground, servo kind."""
    law = p.law
    prev = next(iter(programs.values()), None)  # a law seen before is not checked again
    if prev is not None and prev.p0.law is law:
        (servo, elastic), split = prev.kind, prev.split
    else:
        servo, elastic = _servo_kind(law)
        split = elastic and law.split
    n_l, n_m = p.offsets.shape
    return (n_l, n_m, p.b_link.shape[2] - 3, p.gap.shape[0], not p.viscous, servo, elastic, p.compliance > 0,
            split)


#: kept step programs by layout (e.g. one dict per world): later steps only update a solver's data
Programs = dict[tuple[object, ...], "_Program"]


class _Coo:
    """COO blocks of a sparse matrix in a fixed order; ``mark`` names a block whose values change per step."""

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []
        self.size = 0
        self.slots: dict[str, slice] = {}

    def add(self, r: np.ndarray, c: np.ndarray, v: np.ndarray | float, mark: str | None = None) -> None:
        r, c = np.broadcast_arrays(np.asarray(r, np.int64), np.asarray(c, np.int64))
        self.rows.append(r.ravel())
        self.cols.append(c.ravel())
        self.vals.append(np.broadcast_to(np.asarray(v, float), r.shape).ravel().copy())
        if mark is not None:
            self.slots[mark] = slice(self.size, self.size + r.size)
        self.size += r.size

    def csc(self, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(values in COO order, CSC order of the COO entries, CSC row indices, CSC column pointers)."""
        r = np.concatenate(self.rows) if self.rows else np.zeros(0, np.int64)
        c = np.concatenate(self.cols) if self.cols else np.zeros(0, np.int64)
        v = np.concatenate(self.vals) if self.vals else np.zeros(0)
        order = np.lexsort((r, c))
        indptr = np.concatenate([[0], np.cumsum(np.bincount(c, minlength=shape[1]))]).astype(np.int64)
        return v, order, r[order], indptr


class _Program:
    """The step program of one layout: its sparse structure (built once) and where a step's data go.

    Constant terms (ground coefficients, element offsets, servo law, joint limits, compliance)
    are kept from the first problem and checked against each later one; a step fills only the
    terms that change (dt, the link velocity matrix, the contact rows, the right-hand side)."""

    def __init__(self, p: StepProblem, layout: tuple[object, ...]) -> None:
        n_l, n_m, nj, m, dry, servo, elastic, soft, split = layout
        assert isinstance(n_l, int) and isinstance(n_m, int) and isinstance(nj, int) and isinstance(m, int)
        self.p0 = p
        law = p.law
        self.kind = (bool(servo), bool(elastic))
        self.split = bool(split)
        self.ftol = FORCE_TOL * float(np.sum(p.coef[..., 0]))
        e_n = n_l * n_m
        nx = 3 + nj
        # variables: (xi, qd), link velocities y, cone epigraphs t, servo split a, tau, p, |p| <= u, forces f
        n_tau = (2 * nj if split else nj) if elastic else 0
        sizes = {"x": nx, "y": 3 * n_l if dry else 0, "t": e_n if dry else 0, "a": nj if servo else 0,
                 "tau": n_tau, "p": nj if servo else 0, "u": nj if servo else 0, "f": m if soft else 0}
        idx: dict[str, np.ndarray] = {}
        n = 0
        for key, size in sizes.items():
            idx[key] = np.arange(n, n + size)
            n += size
        self.n = n
        self.idx = idx
        i_x, i_y, i_t, i_a, i_tau, i_p, i_u, i_f = (idx[k] for k in sizes)
        i_qd = i_x[3:]
        if split:  # tau = (tau+, tau-) >= 0: the elastic torque beyond the punch on each side
            (sp, sn), punch = law.slopes, law.punch
            self.k = np.concatenate([(law.tau_limit_nm - punch) / sp, (law.tau_limit_nm - punch) / sn])
        else:
            self.k = law.tau_limit_nm / law.slope_rad if elastic else np.ones(nj)
        # P (upper triangle) and q
        pm = _Coo()
        if not dry:  # Rayleigh function 1/2 v^T D v: P block sum B^T D B over (xi, qd)
            rr, cc = np.meshgrid(i_x, i_x, indexing="ij")
            self.upper = rr <= cc
            pm.add(rr[self.upper], cc[self.upper], 0.0, "kk")
        if elastic:
            pm.add(i_tau, i_tau, 0.0, "tau")
        if soft:
            pm.add(i_f, i_f, 0.0, "f")
        self.p_vals, p_order, self.p_indices, self.p_indptr = pm.csc((n, n))
        self.p_order, self.p_slots = p_order, pm.slots
        self.q = np.zeros(n)
        if dry:
            self.q[i_t] = 1.0
        # A and b, cone by cone
        a = _Coo()
        b: list[np.ndarray] = []
        jr = np.arange(nj)
        row = 0
        a.add(row + jr, i_qd, 0.0, "dt_z")  # zero cone: the servo split (or the prescribed rates)
        if servo:
            a.add(row + jr, i_a, 1.0)
            a.add(row + jr, i_p, 1.0)
            if split:
                a.add(row + jr, i_tau[:nj], 1.0 / self.k[:nj])
                a.add(row + jr, i_tau[nj:], -1.0 / self.k[nj:])
            elif elastic:
                a.add(row + jr, i_tau, 1.0 / self.k)
        b.append(np.zeros(nj))
        row += nj
        if dry:  # ... then the link velocities y = B x
            ny = 3 * n_l
            a.add(row + np.arange(ny)[:, None], i_x[None, :], 0.0, "blink")
            a.add(row + np.arange(ny), i_y, -1.0)
            b.append(np.zeros(ny))
            row += ny
        self.n_zero = row
        self.lim_rows = slice(0, 0)
        if servo:  # nonnegative cone: |a| <= margin, |p| <= u, hard stops
            a.add(row + jr, i_a, 1.0)
            a.add(row + nj + jr, i_a, -1.0)
            b.append(np.concatenate(law.margins))
            row += 2 * nj
            if split:  # tau+ >= 0, tau- >= 0
                a.add(row + np.arange(2 * nj), i_tau, -1.0)
                b.append(np.zeros(2 * nj))
                row += 2 * nj
            a.add(row + jr, i_p, 1.0)
            a.add(row + jr, i_u, -1.0)
            a.add(row + nj + jr, i_p, -1.0)
            a.add(row + nj + jr, i_u, -1.0)
            b.append(np.zeros(2 * nj))
            row += 2 * nj
            a.add(row + jr, i_qd, 0.0, "dt_lim+")
            a.add(row + nj + jr, i_qd, 0.0, "dt_lim-")
            b.append(np.zeros(2 * nj))
            self.lim_rows = slice(row, row + 2 * nj)
            row += 2 * nj
        self.contact_rows = np.arange(row, row + m)
        if m:  # in velocity units: gap / dt + Gc xi + Hc qd + (c / dt) f >= 0 (its multiplier is the force)
            a.add(self.contact_rows[:, None], i_x[None, :], 0.0, "gh")
            b.append(np.zeros(m))
            row += m
            if soft:  # soft contacts: the force is a variable, c f its depth
                a.add(self.contact_rows, i_f, 0.0, "c_dt")
                a.add(row + np.arange(m), i_f, -1.0)
                b.append(np.zeros(m))
                row += m
        n_nonneg = row - self.n_zero
        # second-order cones: t_e >= |C_e v_e|, v_e = (a_t, a_n + d omega) of its link's y
        self.soc_start = row
        if dry:
            base = row + 3 * np.arange(e_n)
            link = np.repeat(np.arange(n_l), n_m)
            ct, cn = p.coef[..., 0].ravel(), p.coef[..., 1].ravel()
            a.add(base, i_t, -1.0)
            a.add(base + 1, i_y[3 * link], -ct)
            a.add(base + 2, i_y[3 * link + 1], -cn)
            a.add(base + 2, i_y[3 * link + 2], -cn * p.offsets.ravel())
            b.append(np.zeros(3 * e_n))
            row += 3 * e_n
        self.n_rows = row
        self.a_vals, self.a_order, self.a_indices, self.a_indptr = a.csc((row, n))
        self.a_slots = a.slots
        self.b = np.concatenate(b)
        self.cones = [clarabel.ZeroConeT(self.n_zero)]
        if n_nonneg:
            self.cones.append(clarabel.NonnegativeConeT(n_nonneg))
        if dry:
            self.cones.extend([clarabel.SecondOrderConeT(3)] * e_n)
        self.solver: clarabel.DefaultSolver | None = None
        self.pq_dt = math.nan  # the dt of the solver's P and q (dry ground: they change with dt only)

    def fits(self, p: StepProblem) -> bool:
        """p's constant terms are this program's (the same objects, or equal values)."""
        p0 = self.p0

        def same(a: np.ndarray, b: np.ndarray) -> bool:
            return a is b or np.array_equal(a, b)

        return (
            p.compliance == p0.compliance
            and same(p.coef, p0.coef)
            and same(p.offsets, p0.offsets)
            and same(p.limit, p0.limit)
            and (p.law is p0.law or all(same(np.asarray(getattr(p.law, f)), np.asarray(getattr(p0.law, f)))
                                        for f in ("tau_limit_nm", "margin_rad", "slope_rad", "margins",
                                                  "slopes", "punch")))
        )

    def solve(self, p: StepProblem) -> clarabel.DefaultSolution:
        """Fill in the step's data and solve (a kept solver is updated: same sparsity)."""
        dt = float(p.dt)
        law = p.law
        idx = self.idx
        nj = p.b_link.shape[2] - 3
        # P and q
        pv = self.p_vals
        ps = self.p_slots
        if "kk" in ps:
            bel = element_velocity_matrix(p)
            kk = np.einsum("lmki,lmk,lmkj->ij", bel, p.coef, bel)
            pv[ps["kk"]] = kk[self.upper]
        if "tau" in ps:
            pv[ps["tau"]] = 1.0 / (self.k * dt)
        if "f" in ps:
            pv[ps["f"]] = p.compliance / dt
        q = self.q
        if idx["u"].size:
            q[idx["u"]] = law.tau_limit_nm / dt
        if self.split:  # the punch: a linear cost P |elastic displacement| on each side
            q[idx["tau"]] = np.tile(law.punch, 2) / self.k / dt
        # A and b
        av = self.a_vals
        s = self.a_slots
        av[s["dt_z"]] = dt
        b = self.b
        qv = p.q
        if law.stiff:
            b[:nj] = dt * np.asarray(p.target, float)
        else:
            b[:nj] = np.asarray(p.target, float) - qv
        if "blink" in s:
            av[s["blink"]] = p.b_link.ravel()
        if "dt_lim+" in s:
            av[s["dt_lim+"]] = dt
            av[s["dt_lim-"]] = -dt
            lim = np.maximum(p.limit, np.abs(qv))  # a joint already at its stop stays there
            b[self.lim_rows] = np.concatenate([lim - qv, lim + qv])
        if "gh" in s:
            av[s["gh"]] = -np.concatenate([p.g_c, p.h_c], axis=1).ravel()
            b[self.contact_rows] = np.asarray(p.gap, float) / dt
        if "c_dt" in s:
            av[s["c_dt"]] = -p.compliance / dt
        pdata, adata = pv[self.p_order], av[self.a_order]
        if self.solver is None:
            pmat = sparse.csc_matrix((pdata, self.p_indices, self.p_indptr), shape=(self.n, self.n))
            amat = sparse.csc_matrix((adata, self.a_indices, self.a_indptr), shape=(self.n_rows, self.n))
            self.solver = clarabel.DefaultSolver(pmat, q, amat, b, self.cones, _settings())
        elif dt != self.pq_dt or "kk" in ps:
            self.solver.update(P=pdata, q=q, A=adata, b=b)
        else:
            self.solver.update(A=adata, b=b)
        self.pq_dt = dt
        return self.solver.solve()


def solve_step(p: StepProblem, programs: Programs | None = None) -> StepSolution:
    """Solve the step's convex program (module doc) with Clarabel.

    ``programs`` (a dict kept by the caller, e.g. the world) saves re-building the sparse
    structure and the solver for steps of the same layout (numbers of links, joints and
    contacts): a kept solver's data are updated, and its results equal a new solver's."""
    programs = {} if programs is None else programs
    layout = _layout(p, programs)
    prog = programs.get(layout)
    if prog is None or not prog.fits(p):
        prog = programs[layout] = _Program(p, layout)
    n_l, n_m, nj, m, dry, servo, elastic, soft, split = layout
    law = p.law
    dt = float(p.dt)
    sol = prog.solve(p)
    ok = (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved)
    if sol.status not in ok:
        raise StepSolveError(
            f"quasi-static step: Clarabel status {sol.status} after {sol.iterations} iterations "
            f"({m} contacts, dt {dt:g} s)"
        )
    x = np.fromiter(sol.x, float, prog.n)
    z = np.fromiter(sol.z, float, prog.n_rows)
    idx = prog.idx
    xq = x[idx["x"]]
    yl = p.b_link @ xq  # (L, 3) link (t, n, omega) velocities
    v = np.empty(p.offsets.shape + (2,))
    v[..., 0] = yl[:, None, 0]
    v[..., 1] = yl[:, None, 1] + p.offsets * yl[:, None, 2]
    if dry:  # forces: the cone multipliers; power: Coulomb's law at the solved velocities
        e_n = p.offsets.size
        zs = z[prog.soc_start : prog.soc_start + 3 * e_n].reshape(p.offsets.shape + (3,))
        fel = p.coef * zs[..., 1:]
        power = -float(np.sum(np.hypot(p.coef[..., 0] * v[..., 0], p.coef[..., 1] * v[..., 1])))
    else:
        fel = -p.coef * v
        power = -float(np.sum(p.coef * v * v))
    assert isinstance(nj, int)
    torque = -dt * z[:nj]
    yielding = np.zeros(nj, dtype=bool)
    if servo:
        if elastic and not split:
            torque = x[idx["tau"]]
        yielding = np.abs(torque) >= law.tau_limit_nm * (1.0 - YIELD_TOL)
    force = x[idx["f"]] if soft else z[prog.contact_rows]
    # interior-point multipliers of released contacts are ~1e-12, not 0: below the solver's
    # relative tolerance of the ground's whole friction force they are zero
    # (soft contacts: compressed by less than DEPTH_TOL, which is the solver's precision on the gaps)
    ftol = prog.ftol
    if p.compliance > 0:
        ftol = max(ftol, DEPTH_TOL / p.compliance)
    force = np.where(force > ftol, force, 0.0)
    return StepSolution(
        xi=xq[:3],
        qd=xq[3:],
        element_velocity=v,
        element_force=fel,
        ground_power=power,
        contact_force=force,
        torque=torque,
        yielding=yielding,
        iterations=int(sol.iterations),
    )
