"""``hmppi soak``: run the three nodes for a long time under pushes and goal changes, measure.

A fresh stack (:class:`~hmppi_ros.stack.launch.Stack`, own domain) runs for ``--minutes`` of
wall time (or ``sim_seconds`` of sim time, as the short test does). Goal changes and pushes are
scheduled on **sim time** (``ee_pose`` stamps): a new goal every ``--goal-every`` sim seconds
(starting at once) and a push every ``--push-every`` sim seconds (offset by half a period, so
the two never coincide). A loaded machine stretches the wall time of the run but does not change
what the stack is asked to do, so no outcome depends on wall-clock luck.

The goals are drawn (seeded) as the hand poses of joint configurations near the robot's ready
posture, each joint kept 10 % of its range inside its limits: reachable by construction, for
any robot description (a mobile robot's goals also move the base 0.5-1.5 m).

Measured:

- per wall minute, the min and median of each node's achieved rate and of the sim's real-time
  factor (RTF), from ``/diagnostics``;
- resident memory of every node from ``/proc``, and its growth after the warm-up (the first
  minute, or the first third of a shorter run);
- **no fall**: the hand's height against its reference's hand height, the reference being the
  planner's last ``reference_trajectory`` interpolated at the ``ee_pose`` stamp and put through
  core's kinematics. The hand must never be more than :data:`FALL_M` (5 cm) below it except
  during a push (from its start to :data:`PUSH_SETTLE_S` after its end);
- what each goal and push produced, and the watchdog events.

``--hog`` adds a CPU hog (``nice -n 0 python -c 'while True: pass'``, one core's worth) for the
whole run, started by this tool and always killed by it (``finally``, SIGTERM and, should this
process die first, the kernel's parent-death signal).

It passes (exit 0) when no node died, every push was accepted, a goal was reached, the hand
never fell, every node's resident memory grew less than ``--max-rss-growth`` (10 %) after the
warm-up and, without ``--hog``, every minute's median rate stayed within 10 % of the whole
run's (with the hog the rates are reported, not judged: the hog sets them). Goals not reached
within their period are reported; pushes land mid-motion by design.

This is not part of the test suite (too long); a 30 s version is (``test_ros_fault_soak.py``).
"""

import argparse
import bisect
import ctypes
import json
import math
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

from . import faults
from ..core.config import config_path

PUSHES = [(0.0, 0.0, -30.0), (20.0, 0.0, 0.0), (0.0, -20.0, 0.0), (0.0, 20.0, 10.0)]
PUSH_DURATION = 0.2
#: m: the hand more than this below its reference's hand is a fall
FALL_M = 0.05
#: s of sim time after a push's end still counted as "during the push"
PUSH_SETTLE_S = 1.0
HOG_CMD = ['nice', '-n', '0', sys.executable, '-c', 'while True: pass']
# Diagnostics keys whose per-minute min/median are reported: (node, key, label).
RATES = (('sim', 'step_rate_hz', 'sim step rate, Hz'),
         ('sim', 'real_time_factor', 'sim real-time factor'),
         ('controller', 'rate_hz', 'controller rate, Hz'),
         ('planner', 'rate_hz', 'planner rate, Hz'))
COMPUTE = (('controller', 'compute_ms_p50', 'controller compute p50, ms'),
           ('planner', 'compute_ms_p50', 'planner compute p50, ms'))
STEADY_TOLERANCE = 0.10
_PUSH_START = re.compile(r'from t = ([-+0-9.eE]+) s')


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


# --------------------------------------------------------------------------------------------
# Goals and the fall check (robot facts from the description, FK through core).

