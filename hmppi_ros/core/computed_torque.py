"""Computed-torque law (eq. 1 + gravity) behind a small dynamics-model interface.

Two forms of the PD part, chosen by ``pd_space``:

- ``torque`` (eq. 1 as printed, plus gravity):
  tau = M(q) qdd_d + C(q, qd) qd + g(q) + Kp (q_d - q) + Kd (qd_d - qd);
- ``acceleration`` (the classic computed-torque form, our default):
  tau = M(q) (qdd_d + Kp (q_d - q) + Kd (qd_d - qd)) + C(q, qd) qd + g(q),
  with ``Kp = w^2``, ``Kd = 2 w`` in 1/s^2 and 1/s. Going through M decouples the joints, so
  one bandwidth w is stable in every posture as long as ``w * period`` stays small; the
  torque-space gains have to be capped per coupled mode instead (below).

Both are clipped to tau_max, the robot description's torque limits.

The report's eq. 1 has no g(q); PyBullet (like a bare robot) needs it. Under a zero-order hold
the PD part is only stable while Kd_i dt / M_ii stays well below 1 (DESIGN §6: the Panda's
wrist has M_77 ~ 0.004 kg m^2), so :func:`stable_gains` scales the nominal gains per joint from
the mass matrix and the command period.

Shapes: ``n`` is the robot's arm joint count (``RobotDescription.n_joints``).
"""

from typing import Protocol

import numpy as np

from .config import robot_of


class DynamicsModel(Protocol):
    """Rigid-body model of the ``n`` arm joints (held joints held)."""

    def mass_matrix(self, q):
        """Return ``M(q)``, ``(n, n)``.

        :param q: ``(n,)`` joint positions, rad
        """

    def bias(self, q, qd):
        """Return ``C(q, qd) qd + g(q)``, ``(n,)``.

        :param q: ``(n,)`` joint positions, rad
        :param qd: ``(n,)`` joint velocities, rad/s
        """


def stable_gains(kp, kd, mass_diag, period, margin):
    """Scale PD gains so that a zero-order hold of length ``period`` stays stable.

    Criterion: the largest eigenvalue of ``period * M^-1 Kd`` stays at or below ``margin``
    (the held damping term must not overshoot within one hold). With ``mass_diag`` an ``(n,)``
    diagonal this is the per-joint rule ``Kd_i period / M_ii <= margin``. A diagonal ignores
    the coupling, though: at the ready pose the true eigenvalue is about twice the per-joint
    ratio, and where joints 1 and 3 line up (``q2`` near 0) the mode ``q1 - q3`` has a few
    hundredths of a kg m^2, so gains capped from the ready-pose diagonal diverge there (sim
    test in ``test/test_sim_computed_torque.py``). Pass full mass matrices, ``(n, n)`` or a
    stack ``(N, n, n)`` sampled over the postures to be visited (or the current ``M`` every
    cycle), to get gains that satisfy the criterion on each of them:

    1. each joint's damping is capped at ``margin * m_i / period`` with ``m_i = 1 / (M^-1)_ii``,
       the inertia the joint sees with the other joints free (``m_i = M_ii`` for a diagonal),
       the smallest over the stack;
    2. if the coupled eigenvalue is still above ``margin``, all damping gains are scaled down
       by the same factor until it is not;
    3. a joint whose damping was reduced gets its stiffness capped so it keeps a damping ratio
       of at least 0.7 (``Kp <= Kd^2 / (2 m_i)``).

    :param kp: ``(n,)`` nominal stiffness, N*m/rad
    :param kd: ``(n,)`` nominal damping, N*m*s/rad
    :param mass_diag: ``(n,)`` diagonal of M at a typical posture, or full mass matrices
        ``(n, n)`` / ``(N, n, n)``, kg*m^2
    :param period: command period (zero-order hold), s
    :param margin: largest allowed eigenvalue of ``period * M^-1 Kd`` (``Kd dt / M_ii``)
    :returns: ``(kp, kd)`` numpy arrays
    """
    kp = np.asarray(kp, dtype=float)
    kd = np.asarray(kd, dtype=float)
    m = np.asarray(mass_diag, dtype=float)
    if m.ndim == 1:
        # Diagonal: the per-joint rule is exact and needs no eigenvalues.
        m_eff = m
        kd_s = np.minimum(kd, margin * m_eff / period)
    else:
        m_inv = np.linalg.inv(m.reshape(-1, m.shape[-2], m.shape[-1]))
        m_eff = 1.0 / np.max(np.diagonal(m_inv, axis1=1, axis2=2), axis=0)
        kd_s = np.minimum(kd, margin * m_eff / period)
        # Symmetric form of period * M^-1 Kd: same eigenvalues, real and cheap to get.
        root = np.sqrt(kd_s)
        sym = period * root[None, :, None] * m_inv * root[None, None, :]
        rho = float(np.max(np.linalg.eigvalsh(sym)))
        if rho > margin:
            kd_s = kd_s * (margin / rho)
    capped = kd_s < kd
    kp_s = np.where(capped, np.minimum(kp, kd_s ** 2 / (2.0 * m_eff)), kp)
    return kp_s, kd_s


