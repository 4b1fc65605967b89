# One post ahead of the head on the left (the paper's single-obstacle model,
# Sec. "Modeling interaction with one obstacle").
name: single_post
description: One post at 0.55 BL ahead and 0.08 BL left of the start centre.
units: BL
start: {x: 0.0, y: 0.0, heading: 0.0}
posts:
  radius: 0.03
  centers: [[0.55, 0.08]]