def soak_goals(robot, n=4, seed=0, spread=0.5, margin=0.1, max_tries=20000):
    """Seeded reachable goals: hand poses of joint configurations near the ready posture.

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription`
    :param n: number of goals
    :param seed: random seed
    :param spread: rad, largest offset of each joint from ``ready_q``
    :param margin: share of each joint's range kept clear of its limits
    :param max_tries: give up after this many draws
    :returns: ``[(position (3,), quaternion xyzw (4,))]``; each at least 15 % of the reach
        from the ready hand, above a tenth of the shoulder height
    :raises RuntimeError: when not enough configurations qualify
    """
    rng = np.random.default_rng(seed)
    ready = np.asarray(robot.ready_q, float)
    span = robot.q_max - robot.q_min
    lo, hi = robot.q_min + margin * span, robot.q_max - margin * span
    start, _ = faults.hand_pose(robot, ready)
    goals = []
    for _ in range(max_tries):
        if len(goals) == n:
            return goals
        q = np.clip(ready + rng.uniform(-spread, spread, ready.shape), lo, hi)
        base = None
        if robot.mobile:
            r, a = rng.uniform(0.5, 1.5), rng.uniform(-math.pi, math.pi)
            base = np.array([r * math.cos(a), r * math.sin(a), rng.uniform(-0.5, 0.5)])
        p, quat = faults.hand_pose(robot, q, base)
        if np.linalg.norm(p - start) < 0.15 * robot.reach:
            continue
        if p[2] < 0.1 * robot.shoulder_height:
            continue
        goals.append((p, quat))
    raise RuntimeError(f'only {len(goals)} of {n} soak goals found')


class References:
    """The planner's ``reference_trajectory`` messages, evaluated at any sim time.

    :param robot: the stack's robot description (joint names and the base coordinates)
    """

    def __init__(self, robot):
        self.robot = robot
        self.starts = []   # stamps, s (sorted: the controller's own stamp gate drops others)
        self.knots = []    # (times (K,), q (K, n), base (K, 3) or None)

    def add(self, msg):
        """Record one ``trajectory_msgs/JointTrajectory`` (malformed ones are skipped).

        :param msg: the message
        """
        names = list(msg.joint_names)
        try:
            idx = [names.index(j) for j in self.robot.joints]
            bidx = [names.index(j) for j in self.robot.base_joint_names]
        except ValueError:
            return
        if not msg.points:
            return
        t0 = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        times = np.array([t0 + p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
                          for p in msg.points])
        pos = np.array([list(p.positions) for p in msg.points], dtype=float)
        if pos.ndim != 2 or pos.shape[1] != len(names) or not np.all(np.isfinite(pos)):
            return
        if self.starts and t0 < self.starts[-1]:
            return
        self.starts.append(t0)
        self.knots.append((times, pos[:, idx], pos[:, bidx] if bidx else None))

    def at(self, t):
        """Reference joints (and base) at sim times ``t`` ``(N,)``, from the newest reference
        stamped at or before each; rows before the first reference are NaN.

        :returns: ``(q (N, n), base (N, 3) or None)``
        """
        t = np.asarray(t, float)
        q = np.full((t.size, self.robot.n_joints), np.nan)
        base = np.full((t.size, 3), np.nan) if self.robot.mobile else None
        for i, ti in enumerate(t):
            k = bisect.bisect_right(self.starts, ti) - 1
            if k < 0:
                continue
            times, kq, kb = self.knots[k]
            q[i] = [np.interp(ti, times, kq[:, j]) for j in range(kq.shape[1])]
            if base is not None and kb is not None:
                base[i] = [np.interp(ti, times, kb[:, j]) for j in range(3)]
        return q, base


def hand_heights(robot, q, base=None):
    """Hand heights (world z) of joint rows ``q`` ``(N, n)`` through core's kinematics.

    :param robot: robot description
    :param q: joint positions, rad
    :param base: ``(N, 3)`` base poses (mobile) or None
    :returns: ``(N,)`` m
    """
    import torch
    kin = faults.kinematics(robot)
    qt = torch.as_tensor(np.asarray(q, float))
    bt = None if base is None else torch.as_tensor(np.asarray(base, float))
    p, _ = kin.forward(qt, bt)
    return p[:, 2].numpy()


