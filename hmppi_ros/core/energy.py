"""Energy-MPPI: the low-level tracking controller of the hierarchy (report section III.C).

The reference trajectory from the planner becomes a polyline ``{x_i}, i = 0..T`` in joint space
(plus ``x, y, yaw`` of the base when mobile). Its potential field is the MPPI cost (eq. 28-31):

- ``c_p``: distance of a sample state ``x_s`` to the nearest segment, with the standard
  point-to-segment projection ``t = clip(<x_s - x_i, d_i> / ||d_i||, 0, ||d_i||)`` (DESIGN §5;
  the report's text is garbled there). Ours: ``c_p = sqrt(d^2 + eps^2) - eps`` with
  ``eps = path_smoothing``, quadratic within ``eps`` of the path. The plain cone (``eps = 0``)
  costs every sample that leaves the path first order in all directions but one, so a robot
  standing on the path start never finds a cheaper sample than its mean and does not move
  (measured on the mobile base); it also chatters across the path.
- ``c_q``: the progress value ``phi`` interpolated on that segment (eq. 30-31). ``phi_i`` is the
  arc length still to go from knot ``i`` to the last knot: it *decreases* along the path, is 0
  at the end, and its slope along the path is 1 whatever the knot spacing (the planner's knots
  sit on a non-uniform time grid).
- ``c_v = ||xd - xd_ref||^2`` with ``xd_ref`` interpolated on the same segment (optional): it
  damps the approach (with a 2-step horizon MPPI cannot see that it must brake) and carries the
  planner's timing.

``c = weight * (path_weight * c_p + progress_weight * c_q + velocity_weight * c_v)``. The cost
does not depend on time: after a push the nearest point of the path, not a point that ran on in
time, pulls the arm back.

The controller samples ``K`` joint-acceleration sequences (and base twists when mobile) of ``H``
steps around a warm-started mean, rolls them out with semi-implicit Euler from the measured
state and takes the softmax-weighted mean (temperature ``lambda``). The desired state of eq. 1's
PD part is integrated from the previous desired state and blended towards the measurement
(see :class:`EnergyController`).
"""

import math
import time

import numpy as np
import torch

from .config import QD_MAX
from .costs import COST_TERMS, CostContext, CostTerm, build_costs, register_cost, Rollout
from .types import ControlCommand, Reference

_EPS_LENGTH = 1e-9


def _dtype(name):
    return torch.float64 if name == 'float64' else torch.float32


def _device(name):
    if name == 'auto':
        return torch.device('cuda' if torch.cuda.is_available() else 'cpu')
    return torch.device(name)


def wrap_angle(a):
    """Wrap angles to ``[-pi, pi)``.

    :param a: float or numpy array, rad
    """
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


