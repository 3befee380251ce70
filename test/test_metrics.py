"""Motion-quality metrics (issue 17) against hand-computed values."""

import numpy as np
import pytest

from hmppi_ros.experiments import metrics


def test_straight_line_path_ratio_is_one():
    t = np.linspace(0.0, 1.0, 101)
    p = np.stack([0.4 * t, 0.0 * t, 0.3 + 0.0 * t], axis=1)
    assert metrics.path_ratio(t, p, [0.4, 0.0, 0.3]) == pytest.approx(1.0)


def test_l_shape_path_ratio():
    # 0.3 m along x then 0.4 m along y: path 0.7 m, straight 0.5 m -> 1.4.
    leg1 = np.stack([np.linspace(0.0, 0.3, 31), np.zeros(31)], axis=1)
    leg2 = np.stack([np.full(40, 0.3), np.linspace(0.01, 0.4, 40)], axis=1)
    p = np.concatenate([leg1, leg2])
    t = np.arange(len(p)) * 0.01
    assert metrics.path_ratio(t, p, [0.3, 0.4]) == pytest.approx(1.4)


def test_path_ratio_stops_at_reach_time_and_straight_runs_to_the_goal():
    # Out 0.5 m along x, reached at t = 0.5, then a 0.2 m detour after it (not counted).
    t = np.linspace(0.0, 1.0, 101)
    x = np.where(t <= 0.5, t, 0.5)
    y = np.where(t <= 0.5, 0.0, 0.2 * (t - 0.5) / 0.5)
    p = np.stack([x, y], axis=1)
    assert metrics.path_ratio(t, p, [0.5, 0.0], t_end=0.5) == pytest.approx(1.0)
    assert metrics.path_ratio(t, p, [0.5, 0.0]) == pytest.approx(0.7 / 0.5)
    # The goal 0.1 m beyond where the hand stopped: straight 0.6 m, path 0.5 m.
    assert metrics.path_ratio(t, p, [0.6, 0.0], t_end=0.5) == pytest.approx(0.5 / 0.6)


def test_path_ratio_undefined_at_the_goal():
    t = np.arange(5) * 0.1
    p = np.zeros((5, 3))
    assert metrics.path_ratio(t, p, [0.0, 0.0, 0.001]) is None
    assert metrics.path_ratio([], np.zeros((0, 3)), [1.0, 0.0, 0.0]) is None


def test_base_path_ratio_swing_and_hook():
    # Base: 1 m ahead, 0.5 m sideways, 0.5 m back sideways: 2 m of path for 1 m of displacement.
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.5], [1.0, 0.0]])
    dense = np.concatenate([np.linspace(a, b, 50, endpoint=False) for a, b in
                            zip(pts[:-1], pts[1:])] + [pts[-1:]])
    base = np.concatenate([dense, np.zeros((len(dense), 1))], axis=1)   # x, y, yaw
    t = np.arange(len(base)) * 0.02
    assert metrics.base_path_ratio(t, base) == pytest.approx(2.0)
    # Up to the end of the first leg (sample 50, t = 1.0 s): straight.
    assert metrics.base_path_ratio(t, base, t_end=1.0) == pytest.approx(1.0)
    # A base that does not move has no ratio.
    assert metrics.base_path_ratio(t, np.zeros_like(base)) is None


