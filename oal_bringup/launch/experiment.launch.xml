<?xml version="1.0"?>
<!-- One experiment's nodes, shared by robot.launch.xml and sim.launch.xml: the gait generator
     from the experiment's params file (config/params/<experiment>.yaml) and, with record:=true,
     a trial recorder for the whole session. With record:=false `oal trial` records each trial.
     controller:=lab|proprioceptive adds the closed-loop controller (oal_control), which switches the
     generator's gait at run time and sets the driver's compliance; none (default) = open loop. -->
<launch>
  <arg name="params" description="the experiment's params file (gait_generator parameters)"/>
  <arg name="record" default="true" description="run a trial_recorder for the whole session (true|false)"/>
  <arg name="output_dir" default="$(env HOME)/oal_bags" description="directory the recorder creates its bag in"/>
  <arg name="trial_name" default="" description="bag directory name ('' = UTC date and time)"/>
  <arg name="arena" default="" description="arena name or file, recorded in the bag's sidecar"/>
  <arg name="controller" default="none" description="closed-loop controller: none | lab | proprioceptive"/>
  <arg name="post_map" default="" description="the controller's post map: an arena file of the posts as measured (lab mode)"/>
  <arg name="post_map_seed" default="-1" description="seed of a random post map file (-1 = the file's)"/>
  <arg name="atlas" default="" description="the controller's atlas file ('' = config/control/atlas.json)"/>
  <arg name="planner" default="atlas" description="the controller's planner: atlas | lookahead (quasi-static look-ahead in a worker process, switched in after the stated planning latency)"/>
  <arg name="lookahead_delay_cycles" default="-1.0" description="the look-ahead's planning latency in cycles (-1 = one decision interval, half a cycle)"/>
  <arg name="plan_log" default="" description="the look-ahead's plan log: every plan's state and predictions as JSON lines ('' = none)"/>

  <node pkg="oal_gait" exec="gait_generator" name="gait_generator" on_exit="shutdown" output="screen">
    <param from="$(var params)"/>
  </node>
  <node pkg="oal_control" exec="controller" name="controller" on_exit="shutdown" output="screen"
        if="$(not-equals $(var controller) none)">
    <param name="mode" value="$(var controller)"/>
    <param name="post_map_file" value="$(var post_map)"/>
    <param name="post_map_seed" value="$(var post_map_seed)"/>
    <param name="atlas_file" value="$(var atlas)"/>
    <param name="planner" value="$(var planner)"/>
    <param name="lookahead_delay_cycles" value="$(var lookahead_delay_cycles)"/>
    <param name="plan_log_file" value="$(var plan_log)"/>
  </node>
  <node pkg="oal_tracking" exec="trial_recorder" name="trial_recorder" on_exit="shutdown" output="screen" if="$(var record)">
    <param name="output_dir" value="$(var output_dir)"/>
    <param name="trial_name" value="$(var trial_name)"/>
    <param name="arena" value="$(var arena)"/>
  </node>
</launch>
