"""`trial_recorder`: record a trial's topics into a rosbag2 (MCAP) bag plus its sidecar.

A thin rclpy shell around :class:`oal_tracking.trials.bagio.BagWriter`. It subscribes
with ``raw=True``, so every message arrives as the CDR bytes the publisher sent
and goes into the bag unchanged, stamped with the receive time (as
``ros2 bag record`` does). The bag is ``<output_dir>/<trial_name>/``; it is
refused before anything is created when that directory exists, the output
directory cannot be written, or the disk is short of ``min_free_mb``.

Run: ``ros2 run oal_tracking trial_recorder --ros-args -p output_dir:=... -p trial_name:=...``
(or ``oal record``). SIGINT/SIGTERM close the bag and the sidecar and exit 0; a bad
parameter exits 2, a bag that cannot be written 1. Parameters: the table of
:mod:`oal_tracking.trials.recorder_settings`.
"""

from __future__ import annotations

import importlib
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from visualization_msgs.msg import MarkerArray

from oal_description import node_shell
from oal_description.arena import ArenaConfigError, parse_arena
from oal_description.node_entry import Stop, launch
from oal_description.params import ParameterError
from oal_description.robot import RobotConfigError, load_robot
from oal_tracking.scene import SceneModel
from oal_tracking.scene_msgs import MARKERS_TOPIC, MARKERS_TYPE, TF_TOPIC, TF_TYPE, live_tf, live_tf_class
from oal_tracking.trials.bagio import BagError, BagWriter, check_writable
from oal_tracking.trials.recorder_settings import NODE_NAME, PARAMETERS, settings_from_parameters
from oal_tracking.trials.scene_tap import SceneFrame, SceneTap
from oal_tracking.trials.sidecar import (
    arena_snapshot,
    finish_sidecar,
    new_sidecar,
    robot_snapshot,
    write_sidecar,
)

#: What the recorder adds to a bag when the scene is on, and the recorded topics it is made from.
SCENE_TOPICS = {TF_TOPIC: TF_TYPE, MARKERS_TOPIC: MARKERS_TYPE}
SCENE_SOURCES = ("/mocap/midline", "/joint_states")


def _msg_class(msgtype: str) -> Any:
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


