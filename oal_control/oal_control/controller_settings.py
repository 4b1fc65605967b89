"""The controller node's parameters: one table, validated into :class:`ControllerSettings` (no rclpy)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from oal_control.atlas import Atlas, AtlasError, load_atlas
from oal_control.controller import MAX_DELAY_CYCLES, MODES, PLANNERS, ControllerError, DecisionSettings
from oal_description.arena import Arena, ArenaConfigError, load_arena
from oal_description.params import ROBOT_FILE, Param, ParameterError, ParamTable
from oal_description.robot import Robot
from oal_gait.gaits.library import GaitLibraryError, find_gait

NODE_NAME = "controller"
MAX_RATE_HZ = 200.0

PARAMETERS = ParamTable(
    NODE_NAME,
    (
        ROBOT_FILE,
        Param("mode", "str", "lab", "perception: lab (mocap midline + post map) or proprioceptive "
              "(joint states: present position against the goal, present load)", choices=MODES),
        Param("post_map_file", "str", "", "the posts as the lab measured them: an arena file (path, or a "
              "name under config/arenas); required in lab mode, optional in proprioceptive mode"),
        Param("post_map_seed", "int", -1, "seed of a random arena file (-1 = the file's own)", low=-1),
        Param("atlas_file", "str", "", "the controller's atlas of one-post outcomes (oal control-atlas); "
              "empty = config/control/atlas.json"),
        Param("planner", "str", "atlas", "how decisions are made: atlas (a table of one-post outcomes, "
              "milliseconds) or lookahead (every candidate gait simulated from the perceived state by the "
              "predictor, seconds of CPU per decision; docs/closed-loop.md)", choices=PLANNERS),
        Param("lookahead_delay_cycles", "float", -1.0, "the look-ahead's planning latency (cycles): a plan "
              "decided at t is switched in at t + this x period, planned from the state predicted then "
              "(a plan finished later is dropped, WARN); -1 = one decision interval (half a cycle), 0 = "
              "none (the batch upper bound: in the node every plan is then late)", low=-1.0,
              high=MAX_DELAY_CYCLES),
        Param("lookahead_gaits", "str[]", [], "the look-ahead's candidate gaits (empty = the benchmark's "
              "open-loop gaits)"),
        Param("lookahead_allow_below_min_period", "bool", False, "let the look-ahead choose gaits below "
              "their measured min_period_s at the running period (the generator must then allow them too); "
              "false: only the gaits valid at the period are candidates"),
        Param("lookahead_home", "bool", True, "when staying is predicted to advance less than 0.02 BL in the "
              "cycle and no candidate beats it by the margin, go back to the gait the trial started on "
              "(predicted no worse than staying): a one-cycle plan cannot see a steady gait's gain"),
        Param("lookahead_phases", "float[]", [], "the entry phases (fractions of a cycle) of each candidate "
              "gait (empty = 0 and 0.5)", low=0.0, high=1.0, high_open=True),
        Param("predictor", "str", "quasistatic", "the look-ahead's model: an installed `oal.predictors` "
              "entry point (oal_sim registers quasistatic)", nonempty=True),
        Param("rate_hz", "float", 20.0, "decision rate: Controller.decide is called this often (Hz)",
              low=0.0, high=MAX_RATE_HZ, low_open=True),
        Param("stale_s", "float", 0.5, "perception older than this (mocap midline in lab mode, joint "
              "states in proprioceptive mode) is a dropout: open loop, reported on diagnostics (s)",
              low=0.0, low_open=True),
        Param("perception_budget", "float", 0.3, "fraction of the node's time perception may take (a lab "
              "chain fit or a proprioceptive solve per update): the newest midline / joint state is fed "
              "at every decision point and otherwise as often as this allows", low=0.0, high=1.0,
              low_open=True),
        Param("generator", "str", "gait_generator", "the gait generator node (its ~/switch service)",
              nonempty=True),
        Param("driver", "str", "ax12_driver", "the AX-12A driver node (its `compliance` parameter)",
              nonempty=True),
        Param("plan_log_file", "str", "", "look-ahead: write every plan (its state, candidates and "
              "predictions) as a JSON line to this file, to lay beside the batch closed loop's "
              "(oal_control.plan_log); empty = none"),
        Param("diagnostics_period_s", "float", 0.5, "diagnostics publishing period (s)", low=0.0,
              low_open=True),
    ),
)


@dataclass(frozen=True)
class ControllerSettings:
    """Validated parameters of the controller node."""

    mode: str
    post_map: Arena | None
    rate_hz: float
    stale_s: float
    generator: str
    driver: str
    diagnostics_period_s: float
    perception_budget: float
    decision: DecisionSettings
    atlas: Atlas
    predictor: str = "quasistatic"
    plan_log_file: str = ""  # the look-ahead's plan log (JSON lines), "" = none


def settings_from_parameters(values: Mapping[str, Any], robot: Robot) -> ControllerSettings:
    """Check every value (ParameterError names the key); the post map is loaded and checked here."""
    v = PARAMETERS.check(values)
    post_map: Arena | None = None
    if v["post_map_file"]:
        seed = None if v["post_map_seed"] < 0 else v["post_map_seed"]
        try:
            post_map = load_arena(v["post_map_file"], robot, seed=seed)
        except ArenaConfigError as exc:
            raise ParameterError(f"post_map_file: {exc}") from None
        # the posts only (walls are not what the controller plans with), as the batch closed loop
        post_map = dataclasses.replace(post_map, walls=np.zeros((0, 2, 2)))
    elif v["mode"] == "lab":
        raise ParameterError("post_map_file: lab mode needs the post map (an arena file of the posts)")
    try:
        atlas = load_atlas(v["atlas_file"] or None)
    except AtlasError as exc:
        raise ParameterError(f"atlas_file: {exc}") from None
    decision = DecisionSettings.for_planner(v["planner"])
    d = v["lookahead_delay_cycles"]
    if d != -1.0 and d < 0:
        raise ParameterError(f"lookahead_delay_cycles: must be -1 (one decision interval) or in "
                             f"[0, {MAX_DELAY_CYCLES:g}] cycles, got {d!r}")
    extra: dict[str, Any] = {"lookahead_delay_cycles": None if d == -1.0 else float(d)}
    if v["lookahead_gaits"]:
        for g in v["lookahead_gaits"]:
            try:
                find_gait(str(g))
            except (GaitLibraryError, KeyError) as exc:
                raise ParameterError(f"lookahead_gaits: {exc}") from None
        extra["lookahead_gaits"] = tuple(str(g) for g in v["lookahead_gaits"])
    extra["lookahead_allow_below_min_period"] = bool(v["lookahead_allow_below_min_period"])
    extra["lookahead_home"] = bool(v["lookahead_home"])
    if v["lookahead_phases"]:
        extra["lookahead_phases"] = tuple(float(p) for p in v["lookahead_phases"])
    try:
        decision = dataclasses.replace(decision, **extra)
    except ControllerError as exc:
        raise ParameterError(str(exc)) from None
    if "stale_s" in {f.name for f in dataclasses.fields(DecisionSettings)}:
        decision = dataclasses.replace(decision, stale_s=v["stale_s"])
    return ControllerSettings(
        mode=v["mode"],
        post_map=post_map,
        rate_hz=v["rate_hz"],
        stale_s=v["stale_s"],
        generator=v["generator"],
        driver=v["driver"],
        diagnostics_period_s=v["diagnostics_period_s"],
        perception_budget=v["perception_budget"],
        decision=decision,
        atlas=atlas,
        predictor=v["predictor"],
        plan_log_file=v["plan_log_file"],
    )
