"""STORM-style MPPI planner, the slow level of the hierarchy (report eq. 18-27).

One :meth:`StormPlanner.optimize` call is one MPPI iteration, as STORM runs it
(``n_iters: 1``, hot-started), on the shared core (:class:`~hmppi_ros.core.mppi.MPPI`):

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
   when ``update_cov``, the per-step diagonal covariance (eq. 26); non-finite costs are
   guarded in the core.

Steps 1, 3, 4 and 5 are the core's; this module keeps what is the planner's own: the Halton
knot noise and the sample layout of step 2, the previous best, parking, and the outputs. The
result is the mean's rollout as a time-stamped reference from the current state (for the
tracking controller) and its first planner period as a command (for the single-level baseline).

Ours, beyond STORM (each measured in closed loop, see the tests): the noise library comes in
equal groups at several std scales (``noise_scales``; one scale reached 1 of 20 goals, three
reach all of them); on the mobile base a third of the samples perturb only the arm and a third
only the base (``split_noise``), and the base parks once the hand is within
``base_park_radius`` of the goal so the arm alone holds it. Holding (``hold_position_weight``
> 0, issue 15, docs/holding.md): once the hand is within ``hold_radius`` of the goal, every
rollout step also costs ``hold_position_weight * |p_hand - p_goal|`` and the first coasting
samples brake the measured joint velocity to rest (:attr:`StormPlanner.BRAKE_TIMES`), until the
hand strays beyond ``hold_release_radius``: a coasting mean kept the arm's arrival velocity in a
self-motion that turns the hand, and the pose cone traded millimetres of position for it.
The action is the joint acceleration, plus the base twist ``vx, vy, w`` (base frame) on the
mobile base, so the state is ``[theta, theta_dot, x, y, yaw]`` (eq. 2-3).
"""

from dataclasses import dataclass, field
import time

import numpy as np
import torch

from .config import robot_of
from .dynamics import time_grid
from .mppi import action_std_and_bounds, MPPI
from .rotations import quat_to_matrix, rotation_angle
from .sampling import KnotNoise
from .tracking import held_command
from .types import ControlCommand, Reference


@dataclass
class Plan:
    """Output of one planner iteration.

    :param reference: the mean rollout, ``H + 1`` knots from the state's time
    :param command: the plan over one planner period, ``1 / rate``: the planned state one
        period ahead and the mean acceleration to it (single-level baseline)
    :param info: diagnostics: ``cost`` (best sampled discounted cost), ``mean_cost`` (that of
        the incoming mean), ``ess`` (effective sample size ``1 / sum w^2``), ``compute_ms``,
        ``temperature`` (beta after this step's ESS adaptation), ``best_index``, ``shift_s``,
        ``base_parked``, ``holding`` (the hold mode), ``cost_terms`` (each term's share of the
        best sample's discounted cost, name -> float, summing to 1), ``nonfinite_samples``
        and ``nonfinite_resets`` (the core's guard)
    """

    reference: Reference
    command: ControlCommand
    info: dict = field(default_factory=dict)


