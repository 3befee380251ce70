# stroke_30cm with a 20 N x 0.2 s sideways push (across the stroke) near its middle; the
# stroke's reference starts about 5.5 s after the task's start (hover, descent, settle).
- name: stroke_30cm_push
  robot: fixed
  table: {position: [0.55, 0.0], size: [0.6, 1.0], height: 0.2}
  path: [[0.45, -0.15], [0.45, 0.15]]
  force: 10.0
  speed: 0.05
  pushes: [{time: 8.5, force: [20.0, 0.0, 0.0], duration: 0.2}]
  timeout: 30.0
