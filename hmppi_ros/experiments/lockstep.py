"""Lock-step runner: world, planner and controller in one process on sim time.

Each component runs at its configured rate on integer divisors of the physics rate (1 kHz
physics, planner every ``physics_rate / planner.rate`` steps, controller every
``physics_rate / controller.rate`` steps). Between command updates the torque is held, the
zero-order hold the deployed stack has. A tick's order is: apply the pushes that start now,
plan (when due), control (when due), compute the torque, step the physics, record.

Three modes (DESIGN §7):

- ``hierarchical``: planner -> reference (10 Hz) -> Energy-MPPI controller (200 Hz) -> computed
  torque stable for the controller's period (:func:`make_computed_torque`).
- ``single_level``: the report's STORM baseline: one torque per planner period (10 Hz), held.
  Eq. 1 sees :func:`~hmppi_ros.core.tracking.held_command`: the plan at the state's time as the
  desired state and the plan's mean acceleration over the hold as the feed-forward; gains
  stable for that zero-order hold of one planner period (:func:`make_computed_torque` at
  ``1 / planner.rate``, about 3 rad/s of bandwidth with the default margin).
- ``single_level_1khz``: STORM as on a real Franka: the planner's reference is tracked by eq. 1
  refreshed at every physics step (:class:`~hmppi_ros.core.tracking.TrajectoryTracker`), gains
  for that 1 ms refresh (:func:`make_computed_torque` at the physics period, the planner's
  ``pd_bandwidth``), the same gravity handling; no Energy-MPPI.

Wall-clock compute time of every planner/controller/torque call is recorded separately from sim
time, so the physics results are deterministic for a seed whatever the machine load.
"""

from dataclasses import dataclass, field
import math
import time
from typing import Callable, Optional

import numpy as np

from ..core.config import ConfigError, from_params, load_all, NODE_CONFIGS, robot_of, to_params
from . import metrics
from ..core.tracking import TrajectoryTracker

MODES = ('hierarchical', 'single_level', 'single_level_1khz')
#: s after a hold's start from which ``settled_max_error_m`` watches the position error
SETTLE_S = 1.0


def merge_params(base, override):
    """Merge a nested override dict into a flat ``{dotted: value}`` dict.

    :param base: flat parameter dict
    :param override: nested or dotted dict
    """
    from ..core.config import flatten
    out = dict(base)
    out.update(flatten(override or {}))
    return out


def parse_overrides(items):
    """Turn ``node.param=value`` strings into ``{node: {param: value}}``.

    :param items: list of strings
    :raises ValueError: on a malformed item
    """
    import yaml
    out = {}
    for item in items:
        key, sep, value = item.partition('=')
        node, dot, param = key.partition('.')
        if not sep or not dot or not param:
            raise ValueError(f'--set {item!r}: expected NODE.PARAM=VALUE, e.g. '
                             'hmppi_planner.rate=20')
        out.setdefault(node, {})[param] = yaml.safe_load(value)
    return out


def load_configs(config='fixed', overrides=None):
    """Load the sim, planner and controller configs from one file, with validated overrides.

    :param config: ``fixed``, ``mobile``, ``iiwa`` or a path to a ROS parameter YAML file
    :param overrides: ``{node_name: {param: value}}`` applied on top of the file
    :returns: ``(SimConfig, PlannerConfig, ControllerConfig)``
    """
    from ..core.config import config_path
    path = config_path(config)
    cfgs = list(load_all(path))
    overrides = overrides or {}
    unknown = set(overrides) - set(NODE_CONFIGS)
    if unknown:
        raise ConfigError(f'overrides: unknown node(s) {", ".join(sorted(unknown))}')
    for i, node in enumerate(('hmppi_sim', 'hmppi_planner', 'hmppi_controller')):
        if node in overrides:
            params = merge_params(to_params(cfgs[i]), overrides[node])
            cfgs[i] = from_params(NODE_CONFIGS[node], params, f'{path} + overrides')
    robots = {c.robot for c in cfgs}
    if len(robots) > 1:
        raise ConfigError(f'{path}: the nodes name different robots ({", ".join(sorted(robots))})')
    return tuple(cfgs)


