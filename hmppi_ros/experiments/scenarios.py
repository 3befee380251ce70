"""Experiment definitions (compare, push, mobile) and the loop that runs and reports them.

Each experiment is a goal set, the modes to run on it, a config file and a few overrides. The
runner interleaves modes per goal (so an interrupted run still compares like with like), prints
a progress line per trial, then writes ``results.json``, ``report.md``, plots and snapshot
strips into the output folder.
"""

from dataclasses import dataclass, field
import math
from pathlib import Path
import shutil
import sys
import time
from typing import Callable, Optional

import numpy as np

from ..core.config import robot_of
from ..core.world import load_world, resolve_world, worlds_dir
from . import goals as goals_mod
from . import metrics
from . import report as rp
from .lockstep import load_configs

MODES_ALL = ('hierarchical', 'single_level', 'single_level_1khz')
# Controller ablation of the obstacles experiment (issue 11): the hierarchical mode is run once
# per variant on every goal, with the same planner; results.json keeps ``mode: hierarchical``
# and names the variant in ``variant``.
VARIANTS = ('controller_obstacle_on', 'controller_obstacle_off')
VARIANT_TEXT = {
    'controller_obstacle_on': 'the Energy-MPPI controller lists the `obstacle` cost (the '
                              'shipped config): it keeps its collision spheres clear of the '
                              'world while it tracks and while it pulls back after a push',
    'controller_obstacle_off': 'the same run with `obstacle` removed from the controller\'s '
                               'costs only; the planner (and its obstacle cost) is unchanged, '
                               'so the reference still avoids the obstacles',
}

# Report figures reproduced by the snapshot strips, per experiment and mode.
FIGURES = {
    ('compare', 'hierarchical'): 'fig5 goal reaching, hierarchical MPPI',
    ('compare', 'single_level'): 'goal reaching, single-level STORM',
    ('compare', 'single_level_1khz'): 'goal reaching, single-level STORM, 1 kHz tracking',
    ('push', 'single_level'): 'fig6 push during the motion, single-level STORM',
    ('push', 'single_level_1khz'): 'push during the motion, single-level STORM, 1 kHz tracking',
    ('push', 'hierarchical'): 'fig7 push during the motion, hierarchical MPPI',
    ('mobile', 'hierarchical'): 'fig8/9 mobile-base goal out of reach, hierarchical MPPI',
    ('mobile', 'single_level'): 'mobile-base goal out of reach, single-level STORM',
    ('obstacles', 'hierarchical/controller_obstacle_on'): 'obstacles, hierarchical MPPI, '
    'controller obstacle cost on',
    ('obstacles', 'hierarchical/controller_obstacle_off'): 'obstacles, hierarchical MPPI, '
    'controller obstacle cost off',
}


@dataclass
class Experiment:
    """One experiment: goals, modes, config, timeout and what to render.

    :param name: CLI name
    :param description: one line for the report
    :param config: ``fixed`` / ``mobile`` / ``iiwa`` / a file (default of ``--config``)
    :param modes: modes run on every goal
    :param timeout: default per-trial timeout, sim s
    :param make_goals: ``f(seed, robot) -> [Goal]`` built-in goal set for the config's robot
    :param expand: ``f(goals) -> [Goal]`` applied to a goal file's goals (e.g. add pushes)
    :param snapshot_trials: which goal indices get snapshot strips
    :param snapshot_every: render interval, sim s
    :param overrides: ``{node: {param: value}}`` on top of the config file
    :param settle: sim seconds kept after reaching (plots)
    :param mobile_base: the built-in goals are for an arm on a mobile base (True) or a fixed
        one (False)
    :param mobile_timeout: default per-trial timeout on a mobile base, sim s (None: timeout)
    :param needs_world: the experiment needs ``--world``; its built-in goals are the world's
    :param variants: controller variants (:data:`VARIANTS`) run for the hierarchical mode
    """

    name: str
    description: str
    config: str
    modes: tuple
    timeout: float
    make_goals: Callable
    expand: Optional[Callable] = None
    snapshot_trials: tuple = (0,)
    snapshot_every: float = 0.1
    overrides: dict = field(default_factory=dict)
    settle: float = 0.3
    mobile_base: bool = False
    needs_world: bool = False
    mobile_timeout: Optional[float] = None
    variants: tuple = ()


def _push_goals(seed, robot, n_goals=2):
    """Built-in push set: each default push applied to each of ``n_goals`` fixed goals."""
    return expand_pushes(goals_mod.fixed_goals(n_goals, seed, robot=robot))


def expand_pushes(goals):
    """Give each goal without pushes one trial per default push (goals with pushes stay).

    :param goals: list of :class:`Goal`
    """
    out = []
    for g in goals:
        if g.pushes:
            out.append(g)
            continue
        for label, push in goals_mod.push_schedule():
            out.append(goals_mod.Goal(position=list(g.position), orientation=list(g.orientation),
                                      pushes=[push], timeout=g.timeout,
                                      name=f'{g.name}/{label}'))
    return out


def _push_snapshot_index(goals):
    """The 40 N downward push on the first goal (the report's figures 6/7), if present."""
    for i, g in enumerate(goals):
        if g.name.endswith('/down40N'):
            return (i,)
    return (0,)


EXPERIMENTS = {
    'compare': Experiment(
        name='compare',
        description='single-level STORM (10 Hz torques and 1 kHz tracking) vs hierarchical '
                    'MPPI on the same fixed-base goals',
        config='fixed', modes=('single_level', 'single_level_1khz', 'hierarchical'),
        timeout=15.0,
        make_goals=lambda seed, robot: goals_mod.fixed_goals(10, seed, robot=robot)),
    'push': Experiment(
        name='push',
        description='pushes on the hand during the motion (downward 10-60 N and lateral, '
                    '0.2 s), all three modes',
        config='fixed', modes=('single_level', 'single_level_1khz', 'hierarchical'),
        timeout=15.0,
        make_goals=_push_goals, expand=expand_pushes),
    'mobile': Experiment(
        name='mobile',
        description='mobile base: goals 1-3 m away, outside the arm\'s reach from the start',
        config='mobile', modes=('hierarchical',), timeout=40.0,
        make_goals=lambda seed, robot: goals_mod.mobile_goals(10, seed, robot=robot),
        snapshot_trials=(0, 1), snapshot_every=0.25, mobile_base=True),
    'obstacles': Experiment(
        name='obstacles',
        description='goals behind or beside the obstacles of a world file (--world), '
                    'hierarchical MPPI with the controller\'s obstacle cost on and off',
        config='fixed', modes=('hierarchical',), timeout=20.0, mobile_timeout=40.0,
        make_goals=None, snapshot_trials=(0,), snapshot_every=0.2, needs_world=True,
        variants=VARIANTS),
}


