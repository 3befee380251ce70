"""Reliability rules without ROS: stamp order, reach, clocks, log throttling, parameter
messages, the sim's braking hold, and the soak/fault tools' bookkeeping.

No rclpy.init here; the World runs PyBullet DIRECT.
"""

import math
import os
from types import SimpleNamespace

import numpy as np
import pytest
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

from hmppi_ros.core.description import load_robot
from hmppi_ros.ros import validation as v
from hmppi_ros.tools import faults, soak


# --------------------------------------------------------------------------------------------
# Stamps.

def test_stamp_gate_ignores_older_and_keeps_order():
    g = v.StampGate()
    assert g.accept(1.0) and g.accept(1.0)  # equal stamps pass (a repeat is harmless)
    assert g.accept(2.0)
    assert not g.accept(1.5) and g.ignored == 1
    assert g.last == 2.0  # an ignored message does not move the gate
    g.reset()  # the clock jumped back: a restarted source starts again from zero
    assert g.accept(0.001) and g.last == 0.001


def test_stamp_gate_check_commit_and_unstamped():
    g = v.StampGate(unstamped_ok=True)
    assert g.check(5.0)
    assert g.last is None  # check alone remembers nothing (a goal may still be rejected)
    g.commit(5.0)
    assert not g.check(4.0)
    assert g.accept(0.0) and g.last == 5.0  # unstamped: accepted, order unchanged
    g2 = v.StampGate()
    assert g2.accept(3.0) and not g2.accept(0.0)  # zero is just old without unstamped_ok


# --------------------------------------------------------------------------------------------
# Reach.

PANDA = load_robot('fixed')
MOBILE = load_robot('mobile')
IIWA = load_robot('iiwa')
SHOULDER = np.array([0.0, 0.0, PANDA.shoulder_height])
REACH = PANDA.reach
FLOOR = 0.044 + 0.08  # the Panda's lowest hand sphere pointing down: 4.4 cm out, 8 cm radius


def test_hand_clearance_and_shoulder_from_the_description():
    assert v.hand_clearance(PANDA) == pytest.approx(FLOOR)
    assert v.min_hand_height(PANDA) == pytest.approx(FLOOR)
    assert v.hand_clearance(IIWA) == pytest.approx(0.007 + 0.06)  # its flange sphere
    np.testing.assert_allclose(v.shoulder_position(PANDA), [0.0, 0.0, 0.333])
    np.testing.assert_allclose(v.shoulder_position(MOBILE), [0.0, 0.0, 0.34 + 0.333])
    np.testing.assert_allclose(v.shoulder_position(IIWA), [0.0, 0.0, IIWA.shoulder_height])


def test_reachable_goals_pass_unchanged():
    for p in ([0.5, 0.2, 0.4], [0.45, -0.1, 0.45], [0.0, 0.3, 1.0], [0.3, 0.0, 0.13]):
        r = v.reach_check(p, PANDA)
        assert r.reachable and r.reason is None and r.shortfall == 0.0, p
        np.testing.assert_array_equal(r.target, p)


def test_beyond_reach_goes_to_the_closest_inner_point():
    p = np.array([1.4, 0.0, 0.5])
    r = v.reach_check(p, PANDA)
    assert not r.reachable and 'beyond the arm\'s reach' in r.reason
    d = np.linalg.norm(r.target - SHOULDER)
    assert d == pytest.approx(REACH - v.REACH_MARGIN_M)
    # On the ray from the shoulder, and the shortfall is the distance to the goal.
    u = (p - SHOULDER) / np.linalg.norm(p - SHOULDER)
    np.testing.assert_allclose((r.target - SHOULDER) / d, u, atol=1e-12)
    assert r.shortfall == pytest.approx(np.linalg.norm(p - r.target))


def test_reach_follows_the_robot():
    # Straight up from each robot's own shoulder: in just inside its reach, out just beyond.
    for robot in (PANDA, IIWA):
        top = robot.shoulder_height + robot.reach
        assert v.reach_check([0.0, 0.0, top - 0.005], robot).reachable, robot.name
        r = v.reach_check([0.0, 0.0, top + 0.005], robot)
        assert not r.reachable and f'reach of {robot.reach:.3f} m' in r.reason, robot.name
    # The iiwa's flange reaches 6.7 cm down: a goal at 9 cm is fine for it, not for the Panda.
    assert v.reach_check([0.4, 0.0, 0.09], IIWA).reachable
    assert not v.reach_check([0.4, 0.0, 0.09], PANDA).reachable


@pytest.mark.parametrize('p', [[0.5, 0.0, -0.2], [1.5, 0.5, -0.3], [0.0, 0.0, 2.0],
                               [-0.9, 0.4, 0.15], [0.4, 0.1, 0.05]])
