"""The AX-12A present load register (40) as the servo makes it: the drive output, not a torque sensor.

A servo that must put out torque ``tau`` (N m, + = CCW = increasing ticks) drives its motor at the
fraction tau / full_scale of full drive (full_scale = stall torque at the supply voltage), saturated at
the torque limit (register 34); the register reports that fraction in 1/1023 steps with bit 10 the
direction (1 = CW), plus a fixed per-servo offset, read noise and a dead band (config/servo_load.yaml,
each figure with its source). One model for the mock bus (oal_driver.mock.servo) and the batch
simulation (oal_sim.detection, the closed loop): docs/perception.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from oal_description.configdir import config_path
from oal_description.robot import Robot
from oal_driver.protocol.units import DIRECTION_BIT, LOAD_FRACTION_PER_UNIT, SPEED_UNITS_MAX

REGISTER_MAX = 2047  # bits 0..10; bits 11..15 are always 0 (e-manual, Present Load)
_KEYS = {"noise_sd_units", "offset_sd_units", "dead_band_units"}


class LoadRegisterError(ValueError):
    """A present load reading or a load-model file out of range; the message says what and where."""


def decode_load(value: int, where: str = "present load") -> int:
    """Register 40 (0..2047) as signed units, + = CCW; anything else is out of range (bits 11..15 set)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise LoadRegisterError(f"{where}: expected an integer register value 0..2047, got {value!r}")
    if not 0 <= int(value) <= REGISTER_MAX:
        raise LoadRegisterError(f"{where}: register value {int(value)} out of range 0..2047 "
                                f"(bits 0-9 load, bit 10 direction, bits 11-15 zero)")
    v = int(value)
    magnitude = v & 0x3FF
    return -magnitude if v & DIRECTION_BIT else magnitude


def encode_load(units: int) -> int:
    """Signed units (|units| <= 1023) as register 40: magnitude in bits 0..9, bit 10 set for CW (< 0)."""
    u = int(units)
    if abs(u) > SPEED_UNITS_MAX:
        raise LoadRegisterError(f"present load: {u} units beyond the register's 1023")
    return (-u) | DIRECTION_BIT if u < 0 else u


@dataclass(frozen=True)
class LoadNoise:
    """The register's error figures (units of 1/1023 of max torque), config/servo_load.yaml."""

    noise_sd_units: float = 0.0
    offset_sd_units: float = 0.0
    dead_band_units: int = 0

    @staticmethod
    def ideal() -> LoadNoise:
        """No noise, no offset, no dead band: the drive output quantised, nothing else."""
        return LoadNoise()


