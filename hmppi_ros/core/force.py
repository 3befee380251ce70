"""Force-attending manipulation: a hybrid force/motion law for eq. 1 and a stroke cost term.

The design (docs/force.md; issue 12) splits the work by level, as the report splits reaching:

- **Planner** (STORM, 10 Hz): plans the stroke *on* the surface. :class:`WipePathCost` pulls
  the hand, at every rollout step ``h``, onto the point the path reference reaches at that
  step's time, ``p(t0 + t_h)`` (not one goal for the whole horizon, so corners are seen coming),
  with the tool pointing into the surface; it can also pull a planned base along the path.
- **Controller** (Energy-MPPI, 200 Hz): tracks that reference in joint space, unchanged.
- **Eq. 1 becomes hybrid** (:class:`HybridForceLaw`): the motion command of eq. 1, ``a_m =
  qdd_d + Kp (q_d - q) + Kd (qd_d - qd)`` (MPPI acceleration plus the acceleration-space PD of
  :mod:`~hmppi_ros.core.computed_torque`), keeps every task direction of the hand except a
  small subspace ``B`` near the surface: the normal ``n`` and the tool's two tilts. There the
  law sets the task acceleration itself, dynamically consistently, and presses:

  ``tau = M a_m + J^T Lambda B (delta - B^T J a_m) + J^T [-f_cmd n; 0] + C qd + g``

  with ``J`` the 6 x n hand Jacobian, ``Lambda = (J M^-1 J^T)^-1`` the task-space inertia,
  ``delta`` the law's accelerations in ``B`` (normal damping or the descent's velocity loop;
  the tilt servo that holds the tool flat) and the feed-forward ``J^T F_d`` the issue asks for
  plus a PI on the measured normal force:

  ``f_cmd = f_sp + k_p (f_sp - f_meas) + k_i int (f_sp - f_meas) dt``

  (the integral runs only within ``integral_band`` of the set point: anti-windup).

  Gravity is in ``g(q)`` (the arm carries the hand's weight, so the force on the table is
  ``f_cmd`` at rest). Nothing is pressed open loop: before the first touch the normal loop is a
  velocity loop, ``k_v (-v_app - v_n)``, that lowers the tool at ``approach_speed`` until the
  wrist sensor reads ``touch_threshold``; then the set point ramps from the touch force to the
  task's force. If the sensed force stays below ``release_threshold`` for ``release_time`` the
  loop goes back to the slow descent, so a lost contact is found again.

The force loop runs with the controller (200 Hz, zero-order hold). With the soft tool contact
of :mod:`~hmppi_ros.sim.contact` (3e4 N/m) the contact mode is about 17 Hz, well inside it;
shared/research/force.md measured a proportional gain of 1 fine, 2 marginal, 4 unstable at that
hold (we use 0.5).

Everything here is numpy (per-tick, one state) except :class:`WipePathCost` (batched torch).
Symbols: ``f_sp`` set point, ``f_meas`` sensed normal force, ``n`` the surface normal in the
arm base frame, ``v_n`` the hand's normal velocity.
"""

import math

import numpy as np
import torch

from .config import ForceControlConfig, WipeConfig, WipePathCostConfig
from .costs import CostTerm, register_cost

__all__ = ['APPROACH', 'apply_task_settings', 'BaseServo', 'CONTACT', 'external_force',
           'ForceControlConfig', 'ForceRegulator', 'FREE', 'HybridForceLaw', 'LowPass', 'MODES',
           'ScoreLog', 'WipeConfig', 'WipeController', 'WipePathCost', 'WipePathCostConfig',
           'wipe_scores', 'WipeSession']

FREE = 'free'           # eq. 1 as it is: no force loop (moving to the hover pose)
APPROACH = 'approach'   # normal velocity loop lowering the tool until touch
CONTACT = 'contact'     # normal force loop
MODES = (FREE, APPROACH, CONTACT)


class LowPass:
    """First-order low-pass ``y += a (x - y)``, ``a = 1 - exp(-2 pi f_c dt)``; starts at the
    first sample.

    :param cutoff: f_c, Hz
    :param dt: sample period, s
    """

    def __init__(self, cutoff, dt):
        self.a = 1.0 - math.exp(-2.0 * math.pi * float(cutoff) * float(dt))
        self.y = None

    def __call__(self, x):
        """Filter one sample and return the output."""
        x = float(x)
        self.y = x if self.y is None else self.y + self.a * (x - self.y)
        return self.y

    def reset(self):
        """Forget the state."""
        self.y = None


