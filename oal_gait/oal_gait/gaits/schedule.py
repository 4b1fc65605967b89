"""The gait generator's clock-driven schedule: what joint angles to command at time t.

States idle -> ramp_in -> running -> ramp_out -> idle, timeline and blends: docs/gaits.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from oal_description.params import ROBOT_FILE, Param, ParameterError, ParamTable
from oal_gait.gaits.library import Gait, GaitCatalog, GaitEvaluator, GaitLibraryError, check_gait_for_robot
from oal_gait.gaits.min_period import BelowMinPeriodError, check_period
from oal_gait.gaits.state_codec import IDLE, RAMP_IN, RAMP_OUT, RUNNING, GaitState

MAX_RATE_HZ = 1000.0
MIN_SAMPLES_PER_CYCLE = 4
#: A switch keeps the command's joint rates within this fraction of the speed limit (checked on
#: BLEND_CHECK_SAMPLES points of the blend; the margin covers the rate between them).
RATE_SAFETY = 0.98
BLEND_CHECK_SAMPLES = 241
MAX_BLEND_TRIES = 16
_EPS = 1e-9  # s: times closer than this to a cycle boundary are on it


class ScheduleError(ValueError):
    """Invalid schedule input (period, scale, ramp, cycles); the message says which and why."""


def raised_cosine(u: float) -> tuple[float, float]:
    """(1 - cos(pi u)) / 2 on [0, 1] (clipped outside) and its derivative d/du."""
    if u <= 0.0:
        return 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0
    return 0.5 * (1.0 - math.cos(math.pi * u)), 0.5 * math.pi * math.sin(math.pi * u)


def raised_cosines(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`raised_cosine` element-wise over an array of u."""
    inside = (u > 0.0) & (u < 1.0)
    e = np.where(inside, 0.5 * (1.0 - np.cos(np.pi * u)), np.where(u >= 1.0, 1.0, 0.0))
    return e, np.where(inside, 0.5 * np.pi * np.sin(np.pi * u), 0.0)


