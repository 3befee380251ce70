"""Mobile world: eq. 7 frames, the swerve base following twists, base read-out, arm hold."""

import math

import numpy as np
import pytest
import torch

from hmppi_ros.core.computed_torque import stable_gains
from hmppi_ros.core.config import SimConfig
from hmppi_ros.core.description import load_robot
from hmppi_ros.core.robot import ArmKinematics, quat_to_matrix, rotation_angle
from hmppi_ros.sim import wheels as wh
from hmppi_ros.sim.world import World

ROBOT = load_robot('mobile')
MOUNT = (0.0, 0.0, 0.34)
READY_Q = ROBOT.ready_q
SW = wh.Swerve(ROBOT.base)


@pytest.fixture(scope='module')
def world():
    w = World(SimConfig(robot='mobile', arm_mount=list(MOUNT)))
    yield w
    w.close()


@pytest.fixture(scope='module')
def kin():
    return ArmKinematics(ROBOT, dtype=torch.float64, arm_mount=MOUNT)


class ArmHold:
    """Gravity/Coriolis compensation plus PD to the ready pose, gains stable at 1 kHz."""

    def __init__(self, w):
        self.w = w
        self.model = w.dynamics_model()
        self.q0 = np.array(READY_Q)
        m_diag = np.diag(self.model.mass_matrix(self.q0))
        self.kp, self.kd = stable_gains(ROBOT.kp, ROBOT.kd, m_diag, w.dt, 0.3)

    def __call__(self):
        q, qd = self.w.joint_state()
        return self.model.bias(q, qd) + self.kp * (self.q0 - q) - self.kd * qd


def drive(w, twist, seconds, hold):
    for _ in range(int(round(seconds / w.dt))):
        w.step(hold(), twist)


def assert_hand_matches_fk(w, kin, tol=1e-3):
    s = w.state()
    p, r = kin.forward(torch.tensor(s.q[None]), torch.tensor(s.base[None]))
    pos, quat = w.ee_pose()
    err = np.linalg.norm(pos - p[0].numpy())
    assert err < tol
    assert rotation_angle(quat_to_matrix(quat), r[0].numpy()) < 1e-3
    return err


def test_frames_at_start(world, kin):
    world.reset()
    s = world.state()
    np.testing.assert_allclose(s.base, 0.0, atol=1e-12)
    np.testing.assert_allclose(s.base_vel, 0.0, atol=1e-12)
    pos, quat = world.base_pose()
    np.testing.assert_allclose(pos, 0.0, atol=1e-9)  # base_link on the ground at the centre
    np.testing.assert_allclose(quat, (0, 0, 0, 1), atol=1e-9)
    arm_base = world.link_pose('panda_link0')[0]
    np.testing.assert_allclose(arm_base, MOUNT, atol=1e-9)
    assert_hand_matches_fk(world, kin, tol=1e-6)


def test_straight_drive(world, kin):
    """Vx = 0.3 m/s for 2 s: 0.6 m +- 5 cm along x, heading change < 2 degrees."""
    world.reset()
    hold = ArmHold(world)
    drive(world, (0.3, 0.0, 0.0), 2.0, hold)
    s = world.state()
    print(f'vx 0.3 m/s for 2 s: base {s.base}, twist read-out {s.base_vel}')
    assert s.base[0] == pytest.approx(0.6, abs=0.05)
    assert abs(s.base[1]) < 0.02
    assert abs(s.base[2]) < math.radians(2.0)
    np.testing.assert_allclose(s.base_vel, (0.3, 0.0, 0.0), atol=0.01)
    steer, speed = world.wheel_state()
    np.testing.assert_allclose(steer, 0.0, atol=0.01)
    np.testing.assert_allclose(speed, 0.3 / SW.radius, rtol=0.02)
    err = assert_hand_matches_fk(world, kin)
    print(f'hand vs eq. 7 FK after driving: {err:.1e} m')


