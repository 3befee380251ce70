"""Mobile-base terms: the base-to-goal heuristic (eq. 23) and whole-body coordination (ours).

Config sections: :class:`~hmppi_ros.core.config.BaseGoalCostConfig`,
:class:`~hmppi_ros.core.config.CoordinationConfig`. Both are ``mobile_only``: a fixed-base
component skips them. The arm mount and the shoulder height come from the robot description
(:attr:`~.base.CostContext.arm_mount`, ``robot.shoulder_height``).
"""

import torch

from .base import CostTerm, register_cost


def _mount_xy(mount):
    """Return the horizontal arm mount offset, or None when it is zero."""
    return None if float(mount[:2].abs().max()) == 0.0 else mount[:2]


def arm_base_xy(base, mount_xy):
    """World ``x, y`` of the arm base (the description's ``base_link``) for batched base poses.

    :param base: ``(..., 3)`` base poses ``x, y, yaw``
    :param mount_xy: ``(2,)`` tensor, the arm base in the mobile base frame, or None when it
        sits on the base's vertical axis (decided once, at construction)
    :returns: ``(x, y)``, each ``(...)``
    """
    x, y, yaw = base[..., 0], base[..., 1], base[..., 2]
    if mount_xy is None:
        return x, y
    c, s = torch.cos(yaw), torch.sin(yaw)
    return x + c * mount_xy[0] - s * mount_xy[1], y + s * mount_xy[0] + c * mount_xy[1]


@register_cost('base_goal')
class BaseGoalCost(CostTerm):
    """Base-to-goal heuristic, eq. 23, aimed at a reach point (mobile only).

    ``c = phi * ||xy_arm + standoff * (cos yaw, sin yaw) - xy_goal||``: the point ``standoff``
    ahead of the arm base (eq. 7's mount composed with the base pose) along the base heading
    is pulled onto the goal, horizontally. Eq. 23 pulls the base onto the goal itself, which
    would put the goal straight above the arm; aiming a point in front of the arm instead
    brings the base to a comfortable distance *and* turns it to face the goal, so the arm can
    stay near its equilibrium posture.
    """

    mobile_only = True

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        self.standoff = float(cfg.standoff)
        self.mount_xy = _mount_xy(self.tensor(ctx.arm_mount))
        self.goal_xy = self.tensor([0.0, 0.0])

    def set_goal(self, position, rotation):
        """Store the goal position.

        :param position: ``(3,)`` tensor, m, world
        :param rotation: ``(3, 3)`` tensor (unused)
        """
        self.goal_xy = self.tensor(position)[:2].clone()

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~.base.Rollout` with ``base`` poses
        """
        base = rollout.base
        x, y = arm_base_xy(base, self.mount_xy)
        yaw = base[..., 2]
        dx = x + self.standoff * torch.cos(yaw) - self.goal_xy[0]
        dy = y + self.standoff * torch.sin(yaw) - self.goal_xy[1]
        return self.weight * (dx * dx + dy * dy).sqrt()


@register_cost('coordination')
class CoordinationCost(CostTerm):
    """Whole-body coordination weighting (ours; the report's EHC-MM function is unpublished).

    Let ``d`` be the distance from the shoulder (the arm base plus ``robot.shoulder_height``
    up, on the rolled-out base) to the goal and ``s = sigmoid(k (d / reach - 1))``: ``s -> 1``
    when the goal is beyond the arm's comfortable reach, ``s -> 0`` when it is within. The
    term is

    ``c = weight * ((1 - s) * w_base * ||v_base||^2 + s * w_arm * ||qd||^2)``

    so far from the goal arm motion is what costs and the base does the travelling, and near
    it base motion costs and the arm does the fine work; in between both share smoothly (no
    mode switch, so samples see a continuous cost). ``s`` is evaluated per step on each
    rollout's own base pose (DESIGN §5).
    """

    mobile_only = True

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        self.reach = float(cfg.reach)
        self.k = float(cfg.sharpness)
        self.w_base = self.weight * float(cfg.base_effort_weight)
        self.w_arm = self.weight * float(cfg.arm_effort_weight)
        mount = self.tensor(ctx.arm_mount)
        self.mount_xy = _mount_xy(mount)
        self.shoulder_z = float(mount[2]) + float(self.robot.shoulder_height)
        self.goal = self.tensor([0.0, 0.0, 0.0])

    def set_goal(self, position, rotation):
        """Store the goal position.

        :param position: ``(3,)`` tensor, m, world
        :param rotation: ``(3, 3)`` tensor (unused)
        """
        self.goal = self.tensor(position).clone()

    def blend(self, base):
        """Return ``s`` (far-ness of the goal, 0..1) for batched base poses.

        :param base: ``(..., 3)`` base poses
        """
        x, y = arm_base_xy(base, self.mount_xy)
        dx = x - self.goal[0]
        dy = y - self.goal[1]
        dz = self.shoulder_z - float(self.goal[2])
        d = (dx * dx + dy * dy + dz * dz).sqrt()
        return torch.sigmoid(self.k * (d / self.reach - 1.0))

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~.base.Rollout` with ``base`` and ``base_vel``
        """
        s = self.blend(rollout.base)
        v = rollout.base_vel
        qd = rollout.qd
        return (1.0 - s) * self.w_base * (v * v).sum(-1) + s * self.w_arm * (qd * qd).sum(-1)
