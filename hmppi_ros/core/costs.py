"""Cost terms as small composable units, selected by name from a list in the config.

Each term is built once from its config section (``enabled``, ``weight`` and its own fields)
and then called on a batched :class:`Rollout`, returning weighted per-step costs ``(K, H)``.
Branches (fixed or mobile base, which terms exist) are resolved at construction, never in the
hot loop. Users add a term with :func:`register_cost` and list its name under ``costs``.
"""

from dataclasses import dataclass
from typing import Optional

import torch

from .config import Q_MAX, Q_MIN, QD_MAX
from .robot import Frames


@dataclass
class Rollout:
    """Batched predicted trajectories.

    :param q: ``(K, H, 7)`` joint positions, rad
    :param qd: ``(K, H, 7)`` joint velocities, rad/s
    :param qdd: ``(K, H, 7)`` joint accelerations (the actions), rad/s^2
    :param dt: ``(H,)`` step lengths of the time grid, s
    :param base: ``(K, H, 3)`` base poses ``x, y, yaw`` (world) or None on a fixed base
    :param base_vel: ``(K, H, 3)`` base twists ``vx, vy, w`` (base frame) or None
    :param ee: end-effector frames in the world, ``(3, K*H)`` columns, or None when no term
        needs them
    """

    q: torch.Tensor
    qd: torch.Tensor
    qdd: torch.Tensor
    dt: torch.Tensor
    base: Optional[torch.Tensor] = None
    base_vel: Optional[torch.Tensor] = None
    ee: Optional[Frames] = None

    @property
    def shape(self):
        """Return ``(K, H)``."""
        return self.q.shape[:2]


@dataclass
class CostContext:
    """What cost terms may need at construction: robot kind, tensor options, time grid.

    :param mobile: True when the base is part of the state
    :param dtype: torch dtype
    :param device: torch device
    :param dt: ``(H,)`` time grid, s
    :param arm_mount: ``(3,)`` position of ``panda_link0`` in ``base_link`` (mobile terms), m
    """

    mobile: bool
    dtype: torch.dtype
    device: torch.device
    dt: torch.Tensor
    arm_mount: tuple = (0.0, 0.0, 0.34)


COST_TERMS = {}


def register_cost(name):
    """Register a :class:`CostTerm` subclass under ``name`` (the config section name).

    :param name: name used in the ``costs`` list and as the config section
    """
    def wrap(cls):
        COST_TERMS[name] = cls
        cls.name = name
        return cls
    return wrap


