"""The ROS side of `oal trial`: an rclpy node `trial_runner` implementing trial_runner.Stack.

It follows ``gait_state``, ``joint_states`` (the driver) and ``mocap/midline`` (the bridge, with
the valid flag of every marker) for the liveness checks, calls the gait generator's
``/gait_generator/set_parameters_atomically`` (rcl_interfaces/SetParametersAtomically: all
of a trial's values or none), ``/gait_generator/start`` and ``/gait_generator/stop``
(std_srvs/Trigger), and runs one ``trial_recorder`` process per trial (the recorder
node's own executable code, ``python -m oal_tracking.trials.recorder_node``), stopped with SIGINT.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState, PointCloud2
from std_srvs.srv import Trigger

from oal_description.node_shell import TypedNode, client_context
from oal_description.robot import load_robot
from oal_tracking.midline_cloud import MidlineCloudError, unpack_midline
from oal_tracking.trials.runner import (
    GAIT_NODE,
    WORLD_RESET_SERVICE,
    GaitStateView,
    TrialError,
    TrialOutcome,
    TrialPlan,
    run_trials,
)

RECORDER_NODE = "trial_recorder"
#: How long the simulated world's start-pose service (oal_sim.reset_service) may take to be discovered.
RESET_DISCOVERY_S = 3.0
REQUIRED_DISCOVERY_S = 20.0
WORLD_RESET_MODES = ("auto", "required")
WORLD_NODE = WORLD_RESET_SERVICE.split("/")[1]  # the node serving it (oal_sim.reset_service)
#: Before a trial starts, the recorder must have received messages on these (when published).
FLOWING_TOPICS = ("/gait_state", "/joint_commands", "/joint_states", "/mocap/midline", "/mocap/body_pose")
#: What each component of the stack must be publishing, and who publishes it.
STREAMS = {"driver": ("joint_states", "ax12_driver"), "mocap": ("mocap/midline", "mocap_bridge")}


class RosStack(TypedNode):
    """Talks to the running gait generator and starts/stops recorders."""

    def __init__(
        self,
        context: Context | None = None,
        recorder_cmd: list[str] | None = None,
        log: Callable[[str], None] | None = None,
        expected_markers: int | None = None,
        ros_block: Callable[[], AbstractContextManager[None]] = nullcontext,
        world_reset: str = "auto",
    ) -> None:
        super().__init__("trial_runner", context=context)
        if world_reset not in WORLD_RESET_MODES:
            raise TrialError(f"world_reset: {world_reset!r} is not one of {WORLD_RESET_MODES}")
        # auto: reset a simulated world when one is seen; required: a simulated stack (the demo) must have it
        self._world_reset = world_reset
        self._ros_block = ros_block  # wraps every spin (ClientSession.ros: signals held until it returns)
        self.gait_state = GaitStateView()
        self.create_subscription(DiagnosticArray, "gait_state", self._on_state, 50)
        self._recorders: dict[str, dict[str, str]] = {}  # bag path -> latest recorder status values
        self._recorder_seen: dict[str, float] = {}  # bag path -> monotonic time of its last status
        if expected_markers is None:
            expected_markers = len(load_robot().marker_s_m)
        self.expected_markers = expected_markers
        self._last: dict[str, float] = {}  # stream topic -> monotonic time of its last message
        self._valid: list[bool] = []  # marker valid flags of the last midline
        self._midline_error = ""
        # sensor-data QoS (best effort) matches reliable and best-effort publishers alike
        self.create_subscription(JointState, "joint_states", self._on_joint_states, qos_profile_sensor_data)
        self.create_subscription(PointCloud2, "mocap/midline", self._on_midline, qos_profile_sensor_data)
        self.create_subscription(DiagnosticArray, "diagnostics", self._on_diagnostics, 50)
        self._start = self.create_client(Trigger, f"/{GAIT_NODE}/start")
        self._stop = self.create_client(Trigger, f"/{GAIT_NODE}/stop")
        # atomically: the generator takes every value of a trial or none (a refused period_s must not
        # leave it switched to the trial's gait)
        self._set = self.create_client(SetParametersAtomically, f"/{GAIT_NODE}/set_parameters_atomically")
        self._reset = self.create_client(Trigger, WORLD_RESET_SERVICE)
        self._reset_present: bool | None = None  # looked for once, before the first trial
        self._pose: tuple[float, dict[str, Any]] | None = None  # (exposure stamp, s of the ROS clock; pose)
        self.create_subscription(PoseStamped, "mocap/body_pose", self._on_pose, qos_profile_sensor_data)
        self._executor = SingleThreadedExecutor(context=context)
        self._executor.add_node(self)
        self._recorder_cmd = recorder_cmd or [sys.executable, "-m", "oal_tracking.trials.recorder_node"]
        self._log = log or (lambda text: self.get_logger().info(text))

    def _on_state(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == GAIT_NODE:
                self.gait_state.update({kv.key: kv.value for kv in st.values})

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == f"{RECORDER_NODE}: bag":
                self._recorders[st.hardware_id] = {kv.key: kv.value for kv in st.values}
                self._recorder_seen[st.hardware_id] = time.monotonic()

    def _on_joint_states(self, msg: JointState) -> None:
        self._last["joint_states"] = time.monotonic()

    def _on_pose(self, msg: PoseStamped) -> None:
        q = msg.pose.orientation
        yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
        p = msg.pose.position
        if all(math.isfinite(v) for v in (p.x, p.y, yaw)):
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            self._pose = (stamp, {"x": round(p.x, 5), "y": round(p.y, 5), "heading": round(yaw, 5),
                                  "frame": msg.header.frame_id, "source": "mocap/body_pose"})

    def _on_midline(self, msg: PointCloud2) -> None:
        self._last["mocap/midline"] = time.monotonic()
        try:
            self._valid = unpack_midline(msg).valid.tolist()
            self._midline_error = ""
        except MidlineCloudError as exc:
            self._valid, self._midline_error = [], str(exc)

    # -- liveness ----------------------------------------------------------
    def stream_problems(self, required: tuple[str, ...], stale_s: float) -> list[str]:
        now = time.monotonic()
        out = []
        for comp in required:
            topic, node = STREAMS[comp]
            last = self._last.get(topic)
            if last is None:
                pubs = self.count_publishers(topic)
                out.append(
                    f"{comp}: no {topic} received ("
                    + (
                        f"{pubs} publisher(s), nothing arrives"
                        if pubs
                        else f"no publisher: is {node} running?"
                    )
                    + ")"
                )
            elif now - last > stale_s:
                out.append(f"{comp}: {topic} stopped {now - last:.1f} s ago (has {node} died?)")
            elif comp == "mocap":
                n = self.expected_markers
                bad = [k + 1 for k, ok in enumerate(self._valid) if not ok]
                if self._midline_error:
                    out.append(f"mocap: mocap/midline does not decode: {self._midline_error}")
                elif len(self._valid) != n:
                    out.append(f"mocap: mocap/midline has {len(self._valid)} markers, the robot has {n}")
                elif bad:
                    out.append(
                        f"mocap: {n - len(bad)} of {n} markers valid (not valid: marker "
                        f"{', '.join(map(str, bad))}): is the robot in the capture volume, every marker on?"
                    )
        return out

    def recorder_problem(self, handle: Any, stale_s: float) -> str | None:
        if handle is None:
            return None
        proc: subprocess.Popen[str] = handle
        if proc.poll() is not None:
            return f"recorder exited with {proc.returncode}"
        bag = getattr(proc, "oal_bag", None)
        seen = self._recorder_seen.get(bag) if bag else None
        if seen is not None and time.monotonic() - seen > max(stale_s, 2.0):
            return f"recorder: no status for {time.monotonic() - seen:.1f} s"
        return None

    # -- Stack -----------------------------------------------------------
    def log(self, text: str) -> None:
        self._log(text)

    def wait(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while True:
            if predicate():
                return True
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            with self._ros_block():
                self._executor.spin_once(timeout_sec=min(0.05, left))

    def _call(self, client: Any, request: Any, what: str, timeout_s: float = 10.0) -> Any:
        if not self.wait(client.service_is_ready, timeout_s):
            raise TrialError(
                f"{client.srv_name} not available within {timeout_s:.0f} s: is {GAIT_NODE} running?"
            )
        future = client.call_async(request)
        if not self.wait(future.done, timeout_s):
            raise TrialError(f"{what}: {client.srv_name} did not answer within {timeout_s:.0f} s")
        return future.result()

    def _world_node_seen(self) -> bool:
        return WORLD_NODE in self.get_node_names() or self._reset.service_is_ready()

    def reset_world(self) -> str | None:
        if self._world_reset == "required" and not self.wait(self._world_node_seen, REQUIRED_DISCOVERY_S):
            raise TrialError(f"no {WORLD_RESET_SERVICE} within {REQUIRED_DISCOVERY_S:.0f} s: is mock_world "
                             "running (with its reset service)?")
        if self._reset_present is None:  # looked for once: a real robot has no simulated world
            # with the gait generator already in the graph and still no mock_world half a second on,
            # take it there is none (a lab run does not wait); discovery can be slower than that on a
            # busy machine, so a stack known to be simulated asks for "required"
            seen = self.wait(self._world_node_seen, 0.5)
            if not seen and GAIT_NODE not in self.get_node_names():
                seen = self.wait(self._world_node_seen, RESET_DISCOVERY_S)
            self._reset_present = seen
        if not self._reset_present:
            return None
        if not self.wait(self._reset.service_is_ready, 10.0):  # its node is there: so must the service be
            raise TrialError(f"{WORLD_RESET_SERVICE} not available within 10 s, though {WORLD_NODE} runs")
        future = self._reset.call_async(Trigger.Request())
        if not self.wait(future.done, 20.0):  # it answers once the markers are back (at most 8 s)
            raise TrialError(f"{WORLD_RESET_SERVICE} did not answer within 20 s")
        res = future.result()
        if not res.success:
            raise TrialError(f"{WORLD_RESET_SERVICE} refused: {res.message}")
        return str(res.message)

    def start_pose(self, newer_than: float) -> dict[str, Any] | None:
        # the mocap's frames can reach us a second or two late on a busy machine: wait for one
        self.wait(lambda: self._pose is not None and self._pose[0] > newer_than, 5.0)
        return None if self._pose is None or self._pose[0] <= newer_than else dict(self._pose[1])

    def set_gait_parameters(self, values: dict[str, Any]) -> None:
        params = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        res = self._call(
            self._set, SetParametersAtomically.Request(parameters=params), "set_parameters_atomically"
        )
        if not res.result.successful:
            raise TrialError(
                f"gait_generator rejected {sorted(values)} (none applied): {res.result.reason}"
            )

    def start_gait(self) -> str:
        res = self._call(self._start, Trigger.Request(), "start")
        if not res.success:
            raise TrialError(f"/{GAIT_NODE}/start refused: {res.message}")
        return str(res.message)

    def stop_gait(self) -> str:
        res = self._call(self._stop, Trigger.Request(), "stop")
        return str(res.message)

    def _recorder_receiving(self, bag: str) -> bool:
        """The recorder of ``bag`` reports messages received on every topic that has a publisher.

        A subscription visible in the graph is not enough: DDS may still be matching it
        with the publishers, and the trial's first messages would be lost.
        """
        status = self._recorders.get(bag)
        if status is None:
            return False
        for topic in FLOWING_TOPICS:
            published = any(i.node_name != RECORDER_NODE for i in self.get_publishers_info_by_topic(topic))
            if published and int(status.get(f"received {topic}", "0")) < 1:
                return False
        return int(status.get("received /gait_state", "0")) >= 1

    def start_recorder(self, output_dir: Path, name: str, info: dict[str, Any], arena: str | None) -> Any:
        args = [
            "--ros-args",
            "-p",
            f"output_dir:={json.dumps(str(output_dir))}",
            "-p",
            f"trial_name:={json.dumps(name)}",
            "-p",
            f"trial_info:={json.dumps(json.dumps(info))}",
        ]
        if arena:
            args += ["-p", f"arena:={json.dumps(arena)}"]
        proc = subprocess.Popen(
            [*self._recorder_cmd, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
            env=dict(os.environ),
        )
        bag = str(Path(output_dir).expanduser() / name)
        proc.oal_bag = bag  # type: ignore[attr-defined]  # recorder_problem follows its status
        try:
            ok = self.wait(lambda: proc.poll() is not None or self._recorder_receiving(bag), 20.0)
        except BaseException:  # interrupted while waiting: do not leave the recorder behind
            self.stop_recorder(proc)
            raise
        if proc.poll() is not None:
            out = proc.stdout.read() if proc.stdout else ""
            raise TrialError(f"recorder for {name} did not start (exit {proc.returncode}): {out.strip()}")
        if not ok:
            self.stop_recorder(proc)
            raise TrialError(
                f"recorder for {name} received nothing on the published topics of "
                f"{FLOWING_TOPICS} within 20 s"
            )
        return proc

    def stop_recorder(self, handle: Any) -> int:
        proc: subprocess.Popen[str] = handle
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        out = proc.stdout.read() if proc.stdout else ""
        if proc.returncode != 0 and out:
            self._log(out.strip())
        return int(proc.returncode)

    def close(self) -> None:
        self._executor.shutdown()
        self.destroy_node()


def run_plan(
    plan: TrialPlan, prompt: Callable[[str], Any] = input, log: Callable[[str], None] = print
) -> list[TrialOutcome]:
    """Run a TrialPlan over ROS (own rclpy context); returns the TrialOutcomes.

    SIGINT and SIGTERM interrupt the trial the same way (KeyboardInterrupt, see
    :func:`oal_description.node_shell.client_context`): the runner stops the gait, then the
    recorder (which closes its bag), then re-raises.
    """
    with client_context() as session:
        with session.ros():
            stack = RosStack(context=session.context, log=log, ros_block=session.ros)
        try:
            return run_trials(plan, stack, prompt)
        finally:
            with session.ros():
                stack.close()
