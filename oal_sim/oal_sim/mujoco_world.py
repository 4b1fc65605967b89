"""The dynamic engine: the robot of oal_description.mjcf stepped by MuJoCo (issue 22).

The body has mass and inertia, the AX-12A servos are position actuators with their torque
limit and back-EMF damping, the ground is dry Coulomb friction (MuJoCo's elliptic cone with
noslip), posts and walls are rigid and frictionless. The record of a batch trial is the
quasi-static engine's :class:`oal_sim.world.TrialRecord` on the same time grid, so both
engines give the same summary (one metrics home). Settings and their sources: docs/mujoco.md.

The world pose of the body frame (default com-mean) is computed from the root (head link)
pose and the joint angles by the project's chain kinematics; contact clearances are the
quasi-static world's exact geometry (:class:`oal_sim.world.World`, used for geometry only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from oal_description.arena import Arena
from oal_description.chain import world_frame_pose
from oal_description.mjcf import MjcfOptions, link_of_body, robot_mjcf, servo
from oal_description.robot import Robot
from oal_description.urdf import link_boxes
from oal_driver.bus import enforced_limits_rad
from oal_sim.world import ShapeDrive, StepResult, TrialRecord, World, WorldError, WorldState


@dataclass(frozen=True)
class Calibration:
    """Ground sphere depths and the normal forces they give (N), against the weight shares (N)."""

    depth_m: np.ndarray
    force_n: np.ndarray
    weight_n: np.ndarray


class MujocoWorld:
    """The robot among an arena's obstacles in MuJoCo; state = body-frame pose, joint angles, rates."""

    def __init__(
        self,
        robot: Robot,
        arena: Arena,
        *,
        r0: np.ndarray | None = None,
        options: MjcfOptions | None = None,
        frame: str = "com-mean",
        start_pose: tuple[float, float, float] | None = None,
    ) -> None:
        self.robot = robot
        self.arena = arena
        self.options = options or MjcfOptions()
        # the quasi-static world for geometry (frames, markers, exact clearances) and its start checks
        self.geometry = World(robot, arena, "coulomb", r0=r0, frame=frame, start_pose=start_pose)
        self.chain = self.geometry.chain
        self.frame = self.geometry.frame
        self.servo = servo(robot)
        self.calibration = self._calibrate()
        self.xml = robot_mjcf(robot, arena, self.options, self.calibration.depth_m,
                              limits=enforced_limits_rad(robot))  # the URDF's: what the driver enforces
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._root = [int(m.jnt_qposadr[m.joint(n).id]) for n in ("root_x", "root_y", "root_yaw")]
        self._yaw_q = np.array([m.jnt_qposadr[m.joint(j.name).id] for j in robot.yaw_joints])
        self._yaw_v = np.array([m.jnt_dofadr[m.joint(j.name).id] for j in robot.yaw_joints])
        # geom id -> (kind, index, planar link): feet and capsules by body, posts and walls by number
        ng = m.ngeom
        self._geom_kind = np.full(ng, -1)  # 0 post, 1 wall, 2 capsule, 3 foot, 4 ground
        self._geom_index = np.zeros(ng, dtype=int)
        for g in range(ng):
            name = m.geom(g).name
            kind, _, idx = name.rpartition("_")
            if name == "ground":
                self._geom_kind[g] = 4
            elif kind in ("post", "wall", "capsule", "foot"):
                self._geom_kind[g] = {"post": 0, "wall": 1, "capsule": 2, "foot": 3}[kind]
                self._geom_index[g] = int(idx)
        self._geom_link = np.array([link_of_body(int(m.geom_bodyid[g]) - 1) for g in range(ng)])
        self._pose_cache: tuple[np.ndarray, np.ndarray] | None = None
        pose = np.asarray(arena.start_pose if start_pose is None else start_pose, dtype=float)
        r = np.zeros(len(self._yaw_q)) if r0 is None else np.asarray(r0, dtype=float)
        self.set_state(pose, r)

    # ----------------------------------------------------------------------- ground load

    def _calibrate(self) -> Calibration:
        """Depths at which each ground sphere carries its link's weight share (one linear pass).

        The root is planar, so the normal force of a sphere is set by its depth alone (MuJoCo's
        soft contact at constant impedance, no normal velocity): force = c * depth, c measured.
        """
        opts = self.options
        boxes = link_boxes(self.robot)
        n = opts.spheres_per_link
        weight = np.repeat([b.mass * self.robot.physics.gravity_m_s2 / n for b in boxes], n)
        depth0 = np.full(weight.size, 0.25 * opts.sphere_radius_m)
        depth = depth0
        for _ in range(6):  # linear up to the solver's tolerance: a few fixed-point passes
            force = self._foot_forces(
                mujoco.MjModel.from_xml_string(robot_mjcf(self.robot, None, opts, depth))
            )
            if np.allclose(force, weight, rtol=1e-6):
                break
            depth = depth * weight / force
            if np.any(depth >= opts.sphere_radius_m):
                raise WorldError(
                    f"mujoco: ground spheres would sink {depth.max() * 1e3:.2f} mm, more than their radius "
                    f"{opts.sphere_radius_m * 1e3:.1f} mm; raise ground_stiffness"
                )
        else:
            raise WorldError(f"mujoco: ground load calibration off by {np.abs(force / weight - 1).max():.2e}")
        check = force
        return Calibration(depth, check, weight)

    @staticmethod
    def _foot_forces(model: mujoco.MjModel) -> np.ndarray:
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        out = np.zeros(sum(1 for g in range(model.ngeom) if model.geom(g).name.startswith("foot_")))
        f6 = np.zeros(6)
        for i in range(data.ncon):
            c = data.contact[i]
            for g in (int(c.geom1), int(c.geom2)):
                name = model.geom(g).name
                if name.startswith("foot_"):
                    mujoco.mj_contactForce(model, data, i, f6)
                    out[int(name[5:])] += f6[0]
        if np.any(out <= 0):
            raise WorldError("mujoco: a ground sphere does not touch the ground")
        return out

    # ----------------------------------------------------------------------- state

    def set_state(self, pose: np.ndarray, r: np.ndarray, rdot: np.ndarray | None = None) -> None:
        """Put the body frame at world pose ``pose`` in shape r (at rest unless rdot), servos holding r."""
        d = self.data
        r = np.asarray(r, dtype=float)
        head = world_frame_pose(self.chain, r, np.asarray(pose, dtype=float), self.frame, "head")
        d.qpos[:] = 0.0
        d.qvel[:] = 0.0
        d.qpos[self._root] = head
        d.qpos[self._yaw_q] = r
        if rdot is not None:
            d.qvel[self._yaw_v] = rdot
        d.ctrl[:] = r
        d.time = 0.0
        mujoco.mj_forward(self.model, d)
        self.geometry.state.pose = np.asarray(pose, dtype=float).copy()
        self.geometry.set_shape(r)

    @property
    def r(self) -> np.ndarray:
        return np.array(self.data.qpos[self._yaw_q])

    @property
    def rdot(self) -> np.ndarray:
        return np.array(self.data.qvel[self._yaw_v])

    @property
    def pose(self) -> np.ndarray:
        """World pose (x, y, heading) of the body frame (computed once per state)."""
        q = np.array(self.data.qpos)
        if self._pose_cache is None or not np.array_equal(self._pose_cache[0], q):
            head = q[self._root]
            pose = np.asarray(world_frame_pose(self.chain, q[self._yaw_q], head, "head", self.frame))
            self._pose_cache = (q, pose)
        return self._pose_cache[1].copy()

    def joint_torque(self) -> np.ndarray:
        """The servos' output torque (N m): the position loop's (limited) minus the motor's back-EMF drag."""
        return np.array(self.data.actuator_force) - self.servo.damping_nm_s_per_rad * self.rdot

    def yielding(self) -> np.ndarray:
        """The position loop is at its torque limit (the servo gives way)."""
        return np.asarray(np.abs(self.data.actuator_force) >= self.servo.torque_limit_nm * (1 - 1e-9))

    def step(self, setpoint: np.ndarray, n: int = 1) -> None:
        """n physics steps with the servo set points held (rad)."""
        self.data.ctrl[:] = setpoint
        mujoco.mj_step(self.model, self.data, nstep=n)

    def sync_geometry(self) -> None:
        """Copy the state into the geometry world (clearances, markers)."""
        self.geometry.state.pose = self.pose
        self.geometry.set_shape(self.r)

    def obstacle_contacts(self) -> dict[str, np.ndarray]:
        """Force-carrying post and wall contacts now: link (1-based), kind (0 post, 1 wall), obstacle,
        normal force (N), point (world, the middle of the overlap)."""
        d = self.data
        nc = d.ncon
        empty = {
            "link": np.zeros(0, int),
            "kind": np.zeros(0, int),
            "obstacle": np.zeros(0, int),
            "force": np.zeros(0),
            "point": np.zeros((0, 2)),
        }
        if nc == 0:
            return empty
        geom = np.asarray(d.contact.geom[:nc])
        adr = np.asarray(d.contact.efc_address[:nc])
        k1, k2 = self._geom_kind[geom[:, 0]], self._geom_kind[geom[:, 1]]
        obst = ((k1 <= 1) | (k2 <= 1)) & (adr >= 0)
        if not obst.any():
            return empty
        g_obst = np.where(k1[obst] <= 1, geom[obst, 0], geom[obst, 1])
        g_body = np.where(k1[obst] <= 1, geom[obst, 1], geom[obst, 0])
        force = np.asarray(d.efc_force)[adr[obst]]
        touch = force > 0
        return {
            "link": self._geom_link[g_body][touch] + 1,
            "kind": self._geom_kind[g_obst][touch],
            "obstacle": self._geom_index[g_obst][touch],
            "force": force[touch],
            "point": np.asarray(d.contact.pos[:nc])[obst][touch, :2],
        }

    def ground_power(self) -> float:
        """Power of the ground's friction forces on the body (W), <= 0."""
        d = self.data
        nc = d.ncon
        if nc == 0:
            return 0.0
        geom = np.asarray(d.contact.geom[:nc])
        adr = np.asarray(d.contact.efc_address[:nc])
        feet = (self._geom_kind[geom[:, 0]] == 3) | (self._geom_kind[geom[:, 1]] == 3)
        rows = adr[feet & (adr >= 0)]
        rows = np.concatenate([rows + 1, rows + 2])
        return float(np.asarray(d.efc_force)[rows] @ np.asarray(d.efc_vel)[rows])


