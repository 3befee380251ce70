"""Force control pieces (core/force.py): the hybrid eq. 1, the force loop's modes, the cost."""

import math

import numpy as np
import pytest
import torch

from hmppi_ros.core.costs import CostContext, Rollout
from hmppi_ros.core.description import load_robot
from hmppi_ros.core.config import ControllerConfig, PlannerConfig, WipeConfig
from hmppi_ros.core.force import (APPROACH, BaseServo, CONTACT, DESCEND, DONE, ForceControlConfig,
                                  ForceRegulator, FREE, HOVER, HybridForceLaw, LowPass, SETTLE,
                                  STROKE, WipePathCost, WipePathCostConfig, WipeSession)
from hmppi_ros.core.task import parse_task
from hmppi_ros.core.robot import Frames


class ToyModel:
    """A fixed random 7-joint model: SPD mass matrix, full-rank Jacobian, constant bias."""

    def __init__(self, seed=3):
        rng = np.random.default_rng(seed)
        a = rng.normal(size=(7, 7))
        self.m = a @ a.T + 0.5 * np.eye(7)
        self.jac = rng.normal(size=(6, 7))
        self.b = rng.normal(size=7)

    def mass_matrix(self, q):
        return self.m

    def bias(self, q, qd):
        return self.b

    def hand_jacobian(self, q):
        return self.jac[:3], self.jac[3:]

    def task_acceleration(self, tau):
        """Hand acceleration (linear, angular) the torque gives at rest, free of contact."""
        return self.jac @ np.linalg.solve(self.m, tau - self.b)


def _law(model, **cfg):
    return HybridForceLaw(model, np.full(7, 400.0), np.full(7, 40.0), np.full(7, 1e6),
                          ForceControlConfig(**cfg), damping=0.0, period=0.005)


def test_free_mode_is_plain_computed_torque():
    model = ToyModel()
    law = _law(model)
    rng = np.random.default_rng(0)
    q, qd, q_des, qd_des, qdd = (rng.normal(size=7) for _ in range(5))
    tau = law.torque(q, qd, q_des, qd_des, qdd, FREE)
    a_m = qdd + 400.0 * (q_des - q) + 40.0 * (qd_des - qd)
    assert np.allclose(tau, model.m @ a_m + model.b)


def test_contact_mode_presses_along_the_normal_only():
    model = ToyModel()
    law = _law(model, normal_damping=0.0)
    z = np.zeros(7)
    tau = law.torque(z, z, z, z, z, CONTACT, normal=(0, 0, 1), f_cmd=12.0)
    # The hand pushes down on the surface with 12 N and nothing else (J^T F, F = -12 z).
    wrench = np.linalg.lstsq(model.jac.T, tau - model.b, rcond=None)[0]
    assert np.allclose(wrench, [0, 0, -12.0, 0, 0, 0], atol=1e-9)


def test_contact_mode_removes_only_the_normal_part_of_the_motion_command():
    model = ToyModel()
    law = _law(model, normal_damping=0.0)
    rng = np.random.default_rng(1)
    z = np.zeros(7)
    qdd = rng.normal(size=7)
    n = np.array([0.0, 0.6, 0.8])
    tau = law.torque(z, z, z, z, qdd, CONTACT, normal=n, f_cmd=0.0)
    acc = model.task_acceleration(tau)
    wanted = model.jac @ qdd
    assert acc[:3] @ n == pytest.approx(0.0, abs=1e-9)              # no normal acceleration
    tangent = np.cross(n, [1.0, 0.0, 0.0])
    assert acc[:3] @ tangent == pytest.approx(wanted[:3] @ tangent)  # the stroke is kept
    assert np.allclose(acc[3:], wanted[3:])                          # and the rotation
    # The null-space part of the command is kept too: only a task-space force was added.
    extra = tau - (model.m @ qdd + model.b)
    w = np.linalg.lstsq(model.jac.T, extra, rcond=None)[0]
    assert np.allclose(model.jac.T @ w, extra)


