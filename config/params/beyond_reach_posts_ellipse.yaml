# Minimal obstacle spacing: the elliptical gait among posts spaced beyond the single-post reach of ~0.35 BL, where the robot gets stuck (paper Sec. Results, minimal obstacle spacing; Fig. spacing).
# Arena: config/arenas/beyond_reach_posts.yaml. Paper protocol (Sec. Robophysical model): three gait
# cycles per trial, at least six trials per gait.
# Use: ros2 run oal_gait gait_generator --ros-args --params-file config/params/beyond_reach_posts_ellipse.yaml
#      (or: oal gait-node --ros-args --params-file config/params/beyond_reach_posts_ellipse.yaml)

# period_s and ramp_s are not given in the paper; with 4 s cycles no joint of the paper gaits
# moves faster than 1.54 rad/s (AX-12A no-load speed: about 12 rad/s).
gait_generator:
  ros__parameters:
    gait: sparse_ellipse
    gait_file: ""
    period_s: 4.0
    cycles: 3
    rate_hz: 50.0
    amplitude_scale: 1.0
    ramp_s: 2.0
    start_on_launch: false
    joint_limit_rad: 0.0
