"""Swerve-base twist -> wheel map: geometry, the +-pi/2 flip, standing wheels, limits, odometry."""

import math

import numpy as np
import pytest

from hmppi_ros.core.description import load_robot
from hmppi_ros.sim import wheels as wh

# The mobile description's base: TidyBot++'s 0.38 x 0.34 m wheel rectangle, r = 0.05 m.
SW = wh.Swerve(load_robot('mobile').base)


def test_geometry_is_the_description_base():
    np.testing.assert_allclose(SW.positions, [[0.19, 0.17], [0.19, -0.17], [-0.19, 0.17],
                                              [-0.19, -0.17]])
    assert SW.radius == 0.05 and SW.n_wheels == 4
    np.testing.assert_allclose(SW.max_velocity, [0.5, 0.5, 1.57])


def test_straight_ahead_all_wheels_forward():
    steer, speed = SW.twist_to_wheels((0.3, 0.0, 0.0))
    np.testing.assert_allclose(steer, 0.0, atol=1e-12)
    np.testing.assert_allclose(speed, 0.3 / SW.radius)  # 6 rad/s


def test_backwards_flips_speed_not_steer():
    steer, speed = SW.twist_to_wheels((-0.3, 0.0, 0.0))
    np.testing.assert_allclose(steer, 0.0, atol=1e-12)
    np.testing.assert_allclose(speed, -6.0)


def test_sideways_steers_quarter_turn():
    steer, speed = SW.twist_to_wheels((0.0, 0.3, 0.0))
    np.testing.assert_allclose(steer, math.pi / 2)
    np.testing.assert_allclose(speed, 6.0)
    steer, speed = SW.twist_to_wheels((0.0, -0.3, 0.0))
    np.testing.assert_allclose(steer, -math.pi / 2)
    np.testing.assert_allclose(speed, 6.0)


def test_rotation_wheels_tangent_to_the_centre():
    w = 0.5
    steer, speed = SW.twist_to_wheels((0.0, 0.0, w))
    p = SW.positions
    # Each wheel's rolling direction is perpendicular to its position vector.
    rolling = np.stack([np.cos(steer), np.sin(steer)], axis=1)
    np.testing.assert_allclose((rolling * p).sum(1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.abs(speed), w * np.hypot(p[:, 0], p[:, 1]) / SW.radius)
    # fl (+x, +y) moves towards -x for w > 0: steer in [-pi/2, pi/2] so it spins backwards.
    assert speed[0] < 0 and steer[0] == pytest.approx(-math.atan2(0.19, 0.17))
    assert np.all(np.abs(steer) <= math.pi / 2)


def test_random_twists_reproduce_wheel_velocities_and_odometry():
    rng = np.random.default_rng(3)
    for _ in range(200):
        twist = rng.uniform(-1, 1, 3) * SW.max_velocity
        steer, speed = SW.twist_to_wheels(twist)
        assert np.all(np.abs(steer) <= math.pi / 2 + 1e-12)
        v = wh.wheel_velocities(twist, SW.positions)
        got = np.stack([np.cos(steer), np.sin(steer)], axis=1) * (speed * SW.radius)[:, None]
        np.testing.assert_allclose(got, v, atol=1e-12)
        np.testing.assert_allclose(SW.wheels_to_twist(steer, speed), twist, atol=1e-12)


def test_standing_wheel_keeps_previous_steer():
    prev = np.array([0.3, -0.2, 0.1, 1.0])
    steer, speed = SW.twist_to_wheels((0.0, 0.0, 0.0), prev)
    np.testing.assert_array_equal(steer, prev)
    np.testing.assert_array_equal(speed, 0.0)
    # Turning about the fl wheel: only that wheel stands still.
    hx, hy = SW.positions[0]
    w = 0.4
    steer, speed = SW.twist_to_wheels((w * hy, -w * hx, w), prev)
    assert steer[0] == 0.3 and speed[0] == 0.0
    assert np.all(speed[1:] != 0.0)


def test_clip_twist_per_component():
    out, clipped = SW.clip_twist((2.0, -0.1, -5.0))
    np.testing.assert_allclose(out, (0.5, -0.1, -1.57))
    assert clipped
    out, clipped = SW.clip_twist((0.1, 0.2, 0.3))
    assert not clipped
    with pytest.raises(ValueError):
        SW.clip_twist((0.1, float('nan'), 0.0))
    with pytest.raises(ValueError):
        SW.clip_twist((0.1, 0.2))


def test_alignment_scale():
    s = wh.alignment_scale([0.0, 0.5, 1.6, -2.0], [0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(s, [1.0, math.cos(0.5), 0.0, 0.0])
