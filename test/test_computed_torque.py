"""Computed-torque law (eq. 1 + gravity) and the zero-order-hold gain cap, on analytic models.

PyBullet stability at the configured rate is tested with the simulator (test_sim_*); here the
dynamics model is a stub with a constant mass matrix, so every number can be checked by hand.
"""

import numpy as np
import pytest

from hmppi_ros.core.computed_torque import (acceleration_gains, ComputedTorque,
                                            make_computed_torque, stable_gains)
from hmppi_ros.core.config import ControllerConfig
from hmppi_ros.core.description import load_robot

ROBOT = load_robot('fixed')

# A typical Panda mass-matrix diagonal at the ready pose (kg m^2); the wrist is tiny (DESIGN §6).
M_DIAG = np.array([0.35, 2.2, 0.45, 1.0, 0.02, 0.03, 0.004])


class ConstantModel:
    """``M`` constant, ``C qd + g`` = a constant gravity vector plus linear damping."""

    robot = ROBOT   # ComputedTorque takes its default tau_max from the model's robot

    def __init__(self, mass, gravity=None, damping=0.0):
        self.mass = np.asarray(mass, dtype=float)
        self.gravity = np.zeros(7) if gravity is None else np.asarray(gravity, dtype=float)
        self.damping = damping
        self.calls = 0

    def mass_matrix(self, q):
        self.calls += 1
        return self.mass

    def bias(self, q, qd):
        return self.gravity + self.damping * np.asarray(qd)


def spd_matrix(seed=0):
    rng = np.random.default_rng(seed)
    a = rng.normal(0.0, 0.1, (7, 7))
    return a @ a.T + np.diag(M_DIAG)


def test_torque_equals_eq1_by_hand():
    m = spd_matrix()
    g = np.array([0.0, -20.0, 0.5, 10.0, 0.3, 1.0, 0.0])
    kp = np.array([100.0, 100.0, 100.0, 100.0, 75.0, 40.0, 30.0])
    kd = np.array([20.0, 20.0, 20.0, 20.0, 7.5, 5.0, 3.0])
    law = ComputedTorque(ConstantModel(m, g, damping=0.1), kp, kd)
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    qd = np.array([0.1, -0.2, 0.0, 0.3, 0.0, -0.1, 0.2])
    q_des = q + np.array([0.01, -0.02, 0.0, 0.005, 0.01, 0.0, -0.01])
    qd_des = qd + np.array([0.0, 0.05, -0.05, 0.0, 0.1, 0.0, 0.0])
    qdd_des = np.array([0.5, -1.0, 0.2, 0.0, 1.0, -0.5, 2.0])
    tau = law.torque(q, qd, q_des, qd_des, qdd_des)
    # Eq. 1 with g: M qdd_d + (C qd + g) + Kp (q_d - q) + Kd (qd_d - qd), term by term.
    expected = np.zeros(7)
    for i in range(7):
        expected[i] = (sum(m[i, j] * qdd_des[j] for j in range(7)) + g[i] + 0.1 * qd[i]
                       + kp[i] * (q_des[i] - q[i]) + kd[i] * (qd_des[i] - qd[i]))
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-12)
    assert law.clipped_count == 0
    # At the desired state with zero acceleration only gravity (and damping) remain.
    np.testing.assert_allclose(law.torque(q, qd, q, qd, np.zeros(7)), g + 0.1 * qd, atol=1e-12)


def test_torque_is_clipped_and_clipping_is_counted():
    law = ComputedTorque(ConstantModel(np.diag(M_DIAG)), np.zeros(7), np.zeros(7))
    q = np.zeros(7)
    big = np.array([1000.0, -1000.0, 1000.0, -1000.0, 1000.0, -1000.0, 1000.0])
    tau = law.torque(q, q, q, q, big)
    limits = np.array([87.0] * 4 + [12.0] * 3)     # the Panda's (DESIGN §4)
    # Joints whose unclipped torque exceeds the limit sit exactly on it, with the right sign.
    raw = M_DIAG * big
    over = np.abs(raw) > limits
    assert over.any() and not over.all()
    np.testing.assert_allclose(tau[over], np.sign(raw[over]) * limits[over])
    np.testing.assert_allclose(tau[~over], raw[~over])
    assert law.clipped_count == 1
    law.torque(q, q, q, q, np.zeros(7))          # within limits: not counted
    assert law.clipped_count == 1
    law.torque(q, q, q, q, -big)
    assert law.clipped_count == 2
    assert np.all(np.abs(law.torque(q, q, q, q, 1e6 * big)) <= limits)


