"""The quasi-static look-ahead: each candidate gait simulated from the perceived state (issue 20).

``QuasiStaticPredictor(robot, post_map)`` implements oal_control.lookahead.Predictor with the
project's quasi-static world (oal_sim.world: Coulomb ground, robot.yaml's AX-12A servos, rigid posts
of the post map). For each candidate it rebuilds what the generator runs from its published state
(``GaitSchedule.running``), switches as the generator would (``GaitSchedule.switch``: the same
blend), steps the world over the horizon and scores it with the benchmark's own metric (forward
advance per cycle along each cycle's start heading) and the world's jam rule. The world is put back
after each candidate, so every candidate starts from the same state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from oal_control.lookahead import Candidate, LookaheadError, PlanState, Prediction
from oal_description.arena import Arena
from oal_description.chain import start_frame_displacement
from oal_description.robot import Robot
from oal_gait.gaits.library import GaitCatalog
from oal_gait.gaits.schedule import GaitSchedule, Motion, Sample
from oal_sim.world import StepResult, World, is_jam

#: the world's state at t_apply (pose, joint angles, set points, t, xi): where every candidate starts
_Snapshot = tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]


@dataclass(frozen=True)
class LookaheadSettings:
    """The look-ahead's model resolution and horizon."""

    horizon_cycles: float = 1.0  # cycles simulated per candidate
    steps_per_cycle: int = 50  # the world's steps per cycle (the benchmark's)
    elements_per_link: int = 10  # ground-friction elements per link of the look-ahead's world (the world's)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.horizon_cycles) and 0.0 < self.horizon_cycles <= 4.0):
            raise LookaheadError(f"look-ahead: horizon_cycles must be in (0, 4], got {self.horizon_cycles!r}")
        if isinstance(self.steps_per_cycle, bool) or not isinstance(self.steps_per_cycle, int) or (
                self.steps_per_cycle < 8):
            raise LookaheadError(f"look-ahead: steps_per_cycle must be an integer >= 8, got "
                                 f"{self.steps_per_cycle!r}")