def _positive(name: str, value: Any, unit: str) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ScheduleError(f"{name} must be a finite number > 0{unit}, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Motion:
    """What is executed: a gait at a period and an amplitude scale."""

    gait: Gait
    evaluator: GaitEvaluator
    period_s: float
    amplitude_scale: float

    @classmethod
    def make(
        cls, gait: Gait, period_s: float, amplitude_scale: float = 1.0, evaluator: GaitEvaluator | None = None
    ) -> Motion:
        return cls(
            gait=gait,
            evaluator=evaluator or gait.evaluator(),
            period_s=_positive("period_s", period_s, " s"),
            amplitude_scale=_positive("amplitude_scale", amplitude_scale, ""),
        )

    def angles(self, phase: float | np.ndarray) -> np.ndarray:
        return self.amplitude_scale * self.evaluator.joint_angles(phase)

    def rates(self, phase: float | np.ndarray) -> np.ndarray:
        """d angles / d t (rad/s) at a phase."""
        return self.amplitude_scale * self.evaluator.joint_rates(phase) / self.period_s

    def peak_rate_rad_s(self, samples: int = 720) -> float:
        """Largest |joint rate| over a cycle (rad/s), sampled."""
        phase = np.arange(samples) / samples
        return float(np.max(np.abs(self.amplitude_scale * self.evaluator.joint_rates(phase)))) / self.period_s


@dataclass(frozen=True)
class _Segment:
    """One motion from ``t_from`` on, blended from the segment before it.

    The cycle clock is time based: cycle ``cycle0`` begins at ``t_begin`` and every cycle lasts
    the motion's period, whatever the gait's own phase does. The gait's phase is
    ``phase0 + direction (t - t_begin) / period`` (mod 1): a switch enters a gait at any phase
    and may play it backwards (direction -1) while the cycle count runs on.
    """

    t_begin: float  # a cycle boundary of the cycle clock: cycle `cycle0` starts here
    cycle0: int
    motion: Motion
    previous: _Segment | None  # blended from, over [t_from, t_from + blend_s)
    t_from: float  # this segment takes over here (a request: t_begin; a switch: the switch time)
    phase0: float = 0.0  # the gait's phase at t_begin (0..1)
    direction: int = 1  # +1 the gait as designed, -1 played backwards
    blend_s: float = 0.0  # 0: the motion's period

    @property
    def blend_duration(self) -> float:
        return self.blend_s if self.blend_s > 0 else self.motion.period_s

    def cycle_phase(self, t: float) -> tuple[int, float]:
        x = (t - self.t_begin) / self.motion.period_s
        k = math.floor(x + _EPS / self.motion.period_s)
        return self.cycle0 + k, min(max(x - k, 0.0), 1.0 - 1e-15)

    def gait_phase(self, t: float) -> float:
        """The gait's own phase (0..1) at t: it runs backwards for direction -1."""
        x = (self.phase0 + self.direction * (t - self.t_begin) / self.motion.period_s) % 1.0
        return min(max(x, 0.0), 1.0 - 1e-15)

    def boundary(self, cycle: int) -> float:
        return self.t_begin + (cycle - self.cycle0) * self.motion.period_s

    def blending(self, t: float) -> bool:
        return self.previous is not None and self.t_from - _EPS <= t < self.t_from + self.blend_duration

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, float | None]:
        """Joint angles and rates of this segment at t (before the envelope) and its blend factor."""
        m = self.motion
        ph = self.gait_phase(t)
        x, xdot = m.angles(ph), self.direction * m.rates(ph)
        if self.previous is None or not self.blending(t):
            return x, xdot, None
        xp, xpdot, _ = self.previous.evaluate(t)
        b, db = raised_cosine((t - self.t_from) / self.blend_duration)
        db /= self.blend_duration
        return (1.0 - b) * xp + b * x, (1.0 - b) * xpdot + b * xdot + db * (x - xp), b

    def evaluate_many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`evaluate` at the times t (T,) in one evaluation of each gait: angles and rates (T, J)."""
        m = self.motion
        ph = np.clip((self.phase0 + self.direction * (t - self.t_begin) / m.period_s) % 1.0, 0.0, 1.0 - 1e-15)
        x, xdot = m.angles(ph), self.direction * m.rates(ph)
        if self.previous is None:
            return x, xdot
        on = ((self.t_from - _EPS <= t) & (t < self.t_from + self.blend_duration))[:, None]
        xp, xpdot = self.previous.evaluate_many(t)
        b, db = raised_cosines((t - self.t_from) / self.blend_duration)
        b, db = b[:, None], db[:, None] / self.blend_duration
        return (np.where(on, (1.0 - b) * xp + b * x, x),
                np.where(on, (1.0 - b) * xpdot + b * xdot + db * (x - xp), xdot))


@dataclass(frozen=True)
class Sample:
    """The command for one time: joint angles and velocities and the generator's state."""

    t: float
    positions: np.ndarray
    velocities: np.ndarray
    state: str
    gait: str
    cycle: int  # 0-based index of the running cycle; when idle, cycles completed in the last run
    phase: float  # 0..1 within the cycle
    period_s: float
    envelope: float  # ramp amplitude factor 0..1
    blend: float | None  # 0..1 from the previous gait to this one, None when not blending
    cycles: int  # the target number of cycles (0 = until stopped)
    direction: int = 1  # +1 the gait as designed, -1 played backwards (after a switch)
    gait_phase: float | None = None  # the gait's own phase 0..1 (None: equal to phase)

    @property
    def running(self) -> bool:
        return self.state != IDLE

    def gait_state(self) -> GaitState:
        """What the generator publishes on `gait_state` for this sample (see state_codec)."""
        return GaitState(
            state=self.state,
            cycle=self.cycle,
            phase=self.phase,
            period_s=self.period_s,
            gait=self.gait,
            cycles=self.cycles,
            envelope=self.envelope,
            blend=self.blend,
            direction=self.direction,
            gait_phase=self.phase if self.gait_phase is None else self.gait_phase,
        )


