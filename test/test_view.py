"""hmppi view without a browser or ROS: geometry helpers, world files, trails, the robot model.

The CDR readers of the planner's Path and MarkerArray are checked against rclpy's own
deserialisation (skipped without rclpy).

The robot model's own forward kinematics (one frame per joint, updated per actuated joint) is
checked against yourdfpy's, an independent implementation, on the Panda URDF the sim loads.
"""

import io
import math
import struct

import numpy as np
import pytest

from hmppi_ros.tools import view


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_polyline_and_strip_segments():
    seg = view.polyline_segments([[0, 0, 0], [1, 0, 0], [1, 1, 0]])
    assert seg.shape == (2, 2, 3)
    assert np.allclose(seg[1], [[1, 0, 0], [1, 1, 0]])
    assert view.polyline_segments([[0, 0, 0]]).shape == (0, 2, 3)
    pts = np.arange(2 * 3 * 3, dtype=float).reshape(2, 3, 3)
    seg, col = view.strips_segments(pts, [[1.0, 0.0, 0.0], [0.0, 0.5, 0.0]])
    assert seg.shape == (4, 2, 3) and col.shape == (4, 2, 3)
    assert np.allclose(seg[2], pts[1, 0:2])
    assert col.dtype == np.uint8 and col[0, 0].tolist() == [255, 0, 0]
    assert col[3, 1].tolist() == [0, 127, 0]


def test_rotations_agree():
    r = rot_z(0.7) @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float)
    wxyz = view.matrix_to_wxyz(r)
    assert np.isclose(np.linalg.norm(wxyz), 1.0) and wxyz[0] >= 0.0
    xyzw = np.r_[wxyz[1:], wxyz[0]]
    v = np.array([0.3, -0.2, 0.9])
    assert np.allclose(view.quat_rotate(xyzw, v), r @ v)
    assert np.allclose(view.axis_angle_matrix([0, 0, 2.0], 0.7), rot_z(0.7))
    # A half turn (trace -1) takes the other branch of Shepperd's method.
    half = view.matrix_to_wxyz(np.diag([-1.0, 1.0, -1.0]))
    assert np.allclose(np.abs(half), [0, 0, 1, 0])
    assert np.allclose(view.quat_xyzw_to_wxyz([1, 2, 3, 4]), [4, 1, 2, 3])


def test_world_shapes_from_a_world_file():
    data = {'obstacles': [
        {'name': 'post', 'type': 'sphere', 'position': [0.45, 0.0, 0.45], 'radius': 0.06},
        {'name': 'wall', 'type': 'box', 'position': [0.4, 0.15, 0.4], 'size': [0.3, 0.02, 0.5],
         'yaw': 0.5},
        {'name': 'table', 'type': 'box', 'position': [0.55, 0, 0.1], 'size': [0.6, 1, 0.2],
         'contact': 'allowed'}]}
    shapes = view.world_shapes(data)
    assert [s['name'] for s in shapes] == ['post', 'wall', 'table']
    assert shapes[0]['radius'] == 0.06 and shapes[1]['yaw'] == 0.5
    assert shapes[2]['contact'] == 'allowed' and shapes[1]['contact'] == 'collision'


def test_world_shapes_from_a_task_table_and_bad_entries():
    tasks = [{'name': 'stroke', 'table': {'position': [0.55, 0.0], 'size': [0.6, 1.0],
                                          'height': 0.2}}]
    (table,) = view.world_shapes(tasks)
    # The table top is at the height: a box from the floor, centre at half the height.
    assert table['position'] == [0.55, 0.0, 0.1] and table['size'] == [0.6, 1.0, 0.2]
    assert table['contact'] == 'allowed'
    with pytest.raises(ValueError, match='cone'):
        view.world_shapes({'obstacles': [{'name': 'x', 'type': 'cone', 'position': [0, 0, 0]}]})
    with pytest.raises(ValueError, match='position'):
        view.world_shapes({'obstacles': [{'type': 'sphere', 'position': [0, 0], 'radius': 1}]})
    with pytest.raises(ValueError, match='size'):
        view.world_shapes({'obstacles': [{'type': 'box', 'position': [0, 0, 0],
                                          'size': [1, 0, 1]}]})
    assert view.world_shapes(None) == []


def test_trail_spacing_capacity_and_age():
    t = view.Trail(capacity=3, step=0.1)
    assert t.add([0, 0, 0], 0.0)
    assert not t.add([0.05, 0, 0], 0.1)        # closer than the step
    for i in range(1, 5):
        t.add([0.2 * i, 0, 0], float(i))
    assert t.array()[:, 0].tolist() == pytest.approx([0.4, 0.6, 0.8])
    assert not t.add([np.nan, 0, 0], 9.0)
    aged = view.Trail(step=0.0, max_age=1.0)
    for i in range(5):
        aged.add([i, 0, 0], 0.5 * i)
    assert aged.times == [1.0, 1.5, 2.0]
    aged.clear()
    assert aged.array().shape == (0, 3) and aged.changed


