"""Issue 11 over the real three-node stack: the planner's goal reaches the controller, world files.

- The down channel: the planner publishes its active goal on ``hmppi_planner/goal``
  (transient local) and the controller hands it to ``task_pose``. With ``task_pose`` in the
  controller's costs at a weight where it matters (1.0), a goal sent on ``goal_pose`` is
  reached; before the channel existed the term pulled towards the world origin (lock-step
  with the same settings and no goal for the controller: 15.7 cm off after 10 s; with it
  0.2 mm).
- The controller's ``/diagnostics`` show the goal it has, also after a restart (the topic's
  history), and every level refuses a ``world_file`` that does not load, keeping its world.
- ``world_file: wall`` with ``obstacle`` in both levels' costs: the goal behind the wall is
  reached and the sim counts no collision step.

Real processes in an isolated ROS_DOMAIN_ID (HMPPI_TEST_DOMAINS, default 95-101), localhost
discovery; waits are on messages and diagnostics, never fixed sleeps. The stacks that move the
arm run the sim at half real time (HMPPI_WORLD_PACE, as test_ros_wipe): the figures are sim-time
physics, the pace only gives a starved planner and controller more wall time (at a load of 9
on the 2-core machine and pace 1, a controller starved to 50-80 Hz flipped the wrist and the
wall goal was not reached in 240 s).
"""

import math
import os
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
import yaml

from conftest import latest_status, ROOT
from hmppi_ros.ros import base_node as bn
from hmppi_ros.ros import msgs

pytestmark = pytest.mark.ros

SIM, PLANNER, CONTROLLER = ('hmppi_sim: physics', 'hmppi_planner: planning',
                            'hmppi_controller: control')
# task_pose at 1.0 (the shipped 0.05 hides a missing goal: lock-step, 1.8 mm off either way).
TASK_POSE = ['costs:=[energy, joint_limits, velocity, task_pose]', 'task_pose.enabled:=true',
             'task_pose.weight:=1.0']
GOAL_POSITION = [0.45, -0.1, 0.45]          # m, world; the README's goal.sh example
GOAL_QUAT = [1.0, 0.0, 0.0, 0.0]            # gripper down
# The lock-step runner with TASK_POSE, this goal, seed 0: 0.18 mm after 10 s.
HAND_TOLERANCE_M = 0.02
PLANNER_COSTS = ('costs:=[pose, equilibrium, joint_limits, stop, velocity, terminal_pose, '
                 'straight_line, obstacle]')
CONTROLLER_COSTS = 'costs:=[energy, joint_limits, velocity, obstacle]'
PACE = float(os.environ.get('HMPPI_WORLD_PACE', '0.5'))   # sim s per wall s
PACED = f'real_time_pace:={PACE:.3f}'


def wall_goal(name='over_mid'):
    """Return ``(position, quaternion)`` of one of worlds/wall.yaml's goals."""
    data = yaml.safe_load((ROOT / 'worlds' / 'wall.yaml').read_text())
    g = next(g for g in data['goals'] if g['name'] == name)
    return g['position'], g['orientation']


def fmt(values):
    """``-p`` text of a list of floats."""
    return '[' + ', '.join(f'{float(v):.6f}' for v in values) + ']'


def wait_future(obs, fut, timeout, stack):
    assert obs.spin_until(fut.done, timeout, stack), 'no answer'
    return fut.result()


def set_param(obs, stack, node, name, value, kind=Parameter.Type.STRING):
    """Set one parameter of ``node``; return its ``SetParametersResult``."""
    pc = AsyncParameterClient(obs.node, node)
    assert pc.wait_for_services(timeout_sec=30), f'no parameter services on {node}'
    res = wait_future(obs, pc.set_parameters([Parameter(name, kind, value)]), 30, stack)
    return res.results[0]


def shows(diags, name, key, expected, atol=1e-4):
    d = latest_status(diags, name)
    return d is not None and key in d and (
        np.allclose(d[key], expected, atol=atol) if isinstance(expected, (list, tuple))
        else d[key] == expected)