def _grid(period: float, steps_per_cycle: int, timestep: float) -> tuple[float, int]:
    """Physics step (s) and physics steps per record: the record grid is the quasi-static one."""
    dt_rec = period / steps_per_cycle
    n_sub = max(1, round(dt_rec / timestep))
    return dt_rec / n_sub, n_sub


def simulate_gait_mujoco(
    world: MujocoWorld,
    drive: ShapeDrive,
    cycles: int,
    steps_per_cycle: int = 200,
    mocap_hz: float = 120.0,
    exact_clearance: bool = True,
    start_phase: float = 0.0,
) -> TrialRecord:
    """A batch trial on MuJoCo, recorded on oal_sim.world.simulate_gait's time grid.

    The servo set points follow the drive at every physics step (at its middle); the body starts
    at rest in the drive's first shape at the arena's start pose (the geometry world's).
    """
    if cycles < 1 or steps_per_cycle < 8:
        raise WorldError(f"need cycles >= 1 and steps_per_cycle >= 8, got {cycles}, {steps_per_cycle}")
    if not 0.0 <= start_phase < 1.0:
        raise WorldError(f"start_phase must be in [0, 1), got {start_phase}")
    period = drive.period_s
    dt = period / steps_per_cycle
    ts, n_sub = _grid(period, steps_per_cycle, world.options.timestep_s)
    world.model.opt.timestep = ts
    n_ramp = int(math.ceil(drive.ramp_s / dt - 1e-9)) if drive.ramp_s > 0 else 0
    t0 = -n_ramp * dt
    n = n_ramp + cycles * steps_per_cycle
    times = t0 + dt * np.arange(n + 1)
    shift = start_phase * period
    start = np.asarray(world.geometry.arena.start_pose, dtype=float)
    world.set_state(start, drive.angles(np.array(times[0] + shift)))
    nj = len(world.robot.yaw_joints)
    poses = np.zeros((n + 1, 3))
    shapes = np.zeros((n + 1, nj))
    command = np.zeros((n + 1, nj))
    torque = np.zeros((n, nj))
    yielding = np.zeros((n, nj), dtype=bool)
    power = np.zeros(n)
    gaps = np.full(n + 1, np.inf)
    poses[0], shapes[0], command[0] = world.pose, world.r, world.data.ctrl
    if exact_clearance:
        gaps[0] = world.geometry.min_clearance()
    contacts: list[dict[str, np.ndarray]] = []
    sub_t = (np.arange(n_sub) + 0.5) * ts
    limit = world.servo.torque_limit_nm * (1 - 1e-9)
    for k in range(n):
        setpoints = drive.angles(times[k] + shift + sub_t)
        peak = np.zeros(nj)
        for i in range(n_sub):  # per physics step only the cheap servo figures
            world.step(setpoints[i])
            peak = np.maximum(peak, np.abs(world.data.actuator_force))
        # the record step's end: torques, contacts and the ground's power at that instant; yielding
        # if the position loop reached its limit at any physics step of the record step
        tq, yl, pw = world.joint_torque(), peak >= limit, world.ground_power()
        step_contacts = world.obstacle_contacts()
        poses[k + 1], shapes[k + 1], command[k + 1] = world.pose, world.r, world.data.ctrl
        torque[k], yielding[k], power[k] = tq, yl, pw
        contacts.append(step_contacts)
        if exact_clearance:
            world.sync_geometry()
            gaps[k + 1] = world.geometry.min_clearance()
    d = np.diff(poses, axis=0)
    c, s = np.cos(poses[:-1, 2]), np.sin(poses[:-1, 2])
    xis = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=-1) / dt
    mt = (
        np.arange(math.ceil(times[0] * mocap_hz - 1e-9), math.floor(times[-1] * mocap_hz + 1e-9) + 1)
        / mocap_hz
    )
    mpose = np.stack([np.interp(mt, times, poses[:, i]) for i in range(3)], axis=-1)
    mshape = np.stack([np.interp(mt, times, shapes[:, j]) for j in range(nj)], axis=-1)
    geo = world.geometry
    return TrialRecord(
        t=times,
        pose=poses,
        r=shapes,
        links=geo.link_poses_at(shapes, poses),
        xi=xis,
        ground_power=power,
        min_gap=gaps,
        contacts=contacts,
        marker_t=mt,
        markers=geo.markers_at(mshape, mpose),
        period_s=period,
        cycles=cycles,
        ramp_s=n_ramp * dt,
        frame=world.frame.name,
        solver_counts={"mujoco": n * n_sub, "yield": int(yielding.any(axis=1).sum())},
        command=command,
        joint_torque=torque,
        yielding=yielding,
        torque_limit_nm=world.servo.torque_limit_nm,
    )


