"""The trial_recorder's parameters: one table, validated into :class:`RecorderSettings` (no rclpy)."""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from oal_description.params import ROBOT_FILE, Param, ParameterError, ParamTable
from oal_tracking.trials.bagio import DEFAULT_FLUSH_PERIOD_S, KNOWN_TOPICS, resolve_topics

NODE_NAME = "trial_recorder"
DEFAULT_TOPICS = tuple(t.lstrip("/") for t in KNOWN_TOPICS)
MAX_FLUSH_PERIOD_S = 60.0

PARAMETERS = ParamTable(
    NODE_NAME,
    (
        Param(
            "output_dir",
            "str",
            "",
            "directory the bag directory <output_dir>/<trial_name>/ is created in (required)",
        ),
        Param("trial_name", "str", "", "bag directory name (default: <UTC date>_<time>_trial)"),
        Param(
            "topics",
            "str[]",
            DEFAULT_TOPICS,
            "topics to record; known: " + ", ".join(DEFAULT_TOPICS) + "; others as name:pkg/msg/Type",
        ),
        Param(
            "flush_period_s",
            "float",
            DEFAULT_FLUSH_PERIOD_S,
            "close a bag segment and rewrite metadata.yaml this "
            "often (s); a killed recorder loses at most this much",
            low=0.0,
            high=MAX_FLUSH_PERIOD_S,
            low_open=True,
        ),
        Param(
            "min_free_mb",
            "float",
            64.0,
            "refuse to start (and stop) below this free disk space (MB)",
            low=0.0,
        ),
        Param(
            "trial_info", "str", "", "JSON/YAML mapping for the sidecar: gait, gait_parameters, repeat, ..."
        ),
        Param("arena", "str", "", "arena name or file recorded in the sidecar"),
        Param("scene", "bool", True, "publish and record TF world -> link_0 (/tf) and scene/markers (posts, "
              "midline, contacts) from the recorded mocap/midline and joint_states"),
        Param("scene_rate_hz", "float", 20.0, "scene frames per second (the midline's rate at most)",
              low=0.0, high=1000.0, low_open=True),
        ROBOT_FILE,
    ),
)


@dataclass(frozen=True)
class RecorderSettings:
    """Validated parameters of the recorder."""

    output_dir: Path
    trial_name: str
    topics: dict[str, str]  # topic -> message type
    flush_period_s: float
    min_free_bytes: int
    info: dict[str, Any]
    arena: str | None
    robot_file: str | None
    scene: bool = True
    scene_rate_hz: float = 20.0


def parse_trial_info(text: str) -> dict[str, Any]:
    """The ``trial_info`` parameter: a JSON or YAML mapping (gait, gait_parameters, ...)."""
    if not text.strip():
        return {}
    try:
        data = yaml.safe_load(text)  # YAML is a superset of JSON
    except yaml.YAMLError as exc:
        raise ParameterError(f"trial_info: not JSON/YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise ParameterError(f"trial_info: expected a mapping, got {type(data).__name__}")
    return data


def settings_from_parameters(values: Mapping[str, Any]) -> RecorderSettings:
    """Check every value (ParameterError naming the key); the trial name defaults to the UTC time."""
    v = PARAMETERS.check(values)
    output_dir = v["output_dir"].strip()
    if not output_dir:
        raise ParameterError("output_dir: required (the directory to create the bag in)")
    try:
        topics = resolve_topics(v["topics"])
    except ValueError as exc:
        raise ParameterError(f"topics: {exc}") from None
    return RecorderSettings(
        output_dir=Path(output_dir),
        topics=topics,
        trial_name=v["trial_name"].strip() or time.strftime("%Y%m%d_%H%M%S_trial", time.gmtime()),
        flush_period_s=v["flush_period_s"],
        min_free_bytes=int(v["min_free_mb"] * 1e6),
        info=parse_trial_info(v["trial_info"]),
        arena=v["arena"] or None,
        robot_file=v["robot_file"] or None,
        scene=v["scene"],
        scene_rate_hz=v["scene_rate_hz"],
    )
