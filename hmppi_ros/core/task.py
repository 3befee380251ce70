"""Wipe tasks: the task-file format (DESIGN §7) and the geometry and timing of a stroke.

A task file is a YAML list of tasks::

    - name: stroke_30cm
      robot: fixed                        # a robot description name (config/robots)
      table: {position: [0.55, 0.0], size: [0.6, 1.0], height: 0.2}   # top at z = height
      path: [[0.45, -0.15], [0.45, 0.15]] # x, y on the table top, world, m; a polyline
      force: 10.0                         # N, desired normal force on the table
      speed: 0.05                         # m/s along the path
      pushes: [{time: 3.0, force: [0.0, 20.0, 0.0], duration: 0.2, link: panda_hand}]
      timeout: 40.0                       # s of sim time (default: from the path's duration)

Optional keys beyond DESIGN §7: ``acceleration`` (m/s^2, the ramp of the speed profile at the
ends and at sharp corners, default 0.1), ``corner_angle`` (deg: turns sharper than this stop
the reference, default 30), ``orientation`` (tool quaternion ``x, y, z, w`` in the world;
default: the tool pointing into the table with the hand's initial heading). A push's ``link``
defaults to the robot's ``ee_link`` and its time counts from the task's start.

:func:`load_tasks` validates everything and raises :class:`TaskFileError` with the file, the
task and the key in the message; nothing half-read is returned.

Geometry (:class:`PathGeometry`): arc-length parametrisation of the polyline, the point and
tangent at an arc length, and the projection of a point (cross-track and along-track error).
Timing (:class:`SpeedProfile`): the arc length the reference has reached at time ``t`` for the
task's speed, with acceleration-limited ramps where the reference starts, ends or turns sharply
(a wiping pad cannot turn a 150-degree zigzag corner at 5 cm/s without stopping). All of it is
numpy and batched: ``(M,)`` times or ``(M, 2)`` points in, ``(M, ...)`` out.
"""

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import List, Optional, Tuple

import numpy as np
import yaml

TASK_KEYS = ('name', 'robot', 'table', 'path', 'force', 'speed', 'pushes', 'timeout',
             'acceleration', 'corner_angle', 'orientation')
REQUIRED = ('name', 'robot', 'table', 'path', 'force', 'speed')
TABLE_KEYS = ('position', 'size', 'height')
PUSH_KEYS = ('time', 'force', 'torque', 'duration', 'link')
MAX_FORCE = 60.0        # N, largest accepted desired force
MAX_SPEED = 0.5         # m/s
MIN_SEGMENT = 1e-4      # m, shorter path segments are an error (repeated points)
EDGE_MARGIN = 0.02      # m, the path keeps this far inside the table's edges
# Time the reference needs besides the stroke itself (approach, descent, settle), s.
TIMEOUT_ALLOWANCE = 20.0


class TaskFileError(ValueError):
    """A task file is malformed; the message names the file, the task and the key."""


@dataclass(frozen=True)
class TaskPush:
    """A wrench on a link during a task.

    :param time: start, s after the task's start (sim time)
    :param force: ``(3,)`` world-frame force, N
    :param duration: s
    :param link: link name; None means the robot's ``ee_link``
    :param torque: ``(3,)`` world-frame torque, N*m
    """

    time: float
    force: tuple
    duration: float = 0.2
    link: Optional[str] = None
    torque: tuple = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Table:
    """The task's table top: centre ``position`` (x, y), full ``size`` (x, y), ``height``, m."""

    position: tuple
    size: tuple
    height: float

    def contains(self, xy, margin=0.0):
        """True when the world ``(x, y)`` lies on the top, ``margin`` inside its edges.

        :param xy: ``(2,)`` m
        :param margin: m
        """
        d = np.abs(np.asarray(xy, float) - np.asarray(self.position, float))
        return bool(np.all(d <= np.asarray(self.size, float) / 2.0 - margin))


