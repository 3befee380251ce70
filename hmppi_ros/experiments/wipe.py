"""``hmppi experiment wipe``: force-attending strokes in lock step on sim time (issue 12).

One process runs the world (1 kHz, a task table and the wrist sensor through
:meth:`~hmppi_ros.sim.world.World.add_task_table`), the STORM planner (10 Hz, the
``wipe_path`` cost list), the Energy-MPPI controller (200 Hz) and the hybrid force law of
:mod:`~hmppi_ros.core.force` with the controller, zero-order holds between updates, as
:mod:`~hmppi_ros.experiments.lockstep` does for reaching. The phases, targets, base schedule
and force loop are :class:`~hmppi_ros.core.force.WipeSession`'s (the ROS nodes hold the same
object); this module adds the ticking, the pushes, the scores and the report.

Modes (DESIGN §7): ``hierarchical``; ``single_level`` (the planner's command and the force law
held for one planner period); ``single_level_1khz`` (the planner's reference tracked by the
hybrid law refreshed every physics step, gains for 1 ms).

Scores (:func:`score`; DESIGN §7): ``force_rms_error_n`` (true contact normal force vs the
task's force, from the first touch to the reference reaching the path end),
``contact_fraction`` (share of that span with at least :data:`CONTACT_FORCE`),
``path_rms_error_m`` (the tool centre's cross-track distance to the path on the table plane,
same span), ``completed``, ``success`` (:func:`~hmppi_ros.core.force.wipe_scores`, which the
controller node uses on the live stack too); plus the same force figures on the wrist
sensor's filtered reading (``*_sensed_n``, what the live stack can measure), the mean force,
the along-track lag, push recoveries and collisions. The true force comes from PyBullet's contact points; the controller
only ever sees the wrist sensor.

Run: ``hmppi experiment wipe --task tasks/stroke_30cm.yaml --out DIR [--config fixed|mobile]
[--mode hierarchical|single_level|single_level_1khz] [--force N]``.
"""

import argparse
from dataclasses import dataclass, field, replace
import json
import math
from pathlib import Path
import shlex
import sys
import time

import numpy as np

from ..core.force import (APPROACH, apply_task_settings, CONTACT, CONTACT_FORCE, FREE,
                          HybridForceLaw, STROKE, wipe_scores, WipeSession)
from ..core.rotations import quat_to_matrix
from ..core.task import load_tasks, task_path, TaskFileError, TaskPush
from .lockstep import load_configs, MODES, tick_divisor
from .report import fmt, git_commit, machine_info, md_table, write_results

MODE_CODE = {FREE: 0, APPROACH: 1, CONTACT: 2}
FORCE_BAND = 2.0         # N: "back within 2 N of the set point" after a push
RECOVERY_HOLD = 0.25     # s the force must stay in the band to count as recovered
RECOVERY_SMOOTHING = 0.01  # s, moving mean of the true force for the recovery check (the
                           # contact-point changes of a sliding finger spike for 1-3 ms)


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


@dataclass
class _Command:
    """Desired state for the hybrid law (single_level_1khz: from the tracked reference)."""

    q_des: np.ndarray
    qd_des: np.ndarray
    qdd: np.ndarray


def prepare_configs(task, config=None, mode='hierarchical', overrides=None):
    """Load the node configs for a task and switch them to the task's settings.

    The planner's cost list becomes ``wipe.costs`` (``wipe_path`` instead of ``pose``), its base
    park radius 0; the controller's ``desired_blend`` becomes ``wipe.desired_blend``; on the
    mobile base with ``base_mode: carriage`` both base noises are zero (the base follows the
    schedule), with ``planner`` the planner's is ``wipe.planner_base_noise``. An explicit
    override of those parameters wins.

    :param task: :class:`~hmppi_ros.core.task.WipeTask`
    :param config: node config name or file (default: the task's robot)
    :param mode: one of :data:`~hmppi_ros.experiments.lockstep.MODES`
    :param overrides: ``{node: {param: value}}``
    :returns: ``(sim_cfg, planner_cfg, ctrl_cfg)``
    :raises ValueError: the config is for another robot, or an unknown mode
    """
    if mode not in MODES:
        raise ValueError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
    overrides = overrides or {}
    sim_cfg, planner_cfg, ctrl_cfg = load_configs(config or task.robot, overrides)
    if sim_cfg.robot != task.robot:
        raise ValueError(f'task {task.name!r} is for robot {task.robot!r}, the config for '
                         f'{sim_cfg.robot!r}')
    apply_task_settings(planner_cfg, ctrl_cfg, overrides)
    planner_cfg.mode = mode
    sim_cfg.gui = False
    return sim_cfg, planner_cfg, ctrl_cfg


