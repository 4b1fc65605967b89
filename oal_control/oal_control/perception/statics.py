"""Quasi-static joint torques of the robot on dry ground, free or held by posts at points of its links.

The servo torques a shape change needs follow from the ground forces alone (inertia neglected: the
simulator's and the paper's model): the body velocity xi of the com-mean frame balances the ground
wrench (resistive force theory with robot.yaml's friction, the elements of oal_gait.mechanics.rft), and
joint j's servo balances the moment of every force on its tail side: tau_j = -sum over the tail-side
forces of (p - joint_j) x f (N m, + drives the joint angle positive, as oal_sim.world). A post holding a
point of link k (the paper's V1 model, a frictionless post): that point has no velocity along the link's
normal, and the post's force lambda n (n the link's left normal) is the constraint's multiplier, which
must push the body away from the post, so its sign says on which side the post is. xi and the
multipliers solve W(xi) + G^T lambda = 0, G xi + h = 0 by damped Newton, every hypothesis at once.
The linear alternative proprioception uses (free_and_signatures): the torque change per newton of a force
at a point, the ground re-balancing through dW/dxi at the free-ground solution.

Forces: the engine's scale-free ground forces times the body's weight per metre (uniform along the body
when robot.yaml's head and tail masses are 0, as now; otherwise its mean).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oal_description.chain import Chain, link_shape_velocity
from oal_description.robot import Robot
from oal_gait.mechanics.rft import CoulombFriction, GroundModel

NEWTON_TOL = 1e-7  # residual of the balance relative to the body's friction force (and x body length)
NEWTON_ITER = 20
CONVERGED = 1e-5  # a hypothesis whose residual stays above this is not used (3e-5 N m of torque)
SMOOTH_EPS_M_S = 0.01  # friction regularisation of the first stage (element speeds are ~0.05 m/s)
SMOOTH_ITER = 8


@dataclass(frozen=True)
class Shape:
    """Element kinematics of one shape and shape rate in the com-mean frame (shared by all hypotheses)."""

    p: np.ndarray  # (E, 2) element midpoints
    vs: np.ndarray  # (E, 2) their velocity from the shape change alone
    ax: np.ndarray  # (E, 2) element axes (toward the head)
    length: np.ndarray  # (E,) element lengths
    link_mid: np.ndarray  # (L, 2)
    link_axis: np.ndarray  # (L, 2) unit, toward the head
    link_v: np.ndarray  # (L, 2) midpoint velocity from the shape change
    link_om: np.ndarray  # (L,) angular rate from the shape change
    joints: np.ndarray  # (J, 2) joint positions
    tail: np.ndarray  # (J, E) bool: element on the tail side of joint j


@dataclass(frozen=True)
class Held:
    """Predicted joint torques (B, J) of B hypotheses with m posts each, and the posts' forces."""

    links: np.ndarray  # (B, m) 0-based, head = 0
    offsets_m: np.ndarray  # (B, m) contact point from the link's midpoint (m, + toward the head)
    torque_nm: np.ndarray  # (B, J)
    force_n: np.ndarray  # (B, m) each post's force along its link's left normal (N)
    converged: np.ndarray  # (B,) bool

    @property
    def side(self) -> np.ndarray:
        """(B, m): +1 where the post must be on the link's left (it pushes the body right), else -1."""
        out: np.ndarray = np.where(self.force_n < 0.0, 1, -1)
        return out


