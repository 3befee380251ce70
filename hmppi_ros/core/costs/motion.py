"""Motion-quality terms (issue 17, ours): terminal pose, straight hand line, base smoothness.

Config sections: :class:`~hmppi_ros.core.config.TerminalPoseCostConfig`,
:class:`~hmppi_ros.core.config.StraightLineCostConfig`,
:class:`~hmppi_ros.core.config.BaseSmoothnessCostConfig`. All are off by default; which ones
ship enabled, and why, is in ``docs/motion.md``.
"""

import torch

from .base import CostTerm, register_cost
from .task import PoseCost


@register_cost('terminal_pose')
class TerminalPoseCost(PoseCost):
    """The pose cost of eq. 20/21 on the last step of the horizon only (eq. 19's terminal cost).

    ``c_H = weight * (zeta * rot + xi * pos)`` at step ``H - 1`` (the discount then applies
    ``gamma^(H-1)`` like every step), zero elsewhere. The running pose cost rewards getting
    close early, whatever the path; the terminal cost scores where the rollout ends up, which
    favours sequences that head for the goal over ones that only turn the hand first.
    """

    def __call__(self, rollout):
        """Return ``(K, H)`` costs, non-zero in the last column.

        :param rollout: :class:`~.base.Rollout` with ``ee`` frames (``(3, K*H)``, sample-major)
        """
        k, h = rollout.shape
        ee = rollout.ee
        last = slice(h - 1, None, h)
        rot = None
        for c, g in zip((ee.x, ee.y, ee.z), self.g_cols):
            d = c[:, last] - g
            n = (d * d).sum(0).sqrt()
            rot = n if rot is None else rot + n
        d = ee.p[:, last] - self.p_g
        out = rollout.q.new_zeros((k, h))
        out[:, -1] = self.w_rot * rot + self.w_pos * (d * d).sum(0).sqrt()
        return out


@register_cost('straight_line')
class StraightLineCost(CostTerm):
    """Hand distance from the straight segment between the hand's start and the goal.

    ``c = weight * ||p - (p0 + clip(<p - p0, u>, 0, L) u)||`` with ``u`` the unit vector from
    ``p0`` to the goal and ``L`` their distance: the point-to-segment distance. ``p0`` is the
    hand at the first call after :meth:`set_goal` (step 0 of sample 0, the incoming mean one
    step ahead of the measured state), kept until the next goal; so after a push the hand is
    pulled back onto the same line. Below ``min_length`` (the hand starts at the goal) the term
    is zero.
    """

    needs_ee = True

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        self.min_length = float(cfg.min_length)
        self.goal = self.tensor([0.0, 0.0, 0.0]).reshape(3, 1)
        self.p0 = None

    def set_goal(self, position, rotation):
        """Store the goal; the line's start is taken at the next call.

        :param position: ``(3,)`` tensor, m, world
        :param rotation: ``(3, 3)`` tensor (unused)
        """
        self.goal = self.tensor(position).reshape(3, 1).clone()
        self.p0 = None

    def _anchor(self, p):
        """Fix the segment from the first hand position ``p[:, 0]`` to the goal."""
        self.p0 = p[:, :1].clone()
        d = self.goal - self.p0
        length = float((d * d).sum().sqrt())
        self.length = length
        self.u = d / length if length >= self.min_length else None

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~.base.Rollout` with ``ee`` frames
        """
        p = rollout.ee.p
        if self.p0 is None:
            self._anchor(p)
        if self.u is None:
            return rollout.q.new_zeros(rollout.shape)
        d = p - self.p0                                            # (3, K*H)
        along = (d * self.u).sum(0).clamp_(0.0, self.length)
        off = d - along * self.u
        return (self.weight * (off * off).sum(0).sqrt()).view(rollout.shape)


@register_cost('base_smoothness')
class BaseSmoothnessCost(CostTerm):
    """Base twist smoothness and steady heading (mobile only).

    ``c_h = weight * (||W (v_h - v_{h-1})||^2 / dt_h + w_yaw * w_h^2)`` (the first term from
    ``h = 1``): the change of the planned twist per unit time on the non-uniform grid, per axis
    weighted by ``W = axis_weights``, plus a yaw-rate penalty that keeps the heading steady
    while the base drives.
    """

    mobile_only = True

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        self.axis = self.tensor(cfg.axis_weights).reshape(1, 1, 3)
        self.w_yaw = float(cfg.yaw_rate_weight)
        dt = self.tensor(ctx.dt).reshape(1, -1)
        self.inv_dt = 1.0 / dt[:, 1:]

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~.base.Rollout` with ``base_vel``
        """
        v = rollout.base_vel
        dv = (v[:, 1:] - v[:, :-1]) * self.axis
        k, h = rollout.shape
        out = rollout.q.new_zeros((k, h))
        out[:, 1:] = (dv * dv).sum(-1) * self.inv_dt
        if self.w_yaw:
            w = v[..., 2]
            out = out + self.w_yaw * w * w
        return self.weight * out
