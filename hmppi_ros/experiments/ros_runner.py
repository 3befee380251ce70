"""Run experiment trials over the real three-node ROS 2 stack (``hmppi experiment ... --ros``).

Each trial starts ``hmppi_sim``, ``hmppi_planner`` and (hierarchical) ``hmppi_controller`` as
subprocesses in a private ROS domain (:mod:`hmppi_ros.stack.launch`, as ``scripts/run.sh``
does), with the same parameter file as the lock-step runner. The planner's default goal is set
to the start hand pose so the arm holds still while the stack comes up; once the nodes publish,
the trial's goal is sent on ``goal_pose`` and its arrival (sim time) starts the trial clock.
Pushes go through the sim's ``~/push`` service (parameters ``push.*`` set first). An observer
node records ``ee_pose`` (the sampling of the series), ``joint_states``, ``odom``,
``reference_trajectory``, ``effort_controller/commands`` and ``/diagnostics``; the series is
scored with the same code as the lock-step runner, so results.json means the same thing.

Differences from the lock-step runner, by nature of a real-time stack: the series is sampled at
the ``ee_pose`` rate (100 Hz), push start times are when the sim answered the service call (a
few ms late), compute times are the nodes' own 1 Hz diagnostics (median per window), and no
snapshots can be rendered (the world lives in another process).
"""

import math
from pathlib import Path
import tempfile
import time

import numpy as np
import yaml

from ..core.config import to_params
from ..core.rotations import matrix_to_quat
from . import metrics
from .lockstep import reference_deviation, TrialRecord, TrialRunner

STARTUP_TIMEOUT = 120.0   # wall s: torch import + discovery on a loaded 2-core machine
WALL_FACTOR = 20.0        # give up when sim time runs this much slower than wall time


def nest(flat):
    """Turn ``{dotted: value}`` into nested dicts (the ROS params-file layout).

    :param flat: flat dict
    """
    out = {}
    for key, value in flat.items():
        d = out
        *path, last = key.split('.')
        for p in path:
            d = d.setdefault(p, {})
        d[last] = value
    return out


