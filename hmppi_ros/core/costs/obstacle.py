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

import functools
import logging

import torch

from ..robot import ArmKinematics
from ..world import WorldGeometry
from .base import CostTerm, joint_major_rows, register_cost, Rollout, state_rows

log = logging.getLogger(__name__)


def _intrusion(geometry, x, y, z, reach):
    """Summed intrusion of every state's spheres into the margin: ``(N,)``.

    ``sum_s relu((m + r_s) - d_s)`` (= ``relu(m - (d_s - r_s))``), in place on the fresh
    distance tensor.

    :param geometry: :class:`~hmppi_ros.core.world.WorldGeometry`
    :param x: ``(S, N)`` sphere centres, world, m (``y``, ``z`` alike)
    :param reach: ``(S, 1)`` margin plus radius, m
    """
    return geometry.nearest_xyz(x, y, z).neg_().add_(reach).clamp_(min=0.0).sum(0)


def _frames_intrusion(geometry, parts, frames, mount, base, base_part):
    """:func:`_intrusion` from the link frames, spheres placed inside the kernel: ``(N,)``.

    Compiled, this is one fused loop: the sphere centres (``p + C [x y z]`` per link, the
    mount and the planar base pose on a mobile robot), their distances, the intrusion and the
    sum, without writing the ``(S, 3, N)`` centres or any distance tensor.

    :param geometry: :class:`~hmppi_ros.core.world.WorldGeometry`
    :param parts: ``[(centres (k, 3), reach (k, 1))]``, the checked spheres of each frame
    :param frames: :class:`~hmppi_ros.core.robot.Frames` ``(3, N)`` matching ``parts``
    :param mount: ``(3,)`` arm mount in the base frame (mobile)
    :param base: ``(N, 3)`` base poses or None (fixed base: the arm base is the world)
    :param base_part: ``(centres (k, 3), reach (k, 1))`` of the base's spheres, or None
    """
    total = None
    if base is not None:
        cos, sin = torch.cos(base[:, 2]), torch.sin(base[:, 2])
    for (c, reach), f in zip(parts, frames):
        x = f.p[0] + c[:, 0:1] * f.x[0] + c[:, 1:2] * f.y[0] + c[:, 2:3] * f.z[0]
        y = f.p[1] + c[:, 0:1] * f.x[1] + c[:, 1:2] * f.y[1] + c[:, 2:3] * f.z[1]
        z = f.p[2] + c[:, 0:1] * f.x[2] + c[:, 1:2] * f.y[2] + c[:, 2:3] * f.z[2]
        if base is not None:
            x, y, z = x + mount[0], y + mount[1], z + mount[2]
            x, y = cos * x - sin * y + base[:, 0], sin * x + cos * y + base[:, 1]
        part = geometry.nearest_xyz(x, y, z).neg_().add_(reach).clamp_(min=0.0).sum(0)
        total = part if total is None else total + part
    if base_part is not None:
        c, reach = base_part
        x = cos * c[:, 0:1] - sin * c[:, 1:2] + base[:, 0]
        y = sin * c[:, 0:1] + cos * c[:, 1:2] + base[:, 1]
        z = c[:, 2:3].expand_as(x)
        part = geometry.nearest_xyz(x, y, z).neg_().add_(reach).clamp_(min=0.0).sum(0)
        total = part if total is None else total + part
    return total


@functools.cache
def _compiled(kernel):
    """``kernel`` through ``torch.compile``, made once per process and kernel.

    For :func:`_frames_intrusion` Inductor fuses the sphere placement, the box and sphere
    distances, the intrusion and the sum into one loop over the states (``docs/obstacles.md``
    has the timings); for :func:`_intrusion` (the linearised controller term) the distances,
    the intrusion and the sum. Compiled again per world layout (numbers of boxes and spheres)
    and per problem size.
    """
    return torch.compile(kernel, dynamic=False)


#: seeded configurations and extra clearance of the fixed-base sphere culling, m
CULL_SAMPLES = 4096
CULL_BUFFER = 0.05


def _rows_index(rows, device):
    """A slice (a view, no copy per step) for contiguous rows, else an index tensor."""
    first = rows[0] if rows else 0
    if rows == list(range(first, first + len(rows))):
        return slice(first, first + len(rows))
    return torch.as_tensor(rows, device=device)


