"""Real ROS 2 traffic: JointState across processes over Fast DDS, and the colcon workspace."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from support.ros import INSTALL, installed_executable, running, spin_until, workspace_env

PACKAGES = (
    "oal_description", "oal_gait", "oal_driver", "oal_tracking", "oal_control", "oal_sim", "oal_bringup",
)

pytestmark = pytest.mark.ros

PUBLISHER = textwrap.dedent(
    """
    import rclpy, sys
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node("smoke_publisher")
    pub = node.create_publisher(JointState, "smoke_joints", 10)
    count = 0
    def tick():
        global count
        msg = JointState()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.name = ["joint_1", "joint_3"]
        msg.position = [0.25 * count, -0.5]
        pub.publish(msg)
        count += 1
    node.create_timer(0.05, tick)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    """
)


def test_isolated_domain_and_localhost_discovery(ros_domain_id):
    assert os.environ["ROS_DOMAIN_ID"] == str(ros_domain_id)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_joint_state_crosses_processes_over_fast_dds():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        assert rclpy.get_rmw_implementation_identifier() == "rmw_fastrtps_cpp"
        node = rclpy.create_node("smoke_subscriber", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        got: list[JointState] = []
        node.create_subscription(JointState, "smoke_joints", got.append, 10)
        with running([sys.executable, "-c", PUBLISHER]) as proc:
            assert spin_until(executor, lambda: len(got) >= 5, timeout=20.0), proc.stdout
        assert all(list(m.name) == ["joint_1", "joint_3"] for m in got)
        steps = [round((b.position[0] - a.position[0]) / 0.25) for a, b in zip(got, got[1:], strict=False)]
        assert all(s >= 1 for s in steps)  # in order, never duplicated
        assert got[0].position[1] == -0.5
    finally:
        rclpy.shutdown(context=context)


def test_workspace_has_every_package_installed():
    for pkg in PACKAGES:
        assert (INSTALL / pkg / "share" / "ament_index" / "resource_index" / "packages" / pkg).is_file()
        assert (INSTALL / pkg / "share" / pkg / "package.xml").is_file()
    assert (INSTALL / "oal_description" / "share" / "oal_description" / "config" / "robot.yaml").is_file()


def test_installed_oal_reads_the_installed_config(tmp_path):
    exe = installed_executable("oal_bringup", "oal")
    env = dict(workspace_env())
    env.pop("OAL_CONFIG_DIR", None)
    out = subprocess.run([str(exe), "robot", "--json"], env=env, cwd=tmp_path,
                         capture_output=True, text=True, check=True).stdout
    # the symlink install: the installed config is a link to the source tree's, the one file both read
    installed = INSTALL / "oal_description" / "share" / "oal_description" / "config" / "robot.yaml"
    assert os.path.samefile(json.loads(out)["source"], installed)