class ForceRegulator:
    """The normal loop's mode machine and PI (free -> approach -> contact, and back).

    :meth:`update` is called once per command period with the filtered sensed force and the
    hand's normal velocity; it returns what :meth:`HybridForceLaw.torque` applies along the
    normal.

    :param cfg: :class:`ForceControlConfig`
    :param setpoint: ``f_d``, the desired normal force, N (> 0 presses on the surface)
    """

    def __init__(self, cfg, setpoint):
        self.cfg = cfg.validate()
        self.setpoint = float(setpoint)
        if not (math.isfinite(self.setpoint) and 0.0 < self.setpoint <= cfg.max_force):
            raise ValueError(f'desired force must lie in (0, {cfg.max_force}] N, got '
                             f'{setpoint!r}')
        self.reset()

    def reset(self):
        """Back to free motion, integral and timers cleared."""
        self.mode = FREE
        self.integral = 0.0
        self.touch_time = None
        self.first_touch_time = None
        self.touch_force = 0.0
        self.low_since = None
        self.f_cmd = 0.0

    def start_approach(self):
        """Switch from free motion to the descent (no-op in contact)."""
        if self.mode == FREE:
            self.mode = APPROACH

    def release(self):
        """Leave the surface: back to free motion (the end of a stroke)."""
        self.mode = FREE
        self.integral = 0.0

    def current_setpoint(self, t):
        """The ramped set point ``f_sp`` at time ``t`` (contact mode), N."""
        if self.touch_time is None:
            return self.setpoint
        ramp = self.cfg.setpoint_ramp
        a = 1.0 if ramp <= 0 else min(1.0, max(0.0, (t - self.touch_time) / ramp))
        return self.touch_force + a * (self.setpoint - self.touch_force)

    def update(self, t, f_meas, dt, touch_allowed=True):
        """Advance the mode machine and the PI by one command period.

        :param t: time, s
        :param f_meas: filtered sensed normal force on the tool, N (> 0: the surface pushes)
        :param dt: command period, s
        :param touch_allowed: a touch may be sensed now (False: the tool is known to be clear
            of the surface, so a reading above the threshold is the hand's inertia)
        :returns: ``(mode, f_cmd)``; ``f_cmd`` (N, pressing) is meaningful in contact only
        """
        cfg = self.cfg
        if self.mode == APPROACH and f_meas >= cfg.touch_threshold and touch_allowed:
            self.mode = CONTACT
            self.touch_time = t
            self.touch_force = min(float(f_meas), self.setpoint)
            if self.first_touch_time is None:
                self.first_touch_time = t
            self.integral = 0.0
            self.low_since = None
        elif self.mode == CONTACT:
            if f_meas < cfg.release_threshold:
                if self.low_since is None:
                    self.low_since = t
                elif t - self.low_since >= cfg.release_time:
                    self.mode = APPROACH     # lost the surface: find it again, slowly
                    self.integral = 0.0
                    self.touch_time = None
            else:
                self.low_since = None
        if self.mode != CONTACT:
            self.f_cmd = 0.0
            return self.mode, 0.0
        f_sp = self.current_setpoint(t)
        err = f_sp - f_meas
        lim = cfg.integral_limit
        if abs(err) < cfg.integral_band:
            self.integral = min(lim, max(-lim, self.integral + cfg.force_ki * err * dt))
        f_cmd = f_sp + cfg.force_kp * err + self.integral
        self.f_cmd = min(cfg.max_force, max(0.0, f_cmd))
        return self.mode, self.f_cmd


class HybridForceLaw:
    """Eq. 1 with gravity, hybrid: motion in every task direction but the normal, force along it.

    :param model: dynamics model with ``mass_matrix(q)``, ``bias(q, qd)`` and
        ``hand_jacobian(q) -> (J_linear (3, n), J_angular (3, n))`` in the arm base frame
        (:class:`~hmppi_ros.sim.dynamics.PyBulletDynamics`)
    :param kp: ``(n,)`` acceleration-space stiffness, 1/s^2 (``ComputedTorque.kp``)
    :param kd: ``(n,)`` acceleration-space damping, 1/s
    :param tau_max: ``(n,)`` torque limits, N*m
    :param cfg: :class:`ForceControlConfig`
    :param damping: Tikhonov term of the task-inertia inverse (near singular postures), 1
    :param period: command period, s (the descent's integral advances by it per call)
    """

    def __init__(self, model, kp, kd, tau_max, cfg, damping=1e-6, period=0.005):
        self.model = model
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)
        self.tau_max = np.asarray(tau_max, dtype=float)
        self.cfg = cfg.validate()
        self.damping = float(damping)
        self.period = float(period)
        self._behind = 0.0      # integral of the descent's velocity error, m
        self.clipped_count = 0
        self.last = {}

    def motion_acceleration(self, q, qd, q_des, qd_des, qdd_des):
        """``a_m = qdd_d + Kp (q_d - q) + Kd (qd_d - qd)``, rad/s^2.

        :param q: ``(n,)`` rad
        :param qd: ``(n,)`` rad/s
        :param q_des: ``(n,)`` rad
        :param qd_des: ``(n,)`` rad/s
        :param qdd_des: ``(n,)`` rad/s^2
        """
        return (np.asarray(qdd_des, float) + self.kp * (np.asarray(q_des, float) - q)
                + self.kd * (np.asarray(qd_des, float) - qd))

    def torque(self, q, qd, q_des, qd_des, qdd_des, mode=FREE, normal=(0.0, 0.0, 1.0),
               f_cmd=0.0, approach_speed=None, rotation=None, rotation_des=None):
        """Joint torques of the hybrid law (module docstring), clipped to ``tau_max``.

        Near the surface (``approach`` and ``contact``) the law owns a subspace of the hand's
        task space, spanned by the orthonormal columns of ``B`` (6 x k): the normal ``[n; 0]``
        and, when both rotations are given and ``tilt_bandwidth > 0``, the two tilts
        ``[0; u_1]``, ``[0; u_2]`` (``u_i`` in the surface plane). The motion command's task
        acceleration in that subspace is replaced by the law's own, ``delta``, through
        ``J^T Lambda B delta`` (dynamically consistent: the other task accelerations and the
        null space are untouched), and in contact the normal force ``-f_cmd n`` is added as
        ``J^T F``:

        - normal, approach: ``k_v (-v_app - v_n) + k_vi int (-v_app - v_n) dt`` (a guarded
          move); contact: ``-d_n v_n`` (plus the force);
        - tilts: ``u_i . (K_R e_R - D_R omega)``, ``K_R = w_R^2``, ``D_R = 2 w_R``, ``e_R`` the
          rotation vector from the hand's rotation to ``rotation_des``: the tool is held flat
          on the surface against the friction moment at the tip, which the joint-space PD
          (through the wrist's small inertia) resists only weakly.

        :param q: ``(n,)`` measured positions, rad
        :param qd: ``(n,)`` measured velocities, rad/s
        :param q_des: ``(n,)`` desired positions, rad
        :param qd_des: ``(n,)`` desired velocities, rad/s
        :param qdd_des: ``(n,)`` desired accelerations, rad/s^2
        :param mode: ``free`` (plain eq. 1), ``approach`` or ``contact``
        :param normal: ``(3,)`` unit surface normal (out of the surface) in the arm base frame
        :param f_cmd: commanded normal force in contact, N (> 0 presses)
        :param approach_speed: descent speed in approach mode, m/s (default: the config's)
        :param rotation: ``(3, 3)`` measured hand rotation in the arm base frame, or None
        :param rotation_des: ``(3, 3)`` wanted tool rotation in the arm base frame, or None
        :returns: ``(n,)`` N*m
        """
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        a_m = self.motion_acceleration(q, qd, q_des, qd_des, qdd_des)
        m = self.model.mass_matrix(q)
        tau = m @ a_m + self.model.bias(q, qd)
        info = {'mode': mode}
        if mode != APPROACH:
            self._behind = 0.0
        if mode != FREE:
            if mode not in MODES:
                raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
            cfg = self.cfg
            jl, ja = self.model.hand_jacobian(q)
            jac = np.vstack([jl, ja])                                  # (6, n)
            n = np.asarray(normal, dtype=float)
            n = n / np.linalg.norm(n)
            tilt = (rotation is not None and rotation_des is not None
                    and cfg.tilt_bandwidth > 0)
            basis = [np.concatenate([n, np.zeros(3)])]
            if tilt:
                u1 = np.cross(n, [1.0, 0.0, 0.0])
                if np.linalg.norm(u1) < 0.1:
                    u1 = np.cross(n, [0.0, 1.0, 0.0])
                u1 /= np.linalg.norm(u1)
                u2 = np.cross(n, u1)
                basis += [np.concatenate([np.zeros(3), u1]), np.concatenate([np.zeros(3), u2])]
            b = np.stack(basis, axis=1)                                # B, (6, k)
            m_inv_jt = np.linalg.solve(m, jac.T)                       # M^-1 J^T, (n, 6)
            lam_inv = jac @ m_inv_jt + self.damping * np.eye(6)
            lam_b = np.linalg.solve(lam_inv, b)                        # Lambda B, (6, k)
            xd = jac @ qd
            v_n = float(n @ xd[:3])
            delta = -(b.T @ (jac @ a_m))                               # remove the command
            if mode == APPROACH:
                v_ref = -(cfg.approach_speed if approach_speed is None
                          else float(approach_speed))
                self._behind += (v_ref - v_n) * self.period
                lim = cfg.approach_limit
                a_i = min(lim, max(-lim, cfg.approach_ki * self._behind))
                self._behind = a_i / cfg.approach_ki if cfg.approach_ki > 0 else 0.0
                delta[0] += cfg.approach_gain * (v_ref - v_n) + a_i
            else:
                delta[0] += -cfg.normal_damping * v_n
            if tilt:
                r = np.asarray(rotation, dtype=float)
                g = np.asarray(rotation_des, dtype=float)
                e_r = 0.5 * sum(np.cross(r[:, i], g[:, i]) for i in range(3))
                w = float(cfg.tilt_bandwidth)
                a_w = w * w * e_r - 2.0 * w * xd[3:]
                delta[1:] += b[3:, 1:].T @ a_w
                info['tilt_error'] = float(np.linalg.norm(e_r - n * (n @ e_r)))
            tau = tau + jac.T @ (lam_b @ delta)
            if mode == CONTACT:
                tau = tau + jac.T @ np.concatenate([-float(f_cmd) * n, np.zeros(3)])
            info.update(v_n=v_n, lambda_n=float(b[:, 0] @ lam_b[:, 0]), f_cmd=float(f_cmd))
        self.last = info
        clipped = np.clip(tau, -self.tau_max, self.tau_max)
        if np.any(clipped != tau):
            self.clipped_count += 1
        return clipped


