# Eleven postures across the fixed Panda's workspace (hand poses by forward kinematics of the
# joint configurations named in each comment, so every one is reachable), each pushed at rest:
# 40 N downward on the hand for 0.2 s, 6 s after the goal is issued (issue 15). The last one is
# the goal where the ROS stack once gave 8.6 cm against 2.5 cm in lock-step.
# Usage: hmppi experiment push --goals goals/postures_push40N.yaml [--ros]
- name: stretched_up          # q = [0, -0.3, 0, -0.6, 0, 1.9, 0.785]
  position: [0.1245, 0.0, 1.1416]
  orientation: [0.6967, 0.0001, 0.7174, 0.0001]
  timeout: 12.0
  pushes: [{time: 6.0, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}]
- name: low_far               # q = [0, 0.5, 0, -1.2, 0, 1.7, 0.785]
  position: [0.7033, 0.0, 0.4961]
  orientation: [1.0, 0.0002, 0.0, 0.0]
  timeout: 12.0
  pushes: [{time: 6.0, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}]
- name: near_base             # q = [0, -0.9, 0, -2.8, 0, 2.0, 0.785]
  position: [0.292, 0.0, 0.4503]
  orientation: [0.9988, 0.0002, 0.05, 0.0]
  timeout: 12.0
  pushes: [{time: 6.0, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}]
- name: side_left             # q = [1.4, -0.5, 0, -2.0, 0, 1.6, 0.785]
  position: [0.0674, 0.3906, 0.6616]
  orientation: [-0.7638, -0.6436, -0.0382, 0.0322]
  timeout: 12.0
  pushes: [{time: 6.0, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}]
- name: side_right            # q = [-1.4, -0.5, 0, -2.0, 0, 1.6, 0.785]
  position: [0.0674, -0.3906, 0.6616]
  orientation: [0.764, -0.6433, 0.0382, 0.0322]
  timeout: 12.0
  pushes: [{time: 6.0, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}]
- name: ready                 # the description's ready pose
  position: [0.307, 0.0, 0.5903]
  orientation: [1.0, 0.0002, 0.0, 0.0]
  timeout: 12.0
  pushes: [{time: 6.0, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}]
- name: high_far              # q = [0.3, 0.2, 0, -1.0, 0, 1.4, 0.785]
  position: [0.5533, 0.1711, 0.755]
  orientation: [-0.9838, -0.1489, -0.0987, 0.0149]
  timeout: 12.0
  pushes: [{time: 6.0, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}]
- name: low_near              # q = [0, 0.1, 0, -2.6, 0, 2.6, 0.785]
  position: [0.4292, 0.0, 0.212]
  orientation: [-0.9988, -0.0002, 0.05, 0.0]
  timeout: 12.0
  pushes: [{time: 6.0, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}]
- name: behind_side           # q = [2.2, -0.4, 0, -2.2, 0, 1.8, 0.785]
  position: [-0.2552, 0.3506, 0.5423]
  orientation: [0.4534, 0.8913, 0.0, 0.0]
  timeout: 12.0
  pushes: [{time: 6.0, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}]
- name: twisted               # q = [0.5, -0.6, 0.5, -2.0, 0.8, 1.5, 0.0]
  position: [0.0806, 0.4016, 0.6661]
  orientation: [-0.6053, -0.7527, 0.0041, 0.2587]
  timeout: 12.0
  pushes: [{time: 6.0, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}]
- name: issue15_stretched     # the issue's goal
  position: [0.4511, 0.2968, 0.6474]
  orientation: [0.88589, 0.45313, 0.06779, -0.07262]
  timeout: 12.0
  pushes: [{time: 6.0, force: [0.0, 0.0, -40.0], duration: 0.2, link: panda_hand}]
