"""Wiping in lock step on sim time (issue 12): the wrist sensor, the contact, a short stroke,
the experiment's files.

Physics-level: PyBullet world, STORM planner, Energy-MPPI controller and the hybrid force law
of core/force.py at their configured rates (1 kHz / 10 Hz / 200 Hz), seeded.
"""

import numpy as np
import pybullet as pb
import pytest

from hmppi_ros.core.config import SimConfig
from hmppi_ros.core.description import load_robot
from hmppi_ros.core.task import parse_task
from hmppi_ros.experiments.wipe import force_recovery, main, WipeRunner
from hmppi_ros.sim.world import World

# A short stroke on a high table right under the hand's start, so the test spends its sim time
# on the contact rather than on the approach.
SHORT = {
    'name': 'short', 'robot': 'fixed',
    'table': {'position': [0.4, 0.0], 'size': [0.4, 0.6], 'height': 0.4},
    'path': [[0.31, -0.03], [0.31, 0.03]], 'force': 10.0, 'speed': 0.05, 'timeout': 12.0,
}


def test_wrist_sensor_reads_the_tool_weight_and_the_table_is_allowed_for_the_tool():
    robot = load_robot('fixed')
    with World(SimConfig()) as world:
        assert not world.has_table
        with pytest.raises(RuntimeError, match='no task table'):
            world.wrench()
        world.add_task_table(parse_task(SHORT).table)
        assert world.has_table and world.contact.ft_link == robot.ft_link
        for _ in range(100):
            world.step(world.hold_torque())
        force, _ = world.wrench()
        # At rest in free air the sensor carries the tool (hand and fingers), nothing else.
        masses = [pb.getDynamicsInfo(world.body, j, physicsClientId=world.client_id)[0]
                  for j in world.contact.tool_links]
        assert world.tool_mass == pytest.approx(sum(masses))
        assert np.linalg.norm(force) == pytest.approx(sum(masses) * 9.81, rel=1e-3)
        assert np.linalg.norm(world.tool_force_world()) < 0.01
        assert world.table_force() == 0.0
        assert world.contact_summary()[2] == 0
        # The fingertips sit this far below the sensor frame at the ready pose (hand down).
        assert 0.10 < world.tool_length() < 0.13
        # The tool links got the configured soft contact, the table top its friction.
        for j in world.contact.tool_links:
            info = pb.getDynamicsInfo(world.body, j, physicsClientId=world.client_id)
            assert info[9] == pytest.approx(SimConfig().tool_contact_stiffness)
            assert info[8] == pytest.approx(SimConfig().tool_contact_damping)
        table = world._tables[0]
        assert pb.getDynamicsInfo(table, -1, physicsClientId=world.client_id)[1] == \
            pytest.approx(0.3)
        world.remove_task_tables()
        assert not world.has_table and world.contact.tables == ()
    with pytest.raises(ValueError, match='not a link of the robot'):
        with World(SimConfig()) as world:
            from hmppi_ros.sim.contact import ContactSensor
            ContactSensor(world, 'no_link')


def test_force_recovery_time_needs_the_force_to_stay_in_the_band():
    t = np.arange(0.0, 1.0, 0.001)
    f = np.where(t < 0.3, 20.0, 10.5)
    f[(t > 0.45) & (t < 0.47)] = 14.0                 # 20 ms out of the band
    f[(t > 0.6) & (t < 0.602)] = 18.0                 # a 2 ms spike: smoothed away
    assert force_recovery(t, f, 10.0, 0.2, hold=0.1) == pytest.approx(0.1, abs=6e-3)
    assert force_recovery(t, f, 10.0, 0.2, hold=0.25) == pytest.approx(0.27, abs=6e-3)
    assert force_recovery(t, np.full_like(t, 15.0), 10.0, 0.2) is None


@pytest.mark.slow
def test_a_short_stroke_holds_the_force_and_the_path():
    task = parse_task(SHORT)
    rec = WipeRunner(seed=0).run(task)
    r = rec.result
    s = rec.series
    assert r['completed'], r
    assert r['touch_time_s'] is not None and r['collisions'] == 0
    # Issue 12's fixed-base figures, on a 6 cm stroke.
    assert r['force_rms_error_n'] <= 1.5
    assert r['contact_fraction'] >= 0.98
    assert r['path_rms_error_m'] <= 0.005
    assert r['force_mean_n'] == pytest.approx(10.0, abs=0.5)
    # The controller sees only the wrist sensor; on the stroke it agrees with the true force.
    stroke = s['phase'] == 3
    assert np.mean(np.abs(s['f_sensed'][stroke] - s['f_true'][stroke])) < 0.5
    # Nothing pressed before the touch: no force in free air, the descent is a velocity loop.
    before = s['t'] < r['touch_time_s'] - 0.01
    assert np.all(s['f_true'][before] == 0.0) and np.all(s['f_cmd'][before] == 0.0)
    assert s['ref_xy'][-1] == pytest.approx(task.path[-1])


@pytest.mark.slow
def test_the_experiment_writes_the_design_fields_and_the_report(tmp_path):
    task_file = tmp_path / 'short.yaml'
    import yaml
    task_file.write_text(yaml.safe_dump([SHORT]))
    assert main(['--task', str(task_file), '--out', str(tmp_path / 'out')]) == 0
    import json
    data = json.loads((tmp_path / 'out' / 'results.json').read_text())
    assert data['experiment'] == 'wipe' and len(data['trials']) == 1
    trial = data['trials'][0]
    for key in ('force_rms_error_n', 'contact_fraction', 'path_rms_error_m', 'completed',
                'success', 'mode', 'force_mean_n'):
        assert key in trial, key
    assert trial['mode'] == 'hierarchical' and trial['success'] is True
    assert data['summary']['hierarchical']['successes'] == 1
    report = (tmp_path / 'out' / 'report.md').read_text()
    assert 'short' in report and 'wipe_short_hierarchical.png' in report
    assert (tmp_path / 'out' / 'wipe_short_hierarchical.png').stat().st_size > 10000


def test_the_experiment_rejects_bad_input_with_a_message(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('- {name: x, robot: fixed}\n')
    assert main(['--task', str(bad), '--out', str(tmp_path)]) == 2
    assert 'error' in capsys.readouterr().err
    assert main(['--task', 'stroke_30cm', '--force', '500', '--out', str(tmp_path)]) == 2
    assert 'desired force' in capsys.readouterr().err