# ------------------------------------------------------------------------------------------
# Planner cost: the stroke on the surface.

@register_cost('wipe_path')
class WipePathCost(CostTerm):
    """Per-step stroke targets for the hand (and the base), eq. 20/21 with a moving goal.

    ``c_h = weight * (xi ||p_h - p*_h|| + zeta sum_i ||c_i,h - g_i|| [+ w_b ||b_h - b*_h||
    + w_y |yaw_h - yaw*|])``: the hand position ``p_h`` at rollout step ``h`` against the path
    point at the end of that step, ``p*_h = p(t0 + t_h)`` (:meth:`set_targets`), the rotation
    columns ``c_i`` against those of the tool orientation ``g_i`` (as ``PoseCost``), and on the
    mobile base the base ``x, y`` against ``b*_h`` and its heading. Unsquared norms, as eq. 21:
    a sharp minimum the near-greedy update settles into.

    :param cfg: :class:`WipePathCostConfig`
    :param ctx: :class:`~hmppi_ros.core.costs.CostContext`
    """

    needs_ee = True

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        self.w_pos = self.weight * float(cfg.position_weight)
        self.w_rot = self.weight * float(cfg.orientation_weight)
        self.mobile = bool(ctx.mobile)
        self.w_base = self.weight * float(cfg.base_weight)
        self.w_yaw = self.weight * float(cfg.yaw_weight)
        dt = np.asarray(torch.as_tensor(ctx.dt).cpu(), dtype=float)
        #: ``(H,)`` end time of each rollout step after the plan's start, s
        self.step_times = np.cumsum(dt)
        self.horizon = len(dt)
        self.targets = None
        self.set_rotation(np.eye(3))
        self.base_targets = None

    def set_rotation(self, rotation):
        """Store the tool orientation ``R_g`` (world).

        :param rotation: ``(3, 3)``
        """
        r = self.tensor(np.asarray(rotation, dtype=float))
        self.g_cols = [r[:, i:i + 1].contiguous() for i in range(3)]

    def set_goal(self, position, rotation):
        """Planner goal interface: a fixed target for every step (a hold at ``position``).

        :param position: ``(3,)`` tensor, m, world
        :param rotation: ``(3, 3)`` tensor, world
        """
        p = np.asarray(torch.as_tensor(position).cpu(), dtype=float).reshape(3)
        self.set_targets(np.repeat(p[None], self.horizon, 0))
        self.set_rotation(np.asarray(torch.as_tensor(rotation).cpu(), dtype=float))

    def set_targets(self, points, base_points=None, base_yaw=0.0):
        """Store this plan's per-step targets.

        :param points: ``(H, 3)`` hand targets ``p*_h``, world, m
        :param base_points: ``(H, 2)`` base targets ``b*_h`` (mobile), world, m, or None
        :param base_yaw: target base heading, rad
        :raises ValueError: wrong shapes or non-finite values
        """
        p = np.asarray(points, dtype=float)
        if p.shape != (self.horizon, 3) or not np.all(np.isfinite(p)):
            raise ValueError(f'wipe_path targets must be ({self.horizon}, 3) finite, '
                             f'got {p.shape}')
        self.targets = self.tensor(p.T.copy())[:, None, :]              # (3, 1, H)
        if base_points is not None:
            b = np.asarray(base_points, dtype=float)
            if b.shape != (self.horizon, 2) or not np.all(np.isfinite(b)):
                raise ValueError(f'wipe_path base targets must be ({self.horizon}, 2)')
            self.base_targets = self.tensor(b)                           # (H, 2)
            self.base_yaw = float(base_yaw)

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``.

        :param rollout: :class:`~hmppi_ros.core.costs.Rollout` with ``ee`` frames
            (``(3, K*H)``, sample-major)
        """
        k, h = rollout.shape
        ee = rollout.ee
        d = ee.p.view(3, k, h) - self.targets
        cost = self.w_pos * (d * d).sum(0).sqrt()
        for c, g in zip((ee.x, ee.y, ee.z), self.g_cols):
            r = c - g
            cost = cost + self.w_rot * (r * r).sum(0).sqrt().view(k, h)
        if self.mobile and self.base_targets is not None:
            b = rollout.base
            db = b[..., :2] - self.base_targets
            cost = cost + self.w_base * (db * db).sum(-1).sqrt()
            cost = cost + self.w_yaw * (b[..., 2] - self.base_yaw).abs()
        return cost


# ------------------------------------------------------------------------------------------
# Mobile base during a stroke.

class BaseServo:
    """Base twist that follows the planner's base reference: feed-forward plus a P correction.

    ``v = v_ref + k R(yaw)^T (b_ref - b)`` for ``x, y`` and ``w = w_ref + k (yaw_ref - yaw)``,
    clipped to ``max_velocity`` and rate limited by ``max_acceleration`` (base frame). Used on
    the mobile base while wiping instead of the Energy-MPPI's sampled base twist: that twist is
    the softmax mean of noise whose effect on a 2-step rollout cost is tiny, so on a moving
    reference it random-walks (measured in the wipe runner: yaw drifting by 0.17 rad and the
    base bumping into the table, force ripple of +-5 N). The base is velocity-controlled
    anyway; the arm, whose rollouts start from the measured base, absorbs what is left.

    :param gain: ``k``, 1/s
    :param max_velocity: ``(3,)`` limits of ``vx, vy, w``
    :param max_acceleration: ``(3,)`` rate limits, m/s^2, m/s^2, rad/s^2
    """

    def __init__(self, gain, max_velocity, max_acceleration):
        self.gain = float(gain)
        self.v_max = np.asarray(max_velocity, dtype=float)
        self.a_max = np.asarray(max_acceleration, dtype=float)
        self.twist = np.zeros(3)

    def command(self, ref_pose, ref_twist, pose, dt):
        """Return the twist to command now.

        :param ref_pose: ``(3,)`` reference base pose ``x, y, yaw`` (world)
        :param ref_twist: ``(3,)`` reference twist ``vx, vy, w`` (base frame)
        :param pose: ``(3,)`` measured base pose
        :param dt: time since the previous command, s
        :returns: ``(3,)`` ``vx, vy, w``
        """
        yaw = float(pose[2])
        c, s = math.cos(yaw), math.sin(yaw)
        ex, ey = float(ref_pose[0] - pose[0]), float(ref_pose[1] - pose[1])
        eyaw = (float(ref_pose[2] - yaw) + math.pi) % (2 * math.pi) - math.pi
        corr = self.gain * np.array([c * ex + s * ey, -s * ex + c * ey, eyaw])
        target = np.clip(np.asarray(ref_twist, dtype=float) + corr, -self.v_max, self.v_max)
        step = self.a_max * float(dt)
        self.twist = self.twist + np.clip(target - self.twist, -step, step)
        return self.twist.copy()


# ------------------------------------------------------------------------------------------
# One wipe task's run: phases, targets, base schedule and the force loop.

PHASES = ('hover', 'descend', 'settle', 'stroke', 'done')
HOVER, DESCEND, SETTLE, STROKE, DONE = range(5)
CONTACT_FORCE = 1.0      # N: normal force that counts as contact in the scores
SUCCESS = {'force_rms_error_n': 2.0, 'contact_fraction': 0.95, 'path_rms_error_m': 0.01}
END_TOLERANCE = 0.01     # m: tool centre to path end for 'completed'


def rot_z_down(x_hint):
    """Rotation whose z column points down and whose x column follows ``x_hint`` in the plane.

    :param x_hint: ``(3,)`` world direction for the tool's x axis (projected on the plane)
    :returns: ``(3, 3)``
    """
    z = np.array([0.0, 0.0, -1.0])
    x = np.asarray(x_hint, dtype=float).copy()
    x[2] = 0.0
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def _yaw_matrix_t(yaw):
    """World-to-arm-base rotation for a base heading ``yaw`` (the transpose of R_z(yaw))."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