def test_task_pose_over_ros_reaches_the_goal_from_goal_pose(start_stack):
    s, obs = start_stack('fixed', overrides={'sim': [PACED], 'controller': TASK_POSE})
    diags = obs.watch('/diagnostics', DiagnosticArray, keep=300)
    poses = obs.watch('/ee_pose', PoseStamped, keep=200)
    pub = obs.node.create_publisher(PoseStamped, 'goal_pose', bn.QOS_RELIABLE)

    def up():
        c = latest_status(diags, CONTROLLER)
        return (pub.get_subscription_count() > 0 and poses and c is not None
                and c.get('rate_hz', 0.0) > 0.0)
    assert obs.spin_until(up, 90, s), 'stack not up\n' + s.logs()
    c = latest_status(diags, CONTROLLER)
    assert c['goal_terms'] == 'task_pose', c

    pub.publish(msgs.pose_stamped(msgs.to_stamp(0.0), GOAL_POSITION, GOAL_QUAT))
    # The planner takes it and hands it down: the controller shows it as its goal.
    assert obs.spin_until(lambda: shows(diags, PLANNER, 'goal_position', GOAL_POSITION), 30, s)
    assert obs.spin_until(
        lambda: shows(diags, CONTROLLER, 'goal_position', GOAL_POSITION)
        and shows(diags, CONTROLLER, 'goal_received', True), 30, s), \
        f'{latest_status(diags, CONTROLLER)}\n{s.logs()}'
    c = latest_status(diags, CONTROLLER)
    assert np.allclose(c['goal_orientation'], GOAL_QUAT, atol=1e-4), c
    assert c['goal_source'] == bn.PLANNER_GOAL_TOPIC

    def hand_errors():
        """Hand-to-goal distances (the sim's ee_pose) over the last 0.25 s of sim time."""
        t_end = msgs.to_sec(poses[-1].header.stamp)
        return [float(np.linalg.norm(msgs.pose_arrays(m)[0] - GOAL_POSITION))
                for m in poses[-60:] if msgs.to_sec(m.header.stamp) > t_end - 0.25]

    def reached():
        # The planner counts it reached, and the sim's hand is there now (a starved
        # controller on a loaded machine can knock it off again after a reach).
        p = latest_status(diags, PLANNER)
        return p is not None and p['goal_reached'] is True \
            and np.allclose(p['goal_position'], GOAL_POSITION) \
            and max(hand_errors()) < HAND_TOLERANCE_M
    assert obs.spin_until(reached, 60 + 60 / PACE, s), \
        f'goal not reached: {latest_status(diags, PLANNER)}, hand error over the last 0.25 s ' \
        f'{max(hand_errors()):.4f} m\n{s.logs()}'
    errors = hand_errors()
    p = latest_status(diags, PLANNER)
    print(f'task_pose over ROS: hand error over 0.25 s at the reach: max {max(errors) * 1e3:.2f}'
          f' mm, last {errors[-1] * 1e3:.2f} mm ({len(errors)} poses); planner time_to_goal_s '
          f'{p["time_to_goal_s"]:.2f}')
    # The origin, where a goal-less task_pose pulls, is far away.
    assert float(np.linalg.norm(msgs.pose_arrays(poses[-1])[0])) > 0.5


def test_controller_diagnostics_show_the_planners_goal(start_stack):
    """No sim needed: the goal flows on start-up, on parameter sets and to a restarted
    controller (transient local); bad world files are refused by planner and controller."""
    s, obs = start_stack('fixed', nodes=('planner', 'controller'),
                         overrides={'controller': TASK_POSE})
    diags = obs.watch('/diagnostics', DiagnosticArray, keep=100)
    default = [0.5, 0.2, 0.4]                   # config/fixed_base.yaml goal_position
    assert obs.spin_until(lambda: shows(diags, CONTROLLER, 'goal_position', default)
                          and shows(diags, CONTROLLER, 'goal_received', True), 90, s), \
        f'{latest_status(diags, CONTROLLER)}\n{s.logs()}'
    assert latest_status(diags, CONTROLLER)['goals_received'] >= 1

    new = [0.4, -0.2, 0.5]
    r = set_param(obs, s, '/hmppi_planner', 'goal_position', new, Parameter.Type.DOUBLE_ARRAY)
    assert r.successful, r.reason
    assert obs.spin_until(lambda: shows(diags, CONTROLLER, 'goal_position', new), 30, s), \
        latest_status(diags, CONTROLLER)

    # A restarted controller gets the newest goal from the topic's history, not the default.
    s.kill('controller')
    del diags[:]
    s.start_node('controller')
    assert obs.spin_until(lambda: shows(diags, CONTROLLER, 'goal_position', new)
                          and shows(diags, CONTROLLER, 'goal_received', True), 90, s), \
        f'{latest_status(diags, CONTROLLER)}\n{s.logs()}'

    # world_file at run time: a bad one is refused with the reason, a good one is used.
    for node, name in (('/hmppi_planner', PLANNER), ('/hmppi_controller', CONTROLLER)):
        r = set_param(obs, s, node, 'world_file', 'no_such_world')
        assert not r.successful and 'no_such_world' in r.reason and 'keeping' in r.reason, r
        r = set_param(obs, s, node, 'world_file', str(ROOT / 'worlds' / 'missing.yaml'))
        assert not r.successful and 'missing.yaml' in r.reason, r
        r = set_param(obs, s, node, 'world_file', 'wall')
        assert r.successful, r.reason
        assert obs.spin_until(lambda: shows(diags, name, 'obstacles', 1.0)
                              and shows(diags, name, 'world_file', 'wall'), 30, s), \
            latest_status(diags, name)
        r = set_param(obs, s, node, 'world_file', '')
        assert r.successful, r.reason
        assert obs.spin_until(lambda: shows(diags, name, 'obstacles', 0.0), 30, s)


