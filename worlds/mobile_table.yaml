# A table in the mobile Panda's way (world file, DESIGN §7): a solid block, top at z = 0.7 m,
# 1.2 m ahead of the base's start (origin, facing +x), with a turned box on it. The goals lie
# over the table's near half and beside the box: driving straight at them runs the base into
# the table, so the base stops at the table's edge (or goes round a corner) and the arm
# reaches over the top.
description: table in the base's way with a box on it; reach over from the edge
robot: mobile
obstacles:
  - {name: table, type: box, position: [1.6, 0.0, 0.35], size: [0.8, 1.0, 0.7], yaw: 0.0}
  - {name: box, type: box, position: [1.75, 0.15, 0.8], size: [0.2, 0.3, 0.2], yaw: 0.5}
goals:
  - {name: over_edge, position: [1.40, 0.0, 0.92], orientation: [1.0, 0.0, 0.0, 0.0]}
  - {name: over_left, position: [1.45, 0.34, 0.95], orientation: [0.9689, 0.2474, 0.0, 0.0]}
  - {name: over_right, position: [1.50, -0.30, 0.92], orientation: [0.9689, -0.2474, 0.0, 0.0]}
  - {name: beside_box, position: [1.60, -0.18, 0.93], orientation: [1.0, 0.0, 0.0, 0.0]}
  - {name: over_corner, position: [1.35, -0.40, 0.94], orientation: [0.9211, -0.3894, 0.0, 0.0]}
