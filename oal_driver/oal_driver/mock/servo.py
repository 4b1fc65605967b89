"""Simulated AX-12A servo: control-table semantics and a simple motion/thermal model.

What the mock bus needs to behave like the real servo at the register level:
goal clamped by the angle limits (angle-limit error bit), motion toward the goal
at the moving speed (0 = the no-load maximum, 59 rpm), present speed and a load
estimate, temperature and voltage, torque enable, the alarm shutdown (overload or
overheating with the shutdown mask, address 18, sets torque limit to 0) and the
recovery by writing a non-zero torque limit, the EEPROM lock (47), REG_WRITE/ACTION
and RESET. Faults are injected with :attr:`external_overload` (the horn is blocked
by a load above the maximum torque), :attr:`overheated` (motor temperature above
the limit) and :attr:`undervolted` (supply below the minimum voltage limit).

Load: with :attr:`output_torque_nm` set (the torque a simulated world needs from this servo,
N m, + = counter-clockwise = increasing ticks), the present load (40) is the drive output of that
torque in load units, saturated at the torque limit (34): the servo cannot exert more, and a servo at
its limit reports the limit; with :attr:`load_model` (oal_driver.mock.load_register) the reading has
the AX-12A's offset, noise and dead band (config/servo_load.yaml). Without a world torque, a
friction-like estimate proportional to speed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from oal_driver.mock.load_register import LoadRegisterModel
from oal_driver.protocol import packet as p1
from oal_driver.protocol.control_table import ControlTable
from oal_driver.protocol.units import (
    NO_LOAD_SPEED_RPM,
    RANGE_DEG,
    RPM_PER_SPEED_UNIT,
    TICKS_MAX,
    direction_bit_from_signed,
    effort_nm_to_load,
)

TICKS_PER_S_PER_RPM = 6.0 / (RANGE_DEG / TICKS_MAX)  # 1 rpm = 6 deg/s = 20.46 ticks/s
AMBIENT_C = 35
OVERHEATED_C = 80
SUPPLY_DECIVOLT = 120
UNDERVOLT_DECIVOLT = 55  # 5.5 V: below the default minimum voltage limit (60 = 6.0 V)
MOVING_LOAD_FRACTION = 0.25  # load estimate at full speed, friction-like


@dataclass
class SimServo:
    """One servo; :meth:`step` advances the physics, the other methods are instructions."""

    servo_id: int
    initial_ticks: float = 512.0
    table: ControlTable = field(init=False)
    position: float = field(init=False)
    external_overload: bool = False
    overheated: bool = False
    undervolted: bool = False
    output_torque_nm: float | None = None  # torque the simulated world asks of this servo (+ = CCW)
    load_model: LoadRegisterModel | None = None  # the register's offset, noise, dead band (None: exact)
    _overload_latched: bool = field(default=False, init=False)
    _registered: tuple[int, bytes] | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        self.table = ControlTable(self.servo_id)
        self.position = float(self.initial_ticks)
        self.table.set("goal_position", round(self.position))
        self._sync_sensors(0.0)

    # -- identity ---------------------------------------------------------------------
    @property
    def id(self) -> int:
        return self.table.get("id")

    @property
    def status_return_level(self) -> int:
        return self.table.get("status_return_level")

    @property
    def return_delay_s(self) -> float:
        return self.table.get("return_delay_time") * 2e-6

    # -- persistent error state (reported in every status packet) ---------------------
    def error_bits(self) -> int:
        bits = 0
        volts = self.table.get("present_voltage")
        if not self.table.get("min_voltage_limit") <= volts <= self.table.get("max_voltage_limit"):
            bits |= p1.ERR_VOLTAGE
        if self.table.get("present_temperature") > self.table.get("temperature_limit"):
            bits |= p1.ERR_OVERHEATING
        if self._overload_latched:
            bits |= p1.ERR_OVERLOAD
        return bits

    # -- physics -------------------------------------------------------------------------
    def _torque_on(self) -> bool:
        return bool(self.table.get("torque_enable")) and self.table.get("torque_limit") > 0

    def step(self, dt: float) -> None:
        """Advance the model by dt seconds."""
        t = self.table
        if self.external_overload and self._torque_on():
            self._overload_latched = True
        alarms = self.error_bits() & t.get("shutdown")
        if alarms & (p1.ERR_OVERLOAD | p1.ERR_OVERHEATING) and t.get("torque_limit") > 0:
            t.set("torque_limit", 0)  # alarm shutdown: torque off until recovered
        velocity = 0.0  # ticks/s, + = CCW
        if self._torque_on() and not self.external_overload and dt > 0:
            units = t.get("moving_speed")
            rpm = NO_LOAD_SPEED_RPM if units == 0 else min(units * RPM_PER_SPEED_UNIT, NO_LOAD_SPEED_RPM)
            vmax = rpm * TICKS_PER_S_PER_RPM
            err = t.get("goal_position") - self.position
            stepmax = vmax * dt
            move = max(-stepmax, min(stepmax, err))
            self.position += move
            velocity = move / dt
        self._sync_sensors(velocity)

    def _sync_sensors(self, velocity_ticks_s: float) -> None:
        t = self.table
        t.set("present_position", min(TICKS_MAX, max(0, round(self.position))))
        speed_units = round(velocity_ticks_s / TICKS_PER_S_PER_RPM / RPM_PER_SPEED_UNIT)
        t.set("present_speed", direction_bit_from_signed(speed_units))
        if self.external_overload and self._torque_on():
            reg = direction_bit_from_signed(1023 * (1 if t.get("goal_position") >= self.position else -1))
        elif self.output_torque_nm is not None:  # the world's torque, up to what the servo can exert
            limit = t.get("torque_limit") if self._torque_on() else 0
            if self.load_model is None:
                reg = effort_nm_to_load(self.output_torque_nm, 1, limit)
            else:
                reg = self.load_model.registers(np.array([self.output_torque_nm]), limit)[0]
        else:
            vmax = NO_LOAD_SPEED_RPM * TICKS_PER_S_PER_RPM
            reg = direction_bit_from_signed(round(1023 * MOVING_LOAD_FRACTION * velocity_ticks_s / vmax))
        t.set("present_load", reg)
        t.set("present_temperature", OVERHEATED_C if self.overheated else AMBIENT_C)
        t.set("present_voltage", UNDERVOLT_DECIVOLT if self.undervolted else SUPPLY_DECIVOLT)
        t.set("moving", int(abs(t.get("goal_position") - self.position) >= 0.5 and self._torque_on()))

    # -- instructions --------------------------------------------------------------------
    def read(self, address: int, length: int) -> tuple[int, bytes]:
        data = self.table.read(address, length)
        if data is None:
            return self.error_bits() | p1.ERR_RANGE, b""
        return self.error_bits(), data

    def _checked(self, address: int, values: bytes) -> int:
        """Error bits for a write without applying it (0 = acceptable)."""
        if self.table.get("lock") and any(a < 24 for a in range(address, address + len(values))):
            return p1.ERR_RANGE  # EEPROM locked until power-off
        return p1.ERR_RANGE if self.table.check_write(address, values) else 0

    def write(self, address: int, values: bytes) -> int:
        """WRITE_DATA: apply and return this instruction's error bits (besides the persistent ones)."""
        bad = self._checked(address, values)
        if bad:
            return bad
        t = self.table
        wrote_torque_limit = address <= 35 and address + len(values) > 34
        self.table.write(address, values, checked=True)
        extra = 0
        if address <= 31 and address + len(values) > 30:
            goal = t.get("goal_position")
            lo, hi = t.get("cw_angle_limit"), t.get("ccw_angle_limit")
            if not (lo == 0 and hi == 0) and not lo <= goal <= hi:  # both 0 = wheel mode
                t.set("goal_position", min(hi, max(lo, goal)))
                extra |= p1.ERR_ANGLE_LIMIT
        if wrote_torque_limit and t.get("torque_limit") > 0:
            self._overload_latched = False  # recovery: a non-zero torque limit clears the alarm
        return extra

    def reg_write(self, address: int, values: bytes) -> int:
        bad = self._checked(address, values)
        if bad:
            return bad
        self._registered = (address, bytes(values))
        self.table.set("registered", 1)
        return 0

    def action(self) -> int:
        if self._registered is None:
            return p1.ERR_INSTRUCTION  # ACTION without a registered REG_WRITE
        address, values = self._registered
        self._registered = None
        self.table.set("registered", 0)
        return self.write(address, values)

    def reset(self) -> None:
        """RESET: factory defaults for the whole table (ID 1); the horn stays where it is."""
        self.table.reset()
        self._registered = None
        self._overload_latched = False
        self.table.set("goal_position", round(self.position))
        self._sync_sensors(0.0)

    def present_position(self) -> int:
        return self.table.get("present_position")
