# Example goal file for `hmppi experiment compare|push --goals goals/fixed_example.yaml`.
# Each entry: position [m, world], orientation [qx, qy, qz, qw]; optional timeout [sim s],
# name, and pushes [{time: s after the goal is issued, force: [N, world], duration: s, link}].
# In the fixed-base world panda_link0 is the origin; the ready-pose hand is at (0.307, 0, 0.590)
# pointing down (orientation [1, 0, 0, 0]).
- name: front_low
  position: [0.45, 0.10, 0.40]
  orientation: [1.0, 0.0, 0.0, 0.0]
  timeout: 10.0
- name: left_turned
  position: [0.35, 0.30, 0.50]
  orientation: [0.924, 0.383, 0.0, 0.0]      # hand down, turned 45 deg about z
- name: pushed_down
  position: [0.40, -0.15, 0.45]
  orientation: [1.0, 0.0, 0.0, 0.0]
  timeout: 12.0
  pushes:
    - {time: 0.4, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}
- name: pushed_sideways
  position: [0.40, 0.15, 0.50]
  orientation: [1.0, 0.0, 0.0, 0.0]
  pushes:
    - {time: 0.4, force: [0.0, 30.0, 0.0], duration: 0.2, link: panda_hand}
