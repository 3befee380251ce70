"""Task terms: the end-effector pose (eq. 20/21), its controller copy, joint equilibrium (eq. 22).

Config sections: :class:`~hmppi_ros.core.config.PoseCostConfig`,
:class:`~hmppi_ros.core.config.TaskPoseCostConfig`,
:class:`~hmppi_ros.core.config.EquilibriumCostConfig`.
"""

import torch

from .base import CostTerm, register_cost


@register_cost('pose')
class PoseCost(CostTerm):
    """End-effector pose cost, eq. 20/21 in STORM's form (``PoseCost``).

    ``c = weight * (zeta * sum_i ||(I - R_g^T R_c)_i|| + xi * ||R_g^T (p_c - p_g)||)``: the
    rotation part is the sum of the three row norms of ``I - R_g^T R_c`` (eq. 20's ``R_a`` is
    ``R_g``), the position part an unsquared Euclidean norm, so the cost is a cone with a sharp
    minimum that near-greedy sampling can settle into. Both are evaluated without forming the
    product: row ``i`` is ``e_i - R_c^T g_i`` and ``R_c`` is orthogonal, so its norm is
    ``||c_i - g_i||``, the distance between the ``i``-th columns of ``R_c`` and ``R_g``; and
    ``||R_g^T d|| = ||d||``.
    """

    needs_ee = True

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        self.w_pos = self.weight * float(cfg.position_weight)
        self.w_rot = self.weight * float(cfg.orientation_weight)
        self.set_goal(self.tensor([0.0, 0.0, 0.0]), self.tensor([[1.0, 0.0, 0.0],
                                                                 [0.0, 1.0, 0.0],
                                                                 [0.0, 0.0, 1.0]]))

    def set_goal(self, position, rotation):
        """Store the goal pose.

        :param position: ``(3,)`` tensor, m, world
        :param rotation: ``(3, 3)`` tensor, world
        """
        self.p_g = self.tensor(position).reshape(3, 1)
        r = self.tensor(rotation)
        self.g_cols = [r[:, i:i + 1].contiguous() for i in range(3)]
        # The goal as [p_g | R_g columns], (4, 3, 1), and the weights of the four norms.
        self._goal4 = torch.stack([self.p_g] + self.g_cols)
        self._w4 = self.tensor([self.w_pos, self.w_rot, self.w_rot, self.w_rot])

    def errors(self, ee):
        """Unweighted rotation and position errors of every frame.

        :param ee: :class:`~hmppi_ros.core.robot.Frames` with ``(3, N)`` columns
        :returns: ``(rotation (N,), position (N,))``
        """
        rot = None
        for c, g in zip((ee.x, ee.y, ee.z), self.g_cols):
            d = c - g
            n = (d * d).sum(0).sqrt()
            rot = n if rot is None else rot + n
        d = ee.p - self.p_g
        return rot, (d * d).sum(0).sqrt()

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~.base.Rollout` with ``ee`` frames (``(3, K*H)``, sample-major)
        """
        ee = rollout.ee
        n = ee.p.shape[-1]
        # The four differences [p - p_g | c_i - g_i] into one (xyz, 4, N) buffer, the squared
        # norms as one multiply and two fused multiply-adds over its contiguous xyz planes, one
        # sqrt and the weighted sum of the four norms as one product.
        d = ee.p.new_empty((3, 4, n))
        for i, (c, g) in enumerate(zip((ee.p, ee.x, ee.y, ee.z), self._goal4)):
            torch.sub(c, g, out=d[:, i])
        sq = d[0] * d[0]
        norms = sq.addcmul_(d[1], d[1]).addcmul_(d[2], d[2]).sqrt_()       # (4, N)
        return torch.matmul(self._w4, norms).view(rollout.shape)


@register_cost('task_pose')
class TaskPoseCost(PoseCost):
    """The planner's pose cost (eq. 20/21) at a small weight in the controller (DESIGN §5).

    The same term under the controller's ``task_pose`` section
    (:class:`~hmppi_ros.core.config.TaskPoseCostConfig`: off by default, weight 0.05); the
    controller hands it the planner's goal through ``EnergyController.set_goal``.
    """


@register_cost('equilibrium')
class EquilibriumCost(CostTerm):
    """Joint equilibrium cost, eq. 22: ``eta * ||W (theta - theta_d)||`` (unsquared, as eq. 22).

    ``W`` holds the per-joint weights (STORM's null-space term weighs the wrist half). On a
    fixed base this resolves the arm's redundancy; on the mobile base it keeps the arm near
    ``theta_d`` while the base moves. Empty ``posture`` / ``joint_weights`` take the robot's
    ``ready_q`` / ``posture_weights``.
    """

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        robot = ctx.robot
        self.posture = self.per_joint(cfg.posture, robot.ready_q, 'posture')
        self.joint_weights = self.per_joint(cfg.joint_weights, robot.posture_weights,
                                            'joint_weights')

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~.base.Rollout`
        """
        d = (rollout.q - self.posture).mul_(self.joint_weights)
        return d.mul_(d).sum(-1).sqrt_().mul_(self.weight)