class Progress:
    """A one-line progress report per trial: index, elapsed, ETA (on stderr).

    :param total: number of trials
    :param name: experiment name
    :param stream: where to write
    """

    def __init__(self, total, name, stream=None):
        self.total = total
        self.name = name
        self.stream = stream or sys.stderr
        self.start = time.monotonic()
        self.done = 0

    @staticmethod
    def clock(seconds):
        """Format seconds as ``m:ss``.

        :param seconds: duration
        """
        seconds = int(round(seconds))
        return f'{seconds // 60}:{seconds % 60:02d}'

    def begin(self, index, label):
        """Announce a trial.

        :param index: 0-based trial index
        :param label: mode and goal
        """
        self.stream.write(f'[{self.name}] trial {index + 1}/{self.total} {label} ...\n')
        self.stream.flush()

    def end(self, index, label, result):
        """Report a finished trial with elapsed time and ETA.

        :param index: 0-based trial index
        :param label: mode and goal
        :param result: the trial's metrics
        """
        self.done = index + 1
        elapsed = time.monotonic() - self.start
        eta = elapsed / self.done * (self.total - self.done)
        ttg = result.get('time_to_goal_s')
        outcome = (f'reached in {ttg:.2f} s' if result.get('success') else
                   f'not reached (final {result["final_position_error_m"] * 100:.1f} cm, '
                   f'{result["final_orientation_error_rad"]:.2f} rad)')
        self.stream.write(f'[{self.name}] trial {self.done}/{self.total} {label}: {outcome} | '
                          f'elapsed {self.clock(elapsed)} ETA {self.clock(eta)}\n')
        self.stream.flush()


def classify_failure(rec, result):
    """Name the failure mode of an unsuccessful trial (None on success).

    :param rec: :class:`TrialRecord`
    :param result: its metrics
    """
    if result['success']:
        return None
    s = rec.series
    ok_pos = s['pos_err'] < 0.01
    ok_ori = s['ori_err'] < 0.1
    if np.any(ok_pos & ok_ori):
        return 'reached_not_held'
    if np.any(ok_pos):
        return 'position_only'
    if s['pos_err'][-1] > s['pos_err'][0] + 0.02:
        return 'moved_away'
    return 'timeout_approaching' if s['pos_err'][-1] < 0.5 * s['pos_err'][0] else 'stalled'


def camera_for(experiment, goal, mobile, robot):
    """Camera keyword arguments for the snapshots of a trial.

    :param experiment: experiment name
    :param goal: the trial's goal
    :param mobile: mobile base
    :param robot: the robot description (fixed base: the view is scaled to its reach)
    """
    if not mobile:
        # Close on the arm and the goal ball, from the front-right like the report's figures:
        # a third of the reach ahead, 0.3 of the arm's height up, 1.6 reaches away.
        reach, top = robot.reach, robot.shoulder_height + robot.reach
        return {'target': [reach / 3.0, 0.05, 0.3 * top], 'distance': 1.6 * reach,
                'yaw': 55.0, 'pitch': -22.0}
    gx, gy = goal.position[0], goal.position[1]
    dist = math.hypot(gx, gy)
    # Wide fixed view over start and goal, so the base's travel is visible (figures 8-9).
    return {'target': [gx / 2.0, gy / 2.0, 0.35], 'distance': max(2.2, 0.75 * dist + 1.1),
            'yaw': math.degrees(math.atan2(gy, gx)) - 60.0, 'pitch': -30.0}


def trial_entry(experiment, goal, result):
    """The ``results.json`` entry of one trial.

    :param experiment: experiment name
    :param goal: :class:`Goal`
    :param result: metrics of the trial
    """
    entry = {'experiment': experiment, 'goal': goal.name,
             'goal_position': list(goal.position), 'goal_orientation': list(goal.orientation),
             'pushes': [p.to_dict() for p in goal.pushes]}
    if goal.pushes:
        entry['push_force_n'] = max(p.magnitude for p in goal.pushes)
        entry['push_direction'] = ('down' if goal.pushes[0].force[2] < 0
                                   and abs(goal.pushes[0].force[2]) >= max(
                                       abs(goal.pushes[0].force[0]),
                                       abs(goal.pushes[0].force[1])) else 'lateral')
    entry.update(result)
    return entry


def motion_entry(rec, result, mobile):
    """The motion-quality fields of a trial (``path_ratio``, jerk, base; ``metrics.py``).

    Counted up to the time the goal is reached (the start of the hold), or over the whole
    trial when it is not reached.

    :param rec: :class:`TrialRecord` (series before decimation)
    :param result: its metrics (``time_to_goal_s``)
    :param mobile: the robot is on a mobile base
    """
    return metrics.motion_metrics(rec.series, result.get('time_to_goal_s'),
                                  rec.goal.position, mobile and 'base' in rec.series)


def decimate(rec, every=5):
    """Thin a record's per-step series (keeps memory low across many trials; plots only).

    :param rec: :class:`TrialRecord`
    :param every: keep one sample in ``every``
    """
    rec.series = {k: v[::every] for k, v in rec.series.items()}
    return rec


