<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>oal_control</name>
  <version>0.1.0</version>
  <description>Closed-loop obstacle-aided locomotion: perception of the posts from motion capture and from the servos' load, the decision of gait, phase and wave direction, and the controller node that commands the gait generator.</description>
  <maintainer email="oal@example.org">OAL project</maintainer>
  <license>MIT</license>

  <exec_depend>oal_description</exec_depend>
  <exec_depend>oal_gait</exec_depend>
  <exec_depend>oal_tracking</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