def falls(robot, refs, poses, windows, t_from, t_to):
    """Drops of the hand below its reference's hand over ``[t_from, t_to)`` (sim s).

    :param robot: robot description
    :param refs: :class:`References`
    :param poses: ``[(sim t, position (3,))]`` of ``ee_pose``
    :param windows: ``[(start, end)]`` push windows, sim s
    :param t_from: start, s
    :param t_to: end, s
    :returns: ``(times (N,), drop (N,) m, in_push (N,) bool)``, rows without a reference left out
    """
    pts = [(t, p) for t, p in poses if t_from <= t < t_to and np.all(np.isfinite(p))]
    if not pts:
        return np.zeros(0), np.zeros(0), np.zeros(0, bool)
    t = np.array([x[0] for x in pts])
    z = np.array([x[1][2] for x in pts])
    q, base = refs.at(t)
    ok = np.all(np.isfinite(q), axis=1)
    if base is not None:
        ok &= np.all(np.isfinite(base), axis=1)
    if not np.any(ok):
        return np.zeros(0), np.zeros(0), np.zeros(0, bool)
    t, z, q = t[ok], z[ok], q[ok]
    z_ref = hand_heights(robot, q, None if base is None else base[ok])
    in_push = np.zeros(t.size, bool)
    for a, b in windows:
        in_push |= (t >= a) & (t <= b)
    return t, z_ref - z, in_push


# --------------------------------------------------------------------------------------------
# The CPU hog.

def _parent_death_kill():
    """In the child: SIGKILL when the parent dies (Linux prctl PR_SET_PDEATHSIG)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)
    except (OSError, AttributeError):
        pass


class Hog:
    """One busy process at the default priority (``nice -n 0``), killed when this ends."""

    def __init__(self):
        self.proc = None

    def start(self):
        """Start the hog; return self."""
        self.proc = subprocess.Popen(HOG_CMD, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                     start_new_session=True, preexec_fn=_parent_death_kill)
        return self

    @property
    def pid(self):
        """The hog's pid (None before start)."""
        return None if self.proc is None else self.proc.pid

    def stop(self):
        """Kill the hog's process group and reap it (idempotent)."""
        if self.proc is None:
            return
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            pass
        self.proc = None


# --------------------------------------------------------------------------------------------

