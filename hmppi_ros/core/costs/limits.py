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

    The limits are shrunk by ``margin`` of each half-range; cost = w * sqrt(sum violation^2),
    where joint ``j``'s violation is ``relu(q_lo - q) + relu(q - q_hi) + relu(|qd| - qd_hi)``.
    Evaluated as ``|x - clip(x, lo, hi)|`` on ``x = [q; qd]`` with ``lo = [q_lo; -qd_hi]``,
    ``hi = [q_hi; qd_hi]`` (the same numbers, exactly), in one pass over the integrator's
    joint-major state buffer when the rollout has one (``Rollout.x_jm``).
    """

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        q_min = self.tensor(self.robot.q_min)
        q_max = self.tensor(self.robot.q_max)
        half = (q_max - q_min) / 2
        self.q_lo = q_min + cfg.margin * half
        self.q_hi = q_max - cfg.margin * half
        self.qd_hi = self.tensor(self.robot.qd_max) * (1 - cfg.margin)
        self.qd_lo = -self.qd_hi
        # [q; qd] bounds of the joint-major state buffer, (2n, 1, 1)
        self._lo_jm = torch.cat([self.q_lo, self.qd_lo]).view(-1, 1, 1)
        self._hi_jm = torch.cat([self.q_hi, self.qd_hi]).view(-1, 1, 1)

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~.base.Rollout`
        """
        x = rollout.x_jm
        if x is not None:                      # (2n, K, H): both halves in one pass
            n = x.shape[0] // 2
            d = torch.maximum(x, self._lo_jm)
            torch.minimum(d, self._hi_jm, out=d)
            torch.sub(x, d, out=d).abs_()
            v = torch.add(d[:n], d[n:], out=d[:n])
            return v.mul_(v).sum(0).sqrt_().mul_(self.weight)
        q, qd = rollout.q, rollout.qd
        dq = torch.minimum(torch.maximum(q, self.q_lo), self.q_hi)
        dqd = torch.minimum(torch.maximum(qd, self.qd_lo), self.qd_hi)
        v = torch.sub(q, dq, out=dq).abs_().add_(torch.sub(qd, dqd, out=dqd).abs_())
        return v.mul_(v).sum(-1).sqrt_().mul_(self.weight)


@register_cost('velocity')
class VelocityCost(CostTerm):
    """Quadratic joint-velocity damping ``w * ||qd||^2``: stops null-space drift at the goal."""

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~.base.Rollout`
        """
        qd = rollout.qd
        return (qd * qd).sum(-1).mul_(self.weight)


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
        v = rollout.qd.abs().sub_(self.max_vel).relu_()
        return v.mul_(v).sum(-1).mul_(self.weight)
