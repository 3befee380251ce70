"""``hmppi_sim``: the PyBullet world as a ROS node, stepped at 1 kHz in real time.

The node owns the clock: it publishes ``/clock`` every ``round(physics_rate / clock_rate)``
physics steps (``clock_rate`` default 100 Hz; every step when it is at least ``physics_rate``),
and the planner and controller run on that sim time. ``joint_states`` still goes out every
step, stamped with the step's time, so a node's clock may trail the newest state by up to one
clock period: stamps, not the node clock, time the state. At 1 kHz every ``use_sim_time``
node paid rclpy's ``/clock`` callback 1000 times a second (~10 % of a core, docs/performance.md
S1); a 10 Hz planner timer needs far fewer ticks.

Stepping is paced to the wall clock with a fixed ``dt``; after a late wake-up it catches up with
a short burst of steps (never a longer ``dt``, which would change the physics), and past
:data:`MAX_LAG_S` it drops the backlog so sim time slips behind instead of bursting for ever
(the real-time factor in ``/diagnostics`` shows it).

Commands follow the ros2_control effort convention: the latest torque vector is held (zero-order
hold) every step until a newer one arrives; after ``command_timeout`` of sim time without one the
arm holds itself (gravity compensation plus ``hold_damping``) and the base stops. The switch is
logged once each way and shown in ``/diagnostics`` (level WARN while holding). The timeout that
applies is ``max(command_timeout, 1.5 x the median of the last command intervals)`` (capped at
:data:`MAX_AUTO_TIMEOUT_S`), so it follows the mode by itself: 200 Hz controller commands keep
``command_timeout``, 10 Hz single-level planner torques get 0.15 s (the very first planner
period, before an interval is known, still uses ``command_timeout``). Malformed commands
(wrong length, non-finite) are dropped; torques beyond the robot's limits are clipped; both are
counted in ``/diagnostics``.

With ``track_reference`` (mode ``single_level_1khz``, STORM as on a real Franka) the node takes
no torque commands: it tracks the newest ``reference_trajectory`` itself with eq. 1 + gravity at
every physics step (:class:`~hmppi_ros.core.tracking.TrajectoryTracker` on the world's own
dynamics model, acceleration-space gains of ``track_bandwidth`` for the 1 ms refresh, as the
lock-step runner does). It tracks along the whole newest plan, as the arm's own controller
would, and holds the arm once that plan has ended for longer than the timeout.

Every robot fact (joint names on ``joint_states``, torque limits, the default pushed link: the
end effector) comes from the robot description that ``robot`` names.

Force tasks (issue 12, docs/force.md): a task on ``wipe_task`` (std_msgs/String, YAML, transient
local; ``hmppi task FILE``) puts its table into the world (replacing an earlier one; an empty
string removes it), and while a table is present the wrist sensor is published on ``ft_sensor``
(geometry_msgs/WrenchStamped, frame the description's ``ft_link``, every ``ft_sensor_every``
physics steps: the load on the sensor, as a real wrist sensor reports it).

Obstacles (issue 11, DESIGN §7): ``world_file`` (a shipped world name or a path;
``scripts/run.sh --world``) puts its boxes and spheres into the world as static bodies, and
every physics step counts contacts with the forbidden ones. ``/diagnostics`` reports
``collisions`` (physics steps with a forbidden robot-world contact, since the world was set or
the last ``~/reset``), ``min_clearance_m`` (smallest robot-obstacle distance seen, negative in
penetration; ``inf`` when nothing came within the search radius or there are no obstacles),
``obstacles`` and ``world_file``; a report with new collision steps is a WARN. ``world_file``
may be set at run time: the obstacles are rebuilt (:meth:`~hmppi_ros.sim.world.World.
set_obstacles`, the collision statistics restart); a file that does not load is refused with
the reason and the current obstacles kept.
"""

from collections import deque
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from . import base_node as bn
from . import msgs
from . import validation
from . import viz
from ..core.computed_torque import make_computed_torque
from ..core.config import PlannerConfig, SimConfig
from ..core.description import load_robot
from ..core.task import task_from_text, TaskFileError
from ..core.tracking import first_twist, TrajectoryTracker
from .ros_params import declare_config

