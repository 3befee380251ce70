"""Mobile base stack: odom and cmd_vel flow with the right types and frames, the reference
carries the base joints, and the base drives towards a goal outside the arm's reach.

Real processes in an isolated ROS_DOMAIN_ID (HMPPI_TEST_DOMAINS, default 95-101), localhost
discovery; waits are on messages, never fixed sleeps.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from conftest import merged_diagnostics, type_name
from hmppi_ros.core.description import load_robot
from hmppi_ros.ros import msgs

pytestmark = pytest.mark.ros

TOPICS = {
    '/clock': Clock,
    '/joint_states': JointState,
    '/odom': Odometry,
    '/ee_pose': PoseStamped,
    '/reference_trajectory': JointTrajectory,
    '/effort_controller/commands': Float64MultiArray,
    '/cmd_vel': Twist,
    '/diagnostics': DiagnosticArray,
}


def test_mobile_topics_and_base_motion(start_stack):
    robot = load_robot('mobile')
    s, obs = start_stack('mobile')
    seen = {t: obs.watch(t, cls, keep=500) for t, cls in TOPICS.items()}

    def diag():
        return merged_diagnostics(seen['/diagnostics'])

    assert obs.spin_until(lambda: all(len(seen[t]) >= 3 for t in TOPICS) and
                          len(diag()) >= 3, 90, s), \
        ', '.join(f'{t}: {len(v)}' for t, v in seen.items()) + '\n' + s.logs()
    types = dict(obs.node.get_topic_names_and_types())
    for t, cls in TOPICS.items():
        assert types.get(t) == [type_name(cls)], (t, types.get(t))

    odom = seen['/odom'][-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'base_link')
    ref = seen['/reference_trajectory'][-1]
    assert list(ref.joint_names) == list(robot.joints) + list(robot.base_joint_names)
    for pt in ref.points:
        assert len(pt.positions) == len(pt.velocities) == len(pt.accelerations) == \
            robot.n_action
    assert list(seen['/joint_states'][-1].name) == list(robot.joints)
    assert len(seen['/effort_controller/commands'][-1].data) == robot.n_joints
    tw = seen['/cmd_vel'][-1]
    assert all(math.isfinite(v) for v in (tw.linear.x, tw.linear.y, tw.angular.z))
    d = diag()
    assert 'goal_reached' in d['hmppi_planner: planning']
    assert 'rate_hz' in d['hmppi_controller: control']
    for t in ('/clock', '/joint_states', '/ee_pose', '/effort_controller/commands'):
        obs.unwatch(t)

    # The default mobile goal (2.0, 0.5, 0.6) is beyond the arm: the base must drive.
    start = msgs.odometry_arrays(seen['/odom'][0])[0]

    def driven():
        base = msgs.odometry_arrays(seen['/odom'][-1])[0]
        return np.linalg.norm(base[:2] - start[:2]) > 0.1
    assert obs.spin_until(driven, 60, s), \
        f'base did not move: {msgs.odometry_arrays(seen["/odom"][-1])[0]}\n{s.logs()}'
    base = msgs.odometry_arrays(seen['/odom'][-1])[0]
    assert base[0] > start[0], 'the base moved away from the goal'
