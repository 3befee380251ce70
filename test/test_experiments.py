"""Experiments: lock-step runner, reached bookkeeping, goal files, push recovery, outputs."""

import json

import numpy as np
import pytest

from hmppi_ros.core.config import ConfigError
from hmppi_ros.core.description import load_robot
from hmppi_ros.experiments import cli, metrics
from hmppi_ros.experiments.goals import (fixed_goals, Goal, GoalFileError, load_goals,
                                         mobile_goals, Push, with_link)

READY_Q = load_robot('fixed').ready_q

GOOD_GOALS = """
- position: [0.45, 0.1, 0.45]
  orientation: [1.0, 0.0, 0.0, 0.0]
  timeout: 8.0
- name: pushed
  position: [0.4, -0.1, 0.5]
  orientation: [0.0, 0.0, 0.0, 2.0]
  pushes:
    - {time: 0.5, force: [0.0, 0.0, -30.0], duration: 0.2, link: panda_hand}
    - {time: 1.5, force: [0.0, 20, 0.0]}
"""


def runner(mode='hierarchical', seed=0, config='fixed'):
    """A lock-step runner on the shipped config."""
    from hmppi_ros.experiments.lockstep import LockstepRunner
    return LockstepRunner(config, mode, seed=seed)


def near_goal(dq=(0.15, 0.1, 0.0, 0.15, 0.0, -0.05, 0.0), pushes=()):
    """A reachable goal close to the start: FK of the ready pose plus a small offset."""
    from hmppi_ros.experiments.goals import ee_pose_of
    p, quat, _ = ee_pose_of(np.asarray(READY_Q) + np.asarray(dq))
    return Goal(position=list(p), orientation=list(quat), pushes=list(pushes), name='near')


# ---------------------------------------------------------------------------------- bookkeeping

def test_reached_and_time_to_goal_on_synthetic_series():
    t = np.arange(0.0, 3.0, 0.001)
    # Error falls through 1 cm at t = 1.0, bounces out at 1.1-1.2 (a 0.1 s dip), then stays.
    pos = np.where(t < 1.0, 0.1, 0.005)
    pos[(t >= 1.1) & (t < 1.2)] = 0.02
    ori = np.full_like(t, 0.05)
    ok, ttg = metrics.reached(t, pos, ori, t_goal=0.0)
    assert ok and ttg == pytest.approx(1.2, abs=1e-9)
    # Same series with the goal arriving at t = 0.5: the time counts from the arrival.
    ok, ttg = metrics.reached(t, pos, ori, t_goal=0.5)
    assert ttg == pytest.approx(0.7, abs=1e-9)
    # Orientation out of tolerance until 2.0 s moves the hold start there.
    ori2 = np.where(t < 2.0, 0.2, 0.05)
    assert metrics.reached(t, pos, ori2)[1] == pytest.approx(2.0, abs=1e-9)
    # A hold of 0.249 s is not enough; exactly 0.25 s (251 samples at 1 kHz) is.
    short = np.where((t >= 1.0) & (t < 1.249), 0.005, 0.1)
    assert metrics.reached(t, short, ori) == (False, None)
    exact = np.where((t >= 1.0) & (t <= 1.2505), 0.005, 0.1)
    assert metrics.reached(t, exact, ori) == (True, pytest.approx(1.0, abs=1e-9))
    # Tolerances are strict: exactly 1 cm does not count.
    assert metrics.reached(t, np.full_like(t, 0.01), ori) == (False, None)


def test_recovery_time_and_effort_metrics():
    t = np.arange(0.0, 2.0, 0.001)
    dev = np.where((t >= 0.5) & (t < 0.9), 0.05, 0.002)
    # Pushed at 0.5-0.7 s; back under 1 cm at 0.9 s and held: 0.4 s after the push start.
    assert metrics.recovery_time(t, dev, 0.5, 0.7) == pytest.approx(0.4, abs=1e-9)
    assert metrics.recovery_time(t, np.full_like(t, 0.05), 0.5, 0.7) is None
    # Goal error 0.2 m at the push, knocked to 0.3 m, back to 0.2 m at 1.4 s: regained in 0.9 s.
    err = np.interp(t, [0.0, 0.5, 0.7, 1.4, 2.0], [0.3, 0.2, 0.3, 0.2, 0.1])
    assert metrics.regain_time(t, err, 0.5, 0.7) == pytest.approx(0.9, abs=2e-3)
    assert metrics.regain_time(t, np.where(t < 0.5, 0.1, 0.3), 0.5, 0.7) is None
    assert metrics.path_length([[0, 0, 0], [3, 4, 0], [3, 4, 1]]) == pytest.approx(6.0)
    assert metrics.torque_rms(np.full((10, 7), 2.0)) == pytest.approx(2.0)
    assert metrics.quat_angle([0, 0, 0, 1], [0, 0, np.sin(0.25), np.cos(0.25)]) == \
        pytest.approx(0.5)


