# The optimizer's head-contact gait for one post on the left of the head link (paper Sec.
# Modeling interaction with one obstacle, Gait identification; Fig. GaitID a, top): the
# optimal lattice path as a gait table (config/gaits/optimized.yaml, from `oal optimize`).
# Arena: config/arenas/single_post.yaml. Paper protocol (Sec. Robophysical model): three gait
# cycles per trial, at least six trials per gait.
# Use: ros2 run oal_gait gait_generator --ros-args --params-file config/params/single_post_head_contact_left.yaml
#      (or: oal gait-node --ros-args --params-file config/params/single_post_head_contact_left.yaml)
# The fitted ellipse template instead: -p gait:=head_contact_left_ellipse
# period_s and ramp_s are not given in the paper; with 4 s cycles no joint of these gaits
# moves faster than 2.2 rad/s (AX-12A no-load speed: about 12 rad/s). The period is 16 s: the
# table gait's measured min_period_s (config/gaits/validity.md: below it the head's push on the
# post is an impact and MuJoCo's turn differs from the quasi-static one); the ellipse template
# holds from 8 s. The gait generator refuses a shorter period without allow_below_min_period.
gait_generator:
  ros__parameters:
    gait: head_contact_left_table
    gait_file: ""
    period_s: 16.0
    cycles: 3
    rate_hz: 50.0
    amplitude_scale: 1.0
    ramp_s: 2.0
    start_on_launch: false
    joint_limit_rad: 0.0
