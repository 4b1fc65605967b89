"""AX-12A unit conversions: the one tested place for ticks, speed and load units.

Register meanings and signs (AX-12A e-manual): docs/driver.md.
"""

from __future__ import annotations

import math

TICKS_MAX = 1023
TICKS_CENTRE = 512
RANGE_DEG = 300.0
RAD_PER_TICK = math.radians(RANGE_DEG) / TICKS_MAX  # 0.29 deg per tick
RPM_PER_SPEED_UNIT = 0.111
RAD_S_PER_SPEED_UNIT = RPM_PER_SPEED_UNIT * 2.0 * math.pi / 60.0
SPEED_UNITS_MAX = 1023
#: Fastest moving speed the register can ask for (1023 units, ~11.9 rad/s); 0 means the no-load maximum.
MAX_MOVING_SPEED_RAD_S = SPEED_UNITS_MAX * RAD_S_PER_SPEED_UNIT
NO_LOAD_SPEED_RPM = 59.0  # AX-12A at 12 V; what moving speed 0 gives
DIRECTION_BIT = 1 << 10  # bit 10 of present speed / present load: CW
LOAD_FRACTION_PER_UNIT = 1.0 / 1023.0  # ~0.1 % of maximum torque per unit
STALL_TORQUE_NM = 1.5  # AX-12A at 12 V


def _check_direction(direction: int) -> None:
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction!r}")


def ticks_to_rad(ticks: float, direction: int = 1, offset_ticks: int = 0) -> float:
    """Joint angle (rad) of a present/goal position in ticks."""
    _check_direction(direction)
    return direction * (ticks - TICKS_CENTRE - offset_ticks) * RAD_PER_TICK


def rad_to_ticks_exact(angle_rad: float, direction: int = 1, offset_ticks: int = 0) -> float:
    """Unrounded, unclamped tick value of a joint angle (for checks and clamping)."""
    _check_direction(direction)
    return TICKS_CENTRE + offset_ticks + direction * angle_rad / RAD_PER_TICK


def rad_to_ticks(angle_rad: float, direction: int = 1, offset_ticks: int = 0) -> int:
    """Goal position (ticks, 0..1023) of a joint angle; rounds to nearest, clamps to the servo range.

    Raises ValueError for NaN/inf: a non-finite angle must never reach the bus.
    """
    if not math.isfinite(angle_rad):
        raise ValueError(f"joint angle must be finite, got {angle_rad!r}")
    ticks = round(rad_to_ticks_exact(angle_rad, direction, offset_ticks))
    return min(TICKS_MAX, max(0, ticks))


def angle_limit_ticks(limit_rad: float, direction: int = 1, offset_ticks: int = 0) -> tuple[int, int]:
    """(CW, CCW) angle limit registers (6, 8) for a symmetric software limit +-limit_rad.

    Rounded inward, so the servo's own limit never lets a joint past the software limit: the
    one source of the joint range the driver enforces (its goals and registers) and the URDF states.
    """
    a = rad_to_ticks_exact(-limit_rad, direction, offset_ticks)
    b = rad_to_ticks_exact(limit_rad, direction, offset_ticks)
    lo, hi = sorted((a, b))
    return max(0, math.ceil(lo - 1e-9)), min(TICKS_MAX, math.floor(hi + 1e-9))


def angle_limits_rad(limit_rad: float, direction: int = 1, offset_ticks: int = 0) -> tuple[float, float]:
    """(lower, upper) joint angle (rad) the servo is held within: its angle limit registers as angles."""
    ticks = angle_limit_ticks(limit_rad, direction, offset_ticks)
    a, b = (ticks_to_rad(t, direction, offset_ticks) for t in ticks)
    return min(a, b), max(a, b)


def straight_ticks(offset_ticks: int = 0) -> int:
    """Goal of a joint held straight (angle 0): 512 + offset."""
    return min(TICKS_MAX, max(0, TICKS_CENTRE + offset_ticks))


