"""AX-12A compliance: the six registers that shape a servo's output, their ranges, and named presets.

The one source of the registers' addresses and ranges (the driver's control table takes them
from here); presets live in config/compliance.yaml. The output law they define, and how the
simulator and the mock servo follow it: docs/compliance.md.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

from oal_description.configdir import config_path

COMPLIANCE_FILE = "compliance.yaml"
#: a servo kind "preset:<name>" (oal sim --servo, the World) names a preset of the file
PRESET_PREFIX = "preset:"
_NAME = re.compile(r"[a-z0-9_]+")


class ComplianceError(ValueError):
    """A compliance register value or preset that is not allowed; the message says which and why."""


@dataclass(frozen=True)
class Register:
    """One AX-12A control-table register of the compliance group (e-manual)."""

    name: str
    address: int
    size: int
    low: int
    high: int
    default: int  # factory value
    doc: str


#: The compliance registers, in control-table order (addresses and ranges from the AX-12A e-manual;
#: slopes 2..128 as the project's control table allows; punch 0x20..0x3FF as the e-manual states).
REGISTERS: tuple[Register, ...] = (
    Register("cw_compliance_margin", 26, 1, 0, 255, 1, "dead band on the clockwise side of the goal, ticks"),
    Register("ccw_compliance_margin", 27, 1, 0, 255, 1, "dead band on the counter-clockwise side, ticks"),
    Register("cw_compliance_slope", 28, 1, 2, 128, 32, "error over which the output rises, CW, ticks"),
    Register("ccw_compliance_slope", 29, 1, 2, 128, 32, "the same, counter-clockwise, ticks"),
    Register("torque_limit", 34, 2, 0, 1023, 1023, "output limit, /1023 of max torque"),
    Register("punch", 48, 2, 32, 1023, 32, "minimum output beyond the margin, /1023 of max torque"),
)
BY_NAME = {r.name: r for r in REGISTERS}
NAMES = tuple(r.name for r in REGISTERS)


def effective_slope(value: int) -> int:
    """The slope the servo uses for a register value: the power of two at or below it (e-manual step
    table: 2..3 -> 2, 4..7 -> 4, ..., 128.. -> 128)."""
    return 1 << (max(int(value), 2).bit_length() - 1)


@dataclass(frozen=True)
class Compliance:
    """Values of the six compliance registers (register units)."""

    cw_compliance_margin: int
    ccw_compliance_margin: int
    cw_compliance_slope: int
    ccw_compliance_slope: int
    torque_limit: int
    punch: int

    def __post_init__(self) -> None:
        for f in fields(self):
            check_register(f.name, getattr(self, f.name))

    @classmethod
    def factory(cls) -> Compliance:
        return cls(**{r.name: r.default for r in REGISTERS})

    @classmethod
    def from_mapping(cls, values: dict[str, Any], where: str = "compliance") -> Compliance:
        unknown = sorted(set(values) - set(NAMES))
        missing = [n for n in NAMES if n not in values]
        if unknown or missing:
            parts = ([f"unknown {', '.join(unknown)}"] if unknown else []) + (
                [f"missing {', '.join(missing)}"] if missing else []
            )
            raise ComplianceError(f"{where}: {'; '.join(parts)} (the registers are {', '.join(NAMES)})")
        try:
            return cls(**{n: values[n] for n in NAMES})
        except ComplianceError as exc:
            raise ComplianceError(f"{where}: {exc}") from None

    def values(self) -> dict[str, int]:
        return {n: int(getattr(self, n)) for n in NAMES}


def check_register(name: str, value: Any) -> int:
    """``value`` if it is an integer within the register's range, else ComplianceError (one line)."""
    reg = BY_NAME.get(name)
    if reg is None:
        raise ComplianceError(f"{name!r} is not a compliance register (allowed: {', '.join(NAMES)})")
    if isinstance(value, bool) or not isinstance(value, int):
        raise ComplianceError(f"{name} must be an integer register value, got {value!r}")
    if not reg.low <= value <= reg.high:
        raise ComplianceError(
            f"{name} = {value} outside the register's range {reg.low}..{reg.high} ({reg.doc})"
        )
    return int(value)


@dataclass(frozen=True)
class CompliancePresets:
    """The named presets of a compliance file."""

    presets: dict[str, Compliance]
    source: Path | None = None

    def get(self, name: str) -> Compliance:
        try:
            return self.presets[name]
        except KeyError:
            raise ComplianceError(
                f"unknown compliance preset {name!r} (in {self.source}: {', '.join(sorted(self.presets))})"
            ) from None

    @property
    def names(self) -> list[str]:
        return sorted(self.presets)


def load_presets(path: str | Path | None = None) -> CompliancePresets:
    """Read and check config/compliance.yaml (or ``path``): every preset names all six registers in
    range; `default` must be there."""
    file = Path(path) if path else config_path(COMPLIANCE_FILE)
    try:
        data = yaml.safe_load(file.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ComplianceError(f"{file}: cannot read the compliance presets: {exc}") from None
    if not isinstance(data, dict) or set(data) != {"presets"} or not isinstance(data["presets"], dict):
        raise ComplianceError(f"{file}: expected one key `presets`, a mapping of name -> the six registers")
    out: dict[str, Compliance] = {}
    for name, values in data["presets"].items():
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise ComplianceError(f"{file}: preset name {name!r} must match [a-z0-9_]+")
        if not isinstance(values, dict):
            raise ComplianceError(f"{file}: preset {name}: expected a mapping of the six registers")
        out[name] = Compliance.from_mapping(values, f"{file}: preset {name}")
    if "default" not in out:
        raise ComplianceError(f"{file}: no `default` preset (the servo's factory values)")
    return CompliancePresets(out, file)