class Soak:
    """One soak run; see the module docstring.

    :param minutes: run length, wall minutes (ignored when ``sim_seconds`` is given)
    :param robot: config name (``fixed``, ``mobile``, ``iiwa``) or a params file
    :param push_every: sim s between pushes (0: none)
    :param goal_every: sim s between goals (0: none)
    :param sample_every: wall s between memory/CPU samples
    :param log_dir: folder for the node logs
    :param max_rss_growth: pass threshold (fraction)
    :param out: stream for progress lines
    :param domain_range: ``(lo, hi)`` ROS_DOMAIN_IDs to lease one from
    :param sim_seconds: run for this much sim time instead (wall limit ``wall_limit``)
    :param hog: run a CPU hog beside the stack
    :param seed: goal seed
    :param wall_limit: wall s a ``sim_seconds`` run may take
    """

    def __init__(self, minutes=10.0, robot='fixed', push_every=20.0, goal_every=60.0,
                 sample_every=5.0, log_dir=None, max_rss_growth=0.10, out=sys.stdout,
                 domain_range=(0, 101), sim_seconds=None, hog=False, seed=0,
                 wall_limit=900.0):
        self.domain_range = tuple(domain_range)
        self.minutes = float(minutes)
        self.robot = robot
        self.push_every = float(push_every)
        self.goal_every = float(goal_every)
        self.sample_every = float(sample_every)
        self.log_dir = Path(log_dir or tempfile.mkdtemp(prefix='hmppi_soak_'))
        self.max_rss_growth = float(max_rss_growth)
        self.out = out
        self.sim_seconds = None if sim_seconds is None else float(sim_seconds)
        self.hog = bool(hog)
        self.seed = int(seed)
        self.wall_limit = float(wall_limit)

    def say(self, text):
        """Print one progress line.

        :param text: the line
        """
        self.out.write(text + '\n')
        self.out.flush()

    def run(self):
        """Run the soak; return the result dict (``passed`` says whether it passed)."""
        from ..stack.launch import Observer, Stack
        params = config_path(self.robot)
        desc = faults.stack_robot(params)
        goals = soak_goals(desc, seed=self.seed)
        hog = Hog()
        previous = signal.getsignal(signal.SIGTERM)

        def on_term(signum, frame):
            raise KeyboardInterrupt
        signal.signal(signal.SIGTERM, on_term)
        stack = obs = None
        try:
            if self.hog:
                hog.start()
                self.say(f'[soak] CPU hog started (pid {hog.pid}): {" ".join(HOG_CMD)}')
            stack = Stack(params, self.log_dir, domain_range=self.domain_range)
            stack.start()
            obs = Observer(stack.domain_id, 'hmppi_soak')
            probe = faults.Probe(stack, obs, keep=100000)
            t_up0 = time.monotonic()
            probe.up(timeout=300.0)
            length = (f'{self.sim_seconds:g} s of sim time' if self.sim_seconds is not None
                      else f'{self.minutes:g} min')
            self.say(f'[soak] {desc.name} stack up in {time.monotonic() - t_up0:.1f} s '
                     f'(domain {stack.domain_id}, logs {self.log_dir}); running {length}')
            result = self._loop(stack, probe, desc, goals, hog)
        finally:
            if obs is not None:
                obs.close()
            codes = stack.stop() if stack is not None else {}
            hog.stop()
            signal.signal(signal.SIGTERM, previous)
        result['exit_codes'] = codes
        result['log_dir'] = str(self.log_dir)
        return result

    # ----------------------------------------------------------------------------------------
    def _loop(self, stack, probe, robot, goals_list, hog):
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        from std_srvs.srv import Trigger
        from trajectory_msgs.msg import JointTrajectory

        from ..ros import base_node as bn
        node = probe.node
        refs = References(robot)
        node.create_subscription(JointTrajectory, 'reference_trajectory', refs.add,
                                 bn.QOS_RELIABLE)
        pc = AsyncParameterClient(node, '/hmppi_sim')
        pc.wait_for_services(timeout_sec=60.0)
        push_cli = node.create_client(Trigger, '/hmppi_sim/push')
        push_cli.wait_for_service(timeout_sec=60.0)
        pids = {n: stack.pid(n) for n in stack.procs}
        if hog.pid is not None:
            pids['hog'] = hog.pid
        by_sim = self.sim_seconds is not None
        duration = self.wall_limit if by_sim else 60.0 * self.minutes
        t0 = time.time()
        probe.until(lambda: probe.sim_now() is not None, 60.0, 'ee_pose')
        sim0 = probe.sim_now()
        samples = {n: [] for n in pids}
        cpu_prev = {n: proc_sample(p)[1] for n, p in pids.items()}
        goals, pushes, windows = [], [], []
        drops = {'t': [], 'drop': [], 'in_push': []}
        checked_to = sim0
        next_sample = t0
        next_check = t0 + 10.0
        next_goal = sim0 if self.goal_every > 0 else math.inf
        next_push = sim0 + self.push_every / 2 if self.push_every > 0 else math.inf
        next_line = t0 + 60.0
        pending_push = None
        crashed, timed_out = {}, False
        seen = 0.0  # wall time up to which the planner's reports were read
        while True:
            now = time.time()
            sim = probe.sim_now()
            if by_sim and sim - sim0 >= self.sim_seconds and pending_push is None:
                break
            if now - t0 >= duration:
                timed_out = by_sim
                break
            probe.obs.executor.spin_once(timeout_sec=0.02)
            now = time.time()
            sim = probe.sim_now()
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
            if by_sim:
                left_sim = self.sim_seconds - (sim - sim0)
            else:
                rtf = (probe.diag('sim') or {}).get('real_time_factor', 1.0)
                left_sim = (duration - (now - t0)) * (rtf if isinstance(rtf, float) else 1.0)
            if sim >= next_goal and left_sim < min(10.0, 0.5 * self.goal_every):
                next_goal = math.inf
            if sim >= next_push and left_sim < 2.0:
                next_push = math.inf
            if sim >= next_goal:
                pos, quat = goals_list[len(goals) % len(goals_list)]
                probe.send_goal(pos, quat)
                goals.append({'t_s': now - t0, 'sim_t_s': sim - sim0,
                              'position': [float(v) for v in pos],
                              'orientation': [float(v) for v in quat], 'wall': now,
                              'reached': False, 'time_to_goal_s': None,
                              'best_position_error_m': None, 'last_errors': None})
                next_goal += self.goal_every
            if sim >= next_push and pending_push is None:
                f = PUSHES[len(pushes) % len(PUSHES)]
                fut = pc.set_parameters([
                    Parameter('push.force', Parameter.Type.DOUBLE_ARRAY, list(f)),
                    Parameter('push.duration', Parameter.Type.DOUBLE, PUSH_DURATION)])
                pending_push = {'t_s': now - t0, 'force': list(f), 'stage': 'params',
                                'future': fut, 'sim': sim}
                next_push += self.push_every
            if pending_push is not None and pending_push['future'].done():
                if pending_push['stage'] == 'params':
                    pending_push['stage'] = 'call'
                    pending_push['future'] = push_cli.call_async(Trigger.Request())
                else:
                    r = pending_push['future'].result()
                    m = _PUSH_START.search(r.message or '')
                    start = float(m.group(1)) if m else pending_push['sim']
                    if r.success:
                        windows.append((start, start + PUSH_DURATION + PUSH_SETTLE_S))
                    pushes.append({'t_s': pending_push['t_s'], 'sim_t_s': start - sim0,
                                   'force': pending_push['force'],
                                   'success': bool(r.success), 'message': r.message})
                    pending_push = None
            self._goal_bookkeeping(probe, goals, seen)
            seen = now
            if now >= next_check:
                # Evaluate the fall check up to 1 s behind the newest pose (its reference is in).
                t_to = sim - 1.0
                if t_to > checked_to:
                    self._check(robot, refs, probe, windows, checked_to, t_to, drops)
                    checked_to = t_to
                next_check += 10.0
            if now >= next_line:
                self.say(self._progress(probe, now - t0, samples))
                next_line += 60.0
        t_end = time.time()
        # The rest of the fall check (every push window is known by now).
        self._check(robot, refs, probe, windows, checked_to, probe.sim_now() + 1e-9, drops)
        result = self._summary(probe, t0, t_end, samples, goals, pushes, crashed, drops, hog)
        result['timed_out'] = timed_out
        result['sim_seconds_run'] = probe.sim_now() - sim0
        result['references'] = len(refs.starts)
        if timed_out:
            result['passed'] = False
        return result

    @staticmethod
    def _check(robot, refs, probe, windows, t_from, t_to, drops):
        t, d, p = falls(robot, refs, probe.poses, windows, t_from, t_to)
        drops['t'].extend(t.tolist())
        drops['drop'].extend(d.tolist())
        drops['in_push'].extend(p.tolist())

    @staticmethod
    def _goal_bookkeeping(probe, goals, seen):
        """Goal outcomes from the planner's diagnostics (goal_position tells which goal)."""
        for wall, d in reversed(probe.diags.get('hmppi_planner: planning', [])):
            if wall <= seen:
                break
            g = goals[-1] if goals else None
            if g is None or wall <= g['wall'] or \
                    not np.allclose(d.get('goal_position', [0] * 3), g['position'], atol=1e-6):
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

    def _progress(self, probe, elapsed, samples):
        """One line per minute: rates now and memory."""
        s = probe.diag('sim') or {}
        c = probe.diag('controller') or {}
        p = probe.diag('planner') or {}
        rss = ' '.join(f'{n} {v[-1][1] / 1024:.0f}' for n, v in samples.items()
                       if v and v[-1][1] and n != 'hog')
        return (f'[soak] {elapsed / 60:.1f} min | sim {s.get("step_rate_hz", 0):.0f} Hz RTF '
                f'{s.get("real_time_factor", 0):.2f} | ctrl {c.get("rate_hz", 0):.0f} Hz | '
                f'plan {p.get("rate_hz", 0):.1f} Hz | RSS MiB {rss} | load '
                f'{os.getloadavg()[0]:.1f}')

    def _summary(self, probe, t0, t_end, samples, goals, pushes, crashed, drops, hog):
        names = {'sim': 'hmppi_sim: physics', 'planner': 'hmppi_planner: planning',
                 'controller': 'hmppi_controller: control'}
        # The last second is loop bookkeeping, not a minute of its own.
        wall_minutes = max((t_end - t0 - 1.0) / 60.0, 1e-6)
        series = {}
        for node, key, label in RATES + COMPUTE:
            series[label] = [(t, d.get(key)) for t, d in probe.diags.get(names[node], [])
                             if t >= t0]
        minutes = {label: per_minute(v, t0, wall_minutes) for label, v in series.items()}
        rates_steady = {label: steady(minutes[label]) for _, _, label in RATES}
        warmup = min(60.0, 20.0 * wall_minutes)
        memory = {}
        for n, v in samples.items():
            base, final, peak, growth = rss_growth([(t, r) for t, r, _ in v], t0, warmup)
            cpu = [c for _, _, c in v if c is not None]
            memory[n] = {'rss_baseline_mib': None if base is None else base / 1024,
                         'rss_final_mib': None if final is None else final / 1024,
                         'rss_peak_mib': None if peak is None else peak / 1024,
                         'rss_growth': growth,
                         'cpu_percent_median': float(np.median(cpu)) if cpu else None}
        hog_mem = memory.pop('hog', None)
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
        fall = fall_summary(drops)
        mem_ok = all(m['rss_growth'] is not None and m['rss_growth'] < self.max_rss_growth
                     for m in memory.values())
        pushes_ok = all(p['success'] for p in pushes)
        reached = any(g['reached'] for g in goals) or self.goal_every <= 0
        passed = (not crashed and mem_ok and pushes_ok and reached and fall['no_fall']
                  and (self.hog or all(rates_steady.values())))
        return {'minutes': wall_minutes, 'robot': self.robot, 'push_every_s': self.push_every,
                'goal_every_s': self.goal_every, 'warmup_s': warmup, 'crashed': crashed,
                'per_minute': minutes, 'rates_steady': rates_steady, 'memory': memory,
                'memory_ok': mem_ok, 'goals': goals, 'pushes': pushes, 'events': events,
                'diagnostic_levels': levels, 'passed': passed, 'fall': fall,
                'hog': None if hog_mem is None else {
                    'cmd': ' '.join(HOG_CMD), 'cpu_percent_median':
                    hog_mem['cpu_percent_median']},
                'load_average': list(os.getloadavg())}