def signed_from_direction_bit(value: int) -> int:
    """Present speed/load register (bit 10 = CW) as a signed number, + = CCW (increasing ticks)."""
    magnitude = value & 0x3FF
    return -magnitude if value & DIRECTION_BIT else magnitude


def direction_bit_from_signed(signed: int) -> int:
    """Inverse of :func:`signed_from_direction_bit` (magnitude saturated at 1023)."""
    magnitude = min(SPEED_UNITS_MAX, abs(int(signed)))
    return magnitude | DIRECTION_BIT if signed < 0 else magnitude


def present_speed_to_rad_s(value: int, direction: int = 1) -> float:
    """Joint velocity (rad/s) from the present speed register (38)."""
    _check_direction(direction)
    return direction * signed_from_direction_bit(value) * RAD_S_PER_SPEED_UNIT


def moving_speed_units(speed_rad_s: float) -> int:
    """Moving speed register (32) for a joint speed limit in rad/s.

    0 means "no limit" on the servo, so a requested limit of 0 or one at/above the
    register's top (1023 units, ~11.9 rad/s) returns 0 only when asked for 0;
    anything > 0 gives at least 1 unit.
    """
    if not math.isfinite(speed_rad_s) or speed_rad_s < 0:
        raise ValueError(f"moving speed must be a finite number >= 0 rad/s, got {speed_rad_s!r}")
    if speed_rad_s == 0:
        return 0
    return min(SPEED_UNITS_MAX, max(1, round(speed_rad_s / RAD_S_PER_SPEED_UNIT)))


def moving_speed_rad_s(units: int) -> float:
    """The speed a moving speed register value asks for (0 = the no-load maximum, 59 rpm)."""
    if units == 0:
        return NO_LOAD_SPEED_RPM * 2.0 * math.pi / 60.0
    return min(units, SPEED_UNITS_MAX) * RAD_S_PER_SPEED_UNIT


def load_fraction(value: int, direction: int = 1) -> float:
    """Present load register (40) as a signed fraction of maximum torque, + = toward + joint angle."""
    _check_direction(direction)
    return direction * signed_from_direction_bit(value) * LOAD_FRACTION_PER_UNIT


def load_to_effort_nm(value: int, direction: int = 1) -> float:
    """Estimated joint torque (N m) from the present load register: fraction x stall torque."""
    return load_fraction(value, direction) * STALL_TORQUE_NM


def effort_nm_to_load(torque_nm: float, direction: int = 1, torque_limit: int = SPEED_UNITS_MAX) -> int:
    """Present load register (40) of a servo exerting ``torque_nm`` (N m, + = toward + joint angle).

    The inverse of :func:`load_to_effort_nm`: magnitude torque / stall torque in 1/1023 of
    maximum torque, rounded, saturated at the torque limit (register 34, 0..1023: the servo
    cannot output more); bit 10 set for CW (decreasing ticks).
    """
    _check_direction(direction)
    if not math.isfinite(torque_nm):
        raise ValueError(f"torque must be finite, got {torque_nm!r}")
    if not 0 <= torque_limit <= SPEED_UNITS_MAX:
        raise ValueError(f"torque limit must be 0..1023, got {torque_limit!r}")
    units = round(direction * torque_nm / STALL_TORQUE_NM / LOAD_FRACTION_PER_UNIT)
    return direction_bit_from_signed(max(-torque_limit, min(torque_limit, units)))


def baud_register(baud: int) -> int:
    """EEPROM 4 value for a baud rate: baud = 2000000 / (value + 1)."""
    value = round(2_000_000 / baud) - 1
    if not 0 <= value <= 254 or abs(2_000_000 / (value + 1) - baud) / baud > 0.03:
        raise ValueError(f"baud {baud} is not an AX-12A rate (2000000/(n+1), n = 0..254, within 3 %)")
    return value


def byte_time_s(baud: int) -> float:
    """Wire time of one byte (8N1 = 10 bits)."""
    return 10.0 / baud