class WipeRunner:
    """Run wipe tasks on the lock-step stack.

    :param config: node config name or file (default: each task's robot)
    :param mode: ``hierarchical``, ``single_level`` or ``single_level_1khz``
    :param overrides: ``{node: {param: value}}`` (``hmppi_controller.force.force_kp``, ...)
    :param seed: base seed (trial ``i``: planner ``seed + i``, controller ``+ 10007``)
    """

    def __init__(self, config=None, mode='hierarchical', overrides=None, seed=0):
        if mode not in MODES:
            raise ValueError(f'mode must be one of {", ".join(MODES)}, got {mode!r}')
        self.config = config
        self.mode = mode
        self.overrides = overrides
        self.seed = int(seed)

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
        from ..core.tracking import TrajectoryTracker
        from ..sim.world import World

        seed = self.seed + int(trial_index)
        torch.manual_seed(seed)
        np.random.seed(seed % (2 ** 32))
        sim_cfg, planner_cfg, ctrl_cfg = prepare_configs(task, self.config, self.mode,
                                                          self.overrides)
        torch.set_num_threads(int(planner_cfg.torch_threads))
        planner_cfg.seed = seed
        ctrl_cfg.seed = seed + 10007
        robot = load_robot(sim_cfg.robot)
        wall0 = time.perf_counter()
        world = World(sim_cfg)
        try:
            world.add_task_table(task.table)
            if snapshot_dir is not None:
                world.draw_path(task.path, task.table.height)
            planner = StormPlanner(planner_cfg)
            term = next(t for t in planner.terms if getattr(t, 'name', '') == 'wipe_path')
            rate = sim_cfg.physics_rate
            dt = 1.0 / rate
            plan_div = tick_divisor(rate, planner_cfg.rate, 'planner')
            controller = tracker = None
            if self.mode == 'hierarchical':
                controller = EnergyController(ctrl_cfg)
                ctrl_div = tick_divisor(rate, ctrl_cfg.rate, 'controller')
                node_cfg = ctrl_cfg
            elif self.mode == 'single_level_1khz':
                ctrl_div = 1
                node_cfg = planner_cfg
            else:
                ctrl_div = plan_div
                node_cfg = planner_cfg
            period = ctrl_div * dt
            ct = make_computed_torque(world.dynamics_model(), node_cfg, period)
            if self.mode == 'single_level_1khz':
                tracker = TrajectoryTracker(ct)
            law = HybridForceLaw(world.dynamics_model(), ct.kp, ct.kd, robot.tau_max,
                                 node_cfg.force, period=period)
            session = WipeSession(task, node_cfg.wipe, node_cfg.force,
                                  tool_length=world.tool_length(), mobile=world.mobile,
                                  base_max_velocity=(robot.base.max_velocity if world.mobile
                                                     else (0.0, 0.0, 0.0)))
            rec = self._loop(task, world, session, planner, term, controller, tracker, law,
                             robot, dt, plan_div, ctrl_div, snapshot_dir, on_tick)
            rec.seed = seed
            rec.info.update(kp=ct.kp.tolist(), kd=ct.kd.tolist(), command_period_s=period,
                            tool_mass_kg=world.tool_mass, wall_s=time.perf_counter() - wall0)
        finally:
            world.close()
        rec.result = score(rec)
        return rec

    # ------------------------------------------------------------------------------------
    def _loop(self, task, world, session, planner, term, controller, tracker, law, robot, dt,
              plan_div, ctrl_div, snapshot_dir, on_tick):
        mobile = world.mobile
        tool_len = session.tool_length
        pos0, quat0 = world.ee_pose()
        state0 = world.state()
        session.start(0.0, pos0, quat_to_matrix(quat0),
                      np.asarray(state0.base, float) if mobile else None)
        term.set_rotation(session.rotation)
        tool_axis = session.rotation[:, 2]
        steps_t = term.step_times                        # (H,) s after the plan's start
        planner.set_goal(session.hover, np.array([1.0, 0.0, 0.0, 0.0]))   # targets replace it

        n_max = int(math.ceil(task.timeout / dt))
        pushes = list(task.pushes)
        push_steps = [int(round(p.time / dt)) for p in pushes]
        push_windows = [(s * dt, s * dt + p.duration) for s, p in zip(push_steps, pushes)]
        keys = {'t': 1, 'ee': 3, 'tcp': 3, 'base': 3, 'f_true': 1, 'f_sensed': 1, 'f_cmd': 1,
                'mode': 1, 'phase': 1, 's_ref': 1, 'ref_xy': 2, 'bad_contacts': 1, 'tilt': 1,
                'n_points': 1, 'twist': 3}
        rec = {k: np.zeros((n_max, w)) for k, w in keys.items()}
        planner_ms, ctrl_ms = [], []
        tau = np.zeros(robot.n_joints)
        twist = np.zeros(3)
        cmd = None
        reference = None
        snapshots = []
        n = 0
        for k in range(n_max):
            t = k * dt
            for s, p in zip(push_steps, pushes):
                if s == k:
                    world.push(p.link or robot.ee_link, p.force, p.torque, p.duration)
            state = world.state()
            pos, quat = world.ee_pose()
            r_ee = quat_to_matrix(quat)
            tcp = pos + tool_len * r_ee[:, 2]
            # No reading before the first step (PyBullet's joint reactions are still zero).
            f_sensed = session.sense(world.tool_force_world() if world.steps else None, dt)
            phase = session.update(t, pos, tcp, dt)
            if session.finished:
                break
            s_ref = session.arc_ref(t)

            if k % plan_div == 0:
                pts, base_pts = session.targets(t, pos, tcp, steps_t)
                term.set_targets(pts, base_pts, session.base_yaw)
                w0 = time.perf_counter()
                planner.set_state(state)
                plan = planner.optimize()
                planner_ms.append((time.perf_counter() - w0) * 1e3)
                reference = session.base_reference(plan.reference, state.base, t) \
                    if mobile else plan.reference
                if controller is not None:
                    controller.set_reference(reference)
                elif tracker is not None:
                    tracker.set_reference(reference)
                else:
                    cmd = plan.command
            if controller is not None and k % ctrl_div == 0:
                w0 = time.perf_counter()
                cmd = controller.step(state)
                ctrl_ms.append((time.perf_counter() - w0) * 1e3)
            elif tracker is not None:
                cmd = _Command(*tracker.desired(t))
            if k % ctrl_div == 0:
                tau, _, _ = session.torque(law, t, state.q, state.qd, cmd, r_ee, tcp, f_sensed,
                                           ctrl_div * dt,
                                           base_yaw=float(state.base[2]) if mobile else 0.0)
                if mobile:
                    twist = session.base_twist(t, state.base, ctrl_div * dt, reference)

            reg = session.regulator
            f_true, _, bad, n_pts = world.contact_summary()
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
            rec['ref_xy'][k] = session.reference_xy(t)
            rec['bad_contacts'][k] = bad
            if snapshot_dir is not None and phase >= STROKE:
                # Stroke start, middle and end.
                due = session.events['stroke_start'] + session.profile.duration \
                    * len(snapshots) / 2.0
                if len(snapshots) < 3 and t >= due:
                    snapshots.append(self._snapshot(world, snapshot_dir, task, len(snapshots)))
            world.step(tau, twist if mobile else None)
            n = k + 1
            if on_tick is not None:
                on_tick(k, t, world)
        series = {k: (v[:n, 0] if v.shape[1] == 1 else v[:n]) for k, v in rec.items()}
        series['phase'] = series['phase'].astype(int)
        series['mode'] = series['mode'].astype(int)
        events = dict(session.events)
        events['finished'] = session.finished
        return WipeRecord(task=task, mode=self.mode, seed=self.seed, dt=dt, series=series,
                          events=events, push_windows=push_windows,
                          info={'tool_length_m': tool_len, 'planner_ms_median':
                                float(np.median(planner_ms)) if planner_ms else None,
                                'controller_ms_median': float(np.median(ctrl_ms))
                                if ctrl_ms else None,
                                'profile_duration_s': session.profile.duration,
                                'path_length_m': session.geometry.length,
                                'snapshots': snapshots})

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