def run_experiment(name, config=None, goals_file=None, out_dir=None, seed=0, modes=None,
                   ros=False, timeout=None, snapshots=True, max_goals=None, overrides=None,
                   command=None, stream=None, runner_factory=None, record=False,
                   settle=None, world=None, variants=None, latency=None):
    """Run an experiment and write its outputs.

    :param name: ``compare``, ``push``, ``mobile`` or ``obstacles``
    :param config: config file or ``fixed``/``mobile``/``iiwa`` (default: the experiment's;
        ``obstacles``: the robot the world names)
    :param goals_file: YAML goal file replacing the built-in set (``obstacles``: the world's)
    :param out_dir: output folder (default ``results/<name>``)
    :param seed: base seed (goal set and planner/controller noise)
    :param modes: modes to run (default: the experiment's)
    :param ros: run the trials over the three-node ROS stack instead of the lock-step runner
    :param timeout: per-trial timeout override, sim s
    :param snapshots: render snapshot strips
    :param max_goals: use only the first N goals (quick runs)
    :param overrides: ``{node: {param: value}}`` on top of the experiment's overrides
    :param command: the command line recorded in the report
    :param stream: progress output (default stderr)
    :param runner_factory: ``f(config, mode, overrides, seed)`` (tests; default lock-step/ROS)
    :param settle: sim seconds to keep running after a trial reached its goal (default: the
        experiment's); ``held_max_error_m`` is the largest position error over them
    :param record: write each trial to ``DIR/recordings/<mode>_<goal>.mcap`` (replay with
        ``hmppi view --replay FILE``); the trial's entry gains ``recording``
    :param world: world file (a shipped name such as ``wall`` or a path): its obstacles go to
        the sim, the planner and the controller of every trial (``world_file``); required by
        ``obstacles``, optional for the others
    :param variants: controller ablation variants run for the hierarchical mode (default: the
        experiment's; ``obstacles``: both of :data:`VARIANTS`)
    :param latency: lock-step only, ``(command_ms, reference_ms)``: the ROS stack's delays
        modelled (:class:`~hmppi_ros.experiments.lockstep.LockstepRunner`); None: ideal
    :returns: the ``results.json`` content as a dict
    """
    if name not in EXPERIMENTS:
        raise ValueError(f'unknown experiment "{name}"; choose from '
                         f'{", ".join(sorted(EXPERIMENTS))}')
    exp = EXPERIMENTS[name]
    obstacle_world = world_path = None
    if world:
        world_path = str(resolve_world(world))
        obstacle_world = load_world(world_path)      # WorldFileError: a clear message, exit 2
    elif exp.needs_world:
        raise ValueError(f'experiment {name} needs --world FILE (a shipped world: '
                         f'{", ".join(shipped_worlds())}, or a path to a world YAML)')
    config = config or _world_config(obstacle_world) or exp.config
    modes = tuple(modes or exp.modes)
    merged = {k: dict(v) for k, v in exp.overrides.items()}
    if world_path:
        for node in ('hmppi_sim', 'hmppi_planner', 'hmppi_controller'):
            merged.setdefault(node, {})['world_file'] = world_path
    for node, params in (overrides or {}).items():
        merged.setdefault(node, {}).update(params)
    sim_cfg, _, ctrl_cfg = load_configs(config, merged)
    robot = robot_of(sim_cfg, str(config))
    timeout = float(timeout or (exp.mobile_timeout if robot.mobile and exp.mobile_timeout
                                else exp.timeout))
    urdf = None
    if record:   # the URDF every recording carries (the sim config's arm_mount shapes it)
        from ..sim import assets
        urdf = assets.robot_urdf_text(robot.name, getattr(sim_cfg, 'arm_mount', None))
    if goals_file:
        goal_list = goals_mod.load_goals(goals_file)
        if exp.expand is not None:
            goal_list = exp.expand(goal_list)
    elif exp.needs_world:
        goal_list = world_goals(obstacle_world, robot)
    else:
        if robot.mobile != exp.mobile_base:
            raise ValueError(f'experiment {name}: the built-in goals are for an arm on '
                             f'{"a mobile" if exp.mobile_base else "a fixed"} base, robot '
                             f'"{robot.name}" is {"" if robot.mobile else "not "}mobile; '
                             'give --goals FILE or another --config')
        goal_list = exp.make_goals(seed, robot)
    # Pushes that name no link act on this robot's end effector (recorded as such).
    goal_list = goals_mod.with_link(goal_list, robot.ee_link)
    snap_idx = _push_snapshot_index(goal_list) if name == 'push' else exp.snapshot_trials
    if max_goals:
        goal_list = goal_list[:max_goals]
        if name == 'push':
            snap_idx = _push_snapshot_index(goal_list)
    arms = run_arms(modes, exp.variants if variants is None else variants)
    out = Path(out_dir or Path('results') / name)
    out.mkdir(parents=True, exist_ok=True)

    if latency is not None and ros:
        raise ValueError('--latency models the ROS stack in the lock-step runner; over --ros '
                         'the delays are the real ones')
    if runner_factory is None:
        if ros:
            from .ros_runner import RosRunner

            def runner_factory(cfg, mode, ovr, sd):
                return RosRunner(cfg, mode, ovr, sd)
        else:
            from .lockstep import LockstepRunner

            def runner_factory(cfg, mode, ovr, sd):
                return LockstepRunner(cfg, mode, ovr, sd, latency=latency)
    arm_overrides = {label: variant_overrides(merged, variant, ctrl_cfg)
                     for label, (_, variant) in arms.items()}
    runners = {label: runner_factory(config, mode, arm_overrides[label], seed)
               for label, (mode, _) in arms.items()}
    mobile = any(getattr(r, 'mobile', False) for r in runners.values())

    progress = Progress(len(goal_list) * len(arms), name, stream)
    trials, records = [], {label: [] for label in arms}
    strips = []
    index = 0
    try:
        for gi, goal in enumerate(goal_list):
            for label, (mode, variant) in arms.items():
                text = f'{label} {goal.name}'
                progress.begin(index, text)
                snap_dir = None
                if snapshots and gi in snap_idx:
                    snap_dir = out / 'snapshots' / 'frames' / f'{_safe(label)}_{gi}'
                    if snap_dir.exists():
                        shutil.rmtree(snap_dir)
                rec = runners[label].run(goal, timeout=timeout, trial_index=gi,
                                         settle=exp.settle if settle is None else settle,
                                         snapshot_every=exp.snapshot_every if snap_dir else None,
                                         snapshot_dir=snap_dir,
                                         camera=camera_for(name, goal, mobile, robot))
                result = rec.metrics()
                result.update(motion_entry(rec, result, mobile))
                result['failure'] = classify_failure(rec, result)
                result['trial_wall_s'] = rec.info.get('wall_s')
                result.setdefault('collisions', 0)
                result.setdefault('min_clearance_m', None)
                if variant is not None:
                    result['variant'] = variant
                    result['controller_costs'] = list(
                        arm_overrides[label]['hmppi_controller']['costs'])
                rec.result = result
                entry = trial_entry(name, goal, result)
                if record:
                    entry['recording'] = _record_trial(out, label, gi, goal, rec, robot, urdf)
                trials.append(entry)
                progress.end(index, text, result)
                if snap_dir is not None and rec.snapshots:
                    strips.append(_write_strip(out, name, label, gi, goal, rec))
                records[label].append(decimate(rec))
                index += 1
    finally:
        for r in runners.values():
            close = getattr(r, 'close', None)
            if close:
                close()

    shutil.rmtree(out / 'snapshots' / 'frames', ignore_errors=True)
    if any(v is not None for _, v in arms.values()):
        summary = variant_summary(trials, records, arms)
    else:
        summary = rp.make_summary(trials, records)
    meta = {'command': command, 'config': str(config), 'goals_file': goals_file,
            'goals_source': (f'the world file\'s {len(goal_list)} goals'
                             if exp.needs_world and not goals_file else None),
            'world_file': world_path, 'seed': seed, 'modes': list(modes),
            'variants': {label: v for label, (_, v) in arms.items() if v is not None},
            'timeout_s': timeout, 'ros': bool(ros), 'overrides': merged,
            'commit': rp.git_commit(), 'machine': rp.machine_info(),
            'runner': 'ros' if ros else 'lockstep', 'rates_hz': _rates(runners),
            'latency_ms': None if ros else {'command': (latency or (0.0, 0.0))[0],
                                            'reference': (latency or (0.0, 0.0))[1]}}
    if obstacle_world is not None:
        meta['world'] = {'source': world_path, 'description': obstacle_world.description,
                         'robot': obstacle_world.robot,
                         'obstacles': [o.to_dict() for o in obstacle_world.obstacles]}
    rp.write_results(out, name, trials, summary, meta)
    figures = _write_plots(out, name, records, trials)
    _write_report(out, exp, trials, summary, meta, figures, strips)
    return {'trials': trials, 'summary': summary, 'meta': meta, 'figures': figures,
            'strips': strips}


