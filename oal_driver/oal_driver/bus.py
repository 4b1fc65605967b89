"""The AX-12A bus as the driver sees it, over dynamixel_sdk (Protocol 1.0). No rclpy.

One :class:`Ax12Bus` owns the serial port: ping and model check, configuration
writes, ONE SYNC_WRITE of every goal per cycle, one READ per servo for feedback
(AX servos have no sync/bulk read), retries with counters, torque off by one
broadcast write, and "port lost" detection (the SDK raises from pyserial).

Reply timeout: dynamixel_sdk waits ``bytes x 10/baud + 2 x LATENCY_TIMER + 2`` ms for
a status packet, LATENCY_TIMER being the module constant
``dynamixel_sdk.port_handler.LATENCY_TIMER`` (16 = the FTDI default latency timer).
A robot's adapter set to 1 ms latency (sysfs ``latency_timer`` / udev rule) answers
within ~1.2 ms (16 bytes + 1 ms), so :class:`Ax12Bus` sets it to
``latency_timer_ms`` (default 1): a missing servo then costs ~4 ms per try, not 34 ms.
"""

from __future__ import annotations

import contextlib
import os
import termios
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeVar

import serial

from oal_description.compliance import BY_NAME as COMPLIANCE
from oal_description.compliance import Compliance
from oal_driver.protocol import control_table as ct
from oal_driver.protocol import packet as p1
from oal_driver.protocol.units import (
    TICKS_MAX,
    angle_limit_ticks,
    angle_limits_rad,
    moving_speed_units,
    rad_to_ticks,
    straight_ticks,
)

if TYPE_CHECKING:
    from oal_description.robot import Robot

COMM_SUCCESS = 0
COMM_NAMES = {0: "success", -1000: "port busy", -1001: "tx failed", -1002: "rx failed",
              -2000: "bad instruction packet", -3000: "rx waiting", -3001: "rx timeout",
              -3002: "rx corrupt", -9000: "not available"}
FEEDBACK_ADDRESS = ct.PRESENT_POSITION  # 36: position, speed, load in one READ of 6 bytes
FEEDBACK_LENGTH = 6
HEALTH_ADDRESS = ct.PRESENT_VOLTAGE  # 42: voltage, temperature
SYNC_WRITE_OVERHEAD = 8  # FF FF FE LEN 83 ADDR L ... CHK
READ_INSTRUCTION_BYTES = 8
STATUS_OVERHEAD = 6
READ_BLOCK_S = 0.001

T = TypeVar("T")


#: the compliance registers in contiguous groups, one WRITE / READ each (addresses 26..29, 34, 48)
COMPLIANCE_GROUPS: tuple[tuple[int, tuple[str, ...]], ...] = (
    (26, ("cw_compliance_margin", "ccw_compliance_margin", "cw_compliance_slope", "ccw_compliance_slope")),
    (34, ("torque_limit",)),
    (48, ("punch",)),
)

class BusError(RuntimeError):
    """A bus problem the node must report (the message says what and where)."""


class PortOpenError(BusError):
    """The serial port cannot be opened."""


class PortLostError(BusError):
    """The serial port disappeared or failed while in use."""


class StartupError(BusError):
    """Servos missing or of the wrong model at start-up."""

    def __init__(self, message: str, missing: Sequence[int], wrong: dict[int, int]) -> None:
        super().__init__(message)
        self.missing = list(missing)
        self.wrong = dict(wrong)


@dataclass(frozen=True)
class ServoJoint:
    """One joint as the driver drives it (robot description + node parameter overrides)."""

    name: str
    servo_id: int
    axis: str  # "yaw" or "pitch"
    direction: int
    offset_ticks: int
    limit_rad: float

    def goal_ticks(self, angle_rad: float) -> tuple[int, bool]:
        """Goal in ticks for a joint angle, clamped to +-limit_rad; (ticks, clamped?).

        Rounded to the nearest tick, but never past the limit: a goal that rounds beyond
        it takes the last tick inside (the servo's own angle limits, 6 and 8, are set to
        those ticks, so the servo never has to clamp a goal itself).
        """
        clamped = min(self.limit_rad, max(-self.limit_rad, angle_rad))
        lo, hi = self.angle_limit_ticks()
        ticks = min(hi, max(lo, rad_to_ticks(clamped, self.direction, self.offset_ticks)))
        return ticks, clamped != angle_rad

    def straight(self) -> int:
        return straight_ticks(self.offset_ticks)

    def angle_limit_ticks(self) -> tuple[int, int]:
        """(CW, CCW) angle limit registers (6, 8) matching +-limit_rad (rounded inward: units.py)."""
        return angle_limit_ticks(self.limit_rad, self.direction, self.offset_ticks)


