"""World files: static obstacles (boxes with yaw, spheres) and their batched signed distances.

A world file (DESIGN §7, ``--world FILE``, parameter ``world_file``) is YAML::

    description: a wall between the start and the goals    # optional
    robot: fixed                                             # optional: fixed | mobile | ...
    obstacles:
      - {name: post, type: sphere, position: [0.45, 0.0, 0.45], radius: 0.06}
      - {name: wall, type: box, position: [0.4, 0.15, 0.4], size: [0.3, 0.02, 0.5], yaw: 0.0}
      - {name: table, type: box, position: [0.55, 0.0, 0.1], size: [0.6, 1.0, 0.2],
         contact: allowed}
    goals: [...]                                             # optional, goal-file entries

Positions are box and sphere centres in the world, ``size`` full edge lengths, ``yaw`` about
the world z axis, all in m and rad. ``contact: allowed`` marks a surface the robot may touch (a
table for force tasks); every other robot-world contact is a collision. ``robot`` and ``goals``
are ours: the robot the world was laid out for, and built-in goals in the goal-file format
(DESIGN §3) whose straight path the obstacles block; ``hmppi experiment obstacles --world
FILE`` uses them when no ``--goals`` is given. This module keeps them as plain data (the goal
parser lives in ``experiments``, above core).

:class:`WorldGeometry` turns a world into torch constants once and evaluates exact signed
distances (negative inside) of many points at once: one small matmul for all boxes (every
box's rotation and offset stacked into one ``(3, 3B)`` map), one broadcast difference for all
spheres; which kinds exist and whether any box is turned is decided at construction.
"""

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Optional

import torch
import yaml

from .description import config_dir, ConfigError

KINDS = ('box', 'sphere')
CONTACT = ('allowed', 'forbidden')
TOP_KEYS = ('description', 'robot', 'obstacles', 'goals')
ENTRY_KEYS = {
    'box': ('name', 'type', 'position', 'size', 'yaw', 'contact'),
    'sphere': ('name', 'type', 'position', 'radius', 'contact'),
}
# Largest coordinate or size accepted, m: catches unit slips (mm for m) in hand-written files.
MAX_EXTENT = 100.0


class WorldFileError(ConfigError):
    """A world file is malformed; the message names the file, the entry and the key."""


@dataclass(frozen=True)
class Obstacle:
    """One static primitive of a world.

    :param name: unique label (PyBullet body name, collision reports)
    :param kind: ``box`` or ``sphere``
    :param position: ``(3,)`` centre in the world, m
    :param size: ``(3,)`` full edge lengths of a box, m (None for a sphere)
    :param radius: sphere radius, m (None for a box)
    :param yaw: box rotation about the world z axis, rad
    :param contact_allowed: touching it is not a collision
    """

    name: str
    kind: str
    position: tuple
    size: Optional[tuple] = None
    radius: Optional[float] = None
    yaw: float = 0.0
    contact_allowed: bool = False

    @property
    def half_extents(self):
        """Half edge lengths of a box, ``(3,)`` m."""
        return tuple(0.5 * s for s in self.size)

    def to_dict(self):
        """Return the world-file form of this obstacle."""
        out = {'name': self.name, 'type': self.kind, 'position': list(self.position)}
        if self.kind == 'box':
            out['size'] = list(self.size)
            out['yaw'] = self.yaw
        else:
            out['radius'] = self.radius
        if self.contact_allowed:
            out['contact'] = 'allowed'
        return out


@dataclass(frozen=True)
class ObstacleWorld:
    """A parsed world file.

    :param obstacles: tuple of :class:`Obstacle`
    :param source: file name (or label) it was read from, for messages
    :param description: free text
    :param robot: name of the robot the world was laid out for, or None
    :param goals: the raw ``goals`` entries (goal-file format), parsed by the experiments
    """

    obstacles: tuple = ()
    source: str = '<world>'
    description: str = ''
    robot: Optional[str] = None
    goals: tuple = field(default=(), compare=False)

    def __len__(self):
        """Number of obstacles."""
        return len(self.obstacles)

    @property
    def names(self):
        """Obstacle names, in file order."""
        return tuple(o.name for o in self.obstacles)

    def forbidden(self):
        """Obstacles whose contact is a collision (all but ``contact: allowed``)."""
        return tuple(o for o in self.obstacles if not o.contact_allowed)

    def to_dict(self):
        """Return the world-file form (round-trips through :func:`parse_world`)."""
        out = {'obstacles': [o.to_dict() for o in self.obstacles]}
        if self.description:
            out['description'] = self.description
        if self.robot is not None:
            out['robot'] = self.robot
        if self.goals:
            out['goals'] = [dict(g) for g in self.goals]
        return out

    def to_yaml(self):
        """Return the world as YAML text (e.g. to send it over a ``std_msgs/String``)."""
        return yaml.safe_dump(self.to_dict(), sort_keys=False)


