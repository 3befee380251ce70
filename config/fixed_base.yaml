# Fixed-base Franka Panda: panda_link0 at the world origin.
# Robot facts (joints, limits, ready pose, hand link, gains) come from config/robots/fixed.yaml;
# one file drives the three nodes (--ros-args --params-file) and the lock-step runner.
hmppi_sim:
  ros__parameters:
    robot: fixed
    physics_rate: 1000.0      # Hz
    gravity: 9.81             # m/s^2 (the report used 0.0 for fixed-base runs)
    joint_damping: 0.0        # PyBullet joint damping
    link_damping: 0.0         # PyBullet linear/angular damping (default 0.04 slows motion ~7 %/s)
    ee_pose_rate: 100.0       # Hz
    clock_rate: 100.0         # Hz, /clock every physics_rate / clock_rate steps
                              # (joint_states stays at physics_rate)
    command_timeout: 0.05     # s, hold the arm when commands stop; at least 1.5 measured
                              # command intervals (single_level at 10 Hz: 0.15 s)
    track_reference: false    # true with hmppi_planner mode single_level_1khz (the sim tracks)
    max_push_force: 200.0     # N
    max_push_duration: 5.0    # s
    push:                     # link: empty = the robot's end effector
      force: [0.0, 0.0, -30.0]  # N, world frame
      torque: [0.0, 0.0, 0.0]   # N*m
      duration: 0.2             # s

hmppi_planner:
  ros__parameters:
    use_sim_time: true
    robot: fixed
    mode: hierarchical        # or single_level (the report's STORM baseline, no controller)
                              # or single_level_1khz (+ hmppi_sim track_reference: true)
    rate: 10.0                # Hz
    num_samples: 1000         # K
    horizon: 20               # H
    time_grid: nonuniform     # STORM's grid: dt for half the horizon, then up to max_dt
    dt: 0.02                  # s
    max_dt: 0.1               # s (STORM: 0.2); 0.8 s look-ahead reaches goals faster
    goal_position: [0.5, 0.2, 0.4]            # m, world
    goal_orientation: [1.0, 0.0, 0.0, 0.0]    # quaternion x y z w
    costs: [pose, equilibrium, joint_limits, stop, velocity, terminal_pose, straight_line,
            obstacle]
    noise_scales: [1.0, 0.3, 0.1]   # std groups of the Halton-knot library: explore + refine
    # Motion quality (docs/motion.md, issue 17): a terminal pose cost (eq. 19), the hand held
    # near the straight start-goal segment and a softer update (beta 1 instead of 0.05):
    # lock-step, built-in goals, median path ratio 1.57 -> 1.04, time to goal 2.34 -> 1.90 s,
    # RMS jerk 9.4 -> 7.5 rad/s^3. (beta 3 with noise std 1.2 halves the jerk in lock-step
    # but failed 0/3 over the loaded ROS stack.)
    temperature: 1.0          # beta of eq. 27
    # Holding a reached goal (issue 15, docs/holding.md): within hold_radius of the goal every
    # rollout step also costs hold_position_weight * hand-to-goal distance and braking samples
    # replace the first coasting ones, until the hand strays beyond hold_release_radius.
    # Lock-step, built-in goals, from 1 s after the hold to 6 s: max error 3.0-14.1 mm ->
    # 0.8-1.3 mm, 10/10 reached, median time to goal 1.96 s unchanged.
    hold_position_weight: 1000.0  # 1/m; 0 turns holding off
    hold_radius: 0.01             # m
    hold_release_radius: 0.03     # m
    terminal_pose:
      enabled: true
      position_weight: 100.0  # 1/m, on the last horizon step
      orientation_weight: 15.0
    straight_line:
      enabled: true
      weight: 100.0           # 1/m, hand distance to the start-goal segment
    pose:
      position_weight: 100.0  # 1/m
      orientation_weight: 15.0
    equilibrium:
      weight: 0.3             # eta, 1/rad
    velocity:
      weight: 0.3             # damps null-space drift of the near-greedy update
    # Obstacles (issue 11, docs/obstacles.md): zero cost while no world_file is set. The
    # collision spheres keep this far from the world's forbidden obstacles; the controller's
    # margin is smaller, so it never fights a reference the planner already keeps clear.
    obstacle:
      weight: 1000.0          # 1/m per sphere of intrusion into the margin
      margin: 0.03            # m

hmppi_controller:
  ros__parameters:
    use_sim_time: true
    robot: fixed
    rate: 200.0               # Hz
    num_samples: 500          # K
    horizon: 2                # H
    dt: 0.02                  # s
    temperature: 0.2          # lambda
    # Impedance preset: stiff | medium | compliant (hand-guidable), docs/impedance.md. medium:
    # pd_bandwidth 20 rad/s, max_acceleration 10 rad/s^2, desired_blend 0.2, desired_max_error
    # 0.05 rad. stiff holds pushes 3-5x closer in lock-step but gave 22 cm and a fall over ROS
    # on a 2-core machine where medium gave 6-8 cm, so it is not the default yet. To choose the
    # four yourself, set impedance: '' and list them.
    impedance: medium
    costs: [energy, joint_limits, velocity, obstacle]   # add task_pose: the planner's goal
    obstacle:                 # keeps clear while tracking and after a push (docs/obstacles.md)
      weight: 1000.0          # 1/m per sphere of intrusion into the margin
      margin: 0.02            # m, below the planner's 0.03
    energy:
      path_weight: 200.0      # c_p, distance to the reference polyline
      progress_weight: 1.0    # c_q, phi = arc length to go (small: never outrun the planner)
      velocity_weight: 2.0    # ||qd - qd_ref||^2, damps the return after a push
      path_smoothing: 0.02    # rad, c_p quadratic within this distance of the path