def fall_summary(drops):
    """Summarise the fall check.

    :param drops: ``{'t': [...], 'drop': [...], 'in_push': [...]}`` (drop > 0: hand below)
    """
    d = np.asarray(drops['drop'], float)
    p = np.asarray(drops['in_push'], bool)
    t = np.asarray(drops['t'], float)
    out = {'samples': int(d.size), 'fall_m': FALL_M, 'push_settle_s': PUSH_SETTLE_S,
           'max_drop_m': None, 'max_drop_t_s': None, 'max_drop_in_push_m': None,
           'samples_over': 0, 'no_fall': False}
    if d.size == 0:
        return out
    outside = ~p
    if np.any(outside):
        k = int(np.argmax(np.where(outside, d, -np.inf)))
        out['max_drop_m'], out['max_drop_t_s'] = float(d[k]), float(t[k])
        out['samples_over'] = int(np.sum(d[outside] > FALL_M))
    if np.any(p):
        out['max_drop_in_push_m'] = float(np.max(d[p]))
    out['no_fall'] = out['samples_over'] == 0
    # Per sim second: the largest drop outside pushes (None: none there), for plots and reading.
    series = []
    if t.size:
        sec = np.floor(t).astype(int)
        for s_ in range(int(sec.min()), int(sec.max()) + 1):
            m = (sec == s_) & outside
            series.append([s_, float(d[m].max()) if np.any(m) else None])
    out['max_drop_per_second'] = series
    return out


