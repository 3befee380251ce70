# Fixed base: one 30 cm straight stroke across the table at 10 N and 5 cm/s (issue 12).
- name: stroke_30cm
  robot: fixed
  table: {position: [0.55, 0.0], size: [0.6, 1.0], height: 0.2}   # top at z = 0.2 m
  path: [[0.45, -0.15], [0.45, 0.15]]
  force: 10.0     # N
  speed: 0.05     # m/s
  timeout: 30.0   # s
