# The paper's gait templates (Wang et al., "Gait design for limbless obstacle aided
# locomotion using geometric mechanics"), in the gait-library format read by
# oal_gait.gaitlib (see its module docstring for the schema).
#
# Conventions (oal_gait/gaitpaths.py): w1 = w_m sin(t), w2 = w_m sin(t + phi), rotated by
# theta - pi/4; phi = 0 standing wave, phi = pi/2 travelling wave, theta = pi/4 the
# unrotated family of the paper. Joint angles r_i = w1 sin(2 pi fs i/5) + w2 cos(2 pi fs i/5)
# over the 6 yaw joints (paper Eq. 2-3); with |r_i| <= |w|, every gait here stays below
# 0.99 rad, inside the 1.5708 rad joint limit of config/robot.yaml.
#
# The paper does not state w_m; every template uses the same w_m = 0.7 rad so that the
# sweeps differ only in the swept parameter, as in the paper's experiments.
#
# Sweeps (names give phi and theta in degrees): phi sweep at theta = 45 deg
# (ellipse_phi{0,22p5,45,67p5,90}_theta45), theta sweep at phi = 45 deg
# (ellipse_phi45_theta{0,22p5,45,67p5,81,90,126}); ellipse_phi45_theta45 belongs to both.
# f_s sweep for the parallel walls: travelling_wave_fs{0p25,...,1p50}.
library: paper
gaits:
  - name: travelling_wave
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Travelling wave (circle in shape space, phi = pi/2): best among densely distributed posts"
    source: {kind: template, detail: "paper Sec. Results, OAL with densely distributed obstacles; Fig. results (b); phi = pi/2"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: travelling_wave, amplitude: 0.7}
  - name: standing_wave
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Standing wave (line w1 = w2 in shape space, phi = 0)"
    source: {kind: template, detail: "paper Sec. Results, varying ellipse eccentricity; phi = 0"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: standing_wave, amplitude: 0.7}
  - name: sparse_ellipse
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "The paper's sparse-obstacle template: elliptical gait phi = pi/4, theta = pi/4"
    source: {kind: template, detail: "paper Sec. Conclusion (3) and Results, OAL with sparsely distributed obstacles; phi = pi/4, theta = pi/4"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: ellipse, amplitude: 0.7, phi: 0.7853981633974483, theta: 0.7853981633974483}
  - name: ellipse_phi0_theta45
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Ellipse phi sweep: phi = 0, theta = pi/4 (sparse posts)"
    source: {kind: template, detail: "paper Sec. Results, varying ellipse eccentricity; Fig. results (a, top); phi = 0"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: ellipse, amplitude: 0.7, phi: 0.0, theta: 0.7853981633974483}
  - name: ellipse_phi22p5_theta45
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Ellipse phi sweep: phi = pi/8, theta = pi/4 (sparse posts)"
    source: {kind: template, detail: "paper Sec. Results, varying ellipse eccentricity; Fig. results (a, top); phi = pi/8"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: ellipse, amplitude: 0.7, phi: 0.39269908169872414, theta: 0.7853981633974483}
  - name: ellipse_phi45_theta45
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Ellipse phi sweep: phi = pi/4, theta = pi/4 (sparse posts) (also the theta sweep's theta = pi/4)"
    source: {kind: template, detail: "paper Sec. Results, varying ellipse eccentricity; Fig. results (a, top); phi = pi/4"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: ellipse, amplitude: 0.7, phi: 0.7853981633974483, theta: 0.7853981633974483}
  - name: ellipse_phi67p5_theta45
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Ellipse phi sweep: phi = 3pi/8, theta = pi/4 (sparse posts)"
    source: {kind: template, detail: "paper Sec. Results, varying ellipse eccentricity; Fig. results (a, top); phi = 3pi/8"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: ellipse, amplitude: 0.7, phi: 1.1780972450961724, theta: 0.7853981633974483}
  - name: ellipse_phi90_theta45
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Ellipse phi sweep: phi = pi/2, theta = pi/4 (sparse posts)"
    source: {kind: template, detail: "paper Sec. Results, varying ellipse eccentricity; Fig. results (a, top); phi = pi/2"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: ellipse, amplitude: 0.7, phi: 1.5707963267948966, theta: 0.7853981633974483}
  - name: ellipse_phi45_theta0
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Ellipse theta sweep: phi = pi/4, theta = 0 (sparse posts)"
    source: {kind: template, detail: "paper Sec. Results, varying ellipse orientation; Fig. results (a, bottom), Fig. GaitID (c); theta = 0"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: ellipse, amplitude: 0.7, phi: 0.7853981633974483, theta: 0.0}
  - name: ellipse_phi45_theta22p5
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Ellipse theta sweep: phi = pi/4, theta = pi/8 (sparse posts)"
    source: {kind: template, detail: "paper Sec. Results, varying ellipse orientation; Fig. results (a, bottom), Fig. GaitID (c); theta = pi/8"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: ellipse, amplitude: 0.7, phi: 0.7853981633974483, theta: 0.39269908169872414}
  - name: ellipse_phi45_theta67p5
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Ellipse theta sweep: phi = pi/4, theta = 3pi/8 (sparse posts)"
    source: {kind: template, detail: "paper Sec. Results, varying ellipse orientation; Fig. results (a, bottom), Fig. GaitID (c); theta = 3pi/8"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: ellipse, amplitude: 0.7, phi: 0.7853981633974483, theta: 1.1780972450961724}
  - name: ellipse_phi45_theta81
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Ellipse theta sweep: phi = pi/4, theta = 0.45pi (sparse posts)"
    source: {kind: template, detail: "paper Sec. Results, varying ellipse orientation; Fig. results (a, bottom), Fig. GaitID (c); theta = 0.45pi"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: ellipse, amplitude: 0.7, phi: 0.7853981633974483, theta: 1.413716694115407}
  - name: ellipse_phi45_theta90
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Ellipse theta sweep: phi = pi/4, theta = pi/2 (sparse posts)"
    source: {kind: template, detail: "paper Sec. Results, varying ellipse orientation; Fig. results (a, bottom), Fig. GaitID (c); theta = pi/2"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: ellipse, amplitude: 0.7, phi: 0.7853981633974483, theta: 1.5707963267948966}
  - name: ellipse_phi45_theta126
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Ellipse theta sweep: phi = pi/4, theta = 0.7pi (sparse posts)"
    source: {kind: template, detail: "paper Sec. Results, varying ellipse orientation; Fig. results (a, bottom), Fig. GaitID (c); theta = 0.7pi"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: ellipse, amplitude: 0.7, phi: 0.7853981633974483, theta: 2.199114857512855}
  - name: travelling_wave_fs0p25
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Travelling wave with f_s = 0.25 spatial waves (parallel walls f_s sweep)"
    source: {kind: template, detail: "paper Sec. Results, shape basis function optimization (parallel walls); Fig. lie (b); f_s = 0.25"}
    n_yaw_joints: 6
    fs: 0.25
    shape:
      template: {family: travelling_wave, amplitude: 0.7}
  - name: travelling_wave_fs0p50
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Travelling wave with f_s = 0.5 spatial waves (parallel walls f_s sweep)"
    source: {kind: template, detail: "paper Sec. Results, shape basis function optimization (parallel walls); Fig. lie (b); f_s = 0.5"}
    n_yaw_joints: 6
    fs: 0.5
    shape:
      template: {family: travelling_wave, amplitude: 0.7}
  - name: travelling_wave_fs0p75
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Travelling wave with f_s = 0.75 spatial waves (parallel walls f_s sweep)"
    source: {kind: template, detail: "paper Sec. Results, shape basis function optimization (parallel walls); Fig. lie (b); f_s = 0.75"}
    n_yaw_joints: 6
    fs: 0.75
    shape:
      template: {family: travelling_wave, amplitude: 0.7}
  - name: travelling_wave_fs1p00
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Travelling wave with f_s = 1.0 spatial waves (parallel walls f_s sweep)"
    source: {kind: template, detail: "paper Sec. Results, shape basis function optimization (parallel walls); Fig. lie (b); f_s = 1.0"}
    n_yaw_joints: 6
    fs: 1.0
    shape:
      template: {family: travelling_wave, amplitude: 0.7}
  - name: travelling_wave_fs1p25
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Travelling wave with f_s = 1.25 spatial waves (parallel walls f_s sweep)"
    source: {kind: template, detail: "paper Sec. Results, shape basis function optimization (parallel walls); Fig. lie (b); f_s = 1.25"}
    n_yaw_joints: 6
    fs: 1.25
    shape:
      template: {family: travelling_wave, amplitude: 0.7}
  - name: travelling_wave_fs1p50
    validity: {min_period_s: 2.0, table: config/gaits/validity.md, command: oal validity --write --jobs 2}
    description: "Travelling wave with f_s = 1.5 spatial waves (parallel walls f_s sweep)"
    source: {kind: template, detail: "paper Sec. Results, shape basis function optimization (parallel walls); Fig. lie (b); f_s = 1.5"}
    n_yaw_joints: 6
    fs: 1.5
    shape:
      template: {family: travelling_wave, amplitude: 0.7}
