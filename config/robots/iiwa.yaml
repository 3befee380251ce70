# Robot description: KUKA LBR iiwa 7 R800 on a fixed base (lbr_iiwa_link_0 at the world origin).
# Limits from the LBR iiwa 7 R800 datasheet (DESIGN §7), not the URDF's 300 N*m.
name: iiwa
description: KUKA LBR iiwa 7 R800, fixed base
urdf: pybullet_data:kuka_iiwa/model.urdf
base_link: lbr_iiwa_link_0
ee_link: lbr_iiwa_link_7
ft_link: lbr_iiwa_link_7
joints: [lbr_iiwa_joint_1, lbr_iiwa_joint_2, lbr_iiwa_joint_3, lbr_iiwa_joint_4,
         lbr_iiwa_joint_5, lbr_iiwa_joint_6, lbr_iiwa_joint_7]
held_joints: {}
q_min: [-2.9671, -2.0944, -2.9671, -2.0944, -2.9671, -2.0944, -3.0543]   # rad, ±170/120/.../175°
q_max: [2.9671, 2.0944, 2.9671, 2.0944, 2.9671, 2.0944, 3.0543]          # rad
qd_max: [1.7104, 1.7104, 1.7453, 2.2689, 2.4435, 3.1416, 3.1416]         # rad/s (98..180°/s)
tau_max: [176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0]                 # N*m
ready_q: [0.0, 0.5, 0.0, -1.6, 0.0, 1.0, 0.0]                            # rad
kp: [100.0, 100.0, 100.0, 100.0, 75.0, 40.0, 30.0]                       # N*m/rad
kd: [20.0, 20.0, 20.0, 20.0, 7.5, 5.0, 3.0]                              # N*m*s/rad
shoulder_height: 0.36             # m, joint 2 above lbr_iiwa_link_0 (0.1575 + 0.2025)
reach: 0.90                       # m, joint 2 to the flange stretched (0.42 + 0.40 + 0.081)
# Collision spheres per link (link frame, m), fitted to the collision meshes: every mesh
# surface point lies inside a sphere of its link (test/test_description.py checks it).
collision_spheres:
  - {link: lbr_iiwa_link_0, center: [-0.117, -0.002, 0.066], radius: 0.10}
  - {link: lbr_iiwa_link_0, center: [0.000, 0.000, 0.056], radius: 0.14}
  - {link: lbr_iiwa_link_1, center: [-0.001, -0.002, 0.030], radius: 0.10}
  - {link: lbr_iiwa_link_1, center: [-0.001, -0.033, 0.201], radius: 0.10}
  - {link: lbr_iiwa_link_1, center: [0.001, -0.054, 0.107], radius: 0.08}
  - {link: lbr_iiwa_link_2, center: [0.000, 0.178, 0.002], radius: 0.08}
  - {link: lbr_iiwa_link_2, center: [0.001, 0.002, 0.042], radius: 0.10}
  - {link: lbr_iiwa_link_2, center: [-0.001, 0.103, 0.052], radius: 0.08}
  - {link: lbr_iiwa_link_3, center: [0.001, 0.002, 0.035], radius: 0.08}
  - {link: lbr_iiwa_link_3, center: [0.000, 0.043, 0.215], radius: 0.09}
  - {link: lbr_iiwa_link_3, center: [-0.002, 0.047, 0.120], radius: 0.08}
  - {link: lbr_iiwa_link_4, center: [-0.001, 0.158, 0.002], radius: 0.08}
  - {link: lbr_iiwa_link_4, center: [0.001, 0.004, 0.044], radius: 0.09}
  - {link: lbr_iiwa_link_4, center: [0.000, 0.090, 0.051], radius: 0.07}
  - {link: lbr_iiwa_link_5, center: [0.003, 0.072, 0.208], radius: 0.07}
  - {link: lbr_iiwa_link_5, center: [0.001, 0.002, 0.037], radius: 0.08}
  - {link: lbr_iiwa_link_5, center: [0.001, 0.061, 0.116], radius: 0.06}
  - {link: lbr_iiwa_link_6, center: [-0.001, 0.026, -0.008], radius: 0.09}
  - {link: lbr_iiwa_link_6, center: [0.000, -0.030, 0.000], radius: 0.08}
  - {link: lbr_iiwa_link_7, center: [0.000, 0.000, 0.007], radius: 0.06}
arm_mount: [0.0, 0.0, 0.0]
base: null
