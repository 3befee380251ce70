"""Batched kinematic rollouts of the arm (eq. 4-5) and the holonomic base (eq. 6).

The arm is a double integrator in joint space driven by joint accelerations; it is integrated
with semi-implicit Euler (the velocity first, then the position with the new velocity), exactly
as STORM's ``tensor_step_acc`` does. Over a whole horizon this is linear in the actions, so a
rollout of every sample is two small matrix products with constant lower-triangular matrices
built once from the time grid: no Python loop over samples or over steps.

Index convention: action ``h`` acts over step ``h`` of length ``dt[h]``; the rollout holds the
states *after* each step, ``x_1 .. x_H``, so ``q[:, h]`` is the position at time
``sum(dt[:h + 1])`` after the current state ``x_0``.
"""

import numpy as np
import torch

from .costs.base import joint_major_rows, Rollout, state_rows  # noqa: F401 re-export
from .description import BaseDescription


def time_grid(cfg):
    """Step lengths of the planning horizon, as STORM builds them (``dt_traj_params``).

    ``uniform``: ``H`` steps of ``dt``. ``nonuniform``: the first ``round(base_ratio * H)``
    steps are ``dt``, the rest rise linearly from ``dt`` to ``max_dt``; for ``H = 20``,
    ``dt = 0.02``, ``max_dt = 0.2``, ``base_ratio = 0.5`` that is ten steps of 0.02 s, then
    0.02, 0.04, ..., 0.2 s: 1.3 s of look-ahead with 20 knots.

    :param cfg: object with ``horizon``, ``time_grid``, ``dt``, ``max_dt``, ``base_ratio``
        (a :class:`~hmppi_ros.core.config.PlannerConfig`)
    :returns: ``(H,)`` numpy float64 array of step lengths, s
    """
    h = int(cfg.horizon)
    if cfg.time_grid == 'uniform':
        return np.full(h, float(cfg.dt))
    if cfg.time_grid != 'nonuniform':
        raise ValueError(f'unknown time grid "{cfg.time_grid}"')
    n_base = min(h, int(round(cfg.base_ratio * h)))
    rest = np.linspace(cfg.dt, cfg.max_dt, h - n_base) if h > n_base else np.zeros(0)
    return np.concatenate([np.full(n_base, float(cfg.dt)), rest])


def integration_matrices(dt):
    """Matrices that map an action sequence to velocities and positions (eq. 4-5 unrolled).

    With ``L`` the lower-triangular ones matrix (diagonal included) and ``D = diag(dt)``:
    ``qd_h = qd_0 + (L D qdd)_h`` and ``q_h = q_0 + t_h qd_0 + (L D L D qdd)_h``, where
    ``t_h = sum(dt[:h + 1])``.

    :param dt: ``(H,)`` tensor of step lengths, s
    :returns: ``(vel (H, H), pos (H, H), t (H,))`` tensors, same dtype/device as ``dt``
    """
    lower = torch.tril(torch.ones(len(dt), len(dt), dtype=dt.dtype, device=dt.device))
    vel = lower * dt[None, :]
    pos = vel @ vel
    return vel, pos, vel.sum(1)


