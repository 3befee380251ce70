"""The cost-term machinery: batched rollouts, the construction context, one registry, the sum.

Each term is built once from its config section (``enabled``, ``weight`` and its own fields)
and then called on a batched :class:`Rollout`, returning weighted per-step costs ``(K, H)``.
Branches (fixed or mobile base, which terms exist) are resolved at construction, never in the
hot loop. Robot facts (joint limits, the arm mount, the shoulder height, the joint count) come
from :attr:`CostContext.robot`, a :class:`~hmppi_ros.core.description.RobotDescription`.

There is one registry, :data:`COST_TERMS`: :func:`register_cost` refuses a name that is taken,
so which class a name means never depends on import order. :class:`CostManager` sums the terms
of a component and can report each term's share of a sample's total cost (diagnostics).
"""

from dataclasses import dataclass
from typing import Optional

import torch

from ..description import RobotDescription
from ..robot import Frames


@dataclass
class Rollout:
    """Batched predicted trajectories (``n = robot.n_joints``).

    :param q: ``(K, H, n)`` joint positions, rad
    :param qd: ``(K, H, n)`` joint velocities, rad/s
    :param qdd: ``(K, H, n)`` joint accelerations (the actions), rad/s^2
    :param dt: ``(H,)`` step lengths of the time grid, s
    :param base: ``(K, H, 3)`` base poses ``x, y, yaw`` (world) or None on a fixed base
    :param base_vel: ``(K, H, 3)`` base twists ``vx, vy, w`` (base frame) or None
    :param ee: end-effector frames in the world, ``(3, K*H)`` columns (sample-major), or None
        when no term needs them
    :param q_jm: ``(n, K, H)`` contiguous joint-major positions when the rollout came from a
        joint-major buffer (``q`` is then a view of it), else None
    :param qd_jm: the same for ``qd``
    :param spheres: ``(S, 3, K*H)`` collision-sphere centres in the world (sample-major),
        when a term sets ``needs_spheres``, else None
    :param sphere_frames: the link frames that carry them
        (:class:`~hmppi_ros.core.robot.SphereFrames`), when a term sets
        ``needs_sphere_frames`` (a fused kernel places the spheres itself), else None
    :param x_jm: ``(2n, K, H)`` contiguous joint-major state ``[q; qd]`` whose row blocks are
        ``q_jm`` and ``qd_jm``, when the integrator wrote both into one buffer (terms over
        positions and velocities at once take one pass over it), else None
    """

    q: torch.Tensor
    qd: torch.Tensor
    qdd: torch.Tensor
    dt: torch.Tensor
    base: Optional[torch.Tensor] = None
    base_vel: Optional[torch.Tensor] = None
    ee: Optional[Frames] = None
    q_jm: Optional[torch.Tensor] = None
    qd_jm: Optional[torch.Tensor] = None
    spheres: Optional[torch.Tensor] = None
    sphere_frames: Optional[object] = None
    x_jm: Optional[torch.Tensor] = None

    @property
    def shape(self):
        """Return ``(K, H)``."""
        return self.q.shape[:2]


def joint_major_rows(x):
    """View a ``(K, H, A)`` view of a joint-major buffer as ``(K*H, A)`` with contiguous columns.

    :param x: ``(K, H, A)`` tensor whose ``permute(2, 0, 1)`` is contiguous (else it is copied)
    :returns: ``(K*H, A)`` tensor ``r`` with ``r.T`` contiguous (what the fused FK wants)
    """
    a = x.permute(2, 0, 1)
    if not a.is_contiguous():
        a = a.contiguous()
    return a.reshape(a.shape[0], -1).T


def state_rows(*parts):
    """Stack ``(K, H, d_i)`` rollout quantities side by side as ``(K*H, sum d_i)`` rows.

    Sample-major (contiguous) inputs are reshaped or concatenated along the last axis as they
    are; views of joint-major buffers (the integrator's outputs) are concatenated joint-major
    and returned as a transposed view, so no layout is converted twice.

    :param parts: ``(K, H, d_i)`` tensors, all of one layout
    :returns: ``(K*H, D)`` tensor (row ``k * H + h``)
    """
    first = parts[0]
    k, h = first.shape[:2]
    if len(parts) == 1:
        return first.reshape(k * h, first.shape[-1]) if first.is_contiguous() else (
            joint_major_rows(first))
    if all(p.is_contiguous() for p in parts):
        x = torch.cat(parts, -1)
        return x.reshape(k * h, x.shape[-1])
    x = torch.cat([p.permute(2, 0, 1) for p in parts], 0)
    return x.reshape(x.shape[0], k * h).T


