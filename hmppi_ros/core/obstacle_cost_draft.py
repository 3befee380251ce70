"""Draft obstacle and self-collision cost terms, written against today's cost interface.

Both terms place the robot description's collision spheres (arm links, then the mobile base's
spheres on ``base.link``) at every rolled-out state with
:meth:`~hmppi_ros.core.robot.ArmKinematics.points`, the fused FK fast path (one pass over the
chain for all ``K*H`` states, no loop over samples), and penalise clearance below a margin:

- ``obstacle``: robot spheres against the world's primitives
  (:class:`~hmppi_ros.core.world.WorldGeometry`), STORM's primitive collision cost without its
  voxel grid (exact box and sphere distances instead; research/storm.md §2):
  ``c = w * sum_s relu(m - d_s)`` with ``d_s`` the clearance of sphere ``s`` (distance of its
  centre to the nearest primitive minus its radius) and ``m`` the margin. Linear in the
  intrusion, so a sample 1 cm inside the margin costs ``w * 0.01``; obstacles marked
  ``contact: allowed`` are left out by default (a table the hand wipes).
- ``self_collision``: sphere pairs on links at least two joints apart (and clear by the margin
  at the ready pose, so the description's coarse spheres do not bias the posture there),
  ``c = w * sum_(i,j) relu(m - (||c_i - c_j|| - r_i - r_j))``. STORM learns this with an MLP
  whose weights it does not ship; pairs of spheres are exact for the spheres and cheap.

Integration (to move into ``core/costs/``): the terms read ``ctx.robot`` (a
:class:`~hmppi_ros.core.description.RobotDescription`) and ``ctx.world`` (an
:class:`~hmppi_ros.core.world.ObstacleWorld` or None), two fields the real
:class:`~hmppi_ros.core.costs.CostContext` should gain; :func:`draft_context` attaches them
meanwhile. :class:`ObstacleCostConfig` and :class:`SelfCollisionCostConfig` are the config
sections to add to the planner and controller configs. A rollout that already carries sphere
centres (``rollout.spheres``, ``(K*H, S, 3)``, computed once for both terms) is used as is.

:class:`ReferenceSpheres` computes the same centres through pytorch-kinematics
(``forward_kinematics(..., end_only=False)``): slow, an independent check for tests.
"""

from dataclasses import dataclass

import torch

from .costs import CostContext, CostTerm, register_cost
from .description import load_robot
from .robot import ArmKinematics
from .world import WorldGeometry


@dataclass
class ObstacleCostConfig:
    """Config section of the ``obstacle`` term (draft; ROS parameter metadata to add)."""

    enabled: bool = True
    weight: float = 1000.0          # 1/m, per sphere and unit of intrusion into the margin
    margin: float = 0.05            # m, clearance below which a sphere costs
    include_allowed: bool = False   # also avoid ``contact: allowed`` obstacles


@dataclass
class SelfCollisionCostConfig:
    """Config section of the ``self_collision`` term (draft)."""

    enabled: bool = True
    weight: float = 1000.0          # 1/m, per pair and unit of intrusion into the margin
    margin: float = 0.02            # m
    min_joints: int = 2             # pairs whose links are at least this many joints apart


def draft_context(robot, world=None, dtype=torch.float32, device='cpu', dt=None, horizon=20):
    """A :class:`CostContext` with the two fields the draft terms need attached.

    :param robot: robot description or name
    :param world: :class:`~hmppi_ros.core.world.ObstacleWorld` or None
    :param dtype: torch dtype
    :param device: torch device
    :param dt: ``(H,)`` time grid, s (default ``horizon`` steps of 0.02 s)
    :param horizon: used when ``dt`` is None
    """
    robot = load_robot(robot) if isinstance(robot, str) else robot
    if dt is None:
        dt = torch.full((horizon,), 0.02, dtype=dtype, device=device)
    ctx = CostContext(mobile=robot.mobile, dtype=dtype, device=torch.device(device), dt=dt,
                      arm_mount=tuple(robot.arm_mount))
    ctx.robot = robot
    ctx.world = world
    return ctx


def _rows(x):
    """``(K, H, A)`` -> ``(K*H, A)`` whose transpose is contiguous (what the fused FK reads).

    Free for a view of a joint-major buffer (the planner's layout), one copy otherwise.
    """
    a = x.permute(2, 0, 1)
    if not a.is_contiguous():
        a = a.contiguous()
    return a.reshape(a.shape[0], -1).T


