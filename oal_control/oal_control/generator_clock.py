"""The gait generator's clock as the controller node reads it: the last `gait_state` run on to now.

`gait_state` comes at 10 Hz and on every change; the node decides at its own rate, so it extrapolates the
last message by the time since (cycle + phase + dt / period). Two rules keep its decision points the
batch loop's (oal_sim.closed_loop, which reads the schedule at every step):

- the clock runs one way: a later message a little (under half a cycle) behind the extrapolation of the
  one before does not take a decision point back (the controller would decide it again);
- the ramp-in is not run on past its end: its clock reports cycle 0 from the ramp's start phase on, and
  at its end the running cycle 0 begins at phase 0, a step back of one cycle that the generator announces
  itself (a change: a message at once). Extrapolated across that end the node saw "cycle 1" for a moment
  and then, held by the first rule, slept through the decision points of cycle 0: its first look-ahead
  came at t = 1 cycle, not at the end of the ramp as in batch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from oal_gait.gaits.state_codec import RAMP_IN, GaitState

#: a message this much (cycles) behind the clock is the generator's clock starting again, not jitter
RESTART_CYCLES = 0.5
#: the ramp-in's clock is held this far (cycles) before its end until the generator says it ended (more
#: than the controller's rounding of a decision interval, 1e-9)
RAMP_END_MARGIN = 1e-6


@dataclass(frozen=True)
class ClockReading:
    """The generator's state at a time: what Controller.on_gait_state takes."""

    gait: str
    cycle: int
    phase: float  # 0..1 of the cycle clock
    running: bool
    gait_phase: float  # the gait's own phase, 0..1
    direction: int
    period_s: float


class GeneratorClock:
    """``update(t, gait_state)`` with each message (t: its stamp, s); ``at(t)`` the state run on to t."""

    def __init__(self) -> None:
        self._last: tuple[float, GaitState] | None = None
        self._progress: float | None = None  # cycle + phase last read (running)

    @property
    def last_t(self) -> float | None:
        """The stamp of the last message (s), None before the first."""
        return None if self._last is None else self._last[0]

    def update(self, t: float, gs: GaitState) -> None:
        self._last = (float(t), gs)

    def at(self, t: float) -> ClockReading | None:
        """The generator's state at t (None before its first message)."""
        if self._last is None:
            return None
        t0, gs = self._last
        dt = max(0.0, t - t0) if gs.running else 0.0
        run_on = dt / gs.period_s
        if gs.state == RAMP_IN:  # its end is announced by the generator: not run on across it
            run_on = min(run_on, max(0.0, 1.0 - RAMP_END_MARGIN - gs.phase))
        x = gs.cycle + gs.phase + run_on
        if gs.running and self._progress is not None and self._progress - RESTART_CYCLES < x < self._progress:
            x = self._progress  # jitter: a message a little behind the extrapolation of the one before
        self._progress = x if gs.running else None
        cycle = math.floor(x)
        phase = x - cycle
        direction = 1 if gs.direction is None else gs.direction
        gp = (gs.phase if gs.gait_phase is None else gs.gait_phase) + direction * run_on
        return ClockReading(gs.gait, int(cycle), phase, gs.running, gp % 1.0, direction, gs.period_s)
