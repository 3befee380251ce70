"""Fault injection against a running stack: kill and restart nodes, feed bad input, measure.

The ROS tests (``test/test_ros_fault*.py``) call these scenarios and assert on what they
return; ``hmppi faults`` runs them on a fresh stack and prints the figures. Every wait is on a
message, a log line or a process exit with a timeout, never a fixed sleep; durations such as
"drift over 5 s" are counted in sim time from the ``ee_pose`` stamps.
"""

import argparse
import json
import math
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np

from ..stack.inspect import (hand_pose, kinematics, log_events, stack_robot,  # noqa: F401
                              two_goals)

# Logged by the nodes on the watchdog transitions (see sim_node / controller_node).
SIM_HOLD_LINE = 'no valid torque command'
SIM_RESUME_LINE = 'torque commands resumed'
CTRL_HOLD_LINE = 'holding at the last reference end'
CTRL_TRACK_LINE = 'reference received: tracking'
#: factor on every wait's timeout (hang guards): ``HMPPI_PATIENCE``, default 3
PATIENCE = float(os.environ.get('HMPPI_PATIENCE', '3'))


# --------------------------------------------------------------------------------------------
# The observer's recordings.

class Probe:
    """An observer's recordings: ``ee_pose`` (stamp, position) and ``/diagnostics`` by node.

    :param stack: the running :class:`~hmppi_ros.stack.launch.Stack`
    :param obs: an :class:`~hmppi_ros.stack.launch.Observer` in the stack's domain
    :param keep: diagnostics reports kept per node (the oldest go first)
    """

    def __init__(self, stack, obs, keep=2000):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        from ..ros import base_node as bn
        self.stack, self.obs, self.node = stack, obs, obs.node
        self.robot = stack_robot(stack.params_file)
        self.keep = keep
        self.poses = []        # (sim t, position (3,))
        self.diags = {}        # status name -> [(wall t, values)]
        qos = QoSProfile(depth=50, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(PoseStamped, 'ee_pose', self._on_pose, qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag,
                                      bn.QOS_RELIABLE)
        self.goal_pub = self.node.create_publisher(PoseStamped, 'goal_pose', bn.QOS_RELIABLE)

    def _on_pose(self, msg):
        from ..ros import msgs
        pos = msgs.pose_arrays(msg)[0]
        self.poses.append((msgs.to_sec(msg.header.stamp), pos))
        if len(self.poses) > 60000:
            del self.poses[:10000]

    def _on_diag(self, msg):
        from ..ros import msgs
        now = time.time()
        for name, values in msgs.diagnostics_dict(msg).items():
            box = self.diags.setdefault(name, [])
            box.append((now, values))
            if len(box) > self.keep:
                del box[:max(1, self.keep // 4)]

    # ------------------------------------------------------------------ reading
    def diag(self, node, after=0.0):
        """Return the newest diagnostics values of a node (``sim``, ``planner``,
        ``controller``) that arrived after wall time ``after``, or None.

        :param node: node key
        :param after: wall time, s
        """
        name = {'sim': 'hmppi_sim: physics', 'planner': 'hmppi_planner: planning',
                'controller': 'hmppi_controller: control'}[node]
        box = self.diags.get(name)
        if not box or box[-1][0] <= after:
            return None
        return box[-1][1]

    def sim_now(self):
        """Return the newest ``ee_pose`` stamp (sim time), or None."""
        return self.poses[-1][0] if self.poses else None

    def hand(self):
        """Return the newest hand position ``(3,)``, or None."""
        return self.poses[-1][1] if self.poses else None

    def speed(self, span=0.1):
        """Return the hand speed over the last ``span`` s of sim time, m/s (0 if unknown).

        :param span: s
        """
        if len(self.poses) < 2:
            return 0.0
        t1, p1 = self.poses[-1]
        for t0, p0 in reversed(self.poses):
            if t1 - t0 >= span:
                return float(np.linalg.norm(p1 - p0) / (t1 - t0))
        return 0.0

    def window(self, t0, t1):
        """Return the positions ``(N, 3)`` stamped in ``[t0, t1]`` (sim s).

        :param t0: start, s
        :param t1: end, s
        """
        pts = [p for t, p in self.poses if t0 <= t <= t1]
        return np.array(pts).reshape(-1, 3)

    # ------------------------------------------------------------------ waiting
    def wait(self, predicate, timeout):
        """Spin until ``predicate()``; return False after ``timeout`` times :data:`PATIENCE`.

        Timeouts here are hang guards, never measurements: a loaded machine (a CPU hog beside
        the suite) may take several times longer than a quiet one for the same sim-time event.

        :param predicate: callable
        :param timeout: wall s on a quiet machine
        """
        return self.obs.spin_until(predicate, timeout * PATIENCE)

    def until(self, predicate, timeout, what):
        """Spin until ``predicate()``; raise ``TimeoutError`` naming ``what`` otherwise.

        :param predicate: callable
        :param timeout: wall s on a quiet machine (scaled by :data:`PATIENCE`)
        :param what: description for the error
        """
        if not self.wait(predicate, timeout):
            last = {n: self.diag(n) for n in ('sim', 'planner', 'controller')}
            raise TimeoutError(f'timed out after {timeout * PATIENCE:g} s waiting for {what}; '
                               f'hand at {self.hand()}, speed {self.speed():.3f} m/s; last '
                               f'diagnostics '
                               f'{last}\n{self.stack.logs(15)}')

    def until_sim(self, t, timeout=60.0):
        """Spin until ``ee_pose`` reaches sim time ``t``.

        :param t: sim s
        :param timeout: wall s
        """
        self.until(lambda: self.sim_now() is not None and self.sim_now() >= t, timeout,
                   f'sim time {t:.2f} s')

    def up(self, timeout=120.0):
        """Wait until the hand pose flows, the planner listens for goals and reports, and the
        controller reports (when part of the stack).

        :param timeout: wall s
        """
        def ready():
            ok = self.poses and self.goal_pub.get_subscription_count() > 0 \
                and self.diag('planner') is not None
            if 'controller' in self.stack.procs:
                ok = ok and self.diag('controller') is not None
            return ok
        self.until(ready, timeout, 'the stack to come up')

    def send_goal(self, position, quaternion=(1.0, 0.0, 0.0, 0.0), stamp=None, frame='world'):
        """Publish a goal on ``goal_pose``; stamped with the current sim time by default.

        :param position: ``(3,)`` m
        :param quaternion: ``(4,)`` x y z w (not normalised here: the planner must cope)
        :param stamp: header stamp, sim s
        :param frame: ``frame_id``
        :returns: the stamp used, s
        """
        from ..ros import msgs
        t = (self.sim_now() or 0.0) if stamp is None else stamp
        msg = msgs.pose_stamped(msgs.to_stamp(t), [0.0] * 3, [0.0] * 4, frame_id=frame)
        p, q = msg.pose.position, msg.pose.orientation
        # Set the fields directly: NaN and inf must travel as they are.
        p.x, p.y, p.z = (float(v) for v in position)
        q.x, q.y, q.z, q.w = (float(v) for v in quaternion)
        self.goal_pub.publish(msg)
        return t

    def until_goal(self, position, timeout=30.0):
        """Wait until the planner's diagnostics show ``position`` as its goal.

        :param position: ``(3,)`` m
        :param timeout: wall s
        """
        def shown():
            d = self.diag('planner')
            return d is not None and np.allclose(d.get('goal_position', [0.0] * 3), position,
                                                 atol=1e-6)
        self.until(shown, timeout, f'the planner to take the goal {list(position)}')

    def until_reached(self, timeout=90.0, after=0.0):
        """Wait until the planner reports ``goal_reached`` (in a report after ``after``).

        :param timeout: wall s
        :param after: wall time, s
        :returns: the planner's diagnostics values
        """
        box = {}

        def reached():
            d = self.diag('planner', after)
            if d is not None and d.get('goal_reached') is True:
                box['d'] = d
                return True
            return False
        self.until(reached, timeout, 'goal_reached')
        return box['d']

    def until_moving(self, timeout=60.0, min_speed=0.05, min_error=0.03):
        """Wait until the hand moves (speed) and is still far from the goal (mid-motion).

        :param timeout: wall s
        :param min_speed: m/s
        :param min_error: m, planner's position error
        """
        def moving():
            d = self.diag('planner')
            return self.speed() > min_speed and d is not None and \
                d.get('position_error_m', 0.0) > min_error
        self.until(moving, timeout, 'the arm to move')


# --------------------------------------------------------------------------------------------
# Node faults.

def kill_controller(probe, hold_s=5.0, restart=True):
    """Kill the controller mid-motion; time the sim's hold; measure the drift; restart it.

    :param probe: :class:`Probe` on a running stack, arm moving
    :param hold_s: sim seconds of drift measured after the hold engages
    :param restart: start the controller again and wait until the sim gets commands
    :returns: dict of figures (times in ms, distances in m)
    """
    stack = probe.stack
    speed = probe.speed()
    t_kill_sim = probe.sim_now()
    code, t_kill = stack.kill('controller')
    holds = log_events(stack, 'sim', SIM_HOLD_LINE, after=t_kill - 1.0)

    def engaged():
        holds[:] = log_events(stack, 'sim', SIM_HOLD_LINE, after=t_kill - 1.0)
        d = probe.diag('sim', t_kill)
        return bool(holds) and d is not None and d.get('holding') is True
    probe.until(engaged, 20.0, 'the sim to hold the arm')
    d = probe.diag('sim', t_kill)
    t_hold = d['last_hold_start_s']
    probe.until_sim(t_hold + hold_s)
    pts = probe.window(t_hold, t_hold + hold_s)
    p0 = pts[0]
    dist = np.linalg.norm(pts - p0, axis=1)
    last2 = probe.window(t_hold + hold_s - 2.0, t_hold + hold_s)
    out = {
        'kill_exit_code': code,
        'hand_speed_at_kill_m_s': speed,
        'hold_after_last_command_ms': 1e3 * (t_hold - d['last_command_s']),
        'hold_after_kill_sim_ms': 1e3 * (t_hold - t_kill_sim),
        'hold_after_kill_wall_ms': 1e3 * (holds[0][0] - t_kill),
        'drift_max_m': float(dist.max()),
        'drift_end_m': float(dist[-1]),
        'drift_last_2s_m': float(np.linalg.norm(last2 - last2[0], axis=1).max()),
        'drift_window_s': hold_s,
        'sim_diag_level': d['_level'],
        'sim_diag_message': d['_message'],
    }
    if restart:
        t0 = time.time()
        stack.start_node('controller')
        probe.until(lambda: log_events(stack, 'sim', SIM_RESUME_LINE, after=t0), 120.0,
                    'torque commands to resume after the controller restart')
        out['restart_to_commands_s'] = log_events(stack, 'sim', SIM_RESUME_LINE, t0)[0][0] - t0
        # It holds the current pose until the planner's next reference arrives.
        probe.until(lambda: log_events(stack, 'controller', CTRL_TRACK_LINE, after=t0), 60.0,
                    'the restarted controller to receive a reference')
        out['restart_to_tracking_s'] = \
            log_events(stack, 'controller', CTRL_TRACK_LINE, t0)[0][0] - t0
    return out


def kill_planner(probe, goal=None, settle_s=0.5, window_s=2.0, restart=True):
    """Kill the planner mid-motion; the controller holds; measure drift; restart; reach.

    :param probe: :class:`Probe` on a running stack
    :param goal: optional goal ``(3,)`` sent first, so that the arm is moving towards it
    :param settle_s: sim seconds after the hold engages before the drift window starts
    :param window_s: sim seconds of the drift window
    :param restart: start the planner again and wait until its (default) goal is reached
    :returns: dict of figures
    """
    stack = probe.stack
    if goal is not None:
        probe.send_goal(goal)
        probe.until_goal(goal)
    probe.until_moving()
    speed = probe.speed()
    code, t_kill = stack.kill('planner')
    t_kill_sim = probe.sim_now()
    events = []

    def holding():
        events[:] = log_events(stack, 'controller', CTRL_HOLD_LINE, after=t_kill)
        return bool(events)
    probe.until(holding, 20.0, 'the controller to hold')
    t_hold_sim = probe.sim_now()
    start = t_hold_sim + settle_s
    probe.until_sim(start + window_s)
    pts = probe.window(start, start + window_s)
    all_pts = probe.window(t_kill_sim, start + window_s)
    out = {
        'kill_exit_code': code,
        'hand_speed_at_kill_m_s': speed,
        'controller_hold_after_kill_wall_ms': 1e3 * (events[0][0] - t_kill),
        'drift_m': float(np.linalg.norm(pts - pts[0], axis=1).max()),
        'drift_window_s': window_s,
        'travel_after_kill_m': float(np.linalg.norm(all_pts - all_pts[0], axis=1).max()),
    }
    d = probe.diag('controller', events[0][0])
    if d is not None:
        out['controller_diag_level'] = d['_level']
        out['controller_diag_message'] = d['_message']
    if restart:
        t0 = time.time()
        stack.start_node('planner')
        d = probe.until_reached(timeout=120.0, after=t0)
        out['restart_to_goal_reached_s'] = time.time() - t0
        out['goal_after_restart'] = d.get('goal_position')
        out['position_error_after_restart_m'] = d.get('position_error_m')
    return out


def restart_sim(probe, stall_wait=True):
    """Kill the simulator, watch the others notice, restart it, and wait for the goal again.

    :param probe: :class:`Probe` on a running stack
    :param stall_wait: wait until planner and controller report the stopped ``/clock``
    :returns: dict of figures
    """
    stack = probe.stack
    t_before = probe.sim_now()
    code, t_kill = stack.kill('sim')
    out = {'kill_exit_code': code, 'sim_time_at_kill_s': t_before}
    if stall_wait:
        def stalled():
            c, p = probe.diag('controller', t_kill), probe.diag('planner', t_kill)
            return c is not None and p is not None and c['_level'] == 2 and p['_level'] == 2
        probe.until(stalled, 30.0, 'planner and controller to report the stopped /clock')
        out['controller_message_while_down'] = probe.diag('controller')['_message']
        out['planner_message_while_down'] = probe.diag('planner')['_message']
    t0 = time.time()
    probe.poses.clear()
    stack.start_node('sim')

    def recovered():
        c, p = probe.diag('controller', t0), probe.diag('planner', t0)
        s = probe.diag('sim', t0)
        return (c is not None and p is not None and s is not None
                and c.get('clock_jumps_back', 0) >= 1 and p.get('clock_jumps_back', 0) >= 1
                and s.get('holding') is False)
    probe.until(recovered, 120.0, 'planner and controller to follow the restarted sim')
    out['restart_to_commands_s'] = time.time() - t0
    out['sim_time_after_restart_s'] = probe.sim_now()
    d = probe.until_reached(timeout=120.0, after=t0)
    out['restart_to_goal_reached_s'] = time.time() - t0
    out['time_to_goal_after_restart_s'] = d.get('time_to_goal_s')
    return out


# --------------------------------------------------------------------------------------------
# Bad input.

def startup_cases(full=True):
    """Return ``[(description, node, ros-args)]`` of bad start-up configurations.

    :param full: every kind of fault; else one case per node plus the missing file (each
        process costs a second or two of CPU just importing rclpy; the in-process tests of
        :mod:`hmppi_ros.ros_params` cover the other kinds)
    """
    cases = [
        ('physics_rate below its range', 'sim', ['-p', 'physics_rate:=50.0']),
        ('string for a double', 'controller', ['-p', 'rate:=abc']),
        ('zero goal quaternion', 'planner', ['-p', 'goal_orientation:=[0.0, 0.0, 0.0, 0.0]']),
        ('missing params file', 'sim', ['--params-file', '/nonexistent/params.yaml']),
    ]
    if full:
        cases += [
            ('unknown parameter (typo)', 'sim', ['-p', 'physics_rat:=500.0']),
            ('string for a choice', 'sim', ['-p', 'robot:=tank']),
            ('NaN timeout', 'controller', ['-p', 'reference_timeout:=nan']),
            ('list of the wrong length', 'sim', ['-p', 'push.force:=[1.0, 2.0]']),
        ]
    return cases


def bad_startups(env, params_file, timeout=60.0, full=True):
    """Start each node with a bad configuration; return one row per case.

    All cases run at once (each exits within a second or two of importing rclpy).

    :param env: environment of the stack (its domain)
    :param params_file: the good parameter file the bad rule is added to
    :param timeout: s per process on a quiet machine (a hang guard, scaled by PATIENCE)
    :param full: all cases of :func:`startup_cases`, else the short list
    :returns: ``[{input, produced, ok}]``: ok when the process exited 2 with one ``[error]``
        line naming the key and no traceback
    """
    from ..stack.launch import NODES
    procs = []
    for what, node, args in startup_cases(full):
        cmd = [sys.executable, '-m', NODES[node], '--ros-args', '--params-file',
               str(params_file), *args]
        procs.append((what, node, args, subprocess.Popen(
            cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)))
    rows = []
    for what, node, args, p in procs:
        try:
            text, _ = p.communicate(timeout=timeout * PATIENCE)
        except subprocess.TimeoutExpired:
            p.kill()
            text, _ = p.communicate()
        errors = [ln for ln in text.splitlines() if ln.startswith('[error]')]
        key = args[-1].split(':=')[0] if args[0] == '-p' else 'params file'
        ok = (p.returncode == 2 and len(errors) == 1 and 'Traceback' not in text
              and (key in errors[0] or key == 'params file'))
        rows.append({'input': f'start hmppi_{node} with {" ".join(args)} ({what})',
                     'produced': f'exit {p.returncode}: ' + (errors[0] if errors else
                                                            text.strip()[-300:]),
                     'ok': ok})
    return rows


def _reference_msg(robot, stamp, n=3):
    """Return a valid reference of the robot's joints with ``n`` knots at the ready pose.

    Built field by field (not through the node's converter) so that it shows what a client
    would send.

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription` (fixed base)
    :param stamp: header stamp, sim s
    :param n: knots
    """
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from ..ros import msgs
    msg = JointTrajectory()
    msg.header.stamp = msgs.to_stamp(stamp)
    msg.header.frame_id = 'world'
    msg.joint_names = list(robot.joints)
    zeros = [0.0] * robot.n_joints
    for k in range(n):
        pt = JointTrajectoryPoint()
        pt.positions = [float(v) for v in robot.ready_q]
        pt.velocities = list(zeros)
        pt.accelerations = list(zeros)
        pt.time_from_start = msgs.to_duration(0.1 * k)
        msg.points.append(pt)
    return msg


def bad_inputs(probe, goal_ok=None, unreachable=None, out=None):
    """Feed bad goals, commands, references, joint states, pushes and parameter sets.

    The stack must run all three nodes (fixed base). Each row says what was sent and what the
    stack produced (a log line, a diagnostics value, a service or parameter reply); the row is
    ok when that is the documented behaviour and every node is still alive.

    :param probe: :class:`Probe` on a running stack
    :param goal_ok: a reachable goal, sent first and last (default: the hand position of the
        ready posture)
    :param unreachable: a goal beyond the arm's reach (default: 1.6 reaches in front of the
        shoulder)
    :param out: optional stream: each row is printed as soon as it is known
    :returns: ``[{input, produced, ok}]``
    """
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory

    from ..ros import base_node as bn
    from ..ros import msgs
    stack, node = probe.stack, probe.node
    robot = probe.robot
    _, ready_hand = two_goals(stack.params_file)
    goal_ok = tuple(ready_hand) if goal_ok is None else tuple(goal_ok)
    if unreachable is None:
        unreachable = (round(1.6 * robot.reach, 3), 0.0, robot.shoulder_height)
    # Goals that are well-formed but for the fault each case carries.
    some = tuple(round(v, 3) for v in np.asarray(goal_ok) + np.array([0.05, 0.05, 0.05]))
    below_floor = (round(0.6 * robot.reach, 3), 0.0, -0.2)
    n = robot.n_joints
    rows = []

    def row(what, produced, ok):
        alive = not stack.dead()
        rows.append({'input': what, 'produced': produced, 'ok': bool(ok and alive)})
        if out is not None:
            print_rows(rows[-1:], out)
            out.flush()

    def logged(name, text, after, timeout=15.0):
        box = []

        def seen():
            box[:] = log_events(stack, name, text, after)
            return bool(box)
        probe.wait(seen, timeout)
        return box[0][1] if box else None

    def published_until_logged(pub, msg, name, text, after, expect=None, every=0.5,
                               timeout=15.0):
        # Resend until the node logs it: its warnings are rate-limited per kind of fault.
        box, last = [], [-math.inf]

        def seen():
            if time.monotonic() - last[0] > every:
                pub.publish(msg)
                last[0] = time.monotonic()
            box[:] = [ln for _, ln in log_events(stack, name, text, after)
                      if expect is None or expect in ln]
            return bool(box)
        probe.wait(seen, timeout)
        return box[0] if box else None

    def counter(name, key, start, timeout=15.0, resend=None):
        box = {}

        def grown():
            if resend is not None:
                resend()
            d = probe.diag(name)
            box['v'] = None if d is None else d.get(key)
            return box['v'] is not None and box['v'] > start
        probe.wait(grown, timeout)
        return box.get('v')

    # ---- goals
    t_good = probe.send_goal(goal_ok)
    probe.until_goal(goal_ok)
    goal_cases = [
        ('goal_pose with a NaN position', (math.nan, some[1], some[2]), (1.0, 0, 0, 0),
         'world', None, 'non-finite'),
        ('goal_pose with an inf quaternion', some, (math.inf, 0, 0, 1), 'world',
         None, 'non-finite'),
        ('goal_pose with a zero quaternion', some, (0, 0, 0, 0), 'world', None,
         'zero quaternion'),
        ('goal_pose in frame base_link', some, (1.0, 0, 0, 0), 'base_link', None,
         'not the world frame'),
        ('goal_pose stamped before the last accepted goal', some, (1.0, 0, 0, 0),
         'world', max(t_good - 0.5, 0.001), 'older than the last accepted goal'),
    ]
    for what, pos, quat, frame, stamp, expect in goal_cases:
        t0 = time.time()
        n0 = (probe.diag('planner') or {}).get('rejected_goals', 0)
        probe.send_goal(pos, quat, stamp=stamp, frame=frame)
        line = logged('planner', 'rejected', t0)
        d = probe.diag('planner')
        kept = d is not None and np.allclose(d['goal_position'], goal_ok)
        row(what, f'planner: "{line}"', line is not None and expect in line and kept)
        counter('planner', 'rejected_goals', n0)
    d = probe.diag('planner')
    row('(diagnostics after the rejected goals)',
        f'planner rejected_goals = {d.get("rejected_goals")}, level {d["_level"]}: '
        f'"{d["_message"]}"', d.get('rejected_goals', 0) >= len(goal_cases))

    t0 = time.time()
    probe.send_goal(some, (2.0, 0.0, 0.0, 0.0))
    line = logged('planner', 'normalised', t0)
    row('goal_pose with quaternion (2, 0, 0, 0) (norm 2)', f'planner: "{line}"; accepted',
        line is not None)

    t0 = time.time()
    probe.send_goal(unreachable)
    line = logged('planner', 'unreachable', t0)

    def reported():
        d = probe.diag('planner', t0)
        return d is not None and d.get('goal_reachable') is False
    probe.wait(reported, 15.0)
    d = probe.diag('planner')
    target = np.asarray(d.get('planner_target', [0.0] * 3))
    # "As close as it can": the hand heads for the reachable target.
    probe.wait(lambda: np.linalg.norm(probe.hand() - target) < 0.05, 30.0)
    gap = float(np.linalg.norm(probe.hand() - target))
    row(f'goal_pose {list(unreachable)} (beyond the arm\'s reach)',
        f'planner: "{line}"; diagnostics level {d["_level"]}, goal_reachable '
        f'{d.get("goal_reachable")}, "{d["_message"]}"; hand {gap:.3f} m from the target',
        line is not None and d.get('goal_reachable') is False and d['_level'] == 1
        and gap < 0.05)
    t0 = time.time()
    probe.send_goal(below_floor)
    line = logged('planner', 'unreachable', t0)
    row(f'goal_pose {list(below_floor)} (below the floor)', f'planner: "{line}"',
        line is not None and 'touch the floor' in line)

    # ---- torque commands (dropped by the sim; the controller keeps commanding)
    pub_cmd = node.create_publisher(Float64MultiArray, 'effort_controller/commands',
                                    bn.QOS_RELIABLE)
    for what, data, expect in (
            (f'effort_controller/commands with {n - 1} values', [0.0] * (n - 1),
             f'got {n - 1}'),
            ('effort_controller/commands with a NaN', [0.0] * (n - 1) + [math.nan], 'nan'),
            ('effort_controller/commands with an inf', [math.inf] + [0.0] * (n - 1), 'inf')):
        t0 = time.time()
        n0 = (probe.diag('sim') or {}).get('dropped_commands', 0)
        msg = Float64MultiArray()
        msg.data = data
        last = [0.0]
        lines = []

        def resend():
            # Best effort on the sim's side: repeat until one is seen (and logged: the
            # warning of one kind of fault is rate-limited to once a second).
            if time.monotonic() - last[0] > 0.2:
                pub_cmd.publish(msg)
                last[0] = time.monotonic()
            lines[:] = [ln for _, ln in log_events(stack, 'sim', 'dropped', t0) if expect in ln]
        v = counter('sim', 'dropped_commands', n0, resend=resend)
        probe.wait(lambda: resend() or lines, 10.0)
        row(what, f'sim: "{lines[0] if lines else None}"; dropped_commands {n0} -> {v}',
            v is not None and v > n0 and lines)

    # ---- references (controller)
    pub_ref = node.create_publisher(JointTrajectory, 'reference_trajectory', bn.QOS_RELIABLE)
    now = probe.sim_now()
    missing = _reference_msg(robot, now)
    missing.joint_names = missing.joint_names[:-1]
    for pt in missing.points:
        pt.positions = pt.positions[:-1]
        pt.velocities = pt.velocities[:-1]
        pt.accelerations = pt.accelerations[:-1]
    nan_ref = _reference_msg(robot, now)
    nan_ref.points[1].positions[min(2, n - 1)] = math.nan
    back = _reference_msg(robot, now)
    back.points[2].time_from_start = back.points[1].time_from_start
    # A new publisher reaches nobody until discovery matched it (seconds on a loaded machine).
    probe.wait(lambda: pub_ref.get_subscription_count() > 0, 20.0)
    for what, msg, expect in ((f'reference_trajectory lacking {robot.joints[-1]}', missing,
                               'lacks'),
                              ('reference_trajectory with a NaN knot', nan_ref, 'non-finite'),
                              ('reference_trajectory with non-increasing times', back,
                               'must increase')):
        t0 = time.time()
        line = published_until_logged(pub_ref, msg, 'controller',
                                      'dropped reference_trajectory', t0, expect)
        row(what, f'controller: "{line}"', line is not None and expect in line)
    t0 = time.time()
    line = published_until_logged(
        pub_ref, _reference_msg(robot, max(probe.sim_now() - 2.0, 0.001)), 'controller',
        'ignored reference_trajectory', t0)
    row('reference_trajectory stamped 2 s before the last accepted', f'controller: "{line}"',
        line is not None)

    # ---- joint states (planner and controller ignore the old one, skip the NaN one)
    pub_js = node.create_publisher(JointState, 'joint_states', bn.QOS_RELIABLE)
    t0 = time.time()
    old = JointState()
    old.header.stamp = msgs.to_stamp(max(probe.sim_now() - 1.0, 0.001))
    old.name = list(robot.joints)
    old.position = [0.0] * n
    old.velocity = [0.0] * n
    old.effort = [0.0] * n
    last = [0.0]

    def resend_old():
        if time.monotonic() - last[0] > 0.2:
            pub_js.publish(old)
            last[0] = time.monotonic()
    # The planner takes the newest state on its 10 Hz tick (docs/performance.md P1): the sim's
    # next state usually replaces the old one before it is taken, so the planner logs it only
    # when it was the newest at a tick. Either way no plan may start from the zeros.
    refs = []
    sub_ref = node.create_subscription(JointTrajectory, 'reference_trajectory', refs.append,
                                       bn.QOS_RELIABLE)
    probe.wait(lambda: resend_old() or (
        log_events(stack, 'controller', 'ignored joint_states', t0)
        and (log_events(stack, 'planner', 'ignored joint_states', t0) or len(refs) >= 20)),
        15.0)
    node.destroy_subscription(sub_ref)
    lc = log_events(stack, 'controller', 'ignored joint_states', t0)
    lp = log_events(stack, 'planner', 'ignored joint_states', t0)
    from_zeros = sum(1 for r in refs
                     if r.points and max(abs(v) for v in r.points[0].positions[:n]) < 0.05)
    row('joint_states stamped 1 s in the past (zeros)',
        f'controller: "{lc[0][1] if lc else None}"; planner: "{lp[0][1] if lp else None}", '
        f'{len(refs)} references, {from_zeros} from the zeros',
        bool(lc) and (bool(lp) or len(refs) >= 20) and from_zeros == 0)

    # ---- pushes (Trigger refuses with the reason) and parameter sets
    pc_sim = AsyncParameterClient(node, '/hmppi_sim')
    pc_sim.wait_for_services(timeout_sec=20.0 * PATIENCE)
    push = node.create_client(Trigger, '/hmppi_sim/push')
    push.wait_for_service(timeout_sec=20.0 * PATIENCE)

    def set_params(client, params):
        fut = client.set_parameters(params)
        probe.wait(fut.done, 20.0)
        return fut.result().results if fut.done() else None

    def call_push():
        fut = push.call_async(Trigger.Request())
        probe.wait(fut.done, 20.0)
        return fut.result() if fut.done() else None

    for what, params, expect in (
            ('push with |force| = 500 N', [
                Parameter('push.force', Parameter.Type.DOUBLE_ARRAY, [0.0, 0.0, -500.0]),
                Parameter('push.duration', Parameter.Type.DOUBLE, 0.2)], 'max_push_force'),
            ('push lasting 9 s', [
                Parameter('push.force', Parameter.Type.DOUBLE_ARRAY, [0.0, 0.0, -10.0]),
                Parameter('push.duration', Parameter.Type.DOUBLE, 9.0)], 'max_push_duration')):
        res = set_params(pc_sim, params)
        reply = call_push()
        row(what, f'~/push success={reply.success if reply else None}: '
            f'"{reply.message if reply else None}"',
            res is not None and all(r.successful for r in res) and reply is not None
            and not reply.success and expect in reply.message)
    set_params(pc_sim, [Parameter('push.force', Parameter.Type.DOUBLE_ARRAY, [0.0, 0.0, -30.0]),
                        Parameter('push.duration', Parameter.Type.DOUBLE, 0.2)])

    pc_plan = AsyncParameterClient(node, '/hmppi_planner')
    pc_ctrl = AsyncParameterClient(node, '/hmppi_controller')
    pc_plan.wait_for_services(timeout_sec=20.0 * PATIENCE)
    pc_ctrl.wait_for_services(timeout_sec=20.0 * PATIENCE)
    for what, client, param, expect in (
            ('set hmppi_sim push.force = [nan, 0, 0]', pc_sim,
             Parameter('push.force', Parameter.Type.DOUBLE_ARRAY, [math.nan, 0.0, 0.0]),
             'finite'),
            ('set hmppi_sim command_timeout = 20', pc_sim,
             Parameter('command_timeout', Parameter.Type.DOUBLE, 20.0), 'out of range'),
            ('set hmppi_sim physics_rate = 500 (read-only)', pc_sim,
             Parameter('physics_rate', Parameter.Type.DOUBLE, 500.0), 'read-only'),
            ('set hmppi_planner goal_orientation = [0, 0, 0, 0]', pc_plan,
             Parameter('goal_orientation', Parameter.Type.DOUBLE_ARRAY, [0.0] * 4),
             'zero quaternion'),
            ('set hmppi_controller reference_timeout = -1', pc_ctrl,
             Parameter('reference_timeout', Parameter.Type.DOUBLE, -1.0), 'out of range')):
        res = set_params(client, [param])
        r = res[0] if res else None
        row(what, f'rejected={r is not None and not r.successful}: "{r.reason if r else None}"',
            r is not None and not r.successful and expect in r.reason)

    # ---- and the stack still works: a good goal is reached
    t0 = time.time()
    probe.send_goal(goal_ok)
    try:
        probe.until_goal(goal_ok)
        d = probe.until_reached(timeout=90.0, after=t0)
        row(f'(then a good goal {list(goal_ok)})',
            f'goal reached in {d.get("time_to_goal_s", -1):.2f} s sim; all nodes alive',
            d.get('goal_reached') is True)
    except TimeoutError as exc:
        row(f'(then a good goal {list(goal_ok)})', f'NOT reached: {str(exc)[:300]}', False)
    return rows


def clip_commands(probe, pub=None):
    """Send an over-limit torque command to a lone sim; it is clipped and counted.

    Run on a sim without a controller: the command is applied (clipped) until the sim's
    ``command_timeout``, which jolts the arm, so the caller resets the sim afterwards. The
    command exceeds the robot's ``tau_max`` on the first and the last joint (by 15 % and 67 %);
    the torque the sim reports on ``joint_states`` must stay within ``tau_max``.

    :param probe: :class:`Probe` on a stack holding at least the sim
    :param pub: optional publisher of ``effort_controller/commands``
    :returns: one row ``{input, produced, ok}``
    """
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ..ros import base_node as bn
    from ..ros import msgs
    node = probe.node
    robot = probe.robot
    tau_max = np.asarray(robot.tau_max, dtype=float)
    pub = pub or node.create_publisher(Float64MultiArray, 'effort_controller/commands',
                                       bn.QOS_RELIABLE)
    efforts = []

    def on_js(m):
        if len(efforts) < 20000:
            lookup = dict(zip(m.name, m.effort))
            efforts.append([lookup.get(j, 0.0) for j in robot.joints])
    node.create_subscription(JointState, 'joint_states', on_js, bn.QOS_SENSOR)
    n0 = (probe.diag('sim') or {}).get('clipped_commands', 0)
    tau = np.zeros(robot.n_joints)
    tau[0], tau[-1] = 1.15 * tau_max[0], 1.67 * tau_max[-1]
    tau = [round(float(v), 2) for v in tau]
    last = [0.0]

    def resend():
        if time.monotonic() - last[0] > 0.2:
            msg = Float64MultiArray()
            msg.data = tau
            pub.publish(msg)
            last[0] = time.monotonic()

    def counted():
        resend()
        d = probe.diag('sim')
        return d is not None and d.get('clipped_commands', 0) > n0 and d.get('clipped_steps', 0)
    probe.wait(counted, 30.0)
    d = probe.diag('sim') or {}
    peak = np.max(np.abs(np.array(efforts)), axis=0) if efforts else np.zeros(robot.n_joints)
    within = bool(np.all(peak <= tau_max + 1e-9))
    line = (log_events(probe.stack, 'sim', 'torque command beyond') or [(0, None)])[-1][1]
    return {'input': f'effort_controller/commands {tau} (beyond tau_max {tau_max[0]:g} / '
                     f'{tau_max[-1]:g} N*m)',
            'produced': f'sim: "{line}"; clipped_commands {d.get("clipped_commands")}, '
                        f'clipped_steps {d.get("clipped_steps")}; applied |tau| peak '
                        f'{np.round(peak, 2).tolist()}',
            'ok': d.get('clipped_commands', 0) > n0 and within and line is not None}


# --------------------------------------------------------------------------------------------
# The hmppi faults command.

def print_rows(rows, out=sys.stdout):
    """Print bad-input rows as ``[ok|FAIL] input -> produced``.

    :param rows: ``[{input, produced, ok}]``
    :param out: stream
    """
    for r in rows:
        out.write(f'[{"ok" if r["ok"] else "FAIL"}] {r["input"]}\n        -> {r["produced"]}\n')


def main(argv=None):
    """Entry point of ``hmppi faults``: run every scenario on a fresh stack, print figures."""
    from ..core.config import config_path
    from ..stack.launch import Observer, Stack
    p = argparse.ArgumentParser(prog='hmppi faults', description=(
        'Fault injection on a fresh three-node stack (fixed base): bad start-up parameters, '
        'bad input, the controller and the planner killed mid-motion, the simulator '
        'restarted. With --fuzz S: instead, S seconds of random messages on every topic and '
        'service the nodes take, then a goal must be reached. Prints what each produced; '
        'exit 0 when every check passed.'))
    p.add_argument('--fuzz', type=float, metavar='S',
                   help='fuzz for S wall seconds (hmppi_ros.tools.fuzz) instead of the '
                        'scenarios')
    p.add_argument('--seed', type=int, default=0, help='fuzz random seed')
    p.add_argument('--rate', type=float, default=100.0,
                   help='fuzz messages and service calls per second, all targets together')
    p.add_argument('--skip-target', action='append', default=[], metavar='NAME',
                   help='a topic or service the fuzz leaves out (repeatable), e.g. /clock')
    p.add_argument('--config', default='fixed',
                   help='stack config: fixed, mobile, iiwa or a params file (fuzz only; the '
                        'scenarios need a fixed base)')
    p.add_argument('--domains', type=int, nargs=2, default=(0, 101), metavar=('LO', 'HI'),
                   help='ROS_DOMAIN_IDs to lease the stack\'s own domain from')
    p.add_argument('--json', help='also write the results to this file')
    p.add_argument('--log-dir', help='node logs (default: a temporary folder)')
    p.add_argument('--skip', action='append', default=[],
                   choices=('startup', 'inputs', 'controller', 'planner', 'sim'),
                   help='leave a part out (repeatable)')
    args = p.parse_args(argv)
    if args.fuzz is not None and not args.fuzz > 0:
        p.error('--fuzz must be > 0 seconds')
    if not args.rate > 0:
        p.error('--rate must be > 0')
    log_dir = Path(args.log_dir or tempfile.mkdtemp(prefix='hmppi_faults_'))
    # Our own participant discovers on this machine only, like the stack (ros_env).
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_STATIC_PEERS', None)
    params = config_path(args.config)
    if args.fuzz is None and stack_robot(params).mobile:
        p.error('the fault scenarios need a fixed-base config (--fuzz runs on any)')
    result = {'log_dir': str(log_dir)}
    ok = True
    stack = Stack(params, log_dir / 'stack', domain_range=tuple(args.domains)).start()
    obs = Observer(stack.domain_id, 'hmppi_faults')
    try:
        probe = Probe(stack, obs)
        if args.fuzz is not None:
            from . import fuzz
            probe.up(timeout=240.0)
            res = fuzz.fuzz(probe, args.fuzz, seed=args.seed, rate=args.rate,
                            skip=args.skip_target, out=print)
            fuzz.report(res)
            result['fuzz'] = res
            ok = res['ok']
        else:
            ok = _scenarios(args, stack, probe, params, result)
        dead = stack.dead()
        result['dead_at_end'] = dead
        ok &= not dead
    finally:
        obs.close()
        result['exit_codes'] = stack.stop()
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2, default=_plain))
    print(f'exit codes {result["exit_codes"]}; logs in {log_dir}')
    return 0 if ok else 1


def _scenarios(args, stack, probe, params, result):
    """The fault scenarios of ``hmppi faults``; return True when every row passed."""
    ok = True
    if 'startup' not in args.skip:
        rows = bad_startups(stack.env, params)
        print('== bad start-up parameters')
        print_rows(rows)
        result['startup'] = rows
        ok &= all(r['ok'] for r in rows)
    probe.up()
    if 'inputs' not in args.skip:
        print('== bad input to the running stack')
        rows = bad_inputs(probe, out=sys.stdout)
        result['inputs'] = rows
        ok &= all(r['ok'] for r in rows)
    configured, ready = two_goals(params)

    def controller():
        # Towards the configured goal, so that the restarted planner later has a way to go.
        probe.send_goal(configured)
        probe.until_goal(configured)
        probe.until_moving()
        return kill_controller(probe)

    for key, title, fn in (
            ('controller', 'controller killed mid-motion', controller),
            ('planner', 'planner killed mid-motion', lambda: kill_planner(probe, goal=ready)),
            ('sim', 'simulator killed and restarted', lambda: restart_sim(probe))):
        if key in args.skip:
            continue
        figures = fn()
        print(f'== {title}')
        for k, v in figures.items():
            print(f'  {k}: {_fmt(v)}')
        result[key] = figures
    return ok


def _fmt(v):
    if isinstance(v, float):
        return f'{v:.4g}'
    if isinstance(v, (list, np.ndarray)):
        return '[' + ', '.join(_fmt(float(x)) for x in v) + ']'
    return str(v)


def _plain(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return str(v)


if __name__ == '__main__':
    raise SystemExit(main())
