<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>oal_bringup</name>
  <version>0.1.0</version>
  <description>The oal tool, the process supervisor that runs the stack, the simulated demo and the isolated ROS environment.</description>
  <maintainer email="oal@example.org">OAL project</maintainer>
  <license>MIT</license>

  <exec_depend>oal_description</exec_depend>
  <exec_depend>oal_gait</exec_depend>
  <exec_depend>oal_driver</exec_depend>
  <exec_depend>oal_tracking</exec_depend>
  <exec_depend>oal_control</exec_depend>
  <exec_depend>oal_sim</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- launch/*.launch.xml: `ros2 launch oal_bringup robot.launch.xml` on a system ROS 2 -->
  <exec_depend>ros2launch</exec_depend>

  <!-- `colcon test` in this package runs the repository's whole suite (tests/) -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-pil</test_depend>
  <test_depend>sensor_msgs</test_depend>
  <test_depend>geometry_msgs</test_depend>
  <test_depend>diagnostic_msgs</test_depend>
  <test_depend>std_srvs</test_depend>
  <test_depend>rcl_interfaces</test_depend>
  <!-- test dependencies that are pip-only (no rosdep key): mcap, mcap-ros2-support, yourdfpy, natnetsdk, cvxpy -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
