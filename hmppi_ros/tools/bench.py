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

Warm-up calls are excluded. Usage::

    hmppi bench [--json FILE] [--repeats N] [--threads N] [--warmup N]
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
CONTROLLER_FACTOR = 10   # the controller step is ~100x cheaper: time more of them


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


# --------------------------------------------------------------------------------------------
# Workloads. Each returns (per-call times, facts dict).

def bench_planner(repeats, warmup):
    """Time :meth:`StormPlanner.optimize` at the default planner config.

    :param repeats: timed calls
    :param warmup: untimed calls
    """
    from hmppi_ros.core.config import PlannerConfig, READY_Q
    from hmppi_ros.core.storm import StormPlanner
    from hmppi_ros.core.types import RobotState
    cfg = PlannerConfig()
    planner = StormPlanner(cfg)
    period = 1.0 / cfg.rate
    times = []

    def call(i):
        # The state stays at the ready pose; the clock advances so the warm start shifts.
        planner.set_state(RobotState(np.array(READY_Q), np.zeros(7), time=i * period))
        t0 = time.perf_counter()
        planner.optimize()
        times.append(time.perf_counter() - t0)

    time_calls(call, repeats, warmup)
    return times[warmup:], {'K': cfg.num_samples, 'H': cfg.horizon,
                            'costs': [t.name for t in planner.terms]}


def planner_like_reference(n=21, duration=1.3):
    """A smooth joint-space reference with the planner's knot count, from the ready pose.

    :param n: knots (H + 1 of the planner)
    :param duration: time span, s
    """
    from hmppi_ros.core.config import READY_Q
    from hmppi_ros.core.types import Reference
    s = np.linspace(0.0, 1.0, n)
    q = np.asarray(READY_Q) + (3 * s ** 2 - 2 * s ** 3)[:, None] * np.array(
        [0.3, 0.2, -0.2, 0.3, 0.2, -0.2, 0.3])
    times = s * duration
    qd = np.gradient(q, times, axis=0)
    return Reference(times, q, qd, np.zeros_like(q))


def bench_controller(repeats, warmup):
    """Time :meth:`EnergyController.step` at the default controller config.

    :param repeats: timed calls
    :param warmup: untimed calls
    """
    from hmppi_ros.core.config import ControllerConfig
    from hmppi_ros.core.energy import EnergyController
    from hmppi_ros.core.types import RobotState
    cfg = ControllerConfig()
    ctrl = EnergyController(cfg)
    ref = planner_like_reference()
    ctrl.set_reference(ref)
    period = 1.0 / cfg.rate
    state = {'q': ref.q[0] + 0.01, 'qd': np.zeros(7)}
    times = []

    def call(i):
        st = RobotState(state['q'], state['qd'], time=i * period)
        t0 = time.perf_counter()
        cmd = ctrl.step(st)
        times.append(time.perf_counter() - t0)
        # Integrate the command so the state moves along the reference as in closed loop.
        state['qd'] = state['qd'] + cmd.qdd * period
        state['q'] = state['q'] + state['qd'] * period

    time_calls(call, repeats, warmup)
    return times[warmup:], {'K': cfg.num_samples, 'H': cfg.horizon,
                            'costs': [t.name for t in ctrl.terms]}


class PeerProblem:
    """The planner's fixed-base problem as pytorch_mppi callbacks.

    ``dynamics(state (K, 14), u (K, 7), t)``: semi-implicit Euler on the planner's time grid
    (step-dependent). ``running_cost`` runs pytorch-kinematics FK on the new states (one call
    per step, as pytorch_mppi's loop makes them) and keeps the frames; ``terminal_cost`` then
    scores the whole stored rollout with the project's cost terms and discount, so both solvers
    minimise the same objective.

    :param cfg: :class:`~hmppi_ros.core.config.PlannerConfig`
    """

    def __init__(self, cfg):
        from hmppi_ros.core.costs import build_costs, CostContext
        from hmppi_ros.core.dynamics import time_grid
        from hmppi_ros.core.robot import build_chain, quat_to_matrix
        self.dtype = torch.float32
        self.dt = torch.as_tensor(time_grid(cfg), dtype=self.dtype)
        self.chain = build_chain(dtype=self.dtype)
        ctx = CostContext(mobile=False, dtype=self.dtype, device=torch.device('cpu'),
                          dt=self.dt)
        self.terms = build_costs(cfg.costs, cfg, ctx)
        pos = torch.as_tensor(cfg.goal_position, dtype=self.dtype)
        rot = torch.as_tensor(quat_to_matrix(cfg.goal_orientation), dtype=self.dtype)
        for term in self.terms:
            term.set_goal(pos, rot)
        self.gamma = torch.as_tensor(float(cfg.discount) ** np.arange(cfg.horizon),
                                     dtype=self.dtype)
        self.frames = []

    def dynamics(self, state, u, t):
        """Semi-implicit Euler step ``t`` of the double integrator (eq. 4-5).

        :param state: ``(K, 14)`` positions then velocities
        :param u: ``(K, 7)`` accelerations
        :param t: step index
        """
        dt = self.dt[t]
        qd = state[:, 7:] + u * dt
        return torch.cat([state[:, :7] + qd * dt, qd], 1)

    def running_cost(self, state, u, t):
        """Forward kinematics of the step's states; the cost itself is added at the end.

        :param state: ``(K, 14)``
        :param u: ``(K, 7)``
        :param t: step index
        """
        if t == 0:
            self.frames = []
        self.frames.append(self.chain.forward_kinematics(state[:, :7]).get_matrix())
        return state.new_zeros(state.shape[0])

    def terminal_cost(self, states, actions):
        """Score the stored rollout with the planner's cost terms, discounted (eq. 19).

        :param states: ``(1, K, H, 14)``
        :param actions: ``(1, K, H, 7)``
        """
        from hmppi_ros.core.costs import Rollout, total_cost
        from hmppi_ros.core.robot import Frames
        s = states[0]
        k, h = s.shape[:2]
        m = torch.stack(self.frames, 1).reshape(k * h, 4, 4)    # sample-major like the planner
        ee = Frames(m[:, :3, 3].T, m[:, :3, 0].T, m[:, :3, 1].T, m[:, :3, 2].T)
        roll = Rollout(s[..., :7], s[..., 7:], actions[0], self.dt, ee=ee)
        return total_cost(self.terms, roll) @ self.gamma


