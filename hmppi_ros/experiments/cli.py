"""``hmppi experiment NAME``: run an experiment and write results.json, report.md and plots.

Usage::

    hmppi experiment compare [--config F] [--goals F] [--out DIR] [--ros] [--seed N]
    hmppi experiment obstacles --world FILE [--goals F] [--controller-obstacle both|on|off]
        [--out DIR]          (issue 11: the world's goals, controller obstacle cost on and off)
    hmppi experiment wipe --task FILE [--config fixed|mobile] [--mode MODE ...] [--force N]
        [--out DIR]          (issue 12; its own options, experiments/wipe.py)
    python -m hmppi_ros.experiments.cli push --out results/push

``hmppi_ros.tools.cli`` delegates ``hmppi experiment ...`` to :func:`main`.
"""

import argparse
import math
import shlex
import sys

from .lockstep import parse_overrides  # noqa: F401 (hmppi_ros.experiments.cli API)
from .scenarios import EXPERIMENTS, MODES_ALL, VARIANTS

# --controller-obstacle choices: which of the ablation's runs (scenarios.VARIANTS) to make.
CONTROLLER_OBSTACLE = {'both': VARIANTS, 'on': ('controller_obstacle_on',),
                       'off': ('controller_obstacle_off',)}


def build_parser(prog='hmppi experiment'):
    """Build the argument parser.

    :param prog: program name shown in the usage
    """
    p = argparse.ArgumentParser(
        prog=prog, description='Run an experiment in lock-step on sim time (or over the ROS '
        'stack with --ros) and write DIR/results.json, DIR/report.md and PNG plots.')
    p.add_argument('name', choices=sorted(EXPERIMENTS) + ['wipe'],
                   help='; '.join(f'{k}: {v.description}' for k, v in sorted(EXPERIMENTS.items()))
                   + '; wipe: force-attending strokes from a task file (hmppi experiment wipe '
                   '--help)')
    p.add_argument('--config', help='the robot\'s node config: fixed, mobile, iiwa (config/'
                   'fixed_base.yaml, config/mobile_base.yaml, config/iiwa.yaml) or a ROS '
                   'parameter YAML FILE; default: the experiment\'s (fixed, or mobile for '
                   'mobile); the built-in goals are drawn for its robot')
    p.add_argument('--goals', help='YAML goal file replacing the built-in goals: a list of '
                   '{position: [x,y,z], orientation: [qx,qy,qz,qw], pushes: [{time, force, '
                   'duration, link}], timeout}')
    p.add_argument('--world', metavar='FILE', help='world file (DESIGN §7): a shipped world '
                   '(wall, shelf, table, mobile_wall, mobile_table, ...: worlds/NAME.yaml) or a '
                   'path; its obstacles go to the sim, planner and controller of every trial '
                   '(world_file), and trials count collisions. Required by obstacles, whose '
                   'goals are the world\'s own unless --goals is given; its robot picks the '
                   'default --config')
    p.add_argument('--controller-obstacle', choices=sorted(CONTROLLER_OBSTACLE),
                   help='obstacles: the hierarchical runs with the controller\'s obstacle cost '
                   'on, off, or both on the same goals (default both; the planner is the same)')
    p.add_argument('--out', help='output folder (default results/NAME)')
    p.add_argument('--ros', action='store_true', help='run over the three-node ROS 2 stack')
    p.add_argument('--seed', type=int, default=0, help='base seed (default 0)')
    p.add_argument('--modes', nargs='+', choices=MODES_ALL,
                   help='modes to run (default: the experiment\'s)')
    p.add_argument('--timeout', type=float, help='per-trial timeout, sim s')
    p.add_argument('--max-goals', type=int, help='use only the first N goals (quick runs)')
    p.add_argument('--no-snapshots', action='store_true', help='skip the snapshot strips')
    p.add_argument('--settle', type=float, metavar='S', help='keep each trial running S sim '
                   'seconds after it reached its goal (default 0.3); results give '
                   'held_max_error_m, the largest position error over them, and '
                   'settled_max_error_m, the same from 1 s after the hold started')
    p.add_argument('--record', action='store_true', help='save each trial as DIR/recordings/'
                   'MODE_NN_GOAL.mcap (ROS 2 schemas; replay: hmppi view --replay FILE)')
    p.add_argument('--latency', type=latency_arg, metavar='CMD_MS,REF_MS',
                   help='lock-step only: model the delays of the ROS stack, a torque applied '
                   'CMD_MS after the state it was computed from and a reference reaching the '
                   'controller REF_MS after its state (default 0,0: ideal)')
    p.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                   help='config override, e.g. hmppi_planner.rate=20 (YAML value); repeatable')
    return p


