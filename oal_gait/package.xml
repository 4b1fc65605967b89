<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>oal_gait</name>
  <version>0.1.0</version>
  <description>Geometric mechanics of a limbless robot on frictional ground, the obstacle-contact model, the lattice gait optimizer, gait tables and the gait generator node.</description>
  <maintainer email="oal@example.org">OAL project</maintainer>
  <license>MIT</license>

  <exec_depend>oal_description</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <!-- pip-only (rosdep key not looked up): numba, the compiled contact kernels of the one-post
       cycle (obstacles/contact_kernels.py; the gait node does not import them) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