class GaitSchedule:
    """Clock-driven gait schedule; call :meth:`sample` with non-decreasing times."""

    def __init__(
        self, motion: Motion, cycles: int = 0, ramp_s: float = 1.0, *, speed_limit_rad_s: float | None = None
    ) -> None:
        self._motion = motion
        self._speed_limit = (
            None if speed_limit_rad_s is None else _positive("speed_limit_rad_s", speed_limit_rad_s, " rad/s")
        )
        self._entry = (0.0, 1)  # (gait phase, direction) the next start enters the gait at
        self._cycles = self._check_cycles(cycles)
        self._ramp_s = _positive("ramp_s", ramp_s, " s")
        self._t_start: float | None = None
        self._ramp_in = self._ramp_out = self._ramp_s
        self._segments: list[_Segment] = []
        self._t_stop: float | None = None
        self._u_stop = 1.0
        self._t_end: float | None = None
        self._manual_stop = False
        self._deferred: Motion | None = None
        self._deferred_entry: tuple[float, int] | None = None
        self._completed = 0

    @classmethod
    def running(
        cls, motion: Motion, t: float, *, phase: float, direction: int = 1,
        speed_limit_rad_s: float | None = None,
    ) -> GaitSchedule:
        """A schedule already running ``motion`` at full amplitude at t, at gait ``phase`` (0..1) in
        ``direction``, until stopped: what a look-ahead rebuilds from the generator's published state."""
        if not (isinstance(phase, int | float) and math.isfinite(phase) and 0.0 <= phase < 1.0):
            raise ScheduleError(f"running: phase must be a fraction of a cycle in [0, 1), got {phase!r}")
        if isinstance(direction, bool) or direction not in (1, -1):
            raise ScheduleError(f"running: direction must be +1 or -1, got {direction!r}")
        period = motion.period_s
        sched = cls(motion, 0, 0.5 * period, speed_limit_rad_s=speed_limit_rad_s)
        sched.start(t - period)  # the ramp-in is over half a period before t
        seg = sched._segments[0]
        phase0 = (phase - direction * (t - seg.t_begin) / period) % 1.0
        sched._segments = [replace(seg, phase0=phase0, direction=direction)]
        return sched

    # ------------------------------------------------------------------ inputs
    @staticmethod
    def _check_cycles(cycles: int) -> int:
        if isinstance(cycles, bool) or not isinstance(cycles, int | np.integer) or cycles < 0:
            raise ScheduleError(f"cycles must be an integer >= 0 (0 = until stopped), got {cycles!r}")
        return int(cycles)

    @property
    def motion(self) -> Motion:
        """The motion being executed now (or the one the next start will use)."""
        return self._segments[-1].motion if self._segments else self._motion

    @property
    def cycles(self) -> int:
        return self._cycles

    @property
    def ramp_s(self) -> float:
        return self._ramp_s

    def state(self, t: float) -> str:
        self._advance(t)
        return self._state_at(t)

    def _state_at(self, t: float) -> str:
        """The state at t of the run as planned now (no advance: a look ahead changes nothing)."""
        if self._t_start is None or (self._t_end is not None and t >= self._t_end - _EPS):
            return IDLE
        # on the stop boundary within _EPS, as cycle_phase counts it (else a sample there read
        # 'running' in cycle `cycles`)
        if self._t_stop is not None and t >= self._t_stop - _EPS:
            return RAMP_OUT
        return RAMP_IN if t < self._t_start + self._ramp_in else RUNNING

    def start(self, t: float) -> tuple[bool, str]:
        """Start at time t (ramp-in begins at t)."""
        state = self.state(t)
        if state != IDLE:
            return False, f"cannot start: the generator is {state}"
        motion = self._deferred or self._motion
        phase0, direction = self._deferred_entry or self._entry
        self._motion, self._entry = motion, (phase0, direction)
        self._deferred = self._deferred_entry = None
        self._t_start = t
        self._ramp_in = self._ramp_s
        # cycle 0 begins after the ramp-in; the gait's phase already runs during it, so the
        # first segment is anchored at the boundary at or before t (cycle index <= 0).
        lead = math.ceil(self._ramp_in / motion.period_s - _EPS)
        t_begin = t + self._ramp_in - lead * motion.period_s
        self._segments = [_Segment(t_begin, -lead, motion, None, t_begin, phase0, direction)]
        self._t_stop = self._t_end = None
        self._manual_stop = False
        self._replan(t)
        n = f"{self._cycles} cycles" if self._cycles else "until stopped"
        return True, (
            f"started {motion.gait.name!r}: ramp-in {self._ramp_in:g} s, then {n} of {motion.period_s:g} s"
        )

    def stop(self, t: float) -> tuple[bool, str]:
        """Ramp out now, from wherever the envelope is, back to the straight pose."""
        state = self.state(t)
        if state in (IDLE, RAMP_OUT):
            return (
                False,
                f"cannot stop: the generator is already {'idle' if state == IDLE else 'ramping out'}",
            )
        assert self._t_start is not None
        u = min((t - self._t_start) / self._ramp_in, 1.0)
        self._set_stop(t, u)
        self._manual_stop = True
        return True, f"stopping: ramp-out {u * self._ramp_out:g} s to the straight pose"

    def request(self, motion: Motion, t: float) -> str:
        """Change gait / period / amplitude scale: now when idle, else at the next cycle boundary."""
        if self.state(t) == IDLE:
            self._motion, self._deferred = motion, None
            return f"gait {motion.gait.name!r} selected (period {motion.period_s:g} s)"
        tb, cycle = self._next_boundary(t)
        if self._t_stop is not None and tb >= self._t_stop - _EPS:
            self._deferred = motion
            return f"gait {motion.gait.name!r} selected for the next start (the generator is stopping)"
        while len(self._segments) > 1 and self._segments[-1].t_from >= tb - _EPS:
            self._segments.pop()  # a change not yet applied is replaced by this one
        last = self._segments[-1]
        self._segments.append(_Segment(tb, cycle, motion, self._settled(last, tb), tb, 0.0, last.direction))
        self._replan(t)
        return (
            f"gait {motion.gait.name!r} (period {motion.period_s:g} s) applies at the next cycle "
            f"boundary, cycle {cycle}, blended over one cycle"
        )

    def switch(self, motion: Motion, t: float, *, phase: float, direction: int) -> str:
        """Switch now (at t) to ``motion`` entered at gait ``phase`` (0..1 of a cycle) played in
        ``direction`` (+1 as designed, -1 backwards: the wave reversed).

        The command blends from what it would have been (the running motion, its phase going on)
        to the new one by a raised cosine, so positions and velocities stay continuous (C1); the
        blend lasts at least a quarter of the new period and is lengthened until every joint's
        rate stays within the speed limit. Idle: the next start enters there; ramping out: kept
        for the next start. Bad phase / direction, or a motion faster than the limit on its own:
        ScheduleError."""
        if isinstance(phase, bool) or not isinstance(phase, int | float) or not (
            math.isfinite(phase) and 0.0 <= phase < 1.0
        ):
            hint = " (radians? the schedule's phase is a fraction of a cycle: divide by 2 pi)" if (
                isinstance(phase, int | float) and math.isfinite(phase) and 1.0 <= phase < 2 * math.pi
            ) else ""
            raise ScheduleError(f"switch: phase must be a fraction of a cycle in [0, 1), got {phase!r}{hint}")
        if isinstance(direction, bool) or direction not in (1, -1):
            raise ScheduleError(
                f"switch: direction must be +1 (as designed) or -1 (reversed), got {direction!r}"
            )
        phase, direction = float(phase), int(direction)
        limit = self.speed_limit_rad_s
        peak = motion.peak_rate_rad_s()
        if peak > limit * RATE_SAFETY:
            raise ScheduleError(
                f"switch: {motion.gait.name!r} at period {motion.period_s:g} s needs {peak:.3f} rad/s, over "
                f"the joints' speed limit {limit:.3f} rad/s x {RATE_SAFETY:g} (lengthen the period)"
            )
        d = "forward" if direction > 0 else "reversed"
        state = self.state(t)
        if state == IDLE:
            self._motion, self._deferred, self._entry = motion, None, (phase, direction)
            return (
                f"gait {motion.gait.name!r} selected (period {motion.period_s:g} s), entered at phase "
                f"{phase:.3f}, {d}"
            )
        if state == RAMP_OUT:
            self._deferred, self._deferred_entry = motion, (phase, direction)
            return f"gait {motion.gait.name!r} selected for the next start (the generator is ramping out)"
        while len(self._segments) > 1 and self._segments[-1].t_from > t + _EPS:
            self._segments.pop()  # changes not yet applied are superseded by the switch
        cur = self._segment_at(t)
        cycle, progress = cur.cycle_phase(t)
        t_begin = t - progress * motion.period_s  # the cycle clock runs on in the new period
        phase0 = (phase - direction * progress) % 1.0
        previous = self._settled(cur, t)
        blend = 0.25 * motion.period_s
        for _ in range(MAX_BLEND_TRIES):
            seg = _Segment(t_begin, cycle, motion, previous, t, phase0, direction, blend)
            worst = self._worst_rate(seg, t)
            if worst <= limit * RATE_SAFETY:
                break
            blend *= 1.25
        else:
            raise ScheduleError(
                f"switch: no blend up to {blend:g} s keeps the joints within {limit:.3f} rad/s "
                f"(worst {worst:.3f} rad/s); the running motion may already exceed it"
            )
        self._segments.append(seg)
        self._replan(t)
        return (
            f"switched to {motion.gait.name!r} (period {motion.period_s:g} s) at phase {phase:.3f}, {d}, "
            f"blended over {blend:.3f} s (peak joint rate {worst:.3f} of {limit:.3f} rad/s)"
        )

    @property
    def speed_limit_rad_s(self) -> float:
        """The joints' rate limit for switches (rad/s): given, or robot.yaml's servo speed."""
        if self._speed_limit is None:
            from oal_description.robot import load_robot

            self._speed_limit = load_robot().actuator.speed_limit_rad_s
        return self._speed_limit

    @staticmethod
    def _settled(seg: _Segment, t: float) -> _Segment:
        """``seg`` without its own blend when that is over by t (keeps the chain of blends short)."""
        if seg.previous is not None and t >= seg.t_from + seg.blend_duration - _EPS:
            return replace(seg, previous=None)
        return seg

    def _worst_rate(self, seg: _Segment, t: float) -> float:
        """Largest |joint rate| of the command (envelope included) over seg's blend from t."""
        times = t + np.linspace(0.0, seg.blend_duration, BLEND_CHECK_SAMPLES)
        x, xdot = seg.evaluate_many(times)
        env = np.array([self._envelope(float(tau)) for tau in times])  # (T, 2): envelope, its rate
        return float(np.max(np.abs(env[:, 1:] * x + env[:, :1] * xdot)))

    def set_cycles(self, cycles: int, t: float) -> None:
        """Change the target number of cycles (0 = until stopped); a run already past it ends at the next
        boundary."""
        self._cycles = self._check_cycles(cycles)
        if self.state(t) != IDLE and not self._manual_stop:
            self._replan(t)

    def set_ramp(self, ramp_s: float) -> None:
        """Ramp time for the next ramps (a ramp under way or already planned keeps its own)."""
        self._ramp_s = _positive("ramp_s", ramp_s, " s")

    # ------------------------------------------------------------------ internals
    def _segment_at(self, t: float) -> _Segment:
        for seg in reversed(self._segments):
            if t >= seg.t_from - _EPS:
                return seg
        return self._segments[0]

    def _next_boundary(self, t: float) -> tuple[float, int]:
        last = self._segments[-1]
        if t <= last.t_from + _EPS and last.t_from == last.t_begin and len(self._segments) > 1:
            return last.t_begin, last.cycle0  # a pending change is replaced at its own boundary
        x = (t - last.t_begin) / last.motion.period_s
        k = math.ceil(x - _EPS / last.motion.period_s)
        return last.boundary(last.cycle0 + k), last.cycle0 + k

    def _set_stop(self, t_stop: float, u: float) -> None:
        self._t_stop, self._u_stop, self._ramp_out = t_stop, u, self._ramp_s
        self._t_end = t_stop + u * self._ramp_out
        while len(self._segments) > 1 and self._segments[-1].t_from >= t_stop - _EPS:
            self._deferred = self._deferred or self._segments[-1].motion
            self._segments.pop()

    def _replan(self, t: float) -> None:
        if self._manual_stop:
            return
        if self._cycles == 0:
            self._t_stop = self._t_end = None
            return
        seg = next(s for s in reversed(self._segments) if s.cycle0 <= self._cycles or s is self._segments[0])
        t_stop = seg.boundary(self._cycles)
        if t_stop < t - _EPS:  # already past the target: end the running cycle
            t_stop, _ = self._next_boundary(t)
        self._set_stop(t_stop, 1.0)

    def _advance(self, t: float) -> None:
        if self._t_start is not None and self._t_end is not None and t >= self._t_end - _EPS:
            last = self._segments[-1]
            assert self._t_stop is not None
            self._completed = max(0, self._segment_at(self._t_stop).cycle_phase(self._t_stop)[0])
            self._motion = self._deferred or last.motion
            if self._deferred is not None:
                self._entry = self._deferred_entry or (0.0, 1)
            self._deferred = self._deferred_entry = None
            self._t_start = self._t_stop = self._t_end = None
            self._segments = []

    # ------------------------------------------------------------------ output
    def sample(self, t: float) -> Sample:
        """Joint angles (rad) and velocities (rad/s) to command at time t, with the state."""
        state = self.state(t)
        if state == IDLE:
            m = self.motion
            zeros = np.zeros(m.evaluator.n_joints)
            return Sample(
                t,
                zeros,
                zeros.copy(),
                IDLE,
                m.gait.name,
                self._completed,
                0.0,
                m.period_s,
                0.0,
                None,
                self._cycles,
            )
        e, de = self._envelope(t)
        seg = self._segment_at(t)
        cycle, phase = seg.cycle_phase(t)
        x, xdot, blend = seg.evaluate(t)
        m = seg.motion
        return Sample(
            t,
            e * x,
            de * x + e * xdot,
            state,
            m.gait.name,
            max(cycle, 0),
            phase,
            m.period_s,
            e,
            blend,
            self._cycles,
            seg.direction,
            seg.gait_phase(t),
        )

    def _envelope(self, t: float) -> tuple[float, float]:
        """The ramp envelope and its time derivative at t (1, 0 while running; 0 once the run ends)."""
        state = self._state_at(t)
        if state == IDLE:
            return 0.0, 0.0
        assert self._t_start is not None
        if state == RAMP_IN:
            e, de = raised_cosine((t - self._t_start) / self._ramp_in)
            return e, de / self._ramp_in
        if state == RAMP_OUT:
            assert self._t_stop is not None
            e, de = raised_cosine(self._u_stop - (t - self._t_stop) / self._ramp_out)
            return e, -de / self._ramp_out
        return 1.0, 0.0


