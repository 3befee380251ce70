"""``hmppi_planner``: the STORM-MPPI planner as a ROS node (the slow level, 10 Hz of sim time).

Each cycle plans from the newest ``joint_states`` (+ ``odom``) and publishes the mean rollout
on ``reference_trajectory``. In ``mode: single_level`` (the report's STORM baseline) it sends
computed torques on ``effort_controller/commands`` (and ``cmd_vel``) itself, one per cycle, held
by the sim for the planner period, and no controller should run: eq. 1 + gravity towards
:func:`~hmppi_ros.core.tracking.held_command` (the plan at the state's time, the plan's mean
acceleration over the hold as feed-forward), gains stable for that hold
(:func:`make_computed_torque` at ``1 / rate``). In ``mode: single_level_1khz`` it publishes the
reference as in the hierarchy, with no controller: the sim tracks it itself at every physics
step (``hmppi_sim`` ``track_reference``).

"Reached" is DESIGN §3's rule: position error < ``goal_tolerance`` and orientation error
< ``goal_orientation_tolerance`` held for 0.25 s of sim time. The error comes from ``ee_pose``
(the simulator's true hand pose, 100 Hz) so the hold is timed finely; without ``ee_pose`` the
planner's own forward kinematics of the joint state is used at the planning rate.

State intake (docs/performance.md P1): ``joint_states``, ``odom`` and ``ee_pose`` are not read
with callbacks but taken on the planner's own tick (:mod:`~hmppi_ros.ros.intake`: readers on a
node no executor spins): each cycle takes the newest ``joint_states`` and ``odom`` (depth 1)
and every ``ee_pose`` held since the last cycle (depth :data:`EE_POSE_DEPTH`, oldest first, so
the reached hold is still timed on each 100 Hz hand pose), and the 1 Hz diagnostics take them
too (so "waiting for joint_states" stays true when ``/clock`` stops). Each taken message goes
through the same checks a callback made. One 1 kHz stream delivered to Python cost ~10 % of a
core; taken on the tick it costs almost nothing.

Bad input never stops the planner: a goal with non-finite values, a zero quaternion or a
foreign frame is rejected with a log line (a non-unit quaternion is normalised, with a note);
a goal outside the workspace (:func:`~hmppi_ros.validation.reach_check`) is accepted but
reported unreachable in ``/diagnostics`` (WARN), and the planner aims at the closest reachable
point instead. ``joint_states``, ``odom``, ``ee_pose`` and ``goal_pose`` older than the last
accepted message (header stamp) are ignored, and so are the first three when stamped more than
:data:`~hmppi_ros.validation.FUTURE_STAMP_S` ahead of the node's clock (a goal stamped so far
ahead, e.g. by a tool on its wall clock, is accepted without moving the order). A joint state
older than :data:`STATE_STALE_S` is not planned from. When the clock jumps back (a restarted
simulator) the warm start, the stamps and the goal timer are reset and planning resumes from the
new state with the same goal; a restarted planner starts from the current state with its
default (parameter) goal.

Force tasks (issue 12, docs/force.md): while a task from ``wipe_task`` runs, plans come from a
second planner built with the ``wipe.costs`` list (``wipe_path`` instead of ``pose``), whose
per-step targets follow the task's phases as ``hmppi_controller/wipe_state`` reports them
(:class:`~hmppi_ros.core.force.WipeSession`, follower); at the end the goal becomes a point
above the path's end.

The down channel (issue 11, DESIGN §7): the pose the planner's pose term aims at (the goal,
or its closest reachable point) goes out on ``hmppi_planner/goal`` (geometry_msgs/PoseStamped,
world frame, transient local, depth 1) whenever it changes: the default goal at start-up, a
``goal_pose``, a goal parameter set, each phase of a wipe task (:func:`wipe_goal`) and its
end, a cancelled task (the goal again), and after a clock jump back (same goal, new stamp).
The controller hands it to its goal-aware cost terms (``task_pose``); a late or restarted
controller gets the newest one from the topic's history.

Obstacles: ``world_file`` (a shipped world name or a path) may be set at run time; the new
world goes to the planner's collision terms (and the wipe planner's), a file that does not
load is refused with the reason and the current world kept.
"""

import copy
import json
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

