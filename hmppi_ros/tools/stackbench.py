"""``hmppi bench --stack``: rates, latency and CPU of the running three-process stack.

``hmppi bench`` times one planner or controller step in-process; this benchmark runs the real
stack (:class:`~hmppi_ros.stack.launch.Stack`: ``hmppi_sim``, ``hmppi_planner``,
``hmppi_controller`` as separate processes in a private ROS domain, the node configs of
``config/``), waits until the controller tracks and the planner has reached its goal once, and
then reads every node's 1 Hz ``/diagnostics`` for ``--seconds`` of wall time (issue 14):

- controller: achieved rate (sim time) and the joint_states it accepted per second, compute
  ms and the state->torque latency (``latency_ms``: from the state's arrival in the controller
  to the torque's publish) as each 1 s window's p50 and p99;
- planner: achieved rate; sim: real-time factor and physics steps per second of wall time
  (the rate at which it publishes ``joint_states``);
- CPU: each node's share of one core (``/proc/<pid>/stat``) and what the whole machine left
  idle (``/proc/stat``) over the same window.

Per-window figures are reported as median and worst (the minimum of a rate, the maximum of a
latency), never as a single lucky window. The observer itself is one light subscriber of
``/diagnostics``. Usage::

    hmppi bench --stack [--config fixed] [--rate 500] [--seconds 30] [--json FILE]
                        [--set NODE:NAME:=VALUE]...
"""

import argparse
import json
import os
from pathlib import Path
import statistics
import sys
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray

from ..core.config import config_path
from ..ros.msgs import diagnostics_dict
from ..stack.launch import Observer, Stack

CONTROLLER = 'hmppi_controller: control'
PLANNER = 'hmppi_planner: planning'
SIM_PREFIX = 'hmppi_sim'
NODES = ('sim', 'planner', 'controller')
TICKS = os.sysconf('SC_CLK_TCK')
READY_TIMEOUT_S = 120.0
MIN_WINDOW_S = 0.5       # shorter controller diagnostics windows are left out


def proc_cpu_s(pid):
    """Return the CPU seconds (user + system) a process has used, or None if it is gone.

    :param pid: process id
    """
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / TICKS   # utime, stime (fields 14, 15)


def machine_idle_s():
    """Return ``(idle, total)`` CPU seconds of the whole machine (all cores) so far."""
    first = Path('/proc/stat').read_text().splitlines()[0].split()[1:]
    ticks = [int(v) for v in first]
    return (ticks[3] + ticks[4]) / TICKS, sum(ticks[:8]) / TICKS   # idle + iowait


def summary(values, worst):
    """Return ``{'median': m, 'worst': w}`` of per-window values (empty dict if none).

    :param values: list of floats
    :param worst: ``min`` or ``max``
    """
    values = [float(v) for v in values if isinstance(v, (int, float))]
    if not values:
        return {}
    return {'median': statistics.median(values), 'worst': worst(values), 'n': len(values)}


def parse_sets(rules):
    """Return ``{node: ['name:=value', ...]}`` from ``NODE:NAME:=VALUE`` rules.

    :param rules: list of strings
    :raises ValueError: a rule without ``NODE:`` or ``:=``
    """
    out = {}
    for rule in rules:
        node, sep, rest = rule.partition(':')
        if not sep or ':=' not in rest or node not in NODES:
            raise ValueError(f'--set {rule!r}: expected NODE:NAME:=VALUE with NODE one of '
                             f'{", ".join(NODES)}')
        out.setdefault(node, []).append(rest)
    return out


def build_parser():
    """Return the argument parser of ``hmppi bench --stack``."""
    p = argparse.ArgumentParser(prog='hmppi bench --stack', description=__doc__.split('\n')[0])
    p.add_argument('--stack', action='store_true', help=argparse.SUPPRESS)
    p.add_argument('--config', default='fixed', help='node config: fixed, mobile, iiwa or FILE')
    p.add_argument('--rate', type=float, default=None,
                   help='controller rate, Hz (default: the config\'s)')
    p.add_argument('--seconds', type=float, default=30.0, help='measured window, wall s')
    p.add_argument('--json', default=None, help='also write the results as JSON')
    p.add_argument('--set', dest='sets', action='append', default=[],
                   metavar='NODE:NAME:=VALUE', help='extra node parameter (repeatable)')
    return p


