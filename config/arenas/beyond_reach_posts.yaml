# Posts spaced beyond the single-post reach (Results B, "Minimal obstacle spacing"):
# the paper predicts at most 0.35 BL of displacement from one post and observes the
# robot stuck at spacing ~0.5 BL. A jittered square lattice of spacing 0.7 BL.
name: beyond_reach_posts
description: Posts beyond the single-post reach (jittered square lattice, spacing 0.7 BL, radius 0.03 BL).
units: BL
seed: 1
start: {x: 0.0, y: 0.0, heading: 0.0}
clear_start: 0.02
posts:
  radius: 0.03
  generator: jittered_lattice
  lattice: square
  region: {x: [-1.5, 4.0], y: [-1.5, 1.5]}
  spacing: 0.7
  jitter: 0.2
