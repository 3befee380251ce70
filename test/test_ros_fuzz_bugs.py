"""The four node bugs the fuzz found (issue 15), each sent alone to real node processes.

1. ``set_parameters`` with a value of no valid type (type 10, 255), a NOT_SET value, or a value
   of the wrong type: refused with a reason, the node lives (rclpy raised out of the service
   callback and killed the process).
2. ``~/apply_wrench`` with a 1e308 N*m torque (finite, huge): rejected with a log line that
   names the limit, counted in the sim's ``/diagnostics``; the physics stays finite.
3. A ``/clock`` with negative seconds (and one backwards): the planner and controller drop it
   with a log line and live (rclpy's Time refused the negative value inside the time source).
4. One far-future stamp on ``joint_states`` does not block the later valid messages; a runtime
   change of ``use_sim_time`` is refused (read-only after start).

Real processes in an isolated ROS_DOMAIN_ID (conftest's ``start_stack``), localhost discovery;
every wait is on a message, a reply or a log line.
"""

import math
import time

from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from hmppi_ros.ros import base_node as bn
from hmppi_ros.ros import validation
from hmppi_ros.tools import faults

pytestmark = pytest.mark.ros

NODES = ('hmppi_sim', 'hmppi_planner', 'hmppi_controller')
# use_sim_time of each node in the fixed stack (the sim owns the clock).
SIM_TIME = {'hmppi_sim': False, 'hmppi_planner': True, 'hmppi_controller': True}


def call(probe, client, request, timeout=30.0):
    """Call a service; fail at once (with the logs) when a node dies meanwhile."""
    assert client.wait_for_service(timeout_sec=timeout * faults.PATIENCE), client.srv_name
    fut = client.call_async(request)
    probe.until(lambda: fut.done() or probe.stack.dead(), timeout,
                f'an answer from {client.srv_name}')
    assert not probe.stack.dead(), f'{probe.stack.dead()}\n{probe.stack.logs()}'
    return fut.result()


def resend_until(probe, pub, messages, predicate, what, every=0.05, timeout=30.0):
    """Publish ``messages`` every ``every`` s until ``predicate()``.

    The nodes read ``/clock`` and ``joint_states`` best-effort with depth 1 beside a 1 kHz
    stream, so one message may be overwritten before it is read.
    """
    last = [0.0]

    def done():
        if time.monotonic() - last[0] > every:
            for m in messages:
                pub.publish(m)
            last[0] = time.monotonic()
        return predicate()
    probe.until(done, timeout, what)


def value(type_, **fields):
    v = ParameterValue(type=type_)
    for k, x in fields.items():
        setattr(v, k, x)
    return v


def bad_parameter_requests(node):
    """``[(what, [Parameter])]``: invalid types, NOT_SET, wrong types, use_sim_time."""
    return [
        ('type 10 (no such type)', [Parameter(name='use_sim_time', value=value(10))]),
        ('type 255 on a node parameter', [Parameter(name='robot', value=value(255))]),
        ('NOT_SET on use_sim_time', [Parameter(name='use_sim_time',
                                               value=value(ParameterType.PARAMETER_NOT_SET))]),
        ('a string for use_sim_time', [Parameter(name='use_sim_time', value=value(
            ParameterType.PARAMETER_STRING, string_value='yes'))]),
        ('use_sim_time flipped', [Parameter(name='use_sim_time', value=value(
            ParameterType.PARAMETER_BOOL, bool_value=not SIM_TIME[node]))]),
        ('an unknown name with type 99', [Parameter(name='x' * 300, value=value(99))]),
    ]


