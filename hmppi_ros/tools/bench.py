"""``hmppi bench``: per-step compute time of the planner, the controller and a peer baseline.

Three workloads run in one process, one after the other, with the same torch thread count:

- ``planner_step_ms``: :meth:`StormPlanner.optimize` with ``PlannerConfig()`` (K = 1000,
  H = 20, the full fixed-base cost set: pose, equilibrium, joint limits, stop, velocity);
- ``controller_step_ms``: :meth:`EnergyController.step` with ``ControllerConfig()`` (K = 500,
  H = 2) on a 21-knot reference like the planner's;
- ``peer_pytorch_mppi_step_ms``: the *same planning problem* (state ``[q, qd]``, joint
  accelerations, the planner's time grid, goal, bounds, temperature, cost terms and discount)
  solved by ``pytorch_mppi.MPPI.command()`` with pytorch-kinematics forward kinematics, one
  call per horizon step as pytorch_mppi's rollout loop makes them.

``--world FILE`` adds the collision terms' price (issue 11): the planner and the controller
with ``obstacle`` (and ``self_collision``) against that world, alternated call by call with the
plain ones (:func:`run_world`).

``--scaling`` times the planner over a ``K x H`` grid (default ``K`` in 250, 1000, 4000, 16000
and ``H`` in 10, 20, 40) and the controller over its own (``K`` in 100, 500, 2000, ``H`` in 2,
5), visiting the cells round robin (each visit warms the cell's caches with one untimed call)
so load bursts from other processes spread over them. It fits ``ms = a + b K H`` by least
squares on the relative error (``b`` is the cost of one sample-step, ``a`` the fixed per-call
overhead: Python, op dispatch, the softmax and the mean update on small tensors), and
searches the largest ``K`` whose median planner step fits one planner period
(``1 / PlannerConfig().rate`` = 100 ms) at ``H = 20``: it starts from the fit and re-measures
until a measured ``K`` fits and ``K + 5 %`` does not. Every CUDA device torch sees is
benchmarked too (``--device auto``, the default); none is ever required.

The benchmarks call only the public API (``StormPlanner(cfg)``, ``EnergyController(cfg)``, the
config dataclasses, ``RobotState``, ``Reference``) and take the ready pose from the robot
description. The peer also needs the planner's cost terms and its FK chain; a failure there is
reported as the peer's error, while a failure of our own planner or controller makes
``hmppi bench`` exit 1. Warm-up calls are excluded. Usage::

    hmppi bench [--json FILE] [--repeats N] [--threads N] [--warmup N] [--world FILE]
    hmppi bench --scaling [--json FILE] [--device cpu|cuda|auto] [--planner-k 250,1000 ...]
    python -m hmppi_ros.tools.bench ...
"""

import argparse
import json
import math
import os
import platform
import sys
import time

import numpy as np
import torch

KEYS = ('planner_step_ms', 'controller_step_ms', 'peer_pytorch_mppi_step_ms')
CONTROLLER_FACTOR = 10   # the controller step is ~10x cheaper: time more of them
ROBOT = 'fixed'

SCALING_PLANNER_K = (250, 1000, 4000, 16000)
SCALING_PLANNER_H = (10, 20, 40)
SCALING_CONTROLLER_K = (100, 500, 2000)
SCALING_CONTROLLER_H = (2, 5)
KMAX_HORIZON = 20
KMAX_STEP = 50          # the K search works in multiples of this
KMAX_TRIES = 6          # measurements of the K search at most
KMAX_LIMIT = 100000     # PlannerConfig.num_samples' upper bound


def cpu_name():
    """Return the CPU model name (``/proc/cpuinfo``, else :func:`platform.processor`)."""
    try:
        with open('/proc/cpuinfo') as f:
            for line in f:
                if line.startswith('model name'):
                    return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def ready_q():
    """Return the fixed-base robot's ready pose from its description, ``(n_joints,)`` rad."""
    from hmppi_ros.core.description import load_robot
    return np.array(load_robot(ROBOT).ready_q, dtype=float)


def summary(times_s):
    """Median and 90th percentile of per-call times.

    :param times_s: list of durations, s
    :returns: ``{'median': ms, 'p90': ms}``, or None values when empty
    """
    if not times_s:
        return {'median': None, 'p90': None}
    ms = np.asarray(times_s) * 1e3
    return {'median': float(np.median(ms)), 'p90': float(np.percentile(ms, 90))}


def time_calls(fn, repeats, warmup):
    """Time ``repeats`` calls of ``fn(i)`` after ``warmup`` untimed ones.

    :param fn: callable taking the call index
    :param repeats: timed calls
    :param warmup: untimed calls first
    :returns: list of durations, s
    """
    for i in range(warmup):
        fn(i)
    out = []
    for i in range(warmup, warmup + repeats):
        t0 = time.perf_counter()
        fn(i)
        out.append(time.perf_counter() - t0)
    return out


def cuda_devices():
    """Return the CUDA devices torch can use here (``['cuda']`` or ``[]``)."""
    try:
        return ['cuda'] if torch.cuda.is_available() else []
    except Exception:  # noqa: BLE001 - a broken driver counts as no GPU
        return []


