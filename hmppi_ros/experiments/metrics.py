"""Trial metrics on recorded time series: reached/time-to-goal, deviation, recovery, effort.

Everything here is plain numpy on arrays sampled on sim time, so the same functions score the
lock-step runner and the ROS stack (``--ros``) and can be tested on synthetic series.
"""

import numpy as np

# DESIGN §3: "Reached" = position error < 0.01 m and orientation error < 0.1 rad, held 0.25 s.
POSITION_TOLERANCE = 0.01
ORIENTATION_TOLERANCE = 0.1
HOLD_TIME = 0.25
# Recovery after a push: EE back within 1 cm of the reference, held this long (ours).
RECOVERY_TOLERANCE = 0.01
RECOVERY_HOLD = 0.1


def hold_start(t, ok, hold, t_from=None):
    """Find the first time from which ``ok`` stays true for at least ``hold`` seconds.

    A run of true samples counts from its first sample to its last one, so with samples every
    ``dt`` a run of ``n`` samples covers ``(n - 1) dt``; the run must also not be cut short by
    the end of the series (a run that reaches the end counts only if it already covers
    ``hold``).

    :param t: ``(N,)`` increasing sample times, s
    :param ok: ``(N,)`` booleans
    :param hold: required duration, s
    :param t_from: ignore samples before this time, s (None: from the start)
    :returns: the start time of the first qualifying run, or None
    """
    t = np.asarray(t, dtype=float)
    ok = np.asarray(ok, dtype=bool)
    if t_from is not None:
        keep = t >= t_from
        t, ok = t[keep], ok[keep]
    if len(t) == 0:
        return None
    # Edges of the runs of True: starts where ok rises, ends where it falls.
    padded = np.concatenate([[False], ok, [False]])
    diff = np.diff(padded.astype(np.int8))
    starts = np.flatnonzero(diff == 1)
    ends = np.flatnonzero(diff == -1) - 1
    # Small epsilon: 0.25 s of 1 kHz samples is 250 intervals, which floats may make 0.2499999.
    for s, e in zip(starts, ends):
        if t[e] - t[s] >= hold - 1e-9:
            return float(t[s])
    return None


def reached(t, pos_err, ori_err, t_goal=0.0, pos_tol=POSITION_TOLERANCE,
            ori_tol=ORIENTATION_TOLERANCE, hold=HOLD_TIME):
    """Apply the project's "Reached" definition to a recorded error series.

    :param t: ``(N,)`` sample times, s (sim time)
    :param pos_err: ``(N,)`` position error to the goal, m
    :param ori_err: ``(N,)`` orientation error to the goal, rad
    :param t_goal: sim time at which the goal arrived, s
    :param pos_tol: position tolerance, m
    :param ori_tol: orientation tolerance, rad
    :param hold: how long both must hold, s
    :returns: ``(success, time_to_goal_s or None)``; the time runs from the goal's arrival to
        the start of the hold
    """
    ok = (np.asarray(pos_err) < pos_tol) & (np.asarray(ori_err) < ori_tol)
    start = hold_start(t, ok, hold, t_from=t_goal)
    if start is None:
        return False, None
    return True, start - t_goal


def recovery_time(t, deviation, push_start, push_end, tol=RECOVERY_TOLERANCE,
                  hold=RECOVERY_HOLD):
    """Time from a push's start until the EE is back within ``tol`` of the reference.

    Counted only after the push has ended (the wrench is still acting before that), and the
    deviation must stay under ``tol`` for ``hold`` seconds so a single crossing does not count.

    :param t: ``(N,)`` sample times, s
    :param deviation: ``(N,)`` EE distance to the reference's EE position, m
    :param push_start: push start, s
    :param push_end: push end, s
    :param tol: recovery threshold, m
    :param hold: how long it must stay under ``tol``, s
    :returns: seconds from ``push_start``, or None if it never recovers
    """
    start = hold_start(t, np.asarray(deviation) < tol, hold, t_from=push_end)
    return None if start is None else start - push_start


