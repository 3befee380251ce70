"""Holding a reached goal (issue 15, docs/holding.md): the planner's hold mode.

Near the goal the hold mode adds ``hold_position_weight * |p_hand - p_goal|`` to every rollout
step and replaces the first coasting samples with braking ones. These tests check the pieces
by hand and, in the perfect-tracking closed loop of test_storm.py, that an arm arriving with a
self-motion that turns the hand about its own point is stopped with the hand on the goal.
"""

import numpy as np
import pytest
import torch

from hmppi_ros.core.config import config_path, load_config, PlannerConfig
from hmppi_ros.core.description import load_robot
from hmppi_ros.core.robot import ArmKinematics
from hmppi_ros.core.rotations import matrix_to_quat
from hmppi_ros.core.storm import StormPlanner
from hmppi_ros.core.types import RobotState

FIXED = load_robot('fixed')
N = FIXED.n_joints
READY = np.asarray(FIXED.ready_q)
KIN = ArmKinematics(FIXED, dtype=torch.float64)


def hand(q):
    p, r = KIN.forward(torch.tensor(np.asarray(q, dtype=float))[None])
    return p[0].numpy(), matrix_to_quat(r[0].numpy())


def holding_cfg(**kw):
    cfg = load_config(config_path('fixed'), 'hmppi_planner')
    cfg.hold_position_weight = kw.pop('weight', 1000.0)
    for k, v in kw.items():
        setattr(cfg, k, v)
    return cfg


def state(q, qd=None, t=0.0):
    return RobotState(q=np.asarray(q, dtype=float).copy(),
                      qd=np.zeros(N) if qd is None else np.asarray(qd, dtype=float).copy(),
                      time=t)


@pytest.mark.parametrize('name', ['fixed', 'mobile', 'iiwa'])
def test_configs_carry_the_hold_settings(name):
    cfg = load_config(config_path(name), 'hmppi_planner')
    assert cfg.hold_release_radius > cfg.hold_radius > 0.0
    # Shipped on all three (measured, docs/holding.md).
    assert cfg.hold_position_weight > 0.0
    assert PlannerConfig().hold_position_weight == 0.0, 'off by default'


def test_the_mobile_base_can_hold_and_park_together():
    cfg = load_config(config_path('mobile'), 'hmppi_planner')
    cfg.hold_position_weight = 1000.0
    p = StormPlanner(cfg)
    kin = ArmKinematics(load_robot('mobile'), dtype=torch.float64)
    base = np.array([0.2, -0.1, 0.3])
    pos, rot = kin.forward(torch.tensor(READY)[None], torch.tensor(base)[None])
    p.set_goal(pos[0].numpy() + [0.005, 0.0, 0.0], matrix_to_quat(rot[0].numpy()))
    p.set_state(RobotState(q=READY.copy(), qd=np.full(N, 0.1), base=base, time=0.0))
    plan = p.optimize()
    assert plan.info['holding'] and plan.info['base_parked']
    assert float(p.actions[N:].abs().max()) == 0.0
    assert np.isfinite(plan.info['cost'])


def test_brake_profile_stops_exactly_at_each_time():
    p = StormPlanner(holding_cfg())
    prof = p._brake_profile.numpy().astype(float)
    dt = np.diff(p.knot_times)
    assert prof.shape == (min(p.num_zero, len(p.BRAKE_TIMES)), p.horizon)
    # v(t) = qd0 (1 - integral of the profile): rest after T_i, and it stays at rest.
    np.testing.assert_allclose(prof @ dt, 1.0, atol=1e-6)
    for row, t_stop in zip(prof, p.BRAKE_TIMES):
        after = p.knot_times[:-1] >= t_stop - 1e-9
        assert np.all(row[after] == 0.0)
        assert np.all(row[p.knot_times[1:] <= t_stop + 1e-9] == pytest.approx(1.0 / t_stop))


