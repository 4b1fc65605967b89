<?xml version="1.0"?>
<!-- The simulated robot: a mock AX-12A bus on a pseudo-terminal and a mock world (the body among
     the arena's posts, streamed by an embedded NatNet server) in place of the servos and Motive,
     then the same nodes as robot.launch.xml. `oal demo` runs this file.
       ros2 launch oal_bringup sim.launch.xml        or        oal launch <this file> -->
<launch>
  <!-- Every node is on_exit="shutdown": when one exits (the driver's port lost, a servo missing, a
       node killed), the launch stops every other node (SIGINT), as `oal launch` does. The gait
       generator stops with it (no more joint_commands); a running `oal trial` sees joint_states stop,
       aborts that trial and marks its trial.yaml `aborted: <reason>` (docs/recording.md). -->
  <arg name="params" default="$(find-pkg-share oal_description)/config/params/sparse_posts_ellipse.yaml"
       description="the experiment's params file (gait_generator parameters)"/>
  <arg name="driver_params" default="$(find-pkg-share oal_description)/config/params/driver.yaml"
       description="ax12_driver parameters (the port is the mock bus's)"/>
  <arg name="arena" default="sparse_posts" description="arena name (config/arenas) or file"/>
  <arg name="seed" default="" description="seed of a random arena ('' = the file's)"/>
  <arg name="ground" default="coulomb" description="ground model: coulomb | viscous"/>
  <arg name="engine" default="quasistatic" description="mock world's physics: quasistatic | mujoco (dynamics, docs/mujoco.md)"/>
  <arg name="tty" default="/tmp/oal_mockbus" description="path of the mock bus's pty link (the driver's port)"/>
  <arg name="state_port" default="47011" description="loopback UDP port of the servo state, mock bus to mock world"/>
  <arg name="load_port" default="47012"
       description="loopback UDP port of the simulated joint torques, mock world to mock bus (present load; none = no load feedback, needed for ground viscous)"/>
  <arg name="natnet_port" default="1510" description="NatNet command port of the mock world's server"/>
  <arg name="natnet_version" default="4.1" description="NatNet version the mock world speaks"/>
  <arg name="mocap_rate_hz" default="120.0" description="mock world's frame rate (Hz)"/>
  <arg name="truth_csv" default="" description="write the simulated pose per step to this CSV ('' = none)"/>
  <arg name="arena_json" default="" description="write the resolved arena layout to this JSON ('' = none)"/>
  <arg name="record" default="true" description="run a trial_recorder for the whole session (true|false)"/>
  <arg name="output_dir" default="$(env HOME)/oal_bags" description="directory the recorder creates its bag in"/>
  <arg name="trial_name" default="" description="bag directory name ('' = UTC date and time)"/>
  <arg name="controller" default="none" description="closed-loop controller: none | lab | proprioceptive"/>
  <arg name="post_map" default="$(var arena)" description="the controller's post map (lab mode): an arena file of the posts (default: the simulated arena)"/>
  <arg name="post_map_seed" default="-1" description="seed of a random post map file (-1 = the file's; give the same as seed)"/>
  <arg name="atlas" default="" description="the controller's atlas file ('' = config/control/atlas.json)"/>
  <arg name="planner" default="atlas" description="the controller's planner: atlas | lookahead (quasi-static look-ahead in a worker process, switched in after the stated planning latency)"/>
  <arg name="lookahead_delay_cycles" default="-1.0" description="the look-ahead's planning latency in cycles (-1 = one decision interval, half a cycle)"/>
  <arg name="plan_log" default="" description="the look-ahead's plan log: every plan's state and predictions as JSON lines ('' = none)"/>

  <!-- args: "option=$(var x)" keeps an empty value one argument under ros2 launch too (it splits
       the text around a substitution by itself, so quotes around one do not work there) -->
  <group>
    <node pkg="oal_driver" exec="mockbus" name="mockbus" on_exit="shutdown" output="log"
          args="--ids 1-11 --link $(var tty) --state-udp $(var state_port) --load-udp=$(var load_port)"/>
    <node pkg="oal_sim" exec="mock_world" name="mock_world" on_exit="shutdown" output="log"
          args="--state-udp $(var state_port) --arena $(var arena) --seed=$(var seed) --ground $(var ground) --engine $(var engine)
                --command-port $(var natnet_port) --version $(var natnet_version) --rate $(var mocap_rate_hz)
                --truth-csv=$(var truth_csv) --arena-json=$(var arena_json) --bus-load-udp=$(var load_port)"/>
  </group>
  <node pkg="oal_driver" exec="ax12_driver" name="ax12_driver" on_exit="shutdown" output="screen">
    <param from="$(var driver_params)"/>
    <param name="port" value="$(var tty)"/>
    <!-- the pty appears when the mock bus is up; ros2 launch starts the nodes together -->
    <param name="port_wait_s" value="30.0"/>
    <!-- the mock bus is a Python process on a shared machine: allow it the FTDI default's 16 ms
         reply time rather than a tuned 1 ms adapter's, so a busy moment is no lost ping -->
    <param name="latency_timer_ms" value="16"/>
    <param name="retries" value="3"/>
  </node>
  <node pkg="oal_tracking" exec="mocap_bridge" name="mocap_bridge" on_exit="shutdown" output="screen">
    <param name="server_address" value="127.0.0.1"/>
    <param name="command_port" value="$(var natnet_port)"/>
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
