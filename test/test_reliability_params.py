"""Bad parameters at start-up name the key; rclpy's behaviour when sim time jumps back.

Each test inits rclpy in a private context (own leased domain, HMPPI_TEST_DOMAINS, localhost
discovery); nothing talks to another process.
"""

import os
import threading
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from conftest import DOMAIN_RANGE, exclude_ids
from hmppi_ros.ros import base_node as bn
from hmppi_ros.ros import msgs
from hmppi_ros.ros import ros_params
from hmppi_ros.core import config as c
from hmppi_ros.stack.domain import DomainLease


@pytest.fixture
def lease():
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    d = DomainLease(*DOMAIN_RANGE, exclude=exclude_ids())
    yield d.domain_id
    d.release()


@pytest.fixture
def make_node(lease):
    """Return ``f(name, args, **kw) -> (node, context)``; everything is torn down after."""
    made = []

    def make(name, args=(), **kw):
        ctx = Context()
        rclpy.init(context=ctx, domain_id=lease, args=['test', '--ros-args', *args])
        node = rclpy.create_node(name, context=ctx, **kw)
        made.append((node, ctx))
        return node, ctx

    yield make
    for node, ctx in made:
        node.destroy_node()
        ctx.try_shutdown()


@pytest.mark.parametrize('args, match', [
    (['-p', 'physics_rat:=500.0'],
     r'unknown parameter\(s\) for /hmppi_sim: "physics_rat" \(did you mean "physics_rate"\?\)'),
    (['-p', 'physics_rate:=50.0'],
     r'node /hmppi_sim: parameter "physics_rate": out of range \[100.0, 10000.0\] \(got 50.0\)'),
    (['-p', 'physics_rate:=abc'], r'parameter "physics_rate": .*expecting type \'DOUBLE\''),
    (['-p', 'push.force:=[1.0, 2.0]'], r'parameter "push.force": expected 3 values'),
])
def test_bad_startup_parameter_names_the_key(make_node, args, match):
    node, _ = make_node('hmppi_sim', args)
    with pytest.raises(c.ConfigError, match=match):
        ros_params.declare_config(node, c.SimConfig)


def test_known_and_foreign_overrides_pass(make_node):
    path = str(c.config_path('fixed'))
    node, _ = make_node('hmppi_planner', ['--params-file', path, '-p', 'use_sim_time:=true',
                                          '-p', 'qos_overrides./clock.subscription.depth:=1'])
    cfg, _ = ros_params.declare_config(node, c.PlannerConfig)
    assert cfg.rate == 10.0


def test_sim_time_jump_back_keeps_timers_and_calls_back(make_node):
    """What the nodes rely on when a restarted simulator starts /clock from zero again.

    Measured with the EventsExecutor the nodes use: the sim-time timer keeps firing after the
    jump (rcl re-arms it one period after the new time) and the jump callback runs once.
    """
    node, ctx = make_node('jumpy', parameter_overrides=[Parameter('use_sim_time', value=True)])
    pub_node, pub_ctx = make_node('clock_source')
    qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE)
    pub = pub_node.create_publisher(Clock, '/clock', qos)
    fires, jumps = [], []
    node.create_timer(0.05, lambda: fires.append(bn.sim_seconds(node)))
    handle = bn.on_clock_jump_back(node, jumps.append)
    assert handle is not None
    from rclpy.experimental import EventsExecutor  # the nodes' executor (base_node)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    stop = threading.Event()
    phase = {'t': 0.0, 'back_at': None}

    def clock():
        # 10 ms of sim time per ms of wall time: 1.5 s, then back to 0 and on to 1.5 s.
        while not stop.is_set():
            phase['t'] += 0.01
            if phase['back_at'] is None and phase['t'] > 1.5:
                phase['back_at'] = len(fires)
                phase['t'] = 0.01
            pub.publish(Clock(clock=msgs.to_stamp(phase['t'])))
            time.sleep(0.001)

    th = threading.Thread(target=clock, daemon=True)
    try:
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        th.start()
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.02)
            b = phase['back_at']
            if b is not None and len(fires) > b + 10 and fires[-1] > 0.5:
                break
    finally:
        stop.set()
        th.join(5.0)
        ex.shutdown(timeout_sec=1.0)
    b = phase['back_at']
    assert b is not None and b > 5, fires
    after = fires[b:]
    assert len(after) > 10, fires  # the timer survived the jump
    assert min(after) < 0.5 < max(fires[:b])
    assert len(jumps) == 1 and jumps[0] == pytest.approx(1.5, abs=0.2), jumps
