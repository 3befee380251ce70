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
    """

    mobile: bool
    dtype: torch.dtype
    device: torch.device
    dt: torch.Tensor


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