@pytest.mark.parametrize('period', [0.001, 0.005])
def test_stable_gains_caps_kd_dt_over_m_at_margin(period):
    cfg = ControllerConfig()
    kp, kd = stable_gains(cfg.kp, cfg.kd, M_DIAG, period, cfg.gain_margin)
    ratio = kd * period / M_DIAG
    assert np.all(ratio <= cfg.gain_margin + 1e-12)
    nominal = np.asarray(cfg.kd) * period / M_DIAG
    capped = nominal > cfg.gain_margin
    # Joints that were already fine keep their nominal gains ...
    np.testing.assert_allclose(kd[~capped], np.asarray(cfg.kd)[~capped])
    np.testing.assert_allclose(kp[~capped], np.asarray(cfg.kp)[~capped])
    # ... capped ones sit exactly at the margin and keep a damping ratio of at least 0.7.
    np.testing.assert_allclose(ratio[capped], cfg.gain_margin)
    assert np.all(kp[capped] <= kd[capped] ** 2 / (2.0 * M_DIAG[capped]) + 1e-12)
    zeta = kd / (2.0 * np.sqrt(np.maximum(kp, 1e-12) * M_DIAG))
    assert np.all(zeta[capped] >= 1.0 / np.sqrt(2.0) - 1e-9)
    if period == 0.005:
        assert capped[6], 'at 200 Hz the wrist (M_77 ~ 0.004) must be capped'


def zoh_peak_error(kp, kd, m, period, steps=400, q0=0.3):
    """1-DoF joint under PD computed once per period and held (zero-order hold), exact."""
    q, qd, worst = q0, 0.0, abs(q0)
    sub = 20
    h = period / sub
    for _ in range(steps):
        tau = -kp * q - kd * qd
        for _ in range(sub):     # fine integration of the held torque
            qd += tau / m * h
            q += qd * h
        worst = max(worst, abs(q))
    return worst, abs(q)


def test_stable_gains_make_the_held_pd_converge_where_nominal_diverges():
    cfg = ControllerConfig()
    period = 1.0 / cfg.rate
    i = 6   # the wrist, the worst joint (DESIGN §6)
    kp, kd = stable_gains(cfg.kp, cfg.kd, M_DIAG, period, cfg.gain_margin)
    _, final_nominal = zoh_peak_error(cfg.kp[i], cfg.kd[i], M_DIAG[i], period)
    assert not np.isfinite(final_nominal) or final_nominal > 1.0, 'nominal gains must diverge'
    peak, final = zoh_peak_error(kp[i], kd[i], M_DIAG[i], period)
    assert peak <= 0.3 + 1e-12 and final < 1e-3


def zoh_run(law, m, q0, qd0, period, steps):
    """Hold eq. 1 torques for ``period`` on the constant-M plant, exact sub-stepping.

    The desired state is fixed at ``q0`` with zero velocity, so the PD part acts.
    """
    q, qd = np.array(q0, float), np.array(qd0, float)
    q_des = q.copy()
    sub = 10
    h = period / sub
    m_inv = np.linalg.inv(m)
    peak = 0.0
    for _ in range(steps):
        tau = law.torque(q, qd, q_des, np.zeros(7), np.zeros(7))
        for _ in range(sub):
            qd = qd + h * (m_inv @ tau)
            q = q + h * qd
        peak = max(peak, float(np.abs(qd).max()))
    return peak


def test_per_joint_cap_misses_coupled_low_inertia_mode():
    # Joints 1 and 3 with aligned axes (Panda joint 2 near 0): large M_11, M_33, but their
    # counter-rotation only moves link 2, so that mode's inertia is tiny.
    cfg = ControllerConfig()
    period = 1.0 / cfg.rate
    m = np.diag(M_DIAG).copy()
    m[0, 0] = m[2, 2] = 0.5
    m[0, 2] = m[2, 0] = 0.5 - 0.005          # counter-rotation inertia 2 * 0.005 kg m^2
    kp, kd = stable_gains(cfg.kp, cfg.kd, np.diag(m), period, cfg.gain_margin)
    assert kd[0] == cfg.kd[0] and kd[2] == cfg.kd[2], 'the diagonal cap lets joints 1, 3 pass'
    law = ComputedTorque(ConstantModel(m), kp, kd, tau_max=[1e9] * 7)
    q0 = np.zeros(7)
    qd0 = np.zeros(7)
    qd0[0], qd0[2] = 1e-3, -1e-3               # a tiny seed of the mode
    # Torque-space PD on a fixed desired state: the mode grows (Kd dt / m_mode ~ 10 >> 1).
    # (With the desired state = the measurement the PD part is zero by construction, so on
    # this zero-bias plant nothing can grow: no check of that here.)
    assert zoh_run(law, m, q0, qd0, period, 40) > 1.0


