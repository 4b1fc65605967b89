"""Encode and decode the `gait_state` diagnostic_msgs/DiagnosticArray (the project's interface contract).

Layout, version 2: one DiagnosticStatus named ``gait_generator`` (message = state,
hardware_id = gait), its ``values`` the key/value strings of :data:`FIELDS`, in that order:

    gait      str    gait name                               e.g. "sparse_ellipse"
    cycle     int    0-based running cycle (idle: cycles done) e.g. "2"
    phase     float  0..1 within the cycle, %.9f             e.g. "0.250000000"
    running   bool   "true" unless state is idle             e.g. "true"
    period_s  float  gait period (s), repr()                 e.g. "4.0"
    state     str    idle | ramp_in | running | ramp_out
    cycles    int    target cycle count, 0 = until stopped
    envelope  float  ramp amplitude factor 0..1, %.9f
    blend     float  0..1 from the previous gait, %.9f; "" when not blending
    version   int    this layout's version, "2" (absent in bags recorded before it: read as 1)
    direction int    +1 the gait as designed, -1 played backwards (the wave reversed)   [v2]
    gait_phase float the gait's own phase 0..1, %.9f: after a switch it may be offset from
                     `phase` (the cycle clock) and run backwards (direction -1)         [v2]

`phase` stays the progress through the running cycle (time based: trial analysis times the
cycles from it); version 1 messages (no direction, gait_phase) decode, read as direction +1
and gait_phase = phase.

Decoding needs state, cycle, phase and period_s; the other fields may be absent (hand-built
or older messages). Unknown keys, bad values and contradictions (running vs state) are
refused with :class:`GaitStateError`. Pure Python: no rclpy; a mapping, (key, value) pairs or
items with ``key`` and ``value`` attributes (rclpy or rosbags KeyValue) decode.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, cast

VERSION = 2
KNOWN_VERSIONS = (1, 2)
STATUS_NAME = "gait_generator"
IDLE, RAMP_IN, RUNNING, RAMP_OUT = "idle", "ramp_in", "running", "ramp_out"
STATES = (IDLE, RAMP_IN, RUNNING, RAMP_OUT)


class GaitStateError(ValueError):
    """A `gait_state` that does not follow the contract; the message says which key and why."""


@dataclass(frozen=True)
class FieldSpec:
    """One key of the layout."""

    key: str
    kind: str  # str | int | float | bool | state | optional float
    required: bool
    doc: str


FIELDS: tuple[FieldSpec, ...] = (
    FieldSpec("gait", "str", False, "gait name"),
    FieldSpec("cycle", "int", True, "0-based index of the running cycle; when idle, cycles completed"),
    FieldSpec("phase", "float", True, "0..1 within the cycle"),
    FieldSpec("running", "bool", False, "true unless state is idle"),
    FieldSpec("period_s", "float", True, "gait period (s), > 0"),
    FieldSpec("state", "state", True, "idle | ramp_in | running | ramp_out"),
    FieldSpec("cycles", "int", False, "target number of cycles, 0 = until stopped"),
    FieldSpec("envelope", "float", False, "ramp amplitude factor 0..1"),
    FieldSpec(
        "blend", "optional float", False, "0..1 from the previous gait to this one; empty when not blending"
    ),
    FieldSpec("version", "int", False, f"layout version ({VERSION})"),
    FieldSpec("direction", "int", False, "+1 as designed, -1 played backwards"),
    FieldSpec("gait_phase", "float", False, "the gait's own phase 0..1"),
)
KEYS = tuple(f.key for f in FIELDS)
REQUIRED = tuple(f.key for f in FIELDS if f.required)
_BY_KEY = {f.key: f for f in FIELDS}


@dataclass(frozen=True)
class GaitState:
    """One decoded `gait_state` (None: the field was absent from the message)."""

    state: str
    cycle: int
    phase: float
    period_s: float
    gait: str = ""
    cycles: int | None = None
    envelope: float | None = None
    blend: float | None = None
    direction: int | None = None
    gait_phase: float | None = None

    @property
    def running(self) -> bool:
        """The contract's ``running`` flag: the generator is not idle."""
        return self.state != IDLE


def _check(key: str, value: Any) -> Any:
    """``value`` if it is allowed for ``key``, else GaitStateError."""
    if key == "state" and value not in STATES:
        raise GaitStateError(f"gait_state: state {value!r} is not one of {', '.join(STATES)}")
    if key in ("cycle", "cycles") and value < 0:
        raise GaitStateError(f"gait_state: {key} must be >= 0, got {value}")
    if key == "direction" and value not in (1, -1):
        raise GaitStateError(f"gait_state: direction must be 1 or -1, got {value}")
    if key in ("phase", "envelope", "blend", "gait_phase") and value is not None and not 0.0 <= value <= 1.0:
        raise GaitStateError(f"gait_state: {key} must be in [0, 1], got {value!r}")
    if key == "period_s" and not (math.isfinite(value) and value > 0):
        raise GaitStateError(f"gait_state: period_s must be a finite number > 0, got {value!r}")
    if key == "version" and value not in KNOWN_VERSIONS:
        raise GaitStateError(
            f"gait_state: layout version {value} is not known (this decoder reads "
            f"{', '.join(map(str, KNOWN_VERSIONS))})"
        )
    return value


