"""Energy cost (eq. 28-31) against hand computations, and the Energy-MPPI closed loop.

Most closed loops run in pure core: the plant integrates the commanded ``qdd`` (and base twist)
with semi-implicit Euler at the controller rate (200 Hz), the controller's own model, so they
show what the optimiser alone does: track a reference polyline, reach its end, and come back
onto it after the state is displaced by 0.1 rad on every joint. One loop runs the controller
against the PyBullet Panda instead (lock-step on sim time, eq. 1 computed torque held for the
controller period, a push on the hand), where the plant is not the controller's model.
"""

import math

import numpy as np
import pytest
import torch

from hmppi_ros.core.computed_torque import make_computed_torque
from hmppi_ros.core.config import config_path, ControllerConfig, load_config
from hmppi_ros.core.costs import build_costs, CostContext, Rollout
from hmppi_ros.core.description import load_robot
from hmppi_ros.core.energy import EnergyController
from hmppi_ros.core.robot import ArmKinematics
from hmppi_ros.core.rotations import matrix_to_quat, wrap_angle
from hmppi_ros.core.types import Reference, RobotState
from hmppi_ros.sim.world import World

FIXED = load_robot('fixed')
N = FIXED.n_joints
READY = np.asarray(FIXED.ready_q)


def energy_term(mobile=False, dtype=torch.float64, **fields):
    robot = 'mobile' if mobile else 'fixed'
    cfg = ControllerConfig(robot=robot)
    for k, v in fields.items():
        setattr(cfg.energy, k, v)
    ctx = CostContext(load_robot(robot), dtype, torch.device('cpu'),
                      torch.full((2,), 0.02, dtype=dtype))
    (term,) = build_costs(['energy'], cfg, ctx)
    return term


def hand_nearest(x, knots):
    """Brute force point-to-polyline (DESIGN §5): loops over segments, float64."""
    best = None
    for i in range(max(len(knots) - 1, 1)):
        a = knots[i]
        b = knots[min(i + 1, len(knots) - 1)]
        d = b - a
        length = math.sqrt(float(d @ d))
        if length > 1e-12:
            t = min(max(float((x - a) @ d) / length, 0.0), length)
            p = a + t * d / length
            tau = t / length
        else:
            p, tau = a, 0.0
        c = math.sqrt(float((x - p) @ (x - p)))
        if best is None or c < best[0] - 1e-12:
            best = (c, i, tau, p)
    return best


def hand_phi(knots):
    seg = np.sqrt(((knots[1:] - knots[:-1]) ** 2).sum(-1))
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    return arc[-1] - arc


def lift(points2d, dim=N):
    """Embed 2-D points in joint space around the ready pose (only joints 1, 2 move)."""
    p = np.asarray(points2d, dtype=float)
    out = np.tile(READY[:dim] if dim <= N else np.r_[READY, 0, 0, 0], (len(p), 1))
    out[:, :2] += p
    return out


# ------------------------------------------------------------------------------------------
# The cost term itself.

def test_energy_hand_computation_on_tiny_polyline():
    # L-shaped path (0,0) -> (1,0) -> (1,1): phi = remaining arc length = [2, 1, 0].
    term = energy_term(path_smoothing=0.0, velocity_weight=0.0)
    knots = lift([[0, 0], [1, 0], [1, 1]])
    term.set_reference(knots)
    np.testing.assert_allclose(term.phi, [2.0, 1.0, 0.0])
    assert np.all(np.diff(term.phi) < 0), 'phi must decrease along the path'
    cases = [
        # point, c_p, segment, tau, c_q
        ([-0.5, 0.2], math.hypot(0.5, 0.2), 0, 0.0, 2.0),    # before the start: clip at 0
        ([0.4, -0.3], 0.3, 0, 0.4, 1.6),                      # interior of segment 0
        ([1.2, 0.7], 0.2, 1, 0.7, 0.3),                       # interior of segment 1
        ([1.3, 1.5], math.hypot(0.3, 0.5), 1, 1.0, 0.0),     # past the end: clip at ||d||
    ]
    x = torch.as_tensor(lift([c[0] for c in cases]))
    out = term.terms(x)
    for i, (_, c_p, seg, tau, c_q) in enumerate(cases):
        assert float(out['c_p'][i]) == pytest.approx(c_p, abs=1e-9)
        assert int(out['segment'][i]) == seg
        assert float(out['tau'][i]) == pytest.approx(tau, abs=1e-9)
        assert float(out['c_q'][i]) == pytest.approx(c_q, abs=1e-9)
    # c = path_weight * c_p + progress_weight * c_q (eq. 31's c = c_q + c_p, weighted).
    cfg = term.cfg
    expected = [cfg.path_weight * c[1] + cfg.progress_weight * c[4] for c in cases]
    np.testing.assert_allclose(term.cost_flat(x, x).numpy(), expected, rtol=1e-9)


