"""``hmppi experiment ... --record``: a lock-step trial saved as MCAP, replayable in the view.

The file is read back with mcap-ros2-support (an independent CDR decoder) and loaded by the
view's :class:`~hmppi_ros.tools.view.ReplaySource`; the report links it.
"""

import json

import numpy as np
import pytest

from hmppi_ros.core.description import load_robot
from hmppi_ros.experiments import cli
from hmppi_ros.experiments.recording import _thin


def test_thin_keeps_one_sample_per_slot_and_both_ends():
    t = np.arange(0, 1.0005, 0.001)       # 1 kHz for 1 s
    idx = _thin(t, 100.0)
    assert idx[0] == 0 and idx[-1] == len(t) - 1
    assert len(idx) == 101                # 100 slots of 10 ms, plus the last sample
    assert np.allclose(np.diff(t[idx])[:-1], 0.01)
    with pytest.raises(ValueError, match='> 0 Hz'):
        _thin(t, 0.0)


def test_push_trial_recording_replays(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from hmppi_ros.tools.view import ReplaySource
    out = tmp_path / 'push'
    assert cli.main(['push', '--max-goals', '1', '--modes', 'hierarchical', '--record',
                     '--no-snapshots', '--out', str(out)]) == 0
    results = json.loads((out / 'results.json').read_text())
    trial = results['trials'][0]
    path = out / trial['recording']
    assert path.is_file() and trial['recording'].startswith('recordings/')
    assert trial['recording'] in (out / 'report.md').read_text()

    robot = load_robot('fixed')
    stamps, pushes, arrows, urdf, goal = [], [], 0, None, None
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, obj in reader.iter_decoded_messages():
            if channel.topic == '/joint_states':
                assert list(obj.name) == list(robot.joints)
                assert len(obj.effort) == robot.n_joints
                stamps.append(obj.header.stamp.sec + 1e-9 * obj.header.stamp.nanosec)
                assert message.log_time == round(stamps[-1] * 1e9)
            elif channel.topic == '/hmppi_sim/pushes':
                pushes.append(message.log_time * 1e-9)
                arrows += sum(m.type == 0 for m in obj.markers if m.action == 0)  # ARROW, ADD
            elif channel.topic == '/robot_description':
                urdf = obj.data
            elif channel.topic == '/goal_pose':
                goal = [obj.pose.position.x, obj.pose.position.y, obj.pose.position.z]
    # 100 Hz of sim time from 0 to the trial's end.
    assert stamps[0] == 0.0
    assert np.allclose(np.diff(stamps)[:-1], 0.01, atol=1e-6)
    assert robot.joints[0] in urdf
    assert goal == pytest.approx(trial['goal_position'])
    # The push (a 0.2 s window) is drawn as arrows for about 20 messages, then cleared.
    assert 15 <= arrows <= 25
    assert len(pushes) == arrows + 1

    src = ReplaySource(str(path), speed=1.0, loop=False)
    try:
        snap = src.poll()
        assert 'description' in snap.messages
        assert src.duration == pytest.approx(stamps[-1], abs=1e-6)
    finally:
        src.close()
