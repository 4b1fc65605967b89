"""Quasi-static joint torques of the robot on dry ground, free or held by a post at one point of one link.

The servo torques a shape change needs follow from the ground forces alone (inertia neglected, the
simulator's and the paper's model): the body velocity xi solves the force balance
(oal_gait.mechanics.balance.solve_body_velocity, resistive force theory with robot.yaml's friction),
each element's ground force follows from its velocity, and joint j's servo balances the moment of
every force on its tail side: tau_j = -sum over the tail-side forces of (p - joint_j) x f (N m, + drives
the joint angle positive, as oal_sim.world). With a post, the paper's V1 model: the point of link k
touching the post has no lateral velocity (``fixed=("y",)`` in that link's frame, moved along the link
by the point's offset); the constraint's reaction is the post's force, which pushes the body away from
the post, so its sign says on which side the post is.

Forces: the engine's scale-free ground forces times the body's weight per metre (uniform along the body
when robot.yaml's head and tail masses are 0, as now; otherwise its mean).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oal_description.chain import Chain, link_shape_velocity
from oal_description.robot import Robot
from oal_gait.mechanics.balance import solve_body_velocity, solve_body_velocity_frames
from oal_gait.mechanics.rft import CoulombFriction, GroundModel


@dataclass(frozen=True)
class ContactTorques:
    """Predicted joint torques (B, J) of B contact hypotheses and the post force of each."""

    link: np.ndarray  # (B,) 0-based, head = 0
    offsets_m: np.ndarray  # (B,) contact point along the link from its midpoint (m, + toward the head)
    torque_nm: np.ndarray  # (B, J)
    force_n: np.ndarray  # (B,) the post's force on the link along the link's left normal (N)
    converged: np.ndarray  # (B,) bool
    xi: np.ndarray  # (B, 3) body velocity of each hypothesis' frame (a warm start for the next update)

    @property
    def side(self) -> np.ndarray:
        """+1 where the post must be on the link's left (it pushes the body right), -1 on its right."""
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
        m = self.chain.elements_per_link
        self._d = self.chain.element_offsets.reshape(-1, m)  # (L, m) from each link's midpoint
        self._dl = self.chain.element_lengths.reshape(-1, m)
        nj = self.chain.n_joints
        # tail[j, k]: link k is on the tail side of joint j (joint j joins link j and link j + 1)
        self._tail = np.arange(self.chain.n_links)[None, :] > np.arange(nj)[:, None]

    def _torques(self, r: np.ndarray, rdot: np.ndarray, frame: str, xi: np.ndarray, origin_x: np.ndarray,
                 contact: np.ndarray | None = None, contact_link: int = 0) -> np.ndarray:
        """(B, J) joint torques; positions in ``frame``, xi (B, 3) of the origin (origin_x (B,), 0);
        ``contact`` (B, 3): (x, y, f_y) a force along the frame's y at a point of ``contact_link``."""
        lp, v, om = link_shape_velocity(self.chain, r, rdot, frame)  # (B, L), (B, L, 2), (B, L)
        ca, sa = np.cos(lp.angle)[..., None], np.sin(lp.angle)[..., None]  # (B, L, 1)
        d = self._d[None]
        px = lp.x[..., None] + d * ca  # (B, L, m)
        py = lp.y[..., None] + d * sa
        w = xi[:, 2, None, None]
        vx = v[..., 0, None] - d * om[..., None] * sa + xi[:, 0, None, None] - w * py
        ox = origin_x[:, None, None]
        vy = v[..., 1, None] + d * om[..., None] * ca + xi[:, 1, None, None] + w * (px - ox)
        vt, vn = vx * ca + vy * sa, vy * ca - vx * sa
        comps = self.ground.force_components(vt, vn, self._dl[None], jacobian=False)
        ft, fn = np.broadcast_arrays(comps[0], comps[1])
        fx = (ft * ca - fn * sa) * self.weight_per_m
        fy = (ft * sa + fn * ca) * self.weight_per_m
        half = 0.5 * self.chain.link_lengths[None, :-1]
        jx = lp.x[:, :-1] - half * np.cos(lp.angle[:, :-1])  # joint j: the tail end of link j (B, J)
        jy = lp.y[:, :-1] - half * np.sin(lp.angle[:, :-1])
        # moment about joint j of link k's forces: sum_e (p - J) x f = M0_k - J x F_k
        m0 = (px * fy - py * fx).sum(axis=-1)  # (B, L) about the frame origin
        fxs, fys = fx.sum(axis=-1), fy.sum(axis=-1)
        tail = self._tail[None].astype(float)  # (1, J, L)
        moment = (tail * m0[:, None, :]).sum(-1) - jx * (tail * fys[:, None, :]).sum(-1) \
            + jy * (tail * fxs[:, None, :]).sum(-1)
        if contact is not None:
            on_tail = (np.arange(self.chain.n_joints) < contact_link)[None, :]
            moment = moment + np.where(on_tail, (contact[:, None, 0] - jx) * contact[:, None, 2], 0.0)
        out: np.ndarray = -moment
        return out

    def free(self, r: np.ndarray, rdot: np.ndarray) -> np.ndarray:
        """(B, J) joint torques (N m) of shapes r (B, J) changing at rdot (B, J) on free ground."""
        r = np.atleast_2d(np.asarray(r, dtype=float))
        rdot = np.broadcast_to(np.asarray(rdot, dtype=float), r.shape)
        sol = solve_body_velocity(self.chain, self.ground, r, rdot, "com-mean", strict=False)
        return self._torques(r, rdot, "com-mean", sol.xi, np.zeros(r.shape[0]), None)

    def held(self, r: np.ndarray, rdot: np.ndarray, links: np.ndarray, offsets_m: np.ndarray,
             xi0: np.ndarray | None = None) -> ContactTorques:
        """Joint torques of B hypotheses: link ``links[b]`` (0-based) held laterally by a post at its point
        ``offsets_m[b]`` (m from its midpoint, + toward the head); one batched force balance."""
        lk = np.asarray(links, dtype=int).reshape(-1)
        offs = np.broadcast_to(np.asarray(offsets_m, dtype=float), lk.shape)
        b, nj = lk.size, self.chain.n_joints
        r2 = np.broadcast_to(np.asarray(r, dtype=float), (b, nj))
        rd2 = np.broadcast_to(np.asarray(rdot, dtype=float), (b, nj))
        frames = [f"link:{k + 1}" for k in lk.tolist()]
        sol = solve_body_velocity_frames(self.chain, self.ground, r2, rd2, frames, fixed=("y",), offset=offs,
                                         strict=False, xi0=xi0)
        force = sol.reaction[:, 0] * self.weight_per_m
        tau = np.empty((b, nj))
        for k in np.unique(lk).tolist():  # positions in each link's own frame
            i = np.flatnonzero(lk == k)
            contact = np.stack([offs[i], np.zeros(i.size), force[i]], axis=1)
            tau[i] = self._torques(r2[i], rd2[i], f"link:{k + 1}", sol.xi[i], offs[i], contact, k)
        conv = np.asarray(sol.converged) if sol.converged is not None else np.ones(b, dtype=bool)
        return ContactTorques(lk, offs.copy(), tau, force, conv, sol.xi)
