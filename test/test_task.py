"""Task files (DESIGN §7): parsing, clear errors, path geometry and the reference timing."""

import math

import numpy as np
import pytest
import yaml

from hmppi_ros.core.task import (load_tasks, parse_task, PathGeometry, SpeedProfile,
                                 task_path, TaskFileError)

GOOD = {
    'name': 'stroke', 'robot': 'fixed',
    'table': {'position': [0.55, 0.0], 'size': [0.6, 1.0], 'height': 0.2},
    'path': [[0.45, -0.15], [0.45, 0.15]], 'force': 10.0, 'speed': 0.05,
}


def _task(**changes):
    d = yaml.safe_load(yaml.safe_dump(GOOD))
    for k, v in changes.items():
        if v is None:
            d.pop(k)
        else:
            d[k] = v
    return d


def _write(tmp_path, data, name='t.yaml'):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def test_builtin_tasks_load_with_their_geometry():
    stroke = load_tasks(task_path('stroke_30cm'))[0]
    assert stroke.robot == 'fixed' and stroke.force == 10.0 and stroke.speed == 0.05
    assert stroke.geometry.length == pytest.approx(0.30)
    assert stroke.table.height == 0.2
    zigzag = load_tasks(task_path('zigzag_20cm'))[0]
    pts = zigzag.path
    assert np.ptp(pts[:, 0]) == pytest.approx(0.2) and np.ptp(pts[:, 1]) == pytest.approx(0.2)
    mobile = load_tasks(task_path('stroke_1m5'))[0]
    assert mobile.robot == 'mobile' and mobile.geometry.length == pytest.approx(1.5)


def test_a_task_file_round_trips_and_pushes_are_sorted(tmp_path):
    d = _task(pushes=[{'time': 5.0, 'force': [0, 20, 0]},
                      {'time': 2.0, 'force': [0, -20, 0], 'duration': 0.1, 'link': 'hand'}])
    tasks = load_tasks(_write(tmp_path, [d]))
    t = tasks[0]
    assert [p.time for p in t.pushes] == [2.0, 5.0]
    assert t.pushes[0].link == 'hand' and t.pushes[1].link is None    # None: the ee_link
    assert t.pushes[1].duration == 0.2
    again = load_tasks(_write(tmp_path, [t.to_dict()], 'again.yaml'))[0]
    assert np.array_equal(again.path, t.path) and again.timeout == t.timeout


def test_default_timeout_covers_the_stroke():
    t = parse_task(_task())
    # 0.3 m at 0.05 m/s with 0.1 m/s^2 ramps takes 6.5 s; 20 s for approach and descent.
    assert t.timeout == 27.0


@pytest.mark.parametrize('changes, words', [
    ({'forse': 10.0}, ['unknown key', 'forse', 'allowed']),
    ({'force': None}, ['missing key', 'force']),
    ({'force': -1.0}, ['force must be > 0']),
    ({'force': 'ten'}, ['force must be a finite number']),
    ({'speed': 0.0}, ['speed must be > 0']),
    ({'path': [[0.45, 0.0]]}, ['at least 2']),
    ({'path': [[0.45, 0.0], [0.45, 0.0]]}, ['path[0] and path[1] coincide']),
    ({'path': [[0.45, 0.0], [0.45, 0.6]]}, ['path[1]', 'not on the table']),
    ({'path': [[0.45, 0.0], [0.45]]}, ['path[1] must be a list of 2 numbers']),
    ({'table': {'position': [0.5, 0.0], 'size': [0.6, 1.0]}}, ['table', 'missing', 'height']),
    ({'table': {'position': [0.5, 0.0], 'size': [0.6, -1.0], 'height': 0.2}},
     ['size must be positive']),
    ({'pushes': [{'time': 1.0}]}, ['pushes[0]', 'missing', 'force']),
    ({'pushes': [{'time': 1.0, 'force': [0, 1]}]}, ['pushes[0]', 'force must be a list of 3']),
    ({'orientation': [0, 0, 0, 0]}, ['zero quaternion']),
])
def test_bad_tasks_name_the_task_and_the_key(changes, words):
    with pytest.raises(TaskFileError) as e:
        parse_task(_task(**changes), 'f.yaml: task 0')
    msg = str(e.value)
    assert msg.startswith('f.yaml: task 0')
    for w in words:
        assert w in msg, msg


def test_file_level_errors(tmp_path):
    with pytest.raises(TaskFileError, match='duplicate task name'):
        load_tasks(_write(tmp_path, [_task(), _task()]))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('- name: [unclosed\n')
    with pytest.raises(TaskFileError, match='not valid YAML'):
        load_tasks(bad)
    with pytest.raises(TaskFileError, match='non-empty list'):
        load_tasks(_write(tmp_path, [], 'empty.yaml'))
    with pytest.raises(TaskFileError, match='cannot read'):
        load_tasks(tmp_path / 'missing.yaml')
    with pytest.raises(TaskFileError, match='robot must be one of fixed, mobile'):
        load_tasks(_write(tmp_path, [_task(robot='crane')], 'r.yaml'), robots=('fixed', 'mobile'))
    with pytest.raises(TaskFileError, match='built-in: .*stroke_30cm'):
        task_path('no_such_task')


