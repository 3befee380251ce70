# A table the hand may touch (contact: allowed, top at z = 0.15 m) with a turned crate and a
# ball on it (world file, DESIGN §7). The goals lie just above the table top behind the crate
# and beside the ball: the straight hand path from the ready pose (hand at 0.31, 0, 0.59)
# passes through the crate or the ball.
description: table with a crate and a ball on it; reach past them to the table top
robot: fixed
obstacles:
  - {name: table, type: box, position: [0.55, 0.0, 0.075], size: [0.6, 1.0, 0.15],
     contact: allowed}
  - {name: crate, type: box, position: [0.50, 0.05, 0.21], size: [0.10, 0.36, 0.12], yaw: 0.4}
  - {name: ball, type: sphere, position: [0.45, -0.30, 0.23], radius: 0.08}
goals:
  - {name: behind_crate, position: [0.75, 0.05, 0.24], orientation: [1.0, 0.0, 0.0, 0.0]}
  - {name: behind_crate_left, position: [0.72, 0.24, 0.25],
     orientation: [0.9888, 0.1494, 0.0, 0.0]}
  - {name: behind_crate_right, position: [0.76, -0.12, 0.24],
     orientation: [0.9888, -0.1494, 0.0, 0.0]}
  - {name: beyond_ball, position: [0.62, -0.47, 0.24], orientation: [0.9689, -0.2474, 0.0, 0.0]}
  - {name: behind_ball, position: [0.68, -0.30, 0.24], orientation: [1.0, 0.0, 0.0, 0.0]}
