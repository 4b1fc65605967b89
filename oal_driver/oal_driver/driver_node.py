"""`ax12_driver`: the ROS 2 node around :class:`~oal_driver.controller.Controller`.

Thin shell: parameters (the table of :mod:`oal_driver.settings`, read-only except the
compliance rows: ``compliance`` (a preset of config/compliance.yaml) and the six AX-12A
compliance registers, validated and written to every servo at run time; a write a servo does
not acknowledge refuses the change with the reason), the
``joint_commands`` subscription, the control timer (one SYNC_WRITE of all goals + the
chosen reads per cycle), ``joint_states`` (every joint, every cycle) and ``diagnostics``
publishers, the ``~/recover`` service (alarm recovery), and the exit paths: SIGINT/SIGTERM
-> torque off by one broadcast write when ``torque_off_on_exit``; port lost -> torque off
attempted, reported, exit 1; start-up refused (servo missing, port absent) -> exit 1; bad
parameter or robot description -> exit 2.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from oal_description import node_shell
from oal_description.compliance import NAMES as COMPLIANCE_NAMES
from oal_description.compliance import ComplianceError, load_presets
from oal_description.node_entry import Stop, launch
from oal_description.robot import RobotConfigError, load_robot
from oal_driver.bus import Ax12Bus, BusError, PortLostError, wait_for_port
from oal_driver.controller import Controller
from oal_driver.settings import (
    NODE_NAME,
    PARAMETERS,
    compliance_after,
    compliance_from_parameters,
    node_table,
    settings_from_parameters,
)


class Ax12DriverNode(node_shell.ShellNode):
    """The driver: robot_file first (it gives the other rows' defaults), then the rest of the table."""

    def __init__(self, stop: Stop) -> None:
        super().__init__(NODE_NAME, stop)
        robot_file = node_shell.declare(self, PARAMETERS.only("robot_file"), complete=False)["robot_file"]
        robot = load_robot(robot_file or None)
        self.log_robot_file(robot.source)
        table = node_table(robot)  # the bus and every joint default to the robot description
        given = set(node_shell.overrides(self))
        values = node_shell.declare(self, table.without("robot_file"))
        self.params = p = settings_from_parameters(values | {"robot_file": robot_file}, robot)
        self.presets = load_presets()
        self.compliance = compliance_from_parameters(values, given, self.presets)
        self.set_parameters([Parameter(k, value=v) for k, v in self.compliance.values().items()])
        self._applying = False  # the node mirrors a preset into the six register parameters
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self.bus = Ax12Bus(p.port, p.baud, p.joints, latency_timer_ms=p.latency_timer_ms, retries=p.retries)
        self.ctrl = Controller(self.bus, read_mode=p.read_back, read_count=p.read_count,
                               command_timeout_s=p.command_timeout_s, health_every=p.health_read_every,
                               stale_after_s=p.stale_after_s)
        self.started = False
        self.port_lost = False
        self._last_warning = ("", 0.0)
        self.pub_states = self.create_publisher(JointState, "joint_states", 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)

    # -- hardware ----------------------------------------------------------------------------
    def start(self) -> None:
        p = self.params
        log = self.get_logger()
        log.info(f"{len(p.joints)} servos on {p.port} at {p.baud} baud, {p.rate_hz:g} Hz, read back "
                 f"{p.read_back}, latency timer {p.latency_timer_ms} ms")
        if p.port_wait_s > 0 and not os.path.exists(p.port):
            log.info(f"waiting up to {p.port_wait_s:g} s for {p.port} to appear")
            wait_for_port(p.port, p.port_wait_s)  # open() below reports a port still missing
        self.bus.open()
        self.started = True
        for w in self.ctrl.start(p.startup_speed_rad_s, p.max_speed_rad_s, p.settle_timeout_s, log=log.info,
                                 compliance=self.compliance):
            log.warning(w)
        log.info(f"compliance {self.get_parameter('compliance').value!r}: {self.compliance.values()}")
        self.create_subscription(JointState, "joint_commands", self._on_command, 10)
        self.create_service(Trigger, "~/recover", self._on_recover)
        self.create_timer(1.0 / p.rate_hz, self._on_cycle)
        self.create_timer(p.diagnostics_period_s, self._publish_diagnostics)
        log.info("torque on, running")

    # -- compliance (run time) ----------------------------------------------------------------
    def _on_set_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        """Validate a compliance change and write it to every servo; anything else is read-only."""
        changes = {q.name: q.value for q in params if q.name == "compliance" or q.name in COMPLIANCE_NAMES}
        if not changes or self._applying:
            return SetParametersResult(successful=True)
        try:
            target = compliance_after(self.compliance, changes, self.presets)
        except ComplianceError as exc:
            self.get_logger().warning(f"rejected compliance change {changes}: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        if self.started and target != self.compliance:
            try:
                problems = self.ctrl.set_compliance(target)
            except PortLostError as exc:
                self._port_lost(str(exc))
                return SetParametersResult(successful=False, reason=str(exc))
            if problems:
                reason = "compliance not written: " + "; ".join(problems)
                self.get_logger().error(reason)
                return SetParametersResult(successful=False, reason=reason)
        self.get_logger().info(f"compliance {changes}: registers {target.values()}")
        self.compliance = target
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params: Sequence[Parameter]) -> None:
        """A preset set: the six register parameters now say its values."""
        if self._applying or not any(q.name == "compliance" for q in params):
            return
        self._applying = True
        try:
            self.set_parameters([Parameter(k, value=v) for k, v in self.compliance.values().items()])
        finally:
            self._applying = False

    def _on_command(self, msg: JointState) -> None:
        result = self.ctrl.command(list(msg.name), list(msg.position))
        if result.message:
            self._warn_once_a_second(f"joint_commands {result.message}")

    def _warn_once_a_second(self, text: str) -> None:
        """A new problem is logged at once; the same one again at most once a second."""
        now = time.monotonic()
        kind = text.split(":")[0] + text.split(";")[0]
        if kind != self._last_warning[0] or now - self._last_warning[1] >= 1.0:
            self.get_logger().warning(text)
            self._last_warning = (kind, now)

    def _on_cycle(self) -> None:
        if self.stop.is_set:
            return
        try:
            _, timed_out = self.ctrl.cycle()
        except PortLostError as exc:
            self._port_lost(str(exc))
            return
        if timed_out:
            self.get_logger().warning(
                f"command timeout: no joint_commands for {self.params.command_timeout_s} s, holding position"
            )
        joints = self.ctrl.joint_state()  # every joint, whatever subset was read this cycle
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = [s.name for s in joints]
        msg.position = [s.position for s in joints]
        msg.velocity = [s.velocity for s in joints]
        msg.effort = [s.effort for s in joints]
        self.pub_states.publish(msg)

    def _port_lost(self, why: str) -> None:
        self.port_lost = True
        try:
            self.bus.torque_off_all()
            outcome = "torque off sent (broadcast)"
        except BusError as exc:
            outcome = f"torque off attempted but failed: {exc}"
        self._publish_diagnostics(extra=("port lost: " + why, outcome))
        self.stop.fail(f"{why}; {outcome}; exiting")

    def _on_recover(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            result = self.ctrl.recover()
        except PortLostError as exc:
            self._port_lost(str(exc))
            response.success, response.message = False, str(exc)
            return response
        if not result:
            response.success, response.message = True, "no servo reports an alarm"
        else:
            names = {sid: self.bus.by_id[sid].name for sid in result}
            response.success = all(result.values())
            response.message = "; ".join(
                f"{names[s]} (id {s}): {'torque limit restored' if ok else 'no answer'}"
                for s, ok in result.items()
            )
        self.get_logger().info(f"recover: {response.message}")
        return response

    def _publish_diagnostics(self, extra: tuple[str, str] | None = None) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        for s in self.ctrl.statuses(NODE_NAME):
            arr.status.append(
                DiagnosticStatus(
                    level=bytes([s.level]),
                    name=s.name,
                    message=s.message,
                    hardware_id=s.hardware_id,
                    values=[KeyValue(key=k, value=v) for k, v in s.values.items()],
                )
            )
        if extra:
            arr.status.append(
                DiagnosticStatus(
                    level=DiagnosticStatus.ERROR,
                    name=f"{NODE_NAME}: port",
                    message=extra[0],
                    hardware_id=self.params.port,
                    values=[KeyValue(key="torque_off", value=extra[1])],
                )
            )
        self.pub_diag.publish(arr)

    def shutdown(self) -> None:
        """Exit path: torque off (one broadcast write) if configured, then close the port."""
        if not self.started:
            return
        log = self.get_logger()
        if not self.ctrl.torque_requested:
            log.info("start-up did not get as far as torque on: servos left untouched")
        elif self.params.torque_off_on_exit and not self.port_lost:
            try:
                self.bus.torque_off_all()
                log.info("torque off on every servo (broadcast write)")
            except BusError as exc:
                log.error(f"torque off at exit failed: {exc}")
        elif not self.params.torque_off_on_exit:
            log.warning("torque_off_on_exit is false: servos keep holding their last goal")
        self.bus.close()
        self.started = False


def run(stop: Stop, argv: list[str]) -> int:
    """The driver under the node shell: bad parameters or robot description exit 2, bus failures 1."""
    return node_shell.run(
        NODE_NAME,
        Ax12DriverNode,
        stop,
        argv,
        config_errors=(RobotConfigError,),
        runtime_errors=(BusError, OSError, ValueError),
    )


def main(argv: list[str] | None = None) -> int:
    """`python -m oal_driver.driver_node`; the installed `ax12_driver` starts from commands.driver_node."""
    return launch(NODE_NAME, lambda: run, argv)


if __name__ == "__main__":
    sys.exit(main())