class CostTerm:
    """Base class: ``__call__(rollout) -> (K, H)`` weighted costs.

    Subclasses set ``needs_ee = True`` when they read ``rollout.ee`` so the caller computes the
    forward kinematics once for all terms, and ``mobile_only = True`` when they mean nothing on
    a fixed base.

    :param cfg: the term's config section (has ``enabled`` and ``weight``)
    :param ctx: :class:`CostContext`
    """

    name = 'base'
    needs_ee = False
    mobile_only = False

    def __init__(self, cfg, ctx):
        self.cfg = cfg
        self.ctx = ctx
        self.weight = float(cfg.weight)

    def tensor(self, values):
        """Return ``values`` as a tensor with the context's dtype and device.

        :param values: array-like
        """
        return torch.as_tensor(values, dtype=self.ctx.dtype, device=self.ctx.device)

    def set_goal(self, position, rotation):
        """Receive a new goal; terms that ignore goals keep this no-op.

        :param position: ``(3,)`` tensor, m, world
        :param rotation: ``(3, 3)`` tensor, world
        """

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`Rollout`
        """
        raise NotImplementedError


def build_costs(names, cfg, ctx):
    """Instantiate the listed, enabled cost terms from a component config.

    :param names: list of term names (``cfg.costs``)
    :param cfg: component config with one section per name
    :param ctx: :class:`CostContext`
    :returns: list of :class:`CostTerm`
    :raises ValueError: for a name with no registered term
    """
    terms = []
    for name in names:
        if name not in COST_TERMS:
            raise ValueError(f'unknown cost term "{name}"; registered: {sorted(COST_TERMS)}')
        section = getattr(cfg, name)
        cls = COST_TERMS[name]
        if not section.enabled or (cls.mobile_only and not ctx.mobile):
            continue
        terms.append(cls(section, ctx))
    return terms


def total_cost(terms, rollout):
    """Sum the per-step costs of all terms.

    :param terms: list of :class:`CostTerm`
    :param rollout: :class:`Rollout`
    :returns: ``(K, H)`` tensor
    """
    cost = None
    for term in terms:
        c = term(rollout)
        cost = c if cost is None else cost + c
    if cost is None:
        cost = rollout.q.new_zeros(rollout.shape)
    return cost


@register_cost('joint_limits')
class JointLimitCost(CostTerm):
    """Soft joint position and velocity limits, linear in the violation (STORM's bound cost).

    The limits are shrunk by ``margin`` of each half-range; cost = w * sqrt(sum violation^2).
    """

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        q_min = self.tensor(Q_MIN)
        q_max = self.tensor(Q_MAX)
        half = (q_max - q_min) / 2
        self.q_lo = q_min + cfg.margin * half
        self.q_hi = q_max - cfg.margin * half
        self.qd_hi = self.tensor(QD_MAX) * (1 - cfg.margin)

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`Rollout`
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

        :param rollout: :class:`Rollout`
        """
        qd = rollout.qd
        return self.weight * (qd * qd).sum(-1)


# Height of the shoulder (the joint 2 axis, panda_link2's origin) above panda_link0, m.
SHOULDER_HEIGHT = 0.333


def _mount_xy(mount):
    """Return the horizontal arm mount offset, or None when it is zero."""
    return None if float(mount[:2].abs().max()) == 0.0 else mount[:2]


def _arm_base_xy(base, mount_xy):
    """World ``x, y`` of ``panda_link0`` for batched base poses.

    :param base: ``(..., 3)`` base poses ``x, y, yaw``
    :param mount_xy: ``(2,)`` tensor, ``panda_link0`` in ``base_link``, or None when it sits
        on the base's vertical axis (decided once, at construction)
    :returns: ``(x, y)``, each ``(...)``
    """
    x, y, yaw = base[..., 0], base[..., 1], base[..., 2]
    if mount_xy is None:
        return x, y
    c, s = torch.cos(yaw), torch.sin(yaw)
    return x + c * mount_xy[0] - s * mount_xy[1], y + s * mount_xy[0] + c * mount_xy[1]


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
        self.set_goal(self.tensor([0.0, 0.0, 0.0]), self.tensor(torch.eye(3)))

    def set_goal(self, position, rotation):
        """Store the goal pose.

        :param position: ``(3,)`` tensor, m, world
        :param rotation: ``(3, 3)`` tensor, world
        """
        self.p_g = self.tensor(position).reshape(3, 1)
        r = self.tensor(rotation)
        self.g_cols = [r[:, i:i + 1].contiguous() for i in range(3)]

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

        :param rollout: :class:`Rollout` with ``ee`` frames (``(3, K*H)``, sample-major)
        """
        rot, pos = self.errors(rollout.ee)
        return (self.w_rot * rot + self.w_pos * pos).view(rollout.shape)


@register_cost('equilibrium')
class EquilibriumCost(CostTerm):
    """Joint equilibrium cost, eq. 22: ``eta * ||W (theta - theta_d)||`` (unsquared, as eq. 22).

    ``W`` holds the per-joint weights (STORM's null-space term weighs the wrist half). On a
    fixed base this resolves the arm's one-dimensional redundancy; on the mobile base it keeps
    the arm near ``theta_d`` while the base moves.
    """

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        self.posture = self.tensor(cfg.posture)
        self.joint_weights = self.tensor(cfg.joint_weights)

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`Rollout`
        """
        d = (rollout.q - self.posture) * self.joint_weights
        return self.weight * (d * d).sum(-1).sqrt()


@register_cost('base_goal')
class BaseGoalCost(CostTerm):
    """Base-to-goal heuristic, eq. 23, aimed at a reach point (mobile only).

    ``c = phi * ||xy_arm + standoff * (cos yaw, sin yaw) - xy_goal||``: the point ``standoff``
    ahead of ``panda_link0`` (eq. 7's mount composed with the base pose) along the base
    heading is pulled onto the goal, horizontally. Eq. 23 pulls the base onto the goal itself,
    which would put the goal straight above the arm; aiming a point in front of the arm
    instead brings the base to a comfortable distance *and* turns it to face the goal, so the
    arm can stay near its equilibrium posture (the ready pose reaches about 0.31 m ahead).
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

        :param rollout: :class:`Rollout` with ``base`` poses
        """
        base = rollout.base
        x, y = _arm_base_xy(base, self.mount_xy)
        yaw = base[..., 2]
        dx = x + self.standoff * torch.cos(yaw) - self.goal_xy[0]
        dy = y + self.standoff * torch.sin(yaw) - self.goal_xy[1]
        return self.weight * (dx * dx + dy * dy).sqrt()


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

        :param rollout: :class:`Rollout`
        """
        v = torch.relu(rollout.qd.abs() - self.max_vel)
        return self.weight * (v * v).sum(-1)


@register_cost('coordination')
class CoordinationCost(CostTerm):
    """Whole-body coordination weighting (ours; the report's EHC-MM function is unpublished).

    Let ``d`` be the distance from the shoulder (``panda_link0`` plus 0.333 m up, on the
    rolled-out base) to the goal and ``s = sigmoid(k (d / reach - 1))``: ``s -> 1`` when the
    goal is beyond the arm's comfortable reach, ``s -> 0`` when it is within. The term is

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
        self.shoulder_z = float(mount[2]) + SHOULDER_HEIGHT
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
        x, y = _arm_base_xy(base, self.mount_xy)
        dx = x - self.goal[0]
        dy = y - self.goal[1]
        dz = self.shoulder_z - float(self.goal[2])
        d = (dx * dx + dy * dy + dz * dz).sqrt()
        return torch.sigmoid(self.k * (d / self.reach - 1.0))

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`Rollout` with ``base`` and ``base_vel``
        """
        s = self.blend(rollout.base)
        v = rollout.base_vel
        qd = rollout.qd
        return (1.0 - s) * self.w_base * (v * v).sum(-1) + s * self.w_arm * (qd * qd).sum(-1)


@register_cost('task_pose')
class TaskPoseCost(PoseCost):
    """The planner's pose term under the controller's ``task_pose`` section (DESIGN §5)."""
