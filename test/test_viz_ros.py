"""RViz-ready topics of a running stack, seen by an outside rclpy client (the test's Observer):
robot_description (latched URDF), hmppi_planner/optimal_trajectory, hmppi_planner/rollouts and
hmppi_controller/desired_state, with the types DESIGN §7 names and consistent contents.
"""

import io

from nav_msgs.msg import Path
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from conftest import type_name
from hmppi_ros.core.description import load_robot
from hmppi_ros.ros import msgs, viz

pytestmark = pytest.mark.ros

TOPICS = {
    '/robot_description': String,
    '/hmppi_planner/optimal_trajectory': Path,
    '/hmppi_planner/rollouts': MarkerArray,
    '/hmppi_controller/desired_state': JointState,
}


def has_rollout_sample():
    from hmppi_ros.core.storm import StormPlanner
    return hasattr(StormPlanner, 'rollout_sample')


def test_visualisation_topics_with_types(start_stack):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped

    from conftest import merged_diagnostics
    robot = load_robot('fixed')
    stack, obs = start_stack('fixed')
    obs.watch('/robot_description', String, qos=viz.QOS_LATCHED)
    for topic in ('/hmppi_planner/optimal_trajectory', '/hmppi_planner/rollouts',
                  '/hmppi_controller/desired_state'):
        obs.watch(topic, TOPICS[topic])
    obs.watch('/ee_pose', PoseStamped)
    obs.watch('/diagnostics', DiagnosticArray, keep=200)
    wanted = [t for t in TOPICS if t != '/hmppi_planner/rollouts' or has_rollout_sample()]
    assert obs.spin_until(lambda: all(len(obs.messages[t]) >= 3 or
                                      (t == '/robot_description' and obs.messages[t])
                                      for t in wanted), 120, stack), \
        {t: len(v) for t, v in obs.messages.items()}
    graph = dict(obs.node.get_topic_names_and_types())
    for topic, cls in TOPICS.items():
        assert graph.get(topic) == [type_name(cls)], (topic, graph.get(topic))

    # The URDF names the robot's joints and its meshes are file:// URIs that exist.
    urdf = obs.messages['/robot_description'][0].data
    for j in robot.joints:
        assert f'name="{j}"' in urdf
    import yourdfpy
    from hmppi_ros.tools.view import mesh_path
    parsed = yourdfpy.URDF.load(io.StringIO(urdf), build_scene_graph=False, load_meshes=False,
                                filename_handler=mesh_path)
    assert set(robot.joints) <= set(parsed.joint_map)

    # The hand path: world frame, one pose per reference knot, starting near the hand.
    path = obs.messages['/hmppi_planner/optimal_trajectory'][-1]
    assert path.header.frame_id == 'world'
    pts = viz.path_positions(path)
    assert pts.shape[0] >= 2 and np.all(np.isfinite(pts))
    stamps = [msgs.to_sec(p.header.stamp) for p in path.poses]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    # The first pose is the hand at the planned-from state: the sim's hand (ee_pose, 100 Hz)
    # within 5 ms of it is at most a few mm away (the arm moves < 0.5 m/s).
    poses = obs.messages['/ee_pose']
    dt, hand = min(((abs(msgs.to_sec(m.header.stamp) - stamps[0]), msgs.pose_arrays(m)[0])
                    for m in poses), key=lambda x: x[0])
    if dt <= 0.006:
        assert np.linalg.norm(pts[0] - hand) < 0.01, (dt, pts[0], hand)

    # eq. 1's desired state: the arm's joints, q and qd and the torque of each.
    ds = obs.messages['/hmppi_controller/desired_state'][-1]
    assert list(ds.name) == list(robot.joints)
    n = robot.n_joints
    assert len(ds.position) == len(ds.velocity) == len(ds.effort) == n
    assert np.all(np.abs(ds.effort) <= np.asarray(robot.tau_max) + 1e-6)

    # Per-cost-term shares of the planner's best sample in /diagnostics, summing to 1.
    assert obs.spin_until(lambda: any(
        k.startswith('cost_share_') for st in merged_diagnostics(obs.messages['/diagnostics'])
        .values() for k in st), 30, stack)
    plan = next(v for k, v in merged_diagnostics(obs.messages['/diagnostics']).items()
                if k.startswith('hmppi_planner'))
    shares = {k: v for k, v in plan.items() if k.startswith('cost_share_')}
    assert len(shares) >= 2 and abs(sum(shares.values()) - 1.0) < 1e-3, shares

    if has_rollout_sample():
        ma = obs.messages['/hmppi_planner/rollouts'][-1]
        strips = [m for m in ma.markers if m.type == Marker.LINE_STRIP]
        assert strips and all(m.header.frame_id == 'world' for m in strips)
        assert len({len(m.points) for m in strips}) == 1
