"""Computed-torque law (eq. 1 + gravity) behind a small dynamics-model interface.

tau = M(q) qdd_d + C(q, qd) qd + g(q) + Kp (q_d - q) + Kd (qd_d - qd), clipped to tau_max.

The report's eq. 1 has no g(q); PyBullet (like a bare robot) needs it. Under a zero-order hold
the PD part is only stable while Kd_i dt / M_ii stays well below 1 (DESIGN §6: the wrist has
M_77 ~ 0.004 kg m^2), so :func:`stable_gains` scales the nominal gains per joint from the mass
matrix diagonal and the command period.
"""

from typing import Protocol

import numpy as np

from .config import TAU_MAX


class DynamicsModel(Protocol):
    """Rigid-body model of the 7 arm joints (fingers held)."""

    def mass_matrix(self, q):
        """Return ``M(q)``, ``(7, 7)``.

        :param q: ``(7,)`` joint positions, rad
        """

    def bias(self, q, qd):
        """Return ``C(q, qd) qd + g(q)``, ``(7,)``.

        :param q: ``(7,)`` joint positions, rad
        :param qd: ``(7,)`` joint velocities, rad/s
        """


def stable_gains(kp, kd, mass_diag, period, margin):
    """Scale PD gains so that a zero-order hold of length ``period`` stays stable.

    Each joint's damping is capped at ``margin * M_ii / period``; the stiffness is capped so the
    joint keeps a damping ratio of at least 0.7 (``Kp <= Kd^2 / (2 M_ii)`` once Kd is capped).

    :param kp: ``(7,)`` nominal stiffness, N*m/rad
    :param kd: ``(7,)`` nominal damping, N*m*s/rad
    :param mass_diag: ``(7,)`` diagonal of M at a typical posture, kg*m^2
    :param period: command period (zero-order hold), s
    :param margin: largest allowed ``Kd dt / M_ii``
    :returns: ``(kp, kd)`` numpy arrays
    """
    kp = np.asarray(kp, dtype=float)
    kd = np.asarray(kd, dtype=float)
    m = np.asarray(mass_diag, dtype=float)
    kd_cap = margin * m / period
    kd_s = np.minimum(kd, kd_cap)
    capped = kd_s < kd
    kp_s = np.where(capped, np.minimum(kp, kd_s ** 2 / (2.0 * m)), kp)
    return kp_s, kd_s


class ComputedTorque:
    """Eq. 1 with gravity, clipped to the Franka torque limits.

    :param model: a :class:`DynamicsModel`
    :param kp: ``(7,)`` stiffness, N*m/rad
    :param kd: ``(7,)`` damping, N*m*s/rad
    :param tau_max: ``(7,)`` torque limits, N*m
    """

    def __init__(self, model, kp, kd, tau_max=TAU_MAX):
        self.model = model
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)
        self.tau_max = np.asarray(tau_max, dtype=float)
        self.clipped_count = 0

    def torque(self, q, qd, q_des, qd_des, qdd_des):
        """Compute the joint torques.

        :param q: ``(7,)`` measured positions, rad
        :param qd: ``(7,)`` measured velocities, rad/s
        :param q_des: ``(7,)`` desired positions, rad
        :param qd_des: ``(7,)`` desired velocities, rad/s
        :param qdd_des: ``(7,)`` desired accelerations, rad/s^2
        :returns: ``(7,)`` torques, N*m, clipped to ``tau_max``
        """
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        tau = (self.model.mass_matrix(q) @ np.asarray(qdd_des, dtype=float)
               + self.model.bias(q, qd)
               + self.kp * (np.asarray(q_des) - q) + self.kd * (np.asarray(qd_des) - qd))
        clipped = np.clip(tau, -self.tau_max, self.tau_max)
        if np.any(clipped != tau):
            self.clipped_count += 1
        return clipped