def test_mesh_path_resolves_file_and_package_uris(tmp_path):
    assert view.mesh_path('file:///a/b.obj') == '/a/b.obj'
    assert view.mesh_path('/a/b.obj') == '/a/b.obj'
    assert view.mesh_path('package://no_such_pkg_here/m.stl') == 'no_such_pkg_here/m.stl'


class FakeHandle:
    """What RobotModel needs of a viser scene node."""

    def __init__(self, name, position=(0.0, 0.0, 0.0), wxyz=(1.0, 0.0, 0.0, 0.0)):
        self.name = name
        self.position = np.asarray(position, float)
        self.wxyz = np.asarray(wxyz, float)
        self.visible = True

    def remove(self):
        pass


class FakeScene:
    def __init__(self):
        self.nodes = {}

    def add_frame(self, name, show_axes=False, position=(0, 0, 0), wxyz=(1, 0, 0, 0)):
        self.nodes[name] = FakeHandle(name, position, wxyz)
        return self.nodes[name]

    def add_mesh_simple(self, name, vertices, faces, color):
        self.nodes[name] = FakeHandle(name)
        self.nodes[name].color = color
        return self.nodes[name]


def pose_of(scene, path):
    """Compose the nested frames from the root to ``path``: the 4x4 pose under the root."""
    parts = path.strip('/').split('/')
    t = np.eye(4)
    for i in range(2, len(parts) + 1):
        h = scene.nodes['/' + '/'.join(parts[:i])]
        w, x, y, z = h.wxyz
        r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        step = np.eye(4)
        step[:3, :3], step[:3, 3] = r, h.position
        t = t @ step
    return t


def test_robot_model_fk_matches_yourdfpy():
    yourdfpy = pytest.importorskip('yourdfpy')
    from hmppi_ros.ros.viz import file_uris
    from hmppi_ros.sim.assets import robot_urdf_text
    text = file_uris(robot_urdf_text('fixed'))
    scene = FakeScene()
    # Collision meshes: the same tree, loaded in a fraction of the time.
    model = view.RobotModel(scene, text, collision=True)
    assert model.joint_names == [f'panda_joint{i}' for i in range(1, 8)]
    assert len(model.meshes) >= 8
    assert all(max(m.color) <= 215 for m in model.meshes)
    ref = yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=True, load_meshes=False)
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.6, -0.7])
    assert model.update(model.joint_names, q) == 7
    ref.update_cfg(q)
    for link in ('panda_link4', 'panda_hand', 'panda_leftfinger'):
        want = ref.get_transform(link, 'panda_link0')
        got = pose_of(scene, model.paths[link])
        assert np.allclose(got, want, atol=1e-9), link
    # Unknown names are ignored; an unchanged joint is not resent.
    assert model.update(['panda_joint1', 'not_a_joint'], [0.3, 1.0]) == 0
    assert model.update(['panda_joint1'], [0.31]) == 1


def test_robot_model_rejects_a_broken_tree():
    pytest.importorskip('yourdfpy')
    bad = ('<robot name="r"><link name="a"/><link name="b"/><link name="c"/>'
           '<joint name="j" type="fixed"><parent link="b"/><child link="c"/></joint></robot>')
    with pytest.raises(Exception):
        view.RobotModel(FakeScene(), bad, collision=True)


def test_cdr_readers_match_rclpy():
    pytest.importorskip('rclpy')
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import MarkerArray

    from hmppi_ros.ros import msgs, viz
    rng = np.random.default_rng(3)
    stamp = msgs.to_stamp(12.5)
    roll = viz.rollout_markers(stamp, rng.random((5, 7, 3)), rng.random(5))
    # Fields the planner leaves empty, filled here, shift every offset after them.
    roll.markers[2].text = 'odd text'
    roll.markers[3].ns = 'a namespace'
    roll.markers[3].colors = [viz._color((1.0, 0.0, 0.0))]
    roll.markers[4].texture.data = [1, 2, 3]
    roll.markers[4].mesh_file.filename = 'm.stl'
    roll.markers.extend(viz.arrow_markers(stamp, [((0, 0, 0), (1, 2, 3))]).markers)
    data = serialize_message(roll)
    want = viz.marker_lines(deserialize_message(data, MarkerArray))   # float32 colours
    got = view.cdr_marker_lines(data)
    assert got[0].shape == (5, 7, 3)
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
    empty = view.cdr_marker_lines(serialize_message(MarkerArray()))
    assert empty[0].shape == (0, 2, 3)
    path = viz.path_msg(stamp, rng.random((9, 3)), frame_id='wld',
                        rotations=np.tile(np.eye(3), (9, 1, 1)), times=np.arange(9) * 0.1)
    assert np.array_equal(view.cdr_path_positions(serialize_message(path)),
                          viz.path_positions(path))
    assert view.cdr_path_positions(serialize_message(Path())).shape == (0, 3)
    with pytest.raises((ValueError, struct.error)):
        view.cdr_path_positions(serialize_message(path)[:-20])
    with pytest.raises((ValueError, struct.error)):
        view.cdr_marker_lines(serialize_message(path))
