"""STORM-style MPPI planner, the slow level of the hierarchy (report eq. 18-27).

One :meth:`StormPlanner.optimize` call is one MPPI iteration, as STORM runs it
(``n_iters: 1``, hot-started):

1. shift the mean (and the previous best) by the time elapsed since the last call;
2. build ``K`` action sequences over ``H`` steps: the current mean, the shifted previous best,
   ``num_zero_samples`` zero-acceleration (coasting) sequences, and the mean plus a fixed
   library of smooth Halton-knot noise (:mod:`.sampling`), all clamped to the action bounds;
3. roll them out with the batched integrator (eq. 4-6, :mod:`.dynamics`) and one forward
   kinematics call on all ``K * H`` configurations, composed with the base pose when mobile
   (eq. 7);
4. score them with the configured cost terms (eq. 20-24 and STORM's limit/stop terms),
   discounted by ``gamma^h`` (eq. 19);
5. weight them with ``w_i = softmax(-S_i / beta)`` (eq. 27) and blend the mean (eq. 25) and,
   when ``update_cov``, the per-step diagonal covariance (eq. 26).

The result is the mean's rollout as a time-stamped reference from the current state (for the
tracking controller) and its first planner period as a command (for the single-level baseline).

Ours, beyond STORM (each measured in closed loop, see the tests): the noise library comes in
equal groups at several std scales (``noise_scales``; one scale reached 1 of 20 goals, three
reach all of them); on the mobile base a third of the samples perturb only the arm and a third
only the base (``split_noise``), and the base parks once the hand is within
``base_park_radius`` of the goal so the arm alone holds it.
The action is the joint acceleration, plus the base twist ``vx, vy, w`` (base frame) on the
mobile base, so the state is ``[theta, theta_dot, x, y, yaw]`` (eq. 2-3).
"""

from dataclasses import dataclass, field
import math
import time

import numpy as np
import torch

from .costs import build_costs, CostContext, total_cost
from .dynamics import Integrator, time_grid
from .robot import PandaKinematics, quat_to_matrix
from .sampling import KnotNoise
from .types import ControlCommand, Reference


def resolve_device(name):
    """Map the config's ``cpu | cuda | auto`` to a torch device.

    :param name: device name
    """
    if name == 'auto':
        return torch.device('cuda' if torch.cuda.is_available() else 'cpu')
    return torch.device(name)


def joint_major_rows(x):
    """View a ``(K, H, A)`` view of a joint-major buffer as ``(K*H, A)`` with contiguous columns.

    :param x: ``(K, H, A)`` tensor whose ``permute(2, 0, 1)`` is contiguous
    :returns: ``(K*H, A)`` tensor ``r`` with ``r.T`` contiguous (what the fused FK wants)
    """
    a = x.permute(2, 0, 1)
    if not a.is_contiguous():
        a = a.contiguous()
    return a.reshape(a.shape[0], -1).T


@dataclass
class Plan:
    """Output of one planner iteration.

    :param reference: the mean rollout, ``H + 1`` knots from the state's time
    :param command: the plan over one planner period, ``1 / rate``: the planned state one
        period ahead and the mean acceleration to it (single-level baseline)
    :param info: diagnostics: ``cost`` (best sampled discounted cost), ``mean_cost`` (that of
        the incoming mean), ``ess`` (effective sample size ``1 / sum w^2``), ``compute_ms``,
        ``best_index``, ``shift_s``
    """

    reference: Reference
    command: ControlCommand
    info: dict = field(default_factory=dict)


