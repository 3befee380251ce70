"""Wipe runner (draft): a force-attending stroke in lock step, sim time (issue 12).

One process runs the world (1 kHz), the STORM planner (10 Hz), the Energy-MPPI controller
(200 Hz) and the hybrid force law of :mod:`~hmppi_ros.core.force` (with the controller), with
zero-order holds between updates, as :mod:`~hmppi_ros.experiments.lockstep` does for reaching.

Phases of a trial (``phase`` in the series):

0. ``hover``: the planner brings the tool above the path start (``hover_clearance`` above the
   table), eq. 1 unchanged, until the hand is within ``hover_tolerance`` and slow, or
   ``hover_timeout`` passed.
1. ``descend``: the force law's normal velocity loop lowers the tool at ``approach_speed``,
   and at ``touch_speed`` for the last ``slow_gap`` above the table top the task gives (the
   impact at touch is about ``v (sqrt(k m) + c)`` for contact stiffness ``k`` and damping
   ``c``: 28 N at 2 cm/s);
   the planner's targets descend with it, so the joint reference stays consistent.
2. ``settle``: from the first sensed touch, the set point ramps to the task's force while the
   reference holds the path start, for ``settle_time``; the surface height seen at the touch
   becomes the height of every later target.
3. ``stroke``: the reference point runs along the path with the task's speed profile
   (:class:`~hmppi_ros.core.task.SpeedProfile`); the planner's targets are that point at each
   rollout step's time.
4. ``done``: the reference sits at the path end for ``end_hold``, then the trial ends.

Scores (:func:`score`; DESIGN §7): ``force_rms_error_n`` (true contact normal force vs the
task's force, from the first touch to the reference reaching the path end), ``contact_fraction``
(share of that span with at least ``CONTACT_FORCE`` of normal force), ``path_rms_error_m`` (the
tool centre point's cross-track distance to the path on the table plane, same span),
``completed``, ``success``; plus the mean force, the along-track lag, push recoveries and
collisions. The true force comes from PyBullet's contact points; the controller only ever sees
the wrist sensor.

Run: ``python -m hmppi_ros.experiments.wipe_draft --task tasks/stroke_30cm.yaml --out DIR``.
"""

import argparse
from dataclasses import dataclass, field, fields, replace
import json
import math
from pathlib import Path
import time

import numpy as np

from ..core.force import (APPROACH, BaseServo, CONTACT, ForceControlConfig, ForceRegulator,
                          FREE, HybridForceLaw, LowPass, WipePathCostConfig)
from ..core.task import load_tasks, task_path
from .lockstep import load_configs, tick_divisor

PHASES = ('hover', 'descend', 'settle', 'stroke', 'done')
MODE_CODE = {FREE: 0, APPROACH: 1, CONTACT: 2}
CONTACT_FORCE = 1.0      # N: true normal force that counts as contact in the scores
FORCE_BAND = 2.0         # N: "back within 2 N of the set point" after a push
RECOVERY_HOLD = 0.25     # s the force must stay in the band to count as recovered
RECOVERY_SMOOTHING = 0.01  # s, moving mean of the true force for the recovery check (the
                           # contact-point changes of a sliding finger spike for 1-3 ms)
SUCCESS = {'force_rms_error_n': 2.0, 'contact_fraction': 0.95, 'path_rms_error_m': 0.01}
END_TOLERANCE = 0.01     # m: tool centre to path end for 'completed'