def test_energy_matches_brute_force_with_smoothing_and_velocity():
    rng = np.random.default_rng(3)
    term = energy_term(dtype=torch.float32)
    knots = READY + np.cumsum(rng.normal(0.0, 0.05, (20, N)), axis=0)
    vel = rng.normal(0.0, 0.3, (20, N))
    term.set_reference(knots, vel)
    phi = hand_phi(knots)
    x = knots[rng.integers(0, 20, 400)] + rng.normal(0.0, 0.08, (400, N))
    xd = rng.normal(0.0, 0.5, (400, N))
    cfg = term.cfg
    expected = []
    for xi, vi in zip(x, xd):
        c_p, i, tau, _ = hand_nearest(xi, knots)
        c_q = (1 - tau) * phi[i] + tau * phi[i + 1]
        v_ref = (1 - tau) * vel[i] + tau * vel[i + 1]
        eps = cfg.path_smoothing
        expected.append(cfg.path_weight * (math.sqrt(c_p ** 2 + eps ** 2) - eps)
                        + cfg.progress_weight * c_q
                        + cfg.velocity_weight * float((vi - v_ref) @ (vi - v_ref)))
    got = term.cost_flat(torch.as_tensor(x, dtype=torch.float32),
                         torch.as_tensor(xd, dtype=torch.float32)).double().numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=2e-3)