def report(result, out=sys.stdout):
    """Print a soak result as text tables.

    :param result: :meth:`Soak.run` output
    :param out: stream
    """
    w = out.write
    w(f'\nsoak: {result["robot"]}, {result["minutes"]:.3g} min wall, '
      f'{result.get("sim_seconds_run", 0):.1f} s sim, push every {result["push_every_s"]:g} s '
      f'sim, new goal every {result["goal_every_s"]:g} s sim\n')
    if result.get('hog'):
        w(f'CPU hog: {result["hog"]["cmd"]} (median {result["hog"]["cpu_percent_median"] or 0:.0f}'
          ' % of a core)\n')
    w(f'crashed: {result["crashed"] or "none"}; exit codes {result.get("exit_codes")}'
      + ('; TIMED OUT' if result.get('timed_out') else '') + '\n')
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
      f'run\'s): {result["rates_steady"]}' + (' (reported only: hog)' if result.get('hog')
                                               else '') + '\n')
    w(f'\nresident memory after the {result["warmup_s"]:g} s warm-up (MiB):\n')
    for n, m in result['memory'].items():
        if m['rss_baseline_mib'] is None:
            w(f'  {n}: no samples\n')
            continue
        w(f'  {n}: {m["rss_baseline_mib"]:.1f} -> {m["rss_final_mib"]:.1f} (peak '
          f'{m["rss_peak_mib"]:.1f}), growth {100 * m["rss_growth"]:+.2f} %, CPU median '
          f'{m["cpu_percent_median"] or 0:.0f} % of a core\n')
    f = result.get('fall') or {}
    if f:
        w(f'\nno fall (hand > {100 * f["fall_m"]:.0f} cm below its reference, outside pushes '
          f'+ {f["push_settle_s"]:g} s): ' + ('yes' if f['no_fall'] else 'NO') +
          f'; {f["samples"]} ee_pose samples, max drop outside pushes '
          + ('-' if f['max_drop_m'] is None else
             f'{100 * f["max_drop_m"]:.2f} cm (t {f["max_drop_t_s"]:.1f} s)')
          + ', in pushes ' + ('-' if f['max_drop_in_push_m'] is None else
                              f'{100 * f["max_drop_in_push_m"]:.2f} cm')
          + f', samples over {f["samples_over"]}\n')
    w('\ngoals:\n')
    for g in result['goals']:
        ttg = g['time_to_goal_s']
        last = [float(x) if isinstance(x, (int, float)) else math.nan
                for x in (g.get('last_errors') or [None, None])]
        w(f'  t {g["t_s"]:6.1f} s {np.round(g["position"], 3).tolist()}: ' + (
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
        'Run a fresh three-node stack for a long time with pushes and goal changes (on sim '
        'time); report rates and RTF per minute, memory growth, the fall check and watchdog '
        'events. Exit 0 when it passed.'))
    p.add_argument('--minutes', type=float, default=10.0, help='run length, wall minutes')
    p.add_argument('--robot', default='fixed',
                   help='config: fixed, mobile, iiwa or a params file (default fixed)')
    p.add_argument('--hog', action='store_true',
                   help='run a CPU hog (nice -n 0 python -c "while True: pass") beside it')
    p.add_argument('--push-every', type=float, default=20.0,
                   help='sim s between pushes (0: none)')
    p.add_argument('--goal-every', type=float, default=60.0,
                   help='sim s between goals (0: none)')
    p.add_argument('--seed', type=int, default=0, help='goal seed')
    p.add_argument('--sample-every', type=float, default=5.0,
                   help='s between memory/CPU samples')
    p.add_argument('--max-rss-growth', type=float, default=0.10,
                   help='largest accepted memory growth after the warm-up (fraction)')
    p.add_argument('--domains', type=int, nargs=2, default=(0, 101), metavar=('LO', 'HI'),
                   help='ROS_DOMAIN_IDs to lease the stack\'s own domain from')
    p.add_argument('--log-dir', help='node logs (default: a temporary folder)')
    p.add_argument('--json', help='write the full result to this file')
    args = p.parse_args(argv)
    if args.minutes <= 0:
        p.error('--minutes must be > 0')
    soak = Soak(args.minutes, args.robot, args.push_every, args.goal_every, args.sample_every,
                args.log_dir, args.max_rss_growth, domain_range=tuple(args.domains),
                hog=args.hog, seed=args.seed)
    result = soak.run()
    report(result)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2, default=float))
        print(f'wrote {args.json}')
    return 0 if result['passed'] else 1


if __name__ == '__main__':
    raise SystemExit(main())
