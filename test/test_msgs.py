"""ROS message conversions (no rclpy.init: messages are plain Python objects)."""

import math

from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from std_msgs.msg import Float64MultiArray

from hmppi_ros.core.description import load_robot
from hmppi_ros.core.types import Reference
from hmppi_ros.ros import msgs

PANDA = load_robot('fixed')
MOBILE = load_robot('mobile')
IIWA = load_robot('iiwa')
JOINTS = list(PANDA.joints)


def test_stamp_round_trip():
    for t in (0.0, 0.001, 1.5, 12345.678901):
        s = msgs.to_stamp(t)
        assert 0 <= s.nanosec < 1_000_000_000
        assert msgs.to_sec(s) == pytest.approx(t, abs=1e-9)
    d = msgs.to_duration(0.25)
    assert (d.sec, d.nanosec) == (0, 250_000_000)


def test_rotations():
    np.testing.assert_allclose(msgs.rpy_to_quat(math.pi, 0.0, 0.0), [1, 0, 0, 0], atol=1e-12)
    for yaw in (-3.0, -0.5, 0.0, 1.2, 3.1):
        assert msgs.quat_to_yaw(msgs.yaw_to_quat(yaw)) == pytest.approx(yaw)
        assert msgs.quat_to_yaw(msgs.rpy_to_quat(0.0, 0.0, yaw)) == pytest.approx(yaw)
    q = msgs.rpy_to_quat(0.3, -0.2, 0.1)
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert msgs.quat_angle(q, q) == pytest.approx(0.0, abs=1e-6)
    assert msgs.quat_angle(q, -q) == pytest.approx(0.0, abs=1e-6)  # same rotation
    assert msgs.quat_angle([0, 0, 0, 1], msgs.yaw_to_quat(0.7)) == pytest.approx(0.7)


def test_check_goal_rejects_non_finite_and_normalises():
    with pytest.raises(ValueError, match='non-finite'):
        msgs.check_goal([0.5, math.nan, 0.4], [1, 0, 0, 0])
    with pytest.raises(ValueError, match='non-finite'):
        msgs.check_goal([0.5, 0.0, 0.4], [math.inf, 0, 0, 0])
    with pytest.raises(ValueError, match='zero quaternion'):
        msgs.check_goal([0.5, 0.0, 0.4], [0, 0, 0, 0])
    p, q, note = msgs.check_goal([0.5, 0.0, 0.4], [2.0, 0, 0, 0])
    np.testing.assert_allclose(q, [1, 0, 0, 0])
    assert 'normalised' in note
    _, _, note = msgs.check_goal([0.5, 0.0, 0.4], [1.0, 0, 0, 0])
    assert note is None


def test_joint_state_round_trip_and_reorder():
    q = np.arange(7) * 0.1
    qd = -np.arange(7) * 0.01
    tau = np.arange(7) * 1.0
    m = msgs.joint_state(msgs.to_stamp(2.5), q, qd, tau, JOINTS)
    assert list(m.name) == JOINTS
    assert len(m.position) == len(m.velocity) == len(m.effort) == 7
    q2, qd2, tau2 = msgs.joint_state_arrays(m, JOINTS)
    np.testing.assert_allclose(q2, q)
    np.testing.assert_allclose(qd2, qd)
    np.testing.assert_allclose(tau2, tau)
    # A driver may publish extra joints in any order: match by name.
    m.name = ['extra_joint'] + list(reversed(JOINTS))
    m.position = [9.0] + list(reversed(q.tolist()))
    m.velocity = []
    m.effort = []
    q3, qd3, _ = msgs.joint_state_arrays(m, JOINTS)
    np.testing.assert_allclose(q3, q)
    np.testing.assert_allclose(qd3, 0.0)
    st = msgs.robot_state(m, names=JOINTS)
    assert st.time == pytest.approx(2.5) and st.base is None
    # No names: every joint, in the message's order.
    np.testing.assert_allclose(msgs.joint_state_arrays(m)[0], [9.0] + list(reversed(q)))
    m.name = JOINTS[:6]
    m.position = q[:6].tolist()
    with pytest.raises(ValueError, match=r"lacks \['panda_joint7'\]"):
        msgs.joint_state_arrays(m, JOINTS)


def test_joint_state_carries_the_robots_own_names():
    m = msgs.joint_state(msgs.to_stamp(1.0), np.zeros(7), np.zeros(7), np.zeros(7), IIWA.joints)
    assert list(m.name) == [f'lbr_iiwa_joint_{i}' for i in range(1, 8)]
    with pytest.raises(ValueError, match='lacks'):
        msgs.joint_state_arrays(m, JOINTS)


