"""Motion-quality cost terms (issue 17, costs/motion.py) against hand computations."""

import math

import numpy as np
import pytest
import torch

from hmppi_ros.core.config import (BaseSmoothnessCostConfig, PlannerConfig,
                                   StraightLineCostConfig, TerminalPoseCostConfig)
from hmppi_ros.core.costs import (BaseSmoothnessCost, build_costs, CostContext, PoseCost,
                                  Rollout, StraightLineCost, TerminalPoseCost)
from hmppi_ros.core.description import load_robot
from hmppi_ros.core.robot import Frames

F64 = torch.float64


def ctx(mobile=False, dt=(0.1, 0.1, 0.1)):
    return CostContext(load_robot('mobile' if mobile else 'fixed'), dtype=F64,
                       device=torch.device('cpu'), dt=torch.tensor(dt, dtype=F64))


def frames(positions, rotations=None):
    p = torch.tensor(np.asarray(positions, dtype=float), dtype=F64).T
    n = p.shape[1]
    r = torch.tensor(np.stack([np.eye(3)] * n) if rotations is None else np.asarray(rotations),
                     dtype=F64)
    return Frames(p.contiguous(), r[:, :, 0].T.contiguous(), r[:, :, 1].T.contiguous(),
                  r[:, :, 2].T.contiguous())


def rollout(k, h, ee=None, base_vel=None, n=7):
    z = torch.zeros(k, h, n, dtype=F64)
    return Rollout(q=z, qd=z, qdd=z, dt=torch.full((h,), 0.1, dtype=F64), ee=ee,
                   base_vel=base_vel,
                   base=None if base_vel is None else torch.zeros(k, h, 3, dtype=F64))


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_terminal_pose_is_the_pose_cost_on_the_last_step_only():
    cfg = TerminalPoseCostConfig(enabled=True, weight=2.0)
    term = TerminalPoseCost(cfg, ctx())
    pose = PoseCost(cfg, ctx())
    goal = torch.tensor([0.5, 0.0, 0.5], dtype=F64)
    for t in (term, pose):
        t.set_goal(goal, torch.eye(3, dtype=F64))
    # Two samples x three steps, sample-major columns (k * H + h).
    pos = [[0.4, 0.0, 0.5], [0.45, 0.0, 0.5], [0.5, 0.03, 0.5],
           [0.2, 0.0, 0.5], [0.3, 0.0, 0.5], [0.5, 0.0, 0.54]]
    rot = [np.eye(3)] * 2 + [rot_z(0.2)] + [np.eye(3)] * 3
    ro = rollout(2, 3, ee=frames(pos, rot))
    c = term(ro)
    assert c.shape == (2, 3)
    assert torch.all(c[:, :2] == 0.0)
    # Hand: sample 0 ends 3 cm off and turned 0.2 rad (rows 2 sin(0.1) twice), sample 1 4 cm.
    expected0 = 2.0 * (15.0 * 4.0 * math.sin(0.1) + 100.0 * 0.03)
    assert float(c[0, 2]) == pytest.approx(expected0, rel=1e-12)
    assert float(c[1, 2]) == pytest.approx(2.0 * 100.0 * 0.04, rel=1e-12)
    assert torch.allclose(c[:, 2], pose(ro)[:, 2])


def test_straight_line_distance_to_the_segment_by_hand():
    term = StraightLineCost(StraightLineCostConfig(enabled=True, weight=10.0), ctx())
    term.set_goal(torch.tensor([0.6, 0.0, 0.4], dtype=F64), torch.eye(3, dtype=F64))
    # First call anchors the line at sample 0, step 0: (0.2, 0, 0.4) -> goal, along +x.
    pos = [[0.2, 0.0, 0.4], [0.4, 0.03, 0.4], [0.5, 0.0, 0.44],     # on, 3 cm, 4 cm off
           [0.1, 0.0, 0.4], [0.7, 0.0, 0.4], [0.3, -0.03, 0.36]]    # 10 cm behind start,
    c = term(rollout(2, 3, ee=frames(pos)))                          # 10 cm past goal, 5 cm
    expected = 10.0 * np.array([[0.0, 0.03, 0.04], [0.1, 0.1, 0.05]])
    assert np.allclose(c.numpy(), expected, atol=1e-12)
    # The anchor stays until the next goal, even when the rollouts move on.
    c2 = term(rollout(1, 1, ee=frames([[0.4, 0.02, 0.4]])))
    assert float(c2[0, 0]) == pytest.approx(0.2)
    term.set_goal(torch.tensor([0.4, 0.02, 0.6], dtype=F64), torch.eye(3, dtype=F64))
    c3 = term(rollout(1, 2, ee=frames([[0.4, 0.02, 0.4], [0.43, 0.06, 0.5]])))
    assert np.allclose(c3.numpy(), [[0.0, 0.5]], atol=1e-12)     # 10 * 5 cm off the vertical


def test_straight_line_is_zero_when_starting_at_the_goal():
    term = StraightLineCost(StraightLineCostConfig(enabled=True), ctx())
    term.set_goal(torch.tensor([0.5, 0.0, 0.5], dtype=F64), torch.eye(3, dtype=F64))
    c = term(rollout(1, 2, ee=frames([[0.5, 0.0, 0.51], [0.6, 0.0, 0.5]])))
    assert torch.all(c == 0.0)


def test_base_smoothness_by_hand():
    dt = (0.1, 0.1, 0.2)
    cfg = BaseSmoothnessCostConfig(enabled=True, weight=2.0, axis_weights=[1.0, 1.0, 0.5],
                                   yaw_rate_weight=3.0)
    term = BaseSmoothnessCost(cfg, ctx(mobile=True, dt=dt))
    v = torch.tensor([[[0.1, 0.0, 0.2], [0.3, 0.0, 0.2], [0.3, 0.1, 0.0]]], dtype=F64)
    c = term(rollout(1, 3, base_vel=v)).numpy()[0]
    # h=0: yaw 3*0.04; h=1: dv (0.2, 0, 0)^2 / 0.1 + 3*0.04; h=2: dv (0, 0.1, -0.2*0.5)
    # -> (0.01 + 0.01) / 0.2 + 0.
    expected = 2.0 * np.array([0.12, 0.4 + 0.12, 0.02 / 0.2])
    assert np.allclose(c, expected, atol=1e-12)


def test_motion_terms_build_from_the_planner_config_and_are_off_by_default():
    names = ['terminal_pose', 'straight_line', 'base_smoothness']
    cfg = PlannerConfig(robot='mobile')
    assert build_costs(names, cfg, ctx(mobile=True)) == []
    for n in names:
        getattr(cfg, n).enabled = True
    assert [t.name for t in build_costs(names, cfg, ctx(mobile=True))] == names
    # base_smoothness is mobile only.
    fixed = PlannerConfig()
    for n in names:
        getattr(fixed, n).enabled = True
    assert [t.name for t in build_costs(names, fixed, ctx())] == names[:2]
