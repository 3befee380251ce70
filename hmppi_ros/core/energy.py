"""Energy-MPPI: the low-level tracking controller of the hierarchy (report section III.C).

The reference trajectory from the planner becomes a polyline in joint space (plus ``x, y, yaw``
of the base when mobile); its potential field (eq. 28-31) is the cost term ``energy``,
:class:`~hmppi_ros.core.costs.energy.EnergyCost` (re-exported here).

The controller samples ``K`` joint-acceleration sequences (and base twists when mobile) of ``H``
steps around a warm-started mean and runs them through the shared MPPI core
(:class:`~hmppi_ros.core.mppi.MPPI`: bounds, the one integrator, the cost sum, softmax with
temperature ``lambda``, the mean blend, the time shift and the non-finite guard). What is the
controller's own stays here: Gaussian noise, the desired state of eq. 1's PD part (integrated
from the previous desired state and blended towards the measurement), the yaw branch of the
mobile base and the smoothing of the base command (see :class:`EnergyController`).
"""

import math
import time

import numpy as np
import torch

from .config import robot_of
from .costs import EnergyCost  # noqa: F401 re-export (the term lives in costs.energy)
from .mppi import action_std_and_bounds, MPPI
from .rotations import quat_to_matrix, wrap_angle  # noqa: F401 wrap_angle re-export
from .types import ControlCommand, Reference