def acceleration_gains(bandwidth, period, margin, n_joints):
    """PD gains for the acceleration-space law, capped for a zero-order hold of ``period``.

    ``w = min(bandwidth, margin / period)``; ``Kp = w^2``, ``Kd = 2 w`` (critically damped).

    :param bandwidth: wanted closed-loop bandwidth w, rad/s
    :param period: command period (zero-order hold), s
    :param margin: largest allowed ``w * period``
    :param n_joints: number of arm joints n
    :returns: ``(kp, kd)`` as ``(n,)`` arrays, 1/s^2 and 1/s
    """
    w = min(float(bandwidth), float(margin) / float(period))
    return np.full(n_joints, w * w), np.full(n_joints, 2.0 * w)


def make_computed_torque(model, cfg, period):
    """Build the computed-torque law a component config asks for, stable at ``period``.

    The robot (``cfg.robot``) gives the torque limits and, for torque-space gains, the ready
    pose at which the mass matrix caps them.

    :param model: a :class:`DynamicsModel`
    :param cfg: a config with ``robot``, ``pd_space``, ``pd_bandwidth``, ``kp``, ``kd``,
        ``gain_margin`` (``ControllerConfig`` or ``PlannerConfig`` for the single-level
        baseline)
    :param period: command period, s
    :returns: :class:`ComputedTorque`
    """
    robot = robot_of(cfg, type(cfg).__name__)
    if cfg.pd_space == 'acceleration':
        kp, kd = acceleration_gains(cfg.pd_bandwidth, period, cfg.gain_margin, robot.n_joints)
    else:
        kp, kd = stable_gains(cfg.kp, cfg.kd, model.mass_matrix(robot.ready_q), period,
                              cfg.gain_margin)
    return ComputedTorque(model, kp, kd, tau_max=robot.tau_max, space=cfg.pd_space)


class ComputedTorque:
    """Eq. 1 with gravity, clipped to the robot's torque limits.

    :param model: a :class:`DynamicsModel`
    :param kp: ``(n,)`` stiffness: N*m/rad in torque space, 1/s^2 in acceleration space
    :param kd: ``(n,)`` damping: N*m*s/rad in torque space, 1/s in acceleration space
    :param tau_max: ``(n,)`` torque limits, N*m; default the ``tau_max`` of the model's robot
        description (``model.robot``, as :class:`~hmppi_ros.sim.dynamics.PyBulletDynamics`
        has)
    :param space: ``torque`` or ``acceleration`` (see the module docstring)
    :raises ValueError: an unknown space, or no ``tau_max`` and a model without a robot
    """

    def __init__(self, model, kp, kd, tau_max=None, space='torque'):
        if space not in ('torque', 'acceleration'):
            raise ValueError(f'space must be torque or acceleration, got {space!r}')
        if tau_max is None:
            robot = getattr(model, 'robot', None)
            if robot is None:
                raise ValueError('tau_max is needed: the model names no robot description')
            tau_max = robot.tau_max
        self.model = model
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)
        self.tau_max = np.asarray(tau_max, dtype=float)
        self.space = space
        self.clipped_count = 0

    def torque(self, q, qd, q_des, qd_des, qdd_des):
        """Compute the joint torques.

        :param q: ``(n,)`` measured positions, rad
        :param qd: ``(n,)`` measured velocities, rad/s
        :param q_des: ``(n,)`` desired positions, rad
        :param qd_des: ``(n,)`` desired velocities, rad/s
        :param qdd_des: ``(n,)`` desired accelerations, rad/s^2
        :returns: ``(n,)`` torques, N*m, clipped to ``tau_max``
        """
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        pd = self.kp * (np.asarray(q_des) - q) + self.kd * (np.asarray(qd_des) - qd)
        qdd = np.asarray(qdd_des, dtype=float)
        if self.space == 'acceleration':
            tau = self.model.mass_matrix(q) @ (qdd + pd) + self.model.bias(q, qd)
        else:
            tau = self.model.mass_matrix(q) @ qdd + self.model.bias(q, qd) + pd
        clipped = np.clip(tau, -self.tau_max, self.tau_max)
        if np.any(clipped != tau):
            self.clipped_count += 1
        return clipped