class RosRunner(TrialRunner):
    """Goal-reaching trials over the ROS stack; same interface as :class:`LockstepRunner`.

    :param config: ``fixed``, ``mobile``, ``iiwa`` or a ROS parameter YAML file
    :param mode: ``hierarchical``, ``single_level`` or ``single_level_1khz``
    :param overrides: ``{node_name: {param: value}}``
    :param seed: base seed
    :param log_dir: folder for the node logs (default: a temporary folder)
    """

    def __init__(self, config='fixed', mode='hierarchical', overrides=None, seed=0,
                 log_dir=None):
        super().__init__(config, mode, overrides, seed)
        self._tmp = tempfile.TemporaryDirectory(prefix='hmppi_ros_exp_')
        self.log_dir = Path(log_dir or self._tmp.name)
        self.start_pose = self._start_pose()

    def close(self):
        """Remove the temporary folder."""
        self._tmp.cleanup()

    def _start_pose(self):
        """Hand pose at the initial state: the planner's goal until the trial's goal is sent."""
        import torch

        q = torch.as_tensor([self.sim_cfg.initial_q], dtype=torch.float64)
        base = (torch.as_tensor([self.sim_cfg.initial_base], dtype=torch.float64)
                if self.mobile else None)
        p, r = self.kinematics().forward(q, base)
        return p[0].numpy(), matrix_to_quat(r[0].numpy())

    def params_file(self, trial_index):
        """Write the parameter file of one trial (config + overrides + mode + seeds).

        :param trial_index: trial index (seeds)
        :returns: the path
        """
        seed = self.seed + int(trial_index)
        sim = to_params(self.sim_cfg)
        sim.update({'gui': False, 'real_time': True})
        if self.mode == 'single_level':
            # The planner's torques come every 1/rate s: the sim must hold them that long
            # (its command_timeout otherwise switches to holding after 50 ms), as run.sh does.
            sim['command_timeout'] = max(sim['command_timeout'], 2.5 / self.planner_cfg.rate)
        elif self.mode == 'single_level_1khz':
            # The sim tracks the planner's reference itself at every step (no controller), with
            # the planner's bandwidth as the lock-step runner uses; references come at 10 Hz.
            sim.update({'track_reference': True,
                        'track_bandwidth': float(self.planner_cfg.pd_bandwidth),
                        'command_timeout': max(sim['command_timeout'],
                                               2.5 / self.planner_cfg.rate)})
        planner = to_params(self.planner_cfg)
        pos, quat = self.start_pose
        planner.update({'mode': self.mode, 'seed': seed, 'goal_position': pos.tolist(),
                        'goal_orientation': quat.tolist(), 'use_sim_time': True})
        ctrl = to_params(self.ctrl_cfg)
        ctrl.update({'seed': seed + 10007, 'use_sim_time': True})
        data = {'hmppi_sim': {'ros__parameters': nest(sim)},
                'hmppi_planner': {'ros__parameters': nest(planner)},
                'hmppi_controller': {'ros__parameters': nest(ctrl)}}
        path = self.log_dir / f'params_{trial_index}.yaml'
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        return path

    # ----------------------------------------------------------------------------------------
    def run(self, goal, timeout=10.0, trial_index=0, settle=0.3, stop_on_reach=True,
            snapshot_every=None, snapshot_dir=None, camera=None, on_tick=None):
        """Run one trial on a fresh stack; see :meth:`LockstepRunner.run`.

        Snapshots are not available over ROS (the world is in the sim process).

        :param goal: :class:`~hmppi_ros.experiments.goals.Goal`
        :param timeout: sim seconds (the goal's own timeout wins)
        :param trial_index: index used for seeds and log folders
        :param settle: sim seconds recorded after the goal is reached
        :param stop_on_reach: end once reached (plus ``settle``) and all pushes are done
        :param snapshot_every: ignored
        :param snapshot_dir: ignored
        :param camera: ignored
        :param on_tick: ignored
        :returns: :class:`TrialRecord`
        """
        from ..stack.launch import Stack
        timeout = float(goal.timeout if goal.timeout is not None else timeout)
        nodes = ('sim', 'planner') + (('controller',) if self.mode == 'hierarchical' else ())
        wall0 = time.perf_counter()
        stack = Stack(self.params_file(trial_index), self.log_dir / f'trial_{trial_index}',
                      nodes=nodes)
        stack.start()
        try:
            rec = _Trial(self, stack, goal, timeout, settle, stop_on_reach).run()
        finally:
            stack.stop()
        rec.info['wall_s'] = time.perf_counter() - wall0
        rec.info['logs'] = str(self.log_dir / f'trial_{trial_index}')
        rec.info.update(sim_collisions(rec.info.get('diagnostics', {}),
                                       bool(self.sim_cfg.world_file)))
        return rec


def sim_collisions(diagnostics, world):
    """The trial's ``collisions`` and ``min_clearance_m`` from the sim's ``/diagnostics``.

    The sim counts forbidden contact steps and the nearest approach since its start (a fresh
    stack per trial); the newest 1 Hz report seen in the trial is used, so up to a second of
    the trial's end may be missing. Without a world there is nothing to count (0 and None, as
    in lock-step); with one but no report carrying the counts, both are None (not measured).

    :param diagnostics: merged :func:`~hmppi_ros.ros.msgs.diagnostics_dict` values
    :param world: whether the trial had a world file
    :returns: ``{'collisions': int | None, 'min_clearance_m': float | None}``
    """
    if not world:
        return {'collisions': 0, 'min_clearance_m': None}
    sim = next((v for k, v in diagnostics.items() if k.startswith('hmppi_sim')), {})
    count, clear = sim.get('collisions'), sim.get('min_clearance_m')
    number = isinstance(clear, (int, float)) and not isinstance(clear, bool)
    return {'collisions': int(count) if isinstance(count, (int, float)) else None,
            'min_clearance_m': float(clear) if number and math.isfinite(clear) else None}