@dataclass
class WipeSettings:
    """Runner settings (not in the task file).

    :param hover_clearance: tool tip above the table while hovering, m
    :param slow_gap: tool tip height above the table top below which the descent slows, m
    :param touch_speed: the slow descent speed, m/s
    :param travel_speed: speed of the planner's target from the start to the hover point, m/s
    :param hover_tolerance: hand distance to the hover point that ends the hover, m
    :param hover_speed: hand speed below which the hover counts as settled, m/s
    :param hover_timeout: longest hover, s
    :param settle_time: hold at the path start after the touch, s
    :param end_hold: hold at the path end before the trial ends, s
    :param end_tolerance: the trial ends once the tool centre is this close to the path end
        (after ``end_hold``), m
    :param end_timeout: or this long after the reference reached the end, s
    :param planner_costs: the planner's cost list (``wipe_path`` replaces ``pose``)
    :param desired_blend: the controller's ``desired_blend`` (beta) while wiping: the PD of
        eq. 1 then holds the hand on the commanded motion against the sliding friction (the
        reaching default 0.2 let 6 N of friction at 20 N hold the hand 5 cm behind; 0.05: 4 mm)
    :param planner_base_noise: mobile: the planner's base noise std while wiping (the reaching
        config's 0.3 m/s lets the near-greedy update random-walk the base: yaw drifted 0.24
        rad over a 30 cm stroke)
    :param base_mode: mobile: ``carriage`` (the base follows a schedule derived from the task,
        the hand's offset to it kept; the planner plans the arm for that schedule) or
        ``planner`` (the planner plans the base too, :class:`WipePathCost` pulls it along)
    :param base_servo: mobile: drive the base with :class:`~hmppi_ros.core.force.BaseServo`
        on the planner's base reference instead of the controller's sampled twist
    :param base_gain: its P gain, 1/s
    :param base_acceleration: its rate limits
    """

    hover_clearance: float = 0.03
    slow_gap: float = 0.01
    touch_speed: float = 0.01
    travel_speed: float = 0.1
    hover_tolerance: float = 0.01
    hover_speed: float = 0.02
    hover_timeout: float = 8.0
    settle_time: float = 0.5
    end_hold: float = 0.3
    end_tolerance: float = 0.005
    end_timeout: float = 2.0
    planner_costs: tuple = ('wipe_path', 'equilibrium', 'joint_limits', 'stop', 'velocity')
    desired_blend: float = 0.05
    planner_base_noise: tuple = (0.05, 0.05, 0.02)
    base_mode: str = 'carriage'
    base_servo: bool = True
    base_gain: float = 2.0
    base_acceleration: tuple = (0.5, 0.5, 1.0)


@dataclass
class WipeRecord:
    """What one trial recorded: per-physics-step ``series`` and the events."""

    task: object
    mode: str
    seed: int
    dt: float
    series: dict
    events: dict
    push_windows: list
    info: dict = field(default_factory=dict)
    result: dict = field(default_factory=dict)


def _rot_z_down(x_hint):
    """Rotation whose z column points down and whose x column follows ``x_hint`` in the plane."""
    z = np.array([0.0, 0.0, -1.0])
    x = np.asarray(x_hint, dtype=float).copy()
    x[2] = 0.0
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def _quat_matrix(q):
    import pybullet as pb
    return np.asarray(pb.getMatrixFromQuaternion([float(v) for v in q])).reshape(3, 3)


def prepare_configs(task, config=None, mode='hierarchical', overrides=None, settings=None):
    """Load the node configs for a task and swap the planner's goal cost for ``wipe_path``.

    :param task: :class:`~hmppi_ros.core.task.WipeTask`
    :param config: node config name or file (default: the task's robot)
    :param mode: ``hierarchical`` or ``single_level``
    :param overrides: ``{node: {param: value}}``
    :param settings: :class:`WipeSettings`
    :returns: ``(sim_cfg, planner_cfg, ctrl_cfg)``
    """
    settings = settings or WipeSettings()
    sim_cfg, planner_cfg, ctrl_cfg = load_configs(config or task.robot, overrides)
    if sim_cfg.robot != task.robot:
        raise ValueError(f'task {task.name!r} is for robot {task.robot!r}, the config for '
                         f'{sim_cfg.robot!r}')
    planner_cfg.mode = mode
    if settings.desired_blend is not None and not (
            overrides and 'desired_blend' in overrides.get('hmppi_controller', {})):
        ctrl_cfg.desired_blend = float(settings.desired_blend)
    costs = list(settings.planner_costs)
    planner_cfg.costs = [c for c in costs if hasattr(planner_cfg, c) or c == 'wipe_path']
    # The wipe_path section is not in PlannerConfig yet (integration): attach it here.
    if not hasattr(planner_cfg, 'wipe_path'):
        planner_cfg.wipe_path = WipePathCostConfig()
    if hasattr(planner_cfg, 'base_park_radius'):
        planner_cfg.base_park_radius = 0.0      # the base travels with the stroke
    from ..core.description import load_robot
    if load_robot(sim_cfg.robot).mobile and not (
            overrides and 'base_noise_std' in overrides.get('hmppi_planner', {})):
        planner_cfg.base_noise_std = ([0.0, 0.0, 0.0] if settings.base_mode == 'carriage'
                                      else list(settings.planner_base_noise))
    if load_robot(sim_cfg.robot).mobile and settings.base_mode == 'carriage' and not (
            overrides and 'base_noise_std' in overrides.get('hmppi_controller', {})):
        # The base is driven by the schedule; base noise in the controller's samples would only
        # blur the selection of the arm's samples.
        ctrl_cfg.base_noise_std = [0.0, 0.0, 0.0]
    sim_cfg.gui = False
    return sim_cfg, planner_cfg, ctrl_cfg


