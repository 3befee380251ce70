"""Real-time capacity of the worlds: how much faster than real time the physics loop runs.

The loop is what the sim node does every tick: read the joint state, compute a torque from the
simulator's model (gravity and Coriolis compensation plus a little joint damping), and step;
on the mobile robot the base follows a twist that changes every second, so the wheels re-steer.

Run ``python -m hmppi_ros.sim.bench`` for every robot description (``--robot NAME`` for
one). Timings on a shared machine are noisy: the figure is the best of a few repeats, with the median beside it, in wall time and in this
process's CPU time (which leaves out the time other processes held the core: the capacity of
one free core).
"""

import argparse
import json
import time

import numpy as np

from ..core.config import SimConfig
from ..core.description import robot_names
from .world import World

TWISTS = ((0.3, 0.0, 0.0), (0.0, 0.2, 0.5), (-0.2, 0.1, -0.3), (0.0, 0.0, 0.0))


def realtime_factor(robot='mobile', seconds=1.0, repeats=3, damping=2.0):
    """Measure sim seconds per wall second of the full per-step loop.

    :param robot: robot description name (``fixed``, ``mobile``, ``iiwa``, ...)
    :param seconds: simulated time per repeat, s
    :param repeats: number of timed repeats (the world is reset between them)
    :param damping: joint damping added to the compensation torque, N*m*s/rad
    :returns: dict with ``robot``, ``steps``, ``best``, ``median`` (wall-clock real-time
        factors), ``cpu_best``, ``cpu_median`` (per CPU second), ``us_per_step`` (best wall)
        and ``clip_count``
    """
    world = World(SimConfig(robot=robot))
    try:
        model = world.dynamics_model()
        # Capped once at the start pose (the iiwa's flange is too light for 2 N*m*s/rad).
        damping = world.stable_damping(damping)
        n = int(round(seconds / world.dt))
        per_twist = int(round(1.0 / world.dt))
        factors, cpu = [], []
        for _ in range(repeats):
            world.reset()
            t0 = time.perf_counter()
            c0 = time.process_time()
            for i in range(n):
                q, qd = world.joint_state()
                twist = TWISTS[(i // per_twist) % len(TWISTS)] if world.mobile else None
                world.step(model.bias(q, qd) - damping * qd, twist)
            factors.append(n * world.dt / (time.perf_counter() - t0))
            cpu.append(n * world.dt / max(time.process_time() - c0, 1e-9))
        best = max(factors)
        return {'robot': robot, 'steps': n, 'best': best, 'median': float(np.median(factors)),
                'cpu_best': max(cpu), 'cpu_median': float(np.median(cpu)),
                'us_per_step': 1e6 * world.dt / best, 'clip_count': world.clip_count}
    finally:
        world.close()


def main(argv=None):
    """Print the real-time factor of the worlds as JSON lines.

    :param argv: command-line arguments (default ``sys.argv[1:]``)
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=4.0, help='sim time per repeat, s')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--robot', choices=robot_names() + ['both', 'all'], default='all',
                        help='one robot description; both: fixed and mobile; all: every one')
    args = parser.parse_args(argv)
    robots = {'both': ('fixed', 'mobile'), 'all': robot_names()}.get(args.robot, (args.robot,))
    for robot in robots:
        print(json.dumps(realtime_factor(robot, args.seconds, args.repeats)))


if __name__ == '__main__':
    main()