def test_holding_hysteresis_and_off_by_default():
    goal_p, goal_q = hand(READY)
    p = StormPlanner(holding_cfg())
    off = StormPlanner(holding_cfg(weight=0.0))
    for planner, expect in ((p, True), (off, False)):
        planner.set_goal(goal_p + [0.005, 0.0, 0.0], goal_q)
        planner.set_state(state(READY))
        assert planner.optimize().info['holding'] is expect
    # 2 cm away: inside the release radius (3 cm), still holding; 4 cm: released.
    p.set_goal(goal_p + [0.005, 0.0, 0.0], goal_q)
    p.holding = True
    p.set_goal(goal_p, goal_q)
    assert not p.holding, 'a new goal ends holding'
    p.set_state(state(READY))
    assert p.optimize().info['holding']
    p.goal_position = goal_p + [0.02, 0.0, 0.0]
    assert p.optimize().info['holding']
    p.goal_position = goal_p + [0.04, 0.0, 0.0]
    assert not p.optimize().info['holding']
    # Far from the goal it does not start again.
    p.goal_position = goal_p + [0.02, 0.0, 0.0]
    assert not p.optimize().info['holding']


def test_holding_samples_brake_and_cost_adds_the_hand_distance():
    goal_p, goal_q = hand(READY)
    p = StormPlanner(holding_cfg())
    p.set_goal(goal_p + [0.004, 0.0, 0.0], goal_q)
    qd = np.linspace(-0.3, 0.3, N)
    p.set_state(state(READY, qd))
    p.optimize()
    assert p.holding
    a = p._sample()
    b = p._brake_profile.shape[0]
    want = -torch.as_tensor(qd, dtype=a.dtype)[:, None, None] * p._brake_profile[None]
    torch.testing.assert_close(a[:N, 2:2 + b], want)      # below the bound: not clamped
    assert float(a[:, 2 + b:2 + p.num_zero].abs().max()) == 0.0
    # The hold term: the costs while holding minus those without, per step.
    held, rollout = p.rollout_costs(a)
    p.holding = False
    plain, _ = p.rollout_costs(a)
    d = (rollout.ee.p - p._goal_p).norm(dim=0).view(plain.shape)
    torch.testing.assert_close(held - plain, p.hold_weight * d, rtol=1e-4, atol=1e-3)


def closed_loop_drift(planner, q0, qd0, goal, t_end=5.0, period=0.1):
    """Perfect-tracking loop (as test_storm.run_closed_loop) from ``q0, qd0``; max hand error."""
    planner.reset()
    planner.set_goal(*goal)
    q, qd, t, worst, holding = q0.copy(), qd0.copy(), 0.0, 0.0, []
    while t <= t_end + 1e-9:
        s = state(q, qd, t)
        worst = max(worst, planner.goal_error(s)[0])
        planner.set_state(s)
        plan = planner.optimize()
        holding.append(plan.info['holding'])
        t += period
        q, qd, _, _ = plan.reference.sample(t)
    return worst, np.abs(qd).max(), holding


@pytest.mark.parametrize('dq', [np.zeros(N), np.array([0.3, -0.2, 0.2, 0.3, -0.3, 0.2, 0.3])])
def test_self_motion_at_the_goal_is_stopped_with_the_hand_on_it(dq):
    # A joint velocity in the arm's null space for the hand point (it turns the hand about it):
    # the right singular vector of the position Jacobian with the smallest value. Coasting
    # keeps it, and no noisy sample stops it without moving the hand: without holding the
    # hand drifts by millimetres and the arm is still moving after 5 s.
    q0 = READY + dq
    eps = 1e-6
    p0, quat = hand(q0)
    jac = np.stack([(hand(q0 + eps * e)[0] - p0) / eps for e in np.eye(N)], axis=1)
    null = np.linalg.svd(jac)[2][-1]
    qd0 = 0.25 * null / np.abs(null).max()
    worst, qd_end, holding = closed_loop_drift(StormPlanner(holding_cfg()), q0, qd0,
                                               (p0, quat))
    assert all(holding)
    assert worst < 1e-4, worst
    assert qd_end < 1e-3, qd_end
    worst_off, qd_off, holding = closed_loop_drift(StormPlanner(holding_cfg(weight=0.0)), q0,
                                                   qd0, (p0, quat))
    assert not any(holding)
    assert worst_off > 2e-3 and qd_off > 0.02, (worst_off, qd_off)
