"""The look-ahead contract: what the controller asks a predictor, and what it gets back.

A look-ahead decision simulates every candidate (a gait of the libraries, the phase it is entered
at, its direction) from the body's perceived state among the posts the controller knows, and keeps
the one that goes furthest. The predictor is a model (the quasi-static simulator: oal_sim.lookahead);
the controller only sees this interface, so the layers stay one way (docs/closed-loop.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np


class LookaheadError(ValueError):
    """Bad look-ahead input (a state or candidate out of range); one line says what."""


@dataclass(frozen=True)
class Candidate:
    """A gait to switch to now: library name, the gait phase it is entered at (0..1), +1 / -1."""

    gait: str
    phase: float  # fraction of the cycle, [0, 1)
    direction: int = 1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.phase) and 0.0 <= self.phase < 1.0):
            raise LookaheadError(f"candidate {self.gait!r}: phase must be in [0, 1), got {self.phase!r}")
        if self.direction not in (1, -1):
            raise LookaheadError(f"candidate {self.gait!r}: direction must be +1 or -1, got "
                                 f"{self.direction!r}")


@dataclass(frozen=True)
class PlanState:
    """The perceived body at a decision point and what the gait generator is running."""

    t: float  # s, the generator's clock
    pose: np.ndarray  # (3,) com-mean body frame in the world: x, y (m), heading (rad)
    shape: np.ndarray  # (n_joints,) yaw joint angles (rad), head to tail
    gait: str  # the running gait
    gait_phase: float  # its own phase (0..1)
    direction: int  # +1 / -1
    posts: np.ndarray  # (k, 2) m, post centres in the world frame of `pose`


@dataclass(frozen=True)
class Prediction:
    """What a candidate is predicted to do over the horizon."""

    forward_bl: float  # mean forward advance per cycle, each cycle along its own start heading (BL)
    turn_rad: float  # heading change over the horizon
    jammed: bool  # a servo held (torque limit) while the body did not move (the world's jam rule)


class Predictor(Protocol):
    """A model that says what each candidate does from a perceived state (oal_sim.lookahead)."""

    horizon_cycles: float

    def predict(self, state: PlanState, candidates: list[Candidate | None]) -> list[Prediction]:
        """One prediction per candidate, in order; None: stay on the running gait."""
        ...