def test_sideways_drive_is_holonomic(world):
    world.reset()
    hold = ArmHold(world)
    drive(world, (0.0, 0.3, 0.0), 2.0, hold)
    s = world.state()
    print(f'vy 0.3 m/s for 2 s: base {s.base}')
    # Heading stays: the base slides sideways (the wheels first re-steer by 90 degrees).
    assert s.base[1] == pytest.approx(0.6, abs=0.05)
    assert abs(s.base[0]) < 0.05
    assert abs(s.base[2]) < math.radians(3.0)
    np.testing.assert_allclose(s.base_vel, (0.0, 0.3, 0.0), atol=0.01)
    steer, _ = world.wheel_state()
    np.testing.assert_allclose(steer, math.pi / 2, atol=0.01)


def test_turn_in_place(world, kin):
    """W = 0.5 rad/s for 2 s turns the base 1 rad +- 0.1; steer angles match the map."""
    world.reset()
    hold = ArmHold(world)
    drive(world, (0.0, 0.0, 0.5), 2.0, hold)
    s = world.state()
    print(f'w 0.5 rad/s for 2 s: base {s.base}')
    assert s.base[2] == pytest.approx(1.0, abs=0.1)
    assert np.hypot(s.base[0], s.base[1]) < 0.02
    steer, speed = world.wheel_state()
    # By hand: wheels at (+-0.19, +-0.17) m (front-left, front-right, rear-left, rear-right),
    # r = 0.05 m. Turning at w, a wheel at (hx, hy) moves along w (-hy, hx): perpendicular to
    # its radius, 0.5 * hypot(0.19, 0.17) = 0.1275 m/s. Front-left (-0.085, 0.095) points
    # backwards, so from rest it steers to the opposite direction within +-pi/2 and spins
    # backwards: steer -atan(0.19 / 0.17), speed -2.5495 rad/s; the others by symmetry.
    np.testing.assert_allclose(ROBOT.base.wheel_positions,
                               [[0.19, 0.17], [0.19, -0.17], [-0.19, 0.17], [-0.19, -0.17]])
    assert ROBOT.base.wheel_radius == 0.05
    a = math.atan2(0.19, 0.17)                        # 0.8411 rad
    v = 0.5 * math.hypot(0.19, 0.17) / 0.05           # 2.5495 rad/s
    np.testing.assert_allclose(world.wheel_targets[0], [-a, a, a, -a], atol=1e-12)
    np.testing.assert_allclose(world.wheel_targets[1], [-v, v, -v, v], rtol=1e-12)
    np.testing.assert_allclose(steer, [-a, a, a, -a], atol=0.01)
    np.testing.assert_allclose(speed, [-v, v, -v, v], rtol=0.03)
    assert_hand_matches_fk(world, kin)


def test_combined_twist_and_read_out(world, kin):
    world.reset()
    hold = ArmHold(world)
    twist = np.array([0.3, 0.2, 0.5])
    drive(world, twist, 1.5, hold)
    s = world.state()
    np.testing.assert_allclose(s.base_vel, twist, atol=0.01)
    steer, speed = world.wheel_state()
    # By hand: wheel (hx, hy) moves at (vx - w hy, vy + w hx) = (0.3 -+ 0.085, 0.2 +- 0.095):
    # FL (0.215, 0.295), FR (0.385, 0.295), RL (0.215, 0.105), RR (0.385, 0.105) m/s, all
    # forward, so no wheel folds; steer = atan2(vy_i, vx_i), speed = |v_i| / 0.05.
    contact = np.array([[0.215, 0.295], [0.385, 0.295], [0.215, 0.105], [0.385, 0.105]])
    np.testing.assert_allclose(steer, np.arctan2(contact[:, 1], contact[:, 0]), atol=0.01)
    np.testing.assert_allclose(speed, np.hypot(contact[:, 0], contact[:, 1]) / 0.05, rtol=0.03)
    # Odometry from the measured wheels agrees with the body read-out.
    np.testing.assert_allclose(SW.wheels_to_twist(steer, speed), twist, atol=0.01)
    assert_hand_matches_fk(world, kin)
    # Limits: an over-fast command is clipped to 0.5 m/s.
    drive(world, (2.0, 0.0, 0.0), 1.0, hold)
    assert world.state().base_vel[0] == pytest.approx(0.5, abs=0.02)
    assert world.twist_clip_count >= 1
    # Stop: the base comes to rest.
    drive(world, (0.0, 0.0, 0.0), 0.5, hold)
    np.testing.assert_allclose(world.state().base_vel, 0.0, atol=0.005)


