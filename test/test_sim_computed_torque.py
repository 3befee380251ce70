"""Computed torque (eq. 1 + g) under a 200 Hz zero-order hold in the 1 kHz sim (DESIGN §6).

Torques are computed from the measured state every 5 ms (ControllerConfig.rate) and held for
five physics steps, as the controller node's commands are. stable_gains(ControllerConfig kp,
kd, M_ii at the ready pose, 5 ms, gain_margin) must settle a 0.3 rad step on every joint; the
nominal STORM gains must not (the wrist, M_77 ~ 0.0045 kg m^2, has Kd dt / M_77 ~ 3.3).
"""

import numpy as np
import pytest

from hmppi_ros.core.computed_torque import ComputedTorque, stable_gains
from hmppi_ros.core.config import ControllerConfig, SimConfig
from hmppi_ros.core.description import load_robot
from hmppi_ros.sim.world import World

READY_Q = load_robot('fixed').ready_q


@pytest.fixture(scope='module')
def world():
    w = World(SimConfig(robot='fixed'))
    yield w
    w.close()


def step_response(world, kp, kd, rate, seconds=3.0, step=0.3):
    """Run a held-torque step response; return (errors (N, 7), velocities (N, 7), ct)."""
    world.reset()
    model = world.dynamics_model()
    ct = ComputedTorque(model, kp, kd)
    hold = int(round(1.0 / (rate * world.dt)))
    target = np.array(READY_Q) + step
    zero = np.zeros(7)
    errors, speeds = [], []
    tau = None
    for k in range(int(round(seconds / world.dt))):
        if k % hold == 0:
            q, qd = world.joint_state()
            tau = ct.torque(q, qd, target, zero, zero)
        world.step(tau)
        q, qd = world.joint_state()
        errors.append(q - target)
        speeds.append(qd)
    return np.array(errors), np.array(speeds), ct


def test_stable_gains_settle_at_the_command_rate(world):
    cfg = ControllerConfig()
    m_diag = np.diag(world.dynamics_model().mass_matrix(np.array(READY_Q)))
    kp, kd = stable_gains(cfg.kp, cfg.kd, m_diag, 1.0 / cfg.rate, cfg.gain_margin)
    assert np.all(kd / cfg.rate / m_diag <= cfg.gain_margin + 1e-12)
    err, vel, _ = step_response(world, kp, kd, cfg.rate)
    final = np.abs(err[-1]).max()
    print(f'stable gains at {cfg.rate:.0f} Hz: kp {np.round(kp, 2)}, kd {np.round(kd, 3)}; '
          f'max |e| {np.abs(err).max():.3f} rad, final {final:.1e} rad')
    assert np.all(np.isfinite(err))
    assert np.abs(err).max() <= 0.3 + 0.02  # bounded: no overshoot beyond the step
    assert np.abs(err[-500:]).max() < 1e-3  # settled over the last 0.5 s
    assert final < 1e-4
    assert np.abs(vel[-500:]).max() < 1e-2


def test_nominal_gains_diverge_at_200_hz(world):
    """Documented failure: STORM's gains under a 5 ms hold. The wrist's error grows after the
    first transient and ends in a torque-saturated limit cycle far above the joint speed limit
    (without the 12 N m clip it would grow without bound)."""
    cfg = ControllerConfig()
    err, vel, ct = step_response(world, cfg.kp, cfg.kd, 200.0)
    wrist = np.abs(err[:, 6])
    rms_speed = np.sqrt((vel[-1000:, 6] ** 2).mean())
    print(f'nominal gains at 200 Hz: wrist |e| 50-100 ms {wrist[50:100].max():.3f}, '
          f'last 0.5 s {wrist[-500:].max():.3f} rad; wrist rms speed {rms_speed:.1f} rad/s; '
          f'{ct.clipped_count} of 600 commands clipped')
    assert wrist[-500:].max() > 0.1
    assert wrist[-500:].max() > 1.5 * wrist[50:100].max()
    assert rms_speed > 2.61
    assert ct.clipped_count > 300
    # Same gains refreshed at 1 kHz are fine: the hold, not the gains, breaks it.
    err_1k, _, _ = step_response(world, cfg.kp, cfg.kd, 1000.0, seconds=1.5)
    assert np.abs(err_1k[-200:]).max() < 1e-3


def test_diagonal_caps_fail_where_joints_1_and_3_align(world):
    """Documented limit of per-joint caps: with q2 near 0 the axes of joints 1 and 3 line up
    and the mode q1 - q3 is light, so gains capped from the ready-pose diagonal (what the
    nodes compute once) diverge there. stable_gains on full mass matrices along the motion
    keeps the coupled eigenvalue of period * M^-1 Kd at the margin: bounded, though poorly
    damped (the heavy q1 + q3 mode gets little damping). Folding the PD into the desired
    acceleration (kp = kd = 0, qdd_des = w^2 e - 2 w qd, w = 20 rad/s: a decoupled law) is
    stable and fast at the same 200 Hz."""
    cfg = ControllerConfig()
    period = 1.0 / cfg.rate
    model = world.dynamics_model()
    q_start = np.array(READY_Q)
    q_start[1] = -0.3
    target = q_start + 0.3
    aligned = World(SimConfig(robot='fixed', initial_q=q_start.tolist()))

    def run(kp, kd, omega=None):
        aligned.reset()
        ct = ComputedTorque(aligned.dynamics_model(), kp, kd)
        zero = np.zeros(7)
        errors = []
        for k in range(3000):
            if k % 5 == 0:
                q, qd = aligned.joint_state()
                acc = zero if omega is None else omega ** 2 * (target - q) - 2 * omega * qd
                tau = ct.torque(q, qd, target, zero, acc)
            aligned.step(tau)
            errors.append(np.abs(aligned.joint_state()[0] - target).max())
        return np.array(errors)

    try:
        ready = model.mass_matrix(np.array(READY_Q))
        diag = run(*stable_gains(cfg.kp, cfg.kd, np.diag(ready), period, cfg.gain_margin))
        path = np.array([model.mass_matrix(q) for q in np.linspace(q_start, target, 5)])
        kp, kd = stable_gains(cfg.kp, cfg.kd, path, period, cfg.gain_margin)
        for m in path:
            root = np.sqrt(kd)
            sym = period * root[:, None] * np.linalg.inv(m) * root[None, :]
            assert np.linalg.eigvalsh(sym).max() <= cfg.gain_margin + 1e-9
        full = run(kp, kd)
        decoupled = run(np.zeros(7), np.zeros(7), omega=20.0)
    finally:
        aligned.close()
    print(f'q2 = -0.3, 0.3 rad step at 200 Hz: ready-diagonal caps final |e| {diag[-1]:.2f} rad; '
          f'full-M caps max {full.max():.3f}, last 0.5 s {full[-500:].max():.3f} rad; '
          f'decoupled law final {decoupled[-1]:.1e} rad')
    assert diag[-500:].min() > 0.3  # diverged (ends in a saturated cycle)
    assert full.max() < 0.35 and full[-500:].max() < 0.2  # bounded
    assert decoupled.max() < 0.35 and decoupled[-1] < 1e-4