def _sync(device):
    """Wait for queued kernels so a timing covers them (no-op on the CPU).

    :param device: ``'cpu'`` or ``'cuda'``
    """
    if device != 'cpu':
        torch.cuda.synchronize()


# --------------------------------------------------------------------------------------------
# Workloads. Each returns (per-call times, facts dict).

def planner_stepper(num_samples=None, horizon=None, device='cpu', world='', extra_costs=(),
                    compile_obstacle=False):
    """Build a planner and return a function that times one :meth:`StormPlanner.optimize`.

    :param num_samples: K (default ``PlannerConfig().num_samples``)
    :param horizon: H (default ``PlannerConfig().horizon``)
    :param device: torch device name
    :param world: ``world_file`` (a shipped world's name or a path; empty: none)
    :param extra_costs: cost terms appended to the default list (``obstacle``, ...)
    :param compile_obstacle: the obstacle term's ``compile``
    :returns: ``(call, facts)``: ``call(i)`` runs the ``i``-th planning step and returns its
        duration, s; ``facts`` has ``K``, ``H``, ``device``, ``costs`` and ``cpu_times``
        (the thread CPU time of every call so far, s)
    """
    from hmppi_ros.core.config import PlannerConfig
    from hmppi_ros.core.storm import StormPlanner
    from hmppi_ros.core.types import RobotState
    cfg = PlannerConfig(device=device, world_file=world)
    cfg.costs = list(cfg.costs) + list(extra_costs)
    cfg.obstacle.compile = bool(compile_obstacle)
    if num_samples is not None:
        cfg.num_samples = int(num_samples)
    if horizon is not None:
        cfg.horizon = int(horizon)
    planner = StormPlanner(cfg)
    period = 1.0 / cfg.rate
    q0 = ready_q()
    cpu = []

    def call(i):
        # The state stays at the ready pose; the clock advances so the warm start shifts.
        planner.set_state(RobotState(q0.copy(), np.zeros_like(q0), time=i * period))
        _sync(device)
        c0 = time.thread_time()
        t0 = time.perf_counter()
        planner.optimize()
        _sync(device)
        dt = time.perf_counter() - t0
        cpu.append(time.thread_time() - c0)
        return dt

    return call, {'K': cfg.num_samples, 'H': cfg.horizon, 'device': device,
                  'costs': [t.name for t in planner.terms], 'cpu_times': cpu}


def timed(stepper, repeats, warmup):
    """Run a stepper's ``warmup`` untimed and ``repeats`` timed calls.

    :param stepper: ``(call, facts)`` from :func:`planner_stepper` or
        :func:`controller_stepper`
    :param repeats: timed calls
    :param warmup: untimed calls first
    :returns: ``(durations in s, facts)``
    """
    call, facts = stepper
    for i in range(warmup):
        call(i)
    return [call(i) for i in range(warmup, warmup + repeats)], facts


def bench_planner(repeats, warmup, num_samples=None, horizon=None, device='cpu'):
    """Time :meth:`StormPlanner.optimize` (default: the default planner config).

    :param repeats: timed calls
    :param warmup: untimed calls
    :param num_samples: K (default ``PlannerConfig().num_samples``)
    :param horizon: H (default ``PlannerConfig().horizon``)
    :param device: torch device name
    :returns: ``(durations in s, facts)``
    """
    return timed(planner_stepper(num_samples, horizon, device), repeats, warmup)


def planner_like_reference(n=21, duration=1.3):
    """A smooth joint-space reference with the planner's knot count, from the ready pose.

    :param n: knots (H + 1 of the planner)
    :param duration: time span, s
    """
    from hmppi_ros.core.types import Reference
    q0 = ready_q()
    s = np.linspace(0.0, 1.0, n)
    offset = np.resize([0.3, 0.2, -0.2], q0.shape[0])
    q = q0 + (3 * s ** 2 - 2 * s ** 3)[:, None] * offset
    times = s * duration
    qd = np.gradient(q, times, axis=0)
    return Reference(times, q, qd, np.zeros_like(q))


