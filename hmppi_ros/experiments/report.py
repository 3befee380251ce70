"""Experiment outputs: ``results.json``, ``report.md``, PNG plots and snapshot strips.

Plots use matplotlib's Agg backend (no display). The report puts the numbers of the report we
implement (section IV) next to ours, with units and the command that produced them.
"""

import json
import math
from pathlib import Path
import platform
import subprocess

import numpy as np

from . import metrics

# Section IV of the report (single-level STORM vs hierarchical MPPI, fixed base).
REPORT = {
    'single_level_compute_ms': 79.11,
    'hierarchical_action_interval_ms': 4.85,
    'interval_ratio': 16.31,
    'single_level_time_to_goal_s': 68.20,
    'hierarchical_time_to_goal_s': 47.97,
    'controller_rate_hz': 206.0,
}
MODE_COLORS = {'hierarchical': 'tab:blue', 'single_level': 'tab:red',
               'single_level_1khz': 'tab:orange'}
MODE_LABELS = {'hierarchical': 'hierarchical (STORM 10 Hz + Energy-MPPI 200 Hz)',
               'single_level': 'single-level STORM (10 Hz torques)',
               'single_level_1khz': 'single-level STORM, 1 kHz robot-side tracking'}
# Report order of the modes (DESIGN §7).
MODE_ORDER = ('single_level', 'single_level_1khz', 'hierarchical')
# What each mode is, for report.md.
MODE_TEXT = {
    'hierarchical': 'STORM (10 Hz) publishes its mean rollout as the reference; Energy-MPPI '
                    '(200 Hz) tracks it; eq. 1 + gravity with gains for the 5 ms hold.',
    'single_level': 'the report\'s baseline: STORM alone, one torque per planner period held '
                    'for 0.1 s; eq. 1 + gravity towards the plan at the time the torque is '
                    'applied with the plan\'s mean acceleration over the hold as feed-forward '
                    '(core/tracking.held_command), gains stable for the 0.1 s hold.',
    'single_level_1khz': 'STORM as on a real Franka: STORM alone (10 Hz) publishes its '
                         'trajectory; the robot side samples its q, qd, qdd at the current time '
                         'and applies eq. 1 + gravity at every 1 ms physics step '
                         '(core/tracking.TrajectoryTracker), gains for the 1 ms refresh; no '
                         'Energy-MPPI.',
}


def _pyplot():
    """Import pyplot on the Agg backend (headless)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def git_commit(root=None):
    """Return the current git commit of the package, or None outside a checkout.

    ``HMPPI_GIT_COMMIT`` names it when running from an exported tree (``git archive``).

    :param root: repository folder
    """
    import os
    if os.environ.get('HMPPI_GIT_COMMIT'):
        return os.environ['HMPPI_GIT_COMMIT']
    root = root or Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=root,
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _jsonable(x):
    """Turn numpy scalars/arrays into JSON types (NaN becomes None)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    return x


