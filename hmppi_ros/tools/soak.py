"""``hmppi soak``: run the three nodes for a long time under pushes and goal changes, measure.

A fresh stack (:class:`~hmppi_ros.stack.launch.Stack`, own domain) runs for ``--minutes``
(wall time) while this tool sends a new goal every ``--goal-every`` seconds (starting at 0) and
a push every ``--push-every`` seconds (offset by half a period, so pushes and goal changes never
coincide), and samples every node's resident memory and CPU time from ``/proc``. It prints,
per minute, the min and median of each node's achieved rate from ``/diagnostics``, the memory
growth after the warm-up (the first minute, or the first third of a shorter run), what each
goal and push produced, and the watchdog events; ``--json`` writes all of it.

It passes (exit 0) when no node died, every node's resident memory grew less than
``--max-rss-growth`` (10 %) after the warm-up, and every minute's median rate stayed within
10 % of the whole run's median (rates steady). Goals that were not reached in their period are
reported but do not fail the run (pushes land mid-motion by design).

This is not part of the test suite (too long); a 30 s version is (``test_ros_fault_soak.py``).
"""

import argparse
import json
import math
import os
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

GOALS = {
    'fixed': [(0.45, -0.1, 0.45), (0.4, 0.3, 0.5), (0.55, 0.0, 0.3), (0.5, 0.2, 0.4)],
    'mobile': [(1.0, -0.5, 0.5), (0.0, 0.5, 0.6), (1.5, 0.5, 0.4), (0.5, 0.0, 0.5)],
}
PUSHES = [(0.0, 0.0, -30.0), (20.0, 0.0, 0.0), (0.0, -20.0, 0.0), (0.0, 20.0, 10.0)]
PUSH_DURATION = 0.2
# Diagnostics keys whose per-minute min/median are reported: (node, key, label).
RATES = (('sim', 'step_rate_hz', 'sim step rate, Hz'),
         ('sim', 'real_time_factor', 'sim real-time factor'),
         ('controller', 'rate_hz', 'controller rate, Hz'),
         ('planner', 'rate_hz', 'planner rate, Hz'))
COMPUTE = (('controller', 'compute_ms_p50', 'controller compute p50, ms'),
           ('planner', 'compute_ms_p50', 'planner compute p50, ms'))
STEADY_TOLERANCE = 0.10


def proc_sample(pid):
    """Return ``(rss_kb, cpu_s)`` of a process from ``/proc`` (None, None if gone).

    :param pid: process id
    """
    try:
        with open(f'/proc/{pid}/status') as f:
            rss = next(int(ln.split()[1]) for ln in f if ln.startswith('VmRSS:'))
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
        ticks = os.sysconf('SC_CLK_TCK')
        return rss, (int(fields[11]) + int(fields[12])) / ticks
    except (OSError, StopIteration, ValueError, IndexError):
        return None, None


def per_minute(series, t0, minutes):
    """Return ``[{minute, n, min, median}]`` of ``(wall t, value)`` samples by minute.

    :param series: samples
    :param t0: wall time of the run's start
    :param minutes: run length in minutes (the last bucket may be partial)
    """
    out = []
    for m in range(int(math.ceil(minutes - 1e-9))):
        vals = [v for t, v in series if m * 60.0 <= t - t0 < (m + 1) * 60.0
                and isinstance(v, (int, float)) and not isinstance(v, bool)
                and math.isfinite(v)]
        out.append({'minute': m + 1, 'n': len(vals),
                    'min': float(np.min(vals)) if vals else None,
                    'median': float(np.median(vals)) if vals else None})
    return out


def steady(buckets, tolerance=STEADY_TOLERANCE):
    """Return True when every bucket's median is within ``tolerance`` of their median.

    :param buckets: :func:`per_minute` output
    :param tolerance: relative band
    """
    meds = [b['median'] for b in buckets if b['median'] is not None]
    if not meds:
        return False
    ref = float(np.median(meds))
    return all(abs(m - ref) <= tolerance * abs(ref) for m in meds)


def rss_growth(samples, t0, warmup):
    """Return ``(baseline_kb, final_kb, max_kb, growth)`` of ``(wall t, rss_kb)`` samples.

    :param samples: samples of one process
    :param t0: wall start
    :param warmup: s; the baseline is the first sample at or after it
    """
    good = [(t, v) for t, v in samples if v is not None]
    after = [v for t, v in good if t - t0 >= warmup]
    if not after:
        return None, None, None, None
    base, final = after[0], after[-1]
    return base, final, max(after), (final - base) / base


