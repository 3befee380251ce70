"""The trackability term (issue 11 item 4, costs/trackability.py) against hand computations."""

import numpy as np
import pytest
import torch

from hmppi_ros.core.config import (ConfigError, from_params, IMPEDANCE, PlannerConfig,
                                   TrackabilityCostConfig)
from hmppi_ros.core.costs import build_costs, CostContext, Rollout, TrackabilityCost
from hmppi_ros.core.costs.trackability import window_steps
from hmppi_ros.core.description import load_robot
from hmppi_ros.core.dynamics import Integrator

F64 = torch.float64


def ctx(dt=(0.1, 0.1, 0.1)):
    return CostContext(load_robot('fixed'), dtype=F64, device=torch.device('cpu'),
                       dt=torch.tensor(dt, dtype=F64))


def rollout(qdd, qd=None):
    qdd = torch.as_tensor(np.asarray(qdd, dtype=float), dtype=F64)
    qd = torch.zeros_like(qdd) if qd is None else torch.as_tensor(np.asarray(qd, float),
                                                                 dtype=F64)
    return Rollout(q=torch.zeros_like(qdd), qd=qd, qdd=qdd,
                   dt=torch.full((qdd.shape[1],), 0.1, dtype=F64))


def cfg(**kw):
    base = {'enabled': True, 'weight': 10.0, 'impedance': '', 'max_acceleration': 4.0,
            'acceleration_headroom': 0.5}
    base.update(kw)
    return TrackabilityCostConfig(**base)


def test_acceleration_excess_by_hand():
    # a_c = 4 rad/s^2, rho_a = 0.5: the reference may use 2 rad/s^2 of it.
    term = TrackabilityCost(cfg(), ctx())
    qdd = np.zeros((2, 3, 7))
    qdd[0, 0, 0] = 3.0      # 1 over: (1/4)^2 * 10 = 0.625
    qdd[0, 0, 1] = -2.5     # 0.5 over, either sign: (0.5/4)^2 * 10 = 0.15625
    qdd[0, 1, :] = 1.9      # within the bound on every joint: 0
    qdd[0, 2, 6] = 4.0      # 2 over: (2/4)^2 * 10 = 2.5
    qdd[1] = -2.0           # exactly at the bound: 0
    c = term(rollout(qdd))
    assert c.shape == (2, 3)
    expected = np.array([[0.78125, 0.0, 2.5], [0.0, 0.0, 0.0]])
    assert np.allclose(c.numpy(), expected, rtol=0.0, atol=1e-12)


def test_zero_within_the_bound_and_more_beyond_it():
    term = TrackabilityCost(cfg(), ctx())
    # Samples with one joint at 0, 1, 2 (the bound), 2.5, 3 and -3.5 rad/s^2.
    values = [0.0, 1.0, 2.0, 2.5, 3.0, -3.5]
    qdd = np.zeros((len(values), 3, 7))
    qdd[:, 1, 3] = values
    c = term(rollout(qdd)).sum(1).numpy()
    assert np.all(c[:3] == 0.0)
    assert c[2] < c[3] < c[4] < c[5]
    # Hand values: 0.5, 1 and 1.5 over: (x / 4)^2 * 10.
    assert np.allclose(c[3:], [0.15625, 0.625, 1.40625], rtol=0.0, atol=1e-12)


def test_the_preset_gives_the_controller_bound():
    # compliant: max_acceleration 3 rad/s^2 (docs/impedance.md); rho_a = 1 allows all of it.
    term = TrackabilityCost(cfg(impedance='compliant', acceleration_headroom=1.0,
                                weight=100.0, max_acceleration=99.0), ctx())
    assert term.a_c == 3.0
    qdd = np.zeros((2, 3, 7))
    qdd[0, 0, 2] = 3.0      # at the bound
    qdd[1, 0, 2] = -3.3     # 0.3 over: (0.3 / 3)^2 * 100 = 1
    c = term(rollout(qdd))
    assert float(c[0].sum()) == 0.0
    assert float(c[1, 0]) == pytest.approx(1.0, rel=1e-12)
    # medium: 10 rad/s^2; at rho_a 0.8 the planner's own 5 rad/s^2 bound never costs.
    medium = TrackabilityCost(cfg(impedance='medium', acceleration_headroom=0.8), ctx())
    assert medium.a_c == 10.0
    assert float(medium(rollout(np.full((1, 3, 7), 5.0))).abs().sum()) == 0.0


def test_preset_choices_are_the_controller_presets():
    choices = TrackabilityCostConfig.__dataclass_fields__['impedance'].metadata['choices']
    assert tuple(choices) == ('',) + tuple(IMPEDANCE)


