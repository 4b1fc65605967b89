<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>oal_description</name>
  <version>0.1.0</version>
  <description>The robot description every OAL package reads: config/robot.yaml and its typed loader, the kinematic chain, the serpenoid shape modes and the arenas.</description>
  <maintainer email="oal@example.org">OAL project</maintainer>
  <license>MIT</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- node_shell: the rclpy side every node runs on -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>

  <!-- pip-only (rosdep keys not looked up): distributed and tqdm (dask[distributed]), the task runner
       of the long computations (cluster.py; imported only when a cluster is used, never by a node) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
