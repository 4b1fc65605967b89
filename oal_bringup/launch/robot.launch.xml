<?xml version="1.0"?>
<!-- The robot in the lab: the AX-12A driver, the NatNet mocap bridge, the gait generator and a
     trial recorder, for one experiment.
       ros2 launch oal_bringup robot.launch.xml params:=<share>/oal_description/config/params/sparse_posts_ellipse.yaml
       oal launch <share>/oal_bringup/launch/robot.launch.xml params:=...   (the same file, this machine)
     The bus, the joints and the markers come from the robot description (config/robot.yaml);
     Motive's address from mocap_params. -->
<launch>
  <!-- Every node is on_exit="shutdown": when one exits (the driver's port lost, a servo missing, a
       node killed), the launch stops every other node (SIGINT), as `oal launch` does. The gait
       generator stops with it (no more joint_commands); a running `oal trial` sees joint_states stop,
       aborts that trial and marks its trial.yaml `aborted: <reason>` (docs/recording.md). -->
  <arg name="params" description="the experiment's params file (gait_generator parameters)"/>
  <arg name="driver_params" default="$(find-pkg-share oal_description)/config/params/driver.yaml"
       description="ax12_driver parameters"/>
  <arg name="mocap_params" default="$(find-pkg-share oal_description)/config/params/mocap.yaml"
       description="mocap_bridge parameters (Motive's address, unicast or multicast)"/>
  <arg name="record" default="true" description="run a trial_recorder for the whole session (true|false)"/>
  <arg name="output_dir" default="$(env HOME)/oal_bags" description="directory the recorder creates its bag in"/>
  <arg name="trial_name" default="" description="bag directory name ('' = UTC date and time)"/>
  <arg name="controller" default="none" description="closed-loop controller: none | lab | proprioceptive"/>
  <arg name="post_map" default="" description="the controller's post map (lab mode): an arena file of the posts, as the lab measured them"/>
  <arg name="post_map_seed" default="-1" description="seed of a random post map file (-1 = the file's)"/>
  <arg name="atlas" default="" description="the controller's atlas file ('' = config/control/atlas.json)"/>
  <arg name="planner" default="atlas" description="the controller's planner: atlas | lookahead (quasi-static look-ahead in a worker process, switched in after the stated planning latency)"/>
  <arg name="lookahead_delay_cycles" default="-1.0" description="the look-ahead's planning latency in cycles (-1 = one decision interval, half a cycle)"/>
  <arg name="plan_log" default="" description="the look-ahead's plan log: every plan's state and predictions as JSON lines ('' = none)"/>
  <arg name="arena" default="" description="arena name or file, recorded in the bag's sidecar"/>

  <node pkg="oal_driver" exec="ax12_driver" name="ax12_driver" on_exit="shutdown" output="screen">
    <param from="$(var driver_params)"/>
  </node>
  <node pkg="oal_tracking" exec="mocap_bridge" name="mocap_bridge" on_exit="shutdown" output="screen">
    <param from="$(var mocap_params)"/>
  </node>
  <include file="$(find-pkg-share oal_bringup)/launch/experiment.launch.xml">
    <arg name="params" value="$(var params)"/>
    <arg name="record" value="$(var record)"/>
    <arg name="output_dir" value="$(var output_dir)"/>
    <arg name="trial_name" value="$(var trial_name)"/>
    <arg name="arena" value="$(var arena)"/>
    <arg name="controller" value="$(var controller)"/>
    <arg name="post_map" value="$(var post_map)"/>
    <arg name="post_map_seed" value="$(var post_map_seed)"/>
    <arg name="atlas" value="$(var atlas)"/>
    <arg name="planner" value="$(var planner)"/>
    <arg name="lookahead_delay_cycles" value="$(var lookahead_delay_cycles)"/>
    <arg name="plan_log" value="$(var plan_log)"/>
  </include>
</launch>