def regain_time(t, pos_err, push_start, push_end):
    """Time from a push's start until the goal error is back to its value at the push start.

    The reference-deviation recovery restarts at every replan; this one measures how long the
    push set the task back.

    :param t: ``(N,)`` sample times, s
    :param pos_err: ``(N,)`` EE position error to the goal, m
    :param push_start: push start, s
    :param push_end: push end, s
    :returns: seconds from ``push_start``, or None if never regained
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(pos_err, dtype=float)
    before = t < push_start
    if not np.any(before):
        return None
    level = e[np.flatnonzero(before)[-1]]
    after = np.flatnonzero((t >= push_end) & (e <= level))
    return None if len(after) == 0 else float(t[after[0]] - push_start)


def path_length(positions):
    """Length of a polyline, m.

    :param positions: ``(N, d)`` points
    """
    p = np.asarray(positions, dtype=float)
    if len(p) < 2:
        return 0.0
    d = np.diff(p, axis=0)
    return float(np.sqrt((d * d).sum(-1)).sum())


# Motion quality (issue 17), ours.
# Straight distances below these are too short for a ratio to mean anything: None instead.
MIN_STRAIGHT_M = 0.01
MIN_BASE_STRAIGHT_M = 0.05
# Jerk: joint velocities are averaged over bins of this many sim seconds before differencing.
JERK_WINDOW_S = 0.05
# Base heading changes: yaw rates below this magnitude count as "not turning", rad/s.
YAW_RATE_THRESHOLD = 0.05


def _until(t, t_end):
    """Sample mask of ``t <= t_end`` (all samples when ``t_end`` is None)."""
    t = np.asarray(t, dtype=float)
    if t_end is None:
        return np.ones(len(t), dtype=bool)
    return t <= t_end + 1e-12


def path_ratio(t, positions, goal, t_end=None, min_straight=MIN_STRAIGHT_M):
    """Hand path length over the straight start-to-goal distance (1.0 = a straight line).

    The path runs from the first sample up to ``t_end`` (the time the goal is reached, or the
    whole series when None); the straight distance runs from the first sample to ``goal``.

    :param t: ``(N,)`` sample times, s
    :param positions: ``(N, d)`` hand positions
    :param goal: ``(d,)`` goal position
    :param t_end: last time counted, s (None: all)
    :param min_straight: below this straight distance, m, the ratio is None
    :returns: the ratio, or None (no samples, or start already at the goal)
    """
    p = np.asarray(positions, dtype=float)
    if len(p) == 0:
        return None
    straight = float(np.linalg.norm(np.asarray(goal, dtype=float) - p[0]))
    if straight < min_straight:
        return None
    return path_length(p[_until(t, t_end)]) / straight


def base_path_ratio(t, base_xy, t_end=None, min_straight=MIN_BASE_STRAIGHT_M):
    """Base path length over its straight displacement from start to end (1.0 = straight).

    :param t: ``(N,)`` sample times, s
    :param base_xy: ``(N, 2)`` base positions in the plane, m (extra columns are ignored)
    :param t_end: last time counted, s (None: all); the end point is the last sample kept
    :param min_straight: below this displacement, m, the ratio is None (the base barely moved)
    :returns: the ratio, or None
    """
    b = np.asarray(base_xy, dtype=float)
    if len(b) == 0:
        return None
    b = b[_until(t, t_end)][:, :2]
    straight = float(np.linalg.norm(b[-1] - b[0]))
    if straight < min_straight:
        return None
    return path_length(b) / straight


def _binned(t, x, window):
    """Means of ``t`` and of the rows of ``x`` over consecutive time bins of ``window`` s.

    :param t: ``(N,)`` sample times, s
    :param x: ``(N, n)`` values
    :param window: bin width, s
    :returns: ``(tb (B,), xb (B, n))``; empty bins and a last bin with fewer samples than the
        fullest one (cut short by the end of the series) are dropped
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float).reshape(len(t), -1)
    idx = np.floor((t - t[0]) / window + 1e-9).astype(int)
    n_bins = int(idx[-1]) + 1
    counts = np.bincount(idx, minlength=n_bins).astype(float)
    tb = np.bincount(idx, weights=t, minlength=n_bins)
    xb = np.stack([np.bincount(idx, weights=x[:, j], minlength=n_bins)
                   for j in range(x.shape[1])], axis=1)
    keep = counts > 0
    if n_bins > 1 and counts[-1] < counts[:-1].max():
        keep[-1] = False
    return tb[keep] / counts[keep], xb[keep] / counts[keep, None]


def _second_derivative(tb, xb):
    """Three-point second derivative on a possibly non-uniform grid, ``(B - 2, n)``."""
    h0 = np.diff(tb)[:-1, None]
    h1 = np.diff(tb)[1:, None]
    d0 = (xb[1:-1] - xb[:-2]) / h0
    d1 = (xb[2:] - xb[1:-1]) / h1
    return 2.0 * (d1 - d0) / (h0 + h1)


def rms_joint_jerk(t, qd, t_end=None, window=JERK_WINDOW_S):
    """RMS joint jerk, rad/s^3, from recorded joint velocities.

    Filter: the velocities are averaged over consecutive bins of ``window`` seconds of sim time
    (a box filter that also resamples; a last bin cut short is dropped), then differentiated
    twice by the three-point formula on the bin mean times. This is exact on velocities that
    are polynomials up to degree 3 in time and does not depend on the sample rate. The RMS runs
    over all bins and joints.

    :param t: ``(N,)`` sample times, s
    :param qd: ``(N, n)`` joint velocities, rad/s
    :param t_end: last time counted, s (None: all)
    :param window: bin width, s
    :returns: the RMS jerk, or None when fewer than 3 bins are left
    """
    keep = _until(t, t_end)
    t = np.asarray(t, dtype=float)[keep]
    if len(t) < 3:
        return None
    tb, vb = _binned(t, np.asarray(qd, dtype=float)[keep], window)
    if len(tb) < 3:
        return None
    j = _second_derivative(tb, vb)
    return float(np.sqrt(np.mean(j * j)))