# ------------------------------------------------------------------------------------------
# Scores.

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
    out = {'task': task.name, 'robot': task.robot, 'mode': rec.mode, 'seed': rec.seed,
           'force_set_n': task.force, 'speed_mps': task.speed}
    out.update(wipe_scores(task, t, f, s['tcp'][:, :2], rec.events['stroke_end'],
                           bool(rec.events.get('finished', True))))
    sensed = wipe_scores(task, t, s['f_sensed'], s['tcp'][:, :2], rec.events['stroke_end'],
                         bool(rec.events.get('finished', True)))
    out['force_rms_error_sensed_n'] = sensed['force_rms_error_n']
    out['force_mean_sensed_n'] = sensed.get('force_mean_n')
    out['contact_fraction_sensed'] = sensed['contact_fraction']
    out['collisions'] = int(np.sum(s['bad_contacts'] > 0))
    out['sim_time_s'] = float(t[-1] + rec.dt) if len(t) else 0.0
    if out['touch_time_s'] is None:
        return out
    span = (t >= out['touch_time_s']) & (t <= (rec.events['stroke_end'] or t[-1]))
    stroke = (s['phase'] == STROKE)
    lag = geom.along_track_error(s['tcp'][stroke, :2], s['s_ref'][stroke]) if stroke.any() \
        else np.zeros(0)
    out.update(
        stroke_start_s=rec.events['stroke_start'],
        stroke_end_s=rec.events['stroke_end'],
        force_rms_error_stroke_n=(float(np.sqrt(np.mean((f[stroke] - task.force) ** 2)))
                                  if stroke.any() else None),
        path_lag_rms_m=float(np.sqrt(np.mean(lag * lag))) if len(lag) else None,
        tilt_rms_rad=float(np.sqrt(np.mean(s['tilt'][span] ** 2))),
        contact_points_mean=float(np.mean(s['n_points'][span])),
        surface_z=rec.events['surface_z'],
    )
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
    if on.any():
        arc, cross = geom.project(s['tcp'][on, :2])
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