def test_path_geometry_of_an_l_shape():
    g = PathGeometry([[0.0, 0.0], [0.2, 0.0], [0.2, 0.1]])
    assert g.length == pytest.approx(0.3)
    assert np.allclose(g.point_at(0.25), [0.2, 0.05])
    assert np.allclose(g.point_at([-1.0, 0.1, 9.0]), [[0.0, 0.0], [0.1, 0.0], [0.2, 0.1]])
    assert np.allclose(g.tangent_at(0.1), [1.0, 0.0])
    assert np.allclose(g.tangent_at(0.25), [0.0, 1.0])
    assert np.allclose(g.turn_angles(), [math.pi / 2])
    s, d = g.project([0.1, 0.03])
    assert (s, d) == (pytest.approx(0.1), pytest.approx(0.03))
    s, d = g.project(np.array([[0.25, 0.05], [0.3, 0.2]]))       # second: past the end
    assert np.allclose(s, [0.25, 0.3]) and np.allclose(d, [0.05, math.hypot(0.1, 0.1)])
    lag = g.along_track_error(np.array([[0.08, 0.0]]), np.array([0.1]))
    assert lag == pytest.approx([-0.02])                           # behind the reference


def test_speed_profile_trapezoid_on_a_straight_stroke():
    g = PathGeometry([[0.0, 0.0], [0.3, 0.0]])
    p = SpeedProfile(g, speed=0.05, acceleration=0.1)
    # Ramp 0.5 s over 12.5 mm at each end, 5.5 s of cruise in between.
    assert p.duration == pytest.approx(6.5)
    assert p.arc_at(0.25) == pytest.approx(0.5 * 0.1 * 0.25 ** 2)
    assert p.arc_at(0.5) == pytest.approx(0.0125)
    assert p.arc_at(3.25) == pytest.approx(0.15)
    assert p.arc_at(6.5) == pytest.approx(0.3)
    assert p.arc_at(-1.0) == 0.0 and p.arc_at(99.0) == pytest.approx(0.3)
    v = np.diff(p.arc_at(np.linspace(1.0, 6.0, 11))) / 0.5
    assert np.allclose(v, 0.05)
    assert np.allclose(p.point_at(3.25), [0.15, 0.0])


def test_speed_profile_stops_at_sharp_corners_only():
    sharp = PathGeometry([[0.0, 0.0], [0.1, 0.0], [0.0, 0.01]])     # turns by ~174 deg
    p = SpeedProfile(sharp, 0.05, 0.1, corner_angle=30.0)
    assert len(p.run_length) == 2
    t_corner = p.run_duration[0]
    assert p.arc_at(t_corner) == pytest.approx(0.1)
    eps = 1e-3
    speed = (p.arc_at(t_corner + eps) - p.arc_at(t_corner - eps)) / (2 * eps)
    assert speed < 1e-3                                              # at rest at the corner
    shallow = PathGeometry([[0.0, 0.0], [0.1, 0.0], [0.2, 0.02]])   # turns by ~11 deg
    q = SpeedProfile(shallow, 0.05, 0.1, corner_angle=30.0)
    assert len(q.run_length) == 1
    assert q.duration == pytest.approx(shallow.length / 0.05 + 0.5)


def test_speed_profile_triangle_when_the_run_is_short():
    g = PathGeometry([[0.0, 0.0], [0.01, 0.0]])
    p = SpeedProfile(g, 0.05, 0.1)
    # Cruise is never reached: peak sqrt(a L) = 0.0316 m/s after 0.316 s.
    assert p.duration == pytest.approx(2 * math.sqrt(0.01 / 0.1))
    assert p.arc_at(p.duration / 2) == pytest.approx(0.005)


def test_task_from_text_takes_one_task_for_this_robot():
    from hmppi_ros.core.task import task_from_text
    one = {'name': 'a', 'robot': 'fixed', 'table': {'position': [0.5, 0.0], 'size': [0.4, 0.6],
                                                    'height': 0.2},
           'path': [[0.45, -0.1], [0.45, 0.1]], 'force': 10.0, 'speed': 0.05}
    task = task_from_text(yaml.safe_dump(one), 'fixed')
    assert task.name == 'a' and task.force == 10.0
    # A one-task list is the same task; the round trip through to_dict keeps it.
    again = task_from_text(yaml.safe_dump([task.to_dict()]), 'fixed')
    assert again.path.tolist() == task.path.tolist() and again.table == task.table
    with pytest.raises(TaskFileError, match='one task per message'):
        task_from_text(yaml.safe_dump([one, one]))
    with pytest.raises(TaskFileError, match="this stack runs 'mobile'"):
        task_from_text(yaml.safe_dump(one), 'mobile')
    with pytest.raises(TaskFileError, match='not valid YAML'):
        task_from_text('{a: [1, 2')
    with pytest.raises(TaskFileError, match='mapping'):
        task_from_text('3')
