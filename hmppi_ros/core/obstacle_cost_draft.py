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

Integration (to move into ``core/costs/``): the terms read ``ctx.robot`` and ``ctx.world``
(an :class:`~hmppi_ros.core.world.ObstacleWorld` or None), a field the real
:class:`~hmppi_ros.core.costs.CostContext` should gain; :func:`draft_context` attaches it
meanwhile. :class:`ObstacleCostConfig` and :class:`SelfCollisionCostConfig` are the config
sections to add to the planner and controller configs.

:class:`ReferenceSpheres` computes the same centres through pytorch-kinematics
(``forward_kinematics(..., end_only=False)``): slow, an independent check for tests.
"""

from dataclasses import dataclass, replace

import torch

from .costs import CostContext, CostTerm, register_cost
from .costs.base import joint_major_rows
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
    prune_samples: int = 4096       # configurations that find the pairs able to meet (0: all)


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
    ctx = CostContext(robot=robot, dtype=dtype, device=torch.device(device), dt=dt)
    ctx.world = world
    return ctx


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

    :param cfg: :class:`ObstacleCostConfig`
    :param ctx: cost context with ``robot`` and ``world`` (see :func:`draft_context`)
    """

    moving_only = True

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

    :param cfg: :class:`SelfCollisionCostConfig`
    :param ctx: cost context with ``robot`` (see :func:`draft_context`)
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


def bench(world_file='wall', robot=None, repeats=5, calls=10, seed=0):
    """Time the terms at the planner's and the controller's sizes, A/B alternated.

    Rounds alternate the plain planner step, the step with ``obstacle`` and with ``obstacle``
    plus ``self_collision`` (then the same for the controller), so a machine whose load drifts
    biases no variant; each figure is the median over rounds of a mean over ``calls`` calls,
    with one torch thread as in the nodes. The terms are also timed alone on a ``1000 x 20``
    rollout, with their parts (sphere FK, distances).

    :param world_file: shipped world name or world-file path
    :param robot: robot description name (default: the world's ``robot``, else ``fixed``)
    :param repeats: alternating rounds
    :param calls: calls per round and variant
    :param seed: random seed of the rollouts
    :returns: ``{name: ms}``
    """
    # Deliberately lazy: only the benchmark needs the planner and the controller.
    import statistics
    import time

    import numpy as np

    from .config import config_path, load_config
    from .costs import Rollout
    from .energy import EnergyController
    from .storm import StormPlanner
    from .types import RobotState
    from .world import load_world, resolve_world

    torch.set_num_threads(1)
    world = load_world(resolve_world(world_file))
    desc = load_robot(robot or world.robot or 'fixed')

    def timed(f):
        f()
        t = time.perf_counter()
        for _ in range(calls):
            f()
        return (time.perf_counter() - t) / calls * 1e3

    # The terms alone, 1000 x 20.
    ctx = draft_context(desc, world, horizon=20)
    obstacle = ObstacleCost(ObstacleCostConfig(), ctx)
    self_col = SelfCollisionCost(SelfCollisionCostConfig(), ctx)
    g = torch.Generator().manual_seed(seed)
    n = desc.n_joints
    q = (torch.as_tensor(desc.ready_q, dtype=torch.float32)[:, None, None]
         + 0.3 * torch.randn(n, 1000, 20, generator=g)).permute(1, 2, 0)   # joint-major view
    base = (0.2 * torch.randn(1000, 20, 3, generator=g)) if desc.mobile else None
    rollout = Rollout(q, q, q, ctx.dt, base, base, None)
    parts = {
        'sphere_fk_1000x20': lambda: obstacle.kin.points(joint_major_rows(q)),
        'ee_fk_1000x20': lambda: obstacle.kin.forward_world(joint_major_rows(q)),
        'obstacle_distances_1000x20': lambda: obstacle.geometry.nearest_xyz(*xyz),
        'obstacle_term_1000x20': lambda: obstacle(rollout),
        'self_collision_term_1000x20': lambda: self_col(rollout),
    }
    xyz = obstacle.columns(rollout)

    # Whole steps: the node configs' planner and controller, with and without the terms.
    cfg_file = config_path(desc.name)
    variants = {}
    state = RobotState(q=np.asarray(desc.ready_q, float), qd=np.zeros(n),
                       base=np.zeros(3) if desc.mobile else None,
                       base_vel=np.zeros(3) if desc.mobile else None)
    goal = (world.goals[0]['position'], world.goals[0]['orientation']) if world.goals else (
        [0.5, 0.2, 0.4], [1.0, 0.0, 0.0, 0.0])
    for label, extra in (('', ()), ('+obstacle', ('obstacle',)),
                         ('+obstacle+self', ('obstacle', 'self_collision'))):
        planner = StormPlanner(load_config(cfg_file, 'hmppi_planner'))
        controller = EnergyController(load_config(cfg_file, 'hmppi_controller'))
        for m in (planner, controller):
            c = draft_context(desc, world, m.dtype, m.device, dt=m.integrator.dt)
            for name in extra:
                m.terms.append(ObstacleCost(ObstacleCostConfig(), c) if name == 'obstacle'
                               else SelfCollisionCost(SelfCollisionCostConfig(), c))
        planner.set_goal(*goal)
        controller.set_goal(*goal)
        planner.set_state(state)
        plan = planner.optimize()
        controller.set_reference(plan.reference)
        times = [0.0]

        def planner_step(p=planner):
            times[0] += 0.1
            p.set_state(RobotState(q=state.q, qd=state.qd, base=state.base,
                                   base_vel=state.base_vel, time=times[0]))
            p.optimize()

        def controller_step(c=controller):
            times[0] += 0.005
            c.step(RobotState(q=state.q, qd=state.qd, base=state.base,
                              base_vel=state.base_vel, time=times[0]))

        variants[f'planner_step{label}'] = planner_step
        variants[f'controller_step{label}'] = controller_step
    samples = {k: [] for k in list(parts) + list(variants)}
    for _ in range(repeats):
        for k, f in list(variants.items()) + list(parts.items()):
            samples[k].append(timed(f))
    return {k: statistics.median(v) for k, v in samples.items()}


if __name__ == '__main__':
    import json
    import sys
    print(json.dumps(bench(*sys.argv[1:2]), indent=1))
