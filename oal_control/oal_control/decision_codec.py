"""Encode and decode the controller's decisions topic, ``controller/decisions`` (diagnostic_msgs/
DiagnosticArray): one status per message, named ``controller``, like ``gait_state`` (no rclpy).

Layout, version 1 (message = the decision's reason, hardware_id = the controller's mode; the values
in this order):

    t            float  s, when decided (the node's clock), repr()
    t_apply      float  s, when the switch is applied (the look-ahead's planning latency after t), repr();
                        "" = at once (at t); optional when decoding (older bags)
    gait         str    the gait requested
    phase        float  rad in [0, 2 pi), the gait phase entered at, %.6f
    direction    int    +1 as designed, -1 reversed
    compliance   str    compliance preset requested; "" = keep the current one
    reason       str    one line
    mode         str    lab | proprioceptive
    outcome      str    sent (request on its way) | accepted | refused (the generator's reply)
    reply        str    the generator's (or driver's) answer; "" while sent
    version      int    "1"

A decision appears twice: when sent and with its outcome. Unknown keys and bad values are refused
with :class:`DecisionCodecError` (one line naming the key).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

VERSION = 1
STATUS_NAME = "controller"
TOPIC = "controller/decisions"
OUTCOMES = ("sent", "accepted", "refused")
KEYS = ("t", "t_apply", "gait", "phase", "direction", "compliance", "reason", "mode", "outcome", "reply",
        "version")


class DecisionCodecError(ValueError):
    """A decisions message that does not follow the layout; the message says which key and why."""


@dataclass(frozen=True)
class DecisionRecord:
    t: float
    gait: str
    phase: float  # rad
    direction: int
    compliance: str  # "" = keep
    reason: str
    mode: str
    outcome: str
    reply: str = ""
    t_apply: float | None = None  # None: applied at t

    def __post_init__(self) -> None:
        if not math.isfinite(self.t):
            raise DecisionCodecError(f"decision: t must be finite, got {self.t!r}")
        if self.t_apply is not None and not (math.isfinite(self.t_apply) and self.t_apply >= self.t):
            raise DecisionCodecError(f"decision: t_apply must be finite and >= t, got {self.t_apply!r}")
        if not self.gait:
            raise DecisionCodecError("decision: gait is empty")
        if not (math.isfinite(self.phase) and 0.0 <= self.phase < 2.0 * math.pi):
            raise DecisionCodecError(f"decision: phase must be in [0, 2 pi) rad, got {self.phase!r}")
        if self.direction not in (1, -1):
            raise DecisionCodecError(f"decision: direction must be 1 or -1, got {self.direction!r}")
        if self.outcome not in OUTCOMES:
            raise DecisionCodecError(f"decision: outcome {self.outcome!r} is not one of {OUTCOMES}")


def encode_decision(d: DecisionRecord) -> list[tuple[str, str]]:
    """The status values of ``d`` as (key, value) strings in the layout's order."""
    text = {
        "t": repr(float(d.t)),
        "t_apply": "" if d.t_apply is None else repr(float(d.t_apply)),
        "gait": d.gait,
        "phase": f"{d.phase:.6f}",
        "direction": str(int(d.direction)),
        "compliance": d.compliance,
        "reason": d.reason,
        "mode": d.mode,
        "outcome": d.outcome,
        "reply": d.reply,
        "version": str(VERSION),
    }
    return [(k, text[k]) for k in KEYS]


def _pairs(values: Mapping[str, str] | Iterable[Any]) -> dict[str, str]:
    if isinstance(values, Mapping):
        items = list(values.items())
    else:
        items = []
        for kv in values:
            items.append((kv.key, kv.value) if hasattr(kv, "key") and hasattr(kv, "value") else tuple(kv))
    out: dict[str, str] = {}
    for k, v in items:
        if not isinstance(k, str) or not isinstance(v, str):
            raise DecisionCodecError(f"decision: keys and values are strings, got {k!r}: {v!r}")
        out[k] = v
    return out


def decode_decision(values: Mapping[str, str] | Iterable[Any]) -> DecisionRecord:
    """One ``controller`` status's values (mapping, pairs or KeyValue items) as a DecisionRecord."""
    kv = _pairs(values)
    unknown = sorted(set(kv) - set(KEYS))
    if unknown:
        raise DecisionCodecError(f"decision: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(KEYS)}")
    missing = [k for k in KEYS if k not in kv and k != "t_apply"]
    if missing:
        raise DecisionCodecError(f"decision: missing key(s) {', '.join(missing)}")
    if kv["version"] != str(VERSION):
        raise DecisionCodecError(f"decision: layout version {kv['version']!r} is not known (reads {VERSION})")
    try:
        t, phase, direction = float(kv["t"]), float(kv["phase"]), int(kv["direction"])
        t_apply = float(kv["t_apply"]) if kv.get("t_apply", "") else None
    except ValueError as exc:
        raise DecisionCodecError(f"decision: t, t_apply, phase or direction is not a number: {exc}") from None
    return DecisionRecord(t, kv["gait"], phase, direction, kv["compliance"], kv["reason"], kv["mode"],
                          kv["outcome"], kv["reply"], t_apply)