@dataclass
class WipeTask:
    """One validated task (see the module docstring for the file format).

    :param name: label
    :param robot: robot description name
    :param table: :class:`Table`
    :param path: ``(N, 2)`` polyline on the top, world x, y, m
    :param force: desired normal force, N
    :param speed: speed along the path, m/s
    :param pushes: :class:`TaskPush` list, in time order
    :param timeout: sim seconds from the task's start
    :param acceleration: speed-profile ramp, m/s^2
    :param corner_angle: turns sharper than this stop the reference, deg
    :param orientation: tool quaternion ``x, y, z, w`` (world) or None (default heading)
    """

    name: str
    robot: str
    table: Table
    path: np.ndarray
    force: float
    speed: float
    pushes: List[TaskPush] = field(default_factory=list)
    timeout: float = 60.0
    acceleration: float = 0.1
    corner_angle: float = 30.0
    orientation: Optional[Tuple[float, float, float, float]] = None

    @property
    def geometry(self):
        """The path's :class:`PathGeometry` (built once)."""
        g = getattr(self, '_geometry', None)
        if g is None:
            g = PathGeometry(self.path)
            self._geometry = g
        return g

    def profile(self):
        """The reference timing, :class:`SpeedProfile`."""
        return SpeedProfile(self.geometry, self.speed, self.acceleration, self.corner_angle)

    def to_dict(self):
        """The task-file form of this task."""
        d = {'name': self.name, 'robot': self.robot,
             'table': {'position': list(self.table.position), 'size': list(self.table.size),
                       'height': self.table.height},
             'path': self.path.tolist(), 'force': self.force, 'speed': self.speed,
             'timeout': self.timeout, 'acceleration': self.acceleration,
             'corner_angle': self.corner_angle}
        if self.pushes:
            d['pushes'] = [{'time': p.time, 'force': list(p.force), 'duration': p.duration,
                            'torque': list(p.torque), **({'link': p.link} if p.link else {})}
                           for p in self.pushes]
        if self.orientation is not None:
            d['orientation'] = list(self.orientation)
        return d


# ------------------------------------------------------------------------------------------
# Parsing.

def _fail(where, msg):
    raise TaskFileError(f'{where}: {msg}')


