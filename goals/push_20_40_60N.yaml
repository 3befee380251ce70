# The first two built-in fixed-base goals (fixed_goals(seed=0)) with a downward push of 20, 40
# or 60 N on the hand 0.4 s after the goal is issued, for 0.2 s (the report's figures 6-7 case
# at three magnitudes). Usage: hmppi experiment push --goals goals/push_20_40_60N.yaml [--ros]
- name: fixed0_down20N
  position: [0.324, 0.3051, 0.5948]
  orientation: [0.9776, 0.2083, -0.0273, 0.0119]
  timeout: 15.0
  pushes:
    - {time: 0.4, force: [0.0, 0.0, -20.0], duration: 0.2, link: panda_hand}
- name: fixed0_down40N
  position: [0.324, 0.3051, 0.5948]
  orientation: [0.9776, 0.2083, -0.0273, 0.0119]
  timeout: 15.0
  pushes:
    - {time: 0.4, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}
- name: fixed0_down60N
  position: [0.324, 0.3051, 0.5948]
  orientation: [0.9776, 0.2083, -0.0273, 0.0119]
  timeout: 15.0
  pushes:
    - {time: 0.4, force: [0.0, 0.0, -60.0], duration: 0.2, link: panda_hand}
- name: fixed1_down20N
  position: [0.268, 0.205, 0.3439]
  orientation: [0.9146, 0.3661, -0.151, -0.0819]
  timeout: 15.0
  pushes:
    - {time: 0.4, force: [0.0, 0.0, -20.0], duration: 0.2, link: panda_hand}
- name: fixed1_down40N
  position: [0.268, 0.205, 0.3439]
  orientation: [0.9146, 0.3661, -0.151, -0.0819]
  timeout: 15.0
  pushes:
    - {time: 0.4, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}
- name: fixed1_down60N
  position: [0.268, 0.205, 0.3439]
  orientation: [0.9146, 0.3661, -0.151, -0.0819]
  timeout: 15.0
  pushes:
    - {time: 0.4, force: [0.0, 0.0, -60.0], duration: 0.2, link: panda_hand}
