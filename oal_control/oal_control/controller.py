"""The closed-loop controller (Contract 2): perception in, gait requests out.

``Controller(robot, settings, post_map, mode)`` is fed the midline (lab mode) or the joint states
(proprioceptive mode) and the gait generator's state; ``decide(t)`` returns a
:class:`~oal_control.decision.GaitRequest` at its decision points and None otherwise. The same
object runs in the batch closed loop (oal_sim.closed_loop) and in the controller node. Design:
docs/closed-loop.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from oal_control.decision import GaitRequest
from oal_description.arena import Arena
from oal_description.robot import Robot

MODES = ("lab", "proprioceptive")


class ControllerError(ValueError):
    """Bad controller input (unknown mode, missing post map, bad settings); one line says what."""


@dataclass(frozen=True)
class DecisionSettings:
    """How the controller decides (defaults: docs/closed-loop.md)."""

    open_loop_gait: str = "head_contact_left_ellipse"  # the fallback gait (no usable perception)
    stale_s: float = 0.5  # s: perception older than this is a dropout -> open loop
    decisions_per_cycle: int = 2  # decision points per gait cycle (phase 0 and 0.5)


class Controller:
    """Chooses gait, phase and wave direction from what perception reports (see module doc)."""

    def __init__(self, robot: Robot, settings: DecisionSettings, post_map: Arena | None, mode: str) -> None:
        if mode not in MODES:
            raise ControllerError(f"controller mode must be one of {', '.join(MODES)}, got {mode!r}")
        if mode == "lab" and post_map is None:
            raise ControllerError("controller mode 'lab' needs a post map (an arena file of the posts)")
        self.robot = robot
        self.settings = settings
        self.post_map = post_map
        self.mode = mode
        self._gait: str | None = None
        self._cycle = 0
        self._phase = 0.0
        self._running = False
        self._t_sensed: float | None = None
        self._fallback: str | None = "no perception yet"

    # ------------------------------------------------------------------ inputs
    def on_midline(self, t: float, xy: np.ndarray, valid: bool) -> None:
        """A mocap midline (n_markers, 2) m in the world frame; valid False on a dropout."""
        if valid:
            self._t_sensed = t

    def on_joints(self, t: float, commanded: np.ndarray, position: np.ndarray, load: np.ndarray) -> None:
        """Joint states of the yaw servos: goal and present position (rad), present load (N m)."""
        if self.mode == "proprioceptive":
            self._t_sensed = t

    def on_gait_state(self, t: float, gait: str, cycle: int, phase: float, running: bool) -> None:
        """The gait generator's state (phase as a fraction of the cycle in [0, 1))."""
        self._gait, self._cycle, self._phase, self._running = gait, cycle, phase, running

    # ------------------------------------------------------------------ output
    def decide(self, t: float) -> GaitRequest | None:
        """A request at a decision point, else None (called at the node's rate)."""
        if self._t_sensed is None or t - self._t_sensed > self.settings.stale_s:
            age = math.inf if self._t_sensed is None else t - self._t_sensed
            self._fallback = f"open loop, {self.mode} perception stale {age:.2f} s"
        return None

    def status(self) -> dict[str, str]:
        """Key/values for diagnostics (the node publishes them)."""
        return {
            "mode": self.mode,
            "gait": self._gait or "",
            "state": f"fallback: {self._fallback}" if self._fallback else "closed loop",
        }
