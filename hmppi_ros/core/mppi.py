"""The one MPPI core shared by the planner (STORM, eq. 18-27) and the controller (Energy-MPPI).

:class:`MPPI` holds everything the two levels do alike, in the order of one iteration:

1. **time shift** of the warm start by the time elapsed since the last call
   (:class:`TimeShift`: ``hold`` on the planner's non-uniform grid, ``interpolate`` on the
   controller's uniform one);
2. **bounds**: the sampled actions are clamped in place, one scalar clamp per run of equal
   bounds (:meth:`MPPI.clamp_`);
3. **rollout** of all ``K`` sequences through the one integrator
   (:class:`~hmppi_ros.core.dynamics.Integrator`, eq. 4-6) and one forward-kinematics call on
   all ``K * H`` configurations when a cost term needs the hand (eq. 7);
4. **cost** summation over the configured terms (:class:`~hmppi_ros.core.costs.CostManager`),
   discounted by ``gamma^h`` when a discount is given (eq. 19);
5. **softmax** weights ``w = softmax(-S / beta)`` (eq. 27) with the effective sample size
   ``1 / sum w^2``;
6. **blend** of the mean, ``mu <- (1 - alpha_mu) mu + alpha_mu sum_k w_k u_k`` (eq. 25), and,
   when enabled, of the per-step diagonal covariance (eq. 26);
7. a **guard** for non-finite costs: a sample whose total cost is NaN or infinite gets zero
   weight; when none is finite, or the weights are not, the warm start is reset and counted
   (:attr:`MPPI.nonfinite_resets`). Each step's info carries ``nonfinite_resets`` (cumulative)
   and ``nonfinite_samples`` (this step's count).

Two memory layouts, fixed at construction (``layout``): the planner's is *joint-major*,
samples :attr:`MPPI.actions` ``(A, K, H)`` and mean ``(A, H)`` (each action dimension's samples
and steps contiguous; see :class:`~hmppi_ros.core.dynamics.Integrator` for why); the
controller's (``H = 2``) is *sample-major*, samples ``(K, H, A)`` and mean ``(H, A)``: at that
size the integrator's prefix sums need no layout copy, the blend ``sum_k w_k u_k`` and eq. 25
are one fused matrix-vector product on a ``(K, H*A)`` view (the joint-major blend is a batched
product: 56 us against 4 us at ``K = 500``) and nothing is transposed per step; its rollout
still writes the joint positions and velocities joint-major (``Rollout.x_jm``, ``(2n, K, H)``),
where the cost terms' sums over the joints are reductions over rows. What differs
stays in the subclasses: :class:`~hmppi_ros.core.storm.StormPlanner` draws Halton knot noise,
keeps the previous best and parks the base; :class:`~hmppi_ros.core.energy.EnergyController`
draws Gaussian noise, integrates eq. 1's desired state and smooths the base command.

The guard costs nothing on the fast path: the effective sample size is computed anyway, and
the cheapest and dearest totals come from one ``aminmax``; only when one of them is not finite
does the masked, slower path run.
"""

from dataclasses import dataclass
import math

import numpy as np
import torch

from .costs import build_costs, CostContext, CostManager
from .costs.base import state_rows
from .dynamics import Integrator
from .robot import ArmKinematics
from .world import load_world, resolve_world

DTYPES = {'float32': torch.float32, 'float64': torch.float64}


def tensor_options(cfg):
    """Resolve a config's ``dtype`` and ``device`` (``cpu | cuda | auto``) once.

    :param cfg: object with ``dtype`` (``float32 | float64``) and ``device`` fields
    :returns: ``{'dtype': torch.dtype, 'device': torch.device}``
    :raises ValueError: for an unknown dtype
    """
    if cfg.dtype not in DTYPES:
        raise ValueError(f'dtype must be one of {sorted(DTYPES)}, got {cfg.dtype!r}')
    name = cfg.device
    if name == 'auto':
        name = 'cuda' if torch.cuda.is_available() else 'cpu'
    return {'dtype': DTYPES[cfg.dtype], 'device': torch.device(name)}