@dataclass
class CostContext:
    """What cost terms may need at construction: the robot, tensor options, the time grid.

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription` (limits, mount, ...)
    :param dtype: torch dtype
    :param device: torch device
    :param dt: ``(H,)`` time grid, s
    :param arm_mount: ``(3,)`` arm base in the base frame, m, when a config overrides the
        description's ``arm_mount``; None uses the description's
    :param mobile: derived from ``robot`` (must agree when given)
    :param world: :class:`~hmppi_ros.core.world.ObstacleWorld` the collision terms avoid, or
        None (no obstacles); terms get later changes through :meth:`CostTerm.set_world`
    :raises ValueError: no time grid, ``mobile`` contradicting ``robot``, a bad mount
    """

    robot: Optional[RobotDescription] = None
    dtype: torch.dtype = torch.float32
    device: torch.device = torch.device('cpu')
    dt: Optional[torch.Tensor] = None
    arm_mount: Optional[tuple] = None
    mobile: Optional[bool] = None
    world: Optional[object] = None

    def __post_init__(self):
        if self.robot is None:
            raise ValueError('CostContext needs robot=load_robot(name)')
        if not isinstance(self.robot, RobotDescription):
            raise TypeError('CostContext.robot must be a RobotDescription (load_robot(name)), '
                            f'got {self.robot!r}')
        if self.mobile is not None and bool(self.mobile) != self.robot.mobile:
            raise ValueError(f'mobile={self.mobile} contradicts robot "{self.robot.name}"')
        self.mobile = self.robot.mobile
        if self.dt is None:
            raise ValueError('CostContext needs dt, the (H,) time grid')
        mount = self.robot.arm_mount if self.arm_mount is None else self.arm_mount
        self.arm_mount = tuple(float(v) for v in mount)
        if len(self.arm_mount) != 3:
            raise ValueError(f'arm_mount must be 3 numbers, got {mount!r}')

    @property
    def n_joints(self):
        """Arm joints of the robot."""
        return self.robot.n_joints




#: name -> :class:`CostTerm` subclass; filled by :func:`register_cost`
COST_TERMS = {}


def register_cost(name):
    """Register a :class:`CostTerm` subclass under ``name`` (the config section name).

    :param name: name used in the ``costs`` list and as the config section
    :raises ValueError: when ``name`` is already registered to another class
    """
    def wrap(cls):
        old = COST_TERMS.get(name)
        if old is not None and (old.__module__, old.__qualname__) != (cls.__module__,
                                                                      cls.__qualname__):
            raise ValueError(f'cost term "{name}" is already registered '
                             f'({old.__module__}.{old.__qualname__}); pick another name')
        COST_TERMS[name] = cls
        cls.name = name
        return cls
    return wrap


class CostTerm:
    """Base class: ``__call__(rollout) -> (K, H)`` weighted costs.

    Subclasses set ``needs_ee = True`` when they read ``rollout.ee`` so the caller computes the
    forward kinematics once for all terms, ``needs_spheres = True`` when they read
    ``rollout.spheres`` and ``needs_sphere_frames = True`` when they read
    ``rollout.sphere_frames`` (the collision spheres and their link frames, computed in the
    same pass), and ``mobile_only = True`` when they mean nothing on a fixed base.

    :param cfg: the term's config section (has ``enabled`` and ``weight``)
    :param ctx: :class:`CostContext`
    """

    name = 'base'
    needs_ee = False
    needs_spheres = False
    needs_sphere_frames = False
    mobile_only = False

    def __init__(self, cfg, ctx):
        self.cfg = cfg
        self.ctx = ctx
        self.robot = ctx.robot
        self.weight = float(cfg.weight)

    def tensor(self, values):
        """Return ``values`` as a tensor with the context's dtype and device.

        :param values: array-like
        """
        return torch.as_tensor(values, dtype=self.ctx.dtype, device=self.ctx.device)

    def per_joint(self, values, default, what):
        """Return a per-joint config list as a ``(n_joints,)`` tensor; empty means ``default``.

        :param values: the config list (may be empty)
        :param default: ``(n_joints,)`` array-like used when ``values`` is empty
        :param what: the field name, for the error message
        :raises ValueError: for a list whose length is not the robot's joint count
        """
        values = default if len(values) == 0 else values
        t = self.tensor(values).reshape(-1)
        if t.shape[0] != self.robot.n_joints:
            raise ValueError(f'cost term "{self.name}": {what} needs {self.robot.n_joints} '
                             f'values (robot "{self.robot.name}"), got {len(values)}')
        return t

    def set_goal(self, position, rotation):
        """Receive a new goal; terms that ignore goals keep this no-op.

        :param position: ``(3,)`` tensor, m, world
        :param rotation: ``(3, 3)`` tensor, world
        """

    def warm_up(self, num_samples, horizon):
        """Prepare for ``(K, H)`` rollouts (compile kernels); most terms keep this no-op.

        :param num_samples: K
        :param horizon: H
        """

    def set_world(self, world):
        """Receive a new obstacle world; terms that ignore the world keep this no-op.

        :param world: :class:`~hmppi_ros.core.world.ObstacleWorld` or None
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
    :raises ValueError: for a name with no registered term, or one listed twice
    """
    terms = []
    for i, name in enumerate(names):
        if name not in COST_TERMS:
            raise ValueError(f'unknown cost term "{name}"; registered: {sorted(COST_TERMS)}')
        if name in names[:i]:
            raise ValueError(f'cost term "{name}" is listed twice')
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