def bench_peer(repeats, warmup):
    """Time ``pytorch_mppi.MPPI.command()`` on the planner's problem.

    :param repeats: timed calls
    :param warmup: untimed calls
    """
    import pytorch_mppi
    from hmppi_ros.core.config import PlannerConfig, READY_Q
    cfg = PlannerConfig()
    problem = PeerProblem(cfg)
    sigma = torch.diag(torch.as_tensor(cfg.noise_std, dtype=torch.float32) ** 2)
    u_max = torch.full((7,), float(cfg.max_acceleration))
    mppi = pytorch_mppi.MPPI(problem.dynamics, problem.running_cost, 14, sigma,
                             num_samples=cfg.num_samples, horizon=cfg.horizon,
                             lambda_=cfg.temperature, u_min=-u_max, u_max=u_max,
                             terminal_state_cost=problem.terminal_cost,
                             step_dependent_dynamics=True)
    state = torch.as_tensor(np.r_[READY_Q, np.zeros(7)], dtype=torch.float32)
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
        'cpu': cpu_name(),
        'cpu_count': os.cpu_count(),
        'torch_version': torch.__version__,
        'pytorch_mppi_version': facts['peer'].get('version'),
        'python': platform.python_version(),
        'dtype': 'float32',
        'costs': {n: facts[n].get('costs') for n in ('planner', 'controller')},
    })
    if errors:
        result['errors'] = errors
    return result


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
             f"{'p90 ms':>9s}"]
    for key, label, name in rows:
        r = result[key]
        lines.append(f"{label:42s} {str(result['K'].get(name) or '-'):>5s} "
                     f"{str(result['H'].get(name) or '-'):>3s} "
                     f"{result['repeats'].get(name, 0):5d} {fmt(r['median']):>10s} "
                     f"{fmt(r['p90']):>9s}")
    sp = result['speedup']
    if sp['planner_vs_peer']:
        lines.append(f"planner vs peer: {sp['planner_vs_peer']:.1f}x faster (median)")
    for name, err in result.get('errors', {}).items():
        lines.append(f'{name}: not measured ({err})')
    return '\n'.join(lines)


def main(argv=None):
    """Entry point of ``hmppi bench``.

    :param argv: arguments after ``bench`` (default: ``sys.argv[1:]``)
    :returns: exit status
    """
    parser = argparse.ArgumentParser(
        prog='hmppi bench',
        description='Median and p90 per-step time of the planner (K=1000, H=20), the controller '
                    '(K=500, H=2) and pytorch_mppi on the planner problem, in one run.')
    parser.add_argument('--json', metavar='FILE', help='also write the results as JSON')
    parser.add_argument('--repeats', type=int, default=30,
                        help='timed calls of the planner and the peer; the controller gets '
                             f'{CONTROLLER_FACTOR}x (default 30)')
    parser.add_argument('--threads', type=int, default=1,
                        help='torch intra-op threads (default 1, as the nodes use)')
    parser.add_argument('--warmup', type=int, default=5,
                        help='untimed calls before each workload (default 5)')
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    if args.repeats < 1 or args.threads < 1 or args.warmup < 0:
        parser.error('--repeats and --threads must be >= 1, --warmup >= 0')
    result = run(args.repeats, args.warmup, args.threads)
    print(table(result))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(result, f, indent=2)
            f.write('\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
