"""The closed-loop controller (Contract 2): perception in, gait requests out.

``Controller(robot, settings, post_map, mode)`` is fed the midline (lab mode) or the joint states
(proprioceptive mode) and the gait generator's state; ``decide(t)`` returns a
:class:`~oal_control.decision.GaitRequest` at its decision points (every half cycle of the
generator's cycle clock) and None otherwise. The same object runs in the batch closed loop
(oal_sim.closed_loop) and in the controller node.

At a decision point it places the posts it knows in the body's marker frame (lab: the post map;
proprioception: a post beside each sensed contact), asks the atlas (oal_control.atlas) what one cycle
of every candidate gait entered at every atlas phase would do with them, and switches when the best
beats staying with the running gait by ``switch_margin_bl``; with no post within the atlas's grid it
steers toward the nearest post ahead. Recovery (Wang et al. 2023): a cycle without progress (lab) or a
frontal head contact (lab) / a head contact held a whole cycle (proprioception) reverses the wave for
``recovery_cycles``. Stale perception: open loop on ``open_loop_gait``, said in status(). Design and
figures: docs/closed-loop.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from oal_control.atlas import Atlas, AtlasError, load_atlas, marker_frame, to_frame
from oal_control.decision import GaitRequest
from oal_control.lookahead import BlendFrom, Candidate, LookaheadJob, PlanState, Prediction, Predictor
from oal_control.perception.lab import LabPerception
from oal_control.perception.proprio import ProprioPerception, ProprioSettings
from oal_control.perception.types import Percept
from oal_description.arena import Arena
from oal_description.chain import Chain, link_segments
from oal_description.robot import Robot
from oal_gait.gaits.library import GaitCatalog
from oal_gait.gaits.min_period import BelowMinPeriodError, check_period
from oal_tracking.midline import markers_on_chain

MODES = ("lab", "proprioceptive")
PLANNERS = ("atlas", "lookahead")
_ENTRY_GRID = np.arange(64) / 64.0  # gait phases searched for the entry nearest the body's shape
#: The look-ahead's candidate gaits: the libraries' distinct open-loop gaits (the benchmark's set).
LOOKAHEAD_GAITS = (
    "head_contact_left_ellipse", "refined_link1_left", "refined_link1_right", "refined_link2_left",
    "refined_link2_right", "refined_link3_left", "refined_link3_right", "travelling_wave", "sparse_ellipse",
    "arena_sparse", "arena_dense",
)
TWO_PI = 2.0 * math.pi
NO_PERCEPTION = "open loop, no perception yet"
MAX_DELAY_CYCLES = 2.0  # the longest planning latency a look-ahead may state (cycles)
SWITCH_PHASE_JUMP = 0.02  # cycles: a gait phase this far off its clock between two states is a switch


def wrap_cycles(phase_cycles: float) -> float:
    """A phase in cycles wrapped into [0, 1) (a float modulo can round up to 1.0)."""
    ph = phase_cycles % 1.0
    return 0.0 if ph >= 1.0 else ph


def _phase_rad(phase_cycles: float) -> float:
    """A gait phase in cycles as the request's angle in [0, 2 pi) (rad)."""
    ph = wrap_cycles(phase_cycles) * TWO_PI
    return 0.0 if ph >= TWO_PI else ph


class ControllerError(ValueError):
    """Bad controller input (unknown mode, missing post map, bad settings); one line says what."""