class WipeRunner:
    """Run wipe tasks on the lock-step stack.

    :param config: node config name or file (default: each task's robot)
    :param mode: ``hierarchical`` or ``single_level``
    :param overrides: ``{node: {param: value}}``
    :param seed: base seed (trial ``i``: planner ``seed + i``, controller ``+ 10007``)
    :param force_cfg: :class:`~hmppi_ros.core.force.ForceControlConfig`
    :param settings: :class:`WipeSettings`
    """

    def __init__(self, config=None, mode='hierarchical', overrides=None, seed=0,
                 force_cfg=None, settings=None):
        if mode not in ('hierarchical', 'single_level'):
            raise ValueError(f'mode must be hierarchical or single_level, got {mode!r}')
        self.config = config
        self.mode = mode
        self.overrides = overrides
        self.seed = int(seed)
        self.force_cfg = (force_cfg or ForceControlConfig()).validate()
        self.settings = settings or WipeSettings()

    def run(self, task, trial_index=0, snapshot_dir=None, on_tick=None):
        """Run one task from the initial state.

        :param task: :class:`~hmppi_ros.core.task.WipeTask`
        :param trial_index: seeds offset
        :param snapshot_dir: folder for PNG snapshots (None: none)
        :param on_tick: ``f(k, t, world)`` after every physics step (tests)
        :returns: :class:`WipeRecord` with ``result`` scored
        """
        import torch

        from ..core.computed_torque import make_computed_torque
        from ..core.description import load_robot
        from ..core.energy import EnergyController
        from ..core.storm import StormPlanner
        from ..sim.contact import add_table, ContactSensor
        from ..sim.world import World

        seed = self.seed + int(trial_index)
        torch.manual_seed(seed)
        np.random.seed(seed % (2 ** 32))
        sim_cfg, planner_cfg, ctrl_cfg = prepare_configs(task, self.config, self.mode,
                                                          self.overrides, self.settings)
        torch.set_num_threads(int(planner_cfg.torch_threads))
        planner_cfg.seed = seed
        ctrl_cfg.seed = seed + 10007
        robot = load_robot(sim_cfg.robot)
        wall0 = time.perf_counter()
        world = World(sim_cfg)
        try:
            table = add_table(world, task.table)
            if snapshot_dir is not None:
                draw_path(world, task)
            sensor = ContactSensor(world, robot.ft_link, [table])
            planner = StormPlanner(planner_cfg)
            term = next(t for t in planner.terms if getattr(t, 'name', '') == 'wipe_path')
            rate = sim_cfg.physics_rate
            dt = 1.0 / rate
            plan_div = tick_divisor(rate, planner_cfg.rate, 'planner')
            if self.mode == 'hierarchical':
                controller = EnergyController(ctrl_cfg)
                ctrl_div = tick_divisor(rate, ctrl_cfg.rate, 'controller')
                gains_cfg = ctrl_cfg
            else:
                controller = None
                ctrl_div = plan_div
                gains_cfg = planner_cfg
            period = ctrl_div * dt
            ct = make_computed_torque(world.dynamics_model(), gains_cfg, period)
            law = HybridForceLaw(world.dynamics_model(), ct.kp, ct.kd, robot.tau_max,
                                 self.force_cfg, period=period)
            reg = ForceRegulator(self.force_cfg, task.force)
            rec = self._loop(task, world, sensor, planner, term, controller, law, reg, robot,
                             dt, plan_div, ctrl_div, snapshot_dir, on_tick)
            rec.seed = seed
            rec.info.update(kp=ct.kp.tolist(), kd=ct.kd.tolist(), command_period_s=period,
                            tool_mass_kg=sensor.tool_mass, wall_s=time.perf_counter() - wall0)
        finally:
            world.close()
        rec.result = score(rec)
        return rec

    # ------------------------------------------------------------------------------------
    def _loop(self, task, world, sensor, planner, term, controller, law, reg, robot, dt,
              plan_div, ctrl_div, snapshot_dir, on_tick):
        st = self.settings
        fc = self.force_cfg
        mobile = world.mobile
        profile = task.profile()
        geom = task.geometry
        start_xy = geom.points[0]
        end_xy = geom.points[-1]
        tool_len = sensor.tool_length()
        pos0, quat0 = world.ee_pose()
        rot = (_quat_matrix(task.orientation) if task.orientation is not None
               else _rot_z_down(_quat_matrix(quat0)[:, 0]))
        term.set_rotation(rot)
        tool_axis = rot[:, 2]
        hover_z = task.table.height + tool_len + st.hover_clearance
        hover = np.array([*start_xy, hover_z])
        travel = float(np.linalg.norm(hover - pos0))
        steps_t = term.step_times                        # (H,) s after the plan's start
        state0 = world.state()
        base_yaw = float(state0.base[2]) if mobile else 0.0
        base0 = np.asarray(state0.base, dtype=float) if mobile else None
        offset = (start_xy - base0[:2]) if mobile else None
        carriage_mode = mobile and st.base_mode == 'carriage'

        def carriage(tt):
            """Scheduled base poses ``(M, 3)`` at times ``tt``: still until the stroke, then
            moving with the reference point (the hand keeps its offset to the base)."""
            tt = np.atleast_1d(np.asarray(tt, dtype=float))
            out = np.repeat(base0[None], len(tt), 0)
            ts = events['stroke_start']
            if ts is None and phase == 2:
                ts = t_phase + st.settle_time
            if ts is not None:
                out[:, :2] += profile.point_at(tt - ts) - start_xy
            return out

        def carriage_twist(tt):
            """Scheduled base twists ``(M, 3)`` (base frame) at times ``tt``."""
            d = 1e-3
            v = (carriage(np.asarray(tt) + d) - carriage(np.asarray(tt) - d)) / (2 * d)
            c, s_ = math.cos(base_yaw), math.sin(base_yaw)
            return np.column_stack([c * v[:, 0] + s_ * v[:, 1], -s_ * v[:, 0] + c * v[:, 1],
                                    v[:, 2]])
        goal_q = np.array([1.0, 0.0, 0.0, 0.0])
        planner.set_goal(np.array([*start_xy, hover_z]), goal_q)   # replaced below

        n_max = int(math.ceil(task.timeout / dt))
        pushes = list(task.pushes)
        push_steps = [int(round(p.time / dt)) for p in pushes]
        push_windows = [(s * dt, s * dt + p.duration) for s, p in zip(push_steps, pushes)]
        keys = {'t': 1, 'ee': 3, 'tcp': 3, 'base': 3, 'f_true': 1, 'f_sensed': 1, 'f_cmd': 1,
                'mode': 1, 'phase': 1, 's_ref': 1, 'ref_xy': 2, 'bad_contacts': 1, 'tilt': 1,
                'n_points': 1, 'twist': 3}
        rec = {k: np.zeros((n_max, w)) for k, w in keys.items()}
        lp = LowPass(fc.filter_cutoff, dt)
        events = {'touch_time': None, 'stroke_start': None, 'stroke_end': None,
                  'surface_z': None, 'hover_end': None}
        planner_ms, ctrl_ms = [], []
        phase = 0
        t_phase = 0.0
        surface_z = None
        tau = np.zeros(robot.n_joints)
        twist = np.zeros(3)
        cmd = None
        normal_world = np.array([0.0, 0.0, 1.0])
        snapshots = []
        prev_pos = None
        reference = None
        servo = (BaseServo(st.base_gain, robot.base.max_velocity, st.base_acceleration)
                 if mobile and st.base_servo else None)
        n = 0
        for k in range(n_max):
            t = k * dt
            for s, p in zip(push_steps, pushes):
                if s == k:
                    world.push(p.link or robot.ee_link, p.force, p.torque, p.duration)
            state = world.state()
            pos, quat = world.ee_pose()
            r_ee = _quat_matrix(quat)
            tcp = pos + tool_len * r_ee[:, 2]
            # No reading before the first step (PyBullet's joint reactions are still zero).
            f_sensed = lp(float(normal_world @ sensor.tool_force_world())) if world.steps else 0.0

            # --- phase machine (runner level)
            vel = 0.0 if prev_pos is None else float(np.linalg.norm(pos - prev_pos)) / dt
            prev_pos = pos
            if phase == 0:
                near = np.linalg.norm(pos - np.array([*start_xy, hover_z])) < st.hover_tolerance
                arrived = st.travel_speed * t >= travel
                if arrived and ((near and vel < st.hover_speed) or t >= st.hover_timeout):
                    phase, t_phase = 1, t
                    events['hover_end'] = t
                    reg.start_approach()
            elif phase == 1 and reg.mode == CONTACT:
                phase, t_phase = 2, t
                events['touch_time'] = t
                surface_z = float(pos[2])
                events['surface_z'] = surface_z
            elif phase == 2 and t - t_phase >= st.settle_time:
                phase, t_phase = 3, t
                events['stroke_start'] = t
            elif phase == 3 and t - t_phase >= profile.duration:
                phase, t_phase = 4, t
                events['stroke_end'] = t
            elif phase == 4 and t - t_phase >= st.end_hold and (
                    np.linalg.norm(tcp[:2] - end_xy) <= st.end_tolerance
                    or t - t_phase >= st.end_timeout):
                break
            s_ref = (profile.arc_at(t - events['stroke_start']) if phase >= 3 else 0.0)

            gap = float(tcp[2]) - task.table.height
            v_app = fc.approach_speed if gap > st.slow_gap else st.touch_speed

            # --- planner
            if k % plan_div == 0:
                th = t + steps_t
                if phase == 0:
                    # The hover target travels from the hand's start at travel_speed, so the
                    # planner tracks a moving point instead of lunging at a step (it overshot a
                    # 3 cm hover clearance into the table on the mobile base).
                    frac = np.clip(st.travel_speed * th / max(travel, 1e-9), 0.0, 1.0)
                    pts = pos0[None] + frac[:, None] * (hover - pos0)[None]
                elif phase == 1:
                    z = pos[2] - v_app * steps_t
                    pts = np.column_stack([np.tile(start_xy, (len(th), 1)), z])
                else:
                    if phase == 2:
                        xy = np.tile(start_xy, (len(th), 1))
                    else:
                        xy = profile.point_at(th - events['stroke_start'])
                    pts = np.column_stack([xy, np.full(len(th), surface_z)])
                if carriage_mode:
                    # The planner's base stands still in its rollouts (no base noise); the
                    # real base will travel on the schedule, so each hand target is moved
                    # back by the base's scheduled travel over the horizon.
                    b_now = carriage(t)[0]
                    pts[:, :2] -= carriage(th)[:, :2] - b_now[:2]
                    term.set_targets(pts)
                elif mobile:
                    term.set_targets(pts, pts[:, :2] - offset, base_yaw)
                else:
                    term.set_targets(pts)
                w0 = time.perf_counter()
                planner.set_state(state)
                plan = planner.optimize()
                planner_ms.append((time.perf_counter() - w0) * 1e3)
                reference = plan.reference
                if carriage_mode:
                    # The reference's base: the schedule, carried from the measured base.
                    err = np.asarray(state.base, dtype=float) - carriage(t)[0]
                    reference = replace(reference, base=carriage(reference.times) + err,
                                        base_vel=carriage_twist(reference.times))
                if controller is not None:
                    controller.set_reference(reference)
                else:
                    cmd = plan.command
            if controller is not None and k % ctrl_div == 0:
                w0 = time.perf_counter()
                cmd = controller.step(state)
                ctrl_ms.append((time.perf_counter() - w0) * 1e3)
            if k % ctrl_div == 0:
                mode, f_cmd = reg.update(t, f_sensed, ctrl_div * dt)
                # The law works in the arm base frame (the dynamics model's).
                if mobile:
                    c, s_ = math.cos(state.base[2]), math.sin(state.base[2])
                    to_arm = np.array([[c, s_, 0.0], [-s_, c, 0.0], [0.0, 0.0, 1.0]])
                else:
                    to_arm = np.eye(3)
                tau = law.torque(state.q, state.qd, cmd.q_des, cmd.qd_des, cmd.qdd, mode,
                                 to_arm @ normal_world, f_cmd, approach_speed=v_app,
                                 rotation=to_arm @ r_ee, rotation_des=to_arm @ rot)
                if servo is not None and carriage_mode:
                    twist = servo.command(carriage(t)[0], carriage_twist(t)[0], state.base,
                                          ctrl_div * dt)
                elif servo is not None:
                    ref_pose, ref_twist = base_reference(reference, t)
                    twist = servo.command(ref_pose, ref_twist, state.base, ctrl_div * dt)
                elif mobile:
                    twist = np.asarray(cmd.base_twist, dtype=float)

            f_true, _, bad, n_pts = sensor.contact_summary()
            rec['tilt'][k] = math.acos(min(1.0, max(-1.0, float(r_ee[:, 2] @ tool_axis))))
            rec['n_points'][k] = n_pts
            rec['t'][k] = t
            rec['ee'][k] = pos
            rec['tcp'][k] = tcp
            if mobile:
                rec['base'][k] = state.base
                rec['twist'][k] = twist
            rec['f_true'][k] = f_true
            rec['f_sensed'][k] = f_sensed
            rec['f_cmd'][k] = reg.f_cmd
            rec['mode'][k] = MODE_CODE[reg.mode]
            rec['phase'][k] = phase
            rec['s_ref'][k] = s_ref
            rec['ref_xy'][k] = geom.point_at(s_ref) if phase >= 2 else start_xy
            rec['bad_contacts'][k] = bad
            if snapshot_dir is not None and phase >= 3:
                # Stroke start, middle and end.
                due = events['stroke_start'] + profile.duration * len(snapshots) / 2.0
                if len(snapshots) < 3 and t >= due:
                    snapshots.append(self._snapshot(world, snapshot_dir, task, len(snapshots)))
            world.step(tau, twist if mobile else None)
            n = k + 1
            if on_tick is not None:
                on_tick(k, t, world)
        series = {k: (v[:n, 0] if v.shape[1] == 1 else v[:n]) for k, v in rec.items()}
        series['phase'] = series['phase'].astype(int)
        series['mode'] = series['mode'].astype(int)
        _ = tool_axis
        return WipeRecord(task=task, mode=self.mode, seed=self.seed, dt=dt, series=series,
                          events=events, push_windows=push_windows,
                          info={'tool_length_m': tool_len, 'planner_ms_median':
                                float(np.median(planner_ms)) if planner_ms else None,
                                'controller_ms_median': float(np.median(ctrl_ms))
                                if ctrl_ms else None, 'profile_duration_s': profile.duration,
                                'path_length_m': geom.length, 'snapshots': snapshots})

    @staticmethod
    def _snapshot(world, folder, task, index):
        """Render the scene to ``folder/<task>_<index>.png`` (TinyRenderer, headless)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f'{task.name}_{index}.png'
        centre = task.path.mean(axis=0)
        span = float(np.ptp(task.path, axis=0).max())
        world.render_png(str(path), target=[float(centre[0]), float(centre[1]),
                                            task.table.height + 0.1],
                         distance=1.0 + 1.2 * span, yaw=60.0, pitch=-30.0)
        return str(path)


def draw_path(world, task, width=0.006, color=(0.1, 0.6, 0.9, 1.0)):
    """Draw the task's path on the table for the snapshots: visual-only boxes (no collision
    shape, no mass, so nothing touches them).

    :param world: the :class:`~hmppi_ros.sim.world.World`
    :param task: :class:`~hmppi_ros.core.task.WipeTask`
    :param width: stripe width, m
    :param color: RGBA
    :returns: the PyBullet body ids
    """
    import pybullet as pb
    cid = world.client_id
    bodies = []
    for a, b in zip(task.path[:-1], task.path[1:]):
        d = b - a
        length = float(np.linalg.norm(d))
        yaw = math.atan2(d[1], d[0])
        shape = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[length / 2, width / 2, 0.0005],
                                     rgbaColor=list(color), physicsClientId=cid)
        mid = (a + b) / 2.0
        bodies.append(pb.createMultiBody(
            baseMass=0.0, baseVisualShapeIndex=shape,
            basePosition=[float(mid[0]), float(mid[1]), task.table.height + 0.0006],
            baseOrientation=[0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)],
            physicsClientId=cid))
    return bodies


def base_reference(ref, t):
    """Base pose and twist of a planner reference at time ``t``.

    :param ref: :class:`~hmppi_ros.core.types.Reference` with ``base`` and ``base_vel``
    :param t: s
    :returns: ``(pose (3,), twist (3,))``: the pose interpolated, the twist of the step in force
    """
    times = ref.times
    pose = np.array([np.interp(t, times, ref.base[:, i]) for i in range(3)])
    i = int(np.clip(np.searchsorted(times, t, side='right') - 1, 0, len(times) - 1))
    twist = np.zeros(3) if ref.base_vel is None else np.asarray(ref.base_vel[i], dtype=float)
    return pose, twist


# ------------------------------------------------------------------------------------------
# Scores.

def _first(mask):
    idx = np.nonzero(mask)[0]
    return int(idx[0]) if len(idx) else None


def force_recovery(t, f, f_d, t_from, band=FORCE_BAND, hold=RECOVERY_HOLD,
                   smoothing=RECOVERY_SMOOTHING):
    """Time from ``t_from`` until the force enters ``f_d +- band`` and stays for ``hold``.

    The force is first smoothed by a ``smoothing`` moving mean.

    :param t: ``(N,)`` s
    :param f: ``(N,)`` N
    :param f_d: set point, N
    :param t_from: s
    :param band: N
    :param hold: s
    :param smoothing: s
    :returns: s, or None if it never does within the series
    """
    dt = t[1] - t[0] if len(t) > 1 else 1e-3
    w = max(1, int(round(smoothing / dt)))
    fs = np.convolve(f, np.ones(w) / w, mode='same') if w > 1 and len(f) >= w else f
    ok = np.abs(fs - f_d) <= band
    need = max(1, int(round(hold / dt)))
    i0 = int(np.searchsorted(t, t_from))
    run = 0
    for i in range(i0, len(t)):
        run = run + 1 if ok[i] else 0
        if run >= need:
            return float(t[i - need + 1] - t_from)
    return None


def score(rec):
    """Compute the trial's results entry (DESIGN §7 fields and ours).

    :param rec: :class:`WipeRecord`
    :returns: dict
    """
    s = rec.series
    task = rec.task
    t = s['t']
    f = s['f_true']
    geom = task.geometry
    i_touch = _first(f >= CONTACT_FORCE)
    t_end = rec.events['stroke_end']
    finished = t_end is not None
    if t_end is None:
        t_end = float(t[-1]) if len(t) else 0.0
    out = {'task': task.name, 'robot': task.robot, 'mode': rec.mode, 'seed': rec.seed,
           'force_set_n': task.force, 'speed_mps': task.speed}
    if i_touch is None:
        out.update(force_rms_error_n=None, contact_fraction=0.0, path_rms_error_m=None,
                   completed=False, success=False, touch_time_s=None)
        return out
    span = (t >= t[i_touch]) & (t <= t_end)
    fs = f[span]
    xy = s['tcp'][span, :2]
    _, cross = geom.project(xy)
    stroke = (s['phase'] == 3)
    lag = geom.along_track_error(s['tcp'][stroke, :2], s['s_ref'][stroke]) if stroke.any() \
        else np.zeros(0)
    final_err = float(np.linalg.norm(s['tcp'][-1, :2] - geom.points[-1]))
    err = fs - task.force
    out.update(
        touch_time_s=float(t[i_touch]),
        stroke_start_s=rec.events['stroke_start'],
        stroke_end_s=rec.events['stroke_end'],
        force_rms_error_n=float(np.sqrt(np.mean(err * err))),
        force_mean_n=float(np.mean(fs)),
        force_std_n=float(np.std(fs)),
        force_max_n=float(np.max(fs)),
        force_rms_error_stroke_n=(float(np.sqrt(np.mean((f[stroke] - task.force) ** 2)))
                                  if stroke.any() else None),
        contact_fraction=float(np.mean(fs >= CONTACT_FORCE)),
        path_rms_error_m=float(np.sqrt(np.mean(cross * cross))),
        path_max_error_m=float(np.max(cross)),
        path_lag_rms_m=float(np.sqrt(np.mean(lag * lag))) if len(lag) else None,
        final_error_m=final_err,
        tilt_rms_rad=float(np.sqrt(np.mean(s['tilt'][span] ** 2))),
        contact_points_mean=float(np.mean(s['n_points'][span])),
        collisions=int(np.sum(s['bad_contacts'] > 0)),
        surface_z=rec.events['surface_z'],
        sim_time_s=float(t[-1] + rec.dt) if len(t) else 0.0,
    )
    out['completed'] = bool(finished and final_err <= END_TOLERANCE)
    out['success'] = bool(out['completed']
                          and out['force_rms_error_n'] <= SUCCESS['force_rms_error_n']
                          and out['contact_fraction'] >= SUCCESS['contact_fraction']
                          and out['path_rms_error_m'] <= SUCCESS['path_rms_error_m'])
    pushes = []
    for a, b in rec.push_windows:
        win = (t >= a) & (t <= b + 0.5)
        pushes.append({
            'start_s': a, 'end_s': b,
            'contact_fraction': float(np.mean(f[win] >= CONTACT_FORCE)) if win.any() else None,
            'max_force_error_n': float(np.max(np.abs(f[win] - task.force))) if win.any()
            else None,
            'force_recovery_from_end_s': force_recovery(t, f, task.force, b),
            'force_recovery_from_start_s': force_recovery(t, f, task.force, a),
            'max_path_error_m': float(np.max(geom.project(s['tcp'][win, :2])[1]))
            if win.any() else None,
        })
    out['pushes'] = pushes
    out.update({k: v for k, v in rec.info.items() if not isinstance(v, (list, dict))})
    if rec.info.get('snapshots'):
        out['snapshots'] = list(rec.info['snapshots'])
    return out


# ------------------------------------------------------------------------------------------
# Output.

def plot(rec, path):
    """Force vs time, the path on the table and the cross-track error, one PNG.

    :param rec: :class:`WipeRecord`
    :param path: output file
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle
    s = rec.series
    task = rec.task
    geom = task.geometry
    fig, ax = plt.subplots(1, 3, figsize=(14, 4), gridspec_kw={'width_ratios': [2.2, 1, 1.4]})
    ax[0].plot(s['t'], s['f_true'], label='contact normal force (truth)', lw=0.8)
    ax[0].plot(s['t'], s['f_sensed'], label='wrist sensor (filtered)', lw=0.6, alpha=0.7)
    ax[0].axhline(task.force, color='k', ls='--', lw=0.8, label='set point')
    for a, b in rec.push_windows:
        ax[0].axvspan(a, b, color='r', alpha=0.2)
    for key in ('touch_time', 'stroke_start', 'stroke_end'):
        if rec.events.get(key) is not None:
            ax[0].axvline(rec.events[key], color='g', lw=0.6, ls=':')
    ax[0].set_xlabel('sim time [s]')
    ax[0].set_ylabel('normal force [N]')
    ax[0].set_ylim(0, max(2.5 * task.force, 5.0))
    ax[0].legend(fontsize=7, loc='upper left')
    tab = task.table
    ax[1].add_patch(Rectangle((tab.position[0] - tab.size[0] / 2, tab.position[1]
                               - tab.size[1] / 2), tab.size[0], tab.size[1],
                              color=(0.55, 0.42, 0.3), alpha=0.25))
    p = task.path
    ax[1].plot(p[:, 0], p[:, 1], 'k--', lw=1, label='path')
    on = s['phase'] >= 2
    ax[1].plot(s['tcp'][on, 0], s['tcp'][on, 1], lw=0.8, label='tool centre')
    ax[1].set_aspect('equal')
    ax[1].set_xlabel('x [m]')
    ax[1].set_ylabel('y [m]')
    ax[1].legend(fontsize=7)
    ax[1].set_title('on the table (top view)', fontsize=8)
    stroke = s['phase'] >= 2
    if stroke.any():
        arc, cross = geom.project(s['tcp'][stroke, :2])
        ax[2].plot(arc, 1000 * cross, lw=0.8)
    ax[2].set_xlabel('arc length along the path [m]')
    ax[2].set_ylabel('cross-track error [mm]')
    ax[2].set_title('tool centre to path', fontsize=8)
    r = rec.result
    fig.suptitle(f'{task.name} ({rec.mode}): force RMS {r.get("force_rms_error_n") or 0:.2f} N,'
                 f' contact {100 * (r.get("contact_fraction") or 0):.1f} %, path RMS '
                 f'{1000 * (r.get("path_rms_error_m") or 0):.2f} mm', fontsize=9)
    fig.tight_layout()
    fig.savefig(str(path), dpi=110)
    plt.close(fig)


