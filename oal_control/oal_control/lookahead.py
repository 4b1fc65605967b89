"""The look-ahead contract: what the controller asks a predictor, and what it gets back.

A look-ahead decision simulates every candidate (a gait of the libraries, the phase it is entered
at, its direction) from the body's perceived state among the posts the controller knows, and keeps
the one that goes furthest. The predictor is a model (the quasi-static simulator: oal_sim.lookahead);
the controller only sees this interface, so the layers stay one way (docs/closed-loop.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Protocol

import numpy as np

from oal_description.arena import Arena
from oal_description.robot import Robot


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
class BlendFrom:
    """The gait the generator ran before its last switch, as the switch found it: a switch blends from
    this gait (its phase going on) into the new one over a quarter period or more (GaitSchedule.switch),
    so a plan made during the blend must rebuild it, not the new gait at full amplitude."""

    gait: str
    gait_phase: float  # its own phase at the switch (0..1)
    direction: int  # +1 / -1
    t: float  # s, the generator's clock at the switch


@dataclass(frozen=True)
class PlanState:
    """The perceived body at a decision point and what the gait generator is running."""

    t: float  # s, the generator's clock
    period_s: float  # the gait period the generator runs (s)
    pose: np.ndarray  # (3,) com-mean body frame in the world: x, y (m), heading (rad)
    shape: np.ndarray  # (n_joints,) yaw joint angles (rad), head to tail
    gait: str  # the running gait
    gait_phase: float  # its own phase (0..1)
    direction: int  # +1 / -1
    posts: np.ndarray  # (k, 2) m, post centres in the world frame of `pose`
    blend_from: BlendFrom | None = None  # the last switch, when it was less than a period before t


@dataclass(frozen=True)
class Prediction:
    """What a candidate is predicted to do over the horizon."""

    forward_bl: float  # mean forward advance per cycle, each cycle along its own start heading (BL)
    turn_rad: float  # heading change over the horizon
    jammed: bool  # a servo held (torque limit) while the body did not move (the world's jam rule)


class PredictorFactory(Protocol):
    """Makes a predictor for a robot among the posts it knows (an ``oal.predictors`` entry point)."""

    def __call__(self, robot: Robot, post_map: Arena) -> Predictor: ...


class Predictor(Protocol):
    """A model that says what each candidate does from a perceived state (oal_sim.lookahead)."""

    horizon_cycles: float

    def predict(self, state: PlanState, candidates: list[Candidate | None], *,
                delay_s: float = 0.0) -> list[Prediction]:
        """One prediction per candidate, in order; None: stay on the running gait. With ``delay_s`` > 0
        (the planning latency) the running schedule is first predicted on from ``state.t`` to
        ``t_apply = state.t + delay_s`` (once, shared by every candidate) and each candidate is switched
        in at ``t_apply`` from that predicted state; the horizon counts from ``t_apply``."""
        ...


@dataclass(frozen=True)
class LookaheadJob:
    """A look-ahead decision's snapshot, handed to the predictor (in the batch loop, or a worker process
    in the node): the perceived state at the decision point t, the candidates, and when the chosen one
    is applied (``t_apply = state.t + delay_s``, the stated planning latency)."""

    state: PlanState
    candidates: list[Candidate | None]
    delay_s: float
    tick: int = 0  # the decision point's index on the generator's clock (the controller's count)

    @property
    def t(self) -> float:
        return self.state.t

    @property
    def t_apply(self) -> float:
        return self.state.t + self.delay_s


PREDICTOR_GROUP = "oal.predictors"


def empty_post_map(robot: Robot) -> Arena:
    """No posts known yet (proprioception senses them as it goes): the predictor's starting map."""
    return Arena(name="sensed", description="posts sensed by proprioception", posts=np.zeros((0, 2)),
                 post_radius_m=0.03 * robot.body_length_m, walls=np.zeros((0, 2, 2)),
                 start_pose=(0.0, 0.0, 0.0))


def load_predictor(name: str, robot: Robot, post_map: Arena) -> Predictor:
    """The predictor registered as ``name`` in the ``oal.predictors`` entry points (oal_sim registers
    ``quasistatic``): the controller node finds the model without importing the simulator's package."""
    found = {ep.name: ep for ep in entry_points(group=PREDICTOR_GROUP)}
    if name not in found:
        raise LookaheadError(f"look-ahead predictor {name!r} is not installed; installed: "
                             f"{', '.join(sorted(found)) or 'none'} (entry points {PREDICTOR_GROUP!r})")
    factory: PredictorFactory = found[name].load()
    return factory(robot, post_map)