def test_unreachable_target_is_the_closest_point_of_the_shrunk_workspace(p):
    r = v.reach_check(p, PANDA)
    assert not r.reachable
    rad, z_min = REACH - v.REACH_MARGIN_M, FLOOR + v.REACH_MARGIN_M
    assert np.linalg.norm(r.target - SHOULDER) <= rad + 1e-9 and r.target[2] >= z_min - 1e-9
    # No point of the (convex) set is closer to the goal than the target.
    rng = np.random.default_rng(0)
    pts = SHOULDER + rng.normal(size=(200000, 3)) * 0.5
    inside = (np.linalg.norm(pts - SHOULDER, axis=1) <= rad) & (pts[:, 2] >= z_min)
    best = np.linalg.norm(pts[inside] - p, axis=1).min()
    assert r.shortfall <= best + 1e-9
    if p[2] < FLOOR:
        assert 'touch the floor' in r.reason


def test_mobile_reach_is_the_height_band():
    r = v.reach_check([5.0, -3.0, 0.6], MOBILE)
    assert r.reachable  # the base drives there
    top = 0.34 + 0.333 + MOBILE.reach
    r = v.reach_check([1.0, 0.0, 2.0], MOBILE)
    assert not r.reachable and 'above the arm' in r.reason
    assert r.target[2] == pytest.approx(top - v.REACH_MARGIN_M)
    np.testing.assert_allclose(r.target[:2], [1.0, 0.0])
    r = v.reach_check([1.0, 0.0, 0.05], MOBILE)
    assert not r.reachable and 'touch the floor' in r.reason
    assert r.target[2] == pytest.approx(FLOOR + v.REACH_MARGIN_M)


@pytest.mark.parametrize('name', ['fixed', 'iiwa'])
def test_description_reach_bounds_the_kinematics(name):
    import torch

    from hmppi_ros.core.robot import ArmKinematics
    robot = load_robot(name)
    kin = ArmKinematics(robot, dtype=torch.float64)
    g = torch.Generator().manual_seed(1)
    lo = torch.tensor(robot.q_min, dtype=torch.float64)
    hi = torch.tensor(robot.q_max, dtype=torch.float64)
    q = lo + (hi - lo) * torch.rand(200000, robot.n_joints, generator=g, dtype=torch.float64)
    pos, _ = kin.forward(q)
    d = (pos - torch.as_tensor(v.shoulder_position(robot))).norm(dim=-1)
    # The description's reach is the FK maximum to 5 mm (the check moves unreachable goals
    # 3 cm inside anyway), and not a loose bound.
    assert robot.reach - 0.03 < float(d.max()) <= robot.reach + 0.005


# --------------------------------------------------------------------------------------------
# Clocks, levels, throttling.

def test_clock_monitor_stall_and_jump_back():
    c = v.ClockMonitor(stall_after=1.0)
    assert c.stalled_for(0.0) == 0.0 and not c.stalled(10.0)
    assert c.update(5.0, 100.0) == 0.0
    c.update(5.0, 100.8)
    assert not c.stalled(100.8) and c.stalled_for(100.8) == pytest.approx(0.8)
    assert c.stalled(101.5)
    assert c.update(0.2, 102.0) == pytest.approx(4.8) and c.jumps_back == 1
    assert not c.stalled(102.5)


def test_level_max():
    assert v.level_max('ok', 'warn') == 'warn'
    assert v.level_max('error', 'warn', 'ok') == 'error'


def test_log_throttle_per_key():
    t = v.LogThrottle(1.0)
    assert t.ready('a', 0.0) and t.ready('b', 0.1)  # keys are independent
    assert not t.ready('a', 0.5) and not t.ready('a', 0.9)
    assert t.ready('a', 1.01) and t.take_suppressed('a') == 2 and t.take_suppressed('a') == 0


def test_reason_key_groups_kinds_of_fault():
    k = v.reason_key
    assert k('expected 6 torques, got 5') == k('expected 6 torques, got 8')
    assert k('non-finite torque in [0.0, nan]') == k('non-finite torque in [inf, 1.0]')
    assert k('expected 6 torques, got 5') != k('non-finite torque in [nan]')


# --------------------------------------------------------------------------------------------
# Parameter messages.

def test_unknown_parameters_with_suggestions():
    declared = ['physics_rate', 'push.force', 'use_sim_time']
    got = v.unknown_parameters(['physics_rat', 'use_sim_time', 'qos_overrides./clock.x',
                                'zzz'], declared)
    assert got == [('physics_rat', 'physics_rate'), ('zzz', None)]
    text = v.describe_unknown(got, '/hmppi_sim')
    assert text == ('unknown parameter(s) for /hmppi_sim: "physics_rat" (did you mean '
                    '"physics_rate"?), "zzz"')


