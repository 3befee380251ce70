# A shelf at the fixed-base Panda's left (world file, DESIGN §7): an upper board (top at
# z = 0.58 m, front edge at y = 0.22 m) and a lower board on four posts. The goals lie on the
# upper board: the straight hand path from the ready pose (hand at 0.31, 0, 0.59, below the
# height the hand needs above the board) cuts through the board's front edge, so the hand has
# to rise beside the shelf before it moves over the board.
description: shelf; place the hand over its upper board
robot: fixed
obstacles:
  - {name: upper_board, type: box, position: [0.35, 0.40, 0.56], size: [0.50, 0.36, 0.04]}
  - {name: lower_board, type: box, position: [0.35, 0.40, 0.20], size: [0.50, 0.36, 0.02]}
  - {name: post_front_near, type: box, position: [0.12, 0.24, 0.27], size: [0.03, 0.03, 0.54]}
  - {name: post_front_far, type: box, position: [0.58, 0.24, 0.27], size: [0.03, 0.03, 0.54]}
  - {name: post_back_near, type: box, position: [0.12, 0.56, 0.27], size: [0.03, 0.03, 0.54]}
  - {name: post_back_far, type: box, position: [0.58, 0.56, 0.27], size: [0.03, 0.03, 0.54]}
goals:
  - {name: on_centre, position: [0.35, 0.40, 0.78], orientation: [0.9211, 0.3894, 0.0, 0.0]}
  - {name: on_near, position: [0.25, 0.38, 0.78], orientation: [0.8776, 0.4794, 0.0, 0.0]}
  - {name: on_far, position: [0.45, 0.36, 0.78], orientation: [0.9689, 0.2474, 0.0, 0.0]}
  - {name: on_back, position: [0.32, 0.46, 0.79], orientation: [0.9211, 0.3894, 0.0, 0.0]}
  - {name: on_front, position: [0.40, 0.34, 0.78], orientation: [0.9689, 0.2474, 0.0, 0.0]}