def test_velocity_part_by_hand():
    # rho_v = 0.5 of qd_max: joint 1 (2.175 rad/s) may use 1.0875, joint 5 (2.61) 1.305.
    term = TrackabilityCost(cfg(velocity_weight=2.0, velocity_headroom=0.5), ctx())
    qd = np.zeros((1, 3, 7))
    qd[0, 0, 0] = 2.175     # 1.0875 over, half of qd_max: 0.5^2 * 10 * 2 = 5
    qd[0, 1, 4] = -2.61     # 1.305 over, half of qd_max: 5
    qd[0, 2, 4] = 1.0       # within: 0
    c = term(rollout(np.zeros((1, 3, 7)), qd))
    assert np.allclose(c.numpy(), [[5.0, 5.0, 0.0]], rtol=0.0, atol=1e-12)
    # Off by default: the same velocities cost nothing.
    off = TrackabilityCost(cfg(), ctx())
    assert float(off(rollout(np.zeros((1, 3, 7)), qd)).abs().sum()) == 0.0


def test_window_scores_only_the_first_steps():
    # STORM's grid at H = 20: ten steps of 0.02 s first; a 0.1 s window starts five of them.
    dt = [0.02] * 10 + list(np.linspace(0.02, 0.1, 10))
    assert window_steps(dt, 0.1) == 5
    assert window_steps(dt, 0.0) == 20
    assert window_steps(dt, 1e-4) == 1
    assert window_steps(dt, 100.0) == 20
    term = TrackabilityCost(cfg(window=0.1), ctx(dt))
    qdd = np.full((3, 20, 7), 3.0)     # 1 over on every joint: 7 * (1/4)^2 * 10 = 4.375
    c = term(rollout(qdd))
    assert c.shape == (3, 20)
    assert np.allclose(c[:, :5].numpy(), 4.375, rtol=0.0, atol=1e-12)
    assert np.all(c[:, 5:].numpy() == 0.0)


def test_joint_major_and_sample_major_rollouts_agree():
    dt = np.array([0.02] * 10 + list(np.linspace(0.02, 0.1, 10)))
    term = TrackabilityCost(cfg(velocity_weight=1.0, velocity_headroom=0.3), ctx(dt))
    gen = torch.Generator().manual_seed(3)
    acts = 4.0 * torch.randn(50, 20, 7, generator=gen, dtype=F64)
    integ = Integrator(dt, dtype=F64)
    q0 = torch.zeros(7, dtype=F64)
    qd0 = torch.full((7,), 0.5, dtype=F64)
    jm = integ.rollout(q0, qd0, acts)
    sm = integ.rollout_sample_major(q0, qd0, acts.contiguous())
    a, b = term(jm), term(sm)
    assert a.shape == b.shape == (50, 20)
    assert torch.allclose(a, b, rtol=1e-10, atol=1e-10)
    assert float(a.min()) >= 0.0 and float(a.max()) > 0.0


def test_config_errors_name_the_key():
    with pytest.raises(ConfigError, match='trackability.impedance'):
        from_params(PlannerConfig, {'trackability': {'impedance': 'floppy'}})
    with pytest.raises(ConfigError, match='trackability.acceleration_headroom'):
        from_params(PlannerConfig, {'trackability': {'acceleration_headroom': 0.0}})
    with pytest.raises(ConfigError, match='trackability.window'):
        from_params(PlannerConfig, {'trackability': {'window': -0.1}})
    c = ctx()
    with pytest.raises(ValueError, match='impedance'):
        TrackabilityCost(cfg(impedance='floppy'), c)
    with pytest.raises(ValueError, match='max_acceleration'):
        TrackabilityCost(cfg(max_acceleration=0.0), c)
    with pytest.raises(ValueError, match='acceleration_headroom'):
        TrackabilityCost(cfg(acceleration_headroom=1.5), c)
    with pytest.raises(ValueError, match='velocity_headroom'):
        TrackabilityCost(cfg(velocity_weight=1.0, velocity_headroom=0.0), c)
    with pytest.raises(ValueError, match='velocity_weight'):
        TrackabilityCost(cfg(velocity_weight=-1.0), c)
    with pytest.raises(ValueError, match='window'):
        TrackabilityCost(cfg(window=-1.0), c)
    with pytest.raises(ValueError, match='change_window'):
        TrackabilityCost(cfg(change_window=-1.0), c)
    with pytest.raises(ValueError, match='change_weight'):
        TrackabilityCost(cfg(change_weight=-1.0), c)
    with pytest.raises(ConfigError, match='trackability.change_window'):
        from_params(PlannerConfig, {'trackability': {'change_window': -0.1}})


def test_listed_in_the_planner_costs_it_is_built_only_when_enabled():
    p = from_params(PlannerConfig, {'costs': ['pose', 'trackability']})
    names = [t.name for t in build_costs(p.costs, p, ctx())]
    assert names == ['pose']                      # off by default
    p = from_params(PlannerConfig, {'costs': ['pose', 'trackability'],
                                    'trackability': {'enabled': True,
                                                     'impedance': 'compliant'}})
    terms = build_costs(p.costs, p, ctx())
    assert [t.name for t in terms] == ['pose', 'trackability']
    assert terms[1].a_lim == pytest.approx(0.8 * 3.0)


