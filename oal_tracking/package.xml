<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>oal_tracking</name>
  <version>0.1.0</version>
  <description>OptiTrack NatNet mocap bridge and simulator, midline geometry, rosbag2 trial recording and OAL trial metrics.</description>
  <maintainer email="oal@example.org">OAL project</maintainer>
  <license>MIT</license>

  <exec_depend>oal_description</exec_depend>
  <exec_depend>oal_gait</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <!-- tf2_msgs: /tf published live where rclpy has it (system ROS 2); the PyPI wheels do not carry it -->
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- pip-only (no rosdep key exists): rosbags, for reading and writing rosbag2 MCAP bags.
       Install it with pip into the venv of the README's robot set-up. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
