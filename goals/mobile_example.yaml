# Example goal file for `hmppi experiment mobile --goals goals/mobile_example.yaml`.
# The base starts at the origin facing +x; its hand starts at (0.307, 0, 0.93) in the world.
# These goals are 1.2-2.5 m away, outside the arm's 0.855 m reach from the start.
- name: ahead
  position: [1.8, 0.0, 0.5]
  orientation: [1.0, 0.0, 0.0, 0.0]
  timeout: 30.0
- name: ahead_left
  position: [1.5, 1.2, 0.6]
  orientation: [0.924, 0.383, 0.0, 0.0]
  timeout: 30.0
- name: left
  position: [0.3, 1.6, 0.45]
  orientation: [0.707, 0.707, 0.0, 0.0]      # hand down, turned 90 deg about z
  timeout: 30.0