def summarize(trials):
    """Per mode: trials, successes, and the median of each DESIGN §7 figure.

    :param trials: results entries
    :returns: ``{mode: {...}}``
    """
    out = {}
    for mode in sorted({t['mode'] for t in trials}):
        ts = [t for t in trials if t['mode'] == mode]
        entry = {'trials': len(ts), 'successes': sum(bool(t['success']) for t in ts),
                 'completed': sum(bool(t['completed']) for t in ts)}
        for key in ('force_rms_error_n', 'contact_fraction', 'path_rms_error_m',
                    'force_mean_n'):
            vals = [t[key] for t in ts if t.get(key) is not None]
            entry[key] = {'median': float(np.median(vals)) if vals else None,
                          'max': float(np.max(vals)) if vals else None,
                          'min': float(np.min(vals)) if vals else None}
        out[mode] = entry
    return out


def _mm(x):
    return 'n/a' if x is None else f'{1000 * x:.1f} mm'


def _pct(x):
    return 'n/a' if x is None else f'{100 * x:.1f} %'


def write_report(out, trials, figures, meta):
    """Write ``out/report.md``: one row per trial, the plots, the snapshots.

    :param out: folder
    :param trials: results entries
    :param figures: ``[(title, file name)]``
    :param meta: the run's meta (command, commit, machine)
    """
    rows = []
    for r in trials:
        pushes = r.get('pushes') or []
        rec_s = [p.get('force_recovery_from_end_s') for p in pushes]
        rows.append([r['task'], r['mode'], fmt(r['force_set_n'], 'N'),
                     fmt(r.get('force_rms_error_n'), 'N'), fmt(r.get('force_mean_n'), 'N', 4),
                     _pct(r.get('contact_fraction')), _mm(r.get('path_rms_error_m')),
                     _mm(r.get('path_max_error_m')), str(r.get('collisions', 0)),
                     ', '.join('n/a' if x is None else f'{x:.3f} s' for x in rec_s) or '-',
                     'yes' if r['completed'] else 'no', 'yes' if r['success'] else 'no'])
    lines = [
        '# Wipe: force-attending strokes (lock step, sim time)', '',
        f'Command: `{meta.get("command", "")}`  ', f'Commit: {meta.get("commit")}  ',
        'Scores from the first touch (true force >= 1 N) to the reference reaching the path '
        'end; success: completed, force RMS <= 2 N, contact >= 95 %, path RMS <= 1 cm '
        '(DESIGN §7). The true force is PyBullet\'s contact normal force; the controller sees '
        'only the wrist sensor.', '',
        md_table(['task', 'mode', 'set', 'force RMS err', 'mean force', 'contact',
                  'path RMS', 'path max', 'collision steps', 'push: back within 2 N after',
                  'completed', 'success'], rows), '']
    for title, name in figures:
        lines += [f'## {title}', '', f'![{title}]({name})', '']
    snaps = [(r['task'], r['mode'], p) for r in trials for p in r.get('snapshots') or []]
    if snaps:
        lines += ['## Snapshots (stroke start, middle, end)', '']
        lines += [f'![{task} {mode}]({Path(p).relative_to(out)})' for task, mode, p in snaps]
        lines.append('')
    (Path(out) / 'report.md').write_text('\n'.join(lines))