def test_bad_set_parameters_are_refused_and_no_node_dies(start_stack):
    s, obs = start_stack('fixed')
    probe = faults.Probe(s, obs)
    probe.up(timeout=240.0)
    for node in NODES:
        cli = obs.node.create_client(SetParameters, f'/{node}/set_parameters')
        atomic = obs.node.create_client(SetParametersAtomically,
                                        f'/{node}/set_parameters_atomically')
        for what, params in bad_parameter_requests(node):
            req = SetParameters.Request()
            req.parameters = params
            res = call(probe, cli, req)
            assert len(res.results) == len(params), (node, what)
            r = res.results[0]
            assert not r.successful and r.reason, (node, what, r)
            areq = SetParametersAtomically.Request()
            areq.parameters = params
            ar = call(probe, atomic, areq).result
            assert not ar.successful and ar.reason, (node, what, ar)
            assert not s.dead(), f'{node} died on {what}\n{s.logs()}'
        # A valid request in the same batch as an invalid one: each gets its own answer.
        req = SetParameters.Request()
        req.parameters = [Parameter(name='use_sim_time', value=value(10)),
                          Parameter(name='nonexistent_parameter', value=value(
                              ParameterType.PARAMETER_BOOL, bool_value=True))]
        res = call(probe, cli, req)
        assert [r.successful for r in res.results] == [False, False]
        assert 'invalid type 10' in res.results[0].reason, res.results[0].reason
        # Setting use_sim_time to what it is is no change: accepted.
        req = SetParameters.Request()
        req.parameters = [Parameter(name='use_sim_time', value=value(
            ParameterType.PARAMETER_BOOL, bool_value=SIM_TIME[node]))]
        assert call(probe, cli, req).results[0].successful, node
    # use_sim_time is still what it was, on every node.
    for node, want in SIM_TIME.items():
        gc = obs.node.create_client(GetParameters, f'/{node}/get_parameters')
        req = GetParameters.Request()
        req.names = ['use_sim_time']
        got = call(probe, gc, req).values
        assert len(got) == 1 and got[0].type == ParameterType.PARAMETER_BOOL, (node, got)
        assert got[0].bool_value is want, node
    # Still running the loop: fresh diagnostics from every node; the planner counts them.
    t0 = time.time()
    probe.until(lambda: all(probe.diag(n, t0) for n in ('sim', 'planner', 'controller')),
                30.0, 'fresh diagnostics')
    n_cases = len(bad_parameter_requests('hmppi_planner'))
    # All but the string for use_sim_time (rclpy refuses a wrong type for a typed parameter
    # itself), each as set and as set-atomically, and the invalid type of the mixed batch.
    assert probe.diag('planner')['refused_parameter_sets'] >= 2 * (n_cases - 1) + 1
    assert probe.diag('controller')['refused_parameter_sets'] >= 2 * (n_cases - 1) + 1
    lines = faults.log_events(s, 'controller', 'refused set_parameters')
    assert lines and 'invalid type' in lines[0][1], lines
    assert not s.dead()


def wrench(link, force=(0.0, 0.0, 0.0), torque=(0.0, 0.0, 0.0)):
    m = WrenchStamped()
    m.header.frame_id = link
    m.wrench.force.x, m.wrench.force.y, m.wrench.force.z = (float(v) for v in force)
    m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = (float(v) for v in torque)
    return m


def test_huge_wrench_torque_is_rejected_and_counted(start_stack):
    s, obs = start_stack('fixed', nodes=('sim',))
    probe = faults.Probe(s, obs)
    probe.until(lambda: probe.poses and probe.diag('sim') is not None, 120.0, 'the sim')
    link = probe.robot.ee_link
    pub = obs.node.create_publisher(WrenchStamped, '/hmppi_sim/apply_wrench', bn.QOS_RELIABLE)
    probe.until(lambda: pub.get_subscription_count() > 0, 30.0, 'the ~/apply_wrench reader')
    limit = validation.MAX_WRENCH_TORQUE_NM
    for torque in ((0.0, 0.0, 1e308), (0.0, -1.5 * limit, 0.0), (math.nan, 0.0, 0.0)):
        t0 = time.time()
        pub.publish(wrench(link, torque=torque))
        probe.until(lambda: faults.log_events(s, 'sim', 'rejected ~/apply_wrench', t0), 30.0,
                    f'the sim to reject torque {torque}')
    line = faults.log_events(s, 'sim', 'rejected ~/apply_wrench')[0][1]
    assert 'torque' in line and f'{limit:g}' in line, line
    # Counted in /diagnostics.
    t0 = time.time()
    probe.until(lambda: (probe.diag('sim', t0) or {}).get('rejected_wrenches', 0) >= 3, 30.0,
                'rejected_wrenches >= 3')
    # Never applied: the hand stays finite and still (the sim holds the arm).
    t_end = probe.sim_now() + 0.5
    probe.until_sim(t_end)
    pts = probe.window(t_end - 1.0, t_end)
    assert len(pts) > 10 and np.all(np.isfinite(pts))
    assert np.ptp(pts, axis=0).max() < 0.01
    # A torque within the limit is held, a zero one clears it.
    t0 = time.time()
    pub.publish(wrench(link, torque=(0.0, 0.0, 0.5 * limit)))
    probe.until(lambda: faults.log_events(s, 'sim', f'~/apply_wrench holding on {link}', t0),
                30.0, 'the sim to hold the wrench')
    pub.publish(wrench(link))
    probe.until(lambda: faults.log_events(s, 'sim', f'~/apply_wrench cleared on {link}', t0),
                30.0, 'the sim to clear the wrench')
    assert not s.dead(), s.logs()