from . import base_node as bn
from . import msgs
from . import validation
from . import viz
from ..core.config import PlannerConfig
from ..core.description import load_robot
from ..core import force as wipe_force
from ..core.rotations import matrix_to_quat, quat_to_matrix
from ..core.task import task_from_text, TaskFileError
from .intake import Intake
from .ros_params import declare_config, default_sim_time

HOLD_S = 0.25
WORLD_FRAMES = msgs.WORLD_FRAMES
EE_POSE_STALE_S = 0.5
# ee_pose samples the intake holds between two takes (100 Hz for 0.2 s: two late 10 Hz cycles).
EE_POSE_DEPTH = 20
QOS_EE_POSE = QoSProfile(depth=EE_POSE_DEPTH, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
# No plan from a joint state older than this (sim s): its reference would be stale on arrival.
STATE_STALE_S = 0.5
# A rejected goal keeps the diagnostics at WARN for this long (wall s), so a monitor sees it.
REJECTION_SHOWN_S = 5.0
LIVE = ('goal_position', 'goal_orientation', 'goal_tolerance', 'goal_orientation_tolerance',
        'world_file')


class GoalTracker:
    """Decides "reached": inside both tolerances, continuously, for ``hold_s`` of sim time.

    ``reached`` is the current status (a push that moves the hand out clears it);
    ``time_to_goal`` keeps the first success: sim time from the goal's arrival to the start
    of the hold that reached it.

    :param pos_tol: position tolerance, m
    :param ori_tol: orientation tolerance, rad
    :param hold_s: hold time, s
    """

    def __init__(self, pos_tol, ori_tol, hold_s=HOLD_S):
        self.pos_tol, self.ori_tol, self.hold_s = pos_tol, ori_tol, hold_s
        self.t_goal = None
        self.new_goal(None)

    def new_goal(self, t):
        """Start timing a new goal that arrived at sim time ``t`` (None: at the next update).

        :param t: sim time, s, or None
        """
        self.t_goal = t
        self.hold_start = None
        self.reached = False
        self.time_to_goal = None
        self.position_error = float('nan')
        self.orientation_error = float('nan')

    def update(self, t, pos_err, ori_err):
        """Feed one error measurement at sim time ``t``; return ``reached``.

        :param t: sim time, s
        :param pos_err: m
        :param ori_err: rad
        """
        if self.t_goal is None:
            self.t_goal = t
        self.position_error, self.orientation_error = float(pos_err), float(ori_err)
        if pos_err < self.pos_tol and ori_err < self.ori_tol:
            if self.hold_start is None:
                self.hold_start = t
            if t - self.hold_start >= self.hold_s - 1e-9 and not self.reached:
                self.reached = True
                if self.time_to_goal is None:
                    self.time_to_goal = self.hold_start - self.t_goal
        else:
            self.hold_start = None
            self.reached = False
        return self.reached


def wipe_goal(session):
    """Return the goal pose of a started wipe task's phase: ``(position, quaternion)``.

    Hover: above the path start (the goal the lock-step wipe gives its planner); descend and
    settle: the path start with the tool on the table; stroke: the path end on the table. The
    orientation is the task's tool-down rotation throughout. Between these points the stroke's
    per-step targets are the wipe planner's, at its rate; the goal only changes with the phase.

    :param session: :class:`~hmppi_ros.core.force.WipeSession` (started)
    """
    touch_z = session.task.table.height + session.tool_length
    if session.phase == wipe_force.HOVER:
        pos = session.hover
    elif session.phase in (wipe_force.DESCEND, wipe_force.SETTLE):
        pos = np.array([*session.start_xy, touch_z])
    else:
        pos = np.array([*session.end_xy, touch_z])
    return np.asarray(pos, float), matrix_to_quat(session.rotation)


class PlannerNode(bn.OrderedInputs, Node):
    """STORM planner loop on sim time, goal input, reference (or torque) output, diagnostics."""

    def __init__(self):
        super().__init__('hmppi_planner')
        default_sim_time(self)
        viz_on, viz_samples = viz.declare_planner_params(self)
        self.cfg, self.params = declare_config(self, PlannerConfig, live=LIVE,
                                               on_change=self.on_params)
        cfg = self.cfg
        bn.set_torch_threads(cfg.torch_threads)
        from ..core.storm import StormPlanner  # torch work starts here, after valid params
        self.planner = StormPlanner(cfg)
        self.robot = load_robot(cfg.robot)
        self.mobile = self.robot.mobile
        self.joints = list(self.robot.joints)
        self.base_joints = list(self.robot.base_joint_names)
        self.single = cfg.mode == 'single_level'
        self.tracker = GoalTracker(cfg.goal_tolerance, cfg.goal_orientation_tolerance)
        self.goal = (np.asarray(cfg.goal_position, float),
                     self.planner.goal_quaternion.copy())
        self.js = None
        self.odom = None
        self.ee_time = None
        self.last_plan = None
        self.reach = validation.Reach(True, self.goal[0].copy(), 0.0)
        self.rejected_goals = 0
        self.last_rejection = ''
        self.rejection_wall = None
        self.stale_skips = 0
        self.state_stale = False
        self.jumps_back = 0
        self.gates = {'joint_states': validation.StampGate(), 'odom': validation.StampGate(),
                      'ee_pose': validation.StampGate(),
                      # A goal tool stamping with its own wall clock is unordered, not wrong.
                      'goal_pose': validation.StampGate(unstamped_ok=True, foreign_ok=True)}
        self.clock = validation.ClockMonitor()
        self.throttle = validation.LogThrottle(1.0)
        self.jump_handle = bn.on_clock_jump_back(self, self.on_clock_back)
        self.worlds = bn.WorldParameter(self, cfg.world_file, self._use_world)
        # The down channel: the active goal for the controller, kept for late joiners.
        self.pub_goal = self.create_publisher(PoseStamped, bn.PLANNER_GOAL_TOPIC,
                                              bn.QOS_LATCHED)
        self.goals_published = 0
        self.wipe = None
        # The default goal goes through the same checks as any other (reach, quaternion).
        self.set_goal(cfg.goal_position, cfg.goal_orientation, 'parameters', quiet=True)

        if self.single:
            from ..core.computed_torque import make_computed_torque
            from ..sim.dynamics import PyBulletDynamics
            self.torque = make_computed_torque(
                PyBulletDynamics(self.robot, gravity=cfg.gravity), cfg, 1.0 / cfg.rate)
            kp, kd = self.torque.kp, self.torque.kd
            self.pub_cmd = self.create_publisher(Float64MultiArray, 'effort_controller/commands',
                                                 bn.QOS_STREAM)
            self.pub_twist = (self.create_publisher(Twist, 'cmd_vel', bn.QOS_STREAM)
                              if self.mobile else None)
            self.get_logger().info(f'single_level: torques at {cfg.rate:g} Hz, kp '
                                   f'{np.round(kp, 2).tolist()}, kd {np.round(kd, 3).tolist()}')
        else:
            self.pub_ref = self.create_publisher(JointTrajectory, 'reference_trajectory',
                                                 bn.QOS_RELIABLE)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', bn.QOS_RELIABLE)
        self.viz = viz.PlannerViz(self, viz_on, viz_samples)
        # The state streams are taken on the tick (_take_inputs), not dispatched per message.
        self.intake = Intake(self)
        self.in_js = self.intake.reader(JointState, 'joint_states', bn.QOS_SENSOR)
        self.in_odom = (self.intake.reader(Odometry, 'odom', bn.QOS_SENSOR) if self.mobile
                        else None)
        self.in_pose = self.intake.reader(PoseStamped, 'ee_pose', QOS_EE_POSE)
        # Reliable: a goal is sent once and must not be lost (RViz's tool publishes reliable).
        self.create_subscription(PoseStamped, 'goal_pose', self.on_goal, bn.QOS_RELIABLE)
        # Force tasks: a second planner with the wipe cost list, a follower session.
        self.wipe_planner = None
        self.wipe_pending = None
        self.ee_latest = None
        self.create_subscription(String, 'wipe_task', self.on_task, viz.QOS_LATCHED)
        self.create_subscription(String, 'hmppi_controller/wipe_state', self.on_wipe_state,
                                 viz.QOS_LATCHED)
        self.create_timer(1.0 / cfg.rate, self.plan)  # node clock: sim time
        self.create_timer(1.0, self.publish_diagnostics, clock=bn.steady_clock())
        self.win = bn.Window()
        self.skipped = 0
        self.get_logger().info(
            f'{cfg.robot} planner, {cfg.mode}, {cfg.num_samples} samples x {cfg.horizon} steps '
            f'at {cfg.rate:g} Hz (sim time); goal {self.goal[0].tolist()} '
            f'{np.round(self.goal[1], 4).tolist()}; world '
            f'{bn.world_label(cfg.world_file)!r} ({self._obstacle_count()} obstacle(s))')

    # ----------------------------------------------------------------------------------------
    # Inputs.

    def _take_inputs(self):
        """Take the newest ``joint_states`` and ``odom`` and every held ``ee_pose`` (in order)."""
        msg = self.in_js.take()
        if msg is not None:
            self.on_joint_states(msg)
        if self.in_odom is not None:
            msg = self.in_odom.take()
            if msg is not None:
                self.on_odom(msg)
        for msg in self.in_pose.take_all():
            self.on_ee_pose(msg)

    def _drop_inputs(self):
        """Discard what the intake holds (samples from before a clock jump back)."""
        for reader in (self.in_js, self.in_odom, self.in_pose):
            if reader is not None:
                reader.take_all()

    def close(self):
        """Destroy the intake node (called by :func:`~hmppi_ros.ros.base_node.run`)."""
        self.intake.close()

    def on_joint_states(self, msg):
        """Keep the newest joint state (converted only when a cycle uses it)."""
        if self._in_order('joint_states', msg):
            self.js = msg

    def on_odom(self, msg):
        """Keep the newest base odometry."""
        if self._in_order('odom', msg):
            self.odom = msg

    def on_ee_pose(self, msg):
        """Update the goal-reached tracker from the true hand pose."""
        if not self._in_order('ee_pose', msg):
            return
        pos, quat = msgs.pose_arrays(msg)
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
            return
        t = msgs.to_sec(msg.header.stamp)
        self.ee_time = t
        self.ee_latest = (pos, quat)
        self.tracker.update(t, float(np.linalg.norm(pos - self.goal[0])),
                            msgs.quat_angle(quat, self.goal[1]))

    def on_goal(self, msg):
        """Validate and apply a goal from ``goal_pose`` (world frame)."""
        pos, quat = msgs.pose_arrays(msg)
        why = msgs.goal_frame_problem(msg.header.frame_id)
        if why is not None:
            self._reject('goal_pose', why)
            return
        gate = self.gates['goal_pose']
        t = msgs.to_sec(msg.header.stamp)
        now = bn.sim_seconds(self)
        if not gate.check(t, now):
            self._reject('goal_pose', f'stamp {t:.3f} s is older than the last accepted goal '
                         f'({gate.last:.3f} s)')
            return
        if self.set_goal(pos, quat, 'goal_pose'):
            gate.commit(t, now)  # a rejected goal does not move the order on

    def _reject(self, source, why):
        """Log and count a rejected goal; the diagnostics show it for a few seconds.

        :param source: where the goal came from
        :param why: the reason
        """
        self.rejected_goals += 1
        self.last_rejection = f'goal from {source} rejected: {why}'
        self.rejection_wall = time.monotonic()
        self.get_logger().error(self.last_rejection + '; keeping the current goal')

    def on_params(self, names):
        """Apply accepted runtime parameter changes (goal and tolerances)."""
        if {'goal_tolerance', 'goal_orientation_tolerance'} & set(names):
            self.tracker.pos_tol = self.cfg.goal_tolerance
            self.tracker.ori_tol = self.cfg.goal_orientation_tolerance
        if {'goal_position', 'goal_orientation'} & set(names):
            self.set_goal(self.cfg.goal_position, self.cfg.goal_orientation, 'parameters')
        if 'world_file' in names:
            self.worlds.apply(self.cfg.world_file)

    def _use_world(self, world):
        """Hand a new obstacle world (None: none) to the planners' collision terms."""
        for planner in (self.planner, self.wipe_planner):
            if planner is not None:
                planner.set_world(world)

    def _obstacle_count(self):
        """Return the number of obstacles the planner plans around."""
        world = getattr(self.planner, 'world', None)
        return 0 if world is None else len(world)

    def _publish_active_goal(self):
        """Publish the goal in force: the running task's phase target, else the goal's."""
        if self.wipe is not None and self.wipe.started:
            self.publish_goal(*wipe_goal(self.wipe))
        else:
            self.publish_goal()

    def publish_goal(self, position=None, quaternion=None):
        """Publish the active goal on ``hmppi_planner/goal`` (default: the planner's target).

        :param position: ``(3,)`` m, world (None: the goal's reachable target)
        :param quaternion: ``(4,)`` x y z w (None: the goal's)
        """
        pos = self.reach.target if position is None else position
        quat = self.goal[1] if quaternion is None else quaternion
        self.pub_goal.publish(msgs.pose_stamped(msgs.to_stamp(max(bn.sim_seconds(self), 0.0)),
                                                pos, quat))
        self.goals_published += 1

    def set_goal(self, position, quaternion, source, quiet=False):
        """Check a goal, hand it (or its closest reachable point) to the planner.

        Also restarts the reached timer.

        :param position: ``(3,)`` m, world
        :param quaternion: ``(4,)`` x y z w
        :param source: where it came from, for the log
        :param quiet: log only problems (the default goal at start-up)
        :returns: True when accepted
        """
        try:
            pos, quat, note = msgs.check_goal(position, quaternion)
            reach = validation.reach_check(pos, self.robot)
            self.planner.set_goal(reach.target, quat)
        except ValueError as exc:
            self._reject(source, str(exc))
            return False
        if note:
            self.get_logger().warn(f'goal from {source}: {note}')
        self.goal = (pos, quat)
        self.reach = reach
        self.tracker.new_goal(None if quiet else bn.sim_seconds(self))
        if self.wipe is None:   # a running task publishes its own (see _wipe_cycle)
            self.publish_goal()
        if not reach.reachable:
            self.get_logger().warn(
                f'goal from {source} is unreachable: {reach.reason}; going as close as it can, '
                f'to {np.round(reach.target, 4).tolist()} ({reach.shortfall:.3f} m short)')
        if not quiet:
            self.get_logger().info(f'new goal from {source}: position '
                                   f'{np.round(pos, 4).tolist()} m, orientation '
                                   f'{np.round(quat, 4).tolist()}')
        return True

    def on_clock_back(self, seconds):
        """The clock jumped back (a restarted sim): restart planning from the new state.

        :param seconds: size of the jump, s
        """
        self.get_logger().warn(f'sim time jumped back by {seconds:.3f} s (simulator '
                               'restarted?): reset the warm start and the goal timer; same goal')
        self.jumps_back += 1
        for gate in self.gates.values():
            gate.reset()
        self.planner.reset()
        self._drop_inputs()
        self.js = None
        self.odom = None
        self.ee_time = None
        self.tracker.new_goal(None)
        self._publish_active_goal()   # the same goal, stamped on the new clock

    # ----------------------------------------------------------------------------------------
    # Planning.

    def plan(self):
        """One planning cycle on the newest state."""
        self._take_inputs()
        if self.js is None or (self.mobile and self.odom is None):
            self.skipped += 1
            return
        t0 = time.perf_counter()
        now = bn.sim_seconds(self)
        try:
            state = msgs.robot_state(self.js, self.odom if self.mobile else None, self.joints)
            # Only an old state is skipped: one newer than our clock (a starved process reads
            # /clock late) is the freshest there is.
            if now - state.time > STATE_STALE_S:
                if not self.state_stale:
                    self.get_logger().warn(f'joint_states is {now - state.time:.2f} s old: not '
                                           'planning until a fresh one arrives')
                self.state_stale = True
                self.stale_skips += 1
                self.skipped += 1
                return
            if self.state_stale:
                self.get_logger().info('joint_states fresh again: planning')
            self.state_stale = False
            # The plan's time: the reference starts at the state's stamp. /clock comes at
            # clock_rate (100 Hz), so the node clock may trail the 1 kHz state by a few ms.
            t_plan = max(now, state.time)
            planner = self._wipe_cycle(t_plan) if self.wipe is not None else self.planner
            planner.set_state(state)
            plan = planner.optimize()
            if planner is not self.planner and self.mobile:
                plan.reference = self.wipe.base_reference(plan.reference, state.base, t_plan)
        except (ValueError, RuntimeError) as exc:
            self.skipped += 1
            self.get_logger().error(f'planning cycle skipped: {exc}', throttle_duration_sec=1.0)
            return
        if self.single:
            # plan.command is held_command (core/tracking.py): the plan at the state's time and
            # its mean acceleration over the hold, valid when the torque is applied.
            cmd = plan.command
            tau = self.torque.torque(state.q, state.qd, cmd.q_des, cmd.qd_des, cmd.qdd)
            self.pub_cmd.publish(msgs.float64_array(tau))
            if self.mobile:
                self.pub_twist.publish(msgs.twist(cmd.base_twist))
        else:
            self.pub_ref.publish(msgs.reference_to_trajectory(plan.reference, self.joints,
                                                              self.base_joints))
        if self.ee_time is None or state.time - self.ee_time > EE_POSE_STALE_S:
            # No simulator hand pose (a real robot, say): use our own kinematics instead.
            pos_err, ori_err = self._goal_error(state)
            self.tracker.update(state.time, pos_err, ori_err)
        self.last_plan = plan
        self.win.tick(1e3 * (time.perf_counter() - t0))
        self.viz.publish(plan)

    def on_task(self, msg):
        """A task from ``wipe_task``: plan its stroke (an empty message cancels it)."""
        if not msg.data.strip():
            if self.wipe is not None:
                self.wipe = None
                self.publish_goal()   # back to the goal the task interrupted
            return
        try:
            task = task_from_text(msg.data, self.cfg.robot)
            if self.wipe_planner is None:
                from ..core.storm import StormPlanner
                cfg = copy.deepcopy(self.cfg)
                wipe_force.apply_task_settings(cfg, None)
                self.wipe_planner = StormPlanner(cfg)
                self.wipe_term = next(t for t in self.wipe_planner.terms
                                      if getattr(t, 'name', '') == 'wipe_path')
            self.wipe_pending = None
            self.wipe = wipe_force.WipeSession(
                task, self.cfg.wipe, self.cfg.force, tool_length=self.cfg.wipe.tool_length,
                mobile=self.mobile, owner=False)
        except (TaskFileError, ValueError, StopIteration) as exc:
            self.get_logger().error(f'rejected wipe_task: {exc}')
            return
        self.get_logger().info(f'wipe_task {task.name!r}: planning the stroke with '
                               f'{self.wipe_planner.cfg.costs}')

    def on_wipe_state(self, msg):
        """Follow the controller's phase machine; at the end, hold above the path end."""
        try:
            state = json.loads(msg.data)
        except ValueError:
            return
        ses = self.wipe
        if ses is None or state.get('task') != ses.task.name or 't_phase' not in state:
            return
        if not ses.started:
            self.wipe_pending = state   # applied once the session starts (next cycle)
            return
        phase = ses.phase
        ses.apply_state(state)
        if ses.phase != phase and not ses.finished:
            self.publish_goal(*wipe_goal(ses))   # the next phase's target
        if ses.finished:
            end = np.array([*ses.end_xy, ses.hover_z])
            self.wipe = None
            self.set_goal(end, matrix_to_quat(ses.rotation), 'the end of wipe_task')

    def _wipe_cycle(self, now):
        """Set the wipe planner's per-step targets for a plan at ``now``; returns the planner
        to use (the normal one until the controller's first state and the hand pose are
        known)."""
        ses = self.wipe
        if self.ee_latest is None or (not ses.started and self.wipe_pending is None):
            return self.planner    # the task starts with the controller's first state
        pos, quat = self.ee_latest
        rot = quat_to_matrix(quat)
        if not ses.started:
            state = msgs.robot_state(self.js, self.odom if self.mobile else None, self.joints)
            ses.start(now, pos, rot, state.base if self.mobile else None)
            ses.apply_state(self.wipe_pending)     # the owner's start time and pose
            self.wipe_pending = None
            self.wipe_term.set_rotation(ses.rotation)
            self.wipe_planner.reset()
            self.publish_goal(*wipe_goal(ses))     # above the path start, tool down
        tcp = pos + ses.tool_length * rot[:, 2]
        pts, base_pts = ses.targets(now, pos, tcp, self.wipe_term.step_times)
        self.wipe_term.set_targets(pts, base_pts, ses.base_yaw)
        return self.wipe_planner

    def _goal_error(self, state):
        """Return the hand's error to the goal the user asked for (not the reachable target).

        :param state: :class:`~hmppi_ros.core.types.RobotState`
        """
        pos_err, ori_err = self.planner.goal_error(state)
        if not self.reach.reachable:
            import torch
            opts = {'dtype': self.planner.dtype, 'device': self.planner.device}
            q = torch.as_tensor(np.asarray(state.q, float).reshape(1, -1), **opts)
            base = (torch.as_tensor(np.asarray(state.base, float).reshape(1, -1), **opts)
                    if self.mobile else None)
            p = self.planner.kinematics.forward(q, base)[0][0].cpu().numpy().astype(float)
            pos_err = float(np.linalg.norm(p - self.goal[0]))
        return pos_err, ori_err

    # ----------------------------------------------------------------------------------------
    # Diagnostics.

    def publish_diagnostics(self):
        """1 Hz: achieved rate, compute ms (median, max), goal errors, goal_reached."""
        self._take_inputs()
        now = bn.sim_seconds(self)
        wall_now = time.monotonic()
        self.clock.update(now, wall_now)
        wall_rate, sim_rate = self.win.rate(now)
        tr = self.tracker
        values = {
            'rate_hz': sim_rate if sim_rate is not None else wall_rate,
            'rate_wall_hz': wall_rate,
            'target_rate_hz': self.cfg.rate,
            'position_error_m': tr.position_error,
            'orientation_error_rad': tr.orientation_error,
            'goal_reached': tr.reached,
            'time_to_goal_s': -1.0 if tr.time_to_goal is None else tr.time_to_goal,
            'goal_position': self.goal[0],
            'goal_orientation': self.goal[1],
            'goal_reachable': self.reach.reachable,
            'planner_target': self.reach.target,
            'rejected_goals': self.rejected_goals,
            'last_rejected_goal': self.last_rejection or '-',
            'ignored_out_of_order': sum(g.ignored for g in self.gates.values()),
            'ignored_future': sum(g.future for g in self.gates.values()),
            'stale_state_skips': self.stale_skips,
            'clock_jumps_back': self.jumps_back,
            'clock_stalled_s': self.clock.stalled_for(wall_now),
            'mode': self.cfg.mode,
            'skipped_cycles': self.skipped,
            'goals_published': self.goals_published,
            'world_file': bn.world_label(self.cfg.world_file),
            'obstacles': self._obstacle_count(),
        }
        values.update(bn.guard_values(self))
        if self.win.samples:
            a = np.asarray(self.win.samples)
            values['compute_ms_p50'] = float(np.median(a))
            values['compute_ms_max'] = float(a.max())
        if self.last_plan is not None:
            values.update(bn.mppi_values(self.last_plan.info))
            values.update(viz.cost_share_values(self.last_plan.info.get('cost_terms')))
        level, message = 'ok', 'goal reached' if tr.reached else 'moving to the goal'
        if not self.reach.reachable:
            level = 'warn'
            message = (f'goal unreachable ({self.reach.reason}): going as close as it can, '
                       f'{self.reach.shortfall:.3f} m short')
        if self.rejection_wall is not None and wall_now - self.rejection_wall < REJECTION_SHOWN_S:
            level = 'warn'
            message = f'{self.last_rejection}; {message}'
        if self.js is None:
            level, message = 'warn', 'waiting for joint_states'
        elif self.state_stale:
            level, message = 'warn', 'not planning: joint_states stale'
        if self.clock.stalled(wall_now):
            level = 'error'
            message = ('no /clock yet' if now == 0.0 else
                       f'/clock stopped {self.clock.stalled_for(wall_now):.1f} s ago') + \
                ' (is hmppi_sim running?); ' + message
        st = msgs.diagnostic_status('hmppi_planner: planning', values, level, message)
        self.pub_diag.publish(msgs.diagnostic_array(self.get_clock().now().to_msg(), [st]))
        self.win.reset(now)
        self.skipped = 0


def main(args=None):
    """Run the ``hmppi_planner`` node."""
    return bn.run(PlannerNode, args=args)


if __name__ == '__main__':
    raise SystemExit(main())