@register_cost('energy')
class EnergyCost(CostTerm):
    """Potential-field cost around a reference polyline, eq. 28-31 (DESIGN §5).

    ``c = weight * (path_weight * c_p + progress_weight * c_q + velocity_weight * c_v)`` per
    rollout step. Segment data (unit directions, lengths, ``phi``) are precomputed in
    :meth:`set_reference`; a call costs one ``addmm`` over all ``(K*H, S)`` sample/segment
    pairs to find the nearest segment and its clamped projection, then the residual on that
    segment only (no Python loop over samples or segments).

    :param cfg: :class:`~hmppi_ros.core.config.EnergyCostConfig`
    :param ctx: :class:`~hmppi_ros.core.costs.CostContext`
    """

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        self.dim = 10 if ctx.mobile else 7
        self.w_path = self.weight * float(cfg.path_weight)
        self.w_progress = self.weight * float(cfg.progress_weight)
        self.w_velocity = self.weight * float(cfg.velocity_weight)
        self.eps = float(cfg.path_smoothing)
        self.knots = None

    # ----------------------------------------------------------------------------------------
    def set_reference(self, knots, velocities=None):
        """Precompute the segment tables of a new reference polyline.

        A single knot becomes one zero-length segment (hold); zero-length segments elsewhere
        count as points (projection 0, progress of their first knot).

        :param knots: ``(N, D)`` array-like, ``x_i`` of eq. 28 (joints, then base x, y, yaw)
        :param velocities: ``(N, D)`` reference velocities for the matching term, or None
        :raises ValueError: wrong shape or non-finite values
        """
        x = np.asarray(knots, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.dim or len(x) == 0:
            raise ValueError(f'reference knots must be (N, {self.dim}), got {x.shape}')
        v = np.zeros_like(x) if velocities is None else np.asarray(velocities, np.float64)
        if v.shape != x.shape:
            raise ValueError(f'reference velocities must be {x.shape}, got {v.shape}')
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
            raise ValueError('reference contains non-finite values')
        if len(x) == 1:
            x = np.concatenate([x, x])
            v = np.concatenate([v, v])
        d = x[1:] - x[:-1]                                   # d_i, eq. 28
        length = np.sqrt((d * d).sum(-1))                    # ||x_{i+1} - x_i||, eq. 29
        ok = length > _EPS_LENGTH
        inv = np.where(ok, 1.0 / np.where(ok, length, 1.0), 0.0)
        u = d * inv[:, None]
        length = np.where(ok, length, 0.0)
        arc = np.concatenate([[0.0], np.cumsum(length)])
        phi = arc[-1] - arc                                  # phi_i, decreasing along the path
        centre = x[0]                                        # float32: keep coordinates small
        e = x[:-1] - centre
        dim = self.dim
        # One table row per segment, gathered once per sample after the nearest-segment search:
        # [x_i - centre | u_i | 1/||d_i|| | w_q phi_i - w_p eps | w_q (phi_{i+1} - phi_i) | v_i |
        #  v_{i+1} - v_i]. The constant -w_p eps of the smoothed c_p rides along with phi.
        table = np.concatenate([
            e, u, inv[:, None],
            self.w_progress * phi[:-1, None] - self.w_path * self.eps,
            self.w_progress * (phi[1:] - phi[:-1])[:, None], v[:-1], v[1:] - v[:-1]], axis=1)
        self.knots = x
        self.phi = phi
        self.n_segments = len(length)
        self._centre = self.tensor(centre)
        # delta @ proj + bias = [||e_i||^2 - 2 <delta, e_i> | <delta - e_i, u_i>], one addmm.
        self._proj = self.tensor(np.concatenate([-2.0 * e, u], axis=0).T.copy())  # (D, 2S)
        self._bias = self.tensor(np.concatenate([(e * e).sum(-1), -(e * u).sum(-1)])[None])
        self._zero = self.tensor([0.0])
        self._len = self.tensor(length)
        self._phi = self.tensor(phi)
        self._table = self.tensor(table)
        o = 2 * dim
        self._cols = dict(e=slice(0, dim), u=slice(dim, o), inv=o, phi=o + 1, dphi=o + 2,
                          v=slice(o + 3, o + 3 + dim), dv=slice(o + 3 + dim, o + 3 + 2 * dim))

    # ----------------------------------------------------------------------------------------
    def _project(self, x):
        """Nearest segment, clamped projection and residual for each row (eq. 28-30).

        Squared distances to all ``S`` segments come from one ``addmm`` on the centred state;
        ``||x_s - x_0||^2`` is the same for every segment and left out of the comparison. The
        clamped projection ``t`` of the winning segment is reused; only the residual is
        recomputed on that segment, so ``c_p`` keeps full precision near the path.

        :param x: ``(M, D)`` states
        :returns: ``(segment (M,), gathered table rows (M, F), t (M, 1), residual (M, D))``
        """
        cols = self._cols
        s = self.n_segments
        delta = x - self._centre
        p = torch.addmm(self._bias, delta, self._proj)        # (M, 2S)
        a = p[:, s:]                                          # <x_s - x_i, u_i>
        t = torch.clamp(a, self._zero, self._len)             # eq. 29, all segments
        if s == 1:
            seg = torch.zeros(x.shape[0], dtype=torch.long, device=x.device)
            t_sel = t
        else:
            score = torch.addcmul(p[:, :s], t, torch.add(t, a, alpha=-2.0))
            seg = score.min(-1)[1]     # 2x faster than argmin on a short last dim
            t_sel = t.gather(1, seg[:, None])
        g = self._table.index_select(0, seg)
        r = torch.addcmul(delta - g[:, cols['e']], t_sel, g[:, cols['u']], value=-1.0)
        return seg, g, t_sel, r

    def terms(self, x, xd=None):
        """Evaluate the unweighted parts of the energy for a batch of states (diagnostics).

        :param x: ``(M, D)`` tensor, sample states ``x_s``
        :param xd: ``(M, D)`` tensor of velocities, or None to skip ``c_v``
        :returns: dict with ``c_p`` (distance), ``c_q`` (interpolated ``phi``), ``c_v``,
            ``segment`` (``i_min``), ``tau`` (``tau_p`` of eq. 30), ``nearest`` (the closest
            point on the polyline), each over ``M``
        """
        if self.knots is None:
            raise RuntimeError('EnergyCost: set_reference() first')
        cols = self._cols
        seg, g, t, r = self._project(x)
        tau = (t * g[:, cols['inv'], None])[:, 0]                                   # eq. 30
        out = {
            'c_p': (r * r).sum(-1).sqrt(),
            'c_q': self._phi[seg] + tau * (self._phi[seg + 1] - self._phi[seg]),     # eq. 31
            'segment': seg, 'tau': tau, 'nearest': x - r,
        }
        if xd is not None:
            dv = xd - torch.addcmul(g[:, cols['v']], tau[:, None], g[:, cols['dv']])
            out['c_v'] = (dv * dv).sum(-1)
        return out

    def cost_flat(self, x, xd):
        """Weighted energy of flat batches, the hot path.

        :param x: ``(M, D)`` states
        :param xd: ``(M, D)`` velocities (ignored when ``velocity_weight`` is 0)
        :returns: ``(M,)`` costs
        """
        if self.knots is None:
            raise RuntimeError('EnergyCost: set_reference() first')
        cols = self._cols
        _, g, t, r = self._project(x)
        tau = t[:, 0] * g[:, cols['inv']]                                            # eq. 30
        d2 = (r * r).sum(-1)
        # w_p c_p with c_p = sqrt(d^2 + eps^2) - eps (eps = 0: the plain distance); the -w_p eps
        # is folded into the table's phi column, so eq. 31 and the constant come in one addcmul.
        c_p = d2.add_(self.eps * self.eps).sqrt_() if self.eps > 0 else d2.sqrt_()
        cost = torch.addcmul(g[:, cols['phi']], tau, g[:, cols['dphi']]).add_(c_p,
                                                                             alpha=self.w_path)
        if self.w_velocity > 0:
            dv = xd - torch.addcmul(g[:, cols['v']], tau[:, None], g[:, cols['dv']])
            cost = cost.add_((dv * dv).sum(-1), alpha=self.w_velocity)
        return cost

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~hmppi_ros.core.costs.Rollout`; on a mobile robot the base
            yaw must be unwrapped consistently with the reference
        """
        k, h = rollout.shape
        if self.dim == 10:
            x = torch.cat([rollout.q, rollout.base], -1)
            xd = torch.cat([rollout.qd, rollout.base_vel], -1)
        else:
            x, xd = rollout.q, rollout.qd
        return self.cost_flat(x.reshape(k * h, self.dim), xd.reshape(k * h, self.dim)).view(k, h)


@register_cost('task_pose')
class TaskPoseCost(CostTerm):
    """The planner's pose cost (eq. 20/21) at a small weight in the controller (DESIGN §5).

    It delegates to the term registered as ``pose`` (written with the planner); building it
    fails with a clear message while none is registered.

    :param cfg: :class:`~hmppi_ros.core.config.TaskPoseCostConfig`
    :param ctx: :class:`~hmppi_ros.core.costs.CostContext`
    """

    needs_ee = True

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        if 'pose' not in COST_TERMS:
            raise ValueError('task_pose needs the planner cost term "pose", which is not '
                             'registered; drop task_pose from the controller costs')
        self.inner = COST_TERMS['pose'](cfg, ctx)

    def set_goal(self, position, rotation):
        """Forward the goal to the pose term.

        :param position: ``(3,)`` tensor, m, world
        :param rotation: ``(3, 3)`` tensor, world
        """
        self.inner.set_goal(position, rotation)

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~hmppi_ros.core.costs.Rollout` with ``ee`` set
        """
        return self.inner(rollout)


class EnergyController:
    """Energy-MPPI tracking controller (report section III.C) with the eq. 1 desired state.

    Each :meth:`step` samples ``K`` action sequences of ``H`` steps,
    ``u = clip(mu + eps, -u_max, u_max)`` with ``eps ~ N(0, diag(sigma^2))`` (sample 0 is the
    mean itself), rolls them out with semi-implicit Euler from the measured state, weights them
    with ``w_k = softmax(-S_k / lambda)`` and blends the weighted mean into the warm-started
    mean, ``mu <- (1 - alpha_mu) mu + alpha_mu sum_k w_k u_k``. The first action is the
    command; the mean is then shifted by the time that passes until the next step.

    Desired state of eq. 1 (``q_des``, ``qd_des``, valid at the state's time): the previous
    desired state integrated with the previous ``qdd`` over the elapsed time (exact for a
    zero-order hold), blended towards the measurement by ``beta = desired_blend``
    (``x_des <- (1 - beta) x_des + beta x``, STORM's state filter) and kept within
    ``desired_max_error`` of the measured position.

    The default is ``beta = 0.2`` with the PD part applied through the mass matrix
    (``pd_space: acceleration``, bandwidth 20 rad/s, :func:`~hmppi_ros.core.computed_torque.
    make_computed_torque`): the PD holds the arm on the commanded motion between the 200 Hz
    MPPI updates, which cut the hand's deviation under a 30 N x 0.2 s push from about 3 cm
    (``beta = 1``, PD idle) to about 1.3 cm in the PyBullet lock-step runner. With the PD in
    torque space (eq. 1 as printed) ``beta < 1`` is unsafe at 200 Hz: joints 1 and 3
    counter-rotated at 12 rad/s with saturated torques as joint 2 neared 0, where their axes
    align and the counter-rotation mode has a tiny inertia that per-joint gain caps miss; use
    ``beta = 1`` there.

    :param cfg: :class:`~hmppi_ros.core.config.ControllerConfig`
    """

    def __init__(self, cfg):
        self.cfg = cfg
        self.dtype = _dtype(cfg.dtype)
        self.device = _device(cfg.device)
        self.mobile = cfg.robot == 'mobile'
        self.K = int(cfg.num_samples)
        self.H = int(cfg.horizon)
        self.dt = float(cfg.dt)
        self.period = 1.0 / float(cfg.rate)
        self.nu = 10 if self.mobile else 7
        opts = dict(dtype=self.dtype, device=self.device)
        ctx_args = dict(mobile=self.mobile, dtype=self.dtype, device=self.device,
                        dt=torch.full((self.H,), self.dt, **opts))
        if 'arm_mount' in getattr(CostContext, '__dataclass_fields__', {}):
            ctx_args['arm_mount'] = tuple(cfg.arm_mount)
        ctx = CostContext(**ctx_args)
        self.terms = build_costs(cfg.costs, cfg, ctx)
        self.energy = next((t for t in self.terms if isinstance(t, EnergyCost)), None)
        self.kin = None
        if any(t.needs_ee for t in self.terms):
            from .robot import PandaKinematics
            self.kin = PandaKinematics(arm_mount=cfg.arm_mount, **opts)
        std = list(cfg.noise_std) + (list(cfg.base_noise_std) if self.mobile else [])
        u_max = [cfg.max_acceleration] * 7 + (list(cfg.base_max_velocity) if self.mobile else [])
        self.std = torch.tensor(std, **opts)
        self.u_max = torch.tensor(u_max, **opts)
        self.u_min = -self.u_max
        self._dt_grid = torch.full((self.H,), self.dt, **opts)
        self._noise = torch.empty(self.K, self.H, self.nu, **opts)
        self._gen = torch.Generator(device=self.device)
        self._shift_cache = {}
        self._qd_max = np.asarray(QD_MAX)
        self._base_acc = np.asarray(getattr(cfg, 'base_max_acceleration', [np.inf] * 3), float)
        self.reset()

    # ----------------------------------------------------------------------------------------
    def reset(self):
        """Forget the mean, the desired state and the reference; reseed the noise."""
        self._gen.manual_seed(int(self.cfg.seed))
        self.mean = torch.zeros(self.H, self.nu, dtype=self.dtype, device=self.device)
        self.reference = None
        self._last_time = None
        self._q_des = None
        self._qd_des = None
        self._qdd_prev = np.zeros(7)
        self._yaw = None
        self._twist = np.zeros(3)
        self._base_static = True

    def set_reference(self, ref):
        """Track a new reference (only its geometry and velocities matter, not its times).

        :param ref: :class:`~hmppi_ros.core.types.Reference`
        :raises ValueError: mobile robot without base knots, bad shapes, non-finite values
        """
        q = np.asarray(ref.q, dtype=np.float64)
        qd = np.asarray(ref.qd, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != 7 or len(q) == 0 or qd.shape != q.shape:
            raise ValueError(f'reference q and qd must be (N, 7), got {q.shape}, {qd.shape}')
        if self.mobile:
            if ref.base is None:
                raise ValueError('mobile controller needs a reference with base knots')
            base = np.asarray(ref.base, dtype=np.float64).copy()
            if base.shape != (len(q), 3):
                raise ValueError(f'reference base must be ({len(q)}, 3), got {base.shape}')
            base_vel = (np.zeros_like(base) if ref.base_vel is None
                        else np.asarray(ref.base_vel, dtype=np.float64))
            # A reference whose base neither moves nor is meant to (the planner parked it, or a
            # hold) gets zero twist, not MPPI noise: see _base_command.
            self._base_static = bool(np.all(base_vel == 0.0) and np.all(base == base[0]))
            base[:, 2] = np.unwrap(base[:, 2])
            if self._yaw is not None:
                # Same 2*pi branch as the running measured yaw, so no 2*pi jump in c_p.
                base[:, 2] += self._yaw - base[0, 2] - wrap_angle(self._yaw - base[0, 2])
            q = np.concatenate([q, base], axis=1)
            qd = np.concatenate([qd, base_vel], axis=1)
        if self.energy is not None:
            self.energy.set_reference(q, qd)
        self.reference = ref

    def set_goal(self, position, quaternion_xyzw):
        """Pass the planner's goal to goal-aware terms (``task_pose``).

        :param position: ``(3,)`` world position, m
        :param quaternion_xyzw: ``(4,)`` orientation
        """
        from .robot import quat_to_matrix
        p = torch.as_tensor(np.asarray(position, float), dtype=self.dtype, device=self.device)
        r = torch.as_tensor(quat_to_matrix(quaternion_xyzw), dtype=self.dtype,
                            device=self.device)
        for t in self.terms:
            t.set_goal(p, r)

    # ----------------------------------------------------------------------------------------
    def _shift_matrix(self, elapsed):
        """``(H, H)`` matrix moving the mean ``elapsed`` seconds on (linear interpolation)."""
        key = round(elapsed / self.dt, 4)
        a = self._shift_cache.get(key)
        if a is None:
            a = np.zeros((self.H, self.H))
            for h in range(self.H):
                p = min(h + key, self.H - 1.0)
                i = int(math.floor(p))
                f = p - i
                a[h, i] += 1.0 - f
                if f > 0:
                    a[h, i + 1] += f
            a = torch.as_tensor(a, dtype=self.dtype, device=self.device)
            if len(self._shift_cache) < 64:
                self._shift_cache[key] = a
        return a

    def _elapsed(self, t):
        """Time since the previous step; the nominal period on the first call."""
        if self._last_time is None:
            return self.period
        return min(max(t - self._last_time, 0.0), self.H * self.dt)

    def _measured_yaw(self, yaw):
        """Continue the measured yaw on one 2*pi branch across steps.

        The first measurement takes the branch of the reference's first knot, so a heading
        published as -3.1 rad is not chased through a full turn to a knot at +3.1 rad.
        """
        if self._yaw is None:
            if self.energy is not None and self.energy.knots is not None:
                ref = float(self.energy.knots[0, 9])
                self._yaw = ref + float(wrap_angle(yaw - ref))
            else:
                self._yaw = float(yaw)
        else:
            self._yaw += float(wrap_angle(yaw - self._yaw))
        return self._yaw

    def rollout(self, q0, qd0, actions, base0=None):
        """Integrate action samples with semi-implicit Euler (the plant model of the rollouts).

        :param q0: ``(7,)`` tensor, rad
        :param qd0: ``(7,)`` tensor, rad/s
        :param actions: ``(K, H, nu)`` tensor: ``qdd`` then base twist ``vx, vy, w``
        :param base0: ``(3,)`` tensor, base pose (mobile only)
        :returns: :class:`~hmppi_ros.core.costs.Rollout`
        """
        dt = self.dt
        qdd = actions[..., :7]
        qd = torch.add(qd0, torch.cumsum(qdd, 1), alpha=dt)
        q = torch.add(q0, torch.cumsum(qd, 1), alpha=dt)
        base = twist = None
        if self.mobile:
            twist = actions[..., 7:]
            yaw_end = torch.add(base0[2], torch.cumsum(twist[..., 2], 1), alpha=dt)
            yaw = yaw_end - dt * twist[..., 2]     # heading during each step
            c, s = torch.cos(yaw), torch.sin(yaw)
            vx, vy = twist[..., 0], twist[..., 1]
            x = torch.add(base0[0], torch.cumsum(vx * c - vy * s, 1), alpha=dt)
            y = torch.add(base0[1], torch.cumsum(vx * s + vy * c, 1), alpha=dt)
            base = torch.stack([x, y, yaw_end], -1)
        ee = None
        if self.kin is not None:
            k, h = q.shape[:2]
            ee = self.kin.forward_world(q.reshape(k * h, 7),
                                        None if base is None else base.reshape(k * h, 3))
        return Rollout(q, qd, qdd, self._dt_grid, base, twist, ee)

    @torch.inference_mode()
    def step(self, state):
        """Run one MPPI iteration from the measured state.

        Without a reference the controller holds the first state it sees (a one-knot
        reference).

        :param state: :class:`~hmppi_ros.core.types.RobotState`
        :returns: :class:`~hmppi_ros.core.types.ControlCommand`; ``info`` holds ``cost``
            (lowest sample cost), ``ess`` (effective sample size ``1 / sum w^2``) and
            ``compute_ms``
        """
        t_start = time.perf_counter()
        q_meas = np.asarray(state.q, dtype=np.float64)
        qd_meas = np.asarray(state.qd, dtype=np.float64)
        if self._last_time is not None:
            if state.time < self._last_time:
                self.reset()    # the clock went back: a sim reset; hold until a new reference
            elif state.time - self._last_time > float(self.cfg.state_timeout):
                # A gap in the state stream: the warm start and the desired state are stale.
                self.mean.zero_()
                self._q_des = None
        if self.mobile:
            if state.base is None:
                raise ValueError('mobile controller needs state.base')
            yaw = self._measured_yaw(state.base[2])
            base_meas = np.array([state.base[0], state.base[1], yaw], dtype=np.float64)
        if self.reference is None:
            n = np.zeros((1, 7))
            self.set_reference(Reference(
                np.array([state.time]), q_meas[None], n, n,
                base_meas[None] if self.mobile else None,
                np.zeros((1, 3)) if self.mobile else None))
        elapsed = self._elapsed(state.time)
        opts = dict(dtype=self.dtype, device=self.device)
        if self._last_time is not None and elapsed > 0:
            self.mean = self._shift_matrix(elapsed) @ self.mean

        # One host-to-tensor conversion for the whole measured state.
        x0 = torch.as_tensor(np.concatenate([q_meas, qd_meas, base_meas] if self.mobile
                                            else [q_meas, qd_meas]), **opts)
        q0, qd0 = x0[:7], x0[7:14]
        base0 = x0[14:] if self.mobile else None
        noise = self._noise
        noise.normal_(generator=self._gen)
        noise[0].zero_()                       # always evaluate the current mean
        actions = torch.addcmul(self.mean, noise, self.std)
        actions = torch.maximum(torch.minimum(actions, self.u_max), self.u_min)
        rollout = self.rollout(q0, qd0, actions, base0)
        cost = None
        for term in self.terms:
            c = term(rollout)
            cost = c if cost is None else cost + c
        total = cost.sum(-1) if cost is not None else q0.new_zeros(self.K)
        w = torch.softmax(total * (-1.0 / float(self.cfg.temperature)), 0)
        alpha = float(self.cfg.step_size_mean)
        blended = (w @ actions.reshape(self.K, -1)).view(self.H, self.nu)
        self.mean = torch.lerp(self.mean, blended, alpha)   # (1 - alpha_mu) mu + alpha_mu sum w u
        u0 = self.mean[0].cpu().numpy().astype(np.float64)
        ess = 1.0 / float(torch.dot(w, w))
        min_cost = float(total.min())

        qdd = u0[:7].copy()
        q_des, qd_des = self._desired(q_meas, qd_meas, elapsed)
        self._qdd_prev = qdd
        self._last_time = float(state.time)
        base_twist = self._base_command(u0[7:], elapsed) if self.mobile else np.zeros(3)
        info = {'cost': min_cost, 'ess': ess,
                'compute_ms': (time.perf_counter() - t_start) * 1e3}
        return ControlCommand(qdd, q_des, qd_des, base_twist, info)

    def _base_command(self, twist, elapsed):
        """Turn the MPPI mean's first base twist into the command: parked or rate limited.

        On a static reference (the planner parked the base, or a hold) the command is zero:
        the weighted mean of noisy twists is a few mm/s in a random direction every step, which
        re-steers the wheels at 200 Hz and shakes the arm by centimetres (measured in the
        lock-step runner) without moving the base anywhere useful. Otherwise the twist may
        change by at most ``base_max_acceleration * elapsed`` per step, so the wheels see a
        smooth command and the arm, whose dynamics model has a fixed base, is not jerked. The
        warm start keeps the commanded value, so the next samples start from what the base
        actually does.

        :param twist: ``(3,)`` the mean's first base twist
        :param elapsed: time since the previous command, s
        :returns: ``(3,)`` the commanded twist ``vx, vy, w``
        """
        target = np.zeros(3) if self._base_static else np.asarray(twist, dtype=np.float64)
        step = self._base_acc * elapsed
        out = self._twist + np.clip(target - self._twist, -step, step)
        self._twist = out
        if self._base_static:
            self.mean[:, 7:] = 0.0
        self.mean[0, 7:] = torch.as_tensor(out, dtype=self.dtype, device=self.device)
        return out.copy()

    def _desired(self, q, qd, elapsed):
        """Integrate the eq. 1 desired state to now and blend in the measurement.

        :param q: measured positions, rad
        :param qd: measured velocities, rad/s
        :param elapsed: time since the previous command, s
        :returns: ``(q_des, qd_des)`` valid at the state's time
        """
        if self._q_des is None:
            q_des, qd_des = q.copy(), qd.copy()
        else:
            a = self._qdd_prev
            q_des = self._q_des + self._qd_des * elapsed + 0.5 * a * elapsed * elapsed
            qd_des = self._qd_des + a * elapsed
            b = float(self.cfg.desired_blend)
            q_des = (1.0 - b) * q_des + b * q
            qd_des = (1.0 - b) * qd_des + b * qd
            gap = float(self.cfg.desired_max_error)
            q_des = q + np.clip(q_des - q, -gap, gap)
            qd_des = np.clip(qd_des, -self._qd_max, self._qd_max)
        self._q_des, self._qd_des = q_des, qd_des
        return q_des.copy(), qd_des.copy()

    def distance_to_reference(self, q, base=None):
        """Offset of a state from its nearest point on the reference polyline (diagnostics).

        :param q: ``(7,)`` joint positions, rad
        :param base: ``(3,)`` base pose ``x, y, yaw`` (mobile only)
        :returns: ``(D,)`` numpy array ``x - nearest``; its max-abs is the tracking error
        """
        x = np.asarray(q, dtype=np.float64)
        if self.mobile:
            yaw = float(base[2])
            if self._yaw is not None:
                yaw = self._yaw + float(wrap_angle(yaw - self._yaw))
            x = np.concatenate([x, [base[0], base[1], yaw]])
        with torch.inference_mode():
            xt = torch.as_tensor(x[None], dtype=self.dtype, device=self.device)
            return (xt - self.energy.terms(xt)['nearest'])[0].cpu().numpy().astype(np.float64)
