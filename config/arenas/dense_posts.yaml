# Densely distributed posts (Results D): a jittered hexagonal lattice of spacing
# 0.2 BL (jitter 0.3 of the spacing, so centres stay >= 0.14 BL apart), so the
# undulating body always touches several posts. Posts touching the straight robot
# at the start are removed (a straight channel to begin in).
name: dense_posts
description: Random dense posts (jittered hex lattice, spacing 0.2 BL, jitter 0.3, radius 0.03 BL).
units: BL
seed: 1
start: {x: 0.0, y: 0.0, heading: 0.0}
clear_start: 0.02
posts:
  radius: 0.03
  generator: jittered_lattice
  lattice: hex
  region: {x: [-1.5, 4.0], y: [-1.5, 1.5]}
  spacing: 0.2
  jitter: 0.3
