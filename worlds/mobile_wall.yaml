# A wall across the mobile Panda's way (world file, DESIGN §7): 1.2 m wide and 1.0 m tall,
# 1.3 m ahead of the base's start (origin, facing +x), open on its +y end. The goals lie
# behind it: the straight paths of the hand (from 0.31, 0, 0.93) and of the base run into the
# wall, so the base has to drive round its end at y = 0.3 m.
description: wall across the base's way; drive round it
robot: mobile
obstacles:
  - {name: wall, type: box, position: [1.3, -0.3, 0.5], size: [0.1, 1.2, 1.0], yaw: 0.0}
goals:
  - {name: behind_centre, position: [2.1, 0.0, 0.60], orientation: [1.0, 0.0, 0.0, 0.0]}
  - {name: behind_left, position: [2.0, 0.3, 0.70], orientation: [0.9689, 0.2474, 0.0, 0.0]}
  - {name: behind_right, position: [2.2, -0.3, 0.55], orientation: [0.9689, -0.2474, 0.0, 0.0]}
  - {name: behind_far, position: [2.5, 0.1, 0.65], orientation: [1.0, 0.0, 0.0, 0.0]}
  - {name: behind_low, position: [1.9, -0.1, 0.45], orientation: [0.9888, -0.1494, 0.0, 0.0]}