# ---------------------------------------------------------------------- node settings

#: The gait generator's parameters: name -> (default, description). The node declares exactly these.
PARAMETERS = ParamTable(
    "gait_generator",
    (
        Param(
            "gait",
            "str",
            "sparse_ellipse",
            "Name of the gait to run (a gait of the library; see `oal gaits list`).",
            nonempty=True,
            read_only=False,
        ),
        Param(
            "gait_file",
            "str",
            "",
            "Gait library file holding `gait` (path, or a name under config/gaits/); "
            "empty = search every config/gaits/*.yaml.",
            read_only=False,
        ),
        Param(
            "period_s", "float", 2.0, "Gait cycle period in seconds.", low=0.0, low_open=True, read_only=False
        ),
        Param(
            "cycles",
            "int",
            3,
            "Number of full gait cycles per run, between ramp-in and ramp-out (0 = until stopped).",
            low=0,
            read_only=False,
        ),
        Param(
            "rate_hz",
            "float",
            50.0,
            f"Rate of joint_commands in Hz (>= {MIN_SAMPLES_PER_CYCLE} samples per cycle).",
            low=0.0,
            high=MAX_RATE_HZ,
            low_open=True,
            read_only=False,
        ),
        Param(
            "amplitude_scale",
            "float",
            1.0,
            "Factor on the gait's joint angles (the scaled gait must stay within the joint limits).",
            low=0.0,
            low_open=True,
            read_only=False,
        ),
        Param(
            "ramp_s",
            "float",
            1.0,
            "Duration in seconds of the raised-cosine ramp from the straight pose into the gait "
            "and back (it keeps the servos from jumping).",
            low=0.0,
            low_open=True,
            read_only=False,
        ),
        Param(
            "start_on_launch",
            "bool",
            False,
            "Start the gait as soon as the node is up (else wait for ~/start).",
            read_only=False,
        ),
        Param(
            "allow_below_min_period",
            "bool",
            False,
            "Run a period below the gait's measured min_period_s (issue 22: there the quasi-static "
            "prediction does not hold; `oal gaits show NAME`); refused unless true, warned when true.",
            read_only=False,
        ),
        Param(
            "joint_limit_rad",
            "float",
            0.0,
            "Symmetric joint limit in rad for every yaw joint; 0 = limit_rad of each "
            "joint in config/robot.yaml. May only tighten the robot description's "
            "limits.",
            low=0.0,
            read_only=False,
        ),
    ),
)
#: The gait_generator node's table: the schedule's parameters and the robot description file.
NODE_PARAMETERS = PARAMETERS.extended([ROBOT_FILE])