class WipeSession:
    """One wipe task from its start to its end: the phase machine both levels share.

    ROS-free; the lock-step runner (``experiments/wipe.py``) holds one, and on the live stack
    the controller holds the owning one (with the :class:`ForceRegulator`) while the planner
    holds a follower that copies its :meth:`state` (docs/force.md). Phases (``phase``, codes
    0-4 of :data:`PHASES`):

    0. ``hover``: the planner's target travels at ``travel_speed`` from the hand's start to
       ``hover_clearance`` above the path start; ends when the hand is there and slow (or
       after ``hover_timeout``). Eq. 1 unchanged.
    1. ``descend``: the force law's velocity loop lowers the tool (``approach_speed``, then
       ``touch_speed`` for the last ``slow_gap``); the planner's targets descend with the hand.
    2. ``settle``: from the sensed touch, the set point ramps and the reference holds the path
       start for ``settle_time``; the hand height at the touch is the surface height of every
       later target.
    3. ``stroke``: the reference runs along the path with the task's speed profile.
    4. ``done``: the reference sits at the path end; :attr:`finished` once the tool centre is
       within ``end_tolerance`` after ``end_hold`` (or ``end_timeout`` passed).

    Mobile, ``base_mode: carriage``: the base keeps its offset to the reference point,
    ``b*(t) = b0 + p(t) - p(0)``, driven by :class:`BaseServo`; the planner's hand targets are
    moved back by the base's scheduled travel over the horizon (its base stands still in the
    rollouts).

    :param task: :class:`~hmppi_ros.core.task.WipeTask`
    :param cfg: :class:`~hmppi_ros.core.config.WipeConfig`
    :param force_cfg: :class:`~hmppi_ros.core.config.ForceControlConfig`
    :param tool_length: hand frame to the tool centre along the tool axis, m
    :param mobile: the robot has a base
    :param base_max_velocity: ``(3,)`` base limits (mobile)
    :param owner: hold the :class:`ForceRegulator` and run the phase machine (False: a follower
        that takes its phase from :meth:`apply_state`)
    """

    def __init__(self, task, cfg=None, force_cfg=None, tool_length=0.0, mobile=False,
                 base_max_velocity=(0.0, 0.0, 0.0), owner=True):
        self.task = task
        self.cfg = cfg or WipeConfig()
        self.force_cfg = (force_cfg or ForceControlConfig()).validate()
        self.tool_length = float(tool_length)
        self.mobile = bool(mobile)
        self.owner = bool(owner)
        self.profile = task.profile()
        self.geometry = task.geometry
        self.start_xy = self.geometry.points[0]
        self.end_xy = self.geometry.points[-1]
        self.regulator = ForceRegulator(self.force_cfg, task.force) if owner else None
        self.carriage_mode = self.mobile and self.cfg.base_mode == 'carriage'
        self.servo = (BaseServo(self.cfg.base_gain, base_max_velocity,
                                self.cfg.base_acceleration) if self.mobile else None)
        self.normal = np.array([0.0, 0.0, 1.0])
        self.lowpass = None
        self.started = False

    # -------------------------------------------------------------------------------------
    def start(self, t, position, rotation, base=None):
        """Begin the task now from the hand pose (and base pose).

        :param t: time, s
        :param position: ``(3,)`` hand position, world
        :param rotation: ``(3, 3)`` hand rotation, world
        :param base: ``(3,)`` base pose ``x, y, yaw`` (mobile)
        """
        task, cfg = self.task, self.cfg
        self.t0 = float(t)
        self.pos0 = np.asarray(position, dtype=float).copy()
        rot = np.asarray(rotation, dtype=float)
        if task.orientation is not None:
            from .rotations import quat_to_matrix
            self.rotation = np.asarray(quat_to_matrix(task.orientation), dtype=float)
        else:
            self.rotation = rot_z_down(rot[:, 0])
        self.hover_z = task.table.height + self.tool_length + cfg.hover_clearance
        self.hover = np.array([*self.start_xy, self.hover_z])
        self.travel = float(np.linalg.norm(self.hover - self.pos0))
        self.base0 = (np.asarray(base, dtype=float).copy() if self.mobile and base is not None
                      else np.zeros(3))
        self.base_yaw = float(self.base0[2])
        self.offset = self.start_xy - self.base0[:2]
        self.phase = HOVER
        self.t_phase = self.t0
        self.surface_z = None
        self.events = {'start': self.t0, 'hover_end': None, 'touch_time': None,
                       'stroke_start': None, 'stroke_end': None, 'surface_z': None}
        self.finished = False
        self.prev_pos = None
        self.lowpass = None
        if self.regulator is not None:
            self.regulator.reset()
        if self.servo is not None:
            self.servo.twist = np.zeros(3)
        self.started = True

    # -------------------------------------------------------------------------------------
    def update(self, t, position, tcp, dt):
        """Advance the phase machine by one tick (owner only).

        :param t: time, s
        :param position: ``(3,)`` hand position, world
        :param tcp: ``(3,)`` tool centre point, world
        :param dt: time since the previous call, s
        :returns: the phase code
        """
        cfg = self.cfg
        pos = np.asarray(position, dtype=float)
        vel = (0.0 if self.prev_pos is None or dt <= 0
               else float(np.linalg.norm(pos - self.prev_pos)) / dt)
        self.prev_pos = pos.copy()
        ph = self.phase
        if ph == HOVER:
            dist = float(np.linalg.norm(pos - self.hover))
            near = dist < cfg.hover_tolerance
            arrived = cfg.travel_speed * (t - self.t0) >= self.travel
            if arrived and ((near and vel < cfg.hover_speed)
                            or (t - self.t0 >= cfg.hover_timeout and dist <= cfg.hover_reach)):
                self._enter(DESCEND, t, 'hover_end')
                if self.regulator is not None:
                    self.regulator.start_approach()
        elif ph == DESCEND and self.regulator is not None and self.regulator.mode == CONTACT:
            self._enter(SETTLE, t, 'touch_time')
            self.surface_z = float(pos[2])
            self.events['surface_z'] = self.surface_z
        elif ph == SETTLE and t - self.t_phase >= cfg.settle_time:
            self._enter(STROKE, t, 'stroke_start')
        elif ph == STROKE and t - self.t_phase >= self.profile.duration:
            self._enter(DONE, t, 'stroke_end')
        elif ph == DONE and t - self.t_phase >= cfg.end_hold and (
                np.linalg.norm(np.asarray(tcp, float)[:2] - self.end_xy) <= cfg.end_tolerance
                or t - self.t_phase >= cfg.end_timeout):
            self.finished = True
        return self.phase

    def _enter(self, phase, t, event):
        self.phase = phase
        self.t_phase = float(t)
        self.events[event] = float(t)

    def state(self):
        """The phase machine's state (what a follower needs), a plain dict."""
        return {'task': self.task.name, 'phase': int(self.phase),
                'phase_name': PHASES[self.phase], 't_phase': self.t_phase, 't0': self.t0,
                'pos0': self.pos0.tolist(), 'base0': self.base0.tolist(),
                'rotation': self.rotation.tolist(), 'hover': self.hover.tolist(),
                'surface_z': self.surface_z, 'finished': bool(self.finished),
                'events': dict(self.events)}

    def apply_state(self, state):
        """Follower: take the owner's phase machine state (:meth:`state`).

        :param state: dict
        """
        self.phase = int(state['phase'])
        self.t_phase = float(state['t_phase'])
        if 't0' in state and 'pos0' in state:
            # The owner's start, so the hover target and the carriage schedule agree.
            self.t0 = float(state['t0'])
            self.pos0 = np.asarray(state['pos0'], dtype=float)
            self.travel = float(np.linalg.norm(self.hover - self.pos0))
            if state.get('rotation') is not None:
                self.rotation = np.asarray(state['rotation'], dtype=float)
            if self.mobile and state.get('base0') is not None:
                self.base0 = np.asarray(state['base0'], dtype=float)
                self.base_yaw = float(self.base0[2])
                self.offset = self.start_xy - self.base0[:2]
        self.surface_z = state.get('surface_z')
        self.finished = bool(state.get('finished', False))
        self.events.update(state.get('events') or {})

    # -------------------------------------------------------------------------------------
    def arc_ref(self, t):
        """Arc length the reference has reached at ``t`` (0 before the stroke), m."""
        if self.phase < STROKE or self.events['stroke_start'] is None:
            return 0.0
        return float(self.profile.arc_at(t - self.events['stroke_start']))

    def reference_xy(self, t):
        """The path point of the reference at ``t``, ``(2,)``."""
        return self.geometry.point_at(self.arc_ref(t)) if self.phase >= SETTLE \
            else self.start_xy.copy()

    def approach_speed(self, tcp):
        """Descent speed for the tool centre ``tcp`` (slow for the last ``slow_gap``), m/s."""
        gap = float(tcp[2]) - self.task.table.height
        return self.force_cfg.approach_speed if gap > self.cfg.slow_gap else self.cfg.touch_speed

    def carriage(self, tt):
        """Scheduled base poses ``(M, 3)`` at times ``tt``: still until the stroke, then moving
        with the reference point."""
        tt = np.atleast_1d(np.asarray(tt, dtype=float))
        out = np.repeat(self.base0[None], len(tt), 0)
        ts = self.events['stroke_start']
        if ts is None and self.phase == SETTLE:
            ts = self.t_phase + self.cfg.settle_time
        if ts is not None:
            out[:, :2] += self.profile.point_at(tt - ts) - self.start_xy
        return out

    def carriage_twist(self, tt):
        """Scheduled base twists ``(M, 3)`` (base frame) at times ``tt``."""
        d = 1e-3
        tt = np.atleast_1d(np.asarray(tt, dtype=float))
        v = (self.carriage(tt + d) - self.carriage(tt - d)) / (2 * d)
        c, s = math.cos(self.base_yaw), math.sin(self.base_yaw)
        return np.column_stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1],
                                v[:, 2]])

    def targets(self, t, position, tcp, step_times):
        """The planner's per-step targets for a plan starting at ``t``.

        :param t: time, s
        :param position: ``(3,)`` hand position now, world
        :param tcp: ``(3,)`` tool centre now, world
        :param step_times: ``(H,)`` rollout step end times after the plan's start, s
        :returns: ``(points (H, 3), base_points (H, 2) or None)`` for
            :meth:`WipePathCost.set_targets` (base points only for ``base_mode: planner``)
        """
        steps = np.asarray(step_times, dtype=float)
        th = t + steps
        h = len(steps)
        if self.phase == HOVER:
            frac = np.clip(self.cfg.travel_speed * (th - self.t0) / max(self.travel, 1e-9),
                           0.0, 1.0)
            pts = self.pos0[None] + frac[:, None] * (self.hover - self.pos0)[None]
        elif self.phase == DESCEND or self.surface_z is None:
            z = float(position[2]) - self.approach_speed(tcp) * steps
            pts = np.column_stack([np.tile(self.start_xy, (h, 1)), z])
        else:
            if self.phase == SETTLE or self.events['stroke_start'] is None:
                xy = np.tile(self.start_xy, (h, 1))
            else:
                xy = self.profile.point_at(th - self.events['stroke_start'])
            pts = np.column_stack([xy, np.full(h, self.surface_z)])
        base_pts = None
        if self.carriage_mode:
            pts[:, :2] -= self.carriage(th)[:, :2] - self.carriage(t)[0, :2]
        elif self.mobile:
            base_pts = pts[:, :2] - self.offset
        return pts, base_pts

    def base_reference(self, reference, base, t):
        """Carriage: the reference with its base knots on the schedule, carried from the
        measured base (others: unchanged).

        :param reference: :class:`~hmppi_ros.core.types.Reference`
        :param base: ``(3,)`` measured base pose
        :param t: time of the plan, s
        """
        if not self.carriage_mode or reference.base is None:
            return reference
        from dataclasses import replace
        err = np.asarray(base, dtype=float) - self.carriage(t)[0]
        return replace(reference, base=self.carriage(reference.times) + err,
                       base_vel=self.carriage_twist(reference.times))

    def base_twist(self, t, base, dt, reference=None):
        """The base twist to command (mobile): :class:`BaseServo` on the schedule (carriage)
        or on the planner's base reference.

        :param t: time, s
        :param base: ``(3,)`` measured base pose
        :param dt: command period, s
        :param reference: the planner's reference (``base_mode: planner``)
        :returns: ``(3,)``
        """
        if self.carriage_mode:
            return self.servo.command(self.carriage(t)[0], self.carriage_twist(t)[0], base, dt)
        if reference is None or reference.base is None:
            return self.servo.command(base, np.zeros(3), base, dt)
        times = reference.times
        pose = np.array([np.interp(t, times, reference.base[:, i]) for i in range(3)])
        i = int(np.clip(np.searchsorted(times, t, side='right') - 1, 0, len(times) - 1))
        twist = (np.zeros(3) if reference.base_vel is None
                 else np.asarray(reference.base_vel[i], dtype=float))
        return self.servo.command(pose, twist, base, dt)

    # -------------------------------------------------------------------------------------
    def sense(self, force_world, dt):
        """Low-pass the sensed normal force (the external force on the tool, world).

        :param force_world: ``(3,)`` N, or None before the first reading (0)
        :param dt: sample period of the readings, s
        :returns: filtered normal force, N (> 0: the surface pushes the tool up)
        """
        if force_world is None:
            return 0.0
        if self.lowpass is None:
            self.lowpass = LowPass(self.force_cfg.filter_cutoff, dt)
        return self.lowpass(float(self.normal @ np.asarray(force_world, dtype=float)))

    def torque(self, law, t, q, qd, command, rotation, tcp, f_sensed, dt, base_yaw=0.0):
        """The hybrid eq. 1 for this tick (owner): the regulator updated, then the law.

        :param law: :class:`HybridForceLaw`
        :param t: time, s
        :param q: ``(n,)`` measured joints
        :param qd: ``(n,)``
        :param command: an object with ``q_des``, ``qd_des``, ``qdd`` (the controller's)
        :param rotation: ``(3, 3)`` hand rotation, world
        :param tcp: ``(3,)`` tool centre, world
        :param f_sensed: filtered sensed normal force, N
        :param dt: command period, s
        :param base_yaw: mobile: base heading (the law works in the arm base frame)
        :returns: ``(tau (n,), mode, f_cmd)``
        """
        # A touch counts only within slow_gap of the table top the task gives: on a starved
        # live stack the hand's jerks read above touch_threshold in free air.
        near = float(tcp[2]) - self.task.table.height <= self.cfg.slow_gap
        mode, f_cmd = self.regulator.update(t, f_sensed, dt, touch_allowed=near)
        to_arm = _yaw_matrix_t(base_yaw) if self.mobile else np.eye(3)
        tau = law.torque(q, qd, command.q_des, command.qd_des, command.qdd, mode,
                         to_arm @ self.normal, f_cmd, approach_speed=self.approach_speed(tcp),
                         rotation=to_arm @ np.asarray(rotation, float),
                         rotation_des=to_arm @ self.rotation)
        return tau, mode, f_cmd


