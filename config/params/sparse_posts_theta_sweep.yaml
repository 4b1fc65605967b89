# Sparse posts, ellipse orientation sweep at phi = pi/4 (paper Fig. results a, bottom).
# Arena: config/arenas/sparse_posts.yaml. Paper protocol (Sec. Robophysical model): three gait
# cycles per trial, at least six trials per gait.
# Use: ros2 run oal_gait gait_generator --ros-args --params-file config/params/sparse_posts_theta_sweep.yaml
#      (or: oal gait-node --ros-args --params-file config/params/sparse_posts_theta_sweep.yaml)
# Sweep by overriding the gait: -p gait:=ellipse_phi45_theta0 | ellipse_phi45_theta22p5 |
# ellipse_phi45_theta45 | ellipse_phi45_theta67p5 | ellipse_phi45_theta81 | ellipse_phi45_theta90 |
# ellipse_phi45_theta126
# period_s and ramp_s are not given in the paper; with 4 s cycles no joint of the paper gaits
# moves faster than 1.54 rad/s (AX-12A no-load speed: about 12 rad/s).
gait_generator:
  ros__parameters:
    gait: ellipse_phi45_theta45
    gait_file: ""
    period_s: 4.0
    cycles: 3
    rate_hz: 50.0
    amplitude_scale: 1.0
    ramp_s: 2.0
    start_on_launch: false
    joint_limit_rad: 0.0
