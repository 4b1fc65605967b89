<?xml version="1.0"?>
<!-- One experiment's nodes, shared by robot.launch.xml and sim.launch.xml: the gait generator
     from the experiment's params file (config/params/<experiment>.yaml) and, with record:=true,
     a trial recorder for the whole session. With record:=false `oal trial` records each trial. -->
<launch>
  <arg name="params" description="the experiment's params file (gait_generator parameters)"/>
  <arg name="record" default="true" description="run a trial_recorder for the whole session (true|false)"/>
  <arg name="output_dir" default="$(env HOME)/oal_bags" description="directory the recorder creates its bag in"/>
  <arg name="trial_name" default="" description="bag directory name ('' = UTC date and time)"/>
  <arg name="arena" default="" description="arena name or file, recorded in the bag's sidecar"/>

  <node pkg="oal_gait" exec="gait_generator" name="gait_generator" on_exit="shutdown" output="screen">
    <param from="$(var params)"/>
  </node>
  <node pkg="oal_tracking" exec="trial_recorder" name="trial_recorder" on_exit="shutdown" output="screen" if="$(var record)">
    <param name="output_dir" value="$(var output_dir)"/>
    <param name="trial_name" value="$(var trial_name)"/>
    <param name="arena" value="$(var arena)"/>
  </node>
</launch>
