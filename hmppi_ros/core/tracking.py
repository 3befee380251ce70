"""How a planned trajectory becomes torque without the Energy-MPPI level (single-level modes).

Two ways to run STORM alone, both with eq. 1 (plus gravity) as the torque law:

- ``single_level`` (the report's baseline setup): one torque per planner period, held
  (zero-order hold) until the next plan. :func:`held_command` gives the command for it: the
  desired state is the plan *at the time the torque is applied* (the plan starts at the measured
  state, so the PD part of eq. 1 starts at zero) and the feed-forward is the plan's mean
  acceleration over the hold, ``(qd(t0 + T) - qd(t0)) / T``. A torque held for ``T`` on a plant
  the model matches then produces the planned velocity change over the period, no more.
  (Before this module the command carried the state one whole period ahead as the desired state
  and the feed-forward at once, so the PD part added the planned motion a second time: about
  ``1.65 a + 0.9 qd`` instead of ``a`` on a unit-mass plant.)
- ``single_level_1khz`` (STORM as it runs on a real Franka): the planner's trajectory goes to the
  robot side, which samples its desired ``q, qd, qdd`` at the current time and applies eq. 1 at
  every physics step (:class:`TrajectoryTracker`), with gains chosen for that 1 ms refresh.

Both are ROS-free: the lock-step runner and the nodes call the same functions.
"""

import numpy as np

from .types import ControlCommand


def held_command(reference, t0, period):
    """The command of a torque held over ``[t0, t0 + period]`` that follows a plan.

    :param reference: :class:`~hmppi_ros.core.types.Reference` starting at (or before) ``t0``
    :param t0: time the torque is applied, s (the planner's state time)
    :param period: hold length, s (the planner period); clipped to the reference's span
    :returns: :class:`~hmppi_ros.core.types.ControlCommand` with ``q_des, qd_des`` = the plan at
        ``t0`` and ``qdd`` = the mean planned acceleration over the hold
    :raises ValueError: a non-positive period
    """
    if not period > 0.0:
        raise ValueError(f'hold period must be positive, got {period!r}')
    span = min(float(period), float(reference.times[-1]) - float(t0))
    q0, qd0, qdd0, _ = reference.sample(t0)
    if span <= 1e-9:
        qdd = np.zeros_like(np.asarray(qd0, dtype=float))
    else:
        _, qd1, _, _ = reference.sample(t0 + span)
        qdd = (np.asarray(qd1, dtype=float) - np.asarray(qd0, dtype=float)) / span
    return ControlCommand(qdd=qdd, q_des=np.array(q0, dtype=float),
                          qd_des=np.array(qd0, dtype=float))


def first_twist(reference):
    """Return the base twist a reference starts with (zeros on a fixed base), ``(3,)``.

    The single-level modes send it on ``cmd_vel`` for the planner period.

    :param reference: :class:`~hmppi_ros.core.types.Reference`
    """
    if reference.base_vel is None:
        return np.zeros(3)
    return np.asarray(reference.base_vel[0], dtype=float).copy()


class TrajectoryTracker:
    """Eq. 1 refreshed at every physics step along the latest reference (robot-side tracking).

    The desired position, velocity and acceleration come from the reference at the current
    time (linear interpolation of the knots, the knot acceleration in force); past the
    reference's end the last knot is held with zero velocity and acceleration.

    :param law: a :class:`~hmppi_ros.core.computed_torque.ComputedTorque` whose gains suit the
        physics period
    """

    def __init__(self, law):
        self.law = law
        self.reference = None

    def set_reference(self, reference):
        """Track a new reference from now on.

        :param reference: :class:`~hmppi_ros.core.types.Reference`
        """
        self.reference = reference

    def desired(self, t):
        """Return ``(q_des, qd_des, qdd_des)`` at time ``t``.

        :param t: time, s
        :raises RuntimeError: before the first reference
        """
        if self.reference is None:
            raise RuntimeError('TrajectoryTracker: set_reference() first')
        q, qd, qdd, _ = self.reference.sample(t)
        if t >= float(self.reference.times[-1]):
            qd = np.zeros_like(qd)
            qdd = np.zeros_like(qdd)
        return q, qd, qdd

    def torque(self, t, q, qd):
        """Eq. 1 (+ gravity) towards the reference at ``t`` from the measured state.

        :param t: time, s
        :param q: measured positions, rad
        :param qd: measured velocities, rad/s
        :returns: torques, N*m (clipped by the law)
        """
        q_des, qd_des, qdd_des = self.desired(t)
        return self.law.torque(q, qd, q_des, qd_des, qdd_des)