@dataclass(frozen=True)
class DecisionSettings:
    """How the controller decides (see the module doc; figures in docs/closed-loop.md)."""

    open_loop_gait: str = "head_contact_left_ellipse"  # the fallback gait (no usable perception)
    stale_s: float = 0.5  # s: perception older than this is a dropout -> open loop
    decisions_per_cycle: int = 1  # decision points per cycle of the generator's clock
    switch_margin_bl: float = 0.05  # a switch must promise this much more per cycle than staying
    jam_penalty_bl: float = 0.2  # score lost by a cycle the atlas marks jammed
    steer_bl_per_rad: float = 0.05  # no post in reach: score per rad turned toward the nearest post ahead
    no_progress_bl: float = 0.02  # lab: a cycle advancing less than this (BL) triggers a reversal
    recovery_cycles: float = 0.5  # cycles the reversed wave runs before deciding again
    frontal_deg: float = 45.0  # lab: a head contact within this angle of the head's axis is detrimental
    dense_posts: int = 12  # this many known posts within the atlas grid: a dense field, travelling wave
    dense_gait: str = "travelling_wave"  # the gait of dense fields (the paper's Results D)
    planner: str = "atlas"  # "atlas" (one-post table) or "lookahead" (a predictor simulates candidates)
    lookahead_gaits: tuple[str, ...] = LOOKAHEAD_GAITS  # candidates of the look-ahead
    lookahead_phases: tuple[float, ...] = (0.0, 0.5)  # entry phases (fractions of a cycle) of each
    lookahead_margin_bl: float = 0.05  # a switch must be predicted this much better than staying
    lookahead_entry: str = "phases"  # "phases": each gait at every lookahead_phases; "nearest": each gait at
    # the one phase whose shape is nearest the body's (the shortest blend)
    lookahead_allow_below_min_period: bool = False  # False: candidates only among the gaits whose measured
    # min_period_s (issue 22) the running period meets, the gaits the generator accepts by default
    lookahead_hold_cycles: float = 0.0  # a look-ahead switch runs this long (cycles) before the next
    # look-ahead decision: the span it was judged over (0: decide again at the next decision point)
    lookahead_home: bool = True  # staying predicted to advance less than no_progress_bl and no candidate
    # beating it by the margin: back to the home gait (the trial's first) when predicted no worse than staying
    lookahead_delay_cycles: float | None = None  # the planning latency (cycles): a look-ahead decided at t
    # is applied at t + this x period, planned from the state predicted then; None = one decision
    # interval (1 / decisions_per_cycle); 0 = applied at the decision instant (the batch upper bound)

    @classmethod
    def for_planner(cls, planner: str) -> DecisionSettings:
        """A planner's settings as the benchmark and the node run it: the atlas decides once per cycle,
        the look-ahead twice (a half-cycle receding horizon; docs/closed-loop.md)."""
        return cls(planner=planner, decisions_per_cycle=2 if planner == "lookahead" else 1)

    @property
    def delay_cycles(self) -> float:
        """The look-ahead's planning latency in cycles (lookahead_delay_cycles, default one interval)."""
        d = self.lookahead_delay_cycles
        return 1.0 / self.decisions_per_cycle if d is None else float(d)

    def __post_init__(self) -> None:
        d = self.lookahead_delay_cycles
        if d is not None and (isinstance(d, bool) or not isinstance(d, int | float) or not math.isfinite(d)
                              or not 0.0 <= d <= MAX_DELAY_CYCLES):
            raise ControllerError(f"decision settings: lookahead_delay_cycles must be a number of cycles in "
                                  f"[0, {MAX_DELAY_CYCLES:g}] (0 = no latency) or None (one decision "
                                  f"interval), got {d!r}")
        for name in ("stale_s", "switch_margin_bl", "jam_penalty_bl", "steer_bl_per_rad", "no_progress_bl",
                     "recovery_cycles", "frontal_deg", "lookahead_hold_cycles"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise ControllerError(f"decision settings: {name} must be a finite number >= 0, got {v!r}")
        if self.planner not in PLANNERS:
            raise ControllerError(f"decision settings: planner must be one of {', '.join(PLANNERS)}, got "
                                  f"{self.planner!r}")
        if not self.lookahead_gaits or any(not isinstance(g, str) or not g for g in self.lookahead_gaits):
            raise ControllerError(f"decision settings: lookahead_gaits must be gait names, got "
                                  f"{self.lookahead_gaits!r}")
        if not self.lookahead_phases or any(not (isinstance(p, int | float) and 0.0 <= p < 1.0)
                                            for p in self.lookahead_phases):
            raise ControllerError(f"decision settings: lookahead_phases must be fractions in [0, 1), got "
                                  f"{self.lookahead_phases!r}")
        if self.lookahead_entry not in ("phases", "nearest"):
            raise ControllerError(f"decision settings: lookahead_entry must be 'phases' or 'nearest', got "
                                  f"{self.lookahead_entry!r}")
        if not (math.isfinite(self.lookahead_margin_bl) and self.lookahead_margin_bl >= 0):
            raise ControllerError(f"decision settings: lookahead_margin_bl must be >= 0, got "
                                  f"{self.lookahead_margin_bl!r}")
        for name in ("decisions_per_cycle", "dense_posts"):
            d = getattr(self, name)
            if isinstance(d, bool) or not isinstance(d, int) or d < 1:
                raise ControllerError(f"decision settings: {name} must be an integer >= 1, got {d!r}")


class Controller:
    """Chooses gait, phase and wave direction from what perception reports (see module doc)."""

    def __init__(self, robot: Robot, settings: DecisionSettings, post_map: Arena | None, mode: str, *,
                 atlas: Atlas | None = None, proprio_settings: ProprioSettings | None = None,
                 predictor: Predictor | None = None, defer_lookahead: bool = False) -> None:
        if mode not in MODES:
            raise ControllerError(f"controller mode must be one of {', '.join(MODES)}, got {mode!r}")
        if mode == "lab" and post_map is None:
            raise ControllerError("controller mode 'lab' needs a post map (an arena file of the posts)")
        try:
            self.atlas = atlas if atlas is not None else load_atlas()
            self._open_index = self.atlas.gait_index(settings.open_loop_gait)
            self._dense_index = self.atlas.gait_index(settings.dense_gait)
        except AtlasError as exc:
            raise ControllerError(f"controller: {exc}") from None
        if settings.planner == "lookahead" and predictor is None and not defer_lookahead:
            raise ControllerError("controller: planner 'lookahead' needs a predictor (oal_sim.lookahead)")
        self.predictor = predictor
        # defer_lookahead: decide() leaves a look-ahead's snapshot in take_job() instead of predicting (the
        # node predicts in a worker process and hands the predictions back to complete())
        self.defer_lookahead = defer_lookahead
        self._job: LookaheadJob | None = None
        self.robot = robot
        self.settings = settings
        self.post_map = post_map
        self.mode = mode
        self.bl = robot.body_length_m
        self.chain = Chain.from_robot(robot)
        self.marker_s = np.asarray(robot.marker_s_m, dtype=float)
        self.post_radius = post_map.post_radius_m if post_map is not None else 0.03 * self.bl
        self.lab = LabPerception(robot, post_map) if mode == "lab" else None
        self.proprio = ProprioPerception(robot, proprio_settings) if mode == "proprioceptive" else None
        self.percept: Percept | None = None
        self._t_valid: float | None = None
        self._midline: np.ndarray | None = None  # last valid midline (lab)
        self._shape: np.ndarray | None = None  # last commanded yaw angles (proprio)
        self._present: np.ndarray | None = None  # last present yaw angles (proprio)
        # generator state
        self._gait: str | None = None
        self._home: str | None = None  # the first gait the generator ran (the look-ahead's home gait)
        self._cycle = 0
        self._phase = 0.0
        self._gait_phase = 0.0
        self._direction = 1
        self._running = False
        self._period_s: float | None = None  # the generator's gait period (GaitState)
        self._seen: tuple[float, str, float, int] | None = None  # last running state: t, gait, phase, dir
        self._blend_from: BlendFrom | None = None  # the generator's last switch (what it switched from)
        self._tick: int | None = None  # the last decision point's interval index of the clock
        self._clock_phase: float | None = None
        self._pending = False
        # decision state
        self._frames: list[tuple[int, np.ndarray]] = []  # (tick, marker frame) at decision points (lab)
        self._recover_until: int | None = None
        self._hold_until: int | None = None  # look-ahead: no decision before this decision point
        self._head_ticks = 0  # proprio: decision points in a row with a head contact
        self._fallback: str | None = NO_PERCEPTION
        self._last: GaitRequest | None = None
        self.decisions: list[GaitRequest] = []
        self._valid: dict[tuple[str, float], bool] = {}  # (gait, period) -> valid (look-ahead candidates)
        self._gait_samples: dict[str, np.ndarray] = {}  # gait -> joint angles on _ENTRY_GRID (look-ahead)
        self._catalog = GaitCatalog()  # the gait libraries, each file read once (until it changes)

    # ------------------------------------------------------------------ inputs
    def on_midline(self, t: float, xy: np.ndarray, valid: bool) -> None:
        """A mocap midline (n_markers, 2) m in the world frame, head first; valid False on a dropout."""
        if self.lab is None:
            return
        self.percept = self.lab.update(t, xy, valid)
        if self.percept.valid:
            if valid:
                self._midline = np.asarray(xy, dtype=float).copy()
                self._t_valid = t
                if self._fallback == NO_PERCEPTION:
                    self._fallback = None
            elif self._t_valid is None:
                self._t_valid = t

    def on_joints(self, t: float, commanded: np.ndarray, position: np.ndarray, load: np.ndarray) -> None:
        """Joint states of the yaw servos: goal and present position (rad), present load (N m)."""
        if self.proprio is None:
            return
        self.percept = self.proprio.update(t, commanded, position, load)
        self._shape = np.asarray(commanded, dtype=float).copy()
        self._present = np.asarray(position, dtype=float).copy()
        if self.percept.valid:
            self._t_valid = t
            if self._fallback == NO_PERCEPTION:
                self._fallback = None

    def on_gait_state(self, t: float, gait: str, cycle: int, phase: float, running: bool, *,
                      gait_phase: float | None = None, direction: int = 1,
                      period_s: float | None = None) -> None:
        """The gait generator's state: its cycle clock (cycle, phase 0..1) and, when it reports them, the
        gait's own phase (0..1) and direction (after a switch they differ from the clock)."""
        self._gait, self._cycle, self._phase, self._running = gait, int(cycle), float(phase), bool(running)
        if self._home is None and running:
            self._home = gait
        self._gait_phase = float(phase if gait_phase is None else gait_phase)
        self._direction = int(direction)
        if period_s is not None:
            self._period_s = float(period_s)
        self._note_switch(float(t), running)
        tick = self._cycle * self.settings.decisions_per_cycle + int(math.floor(
            self._phase * self.settings.decisions_per_cycle + 1e-9))
        # a new decision interval, or the clock's phase wrapping (the ramp-in reports cycle 0 too)
        wrapped = self._clock_phase is not None and self._phase < self._clock_phase - 1e-9
        if running and (tick != self._tick or wrapped):
            self._pending = self._tick is not None  # the first state seen sets the clock, no decision
            self._tick = tick
        self._clock_phase = self._phase if running else None
        if not running:
            self._tick, self._pending = None, False

    def _note_switch(self, t: float, running: bool) -> None:
        """Keep the generator's last switch (BlendFrom): a new gait or direction, or its phase jumping
        against its clock, between two running states; the switch is dated at the first state after it."""
        if not running or self._gait is None or self._period_s is None:
            self._seen, self._blend_from = None, None
            return
        if self._seen is not None:
            t0, g0, p0, d0 = self._seen
            went = wrap_cycles(p0 + d0 * (t - t0) / self._period_s)  # the old gait's phase now
            if g0 != self._gait or d0 != self._direction or abs(math.remainder(
                    self._gait_phase - went, 1.0)) > SWITCH_PHASE_JUMP:
                self._blend_from = BlendFrom(g0, went, d0, t)
        self._seen = (t, self._gait, self._gait_phase, self._direction)

    # ------------------------------------------------------------------ output
    def decide(self, t: float) -> GaitRequest | None:
        """A request at a decision point, else None (called at the node's rate)."""
        if not self._pending or self._gait is None:
            return None
        self._pending = False
        req = self._decide(t)
        if req is not None:
            self._last = req
            self.decisions.append(req)
        return req

    @property
    def tick(self) -> int | None:
        """The current decision interval's index on the generator's clock (cycle x decisions per cycle +
        the interval within it), None while the generator is not running."""
        return self._tick

    @property
    def sensed_t(self) -> float | None:
        """When the perception the controller plans from was measured (the last valid midline's or joint
        state's stamp, s), None before the first."""
        return self._t_valid

    @property
    def clock_cycles(self) -> float:
        """The generator's cycle clock as last fed (cycle + phase, cycles; cycle 0 begins after the
        ramp-in): where on the clock a decision was made, comparable between node and batch."""
        return self._cycle + self._phase

    @property
    def period_s(self) -> float | None:
        """The gait period the generator last reported (s), None before its first state."""
        return self._period_s

    def skip(self) -> bool:
        """Pass a decision point without deciding (True when one was due): a look-ahead plans one switch
        at a time, so a point between a decision and its t_apply is skipped, in batch and node alike."""
        due, self._pending = self._pending and self._gait is not None, False
        return due

    def take_job(self) -> LookaheadJob | None:
        """The look-ahead snapshot the last decide() left for a deferred predictor (then cleared)."""
        job, self._job = self._job, None
        return job

    def complete(self, job: LookaheadJob, predictions: list[Prediction],
                 horizon_cycles: float) -> GaitRequest | None:
        """A deferred look-ahead's choice from the predictions of ``job`` (computed elsewhere): the
        request to apply at ``job.t_apply``, recorded like decide()'s, or None (stay)."""
        req = self._choose_from(job, predictions, horizon_cycles)
        if req is not None:
            self._last = req
            self.decisions.append(req)
        return req

    def _stale(self, t: float) -> str | None:
        if self._t_valid is None:
            return f"open loop, no valid {self.mode} perception yet"
        age = t - self._t_valid
        if age > self.settings.stale_s or self.percept is None or not self.percept.valid:
            what = "mocap" if self.mode == "lab" else "joint states"
            return f"open loop, {what} stale {age:.2f} s"
        return None

    def _request(self, gait: str, phase: float, direction: int, reason: str, t: float) -> GaitRequest | None:
        ph = _phase_rad(phase)
        if gait == self._gait and direction == self._direction and abs(
                math.remainder(phase - self._gait_phase, 1.0)) < 0.02:
            return None  # already doing it
        return GaitRequest(gait=gait, phase=ph, direction=direction, compliance=None, reason=reason, t=t)

    def _decide(self, t: float) -> GaitRequest | None:
        s = self.settings
        assert self._tick is not None
        stale = self._stale(t)
        if stale is not None:
            self._fallback = stale
            self._recover_until = None
            return self._request(s.open_loop_gait, self._gait_phase, 1, f"fallback: {stale}", t)
        self._fallback = None
        frame, posts = self._posts()
        if frame is not None:
            self._frames = [f for f in self._frames if f[0] >= self._tick - s.decisions_per_cycle]
            self._frames.append((self._tick, frame))
        if s.planner == "lookahead":
            return self._choose_lookahead(t)
        if self._recover_until is not None:
            if self._tick < self._recover_until:
                return None
            self._recover_until = None
            self._frames = self._frames[-1:]  # progress is counted again from here
        trigger = self._recovery_trigger(t, frame, posts)
        if trigger is not None and self._gait is not None:
            self._recover_until = self._tick + max(1, round(s.recovery_cycles * s.decisions_per_cycle))
            self._head_ticks = 0
            return self._request(self._gait, self._gait_phase, -self._direction,
                                 f"recovery: {trigger}; wave reversed", t)
        return self._choose(t, posts)

    def _posts(self) -> tuple[np.ndarray | None, np.ndarray]:
        """The marker frame (world, lab; None in proprioception) and the known posts in it (k, 2) BL."""
        if self.mode == "lab":
            assert self.post_map is not None and self._midline is not None
            frame = marker_frame(self._midline)
            return frame, to_frame(frame, self.post_map.posts) / self.bl
        if self._shape is None or self.percept is None or not self.percept.contacts:
            return None, np.zeros((0, 2))
        pose = np.zeros(3)
        frame = marker_frame(markers_on_chain(self.chain, self._shape, pose, self.marker_s))
        return None, to_frame(frame, self._sensed_posts(self._shape, pose)) / self.bl

    def _recovery_trigger(self, t: float, frame: np.ndarray | None, posts: np.ndarray) -> str | None:
        s = self.settings
        if self.mode == "proprioceptive":
            head = self.percept is not None and any(c.link == 0 for c in self.percept.contacts)
            self._head_ticks = self._head_ticks + 1 if head else 0
            if self._head_ticks > s.decisions_per_cycle:
                return f"head contact held {self._head_ticks} decision points (a cycle)"
            return None
        assert frame is not None and self.percept is not None
        if any(c.link == 0 for c in self.percept.contacts) and self._midline is not None:
            tip, nxt = self._midline[0], self._midline[1]
            axis = tip - nxt
            for c in self.percept.contacts:
                if c.link != 0 or c.post is None or self.post_map is None:
                    continue
                d = self.post_map.posts[c.post] - tip
                cosang = float(axis @ d) / (float(np.hypot(*axis)) * float(np.hypot(*d)) + 1e-12)
                if cosang >= math.cos(math.radians(s.frontal_deg)):
                    return f"frontal head contact with post {c.post}"
        assert self._tick is not None
        old = [f for k, f in self._frames if k == self._tick - s.decisions_per_cycle]
        if old:
            adv = float(to_frame(old[0], frame[None, :2])[0, 0]) / self.bl
            if adv < s.no_progress_bl:
                return f"no progress: {adv:+.3f} BL in the last cycle"
        return None

    def _choose(self, t: float, posts: np.ndarray) -> GaitRequest | None:
        s, atlas = self.settings, self.atlas
        near = posts[atlas.in_grid(posts)] if len(posts) else posts
        ng, npp = len(atlas.gaits), atlas.phases.size
        score = np.empty((ng, npp))
        steer = 0.0
        if not len(near) and len(posts):
            ahead = posts[posts[:, 0] > atlas.x_bl[0]]
            if len(ahead):
                nearest = ahead[np.argmin(np.hypot(ahead[:, 0], ahead[:, 1]))]
                steer = math.copysign(1.0, float(nearest[1]))
        dense = len(near) >= s.dense_posts
        for gi in range(ng):
            for pi in range(npp):
                if dense and gi != self._dense_index:
                    score[gi, pi] = -math.inf  # a dense field: the atlas's one-post sum is no guide
                    continue
                o = atlas.predict(gi, pi, near)
                score[gi, pi] = o[0] - s.jam_penalty_bl * o[3] + s.steer_bl_per_rad * steer * o[2]
        cur_gi = atlas.gaits.index(self._gait) if self._gait in atlas.gaits else None
        stay = -math.inf
        if cur_gi is not None and self._direction == 1:
            cur_pi = int(np.argmin(np.abs(np.remainder(atlas.phases - self._gait_phase + 0.5, 1.0) - 0.5)))
            stay = float(score[cur_gi, cur_pi])
        gi, pi = (int(v) for v in np.unravel_index(int(np.argmax(score)), score.shape))
        best = float(score[gi, pi])
        if best < stay + s.switch_margin_bl:
            return None
        if dense:
            if self._gait == s.dense_gait and self._direction == 1:
                return None
            pi = int(np.argmax(score[self._dense_index]))
            return self._request(s.dense_gait, float(atlas.phases[pi]), 1,
                                 f"dense field: {len(near)} posts in reach", t)
        what = f"{len(near)} post(s) in reach" if len(near) else (
            f"no post in reach, steering {'left' if steer > 0 else 'right'}" if steer else "no post known")
        return self._request(atlas.gaits[gi], float(atlas.phases[pi]), 1,
                             f"atlas: {what}; predicts {best:+.3f} BL/cycle (staying {stay:+.3f})", t)

    def _plan_state(self, t: float) -> PlanState | None:
        """The perceived body and the known posts in one world frame (lab: mocap's; proprioception: the
        body frame now, a post beside each sensed contact)."""
        assert self._gait is not None
        if self._period_s is None:
            return None  # the generator has not said its period yet
        if self.mode == "lab":
            assert self.lab is not None and self.post_map is not None
            if self.lab.pose is None or self.lab.shape is None:
                return None
            pose, shape, posts = self.lab.pose, self.lab.shape, self.post_map.posts
        else:
            if self._present is None:
                return None
            pose, shape = np.zeros(3), self._present
            posts = self._sensed_posts(shape, pose)
        bf = self._blend_from
        recent = bf if bf is not None and t - bf.t < self._period_s else None
        return PlanState(t=t, period_s=self._period_s, pose=np.asarray(pose, dtype=float),
                         shape=np.asarray(shape, dtype=float), gait=self._gait,
                         gait_phase=self._gait_phase % 1.0, direction=self._direction,
                         posts=np.asarray(posts, dtype=float).reshape(-1, 2), blend_from=recent)

    def _sensed_posts(self, shape: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """A post beside each sensed contact (the link's midpoint, the sensed side), world frame of pose."""
        if self.percept is None or not self.percept.contacts:
            return np.zeros((0, 2))
        head, tail = link_segments(self.chain, shape, frame="com-mean", g=pose)
        out = []
        for c in self.percept.contacts:
            a, b = head[c.link], tail[c.link]
            u = (a - b) / float(np.hypot(*(a - b)))
            left = np.array([-u[1], u[0]])
            out.append(0.5 * (a + b) + c.side * left * (0.5 * self.robot.width_m + self.post_radius))
        return np.array(out)

    def _entry_phases(self, gait: str, shape: np.ndarray) -> tuple[float, ...]:
        """The phases a candidate gait is entered at (settings.lookahead_entry)."""
        if self.settings.lookahead_entry == "phases":
            return tuple(float(p) for p in self.settings.lookahead_phases)
        if gait not in self._gait_samples:
            ev = self._catalog.find_gait(gait).evaluator()
            self._gait_samples[gait] = np.asarray(ev.joint_angles(_ENTRY_GRID))
        d = np.linalg.norm(self._gait_samples[gait] - shape[None, :], axis=1)
        p = float(_ENTRY_GRID[int(np.argmin(d))])
        return (p,)

    def _choose_lookahead(self, t: float) -> GaitRequest | None:
        """Simulate staying, every candidate gait at every entry phase and the running gait reversed
        over the predictor's horizon, each switched in after the planning latency; switch to the best
        when it beats staying by the margin (deferred: the snapshot waits in take_job())."""
        job = self._lookahead_job(t)
        if job is None:
            return None
        if self.defer_lookahead:
            self._job = job
            return None
        assert self.predictor is not None
        preds = self.predictor.predict(job.state, job.candidates, delay_s=job.delay_s)
        return self._choose_from(job, preds, self.predictor.horizon_cycles)

    def _lookahead_job(self, t: float) -> LookaheadJob | None:
        """The snapshot of a look-ahead decision at t: the perceived state, the candidates at the time
        they would be switched in (t + the planning latency), the latency (s)."""
        s = self.settings
        assert self._gait is not None and self._tick is not None
        if self._hold_until is not None and self._tick < self._hold_until:
            return None  # the last switch runs the span it was judged over
        state = self._plan_state(t)
        if state is None:
            return None
        delay_s = s.delay_cycles * state.period_s
        # the running gait's own phase when the switch is applied (it runs on over the latency)
        ph = wrap_cycles(self._gait_phase + self._direction * s.delay_cycles)
        cands: list[Candidate | None] = [None]
        cands += [Candidate(g, float(p), 1) for g in s.lookahead_gaits if self._valid_at(g, state.period_s)
                  for p in self._entry_phases(g, state.shape) if not (g == self._gait and self._direction == 1
                          and abs(math.remainder(p - ph, 1.0)) < 0.02)]
        cands.append(Candidate(self._gait, ph, -self._direction))  # the wave reversed
        return LookaheadJob(state=state, candidates=cands, delay_s=delay_s, tick=self._tick)

    def warm(self, period_s: float) -> None:
        """Look up every look-ahead candidate's validity at this period now (the gait libraries and the
        validity table: 0.07 s idle, seconds on a loaded machine), so the first decision point does not
        pay it: the node calls this on the generator's first state, during the ramp-in."""
        for g in self.settings.lookahead_gaits:
            self._valid_at(g, period_s)

    def _valid_at(self, gait: str, period_s: float) -> bool:
        """Whether the gait's quasi-static motion is measured to hold at this period (its validity,
        oal_gait.gaits.min_period): a gait the generator would refuse is no candidate."""
        if self.settings.lookahead_allow_below_min_period:
            return True
        key = (gait, float(period_s))
        if key not in self._valid:
            try:
                check_period(self._catalog.find_gait(gait), period_s)
                self._valid[key] = True
            except BelowMinPeriodError:
                self._valid[key] = False
        return self._valid[key]

    def _choose_from(self, job: LookaheadJob, preds: list[Prediction],
                     horizon_cycles: float) -> GaitRequest | None:
        s = self.settings
        cands, state, t = job.candidates, job.state, job.t
        if len(preds) != len(cands):
            raise ControllerError(f"look-ahead: {len(preds)} predictions for {len(cands)} candidates")
        score = [p.forward_bl - s.jam_penalty_bl * p.jammed for p in preds]
        best = int(np.argmax(score[1:])) + 1
        stay = score[0]
        home = ""
        if score[best] < stay + s.lookahead_margin_bl:
            stuck = s.lookahead_home and stay < s.no_progress_bl and not (
                state.gait == self._home and state.direction == 1)
            best = self._home_candidate(cands, score) if stuck else 0
            if best == 0:
                return None
            home = "; staying makes no progress: home gait"
        c = cands[best]
        assert c is not None
        what = "the wave reversed" if c.gait == state.gait and c.direction != state.direction else c.gait
        # the hold counts from the switch (t_apply: the latency after the decision point)
        hold = s.delay_cycles + s.lookahead_hold_cycles
        self._hold_until = job.tick + round(hold * s.decisions_per_cycle)
        reason = (f"look-ahead: {what} predicts {score[best]:+.3f} BL/cycle over {horizon_cycles:g} "
                  f"cycle(s) (staying {stay:+.3f}, {len(state.posts)} post(s) known){home}")
        return GaitRequest(gait=c.gait, phase=_phase_rad(c.phase), direction=c.direction,
                           compliance=None, reason=reason, t=t,
                           t_apply=job.t_apply if job.delay_s > 0 else None)

    def _home_candidate(self, cands: list[Candidate | None], score: list[float]) -> int:
        """The index of the home gait's best-scored forward entry if it scores no worse than staying
        (index 0), else 0."""
        idx = [i for i, c in enumerate(cands) if c is not None and c.gait == self._home and c.direction == 1]
        if not idx:
            return 0
        i = max(idx, key=lambda k: score[k])
        return i if score[i] >= score[0] else 0

    def status(self) -> dict[str, str]:
        """Key/values for diagnostics (the node publishes them)."""
        out = {
            "mode": self.mode,
            "gait": self._gait or "",
            "direction": "reversed" if self._direction < 0 else "forward",
            "state": f"fallback: {self._fallback}" if self._fallback else (
                "closed loop, recovering" if self._recover_until is not None else "closed loop"),
            "decisions": str(len(self.decisions)),
        }
        if self._last is not None:
            out["last_decision"] = self._last.line()
        if self.percept is not None:
            out["contacts"] = ", ".join(f"link {c.link} {'left' if c.side > 0 else 'right'}"
                                        for c in self.percept.contacts) or "none"
        return out
