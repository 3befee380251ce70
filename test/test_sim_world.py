"""Fixed-base world: torque control, clipping, gravity hold, pushes, damping, model, snapshots."""

import numpy as np
import pybullet as pb
import pytest
import torch

from hmppi_ros.core.config import SimConfig
from hmppi_ros.core.description import load_robot
from hmppi_ros.core.robot import ArmKinematics, quat_to_matrix
from hmppi_ros.sim.dynamics import PyBulletDynamics
from hmppi_ros.sim.world import World

ROBOT = load_robot('fixed')
READY_Q = list(ROBOT.ready_q)
TAU_MAX = list(ROBOT.tau_max)


@pytest.fixture(scope='module')
def world():
    w = World(SimConfig(robot='fixed'))
    yield w
    w.close()


@pytest.fixture(scope='module')
def kin():
    return ArmKinematics(ROBOT, dtype=torch.float64)


def gravity_comp(w):
    q, qd = w.joint_state()
    return w.dynamics_model().bias(q, qd)


def test_initial_state_and_hand_pose_match_core_fk(world, kin):
    world.reset()
    s = world.state()
    np.testing.assert_allclose(s.q, READY_Q)
    np.testing.assert_array_equal(s.qd, 0.0)
    assert s.base is None and s.base_vel is None and s.time == 0.0
    pos, quat = world.ee_pose()
    p, r = kin.forward(torch.tensor([READY_Q], dtype=torch.float64))
    np.testing.assert_allclose(pos, p[0].numpy(), atol=1e-6)
    np.testing.assert_allclose(quat_to_matrix(quat), r[0].numpy(), atol=1e-6)
    assert {'panda_link0', 'panda_hand', 'panda_leftfinger'} <= set(world.link_names)


def test_gravity_compensation_holds_the_arm(world):
    """Tau = C qd + g from the sim's own model, no damping: hand drift over 5 s < 1 mm."""
    world.reset()
    p0 = world.ee_pose()[0]
    for _ in range(5000):
        world.step(gravity_comp(world))
    drift = np.linalg.norm(world.ee_pose()[0] - p0)
    print(f'gravity hold: hand drift after 5 s = {drift:.2e} m')
    assert world.time == pytest.approx(5.0)
    assert drift < 1e-3
    assert world.clip_count == 0
    # And without compensation the arm falls: the hold is not an accident.
    world.reset()
    for _ in range(200):
        world.step(np.zeros(7))
    assert np.linalg.norm(world.ee_pose()[0] - p0) > 0.01


def test_push_moves_the_hand_as_momentum_predicts(world, kin):
    """30 N on panda_hand for 0.2 s under pure gravity compensation.

    Two predictions from the sim's model (M, J at the hand origin):
    - early (linear) phase: the hand accelerates as a = J M^-1 J^T F, i.e. the effective mass
      along F is 1 / (f^T J M^-1 J^T f); after n semi-implicit Euler steps the displacement is
      a dt^2 n (n + 1) / 2. Tolerance 2 % at 20 ms.
    - whole push and coast: the joint-space momentum integral qd += dt M^-1 J^T F (tau cancels
      C qd + g exactly), integrated at the same dt, FK by core; tolerance 1 mm at 0.2 and 0.3 s
      (the hand moves ~0.17 m).
    """
    world.reset()
    dyn = world.dynamics_model()
    dt = world.dt
    force = np.array([0.0, 0.0, -30.0])
    q0 = np.array(READY_Q)
    p0 = world.ee_pose()[0]
    assert world.push('panda_hand', force, (0.0, 0.0, 0.0), 0.2) == 200
    hand = []
    for _ in range(300):
        world.step(gravity_comp(world))
        hand.append(world.ee_pose()[0] - p0)
    hand = np.array(hand)
    assert world.clip_count == 0

    jac = dyn.hand_jacobian(q0)[0]
    a_op = jac @ np.linalg.solve(dyn.mass_matrix(q0), jac.T)  # J M^-1 J^T, 1/kg
    m_eff = 1.0 / (force @ a_op @ force / 900.0)
    n = 20
    early = a_op @ force * dt * dt * n * (n + 1) / 2
    err = np.linalg.norm(hand[n - 1] - early) / np.linalg.norm(early)
    print(f'push: effective mass along F {m_eff:.2f} kg; 20 ms displacement '
          f'{hand[n - 1]} vs {early} ({100 * err:.2f} %)')
    assert err < 0.02

    q = q0.copy()
    qd = np.zeros(7)
    predicted = []
    for k in range(300):
        f = force if k < 200 else np.zeros(3)
        jac = dyn.hand_jacobian(q)[0]
        qd = qd + dt * np.linalg.solve(dyn.mass_matrix(q), jac.T @ f)
        q = q + dt * qd
        predicted.append(kin.forward(torch.tensor(q[None]))[0][0].numpy() - p0)
    predicted = np.array(predicted)
    for k in (199, 299):
        gap = np.linalg.norm(hand[k] - predicted[k])
        print(f'push: t={dt * (k + 1):.1f} s hand moved {np.linalg.norm(hand[k]):.4f} m, '
              f'integrated prediction off by {gap:.2e} m')
        assert gap < 1e-3