def _safe(text):
    """``text`` with every character but letters, digits, ``-`` and ``_`` replaced by ``_``."""
    return ''.join(c if c.isalnum() or c in '-_' else '_' for c in str(text))


def shipped_worlds():
    """Names of the shipped world files (``worlds/*.yaml``)."""
    return sorted(p.stem for p in worlds_dir().glob('*.yaml'))


def _world_config(world):
    """The node config of the robot a world names (``fixed``, ``mobile``, ...), or None."""
    return None if world is None else world.robot


def world_goals(world, robot):
    """A world's built-in goals (its ``goals`` entries, goal-file format) as :class:`Goal`.

    :param world: :class:`~hmppi_ros.core.world.ObstacleWorld`
    :param robot: the robot description the trials run on (checked against the world's)
    :raises ValueError: the world has no goals, or was laid out for another robot
    """
    if world.robot is not None and world.robot != robot.name:
        raise ValueError(f'{world.source}: its goals are laid out for robot "{world.robot}", '
                         f'the config runs "{robot.name}"; give --config {world.robot} or '
                         '--goals FILE')
    if not world.goals:
        raise ValueError(f'{world.source}: the world has no built-in goals; give --goals FILE')
    return goals_mod.parse_goals([dict(g) for g in world.goals], f'{world.source}: goals')


def run_arms(modes, variants):
    """The runs of every goal: ``{label: (mode, variant)}`` in run order.

    Controller variants (:data:`VARIANTS`) only exist where there is a controller: the
    hierarchical mode gets one run per variant, labelled ``hierarchical/<variant>``; the
    single-level modes run once.

    :param modes: modes to run
    :param variants: controller variants (empty: none)
    """
    out = {}
    for mode in modes:
        if mode == 'hierarchical' and variants:
            for v in variants:
                if v not in VARIANTS:
                    raise ValueError(f'unknown variant {v!r}; choose from '
                                     f'{", ".join(VARIANTS)}')
                out[f'{mode}/{v}'] = (mode, v)
        else:
            out[mode] = (mode, None)
    return out


def variant_overrides(merged, variant, ctrl_cfg):
    """The config overrides of one run: the experiment's plus its variant's.

    ``controller_obstacle_on`` lists ``obstacle`` in the controller's costs (added if the
    config lacks it), ``controller_obstacle_off`` removes it; the planner is the same in both.

    :param merged: ``{node: {param: value}}`` of the experiment
    :param variant: a :data:`VARIANTS` name or None
    :param ctrl_cfg: the controller config those overrides give (its ``costs``)
    """
    out = {k: dict(v) for k, v in merged.items()}
    if variant is None:
        return out
    costs = [c for c in ctrl_cfg.costs if c != 'obstacle']
    if variant == 'controller_obstacle_on':
        costs.append('obstacle')
    out.setdefault('hmppi_controller', {})['costs'] = costs
    return out


def variant_summary(trials, records, arms):
    """Per-run aggregates when the runs are variants: ``{label: {...}}`` plus ``variants``.

    :param trials: all trial entries
    :param records: ``{label: [TrialRecord]}``
    :param arms: ``{label: (mode, variant)}``
    """
    out = {}
    for label, (mode, variant) in arms.items():
        sel = [t for t in trials if t['mode'] == mode and t.get('variant') == variant]
        s = rp.summarize_mode(sel, records.get(label))
        s['mode'] = mode
        s['variant'] = variant
        out[label] = s
    out['variants'] = {label: v for label, (_, v) in arms.items() if v is not None}
    return out


def _record_trial(out, mode, index, goal, rec, robot, urdf):
    """Write one trial's MCAP under ``out/recordings``; return its path relative to ``out``.

    :param out: experiment folder
    :param mode: the trial's mode
    :param index: goal index
    :param goal: :class:`Goal`
    :param rec: the trial's (full) record
    :param robot: the robot description
    :param urdf: the robot's URDF text (``/robot_description``)
    """
    from .recording import write_trial
    rel = Path('recordings') / f'{_safe(mode)}_{index:02d}_{_safe(goal.name)}.mcap'
    write_trial(out / rel, rec, robot, urdf)
    return str(rel)


def _rates(runners):
    """Rates of the components as run, Hz."""
    for r in runners.values():
        sim = getattr(r, 'sim_cfg', None)
        if sim is not None:
            return {'physics': sim.physics_rate, 'planner': r.planner_cfg.rate,
                    'controller': r.ctrl_cfg.rate, 'gravity_m_s2': sim.gravity}
    return {}


def _write_strip(out, name, mode, gi, goal, rec):
    """Pick 5 snapshots of a trial, copy them next to the report and compose a strip."""
    frames = rp.pick_frames(rec.snapshots, rec, n=5)
    folder = out / 'snapshots'
    kept = []
    for i, (t, png, cap) in enumerate(frames):
        dst = folder / f'{name}_{_safe(mode)}_{gi}_{i + 1}.png'
        shutil.copyfile(png, dst)
        kept.append((t, str(dst), cap))
    title = FIGURES.get((name, mode), f'{name} {mode}')
    ok = rec.result.get('success')
    title = f'{title}: {goal.name} ({"reached" if ok else "not reached"})'
    strip = folder / f'{name}_{_safe(mode)}_{gi}_strip.png'
    rp.snapshot_strip(kept, strip, title)
    shutil.rmtree(Path(frames[0][1]).parent, ignore_errors=True)
    return {'mode': mode, 'goal': goal.name, 'strip': str(strip), 'frames': kept,
            'title': title}