# Catch-up policy after a late tick: at most this many steps back to back before serving
# callbacks again, and at most this much backlog before it is dropped.
MAX_BURST = 10
MAX_LAG_S = 0.05
SCHED_PRIORITY = 50
# Braking of the hold (ours): on top of hold_damping, every joint decelerates as
# qdd = -rate * qd through the mass matrix. A plain joint damping that stops the shoulder in
# 0.1 s would be unstable on the wrist at 1 kHz (M_77 ~ 0.004 kg*m^2, DESIGN §6); scaled by M
# every joint stops with the same 0.1 s time constant (rate * dt = 0.01, far from unstable).
# Without it an arm moving at 0.26 m/s coasted 21 cm after its controller died.
HOLD_BRAKE_RATE = 10.0  # 1/s
# Command timeout that follows the command rate: at least this many median command intervals
# (last COMMAND_WINDOW intervals), never more than MAX_AUTO_TIMEOUT_S.
INTERVAL_FACTOR = 1.5
COMMAND_WINDOW = 5
MAX_AUTO_TIMEOUT_S = 1.0

LIVE = ('command_timeout', 'hold_damping', 'max_push_force', 'max_push_duration',
        'push.link', 'push.force', 'push.torque', 'push.duration', 'world_file')


def hold_torque(world, damping, brake_rate=HOLD_BRAKE_RATE):
    """Return the holding torque ``C qd + g - M (brake_rate qd) - damping qd`` of a world.

    Gravity compensation plus joint damping, part of it scaled by the mass matrix (see
    :data:`HOLD_BRAKE_RATE`); the plain damping is capped per joint by
    :meth:`~hmppi_ros.sim.world.World.stable_damping` (2 N*m*s/rad at 1 kHz spins the iiwa's
    light flange up). One inverse-dynamics call (``M qdd + C qd + g`` with
    ``qdd = -brake_rate qd``), about 2 us; :meth:`World.step` clips it to the torque limits.

    :param world: :class:`~hmppi_ros.sim.world.World`
    :param damping: plain joint damping, N*m*s/rad
    :param brake_rate: 1/s
    """
    q, qd = world.joint_state()
    return (world.dynamics_model().inverse_dynamics(q, qd, -brake_rate * qd)
            - world.stable_damping(damping, q) * qd)


def clock_every(physics_rate, clock_rate):
    """Return how many physics steps apart ``/clock`` goes out: ``round(physics / clock)``, >= 1.

    :param physics_rate: Hz
    :param clock_rate: Hz (above ``physics_rate``: every step)
    """
    return max(1, int(round(float(physics_rate) / float(clock_rate))))


