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

    # Rates against sim time: the sim catches up after a late wake-up (up to MAX_LAG_S), so 10 s
    # of wall time can hold more sim time; the span is the first to the last recorded /clock.
    # Rates from DESIGN §3/§7 (sim-time timers). Lower bounds allow best-effort drops, a late
    # subscription and a starved node; upper bounds (1.5 x rate x span + 3) catch double
    # counting. (A timer on sim time can run a cycle on a state it already used when the node is
    # starved, so a node's count may exceed rate x span by a few per cent: seen 106 references
    # for 10.0 s of sim time on a loaded machine.)
    with open(out, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        clock = [obj.clock.sec + 1e-9 * obj.clock.nanosec
                 for _, _, _, obj in reader.iter_decoded_messages(topics=['/clock'])]
    assert all(b >= a for a, b in zip(clock, clock[1:]))
    span = clock[-1] - clock[0]
    print(f'sim time recorded: {span:.2f} s')
    assert 0.4 * RECORD_S <= span <= 1.5 * RECORD_S, span
    # /clock at the sim's clock_rate (100 Hz), joint_states every physics step.
    rates = {'/clock': 100.0, '/joint_states': 1000.0, '/ee_pose': 100.0,
             '/reference_trajectory': 10.0, '/hmppi_planner/optimal_trajectory': 10.0,
             '/effort_controller/commands': 200.0, '/hmppi_controller/desired_state': 200.0}
    for topic, hz in rates.items():
        n = counts.get(topic, 0)
        assert 0.3 * hz * span <= n <= 1.5 * hz * span + 3, (topic, n, span, p.stdout)
    # Diagnostics: 1 Hz wall per node (sim, planner, controller) over the 10 s recording.
    assert 15 <= counts.get('/diagnostics', 0) <= 40, counts.get('/diagnostics')
    assert counts.get('/robot_description') == 1
    assert os.path.getsize(out) > 10000