def test_approach_mode_lowers_the_hand_at_the_approach_speed():
    model = ToyModel()
    law = _law(model, approach_speed=0.02, approach_gain=40.0, approach_ki=400.0,
               approach_limit=10.0)
    z = np.zeros(7)
    tau = law.torque(z, z, z, z, z, APPROACH, normal=(0, 0, 1))
    acc = model.task_acceleration(tau)
    # At rest the velocity loop asks for 40/s * 0.02 m/s = 0.8 m/s^2 downwards plus one period
    # of the integral, 400/s^2 * 0.02 m/s * 0.005 s = 0.04 m/s^2; nothing else.
    assert np.allclose(acc, [0, 0, -0.84, 0, 0, 0], atol=1e-9)
    # Stalled (on the surface) for 0.1 s more: the integral presses harder, up to its limit.
    for _ in range(20):
        tau = law.torque(z, z, z, z, z, APPROACH, normal=(0, 0, 1))
    assert model.task_acceleration(tau)[2] == pytest.approx(-0.8 - 400.0 * 0.02 * 0.105)
    for _ in range(400):
        tau = law.torque(z, z, z, z, z, APPROACH, normal=(0, 0, 1))
    assert model.task_acceleration(tau)[2] == pytest.approx(-0.8 - 10.0)
    # Leaving the approach forgets the integral.
    law.torque(z, z, z, z, z, FREE)
    tau = law.torque(z, z, z, z, z, APPROACH, normal=(0, 0, 1))
    assert model.task_acceleration(tau)[2] == pytest.approx(-0.84)
    law.torque(z, z, z, z, z, FREE)
    # Moving down at the approach speed already (and on the desired state): no correction.
    qd = np.linalg.lstsq(model.jac, [0, 0, -0.02, 0, 0, 0], rcond=None)[0]
    tau = law.torque(z, qd, z, qd, z, APPROACH, normal=(0, 0, 1))
    assert np.allclose(model.task_acceleration(tau), 0.0, atol=1e-9)


def test_tilt_servo_turns_the_tool_flat_and_leaves_the_rest():
    model = ToyModel()
    law = _law(model, tilt_bandwidth=30.0, normal_damping=0.0)
    z = np.zeros(7)
    a = 0.01
    tilted = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    flat = np.eye(3)
    tau = law.torque(z, z, z, z, z, CONTACT, normal=(0, 0, 1), f_cmd=0.0, rotation=tilted,
                     rotation_des=flat)
    acc = model.task_acceleration(tau)
    # Rotation back about -x at w^2 * angle (the small-angle error vector), nothing else.
    assert acc[3] == pytest.approx(-900.0 * math.sin(a), rel=1e-6)
    assert np.allclose(acc[[0, 1, 2, 4, 5]], 0.0, atol=1e-9)
    # A rotation about the normal is not the servo's business: it stays with the command.
    yawed = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    tau = law.torque(z, z, z, z, z, CONTACT, normal=(0, 0, 1), f_cmd=0.0, rotation=yawed,
                     rotation_des=flat)
    assert np.allclose(model.task_acceleration(tau), 0.0, atol=1e-9)


def test_torques_are_clipped_and_counted():
    model = ToyModel()
    law = HybridForceLaw(model, np.full(7, 400.0), np.full(7, 40.0), np.full(7, 1.0),
                         ForceControlConfig())
    z = np.zeros(7)
    tau = law.torque(z, z, np.full(7, 1.0), z, z, FREE)
    assert np.all(np.abs(tau) <= 1.0) and law.clipped_count == 1


def test_regulator_modes_ramp_and_pi():
    cfg = ForceControlConfig(touch_threshold=3.0, setpoint_ramp=0.3, force_kp=0.5,
                             force_ki=5.0, integral_limit=15.0, release_threshold=0.5,
                             release_time=0.05, integral_band=100.0)
    reg = ForceRegulator(cfg, 10.0)
    assert reg.update(0.0, 5.0, 0.005) == (FREE, 0.0)              # not descending yet
    reg.start_approach()
    assert reg.update(0.1, 2.9, 0.005) == (APPROACH, 0.0)
    mode, f = reg.update(1.0, 3.2, 0.005)                           # touch
    assert mode == CONTACT and reg.first_touch_time == 1.0
    # Set point ramps from the touch force: halfway after 0.15 s.
    assert reg.current_setpoint(1.15) == pytest.approx(3.2 + 0.5 * 6.8)
    assert reg.current_setpoint(2.0) == 10.0
    # At the set point the command is the set point: feed-forward only.
    reg.integral = 0.0
    mode, f = reg.update(2.0, 10.0, 0.005)
    assert f == pytest.approx(10.0)
    # 1 N short for 1 s: kp adds 0.5 N, the integral 5 N.
    for i in range(200):
        mode, f = reg.update(2.0 + 0.005 * (i + 1), 9.0, 0.005)
    assert reg.integral == pytest.approx(5.0)
    assert f == pytest.approx(10.0 + 0.5 + 5.0)
    # Far too much force for long: the integral stops at its limit, the command at 0.
    for i in range(2000):
        mode, f = reg.update(3.0 + 0.005 * i, 40.0, 0.005)
    assert reg.integral == -15.0 and f == 0.0
    # Anti-windup: outside the band the integral holds still.
    reg.cfg.integral_band = 3.0
    reg.integral = 1.0
    reg.update(15.0, 2.0, 0.005)
    assert reg.integral == 1.0
    reg.update(15.005, 9.0, 0.005)
    assert reg.integral == pytest.approx(1.0 + 5.0 * 1.0 * 0.005)
    # Contact lost for longer than release_time: back to the slow descent.
    reg.update(20.0, 0.1, 0.005)
    assert reg.mode == CONTACT
    assert reg.update(20.06, 0.1, 0.005)[0] == APPROACH
    assert reg.first_touch_time == 1.0


