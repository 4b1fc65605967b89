"""The controller's output (Contract 2): a gait request, and its validation.

A request names a gait of the libraries, the phase to enter it at and the wave direction; the
gait generator (oal_gait.gaits.schedule.GaitSchedule.switch) blends to it continuously. The
decision logic that produces requests lives in :mod:`oal_control.controller`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


class DecisionError(ValueError):
    """A request that cannot be executed (unknown gait, phase outside [0, 2 pi), bad direction)."""


@dataclass(frozen=True)
class GaitRequest:
    """What the controller asks the gait generator to do from time t."""

    gait: str  # a gait name in the libraries (oal_gait.gaits.library.find_gait)
    phase: float  # rad in [0, 2 pi): the gait phase to enter at (the schedule blends to it)
    direction: int  # +1 the gait as designed, -1 played backwards (the wave reversed)
    compliance: str | None  # a compliance preset name (config), None = keep the current one
    reason: str  # one line for the decision log
    t: float  # s, when decided
    t_apply: float | None = None  # s, when the generator is to switch (None: at t; the look-ahead's
    # planning latency puts it a stated delay after t)

    @property
    def apply_at(self) -> float:
        """When the request is to be applied (s): t_apply, or t when it has none."""
        return self.t if self.t_apply is None else self.t_apply

    def __post_init__(self) -> None:
        if not isinstance(self.gait, str) or not self.gait:
            raise DecisionError(f"GaitRequest.gait must be a non-empty gait name, got {self.gait!r}")
        if not (isinstance(self.phase, int | float) and math.isfinite(self.phase)
                and 0.0 <= self.phase < 2.0 * math.pi):
            raise DecisionError(f"GaitRequest.phase must be in [0, 2 pi) rad, got {self.phase!r}")
        if self.direction not in (1, -1):
            raise DecisionError(f"GaitRequest.direction must be +1 or -1, got {self.direction!r}")
        if self.compliance is not None and (not isinstance(self.compliance, str) or not self.compliance):
            raise DecisionError(
                f"GaitRequest.compliance must be a preset name or None, got {self.compliance!r}"
            )
        if not math.isfinite(self.t):
            raise DecisionError(f"GaitRequest.t must be finite, got {self.t!r}")
        if self.t_apply is not None and not (math.isfinite(self.t_apply) and self.t_apply >= self.t):
            raise DecisionError(f"GaitRequest.t_apply must be finite and >= t = {self.t!r}, got "
                                f"{self.t_apply!r}")

    @property
    def phase_cycles(self) -> float:
        """The entry phase as a fraction of a cycle in [0, 1) (the schedule's unit)."""
        return self.phase / (2.0 * math.pi)

    def line(self) -> str:
        """One line for logs: t, gait, phase, direction, compliance, reason."""
        comp = f", compliance {self.compliance}" if self.compliance else ""
        d = "forward" if self.direction > 0 else "reversed"
        at = "" if self.t_apply is None else f" (applied at t={self.t_apply:.2f} s)"
        return f"t={self.t:.2f} s{at}: {self.gait} at phase {self.phase:.2f} rad, {d}{comp}: {self.reason}"