def hand_kinematics(robot, arm_mount=None):
    """Float64 forward kinematics of a robot's hand (the reference deviation, start poses).

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription`
    :param arm_mount: ``(3,)`` arm base in the base frame (mobile); default the description's
    """
    import torch

    from ..core.robot import ArmKinematics
    return ArmKinematics(robot, dtype=torch.float64, arm_mount=arm_mount)


class TrialRunner:
    """What every trial runner shares: configs, mode, seed, the robot and its hand FK.

    :param config: ``fixed``, ``mobile``, ``iiwa`` or a ROS parameter YAML file (the nodes')
    :param mode: ``hierarchical``, ``single_level`` or ``single_level_1khz``
    :param overrides: ``{node_name: {param: value}}`` applied on top of the file
    :param seed: base seed
    """

    def __init__(self, config='fixed', mode='hierarchical', overrides=None, seed=0):
        if mode not in MODES:
            raise ValueError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
        self.mode = mode
        self.seed = int(seed)
        self.sim_cfg, self.planner_cfg, self.ctrl_cfg = load_configs(config, overrides)
        self.planner_cfg.mode = mode
        self.robot = robot_of(self.sim_cfg)
        self.mobile = self.robot.mobile
        self.dt = 1.0 / self.sim_cfg.physics_rate
        self._kin = None

    def kinematics(self):
        """FK used to put the joint-space reference into EE space (float64, lazy)."""
        if self._kin is None:
            self._kin = hand_kinematics(self.robot, self.planner_cfg.arm_mount)
        return self._kin

    def push_link(self, push):
        """Return the link a push acts on (an empty ``link`` is the robot's end effector).

        :param push: :class:`~hmppi_ros.experiments.goals.Push`
        """
        return push.link or self.robot.ee_link


def tick_divisor(physics_rate, rate, what):
    """Return ``physics_rate / rate`` as an integer, or raise if it is not one.

    :param physics_rate: physics steps per second, Hz
    :param rate: component rate, Hz
    :param what: component named in the error
    """
    ratio = physics_rate / rate
    div = int(round(ratio))
    if div < 1 or abs(ratio - div) > 1e-6 * ratio:
        raise ConfigError(f'{what} rate {rate} Hz is not an integer divisor of the physics rate '
                          f'{physics_rate} Hz')
    return div