class _SphereTerm(CostTerm):
    """Shared part: the kinematics that places the collision spheres of every state."""

    needs_ee = False

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        robot = getattr(ctx, 'robot', None)
        if robot is None:
            raise ValueError(f'cost term "{self.name}" needs the robot description in the cost '
                             'context (ctx.robot)')
        self.robot = robot
        self.kin = ArmKinematics(robot, dtype=ctx.dtype, device=ctx.device)
        self.radii = self.kin.sphere_radii
        self.mobile = robot.mobile
        self.margin = float(cfg.margin)

    def columns(self, rollout):
        """Collision-sphere centres of every state in the columns layout.

        :param rollout: :class:`~hmppi_ros.core.costs.Rollout`; a ``spheres`` attribute
            (``(K*H, S, 3)`` world centres, computed once for several terms) is used as is
        :returns: ``(x, y, z)``, each ``(S, K*H)``, world, m; sample-major along ``K*H``
        """
        spheres = getattr(rollout, 'spheres', None)
        if spheres is not None:
            c = spheres.permute(1, 2, 0)
            return c[:, 0], c[:, 1], c[:, 2]
        # ArmKinematics.points computes (S, 3, N) and returns the (N, S, 3) view of it, so
        # this permute is free. With the base at the origin: the planar base transform is
        # done here because points(q, base) returns (S, N, 3) at 92ab1e5 (reported).
        c = self.kin.points(_rows(rollout.q)).permute(1, 2, 0)
        x, y, z = c[:, 0], c[:, 1], c[:, 2]
        if not self.mobile:
            return x, y, z
        base = rollout.base
        yaw = base[..., 2].reshape(-1)
        cos, sin = torch.cos(yaw), torch.sin(yaw)
        xw = (cos * x).addcmul_(sin, y, value=-1.0).add_(base[..., 0].reshape(-1))
        yw = (sin * x).addcmul_(cos, y).add_(base[..., 1].reshape(-1))
        return xw, yw, z

    def centers(self, rollout):
        """Collision-sphere centres of every state (tests and tools; the terms use columns).

        :param rollout: :class:`~hmppi_ros.core.costs.Rollout`
        :returns: ``(K*H, S, 3)`` world positions, m (sample-major)
        """
        return torch.stack(self.columns(rollout), -1).permute(1, 0, 2)