class Integrator:
    """Batched semi-implicit Euler rollouts on a fixed time grid (eq. 4-6).

    Built once per planner; :meth:`rollout` is the hot path. Tensors are fastest in the
    *joint-major* memory layout ``(A, K, H)`` (each joint's samples and steps contiguous):
    the integration is then one GEMM per quantity, the FK reads contiguous joint rows and the
    per-step reductions over joints sum whole planes (measured 3-7x faster than ``(K, H, A)``
    contiguous on this CPU). :meth:`rollout` takes ``(K, H, A)`` tensors of any strides and
    returns ``(K, H, .)`` views of joint-major buffers, so callers keep the ``(K, H, .)``
    indexing of :class:`~hmppi_ros.core.costs.Rollout`.

    Short horizons (the controller's ``H = 2``) are cheaper *sample-major*: a GEMM of
    ``(A*K, 2) x (2, 2)`` buys nothing over two prefix sums, while the layout change would cost
    a copy of every sample. :meth:`rollout_sample_major` integrates the same equations with
    prefix sums on ``(K, H, A)`` contiguous actions (tested against the same step-by-step loop
    as :meth:`rollout`), optionally writing the joint state joint-major (``joint_major_state``);
    which one a caller uses is fixed at its construction.

    The action vector is the ``n`` joint accelerations, then, on a mobile base, the
    ``BaseDescription.dof = 3`` base twist ``vx, vy, w``: ``n`` is the action size minus the
    base's, so the same integrator serves any arm.

    :param dt: ``(H,)`` step lengths (array-like), s
    :param mobile: also integrate the base (eq. 6) from base-velocity actions
    :param dtype: torch dtype
    :param device: torch device
    """

    def __init__(self, dt, mobile=False, dtype=torch.float32, device='cpu'):
        self.dtype = dtype
        self.n_base = BaseDescription.dof if mobile else 0
        self.device = torch.device(device)
        # Build in float64 so the products are exact to the working dtype.
        dt64 = torch.as_tensor(np.asarray(dt, dtype=float), dtype=torch.float64)
        vel, pos, t = integration_matrices(dt64)
        opts = {'dtype': dtype, 'device': self.device}
        self.dt = dt64.to(**opts)
        # Transposed and contiguous: the rollout right-multiplies (A*K, H) action rows.
        self.vel_t = vel.T.contiguous().to(**opts)
        self.pos_t = pos.T.contiguous().to(**opts)
        self.t = t.to(**opts)
        self.mobile = bool(mobile)
        self.horizon = len(dt64)
        # Sample-major steps: one scalar when the grid is uniform (then ``x0 + dt * cumsum``,
        # one kernel per quantity), else a (H, 1) column.
        self._uniform = bool(torch.all(dt64 == dt64[0]))
        self._step = float(dt64[0]) if self._uniform else self.dt[:, None]

    def arm(self, q0, qd0, qdd):
        """Roll out the arm from one state under ``K`` acceleration sequences (eq. 4-5).

        :param q0: ``(n,)`` joint positions, rad
        :param qd0: ``(n,)`` joint velocities, rad/s
        :param qdd: ``(n, K, H)`` joint accelerations, rad/s^2, joint-major
        :returns: ``(q, qd)``, each ``(n, K, H)`` contiguous
        """
        x = self.arm_state(q0, qd0, qdd)
        n = qdd.shape[0]
        return x[:n], x[n:]

    def arm_state(self, q0, qd0, qdd):
        """:meth:`arm` into one joint-major state buffer ``[q; qd]``.

        :param q0: ``(n,)`` joint positions, rad
        :param qd0: ``(n,)`` joint velocities, rad/s
        :param qdd: ``(n, K, H)`` joint accelerations, rad/s^2, joint-major
        :returns: ``(2n, K, H)`` contiguous: positions in rows ``:n``, velocities in ``n:``
        """
        n, k, h = qdd.shape
        x = qdd.new_empty((2 * n, k, h))
        # One batched GEMM per quantity straight into x's halves, the initial state as the
        # GEMM's bias (no extra pass over the output).
        qd0 = qd0.view(-1, 1, 1)
        torch.baddbmm(qd0.expand(n, k, h), qdd, self.vel_t.expand(n, h, h), out=x[n:])
        torch.baddbmm((q0.view(-1, 1, 1) + qd0 * self.t).expand(n, k, h), qdd,
                      self.pos_t.expand(n, h, h), out=x[:n])
        return x

    def base(self, base0, twist):
        """Roll out the holonomic base pose under base-frame twists (eq. 6).

        Eq. 6 rotates the twist by the yaw at the start of each step (explicit in the yaw);
        the yaw itself is a plain sum of ``w dt``.

        :param base0: ``(3,)`` base pose ``x, y, yaw`` in the world, m, m, rad
        :param twist: ``(3, K, H)`` base twists ``vx, vy, w`` in the base frame, joint-major
        :returns: ``(3, K, H)`` base poses after each step
        """
        w_dt = twist[2] * self.dt
        yaw_end = torch.cumsum(w_dt, dim=-1).add_(base0[2])
        yaw_start = yaw_end - w_dt
        c = torch.cos(yaw_start)
        s = torch.sin(yaw_start)
        vx = twist[0] * self.dt
        vy = twist[1] * self.dt
        x = torch.cumsum(c * vx - s * vy, dim=-1).add_(base0[0])
        y = torch.cumsum(s * vx + c * vy, dim=-1).add_(base0[1])
        return torch.stack([x, y, yaw_end])

    def rollout(self, q0, qd0, actions, base0=None):
        """Roll out ``K`` action sequences from one state.

        :param q0: ``(n,)`` joint positions, rad
        :param qd0: ``(n,)`` joint velocities, rad/s
        :param actions: ``(K, H, n)`` accelerations, or ``(K, H, n + 3)`` accelerations then
            base twists ``vx, vy, w`` (base frame) when mobile; a ``(K, H, A)`` view of a
            joint-major ``(A, K, H)`` buffer avoids a copy
        :param base0: ``(3,)`` base pose (mobile only)
        :returns: :class:`~hmppi_ros.core.costs.Rollout` (``(K, H, .)`` views of joint-major
            buffers) without end-effector frames
        """
        a = actions.permute(2, 0, 1)
        if not a.is_contiguous():
            a = a.contiguous()
        return self.rollout_joint_major(q0, qd0, a, base0)

    def rollout_joint_major(self, q0, qd0, a, base0=None):
        """:meth:`rollout` of a joint-major ``(A, K, H)`` contiguous action buffer.

        The returned :class:`~hmppi_ros.core.costs.Rollout` also keeps the joint-major
        positions and velocities (``q_jm``, ``qd_jm``, ``(n, K, H)``) for terms that want
        ``(K*H, n)`` rows without a layout change.

        :param q0: ``(n,)`` joint positions, rad
        :param qd0: ``(n,)`` joint velocities, rad/s
        :param a: ``(A, K, H)`` contiguous actions
        :param base0: ``(3,)`` base pose (mobile only)
        :returns: :class:`~hmppi_ros.core.costs.Rollout`
        """
        n = a.shape[0] - self.n_base
        qdd = a[:n]
        x = self.arm_state(q0, qd0, qdd)
        q, qd = x[:n], x[n:]
        out = Rollout(q=q.permute(1, 2, 0), qd=qd.permute(1, 2, 0), qdd=qdd.permute(1, 2, 0),
                      dt=self.dt, q_jm=q, qd_jm=qd, x_jm=x)
        if self.mobile:
            out.base = self.base(base0, a[n:]).permute(1, 2, 0)
            out.base_vel = a[n:].permute(1, 2, 0)
        return out

    def rollout_sample_major(self, q0, qd0, actions, base0=None, joint_major_state=False):
        """:meth:`rollout` with prefix sums on ``(K, H, A)`` contiguous actions (short horizons).

        ``qd_h = qd_0 + sum_{j <= h} dt_j qdd_j`` and ``q_h = q_0 + sum_{j <= h} dt_j qd_j``
        (eq. 4-5, semi-implicit Euler); the base as in :meth:`base` (eq. 6). Every output is
        ``(K, H, .)`` contiguous, unless ``joint_major_state``: then the joint positions and
        velocities are written straight into one joint-major ``[q; qd]`` buffer ``(2n, K, H)``
        (``q``, ``qd`` are ``(K, H, n)`` views of it, as from :meth:`rollout_joint_major`), the
        layout whose reductions over the joints the cost terms do fastest; the same sums in
        the same order, so the values are the same.

        :param q0: ``(n,)`` joint positions, rad
        :param qd0: ``(n,)`` joint velocities, rad/s
        :param actions: ``(K, H, A)`` contiguous actions
        :param base0: ``(3,)`` base pose (mobile only)
        :param joint_major_state: write ``q`` and ``qd`` joint-major (see above)
        :returns: :class:`~hmppi_ros.core.costs.Rollout`
        """
        n = actions.shape[-1] - self.n_base
        step = self._step
        qdd = actions[..., :n]
        if joint_major_state:
            k, h = actions.shape[:2]
            x = actions.new_empty((2 * n, k, h))
            q_jm, qd_jm = x[:n], x[n:]
            a = qdd.permute(2, 0, 1)                          # (n, K, H) view
            q0v, qd0v = q0.view(-1, 1, 1), qd0.view(-1, 1, 1)
            if self._uniform:
                torch.add(qd0v, torch.cumsum(a, 2), alpha=step, out=qd_jm)
                torch.add(q0v, torch.cumsum(qd_jm, 2), alpha=step, out=q_jm)
            else:
                dt = self.dt
                torch.add(torch.cumsum(a * dt, 2), qd0v, out=qd_jm)
                torch.add(torch.cumsum(qd_jm * dt, 2), q0v, out=q_jm)
            out = Rollout(q=q_jm.permute(1, 2, 0), qd=qd_jm.permute(1, 2, 0), qdd=qdd,
                          dt=self.dt, q_jm=q_jm, qd_jm=qd_jm, x_jm=x)
        elif self._uniform:
            qd = torch.add(qd0, torch.cumsum(qdd, 1), alpha=step)
            q = torch.add(q0, torch.cumsum(qd, 1), alpha=step)
            out = Rollout(q=q, qd=qd, qdd=qdd, dt=self.dt)
        else:
            qd = torch.cumsum(qdd * step, 1).add_(qd0)
            q = torch.cumsum(qd * step, 1).add_(q0)
            out = Rollout(q=q, qd=qd, qdd=qdd, dt=self.dt)
        if self.mobile:
            twist = actions[..., n:]
            if self._uniform:
                yaw_end = torch.add(base0[2], torch.cumsum(twist[..., 2], 1), alpha=step)
                yaw = yaw_end - step * twist[..., 2]       # heading during each step
                c, s = torch.cos(yaw), torch.sin(yaw)
                vx, vy = twist[..., 0], twist[..., 1]
                x = torch.add(base0[0], torch.cumsum(vx * c - vy * s, 1), alpha=step)
                y = torch.add(base0[1], torch.cumsum(vx * s + vy * c, 1), alpha=step)
            else:
                dt = step[:, 0]
                w_dt = twist[..., 2] * dt
                yaw_end = torch.cumsum(w_dt, 1).add_(base0[2])
                yaw = yaw_end - w_dt
                c, s = torch.cos(yaw), torch.sin(yaw)
                vx, vy = twist[..., 0] * dt, twist[..., 1] * dt
                x = torch.cumsum(vx * c - vy * s, 1).add_(base0[0])
                y = torch.cumsum(vx * s + vy * c, 1).add_(base0[1])
            out.base = torch.stack([x, y, yaw_end], -1)
            out.base_vel = twist
        return out
