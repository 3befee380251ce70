# A table the hand may touch (contact: allowed, top at z = 0.15 m) with a turned crate and a
# ball on it (world file, DESIGN §7). The goals lie just above the table top behind the crate
# and beside the ball: the straight hand path from the ready pose (hand at 0.31, 0, 0.59)
# passes through the crate or the ball.
# Second version (issue 11): the goals' hand heights are 0.28 m (first: 0.24-0.25 m), and the
# crate (0.16 m tall, first 0.12 m) and the ball (radius 0.10 m, first 0.08 m) are taller. The
# Panda's fingertips reach 0.116 m below panda_hand pointing down (PyBullet's finger AABBs), so
# at 0.24 m they were 1-2 cm inside the table top: no controller could come closer than that
# (measured: the hand stopped 1.4-3.6 cm short on all five goals). Raised goals alone would
# leave some straight paths nearly free; the taller crate and ball block each of them again
# (the hand's spheres along the straight line sink 2-7 cm into them, first version 0.2-5 cm).
description: table with a crate and a ball on it; reach past them to the table top
robot: fixed
obstacles:
  - {name: table, type: box, position: [0.55, 0.0, 0.075], size: [0.6, 1.0, 0.15],
     contact: allowed}
  - {name: crate, type: box, position: [0.50, 0.05, 0.23], size: [0.10, 0.36, 0.16], yaw: 0.4}
  - {name: ball, type: sphere, position: [0.45, -0.30, 0.25], radius: 0.10}
goals:
  - {name: behind_crate, position: [0.75, 0.05, 0.28], orientation: [1.0, 0.0, 0.0, 0.0]}
  - {name: behind_crate_left, position: [0.72, 0.24, 0.28],
     orientation: [0.9888, 0.1494, 0.0, 0.0]}
  - {name: behind_crate_right, position: [0.76, -0.12, 0.28],
     orientation: [0.9888, -0.1494, 0.0, 0.0]}
  - {name: beyond_ball, position: [0.62, -0.47, 0.28], orientation: [0.9689, -0.2474, 0.0, 0.0]}
  - {name: behind_ball, position: [0.68, -0.30, 0.28], orientation: [1.0, 0.0, 0.0, 0.0]}