def test_gravity_compensation_holds_arm_on_base(world):
    world.reset()
    model = world.dynamics_model()
    p0 = world.ee_pose()[0]
    for _ in range(2000):
        q, qd = world.joint_state()
        world.step(model.bias(q, qd))
    drift = np.linalg.norm(world.ee_pose()[0] - p0)
    print(f'mobile gravity hold: hand drift after 2 s = {drift:.2e} m')
    assert drift < 1e-3


def test_initial_base_pose_from_config(kin):
    w = World(SimConfig(robot='mobile', initial_base=[1.0, -0.5, 0.7], arm_mount=list(MOUNT)))
    try:
        np.testing.assert_allclose(w.state().base, (1.0, -0.5, 0.7), atol=1e-9)
        assert_hand_matches_fk(w, kin, tol=1e-6)
        # A push on the base link itself is accepted (the base is the root link).
        w.push('base_link', (0.0, 0.0, -100.0), duration=0.01)
        for _ in range(20):
            w.step(w.hold_torque())
        assert abs(w.base_pose()[0][2]) < 1e-3
        w.reset()
        np.testing.assert_allclose(w.state().base, (1.0, -0.5, 0.7), atol=1e-9)
    finally:
        w.close()


def test_realtime_capacity_is_reported():
    """The per-step loop's speed, printed only (timing on a shared 2-core machine is noisy)."""
    from hmppi_ros.sim.bench import realtime_factor
    r = realtime_factor('mobile', seconds=0.5, repeats=1)
    print(f"mobile world, gravity comp each step: {r['best']:.1f}x real time (wall), "
          f"{r['cpu_best']:.1f}x per CPU second")
    assert r['steps'] == 500 and r['clip_count'] == 0


def test_bad_twist_is_rejected_before_anything_is_applied(world):
    world.reset()
    steps = world.steps
    for bad in ((0.1, float('nan'), 0.0), (0.1, 0.2)):
        with pytest.raises(ValueError):
            world.step(np.zeros(7), bad)
    assert world.steps == steps and world.clip_count == 0
    np.testing.assert_array_equal(world.wheel_targets[1], 0.0)


def test_wheels_keep_their_side_when_a_sideways_command_wobbles():
    """Across +-90 degrees the map keeps the nearest equivalent steer angle (hysteresis)."""
    steer, speed = SW.twist_to_wheels((0.002, 0.3, 0.0))
    np.testing.assert_allclose(steer, math.atan2(0.3, 0.002))
    # The direction wobbles just past 90 degrees: folding into [-pi/2, pi/2] would turn every
    # wheel by half a turn to -1.56 rad; the nearest equivalent stays at +1.58 rad.
    steer2, speed2 = SW.twist_to_wheels((-0.002, 0.3, 0.0), steer)
    np.testing.assert_allclose(steer2, math.atan2(0.3, -0.002))
    assert np.all(speed2 > 0)
    np.testing.assert_allclose(SW.wheels_to_twist(steer2, speed2), (-0.002, 0.3, 0.0),
                               atol=1e-12)
    # Beyond the steer range the wheel folds back and spins backwards.
    steer3, speed3 = SW.twist_to_wheels((-0.3, 0.05, 0.0), steer2)
    assert np.all(np.abs(steer3) <= wh.STEER_LIMIT) and np.all(speed3 < 0)
    np.testing.assert_allclose(SW.wheels_to_twist(steer3, speed3), (-0.3, 0.05, 0.0),
                               atol=1e-12)