def enforced_limits_rad(robot: Robot) -> dict[str, tuple[float, float]]:
    """Each joint's (lower, upper) angle (rad) as the driver holds it (its angle limit registers), by name:
    what the URDF states (`oal robot urdf`)."""
    return {j.name: angle_limits_rad(j.limit_rad, j.direction, j.offset_ticks) for j in robot.joints}


@dataclass
class Feedback:
    position: int
    speed: int
    load: int
    error: int
    stamp: float


@dataclass
class ServoCounters:
    transactions: int = 0
    retries: int = 0
    failures: int = 0  # transactions that failed after every retry
    consecutive_failures: int = 0
    last_result: str = "none"
    error_bits: int = 0
    temperature_c: int | None = None
    voltage_v: float | None = None
    last_feedback: Feedback | None = None


@dataclass
class BusCounters:
    sync_writes: int = 0
    reads: int = 0
    writes: int = 0
    wire_bytes: int = 0  # bytes a real bus carried (instructions + expected replies)
    started: float = field(default_factory=time.monotonic)


def wait_for_port(path: str, timeout_s: float, clock: Callable[[], float] = time.monotonic,
                  poll_s: float = 0.05) -> bool:
    """Wait up to timeout_s for a serial port path to appear (a USB adapter enumerating, a mock
    bus's pty link); True when it exists."""
    deadline = clock() + timeout_s
    while not os.path.exists(path):
        if clock() >= deadline:
            return False
        time.sleep(poll_s)
    return True


def _import_sdk() -> Any:
    # at first use: `oal doctor` reports which dynamixel_sdk copy (ROS or pip) this imports
    import dynamixel_sdk

    return dynamixel_sdk