def _vector(value, n, where, positive=False):
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise WorldFileError(f'{where}: expected a list of {n} numbers (got {value!r})')
    return tuple(_number(v, where, positive=positive, shown=value) for v in value)


def _number(value, where, positive=False, shown=None):
    shown = value if shown is None else shown
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise WorldFileError(f'{where}: expected finite numbers (got {shown!r})')
    if positive and value <= 0.0:
        raise WorldFileError(f'{where}: must be > 0 (got {shown!r})')
    if abs(value) > MAX_EXTENT:
        raise WorldFileError(f'{where}: {value!r} m is beyond {MAX_EXTENT:g} m; sizes are in m')
    return float(value)


def _obstacle(entry, i, source):
    where = f'{source}: obstacles[{i}]'
    if not isinstance(entry, dict):
        raise WorldFileError(f'{where}: expected a mapping with name, type, position and size '
                             f'or radius (got {entry!r})')
    kind = entry.get('type')
    if kind not in KINDS:
        raise WorldFileError(f'{where}.type: expected one of {", ".join(KINDS)} (got {kind!r})')
    name = entry.get('name', f'{kind}{i}')
    if not isinstance(name, str) or not name:
        raise WorldFileError(f'{where}.name: expected a non-empty string (got {name!r})')
    where = f'{source}: obstacles[{i}] ({name})'
    allowed = ENTRY_KEYS[kind]
    unknown = set(entry) - set(allowed)
    if unknown:
        raise WorldFileError(f'{where}: unknown key(s) {", ".join(sorted(map(str, unknown)))} '
                             f'for a {kind}; allowed: {", ".join(allowed)}')
    need = ('position', 'size') if kind == 'box' else ('position', 'radius')
    for key in need:
        if key not in entry:
            raise WorldFileError(f'{where}: missing "{key}"')
    contact = entry.get('contact', 'forbidden')
    if contact not in CONTACT:
        raise WorldFileError(f'{where}.contact: expected "allowed" (or "forbidden", the '
                             f'default) (got {contact!r})')
    position = _vector(entry['position'], 3, f'{where}.position')
    if kind == 'box':
        return Obstacle(name=name, kind=kind, position=position,
                        size=_vector(entry['size'], 3, f'{where}.size', positive=True),
                        yaw=_number(entry.get('yaw', 0.0), f'{where}.yaw'),
                        contact_allowed=contact == 'allowed')
    return Obstacle(name=name, kind=kind, position=position,
                    radius=_number(entry['radius'], f'{where}.radius', positive=True),
                    contact_allowed=contact == 'allowed')


def parse_world(data, source='<world>'):
    """Validate the parsed YAML of a world file.

    :param data: mapping with an ``obstacles`` list (may be empty)
    :param source: file name used in errors
    :returns: :class:`ObstacleWorld`
    :raises WorldFileError: naming the file, the entry (index and name) and the key
    """
    if not isinstance(data, dict):
        raise WorldFileError(f'{source}: expected a mapping with an "obstacles" list '
                             f'(got {type(data).__name__})')
    unknown = set(data) - set(TOP_KEYS)
    if unknown:
        raise WorldFileError(f'{source}: unknown key(s) {", ".join(sorted(map(str, unknown)))}; '
                             f'allowed: {", ".join(TOP_KEYS)}')
    if 'obstacles' not in data:
        raise WorldFileError(f'{source}: missing "obstacles" (a list; [] for an empty world)')
    items = data['obstacles'] if data['obstacles'] is not None else []
    if not isinstance(items, list):
        raise WorldFileError(f'{source}: "obstacles" must be a list (got {items!r})')
    obstacles = tuple(_obstacle(e, i, source) for i, e in enumerate(items))
    seen = {}
    for i, o in enumerate(obstacles):
        if o.name in seen:
            raise WorldFileError(f'{source}: obstacles[{i}]: name "{o.name}" is already used by '
                                 f'obstacles[{seen[o.name]}]; names must be unique')
        seen[o.name] = i
    robot = data.get('robot')
    if robot is not None and (not isinstance(robot, str) or not robot):
        raise WorldFileError(f'{source}: "robot" must be a robot name (got {robot!r})')
    description = data.get('description') or ''
    if not isinstance(description, str):
        raise WorldFileError(f'{source}: "description" must be text (got {description!r})')
    goals = data.get('goals') or []
    if not isinstance(goals, list) or not all(isinstance(g, dict) for g in goals):
        raise WorldFileError(f'{source}: "goals" must be a list of goal mappings '
                             '({position: [x, y, z], orientation: [qx, qy, qz, qw], ...})')
    return ObstacleWorld(obstacles=obstacles, source=str(source), description=description,
                         robot=robot, goals=tuple(goals))


