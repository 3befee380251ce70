"""``hmppi experiment obstacles`` and the collision fields of every experiment (issue 11).

The runs are real lock-step trials (PyBullet plant, the shipped configs), kept short: one goal,
a few seconds of sim time. The world files are written here, so a change to the shipped
worlds does not change what these tests check.
"""

import json

import pytest

from hmppi_ros.experiments import cli

# A wall between the ready hand (0.31, 0, 0.59) and a goal low on its far side: the straight
# path from the start runs through it (the shipped worlds/wall.yaml, its first goal).
WALL_WORLD = """
description: wall between the start and the goal
robot: fixed
obstacles:
  - {name: wall, type: box, position: [0.5, 0.2, 0.15], size: [0.5, 0.02, 0.30], yaw: 0.0}
goals:
  - {name: over_near, position: [0.40, 0.40, 0.22], orientation: [0.9689, 0.2474, 0.0, 0.0]}
"""

PLANNER_COSTS_NO_OBSTACLE = ('[pose, equilibrium, joint_limits, stop, velocity, terminal_pose, '
                             'straight_line]')


def run_cli(args, capsys):
    """Run ``hmppi experiment ARGS``; return (exit code, stdout, stderr)."""
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def load(out_dir):
    """The results.json of an experiment folder."""
    return json.loads((out_dir / 'results.json').read_text())


def test_trials_without_a_world_count_no_collisions(tmp_path, capsys):
    """Every experiment's trials carry ``collisions`` (0) and ``min_clearance_m`` (None)."""
    out = tmp_path / 'compare'
    code, _, err = run_cli(['compare', '--modes', 'hierarchical', '--max-goals', '1',
                            '--timeout', '0.3', '--no-snapshots', '--out', out], capsys)
    assert code == 0, err
    data = load(out)
    (trial,) = data['trials']
    assert trial['collisions'] == 0
    assert trial['min_clearance_m'] is None
    assert 'variant' not in trial
    assert data['summary']['hierarchical']['collisions']['total'] == 0
    assert data['meta']['world_file'] is None
    assert 'collision steps' in (out / 'report.md').read_text()


def test_controller_obstacle_cost_keeps_the_arm_off_the_wall(tmp_path, capsys):
    """With a planner blind to the wall, the controller's obstacle cost alone keeps it clear.

    The planner's costs here leave ``obstacle`` out, so its reference drives the hand straight
    at the goal through the wall. The ablation's two runs track that same reference: without
    the controller's obstacle cost the arm presses into the wall for many physics steps; with
    it the controller stops the spheres at its margin, no step touches, and the clearance
    stays positive. Both runs are in one results.json, told apart by ``variant``.
    """
    world = tmp_path / 'wall.yaml'
    world.write_text(WALL_WORLD)
    out = tmp_path / 'obstacles'
    code, stdout, err = run_cli(
        ['obstacles', '--world', world, '--timeout', '2.5', '--no-snapshots', '--out', out,
         '--set', f'hmppi_planner.costs={PLANNER_COSTS_NO_OBSTACLE}'], capsys)
    assert code == 0, err
    data = load(out)
    by_variant = {t['variant']: t for t in data['trials']}
    assert set(by_variant) == {'controller_obstacle_on', 'controller_obstacle_off'}
    on, off = by_variant['controller_obstacle_on'], by_variant['controller_obstacle_off']
    assert on['mode'] == off['mode'] == 'hierarchical'
    assert 'obstacle' in on['controller_costs']
    assert 'obstacle' not in off['controller_costs']
    assert off['collisions'] > 50, off
    assert off['min_clearance_m'] is not None and off['min_clearance_m'] < 0.005
    assert on['collisions'] == 0, on
    assert on['min_clearance_m'] is not None and on['min_clearance_m'] > 0.01
    # The world went to all three components, and the report names both runs.
    assert data['meta']['world_file'] == str(world)
    for node in ('hmppi_sim', 'hmppi_planner', 'hmppi_controller'):
        assert data['meta']['overrides'][node]['world_file'] == str(world)
    summary = data['summary']
    assert summary['hierarchical/controller_obstacle_off']['collisions']['total'] == \
        off['collisions']
    assert summary['hierarchical/controller_obstacle_on']['collisions']['trials_with'] == 0
    report = (out / 'report.md').read_text()
    assert 'controller obstacle cost on vs off' in report
    assert 'hierarchical/controller_obstacle_off' in report
    assert 'collision steps 0 in 0 trial(s)' in stdout


@pytest.mark.parametrize('world, message', [
    ('no_such_world', 'unknown world'),
    ('{tmp}/missing.yaml', 'missing.yaml'),
    ('{tmp}/bad.yaml', 'unknown key(s) height'),
])
def test_bad_world_is_a_clear_error(tmp_path, capsys, world, message):
    """An unknown name, a missing file or a malformed entry: exit 2 and the reason."""
    (tmp_path / 'bad.yaml').write_text(
        'obstacles:\n  - {name: w, type: box, position: [0.5, 0.2, 0.15], '
        'size: [0.5, 0.02, 0.3], height: 0.3}\n')
    code, _, err = run_cli(['obstacles', '--world', world.format(tmp=tmp_path),
                            '--out', tmp_path / 'out'], capsys)
    assert code == 2
    assert 'hmppi experiment: error:' in err
    assert message in err
    assert not (tmp_path / 'out' / 'results.json').exists()


def test_obstacles_needs_a_world_and_matching_goals(tmp_path, capsys):
    """No --world, a world for another robot, --controller-obstacle elsewhere: exit 2."""
    code, _, err = run_cli(['obstacles', '--out', tmp_path / 'a'], capsys)
    assert code == 2 and 'needs --world' in err
    code, _, err = run_cli(['obstacles', '--world', 'mobile_wall', '--config', 'fixed',
                            '--out', tmp_path / 'b'], capsys)
    assert code == 2 and 'laid out for robot "mobile"' in err
    code, _, err = run_cli(['compare', '--controller-obstacle', 'on', '--out', tmp_path / 'c'],
                           capsys)
    assert code == 2 and '--controller-obstacle' in err