class _SphereTerm(CostTerm):
    """Shared part: where the collision spheres of every state are.

    The MPPI level computes the centres once per rollout for every term that sets
    ``needs_spheres``, in the same chain pass as the end-effector frames
    (:meth:`~hmppi_ros.core.robot.ArmKinematics.forward_world_with_frames`), and hands them
    over as :attr:`~.base.Rollout.spheres` (or, for the fused kernel, their link frames as
    :attr:`~.base.Rollout.sphere_frames`); a rollout without them (tests, tools) gets them
    from the term's own kinematics.
    """

    needs_ee = False
    needs_spheres = True

    #: leave out the spheres that never move (the arm base's on a fixed base): their cost is
    #: the same for every sample, which changes no MPPI weight
    moving_only = False

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        robot = self.robot
        self.kin = ArmKinematics(robot, dtype=ctx.dtype, device=ctx.device,
                                 arm_mount=ctx.arm_mount)
        rows = list(range(self.kin.n_spheres))
        if self.moving_only and not robot.mobile:
            depth = link_joint_depths(self.kin)
            rows = [i for i, link in enumerate(self.kin.sphere_links) if depth[link] > 0]
        self._rows = self._moving_rows = _rows_index(rows, ctx.device)
        self._swept = None
        self.radii = self.kin.sphere_radii[self._rows]
        self.mobile = robot.mobile
        self.margin = float(cfg.margin)

    @property
    def sphere_rows(self):
        """Indices (into ``kin.sphere_links``) of the spheres this term checks."""
        rows = self._rows
        if isinstance(rows, slice):
            return list(range(self.kin.n_spheres))[rows]
        return rows.tolist()

    def columns(self, rollout):
        """Collision-sphere centres of every state in the columns layout.

        :param rollout: :class:`~hmppi_ros.core.costs.Rollout`
        :returns: ``(x, y, z)``, each ``(S, K*H)``, world, m; sample-major along ``K*H``
        """
        c = rollout.spheres
        if c is None:
            base = None if rollout.base is None else state_rows(rollout.base)
            # points() returns the (N, S, 3) view of an (S, 3, N) tensor: this permute is free.
            c = self.kin.points(joint_major_rows(rollout.q), base).permute(1, 2, 0)
        c = c[self._rows]
        return c[:, 0], c[:, 1], c[:, 2]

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
        self.compile = bool(getattr(cfg, 'compile', False))
        self.linearize = bool(getattr(cfg, 'linearize', False))
        self._kernel = None
        self._points_kernel = _intrusion
        if self.compile and self.linearize:
            self._points_kernel = _compiled(_intrusion)
        elif self.compile:
            self._kernel = _compiled(_frames_intrusion)
        self.relinearize = float(getattr(cfg, 'relinearize', 0.02))
        self._q_lin = None                                     # numpy (n,) of the model
        if self.linearize:
            self._kin64 = ArmKinematics(self.robot, dtype=torch.float64,
                                        arm_mount=ctx.arm_mount)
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
        # Nothing to avoid, or the term places its own spheres: the level skips them. The
        # compiled kernel takes the link frames instead of dense centres.
        fused = self.compile and not self.linearize
        self.needs_spheres = not (self._empty or self.linearize or fused)
        self.needs_sphere_frames = fused and not self._empty
        self._rows = self._moving_rows
        if not self._empty and not self.mobile:
            self._rows = self._reachable_rows(obstacles)
        self.radii = self.kin.sphere_radii[self._rows]
        self.reach = (self.margin + self.radii)[:, None]      # (S, 1): margin plus radius
        self._rows_np = self.sphere_rows
        if not self._rows_np:
            # Every sphere stays clear whatever the joints do (a world out of reach).
            self._empty, self.needs_spheres, self.needs_sphere_frames = True, False, False
            fused = False
        self._q_lin = None                                     # the model follows the rows
        if fused:
            self._fused_parts()

    def _fused_parts(self):
        """Per link frame, the checked spheres' centres and reach for the fused kernel."""
        kept = set(self.sphere_rows)
        radii = self.kin.sphere_radii
        self._groups, self._parts = [], []
        runs = [op for op in self.kin._full_program if op[0] == 'pts']
        for j, (_, a, b, centres, _) in enumerate(runs):
            idx = [i - a for i in range(a, b) if i in kept]
            if idx:
                self._groups.append(j)
                rows = torch.as_tensor([a + i for i in idx], device=self.ctx.device)
                self._parts.append((centres[idx], (self.margin + radii[rows])[:, None]))
        n_arm = len(self.robot.collision_spheres)
        base_rows = [i for i in sorted(kept) if i >= n_arm]
        self._base_part = None
        if base_rows:
            rows = torch.as_tensor(base_rows, device=self.ctx.device)
            self._base_part = (self.kin._base_centers[rows - n_arm],
                               (self.margin + radii[rows])[:, None])

    def _reachable_rows(self, obstacles):
        """Spheres of a fixed base that can come within the margin of an obstacle.

        A shoulder sphere sweeps a small region whatever the joints do; when that region stays
        clear of every obstacle by ``margin + CULL_BUFFER`` over :data:`CULL_SAMPLES` seeded
        configurations inside the joint limits, the sphere can never cost and is left out of
        the hot loop (the wall world drops 7 of 24). The buffer covers the gaps between
        samples, which are small for the proximal spheres this drops.

        :param obstacles: the primitives the term avoids
        :returns: a slice or an index tensor into the spheres
        """
        if self._swept is None:
            r = self.robot
            g = torch.Generator().manual_seed(0)
            lo = torch.as_tensor(r.q_min, dtype=torch.float64)
            hi = torch.as_tensor(r.q_max, dtype=torch.float64)
            q = lo + (hi - lo) * torch.rand(CULL_SAMPLES, r.n_joints, generator=g,
                                            dtype=torch.float64)
            kin = ArmKinematics(r, dtype=torch.float64, arm_mount=self.ctx.arm_mount)
            self._swept = kin.points(q).permute(1, 2, 0).contiguous()       # (S, 3, M)
        geometry = WorldGeometry(obstacles, torch.float64)
        radii = self.kin.sphere_radii.to(torch.float64)
        clear = geometry.nearest_xyz(*self._swept.unbind(1)).amin(1) - radii      # (S,)
        keep = clear <= self.margin + CULL_BUFFER
        moving = torch.zeros(len(radii), dtype=torch.bool)
        moving[self._moving_rows] = True
        return _rows_index((keep & moving).nonzero().flatten().tolist(), self.ctx.device)

    def _linear_columns(self, rollout):
        """Sphere centres from the first-order model ``c0 + J (q - q_lin)`` (world columns).

        ``q_lin`` is the first state of sample 0 when the model is made, and the model is
        made again once that state is more than ``relinearize`` rad from it on any joint. On
        a mobile robot only the arm spheres are linearised; the arm mount, the base spheres
        and the planar base pose of every state are applied exactly.

        :param rollout: :class:`~hmppi_ros.core.costs.Rollout`
        :returns: ``(x, y, z)``, each ``(S, K*H)``
        """
        q = joint_major_rows(rollout.q)                        # (N, n), q.T contiguous
        now = q[0].tolist()
        if self._q_lin is None or max(abs(a - b) for a, b in zip(now, self._q_lin)) > (
                self.relinearize):
            c0, jac = self._kin64.sphere_jacobian(now)         # (S_arm, 3), (S_arm, 3, n)
            if not self.mobile:
                # only the checked spheres: no gather per step
                c0, jac = c0[self._rows_np], jac[self._rows_np]
            s = c0.shape[0]
            self._c0 = self.tensor(c0).reshape(s * 3, 1)
            self._jac = self.tensor(jac).reshape(s * 3, -1)
            self._q_lin_t = self.tensor(now)[:, None]
            self._q_lin = now
        n = q.shape[0]
        dq = q.T - self._q_lin_t                               # (n, N)
        c = torch.addmm(self._c0, self._jac, dq).view(-1, 3, n)            # (S_arm, 3, N)
        if self.mobile:
            base = state_rows(rollout.base)
            c = self.kin._sphere_points(c, base)[self._rows]   # mount, base spheres, pose
        return c[:, 0], c[:, 1], c[:, 2]

    def columns(self, rollout):
        """Collision-sphere centres of every state (linearised when configured).

        :param rollout: :class:`~hmppi_ros.core.costs.Rollout`
        :returns: ``(x, y, z)``, each ``(S, K*H)``, world, m
        """
        if self.linearize:
            return self._linear_columns(rollout)
        return super().columns(rollout)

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
        if self.needs_sphere_frames:
            total = self._fused(rollout.sphere_frames if rollout.sphere_frames is not None
                                else self._own_frames(rollout))
        else:
            total = self._points_kernel(self.geometry, *self.columns(rollout), self.reach)
        return (self.weight * total).view(rollout.shape)                  # from (K*H,)

    def _own_frames(self, rollout):
        base = None if rollout.base is None else state_rows(rollout.base)
        return self.kin.forward_world_with_frames(joint_major_rows(rollout.q), base)[1]

    def _fused(self, spheres):
        links = spheres.links
        frames = [links[j][3] for j in self._groups]
        return self._kernel(self.geometry, self._parts, frames, self.kin.arm_mount,
                            spheres.base, self._base_part)

    def warm_up(self, num_samples, horizon):
        """Compile the fused kernel now, on inputs of the level's size (``compile`` only).

        Called by the MPPI level at construction, so the first plan does not wait for
        Inductor (seconds on a cold cache). When compiling fails (no C++ compiler, an
        unsupported platform), the term falls back to the eager kernel and says so.

        :param num_samples: K
        :param horizon: H
        """
        if self._empty or not self.compile:
            return
        n = int(num_samples) * int(horizon)
        q = self.tensor(self.robot.ready_q)[None].expand(n, -1).contiguous()
        base = self.tensor([0.0, 0.0, 0.0])[None].expand(n, -1) if self.mobile else None
        try:
            with torch.inference_mode():
                if self.linearize:
                    k = int(num_samples)
                    qs = q.reshape(k, int(horizon), -1)
                    self(Rollout(qs, qs, qs, self.ctx.dt,
                                 None if base is None else base.reshape(k, int(horizon), 3)))
                    self._q_lin = None
                else:
                    self._fused(self.kin.forward_world_with_frames(q, base)[1])
        except Exception as exc:  # noqa: BLE001 - any compiler failure: run eager instead
            log.warning('obstacle term: torch.compile failed (%s: %s); using the eager '
                        'kernel', type(exc).__name__, exc)
            self.compile = False
            self._kernel = None
            self._points_kernel = _intrusion
            self.needs_sphere_frames = False
            self.needs_spheres = not self.linearize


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