def _figure(m: dict[str, Any], key: str, where: str) -> float:
    if key not in m:
        raise LoadRegisterError(f"{where}: missing key {key!r}")
    v = m[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not 0 <= v <= 1023:
        raise LoadRegisterError(f"{where}: {key} must be a number in 0..1023 units, got {v!r}")
    return float(v)


def load_noise(path: str | Path | None = None) -> LoadNoise:
    """The figures of config/servo_load.yaml (or ``path``); unknown keys and bad values are refused."""
    p = Path(path) if path is not None else config_path("servo_load.yaml")
    if not p.is_file():
        raise LoadRegisterError(f"load model file {p}: no such file")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise LoadRegisterError(f"load model file {p}: not valid YAML: {exc}") from None
    if not isinstance(data, dict) or set(data) != {"present_load"}:
        raise LoadRegisterError(f"load model file {p}: expected one mapping 'present_load', got "
                                f"{sorted(data) if isinstance(data, dict) else type(data).__name__}")
    m = data["present_load"]
    where = f"{p}: present_load"
    if not isinstance(m, dict):
        raise LoadRegisterError(f"{where}: expected a mapping, got {m!r}")
    extra = sorted(set(m) - _KEYS)
    if extra:
        raise LoadRegisterError(f"{where}: unknown key(s) {extra}; allowed: {sorted(_KEYS)}")
    band = _figure(m, "dead_band_units", where)
    if band != int(band):
        raise LoadRegisterError(f"{where}: dead_band_units must be a whole number of units, got {band!r}")
    return LoadNoise(_figure(m, "noise_sd_units", where), _figure(m, "offset_sd_units", where), int(band))


class LoadRegisterModel:
    """Present load readings of n servos from the torques they put out (one seeded generator each model).

    ``full_scale_nm``: the torque at full drive (1023 units), the stall torque at the supply voltage.
    """

    def __init__(self, full_scale_nm: float, n_servos: int, noise: LoadNoise | None = None,
                 seed: int | None = 0) -> None:
        if not (math.isfinite(full_scale_nm) and full_scale_nm > 0):
            raise LoadRegisterError(f"full-scale torque must be finite and > 0 N m, got {full_scale_nm!r}")
        if n_servos < 1:
            raise LoadRegisterError(f"need at least one servo, got {n_servos}")
        self.full_scale_nm = float(full_scale_nm)
        self.noise = noise if noise is not None else LoadNoise.ideal()
        self.rng = np.random.default_rng(seed)
        self.offset_units = self.rng.normal(0.0, self.noise.offset_sd_units, n_servos) \
            if self.noise.offset_sd_units > 0 else np.zeros(n_servos)

    @classmethod
    def for_robot(cls, robot: Robot, noise: LoadNoise | None = None,
                  seed: int | None = 0) -> LoadRegisterModel:
        """The yaw servos of a robot: full scale = stall torque x supply / rated voltage (robot.yaml)."""
        a = robot.actuator
        full = a.stall_torque_nm * a.supply_voltage_v / a.rated_voltage_v
        return cls(full, len(robot.yaw_joints), noise, seed)

    @property
    def n_servos(self) -> int:
        return int(self.offset_units.size)

    @property
    def nm_per_unit(self) -> float:
        return self.full_scale_nm * LOAD_FRACTION_PER_UNIT

    def units(self, torque_nm: np.ndarray, torque_limit: int | np.ndarray = SPEED_UNITS_MAX) -> np.ndarray:
        """Signed readings (units, + = CCW) of servos putting out ``torque_nm`` (N m, their own CCW sense)."""
        tau = np.asarray(torque_nm, dtype=float).reshape(-1)
        if tau.size != self.n_servos:
            raise LoadRegisterError(f"need {self.n_servos} servo torques, got {tau.size}")
        if not np.all(np.isfinite(tau)):
            raise LoadRegisterError(f"servo torques must be finite, got {tau.tolist()}")
        limit = np.broadcast_to(np.asarray(torque_limit), tau.shape)
        if np.any((limit < 0) | (limit > SPEED_UNITS_MAX)):
            raise LoadRegisterError(f"torque limit must be 0..1023, got {np.asarray(torque_limit).tolist()}")
        drive = np.clip(tau / self.nm_per_unit, -limit, limit)  # the output cannot exceed the torque limit
        reading = drive + self.offset_units
        if self.noise.noise_sd_units > 0:
            reading = reading + self.rng.normal(0.0, self.noise.noise_sd_units, tau.size)
        reading = np.clip(np.rint(reading), -SPEED_UNITS_MAX, SPEED_UNITS_MAX)
        reading[(np.abs(reading) < self.noise.dead_band_units) | (limit == 0)] = 0.0  # no drive: reads 0
        out: np.ndarray = reading.astype(int)
        return out

    def registers(self, torque_nm: np.ndarray, torque_limit: int | np.ndarray = SPEED_UNITS_MAX) -> list[int]:
        """Register 40 values (0..2047) of servos putting out ``torque_nm``."""
        return [encode_load(int(u)) for u in self.units(torque_nm, torque_limit)]

    def effort_nm(self, torque_nm: np.ndarray,
                  torque_limit: int | np.ndarray = SPEED_UNITS_MAX) -> np.ndarray:
        """What a driver reports as effort (N m): the readings times the full scale / 1023."""
        out: np.ndarray = self.units(torque_nm, torque_limit) * self.nm_per_unit
        return out