@dataclass
class TrialRecord:
    """Everything one lock-step trial recorded; ``series`` holds per-physics-step arrays.

    Series keys: ``t`` (s), ``ee_pos`` (N,3), ``ee_quat`` (N,4), ``pos_err`` (m), ``ori_err``
    (rad), ``q``, ``qd`` (N,n), ``tau`` (N,n, applied over the step), ``base`` (N,3; fixed base:
    zeros), ``ref_q`` (N,n) and ``ref_base`` (N,3): the reference in force at each step,
    ``ref_dev`` (m): EE distance to the reference's EE position, ``push`` (bool: a wrench acts).
    """

    mode: str
    goal: object
    seed: int
    dt: float
    series: dict
    planner_ms: np.ndarray
    controller_ms: np.ndarray
    torque_ms: np.ndarray
    planner_cpu_ms: np.ndarray
    controller_cpu_ms: np.ndarray
    action_times: np.ndarray
    ticks: dict
    push_windows: list
    snapshots: list = field(default_factory=list)
    info: dict = field(default_factory=dict)
    result: dict = field(default_factory=dict)

    def action_compute_ms(self):
        """Wall time to produce one torque command, ms.

        ``single_level``: planner step + torque; ``single_level_1khz``: the tracker's torque
        (every physics step; the planner's step is in ``planner_ms``); ``hierarchical``:
        controller step + torque.
        """
        if self.mode == 'single_level_1khz':
            return self.torque_ms
        base = self.planner_ms if self.mode == 'single_level' else self.controller_ms
        n = min(len(base), len(self.torque_ms))
        return base[:n] + self.torque_ms[:n]

    def metrics(self, pos_tol=metrics.POSITION_TOLERANCE,
                ori_tol=metrics.ORIENTATION_TOLERANCE, hold=metrics.HOLD_TIME):
        """Score the trial (the ``results.json`` entry, without the goal fields).

        :param pos_tol: reached position tolerance, m
        :param ori_tol: reached orientation tolerance, rad
        :param hold: reached hold time, s
        """
        s = self.series
        t = s['t']
        # A trial with pushes only counts a hold that starts after the last push ended:
        # reaching the goal before being knocked off it is not success.
        t_from = max([0.0] + [end for _, end in self.push_windows])
        ok = (s['pos_err'] < pos_tol) & (s['ori_err'] < ori_tol)
        start = metrics.hold_start(t, ok, hold, t_from=t_from)
        success = start is not None
        recov = [metrics.recovery_time(t, s['ref_dev'], a, b) for a, b in self.push_windows]
        regain = [metrics.regain_time(t, s['pos_err'], a, b) for a, b in self.push_windows]
        # Deviation from the reference after a push's start (the push's effect) and overall.
        dev_after = [float(s['ref_dev'][t >= a].max()) for a, _ in self.push_windows
                     if np.any(t >= a)]
        compute = self.action_compute_ms()
        intervals = np.diff(self.action_times) * 1000.0
        out = {
            'mode': self.mode,
            'seed': self.seed,
            'success': bool(success),
            'time_to_goal_s': None if start is None else float(start),
            'final_position_error_m': float(s['pos_err'][-1]),
            'final_orientation_error_rad': float(s['ori_err'][-1]),
            'min_position_error_m': float(s['pos_err'].min()),
            # Holding (issue 15): the largest position error from the start of the hold that
            # counted as reached to the end of the trial (run ``--settle S`` to watch S s).
            'held_max_error_m': (None if start is None
                                 else float(s['pos_err'][t >= start].max())),
            'held_s': None if start is None else float(t[-1] - start),
            # The same once settled: from SETTLE_S after the hold's start (the hold starts at
            # up to pos_tol, 1 cm; issue 15 asks for 5 mm over 5 s: run --settle 6).
            'settled_max_error_m': (None if start is None or t[-1] < start + SETTLE_S
                                    else float(s['pos_err'][t >= start + SETTLE_S].max())),
            'max_deviation_m': float(s['ref_dev'].max()),
            'max_deviation_after_push_m': max(dev_after) if dev_after else None,
            'recovery_time_s': (None if not recov or any(r is None for r in recov)
                                else float(max(recov))),
            'recovered': bool(recov) and all(r is not None for r in recov),
            'regain_time_s': (None if not regain or any(r is None for r in regain)
                              else float(max(regain))),
            'compute_ms_median': float(np.median(compute)) if len(compute) else None,
            'compute_ms_mean': float(np.mean(compute)) if len(compute) else None,
            'compute_ms_p95': float(np.percentile(compute, 95)) if len(compute) else None,
            'planner_ms_median': _median(self.planner_ms),
            'controller_ms_median': _median(self.controller_ms),
            'planner_cpu_ms_median': _median(self.planner_cpu_ms),
            'controller_cpu_ms_median': _median(self.controller_cpu_ms),
            'torque_ms_median': _median(self.torque_ms),
            'action_interval_ms': float(np.mean(intervals)) if len(intervals) else None,
            'goal_distance_m': float(np.linalg.norm(np.asarray(self.goal.position)
                                                    - s['ee_pos'][0])),
            'path_length_m': metrics.path_length(s['ee_pos']),
            'base_path_length_m': metrics.path_length(s['base'][:, :2]),
            'torque_rms': metrics.torque_rms(s['tau']),
            'torque_integral': metrics.torque_integral(t, s['tau']),
            'sim_time_s': float(t[-1] + self.dt),
            'ticks': dict(self.ticks),
        }
        out.update(self.info)
        return out


