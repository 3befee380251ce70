"""Batched rollouts (eq. 4-6) against step-by-step loops, and STORM's time grid."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from hmppi_ros.core.config import PlannerConfig
from hmppi_ros.core.dynamics import integration_matrices, Integrator, time_grid


def grid(kind='nonuniform', horizon=20, dt=0.02, max_dt=0.2, base_ratio=0.5):
    return SimpleNamespace(time_grid=kind, horizon=horizon, dt=dt, max_dt=max_dt,
                           base_ratio=base_ratio)


def test_time_grid_storm_nonuniform():
    dt = time_grid(grid())
    assert dt.shape == (20,)
    np.testing.assert_allclose(dt[:11], 0.02)
    np.testing.assert_allclose(dt[10:], np.linspace(0.02, 0.2, 10))
    assert dt.sum() == pytest.approx(1.3)


def test_time_grid_uniform_and_edge_ratios():
    np.testing.assert_allclose(time_grid(grid('uniform', 5, 0.05)), [0.05] * 5)
    np.testing.assert_allclose(time_grid(grid(base_ratio=1.0, horizon=4)), [0.02] * 4)
    np.testing.assert_allclose(time_grid(grid(base_ratio=0.0, horizon=3)), [0.02, 0.11, 0.2])
    assert time_grid(PlannerConfig()).sum() == pytest.approx(0.8)
    with pytest.raises(ValueError):
        time_grid(grid('bogus'))


def test_integration_matrices_small_case():
    vel, pos, t = integration_matrices(torch.tensor([1.0, 2.0], dtype=torch.float64))
    # qd1 = a0, qd2 = a0 + 2 a1; q1 = qd1, q2 = q1 + 2 qd2 = 3 a0 + 4 a1.
    np.testing.assert_allclose(vel.numpy(), [[1, 0], [1, 2]])
    np.testing.assert_allclose(pos.numpy(), [[1, 0], [3, 4]])
    np.testing.assert_allclose(t.numpy(), [1, 3])


def loop_rollout(q0, qd0, qdd, dt, base0=None, twist=None):
    """Eq. 4-6 one step at a time (the reference for the batched form)."""
    k, h, n = qdd.shape
    q = np.zeros((k, h, n))
    qd = np.zeros((k, h, n))
    base = np.zeros((k, h, 3))
    for i in range(k):
        qi, qdi = q0.copy(), qd0.copy()
        bi = None if base0 is None else base0.copy()
        for s in range(h):
            qdi = qdi + dt[s] * qdd[i, s]          # eq. 4
            qi = qi + dt[s] * qdi                  # eq. 5, with the new velocity
            q[i, s], qd[i, s] = qi, qdi
            if bi is not None:                     # eq. 6
                c, sn = np.cos(bi[2]), np.sin(bi[2])
                rot = np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1]])
                bi = bi + dt[s] * rot @ twist[i, s]
                base[i, s] = bi
    return q, qd, base


def test_arm_rollout_matches_loop():
    rng = np.random.default_rng(1)
    dt = time_grid(PlannerConfig())
    qdd = rng.normal(size=(6, 20, 7))
    q0, qd0 = rng.normal(size=7), rng.normal(size=7)
    integ = Integrator(dt, dtype=torch.float64)
    r = integ.rollout(torch.tensor(q0), torch.tensor(qd0), torch.tensor(qdd))
    q, qd, _ = loop_rollout(q0, qd0, qdd, dt)
    assert r.q.shape == (6, 20, 7) and r.shape == (6, 20)
    np.testing.assert_allclose(r.q.numpy(), q, atol=1e-12)
    np.testing.assert_allclose(r.qd.numpy(), qd, atol=1e-12)
    np.testing.assert_allclose(r.qdd.numpy(), qdd)
    assert r.base is None and r.ee is None


def test_arm_rollout_constant_acceleration_by_hand():
    integ = Integrator([0.1, 0.1, 0.1], dtype=torch.float64)
    qdd = torch.zeros(1, 3, 7, dtype=torch.float64)
    qdd[..., 0] = 2.0
    r = integ.rollout(torch.zeros(7, dtype=torch.float64), torch.zeros(7, dtype=torch.float64),
                      qdd)
    # qd = 0.2, 0.4, 0.6; q = 0.02, 0.06, 0.12 (semi-implicit Euler).
    np.testing.assert_allclose(r.qd[0, :, 0].numpy(), [0.2, 0.4, 0.6])
    np.testing.assert_allclose(r.q[0, :, 0].numpy(), [0.02, 0.06, 0.12])


def test_base_rollout_matches_loop_and_rotates_twist():
    rng = np.random.default_rng(2)
    dt = time_grid(PlannerConfig())
    actions = rng.normal(size=(5, 20, 10))
    q0, qd0 = rng.normal(size=7), rng.normal(size=7)
    base0 = np.array([0.5, -0.2, 0.7])
    integ = Integrator(dt, mobile=True, dtype=torch.float64)
    r = integ.rollout(torch.tensor(q0), torch.tensor(qd0), torch.tensor(actions),
                      torch.tensor(base0))
    q, _, base = loop_rollout(q0, qd0, actions[..., :7], dt, base0, actions[..., 7:])
    np.testing.assert_allclose(r.q.numpy(), q, atol=1e-12)
    np.testing.assert_allclose(r.base.numpy(), base, atol=1e-12)
    np.testing.assert_allclose(r.base_vel.numpy(), actions[..., 7:])
    # Facing +y, a forward twist moves the base along +y.
    twist = torch.zeros(1, 2, 10, dtype=torch.float64)
    twist[..., 7] = 1.0
    r = Integrator([0.5, 0.5], mobile=True, dtype=torch.float64).rollout(
        torch.zeros(7, dtype=torch.float64), torch.zeros(7, dtype=torch.float64), twist,
        torch.tensor([0.0, 0.0, np.pi / 2], dtype=torch.float64))
    np.testing.assert_allclose(r.base[0, -1].numpy(), [0.0, 1.0, np.pi / 2], atol=1e-12)


def test_rollout_accepts_joint_major_views_without_copy():
    integ = Integrator(time_grid(PlannerConfig()))
    buf = torch.randn(7, 8, 20)
    r = integ.rollout(torch.zeros(7), torch.zeros(7), buf.permute(1, 2, 0))
    assert r.qdd.data_ptr() == buf.data_ptr()
    assert r.q.permute(2, 0, 1).is_contiguous()


def test_any_joint_count_and_the_base_after_it():
    # Three joints plus the base: the integrator takes n from the action size.
    rng = np.random.default_rng(4)
    dt = [0.1, 0.2, 0.3]
    actions = rng.normal(size=(2, 3, 6))
    q0, qd0 = rng.normal(size=3), rng.normal(size=3)
    r = Integrator(dt, mobile=True, dtype=torch.float64).rollout(
        torch.tensor(q0), torch.tensor(qd0), torch.tensor(actions),
        torch.tensor([0.0, 0.0, 0.0], dtype=torch.float64))
    q, qd, _ = loop_rollout(q0, qd0, actions[..., :3], np.asarray(dt))
    assert r.q.shape == (2, 3, 3) and r.base.shape == (2, 3, 3)
    np.testing.assert_allclose(r.q.numpy(), q, atol=1e-12)
    np.testing.assert_allclose(r.qd.numpy(), qd, atol=1e-12)
    np.testing.assert_allclose(r.base_vel.numpy(), actions[..., 3:])


def test_joint_major_rollout_keeps_its_planes_and_state_rows_match():
    from hmppi_ros.core.dynamics import state_rows
    integ = Integrator([0.1] * 4, mobile=True, dtype=torch.float64)
    a = torch.randn(10, 5, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    r = integ.rollout_joint_major(torch.zeros(7, dtype=torch.float64),
                                  torch.zeros(7, dtype=torch.float64), a,
                                  torch.zeros(3, dtype=torch.float64))
    assert r.q_jm.shape == (7, 5, 4) and r.q.data_ptr() == r.q_jm.data_ptr()
    # Row k * H + h of the stacked state is (q, base) at sample k, step h, in both layouts.
    rows = state_rows(r.q, r.base)
    same = state_rows(r.q.contiguous(), r.base.contiguous())
    torch.testing.assert_close(rows, same)
    torch.testing.assert_close(rows[2 * 4 + 3], torch.cat([r.q[2, 3], r.base[2, 3]]))
    torch.testing.assert_close(state_rows(r.q)[7], r.q[1, 3])


def mobile_problem(seed, dt):
    """Return ``(dt, actions (4, H, 10), q0, qd0, base0)`` of a seeded mobile rollout."""
    rng = np.random.default_rng(seed)
    dt = np.asarray(dt)
    actions = rng.normal(size=(4, len(dt), 10))
    q0, qd0 = rng.normal(size=7), rng.normal(size=7)
    return dt, actions, q0, qd0, np.array([0.3, -0.1, 3.0])


@pytest.mark.parametrize('dt', [[0.02, 0.02], [0.1, 0.2, 0.3]])
def test_sample_major_rollout_matches_the_loop(dt):
    # The controller's kernel (prefix sums on (K, H, A)) against the same loop, uniform and not.
    dt, actions, q0, qd0, base0 = mobile_problem(5, dt)
    r = Integrator(dt, mobile=True, dtype=torch.float64).rollout_sample_major(
        torch.tensor(q0), torch.tensor(qd0), torch.tensor(actions), torch.tensor(base0))
    q, qd, base = loop_rollout(q0, qd0, actions[..., :7], dt, base0, actions[..., 7:])
    assert r.q.is_contiguous() and r.q_jm is None
    np.testing.assert_allclose(r.q.numpy(), q, atol=1e-12)
    np.testing.assert_allclose(r.qd.numpy(), qd, atol=1e-12)
    np.testing.assert_allclose(r.base.numpy(), base, atol=1e-12)
    np.testing.assert_allclose(r.base_vel.numpy(), actions[..., 7:])


@pytest.mark.parametrize('dt', [[0.02, 0.02], [0.1, 0.2, 0.3]])
def test_sample_major_rollout_into_joint_major_state_matches_the_loop(dt):
    # The controller's kernel writing q and qd straight into one [q; qd] joint-major buffer.
    dt, actions, q0, qd0, base0 = mobile_problem(6, dt)
    integ = Integrator(dt, mobile=True, dtype=torch.float64)
    r = integ.rollout_sample_major(torch.tensor(q0), torch.tensor(qd0), torch.tensor(actions),
                                   torch.tensor(base0), joint_major_state=True)
    q, qd, base = loop_rollout(q0, qd0, actions[..., :7], dt, base0, actions[..., 7:])
    assert r.x_jm.shape == (14, 4, len(dt)) and r.x_jm.is_contiguous()
    assert r.q_jm.data_ptr() == r.x_jm.data_ptr() and r.q.data_ptr() == r.q_jm.data_ptr()
    torch.testing.assert_close(r.x_jm[7:], r.qd_jm)
    np.testing.assert_allclose(r.q.numpy(), q, atol=1e-12)
    np.testing.assert_allclose(r.qd.numpy(), qd, atol=1e-12)
    np.testing.assert_allclose(r.base.numpy(), base, atol=1e-12)
    # The same numbers as the sample-major layout, bit for bit.
    s = integ.rollout_sample_major(torch.tensor(q0), torch.tensor(qd0), torch.tensor(actions),
                                   torch.tensor(base0))
    assert torch.equal(s.q, r.q) and torch.equal(s.qd, r.qd)


def test_joint_major_rollout_state_buffer_holds_q_then_qd():
    rng = np.random.default_rng(7)
    dt = np.array([0.02, 0.02, 0.05, 0.1])
    actions = rng.normal(size=(3, 4, 7))
    q0, qd0 = rng.normal(size=7), rng.normal(size=7)
    r = Integrator(dt, dtype=torch.float64).rollout(torch.tensor(q0), torch.tensor(qd0),
                                                    torch.tensor(actions))
    q, qd, _ = loop_rollout(q0, qd0, actions, dt)
    assert r.x_jm.shape == (14, 3, 4)
    np.testing.assert_allclose(r.x_jm[:7].permute(1, 2, 0).numpy(), q, atol=1e-12)
    np.testing.assert_allclose(r.x_jm[7:].permute(1, 2, 0).numpy(), qd, atol=1e-12)
