# Fixed base: a zigzag over a 20 x 20 cm patch, four 20.6 cm legs (issue 12). The reference
# stops at each corner (turns > corner_angle), ramping at `acceleration`.
- name: zigzag_20cm
  robot: fixed
  table: {position: [0.55, 0.0], size: [0.6, 1.0], height: 0.2}
  path: [[0.40, -0.10], [0.45, 0.10], [0.50, -0.10], [0.55, 0.10], [0.60, -0.10]]
  force: 10.0
  speed: 0.05
  timeout: 40.0
