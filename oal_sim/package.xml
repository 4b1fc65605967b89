<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>oal_sim</name>
  <version>0.1.0</version>
  <description>The simulated limbless body among posts: contacts, the complementarity solver, the world, the study and the mock world that closes the loop with the mock bus and the NatNet simulator.</description>
  <maintainer email="oal@example.org">OAL project</maintainer>
  <license>MIT</license>

  <exec_depend>oal_description</exec_depend>
  <exec_depend>oal_gait</exec_depend>
  <exec_depend>oal_driver</exec_depend>
  <exec_depend>oal_tracking</exec_depend>
  <exec_depend>oal_control</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <!-- pip-only (no rosdep key known; Debian and Ubuntu do not package it): clarabel, the conic
       solver of the quasi-static step. Install it with requirements-robot.txt. -->
  <!-- pip-only (rosdep key not looked up): cma, the CMA-ES of the arena gait design (design.py) -->
  <!-- pip-only (no rosdep key known): mujoco-core, MuJoCo's physics and Python bindings, the
       dynamic engine (oal_sim.mujoco_world). Install it with requirements-robot.txt. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
