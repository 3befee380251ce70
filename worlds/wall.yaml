# A wall beside the fixed-base Panda's hand (world file, DESIGN §7). The goals lie low on its
# far side: the straight hand path from the ready pose (hand at 0.31, 0, 0.59) runs into the
# wall, so the hand has to cross above its top edge (z = 0.30 m) before it comes down.
description: wall between the start and the goals; reach over it
robot: fixed
obstacles:
  - {name: wall, type: box, position: [0.5, 0.2, 0.15], size: [0.5, 0.02, 0.30], yaw: 0.0}
goals:
  - {name: over_near, position: [0.40, 0.40, 0.22], orientation: [0.9689, 0.2474, 0.0, 0.0]}
  - {name: over_mid, position: [0.50, 0.40, 0.22], orientation: [0.9888, 0.1494, 0.0, 0.0]}
  - {name: over_far, position: [0.60, 0.40, 0.25], orientation: [1.0, 0.0, 0.0, 0.0]}
  - {name: over_low, position: [0.45, 0.45, 0.18], orientation: [0.9211, 0.3894, 0.0, 0.0]}
  - {name: over_wide, position: [0.35, 0.45, 0.18], orientation: [0.9211, 0.3894, 0.0, 0.0]}