def _number(where, key, v, lo=None, hi=None, lo_open=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        _fail(where, f'{key} must be a finite number, got {v!r}')
    v = float(v)
    if lo is not None and (v <= lo if lo_open else v < lo):
        _fail(where, f'{key} must be {">" if lo_open else ">="} {lo:g}, got {v:g}')
    if hi is not None and v > hi:
        _fail(where, f'{key} must be <= {hi:g}, got {v:g}')
    return v


def _vector(where, key, v, n):
    if not isinstance(v, (list, tuple)) or len(v) != n:
        _fail(where, f'{key} must be a list of {n} numbers, got {v!r}')
    return tuple(_number(where, f'{key}[{i}]', x) for i, x in enumerate(v))


def _check_keys(where, data, allowed, required=()):
    if not isinstance(data, dict):
        _fail(where, f'must be a mapping, got {type(data).__name__}')
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        _fail(where, f'unknown key(s) {", ".join(map(str, unknown))}; allowed: '
                     f'{", ".join(allowed)}')
    missing = [k for k in required if k not in data]
    if missing:
        _fail(where, f'missing key(s) {", ".join(missing)}')


def parse_task(data, where='task', robots=None):
    """Validate one task mapping and build a :class:`WipeTask`.

    :param data: the mapping read from YAML
    :param where: location for error messages (file and index)
    :param robots: allowed robot names (None: any non-empty name)
    :raises TaskFileError: on any problem, naming the key
    """
    _check_keys(where, data, TASK_KEYS, REQUIRED)
    name = data['name']
    if not isinstance(name, str) or not name.strip():
        _fail(where, f'name must be a non-empty string, got {name!r}')
    where = f'{where} ({name})'
    robot = data['robot']
    if not isinstance(robot, str) or not robot:
        _fail(where, f'robot must be a robot name, got {robot!r}')
    if robots is not None and robot not in robots:
        _fail(where, f'robot must be one of {", ".join(robots)}, got {robot!r}')

    tw = f'{where}: table'
    _check_keys(tw, data['table'], TABLE_KEYS, TABLE_KEYS)
    t = data['table']
    pos = _vector(tw, 'position', t['position'], 2)
    size = _vector(tw, 'size', t['size'], 2)
    if min(size) <= 0:
        _fail(tw, f'size must be positive, got {list(size)}')
    height = _number(tw, 'height', t['height'], lo=0.0, lo_open=True)
    table = Table(pos, size, height)

    path = data['path']
    if not isinstance(path, (list, tuple)) or len(path) < 2:
        _fail(where, f'path must be a list of at least 2 [x, y] points, got {path!r}')
    pts = np.array([_vector(where, f'path[{i}]', p, 2) for i, p in enumerate(path)])
    seg = np.sqrt((np.diff(pts, axis=0) ** 2).sum(-1))
    for i, s in enumerate(seg):
        if s < MIN_SEGMENT:
            _fail(where, f'path[{i}] and path[{i + 1}] coincide (segment {s:.2e} m)')
    for i, p in enumerate(pts):
        if not table.contains(p, EDGE_MARGIN):
            _fail(where, f'path[{i}] = {p.tolist()} is not on the table top (at least '
                         f'{EDGE_MARGIN} m inside its edges)')

    force = _number(where, 'force', data['force'], lo=0.0, hi=MAX_FORCE, lo_open=True)
    speed = _number(where, 'speed', data['speed'], lo=0.0, hi=MAX_SPEED, lo_open=True)
    accel = _number(where, 'acceleration', data.get('acceleration', 0.1), lo=0.0, lo_open=True)
    corner = _number(where, 'corner_angle', data.get('corner_angle', 30.0), lo=0.0, hi=180.0)

    pushes = []
    raw = data.get('pushes') or []
    if not isinstance(raw, (list, tuple)):
        _fail(where, f'pushes must be a list, got {raw!r}')
    for i, p in enumerate(raw):
        pw = f'{where}: pushes[{i}]'
        _check_keys(pw, p, PUSH_KEYS, ('time', 'force'))
        link = p.get('link')
        if link is not None and (not isinstance(link, str) or not link):
            _fail(pw, f'link must be a link name, got {link!r}')
        pushes.append(TaskPush(
            time=_number(pw, 'time', p['time'], lo=0.0),
            force=_vector(pw, 'force', p['force'], 3),
            duration=_number(pw, 'duration', p.get('duration', 0.2), lo=0.0, lo_open=True),
            link=link,
            torque=_vector(pw, 'torque', p.get('torque', [0.0, 0.0, 0.0]), 3)))
    pushes.sort(key=lambda p: p.time)

    orientation = None
    if data.get('orientation') is not None:
        o = np.array(_vector(where, 'orientation', data['orientation'], 4))
        n = float(np.linalg.norm(o))
        if n < 1e-9:
            _fail(where, 'orientation is a zero quaternion')
        orientation = tuple((o / n).tolist())

    task = WipeTask(name=name, robot=robot, table=table, path=pts, force=force, speed=speed,
                    pushes=pushes, acceleration=accel, corner_angle=corner,
                    orientation=orientation)
    duration = task.profile().duration
    if 'timeout' in data:
        task.timeout = _number(where, 'timeout', data['timeout'], lo=0.0, lo_open=True)
    else:
        task.timeout = float(math.ceil(duration + TIMEOUT_ALLOWANCE))
    return task


def load_tasks(path, robots=None):
    """Read and validate a task file.

    :param path: YAML file (a list of tasks, or one task mapping)
    :param robots: allowed robot names (None: any)
    :returns: list of :class:`WipeTask`
    :raises TaskFileError: unreadable file, bad YAML, or any invalid task (nothing is returned
        then)
    """
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise TaskFileError(f'{p}: cannot read ({e.strerror or e})') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise TaskFileError(f'{p}: not valid YAML ({e})') from None
    if isinstance(data, dict):
        data = [data]
    if not isinstance(data, list) or not data:
        raise TaskFileError(f'{p}: a task file is a non-empty list of tasks')
    tasks = [parse_task(d, f'{p}: task {i}', robots) for i, d in enumerate(data)]
    names = [t.name for t in tasks]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise TaskFileError(f'{p}: duplicate task name(s) {", ".join(dup)}')
    return tasks


def task_from_text(text, robot=None, where='wipe_task'):
    """Parse one task sent as text (the ``wipe_task`` topic: a task mapping or a one-task list
    in YAML).

    :param text: YAML text
    :param robot: the robot the receiver runs (None: any)
    :param where: location for error messages
    :returns: :class:`WipeTask`
    :raises TaskFileError: bad YAML, not exactly one task, an invalid task, another robot
    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise TaskFileError(f'{where}: not valid YAML ({e})') from None
    if isinstance(data, list):
        if len(data) != 1:
            raise TaskFileError(f'{where}: one task per message, got {len(data)}')
        data = data[0]
    if not isinstance(data, dict):
        raise TaskFileError(f'{where}: a task is a mapping (DESIGN §7)')
    task = parse_task(data, where)
    if robot is not None and task.robot != robot:
        raise TaskFileError(f'{where}: task {task.name!r} is for robot {task.robot!r}, this '
                            f'stack runs {robot!r}')
    return task


def tasks_dir():
    """The shipped task files' folder: ``tasks/`` beside the shipped ``config/`` (the
    installed share folder, else the source tree's)."""
    from .description import config_dir
    share = config_dir().parent / 'tasks'
    return share if share.is_dir() else Path(__file__).resolve().parents[2] / 'tasks'


def task_path(name_or_path):
    """Resolve a built-in task name (``stroke_30cm``) or a path to a task file.

    :param name_or_path: name of a file in ``tasks/`` (without ``.yaml``) or a path
    :raises TaskFileError: neither exists
    """
    p = Path(name_or_path)
    if p.is_file():
        return p
    q = tasks_dir() / f'{name_or_path}.yaml'
    if q.is_file():
        return q
    shipped = sorted(f.stem for f in tasks_dir().glob('*.yaml'))
    raise TaskFileError(f'no task file {name_or_path!r}; built-in: {", ".join(shipped)}')


# ------------------------------------------------------------------------------------------
# Geometry.

class PathGeometry:
    """Arc-length parametrisation of a planar polyline.

    :param points: ``(N, 2)`` vertices, m (consecutive points distinct)
    """

    def __init__(self, points):
        p = np.asarray(points, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
            raise ValueError(f'a path needs (N >= 2, 2) points, got {p.shape}')
        d = np.diff(p, axis=0)
        length = np.sqrt((d * d).sum(-1))
        if np.any(length < MIN_SEGMENT):
            raise ValueError('path has coinciding consecutive points')
        self.points = p
        self.seg_length = length
        self.unit = d / length[:, None]
        #: ``(N,)`` arc length at each vertex, m
        self.arc = np.concatenate([[0.0], np.cumsum(length)])
        self.length = float(self.arc[-1])

    @property
    def n_segments(self):
        """Number of segments."""
        return len(self.seg_length)

    def turn_angles(self):
        """``(N - 2,)`` direction change at each interior vertex, rad (0: straight on)."""
        c = (self.unit[:-1] * self.unit[1:]).sum(-1)
        return np.arccos(np.clip(c, -1.0, 1.0))

    def _segment(self, s):
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        i = np.clip(np.searchsorted(self.arc, s, side='right') - 1, 0, self.n_segments - 1)
        return s, i

    def point_at(self, s):
        """Point at arc length ``s`` (clamped to the path).

        :param s: float or ``(M,)`` m
        :returns: ``(2,)`` or ``(M, 2)`` m
        """
        s, i = self._segment(s)
        return self.points[i] + (s - self.arc[i])[..., None] * self.unit[i]

    def tangent_at(self, s):
        """Unit tangent at arc length ``s`` (the segment's; at a vertex, the next one's).

        :param s: float or ``(M,)`` m
        :returns: ``(2,)`` or ``(M, 2)``
        """
        _, i = self._segment(s)
        return self.unit[i]

    def project(self, xy):
        """Nearest point of the polyline to each point.

        :param xy: ``(2,)`` or ``(M, 2)`` m
        :returns: ``(s, distance)``: arc length of the nearest point and the (unsigned)
            cross-track distance to it, each float or ``(M,)``
        """
        x = np.asarray(xy, dtype=float)
        single = x.ndim == 1
        x = np.atleast_2d(x)
        rel = x[:, None, :] - self.points[None, :-1, :]                  # (M, S, 2)
        t = np.clip((rel * self.unit[None]).sum(-1), 0.0, self.seg_length[None])
        r = rel - t[..., None] * self.unit[None]
        dist = np.sqrt((r * r).sum(-1))
        i = np.argmin(dist, axis=1)
        m = np.arange(len(x))
        s = self.arc[i] + t[m, i]
        d = dist[m, i]
        return (float(s[0]), float(d[0])) if single else (s, d)

    def along_track_error(self, xy, s_ref):
        """Signed along-path offset of points from their reference points: ``s - s_ref``.

        Positive: ahead of the reference; negative: lagging behind it. It uses the nearest
        point's arc length, so near a corner a point may project to the other leg.

        :param xy: ``(M, 2)`` m
        :param s_ref: ``(M,)`` reference arc lengths, m
        :returns: ``(M,)`` m
        """
        s, _ = self.project(xy)
        return np.asarray(s) - np.asarray(s_ref, dtype=float)


class SpeedProfile:
    """Arc length of the reference over time: constant speed with acceleration-limited ramps.

    The path is cut at every vertex that turns by more than ``corner_angle`` into runs; each
    run starts and ends at rest with a trapezoidal speed profile (cruise ``speed``, ramps of
    ``acceleration``), a triangle when the run is too short to reach cruise.

    :param geometry: :class:`PathGeometry`
    :param speed: cruise speed, m/s
    :param acceleration: ramp, m/s^2
    :param corner_angle: deg
    """

    def __init__(self, geometry, speed, acceleration=0.1, corner_angle=30.0):
        self.geometry = geometry
        self.speed = float(speed)
        self.acceleration = float(acceleration)
        if self.speed <= 0 or self.acceleration <= 0:
            raise ValueError('speed and acceleration must be positive')
        sharp = np.nonzero(geometry.turn_angles() > math.radians(corner_angle))[0] + 1
        cuts = np.concatenate([[0.0], geometry.arc[sharp], [geometry.length]])
        self.run_start = cuts[:-1]
        self.run_length = np.diff(cuts)
        v, a = self.speed, self.acceleration
        ramp = v * v / (2 * a)
        full = self.run_length >= 2 * ramp
        self.run_peak = np.where(full, v, np.sqrt(a * self.run_length))
        self.run_ramp_t = self.run_peak / a
        cruise = np.where(full, (self.run_length - 2 * ramp) / v, 0.0)
        self.run_duration = 2 * self.run_ramp_t + cruise
        self.run_t0 = np.concatenate([[0.0], np.cumsum(self.run_duration)[:-1]])
        self.duration = float(np.sum(self.run_duration))

    def arc_at(self, t):
        """Reference arc length at time ``t`` after the stroke's start (clamped).

        :param t: float or ``(M,)`` s
        :returns: float or ``(M,)`` m
        """
        tt = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.run_t0, tt, side='right') - 1, 0,
                    len(self.run_t0) - 1)
        tau = tt - self.run_t0[i]
        a = self.acceleration
        vp, tr, dur, length = self.run_peak[i], self.run_ramp_t[i], self.run_duration[i], \
            self.run_length[i]
        up = 0.5 * a * tau * tau
        cruise = 0.5 * a * tr * tr + vp * (tau - tr)
        down = length - 0.5 * a * (dur - tau) ** 2
        s = np.where(tau < tr, up, np.where(tau <= dur - tr, cruise, down))
        out = self.run_start[i] + np.clip(s, 0.0, length)
        return float(out) if np.ndim(out) == 0 else out

    def point_at(self, t):
        """Reference point at time ``t`` after the stroke's start.

        :param t: float or ``(M,)`` s
        :returns: ``(2,)`` or ``(M, 2)`` m
        """
        return self.geometry.point_at(self.arc_at(t))