def test_change_against_the_incoming_plan_by_hand():
    # w_c = 0.5 s^4/rad^2; rho_a = 1 keeps the headroom part at zero. A 0.15 s change window on
    # 0.1 s steps starts two steps (0 and 0.1 s).
    term = TrackabilityCost(cfg(acceleration_headroom=1.0, change_weight=0.5,
                                change_window=0.15), ctx())
    assert term.change_steps == 2
    qdd = np.zeros((3, 3, 7))
    qdd[:, :, 0] = 0.5                  # every sample shares the mean's 0.5 on joint 1
    qdd[1, 0, 2] = 1.0                  # 1 off the mean at step 0: 1^2 * 0.5 = 0.5
    qdd[1, 2, 2] = 2.0                  # past the window: 0
    qdd[2, 1, 5] = -2.0                 # 2 off at step 1: 2^2 * 0.5 = 2
    qdd[2, 1, 6] = 1.0                  # and 1 off on another joint: + 0.5
    c = term(rollout(qdd))
    expected = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 2.5, 0.0]])
    assert np.allclose(c.numpy(), expected, rtol=0.0, atol=1e-12)
    # A sample further from the mean costs more.
    qdd2 = np.zeros((4, 3, 7))
    qdd2[1:, 0, 3] = [0.5, 1.0, -1.5]
    c2 = term(rollout(qdd2))[:, 0].numpy()
    assert c2[0] == 0.0 and c2[1] < c2[2] < c2[3]


def test_change_adds_to_the_headroom_part():
    # Sample 1 is 1 rad/s^2 over 2 (rho_a 0.5 of 4) and 3 off the mean (0) at step 0:
    # 10 * (1/4)^2 + 0.125 * 3^2 = 0.625 + 1.125.
    term = TrackabilityCost(cfg(change_weight=0.125, change_window=0.0, window=0.05), ctx())
    qdd = np.zeros((2, 3, 7))
    qdd[1, 0, 4] = 3.0
    qdd[1, 2, 4] = 3.0                  # outside the headroom window: only the change, 1.125
    c = term(rollout(qdd))
    assert np.allclose(c.numpy(), [[0.0, 0.0, 0.0], [1.75, 0.0, 1.125]], rtol=0.0,
                       atol=1e-12)


def test_the_planner_evaluates_its_incoming_mean_as_sample_0():
    # The change part reads sample 0 as the previous plan: StormPlanner puts its mean there.
    from hmppi_ros.core.storm import StormPlanner
    from hmppi_ros.core.types import RobotState
    p = from_params(PlannerConfig, {'num_samples': 32, 'num_zero_samples': 2,
                                    'costs': ['pose', 'trackability'],
                                    'trackability': {'enabled': True, 'change_weight': 3.0}})
    planner = StormPlanner(p)
    robot = load_robot('fixed')
    for i in range(3):
        planner.set_state(RobotState(time=0.1 * i, q=robot.ready_q, qd=np.zeros(7)))
        plan = planner.optimize()
        assert np.isfinite(plan.info['cost'])
    mean = planner.mean.clone()
    planner._shift(0.0)
    actions = planner._sample()
    assert torch.equal(actions[:, 0], planner.clamp_(mean.clone()))
    assert 'trackability' in plan.info['cost_terms']


def test_weight_zero_leaves_only_the_change():
    term = TrackabilityCost(cfg(weight=0.0, change_weight=0.5, change_window=0.0,
                                velocity_weight=1.0, velocity_headroom=0.1), ctx())
    qdd = np.zeros((2, 3, 7))
    qdd[1, 1, 0] = 4.0                  # far over 2 rad/s^2, 4 off the mean: 4^2 * 0.5 = 8
    qd = np.full((2, 3, 7), 2.0)        # far over 0.1 qd_max: the velocity part is off too
    c = term(rollout(qdd, qd))
    assert np.allclose(c.numpy(), [[0.0, 0.0, 0.0], [0.0, 8.0, 0.0]], rtol=0.0, atol=1e-12)
    none = TrackabilityCost(cfg(weight=0.0), ctx())
    assert float(none(rollout(qdd, qd)).abs().sum()) == 0.0


def test_change_part_does_not_scale_with_the_preset():
    # The same change costs the same under every preset: w_c is in s^4/rad^2.
    qdd = np.zeros((2, 3, 7))
    qdd[1, 0, 0] = 2.0                  # 2 off the mean: 2^2 * 3 = 12
    for preset in ('stiff', 'medium', 'compliant'):
        term = TrackabilityCost(cfg(impedance=preset, weight=0.0, change_weight=3.0), ctx())
        assert float(term(rollout(qdd))[1, 0]) == pytest.approx(12.0, rel=1e-12)
