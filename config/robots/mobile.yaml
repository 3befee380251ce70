# Robot description: the Panda (as `fixed`) on a TidyBot++-like four-wheel steerable base.
inherit: fixed
name: mobile
description: Franka Emika Panda on a four-wheel steerable holonomic base
arm_mount: [0.0, 0.0, 0.34]       # m, panda_link0 in base_link
base:
  urdf: package:urdf/tidybot_base.urdf
  link: base_link                 # on the ground at the base centre, x forward
  mount_joint: panda_mount_joint  # fixed joint added between base_link and the arm
  size: [0.5, 0.5]                # m, footprint
  wheel_positions: [[0.19, 0.17], [0.19, -0.17], [-0.19, 0.17], [-0.19, -0.17]]   # m
  wheel_radius: 0.05              # m
  max_velocity: [0.5, 0.5, 1.57]  # vx, vy (m/s), w (rad/s)
  collision_spheres:              # base_link frame
    - {center: [0.15, 0.15, 0.22], radius: 0.15}
    - {center: [0.15, -0.15, 0.22], radius: 0.15}
    - {center: [-0.15, 0.15, 0.22], radius: 0.15}
    - {center: [-0.15, -0.15, 0.22], radius: 0.15}
