"""A 20 s fuzz of the running stack (the short form of `hmppi faults --fuzz 120`).

Random and mutated messages on every topic and service the three nodes take, at a bounded
rate, seeded; then the parameters the fuzz changed are restored and a goal must be reached. No
node may die, and every torque the controller publishes, during the fuzz and after, is finite,
one per joint and within the robot's tau_max (from the robot description).

Real processes in an isolated ROS_DOMAIN_ID (conftest's ``domains``), localhost discovery.
"""

import numpy as np
import pytest

from hmppi_ros.tools import faults, fuzz

pytestmark = pytest.mark.ros


# The four node bugs this fuzz found first (a set_parameters value of an invalid type, a 1e308
# N*m ~/apply_wrench torque, a negative /clock, a far-future stamp) have focused tests in
# test_ros_fuzz_bugs.py.
def test_fuzz_then_a_goal_is_reached(start_stack):
    s, obs = start_stack('fixed')
    probe = faults.Probe(s, obs)
    probe.up(timeout=240.0)
    lines = []
    res = fuzz.fuzz(probe, 20.0, seed=1, rate=100.0, out=lines.append)
    fuzz.report(res, lines.append)
    text = '\n'.join(lines)
    print(text)
    assert not res['dead_during'] and not res['dead_after'], f'{text}\n{s.logs()}'
    # Every topic and service of every node got traffic; the graph had them all.
    names = set(res['sent'])
    for topic in ('/joint_states', '/goal_pose', '/reference_trajectory', '/ee_pose',
                  '/effort_controller/commands', '/hmppi_sim/apply_wrench'):
        assert topic in names, names
    for node in ('hmppi_sim', 'hmppi_planner', 'hmppi_controller'):
        assert f'/{node}/set_parameters' in names, names
    for name, sent in res['sent'].items():
        assert sent['random'] + sent['mutated'] > 0, (name, sent)
    t = res['torques']
    assert t['during'] > 100 and t['after'] > 100, text
    assert t['nonfinite'] == 0 and t['wrong_length'] == 0 and t['over_limit'] == 0, text
    assert t['max_ratio'] <= 1.0 + 1e-9
    assert not res['restore']['failed'], text
    g = res['goal']
    assert g['reached'] and g['position_error_m'] < 0.05, f'{text}\n{res.get("goal_error")}'
    assert np.all(np.isfinite(g['position']))
    assert res['ok'], text