class SimNode(Node):
    """PyBullet world, real-time stepping, state publishers, command subscribers, services."""

    def __init__(self):
        super().__init__('hmppi_sim')
        self.cfg, self.params = declare_config(self, SimConfig, live=LIVE,
                                               on_change=self.on_params)
        self.robot = load_robot(self.cfg.robot)
        from ..sim.world import World  # pybullet loads here, after the parameters are valid
        self.world = World(self.cfg)
        self.mobile = self.robot.mobile
        self.joints = list(self.robot.joints)
        self.dt = 1.0 / self.cfg.physics_rate
        self.pose_every = max(1, int(round(self.cfg.physics_rate / self.cfg.ee_pose_rate)))
        self.clock_every = clock_every(self.cfg.physics_rate, self.cfg.clock_rate)
        # /clock stays monotonic across ~/reset: the world restarts at 0, the clock does not,
        # so sim-time timers and stamps in the other nodes never see time jump back.
        self.t_offset = 0.0
        self.steps = 0
        self.tau = None
        self.tau_time = -1.0
        self.twist = np.zeros(3)
        self.twist_time = -1.0
        self.cmd_intervals = deque(maxlen=COMMAND_WINDOW)
        self.tracker = None
        self.ref_end = None         # published sim time the tracked reference ends
        self.holding = True
        self.hold_events = 0
        self.hold_start = 0.0       # published sim time the current/last hold began
        self.last_cmd_sim = None    # published sim time of the last accepted command
        self.pushes = 0
        self.rejected_wrenches = 0
        self.dropped_cmds = 0
        self.clipped_cmds = 0
        self.clip_steps_before = 0  # world.clip_count restarts at ~/reset; this keeps the sum
        self.clip_steps_logged = 0
        self.tau_max = np.asarray(self.robot.tau_max, dtype=float)
        self.throttle = validation.LogThrottle(1.0)
        self.state = self.world.state()
        self.worlds = bn.WorldParameter(self, self.cfg.world_file, self.world.set_obstacles)
        self.collisions_logged = 0

        self.pub_clock = self.create_publisher(Clock, '/clock', bn.QOS_STREAM)
        self.pub_js = self.create_publisher(JointState, 'joint_states', bn.QOS_STREAM)
        self.pub_pose = self.create_publisher(PoseStamped, 'ee_pose', bn.QOS_STREAM)
        self.pub_odom = (self.create_publisher(Odometry, 'odom', bn.QOS_STREAM)
                         if self.mobile else None)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', bn.QOS_RELIABLE)
        if self.cfg.track_reference:
            gains = PlannerConfig(robot=self.cfg.robot, pd_space='acceleration',
                                  pd_bandwidth=self.cfg.track_bandwidth)
            self.tracker = TrajectoryTracker(make_computed_torque(self.world.dynamics_model(),
                                                                  gains, self.dt))
            self.create_subscription(JointTrajectory, 'reference_trajectory', self.on_reference,
                                     bn.QOS_STREAM)
            self.get_logger().info(
                'track_reference: eq. 1 + gravity along reference_trajectory every step, kp '
                f'{np.round(self.tracker.law.kp, 1).tolist()}, kd '
                f'{np.round(self.tracker.law.kd, 1).tolist()} (no torque commands)')
        else:
            self.create_subscription(Float64MultiArray, 'effort_controller/commands',
                                     self.on_command, bn.QOS_SENSOR)
        if self.mobile and not self.cfg.track_reference:
            self.create_subscription(Twist, 'cmd_vel', self.on_twist, bn.QOS_SENSOR)
        self.create_subscription(WrenchStamped, '~/apply_wrench', self.on_wrench,
                                 bn.QOS_RELIABLE)
        self.create_service(Trigger, '~/push', self.on_push)
        # Force tasks: the table comes with the task; ft_sensor while a table is present.
        self.pub_ft = self.create_publisher(WrenchStamped, 'ft_sensor', bn.QOS_STREAM)
        self.msg_ft = WrenchStamped()
        self.msg_ft.header.frame_id = self.robot.ft_link
        self.ft_every = int(self.cfg.ft_sensor_every)
        self.create_subscription(String, 'wipe_task', self.on_task, viz.QOS_LATCHED)
        self.create_service(Trigger, '~/reset', self.on_reset)
        self.create_timer(1.0, self.publish_diagnostics, clock=bn.steady_clock())
        self.viz = viz.SimViz(self, viz.world_urdf_text(self.world, self.cfg))

        # Messages reused every step: the 1 kHz loop is the hot path of this process.
        self.msg_clock = Clock()
        self.msg_js = JointState()
        self.msg_pose = PoseStamped()
        self.msg_odom = Odometry()

        self.win_steps = bn.Window()
        self.win_cmds = bn.Window(capacity=0)
        self.win_sim0 = self.sim_time()
        self.late_ticks = 0
        self.dropped_ticks = 0
        self.fifo = False
        if self.cfg.sched_fifo and self.cfg.real_time:
            self.fifo, why = bn.try_sched_fifo(SCHED_PRIORITY)
            (self.get_logger().info if self.fifo else self.get_logger().warn)(why)
        else:
            self.get_logger().info('SCHED_FIFO not requested (sched_fifo false or not real '
                                   'time); running at normal priority')
        self.get_logger().info(
            f'{self.cfg.robot} world ({self.robot.description}) at {self.cfg.physics_rate:g} Hz, '
            f'{"real time" if self.cfg.real_time else "as fast as possible"}, '
            f'ee_pose every {self.pose_every} steps, /clock every {self.clock_every} '
            f'({self.cfg.physics_rate / self.clock_every:g} Hz); world_file '
            f'{bn.world_label(self.cfg.world_file)!r}: {self.obstacle_count()} obstacle(s)')
        self.get_logger().info('holding the arm (gravity compensation, damping, braking) '
                               'until the first torque command')
        self.publish_state()

    def on_params(self, names):
        """Apply accepted runtime parameter changes (``world_file``: rebuild the obstacles)."""
        if 'world_file' in names:
            self.worlds.apply(self.cfg.world_file)
            self.collisions_logged = 0

    def obstacle_count(self):
        """Return the number of world-file obstacles in the world."""
        obstacles = self.world.obstacles    # sim.obstacles.Obstacles, None without any
        return 0 if obstacles is None else len(obstacles.world)

    # ----------------------------------------------------------------------------------------
    # Physics.

    def sim_time(self):
        """Return the published sim time, s (monotonic across resets)."""
        return self.t_offset + self.world.time

    def step_once(self):
        """Apply the held command (or hold), step the world once, publish the state."""
        t = self.world.time
        timeout = self.command_timeout()
        if self.tracker is not None:
            # Robot-side tracking runs on along the whole plan (as on a real arm): hold only
            # once the newest reference has ended for longer than the timeout.
            fresh = self.ref_end is not None and self.sim_time() <= self.ref_end + timeout
        else:
            fresh = self.tau is not None and t - self.tau_time <= timeout
        if fresh:
            tau = self.tau
            if self.tracker is not None:
                q, qd = self.world.joint_state()
                tau = self.tracker.torque(self.sim_time(), q, qd)
            if self.holding:
                self._hold_changed(False)
        else:
            # No fresh command: gravity compensation plus damping keeps the arm where it is.
            tau = self.hold_torque()
            if not self.holding:
                self._hold_changed(True)
        twist = None
        if self.mobile:
            fresh = t - self.twist_time <= timeout
            twist = self.twist if fresh else np.zeros(3)
        self.world.step(tau, twist)
        self.state = self.world.state()
        self.steps += 1
        self.publish_state()

    def command_timeout(self):
        """Return the timeout in force, s: ``command_timeout`` or 1.5 command intervals."""
        if not self.cmd_intervals:
            return self.cfg.command_timeout
        auto = INTERVAL_FACTOR * float(np.median(self.cmd_intervals))
        return max(self.cfg.command_timeout, min(auto, MAX_AUTO_TIMEOUT_S))

    def _command_arrived(self):
        """Note the arrival time of an accepted command (or reference), world time."""
        t = self.world.time
        if self.tau_time >= 0.0 and t > self.tau_time:
            self.cmd_intervals.append(t - self.tau_time)
        self.tau_time = t
        self.last_cmd_sim = self.sim_time()
        self.win_cmds.tick()

    def on_reference(self, msg):
        """Track a new reference (``track_reference``); malformed ones are dropped."""
        try:
            ref = msgs.trajectory_to_reference(msg, self.joints,
                                               list(self.robot.base_joint_names))
        except ValueError as exc:
            self.dropped_cmds += 1
            self._warn_throttled(f'dropped reference_trajectory: {exc}')
            return
        self.tracker.set_reference(ref)
        self.ref_end = float(ref.times[-1])
        self.tau = np.zeros(self.robot.n_joints)   # marks "a command is in force"
        self._command_arrived()
        if self.mobile:
            self.twist = first_twist(ref)
            self.twist_time = self.world.time

    def hold_torque(self):
        """Return the torque that holds the arm now (see :func:`hold_torque`)."""
        return hold_torque(self.world, self.cfg.hold_damping)

    def _hold_changed(self, holding):
        """Log the watchdog's switch once each way (called on the transition step only).

        :param holding: True when the hold engages
        """
        self.holding = holding
        now = self.sim_time()
        if holding:
            self.hold_events += 1
            self.hold_start = now
            self.get_logger().warn(
                f'no valid torque command for {1e3 * self.command_timeout():.0f} ms (last at '
                f't = {self.last_cmd_sim:.3f} s): holding the arm (gravity compensation, '
                f'damping {self.cfg.hold_damping:g} N*m*s/rad, braking at {HOLD_BRAKE_RATE:g}/s)'
                + (', base stopped' if self.mobile else ''))
        else:
            self.get_logger().info(f'torque commands resumed after {now - self.hold_start:.3f} '
                                   's of holding')

    def publish_state(self, clock=False):
        """Publish joint_states (every step), /clock, ee_pose and odom (every N steps).

        :param clock: publish ``/clock`` even off its step (start-up and ``~/reset``)
        """
        stamp = msgs.to_stamp(self.sim_time())
        if clock or self.steps % self.clock_every == 0:
            self.msg_clock.clock = stamp
            self.pub_clock.publish(self.msg_clock)
        st = self.state
        msgs.joint_state(stamp, st.q, st.qd, self.world.applied_torque, self.joints,
                         msg=self.msg_js)
        self.pub_js.publish(self.msg_js)
        if self.steps % self.pose_every == 0:
            pos, quat = self.world.ee_pose()
            self.pub_pose.publish(msgs.pose_stamped(stamp, pos, quat, msg=self.msg_pose))
            if self.mobile:
                self.pub_odom.publish(msgs.odometry(stamp, st.base, st.base_vel,
                                                    msg=self.msg_odom))
        if self.world.has_table and self.steps % self.ft_every == 0:
            force, torque = self.world.wrench()
            m = self.msg_ft
            m.header.stamp = stamp
            f, tq = m.wrench.force, m.wrench.torque
            f.x, f.y, f.z = float(force[0]), float(force[1]), float(force[2])
            tq.x, tq.y, tq.z = float(torque[0]), float(torque[1]), float(torque[2])
            self.pub_ft.publish(m)
        self.viz.step(self.steps, stamp)

    def spin(self, executor):
        """Pace the physics to the wall clock while serving callbacks between steps.

        :param executor: the executor holding this node
        """
        ctx = self.context
        if not self.cfg.real_time:
            while bn.ok(ctx):
                t0 = time.perf_counter()
                self.step_once()
                self.win_steps.tick(1e3 * (time.perf_counter() - t0))
                executor.spin_once(timeout_sec=0.0)
            return
        next_t = time.monotonic()
        period = self.dt / float(self.cfg.real_time_pace)   # wall s per physics step
        while bn.ok(ctx):
            now = time.monotonic()
            if now < next_t:
                executor.spin_once(timeout_sec=next_t - now)
                continue
            if now - next_t > period:
                self.late_ticks += 1
            n = 0
            while now >= next_t and n < MAX_BURST:
                t0 = time.perf_counter()
                self.step_once()
                self.win_steps.tick(1e3 * (time.perf_counter() - t0))
                next_t += period
                n += 1
            backlog = time.monotonic() - next_t
            if backlog > MAX_LAG_S:
                skipped = int(backlog / period)
                self.dropped_ticks += skipped
                next_t += skipped * period
            # One callback between bursts keeps commands fresh without starving the physics.
            executor.spin_once(timeout_sec=0.0)

    # ----------------------------------------------------------------------------------------
    # Inputs.

    def on_command(self, msg):
        """Store a torque command (zero-order hold); drop malformed ones with a warning."""
        try:
            tau = msgs.effort_command(msg, self.robot.n_joints)
        except ValueError as exc:
            self.dropped_cmds += 1
            self._warn_throttled(f'dropped effort_controller/commands: {exc}')
            return
        if np.any(np.abs(tau) > self.tau_max):
            # world.step clips every step; counted once per command here, for diagnostics.
            self.clipped_cmds += 1
            over = np.nonzero(np.abs(tau) > self.tau_max)[0] + 1
            self._warn_throttled(f'torque command beyond the torque limits on joint(s) '
                                 f'{over.tolist()}: clipped to +-{self.tau_max[over - 1]} N*m')
        self.tau = tau
        self._command_arrived()

    def _warn_throttled(self, text):
        """Log ``text`` at most once a second per kind of fault (:func:`reason_key`).

        :param text: the warning
        """
        key = validation.reason_key(text)
        if self.throttle.ready(key, time.monotonic()):
            more = self.throttle.take_suppressed(key)
            self.get_logger().warn(text + (f' ({more} more since the last note)' if more else ''))

    def on_twist(self, msg):
        """Store a base twist command (base frame); drop non-finite ones."""
        v = msgs.twist_array(msg)
        if not np.all(np.isfinite(v)):
            self.dropped_cmds += 1
            self._warn_throttled('dropped non-finite cmd_vel')
            return
        self.twist = v
        self.twist_time = self.world.time

    def _check_wrench(self, force, torque):
        """Return why a wrench is not acceptable, or None (:func:`validation.wrench_problem`)."""
        return validation.wrench_problem(force, torque, self.cfg.max_push_force)

    def push_link(self, link=''):
        """Return the link a push acts on: ``link``, else ``push.link``, else the end effector.

        :param link: the link asked for ('' when none)
        """
        return link or self.cfg.push.link or self.robot.ee_link

    def on_wrench(self, msg):
        """Hold a persistent wrench on ``header.frame_id`` (default push.link) until zeroed."""
        link, force, torque = msgs.wrench_arrays(msg)
        link = self.push_link(link)
        why = self._check_wrench(force, torque)
        if why is None:
            try:
                self.world.set_wrench(link, force, torque)
            except (ValueError, KeyError) as exc:
                why = str(exc)
        if why is not None:
            self.rejected_wrenches += 1
            self._warn_throttled(f'rejected ~/apply_wrench on {link}: {why}')
            return
        what = 'cleared' if not (np.any(force) or np.any(torque)) else 'holding'
        self.get_logger().info(f'~/apply_wrench {what} on {link}: force {force.tolist()} N, '
                               f'torque {torque.tolist()} N*m')

    def on_task(self, msg):
        """Put a task's table into the world (``wipe_task``); an empty message removes it."""
        if not msg.data.strip():
            self.world.remove_task_tables()
            self.get_logger().info('wipe_task cleared: table removed, ft_sensor stopped')
            return
        try:
            task = task_from_text(msg.data, self.cfg.robot)
        except TaskFileError as exc:
            self.get_logger().error(f'rejected wipe_task: {exc}')
            return
        self.world.remove_task_tables()
        self.world.add_task_table(task.table)
        self.get_logger().info(
            f'wipe_task {task.name!r}: table at {list(task.table.position)}, size '
            f'{list(task.table.size)}, top at {task.table.height} m; ft_sensor on '
            f'{self.robot.ft_link} every {self.ft_every} step(s)')

    def on_push(self, request, response):
        """Apply the ``push.*`` wrench for ``push.duration`` (Gazebo ApplyLinkWrench)."""
        p = self.cfg.push
        link = self.push_link()
        why = self._check_wrench(p.force, p.torque)
        if why is None and p.duration < 0.0:
            why = (f'a continuous push (duration {p.duration} s) exceeds max_push_duration = '
                   f'{self.cfg.max_push_duration} s; publish ~/apply_wrench for a persistent '
                   'wrench')
        elif why is None and p.duration > self.cfg.max_push_duration:
            why = (f'duration {p.duration} s exceeds max_push_duration = '
                   f'{self.cfg.max_push_duration} s')
        if why is not None:
            response.success, response.message = False, f'push rejected: {why}'
            self.get_logger().warn(response.message)
            return response
        if p.duration == 0.0:
            response.success, response.message = True, 'duration 0: nothing applied'
            return response
        try:
            self.world.push(link, np.asarray(p.force, float), np.asarray(p.torque, float),
                            float(p.duration))
        except (ValueError, KeyError) as exc:
            response.success, response.message = False, f'push rejected: {exc}'
            self.get_logger().warn(response.message)
            return response
        self.pushes += 1
        response.success = True
        response.message = (f'pushing {link} with force {list(p.force)} N, torque '
                            f'{list(p.torque)} N*m for {p.duration} s from t = '
                            f'{self.sim_time():.3f} s')
        self.get_logger().info(response.message)
        return response

    def on_reset(self, request, response):
        """Restore the initial state; the published clock keeps running forward."""
        self.t_offset += self.world.time
        self.clip_steps_before += self.world.clip_count
        self.world.reset()
        self.tau = None
        self.twist = np.zeros(3)
        self.tau_time = self.twist_time = -1.0
        self.cmd_intervals.clear()
        if self.tracker is not None:
            self.tracker.set_reference(None)
            self.ref_end = None
        self.state = self.world.state()
        self.publish_state(clock=True)
        response.success = True
        response.message = f'reset to the initial state at t = {self.sim_time():.3f} s'
        self.get_logger().info(response.message)
        return response

    # ----------------------------------------------------------------------------------------
    # Diagnostics.

    def publish_diagnostics(self):
        """1 Hz: real-time factor, achieved step rate, compute time, command health."""
        wall_rate, _ = self.win_steps.rate()
        wall_dt = max(time.monotonic() - self.win_steps.t0_wall, 1e-9)
        sim_now = self.sim_time()
        rtf = (sim_now - self.win_sim0) / wall_dt
        cmd_rate, _ = self.win_cmds.rate()
        clip_steps = self.clip_steps_before + self.world.clip_count
        contact = self.world.collision_summary()
        clearance = contact['min_clearance_m']
        values = {
            'real_time_factor': rtf,
            'step_rate_hz': wall_rate,
            'target_rate_hz': self.cfg.physics_rate,
            'sim_time_s': sim_now,
            'command_rate_hz': cmd_rate,
            'holding': self.holding,
            'hold_events': self.hold_events,
            'last_hold_start_s': self.hold_start if self.hold_events else -1.0,
            'last_command_s': -1.0 if self.last_cmd_sim is None else self.last_cmd_sim,
            'command_timeout_s': self.command_timeout(),
            'tracking_reference': self.tracker is not None,
            'dropped_commands': self.dropped_cmds,
            'clipped_commands': self.clipped_cmds,
            'clipped_steps': clip_steps,
            'late_ticks': self.late_ticks,
            'dropped_ticks': self.dropped_ticks,
            'pushes': self.pushes,
            'rejected_wrenches': self.rejected_wrenches,
            'sched_fifo': self.fifo,
            'world_file': bn.world_label(self.cfg.world_file),
            'obstacles': self.obstacle_count(),
            'collisions': int(contact['collisions']),
            'min_clearance_m': float('inf') if clearance is None else float(clearance),
        }
        values.update(self.win_steps.stats('step_compute_ms'))
        if self.mobile:
            values['clipped_twists'] = self.world.twist_clip_count
        level, message = 'ok', f'RTF {rtf:.3f}, {wall_rate:.0f} Hz'
        if self.cfg.real_time and rtf < 0.9 * self.cfg.real_time_pace:
            level = 'warn'
            message += ' (behind real time)'
        if self.holding:
            level = validation.level_max(level, 'warn')
            if self.last_cmd_sim is None:
                message += '; holding the arm: no torque command yet'
            else:
                message += (f'; holding the arm: no torque command for '
                            f'{sim_now - self.last_cmd_sim:.2f} s')
        if contact['collisions'] != self.collisions_logged:
            if contact['collisions'] > self.collisions_logged:
                level = validation.level_max(level, 'warn')
                message += (f'; {contact["collisions"] - self.collisions_logged} physics steps '
                            'in collision with the world')
            self.collisions_logged = contact['collisions']
        if clip_steps > self.clip_steps_logged:
            message += f'; {clip_steps - self.clip_steps_logged} steps with clipped torques'
            self.clip_steps_logged = clip_steps
        st = msgs.diagnostic_status('hmppi_sim: physics', values, level, message,
                                    hardware_id='pybullet')
        self.pub_diag.publish(msgs.diagnostic_array(msgs.to_stamp(sim_now), [st]))
        self.win_steps.reset()
        self.win_cmds.reset()
        self.win_sim0 = sim_now
        self.late_ticks = 0
        self.dropped_ticks = 0

    def close(self):
        """Disconnect PyBullet."""
        close = getattr(self.world, 'close', None)
        if close is not None:
            close()


def main(args=None):
    """Run the ``hmppi_sim`` node."""
    return bn.run(SimNode, args=args, spin=lambda node, ex: node.spin(ex))


if __name__ == '__main__':
    raise SystemExit(main())
