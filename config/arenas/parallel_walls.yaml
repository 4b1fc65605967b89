# The paper's shape-basis experiment (Results A): the robot between two smooth
# parallel walls 0.3 body lengths apart, centred on the start axis, so the walls
# restrict its motion to the forward direction.
name: parallel_walls
description: Two smooth parallel walls 0.3 BL apart, centred on the start axis.
units: BL
start: {x: 0.0, y: 0.0, heading: 0.0}
walls:
  generator: parallel
  spacing: 0.3          # wall-to-wall distance (BL)
  x: [-2.0, 6.0]        # extent along the start heading, from the start point (BL)