class StormPlanner(MPPI):
    """STORM-MPPI over joint accelerations (and base twists), eq. 18-27.

    Symbols: ``K`` = ``num_samples``, ``H`` = ``horizon``, ``beta`` (= eq. 18's ``lambda``) =
    ``temperature``, ``gamma`` = ``discount`` (eq. 19/27), ``alpha_mu`` / ``alpha_sigma`` =
    ``step_size_mean`` / ``step_size_cov`` (eq. 25/26). Every branch (fixed or mobile base,
    which cost terms, covariance adaptation) is resolved here; :meth:`optimize` has no Python
    loop over samples or steps. The robot (joint count, limits, arm mount) is the
    description the config names (``cfg.robot``).

    :param cfg: :class:`~hmppi_ros.core.config.PlannerConfig`
    """

    #: Holding: braking times (s) of the samples that replace the first coasting ones.
    BRAKE_TIMES = (0.1, 0.2, 0.3, 0.5, 0.8)

    def __init__(self, cfg):
        robot = robot_of(cfg)
        n, mobile = robot.n_joints, robot.mobile
        num_samples = int(cfg.num_samples)
        self.num_zero = int(cfg.num_zero_samples)
        n_noise = num_samples - 2 - self.num_zero
        if n_noise < 1:
            raise ValueError(f'num_samples ({num_samples}) must exceed num_zero_samples '
                             f'+ 2 (the mean and the previous best)')
        horizon = int(cfg.horizon)
        std, bounds = action_std_and_bounds(cfg, robot)
        std = np.repeat(np.asarray(std, dtype=float)[:, None], horizon, axis=1)
        super().__init__(cfg, robot, time_grid(cfg), bounds, discount=cfg.discount,
                         shift='hold', std=std, update_cov=cfg.update_cov,
                         step_size_cov=cfg.step_size_cov, min_std=cfg.min_std,
                         kinematics=True, compile_fk=cfg.compile, keep_rollouts=True)
        self.command_period = 1.0 / float(cfg.rate)
        self.noise = KnotNoise(n_noise, self.horizon, self.n_act, cfg.num_knots, seed=cfg.seed,
                               banks=cfg.noise_banks, scales=cfg.noise_scales, **self._opts)
        if mobile and cfg.split_noise:
            # Whole-body samples alone let the base random-walk: the near-greedy pick is made
            # on the arm's effect, and the winner's base noise rides along unselected. So a
            # third of the samples perturb only the arm and a third only the base (interleaved
            # so every std group has all three kinds); the rest perturb both.
            lib = self.noise.library
            lib[:, n:, 0::3] = 0.0
            lib[:, :n, 1::3] = 0.0
        self._noise_start = 2 + self.num_zero
        # Parking (ours): inside park_radius the arm alone holds the goal; near-greedy whole-
        # body samples otherwise keep nudging the base, whose velocity action moves the hand
        # ten times more per step than the arm's finest acceleration noise.
        self.park_radius = float(cfg.base_park_radius) if mobile else 0.0
        self.release_radius = max(float(cfg.base_release_radius), self.park_radius)
        self.park_rot = 2.0 * float(cfg.goal_orientation_tolerance)
        # Holding (ours, issue 15): near the goal the position cone of the pose term trades
        # against the orientation and posture terms, so the planner moved the hand off a
        # reached goal by up to centimetres while it refined them. Holding adds a steep
        # hand-to-goal cost on every step (entered near the goal, left beyond the release
        # radius).
        self.hold_weight = float(cfg.hold_position_weight)
        if any(getattr(t, 'name', '') == 'wipe_path' for t in self.terms):
            self.hold_weight = 0.0   # a wipe's goal is a placeholder; its path term leads
        self.hold_radius = float(cfg.hold_radius)
        self.hold_release = max(float(cfg.hold_release_radius), self.hold_radius)
        # Entered within the orientation tolerance itself: the hold term slows the orientation's
        # convergence, and entered at twice it (as parking) 2 of 10 closed-loop goals stayed
        # just outside the tolerance.
        self.hold_rot = float(cfg.goal_orientation_tolerance)
        self.holding = False
        if self.hold_weight > 0.0 and not self.needs_ee:
            raise ValueError('hold_position_weight needs a cost term on the hand (pose)')
        # Holding also replaces coasting samples with braking ones: a coasting mean keeps the
        # arm's arrival velocity, and a self-motion that leaves the hand point in place (it
        # turns the hand) wins over every noisy sample, all of which move the hand. Braking
        # at a constant rate to rest after T s, on all joints in proportion to their velocity,
        # retraces that motion's direction, so it stops it without moving the hand. Row i of
        # the profile is the fraction of 1/T of step h spent before T_i.
        knots = np.asarray(self.knot_times, dtype=float)
        times = np.asarray(self.BRAKE_TIMES[:self.num_zero], dtype=float)
        before = np.minimum(knots[None, 1:], times[:, None]) - np.minimum(knots[None, :-1],
                                                                            times[:, None])
        before[before < 1e-9] = 0.0                 # knot times in float: no 1e-15 residue
        prof = before / np.diff(knots)[None, :] / times[:, None]
        self._brake_profile = torch.as_tensor(prof, **self._opts)          # (B, H)
        # ESS-targeted temperature (ours, issue 17): 0 keeps beta fixed.
        self.beta0 = self.beta
        self.ess_target = float(cfg.ess_target)
        self.ess_gain = float(cfg.ess_gain)
        self.beta_lo, self.beta_hi = sorted(float(b) for b in cfg.temperature_range)
        self.state = None
        self.reset()
        self.set_goal(cfg.goal_position, cfg.goal_orientation)

    # ------------------------------------------------------------------ inputs

    def reset(self):
        """Forget the warm start: zero mean and best sequences, initial covariance."""
        self.reset_warm_start()
        self.noise.reset()
        self._last_time = None
        self.parked = False
        self.holding = False
        self.set_temperature(self.beta0 if hasattr(self, 'beta0') else self.beta)

    def set_temperature(self, beta):
        """Set the softmax temperature ``beta`` of eq. 27 (the core's scalar and 0-dim copy).

        :param beta: temperature, > 0
        """
        self.beta = float(beta)
        self._neg_beta.fill_(-self.beta)

    def _adapt_temperature(self, ess):
        """Move ``beta`` towards the ESS target: ``beta *= (target / ess)^gain``, bounded.

        A step whose ESS is below the target (a few samples dominate) raises the temperature
        for the next one, a flat one lowers it; the factor per step is limited to 0.5..2 and
        ``beta`` to ``temperature_range``. Far from the goal the costs spread widely and beta
        grows (a smooth average of many samples); near it they spread little and beta
        shrinks, so the fine convergence stays sharp.

        :param ess: this step's effective sample size
        """
        if ess <= 0.0:
            return
        f = min(max((self.ess_target / ess) ** self.ess_gain, 0.5), 2.0)
        self.set_temperature(min(max(self.beta * f, self.beta_lo), self.beta_hi))

    def reset_warm_start(self):
        """Zero the mean and the previous best; restore the initial std (core hook)."""
        super().reset_warm_start()
        self.best = torch.zeros_like(self.mean)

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
        self.costs.set_goal(torch.as_tensor(p, **self._opts),
                            torch.as_tensor(self.goal_rotation, **self._opts))
        self.parked = False
        self.holding = False
        self._goal_p = torch.as_tensor(p, **self._opts).reshape(3, 1)
        return note

    def set_state(self, state):
        """Set the measured state the next :meth:`optimize` plans from.

        :param state: :class:`~hmppi_ros.core.types.RobotState`; ``base`` is required on the
            mobile base
        :raises ValueError: wrong shapes, non-finite values or a missing base pose
        """
        n = self.n_joints
        q = np.asarray(state.q, dtype=float).reshape(-1)
        qd = np.asarray(state.qd, dtype=float).reshape(-1)
        if q.shape != (n,) or qd.shape != (n,):
            raise ValueError(f'state needs {n} joint positions and velocities')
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
        """Move the warm start (mean, best, and std when adapted) forward by ``elapsed`` s.

        :param elapsed: seconds since the previous call
        """
        op = self.shift(elapsed)
        self.best = self.time_shift.apply(op, self.best)

    def _sample(self):
        """Fill the joint-major sample buffer ``(A, K, H)`` and clamp it to the bounds."""
        a = self.actions
        s = self._noise_start
        a[:, 0] = self.mean
        a[:, 1] = self.best
        a[:, 2:s] = 0.0
        if self.holding and self.num_zero:
            b = self._brake_profile.shape[0]
            torch.mul(self._brake_profile[None], -self._qd0[:, None, None],
                      out=a[:self.n_joints, 2:2 + b])
        torch.addcmul(self.mean[:, None], self.noise.next(), self.std[:, None], out=a[:, s:])
        return self.clamp_(a)

    def rollout_costs(self, actions):
        """Roll out joint-major action sequences from the last state; return per-step costs.

        :param actions: ``(A, K, H)`` contiguous actions
        :returns: ``(costs (K, H), rollout)``; while holding, the costs include the hold term
        """
        costs, rollout = self.evaluate(actions, self._q0, self._qd0, self._base0)
        if self.holding:
            d = rollout.ee.p - self._goal_p                      # (3, K*H), sample-major
            dist = (d * d).sum(0).sqrt_().view(costs.shape)
            costs.add_(dist, alpha=self.hold_weight)
        return costs, rollout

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

        if self.park_radius > 0.0 or self.hold_weight > 0.0:
            self._update_modes()
        actions = self._sample()
        if self.parked:
            actions[self.n_joints:] = 0.0
        costs, _ = self.rollout_costs(actions)
        up = self.update(actions, costs)
        if self.ess_target > 0.0:
            self._adapt_temperature(up.ess)
        if up.reset:
            best, cost, mean_cost, shares = 0, up.min_cost, float(up.total[0]), {}
        else:
            best = int(torch.argmax(up.weights))
            self.best = actions[:, best].clone()
            cost, mean_cost = float(up.total[best]), float(up.total[0])
            shares = self.costs.shares(best, self.gamma)

        reference, command = self._outputs(now)
        info = {
            'cost': cost,
            'mean_cost': mean_cost,
            'ess': up.ess,
            'temperature': self.beta,
            'best_index': best,
            'shift_s': elapsed,
            'base_parked': self.parked,
            'holding': self.holding,
            'cost_terms': shares,
            **self.guard_info(up),
            'compute_ms': (time.perf_counter() - start) * 1e3,
        }
        command.info = dict(info)
        return Plan(reference=reference, command=command, info=info)

    def _update_modes(self):
        """Update holding and parking from one hand-to-goal error of the current state."""
        pos, rot = self.goal_error(self.state)
        if self.hold_weight > 0.0:
            self._update_holding(pos, rot)
        if self.park_radius > 0.0:
            self._update_parking(pos, rot)

    def _update_holding(self, pos, rot):
        """Start holding near the goal; stop when the hand strays beyond the release radius.

        :param pos: hand-to-goal distance, m
        :param rot: orientation error, rad
        """
        if not self.holding and pos < self.hold_radius and rot < self.hold_rot:
            self.holding = True
        elif self.holding and pos > self.hold_release:
            self.holding = False

    def _update_parking(self, pos, rot):
        """Park the base when the hand is near the goal; release it when it strays (hysteresis).

        Parked, every sample (and so the mean and the reference) has zero base velocity.

        :param pos: hand-to-goal distance, m
        :param rot: orientation error, rad
        """
        n = self.n_joints
        if not self.parked and pos < self.park_radius and rot < self.park_rot:
            self.parked = True
            self.mean[n:] = 0.0
            self.best[n:] = 0.0
        elif self.parked and pos > self.release_radius:
            self.parked = False

    def _outputs(self, now):
        """Roll out the updated mean into the reference and the first-step command.

        :param now: the state's time, s
        :returns: ``(Reference, ControlCommand)``
        """
        n = self.n_joints
        mean = self.mean
        r = self.integrator.rollout(self._q0, self._qd0, mean.T[None], self._base0)
        q0 = self.state_array(self._q0)
        qd0 = self.state_array(self._qd0)
        q = np.vstack([q0, r.q[0].cpu().numpy()]).astype(float)
        qd = np.vstack([qd0, r.qd[0].cpu().numpy()]).astype(float)
        acts = mean.T.cpu().numpy().astype(float)            # (H, A)
        qdd = np.vstack([acts[:, :n], np.zeros((1, n))])     # nothing is planned past H
        base = base_vel = None
        twist = np.zeros(3)
        if self.mobile:
            base = np.vstack([self.state_array(self._base0), r.base[0].cpu().numpy()])
            base_vel = np.vstack([acts[:, n:], np.zeros((1, self.n_act - n))])
            twist = acts[0, n:].copy()
        reference = Reference(times=now + self.knot_times, q=q, qd=qd, qdd=qdd, base=base,
                              base_vel=base_vel)
        # The single-level command is held for one planner period (the report's STORM
        # baseline): eq. 1's desired state is the plan at the time the torque is applied and the
        # feed-forward the mean planned acceleration over the hold (core/tracking.py), so the
        # planned motion is applied once (issue 10: the state one period ahead as well counted
        # it twice).
        command = held_command(reference, now, self.command_period)
        command.base_twist = twist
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
        q = torch.as_tensor(np.asarray(state.q, dtype=float).reshape(1, self.n_joints),
                            **self._opts)
        base = None
        if self.mobile:
            base = torch.as_tensor(np.asarray(state.base, dtype=float).reshape(1, 3),
                                   **self._opts)
        pos, rot = self.kinematics.forward(q, base)
        pos = pos[0].cpu().numpy().astype(float)
        rot = rot[0].cpu().numpy().astype(float)
        return (float(np.linalg.norm(pos - self.goal_position)),
                rotation_angle(self.goal_rotation, rot))

    def rollout_sample(self, n):
        """Hand paths and costs of ``n`` of the last iteration's rollouts (for the viewer).

        Computed only when called, from the rollout the last :meth:`optimize` kept by
        reference (its forward kinematics reused): ``optimize`` itself does no extra work.

        :param n: number of rollouts wanted (clipped to ``1..K``), evenly spaced over the
            sample index (sample 0 is the incoming mean)
        :returns: ``(hand_positions (n, H + 1, 3), costs (n,))`` numpy float64, world frame,
            m; ``costs`` are the discounted totals ``S_k`` of eq. 19
        :raises RuntimeError: before the first :meth:`optimize`
        """
        return self.sample_hands(n)
