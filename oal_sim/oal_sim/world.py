"""The simulated world: a quasi-static planar chain of AX-12A servos on dry ground among posts and walls.

Physics (paper Sec. "Geometric mechanics" and "Modeling interaction with one obstacle",
with the servos made physical, issue 14): the body is the planar chain of
:mod:`oal_description.chain` of mass ``robot.planar_link_masses_kg()`` (config/robot.yaml) under
gravity on the resistive ground of :mod:`oal_gait.mechanics.rft` (dry Coulomb friction mu_t, mu_n of
robot.yaml, or viscous drag), inertia neglected. Each yaw joint is a position servo
(:class:`oal_sim.quasistatic.ServoLaw`, from robot.yaml's ``actuator``): torque limit = stall
torque at the supply voltage x torque limit register / 1023, compliance margin and slope,
and the moving speed as the set point's speed limit. Obstacles are rigid, frictionless
posts and walls pushing along their contact normal, modelled as stiff springs of
``compliance_m_per_n`` (default 1e-5 m/N: 0.01 mm per newton). Joint limits are hard stops.

At every step of dt the body velocity xi (body frame), the actual joint rates, the contact
forces and the servo torques are the solution of one convex program
(:mod:`oal_sim.quasistatic`: ground dissipation + servo and contact energies; on dry
ground the minimiser of the dissipated power): a joint whose command needs more than its
limit yields at the limit torque, together with the contact conditions. There is no
kinematic projection of the pose and no relaxation time; with dry friction the motion is
rate independent (as long as no set point hits its speed limit). ``servo="stiff"``
prescribes the joint angles (the geometric engine's assumption, unbounded torque).

The world pose g of the body frame advances on SE(2) by the exponential map,
g <- g exp(dt xi^); the ground terms are taken at the mid-step shape (exponential
midpoint rule), the contact gaps are linearised at the start of the step.

Units and frames: SI (N, N m, W), radians; world x forward, y left; the body frame is
``frame`` (default "com-mean": the length-weighted centroid with the mean link heading);
xi = (forward, left, CCW) in that frame. Joint torques are positive when they drive the
joint angle positive (CCW on the tail-side link, REP 103). Link numbers in outputs are
1-based from the head (as in chain.py and the paper's i0); ``link_index`` arrays are 0-based.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from oal_description.arena import Arena
from oal_description.chain import (
    Chain,
    FrameSpec,
    link_poses,
    link_shape_jacobian,
    parse_frame,
    start_frame_displacement,
)
from oal_description.compliance import (
    PRESET_PREFIX,
    Compliance,
    ComplianceError,
    effective_slope,
    load_presets,
)
from oal_description.robot import RAD_PER_TICK, Robot
from oal_gait.gaits.schedule import raised_cosine
from oal_gait.mechanics.rft import CoulombFriction, GroundModel, ViscousDrag, ground_from_name
from oal_sim.contacts import ContactSet, find_contacts
from oal_sim.quasistatic import Programs, ServoLaw, StepProblem, StepSolveError, solve_step
from oal_tracking.trials import metrics as trial_metrics


class WorldError(ValueError):
    """Bad world input (shape sizes, step, initial penetration); the message says what."""


def se2_exp(xi: np.ndarray, dt: float) -> np.ndarray:
    """Displacement (dx, dy, dtheta) in the body frame of moving with body velocity xi for dt."""
    vx, vy, w = (float(v) * dt for v in xi)
    if abs(w) < 1e-9:
        a, b = 1.0 - w * w / 6.0, 0.5 * w
    else:
        a, b = math.sin(w) / w, (1.0 - math.cos(w)) / w
    return np.array([a * vx - b * vy, b * vx + a * vy, w])


def compose(g: np.ndarray, d: np.ndarray) -> np.ndarray:
    """g * d on SE(2) for poses (x, y, angle)."""
    c, s = math.cos(g[2]), math.sin(g[2])
    return np.array([g[0] + c * d[0] - s * d[1], g[1] + s * d[0] + c * d[1], g[2] + d[2]])


@dataclass(frozen=True, eq=False)
class StepResult:
    """What happened over one step (forces and contacts at the step's configuration)."""

    t: float  # time at the end of the step (s)
    pose: np.ndarray  # (3,) world pose of the body frame at the end of the step
    xi: np.ndarray  # (3,) body velocity over the step
    r: np.ndarray  # (J,) actual joint angles at the end of the step (rad)
    rdot: np.ndarray  # (J,) actual joint rates over the step (rad/s)
    command: np.ndarray  # (J,) servo set points at the end of the step (rad)
    contacts: ContactSet  # candidate contacts at the start of the step (world geometry)
    force: np.ndarray  # (m,) normal force on each candidate (N, 0 if not touching)
    active: np.ndarray  # (m,) bool, the contact carries force
    ground_power: float  # power of the ground forces on the body (W), <= 0
    contact_power: float  # sum force * (normal velocity of the contact point) (W)
    min_gap: float  # smallest clearance of the candidates at the start of the step (inf if none)
    solver: str  # "socp" (oal_sim.quasistatic)
    joint_torque_nm: np.ndarray  # (J,) servo torque, yaw joints head to tail (N m, + = CCW on the tail side)
    yielding: np.ndarray  # (J,) bool: the servo is at its torque limit and gives way
    servo_power: float = 0.0  # sum torque * joint rate (W): what the servos put in

    @property
    def yielded(self) -> bool:
        """Some servo gave way at its torque limit during the step."""
        return bool(self.yielding.any())

    @property
    def touching(self) -> ContactSet:
        """The contacts that carry force."""
        return self.contacts.subset(self.force > 0.0)


@dataclass
class WorldState:
    """Mutable state of the world: time, body-frame pose, actual shape, servo set points."""

    t: float
    pose: np.ndarray
    r: np.ndarray  # actual joint angles
    setpoint: np.ndarray  # servo set points (the goal after the speed limit)
    xi: np.ndarray = field(default_factory=lambda: np.zeros(3))


#: A step is split in halves (at most this many times) when its end state is deeper in an
#: obstacle than the contact springs' depth plus ``penetration_tol_m``, or a joint moved more
#: than MAX_JOINT_STEP_RAD in it: the contact gaps and ground terms are linearised per step.
MAX_SPLIT_DEPTH = 6
MAX_SNAP_MOVES = 40
MAX_JOINT_STEP_RAD = 0.25
#: A half step whose largest joint turn is at least SNAP_RATIO of the failed full step's (and at
#: least SNAP_MIN_RAD) moves as far in half the time: a snap (no split resolves it)
SNAP_RATIO = 0.8
SNAP_MIN_RAD = 0.05

#: Default contact compliance (m/N): a post pushing with the whole body's friction force
#: (about 3 N for 0.77 kg on mu 0.4) sits 0.03 mm deep.
DEFAULT_COMPLIANCE_M_PER_N = 1e-5


def compliance_law(robot: Robot, c: Compliance | Sequence[Compliance]) -> ServoLaw:
    """The yaw joints' servo law of the AX-12A compliance registers ``c`` (one for every yaw joint, or a
    sequence head to tail; docs/compliance.md).

    Torque limit and punch are fractions /1023 of the stall torque at the supply voltage; margins
    in ticks of 0.29 deg; the slope is the servo's step value (effective_slope). A joint whose
    positive angle is increasing ticks (direction +1) drives counter-clockwise for a positive error,
    so its positive side takes the CCW registers (direction -1: the CW ones)."""
    a = robot.actuator
    stall = a.stall_torque_nm * a.supply_voltage_v / a.rated_voltage_v
    n = len(robot.yaw_joints)
    cs = [c] * n if isinstance(c, Compliance) else list(c)
    if len(cs) != n:
        raise WorldError(f"compliance: need one register set per yaw joint ({n}), got {len(cs)}")
    if any(x.torque_limit == 0 for x in cs):
        raise WorldError("compliance: torque_limit 0 leaves the servos limp (the quasi-static body needs a "
                         "holding torque)")
    ccw = np.array([j.direction > 0 for j in robot.yaw_joints])
    reg = {k: np.array([getattr(x, k) for x in cs]) for k in ("cw_compliance_margin", "ccw_compliance_margin",
                                                                "torque_limit", "punch")}
    m_ccw, m_cw = reg["ccw_compliance_margin"] * RAD_PER_TICK, reg["cw_compliance_margin"] * RAD_PER_TICK
    s_ccw = np.array([effective_slope(x.ccw_compliance_slope) for x in cs]) * RAD_PER_TICK
    s_cw = np.array([effective_slope(x.cw_compliance_slope) for x in cs]) * RAD_PER_TICK
    return ServoLaw(
        stall * reg["torque_limit"] / 1023.0,
        np.where(ccw, m_ccw, m_cw),
        np.where(ccw, s_ccw, s_cw),
        margin_neg_rad=np.where(ccw, m_cw, m_ccw),
        slope_neg_rad=np.where(ccw, s_cw, s_ccw),
        punch_nm=stall * reg["punch"] / 1023.0,
    )


def servo_law(robot: Robot, kind: str | ServoLaw | Compliance | list[Compliance] = "ax12a") -> ServoLaw:
    """The yaw joints' servo law: "ax12a" (robot.yaml's servo), "rigid" (its torque limit, no
    compliance), "stiff" (prescribed shape), "preset:<name>" (a preset of config/compliance.yaml),
    a Compliance (the six registers) or a ServoLaw."""
    if isinstance(kind, ServoLaw):
        return kind
    if isinstance(kind, Compliance | list):
        return compliance_law(robot, kind)
    if isinstance(kind, str) and kind.startswith(PRESET_PREFIX):
        try:
            return compliance_law(robot, load_presets().get(kind[len(PRESET_PREFIX):]))
        except ComplianceError as exc:
            raise WorldError(f"servo {kind!r}: {exc}") from None
    n = len(robot.yaw_joints)
    sv = robot.actuator
    tau = np.full(n, sv.torque_limit_nm)
    if kind == "ax12a":
        return ServoLaw(tau, np.full(n, sv.margin_rad), np.full(n, sv.slope_rad))
    if kind == "rigid":
        return ServoLaw(tau, np.zeros(n), np.zeros(n))
    if kind == "stiff":
        return ServoLaw(np.full(n, np.inf), np.zeros(n), np.zeros(n), stiff=True)
    raise WorldError(
        f"servo must be 'ax12a', 'rigid', 'stiff', 'preset:<name>', a Compliance or a ServoLaw, got {kind!r}"
    )


class World:
    """A quasi-static robot of servos among obstacles, stepped by the servos' commanded angles.

    ``World(robot, arena, ground)``; ``step(r, rdot, dt)`` advances dt seconds with the
    servos commanded to r (rad, yaw joints head to tail, at mid-step) moving at rdot (rad/s);
    ``markers()`` the marker positions along the midline (world, m); ``link_poses()`` all
    links (world); ``state`` the current time, pose, actual shape and set points.
    """

    def __init__(self, robot: Robot, arena: Arena, ground: GroundModel | str = "coulomb", *,
                 r0: np.ndarray | None = None, frame: str = "com-mean", elements_per_link: int = 10,
                 margin_m: float | None = None, compliance_m_per_n: float = DEFAULT_COMPLIANCE_M_PER_N,
                 servo: str | ServoLaw | Compliance = "ax12a", speed_limit_rad_s: float | None = None,
                 start_tol_m: float = 1e-3, penetration_tol_m: float = 1e-4,
                 start_pose: tuple[float, float, float] | None = None) -> None:
        self.robot = robot
        self.arena = arena
        self.chain = Chain.from_robot(robot, elements_per_link)
        if isinstance(ground, str):
            if ground == "coulomb":
                ground = CoulombFriction(robot.physics.mu_t, robot.physics.mu_n)
            else:
                ground = ground_from_name(ground)
        if not isinstance(ground, ViscousDrag | CoulombFriction):
            raise WorldError(f"ground must be 'viscous', 'coulomb' or a ground model, got {ground!r}")
        self.ground: GroundModel = ground
        self.frame: FrameSpec = parse_frame(frame, self.chain.n_links)
        self.half_width = 0.5 * robot.width_m
        self.margin = float(margin_m) if margin_m is not None else 0.05 * robot.body_length_m
        if not (math.isfinite(compliance_m_per_n) and compliance_m_per_n >= 0):
            raise WorldError(f"compliance_m_per_n must be finite and >= 0, got {compliance_m_per_n!r}")
        self.compliance = float(compliance_m_per_n)
        self.penetration_tol = float(penetration_tol_m)
        self.split_steps = 0  # steps still not within the tolerance at the finest split
        self.solves = 0  # step programs solved (a split step or a damped move solves more than one)
        self._end_cache: tuple[np.ndarray, np.ndarray, ContactSet] | None = None
        self._programs: Programs = {}  # step programs and their solvers by layout (quasistatic)
        self.set_servo(servo)
        speed = robot.actuator.speed_limit_rad_s if speed_limit_rad_s is None else float(speed_limit_rad_s)
        if not speed > 0:
            raise WorldError(f"speed_limit_rad_s must be > 0, got {speed_limit_rad_s!r}")
        self.speed_limit = speed
        self.limits = robot.yaw_limits_rad()
        # weight per metre of each link (N/m) and the element ground coefficients (N or N s/m)
        lengths = self.chain.link_lengths
        self.weight_per_m = robot.planar_link_masses_kg() * robot.physics.gravity_m_s2 / lengths
        m = self.chain.elements_per_link
        el = self.chain.element_lengths.reshape(-1, m)
        self._offsets = self.chain.element_offsets.reshape(-1, m)
        self._coef = (self.weight_per_m[:, None] * el)[..., None] * self.ground.coefficients
        nj = self.chain.n_joints
        r_init = np.zeros(nj) if r0 is None else self._check(r0, "r0")
        if np.any(np.abs(r_init) > self.limits + 1e-9):
            raise WorldError(
                f"r0 {r_init.round(3).tolist()} is beyond the joint limits {self.limits.tolist()}"
            )
        pose = np.asarray(arena.start_pose if start_pose is None else start_pose, dtype=float)
        self.state = WorldState(t=0.0, pose=pose.copy(), r=r_init.copy(), setpoint=r_init.copy())
        cuts = np.concatenate([[0.0], np.cumsum(self.chain.link_lengths)])
        self._cuts = cuts
        self._marker_link, self._marker_s = self._arc_to_link(np.asarray(robot.marker_s_m, dtype=float))
        gap = self.min_clearance()
        if gap < -start_tol_m:
            raise WorldError(
                f"the robot starts {-gap * 1000:.1f} mm inside an obstacle of arena {arena.name!r} "
                f"(pose {pose.tolist()}, shape {r_init.round(3).tolist()}); start straight or move the start"
            )

    # ----------------------------------------------------------------------- geometry


    def set_servo(self, servo: str | ServoLaw | Compliance | list[Compliance]) -> None:
        """Change the servo law (e.g. a compliance preset chosen at run time); from the next step on."""
        law = servo_law(self.robot, servo)
        if law.tau_limit_nm.shape != (self.chain.n_joints,):
            raise WorldError(f"servo law: need {self.chain.n_joints} joints, got {law.tau_limit_nm.shape}")
        self.servo = law
    def _check(self, r: np.ndarray, name: str) -> np.ndarray:
        a = np.asarray(r, dtype=float).reshape(-1)
        if a.size != self.chain.n_joints:
            raise WorldError(
                f"{name}: need {self.chain.n_joints} yaw joint values (head to tail), got {a.size}"
            )
        if not np.all(np.isfinite(a)):
            raise WorldError(f"{name}: contains NaN or infinite values")
        return a

    def _arc_to_link(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx = np.clip(np.searchsorted(self._cuts, s, side="right") - 1, 0, self.chain.n_links - 1)
        return idx, s - self._cuts[idx]

    def _body_points(self, r: np.ndarray, link_index: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Body-frame positions (k, 2) of material points (link, offset from its head-side end)."""
        lp = link_poses(self.chain, r, self.frame)
        return self._points_from_poses(lp.x, lp.y, lp.angle, link_index, s)

    def _points_from_poses(
        self, x: np.ndarray, y: np.ndarray, ang: np.ndarray, link_index: np.ndarray, s: np.ndarray
    ) -> np.ndarray:
        off = 0.5 * self.chain.link_lengths[link_index] - s
        a = ang[..., link_index]
        return np.stack([x[..., link_index] + off * np.cos(a), y[..., link_index] + off * np.sin(a)], axis=-1)

    def world_segments(
        self, pose: np.ndarray | None = None, r: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(head_end, tail_end) (L, 2) of every link in the world."""
        pose = self.state.pose if pose is None else pose
        r = self.state.r if r is None else r
        lp = link_poses(self.chain, r, self.frame)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        ang = lp.angle + pose[2]
        half = 0.5 * self.chain.link_lengths
        mid = np.empty((ang.shape[0], 2))
        mid[:, 0] = pose[0] + c * lp.x - s * lp.y
        mid[:, 1] = pose[1] + s * lp.x + c * lp.y
        u = np.empty_like(mid)
        u[:, 0] = half * np.cos(ang)
        u[:, 1] = half * np.sin(ang)
        return mid + u, mid - u

    def link_poses(self) -> np.ndarray:
        """(L, 3) world (x, y, heading) of every link midpoint, head first."""
        lp = link_poses(self.chain, self.state.r, self.frame)
        g = self.state.pose
        c, s = math.cos(g[2]), math.sin(g[2])
        return np.stack([g[0] + c * lp.x - s * lp.y, g[1] + s * lp.x + c * lp.y, lp.angle + g[2]], axis=-1)

    def markers(self) -> np.ndarray:
        """(n_markers, 2) world positions of the markers (robot.marker_s_m along the midline)."""
        p = self._body_points(self.state.r, self._marker_link, self._marker_s)
        g = self.state.pose
        c, s = math.cos(g[2]), math.sin(g[2])
        return np.stack([g[0] + c * p[:, 0] - s * p[:, 1], g[1] + s * p[:, 0] + c * p[:, 1]], axis=-1)

    def link_poses_at(self, r: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """(F, L, 3) world link midpoint poses for shapes r (F, J) and body-frame poses (F, 3)."""
        r = np.asarray(r, dtype=float).reshape(-1, self.chain.n_joints)
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        lp = link_poses(self.chain, r, self.frame)
        c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        return np.stack(
            [
                poses[:, 0, None] + c * lp.x - s * lp.y,
                poses[:, 1, None] + s * lp.x + c * lp.y,
                lp.angle + poses[:, 2, None],
            ],
            axis=-1,
        )

    def markers_at(self, r: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """(F, n_markers, 2) world markers for shapes r (F, J) and body-frame poses (F, 3)."""
        r = np.asarray(r, dtype=float).reshape(-1, self.chain.n_joints)
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        lp = link_poses(self.chain, r, self.frame)
        p = self._points_from_poses(lp.x, lp.y, lp.angle, self._marker_link, self._marker_s)
        c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        return np.stack(
            [
                poses[:, 0, None] + c * p[..., 0] - s * p[..., 1],
                poses[:, 1, None] + s * p[..., 0] + c * p[..., 1],
            ],
            axis=-1,
        )

    def contacts(
        self, pose: np.ndarray | None = None, r: np.ndarray | None = None, margin: float | None = None
    ) -> ContactSet:
        a, b = self.world_segments(pose, r)
        return find_contacts(
            a,
            b,
            self.half_width,
            self.arena.posts,
            self.arena.post_radius_m,
            self.arena.walls,
            self.margin if margin is None else margin,
        )

    def min_clearance(self) -> float:
        """Smallest clearance between the robot and any obstacle now (inf if no obstacle)."""
        cache, st = self._end_cache, self.state
        here = cache is not None and np.array_equal(cache[0], st.pose) and np.array_equal(cache[1], st.r)
        if cache is not None and here and len(cache[2]):
            # the last step's candidates (gap < margin) are not empty: every other obstacle is farther
            return float(cache[2].gap.min())
        cs = self.contacts(margin=np.inf)
        return float(cs.gap.min()) if len(cs) else float("inf")

    # ----------------------------------------------------------------------- step terms

    def link_velocity_matrix(self, r: np.ndarray) -> np.ndarray:
        """(L, 3, 3 + J): each link's (tangential, normal, angular) velocity per unit (xi, joint rates).

        Link axes (t toward the head, n to the left); the same kinematics as balance.py's terms."""
        out: np.ndarray = self._link_velocity_matrices(np.asarray(r, dtype=float)[None, :])[0]
        return out

    def _link_velocity_matrices(self, shapes: np.ndarray) -> np.ndarray:
        """(S, L, 3, 3 + J): link_velocity_matrix at each of the shapes (S, J), in one chain evaluation."""
        nj, nl = self.chain.n_joints, self.chain.n_links
        poses, v, om = link_shape_jacobian(self.chain, shapes, self.frame)  # (S, L), (S, L, J, 2), (S, L, J)
        c, s = np.cos(poses.angle), np.sin(poses.angle)  # (S, L)
        px, py = poses.x, poses.y
        out = np.zeros((shapes.shape[0], nl, 3, 3 + nj))
        out[:, :, 0, 0], out[:, :, 0, 1], out[:, :, 0, 2] = c, s, s * px - c * py
        out[:, :, 1, 0], out[:, :, 1, 1], out[:, :, 1, 2] = -s, c, c * px + s * py
        out[:, :, 2, 2] = 1.0
        vx, vy = v[..., 0], v[..., 1]  # per unit joint rate
        cj, sj = c[..., None], s[..., None]
        out[:, :, 0, 3:] = cj * vx + sj * vy
        out[:, :, 1, 3:] = cj * vy - sj * vx
        out[:, :, 2, 3:] = om
        return out

    def _gap_jacobian(
        self, cs: ContactSet, r: np.ndarray, b_link: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(m, 3) and (m, J): rate of each contact gap per unit body velocity and per unit joint rate.

        The normal (body frame) times the contact point's velocity, that of a point of its link
        (``b_link``: link_velocity_matrix(r), computed if not given)."""
        c, s = math.cos(self.state.pose[2]), math.sin(self.state.pose[2])
        nx, ny = c * cs.normal[:, 0] + s * cs.normal[:, 1], -s * cs.normal[:, 0] + c * cs.normal[:, 1]
        b = self.link_velocity_matrix(r) if b_link is None else b_link
        k = cs.link_index
        off = 0.5 * self.chain.link_lengths[k] - cs.s  # from the link's midpoint toward its head end
        bk = b[k]  # (m, 3, 3 + J)
        ca, sa = bk[:, 0, 0], bk[:, 0, 1]  # the link's axis (cos, sin) in the body frame
        n_t, n_n = nx * ca + ny * sa, ny * ca - nx * sa
        jac = n_t[:, None] * bk[:, 0, :] + n_n[:, None] * (bk[:, 1, :] + off[:, None] * bk[:, 2, :])
        return jac[:, :3], jac[:, 3:]

    def step_problem(
        self, q_mid: np.ndarray, target: np.ndarray, dt: float, cs: ContactSet | None = None
    ) -> StepProblem:
        """The convex program of a step from the current state (oal_sim.quasistatic).

        ``q_mid`` is the shape at which the ground terms are taken, ``target`` the servos'
        set points at the end of the step (stiff servos: the joint rates), ``cs`` the
        contact candidates (default: those of the current state)."""
        st = self.state
        cs = self.contacts() if cs is None else cs
        if len(cs):  # the ground terms at q_mid, the contact rates at the start shape: one chain evaluation
            b_mid, b_start = self._link_velocity_matrices(np.stack([np.asarray(q_mid, dtype=float), st.r]))
            g_c, h_c = self._gap_jacobian(cs, st.r, b_start)
        else:
            b_mid = self.link_velocity_matrix(q_mid)
            g_c, h_c = np.zeros((0, 3)), np.zeros((0, self.chain.n_joints))
        return StepProblem(
            dt=dt,
            b_link=b_mid,
            offsets=self._offsets,
            coef=self._coef,
            viscous=isinstance(self.ground, ViscousDrag),
            q=st.r.copy(),
            limit=self.limits,
            law=self.servo,
            target=np.asarray(target, dtype=float),
            g_c=g_c,
            h_c=h_c,
            gap=cs.gap,
            compliance=self.compliance,
        )

    # ----------------------------------------------------------------------- stepping

    def step(
        self,
        r: np.ndarray,
        rdot: np.ndarray,
        dt: float,
        r_start: np.ndarray | None = None,
        r_end: np.ndarray | None = None,
    ) -> StepResult:
        """Advance dt seconds with the servos commanded to r (mid-step) moving at rdot.

        ``r_start`` is the command at the start of the step (default r); the
        command at the end, ``r_end`` (default r_start + rdot dt), is the servos' goal, reached by the set
        point
        at most at the speed limit. Stiff servos follow the command exactly (the actual shape
        is r_start at the start of the step, r at its middle).
        """
        r = self._check(r, "r")
        rdot = self._check(rdot, "rdot")
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise WorldError(f"dt must be a finite number of seconds > 0, got {dt!r}")
        r0 = r if r_start is None else self._check(r_start, "r_start")
        st = self.state
        if self.servo.stiff:
            st.setpoint = r0.copy()
            goal = r0 + dt * rdot
        else:
            goal = r0 + dt * rdot if r_end is None else self._check(r_end, "r_end")
            reach = self.speed_limit * dt
            goal = st.setpoint + np.clip(goal - st.setpoint, -reach, reach)
        return self._advance(r0, r, rdot, goal, float(dt), 0)

    def _advance(
        self,
        r0: np.ndarray,
        r_mid: np.ndarray,
        rdot: np.ndarray,
        goal: np.ndarray,
        dt: float,
        depth: int,
        parent_move: float = math.inf,
    ) -> StepResult:
        """One step, or two half steps when its linearisation does not hold (module doc).

        ``parent_move`` is the largest joint turn of the failed step this one halves: a half
        step that turns a joint as far (SNAP_RATIO) is a snap, which no split resolves."""
        st = self.state
        saved = (st.pose.copy(), st.r.copy(), st.setpoint.copy(), st.t, st.xi.copy(), self._end_cache)
        res, ok = self._solve_once(r0, r_mid, rdot, goal, dt)
        if ok:
            return res
        if depth >= MAX_SPLIT_DEPTH and self.servo.stiff:  # a prescribed shape that does not fit
            self.split_steps += 1
            return res
        move = float(np.max(np.abs(res.rdot))) * dt
        snap = move >= SNAP_MIN_RAD and move >= SNAP_RATIO * parent_move and not self.servo.stiff
        if depth >= MAX_SPLIT_DEPTH or snap:
            # no step is short enough: a servo snapped (a quasi-static jump at one instant). Follow
            # the jump in damped moves toward the equilibrium of the same set points, each a
            # fraction of the solved motion, re-linearised where it ends (the time does not advance)
            st.pose, st.r, st.setpoint, st.t, st.xi, self._end_cache = saved
            for _ in range(MAX_SNAP_MOVES):
                res, ok = self._solve_once(r0, r_mid, rdot, goal, dt, damped=True)
                if ok:
                    break
                st.t -= dt  # a damped move takes no time
            else:
                self.split_steps += 1
            if not ok:
                st.t += dt
            return res
        st.pose, st.r, st.setpoint, st.t, st.xi, self._end_cache = saved
        sp0 = st.setpoint.copy()
        h = 0.5 * dt
        half_goal = 0.5 * (sp0 + goal) if not self.servo.stiff else r0 + h * rdot
        self._advance(r0, r0 + 0.5 * (r_mid - r0), rdot, half_goal, h, depth + 1, move)
        r1 = r0 + h * rdot if self.servo.stiff else r0 + (r_mid - r0)
        return self._advance(r1, r1 + 0.5 * (r_mid - r0), rdot, goal, h, depth + 1, move)

    def _solve_once(
        self,
        r0: np.ndarray,
        r_mid: np.ndarray,
        rdot: np.ndarray,
        goal: np.ndarray,
        dt: float,
        damped: bool = False,
    ) -> tuple[StepResult, bool]:
        st = self.state
        law = self.servo
        if law.stiff:
            st.r = r0.copy()
            q_mid, target = r_mid, rdot
        else:
            q_mid, target = st.r + (r_mid - r0), goal
        cache = self._end_cache
        if cache is not None and np.array_equal(cache[0], st.pose) and np.array_equal(cache[1], st.r):
            cs = cache[2]  # the previous step ended here
        else:
            cs = self.contacts()
        m = len(cs)
        prob = self.step_problem(q_mid, target, dt, cs)
        g_c, h_c = prob.g_c, prob.h_c
        try:
            sol = solve_step(prob, self._programs)
            self.solves += 1
        except StepSolveError as exc:
            raise WorldError(f"t={st.t:.4f} s: {exc}") from None
        xi, qd = sol.xi, sol.qd
        force = sol.contact_force
        contact_power = float(force @ (g_c @ xi + h_c @ qd)) if m else 0.0
        move = float(np.max(np.abs(dt * qd)))
        if damped and move > MAX_JOINT_STEP_RAD:  # a fraction of a snap, as far as a step may turn
            frac = MAX_JOINT_STEP_RAD / move
            xi, qd = frac * xi, frac * qd
        pose0 = st.pose.copy()
        st.pose = compose(st.pose, se2_exp(xi, dt))
        st.r = st.r + dt * qd
        st.setpoint = goal.copy() if not law.stiff else r0 + dt * rdot
        st.t += dt
        st.xi = xi
        end = self.contacts()
        self._end_cache = (st.pose.copy(), st.r.copy(), end)
        # the gaps were linearised at the start: accept the step if the end state is out of the
        # obstacles up to the contact springs' depth c * force (+ penetration_tol) and no joint
        # turned more than MAX_JOINT_STEP_RAD (a snap through a yielding servo is split)
        allowed = self.compliance * (force.max() if m else 0.0) + self.penetration_tol
        depth_ok = not len(end) or end.gap.min() >= -allowed
        ok = depth_ok and move <= MAX_JOINT_STEP_RAD
        if damped and not ok and not depth_ok:  # a damped move that penetrates: take a quarter of it
            st.pose = compose(pose0, se2_exp(0.25 * xi, dt))
            st.r = st.r - 0.75 * dt * qd
            self._end_cache = None
        res = StepResult(
            t=st.t,
            pose=st.pose.copy(),
            xi=xi.copy(),
            r=st.r.copy(),
            rdot=qd.copy(),
            command=st.setpoint.copy(),
            contacts=cs,
            force=force,
            active=force > 0.0,
            ground_power=sol.ground_power,
            contact_power=contact_power,
            min_gap=float(cs.gap.min()) if m else float("inf"),
            solver="socp",
            joint_torque_nm=sol.torque.copy(),
            yielding=sol.yielding.copy(),
            servo_power=float(sol.torque @ qd),
        )
        return res, ok

    def set_shape(self, r: np.ndarray) -> None:
        """Put the body in shape r with the servos holding it (set points = r), without moving."""
        a = self._check(r, "r")
        self.state.r = a.copy()
        self.state.setpoint = a.copy()
        self._end_cache = None


# --------------------------------------------------------------------------- batch trials from a gait


@dataclass(frozen=True)
class ShapeDrive:
    """Joint angles of a gait over time: r(t) = e(t) scale r_gait(t / T), with a ramp-in envelope.

    Time t = 0 is the start of cycle 0; with ``ramp_s`` > 0 the trial starts at t = -ramp_s
    from the straight pose and the raised-cosine envelope e = (1 - cos(pi u)) / 2,
    u = (t + ramp_s) / ramp_s, brings the amplitude to full at t = 0 while the phase already
    advances (as the gait generator does; see gait_schedule.py).
    """

    evaluator: object  # oal_gait.gaits.library.GaitEvaluator (joint_angles / joint_rates per phase)
    period_s: float
    amplitude_scale: float = 1.0
    ramp_s: float = 0.0

    def envelope(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        if self.ramp_s <= 0:
            return np.ones_like(t), np.zeros_like(t)
        # the gait generator's own envelope (gait_schedule.raised_cosine), element-wise
        e, de_du = np.vectorize(raised_cosine, otypes=[float, float])((t + self.ramp_s) / self.ramp_s)
        return e, de_du / self.ramp_s

    def angles(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        e, _ = self.envelope(t)
        ev = self.evaluator
        return np.asarray((self.amplitude_scale * e)[..., None] * ev.joint_angles(t / self.period_s))  # type: ignore[attr-defined]

    def rates(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        e, de = self.envelope(t)
        ev = self.evaluator
        r = ev.joint_angles(t / self.period_s)  # type: ignore[attr-defined]
        dr = ev.joint_rates(t / self.period_s) / self.period_s  # type: ignore[attr-defined]
        return np.asarray(self.amplitude_scale * (de[..., None] * r + e[..., None] * dr))


def is_jam(held: bool, d: np.ndarray, body_length: float) -> bool:
    """The world's jam rule for one cycle of displacement d (start_frame_displacement): a servo held at
    its torque limit while the body moved under JAM_DISPLACEMENT_BL and turned under JAM_TURN_RAD."""
    return bool(held and math.hypot(d[0], d[1]) < TrialRecord.JAM_DISPLACEMENT_BL * body_length
                and abs(float(d[2])) < TrialRecord.JAM_TURN_RAD)


@dataclass(frozen=True, eq=False)
class TrialRecord:
    """A simulated trial: per-step states, contacts, and markers at the mocap rate."""

    t: np.ndarray  # (n+1,) times of the states (s), t[0] = start (-ramp_s)
    pose: np.ndarray  # (n+1, 3) world pose of the body frame
    r: np.ndarray  # (n+1, J) actual joint angles
    links: np.ndarray  # (n+1, L, 3) world link midpoint poses
    xi: np.ndarray  # (n, 3) body velocity of each step
    ground_power: np.ndarray  # (n,)
    min_gap: np.ndarray  # (n+1,) exact clearance of each state (inf without obstacles)
    contacts: list[dict[str, np.ndarray]]  # per step: link (1-based), kind, obstacle, force, point (world)
    marker_t: np.ndarray  # (F,) mocap frame times
    markers: np.ndarray  # (F, n_markers, 2) world marker positions
    period_s: float
    cycles: int
    ramp_s: float
    frame: str
    solver_counts: dict[str, int]
    command: np.ndarray | None = None  # (n+1, J) servo set points
    joint_torque: np.ndarray | None = None  # (n, J) servo torque of each step (N m)
    yielding: np.ndarray | None = None  # (n, J) bool, servo at its torque limit
    torque_limit_nm: float = math.inf

    #: a cycle in which the body frame moves less than this (BL) and turns less than
    #: JAM_TURN_RAD while a servo is at its torque limit is a jam
    JAM_DISPLACEMENT_BL = 0.005
    JAM_TURN_RAD = 0.01

    def jammed(self, body_length: float) -> bool:
        """The last cycle went nowhere while some servo gave way at its torque limit."""
        if self.yielding is None or self.cycles < 1:
            return False
        d = self.displacement_per_cycle()[-1]
        k0 = self.cycle_start_index(self.cycles - 1)
        return is_jam(bool(self.yielding[k0:].any()), d, body_length)

    def cycle_start_index(self, k: int) -> int:
        """Index of the state at the start of cycle k (t = k T)."""
        return int(np.argmin(np.abs(self.t - k * self.period_s)))

    def displacement_per_cycle(self) -> np.ndarray:
        """(cycles, 3) body-frame-start displacement of each cycle: forward, lateral (of the start heading),
        rotation."""
        out = np.zeros((self.cycles, 3))
        for k in range(self.cycles):
            out[k] = start_frame_displacement(self.pose[self.cycle_start_index(k)],
                                              self.pose[self.cycle_start_index(k + 1)])
        return out

    def contact_time_fraction(self) -> float:
        """Fraction of the gait cycles' time with at least one force-carrying contact (post or wall)."""
        run = self.t[:-1] >= -1e-12
        touching = np.array([c["force"].size > 0 for c in self.contacts])
        return float(touching[run].mean()) if run.any() else 0.0

    def forward_axis(self) -> np.ndarray:
        """Unit circular mean of the body heading over the gait cycles (trials.metrics.forward_axis)."""
        pose = trial_metrics.PoseSeries(self.t, self.pose[:, :2], self.pose[:, 2])
        return trial_metrics.forward_axis(pose, -1e-12, float(self.t[-1]))

    def post_contact_intervals(self) -> list[tuple[int, int, int]]:
        """(post, first step, last step) of every run of steps in which a post carries force.

        Only runs inside the gait cycles (t >= 0) count; a run still open at the end is kept.
        Runs of consecutive steps (trials.metrics.contact_runs), sorted by start step and post.
        """
        start = int(np.searchsorted(self.t[:-1], -1e-12))
        held = [{int(o) for o in c["obstacle"][c["kind"] == 0]} for c in self.contacts[start:]]
        out = [
            (p, start + i0, start + i1)
            for p in sorted(set().union(*held))
            for i0, i1 in trial_metrics.contact_runs(np.array([p in h for h in held]), self.t[start:-1], 0.0)
        ]
        return sorted(out, key=lambda x: (x[1], x[0]))

    def contact_fraction(self) -> float:
        """tau / T of the post-contact intervals, each lasting its steps' time
        (trials.metrics.tau_over_period)."""
        durations = [float(self.t[k1 + 1] - self.t[k0]) for _, k0, k1 in self.post_contact_intervals()]
        return trial_metrics.tau_over_period(durations, self.period_s)

    def attack_angles(self) -> np.ndarray:
        """Acute angle (rad) between the head link axis and the forward axis at the end of each contact.

        trials.metrics.attack_angle (there the head axis from the midline markers), here from the
        exact contacts and link poses: one value per post-contact interval.
        """
        ends = [k1 for _, _k0, k1 in self.post_contact_intervals()]
        head = self.links[ends, 0, 2]
        return trial_metrics.attack_angle(
            np.stack([np.cos(head), np.sin(head)], axis=-1), self.forward_axis()
        )

    def summary(self, body_length: float) -> dict[str, object]:
        """Numbers of the trial (displacements in BL)."""
        d = self.displacement_per_cycle()
        f = self.forward_axis()
        net = self.pose[-1, :2] - self.pose[self.cycle_start_index(0), :2]
        forces = np.concatenate([c["force"] for c in self.contacts]) if self.contacts else np.zeros(0)
        aa = self.attack_angles()
        finite = self.min_gap[np.isfinite(self.min_gap)]
        tq = self.joint_torque if self.joint_torque is not None else np.zeros(0)
        yl = self.yielding if self.yielding is not None else np.zeros((0, 1), dtype=bool)
        return {
            "cycles": self.cycles,
            "period_s": self.period_s,
            "ramp_s": self.ramp_s,
            "frame": self.frame,
            "steps": len(self.contacts),
            "displacement_per_cycle_bl": (d[:, 0] / body_length).tolist(),
            "lateral_per_cycle_bl": (d[:, 1] / body_length).tolist(),
            "rotation_per_cycle_rad": d[:, 2].tolist(),
            "forward_displacement_bl": float(net @ f / body_length),
            "mean_displacement_per_cycle_bl": float(d[:, 0].mean() / body_length),
            "contact_time_fraction": self.contact_time_fraction(),
            "contact_fraction_tau_over_T": self.contact_fraction(),
            "post_contacts": len(self.post_contact_intervals()),
            "attack_angle_mean_rad": float(aa.mean()) if aa.size else None,
            "max_contact_force": float(forces.max()) if forces.size else 0.0,
            "min_clearance_m": float(finite.min()) if finite.size else None,
            "max_ground_power": float(self.ground_power.max()) if self.ground_power.size else 0.0,
            "turn_per_cycle_rad": float(d[:, 2].mean()),
            "max_joint_angle_rad": float(np.abs(self.r).max()),
            "max_joint_torque_nm": float(np.abs(tq).max()) if tq.size else 0.0,
            "torque_limit_nm": self.torque_limit_nm,
            "yield_step_fraction": float(yl.any(axis=1).mean()) if yl.size else 0.0,
            "max_tracking_error_rad": float(np.abs(self.command - self.r).max())
            if self.command is not None
            else 0.0,
            "jammed": self.jammed(body_length),
            "solver_steps": dict(self.solver_counts),
        }


def simulate_gait(
    world: World,
    drive: ShapeDrive,
    cycles: int,
    steps_per_cycle: int = 200,
    mocap_hz: float = 120.0,
    exact_clearance: bool = True,
    start_phase: float = 0.0,
) -> TrialRecord:
    """Run a batch trial: step the world through the drive's ramp and cycles (exponential midpoint).

    ``start_phase`` (fraction of a cycle in [0, 1)) shifts the drive: the trial starts in the
    gait's shape at that phase and each cycle runs from it (used with no ramp by --post-at).
    """
    if cycles < 1 or steps_per_cycle < 8:
        raise WorldError(f"need cycles >= 1 and steps_per_cycle >= 8, got {cycles}, {steps_per_cycle}")
    if not 0.0 <= start_phase < 1.0:
        raise WorldError(f"start_phase must be in [0, 1), got {start_phase}")
    period = drive.period_s
    dt = period / steps_per_cycle
    n_ramp = int(math.ceil(drive.ramp_s / dt - 1e-9)) if drive.ramp_s > 0 else 0
    t0 = -n_ramp * dt
    n = n_ramp + cycles * steps_per_cycle
    times = t0 + dt * np.arange(n + 1)
    shift = start_phase * period
    mids = times[:-1] + 0.5 * dt
    r_mid, rd_mid = drive.angles(mids + shift), drive.rates(mids + shift)
    r_nodes = drive.angles(times + shift)
    world.set_shape(r_nodes[0])
    world.state.t = float(times[0])
    nj = world.chain.n_joints
    poses = np.zeros((n + 1, 3))
    shapes = np.zeros((n + 1, nj))
    command = np.zeros((n + 1, nj))
    torque = np.zeros((n, nj))
    yielding = np.zeros((n, nj), dtype=bool)
    xis = np.zeros((n, 3))
    power = np.zeros(n)
    gaps = np.full(n + 1, np.inf)
    poses[0], shapes[0], command[0] = world.state.pose, world.state.r, world.state.setpoint
    if exact_clearance:
        gaps[0] = world.min_clearance()
    contacts: list[dict[str, np.ndarray]] = []
    counts: dict[str, int] = {}
    stiff = world.servo.stiff
    for k in range(n):
        # the step's contact geometry is the start state's; its velocity the midpoint's
        res = world.step(r_mid[k], rd_mid[k], dt, r_start=r_nodes[k], r_end=r_nodes[k + 1])
        if stiff:
            world.set_shape(r_nodes[k + 1])
        poses[k + 1], shapes[k + 1], command[k + 1] = world.state.pose, world.state.r, world.state.setpoint
        torque[k], yielding[k] = res.joint_torque_nm, res.yielding
        xis[k], power[k] = res.xi, res.ground_power
        if exact_clearance:
            gaps[k + 1] = world.min_clearance()
        touch = res.force > 0
        cs = res.contacts
        contacts.append(
            {
                "link": cs.link_index[touch] + 1,
                "kind": cs.kind[touch],
                "obstacle": cs.obstacle[touch],
                "force": res.force[touch],
                "point": cs.point[touch],
            }
        )
        counts[res.solver] = counts.get(res.solver, 0) + 1
    counts["yield"] = int(yielding.any(axis=1).sum())
    # markers at the mocap rate: the shape (exact drive for stiff servos, else the actual angles
    # interpolated) and the pose interpolated between steps
    mt = (
        np.arange(math.ceil(times[0] * mocap_hz - 1e-9), math.floor(times[-1] * mocap_hz + 1e-9) + 1)
        / mocap_hz
    )
    mpose = np.stack([np.interp(mt, times, poses[:, i]) for i in range(3)], axis=-1)
    links = world.link_poses_at(shapes, poses)
    if stiff:
        mshape = drive.angles(mt + shift)
    else:
        mshape = np.stack([np.interp(mt, times, shapes[:, j]) for j in range(nj)], axis=-1)
    markers = world.markers_at(mshape, mpose)
    limit = float(np.max(world.servo.tau_limit_nm))
    return TrialRecord(
        t=times,
        pose=poses,
        r=shapes,
        links=links,
        xi=xis,
        ground_power=power,
        min_gap=gaps,
        contacts=contacts,
        marker_t=mt,
        markers=markers,
        period_s=period,
        cycles=cycles,
        ramp_s=n_ramp * dt,
        frame=world.frame.name,
        solver_counts=counts,
        command=command,
        joint_torque=torque,
        yielding=yielding,
        torque_limit_nm=limit,
    )
