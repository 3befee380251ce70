"""hmppi view --replay: an MCAP file written by the recorder's sink, played back by ReplaySource
(newest message per topic at the replay time, the description first, loops) and drawn by the
scene loop. No ROS graph: messages are serialised and deserialised with rclpy's serializer.
"""

import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hmppi_ros.ros import msgs, viz
from hmppi_ros.tools import record, view

URDF = '<robot name="r"><link name="a"/></robot>'


def make_recording(path, seconds=2.0):
    """robot_description once, joint_states at 100 Hz, a path at 10 Hz, diagnostics at 1 Hz."""
    sink = record.McapSink(path)
    for topic, t in (('/robot_description', 'std_msgs/msg/String'),
                     ('/joint_states', 'sensor_msgs/msg/JointState'),
                     ('/hmppi_planner/optimal_trajectory', 'nav_msgs/msg/Path'),
                     ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
                     ('/cmd_vel', 'geometry_msgs/msg/Twist')):
        sink.channel(topic, t)
    t0 = 1_000_000_000_000
    sink.write('/robot_description', serialize_message(String(data=URDF)), t0 + 300_000_000)
    for i in range(int(seconds * 100)):
        t = 0.01 * i
        js = msgs.joint_state(msgs.to_stamp(t), [t], [0.0], [0.0], ['j'], msg=JointState())
        sink.write('/joint_states', serialize_message(js), t0 + int(t * 1e9))
        if i % 10 == 0:
            p = viz.path_msg(msgs.to_stamp(t), [[t, 0, 0], [t, 1, 0]])
            sink.write('/hmppi_planner/optimal_trajectory', serialize_message(p),
                       t0 + int(t * 1e9))
        if i % 100 == 0:
            st = msgs.diagnostic_status('hmppi_sim: physics', {'sim_time_s': t,
                                                               'real_time_factor': 1.0})
            sink.write('/diagnostics', serialize_message(
                msgs.diagnostic_array(msgs.to_stamp(t), [st])), t0 + int(t * 1e9))
    sink.close()


def test_replay_gives_the_newest_message_per_topic(tmp_path, monkeypatch):
    path = tmp_path / 'r.mcap'
    make_recording(path)
    src = view.ReplaySource(path, speed=1.0, loop=True)
    assert src.duration == pytest.approx(1.99)
    clock = {'t': 100.0}
    monkeypatch.setattr(view.time, 'monotonic', lambda: clock['t'])
    src.wall0 = 100.0
    clock['t'] = 100.505     # 0.505 s into the file
    snap = src.poll()
    # The description is drawn from the start although it was recorded at 0.3 s.
    assert snap.messages['description'].data == URDF
    assert list(snap.messages['joint_states'].position) == [0.5]
    assert snap.time == 0.5
    assert view.polyline_segments(viz.path_positions(snap.messages['path']))[0][0][0] == 0.5
    assert snap.diagnostics['hmppi_sim: physics']['sim_time_s'] == 0.0
    assert 'replay 0.5 / 2.0 s' in snap.note
    # Nothing new within the same 10 ms: no joint state resent, no description again.
    again = src.poll()
    assert 'joint_states' not in again.messages and 'description' not in again.messages
    clock['t'] = 101.7
    later = src.poll()
    assert list(later.messages['joint_states'].position) == pytest.approx([1.7])
    assert later.diagnostics['hmppi_sim: physics']['sim_time_s'] == 1.0
    # Past the end (+1 s pause) it loops: time goes back to the start.
    clock['t'] = 100.0 + 2.99 + 0.255
    looped = src.poll()
    assert list(looped.messages['joint_states'].position) == [0.25]


def test_replay_refuses_a_file_without_drawable_topics(tmp_path):
    path = tmp_path / 'x.mcap'
    sink = record.McapSink(path)
    sink.channel('/cmd_vel', 'geometry_msgs/msg/Twist')
    sink.close()
    try:
        view.ReplaySource(path)
    except ValueError as exc:
        assert 'no topics the view can draw' in str(exc)
    else:
        raise AssertionError('no error')


class FakeView:
    def __init__(self):
        self.snaps = []

    def apply(self, snap):
        self.snaps.append(snap)


def test_run_loop_paces_and_stops(tmp_path):
    path = tmp_path / 'r.mcap'
    make_recording(path, seconds=1.0)
    src = view.ReplaySource(path)
    fake = FakeView()
    ticks = view.run_loop(src, fake, rate=50.0, stop=lambda: False, duration=0.5)
    # 50 Hz for 0.5 s: about 25 ticks (a loaded machine may lose a few, never gain).
    assert 10 <= ticks <= 27 and len(fake.snaps) == ticks
    assert fake.snaps[0].messages['description'].data == URDF
    stopped = view.run_loop(src, fake, rate=50.0, stop=lambda: True)
    assert stopped == 0


def test_main_rejects_bad_arguments(tmp_path, capsys):
    assert view.main(['--rate', '0']) == 1
    assert '--rate' in capsys.readouterr().err
    bad = tmp_path / 'w.yaml'
    bad.write_text('obstacles: [{type: cone, position: [0, 0, 0]}]\n')
    assert view.main(['--world', str(bad)]) == 1
    assert 'cone' in capsys.readouterr().err
    assert view.main(['--replay', str(tmp_path / 'missing.mcap')]) == 1
    assert 'missing.mcap' in capsys.readouterr().err