def _median(x):
    return float(np.median(x)) if len(x) else None


class LockstepRunner(TrialRunner):
    """Run goal-reaching trials of the hierarchical stack or the single-level baseline.

    :param config: ``fixed``, ``mobile``, ``iiwa`` or a ROS parameter YAML file (the nodes')
    :param mode: ``hierarchical``, ``single_level`` or ``single_level_1khz``
    :param overrides: ``{node_name: {param: value}}`` applied on top of the file
    :param seed: base seed; trial ``i`` seeds the planner with ``seed + i`` and the controller
        with ``seed + i + 10007``
    :param latency: ``(command_ms, reference_ms)``, the delays the ROS stack adds (issue 15):
        a torque computed from the state of step ``k`` is applied from step
        ``k + round(command_ms / dt)`` (the controller's compute and the DDS hop; the previous
        torque is held until then), and a reference planned from the state of step ``k``
        reaches the controller (or the 1 kHz tracker) at ``k + round(reference_ms / dt)``
        (the planner's compute and the hop; the very first one is delivered at once, as the
        stack's controller holds the start pose until it has one). Default ``(0, 0)``: ideal,
        every command applied on the state it was computed from.
    """

    def __init__(self, config='fixed', mode='hierarchical', overrides=None, seed=0,
                 latency=None):
        super().__init__(config, mode, overrides, seed)
        rate = self.sim_cfg.physics_rate
        self.plan_div = tick_divisor(rate, self.planner_cfg.rate, 'planner')
        self.ctrl_div = tick_divisor(rate, self.ctrl_cfg.rate, 'controller')
        command_ms, reference_ms = (0.0, 0.0) if latency is None else latency
        if not (math.isfinite(command_ms) and math.isfinite(reference_ms)
                and command_ms >= 0 and reference_ms >= 0):
            raise ValueError(f'latency must be two finite delays >= 0 ms (got {latency})')
        self.command_delay = int(round(command_ms * 1e-3 / self.dt))
        self.reference_delay = int(round(reference_ms * 1e-3 / self.dt))
        # The command delay must not reach the next command: it would be overtaken.
        every = self.ctrl_div if mode == 'hierarchical' else self.plan_div
        if mode != 'single_level_1khz' and self.command_delay >= every:
            raise ValueError(f'latency: a command delay of {command_ms:g} ms is not shorter '
                             f'than the command period ({every * self.dt * 1e3:g} ms)')

    # ----------------------------------------------------------------------------------------
    def make_world(self):
        """Create a fresh simulated world (DIRECT, no GUI)."""
        from ..sim.world import World
        cfg = self.sim_cfg
        cfg.gui = False
        return World(cfg)

    def make_torque_law(self, world, period, cfg):
        """Computed torque (eq. 1 + gravity) stable for a zero-order hold of ``period``.

        :param world: the world (its dynamics model feeds eq. 1)
        :param period: command period, s
        :param cfg: the commanding component's config (controller, or planner if single-level)
        """
        from ..core.computed_torque import make_computed_torque
        return make_computed_torque(world.dynamics_model(), cfg, period)

    # ----------------------------------------------------------------------------------------
    def run(self, goal, timeout=10.0, trial_index=0, settle=0.3, stop_on_reach=True,
            snapshot_every=None, snapshot_dir=None, camera=None,
            on_tick: Optional[Callable] = None):
        """Run one trial from the initial state.

        :param goal: :class:`~hmppi_ros.experiments.goals.Goal` (pushes included)
        :param timeout: sim seconds before giving up (the goal's own timeout wins)
        :param trial_index: index used to derive the trial's seeds
        :param settle: sim seconds to keep running after the goal is reached (for the plots)
        :param stop_on_reach: end the trial once reached (plus ``settle``) and all pushes are done
        :param snapshot_every: render a PNG every this many sim seconds (None: never)
        :param snapshot_dir: folder for the snapshot PNGs
        :param camera: ``render_png`` camera keywords (target, distance, yaw, pitch)
        :param on_tick: optional ``f(k, t)`` called every physics step (tests)
        :returns: :class:`TrialRecord`
        """
        import torch

        from ..core.energy import EnergyController
        from ..core.storm import StormPlanner

        seed = self.seed + int(trial_index)
        torch.manual_seed(seed)
        np.random.seed(seed % (2 ** 32))
        torch.set_num_threads(int(self.planner_cfg.torch_threads))
        self.planner_cfg.seed = seed
        self.ctrl_cfg.seed = seed + 10007
        timeout = float(goal.timeout if goal.timeout is not None else timeout)

        wall0 = time.perf_counter()
        world = self.make_world()
        if snapshot_every and snapshot_dir:
            add_goal_marker(world, goal.position, radius=0.05 if self.mobile else 0.03)
        self._camera = dict(camera or {})
        try:
            planner = StormPlanner(self.planner_cfg)
            controller = EnergyController(self.ctrl_cfg) if self.mode == 'hierarchical' else None
            tracker = None
            if self.mode == 'hierarchical':
                period = self.ctrl_div * self.dt
                law = self.make_torque_law(world, period, self.ctrl_cfg)
            elif self.mode == 'single_level_1khz':
                period = self.dt
                law = self.make_torque_law(world, period, self.planner_cfg)
                tracker = TrajectoryTracker(law)
            else:
                period = self.plan_div * self.dt
                law = self.make_torque_law(world, period, self.planner_cfg)
            if controller is not None and hasattr(controller, 'set_goal'):
                # Goal-aware controller terms (task_pose) need the planner's goal (DESIGN §5).
                controller.set_goal(goal.position, goal.orientation)
            rec = self._loop(world, planner, controller, law, goal, timeout, seed, settle,
                             stop_on_reach, snapshot_every, snapshot_dir, on_tick, tracker,
                             {'kp': law.kp.tolist(), 'kd': law.kd.tolist(),
                              'command_period_s': period})
            rec.info['wall_s'] = time.perf_counter() - wall0
            rec.info.update(collision_fields(world))
            return rec
        finally:
            world.close()

    def _loop(self, world, planner, controller, law, goal, timeout, seed, settle,
              stop_on_reach, snapshot_every, snapshot_dir, on_tick, tracker, gains):
        """Tick the components on sim time; see :meth:`run`.

        ``tracker`` (``single_level_1khz``): a :class:`TrajectoryTracker` refreshed every step.
        """
        goal_pos = np.asarray(goal.position, dtype=float)
        goal_quat = np.asarray(goal.orientation, dtype=float)
        goal_quat = goal_quat / np.linalg.norm(goal_quat)
        planner.set_goal(goal_pos, goal_quat)
        n_max = int(math.ceil(timeout / self.dt - 1e-9))
        pushes = sorted(goal.pushes, key=lambda p: p.time)
        push_steps = [int(round(p.time / self.dt)) for p in pushes]
        push_windows = [(s * self.dt, s * self.dt + p.duration) for s, p in zip(push_steps,
                                                                                pushes)]
        last_push_end = max([0.0] + [b for _, b in push_windows])
        snap_div = None if not snapshot_every else max(1, int(round(snapshot_every / self.dt)))

        nj = self.robot.n_joints
        rec = {k: np.zeros((n_max, w)) for k, w in (
            ('ee_pos', 3), ('ee_quat', 4), ('q', nj), ('qd', nj), ('tau', nj), ('base', 3),
            ('ref_q', nj), ('ref_base', 3))}
        t_rec = np.zeros(n_max)
        push_rec = np.zeros(n_max, dtype=bool)
        planner_ms, ctrl_ms, torque_ms, planner_cpu, ctrl_cpu, action_t = [], [], [], [], [], []
        ticks = {'physics': 0, 'planner': 0, 'controller': 0}
        snapshots = []

        tau = np.zeros(nj)
        twist = np.zeros(3)
        reference = None
        pending_refs, pending_cmds = [], []   # (step due, reference) / (step due, tau, twist)
        ok_since = None
        stop_at = None
        n = 0

        def deliver(ref):
            if controller is not None:
                controller.set_reference(ref)
            elif tracker is not None:
                tracker.set_reference(ref)
            return ref

        for k in range(n_max):
            t = k * self.dt
            for s, p in zip(push_steps, pushes):
                if s == k:
                    world.push(self.push_link(p), p.force, p.torque, p.duration)
            while pending_refs and pending_refs[0][0] <= k:
                reference = deliver(pending_refs.pop(0)[1])
            while pending_cmds and pending_cmds[0][0] <= k:
                _, tau, twist = pending_cmds.pop(0)
            state = world.state()
            new_action = False
            if k % self.plan_div == 0:
                w0, c0 = time.perf_counter(), time.thread_time()
                planner.set_state(state)
                plan = planner.optimize()
                planner_ms.append((time.perf_counter() - w0) * 1000.0)
                planner_cpu.append((time.thread_time() - c0) * 1000.0)
                ticks['planner'] += 1
                if self.reference_delay and reference is not None:
                    pending_refs.append((k + self.reference_delay, plan.reference))
                else:
                    reference = deliver(plan.reference)
                if tracker is not None:
                    cmd = plan.command               # its base twist only
                elif controller is None:
                    # held_command (core/tracking.py): valid when the torque is applied.
                    cmd = plan.command
                    new_action = True
            if controller is not None and k % self.ctrl_div == 0:
                w0, c0 = time.perf_counter(), time.thread_time()
                cmd = controller.step(state)
                ctrl_ms.append((time.perf_counter() - w0) * 1000.0)
                ctrl_cpu.append((time.thread_time() - c0) * 1000.0)
                ticks['controller'] += 1
                new_action = True
            if tracker is not None:
                w0 = time.perf_counter()
                tau = tracker.torque(state.time, state.q, state.qd)
                torque_ms.append((time.perf_counter() - w0) * 1000.0)
                twist = (np.asarray(cmd.base_twist, dtype=float) if self.mobile
                         else np.zeros(3))
                action_t.append(t)
            elif new_action:
                w0 = time.perf_counter()
                tau_new = law.torque(state.q, state.qd, cmd.q_des, cmd.qd_des, cmd.qdd)
                torque_ms.append((time.perf_counter() - w0) * 1000.0)
                twist_new = (np.asarray(cmd.base_twist, dtype=float) if self.mobile
                             else np.zeros(3))
                if self.command_delay:
                    pending_cmds.append((k + self.command_delay, tau_new, twist_new))
                else:
                    tau, twist = tau_new, twist_new
                action_t.append(t)
            if snap_div and snapshot_dir and k % snap_div == 0:
                snapshots.append((t, self._snapshot(world, snapshot_dir, len(snapshots))))
            pos, quat = world.ee_pose()
            # Record the state the commands were computed from, and the torque held over the
            # step that follows it.
            t_rec[k] = t
            rec['ee_pos'][k] = pos
            rec['ee_quat'][k] = quat
            rec['q'][k] = state.q
            rec['qd'][k] = state.qd
            rec['tau'][k] = tau
            if state.base is not None:
                rec['base'][k] = state.base
            ref_q, _, _, ref_base = reference.sample(t)
            rec['ref_q'][k] = ref_q
            if ref_base is not None:
                rec['ref_base'][k] = ref_base
            push_rec[k] = any(a <= t < b for a, b in push_windows)
            world.step(tau, twist if self.mobile else None)
            ticks['physics'] += 1
            n = k + 1
            if on_tick is not None:
                on_tick(k, t)
            # Online "reached" check, only to stop early; the score is recomputed offline.
            pos_err = float(np.linalg.norm(pos - goal_pos))
            ori_err = float(metrics.quat_angle(quat, goal_quat))
            if pos_err < metrics.POSITION_TOLERANCE and ori_err < metrics.ORIENTATION_TOLERANCE:
                if ok_since is None:
                    ok_since = t
            else:
                ok_since = None
            if (stop_on_reach and stop_at is None and ok_since is not None
                    and ok_since >= last_push_end and t - ok_since >= metrics.HOLD_TIME):
                stop_at = t + settle
            if stop_at is not None and t >= stop_at:
                break

        series = {key: v[:n] for key, v in rec.items()}
        series['t'] = t_rec[:n]
        series['push'] = push_rec[:n]
        series['pos_err'] = np.linalg.norm(series['ee_pos'] - goal_pos, axis=1)
        series['ori_err'] = metrics.quat_angle(series['ee_quat'], goal_quat)
        series['ref_dev'] = self._reference_deviation(series)
        return TrialRecord(
            mode=self.mode, goal=goal, seed=seed, dt=self.dt, series=series,
            planner_ms=np.asarray(planner_ms), controller_ms=np.asarray(ctrl_ms),
            torque_ms=np.asarray(torque_ms), planner_cpu_ms=np.asarray(planner_cpu),
            controller_cpu_ms=np.asarray(ctrl_cpu), action_times=np.asarray(action_t),
            ticks=ticks, push_windows=push_windows, snapshots=snapshots,
            info={'gains': gains, 'plan_every_steps': self.plan_div,
                  'control_every_steps': self.ctrl_div})

    def _reference_deviation(self, series):
        """EE distance between the measured hand and the reference's hand, per step, m."""
        return reference_deviation(self.kinematics(), series, self.mobile)

    def _snapshot(self, world, folder, index):
        """Render the world to ``folder/frame_NNN.png`` and return the path."""
        from pathlib import Path
        path = Path(folder) / f'frame_{index:03d}.png'
        path.parent.mkdir(parents=True, exist_ok=True)
        world.render_png(str(path), **self._camera)
        return str(path)