def controller_stepper(num_samples=None, horizon=None, device='cpu', world='',
                       extra_costs=(), compile_obstacle=False):
    """Build a controller and return a function that times one :meth:`EnergyController.step`.

    The state is integrated with each command so it moves along the reference as in closed
    loop.

    :param num_samples: K (default ``ControllerConfig().num_samples``)
    :param horizon: H (default ``ControllerConfig().horizon``)
    :param device: torch device name
    :param world: ``world_file`` (empty: none)
    :param extra_costs: cost terms appended to the default list
    :param compile_obstacle: the obstacle term's ``compile``
    :returns: ``(call, facts)`` as :func:`planner_stepper`
    """
    from hmppi_ros.core.config import ControllerConfig
    from hmppi_ros.core.energy import EnergyController
    from hmppi_ros.core.types import RobotState
    cfg = ControllerConfig(device=device, world_file=world)
    cfg.costs = list(cfg.costs) + list(extra_costs)
    cfg.obstacle.compile = bool(compile_obstacle)
    if num_samples is not None:
        cfg.num_samples = int(num_samples)
    if horizon is not None:
        cfg.horizon = int(horizon)
    ctrl = EnergyController(cfg)
    ref = planner_like_reference()
    ctrl.set_reference(ref)
    period = 1.0 / cfg.rate
    state = {'q': ref.q[0] + 0.01, 'qd': np.zeros_like(ref.q[0])}
    cpu = []

    def call(i):
        st = RobotState(state['q'], state['qd'], time=i * period)
        _sync(device)
        c0 = time.thread_time()
        t0 = time.perf_counter()
        cmd = ctrl.step(st)
        _sync(device)
        dt = time.perf_counter() - t0
        cpu.append(time.thread_time() - c0)
        state['qd'] = state['qd'] + cmd.qdd * period
        state['q'] = state['q'] + state['qd'] * period
        return dt

    return call, {'K': cfg.num_samples, 'H': cfg.horizon, 'device': device,
                  'costs': [t.name for t in ctrl.terms], 'cpu_times': cpu}


def bench_controller(repeats, warmup, num_samples=None, horizon=None, device='cpu'):
    """Time :meth:`EnergyController.step` (default: the default controller config).

    :param repeats: timed calls
    :param warmup: untimed calls
    :param num_samples: K (default ``ControllerConfig().num_samples``)
    :param horizon: H (default ``ControllerConfig().horizon``)
    :param device: torch device name
    :returns: ``(durations in s, facts)``
    """
    return timed(controller_stepper(num_samples, horizon, device), repeats, warmup)


class PeerProblem:
    """The planner's fixed-base problem as pytorch_mppi callbacks.

    ``dynamics(state (K, 2n), u (K, n), t)``: semi-implicit Euler on the planner's time grid
    (step-dependent). ``running_cost`` runs pytorch-kinematics FK on the new states (one call
    per step, as pytorch_mppi's loop makes them) and keeps the frames; ``terminal_cost`` then
    scores the whole stored rollout with the planner's own cost terms (goal already set) and
    discount, so both solvers minimise the same objective.

    :param planner: a :class:`~hmppi_ros.core.storm.StormPlanner` whose ``terms``, ``dt``
        (``(H,)`` step lengths, s) and ``gamma`` (``(H,)`` discounts) define the problem
    :param n: joints
    """

    def __init__(self, planner, n):
        from hmppi_ros.core.robot import build_chain
        self.dtype = torch.float32
        self.n = n
        self.dt = torch.as_tensor(np.asarray(planner.dt), dtype=self.dtype)
        self.chain = build_chain(dtype=self.dtype)
        self.terms = planner.terms
        self.gamma = torch.as_tensor(planner.gamma, dtype=self.dtype)
        self.frames = []

    def dynamics(self, state, u, t):
        """Semi-implicit Euler step ``t`` of the double integrator (eq. 4-5).

        :param state: ``(K, 2n)`` positions then velocities
        :param u: ``(K, n)`` accelerations
        :param t: step index
        """
        n = self.n
        dt = self.dt[t]
        qd = state[:, n:] + u * dt
        return torch.cat([state[:, :n] + qd * dt, qd], 1)

    def running_cost(self, state, u, t):
        """Forward kinematics of the step's states; the cost itself is added at the end.

        :param state: ``(K, 2n)``
        :param u: ``(K, n)``
        :param t: step index
        """
        if t == 0:
            self.frames = []
        self.frames.append(self.chain.forward_kinematics(state[:, :self.n]).get_matrix())
        return state.new_zeros(state.shape[0])

    def terminal_cost(self, states, actions):
        """Score the stored rollout with the planner's cost terms, discounted (eq. 19).

        :param states: ``(1, K, H, 2n)``
        :param actions: ``(1, K, H, n)``
        """
        from hmppi_ros.core.costs import Rollout, total_cost
        from hmppi_ros.core.robot import Frames
        s = states[0]
        k, h = s.shape[:2]
        m = torch.stack(self.frames, 1).reshape(k * h, 4, 4)    # sample-major like the planner
        ee = Frames(m[:, :3, 3].T, m[:, :3, 0].T, m[:, :3, 1].T, m[:, :3, 2].T)
        roll = Rollout(s[..., :self.n], s[..., self.n:], actions[0], self.dt, ee=ee)
        return total_cost(self.terms, roll) @ self.gamma


