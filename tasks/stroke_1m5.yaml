# Mobile base: a 1.5 m stroke along a long, low table in front of the base; the base starts at
# the origin facing +x and must drive sideways (+y) with the stroke (issue 12).
- name: stroke_1m5
  robot: mobile
  table: {position: [0.65, 0.7], size: [0.5, 2.0], height: 0.5}  # near edge 0.15 m from the base
  path: [[0.55, 0.0], [0.55, 1.5]]
  force: 10.0
  speed: 0.05
  timeout: 60.0