@pytest.mark.parametrize('dt', [0.001, 0.0025])
def test_rms_jerk_of_polynomial_velocities(dt):
    # qd1 = 3 t^2 -> jerk 6 everywhere; qd2 = t^3 - t -> jerk 6 t; qd3 = 2 t (jerk 0).
    # Bin means of polynomials of degree <= 3, differenced twice, are exact, so the RMS is
    # that of 6 and 6 t_b over the bin times kept (hand formula below), independent of dt.
    t = np.arange(0.0, 1.0 + 1e-9, dt)
    qd = np.stack([3.0 * t ** 2, t ** 3 - t, 2.0 * t], axis=1)
    got = metrics.rms_joint_jerk(t, qd, window=0.05)
    # Bin mean times: the interior bins (first and last bins lose the three-point stencil).
    idx = np.floor(t / 0.05 + 1e-9).astype(int)
    full = [b for b in np.unique(idx) if np.sum(idx == b) == np.bincount(idx).max()]
    tb = np.array([t[idx == b].mean() for b in full])[1:-1]
    expected = np.sqrt(np.mean(np.concatenate([np.full(len(tb), 36.0), 36.0 * tb ** 2,
                                               np.zeros(len(tb))])))
    assert got == pytest.approx(expected, rel=2e-3)
    # The same to a rounder figure: mean of 36 and 36 t^2 on [0, 1] with 0: sqrt((36 + 12)/3).
    assert got == pytest.approx(4.0, rel=0.03)


def test_rms_jerk_of_a_smooth_motion_and_up_to_reach():
    t = np.arange(0.0, 2.0, 0.001)
    qd = np.stack([np.sin(2.0 * t)], axis=1)          # jerk -4 sin(2 t), RMS over [0, 1] known
    got = metrics.rms_joint_jerk(t, qd, t_end=1.0, window=0.01)
    ts = np.linspace(0.0, 1.0, 100001)
    expected = np.sqrt(np.mean((4.0 * np.sin(2.0 * ts)) ** 2))
    assert got == pytest.approx(expected, rel=0.03)
    # Constant velocity: zero jerk; too short a series: undefined.
    assert metrics.rms_joint_jerk(t, np.ones((len(t), 7))) == pytest.approx(0.0, abs=1e-9)
    assert metrics.rms_joint_jerk(t[:60], qd[:60]) is None


def test_base_heading_changes_counts_reversals_and_total_turn():
    # Turn left 0.5 rad in 1 s, hold 1 s, right 1.0 rad in 1 s, left 0.5 rad in 1 s.
    t = np.arange(0.0, 4.0, 0.001)
    rate = np.select([t < 1.0, t < 2.0, t < 3.0], [0.5, 0.0, -1.0], 0.5)
    yaw = np.concatenate([[0.0], np.cumsum(rate[:-1]) * 0.001])
    changes, travel = metrics.base_heading_changes(t, yaw)
    assert changes == 2
    # 2 rad turned; the 0.05 s bins cut half a bin at each end and round the two corners.
    assert travel == pytest.approx(2.0, abs=0.06)
    # Small wobbles inside the dead band are not reversals.
    wobble = 0.0005 * np.sin(20.0 * t)                  # rate amplitude 0.01 rad/s
    assert metrics.base_heading_changes(t, wobble)[0] == 0
    # Yaw wrapping across +-pi is one steady left turn.
    wrapped = np.angle(np.exp(1j * (3.0 + 0.5 * t)))
    changes, travel = metrics.base_heading_changes(t, wrapped)
    assert changes == 0 and travel == pytest.approx(2.0, abs=0.06)


def test_motion_metrics_fields():
    t = np.arange(0.0, 1.0, 0.001)
    series = {'t': t, 'ee_pos': np.stack([0.3 * t, 0 * t, 0 * t + 0.5], axis=1),
              'qd': np.zeros((len(t), 7)),
              'base': np.stack([t, 0 * t, 0 * t], axis=1)}
    fixed = metrics.motion_metrics(series, None, [0.3 * t[-1], 0.0, 0.5])
    assert set(fixed) == {'path_ratio', 'rms_joint_jerk'}
    assert fixed['path_ratio'] == pytest.approx(1.0)
    mob = metrics.motion_metrics(series, 0.5, [0.3 * t[-1], 0.0, 0.5], mobile=True)
    assert mob['base_path_ratio'] == pytest.approx(1.0)
    assert mob['base_heading_changes'] == 0 and mob['base_yaw_travel_rad'] == 0.0
    assert mob['path_ratio'] == pytest.approx(0.5 / t[-1], rel=1e-3)
