"""A push mid-motion shows in ee_pose and the goal is still reached; the hmppi CLI against the
running stack (push rejection, echo, goal); clean shutdown of all three nodes.

Real processes in an isolated ROS_DOMAIN_ID (HMPPI_TEST_DOMAINS, default 95-101),
localhost discovery; waits are on messages, never fixed sleeps.
"""

import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_srvs.srv import Trigger

from conftest import latest_status
from hmppi_ros.core.description import load_robot
from hmppi_ros.ros import msgs

pytestmark = pytest.mark.ros
# N, world frame, straight down: twice the shipped default, so the deflection the controller
# allows (about 4 cm in the lock-step runner) stands clear of the trend's error.
PUSH_FORCE = [0.0, 0.0, -60.0]
PUSH_DURATION = 0.2              # s


def planner_diag(arrays):
    return latest_status(arrays, 'hmppi_planner: planning')


def hmppi(stack, *args, timeout=60):
    """Run the hmppi CLI in the stack's domain; return the CompletedProcess."""
    return subprocess.run([sys.executable, '-m', 'hmppi_ros.tools.cli', *args], env=stack.env,
                          capture_output=True, text=True, timeout=timeout)


def wait_future(obs, fut, timeout, stack):
    assert obs.spin_until(fut.done, timeout, stack), 'no answer'
    return fut.result()


def test_push_mid_motion_then_goal_reached(stack):
    s, obs = stack
    poses = obs.watch('/ee_pose', PoseStamped, keep=20000)
    diags = obs.watch('/diagnostics', DiagnosticArray, keep=200)
    assert obs.spin_until(lambda: len(poses) > 0 and planner_diag(diags) is not None, 60, s), \
        s.logs()
    start = msgs.pose_arrays(poses[0])[0]

    # Mid-motion: the hand has left its start but is still far from the goal.
    def moving():
        d = planner_diag(diags)
        p = msgs.pose_arrays(poses[-1])[0]
        return np.linalg.norm(p - start) > 0.02 and d is not None and \
            d['position_error_m'] > 0.03
    assert obs.spin_until(moving, 60, s), 'the arm did not start moving\n' + s.logs()

    pc = AsyncParameterClient(obs.node, '/hmppi_sim')
    assert pc.wait_for_services(timeout_sec=20)
    res = wait_future(obs, pc.set_parameters([
        Parameter('push.force', Parameter.Type.DOUBLE_ARRAY, PUSH_FORCE),
        Parameter('push.duration', Parameter.Type.DOUBLE, PUSH_DURATION)]), 20, s)
    assert all(r.successful for r in res.results), res
    cli = obs.node.create_client(Trigger, '/hmppi_sim/push')
    assert cli.wait_for_service(timeout_sec=20)
    n_before = len(poses)
    t_push = msgs.to_sec(poses[-1].header.stamp)
    reply = wait_future(obs, cli.call_async(Trigger.Request()), 20, s)
    assert reply.success, reply.message
    # push.link is empty in the config: the push acts on the robot's end effector.
    assert f'pushing {load_robot("fixed").ee_link} ' in reply.message

    # Deviation along the push: hand height against its pre-push trend.
    assert obs.spin_until(lambda: msgs.to_sec(poses[-1].header.stamp) > t_push + 1.0, 30, s)
    t = np.array([msgs.to_sec(m.header.stamp) for m in poses])
    z = np.array([msgs.pose_arrays(m)[0][2] for m in poses])
    before = (t > t_push - 0.1) & (t <= t_push)
    vz = np.polyfit(t[before], z[before], 1)[0] if before.sum() > 2 else 0.0
    after = (t > t_push) & (t < t_push + PUSH_DURATION + 0.5)
    trend = z[before][-1] + vz * (t[after] - t[before][-1])
    deviation = float(np.max(trend - z[after]))
    print(f'push deviation along the force: {deviation:.4f} m')
    assert deviation > 0.01, f'push not visible in ee_pose: {deviation:.4f} m down'
    assert len(poses) > n_before

    # ... and the goal is still reached, after the push.
    def reached():
        d = planner_diag(diags)
        return d is not None and d['goal_reached'] is True
    assert obs.spin_until(reached, 90, s), \
        f'goal not reached after the push: {planner_diag(diags)}\n{s.logs()}'
    obs.unwatch('/ee_pose')

    # The CLI against the running stack.
    r = hmppi(s, 'push', '--force', '0', '0', '-500')
    assert r.returncode == 1 and 'exceeds max_push_force' in r.stdout, r.stdout + r.stderr
    r = hmppi(s, 'echo', 'ee_pose', '--count', '1')
    assert r.returncode == 0 and 'frame_id: world' in r.stdout, r.stdout + r.stderr
    r = hmppi(s, 'goal', '0.45', '-0.1', '0.45')
    assert r.returncode == 0 and 'goal sent' in r.stdout, r.stdout + r.stderr

    def new_goal():
        d = planner_diag(diags)
        return d is not None and np.allclose(d['goal_position'], [0.45, -0.1, 0.45])
    assert obs.spin_until(new_goal, 20, s), planner_diag(diags)