def reference_deviation(kin, series, mobile):
    """EE distance between the measured hand and the hand of the reference, per sample, m.

    :param kin: float64 :class:`~hmppi_ros.core.robot.ArmKinematics` (:func:`hand_kinematics`)
    :param series: dict with ``ee_pos``, ``ref_q`` and ``ref_base``
    :param mobile: compose the reference's base pose (eq. 7)
    """
    import torch
    q = torch.as_tensor(series['ref_q'], dtype=torch.float64)
    base = torch.as_tensor(series['ref_base'], dtype=torch.float64) if mobile else None
    pos, _ = kin.forward(q, base)
    d = series['ee_pos'] - pos.numpy()
    return np.sqrt((d * d).sum(-1))


def collision_fields(world):
    """The trial's collision fields from the sim world (DESIGN §7).

    ``collisions``: physics steps with a robot-world contact that is not ``contact: allowed``
    (the floor is not an obstacle); ``min_clearance_m``: the smallest robot-obstacle distance
    of the trial (PyBullet's closest points on the collision meshes, negative in penetration;
    None when nothing forbidden came within the monitor's search radius). Without a world
    file: 0 and None. The world is built fresh for every trial, so the counts are the trial's.

    :param world: the :class:`~hmppi_ros.sim.world.World` of the trial
    :returns: ``{'collisions': int, 'min_clearance_m': float | None}``
    """
    summary = getattr(world, 'collision_summary', None)
    out = summary() if summary is not None else {'collisions': 0, 'min_clearance_m': None}
    return {'collisions': int(out['collisions']), 'min_clearance_m': out['min_clearance_m']}


def add_goal_marker(world, position, radius=0.03):
    """Show the goal as a green ball in the snapshots, like the report's figure 4.

    A visual-only body (no collision, no mass: it cannot touch the robot), added through the
    world's own API so this layer never calls PyBullet; a world without markers draws none.

    :param world: the :class:`~hmppi_ros.sim.world.World`
    :param position: ``(3,)`` goal position, m
    :param radius: ball radius, m
    :returns: the marker's id, or None
    """
    add = getattr(world, 'add_marker', None)
    if add is None:
        return None
    return add([float(x) for x in position], radius=radius, rgba=(0.1, 0.8, 0.2, 0.8))