def load_world(path):
    """Read and validate a world file.

    :param path: YAML file
    :returns: :class:`ObstacleWorld`
    :raises WorldFileError: unreadable file, invalid YAML or an invalid entry
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise WorldFileError(f'{path}: cannot read world file: {exc.strerror}') from exc
    return world_from_yaml(text, str(path))


def world_from_yaml(text, source='<world>'):
    """Parse a world from YAML text (a file's content or a message's string).

    :param text: YAML
    :param source: label used in errors
    :returns: :class:`ObstacleWorld`
    :raises WorldFileError: invalid YAML or an invalid entry
    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise WorldFileError(f'{source}: invalid YAML: {exc}') from exc
    return parse_world(data, source)


def empty_world():
    """Return a world with no obstacles (the floor is not an obstacle)."""
    return ObstacleWorld(source='<empty>')


def worlds_dir():
    """Return the directory of the shipped example worlds (``worlds/``)."""
    return config_dir().parent / 'worlds'


def resolve_world(name_or_path):
    """Return the path of a shipped world by name (``wall``) or a given file path.

    :param name_or_path: a shipped world's stem or a path to a YAML file
    :raises WorldFileError: neither a shipped world nor an existing file
    """
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml'):
        return path
    shipped = worlds_dir() / f'{name_or_path}.yaml'
    if shipped.is_file():
        return shipped
    names = sorted(p.stem for p in worlds_dir().glob('*.yaml'))
    raise WorldFileError(f'unknown world {name_or_path!r}; shipped worlds: {names} '
                         '(or a path to a world YAML)')