class GroundStatics:
    """Joint torques of shape changes of one robot on its ground (robot.yaml physics)."""

    def __init__(self, robot: Robot, ground: GroundModel | None = None, elements_per_link: int = 10) -> None:
        self.chain = Chain.from_robot(robot, elements_per_link)
        mu = robot.physics
        self.ground = ground if ground is not None else CoulombFriction(mu.mu_t, mu.mu_n)
        lengths = self.chain.link_lengths
        weight_per_m = robot.planar_link_masses_kg() * robot.physics.gravity_m_s2 / lengths
        self.weight_per_m = float(np.sum(weight_per_m * lengths) / np.sum(lengths))
        self._scale = self.weight_per_m * self.chain.body_length * float(np.max(self.ground.coefficients))
        self._elem_link = np.repeat(np.arange(self.chain.n_links), self.chain.elements_per_link)
        nj = self.chain.n_joints
        self._tail = self._elem_link[None, :] > np.arange(nj)[:, None]

    def shape(self, r: np.ndarray, rdot: np.ndarray) -> Shape:
        """The element kinematics of shape r (J,) changing at rdot (J,)."""
        lp, v, om = link_shape_velocity(self.chain, np.asarray(r, dtype=float), np.asarray(rdot, dtype=float),
                                        "com-mean")
        ca, sa = np.cos(lp.angle), np.sin(lp.angle)
        d = self.chain.element_offsets
        k = self._elem_link
        p = np.stack([lp.x[k] + d * ca[k], lp.y[k] + d * sa[k]], axis=1)
        vs = np.stack([v[k, 0] - d * om[k] * sa[k], v[k, 1] + d * om[k] * ca[k]], axis=1)
        half = 0.5 * self.chain.link_lengths[:-1]
        joints = np.stack([lp.x[:-1] - half * ca[:-1], lp.y[:-1] - half * sa[:-1]], axis=1)
        return Shape(p, vs, np.stack([ca[k], sa[k]], axis=1), self.chain.element_lengths,
                     np.stack([lp.x, lp.y], axis=1), np.stack([ca, sa], axis=1), v, om, joints, self._tail)

    def _forces(self, sh: Shape, xi: np.ndarray, jacobian: bool, ground: GroundModel | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Element forces (B, E, 2) in N, the wrench W (B, 3) about the origin, dW/dxi (B, 3, 3)."""
        px, py = sh.p[None, :, 0], sh.p[None, :, 1]
        vx = sh.vs[None, :, 0] + xi[:, 0, None] - xi[:, 2, None] * py
        vy = sh.vs[None, :, 1] + xi[:, 1, None] + xi[:, 2, None] * px
        c, s = sh.ax[None, :, 0], sh.ax[None, :, 1]
        vt, vn = c * vx + s * vy, c * vy - s * vx
        comps = (ground or self.ground).force_components(vt, vn, sh.length[None], jacobian)
        ft, fn = np.broadcast_arrays(comps[0], comps[1])
        w = self.weight_per_m
        fx, fy = (c * ft - s * fn) * w, (s * ft + c * fn) * w
        wrench = np.stack([fx.sum(1), fy.sum(1), (px * fy - py * fx).sum(1)], axis=1)
        if not jacobian:
            return np.stack([fx, fy], axis=-1), wrench, None
        a, b, cc, dd = (np.broadcast_to(x, vt.shape) * w for x in comps[2:])
        # df/dv in world axes: R J R^T with R = [[c, -s], [s, c]]
        j00 = c * c * a - c * s * (b + cc) + s * s * dd
        j01 = c * s * a + c * c * b - s * s * cc - c * s * dd
        j10 = c * s * a - s * s * b + c * c * cc - c * s * dd
        j11 = s * s * a + c * s * (b + cc) + c * c * dd
        # dv/dxi = [[1, 0, -py], [0, 1, px]]; W_e = (f, px fy - py fx)
        dfx = np.stack([j00, j01, -j00 * py + j01 * px], axis=-1)  # (B, E, 3)
        dfy = np.stack([j10, j11, -j10 * py + j11 * px], axis=-1)
        dw = np.stack([dfx.sum(1), dfy.sum(1), (px[..., None] * dfy - py[..., None] * dfx).sum(1)], axis=1)
        return np.stack([fx, fy], axis=-1), wrench, dw

    def _torques(self, sh: Shape, f: np.ndarray, cp: np.ndarray | None, cf: np.ndarray | None,
                 clink: np.ndarray | None) -> np.ndarray:
        """(B, J): -(moment about each joint of the tail-side element forces f and post forces cf at cp)."""
        jx, jy = sh.joints[:, 0], sh.joints[:, 1]
        m0 = sh.p[None, :, 0] * f[..., 1] - sh.p[None, :, 1] * f[..., 0]  # (B, E) about the origin
        tail = sh.tail[None].astype(float)  # (1, J, E)
        fx, fy = f[..., 0], f[..., 1]
        moment = (tail * m0[:, None]).sum(-1) - jx * (tail * fy[:, None]).sum(-1) \
            + jy * (tail * fx[:, None]).sum(-1)
        if cp is not None and cf is not None and clink is not None:  # (B, m, 2) points, forces; (B, m) links
            on = clink[:, None, :] > np.arange(jx.size)[None, :, None]  # (B, J, m)
            rel_x = cp[:, None, :, 0] - jx[None, :, None]
            rel_y = cp[:, None, :, 1] - jy[None, :, None]
            moment = moment + np.where(on, rel_x * cf[:, None, :, 1] - rel_y * cf[:, None, :, 0], 0.0).sum(-1)
        out: np.ndarray = -moment
        return out

    def _residual(self, sh: Shape, g: np.ndarray, h: np.ndarray, xi: np.ndarray, lam: np.ndarray,
                  jac: bool, ground: GroundModel) -> tuple[np.ndarray, np.ndarray | None]:
        """Residual (B, 3 + m) of W(xi) + G^T lam = 0, G xi + h = 0, and dW/dxi (B, 3, 3)."""
        _, w, dw = self._forces(sh, xi, jac, ground)
        r1 = w + np.einsum("bmi,bm->bi", g, lam)
        r2 = np.einsum("bmi,bi->bm", g, xi) + h
        return np.concatenate([r1, r2], axis=1), dw

    def _solve(self, sh: Shape, g: np.ndarray, h: np.ndarray, xi0: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """xi, lam, element forces and convergence of B problems (G (B, m, 3), h (B, m)): damped Newton on
        a smoothed friction law first (eps SMOOTH_EPS_M_S), then on the ground's own (continuation)."""
        b, m = h.shape
        xi, lam = xi0.copy(), np.zeros((b, m))
        gr = self.ground
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging trial step is rejected, not raised
            if isinstance(gr, CoulombFriction) and gr.eps < SMOOTH_EPS_M_S:
                smooth = CoulombFriction(gr.mu_t, gr.mu_n, SMOOTH_EPS_M_S)
                xi, lam, _ = self._newton(sh, g, h, xi, lam, smooth, SMOOTH_ITER)
            xi, lam, norm = self._newton(sh, g, h, xi, lam, gr, NEWTON_ITER)
            f, _, _ = self._forces(sh, xi, False)
        norm = np.where(np.isfinite(norm), norm, np.inf)
        return xi, lam, f, norm <= CONVERGED

    def _newton(self, sh: Shape, g: np.ndarray, h: np.ndarray, xi: np.ndarray, lam: np.ndarray,
                ground: GroundModel, iterations: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Damped Newton with backtracking on the squared scaled residual; returns xi, lam, residual."""
        m = h.shape[1]
        xi, lam = xi.copy(), lam.copy()
        scale = np.concatenate([np.full(3, self._scale), np.full(m, 1.0)])
        res, dw = self._residual(sh, g, h, xi, lam, True, ground)
        assert dw is not None
        norm = np.max(np.abs(res) / scale, axis=1)
        for _ in range(iterations):
            act = np.flatnonzero(norm > NEWTON_TOL)
            if act.size == 0:
                break
            ga, ha = g[act], h[act]
            k = np.zeros((act.size, 3 + m, 3 + m))
            k[:, :3, :3] = dw[act]
            k[:, :3, 3:] = np.swapaxes(ga, 1, 2)
            k[:, 3:, :3] = ga
            try:
                step = -np.linalg.solve(k, res[act][..., None])[..., 0]
            except np.linalg.LinAlgError:  # a singular system (a post at a point that cannot move anyway)
                step = -np.einsum("bij,bj->bi", np.linalg.pinv(k), res[act])
            alpha = np.ones(act.size)
            m0 = np.sum((res[act] / scale) ** 2, axis=1)
            for _ls in range(20):  # backtracking on the squared residual
                xt = xi[act] + alpha[:, None] * step[:, :3]
                lt = lam[act] + alpha[:, None] * step[:, 3:]
                rt, _ = self._residual(sh, ga, ha, xt, lt, False, ground)
                mt = np.sum((rt / scale) ** 2, axis=1)
                ok = np.isfinite(mt) & (mt <= (1.0 - 1e-4 * alpha) * m0)
                if np.all(ok):
                    break
                alpha = np.where(ok, alpha, 0.5 * alpha)
            xi[act], lam[act] = xt, lt
            res_a, dw_a = self._residual(sh, ga, ha, xi[act], lam[act], True, ground)
            assert dw_a is not None
            res[act], dw[act] = res_a, dw_a
            norm[act] = np.max(np.abs(res_a) / scale, axis=1)
        return xi, lam, norm

    def free(self, r: np.ndarray, rdot: np.ndarray) -> np.ndarray:
        """(J,) joint torques (N m) of shape r (J,) changing at rdot (J,) on free ground."""
        sh = self.shape(r, rdot)
        xi, _, f, _ = self._solve(sh, np.zeros((1, 0, 3)), np.zeros((1, 0)), self._start(sh))
        out: np.ndarray = self._torques(sh, f, None, None, None)[0]
        return out

    def _start(self, sh: Shape) -> np.ndarray:
        """Newton start: the viscous (linear, isotropic) balance of the shape change."""
        p, vs = sh.p, sh.vs
        a = np.zeros((3, 3))
        rhs = np.zeros(3)
        ln = sh.length
        a[0, 0] = a[1, 1] = ln.sum()
        a[0, 2] = a[2, 0] = -(ln * p[:, 1]).sum()
        a[1, 2] = a[2, 1] = (ln * p[:, 0]).sum()
        a[2, 2] = (ln * (p[:, 0] ** 2 + p[:, 1] ** 2)).sum()
        rhs[0], rhs[1] = -(ln * vs[:, 0]).sum(), -(ln * vs[:, 1]).sum()
        rhs[2] = -(ln * (p[:, 0] * vs[:, 1] - p[:, 1] * vs[:, 0])).sum()
        out: np.ndarray = np.linalg.solve(a, rhs)[None]
        return out

    def free_and_signatures(self, r: np.ndarray, rdot: np.ndarray, links: np.ndarray, offsets_m: np.ndarray,
                            axial: np.ndarray | None = None, eps_m_s: float = SMOOTH_EPS_M_S
                            ) -> tuple[np.ndarray, np.ndarray]:
        """Free-ground torques (J,) of shape r changing at rdot, and the torque change (P, J) per newton of a
        force along the left normal of link ``links[p]`` (along its axis, toward the head, where
        ``axial[p]``) at ``offsets_m[p]`` (m from its midpoint, + toward the head): the force's own moment
        about the joints head-ward of it plus the change of the ground forces as the body velocity
        re-balances (dW/dxi, the friction law smoothed at ``eps_m_s``; linear in the force)."""
        sh = self.shape(r, rdot)
        xi, _, f, _ = self._solve(sh, np.zeros((1, 0, 3)), np.zeros((1, 0)), self._start(sh))
        free: np.ndarray = self._torques(sh, f, None, None, None)[0]
        x = xi[0]
        gr = self.ground
        if isinstance(gr, CoulombFriction) and gr.eps < eps_m_s:
            gr = CoulombFriction(gr.mu_t, gr.mu_n, eps_m_s)
        px, py = sh.p[:, 0], sh.p[:, 1]
        c, s = sh.ax[:, 0], sh.ax[:, 1]
        vx = sh.vs[:, 0] + x[0] - x[2] * py
        vy = sh.vs[:, 1] + x[1] + x[2] * px
        vt, vn = c * vx + s * vy, c * vy - s * vx
        comps = gr.force_components(vt, vn, sh.length, True)
        a, b, cc, dd = (np.broadcast_to(q, vt.shape) * self.weight_per_m for q in comps[2:])
        # df/dv in world axes, R J R^T (as _forces), then df/dxi through dv/dxi = [[1, 0, -py], [0, 1, px]]
        j00 = c * c * a - c * s * (b + cc) + s * s * dd
        j01 = c * s * a + c * c * b - s * s * cc - c * s * dd
        j10 = c * s * a - s * s * b + c * c * cc - c * s * dd
        j11 = s * s * a + c * s * (b + cc) + c * c * dd
        dfx = np.stack([j00, j01, -j00 * py + j01 * px], axis=-1)  # (E, 3)
        dfy = np.stack([j10, j11, -j10 * py + j11 * px], axis=-1)
        dm = px[:, None] * dfy - py[:, None] * dfx
        dw = np.stack([dfx.sum(0), dfy.sum(0), dm.sum(0)])  # (3, 3) dW/dxi
        jx, jy = sh.joints[:, 0], sh.joints[:, 1]
        tail = sh.tail.astype(float)  # (J, E)
        dmj = tail @ dm - jx[:, None] * (tail @ dfy) + jy[:, None] * (tail @ dfx)  # (J, 3) d moment / d xi
        lk = np.asarray(links, dtype=int).reshape(-1)
        offs = np.broadcast_to(np.asarray(offsets_m, dtype=float), lk.shape)
        u = sh.link_axis[lk]
        n = np.stack([-u[:, 1], u[:, 0]], axis=-1)
        if axial is not None:
            n = np.where(np.broadcast_to(np.asarray(axial, dtype=bool), lk.shape)[:, None], u, n)
        cp = sh.link_mid[lk] + offs[:, None] * u
        wrench = np.stack([n[:, 0], n[:, 1], cp[:, 0] * n[:, 1] - cp[:, 1] * n[:, 0]], axis=1)  # (P, 3)
        try:
            dxi = -np.linalg.solve(dw, wrench.T).T
        except np.linalg.LinAlgError:
            dxi = -(np.linalg.pinv(dw) @ wrench.T).T
        on = lk[None, :] > np.arange(jx.size)[:, None]  # (J, P): the point on joint j's tail side
        direct = np.where(on, (cp[None, :, 0] - jx[:, None]) * n[None, :, 1]
                          - (cp[None, :, 1] - jy[:, None]) * n[None, :, 0], 0.0)
        sig: np.ndarray = -(dxi @ dmj.T + direct.T)
        return free, sig

    def held(self, r: np.ndarray, rdot: np.ndarray, links: np.ndarray, offsets_m: np.ndarray,
             shape: Shape | None = None) -> Held:
        """Joint torques of B hypotheses: links ``links[b]`` (B, m) held along their normals by posts at
        their points ``offsets_m[b]`` (B, m; m from the midpoint, + toward the head)."""
        sh = self.shape(r, rdot) if shape is None else shape
        lk = np.atleast_2d(np.asarray(links, dtype=int))
        offs = np.broadcast_to(np.asarray(offsets_m, dtype=float), lk.shape)
        u = sh.link_axis[lk]  # (B, m, 2)
        n = np.stack([-u[..., 1], u[..., 0]], axis=-1)
        cp = sh.link_mid[lk] + offs[..., None] * u
        vsp = sh.link_v[lk] + (offs * sh.link_om[lk])[..., None] * n
        g = np.concatenate([n, (cp[..., 0] * n[..., 1] - cp[..., 1] * n[..., 0])[..., None]], axis=-1)
        h = np.sum(n * vsp, axis=-1)
        start = np.broadcast_to(self._start(sh), (lk.shape[0], 3))
        xi, lam, f, conv = self._solve(sh, g, h, start)
        cf = lam[..., None] * n
        tau = self._torques(sh, f, cp, cf, lk)
        return Held(lk, offs.copy(), tau, lam, conv)

