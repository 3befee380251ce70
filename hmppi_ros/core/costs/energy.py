"""Energy (potential-field) term of Energy-MPPI, eq. 28-31 (DESIGN §5).

The reference trajectory from the planner becomes a polyline ``{x_i}, i = 0..T`` in the
controller's state space (the arm joints, then ``x, y, yaw`` of the base when mobile; the
dimension is the robot's ``n_action``). Its potential field is the MPPI cost:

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
time, pulls the arm back. Config section: :class:`~hmppi_ros.core.config.EnergyCostConfig`.
"""

import numpy as np
import torch

from .base import CostTerm, register_cost, state_rows

_EPS_LENGTH = 1e-9


@register_cost('energy')
class EnergyCost(CostTerm):
    """Potential-field cost around a reference polyline, eq. 28-31 (DESIGN §5).

    ``c = weight * (path_weight * c_p + progress_weight * c_q + velocity_weight * c_v)`` per
    rollout step. Segment data (unit directions, lengths, ``phi``) are precomputed in
    :meth:`set_reference`; a call costs one ``addmm`` over all ``(K*H, S)`` sample/segment
    pairs to find the nearest segment and its clamped projection, then the residual on that
    segment only (no Python loop over samples or segments).

    :param cfg: :class:`~hmppi_ros.core.config.EnergyCostConfig`
    :param ctx: :class:`~.base.CostContext`
    """

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        self.dim = ctx.robot.n_action
        self.mobile = ctx.mobile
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
        # The same constants transposed for the hot path (:meth:`cost_flat`), which works on
        # states as columns, (D, M): the segment search is then a reduction over rows.
        self._proj_t = self._proj.T.contiguous()                                   # (2S, D)
        self._bias_t = self._bias.T.contiguous()                                   # (2S, 1)
        self._centre_t = self._centre[:, None].clone()                             # (D, 1)
        self._len_t = self._len[:, None].clone()                                   # (S, 1)
        # Rows [e | u | v | dv | 1/||d|| | phi - eps | dphi]: one split gives every part.
        self._table_t = self.tensor(np.concatenate([
            e, u, v[:-1], v[1:] - v[:-1], inv[:, None],
            self.w_progress * phi[:-1, None] - self.w_path * self.eps,
            self.w_progress * (phi[1:] - phi[:-1])[:, None]], axis=1).T.copy())   # (F, S)
        self._split = (dim, dim, dim, dim, 3)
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

        :param x: ``(M, D)`` states (any strides)
        :param xd: ``(M, D)`` velocities (ignored when ``velocity_weight`` is 0)
        :returns: ``(M,)`` costs
        """
        return self.cost_columns(x.T, None if xd is None else xd.T)

    def cost_columns(self, xt, xdt):
        """:meth:`cost_flat` on states as columns ``(D, M)``.

        The same eq. 28-31 as :meth:`terms`, laid out so that the nearest-segment search is a
        minimum over the ``S`` rows of one ``(2S, M)`` ``addmm`` and every sum over the state
        dimensions a reduction over rows (several times cheaper on this CPU than the same
        reductions over a short last dimension); the residual and the velocity residual share
        one buffer and one reduction. A joint-major rollout gives the columns as a free view,
        anything else costs one transposed copy.

        :param xt: ``(D, M)`` states (any strides)
        :param xdt: ``(D, M)`` velocities (ignored when ``velocity_weight`` is 0)
        :returns: ``(M,)`` costs
        """
        if self.knots is None:
            raise RuntimeError('EnergyCost: set_reference() first')
        s = self.n_segments
        dim, m = xt.shape
        res = xt.new_empty((2, dim, m))                # residual, velocity residual
        delta = torch.sub(xt, self._centre_t, out=res[0])             # (D, M)
        p = torch.addmm(self._bias_t, self._proj_t, delta)           # (2S, M)
        a = p[s:]                                                     # <x_s - x_i, u_i>
        t = torch.clamp_min(a, 0.0)                                   # eq. 29, all segments
        torch.minimum(t, self._len_t, out=t)
        if s == 1:
            seg = torch.zeros(m, dtype=torch.long, device=xt.device)
            t_sel = t
        else:
            score = torch.addcmul(p[:s], t, torch.add(t, a, alpha=-2.0))
            seg = score.min(0)[1]
            t_sel = t.gather(0, seg.view(1, m))                      # (1, M)
        e, u, v, dv, rest = self._table_t.index_select(1, seg).split_with_sizes(self._split)
        inv, phi, dphi = rest.unbind(0)
        r = delta.sub_(e).addcmul_(t_sel, u, value=-1.0)             # residual on seg
        tau = t_sel * inv                                             # eq. 30, (1, M)
        if self.w_velocity > 0:
            torch.sub(xdt, torch.addcmul(v, tau, dv), out=res[1])
            d2, dv2 = res.mul_(res).sum(1).unbind(0)
        else:
            d2, dv2 = r.mul_(r).sum(0), None
        # w_p c_p with c_p = sqrt(d^2 + eps^2) - eps (eps = 0: the plain distance); the -w_p eps
        # is folded into the table's phi row, so eq. 31 and the constant come in one addcmul.
        c_p = d2.add_(self.eps * self.eps).sqrt_() if self.eps > 0 else d2.sqrt_()
        cost = torch.addcmul(phi, tau[0], dphi).add_(c_p, alpha=self.w_path)
        if dv2 is not None:
            cost.add_(dv2, alpha=self.w_velocity)
        return cost

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~.base.Rollout`; on a mobile robot the base yaw must be
            unwrapped consistently with the reference
        """
        q, qd = rollout.q, rollout.qd
        k, h = q.shape[:2]
        if not self.mobile and rollout.q_jm is not None:     # joint-major: columns for free
            xdt = rollout.qd_jm.view(self.dim, k * h) if self.w_velocity > 0 else None
            return self.cost_columns(rollout.q_jm.view(self.dim, k * h), xdt).view(k, h)
        if self.mobile:
            x = state_rows(q, rollout.base)
            xd = state_rows(qd, rollout.base_vel) if self.w_velocity > 0 else None
        elif q.is_contiguous():               # sample-major rollout: rows are a free view
            x = q.view(k * h, self.dim)
            xd = qd.view(k * h, self.dim) if self.w_velocity > 0 else None
        else:
            x = state_rows(q)
            xd = state_rows(qd) if self.w_velocity > 0 else None
        return self.cost_flat(x, xd).view(k, h)
