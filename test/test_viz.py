"""Visualisation builders (hmppi_ros.ros.viz): colours, URIs, Path and MarkerArray round trips.

No rclpy.init: message classes are plain Python objects until published.
"""

import numpy as np
import pytest
from visualization_msgs.msg import Marker

from hmppi_ros.ros import msgs, viz


def test_cost_colors_by_rank_cheapest_green_dearest_red():
    # Ranks, not values: one huge outlier must not squash the others into one colour.
    c = viz.cost_colors([3.0, 1.0, 1e9, 2.0])
    assert np.allclose(c[1], viz.CHEAP_RGB)
    assert np.allclose(c[2], viz.DEAR_RGB)
    # 3.0 is the third of four: two thirds of the way from cheap to dear.
    assert np.allclose(c[0], viz.CHEAP_RGB + 2.0 / 3.0 * (viz.DEAR_RGB - viz.CHEAP_RGB))
    assert np.allclose(c[3], viz.CHEAP_RGB + 1.0 / 3.0 * (viz.DEAR_RGB - viz.CHEAP_RGB))


def test_cost_colors_non_finite_is_dearest_and_empty_is_empty():
    c = viz.cost_colors([np.nan, 5.0, np.inf])
    assert np.allclose(c[1], viz.CHEAP_RGB)
    assert np.allclose(c[0], viz.CHEAP_RGB + 0.5 * (viz.DEAR_RGB - viz.CHEAP_RGB))
    assert np.allclose(c[2], viz.DEAR_RGB)
    assert viz.cost_colors([]).shape == (0, 3)
    assert np.allclose(viz.cost_colors([7.0]), [viz.CHEAP_RGB])


def test_file_uris_only_touch_absolute_mesh_paths():
    text = ('<robot><link name="a"><visual><geometry><mesh filename="/abs/m.obj" scale="1 1 1"/>'
            '</geometry></visual><collision><geometry><mesh filename="meshes/c.obj"/>'
            '</geometry></collision></link><link name="b"><visual><geometry>'
            '<mesh filename="package://p/x.stl"/></geometry></visual></link></robot>')
    out = viz.file_uris(text)
    assert 'filename="file:///abs/m.obj"' in out
    assert 'filename="meshes/c.obj"' in out
    assert 'filename="package://p/x.stl"' in out
    assert viz.file_uris(out) == out   # idempotent


def test_cost_share_values_prefix_the_terms():
    assert viz.cost_share_values({'pose': 0.75, 'stop': 0.25}) == {
        'cost_share_pose': 0.75, 'cost_share_stop': 0.25}
    assert viz.cost_share_values(None) == {}


def test_path_round_trip_with_orientations_and_knot_stamps():
    pos = np.array([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [0.7, 0.8, 0.9]])
    rot = np.stack([np.eye(3), np.diag([1.0, -1.0, -1.0]), np.eye(3)])
    m = viz.path_msg(msgs.to_stamp(2.0), pos, rotations=rot, times=[2.0, 2.5, 3.25])
    assert m.header.frame_id == 'world'
    assert np.allclose(viz.path_positions(m), pos)
    q = m.poses[1].pose.orientation
    # diag(1, -1, -1) is a half turn about x: quaternion (1, 0, 0, 0) up to sign.
    assert np.allclose(np.abs([q.x, q.y, q.z, q.w]), [1.0, 0.0, 0.0, 0.0], atol=1e-9)
    assert m.poses[0].pose.orientation.w == pytest.approx(1.0)
    assert [msgs.to_sec(p.header.stamp) for p in m.poses] == [2.0, 2.5, 3.25]


def test_rollout_markers_are_deleteall_then_one_strip_per_rollout():
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(4, 6, 3))
    costs = np.array([4.0, 1.0, 3.0, 2.0])
    ma = viz.rollout_markers(msgs.to_stamp(1.0), pos, costs)
    assert ma.markers[0].action == Marker.DELETEALL
    strips = ma.markers[1:]
    assert [m.type for m in strips] == [Marker.LINE_STRIP] * 4
    assert [m.id for m in strips] == [0, 1, 2, 3]
    assert all(len(m.points) == 6 and m.header.frame_id == 'world' for m in strips)
    pts, rgb = viz.marker_lines(ma)
    assert np.allclose(pts, pos)
    assert np.allclose(rgb[1], viz.CHEAP_RGB) and np.allclose(rgb[0], viz.DEAR_RGB)


def test_marker_lines_and_arrows_of_empty_and_mixed_arrays():
    pts, rgb = viz.marker_lines(viz.arrow_markers(msgs.to_stamp(0.0), []))
    assert pts.shape == (0, 2, 3) and rgb.shape == (0, 3)
    ma = viz.arrow_markers(msgs.to_stamp(0.0), [((0, 0, 1), (0.4, 0, 1)), ((1, 1, 1), (1, 1, 2))])
    a, b = viz.marker_arrows(ma)
    assert np.allclose(a, [[0, 0, 1], [1, 1, 1]]) and np.allclose(b, [[0.4, 0, 1], [1, 1, 2]])
    # Head length a quarter of the arrow: 0.1 m for the 0.4 m arrow.
    assert ma.markers[1].scale.z == pytest.approx(0.1)
    assert viz.marker_lines(ma)[0].shape == (0, 2, 3)
