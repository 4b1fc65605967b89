# Free ground: no obstacles. The simulator then reduces to the geometric engine's
# exact integration of the gait (a test checks it).
name: free
description: Free ground, no obstacles.
units: BL
start: {x: 0.0, y: 0.0, heading: 0.0}
