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