def bench_peer(repeats, warmup):
    """Time ``pytorch_mppi.MPPI.command()`` on the planner's problem.

    :param repeats: timed calls
    :param warmup: untimed calls
    """
    import pytorch_mppi
    from hmppi_ros.core.config import PlannerConfig
    from hmppi_ros.core.storm import StormPlanner
    cfg = PlannerConfig()
    q0 = ready_q()
    n = q0.shape[0]
    problem = PeerProblem(StormPlanner(cfg), n)
    std = np.resize(np.asarray(cfg.noise_std, dtype=float), n)
    sigma = torch.diag(torch.as_tensor(std, dtype=torch.float32) ** 2)
    u_max = torch.full((n,), float(cfg.max_acceleration))
    mppi = pytorch_mppi.MPPI(problem.dynamics, problem.running_cost, 2 * n, sigma,
                             num_samples=cfg.num_samples, horizon=cfg.horizon,
                             lambda_=cfg.temperature, u_min=-u_max, u_max=u_max,
                             terminal_state_cost=problem.terminal_cost,
                             step_dependent_dynamics=True)
    state = torch.as_tensor(np.r_[q0, np.zeros(n)], dtype=torch.float32)
    return time_calls(lambda i: mppi.command(state), repeats, warmup), {
        'K': cfg.num_samples, 'H': cfg.horizon,
        'version': getattr(pytorch_mppi, '__version__', _dist_version('pytorch-mppi'))}


def _dist_version(name):
    try:
        from importlib.metadata import version
        return version(name)
    except Exception:  # noqa: BLE001 - informational only
        return None


# --------------------------------------------------------------------------------------------

def run(repeats=30, warmup=5, threads=1):
    """Run the three workloads and return the result dict (the JSON document).

    :param repeats: timed calls of the planner and the peer (the controller gets 10x)
    :param warmup: untimed calls before each workload
    :param threads: torch intra-op threads
    """
    torch.set_num_threads(int(threads))
    result = {}
    facts = {}
    errors = {}
    plan = [('planner_step_ms', 'planner', bench_planner, repeats),
            ('controller_step_ms', 'controller', bench_controller,
             repeats * CONTROLLER_FACTOR),
            ('peer_pytorch_mppi_step_ms', 'peer', bench_peer, repeats)]
    counts = {}
    with torch.inference_mode():
        for key, name, fn, n in plan:
            try:
                times, info = fn(n, warmup)
            except Exception as exc:  # noqa: BLE001 - a missing part must not hide the rest
                times, info = [], {}
                errors[name] = f'{type(exc).__name__}: {exc}'
            result[key] = summary(times)
            facts[name] = info
            counts[name] = len(times)
    med = {k: result[k]['median'] for k in KEYS}

    def ratio(a, b):
        return None if not (a and b) else b / a

    result.update({
        'threads': torch.get_num_threads(),
        'K': {n: facts[n].get('K') for n in facts},
        'H': {n: facts[n].get('H') for n in facts},
        'repeats': counts,
        'warmup': warmup,
        'speedup': {
            'planner_vs_peer': ratio(med['planner_step_ms'], med['peer_pytorch_mppi_step_ms']),
            'controller_vs_planner': ratio(med['controller_step_ms'], med['planner_step_ms']),
        },
        'pytorch_mppi_version': facts['peer'].get('version'),
        'dtype': 'float32',
        'costs': {n: facts[n].get('costs') for n in ('planner', 'controller')},
        # Thread CPU time of the timed calls: on a loaded machine the wall medians above grow
        # with the load, these much less.
        'cpu_median_ms': {n: summary(facts[n].get('cpu_times', [])[-counts[n]:]
                                     if counts[n] else [])['median'] for n in facts},
    })
    result.update(machine())
    if errors:
        result['errors'] = errors
    return result


#: ``--world``: the variants timed against the plain planner and controller, in one run
WORLD_VARIANTS = {
    'planner': (('obstacle',), ('obstacle', 'self_collision')),
    'controller': (('obstacle',),),
}


def run_world(world, repeats=30, warmup=5, threads=1, compile_obstacle=False):
    """Time the planner and the controller with and without the collision terms, A/B.

    Each level is built plain (its default cost list, no world) and once per
    :data:`WORLD_VARIANTS` entry (the world file set, the terms appended). The calls
    alternate between the variants, call by call, so load from other processes falls on all
    of them alike; each figure is the median over its calls.

    :param world: a shipped world's name or a world-file path
    :param repeats: timed calls per planner variant (the controller gets 10x)
    :param warmup: untimed calls per variant first
    :param threads: torch intra-op threads
    :param compile_obstacle: also time the obstacle term with ``compile: true`` (the build
        compiles it first: seconds, more on a cold Inductor cache)
    :returns: ``{'world': ..., 'planner': {label: summary}, 'controller': {...},
        'slowdown': {level: {label: median ratio to plain}}, 'cpu_slowdown': the same on
        thread CPU time, 'planner_cpu_median_ms': ..., ...}``
    """
    from hmppi_ros.core.world import resolve_world
    torch.set_num_threads(int(threads))
    path = str(resolve_world(world))
    out = {'world': path, 'threads': torch.get_num_threads(), 'slowdown': {}}
    makers = {'planner': (planner_stepper, repeats),
              'controller': (controller_stepper, repeats * CONTROLLER_FACTOR)}
    with torch.inference_mode():
        for level, (make, n) in makers.items():
            steppers = {'plain': make()}
            for extra in WORLD_VARIANTS[level]:
                steppers['+' + '+'.join(extra)] = make(world=path, extra_costs=extra)
            if compile_obstacle:
                steppers['+obstacle(compiled)'] = make(world=path, extra_costs=('obstacle',),
                                                       compile_obstacle=True)
            times = {k: [] for k in steppers}
            for i in range(warmup + n):
                for k, (call, _) in steppers.items():
                    t = call(i)
                    if i >= warmup:
                        times[k].append(t)
            out[level] = {k: summary(v) for k, v in times.items()}
            out[level + '_costs'] = {k: facts['costs'] for k, (_, facts) in steppers.items()}
            # Thread CPU time of the same timed calls: less sensitive to other processes.
            out[level + '_cpu_median_ms'] = {
                k: summary(facts['cpu_times'][warmup:])['median']
                for k, (_, facts) in steppers.items()}
            plain = out[level]['plain']['median']
            out['slowdown'][level] = {k: v['median'] / plain for k, v in out[level].items()
                                      if k != 'plain'}
            cpu = out[level + '_cpu_median_ms']
            out.setdefault('cpu_slowdown', {})[level] = {
                k: v / cpu['plain'] for k, v in cpu.items() if k != 'plain'}
    return out