def test_parameter_error_is_one_clean_line():
    exc = InvalidParameterValueException(
        'physics_rate', 50.0,
        'Parameter physics_rate out of range Min: 100.0, Max: 10000.0, value: 50.0')
    assert v.parameter_error('physics_rate', exc) == \
        'parameter "physics_rate": out of range [100.0, 10000.0] (got 50.0)'
    exc = InvalidParameterValueException(
        'robot', 'tank', 'set: parameter "robot": must be one of fixed, mobile (got \'tank\')')
    assert v.parameter_error('robot', exc) == \
        'parameter "robot": must be one of fixed, mobile (got \'tank\')'
    exc = InvalidParameterTypeException(Parameter('rate', value='abc'), 'DOUBLE')
    text = v.parameter_error('rate', exc)
    assert text.startswith('parameter "rate": ') and 'DOUBLE' in text and not text.endswith(
        ': rate')


# --------------------------------------------------------------------------------------------
# The simulator's hold (gravity compensation + joint damping, braking through M).

def _moving_world():
    from hmppi_ros.core.config import SimConfig
    from hmppi_ros.sim.world import World
    w = World(SimConfig())
    model = w.dynamics_model()
    for _ in range(300):  # 0.3 s of a shoulder swing plus an elbow lift: hand at ~0.39 m/s
        q, qd = w.joint_state()
        w.step(model.bias(q, qd) + np.array([2.0, 0.0, 0.0, -1.5, 0.0, 0.0, 0.0]))
    return w


def test_sim_hold_brakes_then_holds_still():
    from hmppi_ros.ros.sim_node import HOLD_BRAKE_RATE, hold_torque
    w = _moving_world()
    try:
        p0 = np.array(w.ee_pose()[0])
        assert np.abs(w.joint_state()[1]).max() > 1.5  # really moving (rad/s)
        path = []
        for i in range(5000):
            w.step(hold_torque(w, damping=2.0))
            path.append(np.array(w.ee_pose()[0]) if i % 10 == 0 else path[-1])
        path = np.array(path)
        # Braking with a 1 / HOLD_BRAKE_RATE = 0.1 s time constant: 0.39 m/s coasts ~4 cm.
        assert np.linalg.norm(path - p0, axis=1).max() < 0.05
        assert np.linalg.norm(w.joint_state()[1]) < 1e-3
        last2 = path[-2000:]
        assert np.linalg.norm(last2 - last2[0], axis=1).max() < 1e-3
        assert HOLD_BRAKE_RATE * w.dt < 0.1  # far inside the discrete-time stable range
    finally:
        w.close()


def test_plain_damping_hold_coasts_further():
    # Why the brake exists: with the configured joint damping alone the arm coasts on.
    from hmppi_ros.ros.sim_node import hold_torque
    far = []
    for brake in (0.0, 10.0):
        w = _moving_world()
        try:
            p0 = np.array(w.ee_pose()[0])
            for _ in range(1000):
                w.step(hold_torque(w, damping=2.0, brake_rate=brake))
            far.append(float(np.linalg.norm(np.array(w.ee_pose()[0]) - p0)))
        finally:
            w.close()
    assert far[0] > 2.0 * far[1], far


# --------------------------------------------------------------------------------------------
# Tool bookkeeping.

def test_log_events_reads_ros_log_lines(tmp_path):
    (tmp_path / 'sim.log').write_text(
        'pybullet build time: x\n'
        '[INFO] [100.5] [hmppi_sim]: torque commands resumed after 1.0 s of holding\n'
        '[WARN] [200.25] [hmppi_sim]: no valid torque command for 50 ms (last at t = 1 s)\n'
        '[WARN] [300.0] [hmppi_sim]: no valid torque command for 50 ms (last at t = 2 s)\n')
    stack = SimpleNamespace(log_dir=tmp_path)
    ev = faults.log_events(stack, 'sim', faults.SIM_HOLD_LINE)
    assert [t for t, _ in ev] == [200.25, 300.0]
    assert faults.log_events(stack, 'sim', faults.SIM_HOLD_LINE, after=250.0)[0][0] == 300.0
    assert faults.log_events(stack, 'planner', 'x') == []  # no such log


def test_soak_per_minute_steady_and_rss():
    t0 = 1000.0
    series = [(t0 + s, 200.0 if s < 60 else 150.0) for s in range(0, 120)]
    series.append((t0 + 5.5, math.nan))
    series.append((t0 + 6.5, True))  # not a number for this purpose
    b = soak.per_minute(series, t0, 2.0)
    assert [x['n'] for x in b] == [60, 60]
    assert b[0]['median'] == 200.0 and b[1]['min'] == 150.0
    assert not soak.steady(b)
    assert soak.steady(soak.per_minute([(t0 + s, 100.0 + s % 3) for s in range(120)], t0, 2))
    base, final, peak, growth = soak.rss_growth(
        [(t0 + 10, 100), (t0 + 60, 200), (t0 + 300, 210), (t0 + 600, 205)], t0, 60.0)
    assert (base, final, peak) == (200, 205, 210) and growth == pytest.approx(0.025)
    assert soak.rss_growth([(t0, 1)], t0, 60.0) == (None, None, None, None)
    rss, cpu = soak.proc_sample(os.getpid())
    assert rss > 1000 and cpu > 0.0
    assert soak.proc_sample(2 ** 22 + 12345) == (None, None)
