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

from .description import config_dir, ConfigError, read_yaml_file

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
    return parse_world(read_yaml_file(path, WorldFileError, 'world file'), str(path))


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

    Built once per world (and rebuilt when the world changes). Points come as three coordinate
    tensors of any one shape (the columns layout of the fused FK: ``x, y, z`` each ``(S, N)``
    with a contiguous last axis), and each primitive kind is one broadcast over a leading
    primitive axis, ``(P_kind, *shape)``, reduced with one ``amin``: no loop over points or
    primitives, and no small trailing axis of 3 to reduce over (measured several times slower
    than these elementwise kernels).

    Box ``b`` with centre ``c_b``, yaw ``psi_b`` and half extents ``h_b``: the point in the box
    frame is ``l = R_z(psi_b)^T (p - c_b)``, i.e. ``l_x = cos psi x + sin psi y - o_x``,
    ``l_y = -sin psi x + cos psi y - o_y``, ``l_z = z - c_z`` with the constant
    ``o = R_z(psi_b)^T c_b``; then ``e = |l| - h_b`` and
    ``sdf = ||max(e, 0)|| + min(max(e_x, e_y, e_z), 0)`` (exact: the distance to the surface
    outside, minus the depth inside). A world without a turned box uses ``l = p - c_b``.
    Sphere ``s``: ``sdf = ||p - c_s|| - r_s``.

    :param obstacles: iterable of :class:`Obstacle` (e.g. ``world.forbidden()``), or an
        :class:`ObstacleWorld` (all its obstacles)
    :param dtype: torch dtype
    :param device: torch device
    :param differentiable: use out-of-place kernels that autograd can differentiate (tools,
        IK checks); the default in-place kernels are for sampling planners
    """

    def __init__(self, obstacles, dtype=torch.float32, device='cpu', differentiable=False):
        if isinstance(obstacles, ObstacleWorld):
            obstacles = obstacles.obstacles
        obstacles = tuple(obstacles)
        self.dtype = dtype
        self.device = torch.device(device)
        boxes = [o for o in obstacles if o.kind == 'box']
        spheres = [o for o in obstacles if o.kind == 'sphere']
        #: primitive order of :meth:`distance`'s columns: boxes first, then spheres
        self.names = tuple(o.name for o in boxes) + tuple(o.name for o in spheres)
        self.n_boxes = len(boxes)
        self.n_spheres = len(spheres)
        self.turned = any(o.yaw != 0.0 for o in boxes)
        self.differentiable = bool(differentiable)
        if differentiable:
            self._box_sdf = self._box_sdf_functional
            self._sphere_sdf = self._sphere_sdf_functional
            self._box_aligned = self._box_aligned_functional
            self._box_turned = self._box_turned_functional
        kinds = []
        if boxes:
            self._bc = self._column([o.position for o in boxes])        # 3 x (B, 1)
            self._bh = self._column([o.half_extents for o in boxes])    # 3 x (B, 1)
            if self.turned:
                yaw = torch.tensor([o.yaw for o in boxes], dtype=torch.float64)
                c, s = torch.cos(yaw), torch.sin(yaw)
                cx, cy = (torch.tensor([o.position[i] for o in boxes], dtype=torch.float64)
                          for i in (0, 1))
                self._cos, self._sin = self._column([c.tolist(), s.tolist()], by_axis=True)
                self._off = self._column([(c * cx + s * cy).tolist(),
                                          (-s * cx + c * cy).tolist()], by_axis=True)
                kinds.append((self._box_turned, len(boxes) == 1))
            else:
                kinds.append((self._box_aligned, len(boxes) == 1))
        if spheres:
            self._sc = self._column([o.position for o in spheres])      # 3 x (Sp, 1)
            self._sr = torch.tensor([o.radius for o in spheres], dtype=dtype,
                                    device=self.device)[:, None]         # (Sp, 1)
            kinds.append((self._sphere_sdf, len(spheres) == 1))
        self._kinds = kinds

    def _column(self, values, by_axis=False):
        """Constants as ``(P, 1)`` columns, one per coordinate.

        :param values: ``P`` rows of coordinates, or (``by_axis``) one row per coordinate
        """
        t = torch.tensor(values, dtype=self.dtype, device=self.device)
        t = t if by_axis else t.T
        return [t[i][:, None].contiguous() for i in range(t.shape[0])]

    def __len__(self):
        """Number of primitives ``P``."""
        return self.n_boxes + self.n_spheres

    # Per-kind kernels: coordinates of shape (*L) -> (P_kind, *L) signed distances. The
    # constants are (P_kind, 1); ``_lead`` adds the singleton axes the broadcast needs.

    @staticmethod
    def _lead(c, ndim):
        return c.view(c.shape[0], *([1] * ndim))

    def _box_aligned(self, x, y, z):
        n = x.dim()
        cx, cy, cz = (self._lead(c, n) for c in self._bc)
        hx, hy, hz = (self._lead(h, n) for h in self._bh)
        return self._box_sdf((x - cx).abs_().sub_(hx), (y - cy).abs_().sub_(hy),
                             (z - cz).abs_().sub_(hz))

    def _box_turned(self, x, y, z):
        n = x.dim()
        c, s = self._lead(self._cos, n), self._lead(self._sin, n)
        ox, oy = self._lead(self._off[0], n), self._lead(self._off[1], n)
        cz = self._lead(self._bc[2], n)
        hx, hy, hz = (self._lead(h, n) for h in self._bh)
        lx = (c * x).addcmul_(s, y).sub_(ox)
        ly = (c * y).addcmul_(s, x, value=-1.0).sub_(oy)
        return self._box_sdf(lx.abs_().sub_(hx), ly.abs_().sub_(hy), (z - cz).abs_().sub_(hz))

    @staticmethod
    def _box_sdf(ex, ey, ez):
        """``e = |l| - h`` per axis, each ``(B, *L)`` (overwritten) -> ``(B, *L)``.

        In place where it can: on a CPU every fresh tensor of this size costs page faults,
        measured here as much as the arithmetic.
        """
        inside = torch.maximum(ex, ey)
        torch.maximum(inside, ez, out=inside).clamp_(max=0.0)
        ex.clamp_(min=0.0)
        ey.clamp_(min=0.0)
        ez.clamp_(min=0.0)
        return ex.mul_(ex).addcmul_(ey, ey).addcmul_(ez, ez).sqrt_().add_(inside)

    def _sphere_sdf(self, x, y, z):
        n = x.dim()
        cx, cy, cz = (self._lead(c, n) for c in self._sc)
        dx, dy, dz = x - cx, y - cy, z - cz
        return dx.mul_(dx).addcmul_(dy, dy).addcmul_(dz, dz).sqrt_().sub_(self._lead(self._sr, n))

    # The same kernels without in-place operations (``differentiable=True``).

    def _box_aligned_functional(self, x, y, z):
        n = x.dim()
        cx, cy, cz = (self._lead(c, n) for c in self._bc)
        hx, hy, hz = (self._lead(h, n) for h in self._bh)
        return self._box_sdf((x - cx).abs() - hx, (y - cy).abs() - hy, (z - cz).abs() - hz)

    def _box_turned_functional(self, x, y, z):
        n = x.dim()
        c, s = self._lead(self._cos, n), self._lead(self._sin, n)
        ox, oy = self._lead(self._off[0], n), self._lead(self._off[1], n)
        cz = self._lead(self._bc[2], n)
        hx, hy, hz = (self._lead(h, n) for h in self._bh)
        lx = c * x + s * y - ox
        ly = c * y - s * x - oy
        return self._box_sdf(lx.abs() - hx, ly.abs() - hy, (z - cz).abs() - hz)

    @staticmethod
    def _box_sdf_functional(ex, ey, ez):
        inside = torch.maximum(torch.maximum(ex, ey), ez).clamp(max=0.0)
        ox, oy, oz = ex.clamp(min=0.0), ey.clamp(min=0.0), ez.clamp(min=0.0)
        # + tiny inside the root keeps its gradient finite on the surface
        return (ox * ox + oy * oy + oz * oz + 1e-18).sqrt() + inside

    def _sphere_sdf_functional(self, x, y, z):
        n = x.dim()
        cx, cy, cz = (self._lead(c, n) for c in self._sc)
        dx, dy, dz = x - cx, y - cy, z - cz
        return (dx * dx + dy * dy + dz * dz).sqrt() - self._lead(self._sr, n)

    # Public batched queries.

    def nearest_xyz(self, x, y, z):
        """Signed distance to the nearest primitive, coordinates given separately (hot path).

        :param x: world x of the points, any shape ``(*L)`` (e.g. ``(S, K*H)``), m
        :param y: same shape, m
        :param z: same shape, m
        :returns: ``(*L)``; ``+inf`` in a world without primitives
        """
        out = None
        for kind, single in self._kinds:      # at most two: boxes, spheres
            d = kind(x, y, z)
            d = d[0] if single else d.amin(0)
            out = d if out is None else torch.minimum(out, d)
        if out is None:
            return torch.full_like(x, math.inf)
        return out

    def distance(self, points):
        """Signed distance of every point to every primitive (negative inside).

        :param points: ``(M, 3)`` world positions, m
        :returns: ``(M, P)``, columns in :attr:`names` order (boxes, then spheres)
        """
        if not self._kinds:
            return points.new_zeros(points.shape[0], 0)
        x, y, z = points[:, 0], points[:, 1], points[:, 2]
        return torch.cat([kind(x, y, z) for kind, _ in self._kinds], dim=0).T

    def nearest(self, points):
        """Signed distance of every point to the nearest primitive.

        :param points: ``(M, 3)`` world positions, m
        :returns: ``(M,)``; ``+inf`` in a world without primitives
        """
        return self.nearest_xyz(points[:, 0], points[:, 1], points[:, 2])

    def sphere_clearances(self, centers, radii):
        """Clearance of every robot sphere: nearest surface distance minus its radius.

        :param centers: ``(..., S, 3)`` sphere centres in the world, m (e.g. ``(K, H, S, 3)``)
        :param radii: ``(S,)`` radii, m
        :returns: ``(..., S)``, negative when a sphere penetrates a primitive
        """
        return self.nearest_xyz(centers[..., 0], centers[..., 1], centers[..., 2]) - radii

    def clearance(self, centers, radii):
        """Smallest clearance over the robot's spheres and the world's primitives.

        :param centers: ``(K, H, S, 3)`` sphere centres in the world, m
        :param radii: ``(S,)`` radii, m
        :returns: ``(K, H)``; ``+inf`` in a world without primitives
        """
        return self.sphere_clearances(centers, radii).amin(-1)
