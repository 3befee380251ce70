# Pushes toward an obstacle 5-10 cm away (issue 11): run with the wall world,
#   hmppi experiment obstacles --world wall --goals goals/obstacle_push30N.yaml
# The wall (worlds/wall.yaml) spans x 0.25-0.75 m, y 0.19-0.21 m, z 0-0.30 m. Each goal holds
# the hand (pointing down) near it, 30 N for 0.2 s pushes the hand straight at it, either while
# the hand still moves there (time 1.0 s after the goal) or once it holds (time 4.0 s). The
# clearances are between the collision meshes (the Panda hand spans +-0.105 m across its y
# axis and reaches 0.116 m below panda_hand): about 6 cm and 8.5 cm beside the wall, 6 cm
# above its top edge.
- name: beside_wall_hold_push_left
  position: [0.45, 0.025, 0.25]
  orientation: [1.0, 0.0, 0.0, 0.0]
  timeout: 12.0
  pushes: [{time: 4.0, force: [0.0, 30.0, 0.0], duration: 0.2}]
- name: beside_wall_moving_push_left
  position: [0.55, 0.0, 0.22]
  orientation: [1.0, 0.0, 0.0, 0.0]
  timeout: 12.0
  pushes: [{time: 1.0, force: [0.0, 30.0, 0.0], duration: 0.2}]
- name: over_wall_hold_push_down
  position: [0.45, 0.20, 0.475]
  orientation: [1.0, 0.0, 0.0, 0.0]
  timeout: 12.0
  pushes: [{time: 4.0, force: [0.0, 0.0, -30.0], duration: 0.2}]
- name: over_wall_moving_push_down
  position: [0.55, 0.20, 0.475]
  orientation: [1.0, 0.0, 0.0, 0.0]
  timeout: 12.0
  pushes: [{time: 1.0, force: [0.0, 0.0, -30.0], duration: 0.2}]