def latency_arg(text):
    """Parse ``--latency CMD_MS,REF_MS`` into two floats >= 0 (argparse type)."""
    parts = text.split(',')
    try:
        values = tuple(float(v) for v in parts)
    except ValueError:
        values = ()
    if len(values) != 2 or not all(math.isfinite(v) and v >= 0 for v in values):
        raise argparse.ArgumentTypeError(f'expected CMD_MS,REF_MS, two delays >= 0 in ms '
                                         f'(got {text!r})')
    return values


def main(argv=None):
    """Run the experiment named in ``argv``; returns the exit code.

    :param argv: arguments after ``experiment`` (default ``sys.argv[1:]``)
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ['wipe']:
        from .wipe import main as wipe_main
        return wipe_main(argv[1:])
    args = build_parser().parse_args(argv)
    from ..core.config import ConfigError
    from .goals import GoalFileError
    from .scenarios import run_experiment
    variants = None
    if args.controller_obstacle:
        if args.name != 'obstacles':
            print('hmppi experiment: error: --controller-obstacle is for the obstacles '
                  'experiment', file=sys.stderr)
            return 2
        variants = CONTROLLER_OBSTACLE[args.controller_obstacle]
    try:
        overrides = parse_overrides(args.set)
        result = run_experiment(
            args.name, config=args.config, goals_file=args.goals, out_dir=args.out,
            seed=args.seed, modes=args.modes, ros=args.ros, timeout=args.timeout,
            snapshots=not args.no_snapshots, max_goals=args.max_goals, overrides=overrides,
            record=args.record, settle=args.settle, world=args.world, variants=variants,
            latency=args.latency,
            command='hmppi experiment ' + ' '.join(shlex.quote(a) for a in argv))
    except (GoalFileError, ConfigError, ValueError) as exc:
        print(f'hmppi experiment: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('hmppi experiment: interrupted', file=sys.stderr)
        return 130
    out = result['meta']
    for mode, s in result['summary'].items():
        if not isinstance(s, dict) or 'trials' not in s:
            continue
        ttg = (s.get('time_to_goal_s') or {}).get('median')
        col = s.get('collisions') or {}
        clear = (s.get('min_clearance_m') or {}).get('min')
        print(f'{args.name} {mode}: {s["successes"]}/{s["trials"]} reached, median time to goal '
              f'{"n/a" if ttg is None else f"{ttg:.2f} s"}, median compute '
              f'{(s.get("compute_ms") or {}).get("median") or float("nan"):.2f} ms'
              + ('' if not result['meta'].get('world_file') else
                 f', collision steps {col.get("total")} in {col.get("trials_with")} trial(s), '
                 f'min clearance {"n/a" if clear is None else f"{clear * 100:.1f} cm"}'))
    ratios = result['summary'].get('ratios_single_over_hierarchical')
    if ratios:
        print('single/hierarchical ratios: ' + ', '.join(
            f'{k} {v:.2f}x' for k, v in ratios.items() if v is not None))
    print(f'wrote {args.out or "results/" + args.name}/results.json, report.md '
          f'({len(result["figures"])} plots, {len(result["strips"])} snapshot strips); '
          f'runner {out["runner"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
