# KUKA LBR iiwa 7 R800 on a fixed base: lbr_iiwa_link_0 at the world origin.
# Robot facts (joints, limits, ready pose, hand link, gains) come from config/robots/iiwa.yaml;
# this file holds only what the nodes do with it. One file drives the three nodes
# (--ros-args --params-file) and the lock-step runner (`hmppi experiment ... --config iiwa`).
hmppi_sim:
  ros__parameters:
    robot: iiwa
    physics_rate: 1000.0      # Hz
    gravity: 9.81             # m/s^2
    joint_damping: 0.0        # PyBullet joint damping
    link_damping: 0.0         # PyBullet linear/angular damping
    ee_pose_rate: 100.0       # Hz
    clock_rate: 100.0         # Hz, /clock every physics_rate / clock_rate steps
                              # (joint_states stays at physics_rate)
    command_timeout: 0.05     # s, hold the arm when commands stop
    max_push_force: 200.0     # N
    max_push_duration: 5.0    # s
    push:                     # link: empty = the robot's end effector (lbr_iiwa_link_7)
      force: [0.0, 0.0, -30.0]  # N, world frame
      torque: [0.0, 0.0, 0.0]   # N*m
      duration: 0.2             # s

hmppi_planner:
  ros__parameters:
    use_sim_time: true
    robot: iiwa
    mode: hierarchical
    rate: 10.0                # Hz
    num_samples: 1000         # K
    horizon: 20               # H
    time_grid: nonuniform
    dt: 0.02                  # s
    max_dt: 0.1               # s
    # Ready-pose hand: (0.55, 0.0, 0.446) m, flange down ([0, 1, 0, 0]); the default goal is
    # 0.22 m from it, in front, flange down.
    goal_position: [0.5, 0.2, 0.5]            # m, world
    goal_orientation: [0.0, 1.0, 0.0, 0.0]    # quaternion x y z w
    costs: [pose, equilibrium, joint_limits, stop, velocity]
    noise_scales: [1.0, 0.3, 0.1]
    # Holding a reached goal (issue 15, docs/holding.md): lock-step, built-in iiwa goals,
    # from 1 s after the hold to 6 s: max error 4.3-18.8 -> 1.0-2.3 mm, 10/10 reached,
    # median time to goal 3.34 -> 2.90 s (the hand no longer leaves the 1 cm ball mid-hold).
    hold_position_weight: 1000.0  # 1/m, per-step hand-to-goal cost while holding; 0 off
    hold_radius: 0.01             # m, holding starts within this (and the orientation tolerance)
    hold_release_radius: 0.03     # m, and ends beyond this
    pose:
      position_weight: 100.0  # 1/m
      orientation_weight: 15.0
    equilibrium:
      weight: 0.3             # eta, 1/rad
    velocity:
      weight: 0.3

hmppi_controller:
  ros__parameters:
    use_sim_time: true
    robot: iiwa
    rate: 200.0               # Hz
    num_samples: 500          # K
    horizon: 2                # H
    dt: 0.02                  # s
    temperature: 0.2          # lambda
    max_acceleration: 10.0    # rad/s^2
    costs: [energy, joint_limits, velocity]
    energy:
      path_weight: 200.0
      progress_weight: 1.0
      velocity_weight: 2.0
      path_smoothing: 0.02    # rad
    # Eq. 1 through the mass matrix, Kp = w^2, Kd = 2 w (rad/s^2 per rad): w = 20 (Kp 400,
    # Kd 40) holds an iiwa posture (DESIGN §7) and its zero-order hold stays stable for up to
    # the sim's 50 ms command_timeout without a new command. w = 40 reached the lock-step goals
    # faster (compare median 2.84 s vs 3.32 s, lateral 40 N pushes in 8 s instead of 11 s or a
    # wrist flip), but is stable only up to 25 ms holds: under load a controller stalled at
    # 31 Hz threw the arm down in the ROS stack (scripts/run.sh iiwa, load average 15).
    pd_space: acceleration
    pd_bandwidth: 20.0        # rad/s
    desired_blend: 0.2
    desired_max_error: 0.05   # rad