def world_table(result):
    """Format a :func:`run_world` result as a readable table.

    :param result: dict from :func:`run_world`
    """
    lines = [f"collision terms, world {result['world']}, {result['threads']} thread(s)",
             f"{'workload':42s} {'median ms':>10s} {'p90 ms':>9s} {'vs plain':>9s} "
             f"{'cpu ms':>9s} {'vs plain':>9s}"]
    for level in ('planner', 'controller'):
        cpu = result[level + '_cpu_median_ms']
        for label, r in result[level].items():
            ratio = result['slowdown'][level].get(label, 1.0)
            cpu_ratio = result['cpu_slowdown'][level].get(label, 1.0)
            lines.append(f'{level + "  " + label:42s} {r["median"]:10.3f} {r["p90"]:9.3f} '
                         f'{ratio:8.2f}x {cpu[label]:9.3f} {cpu_ratio:8.2f}x')
    return '\n'.join(lines)


def machine():
    """Return the facts every result carries: CPU, core count, torch, Python, load."""
    try:
        load = list(os.getloadavg())
    except OSError:
        load = None
    return {'cpu': cpu_name(), 'cpu_count': os.cpu_count(), 'torch_version': torch.__version__,
            'python': platform.python_version(), 'loadavg': load}


# --------------------------------------------------------------------------------------------
# Scaling.

def fit_linear(rows):
    """Fit ``ms = a + b * K * H`` over measured rows, minimising the relative error.

    Each row is weighted by ``1 / ms`` so a 1 ms cell counts as much as a 100 ms one (an
    ordinary fit would let the largest cells alone set ``a``).

    :param rows: dicts with ``K``, ``H`` and ``median_ms``
    :returns: ``{'a_ms', 'b_us_per_sample_step', 'r2', 'max_rel_error'}`` (None values with
        fewer than two distinct ``K * H``)
    """
    x = np.array([r['K'] * r['H'] for r in rows], dtype=float)
    y = np.array([r['median_ms'] for r in rows], dtype=float)
    if len(set(x.tolist())) < 2:
        return {'a_ms': None, 'b_us_per_sample_step': None, 'r2': None, 'max_rel_error': None}
    w = 1.0 / np.maximum(y, 1e-9)
    design = np.stack([np.ones_like(x), x], 1)
    (a, b), *_ = np.linalg.lstsq(design * w[:, None], y * w, rcond=None)
    pred = a + b * x
    ss = float(((y - y.mean()) ** 2).sum())
    r2 = 1.0 - float(((y - pred) ** 2).sum()) / ss if ss > 0 else 1.0
    return {'a_ms': float(a), 'b_us_per_sample_step': float(b) * 1e3, 'r2': r2,
            'max_rel_error': float(np.max(np.abs(pred - y) / np.maximum(y, 1e-9)))}


def _round_k(k):
    """Round a sample count down to the search step, within ``[KMAX_STEP, KMAX_LIMIT]``.

    :param k: sample count
    """
    return int(min(KMAX_LIMIT, max(KMAX_STEP, KMAX_STEP * math.floor(k / KMAX_STEP))))