def stack_with_writer(start_stack, cls, topic):
    """A fixed stack that is up, and our writer on ``topic`` once planner and controller read it.

    :returns: ``(stack, observer, probe, publisher)``
    """
    s, obs = start_stack('fixed')
    probe = faults.Probe(s, obs)
    probe.up(timeout=240.0)
    pub = obs.node.create_publisher(cls, topic, bn.QOS_RELIABLE)
    probe.until(lambda: pub.get_subscription_count() >= 2, 30.0, f'the {topic} readers')
    return s, obs, probe, pub


def test_negative_and_backward_clock_do_not_kill_planner_or_controller(start_stack):
    s, obs, probe, pub = stack_with_writer(start_stack, Clock, '/clock')

    def clock(sec, nsec=0):
        m = Clock()
        m.clock.sec, m.clock.nanosec = sec, nsec
        return m

    t0 = time.time()
    negative = [clock(-5), clock(-(2 ** 31)), clock(-1, 999999999)]
    resend_until(probe, pub, negative, lambda: all(
        faults.log_events(s, key, 'dropped /clock: negative', t0)
        for key in ('planner', 'controller')), 'both nodes to drop the negative /clock')
    # Backwards (to 0.5 s) and far forwards (2^31 - 1 s, then back to the sim's clock): each
    # node takes it as a restarted clock, resets, and follows the sim's clock again.
    for m in (clock(0, 500000000), clock(2 ** 31 - 1)):
        t1 = time.time()
        resend_until(probe, pub, [m], lambda: all(
            faults.log_events(s, key, 'sim time jumped back', t1)
            for key in ('planner', 'controller')), f'both nodes to see {m.clock}')
    assert not s.dead(), s.logs()
    # Both keep working on the sim's clock: a goal is reached.
    goal = faults.two_goals(s.params_file)[1]
    t0 = time.time()
    probe.send_goal(goal, stamp=0.0)
    probe.until_goal(goal)
    probe.until_reached(timeout=120.0, after=t0)
    assert probe.diag('planner', t0)['dropped_clocks'] >= 1
    assert not s.dead(), s.logs()


def test_far_future_stamp_does_not_block_later_messages(start_stack):
    s, obs, probe, pub = stack_with_writer(start_stack, JointState, 'joint_states')
    t0 = time.time()
    js = JointState()
    js.header.stamp.sec = int(probe.sim_now()) + 100000
    js.name = list(probe.robot.joints)
    js.position = list(map(float, probe.robot.ready_q))
    js.velocity = [0.0] * probe.robot.n_joints
    js.effort = [0.0] * probe.robot.n_joints
    # The controller gets a callback per delivered state; the planner takes only the newest
    # on its 10 Hz tick, so the sim's next state usually replaces the injected one unread
    # (that is ignoring it too). Both must then go on with the sim's states.
    resend_until(probe, pub, [js], lambda: faults.log_events(s, 'controller', 'in the future',
                                                             t0),
                 'the controller to ignore the far-future joint_states')
    planner_saw = bool(faults.log_events(s, 'planner', 'in the future', t0))
    # The sim's own joint states still flow: the stack reaches a goal.
    goal = faults.two_goals(s.params_file)[0]
    t0 = time.time()
    probe.send_goal(goal, stamp=0.0)
    probe.until_goal(goal)
    probe.until_reached(timeout=120.0, after=t0)
    if planner_saw:
        assert probe.diag('planner')['ignored_future'] >= 1
    assert probe.diag('controller')['ignored_out_of_order'] >= 1
    # A goal stamped far ahead (a tool on its wall clock) is taken, and later goals too.
    far = faults.two_goals(s.params_file)[1]
    probe.send_goal(far, stamp=probe.sim_now() + 1e6)
    probe.until_goal(far)
    probe.send_goal(goal, stamp=probe.sim_now())
    probe.until_goal(goal)
    assert not s.dead(), s.logs()


def test_diagnostics_carry_the_mppi_nonfinite_counters(start_stack):
    # The MPPI core's guard (core/mppi.py): resets so far and this cycle's non-finite samples.
    s, obs = start_stack('fixed')
    probe = faults.Probe(s, obs)
    probe.up(timeout=240.0)
    t0 = time.time()
    probe.until(lambda: all('nonfinite_resets' in (probe.diag(n, t0) or {})
                            for n in ('planner', 'controller')), 30.0, 'the counters')
    for n in ('planner', 'controller'):
        d = probe.diag(n)
        for k in ('nonfinite_resets', 'nonfinite_samples'):
            assert isinstance(d[k], (int, float)) and d[k] == 0, (n, k, d.get(k))
