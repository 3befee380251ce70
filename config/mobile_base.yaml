# Franka Panda on a 4-wheel steerable holonomic base (TidyBot++-like), base starts at the
# origin facing +x. Gravity is on, as in the report's mobile experiments. Robot facts (joints,
# limits, ready pose, arm mount, base) come from config/robots/mobile.yaml.
hmppi_sim:
  ros__parameters:
    robot: mobile
    physics_rate: 1000.0      # Hz
    gravity: 9.81             # m/s^2
    initial_base: [0.0, 0.0, 0.0]   # x m, y m, yaw rad
    joint_damping: 0.0        # PyBullet joint damping of the arm joints
    link_damping: 0.0         # PyBullet linear/angular damping (default 0.04 slows motion ~7 %/s)
    ee_pose_rate: 100.0       # Hz
    clock_rate: 100.0         # Hz, /clock every physics_rate / clock_rate steps
                              # (joint_states stays at physics_rate)
    command_timeout: 0.05     # s
    push:                     # link: empty = the robot's end effector
      force: [0.0, 0.0, -30.0]  # N
      duration: 0.2             # s

hmppi_planner:
  ros__parameters:
    use_sim_time: true
    robot: mobile
    mode: hierarchical
    rate: 10.0                # Hz
    num_samples: 1000         # K
    horizon: 20               # H
    goal_position: [2.0, 0.5, 0.6]            # m, world: outside the arm's reach at start
    goal_orientation: [1.0, 0.0, 0.0, 0.0]    # quaternion x y z w
    costs: [pose, equilibrium, base_goal, joint_limits, stop, velocity, coordination,
            terminal_pose, straight_line, base_smoothness, obstacle]
    max_dt: 0.2               # s, 1.3 s look-ahead: the base needs it to approach far goals
    noise_scales: [1.0, 0.3, 0.1]
    # Holding a reached goal (issue 15, docs/holding.md): lock-step, built-in mobile goals,
    # from 1 s after the hold to 6 s: max error 7.7-35.8 -> 1.6-3.9 mm, 10/10 reached,
    # median time to goal 9.01 -> 8.84 s.
    hold_position_weight: 1000.0  # 1/m, per-step hand-to-goal cost while holding; 0 off
    hold_radius: 0.01             # m, holding starts within this (and the orientation tolerance)
    hold_release_radius: 0.03     # m, and ends beyond this
    velocity:
      weight: 0.3             # damps null-space drift of the near-greedy update
    base_goal:
      weight: 30.0            # phi, 1/m
      standoff: 0.3           # m, goal this far ahead of panda_link0 along the base heading
    coordination:
      reach: 0.75             # m
      base_effort_weight: 10.0
      arm_effort_weight: 0.5
    # Motion-quality terms (docs/motion.md): off here; the fixed-base settings did not help
    # the mobile goals in short trials (slower, or fewer reached).
    terminal_pose:
      enabled: false
    straight_line:
      enabled: false
      weight: 100.0           # 1/m
    base_smoothness:
      enabled: false
      axis_weights: [1.0, 1.0, 0.3]
      yaw_rate_weight: 0.0
    # Obstacles (issue 11, docs/obstacles.md): arm and base spheres against the world file's
    # obstacles; zero cost while no world_file is set.
    obstacle:
      weight: 1000.0          # 1/m per sphere of intrusion into the margin
      margin: 0.03            # m

hmppi_controller:
  ros__parameters:
    use_sim_time: true
    robot: mobile
    rate: 200.0               # Hz
    num_samples: 500          # K
    horizon: 2                # H
    temperature: 0.2          # lambda
    base_noise_std: [0.05, 0.05, 0.1]   # m/s, m/s, rad/s (a jerky base shakes the arm)
    base_max_acceleration: [2.0, 2.0, 6.0]   # m/s^2, rad/s^2: rate limit of the twist command
    max_acceleration: 10.0    # rad/s^2
    costs: [energy, joint_limits, velocity, obstacle]   # add task_pose: the planner's goal
    obstacle:                 # keeps clear while tracking and after a push (docs/obstacles.md)
      weight: 1000.0          # 1/m per sphere of intrusion into the margin
      margin: 0.02            # m, below the planner's 0.03
    energy:
      path_weight: 200.0      # c_p, distance to the reference polyline
      progress_weight: 1.0    # c_q, phi = arc length to go (small: never outrun the planner)
      velocity_weight: 2.0    # ||qd - qd_ref||^2, damps the return after a push
      path_smoothing: 0.02    # rad, c_p quadratic within this distance of the path
    desired_blend: 0.2        # beta: measured share of eq. 1's desired state (1: PD idles)
    desired_max_error: 0.05   # rad, cap on |q_des - q|