def _parse(key: str, text: str) -> Any:
    kind = _BY_KEY[key].kind
    try:
        if kind in ("str", "state"):
            value: Any = text
        elif kind == "int":
            value = int(text)
        elif kind == "bool":
            if text not in ("true", "false"):
                raise ValueError(text)
            value = text == "true"
        elif kind == "optional float":
            value = None if text == "" else float(text)
        else:
            value = float(text)
    except ValueError:
        raise GaitStateError(f"gait_state: {key} {text!r} is not a valid {kind}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise GaitStateError(f"gait_state: {key} must be finite, got {text!r}")
    return _check(key, value)


def _as_mapping(values: Mapping[str, str] | Iterable[Any]) -> dict[str, str]:
    if isinstance(values, Mapping):
        items = list(values.items())
    else:
        items = []
        for kv in cast(Iterable[Any], values):
            if hasattr(kv, "key") and hasattr(kv, "value"):
                items.append((kv.key, kv.value))
            elif isinstance(kv, tuple) and len(kv) == 2:
                items.append(kv)
            else:
                raise GaitStateError(
                    f"gait_state: values must be a mapping, KeyValue-like items or (key, value) "
                    f"pairs, got an item {kv!r}"
                )
    out: dict[str, str] = {}
    for k, v in items:
        if not isinstance(k, str) or not isinstance(v, str):
            raise GaitStateError(f"gait_state: keys and values are strings, got {k!r}: {v!r}")
        if k in out:
            raise GaitStateError(f"gait_state: key {k!r} repeats")
        out[k] = v
    return out


def parse_fields(values: Mapping[str, str] | Iterable[Any]) -> dict[str, Any]:
    """The typed values of the keys present (a partial update); unknown keys and bad values refused."""
    kv = _as_mapping(values)
    unknown = sorted(set(kv) - set(KEYS))
    if unknown:
        raise GaitStateError(
            f"gait_state: unknown key(s) {', '.join(map(repr, unknown))}; allowed: {', '.join(KEYS)}"
        )
    out = {k: _parse(k, kv[k]) for k in KEYS if k in kv}
    if "running" in out and "state" in out and out["running"] != (out["state"] != IDLE):
        raise GaitStateError(
            f"gait_state: running {kv['running']!r} contradicts state {out['state']!r} "
            "(running is true unless the state is idle)"
        )
    return out


def decode_gait_state(values: Mapping[str, str] | Iterable[Any]) -> GaitState:
    """One `gait_state` status's values (mapping, pairs or KeyValue items) as a :class:`GaitState`."""
    f = parse_fields(values)
    missing = [k for k in REQUIRED if k not in f]
    if missing:
        raise GaitStateError(
            f"gait_state: missing key(s) {', '.join(missing)} (required: {', '.join(REQUIRED)})"
        )
    return GaitState(
        state=f["state"],
        cycle=f["cycle"],
        phase=f["phase"],
        period_s=f["period_s"],
        gait=f.get("gait", ""),
        cycles=f.get("cycles"),
        envelope=f.get("envelope"),
        blend=f.get("blend"),
        direction=f.get("direction"),
        gait_phase=f.get("gait_phase"),
    )


def encode_gait_state(s: GaitState) -> list[tuple[str, str]]:
    """The status values of ``s`` as (key, value) strings in the layout's order (absent fields omitted)."""
    for key in (f.key for f in FIELDS if f.kind not in ("str", "bool") and f.key != "version"):
        value = getattr(s, key)
        if isinstance(value, float) and not math.isfinite(value):
            raise GaitStateError(f"gait_state: {key} must be finite, got {value!r}")
        if value is not None:
            _check(key, value)
    text: dict[str, str | None] = {
        "gait": s.gait,
        "cycle": str(int(s.cycle)),
        "phase": f"{s.phase:.9f}",
        "running": "true" if s.running else "false",
        "period_s": repr(float(s.period_s)),
        "state": s.state,
        "cycles": None if s.cycles is None else str(int(s.cycles)),
        "envelope": None if s.envelope is None else f"{s.envelope:.9f}",
        "blend": "" if s.blend is None else f"{s.blend:.9f}",
        "version": str(VERSION),
        "direction": None if s.direction is None else str(int(s.direction)),
        "gait_phase": None if s.gait_phase is None else f"{s.gait_phase:.9f}",
    }
    return [(k, v) for k, v in text.items() if v is not None]