def test_acceleration_space_pd_is_stable_on_the_coupled_mode():
    # The same coupled system: the PD through M (the default pd_space) acts on every mode with
    # the same bandwidth, so a fixed desired state is reached instead of diverging.
    cfg = ControllerConfig()
    assert cfg.pd_space == 'acceleration'
    period = 1.0 / cfg.rate
    m = np.diag(M_DIAG).copy()
    m[0, 0] = m[2, 2] = 0.5
    m[0, 2] = m[2, 0] = 0.5 - 0.005
    law = make_computed_torque(ConstantModel(m), cfg, period)
    assert law.space == 'acceleration'
    w = cfg.pd_bandwidth
    assert np.allclose(law.kp, w * w) and np.allclose(law.kd, 2 * w)
    q0 = np.full(7, 0.1)     # 0.1 rad from the desired state on every joint
    qd0 = np.zeros(7)
    qd0[0], qd0[2] = 1e-3, -1e-3
    peak = zoh_run(law, m, q0, qd0, period, 200)
    assert peak < 1.0, 'bounded: no growth of the low-inertia mode'
    # Rerun to read the final state: critically damped at w = 20 rad/s settles within 1 s.
    q, qd = q0.copy(), qd0.copy()
    m_inv = np.linalg.inv(m)
    for _ in range(200):
        tau = law.torque(q, qd, np.zeros(7), np.zeros(7), np.zeros(7))
        for _ in range(10):
            qd = qd + period / 10 * (m_inv @ tau)
            q = q + period / 10 * qd
    assert np.abs(q).max() < 1e-4


def test_acceleration_gains_capped_by_period():
    kp, kd = acceleration_gains(20.0, 0.005, 0.3, 7)    # w dt = 0.1 < 0.3: bandwidth kept
    assert np.allclose(kp, 400.0) and np.allclose(kd, 40.0) and kp.shape == (7,)
    kp, kd = acceleration_gains(20.0, 0.1, 0.3, 6)      # 10 Hz: w = 0.3 / 0.1 = 3 rad/s
    assert np.allclose(kp, 9.0) and np.allclose(kd, 6.0) and kd.shape == (6,)


def test_limits_come_from_the_robot_description():
    class Bare:
        def mass_matrix(self, q):
            return np.eye(7)

    with pytest.raises(ValueError, match='tau_max is needed'):
        ComputedTorque(Bare(), np.zeros(7), np.zeros(7))
    cfg = ControllerConfig(robot='iiwa', pd_space='torque')
    law = make_computed_torque(ConstantModel(np.diag(M_DIAG)), cfg, 1.0 / cfg.rate)
    np.testing.assert_allclose(law.tau_max, [176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0])
    big = np.full(7, 1e4)
    np.testing.assert_allclose(law.torque(np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(7),
                                          big), law.tau_max)


def test_acceleration_space_torque_by_hand():
    m = spd_matrix(1)
    g = np.arange(7) * 0.5
    law = ComputedTorque(ConstantModel(m, gravity=g), [4.0] * 7, [3.0] * 7, tau_max=[1e9] * 7,
                         space='acceleration')
    q = np.full(7, 0.1)
    qd = np.full(7, -0.2)
    qdd = np.linspace(-1, 1, 7)
    tau = law.torque(q, qd, np.zeros(7), np.zeros(7), qdd)
    expected = m @ (qdd + 4.0 * (0 - q) + 3.0 * (0 - qd)) + g
    assert np.allclose(tau, expected)
    with pytest.raises(ValueError, match='torque or acceleration'):
        ComputedTorque(ConstantModel(m), [1.0] * 7, [1.0] * 7, space='joint')