class _Trial:
    """One trial's observer: subscriptions, goal, pushes, and the recorded series."""

    def __init__(self, runner, stack, goal, timeout, settle, stop_on_reach):
        self.r = runner
        self.stack = stack
        self.goal = goal
        self.timeout = timeout
        self.settle = settle
        self.stop_on_reach = stop_on_reach
        self.now = None
        self.js = None
        self.odom = None
        self.ref = None
        self.samples = []       # (t, pos, quat, q, qd, effort, base, ref_q, ref_base)
        self.commands = []      # (sim t, wall t): sim t of the take, wall t of the receipt
        self.references = 0
        self.diags = []
        self.clock_msgs = 0
        self.js_reader = None   # joint_states, taken at each 100 Hz ee_pose (not 1 kHz calls)
        self.cmd_reader = None  # effort_controller/commands, taken there too (not 500 calls)

    # ------------------------------------------------------------------ callbacks
    def on_clock(self, msg):
        from ..ros import msgs
        self.now = msgs.to_sec(msg.clock)
        self.clock_msgs += 1

    def on_odom(self, msg):
        self.odom = msg

    def on_ref(self, msg):
        from ..ros import msgs
        try:
            r = self.r.robot
            self.ref = msgs.trajectory_to_reference(msg, r.joints, r.base_joint_names)
            self.references += 1
        except ValueError:
            pass

    def take_commands(self):
        """Record the torque commands received since the last take (at 100 Hz, not 500)."""
        if self.cmd_reader is None:
            return
        for _, info in self.cmd_reader.take_all_with_info():
            self.commands.append((self.now, info['received_timestamp'] * 1e-9))

    def on_diag(self, msg):
        from ..ros import msgs
        self.diags.append((self.now, msgs.diagnostics_dict(msg)))

    def on_pose(self, msg):
        from ..ros import msgs
        self.take_commands()
        js = self.js_reader.take() if self.js_reader is not None else None
        if js is not None:
            self.js = js
        if self.js is None:
            return
        t = msgs.to_sec(msg.header.stamp)
        pos, quat = msgs.pose_arrays(msg)
        q, qd, effort = msgs.joint_state_arrays(self.js, self.r.robot.joints)
        base = np.zeros(3)
        if self.r.mobile and self.odom is not None:
            base = np.asarray(msgs.odometry_arrays(self.odom)[0], dtype=float)
        ref_q, ref_base = np.asarray(q, float), base
        if self.ref is not None:
            rq, _, _, rb = self.ref.sample(t)
            ref_q = rq
            ref_base = base if rb is None else rb
        self.samples.append((t, pos, quat, q, qd, effort, base, ref_q, ref_base))

    # ------------------------------------------------------------------ the trial
    def run(self):
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from trajectory_msgs.msg import JointTrajectory
        from diagnostic_msgs.msg import DiagnosticArray

        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        from ..ros import base_node as bn
        from ..ros import msgs
        from ..ros.intake import Intake
        from ..stack.launch import Observer
        obs = Observer(self.stack.domain_id, 'hmppi_experiment')
        node = obs.node
        # The observer shares the machine with the stack it measures: a Python callback per
        # 1 kHz joint_states would cost it ~10 % of a core; the newest one per pose suffices.
        intake = Intake(node)
        try:
            node.create_subscription(Clock, '/clock', self.on_clock, bn.QOS_SENSOR)
            self.js_reader = intake.reader(JointState, 'joint_states', bn.QOS_SENSOR)
            node.create_subscription(PoseStamped, 'ee_pose', self.on_pose, bn.QOS_RELIABLE)
            if self.r.mobile:
                node.create_subscription(Odometry, 'odom', self.on_odom, bn.QOS_SENSOR)
            node.create_subscription(JointTrajectory, 'reference_trajectory', self.on_ref,
                                     bn.QOS_RELIABLE)
            # Deep enough for 1 kHz commands over six 100 Hz ee_pose periods.
            self.cmd_reader = intake.reader(
                Float64MultiArray, 'effort_controller/commands',
                QoSProfile(depth=64, history=HistoryPolicy.KEEP_LAST,
                           reliability=ReliabilityPolicy.RELIABLE))
            node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag,
                                     bn.QOS_RELIABLE)
            goal_pub = node.create_publisher(PoseStamped, 'goal_pose', bn.QOS_RELIABLE)
            # Up means: time flows, the hand pose arrives, torques are being sent (in
            # single_level_1khz the sim tracks the references itself: they are sent) and the
            # planner listens for goals.
            tracked = self.r.mode == 'single_level_1khz'
            up = obs.spin_until(lambda: (self.now is not None and len(self.samples) > 5
                                         and (self.references > 0 if tracked
                                              else len(self.commands) > 5)
                                         and goal_pub.get_subscription_count() > 0),
                                STARTUP_TIMEOUT, self.stack)
            if not up:
                raise RuntimeError(f'ROS stack did not come up within {STARTUP_TIMEOUT:.0f} s\n'
                                   f'{self.stack.logs()}')
            return self._trial(obs, goal_pub, msgs)
        finally:
            intake.close()
            self.js_reader = self.cmd_reader = None
            obs.close()

    def _trial(self, obs, goal_pub, msgs):
        goal = self.goal
        g_pos = np.asarray(goal.position, float)
        g_quat = np.asarray(goal.orientation, float)
        g_quat = g_quat / np.linalg.norm(g_quat)
        # The trial's clock starts when the goal is published (its arrival, a few ms later).
        t_goal = self.now
        goal_pub.publish(msgs.pose_stamped(msgs.to_stamp(t_goal), g_pos, g_quat))
        first = len(self.samples)
        first_cmd = len(self.commands)
        first_diag = len(self.diags)
        first_refs = self.references
        first_clock = self.clock_msgs
        pending = sorted(goal.pushes, key=lambda p: p.time)
        windows = []
        futures = []
        wall_start = time.monotonic()
        stop_at = None
        ok_since = None
        last_push_end = max([0.0] + [p.time + p.duration for p in pending])
        while True:
            obs.executor.spin_once(timeout_sec=0.01)
            if self.stack.dead():
                raise RuntimeError(f'node(s) died: {self.stack.dead()}\n{self.stack.logs()}')
            t = self.now - t_goal
            while pending and t >= pending[0].time:
                p = pending.pop(0)
                futures.append((p, self._push(obs, p)))
            for item in list(futures):
                p, fut = item
                if fut is None or fut.done():
                    futures.remove(item)
                    start = self.now - t_goal
                    windows.append((start, start + p.duration))
            if len(self.samples) > first:
                s = self.samples[-1]
                pe = float(np.linalg.norm(s[1] - g_pos))
                oe = float(metrics.quat_angle(s[2], g_quat))
                ts = s[0] - t_goal
                if pe < metrics.POSITION_TOLERANCE and oe < metrics.ORIENTATION_TOLERANCE:
                    ok_since = ts if ok_since is None else ok_since
                else:
                    ok_since = None
                if (self.stop_on_reach and stop_at is None and ok_since is not None
                        and ok_since >= last_push_end and ts - ok_since >= metrics.HOLD_TIME):
                    stop_at = ts + self.settle
            if t >= self.timeout or (stop_at is not None and t >= stop_at):
                break
            if time.monotonic() - wall_start > WALL_FACTOR * self.timeout + 30.0:
                break
        return self._record(t_goal, first, first_cmd, first_diag, first_refs, first_clock,
                            windows)

    def _push(self, obs, push):
        """Set ``push.*`` on the sim and call its ``~/push`` service (returns the future)."""
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        from std_srvs.srv import Trigger
        pc = AsyncParameterClient(obs.node, '/hmppi_sim')
        pc.wait_for_services(timeout_sec=5.0)
        params = [Parameter('push.force', Parameter.Type.DOUBLE_ARRAY,
                            [float(v) for v in push.force]),
                  Parameter('push.torque', Parameter.Type.DOUBLE_ARRAY,
                            [float(v) for v in push.torque]),
                  Parameter('push.duration', Parameter.Type.DOUBLE, float(push.duration)),
                  Parameter('push.link', Parameter.Type.STRING, self.r.push_link(push))]
        fut = pc.set_parameters(params)
        obs.spin_until(fut.done, 5.0)
        if not hasattr(self, '_push_client'):
            self._push_client = obs.node.create_client(Trigger, '/hmppi_sim/push')
            obs.spin_until(self._push_client.service_is_ready, 5.0)
        return self._push_client.call_async(Trigger.Request())

    def _record(self, t_goal, first, first_cmd, first_diag, first_refs, first_clock, windows):
        """Assemble the :class:`TrialRecord` from what the observer saw."""
        r = self.r
        rows = [s for s in self.samples[first:] if s[0] >= t_goal - 1e-9]
        if not rows:
            raise RuntimeError('no ee_pose received during the trial')
        cols = list(zip(*rows))
        series = {'t': np.asarray(cols[0]) - t_goal, 'ee_pos': np.asarray(cols[1], float),
                  'ee_quat': np.asarray(cols[2], float), 'q': np.asarray(cols[3], float),
                  'qd': np.asarray(cols[4], float), 'tau': np.asarray(cols[5], float),
                  'base': np.asarray(cols[6], float), 'ref_q': np.asarray(cols[7], float),
                  'ref_base': np.asarray(cols[8], float)}
        g_pos = np.asarray(self.goal.position, float)
        g_quat = np.asarray(self.goal.orientation, float)
        series['pos_err'] = np.linalg.norm(series['ee_pos'] - g_pos, axis=1)
        series['ori_err'] = metrics.quat_angle(series['ee_quat'], g_quat)
        series['ref_dev'] = reference_deviation(r.kinematics(), series, r.mobile)
        series['push'] = np.asarray([any(a <= t < b for a, b in windows) for t in series['t']])
        cmds = [(ts - t_goal, w) for ts, w in self.commands[first_cmd:] if ts is not None]
        action_t = np.asarray([c[0] for c in cmds])
        wall = np.asarray([c[1] for c in cmds])
        planner_ms, ctrl_ms = [], []
        for _, d in self.diags[first_diag:]:
            for name, values in d.items():
                v = values.get('compute_ms_p50')
                if v is None:
                    continue
                (planner_ms if 'planner' in name else ctrl_ms if 'controller' in name
                 else []).append(float(v))
        last = {}
        for _, d in self.diags[first_diag:]:
            last.update(d)
        period = 1.0 / (r.ctrl_cfg.rate if r.mode == 'hierarchical' else r.planner_cfg.rate)
        base_ms = ctrl_ms if r.mode == 'hierarchical' else planner_ms
        info = {'gains': {'command_period_s': period}, 'runner': 'ros',
                'action_interval_wall_ms': (float(np.mean(np.diff(wall)) * 1e3)
                                            if len(wall) > 1 else None),
                'sample_rate_hz': (len(rows) / max(series['t'][-1], 1e-9)
                                   if len(rows) > 1 else None),
                'clock_msgs': self.clock_msgs - first_clock,
                'diagnostics': last}
        sim_time = float(series['t'][-1])
        ticks = {'physics': int(round(sim_time / r.dt)),
                 'planner': (len(cmds) if r.mode == 'single_level'
                             else self.references - first_refs),
                 'controller': len(cmds) if r.mode == 'hierarchical' else 0}
        return TrialRecord(
            mode=r.mode, goal=self.goal, seed=r.seed, dt=float(np.median(np.diff(series['t'])))
            if len(rows) > 1 else r.dt, series=series, planner_ms=np.asarray(planner_ms),
            controller_ms=np.asarray(ctrl_ms), torque_ms=np.zeros(len(base_ms)),
            planner_cpu_ms=np.zeros(0), controller_cpu_ms=np.zeros(0), action_times=action_t,
            ticks=ticks, push_windows=windows, snapshots=[], info=info)