def search_k_max(measure, budget_ms, fit, horizon):
    """Find the largest planner ``K`` (multiple of :data:`KMAX_STEP`) within ``budget_ms``.

    Starts from the linear fit's prediction and rescales by ``budget / measured`` (the cost is
    close to linear in ``K``), so it converges in a few measurements; stops when the largest
    fitting ``K`` and the smallest failing one are within 5 %.

    :param measure: ``f(K) -> median ms`` at ``horizon``
    :param budget_ms: the planner period, ms
    :param fit: :func:`fit_linear` result
    :param horizon: H of the search
    :returns: dict with ``k_max`` (None when even ``KMAX_STEP`` samples do not fit),
        ``median_ms`` at it, ``predicted_k`` (from the fit) and every ``tried`` ``[K, ms]``
    """
    predicted = None
    if fit['b_us_per_sample_step'] and fit['b_us_per_sample_step'] > 0:
        per_k = fit['b_us_per_sample_step'] * 1e-3 * horizon
        predicted = (budget_ms - fit['a_ms']) / per_k
    k = _round_k(predicted if predicted and predicted > 0 else 1000)
    tried = {}
    best = None      # (K, ms) largest measured K within the budget
    fail = None      # smallest measured K over it
    for _ in range(KMAX_TRIES):
        if k in tried:
            break
        ms = measure(k)
        tried[k] = ms
        if ms <= budget_ms:
            best = (k, ms) if best is None or k > best[0] else best
        else:
            fail = k if fail is None or k < fail else fail
        if best is not None and fail is not None and fail <= 1.05 * best[0] + KMAX_STEP:
            break
        if best is not None and best[0] >= KMAX_LIMIT:
            break
        nxt = k * budget_ms / max(ms, 1e-6)
        if best is not None and fail is not None:
            nxt = min(max(nxt, best[0] + KMAX_STEP), fail - KMAX_STEP)
        elif ms <= budget_ms:
            nxt = max(nxt, k * 1.05)      # fits: step up at least 5 %
        else:
            nxt = min(nxt, k * 0.95)      # too slow: step down at least 5 %
        k = _round_k(nxt)
    return {'horizon': horizon, 'budget_ms': budget_ms,
            'predicted_k': None if predicted is None else float(predicted),
            'k_max': None if best is None else best[0],
            'median_ms': None if best is None else best[1],
            'tried': [[kk, vv] for kk, vv in sorted(tried.items())]}


def scaling_grid(make, ks, hs, repeats, warmup, device):
    """Time every cell of ``ks x hs``, round robin; return the rows.

    All cells are built first, then each repeat visits every cell once in turn, so a burst of
    load from other processes spreads over the cells instead of spoiling one of them. A visit
    makes one untimed call before the timed one: the timed call finds the caches warm, as in
    a back-to-back loop (cold, the small cells take up to 2x longer).

    :param make: :func:`planner_stepper` or :func:`controller_stepper`
    :param ks: sample counts
    :param hs: horizons
    :param repeats: timed calls per cell
    :param warmup: untimed calls per cell
    :param device: torch device name
    :returns: list of ``{'K', 'H', 'median_ms', 'p90_ms', 'cpu_median_ms', 'n',
        'us_per_sample_step'}``; ``cpu_median_ms`` is the thread's CPU time (on a loaded
        machine it stays near the idle figure while the wall time grows)
    """
    cells = [(int(k), int(h)) for h in hs for k in ks]
    made = {c: make(c[0], c[1], device) for c in cells}
    calls = {c: made[c][0] for c in cells}
    times = {c: [] for c in cells}
    cpu = {c: [] for c in cells}
    for i in range(warmup):
        for c in cells:
            calls[c](i)
    for i in range(warmup, warmup + repeats):
        for c in cells:
            calls[c](2 * i)
            times[c].append(calls[c](2 * i + 1))
            cpu[c].append(made[c][1]['cpu_times'][-1])
    rows = []
    for k, h in cells:
        s = summary(times[(k, h)])
        rows.append({'K': k, 'H': h, 'median_ms': s['median'], 'p90_ms': s['p90'],
                     'cpu_median_ms': summary(cpu[(k, h)])['median'],
                     'n': len(times[(k, h)]),
                     'us_per_sample_step': 1e3 * s['median'] / (k * h)})
    return rows


def run_scaling(repeats=10, warmup=2, threads=1, devices=('cpu',), planner_k=SCALING_PLANNER_K,
                planner_h=SCALING_PLANNER_H, controller_k=SCALING_CONTROLLER_K,
                controller_h=SCALING_CONTROLLER_H, budget_ms=None, kmax_horizon=KMAX_HORIZON,
                kmax=True):
    """Run the scaling grids on every device and return the result dict (the JSON document).

    :param repeats: timed planner calls per cell (the controller gets 10x)
    :param warmup: untimed calls per cell
    :param threads: torch intra-op threads
    :param devices: torch device names
    :param planner_k: planner sample counts
    :param planner_h: planner horizons
    :param controller_k: controller sample counts
    :param controller_h: controller horizons
    :param budget_ms: the K search's budget (default one planner period, ``1000 / rate``)
    :param kmax_horizon: H of the K search
    :param kmax: run the K search
    """
    from hmppi_ros.core.config import PlannerConfig
    torch.set_num_threads(int(threads))
    if budget_ms is None:
        budget_ms = 1e3 / PlannerConfig().rate
    out = {'threads': torch.get_num_threads(), 'repeats': {'planner': repeats,
           'controller': repeats * CONTROLLER_FACTOR}, 'warmup': warmup, 'dtype': 'float32',
           'robot': ROBOT, 'devices': list(devices), 'planner': {}, 'controller': {}}
    with torch.inference_mode():
        for dev in devices:
            rows = scaling_grid(planner_stepper, planner_k, planner_h, repeats, warmup, dev)
            fit = fit_linear(rows)
            entry = {'rows': rows, 'fit': fit}
            if kmax:
                def measure(k, dev=dev):
                    times, _ = bench_planner(repeats, warmup, num_samples=k,
                                             horizon=kmax_horizon, device=dev)
                    return summary(times)['median']
                entry['k_max'] = search_k_max(measure, budget_ms, fit, kmax_horizon)
            out['planner'][dev] = entry
            rows = scaling_grid(controller_stepper, controller_k, controller_h,
                                repeats * CONTROLLER_FACTOR, warmup, dev)
            out['controller'][dev] = {'rows': rows, 'fit': fit_linear(rows)}
    out.update(machine())
    return {'scaling': out}


