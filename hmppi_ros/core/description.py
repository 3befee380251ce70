"""Robot descriptions: every fact about a robot, read from ``config/robots/<name>.yaml``.

A node config or the lock-step runner names a robot (``robot: fixed | mobile | iiwa`` or a
path to a description file); everything else (joint names, limits, ready pose, the end-effector
and sensor links, the arm mount, collision spheres, the mobile base) comes from here, so adding
a robot means adding its description (and its URDF) and a node config, not editing code.

A description may ``inherit`` another one (``mobile`` is ``fixed`` plus a base): the child's
keys replace the parent's, key by key at the top level.

URDF references are ``pybullet_data:REL`` (a file shipped in the ``pybullet_data`` wheel),
``package:REL`` (relative to this package's share or source tree) or a plain relative path
(relative to the description file that names it, for robots kept outside the package); nothing
shipped names a machine path.
"""

from dataclasses import dataclass, field
import functools
from pathlib import Path

import numpy as np
import yaml


class ConfigError(ValueError):
    """A configuration value is unknown, of the wrong type or out of range.

    Defined here, the leaf of ``core`` (re-exported by :mod:`hmppi_ros.core.config`), so that
    the config can validate robot names against the descriptions without an import cycle.
    """


def read_yaml_file(path, error=ConfigError, what='file'):
    """Read a YAML file, turning I/O and syntax errors into ``error`` naming the file.

    :param path: file path
    :param error: exception class to raise (taking one message argument)
    :param what: what the file is, for the message (``goal file``, ``world file``)
    :returns: the parsed YAML data
    :raises error: ``PATH: cannot read WHAT: REASON`` or ``PATH: invalid YAML: DETAIL``
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise error(f'{path}: cannot read {what}: {exc.strerror}') from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise error(f'{path}: invalid YAML: {exc}') from exc


def config_dir():
    """Return the directory holding the shipped ``config/*.yaml`` files."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory('hmppi_ros')) / 'config'
        if share.is_dir():
            return share
    except Exception:  # noqa: BLE001 - no ament index (plain checkout): use the source tree
        pass
    return Path(__file__).resolve().parents[2] / 'config'

_ARM_KEYS = ('name', 'description', 'urdf', 'base_link', 'ee_link', 'ft_link', 'joints',
             'held_joints', 'q_min', 'q_max', 'qd_max', 'tau_max', 'ready_q', 'kp', 'kd',
             'shoulder_height', 'reach', 'collision_spheres', 'arm_mount', 'base')
# Optional keys and their defaults (None: computed, see load_robot).
_OPTIONAL = {'posture_weights': None}
_BASE_KEYS = ('urdf', 'link', 'mount_joint', 'size', 'wheel_positions', 'wheel_radius',
              'max_velocity', 'collision_spheres')
PER_JOINT = ('q_min', 'q_max', 'qd_max', 'tau_max', 'ready_q', 'kp', 'kd', 'posture_weights')


@dataclass(frozen=True)
class Sphere:
    """A collision sphere fixed to a link: ``center`` (3,) in the link frame, m; ``radius`` m."""

    link: str
    center: tuple
    radius: float


@dataclass(frozen=True)
class BaseDescription:
    """A planar holonomic base carrying the arm (state ``x, y, yaw``; action ``vx, vy, w``)."""

    urdf: str
    link: str
    mount_joint: str
    size: tuple
    wheel_positions: np.ndarray     # (W, 2) m, base frame
    wheel_radius: float
    max_velocity: tuple             # vx, vy (m/s), w (rad/s)
    collision_spheres: tuple = ()   # Spheres on ``link``

    #: base state / action dimension (x, y, yaw / vx, vy, w)
    dof = 3


@dataclass(frozen=True)
class RobotDescription:
    """One robot: an arm on a fixed base, or on a :class:`BaseDescription`.

    Per-joint arrays are ``(n_joints,)`` float64 numpy arrays in ``joints`` order.
    """

    name: str
    description: str
    urdf: str
    base_link: str
    ee_link: str
    ft_link: str
    joints: tuple
    held_joints: dict
    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    tau_max: np.ndarray
    ready_q: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    posture_weights: np.ndarray
    shoulder_height: float
    reach: float
    collision_spheres: tuple
    arm_mount: tuple
    base: BaseDescription = None
    source: str = field(default='', compare=False)

    @property
    def n_joints(self):
        """Number of controlled arm joints (the torque command's length)."""
        return len(self.joints)

    @property
    def mobile(self):
        """True when the arm rides on a base."""
        return self.base is not None

    @property
    def n_base(self):
        """Base state / action dimension: 3 on a mobile base, else 0."""
        return BaseDescription.dof if self.base is not None else 0

    @property
    def n_action(self):
        """Planner and controller action size: joint accelerations, then the base twist."""
        return self.n_joints + self.n_base

    @property
    def base_joint_names(self):
        """Names of the base coordinates on ``reference_trajectory`` (DESIGN §3)."""
        return ('base_x', 'base_y', 'base_yaw') if self.base is not None else ()

    def urdf_path(self):
        """Resolve :attr:`urdf` to a file path."""
        return resolve_urdf(self.urdf)

    def base_urdf_path(self):
        """Resolve the base URDF (mobile only)."""
        return resolve_urdf(self.base.urdf)


def robots_dir():
    """Return the directory of the shipped robot descriptions (``config/robots``)."""
    return config_dir() / 'robots'


def robot_names():
    """Names of the shipped robot descriptions, sorted."""
    return sorted(p.stem for p in robots_dir().glob('*.yaml'))


def resolve_urdf(ref):
    """Turn a ``pybullet_data:REL``, ``package:REL`` or ``file:ABS`` reference into a path.

    ``file:`` references are made by the loader from paths relative to a description file.

    :param ref: the reference string
    :raises ConfigError: an unknown scheme or a missing file
    """
    scheme, _, rel = str(ref).partition(':')
    if scheme == 'pybullet_data':
        import pybullet_data  # data only: does not import pybullet itself
        path = Path(pybullet_data.getDataPath()) / rel
    elif scheme == 'package':
        path = config_dir().parent / rel
    elif scheme == 'file':
        path = Path(rel)
    else:
        raise ConfigError(f'URDF reference {ref!r} must start with pybullet_data: or package:, '
                          'or be a path relative to its description file')
    if not path.is_file():
        raise ConfigError(f'URDF {ref!r} not found at {path}')
    return path


def _read(name_or_path, seen=()):
    path = Path(name_or_path)
    if path.suffix not in ('.yaml', '.yml'):
        path = robots_dir() / f'{name_or_path}.yaml'
        if not path.is_file():
            raise ConfigError(f'unknown robot {name_or_path!r}; robots: {robot_names()} '
                              '(or a path to a description YAML)')
    if not path.is_file():
        raise ConfigError(f'robot description {path} not found')
    if str(path) in seen:
        raise ConfigError(f'robot description {path}: inherit cycle')
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: a robot description is a mapping')
    for holder in (data, data.get('base')):
        ref = holder.get('urdf') if isinstance(holder, dict) else None
        if isinstance(ref, str) and ref.partition(':')[0] not in ('pybullet_data', 'package',
                                                                   'file'):
            holder['urdf'] = f'file:{(path.parent / ref).resolve()}'  # relative to this file
    parent = data.pop('inherit', None)
    if parent is not None:
        base, _ = _read(parent, seen + (str(path),))
        base.update(data)
        data = base
    return data, path


def _array(data, key, n, src):
    v = np.asarray(data[key], dtype=np.float64).reshape(-1)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ConfigError(f'{src}: {key} must be {n} finite numbers, got {data[key]!r}')
    return v


def _spheres(items, src, link=None):
    out = []
    for s in items or ():
        c = tuple(float(x) for x in s['center'])
        if len(c) != 3 or float(s['radius']) <= 0:
            raise ConfigError(f'{src}: bad collision sphere {s!r}')
        out.append(Sphere(link=s.get('link', link), center=c, radius=float(s['radius'])))
    return tuple(out)


@functools.lru_cache(maxsize=None)
def load_robot(name_or_path):
    """Load a robot description by name (``config/robots/<name>.yaml``) or file path.

    :param name_or_path: ``fixed``, ``mobile``, ``iiwa``, ... or a ``.yaml`` path
    :returns: :class:`RobotDescription` (cached, immutable)
    :raises ConfigError: unknown robot, unknown or missing keys, wrong lengths, bad limits
    """
    data, path = _read(name_or_path)
    src = str(path)
    unknown = set(data) - set(_ARM_KEYS) - set(_OPTIONAL)
    missing = set(_ARM_KEYS) - set(data)
    if unknown or missing:
        raise ConfigError(f'{src}: unknown keys {sorted(unknown)}, missing keys '
                          f'{sorted(missing)}')
    joints = tuple(str(j) for j in data['joints'])
    n = len(joints)
    if n < 1 or len(set(joints)) != n:
        raise ConfigError(f'{src}: joints must be distinct names')
    if data.get('posture_weights') is None:
        data['posture_weights'] = [1.0] * n
    arrays = {k: _array(data, k, n, src) for k in PER_JOINT}
    if np.any(arrays['posture_weights'] < 0):
        raise ConfigError(f'{src}: posture_weights must be >= 0')
    if np.any(arrays['q_min'] >= arrays['q_max']):
        raise ConfigError(f'{src}: q_min must be below q_max for every joint')
    for k in ('qd_max', 'tau_max'):
        if np.any(arrays[k] <= 0):
            raise ConfigError(f'{src}: {k} must be positive')
    if np.any(arrays['ready_q'] < arrays['q_min']) or np.any(arrays['ready_q'] > arrays['q_max']):
        raise ConfigError(f'{src}: ready_q lies outside [q_min, q_max]')
    mount = tuple(float(v) for v in data['arm_mount'])
    if len(mount) != 3:
        raise ConfigError(f'{src}: arm_mount must be 3 numbers')
    base = None
    if data['base'] is not None:
        b = data['base']
        bad = set(b) ^ set(_BASE_KEYS)
        if bad:
            raise ConfigError(f'{src}: base keys must be {list(_BASE_KEYS)}; check {sorted(bad)}')
        wheels = np.asarray(b['wheel_positions'], dtype=np.float64)
        if wheels.ndim != 2 or wheels.shape[1] != 2:
            raise ConfigError(f'{src}: base.wheel_positions must be a list of [x, y]')
        base = BaseDescription(
            urdf=str(b['urdf']), link=str(b['link']), mount_joint=str(b['mount_joint']),
            size=tuple(float(v) for v in b['size']), wheel_positions=wheels,
            wheel_radius=float(b['wheel_radius']),
            max_velocity=tuple(float(v) for v in b['max_velocity']),
            collision_spheres=_spheres(b['collision_spheres'], src, link=str(b['link'])))
    return RobotDescription(
        name=str(data['name']), description=str(data['description']), urdf=str(data['urdf']),
        base_link=str(data['base_link']), ee_link=str(data['ee_link']),
        ft_link=str(data['ft_link']), joints=joints,
        held_joints={str(k): float(v) for k, v in (data['held_joints'] or {}).items()},
        shoulder_height=float(data['shoulder_height']), reach=float(data['reach']),
        collision_spheres=_spheres(data['collision_spheres'], src), arm_mount=mount,
        base=base, source=src, **arrays)