def main(argv=None):
    """CLI: run the tasks of a file and write ``results.json`` and plots."""
    ap = argparse.ArgumentParser(description='Wipe tasks in lock step (draft runner).')
    ap.add_argument('--task', required=True, help='task file or built-in task name')
    ap.add_argument('--out', default=None, help='output folder')
    ap.add_argument('--mode', default='hierarchical', choices=('hierarchical', 'single_level'))
    ap.add_argument('--config', default=None)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--force', type=float, default=None, help='override the desired force, N')
    ap.add_argument('--push', type=float, nargs=4, default=None, metavar=('T', 'FX', 'FY', 'FZ'),
                    help='add a 0.2 s push at T s')
    ap.add_argument('--set', nargs='*', default=[], metavar='KEY=VALUE',
                    help='ForceControlConfig fields, e.g. force_kp=0.5')
    ap.add_argument('--snapshots', action='store_true', help='render stroke start/middle/end')
    ap.add_argument('--override', nargs='*', default=[], metavar='NODE.KEY=JSON',
                    help='node config override, e.g. hmppi_controller.desired_blend=0.05')
    args = ap.parse_args(argv)
    overrides = {}
    for kv in args.override:
        k, _, v = kv.partition('=')
        node, _, key = k.partition('.')
        overrides.setdefault(node, {})[key] = json.loads(v)
    tasks = load_tasks(task_path(args.task))
    fcfg = ForceControlConfig()
    names = {f.name for f in fields(ForceControlConfig)}
    for kv in args.set:
        k, _, v = kv.partition('=')
        if k not in names:
            ap.error(f'unknown force setting {k}; known: {sorted(names)}')
        setattr(fcfg, k, float(v))
    runner = WipeRunner(config=args.config, mode=args.mode, seed=args.seed, force_cfg=fcfg,
                        overrides=overrides or None)
    out = Path(args.out) if args.out else None
    if out:
        out.mkdir(parents=True, exist_ok=True)
    results = []
    for i, task in enumerate(tasks):
        if args.force is not None:
            task = replace(task, force=args.force)
        if args.push is not None:
            from ..core.task import TaskPush
            task = replace(task, pushes=[TaskPush(args.push[0], tuple(args.push[1:]), 0.2)])
        rec = runner.run(task, trial_index=i,
                         snapshot_dir=(out / 'snapshots') if out and args.snapshots else None)
        results.append(rec.result)
        print(json.dumps({k: v for k, v in rec.result.items() if k != 'pushes'}, default=float))
        if rec.result.get('pushes'):
            print(json.dumps(rec.result['pushes']))
        if out:
            plot(rec, out / f'{task.name}_{args.mode}.png')
    if out:
        (out / 'results.json').write_text(json.dumps({'trials': results}, indent=1,
                                                     default=float))


if __name__ == '__main__':
    main()