def build_parser(prog='hmppi experiment wipe'):
    """Argument parser of ``hmppi experiment wipe``."""
    ap = argparse.ArgumentParser(
        prog=prog, description='Wipe tasks in lock step on sim time (issue 12): write '
        'DIR/results.json (DESIGN §7 fields), DIR/report.md and PNG plots.')
    ap.add_argument('--task', required=True, help='task file (DESIGN §7) or built-in task name '
                    '(tasks/: stroke_30cm, zigzag_20cm, stroke_1m5, stroke_30cm_push)')
    ap.add_argument('--out', default=None, help='output folder (default results/wipe)')
    ap.add_argument('--mode', nargs='+', default=['hierarchical'], choices=MODES,
                    help='mode(s) to run (default hierarchical)')
    ap.add_argument('--config', default=None, help='node config: fixed, mobile or a ROS '
                    'parameter YAML FILE (default: the task\'s robot)')
    ap.add_argument('--seed', type=int, default=0, help='base seed (default 0)')
    ap.add_argument('--force', type=float, default=None, help='override the desired force, N')
    ap.add_argument('--push', type=float, nargs=4, default=None, metavar=('T', 'FX', 'FY', 'FZ'),
                    help='replace the task\'s pushes by one 0.2 s push at T s')
    ap.add_argument('--snapshots', action='store_true', help='render stroke start/middle/end')
    ap.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                    help='config override, e.g. hmppi_controller.force.force_kp=1 (YAML '
                    'value); repeatable')
    return ap


def main(argv=None):
    """Run the tasks of a file in the given modes; returns the exit code (0: every trial ran).

    :param argv: arguments after ``wipe``
    """
    from ..core.config import ConfigError
    from .lockstep import parse_overrides
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        overrides = parse_overrides(args.set)
        tasks = load_tasks(task_path(args.task))
        if args.force is not None:
            tasks = [replace(t, force=float(args.force)) for t in tasks]
        if args.push is not None:
            tasks = [replace(t, pushes=[TaskPush(args.push[0], tuple(args.push[1:]), 0.2)])
                     for t in tasks]
        runners = [WipeRunner(config=args.config, mode=m, seed=args.seed,
                              overrides=overrides or None) for m in args.mode]
    except (TaskFileError, ConfigError, ValueError, OSError) as exc:
        print(f'hmppi experiment wipe: error: {exc}', file=sys.stderr)
        return 2
    out = Path(args.out or 'results/wipe')
    out.mkdir(parents=True, exist_ok=True)
    trials, figures = [], []
    try:
        for runner in runners:
            for i, task in enumerate(tasks):
                rec = runner.run(task, trial_index=i,
                                 snapshot_dir=(out / 'snapshots') if args.snapshots else None)
                r = rec.result
                trials.append(r)
                name = f'wipe_{task.name}_{runner.mode}.png'
                plot(rec, out / name)
                figures.append((f'{task.name}, {runner.mode}', name))
                print(f'wipe {task.name} {runner.mode}: set {task.force:g} N, force RMS '
                      f'{fmt(r.get("force_rms_error_n"), "N")}, mean '
                      f'{fmt(r.get("force_mean_n"), "N", 4)}, contact '
                      f'{_pct(r.get("contact_fraction"))}, path RMS '
                      f'{_mm(r.get("path_rms_error_m"))}, completed {r["completed"]}, success '
                      f'{r["success"]}')
                for p in r.get('pushes') or []:
                    print(f'  push at {p["start_s"]:.2f} s: contact '
                          f'{_pct(p["contact_fraction"])} of the push + 0.5 s, back within '
                          f'2 N {fmt(p["force_recovery_from_end_s"], "s")} after its end')
    except (ConfigError, ValueError) as exc:
        print(f'hmppi experiment wipe: error: {exc}', file=sys.stderr)
        return 2
    meta = {'command': 'hmppi experiment wipe ' + ' '.join(shlex.quote(a) for a in argv),
            'commit': git_commit(), 'seed': args.seed, 'machine': machine_info(),
            'tasks': [t.to_dict() for t in tasks], 'runner': 'lockstep'}
    write_results(out, 'wipe', trials, summarize(trials), meta)
    write_report(out, trials, figures, meta)
    print(f'wrote {out}/results.json, report.md ({len(figures)} plots)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