def _write_plots(out, name, records, trials):
    """The experiment's PNG plots; returns ``{key: path}``."""
    figs = {}
    modes = [m for m in records if records[m]]
    if not modes:
        return figs
    if name == 'compare':
        first = [records[m][0] for m in modes]
        figs['errors_first'] = rp.plot_errors(
            first, out / 'ee_error_first_goal.png',
            f'EE error vs time, goal {first[0].goal.name}, both modes', show_deviation=True)
        figs['errors_all'] = rp.plot_errors(
            [r for m in modes for r in records[m]], out / 'ee_error_all_goals.png',
            'EE error vs time, all goals (blue: hierarchical, red: single-level)')
    elif name == 'push':
        idx = _push_snapshot_index([r.goal for r in records[modes[0]]])[0]
        chosen = [records[m][idx] for m in modes if idx < len(records[m])]
        figs['errors_push'] = rp.plot_errors(
            chosen, out / 'ee_error_push.png',
            f'EE error vs time with a push ({chosen[0].goal.name}), both modes',
            show_deviation=True)
        for direction in ('down', 'lateral'):
            sel = [r for m in modes for r in records[m]
                   if direction in r.goal.name.split('/')[-1]]
            if sel:
                figs[f'errors_{direction}'] = rp.plot_errors(
                    sel, out / f'ee_error_push_{direction}_all.png',
                    f'EE error vs time, all {direction} pushes', show_deviation=True)
        figs['push_summary'] = plot_push_summary(trials, out / 'push_success.png')
    elif name == 'obstacles':
        recs = [r for m in modes for r in records[m]]
        figs['errors_all'] = rp.plot_errors(recs, out / 'ee_error_all_goals.png',
                                            'EE error vs time, obstacle goals, all runs',
                                            show_deviation=True)
        figs['obstacles'] = plot_obstacle_summary(trials, out / 'obstacle_collisions.png')
        if mobile_records(recs):
            figs['base_path'] = rp.plot_base_paths(recs, out / 'base_path.png',
                                                   'Mobile base: top view')
    elif name == 'mobile':
        recs = [r for m in modes for r in records[m]]
        figs['base_path'] = rp.plot_base_paths(recs, out / 'base_path.png',
                                               'Mobile base: top view')
        figs['errors_all'] = rp.plot_errors(recs, out / 'ee_error_all_goals.png',
                                            'EE error vs time, mobile goals')
    figs['compute'] = rp.plot_compute(records, out / 'compute_hist.png',
                                      f'{name}: per-action compute time')
    return {k: str(v) for k, v in figs.items()}