class QuasiStaticPredictor:
    """Predicts candidates with the quasi-static world among the known posts (module doc)."""

    def __init__(self, robot: Robot, post_map: Arena, settings: LookaheadSettings | None = None, *,
                 catalog: GaitCatalog | None = None) -> None:
        self.robot = robot
        self._catalog = catalog or GaitCatalog()  # the gait libraries, each file read once (until it changes)
        self.settings = settings or LookaheadSettings()
        self.horizon_cycles = self.settings.horizon_cycles
        self._template = replace(post_map, walls=np.zeros((0, 2, 2)))
        self._worlds: dict[bytes, World] = {}
        self._motions: dict[tuple[str, float], Motion] = {}
        self.solves = 0  # world step programs solved by all predictions (the cost)

    def _motion(self, name: str, period_s: float) -> Motion:
        key = (name, float(period_s))
        if key not in self._motions:
            self._motions[key] = Motion.make(self._catalog.find_gait(name), period_s)
        return self._motions[key]

    def _world(self, posts: np.ndarray) -> World:
        key = np.ascontiguousarray(posts, dtype=float).tobytes()
        world = self._worlds.get(key)
        if world is None:
            if len(self._worlds) >= 4:
                self._worlds.pop(next(iter(self._worlds)))
            arena = replace(self._template, posts=np.asarray(posts, dtype=float).reshape(-1, 2))
            world = World(self.robot, arena, start_tol_m=math.inf,
                          elements_per_link=self.settings.elements_per_link)
            self._worlds[key] = world
        return world

    def predict(self, state: PlanState, candidates: list[Candidate | None], *,
                delay_s: float = 0.0) -> list[Prediction]:
        """One prediction per candidate (None: stay on the running gait), each switched in at
        ``state.t + delay_s`` from the state the running schedule is predicted to reach then."""
        world, start, t_apply = self._prepare(state, delay_s)
        spc = self.settings.steps_per_cycle
        n = max(1, int(round(self.horizon_cycles * spc)))
        dt = state.period_s / spc
        out = []
        for cand in candidates:
            sched = self._running(state, world)
            if cand is not None:
                sched.switch(self._motion(cand.gait, state.period_s), t_apply, phase=cand.phase,
                             direction=cand.direction)
            pose, r, setpoint, t, xi = start
            world.state.pose, world.state.r, world.state.setpoint = pose.copy(), r.copy(), setpoint.copy()
            world.state.t, world.state.xi = t, xi.copy()
            out.append(self._run(world, sched, t_apply, n, dt, spc))
        return out

    def predict_stay(self, state: PlanState, delay_s: float) -> tuple[np.ndarray, np.ndarray, float]:
        """The predicted world state (pose (3,), joint angles, t) at ``state.t + delay_s`` staying on the
        running schedule: where every candidate of ``predict(..., delay_s=...)`` starts."""
        _, start, t_apply = self._prepare(state, delay_s)
        return start[0].copy(), start[1].copy(), t_apply

    def _running(self, state: PlanState, world: World) -> GaitSchedule:
        """What the generator runs from state.t: the running gait, or, within a period of its last switch,
        that switch rebuilt (the previous gait running, switched at its t: the same blend)."""
        bf, period = state.blend_from, state.period_s
        if bf is None:
            return GaitSchedule.running(self._motion(state.gait, period), state.t,
                                        phase=state.gait_phase % 1.0, direction=state.direction,
                                        speed_limit_rad_s=world.speed_limit)
        sched = GaitSchedule.running(self._motion(bf.gait, period), bf.t, phase=bf.gait_phase % 1.0,
                                     direction=bf.direction, speed_limit_rad_s=world.speed_limit)
        entry = (state.gait_phase - state.direction * (state.t - bf.t) / period) % 1.0
        sched.switch(self._motion(state.gait, period), bf.t, phase=0.0 if entry >= 1.0 else entry,
                     direction=state.direction)
        return sched

    def _prepare(self, state: PlanState, delay_s: float) -> tuple[World, _Snapshot, float]:
        """The world put in the perceived state and stepped on the running schedule over the planning
        latency (steps of the look-ahead's dt, the last one shortened to land on t_apply)."""
        if not (math.isfinite(state.period_s) and state.period_s > 0):
            raise LookaheadError(f"look-ahead: the gait period must be > 0 s, got {state.period_s!r}")
        if not (isinstance(delay_s, int | float) and math.isfinite(delay_s) and delay_s >= 0):
            raise LookaheadError(f"look-ahead: delay_s must be a finite number >= 0 s, got {delay_s!r}")
        world = self._world(state.posts)
        world.set_shape(np.asarray(state.shape, dtype=float))
        world.state.pose = np.asarray(state.pose, dtype=float).copy()
        world.state.t = float(state.t)
        world.state.xi = np.zeros(3)
        t_apply = float(state.t) + float(delay_s)
        if delay_s > 0:
            sched = self._running(state, world)
            dt = state.period_s / self.settings.steps_per_cycle
            s0 = world.solves
            m = max(1, int(math.ceil(delay_s / dt - 1e-9)))
            sb: Sample | None = None
            for k in range(m):
                ta, tb = state.t + k * dt, min(state.t + (k + 1) * dt, t_apply)
                _, sb = step_schedule(world, sched, ta, tb, tb - ta, sb)
            self.solves += world.solves - s0
            world.state.t = t_apply
        st = world.state
        return world, (st.pose.copy(), st.r.copy(), st.setpoint.copy(), st.t, st.xi.copy()), t_apply

    def _run(self, world: World, sched: GaitSchedule, t0: float, n: int, dt: float,
             spc: int) -> Prediction:
        s0 = world.solves
        start = world.state.pose.copy()
        pose0 = start
        total, held, last = 0.0, False, start
        sb: Sample | None = None
        for k in range(n):
            res, sb = step_schedule(world, sched, t0 + k * dt, t0 + (k + 1) * dt, dt, sb)
            held = held or bool(res.yielding.any())
            if (k + 1) % spc == 0 or k == n - 1:
                total += float(start_frame_displacement(start, world.state.pose)[0])
                last, start = start, world.state.pose.copy()
        self.solves += world.solves - s0
        bl = self.robot.body_length_m
        jammed = is_jam(held, start_frame_displacement(last, world.state.pose), bl)
        turn = float(world.state.pose[2] - pose0[2])
        return Prediction(forward_bl=total / bl / max(self.horizon_cycles, n / spc), turn_rad=turn,
                          jammed=jammed)


def step_schedule(world: World, sched: GaitSchedule, ta: float, tb: float, dt: float,
                  start: Sample | None = None) -> tuple[StepResult, Sample]:
    """One world step of dt seconds from ta to tb commanded by the schedule (mid-step command, end-step
    goal), as the batch closed loop and the look-ahead both step; with the schedule's sample at tb.
    ``start``: the previous step's end sample, used when it is at ta (the schedule unchanged since)."""
    sa = start if start is not None and start.t == ta else sched.sample(ta)
    sm, sb = sched.sample(0.5 * (ta + tb)), sched.sample(tb)
    return world.step(sm.positions, sm.velocities, dt, r_start=sa.positions, r_end=sb.positions), sb


def make_predictor(robot: Robot, post_map: Arena) -> QuasiStaticPredictor:
    """The ``quasistatic`` entry point of ``oal.predictors`` (the controller node loads it by name)."""
    return QuasiStaticPredictor(robot, post_map)