def wipe_scores(task, t, f, tcp_xy, t_end, finished):
    """The DESIGN §7 scores from a force and tool-centre series (lock step and ROS).

    :param task: :class:`~hmppi_ros.core.task.WipeTask`
    :param t: ``(N,)`` s
    :param f: ``(N,)`` true (or measured) normal force, N
    :param tcp_xy: ``(N, 2)`` tool centre on the table plane, m
    :param t_end: time the reference reached the path end (None: it did not)
    :param finished: the task ended (tool centre at the end)
    :returns: dict with ``force_rms_error_n``, ``contact_fraction``, ``path_rms_error_m``,
        ``completed``, ``success``, ``force_mean_n``, ``touch_time_s``, ...
    """
    t = np.asarray(t, float)
    f = np.asarray(f, float)
    tcp_xy = np.asarray(tcp_xy, float)
    geom = task.geometry
    touched = np.nonzero(f >= CONTACT_FORCE)[0]
    i_touch = int(touched[0]) if len(touched) else None
    reached_end = t_end is not None
    if t_end is None:
        t_end = float(t[-1]) if len(t) else 0.0
    if i_touch is None:
        return {'force_rms_error_n': None, 'contact_fraction': 0.0, 'path_rms_error_m': None,
                'completed': False, 'success': False, 'touch_time_s': None}
    span = (t >= t[i_touch]) & (t <= t_end)
    fs = f[span]
    _, cross = geom.project(tcp_xy[span])
    final_err = float(np.linalg.norm(tcp_xy[-1] - geom.points[-1]))
    err = fs - task.force
    out = {
        'touch_time_s': float(t[i_touch]),
        'force_rms_error_n': float(np.sqrt(np.mean(err * err))),
        'force_mean_n': float(np.mean(fs)),
        'force_std_n': float(np.std(fs)),
        'force_max_n': float(np.max(fs)),
        'contact_fraction': float(np.mean(fs >= CONTACT_FORCE)),
        'path_rms_error_m': float(np.sqrt(np.mean(cross * cross))),
        'path_max_error_m': float(np.max(cross)),
        'final_error_m': final_err,
    }
    out['completed'] = bool(reached_end and finished and final_err <= END_TOLERANCE)
    out['success'] = bool(out['completed']
                          and out['force_rms_error_n'] <= SUCCESS['force_rms_error_n']
                          and out['contact_fraction'] >= SUCCESS['contact_fraction']
                          and out['path_rms_error_m'] <= SUCCESS['path_rms_error_m'])
    return out


