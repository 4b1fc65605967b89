"""The gait generator's run-time switch request: the values of ``~/switch`` (a documented use of the
standard rcl_interfaces/srv/SetParametersAtomically) and their validation (no rclpy).

The request's ``parameters`` name what to switch to, the reply's ``result`` is
(successful, reason); a refused request leaves the running gait unchanged.

    gait             string   a gait of the libraries (config/gaits/*.yaml)      required
    phase            double   gait phase to enter at, fraction of a cycle [0, 1)  required
    direction        integer  +1 as designed, -1 played backwards                 required
    period_s         double   new period (s, > 0); absent = keep the current one  optional
    amplitude_scale  double   new amplitude factor (> 0); absent = keep           optional
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

#: the service, relative to the gait generator node (type rcl_interfaces/srv/SetParametersAtomically)
SWITCH_SERVICE = "switch"
REQUIRED = ("gait", "phase", "direction")
OPTIONAL = ("period_s", "amplitude_scale")


class SwitchRequestError(ValueError):
    """A switch request that does not follow the layout; the message names the key and what is allowed."""


@dataclass(frozen=True)
class SwitchRequest:
    gait: str
    phase: float  # fraction of a cycle, [0, 1)
    direction: int  # +1 / -1
    period_s: float | None = None
    amplitude_scale: float | None = None

    def values(self) -> dict[str, str | float | int]:
        """The request's parameters (name -> value) in the layout's types."""
        out: dict[str, str | float | int] = {
            "gait": self.gait,
            "phase": float(self.phase),
            "direction": int(self.direction),
        }
        if self.period_s is not None:
            out["period_s"] = float(self.period_s)
        if self.amplitude_scale is not None:
            out["amplitude_scale"] = float(self.amplitude_scale)
        return out


def _number(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SwitchRequestError(f"switch request: {key} must be a finite number, got {value!r}")
    return float(value)


def parse_switch(values: Mapping[str, Any]) -> SwitchRequest:
    """Check a request's values; unknown or missing keys and bad values raise SwitchRequestError."""
    unknown = sorted(set(values) - set(REQUIRED) - set(OPTIONAL))
    if unknown:
        raise SwitchRequestError(
            f"switch request: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(REQUIRED + OPTIONAL)}"
        )
    missing = [k for k in REQUIRED if k not in values]
    if missing:
        raise SwitchRequestError(
            f"switch request: missing {', '.join(missing)} (required: {', '.join(REQUIRED)})"
        )
    gait = values["gait"]
    if not isinstance(gait, str) or not gait:
        raise SwitchRequestError(f"switch request: gait must be a non-empty gait name, got {gait!r}")
    phase = _number("phase", values["phase"])
    if not 0.0 <= phase < 1.0:
        raise SwitchRequestError(
            f"switch request: phase must be a fraction of a cycle in [0, 1), got {phase!r}"
        )
    direction = values["direction"]
    if isinstance(direction, bool) or direction not in (1, -1):
        raise SwitchRequestError(f"switch request: direction must be the integer 1 or -1, got {direction!r}")
    extra: dict[str, float] = {}
    for key in OPTIONAL:
        if key in values:
            extra[key] = _number(key, values[key])
            if extra[key] <= 0:
                raise SwitchRequestError(f"switch request: {key} must be > 0, got {extra[key]!r}")
    return SwitchRequest(gait, phase, int(direction), extra.get("period_s"), extra.get("amplitude_scale"))