class EnergyController(MPPI):
    """Energy-MPPI tracking controller (report section III.C) with the eq. 1 desired state.

    Each :meth:`step` samples ``K`` action sequences of ``H`` steps,
    ``u = clip(mu + eps, -u_max, u_max)`` with ``eps ~ N(0, diag(sigma^2))`` (sample 0 is the
    mean itself), rolls them out with the core's integrator (semi-implicit Euler, sample-major
    prefix sums at this short horizon) from the measured state, weights them with
    ``w_k = softmax(-S_k / lambda)`` and blends the weighted mean into the warm-started mean,
    ``mu <- (1 - alpha_mu) mu + alpha_mu sum_k w_k u_k`` (:class:`~hmppi_ros.core.mppi.MPPI`).
    The first action is the command; the mean is then shifted by the time that passes until
    the next step.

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
        robot = robot_of(cfg)
        n = robot.n_joints
        self.K = int(cfg.num_samples)
        self.H = int(cfg.horizon)
        std, bounds = action_std_and_bounds(cfg, robot)
        super().__init__(cfg, robot, np.full(self.H, float(cfg.dt)), bounds,
                         shift='interpolate', layout='sample')
        self.nu = self.n_act
        self.period = 1.0 / float(cfg.rate)
        self.energy = next((t for t in self.terms if isinstance(t, EnergyCost)), None)
        # Sampling std (A,); the noise is drawn (K, H, A), the layout of the sample buffer.
        self.noise_std = torch.as_tensor(std, **self._opts)
        self._noise = torch.empty(self.K, self.H, self.nu, **self._opts)
        self._gen = torch.Generator(device=self.device)
        self._qd_max = np.asarray(robot.qd_max, dtype=np.float64)
        self._base_acc = np.asarray(getattr(cfg, 'base_max_acceleration', [np.inf] * 3), float)
        self._yaw_index = n + 2            # yaw of the base in the reference knots
        # The measured state goes to a tensor through numpy's cast (the same rounding as
        # torch's) and a zero-copy wrap: ~1.5 us against ~4.5 us for torch.as_tensor.
        self._np_dtype = np.float32 if self.dtype == torch.float32 else np.float64
        self._host = self.device.type == 'cpu'
        self._horizon_s = self.H * float(cfg.dt)
        self.reset()

    # ----------------------------------------------------------------------------------------
    def reset(self):
        """Forget the mean, the desired state and the reference; reseed the noise."""
        self._gen.manual_seed(int(self.cfg.seed))
        self.reset_warm_start()
        self.reference = None
        self._last_time = None
        self._q_des = None
        self._qd_des = None
        self._qdd_prev = np.zeros(self.n_joints)
        self._yaw = None
        self._twist = np.zeros(3)
        self._base_static = True

    def set_reference(self, ref):
        """Track a new reference (only its geometry and velocities matter, not its times).

        :param ref: :class:`~hmppi_ros.core.types.Reference`
        :raises ValueError: mobile robot without base knots, bad shapes, non-finite values
        """
        n = self.n_joints
        q = np.asarray(ref.q, dtype=np.float64)
        qd = np.asarray(ref.qd, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != n or len(q) == 0 or qd.shape != q.shape:
            raise ValueError(f'reference q and qd must be (N, {n}), got {q.shape}, {qd.shape}')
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
        p = torch.as_tensor(np.asarray(position, float), **self._opts)
        r = torch.as_tensor(quat_to_matrix(quaternion_xyzw), **self._opts)
        self.costs.set_goal(p, r)

    # ----------------------------------------------------------------------------------------
    def _elapsed(self, t):
        """Time since the previous step; the nominal period on the first call."""
        if self._last_time is None:
            return self.period
        return min(max(t - self._last_time, 0.0), self._horizon_s)

    def _measured_yaw(self, yaw):
        """Continue the measured yaw on one 2*pi branch across steps.

        The first measurement takes the branch of the reference's first knot, so a heading
        published as -3.1 rad is not chased through a full turn to a knot at +3.1 rad.
        """
        if self._yaw is None:
            if self.energy is not None and self.energy.knots is not None:
                ref = float(self.energy.knots[0, self._yaw_index])
                self._yaw = ref + float(wrap_angle(yaw - ref))
            else:
                self._yaw = float(yaw)
        else:
            self._yaw += float(wrap_angle(yaw - self._yaw))
        return self._yaw

    def step(self, state):
        """Run one MPPI iteration from the measured state.

        Without a reference the controller holds the first state it sees (a one-knot
        reference).

        :param state: :class:`~hmppi_ros.core.types.RobotState`
        :returns: :class:`~hmppi_ros.core.types.ControlCommand`; ``info`` holds ``cost``
            (lowest sample cost), ``ess`` (effective sample size ``1 / sum w^2``),
            ``compute_ms`` and the core's guard counts ``nonfinite_samples`` and
            ``nonfinite_resets``
        :raises ValueError: a state of the wrong size or with non-finite values, or a mobile
            state without the base pose
        """
        if torch.is_inference_mode_enabled():      # the caller's mode: no context to enter
            return self._step(state, time.perf_counter())
        with torch.inference_mode():
            return self._step(state, time.perf_counter())

    def _step(self, state, t_start):
        """:meth:`step` under inference mode; ``t_start`` is its ``perf_counter`` start."""
        n = self.n_joints
        q_meas = np.asarray(state.q, dtype=np.float64)
        qd_meas = np.asarray(state.qd, dtype=np.float64)
        if len(q_meas) != n or len(qd_meas) != n:
            raise ValueError(f'state needs {n} joint positions and velocities')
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
        x = np.concatenate([q_meas, qd_meas, base_meas] if self.mobile else [q_meas, qd_meas])
        if not math.isfinite(x @ x):       # one dot product: any NaN or inf (or > 1e154)
            raise ValueError('state is not finite')
        if self.reference is None:
            z = np.zeros((1, n))
            self.set_reference(Reference(
                np.array([state.time]), q_meas[None], z, z,
                base_meas[None] if self.mobile else None,
                np.zeros((1, 3)) if self.mobile else None))
        elapsed = self._elapsed(state.time)
        if self._last_time is not None:
            self.shift(elapsed)

        # One host-to-tensor conversion for the whole measured state.
        if self._host:
            x0 = torch.from_numpy(x.astype(self._np_dtype))
        else:
            x0 = torch.as_tensor(x, **self._opts)
        q0, qd0 = x0[:n], x0[n:2 * n]
        base0 = x0[2 * n:] if self.mobile else None
        # Gaussian samples (K, H, A) around the (H, A) mean; sample 0 is the mean itself.
        noise = self._noise.normal_(generator=self._gen)
        noise[0].zero_()
        actions = self.clamp_(torch.addcmul(self.mean, noise, self.noise_std,
                                            out=self.actions))
        costs, _ = self.evaluate(actions, q0, qd0, base0)
        up = self.update(actions, costs)
        u0 = self.mean[0].numpy() if self._host else self.mean[0].cpu().numpy()
        u0 = u0.astype(np.float64)

        qdd = u0[:n]
        q_des, qd_des = self._desired(q_meas, qd_meas, elapsed)
        self._qdd_prev = qdd
        self._last_time = float(state.time)
        base_twist = self._base_command(u0[n:], elapsed) if self.mobile else np.zeros(3)
        info = {'cost': up.min_cost, 'ess': up.ess, 'nonfinite_resets': self.nonfinite_resets,
                'nonfinite_samples': up.nonfinite_samples,
                'compute_ms': (time.perf_counter() - t_start) * 1e3}
        return ControlCommand(qdd.copy(), q_des, qd_des, base_twist, info)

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
        n = self.n_joints
        if self._base_static:
            self.mean[:, n:] = 0.0
        self.mean[0, n:] = torch.as_tensor(out, **self._opts)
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
            # np.minimum / np.maximum rather than np.clip: the same numbers at a third of the
            # per-call overhead on 7-vectors.
            a = self._qdd_prev
            q_des = self._q_des + self._qd_des * elapsed + 0.5 * a * elapsed * elapsed
            qd_des = self._qd_des + a * elapsed
            b = float(self.cfg.desired_blend)
            q_des = (1.0 - b) * q_des + b * q
            qd_des = (1.0 - b) * qd_des + b * qd
            gap = float(self.cfg.desired_max_error)
            q_des = q + np.minimum(np.maximum(q_des - q, -gap), gap)
            qd_des = np.minimum(np.maximum(qd_des, -self._qd_max), self._qd_max)
        self._q_des, self._qd_des = q_des, qd_des
        return q_des.copy(), qd_des.copy()

    def distance_to_reference(self, q, base=None):
        """Offset of a state from its nearest point on the reference polyline (diagnostics).

        :param q: ``(n,)`` joint positions, rad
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
            xt = torch.as_tensor(x[None], **self._opts)
            return (xt - self.energy.terms(xt)['nearest'])[0].cpu().numpy().astype(np.float64)
