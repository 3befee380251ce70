"""The shared MPPI core: softmax / ESS, the blend, time shifts, bounds and the non-finite guard.

Expected values are computed by hand in the comments, not with the core's own formulas.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from hmppi_ros.core.config import ControllerConfig, PlannerConfig
from hmppi_ros.core.costs import COST_TERMS, CostTerm, register_cost
from hmppi_ros.core.description import load_robot
from hmppi_ros.core.energy import EnergyController
from hmppi_ros.core.mppi import bound_runs, MPPI, tensor_options, TimeShift
from hmppi_ros.core.storm import StormPlanner
from hmppi_ros.core.types import RobotState

F64 = torch.float64
FIXED = load_robot('fixed')
N = FIXED.n_joints
READY = np.asarray(FIXED.ready_q)


def core(k=3, h=2, beta=1.0, alpha=1.0, discount=None, bounds=None, shift='hold', dt=None,
         layout='joint'):
    """A bare core (no cost terms) on the fixed robot, float64."""
    cfg = SimpleNamespace(num_samples=k, temperature=beta, step_size_mean=alpha, costs=[],
                          arm_mount=list(FIXED.arm_mount), dtype='float64', device='cpu')
    m = MPPI(cfg, FIXED, dt if dt is not None else [0.1] * h,
             bounds if bounds is not None else [1.0] * N, discount=discount, shift=shift,
             layout=layout)
    m.reset_warm_start()
    return m


def per_step(totals, h=2):
    """(K, H) costs whose rows sum to ``totals`` (split evenly over the steps)."""
    t = torch.as_tensor(totals, dtype=F64)
    return (t[:, None] / h).expand(-1, h).clone()


# ------------------------------------------------------------------------------------------
# Softmax, effective sample size, blend.

def test_softmax_and_ess_by_hand():
    m = core(beta=1.0, alpha=1.0)
    # S = [0, ln 2, ln 4] -> w ~ [1, 1/2, 1/4] = [4/7, 2/7, 1/7]; ESS = 1 / sum w^2 = 49/21.
    costs = per_step([0.0, math.log(2.0), math.log(4.0)])
    a = torch.zeros(N, 3, 2, dtype=F64)
    a[0, :, 0] = torch.tensor([7.0, 14.0, 21.0])
    up = m.update(a, costs)
    np.testing.assert_allclose(up.weights.numpy(), [4 / 7, 2 / 7, 1 / 7], rtol=1e-12)
    assert up.ess == pytest.approx(49 / 21, rel=1e-12)
    assert up.min_cost == pytest.approx(0.0, abs=1e-15)
    assert not up.reset and up.nonfinite_samples == 0
    # alpha = 1: the mean is the weighted action, 7*4/7 + 14*2/7 + 21/7 = 4 + 4 + 3 = 11.
    assert float(m.mean[0, 0]) == pytest.approx(11.0, rel=1e-12)
    assert float(m.mean[1:].abs().max()) == 0.0


def test_temperature_and_step_size_and_discount():
    # beta = 2 halves the exponents: S = [0, 2 ln 2] -> w ~ [1, 1/2] = [2/3, 1/3].
    m = core(k=2, beta=2.0, alpha=0.25)
    m.mean[0, 1] = 4.0
    a = torch.zeros(N, 2, 2, dtype=F64)
    a[0, :, 1] = torch.tensor([1.0, 4.0])
    up = m.update(a, per_step([0.0, 2 * math.log(2.0)]))
    np.testing.assert_allclose(up.weights.numpy(), [2 / 3, 1 / 3], rtol=1e-12)
    # mu <- 0.75 * 4 + 0.25 * (2/3 * 1 + 1/3 * 4) = 3 + 0.5 = 3.5
    assert float(m.mean[0, 1]) == pytest.approx(3.5, rel=1e-12)
    # gamma = 0.5: S_k = c_k0 + 0.5 c_k1. Costs [[0, 2], [1, 0]] -> S = [1, 1]: equal weights.
    m = core(k=2, discount=0.5)
    costs = torch.tensor([[0.0, 2.0], [1.0, 0.0]], dtype=F64)
    up = m.update(torch.zeros(N, 2, 2, dtype=F64), costs)
    np.testing.assert_allclose(up.total.numpy(), [1.0, 1.0])
    np.testing.assert_allclose(up.weights.numpy(), [0.5, 0.5])
    assert up.ess == pytest.approx(2.0)


def test_sample_major_layout_updates_like_the_joint_major_one():
    # Same samples in both layouts: same weights and the same blended mean, transposed.
    j = core(beta=1.0, alpha=0.5)
    s = core(beta=1.0, alpha=0.5, layout='sample')
    assert j.mean.shape == (N, 2) and s.mean.shape == (2, N) and s.actions.shape == (3, 2, N)
    a = torch.arange(N * 3 * 2, dtype=F64).reshape(N, 3, 2)
    costs = per_step([0.0, math.log(2.0), math.log(4.0)])
    uj, us = j.update(a, costs), s.update(a.permute(1, 2, 0).contiguous(), costs)
    torch.testing.assert_close(uj.weights, us.weights)
    torch.testing.assert_close(s.mean, j.mean.T)
    # By hand for joint 0, step 0: 0.5 * (4/7 * 0 + 2/7 * 2 + 1/7 * 4) = 0.5 * 8/7.
    assert float(s.mean[0, 0]) == pytest.approx(4 / 7, rel=1e-12)
    with pytest.raises(ValueError, match='layout'):
        core(layout='diagonal')


# ------------------------------------------------------------------------------------------
# Bounds.

def test_bound_runs_and_clamp():
    assert bound_runs([5, 5, 5, 0.5, 0.5, 1.57]) == [(0, 3, 5.0), (3, 5, 0.5), (5, 6, 1.57)]
    m = core(k=2, h=1, bounds=[2.0] * (N - 1) + [0.5])
    a = torch.full((N, 2, 1), 3.0, dtype=F64)
    a[:, 1] = -3.0
    m.clamp_(a)
    assert a[:N - 1, 0].eq(2.0).all() and a[:N - 1, 1].eq(-2.0).all()
    assert float(a[N - 1, 0]) == 0.5 and float(a[N - 1, 1]) == -0.5
    s = core(k=2, h=1, bounds=[2.0] * (N - 1) + [0.5], layout='sample')
    b = torch.full((2, 1, N), 3.0, dtype=F64)
    s.clamp_(b)
    assert b[..., :N - 1].eq(2.0).all() and b[..., N - 1].eq(0.5).all()
    u = core(k=2, h=1, bounds=[2.0] * N, layout='sample')
    assert u.clamp_(torch.full((2, 1, N), -3.0, dtype=F64)).eq(-2.0).all()
    with pytest.raises(ValueError, match='action bounds'):
        core(bounds=[1.0] * (N + 1))


# ------------------------------------------------------------------------------------------
# Time shift.

def test_hold_shift_on_a_hand_made_nonuniform_grid():
    # knots 0, .1, .2, .4, .8; midpoints .05, .15, .3, .6; + 0.12 s -> .17, .27, .42, .72,
    # which fall in steps 1, 2, 3, 3 (the last action repeats past the horizon).
    ts = TimeShift([0.1, 0.1, 0.2, 0.4], 'hold', dtype=F64)
    x = torch.tensor([[0.0, 10.0, 20.0, 30.0]], dtype=F64)
    op = ts.operator(0.12)
    np.testing.assert_array_equal(ts.apply(op, x).numpy(), [[10.0, 20.0, 30.0, 30.0]])
    # 0.01 s moves no midpoint past a knot: nothing changes (and no copy is made).
    assert ts.operator(0.01) is None and ts.operator(0.0) is None
    assert ts.apply(None, x) is x


def test_interpolating_shift_on_a_uniform_grid():
    ts = TimeShift([0.1] * 4, 'interpolate', dtype=F64)
    x = torch.tensor([[0.0, 10.0, 20.0, 30.0], [1.0, 1.0, 1.0, 5.0]], dtype=F64)
    # Half a step: each step averages itself and the next; the last one holds.
    np.testing.assert_allclose(ts.apply(ts.operator(0.05), x).numpy(),
                               [[5.0, 15.0, 25.0, 30.0], [1.0, 1.0, 3.0, 5.0]], atol=1e-12)
    # 1.25 steps: x at 1.25, 2.25, 3, 3.
    np.testing.assert_allclose(ts.apply(ts.operator(0.125), x)[0].numpy(),
                               [12.5, 22.5, 30.0, 30.0], atol=1e-12)
    # The same shift on (H, A) sequences (the sample-major layout), and the hold shift too.
    tt = TimeShift([0.1] * 4, 'interpolate', dtype=F64, steps_first=True)
    y = tt.apply(tt.operator(0.05), x.T.contiguous())
    np.testing.assert_allclose(y.T.numpy(), [[5.0, 15.0, 25.0, 30.0], [1.0, 1.0, 3.0, 5.0]],
                               atol=1e-12)
    th = TimeShift([0.1, 0.1, 0.2, 0.4], 'hold', dtype=F64, steps_first=True)
    np.testing.assert_array_equal(th.apply(th.operator(0.12), x[:1].T.contiguous())[:, 0],
                                  [10.0, 20.0, 30.0, 30.0])
    with pytest.raises(ValueError, match='uniform'):
        TimeShift([0.1, 0.2], 'interpolate')
    with pytest.raises(ValueError, match='mode'):
        TimeShift([0.1], 'roll')


def test_tensor_options_resolved_once():
    o = tensor_options(SimpleNamespace(dtype='float64', device='auto'))
    assert o['dtype'] is torch.float64 and o['device'].type in ('cpu', 'cuda')
    with pytest.raises(ValueError, match='dtype'):
        tensor_options(SimpleNamespace(dtype='float16', device='cpu'))


# ------------------------------------------------------------------------------------------
# The non-finite guard.

def test_one_nan_cost_gets_zero_weight_and_is_counted():
    m = core(beta=1.0, alpha=1.0)
    a = torch.zeros(N, 3, 2, dtype=F64)
    a[0, :, 0] = torch.tensor([1.0, 100.0, 3.0])
    # Sample 1 is NaN; the other two have S = 0 and ln 3 -> w = [3/4, 0, 1/4].
    up = m.update(a, per_step([0.0, float('nan'), math.log(3.0)]))
    np.testing.assert_allclose(up.weights.numpy(), [0.75, 0.0, 0.25], rtol=1e-12)
    assert up.nonfinite_samples == 1 and not up.reset and m.nonfinite_resets == 0
    assert float(m.mean[0, 0]) == pytest.approx(0.75 + 0.75, rel=1e-12)
    assert torch.isfinite(m.mean).all()
    assert m.guard_info(up) == {'nonfinite_resets': 0, 'nonfinite_samples': 1}


def test_infinite_costs_get_zero_weight():
    m = core(beta=1.0, alpha=1.0)
    a = torch.zeros(N, 3, 2, dtype=F64)
    a[0, :, 0] = torch.tensor([2.0, -50.0, 50.0])
    up = m.update(a, per_step([0.0, -math.inf, math.inf]))
    np.testing.assert_allclose(up.weights.numpy(), [1.0, 0.0, 0.0])
    assert up.nonfinite_samples == 2 and float(m.mean[0, 0]) == pytest.approx(2.0)


def test_all_nan_resets_the_warm_start_and_counts():
    m = core(beta=1.0, alpha=0.5)
    m.mean.fill_(0.3)
    a = torch.ones(N, 3, 2, dtype=F64)
    up = m.update(a, per_step([float('nan')] * 3))
    assert up.reset and up.nonfinite_samples == 3 and up.ess == 0.0
    assert m.nonfinite_resets == 1
    assert float(m.mean.abs().max()) == 0.0, 'the warm start is reset'
    up = m.update(a, per_step([float('nan'), math.inf, -math.inf]))
    assert up.reset and m.nonfinite_resets == 2
    # A finite step afterwards updates normally and the count stays.
    up = m.update(a, per_step([0.0, 0.0, 0.0]))
    assert not up.reset and m.guard_info(up) == {'nonfinite_resets': 2,
                                                 'nonfinite_samples': 0}
    assert float(m.mean[0, 0]) == pytest.approx(0.5)


def test_tiny_temperature_does_not_overflow_into_nan():
    # -S / beta overflows float64 for S = 1e300, beta = 1e-300; the guard's path shifts first.
    m = core(k=2, beta=1e-300, alpha=1.0)
    a = torch.zeros(N, 2, 2, dtype=F64)
    a[0, :, 0] = torch.tensor([1.0, 2.0])
    up = m.update(a, per_step([1e300, 2e300]))
    np.testing.assert_allclose(up.weights.numpy(), [1.0, 0.0])
    assert not up.reset and float(m.mean[0, 0]) == 1.0


# A cost term that makes chosen samples non-finite, to drive the guard through the public API.
@register_cost('_test_nonfinite')
class NonFiniteCost(CostTerm):
    """Zero cost, except ``value`` on the samples listed in ``cfg.samples``."""

    def __call__(self, rollout):
        c = rollout.q.new_zeros(rollout.shape)
        c[list(self.cfg.samples)] = self.cfg.value
        return c


def with_bad_term(cfg, samples, value=float('nan')):
    cfg.costs = list(cfg.costs) + ['_test_nonfinite']
    cfg._test_nonfinite = SimpleNamespace(enabled=True, weight=1.0, samples=samples,
                                          value=value)
    return cfg


def test_planner_survives_nan_samples_and_resets_when_all_are_nan():
    cfg = with_bad_term(PlannerConfig(num_samples=64), samples=[0, 5, 40])
    p = StormPlanner(cfg)
    p.set_state(RobotState(READY.copy(), np.zeros(N), time=0.0))
    plan = p.optimize()
    assert plan.info['nonfinite_samples'] == 3 and plan.info['nonfinite_resets'] == 0
    assert np.isfinite(plan.reference.q).all() and torch.isfinite(p.mean).all()
    assert plan.info['best_index'] not in (0, 5, 40)
    cfg._test_nonfinite.samples = list(range(64))
    p.mean.fill_(0.5)
    p.set_state(RobotState(READY.copy(), np.zeros(N), time=0.1))
    plan = p.optimize()
    assert plan.info['nonfinite_resets'] == 1 and plan.info['nonfinite_samples'] == 64
    assert float(p.mean.abs().max()) == 0.0 and float(p.best.abs().max()) == 0.0
    assert np.isfinite(plan.reference.q).all() and np.isfinite(plan.command.qdd).all()


def test_controller_survives_nan_samples_and_resets_when_all_are_nan():
    cfg = with_bad_term(ControllerConfig(num_samples=50), samples=[3, 4])
    c = EnergyController(cfg)
    cmd = c.step(RobotState(READY.copy(), np.zeros(N), time=0.0))
    assert cmd.info['nonfinite_samples'] == 2 and cmd.info['nonfinite_resets'] == 0
    assert np.isfinite(cmd.qdd).all()
    cfg._test_nonfinite.samples = list(range(50))
    with torch.inference_mode():
        c.mean.fill_(1.0)
    cmd = c.step(RobotState(READY.copy(), np.zeros(N), time=0.005))
    assert cmd.info['nonfinite_resets'] == 1
    np.testing.assert_array_equal(cmd.qdd, np.zeros(N))    # the reset mean: no acceleration
    assert np.isfinite(cmd.q_des).all() and np.isfinite(cmd.qd_des).all()
    with pytest.raises(ValueError, match='not finite'):
        c.step(RobotState(np.full(N, np.nan), np.zeros(N), time=0.01))


# ------------------------------------------------------------------------------------------
# Registry.

def test_duplicate_registration_raises():
    with pytest.raises(ValueError, match='already registered'):
        @register_cost('pose')
        class AnotherPose(CostTerm):
            pass
    assert COST_TERMS['pose'].__name__ == 'PoseCost'
    with pytest.raises(ValueError, match='already registered'):
        register_cost('_test_nonfinite')(type('Other', (CostTerm,), {}))
