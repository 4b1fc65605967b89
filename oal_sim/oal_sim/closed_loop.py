"""The batch closed loop: the quasi-static world driven by the gait generator's schedule, the controller
deciding from what its perception makes of the world (issue 20).

Every step: the world steps to the schedule's command (oal_gait.gaits.schedule.GaitSchedule, the gait
generator's own clock, ramp and switch), then the controller is fed what a lab would measure -- lab
mode: the world's marker midline (robot.yaml's marker layout, optional mocap noise and dropouts);
proprioceptive mode: the servos' goal and present position and the present load the AX-12A would
report for the world's servo torques (oal_driver.mock.load_register) -- and the gait state; a request
it returns is applied by ``GaitSchedule.switch`` at its ``t_apply`` (the first step at or after it:
at once for the atlas, the stated planning latency later for the look-ahead), as the controller node
does.
The record is the open-loop trial's (oal_sim.world.TrialRecord: same summary) plus the decisions.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from oal_control.atlas import Atlas, AtlasError, load_atlas
from oal_control.controller import Controller, ControllerError, DecisionSettings
from oal_control.decision import GaitRequest
from oal_control.lookahead import LookaheadError, Predictor
from oal_control.perception.lab import PostMapError, load_post_map
from oal_control.perception.proprio import ProprioSettings
from oal_control.plan_log import LoggedPredictor, PlanLog, PlanLogError
from oal_description.arena import Arena
from oal_description.robot import Robot
from oal_driver.mock.load_register import LoadRegisterModel, load_noise
from oal_gait.gaits.library import GaitCatalog
from oal_gait.gaits.schedule import GaitSchedule, Motion
from oal_sim.lookahead import LookaheadSettings, QuasiStaticPredictor, step_schedule
from oal_sim.world import TrialRecord, World


class ClosedLoopError(ValueError):
    """Bad closed-loop input (cycles, steps, dropout intervals, noise); one line says what."""


@dataclass(frozen=True)
class ClosedLoopConfig:
    """How a closed-loop trial runs (the open-loop trial's protocol: half-period ramp, then cycles)."""

    period_s: float = 16.0
    cycles: int = 3
    steps_per_cycle: int = 100
    start_gait: str = "head_contact_left_ellipse"
    start_phase: float = 0.0  # fraction of the cycle the ramp leads into
    ramp: bool = True  # False: start in the gait's shape at start_phase at t = 0 (as --post-at), no ramp
    ramp_s: float | None = None  # the ramp's length (s, rounded up to whole steps); None = half a period
    mocap_noise_m: float = 0.0  # sd of each marker coordinate (lab mode)
    dropouts: tuple[tuple[float, float], ...] = ()  # (t0, t1) s without mocap (lab mode)
    load_noise: bool = True  # the present-load noise, offset and dead band of config (proprio mode)
    midline_every: int = 12  # lab mode: a midline every this many steps and at every decision point
    seed: int = 0  # noise generators

    def __post_init__(self) -> None:
        if isinstance(self.cycles, bool) or not isinstance(self.cycles, int) or self.cycles < 1:
            raise ClosedLoopError(f"closed loop: cycles must be an integer >= 1, got {self.cycles!r}")
        if self.midline_every < 1:
            raise ClosedLoopError(f"closed loop: midline_every must be >= 1, got {self.midline_every}")
        if self.steps_per_cycle < 8:
            raise ClosedLoopError(f"closed loop: steps_per_cycle must be >= 8, got {self.steps_per_cycle}")
        if not (math.isfinite(self.period_s) and self.period_s > 0):
            raise ClosedLoopError(f"closed loop: period_s must be > 0, got {self.period_s}")
        if self.ramp_s is not None and not (math.isfinite(self.ramp_s) and self.ramp_s > 0):
            raise ClosedLoopError(f"closed loop: ramp_s must be > 0 s or None (half a period), got "
                                  f"{self.ramp_s}")
        if not 0.0 <= self.start_phase < 1.0:
            raise ClosedLoopError(f"closed loop: start_phase must be in [0, 1), got {self.start_phase}")
        if not (math.isfinite(self.mocap_noise_m) and self.mocap_noise_m >= 0):
            raise ClosedLoopError(f"closed loop: mocap_noise_m must be >= 0, got {self.mocap_noise_m}")
        for a, b in self.dropouts:
            if not (math.isfinite(a) and math.isfinite(b) and a < b):
                raise ClosedLoopError(f"closed loop: a dropout needs t0 < t1 (s), got ({a}, {b})")


@dataclass
class ClosedLoopRun:
    """A closed-loop trial: the world's record, the controller's decisions and what the schedule said."""

    record: TrialRecord
    decisions: list[GaitRequest]
    switches: list[str]
    decision_ms: list[float] = field(default_factory=list)  # wall time of each decide() that decided
    fallback_steps: int = 0  # steps at which the controller reported an open-loop fallback
    planner: str = "atlas"  # the controller's planner
    lookahead_solves: int = 0  # world step programs the look-ahead solved (its cost; 0 for the atlas)
    applied_t: list[float] = field(default_factory=list)  # s, when each switch was applied (the
    # decision's t, or its t_apply after the look-ahead's planning latency)
    skipped: int = 0  # decision points skipped while a request waited for its t_apply

    def summary(self, body_length: float) -> dict[str, Any]:
        out = self.record.summary(body_length)
        ms = np.array(self.decision_ms) if self.decision_ms else np.zeros(1)
        out.update({
            "decisions": [{"t": d.t, "t_apply": d.apply_at, "gait": d.gait, "phase_rad": d.phase,
                           "direction": d.direction, "reason": d.reason} for d in self.decisions],
            "switches": list(self.switches),
            "switches_applied_t": list(self.applied_t),
            "decision_points_skipped": self.skipped,
            "decision_ms_max": float(ms.max()),
            "decision_ms_mean": float(ms.mean()),
            "fallback_steps": self.fallback_steps,
            "planner": self.planner,
            "lookahead_solves": self.lookahead_solves,
        })
        return out


def run_closed_loop(world: World, controller: Controller | None, cfg: ClosedLoopConfig) -> ClosedLoopRun:
    """Run a closed-loop trial from the straight pose: ramp (half a period unless ``cfg.ramp_s``), then
    ``cfg.cycles`` cycles.
    ``controller`` None: the start gait open loop on the same schedule, steps and record (the floor of a
    ROS-against-batch comparison: no decision at all)."""
    robot = world.robot
    period, spc = cfg.period_s, cfg.steps_per_cycle
    dt = period / spc
    ramp_s = 0.5 * period if cfg.ramp_s is None else cfg.ramp_s
    n_ramp = int(math.ceil(ramp_s / dt - 1e-9))
    t0 = -n_ramp * dt
    n = (n_ramp if cfg.ramp else 0) + cfg.cycles * spc
    times = (t0 if cfg.ramp else 0.0) + dt * np.arange(n + 1)
    motions: dict[str, Motion] = {}
    catalog = GaitCatalog()

    def motion(name: str) -> Motion:
        if name not in motions:
            motions[name] = Motion.make(catalog.find_gait(name), period)
        return motions[name]

    sched = GaitSchedule(motion(cfg.start_gait), cycles=cfg.cycles, ramp_s=n_ramp * dt,
                         speed_limit_rad_s=world.speed_limit)
    sched.switch(motion(cfg.start_gait), t0, phase=cfg.start_phase, direction=1)
    ok, msg = sched.start(t0)
    if not ok:
        raise ClosedLoopError(f"closed loop: the schedule did not start: {msg}")
    rng = np.random.default_rng([20, cfg.seed])
    loads = LoadRegisterModel.for_robot(robot, load_noise() if cfg.load_noise else None, seed=cfg.seed)
    world.set_shape(sched.sample(times[0]).positions)
    world.state.t = float(times[0])
    nj = world.chain.n_joints
    poses, shapes, command = np.zeros((n + 1, 3)), np.zeros((n + 1, nj)), np.zeros((n + 1, nj))
    torque, yielding = np.zeros((n, nj)), np.zeros((n, nj), dtype=bool)
    xis, power, gaps = np.zeros((n, 3)), np.zeros(n), np.full(n + 1, np.inf)
    markers = np.zeros((n + 1, len(robot.marker_s_m), 2))
    poses[0], shapes[0], command[0] = world.state.pose, world.state.r, world.state.setpoint
    markers[0] = world.markers()
    contacts: list[dict[str, np.ndarray]] = []
    decisions: list[GaitRequest] = []
    switches: list[str] = []
    decision_ms: list[float] = []
    fallback = 0
    counts: dict[str, int] = {}
    per_cycle = controller.settings.decisions_per_cycle if controller is not None else 1
    tick, clock = None, 0.0
    pending: GaitRequest | None = None  # a decided request waiting for its t_apply
    applied_t: list[float] = []  # when each switch was applied (s)
    skipped = 0  # decision points skipped while a request waited for its t_apply
    for k in range(n):
        ta, tb = float(times[k]), float(times[k + 1])
        res, sb = step_schedule(world, sched, ta, tb, dt)
        poses[k + 1], shapes[k + 1], command[k + 1] = world.state.pose, world.state.r, world.state.setpoint
        torque[k], yielding[k] = res.joint_torque_nm, res.yielding
        xis[k], power[k] = res.xi, res.ground_power
        markers[k + 1] = world.markers()
        touch = res.force > 0
        cs = res.contacts
        contacts.append({"link": cs.link_index[touch] + 1, "kind": cs.kind[touch],
                         "obstacle": cs.obstacle[touch], "force": res.force[touch], "point": cs.point[touch]})
        counts[res.solver] = counts.get(res.solver, 0) + 1
        if pending is not None and tb >= pending.apply_at - 1e-9:
            # the look-ahead's request at its t_apply (the first step at or after it), as the node sends
            # it when the generator's clock reaches t_apply; the controller then sees the switched state
            switches.append(sched.switch(motion(pending.gait), tb, phase=pending.phase_cycles,
                                         direction=pending.direction))
            applied_t.append(tb)
            pending = None
            sb = sched.sample(tb)
        if controller is None:
            continue
        # what the controller senses at tb (lab: the marker fit is the cost, so a midline every
        # midline_every steps and at each decision point of the clock)
        new_tick = sb.cycle * per_cycle + int(math.floor(sb.phase * per_cycle + 1e-9))
        at_tick = new_tick != tick or sb.phase < clock - 1e-9  # as the controller counts (a wrap too)
        tick, clock = new_tick, sb.phase
        if controller.mode == "lab" and (at_tick or k % cfg.midline_every == 0):
            xy = markers[k + 1] + (rng.normal(0.0, cfg.mocap_noise_m, markers[k + 1].shape)
                                   if cfg.mocap_noise_m > 0 else 0.0)
            seen = not any(a <= tb < b for a, b in cfg.dropouts)
            controller.on_midline(tb, xy, seen)
        elif controller.mode != "lab":
            controller.on_joints(tb, sb.positions, world.state.r, loads.effort_nm(res.joint_torque_nm))
        controller.on_gait_state(tb, sb.gait, sb.cycle, sb.phase, sb.running,
                                 gait_phase=sb.phase if sb.gait_phase is None else sb.gait_phase,
                                 direction=sb.direction, period_s=sb.period_s)
        c0 = time.perf_counter()
        req = None
        if pending is not None:  # one look-ahead at a time: a point before its t_apply is skipped
            skipped += controller.skip()
        elif k < n - 1:  # the trial ends here: nothing to decide
            req = controller.decide(tb)
        if req is not None:
            decision_ms.append(1e3 * (time.perf_counter() - c0))
            decisions.append(req)
            if req.apply_at > tb + 1e-9:
                pending = req  # applied at the first step with tb >= t_apply (above)
            else:
                switches.append(sched.switch(motion(req.gait), tb, phase=req.phase_cycles,
                                             direction=req.direction))
                applied_t.append(tb)
        if controller.status()["state"].startswith("fallback"):
            fallback += 1
    counts["yield"] = int(yielding.any(axis=1).sum())
    rec = TrialRecord(
        t=times, pose=poses, r=shapes, links=world.link_poses_at(shapes, poses), xi=xis, ground_power=power,
        min_gap=gaps, contacts=contacts, marker_t=times.copy(), markers=markers, period_s=period,
        cycles=cfg.cycles, ramp_s=n_ramp * dt if cfg.ramp else 0.0, frame=world.frame.name,
        solver_counts=counts, command=command, joint_torque=torque, yielding=yielding,
        torque_limit_nm=float(np.max(world.servo.tau_limit_nm)),
    )
    pred = controller.predictor if controller is not None else None
    solves = int(getattr(pred, "solves", 0)) if pred is not None else 0
    planner = controller.settings.planner if controller is not None else "none"
    return ClosedLoopRun(rec, decisions, switches, decision_ms, fallback, planner, solves, applied_t, skipped)


def closed_loop_trial(robot: Robot, world: World, mode: str, start_gait: str, period_s: float, cycles: int,
                      steps_per_cycle: int, start_phase: float, *, ramp: bool = True,
                      post_map: str | Path | None = None, atlas: str | Path | Atlas | None = None,
                      mocap_noise_m: float = 0.0, settings: DecisionSettings | None = None,
                      dropouts: tuple[tuple[float, float], ...] = (), seed: int = 0,
                      planner: str | None = None,
                      lookahead: LookaheadSettings | None = None,
                      plan_log: str | Path | None = None) -> ClosedLoopRun:
    """A closed-loop trial in the world's arena; the post map is the arena's posts unless a file is given.
    ``planner`` (default: the settings'): "atlas" or "lookahead" (oal_sim.lookahead, the quasi-static world
    among the post map's posts in lab mode, the sensed posts in proprioceptive mode).

    ``plan_log``: the look-ahead's plans written to this JSON-lines file (oal_control.plan_log), the
    record the controller node writes, to lay the two side by side.

    Bad input (mode, post map, atlas, settings, planner) raises ClosedLoopError with one line."""
    try:
        pm: Arena | None = None
        if mode == "lab":
            pm = load_post_map(post_map, robot) if post_map is not None else replace(
                world.arena, walls=np.zeros((0, 2, 2)))
        at = atlas if isinstance(atlas, Atlas) else load_atlas(atlas)
        # no settings: the planner's as the node runs it (DecisionSettings.for_planner)
        st = settings if settings is not None else DecisionSettings.for_planner(planner or "atlas")
        if planner is not None and planner != st.planner:
            st = replace(st, planner=planner)
        predictor: Predictor | None = None
        if st.planner == "lookahead":
            known = pm if pm is not None else replace(world.arena, posts=np.zeros((0, 2)),
                                                      walls=np.zeros((0, 2, 2)))
            predictor = QuasiStaticPredictor(robot, known, lookahead or LookaheadSettings(
                steps_per_cycle=steps_per_cycle))
            if plan_log is not None:
                predictor = LoggedPredictor(predictor, PlanLog(plan_log, "batch"))
        # joint states come once per simulation step here: they are stale only after more than 1.5 steps
        dt = period_s / steps_per_cycle
        proprio = ProprioSettings(stale_s=max(ProprioSettings().stale_s, 1.5 * dt))
        controller = Controller(robot, st, pm, mode, atlas=at, proprio_settings=proprio, predictor=predictor)
        if isinstance(predictor, LoggedPredictor):
            predictor.controller = controller  # the records carry the controller's tick and clock
        cfg = ClosedLoopConfig(period_s=period_s, cycles=cycles, steps_per_cycle=steps_per_cycle,
                               start_gait=start_gait, start_phase=start_phase, ramp=ramp,
                               mocap_noise_m=mocap_noise_m, dropouts=dropouts, seed=seed)
    except (ControllerError, PostMapError, AtlasError, LookaheadError, PlanLogError) as exc:
        raise ClosedLoopError(str(exc)) from None
    try:
        return run_closed_loop(world, controller, cfg)
    finally:
        if isinstance(predictor, LoggedPredictor):
            predictor.log.close()