def summarize_mode(trials, records=None):
    """Aggregate the trials of one mode.

    :param trials: list of ``results.json`` trial entries of one mode
    :param records: matching :class:`TrialRecord` list (pools the raw compute times), optional
    :returns: dict of aggregate figures
    """
    n = len(trials)
    succ = [t for t in trials if t['success']]
    out = {
        'trials': n,
        'successes': len(succ),
        'success_rate': len(succ) / n if n else None,
        'time_to_goal_s': metrics.summarize([t['time_to_goal_s'] for t in succ]),
        'final_position_error_m': metrics.summarize([t['final_position_error_m']
                                                     for t in trials]),
        'final_orientation_error_rad': metrics.summarize([t['final_orientation_error_rad']
                                                          for t in trials]),
        'max_deviation_m': metrics.summarize([t['max_deviation_m'] for t in trials]),
        'path_length_m': metrics.summarize([t['path_length_m'] for t in trials]),
        'base_path_length_m': metrics.summarize([t.get('base_path_length_m') for t in trials]),
        'goal_distance_m': metrics.summarize([t.get('goal_distance_m') for t in trials]),
        'torque_rms': metrics.summarize([t['torque_rms'] for t in trials]),
        'action_interval_ms': metrics.summarize([t['action_interval_ms'] for t in trials]),
    }
    # Motion quality (issue 17); base fields only on a mobile base.
    for key in ('path_ratio', 'rms_joint_jerk', 'base_path_ratio', 'base_heading_changes',
                'base_yaw_travel_rad'):
        if any(t.get(key) is not None for t in trials):
            out[key] = metrics.summarize([t.get(key) for t in trials])
    # Obstacles (issue 11, DESIGN §7): collision steps and clearance, every experiment (0 and
    # None without a world; None over ROS with one, where the sim does not report them).
    counted = [int(t['collisions']) for t in trials if t.get('collisions') is not None]
    out['collisions'] = {'total': sum(counted) if counted else None,
                         'trials_with': sum(1 for c in counted if c > 0) if counted else None,
                         'max': max(counted) if counted else None}
    out['min_clearance_m'] = metrics.summarize([t.get('min_clearance_m') for t in trials])
    if any(t.get('recovery_time_s') is not None or t.get('recovered') is not None
           for t in trials) and any(t.get('pushes') for t in trials):
        pushed = [t for t in trials if t.get('pushes')]
        out['recovered'] = sum(1 for t in pushed if t.get('recovered'))
        out['recovery_time_s'] = metrics.summarize([t.get('recovery_time_s') for t in pushed])
    if records:
        compute = np.concatenate([r.action_compute_ms() for r in records])
        planner = np.concatenate([r.planner_ms for r in records])
        ctrl = np.concatenate([r.controller_ms for r in records]) if any(
            len(r.controller_ms) for r in records) else np.zeros(0)
        out['compute_ms'] = metrics.summarize(compute)
        out['compute_ms']['p95'] = float(np.percentile(compute, 95)) if len(compute) else None
        out['planner_ms'] = metrics.summarize(planner)
        out['controller_ms'] = metrics.summarize(ctrl)
        periods = [r.info['gains']['command_period_s'] * 1000.0 for r in records]
        # What a deployed stack could achieve: a command every period, or every compute time
        # when the computation is slower than the period (the report's "publish interval").
        bound = np.maximum(np.median(periods), compute) if len(compute) else np.zeros(0)
        out['achievable_interval_ms'] = metrics.summarize(bound)
    else:
        out['compute_ms'] = metrics.summarize([t['compute_ms_median'] for t in trials])
    return out


def ratio(a, b):
    """Return ``a / b`` or None.

    :param a: numerator
    :param b: denominator
    """
    if a is None or b is None or b == 0:
        return None
    return float(a) / float(b)


def make_summary(trials, records_by_mode=None):
    """Per-mode aggregates plus the single-level / hierarchical ratios.

    :param trials: all trial entries
    :param records_by_mode: ``{mode: [TrialRecord]}`` for pooled compute times, optional
    """
    records_by_mode = records_by_mode or {}
    modes = [m for m in MODE_ORDER if any(t['mode'] == m for t in trials)]
    out = {m: summarize_mode([t for t in trials if t['mode'] == m], records_by_mode.get(m))
           for m in modes}
    if 'hierarchical' in out and 'single_level' in out:
        h, s = out['hierarchical'], out['single_level']
        out['ratios_single_over_hierarchical'] = {
            'action_interval': ratio(s['action_interval_ms']['median'],
                                     h['action_interval_ms']['median']),
            'compute_per_action': ratio(s['compute_ms']['median'], h['compute_ms']['median']),
            'achievable_interval': ratio((s.get('achievable_interval_ms') or {}).get('median'),
                                         (h.get('achievable_interval_ms') or {}).get('median')),
            'time_to_goal': ratio(s['time_to_goal_s']['median'], h['time_to_goal_s']['median']),
        }
    return out


def write_results(out_dir, experiment, trials, summary, meta):
    """Write ``results.json``.

    :param out_dir: output folder
    :param experiment: experiment name
    :param trials: trial entries
    :param summary: summary dict
    :param meta: command, config, seed, machine, ...
    :returns: the path written
    """
    path = Path(out_dir) / 'results.json'
    data = {'experiment': experiment, 'meta': meta, 'trials': trials, 'summary': summary}
    path.write_text(json.dumps(_jsonable(data), indent=1))
    return path


def machine_info():
    """A few facts that put the compute timings in context."""
    import os
    info = {'python': platform.python_version(), 'machine': platform.machine(),
            'cpus': os.cpu_count()}
    try:
        info['load_average'] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        pass
    try:
        import torch
        info['torch'] = torch.__version__
        info['torch_threads'] = torch.get_num_threads()
    except ImportError:
        pass
    return info


# --------------------------------------------------------------------------------------------
# Plots.

