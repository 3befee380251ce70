"""Plain data passed between the sim, the planner and the controller (numpy, no torch)."""

from dataclasses import dataclass, field
from typing import Optional

import numpy as np


@dataclass
class RobotState:
    """Measured robot state.

    :param q: ``(n,)`` arm joint positions (``n = robot.n_joints``), rad
    :param qd: ``(n,)`` arm joint velocities, rad/s
    :param base: ``(3,)`` base pose ``x, y, yaw`` in the world (m, m, rad), None on a fixed base
    :param base_vel: ``(3,)`` base twist ``vx, vy, w`` in the base frame, None on a fixed base
    :param time: time stamp, s (sim time)
    """

    q: np.ndarray
    qd: np.ndarray
    base: Optional[np.ndarray] = None
    base_vel: Optional[np.ndarray] = None
    time: float = 0.0


@dataclass
class Reference:
    """A time-indexed reference trajectory from the planner (the controller queries it).

    :param times: ``(N,)`` absolute times of the knots, s (sim time), increasing
    :param q: ``(N, n)`` joint positions, rad
    :param qd: ``(N, n)`` joint velocities, rad/s
    :param qdd: ``(N, n)`` joint accelerations, rad/s^2
    :param base: ``(N, 3)`` base poses ``x, y, yaw`` or None on a fixed base
    :param base_vel: ``(N, 3)`` base twists (base frame) or None
    """

    times: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    base: Optional[np.ndarray] = None
    base_vel: Optional[np.ndarray] = None

    def __len__(self):
        """Return the number of knots."""
        return len(self.times)

    def sample(self, t):
        """Linearly interpolate the reference at time ``t`` (clamped to its ends).

        :param t: time, s
        :returns: ``(q, qd, qdd, base or None)``
        """
        times = self.times
        if t <= times[0]:
            i, a = 0, 0.0
        elif t >= times[-1]:
            i, a = len(times) - 2, 1.0
        else:
            i = int(np.searchsorted(times, t) - 1)
            a = (t - times[i]) / max(times[i + 1] - times[i], 1e-12)
        if len(times) == 1:
            base = None if self.base is None else self.base[0]
            return self.q[0], self.qd[0], self.qdd[0], base

        def lerp(x):
            return (1 - a) * x[i] + a * x[i + 1]

        base = None if self.base is None else lerp(self.base)
        return lerp(self.q), lerp(self.qd), self.qdd[min(i + (a >= 1.0), len(times) - 1)], base


@dataclass
class ControlCommand:
    """Output of a controller step, before it becomes torque.

    :param qdd: ``(n,)`` desired joint acceleration, rad/s^2
    :param q_des: ``(n,)`` integrated desired position, rad
    :param qd_des: ``(n,)`` integrated desired velocity, rad/s
    :param base_twist: ``(3,)`` base twist ``vx, vy, w`` in the base frame, zeros if fixed
    :param info: diagnostics (cost, effective sample size, ...)
    """

    qdd: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    base_twist: np.ndarray = field(default_factory=lambda: np.zeros(3))
    info: dict = field(default_factory=dict)