def action_std_and_bounds(cfg, robot):
    """Per-dimension noise std and symmetric bounds of the action (joints, then base twist).

    Shared by the planner and the controller configs: ``noise_std`` / ``max_acceleration`` for
    the joints, ``base_noise_std`` / ``base_max_velocity`` for the base when mobile.

    :param cfg: a planner or controller config
    :param robot: its :class:`~hmppi_ros.core.description.RobotDescription`
    :returns: ``(std, bounds)``, two lists of ``robot.n_action`` floats
    :raises ValueError: ``noise_std`` of the wrong length for the robot
    """
    n, mobile = robot.n_joints, robot.mobile
    std = list(cfg.noise_std) + (list(cfg.base_noise_std) if mobile else [])
    if len(std) != robot.n_action:
        raise ValueError(f'noise_std needs {n} values (robot "{robot.name}"), '
                         f'got {len(cfg.noise_std)}')
    bounds = [float(cfg.max_acceleration)] * n + (
        [float(v) for v in cfg.base_max_velocity] if mobile else [])
    return std, bounds


def bound_runs(bounds):
    """Group per-dimension action bounds into runs of equal values.

    An in-place clamp with scalar bounds is ~9x faster than one with broadcast tensor bounds
    (measured, 140k elements), so :meth:`MPPI.clamp_` clamps each run with scalars.

    :param bounds: ``(A,)`` symmetric bounds ``|u_a| <= b_a``
    :returns: list of ``(start, stop, b)``
    """
    runs = []
    for i, b in enumerate(float(v) for v in bounds):
        if runs and runs[-1][2] == b:
            runs[-1][1] = i + 1
        else:
            runs.append([i, i + 1, b])
    return [tuple(r) for r in runs]


class TimeShift:
    """Moves ``(A, H)`` warm-start sequences forward by the elapsed time on a time grid.

    ``hold`` (the planner's): each new step takes the old action in force at its midpoint plus
    ``elapsed``; past the horizon the last action repeats (STORM's ``base_action: repeat``).
    Exact on a non-uniform grid too, unlike STORM's index roll. The index per distinct
    ``elapsed`` is cached.

    ``interpolate`` (the controller's, uniform grid ``dt``): new step ``h`` is the old sequence
    linearly interpolated at index ``h + elapsed / dt`` (clamped to the last step), applied as
    a cached ``(H, H)`` matrix per distinct shift.

    :param dt: ``(H,)`` step lengths, s
    :param mode: ``hold`` or ``interpolate``
    :param dtype: torch dtype
    :param device: torch device
    :param steps_first: the sequences are ``(H, A)`` (the sample-major layout) instead of
        ``(A, H)``: the matrix is kept as ``S`` and applied as ``S x``, else as ``S^T`` and
        ``x S^T``
    :raises ValueError: unknown mode, or ``interpolate`` on a non-uniform grid
    """

    CACHE = 64

    def __init__(self, dt, mode='hold', dtype=torch.float32, device='cpu', steps_first=False):
        dt = np.asarray(dt, dtype=float)
        self.horizon = len(dt)
        self.knot_times = np.concatenate([[0.0], np.cumsum(dt)])
        self._mid = self.knot_times[:-1] + dt / 2
        self._opts = {'dtype': dtype, 'device': torch.device(device)}
        if mode not in ('hold', 'interpolate'):
            raise ValueError(f'unknown time shift mode "{mode}"')
        if mode == 'interpolate' and not np.allclose(dt, dt[0]):
            raise ValueError('the interpolating time shift needs a uniform grid')
        self.mode = mode
        self.dt = float(dt[0])
        self.steps_first = bool(steps_first)
        self._cache = {}

    def operator(self, elapsed):
        """Return the shift for ``elapsed`` seconds: None (nothing moves), an index or a matrix.

        :param elapsed: seconds since the previous call
        :returns: None, ``(H,)`` long tensor (hold) or ``(H, H)`` tensor: ``S^T`` (interpolate),
            ``S`` when ``steps_first``
        """
        if elapsed <= 0.0:
            return None
        h = self.horizon
        if self.mode == 'hold':
            # Cached by the exact elapsed time (the planner's ticks repeat one period).
            if elapsed in self._cache:
                return self._cache[elapsed]
            idx = np.searchsorted(self.knot_times[1:], self._mid + elapsed, side='right')
            idx = np.minimum(idx, h - 1)
            op = None if np.array_equal(idx, np.arange(h)) else torch.as_tensor(
                idx, device=self._opts['device'])
            if len(self._cache) < self.CACHE:
                self._cache[elapsed] = op
            return op
        key = round(elapsed / self.dt, 4)
        m = self._cache.get(key)
        if m is None:
            s = np.zeros((h, h))
            for i in range(h):
                p = min(i + key, h - 1.0)
                j = int(math.floor(p))
                f = p - j
                s[i, j] += 1.0 - f
                if f > 0:
                    s[i, j + 1] += f
            m = torch.as_tensor(s if self.steps_first else s.T.copy(), **self._opts)
            if len(self._cache) < self.CACHE:
                self._cache[key] = m
        return m

    def apply(self, op, x):
        """Shift one sequence with an :meth:`operator` (None: unchanged).

        :param op: result of :meth:`operator`
        :param x: ``(A, H)`` tensor, ``(H, A)`` when ``steps_first``
        :returns: the shifted sequence (``x`` itself when ``op`` is None)
        """
        if op is None:
            return x
        if self.steps_first:
            return x[op] if self.mode == 'hold' else op @ x
        return x[:, op] if self.mode == 'hold' else x @ op


