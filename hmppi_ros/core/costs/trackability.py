"""The "up" channel of the hierarchy (issue 11 item 4): references the controller can track.

DESIGN §5 (report section III.B, "communication between the cost function across both
levels"): the planner should know how well the low level tracks its reference. Config section
:class:`~hmppi_ros.core.config.TrackabilityCostConfig`; measurements in ``docs/trackability.md``.

What the controller tracks badly (measured in the lock-step runner): a reference that changes.
Each new plan starts at the measured state; the hand's deviation from it then grows through the
0.1 s until the next plan, and it grows with how much the new plan's accelerations differ from
the plan it replaces. Energy-MPPI follows the reference only through its warm-started sampled
accelerations (eq. 1's PD part holds the controller's own desired state), and at its
temperature the samples' costs differ so little that its mean moves slowly: after a replan it
is still executing the previous plan. The planner knows that plan: it is its own incoming mean,
shifted to now, which it evaluates as sample 0. So the term's main part (option b, the headroom
against what the controller can correct, made concrete) is the change of the accelerations
against sample 0 over the first planner period; it halves the deviation and the joint jerk on
the built-in goals (``docs/trackability.md``).

The other options, and why not:

- Torque feasibility (option a, ``g(q) + M(q) qdd`` of eq. 1 against ``tau_max``) has nothing
  to act on: the stack's peak ``|tau| / tau_max`` is 0.25 on the built-in goals and 0.48 under
  60 N pushes. Core also has no batched rigid-body model: PyBullet recomputes the Panda's
  inertias from its meshes, so the masses such a term needs live only in the simulator.
- The measured tracking error as feedback (option c) has to arrive the same way in lock-step
  and over ROS and changes what the planner plans from (``docs/trackability.md`` gives the
  API it would need); the incoming mean already tells the planner what is being tracked.
- A bound on the reference's accelerations against the controller's own action bound ``a_c``
  (``ControllerConfig.max_acceleration``, set by its impedance preset) is kept as a second,
  guard part: Energy-MPPI clamps its samples to ``+-a_c``, so more than ``a_c`` cannot be
  followed on time. It changes no measured figure here (the published reference peaks at
  1.8-3.2 rad/s^2, under every preset's bound but compliant's 3) and is zero at ``medium``.

Cost per step ``h`` of the planner's rollout (eq. 4-5, the actions ``u_h = qdd_h``; a stage
cost of eq. 19), over the arm joints ``j``, with ``qdd^0`` the incoming mean (sample 0)::

    c_h = weight * sum_j [ (max(|qdd_hj| - rho_a a_c, 0) / a_c)^2          (h < W)
                           + w_v (max(|qd_hj| - rho_v qd_max_j, 0) / qd_max_j)^2 ]
          + w_c * sum_j (qdd_hj - qdd^0_hj)^2                              (h < W_c)

``rho_a`` (``acceleration_headroom``) is the share of ``a_c`` the reference may use; ``rho_v``,
``w_v`` the same for the velocity against the robot's ``qd_max`` (off by default: reaching stays
far below it); ``w_c`` = ``change_weight``, in s^4/rad^2 and not scaled by ``a_c`` (how fast the
controller's mean follows a change depends on its sampling, not on its bound: scaled by
``1 / a_c^2``, the weight that suited ``medium`` was eleven times too strong for ``compliant``
and reached 1 of 10 goals). ``W`` and ``W_c`` are the steps that start within
``window`` and ``change_window`` of the state (0: the whole horizon); ``change_window`` defaults
to one planner period, the part of the reference the controller tracks before the next plan
replaces it, so the rest of the horizon stays free to change. Every choice (preset or explicit
``a_c``, which parts, the windows) is fixed at construction; a call is a few elementwise passes
over ``(n, K, W)`` planes.
"""

import numpy as np

from .base import CostTerm, register_cost
from ..config import IMPEDANCE


def controller_bound(cfg):
    """The controller's acceleration bound ``a_c`` a trackability section names, rad/s^2.

    :param cfg: :class:`~hmppi_ros.core.config.TrackabilityCostConfig`
    :returns: ``max_acceleration`` of the preset ``cfg.impedance``, or ``cfg.max_acceleration``
        when ``impedance`` is empty
    :raises ValueError: an unknown preset or a bound that is not positive, naming the key
    """
    name = cfg.impedance
    if name:
        if name not in IMPEDANCE:
            raise ValueError(f'cost term "trackability": impedance must be empty or one of '
                             f'{", ".join(IMPEDANCE)}, got {name!r}')
        return float(IMPEDANCE[name]['max_acceleration'])
    a_c = float(cfg.max_acceleration)
    if not (np.isfinite(a_c) and a_c > 0.0):
        raise ValueError(f'cost term "trackability": max_acceleration must be > 0, got {a_c!r}')
    return a_c


def _fraction(cfg, key):
    """Return ``cfg.<key>`` as a float in ``(0, 1]``; raise ``ValueError`` naming ``key``."""
    v = float(getattr(cfg, key))
    if not 0.0 < v <= 1.0:
        raise ValueError(f'cost term "trackability": {key} must lie in (0, 1], got {v!r}')
    return v