def _grid_table(title, rows, fit):
    """Format one K x H grid of medians, its per-sample-step cost and the fit.

    :param title: first line
    :param rows: :func:`scaling_grid` rows
    :param fit: :func:`fit_linear` result
    """
    ks = sorted({r['K'] for r in rows})
    hs = sorted({r['H'] for r in rows})
    cell = {(r['K'], r['H']): r for r in rows}
    corner = 'K \\ H'
    lines = [title, f'{corner:>8s}' + ''.join(f'{h:>10d}' for h in hs)
             + '   (median wall ms; us per sample-step, then CPU ms, in brackets)']
    for k in ks:
        line = f'{k:>8d}'
        for h in hs:
            r = cell.get((k, h))
            line += f"{r['median_ms']:>10.3f}" if r else f"{'-':>10s}"
        line += '   [' + ' '.join(f"{cell[(k, h)]['us_per_sample_step']:.3f}" for h in hs
                               if (k, h) in cell) + ']'
        line += ' [' + ' '.join(f"{cell[(k, h)]['cpu_median_ms']:.3f}" for h in hs
                                if (k, h) in cell) + ']'
        lines.append(line)
    if fit['a_ms'] is not None:
        lines.append(f"fit ms = a + b*K*H: a = {fit['a_ms']:.3f} ms, "
                     f"b = {fit['b_us_per_sample_step']:.4f} us per sample-step, "
                     f"R^2 = {fit['r2']:.4f}, worst cell off by "
                     f"{100 * fit['max_rel_error']:.0f} %")
    return lines


def scaling_table(result):
    """Format a :func:`run_scaling` result as readable tables.

    :param result: dict from :func:`run_scaling`
    """
    s = result['scaling']
    lines = [f"torch {s['torch_version']}, {s['threads']} thread(s), {s['cpu']} "
             f"({s['cpu_count']} CPUs, load {s['loadavg']}), float32, robot {s['robot']}"]
    for dev in s['devices']:
        p = s['planner'][dev]
        lines += [''] + _grid_table(f'planner StormPlanner.optimize on {dev}', p['rows'],
                                    p['fit'])
        km = p.get('k_max')
        if km:
            if km['k_max'] is None:
                lines.append(f"largest K within {km['budget_ms']:g} ms at H = {km['horizon']}: "
                             f"none (tried {km['tried']})")
            else:
                pred = '' if km['predicted_k'] is None else \
                    f", fit predicted {km['predicted_k']:.0f}"
                lines.append(f"largest K within {km['budget_ms']:g} ms at H = {km['horizon']}: "
                             f"{km['k_max']} (measured {km['median_ms']:.1f} ms{pred}; "
                             f"tried {', '.join(f'{k}: {v:.1f}' for k, v in km['tried'])})")
        c = s['controller'][dev]
        lines += [''] + _grid_table(f'controller EnergyController.step on {dev}', c['rows'],
                                    c['fit'])
    return '\n'.join(lines)


def table(result):
    """Format the result as a readable table.

    :param result: dict from :func:`run`
    """
    rows = [('planner_step_ms', 'planner  StormPlanner.optimize', 'planner'),
            ('controller_step_ms', 'controller  EnergyController.step', 'controller'),
            ('peer_pytorch_mppi_step_ms', 'peer  pytorch_mppi + pytorch-kinematics', 'peer')]

    def fmt(v):
        return '     -' if v is None or (isinstance(v, float) and math.isnan(v)) else f'{v:8.3f}'

    lines = [f"torch {result['torch_version']}, {result['threads']} thread(s), "
             f"{result['cpu']} ({result['cpu_count']} CPUs), float32",
             f"{'workload':42s} {'K':>5s} {'H':>3s} {'n':>5s} {'median ms':>10s} "
             f"{'p90 ms':>9s} {'cpu ms':>9s}"]
    cpu = result.get('cpu_median_ms', {})
    for key, label, name in rows:
        r = result[key]
        lines.append(f"{label:42s} {str(result['K'].get(name) or '-'):>5s} "
                     f"{str(result['H'].get(name) or '-'):>3s} "
                     f"{result['repeats'].get(name, 0):5d} {fmt(r['median']):>10s} "
                     f"{fmt(r['p90']):>9s} {fmt(cpu.get(name)):>9s}")
    sp = result['speedup']
    if sp['planner_vs_peer']:
        lines.append(f"planner vs peer: {sp['planner_vs_peer']:.1f}x faster (median)")
    for name, err in result.get('errors', {}).items():
        lines.append(f'{name}: not measured ({err})')
    return '\n'.join(lines)