def test_sim_rebuilds_obstacles_at_run_time(sim):
    s, obs = sim
    diags = obs.watch('/diagnostics', DiagnosticArray, keep=50)
    assert obs.spin_until(lambda: shows(diags, SIM, 'obstacles', 0.0), 60, s), s.logs()
    d = latest_status(diags, SIM)
    assert d['collisions'] == 0 and math.isinf(d['min_clearance_m']), d
    r = set_param(obs, s, '/hmppi_sim', 'world_file', 'no_such_world')
    assert not r.successful and 'shipped worlds' in r.reason, r
    r = set_param(obs, s, '/hmppi_sim', 'world_file', 'wall')
    assert r.successful, r.reason
    # The ready-pose arm is far from the wall (> the 0.3 m search radius) and touches nothing.
    assert obs.spin_until(lambda: shows(diags, SIM, 'obstacles', 1.0)
                          and shows(diags, SIM, 'world_file', 'wall'), 30, s), \
        latest_status(diags, SIM)
    assert latest_status(diags, SIM)['collisions'] == 0


def test_wall_world_goal_behind_it_reached_without_collision(start_stack):
    pos, quat = wall_goal('over_mid')
    world = 'world_file:=wall'
    s, obs = start_stack('fixed', overrides={
        'sim': [world, PACED],
        'planner': [world, PLANNER_COSTS, f'goal_position:={fmt(pos)}',
                    f'goal_orientation:={fmt(quat)}'],
        'controller': [world, CONTROLLER_COSTS]})
    diags = obs.watch('/diagnostics', DiagnosticArray, keep=300)

    def reached():
        p = latest_status(diags, PLANNER)
        return p is not None and p['goal_reached'] is True
    assert obs.spin_until(reached, 60 + 120 / PACE, s), \
        f'goal not reached: {latest_status(diags, PLANNER)}\n{s.logs()}'
    # The sim's report after the reach (its 1 Hz diagnostics may lag the planner's).
    n = len(diags)
    assert obs.spin_until(lambda: any(SIM in msgs.diagnostics_dict(a) for a in diags[n:]),
                          30, s)
    sim, plan, ctrl = (latest_status(diags, k) for k in (SIM, PLANNER, CONTROLLER))
    print(f'wall over_mid over ROS: time_to_goal_s {plan["time_to_goal_s"]:.2f}, collisions '
          f'{sim["collisions"]:.0f} steps, min_clearance_m {sim["min_clearance_m"]:.4f}')
    assert sim['world_file'] == plan['world_file'] == ctrl['world_file'] == 'wall'
    assert sim['obstacles'] == plan['obstacles'] == ctrl['obstacles'] == 1
    assert sim['collisions'] == 0, sim
    # The hand came within the monitor's 0.3 m search radius of the wall and stayed clear.
    assert 0.0 < sim['min_clearance_m'] < 0.3, sim
    assert plan['position_error_m'] < 0.01, plan


@pytest.mark.parametrize('args, expected', [
    (['--world', 'no_such_world'], 'no_such_world (shipped: '),
    (['--world', 'worlds/no_such_world.yaml'], 'no such world file'),
    (['--world'], '--world needs FILE'),
])
def test_run_sh_refuses_an_unknown_world_before_starting_anything(tmp_path, args, expected):
    logs = tmp_path / 'logs'
    logs.mkdir()
    env = dict(os.environ, HMPPI_LOG_DIR=str(logs), HMPPI_VENV=sys.prefix)
    p = subprocess.run(['bash', str(ROOT / 'scripts' / 'run.sh'), *args], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    assert p.returncode == 64, p.stdout + p.stderr
    assert expected in p.stderr, p.stderr
    if 'shipped' in expected:
        assert 'wall' in p.stderr.split('shipped:')[1].strip(' )\n').split(), p.stderr
    assert not any(logs.iterdir()), 'run.sh started something'
