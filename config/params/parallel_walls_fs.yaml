# Parallel smooth walls 0.3 BL apart, spatial-frequency sweep (paper Sec. Results, shape basis function optimization; Fig. lie b: backward motion, fastest at f_s = 0.5).
# Arena: config/arenas/parallel_walls.yaml. Paper protocol (Sec. Robophysical model): three gait
# cycles per trial, at least six trials per gait.
# Use: ros2 run oal_gait gait_generator --ros-args --params-file config/params/parallel_walls_fs.yaml
#      (or: oal gait-node --ros-args --params-file config/params/parallel_walls_fs.yaml)
# Sweep by overriding the gait: -p gait:=travelling_wave_fs0p25 | travelling_wave_fs0p50 |
# travelling_wave_fs0p75 | travelling_wave_fs1p00 | travelling_wave_fs1p25 | travelling_wave_fs1p50
# period_s and ramp_s are not given in the paper; with 4 s cycles no joint of the paper gaits
# moves faster than 1.54 rad/s (AX-12A no-load speed: about 12 rad/s).
gait_generator:
  ros__parameters:
    gait: travelling_wave_fs0p50
    gait_file: ""
    period_s: 4.0
    cycles: 3
    rate_hz: 50.0
    amplitude_scale: 1.0
    ramp_s: 2.0
    start_on_launch: false
    joint_limit_rad: 0.0