class RecorderNode(node_shell.ShellNode):
    def __init__(self, stop: Stop) -> None:
        super().__init__(NODE_NAME, stop)
        self.settings = s = settings_from_parameters(node_shell.declare(self, PARAMETERS))
        for topic, msgtype in s.topics.items():
            try:
                _msg_class(msgtype)
            except (ImportError, AttributeError, ValueError) as exc:
                raise ParameterError(f"topics: {topic}: message type {msgtype} is not available "
                                     f"to rclpy here ({exc})") from None
        self.robot = robot_snapshot(s.robot_file)
        self.log_robot_file(None if self.robot["source"] is None else Path(self.robot["source"]))
        self.arena = arena_snapshot(s.arena, s.robot_file)
        self.scene = self._scene_tap()
        self.writer: BagWriter | None = None
        self.sidecar: dict[str, Any] = {}
        self._failed: str | None = None
        self._received: dict[str, int] = {}
        self._subs: list[Any] = []

    def start(self) -> None:
        """Create the bag (refused if it exists, the directory is not writable or the disk is short)."""
        s = self.settings
        try:
            bag = check_writable(s.output_dir, s.trial_name, s.min_free_bytes)
            writer = BagWriter(
                bag,
                {**s.topics, **(SCENE_TOPICS if self.scene is not None else {})},
                flush_period_s=s.flush_period_s,
                min_free_bytes=s.min_free_bytes,
                custom_data={"oal_sidecar": "trial.yaml"},
            )
            writer.open()
        except BagError as exc:
            raise BagError(f"cannot record: {exc}") from None
        self.writer = writer
        start_ns = self.get_clock().now().nanoseconds
        self.sidecar = new_sidecar(
            s.trial_name, start_ns, info=s.info, robot=self.robot, arena=self.arena,
            topics=list(writer.topics),
        )
        write_sidecar(bag, self.sidecar)
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        best_effort = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic, msgtype in s.topics.items():  # the scene topics are this node's own
            qos = reliable
            pubs = self.get_publishers_info_by_topic(topic)
            if any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in pubs):
                qos = best_effort
                self.get_logger().warning(f"{topic}: a publisher is best-effort; subscribing best-effort")
            self._subs.append(
                self.create_subscription(
                    _msg_class(msgtype), topic, self._callback_for(writer, topic), qos, raw=True
                )
            )
        self._diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self._flush_timer = self.create_timer(min(0.1, writer.flush_period_s / 2), self._poll)
        self._received = dict.fromkeys(s.topics, 0)
        if self.scene is not None:
            self._markers_pub = self.create_publisher(MarkerArray, MARKERS_TOPIC, 10)
            tf_cls = live_tf_class()
            self._tf_cls = tf_cls
            self._tf_pub = None if tf_cls is None else self.create_publisher(tf_cls, TF_TOPIC, 100)
        # diagnostics also tell a trial runner that data flows (per-topic received counts)
        self._diag_timer = self.create_timer(0.25, self._publish_diagnostics)
        self.get_logger().info(
            f"recording {len(writer.topics)} topics into {writer.path} (flush every "
            f"{writer.flush_period_s:g} s)"
        )

    def _callback_for(self, writer: BagWriter, topic: str) -> Callable[[bytes], None]:
        scene = self.scene

        def callback(data: bytes) -> None:
            if self._failed is None:
                now = self.get_clock().now().nanoseconds
                writer.write(topic, now, data)
                self._received[topic] += 1
                if scene is not None and topic == SCENE_SOURCES[0]:
                    self._scene_frame(writer, scene.midline(data), now)
                elif scene is not None and topic == SCENE_SOURCES[1]:
                    scene.joint_states(data)

        return callback

    def _scene_tap(self) -> SceneTap | None:
        """The scene of this trial (the arena of its sidecar), when asked for and the midline is recorded."""
        s = self.settings
        if not s.scene or SCENE_SOURCES[0] not in s.topics:
            return None
        robot = load_robot(s.robot_file)
        arena = parse_arena(self.arena["layout"], robot=robot) if self.arena else None
        return SceneTap(SceneModel.from_robot(robot, arena), list(robot.yaw_joint_names), s.scene_rate_hz)

    def _scene_frame(self, writer: BagWriter, frame: SceneFrame | None, now_ns: int) -> None:
        """Publish one scene frame and write it into the bag (received time, as every topic)."""
        if frame is None:
            return
        for arr in frame.markers:
            self._markers_pub.publish(arr)
            writer.write(MARKERS_TOPIC, now_ns, serialize_message(arr))
        if frame.tf is not None:
            writer.write(TF_TOPIC, now_ns, frame.tf)
            if self._tf_pub is not None and frame.link0 is not None:
                self._tf_pub.publish(live_tf(self._tf_cls, frame.t_ns, frame.link0))

    def _poll(self) -> None:
        if self._failed is not None or self.writer is None:
            return
        try:
            self.writer.poll()
        except BagError as exc:
            self._failed = str(exc)
            self.stop.fail(str(exc))  # the shell logs it; shutdown closes the bag; exit 1

    def _publish_diagnostics(self) -> None:
        assert self.writer is not None  # the timer exists once the bag is open
        status = DiagnosticStatus(
            level=DiagnosticStatus.ERROR if self._failed else DiagnosticStatus.OK,
            name=f"{NODE_NAME}: bag",
            hardware_id=str(self.writer.path),
            message=self._failed or "recording",
            values=[
                KeyValue(key="messages", value=str(self.writer.message_count)),
                KeyValue(key="segments", value=str(self.writer.segment_count)),
                *(KeyValue(key=f"received {t}", value=str(n)) for t, n in self._received.items()),
            ],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag.publish(msg)

    def shutdown(self) -> None:
        """Close the bag and complete the sidecar (exit 1 when something was not saved)."""
        writer = self.writer
        if writer is None:
            return  # nothing was created
        try:
            writer.close()
        except BagError as exc:
            self.get_logger().error(f"closing the bag: {exc}")
            self._failed = self._failed or str(exc)
        finish_sidecar(
            writer.path,
            self.sidecar,
            time.time_ns(),
            message_counts=writer.topic_counts(),
            recorder_error=self._failed,
        )
        self.get_logger().info(
            f"closed {writer.path}: {writer.message_count} messages in {writer.segment_count} segments"
        )
        if self._failed:
            self.stop.fail(self._failed)


def run(stop: Stop, argv: list[str]) -> int:
    """The recorder under the node shell: bad parameters exit 2; a bag it cannot create or write, 1."""
    return node_shell.run(
        NODE_NAME,
        RecorderNode,
        stop,
        argv,
        config_errors=(RobotConfigError, ArenaConfigError),
        runtime_errors=(BagError, OSError),
    )


def main(argv: list[str] | None = None) -> int:
    """`python -m oal_tracking.trials.recorder_node` (what `oal trial` starts) and `oal record`."""
    return launch(NODE_NAME, lambda: run, argv)


if __name__ == "__main__":
    sys.exit(main())