class CostManager:
    """The cost terms of one component: their sum, and each term's share of it.

    :meth:`__call__` is :func:`total_cost` that also keeps the per-term ``(K, H)`` tensors of
    the last call (references only, no copy), so :meth:`term_costs` and :meth:`shares` can
    report afterwards what each term contributed to one sample, at the cost of one small
    gather: no term is evaluated twice.

    :param terms: list of :class:`CostTerm` (:func:`build_costs`)
    :param track: keep the per-term costs of the last call (off: :meth:`term_costs` and
        :meth:`shares` report nothing, and the last call's tensors are freed at once)
    """

    def __init__(self, terms, track=True):
        self.terms = list(terms)
        self.names = [t.name for t in self.terms]
        self.needs_ee = any(t.needs_ee for t in self.terms)
        #: some term may ask for the collision spheres (the level keeps kinematics for them)
        self.uses_spheres = any(type(t).needs_spheres or type(t).needs_sphere_frames
                                for t in self.terms)
        self.track = bool(track)
        self._last = ()

    def set_goal(self, position, rotation):
        """Hand a goal to every term.

        :param position: ``(3,)`` tensor, m, world
        :param rotation: ``(3, 3)`` tensor, world
        """
        for term in self.terms:
            term.set_goal(position, rotation)

    @property
    def needs_spheres(self):
        """True when a term reads ``rollout.spheres`` now (a term's need can change with
        its world: an obstacle term without obstacles needs none)."""
        return any(t.needs_spheres for t in self.terms)

    @property
    def needs_sphere_frames(self):
        """True when a term reads ``rollout.sphere_frames`` now."""
        return any(t.needs_sphere_frames for t in self.terms)

    def warm_up(self, num_samples, horizon):
        """Let every term prepare for ``(K, H)`` rollouts (at construction, not per step).

        :param num_samples: K
        :param horizon: H
        """
        for term in self.terms:
            term.warm_up(num_samples, horizon)

    def set_world(self, world):
        """Hand an obstacle world (or None) to every term (rebuilds constants; not per step).

        :param world: :class:`~hmppi_ros.core.world.ObstacleWorld` or None
        """
        for term in self.terms:
            term.set_world(world)

    def __call__(self, rollout):
        """Return the summed weighted per-step costs ``(K, H)`` and remember each term's.

        :param rollout: :class:`Rollout`
        """
        if not self.track:
            cost = None
            for term in self.terms:
                c = term(rollout)
                cost = c if cost is None else cost + c
            return rollout.q.new_zeros(rollout.shape) if cost is None else cost
        parts = [term(rollout) for term in self.terms]
        self._last = parts
        if not parts:
            return rollout.q.new_zeros(rollout.shape)
        cost = parts[0]
        for c in parts[1:]:
            cost = cost + c
        return cost

    def term_costs(self, index, weights=None):
        """Each term's cost of sample ``index`` in the last call, summed over the steps.

        :param index: sample index ``k``
        :param weights: ``(H,)`` tensor of step weights (the discount ``gamma^h``) or None
        :returns: dict name -> float (empty before the first call)
        """
        if not self._last:
            return {}
        rows = torch.stack([c[index] for c in self._last])        # (terms, H)
        values = rows.sum(-1) if weights is None else rows @ weights
        return dict(zip(self.names, values.tolist()))

    def shares(self, index, weights=None):
        """Each term's share of sample ``index``'s total cost in the last call (sums to 1).

        :param index: sample index ``k``
        :param weights: ``(H,)`` step weights or None
        :returns: dict name -> float in ``[0, 1]`` for non-negative terms; all 0 when the total
            is 0 or not finite
        """
        values = self.term_costs(index, weights)
        total = sum(values.values())
        if not total or total != total or abs(total) == float('inf'):
            return {k: 0.0 for k in values}
        return {k: v / total for k, v in values.items()}