def base_heading_changes(t, yaw, t_end=None, window=JERK_WINDOW_S,
                         threshold=YAW_RATE_THRESHOLD):
    """How often the base reverses its turning direction, and how far it turns in total.

    The yaw (unwrapped) is averaged over bins of ``window`` s like :func:`rms_joint_jerk`; the
    yaw rate between bins is classified as left (> ``threshold``), right (< -``threshold``) or
    none. ``changes`` counts the switches between left and right (a pause between them still
    counts one switch); ``yaw_travel_rad`` is the total ``|delta yaw|`` of the binned yaw.

    :param t: ``(N,)`` sample times, s
    :param yaw: ``(N,)`` base yaw, rad
    :param t_end: last time counted, s (None: all)
    :param window: bin width, s
    :param threshold: yaw-rate dead band, rad/s
    :returns: ``(changes, yaw_travel_rad)``; ``(0, 0.0)`` with fewer than 2 bins
    """
    keep = _until(t, t_end)
    t = np.asarray(t, dtype=float)[keep]
    if len(t) < 2:
        return 0, 0.0
    tb, yb = _binned(t, np.unwrap(np.asarray(yaw, dtype=float)[keep]), window)
    if len(tb) < 2:
        return 0, 0.0
    dy = np.diff(yb[:, 0])
    rate = dy / np.diff(tb)
    sign = np.sign(rate) * (np.abs(rate) > threshold)
    sign = sign[sign != 0]
    return int(np.count_nonzero(np.diff(sign) != 0)), float(np.abs(dy).sum())


def motion_metrics(series, t_end=None, goal=None, mobile=False):
    """The motion-quality fields of one trial (``results.json``).

    :param series: a trial's series: ``t``, ``ee_pos`` (N, 3), ``qd`` (N, n), ``base`` (N, 3:
        x, y, yaw)
    :param t_end: the time the goal was reached (start of the hold), s; None: the whole trial
    :param goal: ``(3,)`` goal position
    :param mobile: add the base fields
    :returns: dict with ``path_ratio``, ``rms_joint_jerk``, and when mobile ``base_path_ratio``,
        ``base_heading_changes``, ``base_yaw_travel_rad`` (None where undefined)
    """
    t = series['t']
    out = {'path_ratio': (None if goal is None else
                          path_ratio(t, series['ee_pos'], goal, t_end)),
           'rms_joint_jerk': rms_joint_jerk(t, series['qd'], t_end)}
    if mobile:
        changes, travel = base_heading_changes(t, series['base'][:, 2], t_end)
        out.update({'base_path_ratio': base_path_ratio(t, series['base'], t_end),
                    'base_heading_changes': changes, 'base_yaw_travel_rad': travel})
    return out


def torque_rms(tau):
    """Root mean square of the applied torques over time and joints, N*m.

    :param tau: ``(N, n)`` torques
    """
    tau = np.asarray(tau, dtype=float)
    return float(np.sqrt(np.mean(tau * tau))) if tau.size else 0.0


def torque_integral(t, tau):
    """Integral of the summed squared torques over time, N^2*m^2*s (an effort measure).

    :param t: ``(N,)`` sample times, s
    :param tau: ``(N, n)`` torques
    """
    t = np.asarray(t, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if len(t) < 2:
        return 0.0
    dt = np.diff(t, prepend=t[0])
    return float(((tau * tau).sum(-1) * dt).sum())


def quat_angle(q_a, q_b):
    """Geodesic angle between unit quaternions (rows ``x, y, z, w``), rad.

    :param q_a: ``(N, 4)`` or ``(4,)``
    :param q_b: ``(N, 4)`` or ``(4,)``
    """
    q_a = np.asarray(q_a, dtype=float)
    q_b = np.asarray(q_b, dtype=float)
    q_a = q_a / np.linalg.norm(q_a, axis=-1, keepdims=True)
    q_b = q_b / np.linalg.norm(q_b, axis=-1, keepdims=True)
    dot = np.abs((q_a * q_b).sum(-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def summarize(values):
    """Median, mean, min and max of the finite values of a list (None entries skipped).

    :param values: iterable of numbers or None
    :returns: dict with ``n``, ``median``, ``mean``, ``min``, ``max`` (None when empty)
    """
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if v.size == 0:
        return {'n': 0, 'median': None, 'mean': None, 'min': None, 'max': None}
    return {'n': int(v.size), 'median': float(np.median(v)), 'mean': float(v.mean()),
            'min': float(v.min()), 'max': float(v.max())}
