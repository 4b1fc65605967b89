"""The gait generator's clock-driven schedule: what joint angles to command at time t.

States idle -> ramp_in -> running -> ramp_out -> idle, timeline and blends: docs/gaits.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from oal_description.params import ROBOT_FILE, Param, ParameterError, ParamTable
from oal_gait.gaits.library import Gait, GaitCatalog, GaitEvaluator, GaitLibraryError, check_gait_for_robot
from oal_gait.gaits.min_period import BelowMinPeriodError, check_period
from oal_gait.gaits.state_codec import IDLE, RAMP_IN, RAMP_OUT, RUNNING, GaitState

MAX_RATE_HZ = 1000.0
MIN_SAMPLES_PER_CYCLE = 4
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

    def angles(self, phase: float) -> np.ndarray:
        return self.amplitude_scale * self.evaluator.joint_angles(phase)

    def rates(self, phase: float) -> np.ndarray:
        """d angles / d t (rad/s) at a phase."""
        return self.amplitude_scale * self.evaluator.joint_rates(phase) / self.period_s


@dataclass(frozen=True)
class _Segment:
    t_begin: float  # a cycle boundary: phase 0 of cycle `cycle0`
    cycle0: int
    motion: Motion
    previous: Motion | None  # blended from over the first period of this segment

    def cycle_phase(self, t: float) -> tuple[int, float]:
        x = (t - self.t_begin) / self.motion.period_s
        k = math.floor(x + _EPS / self.motion.period_s)
        return self.cycle0 + k, min(max(x - k, 0.0), 1.0 - 1e-15)

    def boundary(self, cycle: int) -> float:
        return self.t_begin + (cycle - self.cycle0) * self.motion.period_s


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
        )


class GaitSchedule:
    """Clock-driven gait schedule; call :meth:`sample` with non-decreasing times."""

    def __init__(self, motion: Motion, cycles: int = 0, ramp_s: float = 1.0) -> None:
        self._motion = motion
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
        self._completed = 0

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
        if self._t_start is None:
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
        self._deferred = None
        self._t_start = t
        self._ramp_in = self._ramp_s
        # cycle 0 begins after the ramp-in; the gait's phase already runs during it, so the
        # first segment is anchored at the boundary at or before t (cycle index <= 0).
        lead = math.ceil(self._ramp_in / motion.period_s - _EPS)
        self._segments = [_Segment(t + self._ramp_in - lead * motion.period_s, -lead, motion, None)]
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
        while len(self._segments) > 1 and self._segments[-1].t_begin >= tb - _EPS:
            self._segments.pop()  # a change not yet applied is replaced by this one
        self._segments.append(_Segment(tb, cycle, motion, self._segments[-1].motion))
        self._replan(t)
        return (
            f"gait {motion.gait.name!r} (period {motion.period_s:g} s) applies at the next cycle "
            f"boundary, cycle {cycle}, blended over one cycle"
        )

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
            if t >= seg.t_begin - _EPS:
                return seg
        return self._segments[0]

    def _next_boundary(self, t: float) -> tuple[float, int]:
        last = self._segments[-1]
        if t <= last.t_begin + _EPS and len(self._segments) > 1:
            return last.t_begin, last.cycle0  # a pending change is replaced at its own boundary
        x = (t - last.t_begin) / last.motion.period_s
        k = math.ceil(x - _EPS / last.motion.period_s)
        return last.boundary(last.cycle0 + k), last.cycle0 + k

    def _set_stop(self, t_stop: float, u: float) -> None:
        self._t_stop, self._u_stop, self._ramp_out = t_stop, u, self._ramp_s
        self._t_end = t_stop + u * self._ramp_out
        while len(self._segments) > 1 and self._segments[-1].t_begin >= t_stop - _EPS:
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
            self._deferred = None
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
        assert self._t_start is not None
        if state == RAMP_IN:
            e, de = raised_cosine((t - self._t_start) / self._ramp_in)
            de /= self._ramp_in
        elif state == RAMP_OUT:
            assert self._t_stop is not None
            e, de = raised_cosine(self._u_stop - (t - self._t_stop) / self._ramp_out)
            de = -de / self._ramp_out
        else:
            e, de = 1.0, 0.0
        seg = self._segment_at(t)
        cycle, phase = seg.cycle_phase(t)
        m = seg.motion
        x, xdot = m.angles(phase), m.rates(phase)
        blend = None
        if seg.previous is not None and seg.t_begin - _EPS <= t < seg.t_begin + m.period_s:
            p = seg.previous
            b, db = raised_cosine((t - seg.t_begin) / m.period_s)
            db /= m.period_s
            prev_phase = ((t - seg.t_begin) / p.period_s) % 1.0
            xp, xpdot = p.angles(prev_phase), p.rates(prev_phase)
            xdot = (1.0 - b) * xpdot + b * xdot + db * (x - xp)
            x = (1.0 - b) * xp + b * x
            blend = b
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
        )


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
