"""STORM planner: API contract, sampling structure, and closed-loop goal reaching in pure core.

Closed loop: the plant is the planner's own integrator model and the planner runs at its
configured 10 Hz. Between calls the plant *follows the published reference* (``Reference.sample``
at the next planner tick, i.e. perfect tracking by the low level), which is how the hierarchy
uses the plan: what is tested is the quality of the reference the controller receives.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from hmppi_ros.core.config import config_path, load_config, PlannerConfig
from hmppi_ros.core.description import load_robot
from hmppi_ros.core.mppi import MPPI
from hmppi_ros.core.robot import ArmKinematics
from hmppi_ros.core.rotations import matrix_to_quat
from hmppi_ros.core.sampling import halton_gaussian, interpolation_matrix, KnotNoise
from hmppi_ros.core.storm import StormPlanner
from hmppi_ros.core.types import RobotState

FIXED = load_robot('fixed')
N = FIXED.n_joints
READY = np.asarray(FIXED.ready_q)
Q_MIN, Q_MAX = FIXED.q_min, FIXED.q_max


@pytest.fixture(scope='module')
def fixed_cfg():
    return load_config(config_path('fixed'), 'hmppi_planner')


@pytest.fixture(scope='module')
def planner(fixed_cfg):
    return StormPlanner(fixed_cfg)


def ready_state(t=0.0):
    return RobotState(q=READY.copy(), qd=np.zeros(N), time=t)


def seeded_goals(n, seed=0):
    """Reachable goals 0.3-0.5 m from the ready pose: FK of joint configs near it."""
    kin = ArmKinematics(FIXED, dtype=torch.float64)
    rng = np.random.default_rng(seed)
    p0 = kin.forward(torch.tensor(READY)[None])[0][0].numpy()
    lo, hi = np.array(Q_MIN) + 0.2, np.array(Q_MAX) - 0.2
    goals = []
    while len(goals) < n:
        q = np.clip(READY + rng.uniform(-0.6, 0.6, N), lo, hi)
        p, r = kin.forward(torch.tensor(q)[None])
        p, r = p[0].numpy(), r[0].numpy()
        if 0.3 <= np.linalg.norm(p - p0) <= 0.5 and p[2] > 0.15:
            goals.append((p, matrix_to_quat(r)))
    return goals


def test_interpolation_matrix_passes_knots_with_unit_variance():
    w = interpolation_matrix(5, 20)
    assert w.shape == (5, 20)
    # Knots at steps 0 and 19 are reproduced exactly; every step has unit variance.
    np.testing.assert_allclose(w[:, 0], [1, 0, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(w[:, -1], [0, 0, 0, 0, 1], atol=1e-12)
    np.testing.assert_allclose((w * w).sum(0), 1.0)
    # Neighbouring steps are strongly correlated: the noise is smooth, not white.
    corr = (w[:, :-1] * w[:, 1:]).sum(0)
    assert corr.min() > 0.8


def test_halton_noise_is_deterministic_and_gaussian():
    z = halton_gaussian(4096, 6, seed=3)
    np.testing.assert_array_equal(z, halton_gaussian(4096, 6, seed=3))
    assert np.abs(z.mean(0)).max() < 0.02
    assert np.abs(z.std(0) - 1.0).max() < 0.03
    assert np.isfinite(z).all()


def test_knot_noise_library_scales_and_banks():
    lib = KnotNoise(300, 20, N, 5, seed=0, banks=2, scales=(1.0, 0.1), dtype=torch.float64)
    a = lib.next()
    assert a.shape == (N, 300, 20) and a.is_contiguous()
    coarse, fine = float(a[:, :150].std()), float(a[:, 150:].std())
    assert coarse == pytest.approx(1.0, abs=0.1)
    assert fine == pytest.approx(0.1 * coarse, rel=0.2)
    b = lib.next()
    assert not torch.equal(a, b)
    assert torch.equal(lib.next(), a)
    lib.reset()
    assert torch.equal(lib.next(), a)


def test_set_goal_validation(planner):
    with pytest.raises(ValueError):
        planner.set_goal([0.5, np.nan, 0.4], [1, 0, 0, 0])
    with pytest.raises(ValueError):
        planner.set_goal([0.5, 0.0, 0.4], [0, 0, 0, np.inf])
    with pytest.raises(ValueError):
        planner.set_goal([0.5, 0.0, 0.4], [0, 0, 0, 0])
    with pytest.raises(ValueError):
        planner.set_goal([0.5, 0.0], [0, 0, 0, 1])
    assert planner.set_goal([0.5, 0.0, 0.4], [1, 0, 0, 0]) is None
    note = planner.set_goal([0.5, 0.0, 0.4], [2, 0, 0, 0])
    assert 'normalised' in note
    np.testing.assert_allclose(planner.goal_quaternion, [1, 0, 0, 0])


def test_optimize_needs_state_and_state_is_checked(fixed_cfg):
    p = StormPlanner(fixed_cfg)
    with pytest.raises(RuntimeError):
        p.optimize()
    with pytest.raises(ValueError):
        p.set_state(RobotState(q=np.zeros(6), qd=np.zeros(N)))
    with pytest.raises(ValueError):
        p.set_state(RobotState(q=np.full(N, np.nan), qd=np.zeros(N)))


def test_goal_error_at_ready_pose(planner):
    kin = ArmKinematics(FIXED, dtype=torch.float64)
    p, r = kin.forward(torch.tensor(READY)[None])
    planner.set_goal(p[0].numpy() + [0.03, 0.0, 0.04], matrix_to_quat(r[0].numpy()))
    pos, rot = planner.goal_error(ready_state())
    assert pos == pytest.approx(0.05, abs=1e-5)
    assert rot == pytest.approx(0.0, abs=2e-3)


def test_plan_contract(planner, fixed_cfg):
    planner.reset()
    planner.set_goal([0.5, 0.2, 0.4], [1, 0, 0, 0])
    state = RobotState(q=READY.copy(), qd=np.full(N, 0.1), time=12.5)
    planner.set_state(state)
    plan = planner.optimize()
    ref = plan.reference
    h = fixed_cfg.horizon
    assert len(ref) == h + 1 and ref.q.shape == (h + 1, N) and ref.qdd.shape == (h + 1, N)
    assert ref.times[0] == pytest.approx(12.5)
    np.testing.assert_allclose(np.diff(ref.times), planner.dt, atol=1e-9)
    np.testing.assert_allclose(ref.q[0], state.q)
    np.testing.assert_allclose(ref.qd[0], state.qd)
    assert ref.base is None and ref.base_vel is None
    # The reference is the integrated mean: semi-implicit Euler between knots.
    np.testing.assert_allclose(ref.qd[1:], ref.qd[:-1] + planner.dt[:, None] * ref.qdd[:-1],
                               atol=1e-5)
    np.testing.assert_allclose(ref.q[1:], ref.q[:-1] + planner.dt[:, None] * ref.qd[1:],
                               atol=1e-5)
    assert np.abs(ref.qdd).max() <= fixed_cfg.max_acceleration + 1e-6
    # The single-level command (held for one planner period) is valid when the torque is
    # applied: the desired state is the measured start state (the plan's first knot), and the
    # feed-forward is the velocity change over the period divided by it, read off the knots.
    cmd = plan.command
    period = 1.0 / fixed_cfg.rate
    k = int(np.argmin(np.abs(planner.knot_times - period)))
    assert planner.knot_times[k] == pytest.approx(period)
    np.testing.assert_allclose(cmd.q_des, state.q, atol=1e-6)
    np.testing.assert_allclose(cmd.qd_des, state.qd, atol=1e-6)
    np.testing.assert_allclose(cmd.qdd, (ref.qd[k] - ref.qd[0]) / period, atol=1e-4)
    np.testing.assert_allclose(cmd.base_twist, np.zeros(3))
    for key in ('cost', 'mean_cost', 'ess', 'compute_ms'):
        assert np.isfinite(plan.info[key])
    assert 1.0 <= plan.info['ess'] <= fixed_cfg.num_samples
    # 'cost' and 'mean_cost' are eq. 19's discounted totals of the best sample and of sample 0
    # (the incoming mean): re-summed here from the per-step costs with gamma^h written out.
    per_step, _ = planner.rollout_costs(planner.actions)
    per_step = per_step.double().numpy()
    gamma = fixed_cfg.discount
    totals = [sum(gamma ** j * c[j] for j in range(h)) for c in per_step]
    best = plan.info['best_index']
    assert plan.info['cost'] == pytest.approx(totals[best], rel=1e-5)
    assert plan.info['mean_cost'] == pytest.approx(totals[0], rel=1e-5)
    assert totals[best] == pytest.approx(min(totals), rel=1e-5)


def test_samples_hold_mean_best_and_zero_sequences(fixed_cfg):
    p = StormPlanner(fixed_cfg)
    p.set_state(ready_state())
    p.optimize()
    mean, best = p.mean.clone(), p.best.clone()
    a = p._sample()
    torch.testing.assert_close(a[:, 0], mean)
    torch.testing.assert_close(a[:, 1], best)
    nz = fixed_cfg.num_zero_samples
    assert float(a[:, 2:2 + nz].abs().max()) == 0.0
    assert float(a[:, 2 + nz:].std()) > 0.0
    assert float(a[:N].abs().max()) <= fixed_cfg.max_acceleration + 1e-6


def test_shift_follows_elapsed_time_on_nonuniform_grid(fixed_cfg):
    # The configured grid, by hand: ten steps of 0.02 s, then 0.02 -> 0.1 s in ten (step
    # 0.08 / 9), so knots 0, 0.02, ..., 0.2, 0.22, 0.2489, 0.2867, 0.3333, 0.3889, 0.4533,
    # 0.5267, 0.6089, 0.7, 0.8 s.
    p = StormPlanner(fixed_cfg)
    h = fixed_cfg.horizon
    assert h == 20
    np.testing.assert_allclose(p.knot_times[10:], [0.2, 0.22, 0.24889, 0.28667, 0.33333,
                                                   0.38889, 0.45333, 0.52667, 0.60889, 0.7,
                                                   0.8], atol=1e-5)
    # New step i takes the old action in force at its midpoint + elapsed. For 0.1 s: the
    # midpoints 0.01 .. 0.19 of steps 0-9 move to 0.11 .. 0.29 (steps 5, 6, 7, 8, 9, 10, 11,
    # 12, 12, 13); the midpoints 0.21, 0.2344, 0.2678, 0.31, 0.3611, 0.4211, 0.49, 0.5678,
    # 0.6544, 0.75 of steps 10-19 move to 0.31 .. 0.85 (steps 13, 14, 14, 15, 16, 16, 17, 18,
    # 19, and past the horizon the last action repeats: 19).
    p.mean = torch.arange(h, dtype=p.dtype).expand(N, h).clone()
    p.best = p.mean.clone()
    p._shift(0.1)
    by_hand = [5, 6, 7, 8, 9, 10, 11, 12, 12, 13, 13, 14, 14, 15, 16, 16, 17, 18, 19, 19]
    np.testing.assert_array_equal(p.mean[0].numpy(), by_hand)
    np.testing.assert_array_equal(p.best[3].numpy(), by_hand)     # the previous best too
    # 0.02 s (one base step): steps 0-12 move by one; 0.31 + 0.02 = 0.33 stays in step 13,
    # and every later midpoint + 0.02 stays in its own step.
    p.mean = torch.arange(h, dtype=p.dtype).expand(N, h).clone()
    p._shift(0.02)
    np.testing.assert_array_equal(p.mean[0].numpy(), list(range(1, 14)) + list(range(13, 20)))
    before = p.mean.clone()
    p._shift(0.0)
    torch.testing.assert_close(p.mean, before)


def test_deterministic_for_a_seed(fixed_cfg):
    plans = []
    for _ in range(2):
        p = StormPlanner(fixed_cfg)
        p.set_state(ready_state())
        p.optimize()
        p.set_state(ready_state(0.1))
        plans.append(p.optimize().reference.q)
    np.testing.assert_array_equal(plans[0], plans[1])


def test_covariance_update_eq26_by_hand():
    # Eq. 26, diagonal per step: sigma^2 <- (1 - a_s) sigma^2 + a_s sum_k w_k (u_k - mu)^2 with
    # mu the mean just updated by eq. 25, then floored at min_std. A bare core, float64:
    # K = 3, H = 2, beta = 1, a_mu = a_s = 0.5, min_std = 0.05.
    cfg = SimpleNamespace(num_samples=3, temperature=1.0, step_size_mean=0.5, costs=[],
                          arm_mount=list(FIXED.arm_mount), dtype='float64', device='cpu')
    std = np.ones((N, 2))
    std[0] = [2.0, 1.0]
    std[1] = [0.06, 0.06]
    m = MPPI(cfg, FIXED, [0.1, 0.1], [100.0] * N, std=std, update_cov=True, step_size_cov=0.5,
             min_std=0.05)
    m.reset_warm_start()
    m.mean[0] = torch.tensor([1.0, 0.0], dtype=torch.float64)
    a = torch.zeros(N, 3, 2, dtype=torch.float64)
    a[0, :, 0] = torch.tensor([1.0, 8.0, 15.0])
    a[0, :, 1] = torch.tensor([0.0, 0.0, 7.0])
    # Totals S = [0, ln 2, ln 4] -> w ~ [1, 1/2, 1/4] = [4/7, 2/7, 1/7].
    s = torch.tensor([0.0, math.log(2.0), math.log(4.0)], dtype=torch.float64)
    m.update(a, torch.stack([s / 2, s / 2], 1))
    # Joint 0, step 0: sum w u = (4 + 16 + 15) / 7 = 5; mu = 0.5 * 1 + 0.5 * 5 = 3;
    # u - mu = [-2, 5, 12]; sum w (u - mu)^2 = (16 + 50 + 144) / 7 = 30;
    # sigma^2 = 0.5 * 4 + 0.5 * 30 = 17.
    # Step 1: sum w u = 1; mu = 0.5; u - mu = [-0.5, -0.5, 6.5];
    # sum w (u - mu)^2 = (1 + 0.5 + 42.25) / 7 = 6.25; sigma^2 = 0.5 * 1 + 0.5 * 6.25 = 3.625.
    np.testing.assert_allclose(m.mean[0].numpy(), [3.0, 0.5], rtol=1e-12)
    np.testing.assert_allclose(m.std[0].numpy(), [math.sqrt(17.0), math.sqrt(3.625)],
                               rtol=1e-12)
    # Joint 1: every sample at the mean, sigma^2 = 0.5 * 0.0036 -> 0.042 < min_std: floored.
    np.testing.assert_allclose(m.std[1].numpy(), [0.05, 0.05], rtol=1e-12)
    # The rest: sigma^2 = 0.5 * 1 -> sqrt(0.5).
    np.testing.assert_allclose(m.std[2:].numpy(), math.sqrt(0.5), rtol=1e-12)


def test_planner_wires_the_covariance_update(fixed_cfg):
    cfg = load_config(config_path('fixed'), 'hmppi_planner')
    cfg.update_cov = True
    p = StormPlanner(cfg)
    assert p.update_cov and p.alpha_sigma == cfg.step_size_cov and p.min_std == cfg.min_std
    p.set_state(ready_state())
    p.optimize()
    assert p.std.shape == (N, cfg.horizon)
    assert not torch.allclose(p.std, p.init_std)
    assert not StormPlanner(fixed_cfg).update_cov, 'off by default (STORM keeps it fixed)'


def run_closed_loop(planner, goal, t_end=5.0, period=0.1):
    """Plan at ``period``; the plant follows each reference until the next plan."""
    planner.reset()
    planner.set_goal(*goal)
    q, qd, t = READY.copy(), np.zeros(N), 0.0
    hold, reached = None, None
    q_lo, q_hi = np.array(Q_MIN), np.array(Q_MAX)
    while t <= t_end + 1e-9:
        state = RobotState(q=q, qd=qd, time=t)
        pos, rot = planner.goal_error(state)
        if pos < 0.01 and rot < 0.1:
            hold = t if hold is None else hold
            if reached is None and t - hold >= 0.25 - 1e-9:
                reached = hold
        else:
            hold = None
        planner.set_state(state)
        ref = planner.optimize().reference
        # The reference must be one the tracker can follow from where the robot is.
        assert np.allclose(ref.q[0], q) and np.allclose(ref.qd[0], qd)
        assert np.all(ref.q >= q_lo - 0.05) and np.all(ref.q <= q_hi + 0.05)
        t += period
        q, qd, _, _ = ref.sample(t)
    return reached, (pos, rot)


def test_closed_loop_reaches_seeded_goals(planner):
    results = [run_closed_loop(planner, g) for g in seeded_goals(10)]
    reached = [r for r, _ in results if r is not None]
    assert len(reached) >= 9, results
    assert np.median(reached) < 4.0, results


def test_mobile_base_approaches_far_goal_by_base_motion():
    cfg = load_config(config_path('mobile'), 'hmppi_planner')
    p = StormPlanner(cfg)
    goal = np.array([1.5, 0.5, 0.6])
    p.set_goal(goal, [1.0, 0.0, 0.0, 0.0])
    q, qd, base, t = READY.copy(), np.zeros(N), np.zeros(3), 0.0
    errors, bases, postures = [], [], []
    # 8 s: the last centimetre takes until ~6.5 s here (10.9 mm at 6 s on this CPU; CI's CPU
    # got under 10 mm by then, so a 6 s window was a coin toss on the numerics).
    while t < 8.0:
        state = RobotState(q=q, qd=qd, base=base, base_vel=np.zeros(3), time=t)
        errors.append(p.goal_error(state)[0])
        bases.append(base.copy())
        postures.append(np.linalg.norm(q - READY))
        p.set_state(state)
        plan = p.optimize()
        assert plan.reference.base.shape == (cfg.horizon + 1, 3)
        assert np.abs(plan.reference.base_vel).max(0).tolist() <= [
            v + 1e-6 for v in cfg.base_max_velocity]
        t += 0.1
        q, qd, _, base = plan.reference.sample(t)
    bases = np.array(bases)
    assert errors[0] > 1.3
    # The base, not the arm, covers the distance: it drives close to its 0.5 m/s limit while
    # the arm stays near its equilibrium posture.
    assert np.linalg.norm(bases[20, :2]) > 0.8
    assert max(postures[:15]) < 0.6
    # Then the arm finishes the reach with the base nearly still.
    assert min(errors) < 0.01 and errors[-1] < 0.02
    assert np.linalg.norm(bases[-1, :2] - bases[45, :2]) < 0.05


def test_float64_and_auto_device():
    cfg = PlannerConfig(dtype='float64', device='auto', num_samples=64)
    p = StormPlanner(cfg)
    assert p.actions.dtype == torch.float64 and p.device.type in ('cpu', 'cuda')
    p.set_state(ready_state())
    plan = p.optimize()
    assert plan.reference.q.dtype == np.float64 and np.isfinite(plan.info['cost'])
    with pytest.raises(ValueError):
        StormPlanner(PlannerConfig(num_samples=12, num_zero_samples=10))


def test_mobile_base_parks_near_the_goal_and_is_released_when_far():
    cfg = load_config(config_path('mobile'), 'hmppi_planner')
    p = StormPlanner(cfg)
    kin = ArmKinematics(load_robot('mobile'), dtype=torch.float64)
    base = np.array([0.2, -0.1, 0.3])
    pos, rot = kin.forward(torch.tensor(READY)[None], torch.tensor(base)[None])
    p.set_goal(pos[0].numpy() + [0.01, 0.0, 0.0], matrix_to_quat(rot[0].numpy()))
    p.set_state(RobotState(q=READY.copy(), qd=np.zeros(N), base=base, time=0.0))
    plan = p.optimize()
    assert plan.info['base_parked']
    assert float(p.actions[N:].abs().max()) == 0.0
    np.testing.assert_allclose(plan.reference.base_vel, 0.0)
    np.testing.assert_allclose(plan.reference.base, np.tile(base, (cfg.horizon + 1, 1)))
    # Pushed 0.1 m away (beyond the release radius) the base may move again.
    p.set_state(RobotState(q=READY.copy(), qd=np.zeros(N), base=base + [0.1, 0, 0], time=0.1))
    assert not p.optimize().info['base_parked']


def test_rollout_sample_for_the_viewer(fixed_cfg):
    p = StormPlanner(fixed_cfg)
    with pytest.raises(RuntimeError):
        p.rollout_sample(5)
    p.set_goal([0.5, 0.2, 0.4], [1, 0, 0, 0])
    p.set_state(ready_state())
    plan = p.optimize()
    hand, costs = p.rollout_sample(8)
    h = fixed_cfg.horizon
    assert hand.shape == (8, h + 1, 3) and costs.shape == (8,)
    assert hand.dtype == np.float64 and np.isfinite(hand).all()
    # Every path starts at the hand of the measured state.
    start = ArmKinematics(FIXED, dtype=torch.float64).forward(torch.tensor(READY)[None])[0]
    np.testing.assert_allclose(hand[:, 0], np.tile(start.numpy(), (8, 1)), atol=1e-5)
    # Sample 0 is the incoming mean: zero after a reset, so from rest the hand stays put, and
    # its cost is the plan's mean_cost.
    np.testing.assert_allclose(hand[0], np.tile(start.numpy(), (h + 1, 1)), atol=1e-5)
    assert costs[0] == pytest.approx(plan.info['mean_cost'], rel=1e-6)
    assert costs.min() >= plan.info['cost'] - 1e-3
    # Noise samples move the hand; more than K asks for all of them.
    assert np.abs(hand[1:, -1] - hand[1:, 0]).max() > 1e-3
    assert p.rollout_sample(10 ** 6)[0].shape[0] == fixed_cfg.num_samples


def test_cost_terms_shares_in_the_plan_info(fixed_cfg):
    p = StormPlanner(fixed_cfg)
    p.set_goal([0.5, 0.2, 0.4], [1, 0, 0, 0])        # ~0.3 m from the ready hand
    p.set_state(ready_state())
    shares = p.optimize().info['cost_terms']
    assert list(shares) == [t.name for t in p.terms]
    assert sum(shares.values()) == pytest.approx(1.0, rel=1e-6)
    assert all(0.0 <= v <= 1.0 for v in shares.values())
    # Far from the goal the pose term is most of the cost.
    assert shares['pose'] > 0.5, shares


def test_planner_builds_for_another_arm():
    # The KUKA iiwa: its own joint limits, ready pose and kinematics, no Panda facts in code.
    cfg = PlannerConfig(robot='iiwa', num_samples=64)
    p = StormPlanner(cfg)
    iiwa = load_robot('iiwa')
    assert p.n_joints == iiwa.n_joints and p.kinematics.robot.name == 'iiwa'
    p.set_state(RobotState(q=np.asarray(iiwa.ready_q), qd=np.zeros(iiwa.n_joints), time=0.0))
    plan = p.optimize()
    assert plan.reference.q.shape == (cfg.horizon + 1, iiwa.n_joints)
    assert np.isfinite(plan.reference.q).all()
    np.testing.assert_allclose(p.terms[0].ctx.robot.q_max, iiwa.q_max)
