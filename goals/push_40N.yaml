# The first two built-in fixed-base goals (fixed_goals(seed=0)) with a 40 N downward push
# on the hand 0.4 s after the goal is issued, for 0.2 s: the report's figures 6-7 case.
# Usage: hmppi experiment push --goals goals/push_40N.yaml [--ros]
- name: fixed0_down40N
  position: [0.3240, 0.3051, 0.5948]
  orientation: [0.9776, 0.2083, -0.0273, 0.0119]
  timeout: 15.0
  pushes:
    - {time: 0.4, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}
- name: fixed1_down40N
  position: [0.2680, 0.2050, 0.3439]
  orientation: [0.9146, 0.3661, -0.1510, -0.0819]
  timeout: 15.0
  pushes:
    - {time: 0.4, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}
