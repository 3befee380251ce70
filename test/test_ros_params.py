"""ROS parameters from the config dataclasses, and small node-glue pieces.

Each test inits rclpy in a private context (own domain, localhost discovery); nothing talks to
another process.
"""

import numpy as np
import pytest
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter

from conftest import DOMAIN_RANGE
from hmppi_ros.core import config as c
from hmppi_ros.ros import ros_params
from hmppi_ros.ros.controller_node import hold_reference
from hmppi_ros.ros.planner_node import GoalTracker
from hmppi_ros.stack.domain import DomainLease

SIM_LIVE = ('command_timeout', 'max_push_force', 'push.force', 'push.duration', 'push.link')


@pytest.fixture
def make_node():
    """Return ``f(name, args) -> node`` in a private context; everything is torn down after."""
    made = []
    lease = DomainLease(*DOMAIN_RANGE)

    def make(name, args=()):
        ctx = Context()
        rclpy.init(context=ctx, domain_id=lease.domain_id, args=['test', '--ros-args', *args])
        node = rclpy.create_node(name, context=ctx)
        made.append((node, ctx))
        return node

    yield make
    for node, ctx in made:
        node.destroy_node()
        ctx.try_shutdown()
    lease.release()


@pytest.mark.parametrize('robot', ['fixed', 'mobile', 'iiwa'])
def test_params_file_matches_load_config(make_node, robot):
    path = str(c.config_path(robot))
    expected = c.load_all(path)
    for name, want in zip(('hmppi_sim', 'hmppi_planner', 'hmppi_controller'), expected):
        node = make_node(name, ['--params-file', path])
        cfg, _ = ros_params.declare_config(node, c.NODE_CONFIGS[name])
        assert cfg == want


def test_descriptor_has_description_unit_and_range(make_node):
    node = make_node('hmppi_sim')
    ros_params.declare_config(node, c.SimConfig, live=SIM_LIVE)
    d = node.describe_parameter('physics_rate')
    assert d.type == ParameterType.PARAMETER_DOUBLE
    assert 'unit: Hz' in d.description and 'range: [100.0, 10000.0]' in d.description
    assert d.floating_point_range[0].from_value == 100.0
    assert d.read_only
    d = node.describe_parameter('push.force')
    assert d.type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert 'unit: N' in d.description and 'exactly 3 values' in d.additional_constraints
    assert not d.read_only
    assert node.describe_parameter('robot').type == ParameterType.PARAMETER_STRING


def test_runtime_set_is_validated(make_node):
    node = make_node('hmppi_sim')
    cfg, _ = ros_params.declare_config(node, c.SimConfig, live=SIM_LIVE)
    ok = node.set_parameters([Parameter('push.force', value=[1.0, 2.0, 3.0])])[0]
    assert ok.successful
    assert cfg.push.force == [1.0, 2.0, 3.0]  # the live config follows
    bad = node.set_parameters([Parameter('push.force', value=[1.0, 2.0])])[0]
    assert not bad.successful and 'expected 3 values' in bad.reason
    assert cfg.push.force == [1.0, 2.0, 3.0]
    # Both bounds: the ROS descriptor range refuses it; one bound: our callback does.
    bad = node.set_parameters([Parameter('command_timeout', value=20.0)])[0]
    assert not bad.successful and 'out of range' in bad.reason
    bad = node.set_parameters([Parameter('max_push_force', value=-1.0)])[0]
    assert not bad.successful and '"max_push_force": must be >= 0.0' in bad.reason
    ro = node.set_parameters([Parameter('physics_rate', value=500.0)])[0]
    assert not ro.successful and 'read-only' in ro.reason
    assert cfg.physics_rate == 1000.0


def test_cross_field_validation_on_set(make_node):
    node = make_node('hmppi_planner')
    cfg, _ = ros_params.declare_config(node, c.PlannerConfig, live=('goal_orientation',))
    bad = node.set_parameters([Parameter('goal_orientation', value=[0.0, 0.0, 0.0, 0.0])])[0]
    assert not bad.successful and 'zero quaternion' in bad.reason
    assert cfg.goal_orientation == [1.0, 0.0, 0.0, 0.0]


def test_integer_override_for_double_is_accepted(make_node):
    node = make_node('hmppi_sim', ['-p', 'physics_rate:=500', '-p', 'push.force:=[1, 2, 3]'])
    cfg, _ = ros_params.declare_config(node, c.SimConfig)
    assert cfg.physics_rate == 500.0 and isinstance(cfg.physics_rate, float)
    assert cfg.push.force == [1.0, 2.0, 3.0]


def test_bad_override_fails_at_declaration(make_node):
    node = make_node('hmppi_sim', ['-p', 'physics_rate:=50.0'])
    with pytest.raises((ParameterException, c.ConfigError)):
        ros_params.declare_config(node, c.SimConfig)
    node = make_node('hmppi_sim', ['-p', 'robot:=tank'])
    with pytest.raises((ParameterException, c.ConfigError), match='tank'):
        ros_params.declare_config(node, c.SimConfig)


def test_on_change_callback(make_node):
    seen = []
    node = make_node('hmppi_planner')
    ros_params.declare_config(node, c.PlannerConfig, live=('goal_position',),
                              on_change=seen.append)
    assert node.set_parameters([Parameter('goal_position', value=[0.4, 0.0, 0.5])])[0].successful
    assert seen == [['goal_position']]


def test_default_sim_time(make_node):
    node = make_node('hmppi_planner')
    ros_params.default_sim_time(node)
    assert node.get_parameter('use_sim_time').value is True
    node = make_node('hmppi_planner', ['-p', 'use_sim_time:=false'])
    ros_params.default_sim_time(node)
    assert node.get_parameter('use_sim_time').value is False


def test_goal_tracker_hold():
    tr = GoalTracker(0.01, 0.1, hold_s=0.25)
    tr.new_goal(1.0)
    assert not tr.update(1.5, 0.05, 0.0)
    for t in np.arange(2.0, 2.24, 0.01):
        assert not tr.update(t, 0.005, 0.05)
    assert tr.update(2.25, 0.005, 0.05)
    assert tr.time_to_goal == pytest.approx(1.0)
    assert not tr.update(2.3, 0.005, 0.2)  # pushed out: not reached any more
    assert tr.time_to_goal == pytest.approx(1.0)  # first success is kept
    tr.new_goal(3.0)
    assert not tr.reached and tr.time_to_goal is None


def test_hold_reference():
    ref = hold_reference(2.0, np.arange(7.0), base=[1.0, 2.0, 0.5])
    q, qd, qdd, base = ref.sample(5.0)
    np.testing.assert_allclose(q, np.arange(7.0))
    np.testing.assert_allclose(qd, 0.0)
    np.testing.assert_allclose(base, [1.0, 2.0, 0.5])
    assert hold_reference(0.0, np.zeros(7)).base is None
    six = hold_reference(1.0, np.ones(6))  # any arm: the knot has the arm's joint count
    assert six.q.shape == six.qd.shape == six.qdd.shape == (1, 6)