class Ax12Bus:
    """dynamixel_sdk port + Protocol 1.0 handler for a fixed set of joints."""

    def __init__(self, port: str, baud: int, joints: Sequence[ServoJoint], latency_timer_ms: int = 1,
                 retries: int = 2, fail_threshold: int = 5) -> None:
        if not joints:
            raise ValueError("no joints configured")
        ids = [j.servo_id for j in joints]
        if len(set(ids)) != len(ids):
            raise ValueError(f"duplicate servo ids in {ids}")
        if not 1 <= latency_timer_ms <= 255:
            raise ValueError(f"latency_timer_ms must be 1..255, got {latency_timer_ms}")
        self.port_name = port
        self.baud = baud
        self.joints = list(joints)
        self.by_id = {j.servo_id: j for j in joints}
        self.latency_timer_ms = latency_timer_ms
        self.retries = retries
        self.fail_threshold = fail_threshold
        self.counters = {j.servo_id: ServoCounters() for j in joints}
        self.bus = BusCounters()
        self._sdk = _import_sdk()
        self._port: Any = None
        self._ph: Any = None

    # -- port -------------------------------------------------------------------------------
    def open(self) -> None:
        sdk = self._sdk
        sdk.port_handler.LATENCY_TIMER = self.latency_timer_ms  # see the module docstring
        port = sdk.PortHandler(self.port_name)
        port.baudrate = self.baud
        try:
            ok = port.openPort()
        except (serial.SerialException, OSError) as exc:
            raise PortOpenError(f"cannot open serial port {self.port_name!r}: {exc}") from None
        if not ok:
            raise PortOpenError(f"cannot open serial port {self.port_name!r} at {self.baud} baud "
                                "(dynamixel_sdk supports only standard rates)")
        # pyserial waits in select() for at most this long per read instead of returning at
        # once: the SDK's reply loop then sleeps rather than spins (same protocol, no CPU burnt).
        port.ser.timeout = READ_BLOCK_S
        self._port = port
        self._ph = sdk.PacketHandler(1.0)

    @property
    def is_open(self) -> bool:
        return self._port is not None

    def close(self) -> None:
        if self._port is not None:
            # closing a lost port may fail any way; there is nothing to do about it
            with contextlib.suppress(Exception):
                self._port.closePort()
            self._port = None

    def _call(self, fn: Callable[..., T], *args: Any) -> T:
        """Run one SDK call; pyserial/OS errors mean the port is gone."""
        if self._port is None:
            raise PortLostError(f"serial port {self.port_name!r} is not open")
        try:
            return fn(self._port, *args)
        except (serial.SerialException, OSError, termios.error, TypeError) as exc:
            # TypeError: pyserial returns None from read() on a closed fd inside the SDK
            self._port.is_using = False
            raise PortLostError(f"serial port {self.port_name!r} lost: {exc}") from None

    def _resync(self) -> None:
        """After a failed transaction: let a late reply arrive, then drop it (the SDK would
        otherwise take it as the answer to the next request)."""
        time.sleep(self.latency_timer_ms / 1000.0 + 0.001)
        self._call(lambda port: port.clearPort())

    def _account(self, sid: int, result: int, error: int, attempt: int) -> None:
        c = self.counters.get(sid)
        if c is None:
            return
        c.transactions += 1
        if attempt:
            c.retries += 1
        c.last_result = COMM_NAMES.get(result, str(result))
        if result == COMM_SUCCESS:
            c.error_bits = error
            c.consecutive_failures = 0

    def _fail(self, sid: int) -> None:
        c = self.counters.get(sid)
        if c is not None:
            c.failures += 1
            c.consecutive_failures += 1

    def failing(self, sid: int) -> bool:
        return self.counters[sid].consecutive_failures >= self.fail_threshold

    # -- transactions -----------------------------------------------------------------------
    def read(self, sid: int, address: int, length: int,
             retries: int | None = None) -> tuple[list[int], int] | None:
        """READ with retries: (data, error byte) or None after the last retry failed."""
        tries = 1 + (self.retries if retries is None else retries)
        for attempt in range(tries):
            data, result, error = self._call(self._ph.readTxRx, sid, address, length)
            self.bus.reads += 1
            self.bus.wire_bytes += READ_INSTRUCTION_BYTES + STATUS_OVERHEAD + length
            self._account(sid, result, error, attempt)
            if result == COMM_SUCCESS and len(data) == length:
                return list(data), int(error)
            if result == -1001:  # the tty refused the bytes: the adapter is going away
                raise PortLostError(f"serial port {self.port_name!r}: transmit failed")
            self._resync()
        self._fail(sid)
        return None

    def write(self, sid: int, address: int, values: Sequence[int], retries: int | None = None) -> int | None:
        """WRITE with a status reply, retried: the error byte, or None if never answered."""
        tries = 1 + (self.retries if retries is None else retries)
        for attempt in range(tries):
            result, error = self._call(self._ph.writeTxRx, sid, address, len(values), list(values))
            self.bus.writes += 1
            self.bus.wire_bytes += 7 + len(values) + STATUS_OVERHEAD
            self._account(sid, result, error, attempt)
            if result == COMM_SUCCESS:
                return int(error)
            if result == -1001:
                raise PortLostError(f"serial port {self.port_name!r}: transmit failed")
            self._resync()
        self._fail(sid)
        return None

    def write_broadcast(self, address: int, values: Sequence[int]) -> None:
        """One WRITE to the broadcast id (no servo answers)."""
        result = self._call(self._ph.writeTxOnly, p1.BROADCAST_ID, address, len(values), list(values))
        self.bus.wire_bytes += 7 + len(values)
        if result != COMM_SUCCESS:
            raise PortLostError(f"broadcast write failed: {COMM_NAMES.get(result, result)}")

    def sync_write_goals(self, goals: dict[int, int]) -> None:
        """ONE SYNC_WRITE of goal position (30, 2 bytes) for every id in ``goals``."""
        params: list[int] = []
        for sid, ticks in goals.items():
            if not 0 <= ticks <= TICKS_MAX:
                raise ValueError(f"goal {ticks} for servo {sid} outside 0..{TICKS_MAX}")
            params += [sid, ticks & 0xFF, ticks >> 8]
        result = self._call(self._ph.syncWriteTxOnly, ct.GOAL_POSITION, 2, params, len(params))
        if result != COMM_SUCCESS:
            raise PortLostError(f"sync write failed: {COMM_NAMES.get(result, result)}")
        self.bus.sync_writes += 1
        self.bus.wire_bytes += SYNC_WRITE_OVERHEAD + len(params)

    # -- start-up ---------------------------------------------------------------------------
    def ping(self, sid: int, tries: int = 3) -> int | None:
        """Model number of a servo (PING then READ(0, 2) in the SDK), None if it never answers."""
        for attempt in range(tries):
            try:
                model, result, error = self._call(self._ph.ping, sid)
            except IndexError:  # the SDK took a short (stale) status packet as the model reply
                model, result, error = 0, -3002, 0
            self.bus.wire_bytes += 2 * (6 + 6) + 2 + 2
            self._account(sid, result, error, attempt)
            if result == COMM_SUCCESS:
                return int(model)
            self._resync()
        self._fail(sid)
        return None

    def check_servos(self) -> None:
        """Ping every configured servo; raise StartupError listing missing and wrong ones."""
        missing: list[int] = []
        wrong: dict[int, int] = {}
        for j in self.joints:
            model = self.ping(j.servo_id)
            if model is None:
                missing.append(j.servo_id)
            elif model != ct.AX12A_MODEL:
                wrong[j.servo_id] = model
        if missing or wrong:
            parts = []
            if missing:
                names = ", ".join(f"{self.by_id[i].name} (id {i})" for i in missing)
                parts.append(f"missing (no answer to PING): {names}")
            if wrong:
                names = ", ".join(f"{self.by_id[i].name} (id {i}) is model {m}" for i, m in wrong.items())
                parts.append(f"wrong model (expected AX-12A = {ct.AX12A_MODEL}): {names}")
            raise StartupError(f"refusing to start on {self.port_name}: " + "; ".join(parts), missing, wrong)

    def _ensure(self, j: ServoJoint, address: int, size: int, value: int) -> None:
        """Write a register only if it differs (EEPROM wears), checking the answer."""
        got = self.read(j.servo_id, address, size)
        if got is None:
            raise BusError(f"{j.name} (id {j.servo_id}): no answer reading address {address}")
        current = got[0][0] | (got[0][1] << 8 if size == 2 else 0)
        if current == value:
            return
        values = [value & 0xFF] + ([value >> 8] if size == 2 else [])
        err = self.write(j.servo_id, address, values)
        if err is None:
            raise BusError(f"{j.name} (id {j.servo_id}): no answer writing address {address}")
        if err & (p1.ERR_RANGE | p1.ERR_INSTRUCTION | p1.ERR_CHECKSUM):
            raise BusError(
                f"{j.name} (id {j.servo_id}): writing {value} to address {address} refused: "
                + ", ".join(p1.error_names(err))
            )

    def configure(self, moving_speed_rad_s: float, compliance: Compliance | None = None) -> None:
        """Return delay 0, status return level 2, angle limits, moving speed and (given) the compliance
        registers, on every servo."""
        speed = moving_speed_units(moving_speed_rad_s)
        for j in self.joints:
            if compliance is not None:
                for name, value in compliance.values().items():
                    self._ensure(j, COMPLIANCE[name].address, COMPLIANCE[name].size, value)
            self._ensure(j, ct.STATUS_RETURN_LEVEL, 1, 2)
            self._ensure(j, ct.RETURN_DELAY_TIME, 1, 0)
            cw, ccw = j.angle_limit_ticks()
            self._ensure(j, ct.CW_ANGLE_LIMIT, 2, cw)
            self._ensure(j, ct.CCW_ANGLE_LIMIT, 2, ccw)
            self._ensure(j, ct.MOVING_SPEED, 2, speed)

    def write_compliance(self, target: Compliance, current: Compliance | None = None) -> list[str]:
        """Write the compliance registers to every servo: one WRITE per contiguous group that differs
        from ``current`` (26..29 margins and slopes, 34 torque limit, 48 punch; all when None), each
        answer checked. Returns the problems (servo, address, why); empty = all written."""
        want, have = target.values(), None if current is None else current.values()
        problems: list[str] = []
        for address, names in COMPLIANCE_GROUPS:
            if have is not None and all(want[n] == have[n] for n in names):
                continue
            data: list[int] = []
            for n in names:
                size = COMPLIANCE[n].size
                data += [want[n] & 0xFF] + ([want[n] >> 8] if size == 2 else [])
            for j in self.joints:
                err = self.write(j.servo_id, address, data)
                if err is None:
                    problems.append(f"{j.name} (id {j.servo_id}): no answer writing {', '.join(names)}")
                elif err & (p1.ERR_RANGE | p1.ERR_INSTRUCTION | p1.ERR_CHECKSUM):
                    problems.append(f"{j.name} (id {j.servo_id}): writing {', '.join(names)} refused: "
                                    + ", ".join(p1.error_names(err)))
        return problems

    def read_compliance(self, sid: int) -> Compliance | None:
        """The six compliance registers of one servo as it reports them (None: no answer)."""
        values: dict[str, int] = {}
        for address, names in COMPLIANCE_GROUPS:
            length = sum(COMPLIANCE[n].size for n in names)
            got = self.read(sid, address, length)
            if got is None:
                return None
            d, off = got[0], 0
            for n in names:
                size = COMPLIANCE[n].size
                values[n] = d[off] | (d[off + 1] << 8 if size == 2 else 0)
                off += size
        return Compliance.from_mapping(values, f"servo {sid}")

    def set_moving_speed(self, speed_rad_s: float) -> None:
        units = moving_speed_units(speed_rad_s)
        for j in self.joints:
            if self.write(j.servo_id, ct.MOVING_SPEED, [units & 0xFF, units >> 8]) is None:
                raise BusError(f"{j.name} (id {j.servo_id}): no answer setting the moving speed")

    def set_torque(self, on: bool, ids: Iterable[int] | None = None) -> list[int]:
        """Torque enable (24) on the given servos (default all); ids that did not answer."""
        failed = []
        for sid in ids if ids is not None else self.by_id:
            if self.write(sid, ct.TORQUE_ENABLE, [1 if on else 0]) is None:
                failed.append(sid)
        return failed

    def torque_off_all(self) -> None:
        """Torque off on every servo by ONE broadcast write of address 24."""
        self.write_broadcast(ct.TORQUE_ENABLE, [0])

    # -- feedback ---------------------------------------------------------------------------
    def read_feedback(self, sid: int, retries: int | None = None) -> Feedback | None:
        """Present position, speed and load (36..41) in one READ."""
        got = self.read(sid, FEEDBACK_ADDRESS, FEEDBACK_LENGTH, retries)
        if got is None:
            return None
        d, err = got
        fb = Feedback(
            position=d[0] | d[1] << 8,
            speed=d[2] | d[3] << 8,
            load=d[4] | d[5] << 8,
            error=err,
            stamp=time.monotonic(),
        )
        self.counters[sid].last_feedback = fb
        return fb

    def read_health(self, sid: int) -> bool:
        """Voltage and temperature (42, 43) into the counters; False if no answer."""
        got = self.read(sid, HEALTH_ADDRESS, 2)
        if got is None:
            return False
        c = self.counters[sid]
        c.voltage_v = got[0][0] / 10.0
        c.temperature_c = got[0][1]
        return True

    def recover(self, sid: int, torque_limit: int | None = None) -> bool:
        """Alarm recovery: torque limit back to max torque (14), or to ``torque_limit`` when lower (the
        compliance setting), and torque on (e-manual, 34)."""
        got = self.read(sid, ct.MAX_TORQUE, 2)
        if got is None:
            return False
        top = got[0][0] | got[0][1] << 8
        if torque_limit is not None:
            top = min(top, torque_limit)
        if self.write(sid, ct.TORQUE_LIMIT, [top & 0xFF, top >> 8]) is None:
            return False
        return self.write(sid, ct.TORQUE_ENABLE, [1]) is not None

    def utilisation(self, since_bytes: int, since_t: float, now: float) -> float:
        """Fraction of wall time a real bus at this baud would have been busy."""
        dt = now - since_t
        return 0.0 if dt <= 0 else (self.bus.wire_bytes - since_bytes) * 10.0 / self.baud / dt
