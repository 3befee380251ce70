"""``hmppi_controller``: Energy-MPPI tracking plus computed torque, the fast level (200 Hz).

A cycle runs on the ``joint_states`` that falls due: the first state whose stamp is at least
one control period (``1 / rate`` of sim time, less a tenth of a period of slack) after the last
stepped one, so at 500 Hz on the 1 kHz simulator every second state, at 200 Hz every fifth
(issue 14, docs/performance.md C1). The cycle takes that state (+ the newest ``odom``) and the
newest ``reference_trajectory``, runs one :class:`~hmppi_ros.core.energy.EnergyController`
step, turns its command into torques with eq. 1 + gravity
(:class:`~hmppi_ros.core.computed_torque.ComputedTorque` on the simulator's PyBullet model) and
publishes them on ``effort_controller/commands`` (and the base twist on ``cmd_vel``). Stepping
on the state instead of on a sim-time timer puts the cycle on the same sim-time grid as the
lock-step runner, starts the state->torque latency at the state's arrival rather than at a
timer phase up to a physics step later, never steps twice on one state, and needs no 1 kHz
``/clock``: the cycle's time is the state's stamp. A starved controller (depth 1: the newest
state replaces an unread one) steps on the next state it gets and then returns to the grid.

The PD law and gains come from :func:`make_computed_torque`, stable for a zero-order hold of
one control period (DESIGN §6: STORM's torque-space gains diverge at 200 Hz on the wrist). When the
reference is older than ``reference_timeout`` the controller holds: it tracks a one-knot
reference at the last reference's end (or at the current pose if none came yet) and stops the
base. When ``joint_states`` is older than ``state_timeout`` (against the node's sim clock: a
state delivered late, or none for that long, shown by the 1 Hz diagnostics) it stops
publishing, and the simulator holds the arm itself after its ``command_timeout``. Both states
show in ``/diagnostics`` (level WARN with the reason; ERROR when ``/clock`` has stopped).

Messages older than the last accepted one (header stamp) are ignored: ``joint_states``,
``odom`` and ``reference_trajectory``. When the clock jumps back (a restarted simulator) the
controller forgets its reference, stamps and warm start and holds the current pose until the
planner's next reference; a restarted controller does the same until its first reference.

Force tasks (issue 12, docs/force.md): a task on ``wipe_task`` (std_msgs/String, YAML,
transient local) starts a :class:`~hmppi_ros.core.force.WipeController` on the next cycle: eq. 1
becomes the hybrid force law (``force`` gains) fed by ``ft_sensor`` and ``ee_pose``, the
controller's ``desired_blend`` is ``wipe.desired_blend``, and on the mobile base the base twist
follows the task's schedule. The task's phase machine lives here; its state, and at the end the
scores on the wrist sensor, go out on ``~/wipe_state`` (std_msgs/String, JSON, transient
local), which the planner follows and ``hmppi task --wait`` reads. An empty ``wipe_task``
cancels the task.

The goal (issue 11, DESIGN §7): the planner's active goal arrives on ``hmppi_planner/goal``
(geometry_msgs/PoseStamped, world frame, transient local, so a late or restarted controller
gets the newest) and goes to the goal-aware cost terms (``task_pose``) through
:meth:`~hmppi_ros.core.energy.EnergyController.set_goal`, checked as the planner checks
``goal_pose`` (world frame, finite, non-zero quaternion; a bad one is rejected and counted, the
current goal kept; an older stamp is ignored). Until the first goal arrives, goal-aware terms
hold the hand pose of the first control cycle (the terms' own default is the world origin).
``/diagnostics`` shows ``goal_received``, ``goal_position`` and ``goal_orientation``.

Obstacles: ``world_file`` (set the same as the planner's; ``scripts/run.sh --world``) may be
changed at run time; a file that does not load is refused with the reason, the world kept.
"""

import json
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

from . import base_node as bn
from . import msgs
from . import validation
from . import viz
from ..core.config import ControllerConfig
from ..core.costs import CostTerm
from ..core.description import load_robot
from ..core.force import HybridForceLaw, WipeController
from ..core.rotations import matrix_to_quat, quat_to_matrix
from ..core.task import task_from_text, TaskFileError
from ..core.types import Reference
from .ros_params import declare_config, default_sim_time

LIVE = ('reference_timeout', 'state_timeout', 'world_file')
DUE_SLACK = 0.1   # a state is due this fraction of a period early (stamp rounding, jitter)
GOAL_NONE = 'none'
GOAL_HOLD = 'the hand pose at start (no goal from the planner yet)'
GOAL_PLANNER = 'hmppi_planner/goal'