# ---------------------------------------------------------------------------------- goal files

def test_goal_file_parsing(tmp_path):
    path = tmp_path / 'goals.yaml'
    path.write_text(GOOD_GOALS)
    goals = load_goals(path)
    assert len(goals) == 2
    assert goals[0].timeout == 8.0 and goals[0].pushes == []
    assert goals[1].name == 'pushed'
    assert goals[1].orientation == [0.0, 0.0, 0.0, 1.0]       # normalised
    p0, p1 = goals[1].pushes
    assert p0.force == [0.0, 0.0, -30.0] and p0.duration == 0.2 and p0.link == 'panda_hand'
    assert p1.time == 1.5 and p1.duration == 0.2 and p1.magnitude == pytest.approx(20.0)
    assert p1.link == ''  # no link: the robot's end effector, filled in per robot
    aimed = with_link(goals, 'lbr_iiwa_link_7')
    assert [p.link for p in aimed[1].pushes] == ['panda_hand', 'lbr_iiwa_link_7']
    assert goals[1].pushes[1].link == ''  # the input is left alone


@pytest.mark.parametrize('text, message', [
    ('- {position: [0.4, 0.0], orientation: [1, 0, 0, 0]}', 'goal 0.position: expected a list '
     'of 3 numbers'),
    ('- {position: [0.4, 0.0, 0.5]}', 'goal 0: missing "orientation"'),
    ('- {position: [0.4, 0, 0.5], orientation: [0, 0, 0, 0]}', 'zero quaternion'),
    ('- {position: [0.4, 0, 0.5], orientation: [1, 0, 0, 0], speed: 3}', 'unknown key(s) speed'),
    ('- {position: [0.4, 0, 0.5], orientation: [1, 0, 0, 0], pushes: [{force: [0, 0, -1]}]}',
     'pushes[0]: missing "time"'),
    ('- {position: [0.4, 0, 0.5], orientation: [1, 0, 0, 0], timeout: -1}',
     'timeout: must be > 0'),
    ('position: [0.4, 0, 0.5]', 'expected a non-empty YAML list of goals'),
    ('- [unclosed', 'invalid YAML'),
])
def test_bad_goal_file_is_rejected_with_a_clear_message(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(GoalFileError) as err:
        load_goals(path)
    assert message in str(err.value)
    assert str(path) in str(err.value)


def test_cli_rejects_bad_goal_file(tmp_path, capsys):
    path = tmp_path / 'bad.yaml'
    path.write_text('- {position: [0.4, 0, 0.5], orientation: [0, 0, 0, 0]}')
    assert cli.main(['compare', '--goals', str(path), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert 'error:' in err and 'zero quaternion' in err
    assert cli.main(['compare', '--goals', str(tmp_path / 'missing.yaml')]) == 2
    assert 'cannot read goal file' in capsys.readouterr().err


def test_builtin_goal_sets_are_seeded_and_reachable():
    from hmppi_ros.experiments.goals import ee_pose_of
    a = fixed_goals(10, seed=3)
    b = fixed_goals(10, seed=3)
    assert [g.position for g in a] == [g.position for g in b]
    start, _, _ = ee_pose_of(READY_Q)
    for g in a:
        d = np.linalg.norm(np.asarray(g.position) - start)
        assert 0.2 <= d <= 0.5
        # Hand roughly down: the goal's z axis within 0.5 rad of -z.
        from hmppi_ros.core.robot import quat_to_matrix
        assert np.arccos(-quat_to_matrix(g.orientation)[2, 2]) <= 0.5 + 1e-9
    for g in mobile_goals(5, seed=0):
        assert 1.0 <= np.linalg.norm(np.asarray(g.position[:2]) - start[:2]) <= 3.0
        assert np.linalg.norm(g.position[:2]) > 0.855   # outside the Panda's reach


def test_builtin_goal_sets_are_the_baseline_ones():
    # The Panda's sets are drawn as before the robot description (571870a): same goals.
    f = fixed_goals(10, seed=0)
    assert [g.name for g in f[:2]] == ['fixed0', 'fixed1']
    np.testing.assert_allclose(f[0].position, [0.3240, 0.3051, 0.5948], atol=1e-4)
    np.testing.assert_allclose(f[9].position, [0.32722818, -0.21138940, 0.43358908], atol=1e-7)
    m = mobile_goals(10, seed=0)
    np.testing.assert_allclose(m[0].position, [1.64586725, 0.76007948, 0.36843809], atol=1e-7)
    np.testing.assert_allclose(m[9].position, [3.08201449, -0.14832523, 0.77031958], atol=1e-7)


def test_iiwa_goal_set_is_its_own_and_reachable():
    from hmppi_ros.core.rotations import quat_to_matrix
    from hmppi_ros.experiments.goals import ee_pose_of
    from hmppi_ros.ros.validation import reach_check
    iiwa = load_robot('iiwa')
    goals = fixed_goals(10, seed=0, robot=iiwa)
    assert [g.name for g in goals] == [f'iiwa{i}' for i in range(10)]
    start, _, _ = ee_pose_of(iiwa.ready_q, robot=iiwa)
    np.testing.assert_allclose(start, [0.55, 0.0, 0.446], atol=2e-3)  # in front, flange down
    for g in goals:
        p = np.asarray(g.position)
        assert 0.2 <= np.linalg.norm(p - start) <= 0.5 and p[0] >= 0.25 and 0.2 <= p[2] <= 0.75
        assert np.arccos(-quat_to_matrix(g.orientation)[2, 2]) <= 0.5 + 1e-9
        assert reach_check(p, iiwa).reachable
    panda = fixed_goals(10, seed=0)
    assert all(np.linalg.norm(np.subtract(a.position, b.position)) > 1e-3
               for a, b in zip(goals, panda))


def test_builtin_goals_must_fit_the_robot(tmp_path):
    from hmppi_ros.experiments.scenarios import run_experiment
    with pytest.raises(ValueError, match='fixed base, robot "mobile" is mobile'):
        run_experiment('compare', config='mobile', out_dir=tmp_path, runner_factory=object)
    with pytest.raises(ValueError, match='mobile base, robot "iiwa" is not mobile'):
        run_experiment('mobile', config='iiwa', out_dir=tmp_path, runner_factory=object)


# ---------------------------------------------------------------------------------- lock-step

def test_lockstep_is_deterministic_for_a_seed():
    goal = near_goal(pushes=[Push(time=0.1, force=[0.0, 0.0, -20.0], duration=0.05)])
    runs = [runner(seed=5).run(goal, timeout=0.3, stop_on_reach=False) for _ in range(2)]
    a, b = (r.series for r in runs)
    for key in ('q', 'qd', 'tau', 'ee_pos', 'ref_q', 'ref_dev'):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    other = runner(seed=6).run(goal, timeout=0.3, stop_on_reach=False)
    assert not np.array_equal(other.series['tau'], a['tau'])


def test_lockstep_rates_and_zero_order_hold():
    goal = near_goal()
    rec = runner().run(goal, timeout=0.5, stop_on_reach=False)
    assert rec.ticks == {'physics': 500, 'planner': 5, 'controller': 100}
    assert len(rec.planner_ms) == 5 and len(rec.controller_ms) == 100
    assert np.all(rec.planner_ms > 0) and np.all(rec.controller_ms > 0)
    np.testing.assert_allclose(np.diff(rec.action_times), 0.005, atol=1e-12)
    tau = rec.series['tau']
    changed = np.flatnonzero(np.any(np.diff(tau, axis=0) != 0, axis=1)) + 1
    assert np.all(changed % 5 == 0)           # torque only changes on controller ticks
    assert rec.info['gains']['command_period_s'] == pytest.approx(0.005)

    single = runner('single_level').run(goal, timeout=0.5, stop_on_reach=False)
    assert single.ticks == {'physics': 500, 'planner': 5, 'controller': 0}
    np.testing.assert_allclose(np.diff(single.action_times), 0.1, atol=1e-12)
    changed = np.flatnonzero(np.any(np.diff(single.series['tau'], axis=0) != 0, axis=1)) + 1
    assert np.all(changed % 100 == 0)
    m = single.metrics()
    assert m['action_interval_ms'] == pytest.approx(100.0)

    # single_level_1khz: eq. 1 refreshed every physics step along the 10 Hz plan.
    fast = runner('single_level_1khz').run(goal, timeout=0.5, stop_on_reach=False)
    assert fast.ticks == {'physics': 500, 'planner': 5, 'controller': 0}
    np.testing.assert_allclose(np.diff(fast.action_times), 0.001, atol=1e-12)
    assert fast.info['gains']['command_period_s'] == pytest.approx(0.001)


@pytest.mark.parametrize('mode', ['single_level', 'single_level_1khz'])
def test_single_level_modes_reach_a_builtin_goal(mode):
    # The fair baselines (core/tracking.py) drive the arm as the plan says: each reaches the
    # first built-in goal (gravity off, as in the report's comparison; seeded). Before the fix
    # single_level reached 4 of these 10 goals and wandered 13.6 m on the way.
    from hmppi_ros.experiments.goals import fixed_goals
    from hmppi_ros.experiments.lockstep import LockstepRunner
    goal = fixed_goals(10, 0)[0]
    r = LockstepRunner('fixed', mode, overrides={'hmppi_sim': {'gravity': 0.0}}, seed=0)
    m = r.run(goal, timeout=6.0, settle=0.0).metrics()
    assert m['success'], m
    assert m['time_to_goal_s'] < 4.0
    assert m['path_length_m'] < 2.0 * m['goal_distance_m'] + 0.1


def test_non_integer_rate_divisor_is_rejected():
    from hmppi_ros.experiments.lockstep import LockstepRunner
    with pytest.raises(ConfigError, match='not an integer divisor'):
        LockstepRunner('fixed', overrides={'hmppi_controller': {'rate': 300.0}})


def test_short_hierarchical_trial_reaches_goal():
    rec = runner().run(near_goal(), timeout=6.0, settle=0.1)
    m = rec.metrics()
    assert m['success'], m
    assert m['time_to_goal_s'] < 5.0
    assert m['final_position_error_m'] < 0.01 and m['final_orientation_error_rad'] < 0.1
    # Stopped early: the hold (0.25 s) plus the settle time after the reach.
    assert m['sim_time_s'] <= m['time_to_goal_s'] + 0.25 + 0.1 + 0.01
    # Holding over the 0.35 s watched after the hold began: inside the 1 cm tolerance.
    assert m['held_s'] == pytest.approx(0.25 + 0.1, abs=0.002)
    assert m['held_max_error_m'] < 0.01
    assert m['settled_max_error_m'] is None            # watched 0.35 s, not the 1 s to settle


def test_settled_hold_is_measured_from_a_second_after_the_reach():
    rec = runner().run(near_goal(), timeout=8.0, settle=2.0)
    m = rec.metrics()
    assert m['success'] and m['held_s'] == pytest.approx(2.25, abs=0.002)
    # Settled: inside the 5 mm issue 15 asks for, no worse than the whole hold, and bounding
    # the last sample of the window.
    assert m['final_position_error_m'] <= m['settled_max_error_m'] < 0.005
    assert m['settled_max_error_m'] <= m['held_max_error_m'] < 0.01


def test_unreached_trial_has_no_holding_figure():
    far = Goal(position=[0.3, 0.6, 0.2], orientation=[1.0, 0.0, 0.0, 0.0], name='far')
    m = runner().run(far, timeout=0.3, settle=0.1).metrics()
    assert not m['success'] and m['held_max_error_m'] is None and m['held_s'] is None


def test_push_trial_recovers():
    push = Push(time=0.3, force=[0.0, 0.0, -40.0], duration=0.2)
    rec = runner().run(near_goal(pushes=[push]), timeout=8.0, settle=0.1)
    m = rec.metrics()
    assert rec.push_windows == [(pytest.approx(0.3), pytest.approx(0.5))]
    assert rec.series['push'].sum() == 200                  # 0.2 s at 1 kHz
    assert m['max_deviation_after_push_m'] > 0.005          # the push did move the hand
    assert m['recovered'] and m['recovery_time_s'] is not None
    assert m['success'] and m['time_to_goal_s'] > 0.5       # reached after the push


def test_experiment_writes_results_report_and_plots(tmp_path, capsys):
    goals = tmp_path / 'g.yaml'
    g = near_goal()
    goals.write_text(f'- {{position: {list(map(float, g.position))}, '
                     f'orientation: {list(map(float, g.orientation))}, timeout: 0.4}}\n')
    out = tmp_path / 'out'
    assert cli.main(['compare', '--goals', str(goals), '--out', str(out), '--seed', '1',
                     '--no-snapshots']) == 0
    assert '[compare] trial 3/3' in capsys.readouterr().err
    data = json.loads((out / 'results.json').read_text())
    assert {'trials', 'summary', 'meta'} <= set(data)
    assert [t['mode'] for t in data['trials']] == ['single_level', 'single_level_1khz',
                                                   'hierarchical']
    required = {'mode', 'success', 'time_to_goal_s', 'final_position_error_m',
                'final_orientation_error_rad', 'max_deviation_m', 'compute_ms_median',
                'action_interval_ms', 'path_length_m', 'torque_rms', 'goal', 'goal_position',
                'goal_orientation', 'pushes'}
    for t in data['trials']:
        assert required <= set(t), required - set(t)
        assert t['sim_time_s'] == pytest.approx(0.4)
    s = data['summary']
    assert {'hierarchical', 'single_level', 'ratios_single_over_hierarchical'} <= set(s)
    assert s['ratios_single_over_hierarchical']['action_interval'] == pytest.approx(20.0)
    assert data['meta']['seed'] == 1
    report = (out / 'report.md').read_text()
    assert '79.11 ms' in report and '47.97 s' in report and 'hmppi experiment compare' in report
    for png in ('ee_error_first_goal.png', 'compute_hist.png'):
        assert (out / png).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_shipped_example_goal_files_parse():
    from pathlib import Path
    root = Path(__file__).resolve().parents[1] / 'goals'
    files = sorted(root.glob('*.yaml'))
    assert files
    for f in files:
        goals = load_goals(f)
        assert goals and all(len(g.position) == 3 for g in goals)


def test_lockstep_latency_delays_the_torque_and_refuses_bad_values():
    """--latency: the torque from the state of step k is applied from step k + d."""
    import pytest as _pytest

    from hmppi_ros.experiments.cli import latency_arg
    from hmppi_ros.experiments.lockstep import LockstepRunner
    r = LockstepRunner('fixed', latency=(2.0, 15.0))
    assert (r.command_delay, r.reference_delay) == (2, 15)
    with _pytest.raises(ValueError, match='not shorter than the command period'):
        LockstepRunner('fixed', latency=(5.0, 0.0))     # 200 Hz: 5 ms is the whole period
    with _pytest.raises(ValueError, match='finite delays'):
        LockstepRunner('fixed', latency=(-1.0, 0.0))
    assert latency_arg('1,15') == (1.0, 15.0)
    import argparse
    with _pytest.raises(argparse.ArgumentTypeError, match='CMD_MS,REF_MS'):
        latency_arg('1')


def test_lockstep_command_delay_applies_the_same_torque_two_steps_later():
    from hmppi_ros.experiments.goals import Goal
    from hmppi_ros.experiments.lockstep import LockstepRunner
    goal = Goal(name='g', position=(0.45, 0.1, 0.5), orientation=(1.0, 0.0, 0.0, 0.0))
    ideal = LockstepRunner('fixed').run(goal, timeout=0.004, stop_on_reach=False)
    late = LockstepRunner('fixed', latency=(2.0, 0.0)).run(goal, timeout=0.004,
                                                           stop_on_reach=False)
    tau_i, tau_l = ideal.series['tau'], late.series['tau']
    assert np.abs(tau_i[0]).max() > 0.1            # gravity alone needs torque at step 0
    assert np.all(tau_l[:2] == 0.0)                # nothing arrived yet: the start torque
    assert np.array_equal(tau_l[2], tau_i[0])      # step 0's command, applied at step 2