def plot_errors(records, path, title, push_windows=None, show_deviation=False):
    """EE position/orientation error vs sim time for each record, both modes, pushes shaded.

    :param records: list of :class:`TrialRecord` (any modes)
    :param path: PNG path
    :param title: figure title
    :param push_windows: ``[(start, end)]`` to shade; default the first record's pushes
    :param show_deviation: add a third panel with the EE distance to the reference
    """
    plt = _pyplot()
    rows = 3 if show_deviation else 2
    fig, axes = plt.subplots(rows, 1, figsize=(9, 2.6 * rows + 0.6), sharex=True)
    seen = set()
    for rec in records:
        s = rec.series
        color = MODE_COLORS.get(rec.mode, 'k')
        label = MODE_LABELS.get(rec.mode, rec.mode) if rec.mode not in seen else None
        seen.add(rec.mode)
        alpha = 0.9 if len(records) <= 2 else 0.5
        axes[0].semilogy(s['t'], np.maximum(s['pos_err'], 1e-5), color=color, lw=1.2,
                         alpha=alpha, label=label)
        axes[1].semilogy(s['t'], np.maximum(s['ori_err'], 1e-5), color=color, lw=1.2,
                         alpha=alpha)
        if show_deviation:
            axes[2].semilogy(s['t'], np.maximum(s['ref_dev'], 1e-5), color=color, lw=1.0,
                             alpha=alpha)
        t_goal = rec.result.get('time_to_goal_s')
        if t_goal is not None:
            axes[0].axvline(t_goal, color=color, ls=':', lw=1)
    axes[0].axhline(metrics.POSITION_TOLERANCE, color='gray', ls='--', lw=1)
    axes[1].axhline(metrics.ORIENTATION_TOLERANCE, color='gray', ls='--', lw=1)
    axes[0].set_ylabel('position error [m]')
    axes[1].set_ylabel('orientation error [rad]')
    if show_deviation:
        axes[2].axhline(metrics.RECOVERY_TOLERANCE, color='gray', ls='--', lw=1)
        axes[2].set_ylabel('EE distance to\nreference [m]')
    windows = push_windows if push_windows is not None else (
        records[0].push_windows if records else [])
    for ax in axes:
        for a, b in windows:
            ax.axvspan(a, b, color='orange', alpha=0.3, lw=0)
        ax.grid(True, which='both', alpha=0.3)
    if windows:
        axes[0].text(windows[0][0], axes[0].get_ylim()[1], ' push', va='top', color='darkorange')
    axes[-1].set_xlabel('sim time since goal issued [s]')
    axes[0].legend(loc='upper right', fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_compute(records_by_mode, path, title):
    """Histograms of the per-action compute time of each mode (log-x).

    :param records_by_mode: ``{mode: [TrialRecord]}``
    :param path: PNG path
    :param title: figure title
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    data = {m: np.concatenate([r.action_compute_ms() for r in recs])
            for m, recs in records_by_mode.items() if recs}
    allv = np.concatenate(list(data.values())) if data else np.ones(1)
    lo = max(np.min(allv[allv > 0]) * 0.8, 1e-3) if np.any(allv > 0) else 1e-2
    bins = np.logspace(np.log10(lo), np.log10(max(allv.max() * 1.2, lo * 10)), 60)
    for mode, v in data.items():
        ax.hist(v, bins=bins, color=MODE_COLORS.get(mode), alpha=0.6,
                label=f'{MODE_LABELS.get(mode, mode)}: median {np.median(v):.2f} ms (n={len(v)})')
    ax.axvline(REPORT['single_level_compute_ms'], color='tab:red', ls='--', lw=1,
               label='report: STORM step 79.11 ms')
    ax.axvline(REPORT['hierarchical_action_interval_ms'], color='tab:blue', ls='--', lw=1,
               label='report: hierarchical interval 4.85 ms')
    ax.set_xscale('log')
    ax.set_xlabel('wall-clock compute per torque command [ms] (planner step or controller step '
                  '+ computed torque)')
    ax.set_ylabel('count')
    ax.legend(fontsize=7)
    ax.set_title(title)
    ax.grid(True, which='both', alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_base_paths(records, path, title):
    """Top view of the base and hand paths of mobile trials, goals marked.

    :param records: list of :class:`TrialRecord`
    :param path: PNG path
    :param title: figure title
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 6))
    cmap = plt.get_cmap('tab10')
    for i, rec in enumerate(records):
        s = rec.series
        c = cmap(i % 10)
        ok = rec.result.get('success')
        name = getattr(rec.goal, 'name', f'goal{i}')
        ax.plot(s['base'][:, 0], s['base'][:, 1], '-', color=c, lw=2,
                label=f'{name} base ({"reached" if ok else "not reached"})')
        ax.plot(s['ee_pos'][:, 0], s['ee_pos'][:, 1], ':', color=c, lw=1)
        gp = rec.goal.position
        ax.plot(gp[0], gp[1], marker='*', ms=14, color=c, mec='k')
        ax.plot(s['base'][-1, 0], s['base'][-1, 1], marker='s', ms=6, color=c, mec='k')
    ax.plot(0, 0, 'ko', ms=6)
    ax.annotate('start', (0, 0), textcoords='offset points', xytext=(5, -12))
    ax.set_aspect('equal', 'datalim')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc='best')
    ax.set_title(title + '\nsolid: base_link, dotted: hand, star: goal, square: final base')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def pick_frames(snapshots, rec, n=5):
    """Choose ``n`` snapshots spread over a trial; with a push: during it and just after it.

    :param snapshots: ``[(t, path)]`` rendered during the trial
    :param rec: the :class:`TrialRecord`
    :param n: how many to keep
    :returns: ``[(t, path, caption)]``
    """
    if not snapshots:
        return []
    times = np.asarray([t for t, _ in snapshots])
    t0, t1 = float(times[0]), float(times[-1])
    if rec.push_windows and n >= 4:
        a, b = rec.push_windows[0]
        force = rec.goal.pushes[0].magnitude if getattr(rec.goal, 'pushes', None) else None
        what = f'during the push ({force:.0f} N)' if force else 'during the push'
        after = min(b + 0.3, t1)
        rest = list(np.linspace(after, t1, n - 2))[1:]
        wanted = [(t0, 'start'), (0.5 * (a + b), what), (after, 'after the push')]
        wanted += [(w, '') for w in rest[:-1]] + [(t1, 'end')]
    else:
        # Spread by progress, not by time: most of the motion happens early in long trials.
        # Frames where the goal error has dropped to 2/3 and 1/3 of its start, at the reach
        # (start of the hold) or the closest approach, and the end.
        t, err = rec.series['t'], rec.series['pos_err']
        e0 = err[0]
        wanted = [(t0, 'start')]
        for frac in np.linspace(1.0, 0.0, n - 1)[1:-1]:
            below = np.flatnonzero(err <= e0 * frac)
            wanted.append((float(t[below[0]]) if len(below) else t0 + (t1 - t0) * (1 - frac),
                           ''))
        ttg = rec.result.get('time_to_goal_s')
        if ttg is not None:
            wanted.append((float(ttg), 'goal reached'))
        else:
            wanted.append((float(t[int(np.argmin(err))]), 'closest approach'))
        wanted = wanted[:n - 1] + [(t1, 'end')]
    chosen, used = [], set()
    for w, cap in wanted:
        order = np.argsort(np.abs(times - w))
        i = next((int(i) for i in order if int(i) not in used), int(order[0]))
        used.add(i)
        chosen.append((float(times[i]), snapshots[i][1], cap))
    chosen.sort(key=lambda c: c[0])
    return chosen