def external_force(force_ft, rotation_ft, tool_mass, gravity=9.81):
    """External force on the tool, world frame, from a wrist sensor reading.

    ``f_ext = R f_sensor - m_tool g``: the sensor carries the tool's weight plus what pushes on
    it (a calibrated tool load removed, as a real F/T driver does).

    :param force_ft: ``(3,)`` sensor force in the ``ft_link`` frame (the load on the sensor), N
    :param rotation_ft: ``(3, 3)`` ``ft_link`` orientation in the world
    :param tool_mass: kg
    :param gravity: m/s^2
    :returns: ``(3,)`` N
    """
    return (np.asarray(rotation_ft, dtype=float) @ np.asarray(force_ft, dtype=float)
            - np.array([0.0, 0.0, -float(gravity) * float(tool_mass)]))


class ScoreLog:
    """Collects a running task's force and tool-centre samples and scores them at the end
    (:func:`wipe_scores`); used where only the wrist sensor is known (the live stack).

    :param task: :class:`~hmppi_ros.core.task.WipeTask`
    """

    def __init__(self, task):
        self.task = task
        self.t, self.f, self.xy = [], [], []

    def add(self, t, force, tcp):
        """Record one sample: time s, normal force N, tool centre ``(3,)`` or ``(2,)``."""
        self.t.append(float(t))
        self.f.append(float(force))
        self.xy.append([float(tcp[0]), float(tcp[1])])

    def result(self, session):
        """The scores so far for a :class:`WipeSession` (its stroke end and finish)."""
        if not self.t:
            return wipe_scores(self.task, [], [], np.zeros((0, 2)), None, False)
        out = wipe_scores(self.task, self.t, self.f, np.asarray(self.xy),
                          session.events.get('stroke_end'), session.finished)
        out['samples'] = len(self.t)
        return out