def test_energy_degenerate_segments_and_single_knot():
    term = energy_term(path_smoothing=0.0, velocity_weight=0.0)
    # A repeated knot in the middle (zero-length segment) must not produce NaN or a jump.
    knots = lift([[0, 0], [0.5, 0], [0.5, 0], [1, 0]])
    term.set_reference(knots)
    np.testing.assert_allclose(term.phi, [1.0, 0.5, 0.5, 0.0])
    x = torch.as_tensor(lift([[0.5, 0.2], [0.75, -0.1], [-1.0, 0.0]]))
    out = term.terms(x)
    assert torch.isfinite(out['c_p']).all() and torch.isfinite(out['c_q']).all()
    np.testing.assert_allclose(out['c_p'].numpy(), [0.2, 0.1, 1.0], atol=1e-12)
    np.testing.assert_allclose(out['c_q'].numpy(), [0.5, 0.25, 1.0], atol=1e-12)
    # One knot: hold. c_p is the distance to it, c_q is 0.
    term.set_reference(lift([[0.3, 0.4]]))
    out = term.terms(torch.as_tensor(lift([[0, 0], [0.3, 0.4]])))
    np.testing.assert_allclose(out['c_p'].numpy(), [0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(out['c_q'].numpy(), [0.0, 0.0], atol=1e-12)
    with pytest.raises(ValueError):
        term.set_reference(np.full((3, N), np.nan))


def test_energy_is_a_cost_term_over_k_h():
    term = energy_term(mobile=True, dtype=torch.float32)
    knots = np.c_[np.tile(READY, (5, 1)), np.linspace(0, 1, 5), np.zeros(5), np.zeros(5)]
    term.set_reference(knots)
    k, h = 6, 2
    q = torch.as_tensor(np.tile(READY, (k, h, 1)), dtype=torch.float32)
    base = torch.zeros(k, h, 3)
    base[:, :, 0] = torch.linspace(-0.5, 1.5, k)[:, None]
    roll = Rollout(q, torch.zeros_like(q), torch.zeros_like(q), torch.full((h,), 0.02), base,
                   torch.zeros(k, h, 3))
    c = term(roll)
    assert c.shape == (k, h)
    # Lower cost with more progress along the path, higher again past its end.
    per_sample = c[:, 0].numpy()
    assert np.all(np.diff(per_sample[:4]) < 0) and per_sample[-1] > per_sample[-2] - 1e-6


# ------------------------------------------------------------------------------------------
# Closed loop in pure core.

RATE = 200.0


def curved_reference(n=20, duration=2.0):
    """A 20-knot curved joint-space path from the ready pose, 0.5 rad on the largest joint."""
    s = np.linspace(0.0, 1.0, n)
    delta = np.array([0.5, 0.3, -0.4, 0.4, 0.3, -0.3, 0.5])
    bend = np.array([0.0, 0.1, 0.05, -0.1, 0.1, 0.0, -0.1])
    q = READY + s[:, None] * delta + np.sin(np.pi * s)[:, None] * bend
    times = s * duration
    qd = np.gradient(q, times, axis=0)
    qd[[0, -1]] = 0.0
    return Reference(times, q, qd, np.zeros_like(q))


def polyline_error(x, knots):
    """Max over joints of the offset to the nearest polyline point (brute force)."""
    _, _, _, p = hand_nearest(x, knots)
    return float(np.abs(x - p).max())


def run_fixed(ctrl, ref, pushes, duration):
    q, qd, t, dt = READY.copy(), np.zeros(N), 0.0, 1.0 / RATE
    log = []
    push_steps = {int(round(tp * RATE)): tp for tp in pushes}
    for k in range(int(round(duration * RATE))):
        if k in push_steps:
            q = q + 0.1          # displace every joint by 0.1 rad
        cmd = ctrl.step(RobotState(q.copy(), qd.copy(), time=t))
        qd = qd + cmd.qdd * dt   # semi-implicit Euler at the controller rate
        q = q + qd * dt
        t += dt
        log.append((k * dt, polyline_error(q, ref.q), float(np.abs(q - ref.q[-1]).max()), cmd))
    return log


def recovery_time(log, t_push, tol=0.02, until=None):
    """Seconds from the displacement (applied before the step at ``t_push``) to ``< tol``."""
    after = [(t, e) for t, e, _, _ in log
             if t > t_push - 1e-9 and (until is None or t < until - 1e-9)]
    for t, e in after:
        if e < tol:
            back = t
            break
    else:
        return None, max(e for _, e in after)
    # Once back it must stay within the tolerance.
    return back - t_push, max(e for t, e in after if t >= back)


def test_closed_loop_tracks_reaches_end_and_recovers_from_displacement():
    ctrl = EnergyController(ControllerConfig())
    ref = curved_reference()
    ctrl.set_reference(ref)
    log = run_fixed(ctrl, ref, pushes=[0.9, 3.0], duration=4.5)
    before = [e for t, e, _, _ in log if t < 0.9 - 1e-9]
    tracking = max(before)
    end_error = min(d for t, _, d, _ in log if t < 3.0 - 1e-9)
    rec_mid, stay_mid = recovery_time(log, 0.9, until=3.0)
    rec_end, stay_end = recovery_time(log, 3.0)
    final = log[-1][2]
    print(f'\nenergy closed loop: tracking error {tracking * 1e3:.2f} mrad, end reached to '
          f'{end_error * 1e3:.2f} mrad; recovery from +0.1 rad on every joint: mid-path '
          f'{rec_mid:.3f} s, at the end {rec_end:.3f} s; final error {final * 1e3:.2f} mrad')
    assert tracking < 0.005
    assert end_error < 0.005, 'the controller must reach the end of the reference'
    assert rec_mid is not None and rec_mid < 0.5 and stay_mid < 0.02
    assert rec_end is not None and rec_end < 0.5 and stay_end < 0.02
    assert final < 0.005
    cmd = log[-1][3]
    assert set(cmd.info) >= {'cost', 'ess', 'compute_ms'}
    assert 1.0 <= cmd.info['ess'] <= ctrl.K
    assert np.all(np.abs(np.array([c.qdd for *_, c in log])) <= ControllerConfig().max_acceleration
                  + 1e-6)


def run_pybullet(ref, push_time, force, duration):
    """Energy-MPPI against the PyBullet Panda, lock-step on sim time (as the runner wires it).

    1 kHz physics; the controller every ``physics_rate / rate`` steps, its eq. 1 torque (the
    simulator's own dynamics model, gains stable for that hold) held in between; at
    ``push_time`` a wrench ``force`` on the hand for 0.2 s.

    :returns: list of ``(t, polyline error, max joint error to the last knot)`` per command
    """
    sim_cfg = load_config(config_path('fixed'), 'hmppi_sim')
    ctrl_cfg = load_config(config_path('fixed'), 'hmppi_controller')
    world = World(sim_cfg)
    try:
        ctrl = EnergyController(ctrl_cfg)
        ctrl.set_reference(ref)
        div = int(round(sim_cfg.physics_rate / ctrl_cfg.rate))
        law = make_computed_torque(world.dynamics_model(), ctrl_cfg, div * world.dt)
        tau, log = np.zeros(N), []
        for k in range(int(round(duration / world.dt))):
            if k == int(round(push_time / world.dt)):
                world.push(world.ee_link, force, duration=0.2)
            if k % div == 0:
                s = world.state()
                cmd = ctrl.step(s)
                tau = law.torque(s.q, s.qd, cmd.q_des, cmd.qd_des, cmd.qdd)
                log.append((s.time, polyline_error(s.q, ref.q),
                            float(np.abs(s.q - ref.q[-1]).max())))
            world.step(tau)
        return log
    finally:
        world.close()


def test_pybullet_closed_loop_recovers_from_a_push_and_reaches_the_end():
    # The plant is PyBullet (its own inertias, Coriolis, gravity), not the controller's
    # integrator: a 15 N sideways push on the hand for 0.2 s at 0.5 s, mid-path.
    ref = curved_reference()
    log = run_pybullet(ref, push_time=0.5, force=(0.0, 15.0, 0.0), duration=3.0)
    t = np.array([x[0] for x in log])
    e = np.array([x[1] for x in log])
    before = e[t < 0.5 - 1e-9].max()
    peak = e[t > 0.5 - 1e-9].max()
    # Settled: the last command with the error above 10 mrad (it rings once before settling).
    settled = t[e > 0.01].max()
    end_error = log[-1][2]
    print(f'\nPyBullet energy loop: tracking {before * 1e3:.2f} mrad, push peak '
          f'{peak * 1e3:.1f} mrad, within 10 mrad for good {settled - 0.7:.3f} s after the push '
          f'ended, final error to the end {end_error * 1e3:.2f} mrad')
    assert before < 0.005
    assert peak > 0.03, 'the push must move the arm off the path for the test to mean anything'
    assert settled - 0.7 < 0.5
    assert e[t > 1.2].max() < 0.005
    assert end_error < 0.005, 'the controller must reach the end of the reference'


def test_blend_one_makes_desired_state_the_measurement():
    # beta = 1: eq. 1's PD part idles at every command (see EnergyController).
    cfg = ControllerConfig()
    cfg.desired_blend = 1.0
    ctrl = EnergyController(cfg)
    ctrl.set_reference(curved_reference())
    q, qd = READY.copy(), np.zeros(N)
    for k in range(5):
        cmd = ctrl.step(RobotState(q.copy(), qd.copy(), time=k / RATE))
        np.testing.assert_array_equal(cmd.q_des, q)
        np.testing.assert_array_equal(cmd.qd_des, qd)
        qd = qd + cmd.qdd / RATE
        q = q + qd / RATE + 0.001


def test_desired_state_follows_integration_and_is_capped():
    cfg = ControllerConfig()
    assert cfg.desired_blend == 0.2, 'the shipped default'
    ctrl = EnergyController(cfg)
    ref = curved_reference()
    ctrl.set_reference(ref)
    q, qd, dt = READY.copy(), np.zeros(N), 1.0 / RATE
    first = ctrl.step(RobotState(q.copy(), qd.copy(), time=0.0))
    np.testing.assert_allclose(first.q_des, q)
    np.testing.assert_allclose(first.qd_des, qd)
    gaps = []
    cmd = first
    for k in range(1, 200):
        # Exact zero-order hold of qdd (what a torque-controlled arm with a perfect model does).
        q = q + qd * dt + 0.5 * cmd.qdd * dt * dt
        qd = qd + cmd.qdd * dt
        if k == 150:
            q = q + 0.1
        cmd = ctrl.step(RobotState(q.copy(), qd.copy(), time=k * dt))
        gaps.append(float(np.abs(cmd.q_des - q).max()))
    # A perfect plant follows the integrated desired state: the PD part of eq. 1 stays idle.
    assert max(gaps[:140]) < 1e-9
    # Right after the displacement the gap is capped, then the blend closes it.
    assert gaps[149] <= cfg.desired_max_error + 1e-12
    assert gaps[-1] < 0.2 * cfg.desired_max_error


def test_holds_without_reference_and_is_deterministic():
    def run():
        ctrl = EnergyController(ControllerConfig())
        q, qd, dt, out = READY + 0.0, np.zeros(N), 1.0 / RATE, []
        for k in range(100):
            cmd = ctrl.step(RobotState(q.copy(), qd.copy(), time=k * dt))
            qd = qd + cmd.qdd * dt
            q = q + qd * dt
            out.append(cmd.qdd)
        return q, np.array(out)

    q1, a1 = run()
    q2, a2 = run()
    np.testing.assert_array_equal(a1, a2)
    assert np.abs(q1 - READY).max() < 0.005, 'a one-knot reference holds the first state'


def test_mobile_base_follows_reference_across_yaw_wrap():
    cfg = ControllerConfig(robot='mobile')
    ctrl = EnergyController(cfg)
    n, duration = 20, 3.0
    s = np.linspace(0.0, 1.0, n)
    times = s * duration
    q = READY + s[:, None] * np.array([0.2, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0])
    # Heading from 2.9 rad through +-pi to 3.5 rad, published wrapped to [-pi, pi).
    yaw = 2.9 + 0.6 * s
    base = np.stack([0.8 * s, 0.3 * np.sin(np.pi * s), wrap_angle(yaw)], 1)
    world_vel = np.gradient(np.c_[base[:, :2], yaw], times, axis=0)
    c, si = np.cos(yaw), np.sin(yaw)
    base_vel = np.stack([c * world_vel[:, 0] + si * world_vel[:, 1],
                         -si * world_vel[:, 0] + c * world_vel[:, 1], world_vel[:, 2]], 1)
    qd = np.gradient(q, times, axis=0)
    qd[[0, -1]] = 0.0
    base_vel[[0, -1]] = 0.0
    ctrl.set_reference(Reference(times, q, qd, np.zeros_like(q), base, base_vel))
    knots = np.c_[q, base[:, :2], yaw]

    x, xd, b, t = READY.copy(), np.zeros(N), np.array([0.0, 0.0, 2.9]), 0.0
    dt = 1.0 / RATE
    errors, speeds = [], []
    for k in range(int(4.0 * RATE)):
        if k == int(1.0 * RATE):
            b = b + np.array([0.1, -0.1, 0.1])     # shove the base off its path
        cmd = ctrl.step(RobotState(x.copy(), xd.copy(), wrap_angle(b), np.zeros(3), t))
        xd = xd + cmd.qdd * dt
        x = x + xd * dt
        vx, vy, w = cmd.base_twist
        b = b + dt * np.array([vx * math.cos(b[2]) - vy * math.sin(b[2]),
                               vx * math.sin(b[2]) + vy * math.cos(b[2]), w])
        t += dt
        # Stamped with the step's own time: the shove at 1.0 s shows in the entry stamped 1.0.
        errors.append((k * dt, polyline_error(np.r_[x, b], knots)))
        speeds.append(np.abs(cmd.base_twist))
    before = max(e for t, e in errors if t < 1.0 - 1e-9)
    rec = next(t for t, e in errors if t > 1.0 - 1e-9 and e < 0.02) - 1.0
    print(f'\nmobile closed loop: tracking error {before * 1e3:.2f} mrad/mm, recovery from a '
          f'0.1 m / 0.1 rad base shove {rec:.3f} s, final base {b.round(4)}')
    assert before < 0.01
    assert rec < 0.6
    assert max(e for t, e in errors if t > 1.0 + rec - 1e-9) < 0.02
    np.testing.assert_allclose(b, [0.8, 0.0, 3.5], atol=0.01)
    assert np.all(np.max(speeds, 0) <= np.array(cfg.base_max_velocity) + 1e-6)


def hand_pose(q):
    """Hand position and rotation of the fixed Panda (float64 FK)."""
    p, r = ArmKinematics(FIXED, dtype=torch.float64).forward(torch.as_tensor(q)[None])
    return p[0].numpy(), r[0].numpy()


@pytest.mark.parametrize('offset', [(0.0, 0.1, 0.0), (0.0, 0.0, -0.1)])
def test_task_pose_term_pulls_the_hand_toward_the_planner_goal(offset):
    # The controller's task_pose is the planner's pose term (eq. 20/21) under its own section.
    from hmppi_ros.core.costs import COST_TERMS
    assert issubclass(COST_TERMS['task_pose'], COST_TERMS['pose'])
    p0, r0 = hand_pose(READY)
    goal = p0 + np.asarray(offset)

    def run(task_weight):
        cfg = ControllerConfig()
        if task_weight:
            cfg.costs = ['energy', 'joint_limits', 'velocity', 'task_pose']
            cfg.task_pose.enabled = True
            cfg.task_pose.weight = task_weight
        ctrl = EnergyController(cfg)
        z = np.zeros((1, N))
        ctrl.set_reference(Reference(np.zeros(1), READY[None], z, z))    # hold the ready pose
        ctrl.set_goal(goal, matrix_to_quat(r0))
        q, qd = READY.copy(), np.zeros(N)
        for k in range(100):                                              # 0.5 s at 200 Hz
            cmd = ctrl.step(RobotState(q.copy(), qd.copy(), time=k / RATE))
            qd = qd + cmd.qdd / RATE
            q = q + qd / RATE
        return hand_pose(q)[0] - p0

    unit = np.asarray(offset) / 0.1
    # Without the term the hold keeps the hand where it is (measured 0.1 mm).
    assert np.linalg.norm(run(0.0)) < 1e-3
    # Weighted to outweigh the hold, the hand goes to the goal, not just somewhere: measured
    # 99.5 of the 100 mm along +y (0.3 mm off the line), 64.6 mm along -z (6.1 mm off).
    moved = run(10.0)
    along = float(moved @ unit)
    across = float(np.linalg.norm(moved - along * unit))
    print(f'\ntask_pose toward {offset}: {along * 1e3:.1f} mm along, {across * 1e3:.2f} mm off')
    assert along > 0.05
    assert across < 0.15 * along


def test_mobile_first_heading_takes_the_reference_branch():
    ctrl = EnergyController(ControllerConfig(robot='mobile'))
    hold = np.array([[0.0, 0.0, math.pi - 0.01]])
    z = np.zeros((1, N))
    ctrl.set_reference(Reference(np.zeros(1), READY[None], z, z, hold, np.zeros((1, 3))))
    # -pi + 0.01 is 0.02 rad from the knot, not 2 pi - 0.02.
    base = np.array([0.0, 0.0, -math.pi + 0.01])
    cmd = ctrl.step(RobotState(READY.copy(), np.zeros(N), base, np.zeros(3), 0.0))
    offset = ctrl.distance_to_reference(READY, base)
    assert abs(offset[9]) == pytest.approx(0.02, abs=1e-5)
    assert abs(cmd.base_twist[2]) < 1.0


def test_mobile_parked_reference_commands_zero_twist_and_twist_is_rate_limited():
    cfg = ControllerConfig(robot='mobile')
    ctrl = EnergyController(cfg)
    base = np.array([0.5, -0.2, 0.3])
    n = np.zeros((3, N))
    # A parked plan: the base neither moves nor is meant to. The noisy MPPI mean would be a
    # few mm/s in a random direction every step, re-steering the wheels.
    parked = Reference(np.array([0.0, 0.5, 1.0]), np.tile(READY, (3, 1)), n, n,
                       np.tile(base, (3, 1)), np.zeros((3, 3)))
    ctrl.set_reference(parked)
    for k in range(20):
        cmd = ctrl.step(RobotState(READY.copy(), np.zeros(N), base + [0.004, -0.003, 0.01],
                                   np.zeros(3), k / RATE))
        assert np.all(cmd.base_twist == 0.0)
    # A base reference 1 m ahead: the twist ramps up at base_max_acceleration at most.
    ahead = np.stack([base + [s, 0.0, 0.0] for s in (0.0, 0.5, 1.0)])
    ctrl.set_reference(Reference(np.array([0.0, 1.0, 2.0]), np.tile(READY, (3, 1)), n, n,
                                 ahead, np.tile([0.5, 0.0, 0.0], (3, 1))))
    twists = [np.zeros(3)]
    for k in range(20, 80):
        twists.append(ctrl.step(RobotState(READY.copy(), np.zeros(N), base, np.zeros(3),
                                           k / RATE)).base_twist)
    steps = np.abs(np.diff(twists, axis=0)).max(0)
    assert np.all(steps <= np.array(cfg.base_max_acceleration) / RATE + 1e-9)
    assert twists[-1][0] > 0.2


def test_controller_for_another_arm_uses_its_description():
    iiwa = load_robot('iiwa')
    ctrl = EnergyController(ControllerConfig(robot='iiwa'))
    assert ctrl.n_joints == iiwa.n_joints and ctrl.energy.dim == iiwa.n_action
    np.testing.assert_allclose(ctrl._qd_max, iiwa.qd_max)
    q = np.asarray(iiwa.ready_q)
    cmd = ctrl.step(RobotState(q.copy(), np.zeros(iiwa.n_joints), time=0.0))
    assert cmd.qdd.shape == (iiwa.n_joints,) and np.isfinite(cmd.qdd).all()
    with pytest.raises(ValueError, match='joint positions'):
        ctrl.step(RobotState(q[:-1], np.zeros(iiwa.n_joints - 1), time=0.005))


def test_energy_same_cost_from_joint_major_and_sample_major_rollouts():
    # The hot path reads a joint-major rollout's columns directly; a contiguous (K, H, n)
    # rollout takes one transposed copy; both match the diagnostic terms() formula.
    from hmppi_ros.core.dynamics import Integrator
    rng = np.random.default_rng(9)
    term = energy_term()
    knots = READY + np.cumsum(rng.normal(0.0, 0.05, (12, N)), axis=0)
    vel = rng.normal(0.0, 0.1, (12, N))
    term.set_reference(knots, vel)
    acts = torch.tensor(rng.normal(0.0, 4.0, size=(50, 2, N)))
    integ = Integrator([0.02, 0.02], dtype=torch.float64)
    q0 = torch.tensor(knots[3] + rng.normal(0.0, 0.02, N))
    jm = integ.rollout_sample_major(q0, torch.zeros(N, dtype=torch.float64), acts,
                                    joint_major_state=True)
    sm = integ.rollout_sample_major(q0, torch.zeros(N, dtype=torch.float64), acts)
    assert sm.q_jm is None and jm.q_jm is not None
    x, xd = sm.q.reshape(-1, N), sm.qd.reshape(-1, N)
    parts = term.terms(x, xd)
    cfg = term.cfg
    eps = cfg.path_smoothing
    c_p = np.sqrt(parts['c_p'].numpy() ** 2 + eps ** 2) - eps
    expected = cfg.weight * (cfg.path_weight * c_p + cfg.progress_weight * parts['c_q'].numpy()
                             + cfg.velocity_weight * parts['c_v'].numpy())
    np.testing.assert_allclose(term(jm).numpy().ravel(), expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(term(sm).numpy().ravel(), expected, rtol=1e-9, atol=1e-9)
