"""`controller`: the closed-loop controller node, a thin shell over oal_control.controller.Controller.

Run as ``ros2 run oal_control controller`` or ``oal controller-node``, e.g.
``--ros-args -p mode:=lab -p post_map_file:=sparse_posts -p post_map_seed:=3``.

Interface:
  * parameters: :data:`oal_control.controller_settings.PARAMETERS` (declared with descriptions and
    ranges, validated; the post map loaded and checked at start; unknown keys refused);
  * subscribes (the newest message of each fed to the controller at its decision rate)
    ``mocap/midline`` (sensor_msgs/PointCloud2, oal_tracking.midline_cloud), ``joint_states``
    (the driver: present position, effort = present load in N m), ``joint_commands`` (the goals) and
    ``gait_state`` (oal_gait.gaits.state_codec);
  * calls the generator's ``~/switch`` (rcl_interfaces/srv/SetParametersAtomically,
    oal_gait.gaits.switch_request) for each request, and sets the driver's ``compliance`` parameter
    when a request names a preset;
  * publishes ``controller/decisions`` (diagnostic_msgs/DiagnosticArray, oal_control.decision_codec):
    every request when sent and with the generator's reply;
  * publishes ``diagnostics``: the controller's status, and WARN "fallback: open loop, ..." while the
    perception is stale (mocap dropout in lab mode, joint states in proprioceptive mode): the
    controller then makes no request and the generator runs its gait on, open loop.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.client import Client
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rclpy.task import Future
from sensor_msgs.msg import JointState, PointCloud2

from oal_control.controller import Controller, ControllerError
from oal_control.controller_settings import (
    NODE_NAME,
    PARAMETERS,
    ControllerSettings,
    settings_from_parameters,
)
from oal_control.decision import GaitRequest
from oal_control.decision_codec import STATUS_NAME, TOPIC, DecisionRecord, encode_decision
from oal_control.generator_clock import GeneratorClock
from oal_control.lookahead import empty_post_map
from oal_control.plan_log import PlanLog, PlanLogError
from oal_control.plan_worker import DeferredLookahead, PlanWorker, PlanWorkerError
from oal_description import node_shell
from oal_description.node_entry import Stop, launch
from oal_description.params import ParameterError
from oal_description.robot import RobotConfigError, load_robot
from oal_gait.gaits.state_codec import STATUS_NAME as GAIT_STATUS
from oal_gait.gaits.state_codec import GaitStateError, decode_gait_state
from oal_gait.gaits.switch_request import SWITCH_SERVICE, SwitchRequest
from oal_tracking.midline_cloud import MidlineCloudError, unpack_midline


def _seconds(stamp: Any) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


class ControllerNode(node_shell.ShellNode):
    """Feeds the Controller from the topics, sends its requests, reports what it does."""

    def __init__(self, stop: Stop) -> None:
        super().__init__(NODE_NAME, stop)
        values = node_shell.declare(self, PARAMETERS)
        self.robot = load_robot(values["robot_file"] or None)
        self.log_robot_file(self.robot.source)
        self.settings: ControllerSettings = settings_from_parameters(values, self.robot)
        s = self.settings
        # the look-ahead plans in a worker process (started in start()): decide() leaves its snapshot
        self.lookahead = s.decision.planner == "lookahead"
        self.ctrl = Controller(self.robot, s.decision, s.post_map, s.mode, atlas=s.atlas,
                               defer_lookahead=self.lookahead)
        self.worker: PlanWorker | None = None
        self.deferred: DeferredLookahead | None = None  # the plans in the worker, the request held
        self.plan_log: PlanLog | None = None  # plan_log_file: every plan's state and predictions
        self._switch_wait: float | None = None  # a switch sent at this time: decide after its gait_state
        self._decision_ms = 0.0  # ms, the last decision on the node's thread (the atlas: decide())
        self._yaw = list(self.robot.yaw_joint_names)
        self._n_markers = len(self.robot.marker_s_m)
        self._commanded: np.ndarray | None = None
        self._t_midline: float | None = None
        self._t_joints: float | None = None
        self._sent = self._accepted = self._refused = 0
        self._compliance: str | None = None
        self.clock = GeneratorClock()  # the last gait_state run on to the node's time
        self._warmed: float | None = None  # the period at which the look-ahead's candidates were looked up
        self._midline: tuple[float, np.ndarray, bool] | None = None
        self._tick: int | None = None
        self._next_perception = -math.inf
        self._perception_s = 0.0
        self._perceived = 0
        self._joints: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.pub_decisions = self.create_publisher(DiagnosticArray, TOPIC, 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.switch: Client = self.create_client(SetParametersAtomically, f"{s.generator}/{SWITCH_SERVICE}")
        self.driver_params: Client = self.create_client(SetParameters, f"{s.driver}/set_parameters")
        self.create_subscription(PointCloud2, "mocap/midline", self._on_midline, qos_profile_sensor_data)
        self.create_subscription(JointState, "joint_states", self._on_joint_states, 10)
        self.create_subscription(JointState, "joint_commands", self._on_joint_commands, 10)
        self.create_subscription(DiagnosticArray, "gait_state", self._on_gait_state, 10)
        self.create_timer(1.0 / s.rate_hz, self._decide)
        self.create_timer(s.diagnostics_period_s, self._publish_diagnostics)

    def start(self) -> None:
        """Start the look-ahead's worker process (when planning so) and say the node is deciding."""
        s = self.settings
        plan = f"planner {s.decision.planner}"
        if self.lookahead:
            try:  # the model by name (oal_sim's quasi-static world): no import of the simulator here
                self.worker = PlanWorker(s.predictor, self.robot, s.post_map or empty_post_map(self.robot))
            except PlanWorkerError as exc:
                raise ParameterError(f"predictor: {exc}") from None
            try:
                self.plan_log = PlanLog(s.plan_log_file, "node") if s.plan_log_file else None
            except PlanLogError as exc:
                self.worker.close()
                raise ParameterError(f"plan_log_file: {exc}") from None
            self.deferred = DeferredLookahead(self.worker, self.ctrl, 1.0 / s.rate_hz, plan_log=self.plan_log)
            plan += (f" (worker pid {self.worker.pid}, latency {s.decision.delay_cycles:g} cycle, horizon "
                     f"{self.worker.horizon_cycles:g} cycle)")
        pm = "none" if s.post_map is None else f"{len(s.post_map.posts)} posts"
        self.get_logger().info(f"mode {s.mode}, post map {pm}, {plan}, deciding at {s.rate_hz:g} Hz, "
                               f"stale after {s.stale_s:g} s; generator {s.generator!r}, driver {s.driver!r}")

    def shutdown(self) -> None:
        """Stop the look-ahead's worker and reap it (no process left behind)."""
        if self.worker is not None:
            self.worker.close()
            self.worker = self.deferred = None
        if self.plan_log is not None:
            self.plan_log.close()

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ inputs
    def _on_midline(self, msg: PointCloud2) -> None:
        t = _seconds(msg.header.stamp)
        try:
            m = unpack_midline(msg)
        except MidlineCloudError as exc:
            self.get_logger().warning(f"mocap/midline refused: {exc}")
            return
        xy = np.asarray(m.positions[:, :2], dtype=float)
        valid = bool(m.count == self._n_markers and np.all(m.valid) and np.all(np.isfinite(xy)))
        if valid:
            self._t_midline = t
        self._midline = (t, xy, valid)  # fed to the controller at its next decision tick

    def _yaw_values(self, msg: JointState, field: str) -> np.ndarray | None:
        values = list(getattr(msg, field))
        if len(values) != len(msg.name):
            return None
        by = dict(zip(msg.name, values, strict=True))
        if not all(n in by for n in self._yaw):
            return None
        return np.array([by[n] for n in self._yaw], dtype=float)

    def _on_joint_commands(self, msg: JointState) -> None:
        got = self._yaw_values(msg, "position")
        if got is not None:
            self._commanded = got

    def _on_joint_states(self, msg: JointState) -> None:
        position, load = self._yaw_values(msg, "position"), self._yaw_values(msg, "effort")
        if position is None or self._commanded is None:
            return
        if load is None:
            load = np.full(len(self._yaw), math.nan)
        t = _seconds(msg.header.stamp)
        if np.all(np.isfinite(position)):
            self._t_joints = t
        self._joints = (t, self._commanded.copy(), position, load)  # fed at the next decision tick

    def _on_gait_state(self, msg: DiagnosticArray) -> None:
        status = next((st for st in msg.status if st.name == GAIT_STATUS), None)
        if status is None:
            return
        try:
            gs = decode_gait_state(status.values)
        except GaitStateError as exc:
            self.get_logger().warning(f"gait_state refused: {exc}")
            return
        t = _seconds(msg.header.stamp)
        self.clock.update(t, gs)
        if self._switch_wait is not None and t >= self._switch_wait:
            self._switch_wait = None  # the generator's state after the switch: decisions go on

    def _feed_perception(self, now: float) -> None:
        """The newest midline / joint state to the controller, and when the next may go: perception
        (a chain fit, a quasi-static solve) takes at most `perception_budget` of the node's time."""
        c0 = time.perf_counter()
        if self._midline is not None:
            self.ctrl.on_midline(*self._midline)
            self._midline = None
        if self._joints is not None:
            self.ctrl.on_joints(*self._joints)
            self._joints = None
        cost = time.perf_counter() - c0
        self._perception_s = cost
        self._perceived += 1
        b = self.settings.perception_budget
        self._next_perception = now + cost * (1.0 - b) / b

    # ------------------------------------------------------------------ decisions
    def _decide(self) -> None:
        if self.stop.is_set:
            return
        now = self._now()
        if self.deferred is not None:
            d, plans = self.deferred, self.deferred.plans
            line = d.collect(now)
            if line:
                self._warn(line)
            elif d.plans > plans:
                what = f"switch at t={d.ready.apply_at:.2f} s" if d.ready is not None else "stay"
                self.get_logger().info(f"look-ahead plan {d.plans}: {what}; {d.cpu_s:.2f} s CPU, "
                                       f"{d.wall_s:.2f} s wall in the worker, {d.decision_ms:.1f} ms on the "
                                       "node's thread")
            ready = self.deferred.due(now)
            if ready is not None:
                self._send(ready)  # the generator's clock reached t_apply
        if self._switch_wait is not None:
            if now - self._switch_wait < 1.0:
                return  # a switch on its way: the next decision sees the generator after it (as the batch)
            self._switch_wait = None
        c = self.clock.at(now)
        dpc = self.settings.decision.decisions_per_cycle
        tick = None if c is None else c.cycle * dpc + math.floor(c.phase * dpc + 1e-9)
        at_tick, self._tick = tick != self._tick, tick
        # perception: at every decision point (as the batch loop), else within its time budget
        if at_tick or now >= self._next_perception:
            self._feed_perception(now)
        if c is not None:
            self.ctrl.on_gait_state(now, c.gait, c.cycle, c.phase, c.running, gait_phase=c.gait_phase,
                                    direction=c.direction, period_s=c.period_s)
            if self.lookahead and c.period_s != self._warmed:
                self.ctrl.warm(c.period_s)  # the candidates' validity before the first decision point
                self._warmed = c.period_s
        if self.deferred is not None and self.deferred.waiting:
            line = self.deferred.skip(now)  # one look-ahead at a time (as the batch loop)
            if line:
                self._warn(line)
            return
        c0 = time.perf_counter()
        req = self.ctrl.decide(now)
        if req is not None:
            self._decision_ms = 1e3 * (time.perf_counter() - c0)
            self._send(req)
        job = self.ctrl.take_job()
        if job is not None and self.deferred is not None:
            line = self.deferred.hand_off(job, c0)
            if line:
                self._warn(line)

    # ------------------------------------------------------------------ the look-ahead's worker
    def _warn(self, line: str) -> None:
        """A WARN on diagnostics and the log at once (never a silent drop)."""
        self.get_logger().warning(line)
        self._publish_diagnostics(warn=line)

    def _record(self, req: GaitRequest, outcome: str, reply: str = "") -> None:
        rec = DecisionRecord(req.t, req.gait, req.phase, req.direction, req.compliance or "", req.reason,
                             self.settings.mode, outcome, reply, t_apply=req.t_apply)
        level = DiagnosticStatus.OK if outcome != "refused" else DiagnosticStatus.WARN
        status = DiagnosticStatus(level=level, name=STATUS_NAME, message=req.reason,
                                  hardware_id=self.settings.mode)
        status.values = [KeyValue(key=k, value=v) for k, v in encode_decision(rec)]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [status]
        self.pub_decisions.publish(arr)

    def _send(self, req: GaitRequest) -> None:
        self._sent += 1
        if not self.switch.service_is_ready():
            self._refused += 1
            self._record(req, "refused", f"{self.settings.generator}/{SWITCH_SERVICE} is not available")
            self.get_logger().warning(f"request not sent, no gait generator: {req.line()}")
            return
        values = SwitchRequest(req.gait, req.phase_cycles, req.direction).values()
        call = SetParametersAtomically.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        self._record(req, "sent")
        self.get_logger().info(f"request: {req.line()}")
        self._switch_wait = self._now()
        future = self.switch.call_async(call)
        future.add_done_callback(lambda f: self._on_switch_reply(req, f))
        if req.compliance is not None and req.compliance != self._compliance:
            self._set_compliance(req)

    def _on_switch_reply(self, req: GaitRequest, future: Future) -> None:
        result = future.result()
        if result is None:
            self._refused += 1
            self._record(req, "refused", "the gait generator did not answer")
            return
        ok, reason = bool(result.result.successful), str(result.result.reason)
        if not ok:
            self._switch_wait = None  # nothing changed in the generator
        self._accepted += ok
        self._refused += not ok
        self._record(req, "accepted" if ok else "refused", reason)
        if not ok:
            self.get_logger().warning(f"request refused by the gait generator: {reason}")

    def _set_compliance(self, req: GaitRequest) -> None:
        assert req.compliance is not None
        if not self.driver_params.service_is_ready():
            self.get_logger().warning(
                f"compliance {req.compliance!r} not set: {self.settings.driver} is not up")
            return
        call = SetParameters.Request(
            parameters=[Parameter("compliance", value=req.compliance).to_parameter_msg()])
        future = self.driver_params.call_async(call)
        name = req.compliance

        def done(f: Future) -> None:
            res = f.result()
            if res is not None and res.results and res.results[0].successful:
                self._compliance = name
                self.get_logger().info(f"compliance {name!r} set on {self.settings.driver}")
            else:
                why = res.results[0].reason if res is not None and res.results else "no answer"
                self.get_logger().warning(f"compliance {name!r} refused by {self.settings.driver}: {why}")

        future.add_done_callback(done)

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self, warn: str = "") -> None:
        now = self._now()
        s = self.settings
        status = dict(self.ctrl.status())
        t_sensed = self._t_midline if s.mode == "lab" else self._t_joints
        source = "mocap midline" if s.mode == "lab" else "joint states"
        age = math.inf if t_sensed is None else now - t_sensed
        stale = age > s.stale_s
        state = status.get("state", "")
        if stale and not state.startswith("fallback"):
            state = f"fallback: open loop, {source} stale {age:.2f} s"
        warned = stale or state.startswith("fallback") or bool(warn)
        level = DiagnosticStatus.WARN if warned else DiagnosticStatus.OK
        values = {**status, "state": state, f"{source.replace(' ', '_')}_age_s": f"{age:.3f}",
                  "requests": str(self._sent), "accepted": str(self._accepted), "refused": str(self._refused),
                  "compliance": self._compliance or "", "perception_ms": f"{1e3 * self._perception_s:.1f}",
                  "perception_updates": str(self._perceived), "decision_ms": f"{self._decision_ms:.1f}"}
        if self.deferred is not None:
            values.update(self.deferred.status(self.ctrl.period_s))
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [DiagnosticStatus(level=level, name=f"{NODE_NAME}: {s.mode}",
                                       message=warn or state or "closed loop", hardware_id=NODE_NAME,
                                       values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])]
        self.pub_diag.publish(arr)


def run(stop: Stop, argv: list[str]) -> int:
    """The controller under the node shell (bad parameters, post map or robot description: exit 2)."""
    return node_shell.run(NODE_NAME, ControllerNode, stop, argv,
                          config_errors=(RobotConfigError, ParameterError, ControllerError))


def main(argv: list[str] | None = None) -> int:
    """`python -m oal_control.controller_node`; the installed `controller` starts from commands."""
    return launch(NODE_NAME, lambda: run, argv)


if __name__ == "__main__":
    sys.exit(main())
