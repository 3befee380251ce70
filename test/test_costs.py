"""Cost terms against hand computations."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from hmppi_ros.core.config import (BaseGoalCostConfig, CoordinationConfig,
                                   EquilibriumCostConfig, PlannerConfig, PoseCostConfig,
                                   StopCostConfig)
from hmppi_ros.core.costs import (BaseGoalCost, build_costs, COST_TERMS, CoordinationCost,
                                  CostContext, CostManager, EquilibriumCost, PoseCost, Rollout,
                                  StopCost, TaskPoseCost, total_cost)
from hmppi_ros.core.description import load_robot
from hmppi_ros.core.robot import Frames

F64 = torch.float64
FIXED = load_robot('fixed')
N = FIXED.n_joints


def ctx(mobile=False, dt=(0.1, 0.1, 0.1, 0.1), arm_mount=(0.0, 0.0, 0.34), robot=None):
    robot = load_robot(robot or ('mobile' if mobile else 'fixed'))
    return CostContext(robot, dtype=F64, device=torch.device('cpu'),
                       dt=torch.tensor(dt, dtype=F64), arm_mount=arm_mount)


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def frames(positions, rotations):
    p = torch.tensor(np.asarray(positions), dtype=F64).T
    r = torch.tensor(np.asarray(rotations), dtype=F64)
    return Frames(p.contiguous(), r[:, :, 0].T.contiguous(), r[:, :, 1].T.contiguous(),
                  r[:, :, 2].T.contiguous())


def rollout(k=1, h=1, q=None, qd=None, base=None, base_vel=None, ee=None):
    z = torch.zeros(k, h, N, dtype=F64)
    return Rollout(q=z if q is None else q, qd=z if qd is None else qd, qdd=z,
                   dt=torch.full((h,), 0.1, dtype=F64), base=base, base_vel=base_vel, ee=ee)


def test_pose_cost_by_hand_identity_goal():
    term = PoseCost(PoseCostConfig(weight=2.0, position_weight=100.0, orientation_weight=15.0),
                    ctx())
    term.set_goal(torch.tensor([0.5, 0.0, 0.5], dtype=F64), torch.eye(3, dtype=F64))
    theta = 0.3
    ee = frames([[0.53, 0.04, 0.5], [0.5, 0.0, 0.5]], [rot_z(theta), np.eye(3)])
    c = term(rollout(k=1, h=2, ee=ee))
    # I - Rz: rows [1-c, s, 0], [-s, 1-c, 0], [0, 0, 0]; each non-zero row has norm
    # sqrt(2 - 2 cos) = 2 sin(theta/2). Position error 5 cm, not squared.
    expected = 2.0 * (15.0 * 4 * math.sin(theta / 2) + 100.0 * 0.05)
    assert c.shape == (1, 2)
    assert float(c[0, 0]) == pytest.approx(expected, rel=1e-12)
    assert float(c[0, 1]) == pytest.approx(0.0, abs=1e-12)


def test_pose_cost_rotated_goal_matches_matrix_formula():
    rg = rot_x(math.pi) @ rot_z(0.4)
    rc = rot_x(math.pi - 0.2) @ rot_z(0.1)
    pg = np.array([0.4, -0.1, 0.3])
    pc = np.array([0.45, -0.05, 0.32])
    term = PoseCost(PoseCostConfig(), ctx())
    term.set_goal(torch.tensor(pg, dtype=F64), torch.tensor(rg, dtype=F64))
    c = float(term(rollout(ee=frames([pc], [rc])))[0, 0])
    e = np.eye(3) - rg.T @ rc
    expected = 15.0 * np.linalg.norm(e, axis=1).sum() + 100.0 * np.linalg.norm(rg.T @ (pc - pg))
    assert c == pytest.approx(expected, rel=1e-12)


def test_equilibrium_cost_by_hand():
    cfg = EquilibriumCostConfig(weight=2.0, posture=[0.0] * N,
                                joint_weights=[1, 1, 1, 1, 1, 0.5, 0.5])
    q = torch.zeros(1, 2, N, dtype=F64)
    q[0, 0, 0] = 0.3
    q[0, 0, 6] = 0.8      # weighted by 0.5 -> 0.4
    c = EquilibriumCost(cfg, ctx())(rollout(h=2, q=q))
    np.testing.assert_allclose(c.numpy(), [[2.0 * 0.5, 0.0]])


def test_base_goal_cost_by_hand_with_standoff_and_mount():
    term = BaseGoalCost(BaseGoalCostConfig(weight=30.0, standoff=0.3),
                        ctx(True, arm_mount=(0.1, 0.0, 0.34)))
    term.set_goal(torch.tensor([1.0, 0.0, 0.5], dtype=F64), torch.eye(3, dtype=F64))
    base = torch.tensor([[[0.0, 0.0, 0.0], [0.0, 0.0, math.pi / 2], [0.6, 0.0, 0.0]]],
                        dtype=F64)
    c = term(rollout(h=3, base=base, base_vel=torch.zeros_like(base)))
    # Reach point = arm base + 0.3 along the heading: (0.4, 0), (0, 0.4), (1.0, 0) -> distances
    # to the goal 0.6, sqrt(1 + 0.16) and 0 (facing the goal at the right distance).
    np.testing.assert_allclose(c.numpy(), [[30 * 0.6, 30 * math.sqrt(1.16), 0.0]],
                               rtol=1e-12, atol=1e-12)


def test_stop_cost_by_hand():
    term = StopCost(StopCostConfig(weight=100.0, max_deceleration=1.5), ctx())
    qd = torch.zeros(1, 4, N, dtype=F64)
    qd[..., 0] = 0.5
    qd[..., 1] = -0.5
    c = term(rollout(h=4, qd=qd))
    # Allowed speed = 1.5 * remaining horizon time: 0.6, 0.45, 0.3, 0.15.
    excess = np.maximum(0.5 - np.array([0.6, 0.45, 0.3, 0.15]), 0.0)
    np.testing.assert_allclose(c.numpy(), [100.0 * 2 * excess ** 2], rtol=1e-12)


def test_coordination_blend_by_hand():
    cfg = CoordinationConfig(weight=2.0, reach=0.75, sharpness=10.0, base_effort_weight=1.0,
                             arm_effort_weight=0.5)
    term = CoordinationCost(cfg, ctx(True, arm_mount=(0.0, 0.0, 0.34)))
    # Goal at shoulder height, exactly `reach` ahead of the first base pose, 2*reach of the
    # second: s = 0.5 and sigmoid(10).
    shoulder_z = 0.34 + load_robot('mobile').shoulder_height
    term.set_goal(torch.tensor([0.75, 0.0, shoulder_z], dtype=F64), torch.eye(3, dtype=F64))
    base = torch.tensor([[[0.0, 0.0, 0.3], [-0.75, 0.0, 0.0]]], dtype=F64)
    vel = torch.tensor([[[0.2, 0.0, 0.0], [0.2, 0.0, 0.0]]], dtype=F64)
    qd = torch.zeros(1, 2, N, dtype=F64)
    qd[..., 0] = 1.0
    c = term(rollout(h=2, qd=qd, base=base, base_vel=vel)).numpy()[0]
    s_far = 1.0 / (1.0 + math.exp(-10.0))
    assert c[0] == pytest.approx(2.0 * (0.5 * 1.0 * 0.04 + 0.5 * 0.5 * 1.0), rel=1e-12)
    assert c[1] == pytest.approx(2.0 * ((1 - s_far) * 0.04 + s_far * 0.5), rel=1e-12)
    # Far from the goal arm motion is what costs; near it base motion does.
    near = float(term.blend(torch.tensor([0.5, 0.0, 0.0], dtype=F64)))
    far = float(term.blend(torch.tensor([-2.0, 0.0, 0.0], dtype=F64)))
    assert near < 0.05 and far > 0.99


def test_build_costs_skips_mobile_only_terms_on_fixed_base():
    cfg = PlannerConfig()
    names = [t.name for t in build_costs(cfg.costs, cfg, ctx(False))]
    assert names == ['pose', 'equilibrium', 'joint_limits', 'stop', 'velocity']
    names = [t.name for t in build_costs(cfg.costs, cfg, ctx(True))]
    assert names == cfg.costs
    with pytest.raises(ValueError):
        build_costs(['nope'], SimpleNamespace(), ctx())


def test_total_cost_sums_terms():
    cfg = PlannerConfig()
    terms = build_costs(['equilibrium', 'velocity'], cfg, ctx())
    q = torch.tensor(cfg.equilibrium.posture, dtype=F64).expand(1, 1, N).clone()
    q[0, 0, 0] += 0.1
    qd = torch.full((1, 1, N), 0.1, dtype=F64)
    c = total_cost(terms, rollout(q=q, qd=qd))
    expected = cfg.equilibrium.weight * 0.1 + cfg.velocity.weight * N * 0.01
    assert float(c) == pytest.approx(expected, rel=1e-12)


# ------------------------------------------------------------------------------------------
# Registry, manager and robot facts.

def test_build_costs_rejects_a_name_listed_twice():
    cfg = PlannerConfig()
    with pytest.raises(ValueError, match='listed twice'):
        build_costs(['velocity', 'velocity'], cfg, ctx())


def test_every_term_has_one_class_and_the_package_exports_it():
    import hmppi_ros.core.costs as pkg
    for name, cls in COST_TERMS.items():
        assert cls.name == name
        # Terms defined in the package are exported by it; terms of other modules
        # (core/force.py) register from their own modules.
        if not name.startswith('_test') and cls.__module__.startswith(pkg.__name__):
            assert getattr(pkg, cls.__name__) is cls, name
    assert COST_TERMS['task_pose'] is TaskPoseCost and issubclass(TaskPoseCost, PoseCost)


def test_cost_manager_sums_and_reports_shares_by_hand():
    cfg = PlannerConfig()
    terms = build_costs(['equilibrium', 'velocity'], cfg, ctx())
    manager = CostManager(terms)
    assert manager.names == ['equilibrium', 'velocity'] and not manager.needs_ee
    posture = torch.tensor(cfg.equilibrium.posture, dtype=F64)
    q = posture.expand(2, 2, N).clone()
    qd = torch.zeros(2, 2, N, dtype=F64)
    # Sample 1, step 0: joint 0 off by 0.2 rad (weight 1) and every joint at 1 rad/s.
    q[1, 0, 0] += 0.2
    qd[1, 0] = 1.0
    c = manager(rollout(k=2, h=2, q=q, qd=qd))
    eq = cfg.equilibrium.weight * 0.2          # eta * ||W d|| = 0.3 * 0.2 = 0.06
    vel = cfg.velocity.weight * N * 1.0          # 0.01 * 7 = 0.07
    np.testing.assert_allclose(c.numpy(), [[0.0, 0.0], [eq + vel, 0.0]], rtol=1e-12)
    values = manager.term_costs(1)
    assert values == pytest.approx({'equilibrium': eq, 'velocity': vel}, rel=1e-12)
    shares = manager.shares(1)
    assert shares == pytest.approx({'equilibrium': eq / (eq + vel),
                                    'velocity': vel / (eq + vel)}, rel=1e-12)
    # Step weights (a discount) scale each step: step 1 costs nothing here, so the same.
    assert manager.shares(1, torch.tensor([1.0, 0.5], dtype=F64)) == pytest.approx(shares)
    assert manager.shares(0) == {'equilibrium': 0.0, 'velocity': 0.0}, 'zero total'
    assert CostManager([]).shares(0) == {}
    untracked = CostManager(terms, track=False)
    torch.testing.assert_close(untracked(rollout(k=2, h=2, q=q, qd=qd)), c)
    assert untracked.shares(1) == {}


def test_joint_limits_come_from_the_robot_description():
    cfg = PlannerConfig()
    cfg.joint_limits.margin = 0.0
    for name in ('fixed', 'iiwa'):
        robot = load_robot(name)
        (term,) = build_costs(['joint_limits'], cfg, ctx(robot=name))
        q = torch.tensor(robot.q_max, dtype=F64).expand(1, 2, N).clone()
        q[0, 1, 0] += 0.3          # 0.3 rad past the first joint's upper limit
        c = term(rollout(h=2, q=q))
        np.testing.assert_allclose(c.numpy(), [[0.0, cfg.joint_limits.weight * 0.3]],
                                   rtol=1e-9, atol=1e-9)
        qd = torch.tensor(robot.qd_max, dtype=F64).expand(1, 1, N).clone()
        qd[0, 0, 3] += 0.5
        mid = torch.tensor((robot.q_min + robot.q_max) / 2, dtype=F64).expand(1, 1, N)
        c = term(rollout(q=mid, qd=qd))
        assert float(c) == pytest.approx(cfg.joint_limits.weight * 0.5, rel=1e-9)


def test_equilibrium_defaults_to_the_robot_posture_and_checks_lengths():
    robot = load_robot('iiwa')
    term = EquilibriumCost(EquilibriumCostConfig(weight=1.0), ctx(robot='iiwa'))
    np.testing.assert_allclose(term.posture.numpy(), robot.ready_q)
    q = torch.tensor(robot.ready_q, dtype=F64).expand(1, 1, N)
    assert float(term(rollout(q=q))) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match='posture needs'):
        EquilibriumCost(EquilibriumCostConfig(posture=[0.0] * (N - 1)), ctx())


def test_cost_context_needs_a_robot_description():
    dt = torch.zeros(2, dtype=F64)
    with pytest.raises(TypeError, match='RobotDescription'):
        CostContext('fixed', F64, torch.device('cpu'), dt)
    with pytest.raises(ValueError, match='robot='):
        CostContext(dtype=F64, dt=dt)
    with pytest.raises(ValueError, match='dt'):
        CostContext(load_robot('fixed'))
    with pytest.raises(ValueError, match='contradicts'):
        CostContext(load_robot('fixed'), dt=dt, mobile=True)
    c = CostContext(load_robot('mobile'), F64, torch.device('cpu'), dt)
    assert c.mobile and c.arm_mount == tuple(load_robot('mobile').arm_mount)
    with pytest.raises(ValueError, match='robot='):
        CostContext(mobile=True, dtype=F64, dt=dt)


def test_joint_limits_one_pass_over_the_state_buffer_matches_the_separate_tensors():
    # The same term on a rollout with the integrator's [q; qd] buffer (x_jm) and without it,
    # against the hand formula w * ||relu(lo - q) + relu(q - hi) + relu(|qd| - qd_hi)||.
    from hmppi_ros.core.dynamics import Integrator
    cfg = PlannerConfig()
    (term,) = build_costs(['joint_limits'], cfg, ctx())
    rng = np.random.default_rng(8)
    acts = torch.tensor(rng.normal(0.0, 40.0, size=(5, 4, N)))
    acts[:2] *= 0.01                   # two samples stay inside every limit
    r = Integrator([0.1] * 4, dtype=F64).rollout(torch.tensor(FIXED.ready_q, dtype=F64),
                                                 torch.zeros(N, dtype=F64), acts)
    assert r.x_jm is not None
    plain = rollout(k=5, h=4, q=r.q.contiguous(), qd=r.qd.contiguous())
    q, qd = plain.q.numpy(), plain.qd.numpy()
    lo, hi, vmax = (t.numpy() for t in (term.q_lo, term.q_hi, term.qd_hi))
    v = (np.maximum(lo - q, 0) + np.maximum(q - hi, 0) + np.maximum(np.abs(qd) - vmax, 0))
    expected = cfg.joint_limits.weight * np.sqrt((v * v).sum(-1))
    assert expected.max() > 0 and (expected == 0).any(), 'some samples inside, some outside'
    np.testing.assert_allclose(term(r).numpy(), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(term(plain).numpy(), expected, rtol=1e-12, atol=1e-12)
