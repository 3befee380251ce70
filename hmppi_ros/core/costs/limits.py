"""Limit terms: soft joint limits, velocity damping, brakeability (STORM's bound/stop costs).

Config sections: :class:`~hmppi_ros.core.config.JointLimitCostConfig`,
:class:`~hmppi_ros.core.config.VelocityCostConfig`,
:class:`~hmppi_ros.core.config.StopCostConfig`. The limits are the robot description's
``q_min``, ``q_max`` and ``qd_max``.
"""

import torch

from .base import CostTerm, register_cost


@register_cost('joint_limits')
class JointLimitCost(CostTerm):
    """Soft joint position and velocity limits, linear in the violation (STORM's bound cost).

    The limits are shrunk by ``margin`` of each half-range; cost = w * sqrt(sum violation^2).
    """

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        q_min = self.tensor(self.robot.q_min)
        q_max = self.tensor(self.robot.q_max)
        half = (q_max - q_min) / 2
        self.q_lo = q_min + cfg.margin * half
        self.q_hi = q_max - cfg.margin * half
        self.qd_hi = self.tensor(self.robot.qd_max) * (1 - cfg.margin)

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~.base.Rollout`
        """
        q, qd = rollout.q, rollout.qd
        v = (torch.relu(self.q_lo - q) + torch.relu(q - self.q_hi)
             + torch.relu(qd.abs() - self.qd_hi))
        return self.weight * (v * v).sum(-1).sqrt()


@register_cost('velocity')
class VelocityCost(CostTerm):
    """Quadratic joint-velocity damping ``w * ||qd||^2``: stops null-space drift at the goal."""

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~.base.Rollout`
        """
        qd = rollout.qd
        return self.weight * (qd * qd).sum(-1)


@register_cost('stop')
class StopCost(CostTerm):
    """Brakeability (STORM's ``StopCost``): only velocities that can still be stopped count.

    At step ``h`` the allowed speed is ``a_max * sum(dt[h:])``, what a deceleration of
    ``max_deceleration`` brings to rest in the horizon left; ``c = w * sum_j relu(|qd_j| -
    v_h)^2``. It keeps the planned trajectory one the tracker can actually stop at the goal.
    """

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        dt = self.tensor(ctx.dt)
        remaining = torch.flip(torch.cumsum(torch.flip(dt, [0]), 0), [0])
        self.max_vel = (float(cfg.max_deceleration) * remaining)[:, None]

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~.base.Rollout`
        """
        v = torch.relu(rollout.qd.abs() - self.max_vel)
        return self.weight * (v * v).sum(-1)
