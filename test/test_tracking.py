"""Single-level commands on a known plant: the torque applies the planned acceleration, once."""

import numpy as np
import pytest

from hmppi_ros.core.computed_torque import ComputedTorque
from hmppi_ros.core.tracking import held_command, TrajectoryTracker
from hmppi_ros.core.types import Reference


class UnitMass:
    """M = I, no bias: torque equals acceleration."""

    def mass_matrix(self, q):
        return np.eye(len(q))

    def bias(self, q, qd):
        return np.zeros(len(q))


def constant_acceleration_plan(q0, v0, a, t0=0.0, dt=0.02, n=21):
    """Knots of q(t) = q0 + v0 t + a t^2 / 2, by hand."""
    t = np.arange(n) * dt
    q = q0 + v0 * t[:, None] + 0.5 * a * t[:, None] ** 2
    qd = v0 + a * t[:, None]
    qdd = np.repeat(a[None], n, axis=0)
    return Reference(times=t0 + t, q=q, qd=qd, qdd=qdd)


def integrate(law_cmd, q, qd, steps, dt):
    """Semi-implicit Euler of a unit mass under a torque held for ``steps`` steps."""
    for _ in range(steps):
        qd = qd + law_cmd * dt
        q = q + qd * dt
    return q, qd


def test_held_torque_applies_the_planned_acceleration():
    # The numbers of the bug report: planned [0.30, 0.47, 0.40] rad/s^2 from rest-ish.
    a = np.array([0.30, 0.47, 0.40])
    v0 = np.array([0.1, -0.2, 0.05])
    q0 = np.array([0.2, -0.5, 1.0])
    ref = constant_acceleration_plan(q0, v0, a, t0=3.0)
    cmd = held_command(ref, 3.0, 0.1)
    law = ComputedTorque(UnitMass(), kp=np.full(3, 400.0), kd=np.full(3, 40.0),
                         tau_max=np.full(3, 1e9), space='acceleration')
    tau = law.torque(q0, v0, cmd.q_des, cmd.qd_des, cmd.qdd)
    np.testing.assert_allclose(tau, a, rtol=0.05)
    # The old command (state one period ahead + feed-forward) gave 1.65 a + 0.9 qd here.
    q_ahead, qd_ahead, _, _ = ref.sample(3.1)
    old = law.torque(q0, v0, q_ahead, qd_ahead, (qd_ahead - v0) / 0.1)
    assert np.all(np.abs(old - a) > 0.3 * np.abs(a))


def test_held_torque_reaches_the_planned_state_after_the_hold():
    a = np.array([1.0, -2.0])
    v0 = np.array([0.3, 0.0])
    q0 = np.zeros(2)
    ref = constant_acceleration_plan(q0, v0, a)
    cmd = held_command(ref, 0.0, 0.1)
    law = ComputedTorque(UnitMass(), kp=np.zeros(2), kd=np.zeros(2), tau_max=np.full(2, 1e9),
                         space='acceleration')
    tau = law.torque(q0, v0, cmd.q_des, cmd.qd_des, cmd.qdd)
    q, qd = integrate(tau, q0, v0, 100, 0.001)
    # By hand: qd(0.1) = v0 + 0.1 a; q(0.1) = 0.1 v0 + 0.005 a, plus semi-implicit Euler's
    # a dt T / 2 = 5e-5 a.
    np.testing.assert_allclose(qd, v0 + 0.1 * a, atol=1e-9)
    np.testing.assert_allclose(q, 0.1 * v0 + 0.005 * a, atol=1e-3 * 0.1)


def test_held_command_clips_the_hold_to_the_plan_and_rejects_bad_periods():
    ref = constant_acceleration_plan(np.zeros(1), np.zeros(1), np.array([2.0]), n=3)  # 0.04 s
    cmd = held_command(ref, 0.0, 0.1)
    np.testing.assert_allclose(cmd.qdd, [2.0])
    end = held_command(ref, 0.04, 0.1)
    np.testing.assert_allclose(end.qdd, [0.0])
    with pytest.raises(ValueError, match='positive'):
        held_command(ref, 0.0, 0.0)


def test_tracker_follows_a_moving_plan_at_1khz():
    # A sine plan on a unit mass with a constant disturbance: 1 kHz eq. 1 keeps it close.
    t = np.arange(0, 2.0001, 0.02)
    w = 2.0
    q = 0.3 * np.sin(w * t)[:, None]
    qd = 0.3 * w * np.cos(w * t)[:, None]
    qdd = -0.3 * w * w * np.sin(w * t)[:, None]
    tracker = TrajectoryTracker(ComputedTorque(UnitMass(), kp=[400.0], kd=[40.0],
                                               tau_max=[1e9], space='acceleration'))
    with pytest.raises(RuntimeError):
        tracker.desired(0.0)
    tracker.set_reference(Reference(times=t, q=q, qd=qd, qdd=qdd))
    x, v = np.zeros(1), np.array([0.6])
    err = []
    for k in range(2000):
        tk = k * 0.001
        tau = tracker.torque(tk, x, v) + 0.5        # unmodelled constant 0.5 rad/s^2
        v = v + tau * 0.001
        x = x + v * 0.001
        err.append(abs(x[0] - 0.3 * np.sin(w * (tk + 0.001))))
    # Steady error of a PD under a constant disturbance: 0.5 / kp = 1.25 mrad.
    assert max(err[500:]) < 3e-3
    # Past the end: hold the last knot with zero velocity and acceleration.
    q_end, qd_end, qdd_end = tracker.desired(5.0)
    np.testing.assert_allclose(q_end, q[-1])
    assert qd_end[0] == 0.0 and qdd_end[0] == 0.0
