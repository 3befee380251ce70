"""The KUKA LBR iiwa 7 world (``robot: iiwa``): URDF, masses, ready pose, limits, eq. 1 hold.

DESIGN §7: ``kuka_iiwa/model.urdf`` from pybullet_data on a fixed base at the world origin,
link masses 4.0, 4.0, 3.0, 2.7, 1.7, 1.8, 0.3 kg, datasheet torque limits, and eq. 1 through M
with Kp 400 / Kd 40 (1/s^2, 1/s) at 200 Hz zero-order hold holds a posture.
"""

import numpy as np
import pybullet as pb
import pytest
import torch

from hmppi_ros.core.computed_torque import acceleration_gains, ComputedTorque
from hmppi_ros.core.config import SimConfig
from hmppi_ros.core.description import load_robot
from hmppi_ros.core.robot import ArmKinematics, quat_to_matrix
from hmppi_ros.sim.world import World

ROBOT = load_robot('iiwa')
MASSES = [4.0, 4.0, 3.0, 2.7, 1.7, 1.8, 0.3]


@pytest.fixture(scope='module')
def world():
    w = World(SimConfig(robot='iiwa'))
    yield w
    w.close()


def test_loads_the_pybullet_data_iiwa_with_its_masses(world):
    assert world.joint_names == [f'lbr_iiwa_joint_{i}' for i in range(1, 8)]
    assert world.link_names[0] == 'lbr_iiwa_link_0' and world.ee_link == 'lbr_iiwa_link_7'
    masses = [pb.getDynamicsInfo(world.body, j, physicsClientId=world.client_id)[0]
              for j in world._arm]
    np.testing.assert_allclose(masses, MASSES)
    model = world.dynamics_model()
    assert list(model.link_masses().values()) == MASSES
    # The base link sits at the world origin.
    np.testing.assert_allclose(world.link_pose('lbr_iiwa_link_0')[0], 0.0, atol=1e-12)


def test_ready_pose_hand_in_front_pointing_down(world):
    world.reset()
    s = world.state()
    np.testing.assert_allclose(s.q, ROBOT.ready_q)
    pos, quat = world.ee_pose()
    rot = quat_to_matrix(quat)
    p, r = ArmKinematics(ROBOT, dtype=torch.float64).forward(torch.as_tensor(ROBOT.ready_q[None]))
    np.testing.assert_allclose(pos, p[0].numpy(), atol=1e-6)
    np.testing.assert_allclose(rot, r[0].numpy(), atol=1e-6)
    assert 0.45 < pos[0] < 0.65 and abs(pos[1]) < 1e-6 and 0.3 < pos[2] < 0.6
    assert rot[:, 2] @ [0.0, 0.0, -1.0] > 0.99          # the flange faces the floor
    shoulder = np.array([0.0, 0.0, ROBOT.shoulder_height])
    assert np.linalg.norm(pos - shoulder) < 0.75 * ROBOT.reach
    margin = np.minimum(ROBOT.ready_q - ROBOT.q_min, ROBOT.q_max - ROBOT.ready_q)
    assert margin.min() > 0.4                           # rad from every limit
    # Joint 2 origin over the base: the description's shoulder height; stretched reach.
    p_up, _ = ArmKinematics(ROBOT, dtype=torch.float64).forward(torch.zeros(1, 7))
    assert p_up[0, 2].item() == pytest.approx(ROBOT.shoulder_height + ROBOT.reach, abs=0.005)


def zoh_run(world, law, q_des, seconds, period=0.005):
    """Eq. 1 refreshed every ``period`` (zero-order hold), physics at the world's rate."""
    hold = int(round(period / world.dt))
    tau = None
    for k in range(int(round(seconds / world.dt))):
        if k % hold == 0:
            q, qd = world.joint_state()
            tau = law.torque(q, qd, q_des, np.zeros(7), np.zeros(7))
        world.step(tau)
    return world.joint_state()


def test_eq1_through_m_holds_at_200hz(world):
    kp, kd = acceleration_gains(20.0, 0.005, 0.3, ROBOT.n_joints)   # w dt = 0.1
    np.testing.assert_allclose(kp, 400.0)
    np.testing.assert_allclose(kd, 40.0)
    law = ComputedTorque(world.dynamics_model(), kp, kd, space='acceleration')
    world.reset()
    q, qd = zoh_run(world, law, ROBOT.ready_q, 2.0)
    print(f'iiwa hold at the ready pose: |q - q_d| = {np.abs(q - ROBOT.ready_q).max():.1e} rad')
    assert np.abs(q - ROBOT.ready_q).max() < 1e-12 and np.abs(qd).max() < 1e-10
    # From 0.1 rad off on every joint: critically damped, settled within 2 s, never clipped.
    target = ROBOT.ready_q + 0.1
    q, qd = zoh_run(world, law, target, 2.0)
    print(f'iiwa 0.1 rad step after 2 s: {np.abs(q - target).max():.1e} rad')
    assert np.abs(q - target).max() < 1e-6
    assert law.clipped_count == 0 and world.clip_count == 0


def test_datasheet_torque_limits(world):
    world.reset()
    world.step(np.array([300.0, -300.0, 50.0, 120.0, -200.0, 41.0, -10.0]))
    np.testing.assert_allclose(world.applied_torque, [176.0, -176.0, 50.0, 110.0, -110.0, 40.0,
                                                      -10.0])
    np.testing.assert_array_equal(world.clip_counts, [1, 1, 0, 1, 1, 1, 0])
    np.testing.assert_allclose(world.tau_max, [176, 176, 110, 110, 110, 40, 40])
    with pytest.raises(ValueError, match='tau must be 7 finite torques'):
        world.step([0.0] * 6)


def test_model_is_the_simulated_arm(world):
    model = world.dynamics_model()
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = ROBOT.ready_q + rng.normal(0, 0.3, 7)
        qd = rng.normal(0, 1.0, 7)
        m_world = np.asarray(pb.calculateMassMatrix(world.body, q.tolist(),
                                                    physicsClientId=world.client_id))
        np.testing.assert_allclose(model.mass_matrix(q), m_world, atol=1e-12)
        tau_world = pb.calculateInverseDynamics(world.body, q.tolist(), qd.tolist(), [0.0] * 7,
                                                physicsClientId=world.client_id)
        np.testing.assert_allclose(model.bias(q, qd), tau_world, atol=1e-10)


def test_hold_damping_is_capped_on_the_light_flange(world):
    """2 N*m*s/rad of plain damping, applied every 1 ms step, spins the iiwa's flange up
    (M_77 = 6e-4 kg*m^2, d dt / M = 3.3); the world's hold caps it per joint and holds."""
    d = world.stable_damping(2.0, ROBOT.ready_q)
    assert d[6] == pytest.approx(0.5 * 6e-4 / world.dt, rel=0.05) and np.all(d[:6] == 2.0)
    model = world.dynamics_model()
    world.reset()
    for _ in range(300):
        q, qd = world.joint_state()
        world.step(model.bias(q, qd) - 2.0 * qd)
    assert np.abs(world.joint_state()[1]).max() > 1.0        # plain damping: unstable
    world.reset()
    p0 = world.ee_pose()[0]
    for _ in range(2000):
        world.step(world.hold_torque(2.0))
    assert np.abs(world.joint_state()[1]).max() < 1e-6
    assert np.linalg.norm(world.ee_pose()[0] - p0) < 1e-6 and world.clip_count == 0


def test_panda_hold_damping_unchanged():
    with World(SimConfig(robot='fixed')) as w:
        np.testing.assert_array_equal(w.stable_damping(2.0, load_robot('fixed').ready_q), 2.0)