class Soak:
    """One soak run; see the module docstring.

    :param minutes: run length, wall minutes
    :param robot: ``fixed`` or ``mobile``
    :param push_every: s between pushes (0: none)
    :param goal_every: s between goals (0: none)
    :param sample_every: s between memory/CPU samples
    :param log_dir: folder for the node logs
    :param max_rss_growth: pass threshold (fraction)
    :param out: stream for progress lines
    :param domain_range: ``(lo, hi)`` ROS_DOMAIN_IDs to lease one from (the tests use 95-101)
    """

    def __init__(self, minutes=10.0, robot='fixed', push_every=20.0, goal_every=60.0,
                 sample_every=5.0, log_dir=None, max_rss_growth=0.10, out=sys.stdout,
                 domain_range=(0, 101)):
        self.domain_range = tuple(domain_range)
        self.minutes = float(minutes)
        self.robot = robot
        self.push_every = float(push_every)
        self.goal_every = float(goal_every)
        self.sample_every = float(sample_every)
        self.log_dir = Path(log_dir or tempfile.mkdtemp(prefix='hmppi_soak_'))
        self.max_rss_growth = float(max_rss_growth)
        self.out = out

    def say(self, text):
        """Print one progress line.

        :param text: the line
        """
        self.out.write(text + '\n')
        self.out.flush()

    def run(self):
        """Run the soak; return the result dict (``passed`` says whether it passed)."""
        from ..core.config import config_path
        from .faults import Probe
        from ..stack.launch import Observer, Stack
        stack = Stack(config_path(self.robot), self.log_dir, domain_range=self.domain_range)
        stack.start()
        obs = Observer(stack.domain_id, 'hmppi_soak')
        try:
            probe = Probe(stack, obs, keep=100000)
            t_up0 = time.monotonic()
            probe.up(timeout=180.0)
            self.say(f'[soak] {self.robot} stack up in {time.monotonic() - t_up0:.1f} s '
                     f'(domain {stack.domain_id}, logs {self.log_dir}); running '
                     f'{self.minutes:g} min')
            result = self._loop(stack, probe)
        finally:
            obs.close()
            codes = stack.stop()
        result['exit_codes'] = codes
        result['log_dir'] = str(self.log_dir)
        return result

    # ----------------------------------------------------------------------------------------
    def _loop(self, stack, probe):
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        from std_srvs.srv import Trigger
        node = probe.node
        pc = AsyncParameterClient(node, '/hmppi_sim')
        pc.wait_for_services(timeout_sec=30.0)
        push_cli = node.create_client(Trigger, '/hmppi_sim/push')
        push_cli.wait_for_service(timeout_sec=30.0)
        pids = {n: stack.pid(n) for n in stack.procs}
        duration = 60.0 * self.minutes
        goals_list = GOALS[self.robot]
        t0 = time.time()
        samples = {n: [] for n in pids}
        cpu_prev = {n: proc_sample(p)[1] for n, p in pids.items()}
        goals, pushes = [], []
        next_sample = t0
        next_goal = t0 if self.goal_every > 0 else math.inf
        next_push = t0 + self.push_every / 2 if self.push_every > 0 else math.inf
        next_line = t0 + 60.0
        pending_push = None
        crashed = {}
        seen = 0.0  # wall time up to which the planner's reports were read
        while True:
            now = time.time()
            if now - t0 >= duration:
                break
            obs_left = min(next_sample, next_goal, next_push, next_line, t0 + duration) - now
            probe.obs.executor.spin_once(timeout_sec=max(0.0, min(obs_left, 0.05)))
            now = time.time()
            dead = stack.dead()
            if dead:
                crashed = dead
                self.say(f'[soak] node(s) died at {now - t0:.1f} s: {dead}')
                break
            if now >= next_sample:
                for n, p in pids.items():
                    rss, cpu = proc_sample(p)
                    prev = cpu_prev[n]
                    share = None if cpu is None or prev is None else \
                        100.0 * (cpu - prev) / self.sample_every
                    samples[n].append((now, rss, share))
                    cpu_prev[n] = cpu
                next_sample += self.sample_every
            # Nothing new near the end, where its outcome could not be seen any more.
            left = duration - (now - t0)
            if now >= next_goal and left < min(10.0, 0.5 * self.goal_every):
                next_goal = math.inf
            if now >= next_push and left < 2.0:
                next_push = math.inf
            if now >= next_goal:
                g = goals_list[len(goals) % len(goals_list)]
                probe.send_goal(g)
                goals.append({'t_s': now - t0, 'position': list(g), 'wall': now,
                              'reached': False, 'time_to_goal_s': None,
                              'best_position_error_m': None, 'last_errors': None})
                next_goal += self.goal_every
            if now >= next_push and pending_push is None:
                f = PUSHES[len(pushes) % len(PUSHES)]
                fut = pc.set_parameters([
                    Parameter('push.force', Parameter.Type.DOUBLE_ARRAY, list(f)),
                    Parameter('push.duration', Parameter.Type.DOUBLE, PUSH_DURATION)])
                pending_push = {'t_s': now - t0, 'force': list(f), 'stage': 'params',
                                'future': fut}
                next_push += self.push_every
            if pending_push is not None and pending_push['future'].done():
                if pending_push['stage'] == 'params':
                    pending_push['stage'] = 'call'
                    pending_push['future'] = push_cli.call_async(Trigger.Request())
                else:
                    r = pending_push['future'].result()
                    pushes.append({'t_s': pending_push['t_s'], 'force': pending_push['force'],
                                   'success': bool(r.success), 'message': r.message})
                    pending_push = None
            # Goal bookkeeping from the planner's diagnostics (goal_position tells which goal).
            for wall, d in reversed(probe.diags.get('hmppi_planner: planning', [])):
                if wall <= seen:
                    break
                g = goals[-1] if goals else None
                if g is None or wall <= g['wall'] or \
                        not np.allclose(d.get('goal_position', [0] * 3), g['position']):
                    continue
                pe, oe = d.get('position_error_m'), d.get('orientation_error_rad')
                if isinstance(pe, float) and math.isfinite(pe):
                    # Newest first: the first report seen is the last one of the period.
                    g['last_errors'] = g['last_errors'] or [pe, oe]
                    best = g['best_position_error_m']
                    g['best_position_error_m'] = pe if best is None else min(best, pe)
                if not g['reached'] and d.get('goal_reached') is True:
                    g['reached'] = True
                    g['time_to_goal_s'] = d.get('time_to_goal_s')
            seen = now
            if now >= next_line:
                self.say(self._progress(probe, now - t0, samples))
                next_line += 60.0
        return self._summary(probe, t0, samples, goals, pushes, crashed)

    def _progress(self, probe, elapsed, samples):
        """One line per minute: rates now and memory."""
        s = probe.diag('sim') or {}
        c = probe.diag('controller') or {}
        p = probe.diag('planner') or {}
        rss = ' '.join(f'{n} {v[-1][1] / 1024:.0f}' for n, v in samples.items()
                       if v and v[-1][1])
        return (f'[soak] {elapsed / 60:.1f} min | sim {s.get("step_rate_hz", 0):.0f} Hz RTF '
                f'{s.get("real_time_factor", 0):.2f} | ctrl {c.get("rate_hz", 0):.0f} Hz | '
                f'plan {p.get("rate_hz", 0):.1f} Hz | RSS MiB {rss}')

    def _summary(self, probe, t0, samples, goals, pushes, crashed):
        names = {'sim': 'hmppi_sim: physics', 'planner': 'hmppi_planner: planning',
                 'controller': 'hmppi_controller: control'}
        series = {}
        for node, key, label in RATES + COMPUTE:
            series[label] = [(t, d.get(key)) for t, d in probe.diags.get(names[node], [])
                             if t >= t0]
        minutes = {label: per_minute(v, t0, self.minutes) for label, v in series.items()}
        rates_steady = {label: steady(minutes[label]) for _, _, label in RATES}
        warmup = min(60.0, 20.0 * self.minutes)
        memory = {}
        for n, v in samples.items():
            base, final, peak, growth = rss_growth([(t, r) for t, r, _ in v], t0, warmup)
            cpu = [c for _, _, c in v if c is not None]
            memory[n] = {'rss_baseline_mib': None if base is None else base / 1024,
                         'rss_final_mib': None if final is None else final / 1024,
                         'rss_peak_mib': None if peak is None else peak / 1024,
                         'rss_growth': growth,
                         'cpu_percent_median': float(np.median(cpu)) if cpu else None}
        last = {n: (probe.diag(n) or {}) for n in ('sim', 'planner', 'controller')}
        events = {
            'sim_hold_events': last['sim'].get('hold_events'),
            'sim_dropped_commands': last['sim'].get('dropped_commands'),
            'sim_clipped_commands': last['sim'].get('clipped_commands'),
            'sim_late_ticks_last_window': last['sim'].get('late_ticks'),
            'controller_hold_events': last['controller'].get('hold_events'),
            'controller_torque_clipped_cycles': last['controller'].get('torque_clipped_cycles'),
            'planner_rejected_goals': last['planner'].get('rejected_goals'),
        }
        levels = {}
        for n, name in names.items():
            lv = [d['_level'] for t, d in probe.diags.get(name, []) if t >= t0]
            levels[n] = {'ok': lv.count(0), 'warn': lv.count(1), 'error': lv.count(2)}
        for g in goals:
            g.pop('wall', None)
        mem_ok = all(m['rss_growth'] is not None and m['rss_growth'] < self.max_rss_growth
                     for m in memory.values())
        passed = not crashed and mem_ok and all(rates_steady.values())
        return {'minutes': self.minutes, 'robot': self.robot, 'push_every_s': self.push_every,
                'goal_every_s': self.goal_every, 'warmup_s': warmup, 'crashed': crashed,
                'per_minute': minutes, 'rates_steady': rates_steady, 'memory': memory,
                'memory_ok': mem_ok, 'goals': goals, 'pushes': pushes, 'events': events,
                'diagnostic_levels': levels, 'passed': passed,
                'load_average': list(os.getloadavg())}