def window_steps(dt, window, key='window'):
    """Number of leading steps that start within ``window`` s of the state (0: all).

    Step ``h`` starts at ``sum(dt[:h])``; step 0 always counts.

    :param dt: ``(H,)`` step lengths, s (array-like)
    :param window: s; 0 scores the whole horizon
    :param key: the config key, for the error message
    :returns: ``W`` in ``1..H``
    :raises ValueError: a negative window
    """
    dt = np.asarray(dt, dtype=float).reshape(-1)
    if window < 0.0:
        raise ValueError(f'cost term "trackability": {key} must be >= 0, got {window!r}')
    if window == 0.0:
        return len(dt)
    start = np.concatenate([[0.0], np.cumsum(dt)[:-1]])
    return max(1, int(np.count_nonzero(start < window - 1e-12)))


@register_cost('trackability')
class TrackabilityCost(CostTerm):
    """Reference changes the controller lags behind, and accelerations beyond its bound.

    See the module docstring for the cost; symbols: ``a_c`` the controller's acceleration
    bound (:func:`controller_bound`), ``rho_a`` = ``acceleration_headroom``, ``rho_v`` =
    ``velocity_headroom``, ``w_v`` = ``velocity_weight``, ``w_c`` = ``change_weight``, ``W`` and
    ``W_c`` the scored steps (:func:`window_steps` of ``window`` and ``change_window``).

    :param cfg: :class:`~hmppi_ros.core.config.TrackabilityCostConfig`
    :param ctx: :class:`~.base.CostContext`
    :raises ValueError: a bad preset, bound, headroom, window or velocity weight, named
    """

    def __init__(self, cfg, ctx):
        super().__init__(cfg, ctx)
        a_c = controller_bound(cfg)
        self.a_c = a_c
        self.a_lim = _fraction(cfg, 'acceleration_headroom') * a_c
        # weight 0 switches the headroom (and velocity) part off: no pass over the rollout.
        self.a_scale = self.weight / (a_c * a_c) if self.weight > 0.0 else None
        dt = ctx.dt.detach().cpu().numpy()
        self.steps = window_steps(dt, float(cfg.window), 'window')
        self.full = self.steps == len(dt)
        w_v = float(cfg.velocity_weight)
        if not (np.isfinite(w_v) and w_v >= 0.0):
            raise ValueError(f'cost term "trackability": velocity_weight must be >= 0, '
                             f'got {w_v!r}')
        self.v_lim = self.v_scale = None
        if w_v > 0.0 and self.a_scale is not None:
            qd_max = self.tensor(self.robot.qd_max).reshape(-1, 1, 1)         # (n, 1, 1)
            self.v_lim = _fraction(cfg, 'velocity_headroom') * qd_max
            self.v_scale = self.weight * w_v / (qd_max * qd_max)
        w_c = float(cfg.change_weight)
        if not (np.isfinite(w_c) and w_c >= 0.0):
            raise ValueError(f'cost term "trackability": change_weight must be >= 0, '
                             f'got {w_c!r}')
        self.c_scale = w_c if w_c > 0.0 else None
        self.change_steps = window_steps(dt, float(cfg.change_window), 'change_window')

    def excess(self, rollout):
        """Unweighted-by-step cost of the scored steps, ``(K, W)``.

        :param rollout: :class:`~.base.Rollout` (``qdd``, and ``qd`` with the velocity part)
        """
        w = self.steps
        a = rollout.qdd.permute(2, 0, 1)[:, :, :w]                  # (n, K, W)
        e = a.abs().sub_(self.a_lim).clamp_(min=0.0)
        c = (e * e).sum(0).mul_(self.a_scale)                        # (K, W)
        if self.v_lim is not None:
            v = rollout.qd.permute(2, 0, 1)[:, :, :w]
            ev = (v.abs() - self.v_lim).clamp_(min=0.0)
            c = c + (ev * ev * self.v_scale).sum(0)
        return c

    def change(self, rollout):
        """Change of the accelerations against sample 0 on the change window, ``(K, W_c)``.

        ``w_c sum_j (qdd_hj - qdd_0hj)^2``: sample 0 is the incoming mean (both MPPI
        levels evaluate it first, :meth:`~hmppi_ros.core.storm.StormPlanner._sample`), i.e. the
        previous plan shifted to now, the reference the controller is tracking.

        :param rollout: :class:`~.base.Rollout`
        """
        a = rollout.qdd.permute(2, 0, 1)[:, :, :self.change_steps]   # (n, K, W_c)
        d = a - a[:, :1]
        return (d * d).sum(0).mul_(self.c_scale)

    def __call__(self, rollout):
        """Return weighted per-step costs ``(K, H)``, zero past the windows.

        :param rollout: :class:`~.base.Rollout`
        """
        if self.a_scale is None:
            c = rollout.q.new_zeros(rollout.shape)
        elif self.full:
            c = self.excess(rollout)
        else:
            c = rollout.q.new_zeros(rollout.shape)
            c[:, :self.steps] = self.excess(rollout)
        if self.c_scale is not None:
            c[:, :self.change_steps] += self.change(rollout)
        return c
