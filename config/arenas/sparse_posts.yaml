# Sparsely distributed posts (Results C): Poisson-disk sampling with a minimum
# centre-to-centre spacing of 0.35 BL (nearest neighbours then 0.35..0.7 BL apart,
# mean about 0.39 BL), so the body mostly meets one post at a time. Change the
# seed (oal sim --seed, oal study repeats) for another random arena.
name: sparse_posts
description: Random sparse posts (Poisson disk, min centre spacing 0.35 BL, radius 0.03 BL).
units: BL
seed: 1
start: {x: 0.0, y: 0.0, heading: 0.0}
clear_start: 0.02       # posts closer than this to the straight start pose are removed (BL)
posts:
  radius: 0.03
  generator: poisson_disk
  region: {x: [-1.5, 4.0], y: [-1.5, 1.5]}
  min_spacing: 0.35