def options_with(base: MjcfOptions | None = None, **changes: object) -> MjcfOptions:
    """MjcfOptions with some fields changed (benchmarks and tests)."""
    return replace(base or MjcfOptions(), **changes)  # type: ignore[arg-type]


@dataclass(frozen=True)
class _NotStiff:
    stiff: bool = False


#: a body slower than this everywhere (m/s or rad/s per coordinate) with unchanged set points is at
#: rest: the mock world skips the physics of the interval (an idle stack costs nothing)
REST_SPEED = 1e-6


class MujocoStepper:
    """The MuJoCo world behind the quasi-static world's stepping interface (the mock world's).

    ``step(r_mid, rdot, h, r_start=...)`` runs the physics steps of h seconds with the servo set
    points moving linearly from r_start at rdot (the mock bus's servo positions), and returns a
    :class:`oal_sim.world.StepResult` at the end (contacts are the geometry's candidates, each with
    the MuJoCo normal force on its link and obstacle).
    """

    def __init__(self, world: MujocoWorld) -> None:
        self.mj = world
        self.servo = _NotStiff()
        self.physics_steps = 0
        self.rest_intervals = 0  # intervals skipped: the body at rest, the set points unchanged

    @property
    def state(self) -> WorldState:
        w = self.mj
        return WorldState(t=float(w.data.time), pose=w.pose, r=w.r, setpoint=np.array(w.data.ctrl))

    @state.setter
    def state(self, st: WorldState) -> None:
        self.mj.set_state(st.pose, st.r)

    def set_shape(self, r: np.ndarray) -> None:
        """Put the body in shape r at rest where it is, servos holding r."""
        self.mj.set_state(self.mj.pose, r)

    def markers(self) -> np.ndarray:
        self.mj.sync_geometry()
        return self.mj.geometry.markers()

    def markers_at(self, r: np.ndarray, poses: np.ndarray) -> np.ndarray:
        return self.mj.geometry.markers_at(r, poses)

    def step(self, r_mid: np.ndarray, rdot: np.ndarray, h: float, r_start: np.ndarray | None = None,
             **_: object) -> StepResult:
        w = self.mj
        ts = w.options.timestep_s
        n = max(1, round(h / ts))
        w.model.opt.timestep = h / n
        start = np.asarray(r_mid, dtype=float) - 0.5 * h * np.asarray(rdot) if r_start is None else r_start
        limit = w.servo.torque_limit_nm * (1 - 1e-9)
        peak = np.abs(np.array(w.data.actuator_force))
        resting = (not np.any(rdot) and np.array_equal(start, w.data.ctrl)
                   and float(np.max(np.abs(w.data.qvel))) < REST_SPEED)
        if resting:  # at rest with the set points held: nothing moves (dry friction holds it), no steps
            w.data.time += h
            self.rest_intervals += 1
        else:
            for i in range(n):
                w.step(start + (i + 0.5) * (h / n) * np.asarray(rdot))
                peak = np.maximum(peak, np.abs(w.data.actuator_force))
            self.physics_steps += n
        if not np.all(np.isfinite(w.data.qpos)):
            raise WorldError(f"mujoco: the simulation diverged at t = {w.data.time:.3f} s")
        w.sync_geometry()
        geo = w.geometry
        cs = geo.contacts()
        force = np.zeros(len(cs))
        c = w.obstacle_contacts()
        for link, kind, obst, f in zip(c["link"] - 1, c["kind"], c["obstacle"], c["force"], strict=True):
            hit = np.flatnonzero((cs.link_index == link) & (cs.kind == kind) & (cs.obstacle == obst))
            if hit.size:
                force[hit[np.argmin(cs.gap[hit])]] += f
        return StepResult(
            t=float(w.data.time), pose=w.pose, xi=np.zeros(3), r=w.r, rdot=w.rdot,
            command=np.array(w.data.ctrl), contacts=cs, force=force, active=force > 0,
            ground_power=w.ground_power(), contact_power=0.0,
            min_gap=float(cs.gap.min()) if len(cs) else math.inf, solver="mujoco",
            joint_torque_nm=w.joint_torque(), yielding=peak >= limit,
        )
