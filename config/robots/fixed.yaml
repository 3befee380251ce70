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
# Fitted to the URDF's collision meshes (fingers held open on panda_hand): every mesh surface
# point lies inside a sphere of its link (test/test_description.py checks it), at the price of
# 2-3 cm of padding on the 11 cm thick links.
collision_spheres:
  - {link: panda_link0, center: [0.002, 0.014, 0.063], radius: 0.11}
  - {link: panda_link0, center: [-0.062, -0.012, 0.005], radius: 0.11}
  - {link: panda_link1, center: [-0.001, -0.004, -0.168], radius: 0.07}
  - {link: panda_link1, center: [-0.001, -0.051, -0.011], radius: 0.09}
  - {link: panda_link1, center: [0.000, -0.019, -0.101], radius: 0.09}
  - {link: panda_link2, center: [0.000, -0.174, 0.000], radius: 0.07}
  - {link: panda_link2, center: [-0.001, -0.005, 0.053], radius: 0.09}
  - {link: panda_link2, center: [0.003, -0.097, 0.020], radius: 0.09}
  - {link: panda_link3, center: [-0.007, -0.005, -0.112], radius: 0.06}
  - {link: panda_link3, center: [0.079, 0.041, -0.008], radius: 0.08}
  - {link: panda_link3, center: [0.020, 0.010, -0.062], radius: 0.08}
  - {link: panda_link4, center: [-0.081, 0.081, 0.002], radius: 0.08}
  - {link: panda_link4, center: [-0.001, 0.002, 0.043], radius: 0.08}
  - {link: panda_link4, center: [-0.038, 0.040, 0.020], radius: 0.08}
  - {link: panda_link5, center: [0.000, 0.004, -0.219], radius: 0.08}
  - {link: panda_link5, center: [-0.001, 0.064, -0.016], radius: 0.09}
  - {link: panda_link5, center: [0.005, 0.043, -0.134], radius: 0.09}
  - {link: panda_link5, center: [0.007, 0.001, -0.066], radius: 0.05}
  - {link: panda_link6, center: [0.088, -0.026, 0.001], radius: 0.06}
  - {link: panda_link6, center: [0.008, 0.005, 0.011], radius: 0.07}
  - {link: panda_link6, center: [0.082, 0.038, 0.000], radius: 0.06}
  - {link: panda_link7, center: [0.039, 0.040, 0.082], radius: 0.05}
  - {link: panda_link7, center: [0.000, 0.000, 0.080], radius: 0.06}
  - {link: panda_hand, center: [0.001, -0.050, 0.021], radius: 0.07}
  - {link: panda_hand, center: [0.001, 0.041, 0.044], radius: 0.08}
  - {link: panda_hand, center: [0.000, -0.050, 0.097], radius: 0.02}
arm_mount: [0.0, 0.0, 0.0]       # m
base: null