def report(result, out=sys.stdout):
    """Print a soak result as text tables.

    :param result: :meth:`Soak.run` output
    :param out: stream
    """
    w = out.write
    w(f'\nsoak: {result["robot"]} base, {result["minutes"]:g} min, push every '
      f'{result["push_every_s"]:g} s, new goal every {result["goal_every_s"]:g} s\n')
    w(f'crashed: {result["crashed"] or "none"}; exit codes {result.get("exit_codes")}\n')
    w('\nper-minute rates, min / median:\n')
    labels = list(result['per_minute'])
    n = max(len(v) for v in result['per_minute'].values())
    w('  ' + 'minute'.ljust(8) + ''.join(lb[:28].ljust(30) for lb in labels) + '\n')
    for i in range(n):
        cells = []
        for lb in labels:
            b = result['per_minute'][lb][i]
            cells.append('-' if b['median'] is None else f'{b["min"]:.4g} / {b["median"]:.4g}')
        w('  ' + str(i + 1).ljust(8) + ''.join(c.ljust(30) for c in cells) + '\n')
    w(f'rates steady (every minute\'s median within {100 * STEADY_TOLERANCE:.0f} % of the '
      f'run\'s): {result["rates_steady"]}\n')
    w(f'\nresident memory after the {result["warmup_s"]:g} s warm-up (MiB):\n')
    for n, m in result['memory'].items():
        if m['rss_baseline_mib'] is None:
            w(f'  {n}: no samples\n')
            continue
        w(f'  {n}: {m["rss_baseline_mib"]:.1f} -> {m["rss_final_mib"]:.1f} (peak '
          f'{m["rss_peak_mib"]:.1f}), growth {100 * m["rss_growth"]:+.2f} %, CPU median '
          f'{m["cpu_percent_median"] or 0:.0f} % of a core\n')
    w('\ngoals:\n')
    for g in result['goals']:
        ttg = g['time_to_goal_s']
        last = [float(x) if isinstance(x, (int, float)) else math.nan
                for x in (g.get('last_errors') or [None, None])]
        w(f'  t {g["t_s"]:6.1f} s {g["position"]}: ' + (
            f'reached, time to goal {ttg:.2f} s sim' if g['reached'] else
            f'not reached (last error {last[0]:.4f} m {last[1]:.3f} rad, best '
            f'{g.get("best_position_error_m") or math.nan:.4f} m)') + '\n')
    ok = sum(p['success'] for p in result['pushes'])
    w(f'\npushes: {ok}/{len(result["pushes"])} accepted\n')
    w(f'events: {result["events"]}\n')
    w(f'diagnostics levels (count of 1 Hz reports): {result["diagnostic_levels"]}\n')
    w(f'load average at the end: {[round(v, 2) for v in result["load_average"]]}\n')
    w(f'\n{"PASSED" if result["passed"] else "FAILED"}\n')