def test_push_of_zero_duration_does_nothing(world):
    world.reset()
    p0 = world.ee_pose()[0]
    assert world.push('panda_hand', (0.0, 0.0, -30.0), (0.0, 0.0, 0.0), 0.0) == 0
    for _ in range(300):
        world.step(gravity_comp(world))
    assert np.linalg.norm(world.ee_pose()[0] - p0) < 1e-9


def test_push_shorter_than_a_step_acts_one_step(world):
    world.reset()
    p0 = world.ee_pose()[0]
    world.push('panda_hand', (0.0, 30.0, 0.0), duration=1e-4)
    world.step(gravity_comp(world))
    q, qd = world.joint_state()
    v1 = world.dynamics_model().hand_jacobian(q)[0] @ qd
    world.step(gravity_comp(world))
    q, qd2 = world.joint_state()
    # One step of force, then free coasting: joint velocity unchanged by the second step.
    np.testing.assert_allclose(qd2, qd, atol=1e-9)
    assert v1[1] > 0.01 and np.linalg.norm(world.ee_pose()[0] - p0) > 0


def test_persistent_wrench_and_unknown_link(world):
    world.reset()
    p0 = world.ee_pose()[0]
    world.set_wrench('panda_hand', (0.0, 0.0, 20.0))
    for _ in range(50):
        world.step(gravity_comp(world))
    p1 = world.ee_pose()[0]
    assert p1[2] - p0[2] > 1e-3
    world.set_wrench('panda_hand', (0.0, 0.0, 0.0))
    q, qd = world.joint_state()
    world.step(gravity_comp(world))
    np.testing.assert_allclose(world.joint_state()[1], qd, atol=1e-9)
    with pytest.raises(ValueError, match='valid links: panda_link0'):
        world.push('no_such_link', (1.0, 0.0, 0.0), duration=0.1)


def test_torques_are_clipped_and_counted(world):
    world.reset()
    world.step(np.array([200.0, -200.0, 10.0, 0.0, 20.0, -13.0, 5.0]))
    np.testing.assert_allclose(world.applied_torque, [87.0, -87.0, 10.0, 0.0, 12.0, -12.0, 5.0])
    assert world.clip_count == 1
    np.testing.assert_array_equal(world.clip_counts, [1, 1, 0, 0, 1, 1, 0])
    world.step(np.asarray(TAU_MAX) * 0.5)
    assert world.clip_count == 1
    steps = world.steps
    for bad in ([0.0] * 6, [0.0] * 6 + [float('nan')], np.zeros((7, 1))):
        with pytest.raises(ValueError):
            world.step(bad)
    assert world.steps == steps  # rejected commands do not step


