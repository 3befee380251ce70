"""hmppi_sim alone: bad commands are dropped, ~/apply_wrench holds a wrench until zeroed,
~/push refuses what its limits forbid, ~/reset restores the start, SIGTERM exits cleanly.

A real process in an isolated ROS_DOMAIN_ID (HMPPI_TEST_DOMAINS, default 95-101),
localhost discovery; waits are on messages, never fixed sleeps.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from conftest import latest_status
from hmppi_ros.core.description import load_robot
from hmppi_ros.ros import base_node as bn
from hmppi_ros.ros import msgs

pytestmark = pytest.mark.ros
ROBOT = load_robot('fixed')


def sim_diag(arrays):
    return latest_status(arrays, 'hmppi_sim: physics')


def call(obs, s, client, timeout=20):
    assert client.wait_for_service(timeout_sec=timeout)
    fut = client.call_async(Trigger.Request())
    assert obs.spin_until(fut.done, timeout, s)
    return fut.result()


def set_params(obs, s, pc, params):
    fut = pc.set_parameters(params)
    assert obs.spin_until(fut.done, 20, s)
    return [r.successful for r in fut.result().results]


def test_sim_inputs_and_services(sim):
    s, obs = sim
    poses = obs.watch('/ee_pose', PoseStamped, keep=5000)
    states = obs.watch('/joint_states', JointState, keep=10)
    diags = obs.watch('/diagnostics', DiagnosticArray, keep=50)
    cmd = obs.node.create_publisher(Float64MultiArray, 'effort_controller/commands',
                                    bn.QOS_RELIABLE)
    wrench = obs.node.create_publisher(WrenchStamped, '/hmppi_sim/apply_wrench',
                                       bn.QOS_RELIABLE)
    assert obs.spin_until(lambda: poses and states and sim_diag(diags) is not None
                          and cmd.get_subscription_count() > 0
                          and wrench.get_subscription_count() > 0, 60, s), s.logs()
    d = sim_diag(diags)
    assert d['holding'] is True  # no controller: the sim holds the arm itself
    assert list(states[-1].name) == list(ROBOT.joints)
    np.testing.assert_allclose(msgs.joint_state_arrays(states[-1])[0], ROBOT.ready_q, atol=1e-3)

    # Malformed torque commands are dropped, counted and warned about. The sim reads commands
    # best effort, so the first samples can precede the match on its side: keep sending.
    bad = Float64MultiArray()
    n = ROBOT.n_joints
    bad.data = [0.0] * (n - 1) + [math.nan]
    last = [0.0]

    def dropped_both():
        if time.monotonic() - last[0] > 0.1:
            cmd.publish(msgs.float64_array([0.0] * (n - 1)))
            cmd.publish(bad)
            last[0] = time.monotonic()
        return sim_diag(diags)['dropped_commands'] >= 2
    assert obs.spin_until(dropped_both, 15, s), sim_diag(diags)
    assert 'dropped effort_controller/commands' in s.log_tail('sim', 50)

    # A persistent wrench moves the (only gravity-compensated) hand until it is zeroed.
    z0 = msgs.pose_arrays(poses[-1])[0][2]
    w = WrenchStamped()
    w.header.frame_id = ROBOT.ee_link
    w.wrench.force.z = -20.0
    wrench.publish(w)
    assert obs.spin_until(lambda: msgs.pose_arrays(poses[-1])[0][2] < z0 - 0.03, 10, s), \
        f'hand did not move under the wrench\n{s.logs()}'
    wrench.publish(WrenchStamped())  # zero: cleared (empty frame_id = push.link)
    assert obs.spin_until(lambda: 'cleared' in s.log_tail('sim', 5), 10, s), s.logs()

    # ~/push refuses what max_push_force / max_push_duration forbid, with the reason.
    pc = AsyncParameterClient(obs.node, '/hmppi_sim')
    assert pc.wait_for_services(timeout_sec=20)
    push = obs.node.create_client(Trigger, '/hmppi_sim/push')
    assert all(set_params(obs, s, pc, [Parameter('push.duration', Parameter.Type.DOUBLE, 9.0)]))
    r = call(obs, s, push)
    assert not r.success and 'max_push_duration' in r.message
    assert all(set_params(obs, s, pc, [Parameter('push.duration', Parameter.Type.DOUBLE, -1.0)]))
    r = call(obs, s, push)
    assert not r.success and 'continuous' in r.message
    assert all(set_params(obs, s, pc, [Parameter('push.link', Parameter.Type.STRING, 'nope')]))
    assert all(set_params(obs, s, pc, [Parameter('push.duration', Parameter.Type.DOUBLE, 0.1)]))
    r = call(obs, s, push)
    assert not r.success and 'unknown link' in r.message
    assert set_params(obs, s, pc, [Parameter('physics_rate', Parameter.Type.DOUBLE, 500.0)]) \
        == [False]  # read-only

    # ~/reset restores the initial state.
    t_before = msgs.to_sec(states[-1].header.stamp)
    r = call(obs, s, obs.node.create_client(Trigger, '/hmppi_sim/reset'))
    assert r.success, r.message
    # The clock kept counting forward (states queued before the reset may still arrive).
    def at_start():
        q = msgs.joint_state_arrays(states[-1])[0]
        return np.allclose(q, ROBOT.ready_q, atol=1e-3)
    assert obs.spin_until(at_start, 10, s), msgs.joint_state_arrays(states[-1])[0]
    assert msgs.to_sec(states[-1].header.stamp) > t_before