class StormPlanner:
    """STORM-MPPI over joint accelerations (and base twists), eq. 18-27.

    Symbols: ``K`` = ``num_samples``, ``H`` = ``horizon``, ``beta`` (= eq. 18's ``lambda``) =
    ``temperature``, ``gamma`` = ``discount`` (eq. 19/27), ``alpha_mu`` / ``alpha_sigma`` =
    ``step_size_mean`` / ``step_size_cov`` (eq. 25/26). Every branch (fixed or mobile base,
    which cost terms, covariance adaptation) is resolved here; :meth:`optimize` has no Python
    loop over samples or steps.

    :param cfg: :class:`~hmppi_ros.core.config.PlannerConfig`
    """

    def __init__(self, cfg):
        self.cfg = cfg
        self.dtype = getattr(torch, cfg.dtype)
        self.device = resolve_device(cfg.device)
        self.mobile = cfg.robot == 'mobile'
        self.n_act = 10 if self.mobile else 7
        self.num_samples = int(cfg.num_samples)
        self.horizon = int(cfg.horizon)
        self.num_zero = int(cfg.num_zero_samples)
        n_noise = self.num_samples - 2 - self.num_zero
        if n_noise < 1:
            raise ValueError(f'num_samples ({self.num_samples}) must exceed num_zero_samples '
                             f'+ 2 (the mean and the previous best)')
        opts = {'dtype': self.dtype, 'device': self.device}
        self._opts = opts

        self.dt = time_grid(cfg)
        self.knot_times = np.concatenate([[0.0], np.cumsum(self.dt)])
        self.command_period = 1.0 / float(cfg.rate)
        self._mid = self.knot_times[:-1] + self.dt / 2
        self.integrator = Integrator(self.dt, self.mobile, **opts)
        mount = tuple(cfg.arm_mount) if self.mobile else (0.0, 0.0, 0.0)
        self.kinematics = PandaKinematics(arm_mount=mount, **opts)
        self._fk = self.kinematics.forward_world
        if cfg.compile:
            # Inductor otherwise inlines sin/cos into every output and recomputes them.
            self._fk = torch.compile(self.kinematics.forward_world, dynamic=False,
                                     options={'realize_opcount_threshold': 1})
        ctx = CostContext(mobile=self.mobile, dtype=self.dtype, device=self.device,
                          dt=self.integrator.dt, arm_mount=tuple(cfg.arm_mount))
        self.terms = build_costs(cfg.costs, cfg, ctx)
        self.needs_ee = any(t.needs_ee for t in self.terms)

        self.noise = KnotNoise(n_noise, self.horizon, self.n_act, cfg.num_knots, seed=cfg.seed,
                               banks=cfg.noise_banks, scales=cfg.noise_scales, **opts)
        if self.mobile and cfg.split_noise:
            # Whole-body samples alone let the base random-walk: the near-greedy pick is made
            # on the arm's effect, and the winner's base noise rides along unselected. So a
            # third of the samples perturb only the arm and a third only the base (interleaved
            # so every std group has all three kinds); the rest perturb both.
            lib = self.noise.library
            lib[:, 7:, 0::3] = 0.0
            lib[:, :7, 1::3] = 0.0
        std = list(cfg.noise_std) + (list(cfg.base_noise_std) if self.mobile else [])
        self.init_std = torch.as_tensor(std, **opts)[:, None].expand(-1, self.horizon)
        bound = [float(cfg.max_acceleration)] * 7 + (
            [float(v) for v in cfg.base_max_velocity] if self.mobile else [])
        # Runs of equal bounds as (start, stop, bound): an in-place clamp with scalar bounds is
        # ~9x faster than one with broadcast tensor bounds (measured, 140k elements).
        self._bound_runs = []
        for i, b in enumerate(bound):
            if self._bound_runs and self._bound_runs[-1][2] == b:
                self._bound_runs[-1][1] = i + 1
            else:
                self._bound_runs.append([i, i + 1, b])
        self.gamma = torch.as_tensor(float(cfg.discount) ** np.arange(self.horizon), **opts)
        self.beta = float(cfg.temperature)
        self.alpha_mu = float(cfg.step_size_mean)
        self.alpha_sigma = float(cfg.step_size_cov)
        self.update_cov = bool(cfg.update_cov)
        self.min_std = float(cfg.min_std)
        self._noise_start = 2 + self.num_zero
        # Parking (ours): inside park_radius the arm alone holds the goal; near-greedy whole-
        # body samples otherwise keep nudging the base, whose velocity action moves the hand
        # ten times more per step than the arm's finest acceleration noise.
        self.park_radius = float(cfg.base_park_radius) if self.mobile else 0.0
        self.release_radius = max(float(cfg.base_release_radius), self.park_radius)
        self.park_rot = 2.0 * float(cfg.goal_orientation_tolerance)
        # Joint-major sample buffer (A, K, H): see dynamics.Integrator for why.
        self.actions = torch.empty(self.n_act, self.num_samples, self.horizon, **opts)
        self.state = None
        self.reset()
        self.set_goal(cfg.goal_position, cfg.goal_orientation)

    # ------------------------------------------------------------------ inputs

    def reset(self):
        """Forget the warm start: zero mean and best sequences, initial covariance."""
        self.mean = torch.zeros(self.n_act, self.horizon, **self._opts)
        self.best = torch.zeros_like(self.mean)
        self.std = self.init_std.clone()
        self.noise.reset()
        self._last_time = None
        self.parked = False

    def set_goal(self, position, quaternion_xyzw):
        """Set the end-effector goal pose (world frame).

        :param position: ``(3,)`` m
        :param quaternion_xyzw: ``(4,)`` orientation ``x, y, z, w``; normalised if not unit
        :returns: a note string when the quaternion was normalised, else None
        :raises ValueError: non-finite values, wrong lengths or a zero quaternion
        """
        p = np.asarray(position, dtype=float).reshape(-1)
        q = np.asarray(quaternion_xyzw, dtype=float).reshape(-1)
        if p.shape != (3,) or q.shape != (4,):
            raise ValueError('goal needs a 3-vector position and a 4-vector quaternion')
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
            raise ValueError('goal pose is not finite')
        n = float(np.linalg.norm(q))
        if n < 1e-9:
            raise ValueError('goal quaternion is zero')
        note = None
        if abs(n - 1.0) > 1e-6:
            note = f'goal quaternion had norm {n:.6g}; normalised'
        self.goal_position = p
        self.goal_quaternion = q / n
        self.goal_rotation = quat_to_matrix(self.goal_quaternion)
        pos_t = torch.as_tensor(p, **self._opts)
        rot_t = torch.as_tensor(self.goal_rotation, **self._opts)
        for term in self.terms:
            term.set_goal(pos_t, rot_t)
        self.parked = False
        return note

    def set_state(self, state):
        """Set the measured state the next :meth:`optimize` plans from.

        :param state: :class:`~hmppi_ros.core.types.RobotState`; ``base`` is required on the
            mobile base
        :raises ValueError: wrong shapes, non-finite values or a missing base pose
        """
        q = np.asarray(state.q, dtype=float).reshape(-1)
        qd = np.asarray(state.qd, dtype=float).reshape(-1)
        if q.shape != (7,) or qd.shape != (7,):
            raise ValueError('state needs 7 joint positions and velocities')
        base = None
        if self.mobile:
            if state.base is None:
                raise ValueError('the mobile planner needs the base pose')
            base = np.asarray(state.base, dtype=float).reshape(-1)
            if base.shape != (3,):
                raise ValueError('base pose must be x, y, yaw')
        for v in (q, qd) + ((base,) if base is not None else ()):
            if not np.all(np.isfinite(v)):
                raise ValueError('state is not finite')
        self.state = state
        self._q0 = torch.as_tensor(q, **self._opts)
        self._qd0 = torch.as_tensor(qd, **self._opts)
        self._base0 = None if base is None else torch.as_tensor(base, **self._opts)

    # ------------------------------------------------------------------ hot path

    def _shift(self, elapsed):
        """Move the warm start forward by ``elapsed`` seconds on the (non-uniform) time grid.

        Each new step takes the old action in force at its midpoint plus ``elapsed``; past the
        horizon the last action repeats (STORM's ``base_action: repeat``). Unlike STORM's index
        roll this is exact on the non-uniform part of the grid too.

        :param elapsed: seconds since the previous call
        """
        if elapsed <= 0.0:
            return
        idx = np.searchsorted(self.knot_times[1:], self._mid + elapsed, side='right')
        idx = np.minimum(idx, self.horizon - 1)
        if np.array_equal(idx, np.arange(self.horizon)):
            return
        index = torch.as_tensor(idx, device=self.device)
        self.mean = self.mean[:, index]
        self.best = self.best[:, index]
        if self.update_cov:
            self.std = self.std[:, index]

    def _sample(self):
        """Fill the joint-major sample buffer ``(A, K, H)`` and clamp it to the bounds."""
        a = self.actions
        s = self._noise_start
        a[:, 0] = self.mean
        a[:, 1] = self.best
        a[:, 2:s] = 0.0
        torch.addcmul(self.mean[:, None], self.noise.next(), self.std[:, None], out=a[:, s:])
        for start, stop, b in self._bound_runs:
            a[start:stop].clamp_(-b, b)
        return a

    def rollout_costs(self, actions):
        """Roll out joint-major action sequences and return the per-step costs.

        :param actions: ``(A, K, H)`` contiguous actions
        :returns: ``(costs (K, H), rollout)``
        """
        rollout = self.integrator.rollout(self._q0, self._qd0, actions.permute(1, 2, 0),
                                          self._base0)
        if self.needs_ee:
            base = None if rollout.base is None else joint_major_rows(rollout.base)
            rollout.ee = self._fk(joint_major_rows(rollout.q), base)
        return total_cost(self.terms, rollout), rollout

    def optimize(self):
        """Run one MPPI iteration from the last :meth:`set_state` and return the plan.

        :returns: :class:`Plan`
        :raises RuntimeError: before the first :meth:`set_state`
        """
        if self.state is None:
            raise RuntimeError('set_state() must be called before optimize()')
        start = time.perf_counter()
        now = float(self.state.time)
        elapsed = 0.0 if self._last_time is None else now - self._last_time
        self._shift(elapsed)
        self._last_time = now

        if self.park_radius > 0.0:
            self._update_parking()
        actions = self._sample()
        if self.parked:
            actions[7:] = 0.0
        costs, _ = self.rollout_costs(actions)
        total = costs @ self.gamma                       # eq. 19: sum_h gamma^h c_h, (K,)
        w = torch.softmax(-total / self.beta, dim=0)     # eq. 27 (normalised)
        best = int(torch.argmax(w))
        weighted = torch.matmul(w, actions)              # (A, H): sum_i w_i u_i
        self.mean = (1.0 - self.alpha_mu) * self.mean + self.alpha_mu * weighted   # eq. 25
        if self.update_cov:                              # eq. 26, diagonal per step
            d = actions - self.mean[:, None]
            var = torch.matmul(w, d * d)
            var = (1.0 - self.alpha_sigma) * self.std * self.std + self.alpha_sigma * var
            self.std = var.sqrt().clamp_(min=self.min_std)
        self.best = actions[:, best].clone()

        reference, command = self._outputs(now)
        info = {
            'cost': float(total[best]),
            'mean_cost': float(total[0]),
            'ess': float(1.0 / (w * w).sum()),
            'best_index': best,
            'shift_s': elapsed,
            'base_parked': self.parked,
            'compute_ms': (time.perf_counter() - start) * 1e3,
        }
        command.info = dict(info)
        return Plan(reference=reference, command=command, info=info)

    def _update_parking(self):
        """Park the base when the hand is near the goal; release it when it strays (hysteresis).

        Parked, every sample (and so the mean and the reference) has zero base velocity.
        """
        pos, rot = self.goal_error(self.state)
        if not self.parked and pos < self.park_radius and rot < self.park_rot:
            self.parked = True
            self.mean[7:] = 0.0
            self.best[7:] = 0.0
        elif self.parked and pos > self.release_radius:
            self.parked = False

    def _outputs(self, now):
        """Roll out the updated mean into the reference and the first-step command.

        :param now: the state's time, s
        :returns: ``(Reference, ControlCommand)``
        """
        mean = self.mean
        r = self.integrator.rollout(self._q0, self._qd0, mean.T[None], self._base0)
        q0 = self.state_array(self._q0)
        qd0 = self.state_array(self._qd0)
        q = np.vstack([q0, r.q[0].cpu().numpy()]).astype(float)
        qd = np.vstack([qd0, r.qd[0].cpu().numpy()]).astype(float)
        acts = mean.T.cpu().numpy().astype(float)            # (H, A)
        qdd = np.vstack([acts[:, :7], np.zeros((1, 7))])     # nothing is planned past H
        base = base_vel = None
        twist = np.zeros(3)
        if self.mobile:
            base = np.vstack([self.state_array(self._base0), r.base[0].cpu().numpy()])
            base_vel = np.vstack([acts[:, 7:10], np.zeros((1, 3))])
            twist = acts[0, 7:10].copy()
        reference = Reference(times=now + self.knot_times, q=q, qd=qd, qdd=qdd, base=base,
                              base_vel=base_vel)
        # The single-level command is held for one planner period (as STORM integrates its
        # first action over control_dt = its own period): the planned state one period ahead
        # and the mean acceleration that gets there, so a zero-order hold of eq. 1 over the
        # period matches the plan instead of aiming 0.02 s ahead for the whole period.
        q_des, qd_des, _, _ = reference.sample(now + self.command_period)
        span = min(self.command_period, float(self.knot_times[-1]))
        command = ControlCommand(qdd=(qd_des - qd0) / span, q_des=q_des.copy(),
                                 qd_des=qd_des.copy(), base_twist=twist)
        return reference, command

    @staticmethod
    def state_array(t):
        """Return a tensor as a float64 numpy array.

        :param t: tensor
        """
        return t.detach().cpu().numpy().astype(float)

    # ------------------------------------------------------------------ diagnostics

    def goal_error(self, state):
        """End-effector distance to the goal for a state.

        :param state: :class:`~hmppi_ros.core.types.RobotState`
        :returns: ``(position_error_m, orientation_error_rad)`` (geodesic angle)
        """
        q = torch.as_tensor(np.asarray(state.q, dtype=float).reshape(1, 7), **self._opts)
        base = None
        if self.mobile:
            base = torch.as_tensor(np.asarray(state.base, dtype=float).reshape(1, 3),
                                   **self._opts)
        pos, rot = self.kinematics.forward(q, base)
        pos = pos[0].cpu().numpy().astype(float)
        rot = rot[0].cpu().numpy().astype(float)
        c = (np.trace(self.goal_rotation.T @ rot) - 1.0) / 2.0
        return (float(np.linalg.norm(pos - self.goal_position)),
                float(math.acos(min(1.0, max(-1.0, c)))))
