"""Collision terms (issue 11): the robot's spheres against the world, and against each other.

Both terms place the robot description's collision spheres (arm links, then the mobile base's
spheres on ``base.link``) at every rolled-out state with
:meth:`~hmppi_ros.core.robot.ArmKinematics.points`, the fused FK fast path (one pass over the
chain for all ``K*H`` states, no loop over samples), and penalise clearance below a margin:

- ``obstacle``: robot spheres against the world's primitives
  (:class:`~hmppi_ros.core.world.WorldGeometry`, built from :attr:`~.base.CostContext.world`),
  STORM's primitive collision cost without its voxel grid (exact box and sphere distances;
  research/storm.md §2): ``c = w * sum_s relu(m - d_s)`` with ``d_s`` the clearance of sphere
  ``s`` (distance of its centre to the nearest primitive minus its radius) and ``m`` the
  margin. Linear in the intrusion, so a sample 1 cm inside the margin costs ``w * 0.01``;
  obstacles marked ``contact: allowed`` are left out by default (a table the hand wipes).
  Without a world the term returns zeros at once, so it can stay listed in the shipped
  configs. The same term runs in both levels: the planner plans around obstacles, and the
  controller keeps clear of them while it pulls the arm back after a push (the report's
  "environmental information" passed down).
- ``self_collision``: sphere pairs on links at least two joints apart (and clear by the margin
  at the ready pose, so the description's coarse spheres do not bias the posture there),
  ``c = w * sum_(i,j) relu(m - (||c_i - c_j|| - r_i - r_j))``. STORM learns this with an MLP
  whose weights it does not ship; pairs of spheres are exact for the spheres and cheap.

Config sections: :class:`~hmppi_ros.core.config.ObstacleCostConfig`,
:class:`~hmppi_ros.core.config.SelfCollisionCostConfig`.
"""

from dataclasses import replace

import torch

from ..robot import ArmKinematics
from ..world import WorldGeometry
from .base import CostTerm, joint_major_rows, register_cost


class _SphereTerm(CostTerm):
    """Shared part: the kinematics that places the collision spheres of every state."""

    needs_ee = False

    #: leave out the spheres that never move (the arm base's on a fixed base): their cost is
    #: the same for every sample, which changes no MPPI weight
    moving_only = False

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        robot = self.robot
        opts = {'dtype': ctx.dtype, 'device': ctx.device, 'arm_mount': ctx.arm_mount}
        self.kin = ArmKinematics(robot, **opts)
        if self.moving_only and not robot.mobile:
            depth = link_joint_depths(self.kin)
            moving = tuple(s for s in robot.collision_spheres if depth[s.link] > 0)
            if len(moving) < len(robot.collision_spheres):
                self.kin = ArmKinematics(replace(robot, collision_spheres=moving), **opts)
        self.radii = self.kin.sphere_radii
        self.mobile = robot.mobile
        self.margin = float(cfg.margin)

    def columns(self, rollout):
        """Collision-sphere centres of every state in the columns layout.

        :param rollout: :class:`~hmppi_ros.core.costs.Rollout`
        :returns: ``(x, y, z)``, each ``(S, K*H)``, world, m; sample-major along ``K*H``
        """
        # ArmKinematics.points computes (S, 3, N) and returns the (N, S, 3) view of it, so
        # this permute is free. The planar base transform is done here, on contiguous
        # (S, N) rows, rather than by points(q, base), which interleaves x, y, z again.
        c = self.kin.points(joint_major_rows(rollout.q)).permute(1, 2, 0)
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

    :param cfg: :class:`~hmppi_ros.core.config.ObstacleCostConfig`
    :param ctx: :class:`~.base.CostContext` (its ``world`` may be None: no cost)
    """

    moving_only = True

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        self.include_allowed = bool(cfg.include_allowed)
        self.reach = (self.margin + self.radii)[:, None]      # (S, 1): margin plus radius
        self.set_world(ctx.world)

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


def self_collision_pairs(robot, margin=0.02, min_joints=2, kin=None, samples=4096, seed=0):
    """Sphere pairs the self-collision term checks.

    A pair counts when its links are ``min_joints`` or more moving joints apart, the two
    spheres are clear by ``margin`` at the ready pose (overlaps there are artefacts of the
    spheres, and the robot starts there), and they come within ``margin`` of each other in at
    least one of ``samples`` seeded uniform configurations inside the joint limits: pairs the
    joint limits keep apart (about half of the Panda's) would only cost time.

    :param robot: robot description
    :param margin: m
    :param min_joints: least number of joints between the two links
    :param kin: optional :class:`~hmppi_ros.core.robot.ArmKinematics` (float64 preferred)
    :param samples: configurations drawn to find the pairs that can meet (0 keeps all)
    :param seed: seed of that draw
    :returns: ``(i (P,), j (P,))`` long tensors of sphere indices (``kin.sphere_links`` order)
    """
    kin = kin or ArmKinematics(robot, dtype=torch.float64)
    depth = link_joint_depths(kin)
    r = kin.sphere_radii
    links = kin.sphere_links
    n = len(links)
    i, j = torch.triu_indices(n, n, 1)
    apart = torch.tensor([abs(depth[links[a]] - depth[links[b]]) >= min_joints
                          for a, b in zip(i.tolist(), j.tolist())], dtype=torch.bool)
    i, j = i[apart], j[apart]

    def gaps(q):
        c = kin.points(q)                                         # (N, S, 3), base at origin
        return (c[:, i] - c[:, j]).norm(dim=-1) - r[i] - r[j]     # (N, P)

    keep = gaps(torch.as_tensor(robot.ready_q, dtype=kin.dtype)[None])[0] >= margin
    if samples:
        g = torch.Generator().manual_seed(seed)
        lo = torch.as_tensor(robot.q_min, dtype=kin.dtype)
        hi = torch.as_tensor(robot.q_max, dtype=kin.dtype)
        u = torch.rand(samples, robot.n_joints, generator=g, dtype=kin.dtype)
        q = lo + (hi - lo) * u
        keep &= gaps(q).amin(0) < margin
    return i[keep], j[keep]


@register_cost('self_collision')
class SelfCollisionCost(_SphereTerm):
    """Sphere pairs of links two or more joints apart: ``w * sum relu(m - gap_ij)`` per state.

    :param cfg: :class:`~hmppi_ros.core.config.SelfCollisionCostConfig`
    :param ctx: :class:`~.base.CostContext`
    """

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        i, j = self_collision_pairs(self.robot, self.margin, int(cfg.min_joints),
                                    samples=int(cfg.prune_samples))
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