def plot_push_summary(trials, path):
    """Bar chart: success and max deviation per push magnitude and mode.

    :param trials: trial entries
    :param path: PNG path
    """
    plt = rp._pyplot()
    pushed = [t for t in trials if t.get('pushes')]
    labels = sorted({(t['push_direction'], t['push_force_n']) for t in pushed})
    modes = [m for m in rp.MODE_ORDER if any(t['mode'] == m for t in pushed)]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    x = np.arange(len(labels))
    w = 0.8 / max(len(modes), 1)
    for j, mode in enumerate(modes):
        rate, dev = [], []
        for lab in labels:
            sel = [t for t in pushed if t['mode'] == mode
                   and (t['push_direction'], t['push_force_n']) == lab]
            rate.append(100.0 * np.mean([t['success'] for t in sel]) if sel else 0.0)
            dev.append(100.0 * np.max([t['max_deviation_m'] for t in sel]) if sel else 0.0)
        axes[0].bar(x + j * w, rate, w, color=rp.MODE_COLORS[mode], label=rp.MODE_LABELS[mode])
        axes[1].bar(x + j * w, dev, w, color=rp.MODE_COLORS[mode])
    names = [f'{d}\n{f:.0f} N' for d, f in labels]
    for ax in axes:
        ax.set_xticks(x + 0.4 - w / 2)
        ax.set_xticklabels(names, fontsize=8)
        ax.grid(True, axis='y', alpha=0.3)
    axes[0].set_ylabel('reached the goal after the push [%]')
    axes[1].set_ylabel('max EE distance to reference [cm]')
    axes[1].set_yscale('log')
    axes[0].legend(fontsize=7)
    fig.suptitle('Push recovery (0.2 s pushes on the hand)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------------------
# report.md

def _mode_rows(summary, modes):
    """Common per-mode rows: success, time to goal, errors, compute, effort."""
    f = rp.fmt
    rows = []

    def get(m, *keys):
        d = summary.get(m, {})
        for k in keys:
            d = (d or {}).get(k) if isinstance(d, dict) else None
        return d

    rows.append(['success (< 1 cm, < 0.1 rad held 0.25 s)']
                + [rp.pct(get(m, 'successes'), get(m, 'trials')) for m in modes])
    rows.append(['time to goal, median [min-max] (successful trials)']
                + [f'{f(get(m, "time_to_goal_s", "median"), "s")} '
                   f'[{f(get(m, "time_to_goal_s", "min"))}-{f(get(m, "time_to_goal_s", "max"))}]'
                   for m in modes])
    rows.append(['final position error, median']
                + [f(get(m, 'final_position_error_m', 'median'), 'm') for m in modes])
    rows.append(['final orientation error, median']
                + [f(get(m, 'final_orientation_error_rad', 'median'), 'rad') for m in modes])
    rows.append(['per-action compute, median (p95) wall']
                + [f'{f(get(m, "compute_ms", "median"), "ms")} '
                   f'({f(get(m, "compute_ms", "p95"), "ms")})' for m in modes])
    rows.append(['action interval (sim time)']
                + [f(get(m, 'action_interval_ms', 'median'), 'ms') for m in modes])
    rows.append(['achievable interval, median max(period, compute)']
                + [f(get(m, 'achievable_interval_ms', 'median'), 'ms') for m in modes])
    rows.append(['EE path length, median']
                + [f(get(m, 'path_length_m', 'median'), 'm') for m in modes])
    rows.append(['hand path / straight start-goal (path_ratio), median']
                + [f(get(m, 'path_ratio', 'median')) for m in modes])
    rows.append(['RMS joint jerk (0.05 s bins), median']
                + [f(get(m, 'rms_joint_jerk', 'median'), 'rad/s^3') for m in modes])
    if any(get(m, 'base_path_ratio') for m in modes):
        rows.append(['base path / straight base displacement (base_path_ratio), median']
                    + [f(get(m, 'base_path_ratio', 'median')) for m in modes])
        rows.append(['base heading reversals, median (total |delta yaw|)']
                    + [f'{f(get(m, "base_heading_changes", "median"))} '
                       f'({f(get(m, "base_yaw_travel_rad", "median"), "rad")})'
                       for m in modes])
    rows.append(['torque RMS, median']
                + [f(get(m, 'torque_rms', 'median'), 'N m') for m in modes])
    rows.append(['max EE distance to reference, median']
                + [f(get(m, 'max_deviation_m', 'median'), 'm') for m in modes])
    rows.append(['collision steps, total (trials with any)']
                + [f'{_count(get(m, "collisions", "total"))} '
                   f'({_count(get(m, "collisions", "trials_with"))})' for m in modes])
    rows.append(['min clearance to a forbidden obstacle, min over trials']
                + [f(None if get(m, 'min_clearance_m', 'min') is None
                     else get(m, 'min_clearance_m', 'min') * 100.0, 'cm') for m in modes])
    return rows


def _trial_rows(trials):
    """One row per trial."""
    f = rp.fmt
    rows = []
    for t in trials:
        rows.append([t['goal'], run_label(t), 'yes' if t['success'] else 'no',
                     f(t['time_to_goal_s'], 's'),
                     f(t['final_position_error_m'] * 100.0, 'cm'),
                     f(t['final_orientation_error_rad'], 'rad'),
                     f(t['max_deviation_m'] * 100.0, 'cm'),
                     f(t.get('recovery_time_s'), 's') if t.get('pushes') else '-',
                     f(t['path_length_m'], 'm'), f(t.get('path_ratio')),
                     f(t.get('base_path_ratio')), f(t.get('rms_joint_jerk'), 'rad/s^3'),
                     f(t['torque_rms'], 'N m'),
                     f(t['compute_ms_median'], 'ms'), _count(t.get('collisions')),
                     f(None if t.get('min_clearance_m') is None
                       else t['min_clearance_m'] * 100.0, 'cm'),
                     t.get('failure') or '-'])
    return rows


def _write_report(out, exp, trials, summary, meta, figures, strips):
    """Write ``report.md`` for one experiment."""
    f = rp.fmt
    labels = (summary.get('variants') or {})
    modes = ([m for m in summary if isinstance(summary[m], dict) and 'trials' in summary[m]]
             if labels else [m for m in rp.MODE_ORDER if m in summary])
    lines = [f'# Experiment `{exp.name}`', '', exp.description + '.', '']
    lines += [f'- Command: `{meta.get("command") or "hmppi experiment " + exp.name}`',
              f'- Runner: {meta["runner"]} (sim time; physics {meta["rates_hz"].get("physics")} '
              f'Hz, planner {meta["rates_hz"].get("planner")} Hz, controller '
              f'{meta["rates_hz"].get("controller")} Hz), config `{meta["config"]}`, '
              f'seed {meta["seed"]}, timeout {meta["timeout_s"]} s, commit '
              f'`{meta.get("commit")}`',
              '- Config overrides on top of the file: '
              + (', '.join(f'`{node}.{k}={v}`' for node, params in meta['overrides'].items()
                           for k, v in params.items()) or 'none'),
              f'- World: {_world_text(meta)}',
              f'- Goals: {meta.get("goals_file") or _builtin_goals_text(meta)}; '
              f'{len({t["goal"] for t in trials})} goals x {len(modes)} '
              f'{"runs" if labels else "modes"} = {len(trials)} trials',
              f'- Machine: {_machine_text(meta["machine"])}. Wall-clock compute times are '
              'pessimistic on this shared 2-core CPU (other jobs run beside it); sim-time '
              'results are not affected.',
              '', '## Modes', '']
    lines += [f'- `{m}`: {_run_text(m, labels)}' for m in modes] + ['']
    if exp.name == 'compare':
        lines += _compare_section(summary, modes, meta)
    elif exp.name == 'push':
        lines += _push_section(trials, summary, modes)
    elif exp.name == 'mobile':
        lines += _mobile_section(summary, modes)
    elif exp.name == 'obstacles':
        lines += _obstacles_section(trials, summary, modes, meta)
    lines += ['', '## Per mode', '', rp.md_table(['metric'] + modes, _mode_rows(summary, modes)),
              '']
    lines += ['## Figures', '']
    for key, path in figures.items():
        rel = Path(path).relative_to(out)
        lines += [f'![{key}]({rel})', '']
    for s in strips:
        rel = Path(s['strip']).relative_to(out)
        lines += [f'### {s["title"]}', '', f'![{s["mode"]} {s["goal"]}]({rel})', '',
                  'Frames: ' + ', '.join(f'[{Path(p).name}]({Path(p).relative_to(out)}) '
                                         f't = {t:.2f} s{" " + c if c else ""}'
                                         for t, p, c in s['frames']), '']
    lines += ['## Trials', '',
              rp.md_table(['goal', 'mode', 'reached', 'time to goal', 'final pos err',
                           'final ori err', 'max dev. from ref', 'recovery', 'EE path',
                           'path ratio', 'base path ratio', 'RMS jerk', 'torque RMS',
                           'compute median', 'collision steps', 'min clearance', 'failure'],
                          _trial_rows(trials)),
              '']
    failures = [t for t in trials if not t['success']]
    if failures:
        kinds = {}
        for t in failures:
            kinds.setdefault((run_label(t), t.get('failure')), []).append(t['goal'])
        lines += ['## Failures', '']
        lines += [f'- {m}: {k} x{len(v)} ({", ".join(v[:8])}{" ..." if len(v) > 8 else ""})'
                  for (m, k), v in sorted(kinds.items(), key=lambda kv: str(kv[0]))]
        lines += ['', 'reached_not_held: within tolerance but not for 0.25 s; position_only: '
                  'position reached, orientation not; moved_away: ended farther than it '
                  'started; timeout_approaching: still converging at the timeout; stalled: '
                  'stopped short.', '']
    lines += ['## Definitions', '',
              '- Reached: position error < 0.01 m and orientation error < 0.1 rad held for '
              '0.25 s of sim time; time to goal = sim time from the goal\'s arrival to the '
              'start of that hold (with pushes: a hold that starts after the last push).',
              '- Per-action compute: wall time to produce one torque command: one planner '
              'iteration (single_level) or one controller iteration (hierarchical), plus the '
              'computed-torque law; single_level_1khz: the tracker\'s eq. 1 per physics step '
              '(its planner iteration is in planner_ms_median).',
              '- Action interval: sim time between torque updates (the command period, torque '
              'held in between). Achievable interval: max(command period, compute) per action, '
              'what a real-time stack on this CPU could publish at.',
              '- Max deviation / recovery: EE distance between the hand and the hand of the '
              'reference in force (the planner\'s latest mean rollout, sampled at the same '
              'time); recovery = from the push start until that distance stays < 1 cm for '
              '0.1 s after the push ended. The planner replans from the measured state every '
              '0.1 s, so this recovery is bounded by the push plus about one planning period; '
              'regain = from the push start until the position error to the goal is back to '
              'its value at the push start (how long the push set the task back; n/m counts '
              'the trials that regained it).',
              '- Motion quality (docs/motion.md), counted from the goal\'s arrival to the '
              'start of the hold (the whole trial when not reached): path ratio = hand path '
              'length / straight distance from the start hand to the goal; base path ratio = '
              'base path / straight base displacement; RMS joint jerk from the joint velocities '
              'averaged over 0.05 s bins of sim time, differentiated twice; base heading '
              'reversals = left/right switches of the binned yaw rate beyond 0.05 rad/s.', '']
    recorded = [t for t in trials if t.get('recording')]
    if recorded:
        lines += ['## Recordings', '', 'Replay a trial in the browser: `hmppi view --replay '
                  'FILE` (then open http://127.0.0.1:8080); `ros2 bag play FILE` on a full ROS '
                  'install.', '']
        lines += [f'- {t["mode"]} {t["goal"]}: [{t["recording"]}]({t["recording"]})'
                  for t in recorded] + ['']
    (out / 'report.md').write_text('\n'.join(lines))
    return out / 'report.md'


def _machine_text(m):
    """One line about the machine the timings come from."""
    load = m.get('load_average')
    return (f'{m.get("cpus")} CPUs ({m.get("machine")}), Python {m.get("python")}, torch '
            f'{m.get("torch")} with {m.get("torch_threads")} thread(s)'
            + (f', load average {load[0]:.2f} at the end' if load else ''))


def _compare_section(summary, modes, meta):
    """The report's section IV-B table next to ours."""
    f = rp.fmt
    s = summary.get('single_level', {})
    h = summary.get('hierarchical', {})
    r = summary.get('ratios_single_over_hierarchical', {})
    R = rp.REPORT

    def med(d, k):
        return (d.get(k) or {}).get('median')

    def exact(x, unit):
        # The report's numbers as printed there (two decimals).
        return f'{x:.2f} {unit}'

    rows = [
        ['per-action compute time', exact(R['single_level_compute_ms'], 'ms'), 'n/a',
         f(med(s, 'compute_ms'), 'ms'), f(med(h, 'compute_ms'), 'ms')],
        ['action publish interval', exact(R['single_level_compute_ms'], 'ms'),
         exact(R['hierarchical_action_interval_ms'], 'ms'),
         f(med(s, 'action_interval_ms'), 'ms'), f(med(h, 'action_interval_ms'), 'ms')],
        ['interval ratio single / hierarchical', exact(R['interval_ratio'], 'x'), '',
         f(r.get('action_interval'), 'x'), ''],
        ['achievable interval max(period, compute) ratio', '', '',
         f(r.get('achievable_interval'), 'x'), ''],
        ['per-action compute ratio single / hierarchical', '', '',
         f(r.get('compute_per_action'), 'x'), ''],
        ['time to goal (median)', exact(R['single_level_time_to_goal_s'], 's'),
         exact(R['hierarchical_time_to_goal_s'], 's'), f(med(s, 'time_to_goal_s'), 's'),
         f(med(h, 'time_to_goal_s'), 's')],
        ['success', '1 goal, reached', '1 goal, reached',
         rp.pct(s.get('successes'), s.get('trials')),
         rp.pct(h.get('successes'), h.get('trials'))],
    ]
    return ['## Report (section IV-B) vs ours', '',
            rp.md_table(['', 'report: STORM single-level', 'report: hierarchical',
                         'ours: single-level', 'ours: hierarchical'], rows), '',
            'single_level_1khz (1 kHz robot-side tracking) is in the per-mode table below; '
            'the ratios compare single_level (10 Hz torques) with hierarchical.', '',
            'The report ran one goal with gravity off on an RTX 3090 Ti; ours run '
            f'{"the goal file" if meta.get("goals_file") else "the built-in goals"} with '
            f'gravity {meta["rates_hz"].get("gravity_m_s2")} m/s^2, CPU only, '
            + ('over the ROS stack in real time.' if meta.get('ros')
               else 'in lock-step on sim time.'), '']


def _push_section(trials, summary, modes):
    """Push results per magnitude and the report's qualitative outcome."""
    f = rp.fmt
    pushed = [t for t in trials if t.get('pushes')]
    keys = sorted({(t['push_direction'], t['push_force_n']) for t in pushed})
    rows = []
    for d, force in keys:
        row = [f'{d} {force:.0f} N x 0.2 s']
        for m in modes:
            sel = [t for t in pushed if t['mode'] == m and t['push_direction'] == d
                   and t['push_force_n'] == force]
            rec = [t['recovery_time_s'] for t in sel if t.get('recovery_time_s') is not None]
            reg = [t['regain_time_s'] for t in sel if t.get('regain_time_s') is not None]
            ttg = [t['time_to_goal_s'] for t in sel if t['success']]
            row.append(f'{rp.pct(sum(t["success"] for t in sel), len(sel))}, max dev '
                       f'{f(max(t["max_deviation_m"] for t in sel) * 100, "cm")}, recovery '
                       f'{f(float(np.median(rec)) if rec else None, "s")}, regain '
                       f'{f(float(np.median(reg)) if reg else None, "s")} '
                       f'({len(reg)}/{len(sel)}), time to goal '
                       f'{f(float(np.median(ttg)) if ttg else None, "s")}')
        rows.append(row)
    upto40 = {m: [t for t in pushed if t['mode'] == m and t['push_force_n'] <= 40.0]
              for m in modes}
    rows.append(['all pushes <= 40 N: reached']
                + [rp.pct(sum(t['success'] for t in upto40[m]), len(upto40[m])) for m in modes])
    return ['## Report (section IV-C) vs ours', '',
            rp.md_table(['', 'report'] + [f'ours: {m}' for m in modes],
                        [['downward push on the hand during the motion',
                          'STORM falls and cannot recover; hierarchical recovers and reaches '
                          'the goal'] + ['see below'] * len(modes)]), '',
            rp.md_table(['push'] + modes, rows), '']


def _mobile_section(summary, modes):
    """Mobile results next to the report's qualitative outcome."""
    f = rp.fmt
    rows = []
    for m in modes:
        s = summary[m]
        rows.append([m, rp.pct(s['successes'], s['trials']),
                     f((s.get('time_to_goal_s') or {}).get('median'), 's'),
                     f((s.get('base_path_length_m') or {}).get('median'), 'm'),
                     f((s.get('goal_distance_m') or {}).get('median'), 'm'),
                     f((s.get('path_ratio') or {}).get('median')),
                     f((s.get('base_path_ratio') or {}).get('median'))])
    return ['## Report (section IV-D) vs ours', '',
            'Report: the mobile base turns and drives while the arm moves and reaches goals '
            'out of the arm\'s reach (figures 8-9, no numbers).', '',
            rp.md_table(['mode', 'reached', 'time to goal (median)', 'base path (median)',
                         'goal distance from start hand (median)', 'path ratio (median)',
                         'base path ratio (median)'], rows), '']


# --------------------------------------------------------------------------------------------
# obstacles (issue 11)

def run_label(trial):
    """The run a trial belongs to: its mode, or ``mode/variant`` in an ablation.

    :param trial: a ``results.json`` trial entry
    """
    v = trial.get('variant')
    return trial['mode'] if not v else f'{trial["mode"]}/{v}'


def _count(x):
    """An integer count (or None) as text."""
    return 'n/a' if x is None else str(int(x))


def _run_text(label, variants):
    """What a run is, for report.md: its mode's text, plus its variant's."""
    mode, _, variant = label.partition('/')
    text = rp.MODE_TEXT.get(mode, mode)
    if variant:
        text += ' Variant: ' + VARIANT_TEXT.get(variant, variant) + '.'
    return text


def _world_text(meta):
    """The world line of report.md."""
    w = meta.get('world')
    if not w:
        return 'none (no obstacles; collisions 0, min clearance n/a)'
    names = ', '.join(f'{o["name"]} ({o["type"]}'
                      + (', contact allowed' if o.get('contact') == 'allowed' else '') + ')'
                      for o in w['obstacles'])
    return (f'`{w["source"]}`' + (f': {w["description"]}' if w.get('description') else '')
            + f'; obstacles {names}; PyBullet renders them in the snapshots (forbidden '
            'red-brown, contact allowed grey)')


def _builtin_goals_text(meta):
    """Where the built-in goals came from (the world file's, or the seeded set)."""
    return meta.get('goals_source') or 'built-in seeded set'


def _obstacles_section(trials, summary, modes, meta):
    """The ablation table: success and collisions per run, and per goal."""
    f = rp.fmt

    def clearance(x):
        return f(None if x is None else x * 100.0, 'cm')

    rows = []
    for m in modes:
        s = summary[m]
        col = s.get('collisions') or {}
        rows.append([m, rp.pct(s['successes'], s['trials']),
                     f((s.get('time_to_goal_s') or {}).get('median'), 's'),
                     _count(col.get('total')), _count(col.get('trials_with')),
                     clearance((s.get('min_clearance_m') or {}).get('min')),
                     clearance((s.get('min_clearance_m') or {}).get('median'))])
    goals = list(dict.fromkeys(t['goal'] for t in trials))
    per_goal = []
    for g in goals:
        row = [g]
        for m in modes:
            sel = [t for t in trials if t['goal'] == g and run_label(t) == m]
            row.append('; '.join(
                f'{"reached" if t["success"] else "not reached"}, '
                f'{_count(t.get("collisions"))} steps, {clearance(t.get("min_clearance_m"))}'
                + (f', push: max dev. {clearance(t.get("max_deviation_after_push_m"))}'
                   if t.get('pushes') else '')
                for t in sel) or '-')
        per_goal.append(row)
    pushed = any(t.get('pushes') for t in trials)
    lines = ['## Obstacles: controller obstacle cost on vs off', '',
             'The planner is the same in every run (its costs as in the config); the variants '
             'differ only in the controller\'s `costs` list. A collision step is a physics step '
             '(1 ms) with a robot-world contact that is not `contact: allowed`; the clearance is '
             'PyBullet\'s closest distance between the robot\'s and the obstacles\' collision '
             'meshes (sampled every 10 steps and on every step in contact, searched within '
             '0.3 m).' + (' Each trial is pushed as its goal says (time after the goal\'s '
                          'arrival).' if pushed else ''), '',
             rp.md_table(['run', 'reached', 'time to goal (median)', 'collision steps (total)',
                          'trials with collisions', 'min clearance (min)',
                          'min clearance (median)'], rows), '',
             rp.md_table(['goal'] + modes, per_goal), '']
    if meta.get('ros'):
        lines += ['Over ROS the sim node does not report its collision count: the fields are '
                  'n/a (None) with a world.', '']
    return lines


def plot_obstacle_summary(trials, path):
    """Bars per goal and run: collision steps and min clearance.

    :param trials: trial entries
    :param path: PNG path
    """
    plt = rp._pyplot()
    goals = list(dict.fromkeys(t['goal'] for t in trials))
    labels = list(dict.fromkeys(run_label(t) for t in trials))
    colors = {'hierarchical/controller_obstacle_on': 'tab:blue',
              'hierarchical/controller_obstacle_off': 'tab:purple'}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    x = np.arange(len(goals))
    w = 0.8 / max(len(labels), 1)
    for j, lab in enumerate(labels):
        col, clr = [], []
        for g in goals:
            sel = [t for t in trials if t['goal'] == g and run_label(t) == lab]
            col.append(sum(int(t.get('collisions') or 0) for t in sel))
            c = [t['min_clearance_m'] for t in sel if t.get('min_clearance_m') is not None]
            clr.append(100.0 * min(c) if c else 0.0)
        color = colors.get(lab, rp.MODE_COLORS.get(lab.split('/')[0], 'k'))
        axes[0].bar(x + j * w, col, w, color=color, label=lab)
        axes[1].bar(x + j * w, clr, w, color=color)
    for ax in axes:
        ax.set_xticks(x + 0.4 - w / 2)
        ax.set_xticklabels([str(g).replace('/', '\n') for g in goals], fontsize=7,
                           rotation=25, ha='right')
        ax.grid(True, axis='y', alpha=0.3)
    axes[0].set_ylabel('collision steps (1 ms each)')
    axes[1].set_ylabel('min clearance to a forbidden obstacle [cm]')
    axes[1].axhline(0.0, color='k', lw=0.8)
    axes[0].legend(fontsize=7)
    fig.suptitle('Obstacles: collisions and clearance per goal')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def mobile_records(records):
    """True when the records come from a mobile base (the base moved)."""
    return any(np.any(np.abs(r.series['base']) > 1e-6) for r in records)
