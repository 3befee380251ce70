# Robot description: Franka Emika Panda on a fixed base (panda_link0 at the world origin).
# Every fact about the robot lives here; node configs name the robot (`robot: fixed`).
name: fixed
description: Franka Emika Panda, fixed base
# URDF: `pybullet_data:REL` (a file shipped in pybullet_data) or `package:REL` (this package).
urdf: pybullet_data:franka_panda/panda.urdf
base_link: panda_link0            # first link of the arm chain
ee_link: panda_hand               # end effector: goals, pose cost, ee_pose
ft_link: panda_hand               # wrist force/torque sensor: the joint into this link
joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6,
         panda_joint7]
# Joints that are not controlled: welded at these positions (rad or m) in the sim and the model.
held_joints: {panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}
# Franka spec limits (DESIGN §4); the URDF's <limit> values are wider.
q_min: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]   # rad
q_max: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]         # rad
qd_max: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]                   # rad/s
tau_max: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]                      # N*m
ready_q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]                   # rad
# Nominal joint PD of eq. 1 (STORM's real-robot gains), scaled for stability at the rate.
kp: [100.0, 100.0, 100.0, 100.0, 75.0, 40.0, 30.0]                       # N*m/rad
kd: [20.0, 20.0, 20.0, 20.0, 7.5, 5.0, 3.0]                              # N*m*s/rad
# Optional: weights of the joints in the equilibrium-posture cost (eq. 22); default all 1.
posture_weights: [1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.5]
shoulder_height: 0.333            # m, joint 2 above base_link: reach centre of the arm
reach: 0.855                      # m, largest shoulder-to-hand distance
# Collision spheres per link, centre in the link frame (m), radius (m): the obstacle cost.
collision_spheres:
  - {link: panda_link0, center: [0.0, 0.0, 0.05], radius: 0.08}
  - {link: panda_link1, center: [0.0, 0.0, -0.10], radius: 0.07}
  - {link: panda_link2, center: [0.0, -0.08, 0.0], radius: 0.07}
  - {link: panda_link3, center: [0.0, 0.0, -0.07], radius: 0.07}
  - {link: panda_link4, center: [0.0, 0.0, 0.0], radius: 0.07}
  - {link: panda_link5, center: [0.0, 0.06, -0.10], radius: 0.06}
  - {link: panda_link5, center: [0.0, 0.0, -0.22], radius: 0.06}
  - {link: panda_link6, center: [0.05, 0.0, 0.0], radius: 0.06}
  - {link: panda_link7, center: [0.0, 0.0, 0.05], radius: 0.05}
  - {link: panda_hand, center: [0.0, 0.0, 0.04], radius: 0.06}
# Where the arm's base sits in the base frame (identity rotation); zero on a fixed base.
arm_mount: [0.0, 0.0, 0.0]       # m
base: null