def test_regulator_and_config_reject_bad_values():
    with pytest.raises(ValueError, match='desired force'):
        ForceRegulator(ForceControlConfig(), -1.0)
    with pytest.raises(ValueError, match='desired force'):
        ForceRegulator(ForceControlConfig(max_force=20.0), 30.0)
    with pytest.raises(ValueError, match='release_threshold'):
        ForceControlConfig(touch_threshold=1.0, release_threshold=2.0).validate()
    with pytest.raises(ValueError, match='approach_speed'):
        ForceControlConfig(approach_speed=0.0).validate()
    with pytest.raises(ValueError, match='force_kp'):
        ForceControlConfig(force_kp=float('nan')).validate()


def test_low_pass_reaches_63_percent_after_one_time_constant():
    lp = LowPass(cutoff=10.0, dt=1e-4)
    y = [lp(1.0 if i else 0.0) for i in range(int(round(1.0 / (2 * math.pi * 10.0) / 1e-4)) + 1)]
    assert y[0] == 0.0
    assert y[-1] == pytest.approx(1.0 - math.exp(-1.0), abs=0.01)


def _rollout(points, rot, base=None):
    """A (K, H) rollout whose hand frames sit at ``points`` (K, H, 3) with rotation ``rot``."""
    k, h = points.shape[:2]
    p = torch.as_tensor(points.reshape(-1, 3).T.copy())
    cols = [torch.as_tensor(np.repeat(rot[:, i:i + 1], k * h, 1)) for i in range(3)]
    z = torch.zeros(k, h, 7, dtype=torch.float64)
    b = None if base is None else torch.as_tensor(base)
    return Rollout(z, z, z, torch.full((h,), 0.02, dtype=torch.float64), base=b,
                   ee=Frames(p, *cols))


def test_wipe_path_cost_is_the_distance_to_each_steps_target():
    ctx = CostContext(load_robot('fixed'), dtype=torch.float64, device=torch.device('cpu'),
                      dt=torch.tensor([0.02, 0.02, 0.1]))
    term = WipePathCost(WipePathCostConfig(position_weight=100.0, orientation_weight=15.0),
                        ctx)
    assert np.allclose(term.step_times, [0.02, 0.04, 0.14])
    down = np.diag([1.0, -1.0, -1.0])
    term.set_rotation(down)
    targets = np.array([[0.4, 0.0, 0.3], [0.4, 0.01, 0.3], [0.4, 0.02, 0.3]])
    term.set_targets(targets)
    pts = np.stack([targets, targets + [0.0, 0.0, 0.01]])          # sample 1: 1 cm high
    c = term(_rollout(pts, down)).numpy()
    assert np.allclose(c[0], 0.0) and np.allclose(c[1], 1.0)
    # Rotated by 0.1 rad about x: two columns move by 2 sin(0.05) each.
    r = down @ np.array([[1, 0, 0], [0, math.cos(0.1), -math.sin(0.1)],
                         [0, math.sin(0.1), math.cos(0.1)]])
    c = term(_rollout(pts[:1], r)).numpy()
    assert np.allclose(c, 15.0 * 2 * 2 * math.sin(0.05))
    with pytest.raises(ValueError, match=r'\(3, 3\)'):
        term.set_targets(targets[:2])


def test_wipe_path_cost_pulls_the_mobile_base_along():
    ctx = CostContext(load_robot('mobile'), dtype=torch.float64, device=torch.device('cpu'),
                      dt=torch.tensor([0.02, 0.02]))
    term = WipePathCost(WipePathCostConfig(base_weight=30.0, yaw_weight=10.0), ctx)
    eye = np.eye(3)
    term.set_rotation(eye)
    hand = np.array([[0.5, 0.0, 0.6], [0.5, 0.01, 0.6]])
    term.set_targets(hand, base_points=hand[:, :2] - [0.5, 0.0], base_yaw=0.0)
    base = np.array([[[0.0, 0.0, 0.0], [0.0, 0.01, 0.0]],
                     [[0.0, 0.03, 0.0], [0.0, 0.05, 0.02]]])
    c = term(_rollout(np.stack([hand, hand]), eye, base)).numpy()
    assert np.allclose(c[0], 0.0)
    assert np.allclose(c[1], [30.0 * 0.03, 30.0 * 0.04 + 10.0 * 0.02])