def snapshot_strip(frames, path, title):
    """Compose chosen snapshot PNGs into one captioned strip (like the report's figures 5-9).

    :param frames: ``[(t, png path, caption)]``
    :param path: output PNG
    :param title: strip title
    """
    plt = _pyplot()
    from PIL import Image
    n = len(frames)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.0))
    axes = np.atleast_1d(axes)
    for ax, (t, png, cap), letter in zip(axes, frames, 'abcdefgh'):
        ax.imshow(np.asarray(Image.open(png)))
        ax.set_title(f'({letter}) t = {t:.2f} s' + (f'\n{cap}' if cap else ''), fontsize=9)
        ax.axis('off')
    fig.suptitle(title, fontsize=10)
    # Leave the top band to the title so it does not run into the frame captions.
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.9))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------------------
# Markdown.

def fmt(x, unit='', digits=3):
    """Format a number (or None) with a unit.

    :param x: value
    :param unit: unit suffix
    :param digits: significant digits
    """
    if x is None:
        return 'n/a'
    if isinstance(x, float) and not math.isfinite(x):
        return 'n/a'
    return f'{x:.{digits}g}{(" " + unit) if unit else ""}'


def pct(a, b):
    """Format ``a/b`` as a percentage with the counts.

    :param a: successes
    :param b: trials
    """
    if not b:
        return 'n/a'
    return f'{100.0 * a / b:.0f} % ({a}/{b})'


def md_table(header, rows):
    """Render a Markdown table.

    :param header: column titles
    :param rows: lists of cells
    """
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(str(c) for c in r) + ' |' for r in rows]
    return '\n'.join(lines)
