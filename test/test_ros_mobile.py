"""Mobile base stack: odom and cmd_vel flow with the right types and frames, the reference
carries the base joints, and the base drives towards a goal outside the arm's reach.

Real processes in an isolated ROS_DOMAIN_ID (95-101), localhost discovery; waits are on
messages, never fixed sleeps.
"""

import math
import os

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from hmppi_ros.ros import msgs
from hmppi_ros.core.config import config_path
from hmppi_ros.stack.launch import Observer, Stack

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


def exclude_ids():
    env = os.environ.get('ROS_DOMAIN_ID')
    return [int(env)] if env and env.isdigit() else []


def type_name(cls):
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


def test_mobile_topics_and_base_motion(tmp_path):
    s = Stack(config_path('mobile'), tmp_path, domain_range=(95, 101), exclude=exclude_ids())
    s.start()
    obs = Observer(s.domain_id)
    try:
        seen = {t: obs.watch(t, cls, keep=500) for t, cls in TOPICS.items()}

        def diag():
            out = {}
            for a in seen['/diagnostics']:
                out.update(msgs.diagnostics_dict(a))
            return out

        assert obs.spin_until(lambda: all(len(seen[t]) >= 3 for t in TOPICS) and
                              len(diag()) >= 3, 90, s), \
            ', '.join(f'{t}: {len(v)}' for t, v in seen.items()) + '\n' + s.logs()
        types = dict(obs.node.get_topic_names_and_types())
        for t, cls in TOPICS.items():
            assert types.get(t) == [type_name(cls)], (t, types.get(t))

        odom = seen['/odom'][-1]
        assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'base_link')
        ref = seen['/reference_trajectory'][-1]
        assert list(ref.joint_names) == msgs.ARM_JOINTS + msgs.BASE_JOINTS
        for pt in ref.points:
            assert len(pt.positions) == len(pt.velocities) == len(pt.accelerations) == 10
        assert len(seen['/effort_controller/commands'][-1].data) == 7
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
    finally:
        obs.close()
        codes = s.stop()
    assert codes == {'sim': 0, 'planner': 0, 'controller': 0}, f'{codes}\n{s.logs()}'