def test_base_servo_feeds_forward_corrects_and_limits():
    servo = BaseServo(gain=2.0, max_velocity=[0.5, 0.5, 1.57], max_acceleration=[0.5, 0.5, 1.0])
    # On the schedule: the feed-forward only, reached within the rate limit (0.5 m/s^2 * 0.1 s).
    v = servo.command([0.0, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, 0.0, 0.0], 0.1)
    assert np.allclose(v, [0.0, 0.05, 0.0])
    # 1 cm behind along world y while facing +90 deg: the correction is along the base's -x.
    servo = BaseServo(2.0, [0.5, 0.5, 1.57], [10.0, 10.0, 10.0])
    v = servo.command([0.0, 0.01, math.pi / 2], [0.0, 0.0, 0.0], [0.0, 0.0, math.pi / 2], 0.1)
    assert np.allclose(v, [0.02, 0.0, 0.0], atol=1e-12)
    # Heading error wraps: 350 deg ahead is 10 deg behind.
    v = servo.command([0.0, 0.0, math.radians(350)], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 1.0)
    assert v[2] == pytest.approx(2.0 * math.radians(-10))
    # Velocity limits hold whatever the error.
    v = servo.command([5.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 1.0)
    assert v[0] == pytest.approx(0.5)


TASK = {'name': 't', 'robot': 'fixed', 'table': {'position': [0.5, 0.0], 'size': [0.4, 0.6],
                                                'height': 0.2},
        'path': [[0.45, -0.1], [0.45, 0.1]], 'force': 10.0, 'speed': 0.05}


def test_wipe_session_runs_the_phases_in_order():
    cfg = WipeConfig()
    ses = WipeSession(parse_task(TASK), cfg, tool_length=0.1)
    hover = np.array([0.45, -0.1, 0.2 + 0.1 + cfg.hover_clearance])
    start = hover + np.array([0.0, 0.0, 0.1])                # 10 cm above the hover point
    ses.start(0.0, start, np.diag([1.0, -1.0, -1.0]))
    assert ses.phase == HOVER and ses.rotation[:, 2] == pytest.approx([0, 0, -1])
    steps = np.array([0.5, 1.0, 2.0])
    # The hover target travels at travel_speed from the start (0.1 m in 1 s at 0.1 m/s).
    pts, base = ses.targets(0.0, start, start, steps)
    assert base is None
    assert pts[:, 2] == pytest.approx([start[2] - 0.05, hover[2], hover[2]])
    assert ses.update(0.5, start, start, 0.01) == HOVER      # not arrived yet
    ses.update(1.0, hover, hover, 0.01)
    assert ses.update(1.01, hover, hover, 0.01) == DESCEND
    assert ses.regulator.mode == APPROACH
    # The descent targets go down at the approach speed (the slow one for the last gap).
    tcp = hover - np.array([0.0, 0.0, 0.1])
    pts, _ = ses.targets(1.01, hover, tcp, steps)
    assert pts[:, 2] == pytest.approx(hover[2] - 0.02 * steps)
    assert ses.approach_speed([0, 0, 0.2 + cfg.slow_gap / 2]) == cfg.touch_speed
    ses.regulator.update(2.0, 5.0, 0.005)                     # sensed 5 N: touch
    touch = hover - np.array([0.0, 0.0, 0.03])
    assert ses.update(2.0, touch, touch, 0.005) == SETTLE
    assert ses.surface_z == pytest.approx(touch[2])
    assert ses.update(2.0 + cfg.settle_time, touch, touch, 0.005) == STROKE
    # On the stroke the targets are the path point at each step's time, at the surface.
    t = 2.0 + cfg.settle_time + 3.0
    pts, _ = ses.targets(t, touch, touch, steps)
    expect = ses.profile.point_at(3.0 + steps)
    assert pts[:, :2] == pytest.approx(expect) and pts[:, 2] == pytest.approx(touch[2])
    assert ses.arc_ref(t) == pytest.approx(ses.profile.arc_at(3.0))
    t_end = 2.0 + cfg.settle_time + ses.profile.duration
    assert ses.update(t_end, touch, touch, 0.005) == DONE
    end = np.array([0.45, 0.1, touch[2]])
    ses.update(t_end + cfg.end_hold + 1e-6, end, end, 0.005)
    assert ses.finished
    # A follower takes the phase from the owner.
    fol = WipeSession(parse_task(TASK), cfg, tool_length=0.1, owner=False)
    fol.start(0.0, start + 0.1, np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    fol.apply_state(ses.state())
    assert fol.phase == DONE and fol.surface_z == ses.surface_z and fol.finished
    # ... and its start and tool orientation, so both levels aim at the same targets.
    assert fol.rotation == pytest.approx(ses.rotation) and fol.pos0 == pytest.approx(start)
    assert fol.regulator is None


def test_wipe_session_carriage_moves_the_base_with_the_reference():
    task = parse_task({**TASK, 'robot': 'mobile'})
    ses = WipeSession(task, WipeConfig(), tool_length=0.1, mobile=True,
                      base_max_velocity=(1.0, 1.0, 1.0))
    ses.start(0.0, np.array([0.45, -0.1, 0.5]), np.eye(3), base=np.array([0.1, 0.2, 0.0]))
    assert ses.carriage([0.0, 5.0]) == pytest.approx(np.array([[0.1, 0.2, 0.0]] * 2))
    ses.phase, ses.events['stroke_start'], ses.surface_z = STROKE, 1.0, 0.3
    sched = ses.carriage([1.0, 3.0])
    assert sched[1, :2] - sched[0, :2] == pytest.approx(
        ses.profile.point_at(2.0) - ses.profile.point_at(0.0))
    # The hand targets are moved back by the base's scheduled travel over the horizon.
    steps = np.array([0.5, 1.0])
    pts, base = ses.targets(3.0, np.zeros(3), np.zeros(3), steps)
    assert base is None
    travel = ses.carriage(3.0 + steps)[:, :2] - ses.carriage(3.0)[0, :2]
    assert pts[:, :2] == pytest.approx(ses.profile.point_at(2.0 + steps) - travel)
    # The twist follows the schedule: along +y at the stroke speed mid-stroke.
    tw = ses.carriage_twist([3.0])[0]
    assert tw[1] == pytest.approx(task.speed, rel=1e-3) and abs(tw[0]) < 1e-9


def test_wipe_sections_are_in_the_node_configs():
    assert PlannerConfig().wipe_path.position_weight == 100.0
    assert PlannerConfig().wipe.costs[0] == 'wipe_path'
    assert ControllerConfig().force.force_kp == 0.5
    assert ControllerConfig().wipe.desired_blend == 0.05


def test_external_force_removes_the_tool_weight_in_any_orientation():
    from hmppi_ros.core.force import external_force
    from hmppi_ros.core.rotations import quat_to_matrix
    rot = quat_to_matrix([0.3, -0.5, 0.2, 0.8])
    weight_on_sensor = rot.T @ np.array([0.0, 0.0, -1.01 * 9.81])    # in the sensor frame
    assert external_force(weight_on_sensor, rot, 1.01) == pytest.approx(np.zeros(3), abs=1e-12)
    # The table holds 10 N of it up: the sensor carries that much less, the tool feels +10 N.
    pressed = rot.T @ np.array([0.0, 0.0, -1.01 * 9.81 + 10.0])
    assert external_force(pressed, rot, 1.01) == pytest.approx([0.0, 0.0, 10.0])


def test_a_touch_far_from_the_table_is_not_a_touch():
    cfg = WipeConfig()
    ses = WipeSession(parse_task(TASK), cfg, tool_length=0.1)
    ses.start(0.0, np.array([0.45, -0.1, 0.4]), np.diag([1.0, -1.0, -1.0]))
    ses.regulator.start_approach()

    class Law:
        def torque(self, *args, **kwargs):
            return np.zeros(7)
    cmd = type('Cmd', (), {'q_des': np.zeros(7), 'qd_des': np.zeros(7), 'qdd': np.zeros(7)})
    # 5 N sensed with the tool 10 cm above the top: the hand's inertia, still approaching.
    air = np.array([0.45, -0.1, 0.3])
    ses.torque(Law(), 1.0, np.zeros(7), np.zeros(7), cmd, np.eye(3), air, 5.0, 0.005)
    assert ses.regulator.mode == APPROACH
    # The same reading at the top (within slow_gap) is the touch.
    top = np.array([0.45, -0.1, 0.2 + cfg.slow_gap / 2])
    ses.torque(Law(), 1.005, np.zeros(7), np.zeros(7), cmd, np.eye(3), top, 5.0, 0.005)
    assert ses.regulator.mode == CONTACT