@dataclass
class Update:
    """Result of :meth:`MPPI.update`.

    :param weights: ``(K,)`` softmax weights (zeros after a reset)
    :param total: ``(K,)`` total (discounted) sample costs
    :param ess: effective sample size ``1 / sum w^2`` (0 after a reset)
    :param min_cost: lowest total cost (``inf`` when none is finite)
    :param nonfinite_samples: samples with a non-finite total this step
    :param reset: True when the guard reset the warm start instead of updating
    """

    weights: torch.Tensor
    total: torch.Tensor
    ess: float
    min_cost: float
    nonfinite_samples: int
    reset: bool


class MPPI:
    """Shared MPPI machinery (see the module docstring); subclassed by the two levels.

    Symbols: ``K`` = ``num_samples``, ``H`` = horizon, ``A`` = ``robot.n_action``,
    ``beta`` = ``temperature`` (eq. 18's ``lambda``), ``gamma`` = ``discount`` (eq. 19/27),
    ``alpha_mu`` / ``alpha_sigma`` = step sizes of eq. 25/26.

    :param cfg: component config (``robot``, ``num_samples``, ``temperature``,
        ``step_size_mean``, ``costs`` and one section per term, ``arm_mount``, ``dtype``,
        ``device``)
    :param robot: :class:`~hmppi_ros.core.description.RobotDescription`
    :param dt: ``(H,)`` step lengths of the rollouts, s
    :param bounds: ``(A,)`` symmetric action bounds
    :param discount: ``gamma`` of eq. 19, or None for a plain sum over the steps
    :param shift: :class:`TimeShift` mode
    :param std: ``(A, H)`` initial sampling std (the covariance blend adapts it), or None
    :param update_cov: blend the covariance (eq. 26; joint-major layout only)
    :param step_size_cov: ``alpha_sigma``
    :param min_std: floor of the adapted std
    :param kinematics: build the forward kinematics even when no cost term needs it
    :param compile_fk: ``torch.compile`` the batched forward kinematics
    :param layout: ``joint`` (samples ``(A, K, H)``, mean ``(A, H)``) or ``sample`` (samples
        ``(K, H, A)``, mean ``(H, A)``), all contiguous
    :param keep_rollouts: keep the last rollout and each term's costs by reference (for
        :meth:`sample_hands` and :meth:`~hmppi_ros.core.costs.CostManager.shares`); off, the
        allocator reuses every step's buffers at once (the 200 Hz controller)
    """

    def __init__(self, cfg, robot, dt, bounds, discount=None, shift='hold', std=None,
                 update_cov=False, step_size_cov=0.0, min_std=0.0, kinematics=False,
                 compile_fk=False, layout='joint', keep_rollouts=False):
        self.cfg = cfg
        self.robot = robot
        self.mobile = robot.mobile
        self.n_joints = robot.n_joints
        self.n_act = robot.n_action
        self._opts = tensor_options(cfg)
        self.dtype = self._opts['dtype']
        self.device = self._opts['device']
        self.num_samples = int(cfg.num_samples)
        self.dt = np.asarray(dt, dtype=float)
        self.horizon = len(self.dt)
        self.knot_times = np.concatenate([[0.0], np.cumsum(self.dt)])
        self.integrator = Integrator(self.dt, self.mobile, **self._opts)
        self._sample_major = layout == 'sample'
        self.time_shift = TimeShift(self.dt, shift, steps_first=self._sample_major, **self._opts)

        mount = tuple(getattr(cfg, 'arm_mount', None) or robot.arm_mount)
        world_file = getattr(cfg, 'world_file', '')
        self.world = load_world(resolve_world(world_file)) if world_file else None
        ctx = CostContext(robot, self.dtype, self.device, self.integrator.dt, arm_mount=mount,
                          world=self.world)
        self.keep_rollouts = bool(keep_rollouts)
        self.costs = CostManager(build_costs(cfg.costs, cfg, ctx), track=self.keep_rollouts)
        self.terms = self.costs.terms
        self.needs_ee = self.costs.needs_ee
        self._prepare_terms()
        self.kinematics = None
        self._fk = None
        if self.needs_ee or self.costs.uses_spheres or kinematics:
            self.kinematics = ArmKinematics(robot, arm_mount=mount, **self._opts)
            self._fk = self.kinematics.forward_world
            if compile_fk:
                # Inductor otherwise inlines sin/cos into every output and recomputes them.
                self._fk = torch.compile(self.kinematics.forward_world, dynamic=False,
                                         options={'realize_opcount_threshold': 1})

        bounds = [float(b) for b in bounds]
        if len(bounds) != self.n_act:
            raise ValueError(f'{self.n_act} action bounds needed, got {len(bounds)}')
        self._bound_runs = bound_runs(bounds)
        self.gamma = None if discount is None else torch.as_tensor(
            float(discount) ** np.arange(self.horizon), **self._opts)
        self.beta = float(cfg.temperature)
        self.alpha_mu = float(cfg.step_size_mean)
        # 0-dim tensors: the same float arithmetic as Python scalars without converting a
        # scalar per op in the hot loop.
        self._neg_beta = torch.tensor(-self.beta, **self._opts)
        self._alpha = torch.tensor(self.alpha_mu, **self._opts)
        self._keep = torch.tensor(1.0 - self.alpha_mu, **self._opts)
        self._keep_f = 1.0 - self.alpha_mu
        self.update_cov = bool(update_cov)
        self.alpha_sigma = float(step_size_cov)
        self.min_std = float(min_std)
        self.init_std = None if std is None else torch.as_tensor(std, **self._opts)
        a, k, h = self.n_act, self.num_samples, self.horizon
        if layout == 'joint':
            self.actions = torch.empty(a, k, h, **self._opts)
            self._blend = self._blend_joint_major
        elif layout == 'sample':
            if self.update_cov:
                raise ValueError('update_cov needs the joint-major layout')
            self.actions = torch.empty(k, h, a, **self._opts)
            self._blend = self._blend_sample_major
        else:
            raise ValueError(f'unknown sample layout "{layout}"')
        # One bound for every action dimension: one clamp on the whole buffer.
        self._one_bound = self._bound_runs[0][2] if len(self._bound_runs) == 1 else None
        self.nonfinite_resets = 0
        self._last = None          # (rollout, q0, base0, total) of the last iteration

    def set_world(self, world):
        """Use another obstacle world in the collision terms (rebuilds their constants).

        :param world: :class:`~hmppi_ros.core.world.ObstacleWorld` or None (no obstacles)
        """
        self.world = world
        self.costs.set_world(world)
        self._prepare_terms()

    def _prepare_terms(self):
        """Let the terms compile for this problem size; read what they need from a rollout."""
        self.costs.warm_up(self.num_samples, self.horizon)
        self.needs_spheres = self.costs.needs_spheres
        self.needs_sphere_frames = self.costs.needs_sphere_frames

    # ------------------------------------------------------------------ warm start

    def reset_warm_start(self):
        """Zero the mean; restore the initial std. Subclasses add their own warm state."""
        if self._sample_major:
            self.mean = torch.zeros(self.horizon, self.n_act, **self._opts)
        else:
            self.mean = torch.zeros(self.n_act, self.horizon, **self._opts)
        if self.init_std is not None:
            self.std = self.init_std.clone()

    def shift(self, elapsed):
        """Move the warm start forward by ``elapsed`` seconds (:class:`TimeShift`).

        Subclasses that keep more ``(A, H)`` sequences shift them with the returned operator
        and ``self.time_shift.apply``.

        :param elapsed: seconds since the previous call
        :returns: the operator used (None when nothing moved)
        """
        ts = self.time_shift
        op = ts.operator(elapsed)
        self.mean = ts.apply(op, self.mean)
        if self.update_cov:
            self.std = ts.apply(op, self.std)
        return op

    # ------------------------------------------------------------------ hot path

    def clamp_(self, actions):
        """Clamp the sample buffer to the action bounds, in place.

        :param actions: :attr:`actions` (``(A, K, H)`` joint-major, ``(K, H, A)`` sample-major)
        :returns: ``actions``
        """
        if self._one_bound is not None:
            return actions.clamp_(-self._one_bound, self._one_bound)
        for start, stop, b in self._bound_runs:
            part = actions[..., start:stop] if self._sample_major else actions[start:stop]
            part.clamp_(-b, b)
        return actions

    def evaluate(self, actions, q0, qd0, base0=None):
        """Roll out joint-major action sequences and return their per-step costs.

        :param actions: :attr:`actions` (or a tensor of the same layout)
        :param q0: ``(n,)`` joint positions, rad
        :param qd0: ``(n,)`` joint velocities, rad/s
        :param base0: ``(3,)`` base pose ``x, y, yaw`` (mobile only)
        :returns: ``(costs (K, H), rollout)``
        """
        if self._sample_major:
            rollout = self.integrator.rollout_sample_major(q0, qd0, actions, base0,
                                                           joint_major_state=True)
        else:
            rollout = self.integrator.rollout_joint_major(q0, qd0, actions, base0)
        if self.needs_ee or self.needs_spheres or self.needs_sphere_frames:
            base = None if rollout.base is None else state_rows(rollout.base)
            q = state_rows(rollout.q) if rollout.q_jm is None else rollout.q_jm.reshape(
                self.n_joints, -1).T
            if self.needs_spheres or self.needs_sphere_frames:
                # One chain pass for the hand frames and the sphere-carrying link frames.
                rollout.ee, frames = self.kinematics.forward_world_with_frames(q, base)
                rollout.sphere_frames = frames
                if self.needs_spheres:
                    rollout.spheres = self.kinematics.centres_from_frames(frames)
            else:
                rollout.ee = self._fk(q, base)
        if self.keep_rollouts:
            self._last = (rollout, q0, base0, None)
        costs = self.costs(rollout)
        # The link frames (~9 MB at 1000 x 20) are for the costs only: dropped now, so a kept
        # rollout does not pin them and the allocator reuses their memory next step.
        rollout.sphere_frames = rollout.spheres = None
        return costs, rollout

    def update(self, actions, costs):
        """Weight the samples and blend the mean (eq. 19, 25-27), behind the non-finite guard.

        :param actions: the evaluated :attr:`actions`
        :param costs: ``(K, H)`` their per-step costs
        :returns: :class:`Update`
        """
        total = costs @ self.gamma if self.gamma is not None else costs.sum(-1)   # eq. 19
        w = torch.softmax(total / self._neg_beta, dim=0)                          # eq. 27
        ess = 1.0 / float(torch.dot(w, w))
        extremes = torch.aminmax(total)
        lo = extremes.min.item()
        bad = 0
        # One check for all three: a NaN anywhere, or -inf + inf, makes the sum non-finite.
        if not math.isfinite(lo + extremes.max.item() + ess):
            w, ess, lo, bad = self._guarded_weights(total)
            if w is None:
                self.nonfinite_resets += 1
                self.reset_warm_start()
                self._keep_total(total)
                return Update(torch.zeros_like(total), total, 0.0, lo, bad, True)
        self.mean = self._blend(w, actions)                                       # eq. 25
        if self.update_cov:                                     # eq. 26, diagonal per step
            d = actions - self.mean[:, None]
            var = torch.matmul(w, d * d)
            var = (1.0 - self.alpha_sigma) * self.std * self.std + self.alpha_sigma * var
            self.std = var.sqrt().clamp_(min=self.min_std)
        self._keep_total(total)
        return Update(w, total, ess, lo, bad, False)

    def _blend_joint_major(self, w, actions):
        """Eq. 25 on a joint-major buffer: ``(1 - alpha_mu) mu + alpha_mu sum_k w_k u_k``.

        :param w: ``(K,)`` weights
        :param actions: ``(A, K, H)`` contiguous
        :returns: the new ``(A, H)`` mean
        """
        weighted = torch.matmul(w, actions)                     # (A, H): sum_k w_k u_k
        return (self._keep * self.mean).add_(self._alpha * weighted)

    def _blend_sample_major(self, w, actions):
        """Eq. 25 on a sample-major buffer: one fused ``addmv`` on the ``(K, H*A)`` view.

        ``vec(mu) <- (1 - alpha_mu) vec(mu) + alpha_mu U^T w`` with ``U`` the buffer as
        ``(K, H*A)``: the weighted sum and the blend in one kernel (the joint-major buffer
        needs a batched product instead).

        :param w: ``(K,)`` weights
        :param actions: ``(K, H, A)`` contiguous
        :returns: the new ``(H, A)`` mean
        """
        k, h, a = actions.shape
        flat = torch.addmv(self.mean.view(h * a), actions.view(k, h * a).T, w,
                           beta=self._keep_f, alpha=self.alpha_mu)
        return flat.view(h, a)

    def _keep_total(self, total):
        """Remember the totals of the last evaluated rollout (for :meth:`sample_hands`)."""
        if self.keep_rollouts and self._last is not None:
            self._last = self._last[:3] + (total,)

    def _guarded_weights(self, total):
        """Weights with every non-finite total at zero weight (the guard's slow path).

        The finite totals are shifted by their minimum before the division by ``beta``, so a
        tiny temperature cannot overflow them into ``-inf``.

        :param total: ``(K,)`` totals, some not finite
        :returns: ``(w, ess, min_cost, nonfinite_samples)``; ``w`` is None when no sample is
            finite or the weights still are not
        """
        finite = torch.isfinite(total)
        n_ok = int(finite.sum())
        bad = int(total.shape[0]) - n_ok
        if n_ok == 0:
            return None, 0.0, math.inf, bad
        inf = torch.tensor(math.inf, dtype=total.dtype, device=total.device)
        z = torch.where(finite, total, inf)
        lo = float(z.min())
        w = torch.softmax((z - lo) / -self.beta, dim=0)
        ess = 1.0 / float(torch.dot(w, w))
        if not math.isfinite(ess):
            return None, 0.0, lo, bad
        return w, ess, lo, bad

    def guard_info(self, update):
        """Return the guard's entries of a step's info dict.

        :param update: :class:`Update` of this step
        """
        return {'nonfinite_resets': self.nonfinite_resets,
                'nonfinite_samples': update.nonfinite_samples}

    # ------------------------------------------------------------------ diagnostics

    def sample_hands(self, n):
        """Hand paths and costs of ``n`` samples of the last iteration (computed on demand).

        The samples are evenly spaced over the sample index (sample 0 included), so every
        group of the noise library shows. Nothing is copied during the iteration: the last
        rollout is kept by reference and its forward kinematics reused when a cost term
        computed it.

        :param n: samples wanted (clipped to ``1..K``)
        :returns: ``(hand (n, H + 1, 3), costs (n,))`` float64 numpy arrays, world frame; the
            first point of every path is the hand at the measured state
        :raises RuntimeError: before the first iteration
        """
        if not self.keep_rollouts:
            raise RuntimeError('this optimizer does not keep its rollouts (keep_rollouts)')
        if self._last is None or self._last[3] is None:
            raise RuntimeError('no rollouts yet: call the optimizer first')
        if self._fk is None:
            raise RuntimeError('no forward kinematics: no cost term needs the hand')
        rollout, q0, base0, total = self._last
        k, h = rollout.shape
        n = max(1, min(int(n), k))
        idx = torch.as_tensor(np.unique(np.linspace(0, k - 1, n).round().astype(np.int64)),
                              device=self.device)
        with torch.inference_mode():
            if rollout.ee is not None:
                p = rollout.ee.p.reshape(3, k, h)[:, idx]                  # (3, n, H)
            else:
                q = rollout.q[idx].reshape(-1, self.n_joints)
                base = None if rollout.base is None else rollout.base[idx].reshape(-1, 3)
                p = self._fk(q, base).p.reshape(3, len(idx), h)
            start = self._fk(q0[None], None if base0 is None else base0[None]).p  # (3, 1)
            paths = torch.cat([start[:, None].expand(-1, len(idx), -1), p], dim=2)
            hand = paths.permute(1, 2, 0).cpu().numpy().astype(np.float64)
            costs = total[idx].cpu().numpy().astype(np.float64)
        return hand, costs