@register_cost('obstacle')
class ObstacleCost(_SphereTerm):
    """Robot spheres against the world's primitives: ``w * sum_s relu(m - d_s)`` per state.

    :param cfg: :class:`ObstacleCostConfig`
    :param ctx: cost context with ``robot`` and ``world`` (see :func:`draft_context`)
    """

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        self.include_allowed = bool(cfg.include_allowed)
        self.reach = (self.margin + self.radii)[:, None]      # (S, 1): margin plus radius
        self.set_world(getattr(ctx, 'world', None))

    def set_world(self, world):
        """Use a new world (rebuilds the geometry constants; not for the hot loop).

        :param world: :class:`~hmppi_ros.core.world.ObstacleWorld` or None (no obstacles)
        """
        self.world = world
        obstacles = () if world is None else (
            world.obstacles if self.include_allowed else world.forbidden())
        self.geometry = WorldGeometry(obstacles, self.ctx.dtype, self.ctx.device)
        self._empty = len(self.geometry) == 0

    def clearances(self, rollout):
        """Clearance of every sphere at every state.

        :param rollout: :class:`~hmppi_ros.core.costs.Rollout`
        :returns: ``(K, H, S)``, m (``+inf`` without obstacles)
        """
        k, h = rollout.shape
        d = self.geometry.nearest_xyz(*self.columns(rollout)) - self.radii[:, None]
        return d.T.reshape(k, h, -1)

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~hmppi_ros.core.costs.Rollout`
        """
        if self._empty:
            return rollout.q.new_zeros(rollout.shape)
        d = self.geometry.nearest_xyz(*self.columns(rollout))               # (S, K*H)
        # relu(m - (d - r)) = relu((m + r) - d), in place on the fresh distance tensor
        intrusion = d.neg_().add_(self.reach).clamp_(min=0.0)
        return (self.weight * intrusion.sum(0)).view(rollout.shape)


def link_joint_depths(kin):
    """Number of moving joints from the arm base to every chain link.

    :param kin: :class:`~hmppi_ros.core.robot.ArmKinematics`
    :returns: ``{link name: depth}``; links joined by fixed joints share a depth, and the
        mobile base's link (rigidly mounted under the arm base) gets depth 0
    """
    depth = 0
    out = {}
    moving = set(kin.robot.joints)
    for frame in kin.chain._serial_frames:
        if frame.joint.name in moving:
            depth += 1
        out[frame.link.name] = depth
    if kin.robot.base is not None:
        out[kin.robot.base.link] = 0
    return out


def self_collision_pairs(robot, margin=0.02, min_joints=2, kin=None):
    """Sphere pairs the self-collision term checks.

    A pair counts when its links are ``min_joints`` or more moving joints apart and the two
    spheres are clear by ``margin`` at the ready pose (overlaps there are artefacts of the
    coarse spheres, and the robot starts there).

    :param robot: robot description
    :param margin: m
    :param min_joints: least number of joints between the two links
    :param kin: optional :class:`~hmppi_ros.core.robot.ArmKinematics` (float64 preferred)
    :returns: ``(i (P,), j (P,))`` long tensors of sphere indices (``kin.sphere_links`` order)
    """
    kin = kin or ArmKinematics(robot, dtype=torch.float64)
    depth = link_joint_depths(kin)
    ready = torch.as_tensor(robot.ready_q, dtype=kin.dtype)[None]
    c = kin.points(ready)[0]                                     # (S, 3), base at the origin
    r = kin.sphere_radii
    gap = torch.cdist(c, c) - r[:, None] - r[None, :]
    n = c.shape[0]
    ii, jj = [], []
    for i in range(n):
        for j in range(i + 1, n):
            apart = abs(depth[kin.sphere_links[i]] - depth[kin.sphere_links[j]])
            if apart >= min_joints and float(gap[i, j]) >= margin:
                ii.append(i)
                jj.append(j)
    return torch.tensor(ii, dtype=torch.long), torch.tensor(jj, dtype=torch.long)


@register_cost('self_collision')
class SelfCollisionCost(_SphereTerm):
    """Sphere pairs of links two or more joints apart: ``w * sum relu(m - gap_ij)`` per state.

    :param cfg: :class:`SelfCollisionCostConfig`
    :param ctx: cost context with ``robot`` (see :func:`draft_context`)
    """

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        i, j = self_collision_pairs(self.robot, self.margin, int(cfg.min_joints))
        self.pair_i = i.to(ctx.device)
        self.pair_j = j.to(ctx.device)
        self.pair_r = self.radii[self.pair_i] + self.radii[self.pair_j]    # (P,)
        self.reach = (self.margin + self.pair_r)[:, None]                  # (P, 1)

    def gaps(self, rollout):
        """Surface gap of every checked pair at every state.

        :param rollout: :class:`~hmppi_ros.core.costs.Rollout`
        :returns: ``(K, H, P)``, m (negative: the spheres overlap)
        """
        k, h = rollout.shape
        return (self._distances(rollout) - self.pair_r[:, None]).T.reshape(k, h, -1)

    def _distances(self, rollout):
        """Centre distances of the checked pairs, ``(P, K*H)``."""
        out = None
        for v in self.columns(rollout):
            d = v[self.pair_i] - v[self.pair_j]
            out = d.mul_(d) if out is None else out.addcmul_(d, d)
        return out.sqrt_()

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~hmppi_ros.core.costs.Rollout`
        """
        intrusion = self._distances(rollout).neg_().add_(self.reach).clamp_(min=0.0)
        return (self.weight * intrusion.sum(0)).view(rollout.shape)


class ReferenceSpheres:
    """Collision-sphere centres through pytorch-kinematics, every link frame (slow; tests).

    :param robot: robot description or name
    :param dtype: torch dtype
    """

    def __init__(self, robot, dtype=torch.float64):
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        self.kin = ArmKinematics(self.robot, dtype=dtype)
        r = self.robot
        spheres = list(r.collision_spheres)
        base = list(r.base.collision_spheres) if r.base is not None else []
        self.links = [s.link for s in spheres]
        self.centers = torch.tensor([s.center for s in spheres], dtype=dtype)
        self.base_centers = torch.tensor([s.center for s in base], dtype=dtype).reshape(-1, 3)
        self.radii = torch.tensor([s.radius for s in spheres + base], dtype=dtype)
        self.mount = torch.tensor(r.arm_mount, dtype=dtype)

    def points(self, q, base=None):
        """World positions of the sphere centres (arm spheres, then base spheres).

        :param q: ``(N, n_joints)`` joint positions, rad
        :param base: ``(N, 3)`` base poses ``x, y, yaw`` or None
        :returns: ``(N, S, 3)``
        """
        frames = self.kin.chain.forward_kinematics(self.kin._chain_input(q), end_only=False)
        arm = []
        for link, c in zip(self.links, self.centers):
            m = frames[link].get_matrix().to(q.dtype)                    # (N, 4, 4)
            arm.append(m[:, :3, :3] @ c + m[:, :3, 3])
        n = q.shape[0]
        local = torch.stack(arm, 1) if arm else q.new_zeros(n, 0, 3)
        if self.robot.base is None:
            return local
        local = torch.cat([local + self.mount, self.base_centers.expand(n, -1, -1)], 1)
        if base is None:
            return local
        c, s = torch.cos(base[:, 2:3]), torch.sin(base[:, 2:3])
        x = c * local[..., 0] - s * local[..., 1] + base[:, 0:1]
        y = s * local[..., 0] + c * local[..., 1] + base[:, 1:2]
        return torch.stack([x, y, local[..., 2]], -1)