def main(argv=None):
    """Entry point of ``hmppi soak``."""
    p = argparse.ArgumentParser(prog='hmppi soak', description=(
        'Run a fresh three-node stack for a long time with pushes and goal changes; report '
        'rates per minute, memory growth and watchdog events. Exit 0 when it passed.'))
    p.add_argument('--minutes', type=float, default=10.0, help='run length, wall minutes')
    p.add_argument('--robot', choices=('fixed', 'mobile'), default='fixed')
    p.add_argument('--push-every', type=float, default=20.0, help='s between pushes (0: none)')
    p.add_argument('--goal-every', type=float, default=60.0, help='s between goals (0: none)')
    p.add_argument('--sample-every', type=float, default=5.0,
                   help='s between memory/CPU samples')
    p.add_argument('--max-rss-growth', type=float, default=0.10,
                   help='largest accepted memory growth after the warm-up (fraction)')
    p.add_argument('--log-dir', help='node logs (default: a temporary folder)')
    p.add_argument('--json', help='write the full result to this file')
    args = p.parse_args(argv)
    if args.minutes <= 0:
        p.error('--minutes must be > 0')
    soak = Soak(args.minutes, args.robot, args.push_every, args.goal_every, args.sample_every,
                args.log_dir, args.max_rss_growth)
    result = soak.run()
    report(result)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
        print(f'wrote {args.json}')
    return 0 if result['passed'] else 1


if __name__ == '__main__':
    raise SystemExit(main())
