"""The AX-12A control table: addresses, sizes, defaults, EEPROM/RAM, access, ranges.

From the ROBOTIS AX-12A e-manual. EEPROM (0..23) survives power cycles and is
restored by RESET; RAM (24..49) starts at its defaults on power-up. Writes are
checked entry by entry: read-only entries and out-of-range values are refused
with the range error bit (nothing of that write is applied).
"""

from __future__ import annotations

from dataclasses import dataclass

from oal_description.compliance import BY_NAME as COMPLIANCE

EEPROM = "EEPROM"
RAM = "RAM"


@dataclass(frozen=True)
class Entry:
    address: int
    size: int
    name: str
    default: int
    writable: bool
    area: str
    minimum: int = 0
    maximum: int = 0

    @property
    def span(self) -> range:
        return range(self.address, self.address + self.size)


def _e(
    address: int, size: int, name: str, default: int, writable: bool, lo: int = 0, hi: int | None = None
) -> Entry:
    top = (1 << (8 * size)) - 1 if hi is None else hi
    return Entry(address, size, name, default, writable, EEPROM if address < 24 else RAM, lo, top)


def _c(name: str) -> Entry:
    """A compliance register: address, size, default and range from oal_description.compliance."""
    r = COMPLIANCE[name]
    return _e(r.address, r.size, name, r.default, True, r.low, r.high)


ENTRIES: tuple[Entry, ...] = (
    _e(0, 2, "model_number", 12, False),
    _e(2, 1, "firmware_version", 24, False),
    _e(3, 1, "id", 1, True, 0, 253),
    _e(4, 1, "baud_rate", 1, True, 0, 254),
    _e(5, 1, "return_delay_time", 250, True, 0, 254),
    _e(6, 2, "cw_angle_limit", 0, True, 0, 1023),
    _e(8, 2, "ccw_angle_limit", 1023, True, 0, 1023),
    _e(11, 1, "temperature_limit", 70, True, 0, 150),
    _e(12, 1, "min_voltage_limit", 60, True, 50, 250),
    _e(13, 1, "max_voltage_limit", 140, True, 50, 250),
    _e(14, 2, "max_torque", 1023, True, 0, 1023),
    _e(16, 1, "status_return_level", 2, True, 0, 2),
    _e(17, 1, "alarm_led", 36, True, 0, 127),
    _e(18, 1, "shutdown", 36, True, 0, 127),
    _e(24, 1, "torque_enable", 0, True, 0, 1),
    _e(25, 1, "led", 0, True, 0, 1),
    _c("cw_compliance_margin"),
    _c("ccw_compliance_margin"),
    _c("cw_compliance_slope"),
    _c("ccw_compliance_slope"),
    _e(30, 2, "goal_position", 0, True, 0, 1023),
    _e(32, 2, "moving_speed", 0, True, 0, 1023),
    _c("torque_limit"),
    _e(36, 2, "present_position", 512, False),
    _e(38, 2, "present_speed", 0, False),
    _e(40, 2, "present_load", 0, False),
    _e(42, 1, "present_voltage", 120, False),
    _e(43, 1, "present_temperature", 35, False),
    _e(44, 1, "registered", 0, False),
    _e(46, 1, "moving", 0, False),
    _e(47, 1, "lock", 0, True, 0, 1),
    _c("punch"),
)
TABLE_SIZE = 50
BY_NAME = {e.name: e for e in ENTRIES}
ADDR = {e.name: e.address for e in ENTRIES}
_BY_BYTE = {a: e for e in ENTRIES for a in e.span}
_SPAN = {e.name: (e.address, e.size) for e in ENTRIES}

# The addresses the driver uses (named, so nobody writes a bare 30).
MODEL_NUMBER = ADDR["model_number"]
ID = ADDR["id"]
RETURN_DELAY_TIME = ADDR["return_delay_time"]
CW_ANGLE_LIMIT = ADDR["cw_angle_limit"]
CCW_ANGLE_LIMIT = ADDR["ccw_angle_limit"]
MAX_TORQUE = ADDR["max_torque"]
STATUS_RETURN_LEVEL = ADDR["status_return_level"]
TORQUE_ENABLE = ADDR["torque_enable"]
GOAL_POSITION = ADDR["goal_position"]
MOVING_SPEED = ADDR["moving_speed"]
TORQUE_LIMIT = ADDR["torque_limit"]
PRESENT_POSITION = ADDR["present_position"]
PRESENT_VOLTAGE = ADDR["present_voltage"]
PRESENT_TEMPERATURE = ADDR["present_temperature"]
MOVING = ADDR["moving"]
AX12A_MODEL = 12


def entry_at(address: int) -> Entry | None:
    """The entry a byte address belongs to (None for the reserved gaps 10, 19..23, 45)."""
    return _BY_BYTE.get(address)


class ControlTable:
    """The bytes of one servo's control table, with checked writes."""

    def __init__(self, servo_id: int = 1) -> None:
        self.data = bytearray(TABLE_SIZE)
        self.reset()
        self.set("id", servo_id)

    def reset(self) -> None:
        """Factory defaults (what RESET restores; ID becomes 1)."""
        for e in ENTRIES:
            self.data[e.address : e.address + e.size] = e.default.to_bytes(e.size, "little")

    def get(self, name: str) -> int:
        a, size = _SPAN[name]
        d = self.data
        return d[a] if size == 1 else d[a] | d[a + 1] << 8

    def set(self, name: str, value: int) -> None:
        """Internal update (servo model): no access check."""
        a, size = _SPAN[name]
        v = int(value)
        self.data[a] = v & 0xFF
        if size == 2:
            self.data[a + 1] = (v >> 8) & 0xFF

    def read(self, address: int, length: int) -> bytes | None:
        """Bytes address..address+length-1, or None when that runs past the table."""
        if length < 1 or address < 0 or address + length > TABLE_SIZE:
            return None
        return bytes(self.data[address : address + length])

    def check_write(self, address: int, values: bytes) -> list[str]:
        """Reasons this write would be refused (empty = acceptable)."""
        problems: list[str] = []
        if not values:
            return ["empty write"]
        exact = _BY_BYTE.get(address)
        if exact is not None and exact.address == address and exact.size == len(values):
            # the common case (one whole entry, e.g. a goal position): no copy needed
            if not exact.writable:
                return [f"{exact.name} ({exact.address}) is read-only"]
            v = int.from_bytes(values, "little")
            if not exact.minimum <= v <= exact.maximum:
                return [f"{exact.name} = {v} outside {exact.minimum}..{exact.maximum}"]
            return []
        if address < 0 or address + len(values) > TABLE_SIZE:
            return [
                f"addresses {address}..{address + len(values) - 1} run past the table (0..{TABLE_SIZE - 1})"
            ]
        after = bytearray(self.data)
        after[address : address + len(values)] = values
        touched = {entry_at(a) for a in range(address, address + len(values))}
        for e in sorted((t for t in touched if t is not None), key=lambda t: t.address):
            if not e.writable:
                problems.append(f"{e.name} ({e.address}) is read-only")
                continue
            v = int.from_bytes(after[e.address : e.address + e.size], "little")
            if not e.minimum <= v <= e.maximum:
                problems.append(f"{e.name} = {v} outside {e.minimum}..{e.maximum}")
        return problems

    def write(self, address: int, values: bytes, checked: bool = False) -> list[str]:
        """Apply a write if acceptable (``checked``: the caller has run check_write already);
        return the reasons it was refused otherwise."""
        problems = [] if checked else self.check_write(address, values)
        if not problems:
            self.data[address : address + len(values)] = values
        return problems
