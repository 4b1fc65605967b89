"""`gait_generator`: the ROS 2 node that turns a gait of the library into joint commands.

A thin shell over :mod:`oal_gait.gaits.schedule` (the state machine) and
:mod:`oal_gait.gaits.library` (the gaits). Run as ``ros2 run oal_gait gait_generator`` or
``oal gait-node``, e.g. ``--ros-args --params-file config/params/sparse_posts_ellipse.yaml``.

Interface (the project's ROS contract):
  * parameters: the table :data:`oal_gait.gaits.schedule.NODE_PARAMETERS` (declared with
    description and range, validated; a rejected change returns the reason; unknown keys
    refused); ``robot_file`` (read-only) picks the robot description;
  * publishes ``joint_commands`` (sensor_msgs/JointState, yaw joints joint_1 .. joint_11,
    rad and rad/s) at rate_hz, stamped with the exact time t0 + k / rate_hz the sample is
    computed for; the gait's phase comes from that time, so a late callback skips ahead
    instead of stretching the gait;
  * publishes ``gait_state`` (diagnostic_msgs/DiagnosticArray, one status ``gait_generator``)
    on every change of state or cycle and at 10 Hz, and ``diagnostics`` at 1 Hz;
  * services ``~/start`` and ``~/stop`` (std_srvs/Trigger);
  * service ``~/switch`` (rcl_interfaces/srv/SetParametersAtomically, the values of
    :mod:`oal_gait.gaits.switch_request`: gait, phase, direction[, period_s, amplitude_scale]):
    switch at once, C1 and within the servo speed (GaitSchedule.switch); the reply's result is
    (successful, reason), a refused request (unknown gait, bad phase ...) leaves the gait running.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.timer import Timer
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from oal_description import node_shell
from oal_description.node_entry import Stop, launch
from oal_description.params import ParameterError
from oal_description.robot import RobotConfigError, load_robot
from oal_gait.gaits.library import GaitCatalog, GaitLibraryError
from oal_gait.gaits.schedule import (
    NODE_PARAMETERS,
    PARAMETERS,
    GaitSchedule,
    GeneratorSettings,
    Sample,
    ScheduleError,
    SettingsError,
    settings_from_parameters,
)
from oal_gait.gaits.state_codec import encode_gait_state
from oal_gait.gaits.switch_request import SWITCH_SERVICE, SwitchRequestError, parse_switch

NODE_NAME = "gait_generator"
STATE_PERIOD_S = 0.1
DIAGNOSTICS_PERIOD_S = 1.0


def _stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class GaitGenerator(node_shell.ShellNode):
    """Publishes the commanded yaw joint angles of the selected gait, clock-driven."""

    def __init__(self, stop: Stop) -> None:
        super().__init__(NODE_NAME, stop)
        values = node_shell.declare(self, NODE_PARAMETERS)
        robot = load_robot(values["robot_file"] or None)
        self.log_robot_file(robot.source)
        self._joint_names = list(robot.yaw_joint_names)
        self._robot_limits = tuple(float(x) for x in robot.yaw_limits_rad())
        self._catalog = GaitCatalog()
        self._settings = settings_from_parameters(
            values, self._joint_names, self._robot_limits, self._catalog
        )
        self._pending: GeneratorSettings | None = None
        self._schedule = GaitSchedule(
            self._settings.motion(),
            self._settings.cycles,
            self._settings.ramp_s,
            speed_limit_rad_s=robot.actuator.speed_limit_rad_s,
        )
        self._switching = False  # the node sets its own gait parameters after a switch
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._commands = self.create_publisher(JointState, "joint_commands", 10)
        self._state_pub = self.create_publisher(DiagnosticArray, "gait_state", 10)
        self._diag_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/stop", self._on_stop)
        self.create_service(SetParametersAtomically, f"~/{SWITCH_SERVICE}", self._on_switch)

        self._published = self._skipped = self._clamped = 0
        self._last_state: tuple[str, int, str, int] | None = None
        self._last_state_ns = 0
        self._epoch_ns = self.get_clock().now().nanoseconds
        self._timer: Timer | None = None
        self._start_grid(self._epoch_ns)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        s = self._settings
        self.get_logger().info(
            f"gait {s.gait.name!r} from {s.gait.file} ({s.gait.source.kind}), period {s.period_s:g} s, "
            f"{s.cycles or 'unlimited'} cycles, {s.rate_hz:g} Hz, amplitude_scale {s.amplitude_scale:g}, "
            f"peak {float(np.max(s.peak_rad)):.3f} rad of limit {float(np.min(s.limits_rad)):.3f} rad"
        )
        if s.period_warning:
            self.get_logger().warning(s.period_warning)

    def start(self) -> None:
        if self._settings.start_on_launch:
            ok, message = self._schedule.start(0.0)
            self.get_logger().info(message)

    # ------------------------------------------------------------------ parameters
    def _values(self, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in PARAMETERS.names}
        values.update(overrides or {})
        return values

    def _validate_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        overrides = {p.name: p.value for p in params if p.name in PARAMETERS}
        if not overrides:
            return SetParametersResult(successful=True)
        try:
            self._pending = settings_from_parameters(
                self._values(overrides), self._joint_names, self._robot_limits, self._catalog
            )
        except SettingsError as exc:
            self.get_logger().warning(f"rejected parameter change {overrides}: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        if self._pending.period_warning:
            self.get_logger().warning(self._pending.period_warning)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: Sequence[Parameter]) -> None:
        new, old = self._pending, self._settings
        self._pending = None
        if new is None:
            return
        self._settings = new
        if self._switching:  # the parameters now say what a switch already runs
            return
        t = self._now_s()
        if (new.gait.name, new.gait.file, new.period_s, new.amplitude_scale) != (
            old.gait.name,
            old.gait.file,
            old.period_s,
            old.amplitude_scale,
        ):
            self.get_logger().info(self._schedule.request(new.motion(), t))
        if new.cycles != old.cycles:
            self._schedule.set_cycles(new.cycles, t)
        if new.ramp_s != old.ramp_s:
            self._schedule.set_ramp(new.ramp_s)
        if new.rate_hz != old.rate_hz:
            self._start_grid(self.get_clock().now().nanoseconds)

    # ------------------------------------------------------------------ timing
    def _start_grid(self, t0_ns: int) -> None:
        """(Re)start the sample grid t0 + k / rate_hz and the timer that walks it."""
        if self._timer is not None:
            self.destroy_timer(self._timer)
        self._t0_ns, self._rate, self._k = t0_ns, self._settings.rate_hz, -1
        self._timer = self.create_timer(1.0 / self._rate, self._tick)

    def _grid_ns(self, k: int) -> int:
        return self._t0_ns + round(k * 1e9 / self._rate)

    def _now_s(self) -> float:
        """Schedule time of the next grid sample: events take effect exactly on a sample."""
        now = self.get_clock().now().nanoseconds
        k = max(self._k + 1, math.ceil((now - self._t0_ns) * self._rate * 1e-9 - 1e-6))
        return (self._grid_ns(k) - self._epoch_ns) * 1e-9

    def _tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        k = math.floor((now - self._t0_ns) * self._rate * 1e-9 + 1e-6)
        if k <= self._k:
            return
        if self._k >= 0:
            self._skipped += k - self._k - 1
        self._k = k
        stamp_ns = self._grid_ns(k)
        sample = self._schedule.sample((stamp_ns - self._epoch_ns) * 1e-9)
        limits = self._settings.limits_rad
        positions = np.clip(sample.positions, -limits, limits)
        if not np.array_equal(positions, sample.positions):  # never expected: gaits are validated
            self._clamped += 1
            self.get_logger().error(f"clamped a command beyond the joint limits: {sample.positions.tolist()}")
        msg = JointState()
        msg.header.stamp = _stamp(stamp_ns)
        msg.name = self._joint_names
        msg.position = positions.tolist()
        msg.velocity = sample.velocities.tolist()
        self._commands.publish(msg)
        self._published += 1
        key = (sample.state, sample.cycle, sample.gait, sample.direction)
        if key != self._last_state or stamp_ns - self._last_state_ns >= STATE_PERIOD_S * 1e9:
            self._publish_state(sample, stamp_ns)
            self._last_state, self._last_state_ns = key, stamp_ns

    # ------------------------------------------------------------------ outputs
    def _publish_state(self, sample: Sample, stamp_ns: int) -> None:
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK, name=NODE_NAME, message=sample.state, hardware_id=sample.gait
        )
        status.values = [KeyValue(key=k, value=v) for k, v in encode_gait_state(sample.gait_state())]
        msg = DiagnosticArray()
        msg.header.stamp = _stamp(stamp_ns)
        msg.status = [status]
        self._state_pub.publish(msg)

    def _publish_diagnostics(self) -> None:
        level = DiagnosticStatus.OK if not (self._skipped or self._clamped) else DiagnosticStatus.WARN
        message = (
            "ok"
            if level == DiagnosticStatus.OK
            else f"{self._skipped} samples skipped (late callbacks), {self._clamped} commands clamped"
        )
        status = DiagnosticStatus(
            level=level, name=f"{NODE_NAME}: schedule", message=message, hardware_id=NODE_NAME
        )
        pairs = {
            "gait": self._schedule.motion.gait.name,
            "rate_hz": repr(self._rate),
            "published": str(self._published),
            "skipped": str(self._skipped),
            "clamped": str(self._clamped),
        }
        status.values = [KeyValue(key=k, value=v) for k, v in pairs.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self._diag_pub.publish(msg)

    # ------------------------------------------------------------------ services
    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self._schedule.start(self._now_s())
        self.get_logger().info(f"~/start: {response.message}")
        return response

    def _on_switch(
        self, request: SetParametersAtomically.Request, response: SetParametersAtomically.Response
    ) -> SetParametersAtomically.Response:
        """Switch gait / phase / direction now; a refused request changes nothing and says why."""
        try:
            values = {p.name: parameter_value_to_python(p.value) for p in request.parameters}
            req = parse_switch(values)
            overrides: dict[str, Any] = {"gait": req.gait, "gait_file": ""}  # any library
            if req.period_s is not None:
                overrides["period_s"] = req.period_s
            if req.amplitude_scale is not None:
                overrides["amplitude_scale"] = req.amplitude_scale
            new = settings_from_parameters(
                self._values(overrides), self._joint_names, self._robot_limits, self._catalog
            )
            t = self._now_s()
            message = self._schedule.switch(new.motion(), t, phase=req.phase, direction=req.direction)
        except (SwitchRequestError, SettingsError, ScheduleError) as exc:
            self.get_logger().warning(f"~/switch refused: {exc}")
            response.result = SetParametersResult(successful=False, reason=str(exc))
            return response
        self._switching = True
        try:
            self.set_parameters([Parameter(k, value=v) for k, v in overrides.items()])
        finally:
            self._switching = False
        self._settings = new
        self._last_state = None  # publish gait_state with the next command
        self.get_logger().info(f"~/switch: {message}")
        response.result = SetParametersResult(successful=True, reason=message)
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self._schedule.stop(self._now_s())
        self.get_logger().info(f"~/stop: {response.message}")
        return response


def run(stop: Stop, argv: list[str]) -> int:
    """The gait generator under the node shell (bad settings or robot description: exit 2)."""
    return node_shell.run(
        NODE_NAME,
        GaitGenerator,
        stop,
        argv,
        config_errors=(SettingsError, GaitLibraryError, RobotConfigError, ParameterError),
    )


def main(argv: list[str] | None = None) -> int:
    """`python -m oal_gait.gait_node`; the installed `gait_generator` starts from commands.gait_node."""
    return launch(NODE_NAME, lambda: run, argv)


if __name__ == "__main__":
    sys.exit(main())