class WorldGeometry:
    """Exact signed distances to a world's primitives, batched in torch.

    Built once per world (and rebuilt when the world changes); every method is one or two
    vectorised kernels per primitive kind, no loop over points or primitives.

    Box ``b`` with centre ``c_b``, yaw ``psi_b`` and half extents ``h_b``: a point ``p`` in the
    box frame is ``l = R_z(psi_b)^T (p - c_b)``, computed for all boxes at once as
    ``p A - o`` with ``A = [R_z(psi_1) ... R_z(psi_B)]`` (``(3, 3B)``) and ``o_b = R_b^T c_b``
    (one matmul); then ``e = |l| - h_b`` and ``sdf = ||max(e, 0)|| + min(max_i e_i, 0)``
    (exact: the distance to the surface outside, minus the depth inside). Sphere ``s``:
    ``sdf = ||p - c_s|| - r_s``. A world with no turned box skips the matmul for a plain
    difference.

    :param obstacles: iterable of :class:`Obstacle` (e.g. ``world.forbidden()``), or an
        :class:`ObstacleWorld` (all its obstacles)
    :param dtype: torch dtype
    :param device: torch device
    """

    def __init__(self, obstacles, dtype=torch.float32, device='cpu'):
        if isinstance(obstacles, ObstacleWorld):
            obstacles = obstacles.obstacles
        obstacles = tuple(obstacles)
        self.dtype = dtype
        self.device = torch.device(device)
        opts = {'dtype': dtype, 'device': self.device}
        boxes = [o for o in obstacles if o.kind == 'box']
        spheres = [o for o in obstacles if o.kind == 'sphere']
        #: primitive order of :meth:`distance`'s columns: boxes first, then spheres
        self.names = tuple(o.name for o in boxes) + tuple(o.name for o in spheres)
        self.n_boxes = len(boxes)
        self.n_spheres = len(spheres)
        self._box = None
        self._sphere = None
        if boxes:
            centre = torch.tensor([o.position for o in boxes], **opts)           # (B, 3)
            self.box_half = torch.tensor([o.half_extents for o in boxes], **opts)  # (B, 3)
            yaw = torch.tensor([o.yaw for o in boxes], dtype=torch.float64)
            self.turned = bool(torch.any(yaw != 0.0))
            if self.turned:
                c, s = torch.cos(yaw), torch.sin(yaw)
                # Column block b of A is R_b = R_z(yaw_b): p @ R_b = (R_b^T p^T)^T.
                rot = torch.zeros(len(boxes), 3, 3, dtype=torch.float64)
                rot[:, 0, 0], rot[:, 0, 1] = c, -s
                rot[:, 1, 0], rot[:, 1, 1] = s, c
                rot[:, 2, 2] = 1.0
                self.box_map = rot.permute(1, 0, 2).reshape(3, 3 * len(boxes)).to(**opts)
                offset = torch.einsum('bji,bj->bi', rot, centre.to(torch.float64))
                self.box_offset = offset.to(**opts)                              # (B, 3)
                self._box = self._box_turned
            else:
                self.box_centre = centre
                self._box = self._box_aligned
        if spheres:
            self.sphere_centre = torch.tensor([o.position for o in spheres], **opts)  # (Sp, 3)
            self.sphere_radius = torch.tensor([o.radius for o in spheres], **opts)    # (Sp,)
            self._sphere = self._sphere_sdf
        self._kinds = [f for f in (self._box, self._sphere) if f is not None]

    def __len__(self):
        """Number of primitives ``P``."""
        return self.n_boxes + self.n_spheres

    # Per-kind kernels: (M, 3) points -> (M, B) or (M, Sp) signed distances.

    def _box_aligned(self, p):
        e = (p[:, None, :] - self.box_centre).abs() - self.box_half
        return self._box_sdf(e)

    def _box_turned(self, p):
        local = (p @ self.box_map).view(p.shape[0], self.n_boxes, 3) - self.box_offset
        return self._box_sdf(local.abs() - self.box_half)

    @staticmethod
    def _box_sdf(e):
        """``e = |l| - h``, ``(M, B, 3)`` -> ``(M, B)``."""
        out = e.clamp(min=0.0)
        return (out * out).sum(-1).sqrt() + e.amax(-1).clamp(max=0.0)

    def _sphere_sdf(self, p):
        d = p[:, None, :] - self.sphere_centre
        return (d * d).sum(-1).sqrt() - self.sphere_radius

    # Public batched queries.

    def distance(self, points):
        """Signed distance of every point to every primitive (negative inside).

        :param points: ``(M, 3)`` world positions, m
        :returns: ``(M, P)``, columns in :attr:`names` order (boxes, then spheres)
        """
        if not self._kinds:
            return points.new_zeros(points.shape[0], 0)
        parts = [f(points) for f in self._kinds]
        return parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)

    def nearest(self, points):
        """Signed distance of every point to the nearest primitive.

        :param points: ``(M, 3)`` world positions, m
        :returns: ``(M,)``; ``+inf`` in a world without primitives
        """
        out = None
        for f in self._kinds:
            d = f(points).amin(-1)
            out = d if out is None else torch.minimum(out, d)
        if out is None:
            return points.new_full((points.shape[0],), math.inf)
        return out

    def sphere_clearances(self, centers, radii):
        """Clearance of every robot sphere: nearest surface distance minus its radius.

        :param centers: ``(..., S, 3)`` sphere centres in the world, m (e.g. ``(K, H, S, 3)``)
        :param radii: ``(S,)`` radii, m
        :returns: ``(..., S)``, negative when a sphere penetrates a primitive
        """
        lead = centers.shape[:-1]
        return self.nearest(centers.reshape(-1, 3)).view(lead) - radii

    def clearance(self, centers, radii):
        """Smallest clearance over the robot's spheres and the world's primitives.

        :param centers: ``(K, H, S, 3)`` sphere centres in the world, m
        :param radii: ``(S,)`` radii, m
        :returns: ``(K, H)``; ``+inf`` in a world without primitives
        """
        return self.sphere_clearances(centers, radii).amin(-1)