class SettingsError(ParameterError):
    """A parameter set the generator cannot run; the message is the reason returned to the caller."""


@dataclass(frozen=True)
class GeneratorSettings:
    """Validated parameters of the gait generator."""

    gait: Gait
    evaluator: GaitEvaluator
    gait_file: str
    period_s: float
    cycles: int
    rate_hz: float
    amplitude_scale: float
    ramp_s: float
    start_on_launch: bool
    limits_rad: np.ndarray
    peak_rad: np.ndarray  # exact peak |angle| per joint of the scaled gait
    period_warning: str | None = None  # the period is below the gait's min_period_s (allowed)

    def motion(self) -> Motion:
        return Motion.make(self.gait, self.period_s, self.amplitude_scale, self.evaluator)


def settings_from_parameters(
    values: Mapping[str, Any],
    joint_names: Sequence[str],
    robot_limits_rad: Sequence[float],
    catalog: GaitCatalog | None = None,
) -> GeneratorSettings:
    """Validate a full parameter set against the gait libraries and the robot description."""
    missing = [n for n in PARAMETERS.names if n not in values]
    if missing:
        raise SettingsError(f"missing parameter(s) {missing}")
    try:
        v = PARAMETERS.check({n: values[n] for n in PARAMETERS.names})
    except ParameterError as exc:
        raise SettingsError(str(exc)) from None
    period, rate, cycles, scale, ramp = (
        v["period_s"],
        v["rate_hz"],
        v["cycles"],
        v["amplitude_scale"],
        v["ramp_s"],
    )
    if period * rate < MIN_SAMPLES_PER_CYCLE - 1e-9:
        raise SettingsError(
            f"period_s * rate_hz = {period * rate:g} samples per cycle; need >= "
            f"{MIN_SAMPLES_PER_CYCLE} (raise rate_hz or period_s)"
        )
    robot_limits = np.asarray(robot_limits_rad, dtype=float)
    limit = v["joint_limit_rad"]
    if limit > 0:
        j = int(np.argmin(robot_limits))
        if limit > robot_limits[j] + 1e-12:
            raise SettingsError(
                f"joint_limit_rad {limit:g} exceeds limit_rad {robot_limits[j]:g} of {joint_names[j]} in the "
                "robot "
                "description; the parameter may only tighten the limits"
            )
        limits = np.full(len(robot_limits), limit)
    else:
        limits = robot_limits
    name, gait_file = v["gait"], v["gait_file"]
    try:
        gait = (catalog or GaitCatalog()).find_gait(name, gait_file or None)
        evaluator = gait.evaluator()
        peak = check_gait_for_robot(gait, tuple(joint_names), limits, scale, evaluator)
    except GaitLibraryError as exc:
        raise SettingsError(str(exc)) from None
    try:
        period_warning = check_period(gait, period, v["allow_below_min_period"])
    except BelowMinPeriodError as exc:
        raise SettingsError(str(exc)) from None
    return GeneratorSettings(
        gait=gait,
        evaluator=evaluator,
        gait_file=gait_file,
        period_s=period,
        cycles=cycles,
        rate_hz=rate,
        amplitude_scale=scale,
        ramp_s=ramp,
        start_on_launch=v["start_on_launch"],
        limits_rad=limits,
        peak_rad=peak,
        period_warning=period_warning,
    )