def _int_list(text):
    """Parse ``'250,1000'`` into ``[250, 1000]`` (argparse type).

    :param text: comma-separated positive integers
    """
    try:
        values = [int(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a comma-separated list of integers: {text!r}')
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f'need positive integers, got {text!r}')
    return values


def main(argv=None):
    """Entry point of ``hmppi bench``.

    :param argv: arguments after ``bench`` (default: ``sys.argv[1:]``)
    :returns: exit status: 0, or 1 when our own planner or controller failed
    """
    parser = argparse.ArgumentParser(
        prog='hmppi bench',
        description='Median and p90 per-step time of the planner (K=1000, H=20), the controller '
                    '(K=500, H=2) and pytorch_mppi on the planner problem, in one run; with '
                    '--scaling, the planner and controller over K x H grids, a linear fit in '
                    'K*H and the largest K that fits one planner period.')
    parser.add_argument('--json', metavar='FILE', help='also write the results as JSON')
    parser.add_argument('--repeats', type=int, default=None,
                        help='timed calls of the planner and the peer (per cell with '
                             f'--scaling); the controller gets {CONTROLLER_FACTOR}x (default 30, '
                             'with --scaling 10)')
    parser.add_argument('--threads', type=int, default=1,
                        help='torch intra-op threads (default 1, as the nodes use)')
    parser.add_argument('--warmup', type=int, default=None,
                        help='untimed calls before each workload (default 5, with --scaling 2)')
    parser.add_argument('--world', metavar='FILE', default=None,
                        help='also time the planner and the controller with the collision '
                             'terms (obstacle, self_collision) against this world (a shipped '
                             'name such as wall, or a path), alternated call by call with the '
                             'plain ones')
    parser.add_argument('--compile', action='store_true',
                        help='with --world: also time the obstacle term compiled '
                             '(obstacle.compile: true)')
    sc = parser.add_argument_group('scaling')
    sc.add_argument('--scaling', action='store_true', help='run the K x H scaling grids')
    sc.add_argument('--device', choices=('cpu', 'cuda', 'auto'), default='auto',
                    help='auto (default): the CPU, and CUDA too when torch sees a GPU')
    sc.add_argument('--planner-k', type=_int_list, default=list(SCALING_PLANNER_K),
                    metavar='K,K', help='planner sample counts (default 250,1000,4000,16000)')
    sc.add_argument('--planner-h', type=_int_list, default=list(SCALING_PLANNER_H),
                    metavar='H,H', help='planner horizons (default 10,20,40)')
    sc.add_argument('--controller-k', type=_int_list, default=list(SCALING_CONTROLLER_K),
                    metavar='K,K', help='controller sample counts (default 100,500,2000)')
    sc.add_argument('--controller-h', type=_int_list, default=list(SCALING_CONTROLLER_H),
                    metavar='H,H', help='controller horizons (default 2,5)')
    sc.add_argument('--budget-ms', type=float, default=None,
                    help='planner period the K search must fit (default 1000 / rate = 100)')
    sc.add_argument('--kmax-horizon', type=int, default=KMAX_HORIZON,
                    help=f'H of the K search (default {KMAX_HORIZON})')
    sc.add_argument('--no-kmax', action='store_true', help='skip the K search')
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    repeats = args.repeats if args.repeats is not None else (10 if args.scaling else 30)
    warmup = args.warmup if args.warmup is not None else (2 if args.scaling else 5)
    if repeats < 1 or args.threads < 1 or warmup < 0:
        parser.error('--repeats and --threads must be >= 1, --warmup >= 0')
    if args.world is not None:
        from hmppi_ros.core.world import resolve_world, WorldFileError
        try:
            resolve_world(args.world)
        except WorldFileError as exc:
            print(f'hmppi bench: --world: {exc}', file=sys.stderr)
            return 2
    if args.scaling:
        if args.budget_ms is not None and args.budget_ms <= 0:
            parser.error('--budget-ms must be > 0')
        if args.device == 'auto':
            devices = ['cpu'] + cuda_devices()
        elif args.device == 'cuda' and not cuda_devices():
            parser.error('--device cuda: torch sees no CUDA device here')
        else:
            devices = [args.device]
        result = run_scaling(repeats, warmup, args.threads, devices, args.planner_k,
                             args.planner_h, args.controller_k, args.controller_h,
                             args.budget_ms, args.kmax_horizon, not args.no_kmax)
        print(scaling_table(result))
        code = 0
    else:
        result = run(repeats, warmup, args.threads)
        print(table(result))
        code = 1 if {'planner', 'controller'} & set(result.get('errors', {})) else 0
        if args.world is not None:
            result['collision_terms'] = run_world(args.world, repeats, warmup, args.threads,
                                                  args.compile)
            print(world_table(result['collision_terms']))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(result, f, indent=2)
            f.write('\n')
    return code


if __name__ == '__main__':
    sys.exit(main())
