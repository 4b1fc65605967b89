"""The ax12_driver's parameters: one table, validated into :class:`DriverSettings` (no rclpy).

The bus port and baud default to the robot description's; each joint's servo values
(``<joint>.servo_id``, ``.direction``, ``.offset_ticks``, ``.limit_rad``) are the rows of
:data:`oal_description.robot.JOINT_SERVO_FIELDS`, defaulting to the robot description.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from oal_description.compliance import NAMES as COMPLIANCE_NAMES
from oal_description.compliance import REGISTERS as COMPLIANCE_REGISTERS
from oal_description.compliance import Compliance, ComplianceError, CompliancePresets
from oal_description.params import ROBOT_FILE, Param, ParameterError, ParamTable
from oal_description.robot import JOINT_SERVO_FIELDS, Joint, Robot, RobotConfigError, check_joint_set
from oal_driver.bus import ServoJoint
from oal_driver.controller import READ_MODES, joints_from_robot
from oal_driver.protocol.units import MAX_MOVING_SPEED_RAD_S

NODE_NAME = "ax12_driver"
MAX_RATE_HZ = 1000.0
MAX_PORT_WAIT_S = 600.0

PARAMETERS = ParamTable(
    NODE_NAME,
    (
        ROBOT_FILE,
        Param(
            "port",
            "str",
            "/dev/ttyUSB0",
            "serial port of the bus (a pty path works); default: bus.port of the robot description",
            nonempty=True,
        ),
        Param(
            "baud",
            "int",
            1_000_000,
            "bus baud rate (AX-12A default 1000000); default: bus.baud of the robot description",
            low=1,
        ),
        Param(
            "rate_hz",
            "float",
            50.0,
            "control rate: one SYNC_WRITE + reads per cycle (Hz)",
            low=0.0,
            high=MAX_RATE_HZ,
            low_open=True,
        ),
        Param("read_back", "str", "yaw", "servos read back each cycle", choices=READ_MODES),
        Param("read_count", "int", 3, "servos read per cycle with read_back = rotating", low=1, high=253),
        Param(
            "command_timeout_s",
            "float",
            0.5,
            "no fresh joint_commands for this long -> hold position (s)",
            low=0.0,
            low_open=True,
        ),
        Param("torque_off_on_exit", "bool", True, "torque off on every servo (one broadcast write) at exit"),
        Param(
            "latency_timer_ms",
            "int",
            1,
            "USB adapter latency timer (ms); sets dynamixel_sdk's reply timeout = 2 x this + 2 ms",
            low=1,
            high=255,
        ),
        Param(
            "retries",
            "int",
            2,
            "retries of a failed read/write before it counts as a failure",
            low=0,
            high=10,
        ),
        Param(
            "startup_speed_rad_s",
            "float",
            0.5,
            "moving speed while going to the straight pose at start-up (rad/s)",
            low=0.0,
            high=MAX_MOVING_SPEED_RAD_S,
            low_open=True,
        ),
        Param(
            "max_speed_rad_s",
            "float",
            5.0,
            "moving speed limit while running (rad/s, 0 = servo maximum 59 rpm)",
            low=0.0,
            high=MAX_MOVING_SPEED_RAD_S,
        ),
        Param(
            "settle_timeout_s",
            "float",
            10.0,
            "time allowed to reach the straight pose (s)",
            low=0.0,
            low_open=True,
        ),
        Param(
            "diagnostics_period_s", "float", 0.5, "diagnostics publishing period (s)", low=0.0, low_open=True
        ),
        Param(
            "health_read_every",
            "int",
            5,
            "read temperature/voltage of one servo every N cycles (0 = never)",
            low=0,
        ),
        Param(
            "stale_after_s",
            "float",
            0.5,
            "a joint whose latest reading is older than this is flagged stale in diagnostics (s)",
            low=0.0,
            low_open=True,
        ),
        Param(
            "port_wait_s",
            "float",
            0.0,
            "wait this long for the serial port to appear before giving up (s; 0 = not at all)",
            low=0.0,
            high=MAX_PORT_WAIT_S,
        ),
    ),
)
#: The compliance rows (settable at run time): a preset, and the six registers written to every servo.
COMPLIANCE_PARAMETERS = ParamTable(
    NODE_NAME,
    (
        Param(
            "compliance",
            "str",
            "default",
            "compliance preset of config/compliance.yaml written to every servo; setting it at run time "
            "writes the preset's six registers (and sets the six register parameters to them)",
            nonempty=True,
            read_only=False,
        ),
        *(
            Param(r.name, "int", r.default, f"AX-12A register {r.address}: {r.doc} ({r.low}..{r.high}); "
                  "written to every servo; default: the `compliance` preset's", low=r.low, high=r.high,
                  read_only=False)
            for r in COMPLIANCE_REGISTERS
        ),
    ),
)

#: The per-joint rows as ``--help`` shows them (the node names them after each joint of the robot).
JOINT_TEMPLATES = tuple(
    dataclasses.replace(
        f, name=f"<joint>.{f.name}", description=f"{f.description}; default: the robot description"
    )
    for f in JOINT_SERVO_FIELDS
)


@dataclass(frozen=True)
class DriverSettings:
    """Validated parameters of the driver."""

    port: str
    baud: int
    joints: list[ServoJoint]
    rate_hz: float
    read_back: str
    read_count: int
    command_timeout_s: float
    torque_off_on_exit: bool
    latency_timer_ms: int
    retries: int
    startup_speed_rad_s: float
    max_speed_rad_s: float
    settle_timeout_s: float
    diagnostics_period_s: float
    health_read_every: int
    stale_after_s: float
    port_wait_s: float


def node_table(robot: Robot) -> ParamTable:
    """The full table for ``robot``: bus defaults from it and one row per joint servo value."""
    rows = [
        dataclasses.replace(
            f,
            name=f"{j.name}.{f.name}",
            default=getattr(j, f.name),
            description=f"{f.description} of {j.name}",
        )
        for j in robot.joints
        for f in JOINT_SERVO_FIELDS
    ]
    return (
        PARAMETERS.with_defaults({"port": robot.port, "baud": robot.baud})
        .extended(list(COMPLIANCE_PARAMETERS))
        .extended(rows)
    )


def compliance_from_parameters(
    values: Mapping[str, Any], given: set[str], presets: CompliancePresets
) -> Compliance:
    """The registers at start-up: the `compliance` preset, with any register given explicitly instead."""
    try:
        base = presets.get(values["compliance"]).values()
        base.update({n: values[n] for n in COMPLIANCE_NAMES if n in given})
        return Compliance.from_mapping(base, "ax12_driver compliance parameters")
    except ComplianceError as exc:
        raise ParameterError(str(exc)) from None


def compliance_after(
    current: Compliance, changes: Mapping[str, Any], presets: CompliancePresets
) -> Compliance:
    """The registers after a run-time parameter change: a `compliance` preset first, then registers set
    with it; ComplianceError (one line) for an unknown preset or a register out of range."""
    values = current.values()
    if "compliance" in changes:
        values = presets.get(changes["compliance"]).values()
    values.update({n: v for n, v in changes.items() if n in COMPLIANCE_NAMES})
    return Compliance.from_mapping(values, "ax12_driver")


def settings_from_parameters(values: Mapping[str, Any], robot: Robot) -> DriverSettings:
    """Check every value against ``node_table(robot)`` and the joints as a set; ParameterError names the
    key."""
    v = node_table(robot).check(values)
    joints: list[Joint] = []
    for j in robot.joints:
        joints.append(dataclasses.replace(j, **{f.name: v[f"{j.name}.{f.name}"] for f in JOINT_SERVO_FIELDS}))
    try:
        check_joint_set(joints)
    except RobotConfigError as exc:
        raise ParameterError(f"joint parameters: {exc}") from None
    names = {f.name for f in dataclasses.fields(DriverSettings)} - {"joints"}
    return DriverSettings(
        joints=joints_from_robot(dataclasses.replace(robot, joints=tuple(joints))), **{n: v[n] for n in names}
    )