def test_pose_and_odometry():
    stamp = msgs.to_stamp(1.0)
    m = msgs.pose_stamped(stamp, [0.1, 0.2, 0.3], [0, 0, 0, 1])
    assert m.header.frame_id == 'world'
    p, q = msgs.pose_arrays(m)
    np.testing.assert_allclose(p, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(q, [0, 0, 0, 1])
    o = msgs.odometry(stamp, [1.0, -2.0, 0.5], [0.3, 0.1, -0.2])
    assert (o.header.frame_id, o.child_frame_id) == ('odom', 'base_link')
    base, vel = msgs.odometry_arrays(o)
    np.testing.assert_allclose(base, [1.0, -2.0, 0.5])
    np.testing.assert_allclose(vel, [0.3, 0.1, -0.2])
    st = msgs.robot_state(msgs.joint_state(stamp, np.zeros(7), np.zeros(7), np.zeros(7), JOINTS),
                          o, JOINTS)
    np.testing.assert_allclose(st.base, base)
    np.testing.assert_allclose(msgs.twist_array(msgs.twist([0.1, 0.2, 0.3])), [0.1, 0.2, 0.3])


def test_wrench_arrays():
    w = WrenchStamped()
    w.header.frame_id = 'panda_link5'
    w.wrench.force.z = -10.0
    w.wrench.torque.x = 1.0
    link, f, t = msgs.wrench_arrays(w)
    assert link == 'panda_link5'
    np.testing.assert_allclose(f, [0, 0, -10])
    np.testing.assert_allclose(t, [1, 0, 0])


def test_effort_command_validation():
    np.testing.assert_allclose(msgs.effort_command(msgs.float64_array(np.ones(7)), 7), 1.0)
    with pytest.raises(ValueError, match='expected 7 torques, got 6'):
        msgs.effort_command(msgs.float64_array(np.ones(6)), 7)
    bad = Float64MultiArray()
    bad.data = [0.0] * 6 + [math.nan]
    with pytest.raises(ValueError, match='non-finite'):
        msgs.effort_command(bad, 7)


def _reference(mobile, t0=3.0, n=5):
    times = t0 + np.array([0.0, 0.02, 0.04, 0.1, 0.3])[:n]
    q = np.linspace(0, 1, n)[:, None] * np.ones(7)
    qd = np.ones((n, 7)) * 0.5
    qdd = np.ones((n, 7)) * 0.1
    base = base_vel = None
    if mobile:
        base = np.stack([np.linspace(0, 0.2, n), np.zeros(n), np.linspace(0.5, 0.7, n)], 1)
        base_vel = np.tile([0.3, 0.1, 0.2], (n, 1))
    return Reference(times, q, qd, qdd, base, base_vel)


@pytest.mark.parametrize('mobile', [False, True])
def test_reference_round_trip(mobile):
    ref = _reference(mobile)
    robot = MOBILE if mobile else PANDA
    m = msgs.reference_to_trajectory(ref, robot.joints, robot.base_joint_names)
    n_joints = 10 if mobile else 7
    assert len(m.joint_names) == n_joints
    assert m.joint_names[:7] == JOINTS
    if mobile:
        assert m.joint_names[7:] == ['base_x', 'base_y', 'base_yaw']
    assert msgs.to_sec(m.header.stamp) == pytest.approx(ref.times[0])
    assert msgs.to_sec(m.points[0].time_from_start) == 0.0
    for pt in m.points:
        assert len(pt.positions) == len(pt.velocities) == len(pt.accelerations) == n_joints
    back = msgs.trajectory_to_reference(m, robot.joints, robot.base_joint_names)
    np.testing.assert_allclose(back.times, ref.times, atol=1e-9)
    np.testing.assert_allclose(back.q, ref.q)
    np.testing.assert_allclose(back.qd, ref.qd)
    np.testing.assert_allclose(back.qdd, ref.qdd)
    if mobile:
        np.testing.assert_allclose(back.base, ref.base)
        np.testing.assert_allclose(back.base_vel, ref.base_vel, atol=1e-12)
        # In the message, base velocities are world-frame pose rates: vx rotated by yaw.
        yaw = ref.base[0, 2]
        vx, vy = ref.base_vel[0, :2]
        assert m.points[0].velocities[7] == pytest.approx(math.cos(yaw) * vx
                                                          - math.sin(yaw) * vy)
    else:
        assert back.base is None


def test_trajectory_validation():
    def traj():
        return msgs.reference_to_trajectory(_reference(False), JOINTS)

    m = traj()
    m.points[2].time_from_start = m.points[1].time_from_start
    with pytest.raises(ValueError, match='increase'):
        msgs.trajectory_to_reference(m, JOINTS)
    m = traj()
    m.points[1].positions = [0.0] * 6
    with pytest.raises(ValueError, match='6 positions'):
        msgs.trajectory_to_reference(m, JOINTS)
    m = traj()
    m.joint_names = ['a'] * 7
    with pytest.raises(ValueError, match='lacks'):
        msgs.trajectory_to_reference(m, JOINTS)
    m = traj()
    m.points = []
    with pytest.raises(ValueError, match='no points'):
        msgs.trajectory_to_reference(m, JOINTS)
    # A mobile reader needs the base joints; another robot's joints are not ours.
    with pytest.raises(ValueError, match=r"lacks \['base_x', 'base_y', 'base_yaw'\]"):
        msgs.trajectory_to_reference(traj(), JOINTS, MOBILE.base_joint_names)
    with pytest.raises(ValueError, match='lbr_iiwa_joint_1'):
        msgs.trajectory_to_reference(traj(), IIWA.joints)
    with pytest.raises(ValueError, match='reference has 7 joints, names 6'):
        msgs.reference_to_trajectory(_reference(False), JOINTS[:6])
    with pytest.raises(ValueError, match='needs ref.base'):
        msgs.reference_to_trajectory(_reference(False), JOINTS, MOBILE.base_joint_names)


def test_diagnostics_round_trip():
    st = msgs.diagnostic_status('hmppi_planner: planning',
                                {'rate_hz': 9.87654321, 'goal_reached': True, 'mode': 'x',
                                 'goal_position': np.array([0.5, 0.2, 0.4]), 'n': 3},
                                level='warn', message='hi')
    arr = msgs.diagnostic_array(msgs.to_stamp(1.0), [st])
    d = msgs.diagnostics_dict(arr)['hmppi_planner: planning']
    assert d['rate_hz'] == pytest.approx(9.87654, rel=1e-5)
    assert d['goal_reached'] is True
    assert d['mode'] == 'x'
    assert d['goal_position'] == pytest.approx([0.5, 0.2, 0.4])
    assert d['n'] == 3.0
    assert d['_level'] == 1 and d['_message'] == 'hi'