def goal_aware(terms):
    """Return the names of the cost terms that use the goal (they override ``set_goal``).

    :param terms: the controller's :class:`~hmppi_ros.core.costs.CostTerm` list
    """
    return [t.name for t in terms if type(t).set_goal is not CostTerm.set_goal]


def hold_reference(t, q, base=None):
    """Return a one-knot reference that holds ``q`` (and the base pose) from time ``t``.

    :param t: sim time, s
    :param q: ``(n,)`` arm joint positions, rad
    :param base: ``(3,)`` base pose x, y, yaw, or None on a fixed base
    """
    q = np.asarray(q, float)[None]
    z = np.zeros_like(q)
    b = None if base is None else np.asarray(base, float)[None]
    return Reference(times=np.array([t]), q=q, qd=z, qdd=z, base=b,
                     base_vel=None if b is None else np.zeros_like(b))


class ControllerNode(bn.OrderedInputs, Node):
    """Energy-MPPI + computed torque on a sim-time timer."""

    def __init__(self):
        super().__init__('hmppi_controller')
        default_sim_time(self)
        self.cfg, self.params = declare_config(self, ControllerConfig, live=LIVE,
                                               on_change=self.on_params)
        cfg = self.cfg
        bn.set_torch_threads(cfg.torch_threads)
        from ..core.computed_torque import make_computed_torque
        from ..core.energy import EnergyController
        from ..sim.dynamics import PyBulletDynamics
        self.ctrl = EnergyController(cfg)
        self.robot = load_robot(cfg.robot)
        self.mobile = self.robot.mobile
        self.joints = list(self.robot.joints)
        self.base_joints = list(self.robot.base_joint_names)
        self.period = 1.0 / cfg.rate
        # The PyBullet model is the simulator's own, with the configured gravity.
        self.torque = make_computed_torque(PyBulletDynamics(self.robot, gravity=cfg.gravity),
                                           cfg, self.period)
        self.kp, self.kd = self.torque.kp, self.torque.kd

        self.js = None
        self.js_wall = 0.0
        self.grid = validation.StepGrid(self.period, DUE_SLACK)  # which states to step on
        self.states_in = 0       # joint_states accepted in this diagnostics window
        self.states_t0 = time.monotonic()
        self.odom = None
        self.ref = None          # the newest reference from the planner
        self.ref_stamp = None    # its header stamp, sim s
        self.holding = None      # None until the first cycle; then True/False
        self.hold_events = 0
        self.hold_where = 'the current pose'
        self.jumps_back = 0
        self.stale_skips = 0
        self.state_stale = False  # the last cycle found joint_states too old to command
        self.state_age = 0.0
        self.bad_torques = 0
        self.bad_states = 0
        self.dropped_refs = 0
        self.last_info = {}
        self.gates = {'joint_states': validation.StampGate(), 'odom': validation.StampGate(),
                      'reference_trajectory': validation.StampGate(),
                      # Stamped 0 before the planner has a clock; never lose a goal to order.
                      'goal': validation.StampGate(unstamped_ok=True, foreign_ok=True)}
        self.goal = None          # (position, quaternion) handed to the goal-aware terms
        self.goal_source = GOAL_NONE
        self.goal_stamp = None
        self.goals_received = 0
        self.rejected_goals = 0
        self.last_rejection = ''
        self.goal_terms = goal_aware(self.ctrl.terms)
        self.worlds = bn.WorldParameter(self, cfg.world_file, self.ctrl.set_world)
        self.clock = validation.ClockMonitor()
        self.throttle = validation.LogThrottle(1.0)
        self.jump_handle = bn.on_clock_jump_back(self, self.on_clock_back)

        self.pub_cmd = self.create_publisher(Float64MultiArray, 'effort_controller/commands',
                                             bn.QOS_STREAM)
        self.pub_twist = (self.create_publisher(Twist, 'cmd_vel', bn.QOS_STREAM)
                          if self.mobile else None)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', bn.QOS_RELIABLE)
        self.viz = viz.ControllerViz(self, self.joints)
        self.create_subscription(JointState, 'joint_states', self.on_joint_states,
                                 bn.QOS_SENSOR)
        if self.mobile:
            self.create_subscription(Odometry, 'odom', self.on_odom, bn.QOS_SENSOR)
        # Depth 1: only the newest plan matters; reliable, as the planner publishes.
        self.create_subscription(JointTrajectory, 'reference_trajectory', self.on_reference,
                                 bn.QOS_STREAM)
        # The planner's goal (the down channel): transient local, the newest kept for us.
        self.create_subscription(PoseStamped, bn.PLANNER_GOAL_TOPIC, self.on_goal,
                                 bn.QOS_LATCHED)
        # Force tasks (docs/force.md): the task, the wrist sensor, the hand pose.
        self.wipe = None
        self.wipe_phase = None
        self.ee = None
        self.blend = cfg.desired_blend
        self.pub_wipe = self.create_publisher(String, '~/wipe_state', viz.QOS_LATCHED)
        self.create_subscription(String, 'wipe_task', self.on_task, viz.QOS_LATCHED)
        self.create_subscription(WrenchStamped, 'ft_sensor', self.on_ft, bn.QOS_SENSOR)
        self.create_subscription(PoseStamped, 'ee_pose', self.on_ee_pose, bn.QOS_SENSOR)
        self.create_timer(1.0, self.publish_diagnostics, clock=bn.steady_clock())
        self.win = bn.Window()
        self.win_latency = bn.Window()
        self.win_age = bn.Window()
        self.msg_cmd = Float64MultiArray()
        self.msg_twist = Twist()
        self.get_logger().info(
            f'{cfg.robot} Energy-MPPI, {cfg.num_samples} samples x {cfg.horizon} steps at '
            f'{cfg.rate:g} Hz (sim time); gains for a {1e3 * self.period:.1f} ms hold: kp '
            f'{np.round(self.kp, 2).tolist()}, kd {np.round(self.kd, 3).tolist()}; costs '
            f'{list(self.ctrl.costs.names)} (goal-aware: {self.goal_terms or "none"}); world '
            f'{bn.world_label(cfg.world_file)!r} ({self._obstacle_count()} obstacle(s))')

    # ----------------------------------------------------------------------------------------
    # Inputs.

    def on_joint_states(self, msg):
        """Keep the newest joint state; run a control cycle on it when it is due."""
        if not self._in_order('joint_states', msg):
            return
        self.js = msg
        self.js_wall = time.perf_counter()
        self.states_in += 1
        if self.grid.due(msgs.to_sec(msg.header.stamp)):
            self.control()

    def on_odom(self, msg):
        """Keep the newest base odometry."""
        if self._in_order('odom', msg):
            self.odom = msg

    def on_reference(self, msg):
        """Convert and track a new reference; malformed or stale ones are dropped."""
        try:
            ref = msgs.trajectory_to_reference(msg, self.joints, self.base_joints)
        except ValueError as exc:
            self.dropped_refs += 1
            self._warn_throttled(f'dropped reference_trajectory: {exc}')
            return
        if not self._in_order('reference_trajectory', msg):
            return
        try:
            self.ctrl.set_reference(ref)
        except ValueError as exc:
            self.dropped_refs += 1
            self._warn_throttled(f'dropped reference_trajectory: {exc}')
            return
        if self.holding or self.ref is None:
            self.get_logger().info('reference received: tracking'
                                   + (' (the first one)' if self.ref is None else ''))
        self.ref = ref
        self.ref_stamp = msgs.to_sec(msg.header.stamp)
        self.holding = False

    def on_goal(self, msg):
        """Hand the planner's goal (``hmppi_planner/goal``) to the goal-aware cost terms."""
        try:
            pos, quat, note = msgs.goal_from_pose(msg)
        except ValueError as exc:
            self.rejected_goals += 1
            self.last_rejection = f'goal from {GOAL_PLANNER} rejected: {exc}'
            self._warn_throttled(self.last_rejection + '; keeping the current goal')
            return
        if not self._in_order('goal', msg):
            return
        if note:
            self.get_logger().warn(f'goal from {GOAL_PLANNER}: {note}')
        self._set_goal(pos, quat, GOAL_PLANNER)
        self.goal_stamp = msgs.to_sec(msg.header.stamp)
        self.goals_received += 1
        if self.goal_terms:
            self.get_logger().info(f'goal from {GOAL_PLANNER}: position '
                                   f'{np.round(pos, 4).tolist()} m, orientation '
                                   f'{np.round(quat, 4).tolist()} for {self.goal_terms}')

    def _set_goal(self, position, quaternion, source):
        """Give the goal-aware cost terms a goal.

        :param position: ``(3,)`` m, world
        :param quaternion: ``(4,)`` unit, x y z w
        :param source: where it came from (:data:`GOAL_PLANNER`, :data:`GOAL_HOLD`)
        """
        self.ctrl.set_goal(position, quaternion)
        self.goal = (np.asarray(position, float), np.asarray(quaternion, float))
        self.goal_source = source

    def _hold_goal(self, state):
        """Before the planner's first goal: goal-aware terms hold the current hand pose.

        :param state: :class:`~hmppi_ros.core.types.RobotState`
        """
        import torch
        kin = self.ctrl.kinematics
        opts = {'dtype': self.ctrl.dtype, 'device': self.ctrl.device}
        q = torch.as_tensor(np.asarray(state.q, float).reshape(1, -1), **opts)
        base = (torch.as_tensor(np.asarray(state.base, float).reshape(1, 3), **opts)
                if self.mobile else None)
        pos, rot = kin.forward(q, base)
        pos = pos[0].cpu().numpy().astype(float)
        quat = matrix_to_quat(rot[0].cpu().numpy().astype(float))
        self._set_goal(pos, quat, GOAL_HOLD)
        self.get_logger().warn(f'no goal on {GOAL_PLANNER} yet: {self.goal_terms} hold the hand '
                               f'at {np.round(pos, 4).tolist()} until one arrives')

    def on_params(self, names):
        """Apply accepted runtime parameter changes (``world_file``; timeouts are read live)."""
        if 'world_file' in names:
            self.worlds.apply(self.cfg.world_file)

    def _obstacle_count(self):
        """Return the number of obstacles the controller's collision terms keep clear of."""
        world = getattr(self.ctrl, 'world', None)
        return 0 if world is None else len(world)

    def on_task(self, msg):
        """Start (or with an empty message cancel) a force task from ``wipe_task``."""
        if not msg.data.strip():
            if self.wipe is not None:
                self.get_logger().info('wipe_task cleared: back to plain eq. 1')
                self._end_task()
            return
        try:
            task = task_from_text(msg.data, self.cfg.robot)
            law = HybridForceLaw(self.torque.model, self.kp, self.kd, self.robot.tau_max,
                                 self.cfg.force, period=self.period)
            wipe = WipeController(task, self.cfg, law, self.mobile,
                                  self.robot.base.max_velocity if self.mobile else (0.0,) * 3)
        except (TaskFileError, ValueError) as exc:
            self.get_logger().error(f'rejected wipe_task: {exc}')
            return
        self.wipe = wipe
        self.wipe_phase = None
        self.ctrl.cfg.desired_blend = self.cfg.wipe.desired_blend
        self.get_logger().info(f'wipe_task {task.name!r}: {task.force:g} N at {task.speed:g} '
                               'm/s; hybrid force law from the next cycle')

    def _end_task(self):
        """Leave the task: plain eq. 1 and the reaching desired_blend again."""
        self.wipe = None
        self.ctrl.cfg.desired_blend = self.blend

    def on_ft(self, msg):
        """Filter a wrist reading for the running task (needs the hand orientation)."""
        if self.wipe is None or self.ee is None:
            return
        f = msg.wrench.force
        self.wipe.on_wrench(msgs.to_sec(msg.header.stamp), (f.x, f.y, f.z), self.ee[1])

    def on_ee_pose(self, msg):
        """Keep the newest hand pose (position, rotation matrix) for a running task."""
        if self.wipe is None:
            return
        pos, quat = msgs.pose_arrays(msg)
        if np.all(np.isfinite(pos)) and np.all(np.isfinite(quat)) and np.any(quat):
            self.ee = (pos, quat_to_matrix(quat))

    def _wipe_torque(self, now, state, cmd):
        """The running task's torque and twist; publishes ``~/wipe_state`` on phase changes."""
        tau, twist = self.wipe.step(now, state, self.ee[0], self.ee[1], cmd, self.period)
        ses = self.wipe.session
        if ses.phase != self.wipe_phase or ses.finished:
            self.wipe_phase = ses.phase
            status = self.wipe.status()
            self.pub_wipe.publish(String(data=json.dumps(status)))
            self.get_logger().info(f'wipe {self.wipe.task.name}: {status.get("phase_name")} at '
                                   f't = {now:.3f} s')
            if ses.finished:
                r = status.get('result', {})
                self.get_logger().info(f'wipe {self.wipe.task.name} finished: {json.dumps(r)}')
                self._end_task()
        return tau, twist

    def on_clock_back(self, seconds):
        """The clock jumped back (a restarted sim): drop everything keyed by the old time.

        :param seconds: size of the jump, s
        """
        self.get_logger().warn(f'sim time jumped back by {seconds:.3f} s (simulator '
                               'restarted?): dropped the reference and the warm start; holding '
                               'the current pose until the next reference')
        self.jumps_back += 1
        for gate in self.gates.values():
            gate.reset()
        self.ctrl.reset()
        self.js = None
        self.grid.reset()
        self.odom = None
        self.ref = None
        self.ref_stamp = None
        self.holding = False  # so the next cycle logs the hold at the current pose

    # ----------------------------------------------------------------------------------------
    # Control.

    def _maybe_hold(self, now, state):
        """Switch to holding when the reference is missing or older than reference_timeout."""
        fresh = self.ref is not None and now - self.ref_stamp <= self.cfg.reference_timeout
        if fresh or self.holding:
            return
        if self.ref is not None:
            # The base stops where it is (zero twist while holding), so hold it there too.
            q, base = self.ref.q[-1], state.base
            where = 'the last reference end'
        else:
            q, base = state.q, state.base
            where = 'the current pose'
        self.ctrl.set_reference(hold_reference(now, q, base))
        if self.holding is not None or self.ref is not None:
            self.hold_events += 1
            self.get_logger().warn(f'no fresh reference_trajectory (timeout '
                                   f'{self.cfg.reference_timeout} s): holding at {where}'
                                   + (', base stopped' if self.mobile else ''))
        self.hold_where = where
        self.holding = True

    def control(self):
        """One control cycle: state + reference -> Energy-MPPI -> torques."""
        if self.js is None or (self.mobile and self.odom is None):
            return
        t0 = time.perf_counter()
        clock = bn.sim_seconds(self)
        try:
            state = msgs.robot_state(self.js, self.odom if self.mobile else None, self.joints)
            parts = (state.q, state.qd) + ((state.base, state.base_vel) if self.mobile else ())
            if not all(np.all(np.isfinite(v)) for v in parts):
                raise ValueError('non-finite joint_states or odom')
        except ValueError as exc:
            self.bad_states += 1
            self.get_logger().error(f'control cycle skipped: {exc}', throttle_duration_sec=1.0)
            return
        # The cycle's time is the state's stamp (the lock-step grid); the clock only dates it.
        now = state.time
        age = clock - now
        self.state_age = age
        # Only an old state stops the commands: one newer than our clock (a starved process
        # reads /clock late) is the freshest there is.
        if age > self.cfg.state_timeout:
            # No fresh measurement: publish nothing and let the sim's command timeout hold.
            if not self.state_stale:
                self.get_logger().warn(f'joint_states is {1e3 * age:.0f} ms old (state_timeout '
                                       f'{1e3 * self.cfg.state_timeout:.0f} ms): not commanding'
                                       '; the simulator holds the arm')
            self.state_stale = True
            self.stale_skips += 1
            return
        if self.state_stale:
            self.get_logger().info('joint_states fresh again: commanding')
        self.state_stale = False
        if self.goal is None and self.goal_terms and self.ctrl.kinematics is not None:
            self._hold_goal(state)
        self._maybe_hold(now, state)
        try:
            cmd = self.ctrl.step(state)
        except ValueError as exc:
            self.get_logger().error(f'control cycle skipped: {exc}', throttle_duration_sec=1.0)
            return
        wipe_twist = None
        if self.wipe is not None and self.ee is not None and not self.holding:
            tau, wipe_twist = self._wipe_torque(now, state, cmd)
        else:
            tau = self.torque.torque(state.q, state.qd, cmd.q_des, cmd.qd_des, cmd.qdd)
        if not np.all(np.isfinite(tau)):
            # The sim would drop it anyway; not sending it keeps its watchdog honest.
            self.bad_torques += 1
            self.get_logger().error('non-finite torques computed: not sent',
                                    throttle_duration_sec=1.0)
            return
        self.pub_cmd.publish(msgs.float64_array(tau, msg=self.msg_cmd))
        if self.mobile:
            twist = np.zeros(3) if self.holding else (
                cmd.base_twist if wipe_twist is None else wipe_twist)
            self.pub_twist.publish(msgs.twist(twist, msg=self.msg_twist))
        t1 = time.perf_counter()
        self.win.tick(1e3 * (t1 - t0))
        self.win_latency.tick(1e3 * (t1 - self.js_wall))
        self.win_age.tick(1e3 * max(age, 0.0))
        self.last_info = cmd.info
        self.viz.publish(now, cmd, tau)

    # ----------------------------------------------------------------------------------------
    # Diagnostics.

    def _check_state_age(self, now):
        """Mark the state stale when none came for ``state_timeout`` (cycles run on states).

        :param now: the node's sim clock, s
        """
        if self.js is None or self.state_stale:
            return
        age = now - msgs.to_sec(self.js.header.stamp)
        if age > self.cfg.state_timeout:
            self.state_age = age
            self.state_stale = True
            self.get_logger().warn(f'no joint_states for {1e3 * age:.0f} ms (state_timeout '
                                   f'{1e3 * self.cfg.state_timeout:.0f} ms): not commanding; '
                                   'the simulator holds the arm')

    def publish_diagnostics(self):
        """1 Hz: achieved rate, compute ms, state->torque latency, hold status."""
        now = bn.sim_seconds(self)
        wall_now = time.monotonic()
        self.clock.update(now, wall_now)
        self._check_state_age(now)
        wall_rate, sim_rate = self.win.rate(now)
        ref_age = -1.0 if self.ref_stamp is None else now - self.ref_stamp
        values = {
            'rate_hz': sim_rate if sim_rate is not None else wall_rate,
            'rate_wall_hz': wall_rate,
            'target_rate_hz': self.cfg.rate,
            'state_rate_hz': self.states_in / max(wall_now - self.states_t0, 1e-9),
            'window_s': wall_now - self.states_t0,
            'holding': bool(self.holding),
            'hold_events': self.hold_events,
            'reference_age_s': ref_age,
            'state_stale': self.state_stale,
            'stale_state_skips': self.stale_skips,
            'torque_clipped_cycles': self.torque.clipped_count,
            'non_finite_torques': self.bad_torques,
            'bad_states': self.bad_states,
            'dropped_references': self.dropped_refs,
            'ignored_out_of_order': sum(g.ignored for g in self.gates.values()),
            'clock_jumps_back': self.jumps_back,
            'clock_stalled_s': self.clock.stalled_for(wall_now),
            'kp': self.kp,
            'kd': self.kd,
            'goal_received': self.goal_source == GOAL_PLANNER,
            'goal_source': self.goal_source,
            'goals_received': self.goals_received,
            'goal_stamp_s': -1.0 if self.goal_stamp is None else self.goal_stamp,
            'goal_terms': ','.join(self.goal_terms) or '-',
            'rejected_goals': self.rejected_goals,
            'last_rejected_goal': self.last_rejection or '-',
            'world_file': bn.world_label(self.cfg.world_file),
            'obstacles': self._obstacle_count(),
        }
        if self.goal is not None:
            values['goal_position'] = self.goal[0]
            values['goal_orientation'] = self.goal[1]
        values.update(self.win.stats('compute_ms'))
        values.update(self.win_latency.stats('latency_ms'))
        values.update(self.win_age.stats('state_age_ms'))
        values.update(bn.mppi_values(self.last_info))
        values.update(bn.guard_values(self))
        level, message = 'ok', 'tracking'
        if self.holding:
            level = 'warn'
            message = f'holding at {self.hold_where}: ' + (
                'no reference yet' if self.ref_stamp is None else
                f'reference_trajectory {ref_age:.2f} s old (timeout '
                f'{self.cfg.reference_timeout:g} s)')
        if self.goal_terms and self.goal_source != GOAL_PLANNER:
            level = 'warn'
            message += f'; no goal on {GOAL_PLANNER} yet ({", ".join(self.goal_terms)} hold the ' \
                'start pose)'
        if self.js is None:
            level, message = 'warn', 'waiting for joint_states'
        elif self.state_stale:
            level, message = 'warn', (f'not commanding: joint_states {1e3 * self.state_age:.0f}'
                                      ' ms old; the simulator holds the arm')
        if self.clock.stalled(wall_now):
            level = 'error'
            message = ('no /clock yet' if now == 0.0 else
                       f'/clock stopped {self.clock.stalled_for(wall_now):.1f} s ago') + \
                ' (is hmppi_sim running?); ' + message
        st = msgs.diagnostic_status('hmppi_controller: control', values, level, message)
        self.pub_diag.publish(msgs.diagnostic_array(self.get_clock().now().to_msg(), [st]))
        for w in (self.win, self.win_latency, self.win_age):
            w.reset(now)
        self.stale_skips = 0
        self.states_in, self.states_t0 = 0, wall_now


def main(args=None):
    """Run the ``hmppi_controller`` node."""
    return bn.run(ControllerNode, args=args)


if __name__ == '__main__':
    raise SystemExit(main())
