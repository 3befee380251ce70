"""Twist -> wheel map of the four-wheel steerable (swerve) base, and its inverse (odometry).

Each wheel is a plain swerve module (no caster offset, methods.md §2): for a base twist
``(vx, vy, w)`` in the base frame, the velocity of wheel ``i`` at ``h_i = (hx, hy)`` is
``v_i = (vx - w hy, vy + w hx)``. The wheel steers to ``atan2(v_i)`` and spins at
``|v_i| / r``. Facing backwards and spinning backwards is the same wheel motion, so each wheel
takes whichever of ``atan2(v_i)`` and ``atan2(v_i) +- pi`` (speed negated) lies nearest its
previous steer angle within ``STEER_LIMIT``; from rest (no previous angle) that is the one in
``[-pi/2, pi/2]``, and a wheel never turns more than a quarter turn to face a new direction.
Choosing the nearest rather than always folding into ``[-pi/2, pi/2]`` gives a hysteresis band
at the fold: a sideways drive whose direction wobbles across +-90 degrees would otherwise flip
its wheels by half a turn on every wobble (measured: the steer targets jumped by ~3 rad at
200 Hz while the base held a goal, and the steer servos shook the base and the hand by cm).
A wheel whose contact speed is below ``min_speed`` keeps its previous steer angle and stops,
instead of snapping to the direction of a command too small to drive.

Pure numpy; the world feeds the steer angles to position control and the speeds to velocity
control. The geometry (wheel positions, radius, twist limits) comes from the robot
description's base (:class:`Swerve` binds it); nothing here knows a particular base.
"""

import math

import numpy as np

HALF_PI = 0.5 * math.pi
# Largest steer angle the map uses, rad: wide enough for a hysteresis band of 0.08 rad past
# +-pi/2; the world checks that the base URDF's steer joints allow it.
STEER_LIMIT = 1.65


class Swerve:
    """The twist <-> wheel maps of one base description.

    :param base: :class:`~hmppi_ros.core.description.BaseDescription`
    """

    def __init__(self, base):
        self.positions = np.asarray(base.wheel_positions, dtype=float)   # (W, 2) m
        self.radius = float(base.wheel_radius)                          # m
        self.max_velocity = np.asarray(base.max_velocity, dtype=float)  # vx, vy, w

    @property
    def n_wheels(self):
        """Number of wheels W."""
        return len(self.positions)

    def clip_twist(self, twist):
        """:func:`clip_twist` to the base limits."""
        return clip_twist(twist, self.max_velocity)

    def twist_to_wheels(self, twist, previous_steer=None, min_speed=1e-4):
        """:func:`twist_to_wheels` with this base's geometry."""
        return twist_to_wheels(twist, previous_steer, self.positions, self.radius, min_speed)

    def wheels_to_twist(self, steer, speed):
        """:func:`wheels_to_twist` with this base's geometry."""
        return wheels_to_twist(steer, speed, self.positions, self.radius)


def clip_twist(twist, limits):
    """Clip a base twist per component to the base limits.

    :param twist: ``(3,)`` ``vx, vy, w`` in the base frame (m/s, m/s, rad/s)
    :param limits: ``(3,)`` largest magnitudes
    :returns: ``(clipped (3,), was_clipped bool)``
    :raises ValueError: if the twist is not 3 finite numbers
    """
    t = np.asarray(twist, dtype=float).reshape(-1)
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise ValueError(f'base twist must be 3 finite numbers (vx, vy, w), got {twist!r}')
    lim = np.asarray(limits, dtype=float)
    out = np.clip(t, -lim, lim)
    return out, bool(np.any(out != t))


def wheel_velocities(twist, positions):
    """Ground velocity of each wheel's contact point in the base frame.

    :param twist: ``(3,)`` ``vx, vy, w``
    :param positions: ``(W, 2)`` steer-axis positions, m
    :returns: ``(W, 2)`` velocities, m/s
    """
    vx, vy, w = (float(v) for v in twist)
    p = np.asarray(positions, dtype=float)
    return np.stack([vx - w * p[:, 1], vy + w * p[:, 0]], axis=1)


def twist_to_wheels(twist, previous_steer, positions, radius, min_speed=1e-4):
    """Map a base twist to per-wheel steer angles and wheel speeds.

    :param twist: ``(3,)`` ``vx, vy, w`` in the base frame (not clipped here)
    :param previous_steer: ``(W,)`` current steer targets, rad: standing wheels keep them and
        moving wheels take the equivalent angle nearest them; None means 0
    :param positions: ``(W, 2)`` steer-axis positions, m
    :param radius: wheel radius, m
    :param min_speed: contact speed below which a wheel keeps its steer angle and stops, m/s
    :returns: ``(steer (W,) rad in [-STEER_LIMIT, STEER_LIMIT], speed (W,) rad/s)``
    """
    v = wheel_velocities(twist, positions)
    mag = np.hypot(v[:, 0], v[:, 1])
    raw = np.arctan2(v[:, 1], v[:, 0])
    speed = mag / radius
    prev = np.zeros(len(v)) if previous_steer is None else np.asarray(previous_steer, float)
    # Candidates raw, raw - pi, raw + pi (the last two spin backwards); keep those within the
    # steer range and take the nearest to the previous angle, raw on a tie (so +pi/2 for a
    # sideways start). raw is within +-pi, so one candidate is always within +-pi/2.
    cand = raw[:, None] + np.array([0.0, -math.pi, math.pi])[None]
    dist = np.where(np.abs(cand) <= STEER_LIMIT, np.abs(cand - prev[:, None]), np.inf)
    pick = np.argmin(dist, axis=1)
    steer = cand[np.arange(len(v)), pick]
    speed = np.where(pick != 0, -speed, speed)
    still = mag < min_speed
    if np.any(still):
        steer = np.where(still, prev, steer)
        speed = np.where(still, 0.0, speed)
    return steer, speed


def alignment_scale(steer, steer_target):
    """Scale for the wheel speeds while wheels are still turning to their targets.

    ``cos`` of the steer error, floored at 0: a wheel 90 degrees off would only push the base
    sideways, so it waits until it faces the right way (standard swerve practice).

    :param steer: ``(W,)`` measured steer angles, rad
    :param steer_target: ``(W,)`` commanded steer angles, rad
    :returns: ``(W,)`` factors in [0, 1]
    """
    return np.maximum(np.cos(np.asarray(steer) - np.asarray(steer_target)), 0.0)


def wheels_to_twist(steer, speed, positions, radius):
    """Least-squares base twist from wheel steer angles and speeds (odometry).

    :param steer: ``(W,)`` steer angles, rad
    :param speed: ``(W,)`` wheel speeds, rad/s
    :param positions: ``(W, 2)`` steer-axis positions, m
    :param radius: wheel radius, m
    :returns: ``(3,)`` ``vx, vy, w`` in the base frame
    """
    steer = np.asarray(steer, dtype=float)
    s = np.asarray(speed, dtype=float) * radius
    p = np.asarray(positions, dtype=float)
    n = len(steer)
    a = np.zeros((2 * n, 3))
    a[0::2, 0] = 1.0
    a[0::2, 2] = -p[:, 1]
    a[1::2, 1] = 1.0
    a[1::2, 2] = p[:, 0]
    b = np.empty(2 * n)
    b[0::2] = s * np.cos(steer)
    b[1::2] = s * np.sin(steer)
    return np.linalg.lstsq(a, b, rcond=None)[0]
