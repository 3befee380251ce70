"""The second arm, the KUKA LBR iiwa 7, through the whole stack below ROS: its node config, its
posture hold with eq. 1 at 200 Hz, a goal reached and a push recovered in the lock-step runner
(sim time, seeded), and its built-in goal set in an experiment.

Every fact used here comes from config/robots/iiwa.yaml and config/iiwa.yaml; nothing in the
code under test names the iiwa.
"""

import numpy as np
import pytest

from hmppi_ros.core.config import config_path, load_all
from hmppi_ros.core.description import load_robot
from hmppi_ros.experiments.goals import ee_pose_of, Goal, Push

IIWA = load_robot('iiwa')


def near_goal(dq=(0.2, 0.15, 0.0, 0.2, 0.0, -0.1, 0.2), pushes=()):
    """FK of the ready pose plus a joint offset: a reachable goal about 15 cm away."""
    p, quat, _ = ee_pose_of(IIWA.ready_q + np.asarray(dq), robot=IIWA)
    return Goal(position=list(p), orientation=list(quat), pushes=list(pushes), name='near')


def runner(mode='hierarchical', seed=0):
    from hmppi_ros.experiments.lockstep import LockstepRunner
    return LockstepRunner('iiwa', mode, seed=seed)


def test_iiwa_config_names_the_robot_and_takes_its_facts():
    assert config_path('iiwa').name == 'iiwa.yaml'
    sim, planner, ctrl = load_all(config_path('iiwa'))
    assert sim.robot == planner.robot == ctrl.robot == 'iiwa'
    np.testing.assert_allclose(sim.initial_q, [0.0, 0.5, 0.0, -1.6, 0.0, 1.0, 0.0])
    assert sim.push.link == 'lbr_iiwa_link_7'
    assert len(planner.noise_std) == len(ctrl.noise_std) == 7
    # The tuned gains live in the config: eq. 1 through M with w = 20 rad/s at 200 Hz.
    assert (ctrl.pd_space, ctrl.pd_bandwidth, ctrl.rate) == ('acceleration', 20.0, 200.0)


def test_iiwa_holds_its_ready_pose():
    # The goal is the start pose: the stack must keep the hand still under gravity.
    p, quat, _ = ee_pose_of(IIWA.ready_q, robot=IIWA)
    rec = runner().run(Goal(list(p), list(quat), name='hold'), timeout=1.0, stop_on_reach=False)
    assert rec.info['gains']['kp'] == pytest.approx([400.0] * 7)  # w^2
    assert rec.info['gains']['kd'] == pytest.approx([40.0] * 7)  # 2 w
    drift = np.linalg.norm(rec.series['ee_pos'] - p, axis=1)
    assert drift.max() < 0.005, drift.max()
    assert rec.series['pos_err'][-1] < 0.002
    # Gravity is held by torque, not by luck: the shoulder carries tens of N*m, within limits.
    tau = np.abs(rec.series['tau'])
    assert tau[:, 1].mean() > 10.0 and np.all(tau <= IIWA.tau_max + 1e-9)


def test_iiwa_reaches_a_goal_and_recovers_from_a_push():
    rec = runner().run(near_goal(), timeout=8.0, settle=0.1)
    m = rec.metrics()
    assert m['success'] and m['time_to_goal_s'] < 5.0, m
    assert m['final_position_error_m'] < 0.01 and m['final_orientation_error_rad'] < 0.1
    assert rec.series['q'].shape[1] == 7

    # 30 N down on the flange (the push names no link: the robot's end effector) mid-motion.
    push = Push(time=0.3, force=[0.0, 0.0, -30.0], duration=0.2)
    r = runner()
    rec = r.run(near_goal(pushes=[push]), timeout=10.0, settle=0.1)
    m = rec.metrics()
    assert r.push_link(push) == 'lbr_iiwa_link_7'
    assert rec.series['push'].sum() == 200
    assert m['max_deviation_after_push_m'] > 0.002, m   # the push did move the hand
    assert m['recovered'] and m['success'] and m['time_to_goal_s'] > 0.5, m


def test_iiwa_compare_runs_its_own_goal_set(tmp_path):
    from hmppi_ros.experiments.scenarios import run_experiment
    out = run_experiment('compare', config='iiwa', out_dir=tmp_path, modes=['hierarchical'],
                         max_goals=1, timeout=0.3, snapshots=False)
    (trial,) = out['trials']
    assert trial['goal'] == 'iiwa0' and out['meta']['config'] == 'iiwa'
    assert (tmp_path / 'results.json').is_file() and (tmp_path / 'report.md').is_file()


def test_a_new_robot_is_two_files(tmp_path):
    """A description plus a node config, no code: the lock-step stack runs the new robot."""
    import yaml

    from hmppi_ros.core.config import config_dir
    from hmppi_ros.experiments.lockstep import LockstepRunner
    desc = yaml.safe_load((config_dir() / 'robots' / 'iiwa.yaml').read_text())
    desc.update(name='iiwa_bent', ready_q=[0.3, 0.6, 0.0, -1.4, 0.0, 1.1, 0.2])
    (tmp_path / 'iiwa_bent.yaml').write_text(yaml.safe_dump(desc))
    nodes = yaml.safe_load(config_path('iiwa').read_text())
    for body in nodes.values():
        body['ros__parameters']['robot'] = str(tmp_path / 'iiwa_bent.yaml')
    (tmp_path / 'bent_nodes.yaml').write_text(yaml.safe_dump(nodes))

    r = LockstepRunner(str(tmp_path / 'bent_nodes.yaml'))
    assert r.robot.name == 'iiwa_bent'
    p, quat, _ = ee_pose_of(desc['ready_q'], robot=r.robot)
    rec = r.run(Goal(list(p), list(quat), name='hold'), timeout=0.2, stop_on_reach=False)
    np.testing.assert_allclose(rec.series['q'][0], desc['ready_q'], atol=1e-9)  # its ready pose
    assert np.linalg.norm(rec.series['ee_pos'][-1] - p) < 0.005