def measure(params_file, overrides, seconds, log_dir):
    """Run the stack, wait until it is ready, and return the window's figures.

    :param params_file: node config path
    :param overrides: ``{node: ['name:=value']}``
    :param seconds: window length, wall s
    :param log_dir: where the node logs go
    """
    with Stack(params_file, log_dir, overrides=overrides) as stack:
        obs = Observer(stack.domain_id, name='hmppi_stackbench')
        try:
            box = obs.watch('/diagnostics', DiagnosticArray, keep=100000)
            seen = {}
            read = [0]

            def ready():
                for msg in box[read[0]:]:
                    seen.update(diagnostics_dict(msg))
                read[0] = len(box)
                c, p = seen.get(CONTROLLER, {}), seen.get(PLANNER, {})
                return c.get('_message') == 'tracking' and p.get('goal_reached') is True

            if not obs.spin_until(ready, READY_TIMEOUT_S, stack):
                raise RuntimeError(f'stack not ready after {READY_TIMEOUT_S:g} s (controller '
                                   'tracking and the goal reached once)\n' + stack.logs())
            pids = {n: stack.pid(n) for n in NODES}
            cpu0 = {n: proc_cpu_s(pid) for n, pid in pids.items()}
            idle0, total0 = machine_idle_s()
            t0 = time.monotonic()
            start = len(box)
            obs.spin_until(lambda: time.monotonic() - t0 >= seconds, seconds + 5.0, stack)
            wall = time.monotonic() - t0
            cpu1 = {n: proc_cpu_s(pid) for n, pid in pids.items()}
            idle1, total1 = machine_idle_s()
            windows = {}
            for msg in box[start:]:
                for name, values in diagnostics_dict(msg).items():
                    key = SIM_PREFIX if name.startswith(SIM_PREFIX) else name
                    windows.setdefault(key, []).append(values)
        finally:
            obs.close()
    # A late diagnostics timer fires twice in a row: the second window is empty, not slow.
    ctrl = [w for w in windows.get(CONTROLLER, []) if w.get('window_s', 1.0) >= MIN_WINDOW_S]
    plan = windows.get(PLANNER, [])
    sim = windows.get(SIM_PREFIX, [])

    def col(rows, key):
        return [r.get(key) for r in rows]

    cores = os.cpu_count() or 1
    return {
        'seconds': wall,
        'controller_rate_hz': summary(col(ctrl, 'rate_hz'), min),
        'controller_target_hz': ctrl[-1].get('target_rate_hz') if ctrl else None,
        'joint_states_to_controller_hz': summary(col(ctrl, 'state_rate_hz'), min),
        'controller_compute_ms_p50': summary(col(ctrl, 'compute_ms_p50'), max),
        'latency_ms_p50': summary(col(ctrl, 'latency_ms_p50'), max),
        'latency_ms_p99': summary(col(ctrl, 'latency_ms_p99'), max),
        'planner_rate_hz': summary(col(plan, 'rate_hz'), min),
        'planner_compute_ms_p50': summary(col(plan, 'compute_ms_p50'), max),
        'sim_real_time_factor': summary(col(sim, 'real_time_factor'), min),
        'sim_step_rate_hz': summary(col(sim, 'step_rate_hz'), min),
        'cpu_percent_of_a_core': {n: (None if cpu0[n] is None or cpu1[n] is None
                                      else 100.0 * (cpu1[n] - cpu0[n]) / wall) for n in NODES},
        'machine_idle_percent': 100.0 * (idle1 - idle0) / max(total1 - total0, 1e-9),
        'cores': cores,
        'load_average': os.getloadavg(),
    }


def fmt(s, digits=1):
    """Format a :func:`summary` as ``median (worst)``."""
    if not s:
        return '-'
    return f'{s["median"]:.{digits}f} (worst {s["worst"]:.{digits}f})'


def report(r):
    """Return the human-readable table of :func:`measure`'s result."""
    cpu = r['cpu_percent_of_a_core']
    lines = [
        f'stack over {r["seconds"]:.1f} s wall, {r["cores"]} cores, load '
        f'{", ".join(f"{v:.2f}" for v in r["load_average"])}; per 1 s window: median (worst)',
        f'  controller       {fmt(r["controller_rate_hz"])} Hz (target '
        f'{r["controller_target_hz"]}), compute p50 {fmt(r["controller_compute_ms_p50"], 3)} ms',
        f'  joint_states in  {fmt(r["joint_states_to_controller_hz"])} Hz at the controller',
        f'  state->torque    p50 {fmt(r["latency_ms_p50"], 3)} ms, p99 '
        f'{fmt(r["latency_ms_p99"], 3)} ms',
        f'  planner          {fmt(r["planner_rate_hz"], 2)} Hz, compute p50 '
        f'{fmt(r["planner_compute_ms_p50"], 1)} ms',
        f'  sim              RTF {fmt(r["sim_real_time_factor"], 3)}, '
        f'{fmt(r["sim_step_rate_hz"])} steps/s',
        '  CPU % of a core  ' + ', '.join(
            f'{n} {"-" if v is None else f"{v:.1f}"}' for n, v in cpu.items())
        + f'; machine idle {r["machine_idle_percent"]:.1f} % of {r["cores"]} cores',
    ]
    return '\n'.join(lines)


def main(argv=None):
    """Entry point; returns the exit code (1 when the stack does not come up)."""
    args = build_parser().parse_args(argv)
    try:
        overrides = parse_sets(args.sets)
    except ValueError as exc:
        print(f'hmppi bench --stack: {exc}', file=sys.stderr)
        return 64
    if args.rate is not None:
        if not args.rate > 0:
            print('hmppi bench --stack: --rate must be > 0', file=sys.stderr)
            return 64
        overrides.setdefault('controller', []).append(f'rate:={float(args.rate)}')
    try:
        params = config_path(args.config)
    except (ValueError, OSError) as exc:
        print(f'hmppi bench --stack: {exc}', file=sys.stderr)
        return 64
    with tempfile.TemporaryDirectory(prefix='hmppi_stackbench_') as logs:
        try:
            result = measure(params, overrides, args.seconds, logs)
        except RuntimeError as exc:
            print(f'hmppi bench --stack: {exc}', file=sys.stderr)
            return 1
    result['config'] = str(params)
    result['overrides'] = overrides
    print(report(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
