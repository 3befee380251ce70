"""hmppi record on a running stack: 10 s to MCAP, read back with the mcap reader.

The recorder runs as a user would run it (``hmppi record --out F --duration 10`` in the stack's
domain, a separate process). Counts per topic come from the file's summary and are checked
against the rates the stack publishes at, with room for a loaded 2-core machine; every message
of a few topics is then decoded with mcap-ros2-support (an independent schema/CDR parser).
"""

import os
import subprocess
import sys

import pytest

from hmppi_ros.tools import record

pytestmark = pytest.mark.ros

RECORD_S = 10.0


def test_record_ten_seconds_of_the_stack(start_stack, tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from sensor_msgs.msg import JointState
    stack, obs = start_stack('fixed')
    obs.watch('/joint_states', JointState, keep=5)
    obs.watch('/hmppi_controller/desired_state', JointState, keep=5)
    # Record once the stack runs (the controller commands), not its start-up.
    assert obs.spin_until(lambda: obs.messages['/hmppi_controller/desired_state'], 120, stack)
    obs.unwatch('/joint_states')
    obs.unwatch('/hmppi_controller/desired_state')
    out = tmp_path / 'stack.mcap'
    env = dict(stack.env)
    p = subprocess.run([sys.executable, '-m', 'hmppi_ros.tools.cli', 'record', '--out', str(out),
                        '--duration', str(RECORD_S)], env=env, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    assert not stack.dead(), stack.logs()
    counts = record.read_counts(out)
    print('\nmessages per topic in', RECORD_S, 's:')
    for topic, n in sorted(counts.items()):
        print(f'  {topic}: {n}')
    # The first scan subscribes within ~1 s of start; rates from DESIGN §3/§7. Lower bounds
    # allow a sim at RTF 0.5 and a late discovery, upper bounds catch double counting.
    expect = {'/clock': (4000, 11000), '/joint_states': (4000, 11000),
              '/ee_pose': (400, 1100), '/reference_trajectory': (40, 110),
              '/effort_controller/commands': (800, 2200), '/diagnostics': (15, 40),
              '/hmppi_planner/optimal_trajectory': (40, 110),
              '/hmppi_controller/desired_state': (800, 2200), '/robot_description': (1, 1)}
    for topic, (lo, hi) in expect.items():
        assert lo <= counts.get(topic, 0) <= hi, (topic, counts.get(topic), p.stdout)
    assert f'/joint_states: {counts["/joint_states"]} messages' in p.stdout

    with open(out, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        stamps, urdf = [], None
        for schema, channel, message, obj in reader.iter_decoded_messages(
                topics=['/joint_states', '/robot_description']):
            if channel.topic == '/joint_states':
                stamps.append(obj.header.stamp.sec + 1e-9 * obj.header.stamp.nanosec)
                names = list(obj.name)
            else:
                urdf = obj.data
    assert schema.name in ('sensor_msgs/msg/JointState', 'std_msgs/msg/String')
    assert len(stamps) == counts['/joint_states']
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    # 1 kHz physics: stamps 1 ms apart (a best-effort drop leaves a larger gap, never smaller).
    gaps = [round(b - a, 6) for a, b in zip(stamps, stamps[1:])]
    assert min(gaps) == pytest.approx(0.001, abs=1e-6)
    assert names[0] in urdf and '<robot' in urdf
    assert os.path.getsize(out) > 10000