class WipeController:
    """The controller's side of a running task where only the wrist sensor is known (the live
    stack): the owning :class:`WipeSession`, the hybrid law, the sensor filter and the scores.

    ROS-free; ``hmppi_controller`` (or a single-level planner) feeds it ``ft_sensor``
    readings and calls :meth:`step` every command period instead of plain eq. 1.

    :param task: :class:`~hmppi_ros.core.task.WipeTask`
    :param cfg: the node's config (``wipe`` and ``force`` sections, ``gravity``)
    :param law: :class:`HybridForceLaw` for the node's period
    :param mobile: the robot has a base
    :param base_max_velocity: ``(3,)`` base limits (mobile)
    """

    def __init__(self, task, cfg, law, mobile=False, base_max_velocity=(0.0, 0.0, 0.0)):
        self.task = task
        self.cfg = cfg
        self.law = law
        self.session = WipeSession(task, cfg.wipe, cfg.force, tool_length=cfg.wipe.tool_length,
                                   mobile=mobile, base_max_velocity=base_max_velocity)
        self.scores = ScoreLog(task)
        self.f_sensed = 0.0
        self.ft_time = None
        self.readings = 0

    @property
    def started(self):
        """True once :meth:`step` has started the session."""
        return self.session.started

    @property
    def finished(self):
        """True once the session has ended."""
        return self.session.started and self.session.finished

    def on_wrench(self, t, force_ft, rotation_ft):
        """Filter one wrist reading (every ``ft_sensor`` message).

        :param t: its stamp, s
        :param force_ft: ``(3,)`` the sensor's force (load on the sensor, ``ft_link`` frame), N
        :param rotation_ft: ``(3, 3)`` the ``ft_link`` orientation in the world
        :returns: the filtered normal force, N
        """
        dt = 1e-3 if self.ft_time is None else max(float(t) - self.ft_time, 1e-4)
        self.ft_time = float(t)
        f = external_force(force_ft, rotation_ft, self.cfg.wipe.tool_mass, self.cfg.gravity)
        self.f_sensed = self.session.sense(f, dt)
        self.readings += 1
        return self.f_sensed

    def step(self, t, state, position, rotation, command, period):
        """One command period: phases, force loop, hybrid torque, base twist, scores.

        :param t: time, s
        :param state: :class:`~hmppi_ros.core.types.RobotState` (``q``, ``qd``, ``base``)
        :param position: ``(3,)`` hand position, world
        :param rotation: ``(3, 3)`` hand rotation, world
        :param command: the controller's command (``q_des``, ``qd_des``, ``qdd``)
        :param period: command period, s
        :returns: ``(tau (n,), twist (3,) or None)``
        """
        ses = self.session
        pos = np.asarray(position, dtype=float)
        rot = np.asarray(rotation, dtype=float)
        base = np.asarray(state.base, dtype=float) if ses.mobile else None
        if not ses.started:
            # The tool heading from the base's (the world x axis on a fixed base), not from
            # the hand, which may be mid-motion when a task arrives on the live stack (at the
            # ready pose, where the lock-step runner starts, the two agree).
            yaw = float(base[2]) if ses.mobile else 0.0
            heading = np.array([[math.cos(yaw), -math.sin(yaw), 0.0],
                                [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
            ses.start(t, pos, heading, base)
        tcp = pos + ses.tool_length * rot[:, 2]
        ses.update(t, pos, tcp, period)
        tau, _, _ = ses.torque(self.law, t, state.q, state.qd, command, rot, tcp,
                               self.f_sensed, period,
                               base_yaw=float(base[2]) if ses.mobile else 0.0)
        twist = ses.base_twist(t, base, period) if ses.mobile else None
        if ses.phase >= SETTLE:
            # From the sensed touch on: in free air the wrist also reads the hand's inertia.
            self.scores.add(t, self.f_sensed, tcp)
        return tau, twist

    def status(self):
        """The state message: the phase machine (:meth:`WipeSession.state`), the sensed
        force, and once finished the scores on the wrist sensor (``result``)."""
        out = self.session.state() if self.session.started else {'task': self.task.name,
                                                                  'phase': -1}
        out['force_sensed_n'] = float(self.f_sensed)
        out['ft_readings'] = int(self.readings)
        if self.finished:
            out['result'] = self.scores.result(self.session)
        return out


def apply_task_settings(planner_cfg, ctrl_cfg, overrides=None):
    """Switch a planner and a controller config to their ``wipe`` settings (in place).

    :param planner_cfg: :class:`~hmppi_ros.core.config.PlannerConfig` or None
    :param ctrl_cfg: :class:`~hmppi_ros.core.config.ControllerConfig` or None
    :param overrides: ``{node: {param: value}}``: parameters given there are kept
    """
    from .description import load_robot
    overrides = overrides or {}
    po = overrides.get('hmppi_planner', {})
    co = overrides.get('hmppi_controller', {})
    if planner_cfg is not None:
        w = planner_cfg.wipe
        mobile = load_robot(planner_cfg.robot).mobile
        if 'costs' not in po:
            planner_cfg.costs = list(w.costs)
        if w.planner_temperature > 0 and 'temperature' not in po:
            planner_cfg.temperature = float(w.planner_temperature)
        if w.planner_noise_std > 0 and 'noise_std' not in po:
            planner_cfg.noise_std = [float(w.planner_noise_std)] * len(planner_cfg.noise_std)
        planner_cfg.base_park_radius = 0.0      # the base travels with the stroke
        if mobile and 'base_noise_std' not in po:
            planner_cfg.base_noise_std = ([0.0, 0.0, 0.0] if w.base_mode == 'carriage'
                                          else list(w.planner_base_noise))
    if ctrl_cfg is not None:
        w = ctrl_cfg.wipe
        if 'desired_blend' not in co:
            ctrl_cfg.desired_blend = float(w.desired_blend)
        if load_robot(ctrl_cfg.robot).mobile and w.base_mode == 'carriage' \
                and 'base_noise_std' not in co:
            # The base is driven by the schedule; base noise in the controller's samples would
            # only blur the selection of the arm's samples.
            ctrl_cfg.base_noise_std = [0.0, 0.0, 0.0]