def test_reset_restores_the_initial_state(world):
    world.reset()
    for _ in range(100):
        world.step(np.zeros(7))
    world.push('panda_hand', (0.0, 0.0, 10.0), duration=-1)
    # Reset still works after another body joined the world (a goal marker, say).
    shape = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.03, physicsClientId=world.client_id)
    pb.createMultiBody(baseMass=0.0, baseVisualShapeIndex=shape, basePosition=[0.5, 0.0, 0.5],
                       physicsClientId=world.client_id)
    world.reset()
    s = world.state()
    np.testing.assert_allclose(s.q, READY_Q)
    np.testing.assert_array_equal(s.qd, 0.0)
    assert world.time == 0.0 and world.clip_count == 0 and not world.wrenches


def test_model_is_the_simulated_arm(world):
    """PyBulletDynamics (9 DoF, fingers at 0.04 m) equals the world's welded-finger arm."""
    dyn = world.dynamics_model()
    rng = np.random.default_rng(0)
    cid, body = world.client_id, world.body
    for _ in range(5):
        q = np.array(READY_Q) + rng.normal(0, 0.3, 7)
        qd = rng.normal(0, 1.0, 7)
        qdd = rng.normal(0, 2.0, 7)
        m = dyn.mass_matrix(q)
        np.testing.assert_allclose(m, m.T, atol=1e-12)
        assert np.linalg.eigvalsh(m).min() > 0
        m_world = np.asarray(pb.calculateMassMatrix(body, q.tolist(), physicsClientId=cid))
        np.testing.assert_allclose(m, m_world, atol=1e-9)
        tau_world = pb.calculateInverseDynamics(body, q.tolist(), qd.tolist(), qdd.tolist(),
                                                physicsClientId=cid)
        np.testing.assert_allclose(dyn.inverse_dynamics(q, qd, qdd), tau_world, atol=1e-8)
        np.testing.assert_allclose(m @ qdd + dyn.bias(q, qd), tau_world, atol=1e-8)
    # g(q) is linear in the gravity magnitude of the model's own client.
    half = PyBulletDynamics(gravity=world.cfg.gravity / 2)
    q = np.array(READY_Q)
    np.testing.assert_allclose(half.gravity_torque(q), dyn.gravity_torque(q) / 2, atol=1e-9)
    assert np.abs(dyn.gravity_torque(q)).max() > 5.0
    half.close()


def test_gravity_and_damping_come_from_config():
    """Gravity 0 leaves a zero-torque arm still; with link damping 0 a freely spinning arm keeps
    its kinetic energy, PyBullet's default 0.04 loses several percent per second."""
    loss = {}
    for damping in (0.0, 0.04):
        w = World(SimConfig(robot='fixed', gravity=0.0, link_damping=damping))
        dyn = w.dynamics_model()
        assert np.allclose(dyn.gravity_torque(np.array(READY_Q)), 0.0)
        for _ in range(100):
            w.step(np.zeros(7))
        np.testing.assert_allclose(w.state().q, READY_Q, atol=1e-9)
        pb.resetJointState(w.body, 0, READY_Q[0], 1.0, physicsClientId=w.client_id)

        def energy():
            q, qd = w.joint_state()
            return 0.5 * qd @ dyn.mass_matrix(q) @ qd

        e0 = energy()
        for _ in range(1000):
            w.step(np.zeros(7))
        loss[damping] = 1.0 - energy() / e0
        w.close()
    print(f'free spin, kinetic energy lost in 1 s: {loss}')
    assert abs(loss[0.0]) < 2e-3
    assert 0.05 < loss[0.04] < 0.3


def test_render_png(world, tmp_path):
    from PIL import Image
    world.reset()
    path = tmp_path / 'fixed.png'
    rgb = world.render_png(path, width=160, height=120)
    assert rgb.shape == (120, 160, 3)
    img = np.asarray(Image.open(path))
    assert img.shape == (120, 160, 3)
    np.testing.assert_array_equal(img, rgb)
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 20
    assert img.reshape(-1, 3).std(0).min() > 5.0
