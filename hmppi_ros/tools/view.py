"""``hmppi view``: a live 3-D view of the stack in the browser (viser), or of an MCAP recording.

The page (``http://127.0.0.1:8080``, ``--port``) shows the robot drawn from
``robot_description`` with its meshes, the goal frame (a gizmo: drag it, then *Send goal*), the
planner's ``optimal_trajectory`` as the hand's path, ``rollouts`` coloured by cost (green cheap,
red dear), the base trail (mobile) and a short hand trail, push arrows (``hmppi_sim/pushes``)
while a push acts, the F/T reading (``ft_sensor``) as an arrow at the hand, and the world's
obstacles and table (``--world FILE``, DESIGN §7's world files, or a task file's ``table``).
The panel has the status line of ``hmppi status``, a goal setter, a push button (it runs
``hmppi push``, so the sim's ``push.*`` parameters and ``~/push`` service are used exactly as from
the shell) and layer switches.

Why viser: it serves a three.js scene from Python with URDF meshes (yourdfpy/trimesh), ships its
built client in the wheel (no network, no Node.js) and sends only changed scene properties over
one websocket; see docs/view.md for the comparison and measurements.

Cheap by construction: the view never spins an executor on the 1 kHz ``joint_states``. Its
subscriptions are best-effort, depth 1 (DDS keeps only the newest sample in the reader) and the
render loop *takes* the newest sample of each topic ``--rate`` times a second (30 by default),
so Python touches 30 joint states a second, not 1000. Only what changed since the last tick is
sent to the browser: the arm's actuated joint frames (one rotation each, all computed in one
numpy pass), the base pose, the planner's lines when a new plan moved them, the trails at
10 Hz. The planner's ``Path`` and ``MarkerArray`` are taken serialised and their points read
from the bytes (rclpy would build one Python object per nested message: most of the view's
CPU before).

``--replay FILE.mcap`` plays a recording of ``hmppi record`` through the same scene, in real time
(``--speed``), looping; the recording's ``robot_description`` draws the robot.
"""

import argparse
from bisect import bisect_right
import contextlib
from dataclasses import dataclass, field
import io
import math
import os
import signal
from pathlib import Path
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import yaml

from . import common

DEFAULT_PORT = 8080
DEFAULT_RATE_HZ = 30.0
TRAIL_POINTS = 3000
TRAIL_STEP_M = 0.005
HAND_TRAIL_S = 5.0
COUNTER_PERIOD_S = 0.2
FT_ARROW_M_PER_N = 0.01
CAMERA_POSITION = (1.25, -1.0, 0.85)
CAMERA_LOOK_AT = (0.3, 0.0, 0.35)
DEFAULT_GOAL = (0.5, 0.2, 0.4)
DEFAULT_PUSH_N = (0.0, 40.0, 0.0)
DEFAULT_PUSH_S = 0.2

# Topics the view reads (relative names: a namespaced stack works with ROS_NAMESPACE-free
# remapping the same way as the nodes).
TOPICS = {
    'description': ('robot_description', 'std_msgs/msg/String'),
    'joint_states': ('joint_states', 'sensor_msgs/msg/JointState'),
    'odom': ('odom', 'nav_msgs/msg/Odometry'),
    'ee_pose': ('ee_pose', 'geometry_msgs/msg/PoseStamped'),
    'path': ('hmppi_planner/optimal_trajectory', 'nav_msgs/msg/Path'),
    'rollouts': ('hmppi_planner/rollouts', 'visualization_msgs/msg/MarkerArray'),
    'pushes': ('hmppi_sim/pushes', 'visualization_msgs/msg/MarkerArray'),
    'ft': ('ft_sensor', 'geometry_msgs/msg/WrenchStamped'),
    'goal': ('goal_pose', 'geometry_msgs/msg/PoseStamped'),
}
DIAGNOSTICS = ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')
# Taken serialised and read with struct/numpy (cdr_path_positions, cdr_marker_lines): the
# planner's big messages.
RAW_KEYS = ('path', 'rollouts')
# Lines are resent only when a point moved more than this, m (a still plan sends nothing).
LINE_TOL_M = 5e-4
# The trails are redrawn at most this often, s (the hand trail ages every tick).
TRAIL_PERIOD_S = 0.1


# --------------------------------------------------------------------------------------------
# Pure helpers (numpy only; tested without ROS or a browser).

def polyline_segments(points):
    """Turn a polyline into viser line segments.

    :param points: ``(P, 3)``
    :returns: ``(P - 1, 2, 3)`` (``(0, 2, 3)`` for fewer than two points)
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if p.shape[0] < 2:
        return np.zeros((0, 2, 3))
    return np.stack([p[:-1], p[1:]], axis=1)


def strips_segments(points, rgb):
    """Turn ``n`` polylines with one colour each into segments and per-vertex colours.

    :param points: ``(n, P, 3)``
    :param rgb: ``(n, 3)`` in [0, 1]
    :returns: ``(segments (n*(P-1), 2, 3), colors (n*(P-1), 2, 3) uint8)``
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 3 or pts.shape[0] == 0 or pts.shape[1] < 2:
        return np.zeros((0, 2, 3)), np.zeros((0, 2, 3), dtype=np.uint8)
    n, p = pts.shape[:2]
    seg = np.stack([pts[:, :-1], pts[:, 1:]], axis=2).reshape(-1, 2, 3)
    col = np.repeat((np.clip(np.asarray(rgb, float), 0, 1) * 255).astype(np.uint8), p - 1,
                    axis=0)
    return seg, np.repeat(col[:, None, :], 2, axis=1)


def quat_xyzw_to_wxyz(q):
    """Reorder a ROS quaternion (x, y, z, w) for viser (w, x, y, z)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([w, x, y, z])


def quat_rotate(q_xyzw, v):
    """Rotate ``v`` by the unit quaternion ``q`` (x, y, z, w).

    :param q_xyzw: ``(4,)``
    :param v: ``(3,)``
    """
    x, y, z, w = (float(c) for c in q_xyzw)
    u = np.array([x, y, z])
    v = np.asarray(v, dtype=float)
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def axis_angle_matrix(axis, angle):
    """Rotation matrix of ``angle`` rad about the unit ``axis`` (Rodrigues).

    :param axis: ``(3,)``
    :param angle: rad
    """
    a = np.asarray(axis, dtype=float)
    n = np.linalg.norm(a)
    if n < 1e-12:
        return np.eye(3)
    x, y, z = a / n
    c, s = math.cos(angle), math.sin(angle)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def matrix_to_wxyz(r):
    """Quaternion (w, x, y, z) of a rotation matrix (Shepperd's method).

    :param r: ``(3, 3)``
    """
    m = np.asarray(r, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax([m[0, 0], m[1, 1], m[2, 2]]))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 1e-12))
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0.0 else -q


def set_wxyz(handle, wxyz):
    """Set a viser scene node's orientation, already known to have changed.

    viser's ``wxyz`` setter casts the value and compares it with ``np.allclose`` (about 100 us
    a call here); the robot's joints are compared once for all in :meth:`RobotModel.update`, so
    this queues viser's own orientation message directly (18 us). Objects without viser 1.1's
    internals (other viser versions, test doubles) get the public setter.

    :param handle: scene node handle
    :param wxyz: unit quaternion (w, x, y, z), a list of floats
    """
    impl = getattr(handle, '_impl', None)
    message = getattr(sys.modules.get('viser._messages'), 'SetOrientationMessage', None)
    queue = getattr(getattr(impl, 'api', None), '_queue_scene_message', None)
    if message is None or queue is None or getattr(impl, 'wxyz', None) is None or \
            getattr(impl, 'removed', True):   # a removed node: viser's setter says so
        handle.wxyz = wxyz
        return
    impl.wxyz[:] = wxyz
    queue(message(impl.name, tuple(wxyz)))


def world_shapes(data):
    """Read the obstacles of a world file (DESIGN §7) or the table of a task file.

    :param data: parsed YAML: ``{obstacles: [...]}`` or a task list with ``table`` entries
    :returns: list of ``{'name', 'type': 'box'|'sphere', 'position', 'size'|'radius', 'yaw',
        'contact'}``
    :raises ValueError: on an entry without a usable type, position or size
    """
    shapes = []
    if isinstance(data, dict):
        items = data.get('obstacles') or []
    elif isinstance(data, list):
        items = []
        for task in data:
            table = (task or {}).get('table') if isinstance(task, dict) else None
            if table:
                h = float(table.get('height', 0.0))
                x, y = (float(v) for v in table['position'][:2])
                sx, sy = (float(v) for v in table['size'][:2])
                items.append({'name': f'{task.get("name", "task")}_table', 'type': 'box',
                              'position': [x, y, h / 2.0], 'size': [sx, sy, max(h, 1e-3)],
                              'contact': 'allowed'})
    else:
        items = []
    for i, ob in enumerate(items):
        kind = str(ob.get('type', '')).lower()
        name = str(ob.get('name', f'obstacle_{i}'))
        pos = [float(v) for v in ob.get('position', [])]
        if len(pos) != 3:
            raise ValueError(f'world entry {name}: position needs 3 values')
        shape = {'name': name, 'type': kind, 'position': pos, 'yaw': float(ob.get('yaw', 0.0)),
                 'contact': str(ob.get('contact', 'collision'))}
        if kind == 'box':
            size = [float(v) for v in ob.get('size', [])]
            if len(size) != 3 or min(size) <= 0.0:
                raise ValueError(f'world entry {name}: box size needs 3 positive values')
            shape['size'] = size
        elif kind == 'sphere':
            r = float(ob.get('radius', 0.0))
            if r <= 0.0:
                raise ValueError(f'world entry {name}: sphere radius must be positive')
            shape['radius'] = r
        else:
            raise ValueError(f'world entry {name}: type must be box or sphere, got {kind!r}')
        shapes.append(shape)
    return shapes


class Trail:
    """A bounded polyline that grows when the point moved more than ``step`` metres.

    :param capacity: most points kept (oldest dropped)
    :param step: minimum spacing, m
    :param max_age: drop points older than this many seconds (None: keep)
    """

    def __init__(self, capacity=TRAIL_POINTS, step=TRAIL_STEP_M, max_age=None):
        self.capacity, self.step, self.max_age = int(capacity), float(step), max_age
        self.points = []
        self.times = []
        self.changed = False

    def add(self, p, t):
        """Offer a new point at time ``t``; return True when the trail changed.

        :param p: ``(3,)``
        :param t: s
        """
        p = np.asarray(p, dtype=float)
        if not np.all(np.isfinite(p)):
            return False
        if self.points and np.linalg.norm(p - self.points[-1]) < self.step:
            changed = False
        else:
            self.points.append(p)
            self.times.append(float(t))
            changed = True
        while len(self.points) > self.capacity or (
                self.max_age is not None and self.times and t - self.times[0] > self.max_age):
            self.points.pop(0)
            self.times.pop(0)
            changed = True
        self.changed |= changed
        return changed

    def clear(self):
        """Forget every point (a clock jump back, a new replay loop)."""
        self.points, self.times = [], []
        self.changed = True

    def array(self):
        """Return the points, ``(P, 3)``."""
        return np.asarray(self.points, dtype=float).reshape(-1, 3)


# Serialised ROS 2 messages read with struct/numpy. The planner's Path and MarkerArray arrive 10
# times a second with hundreds of nested messages each, and rclpy builds one Python object per
# nested message (3-8 ms for 32 rollouts of 20 points here, 2-7 ms more to read their points);
# the bytes read in 0.2 ms. Plain CDR, little endian (ROS 2's encapsulation 0x0001):
# primitives aligned to their size counted from the end of the 4-byte header, a string is its
# uint32 length (NUL included) and bytes, a sequence its uint32 count and elements.
_U32 = struct.Struct('<I')
_MARKER_KIND = struct.Struct('<iii')   # id, type, action
_RGB = struct.Struct('<3f')
_XYZ = struct.Struct('<3d')
_LINE_STRIP, _ADD = 4, 0               # visualization_msgs/Marker.LINE_STRIP, .ADD


def _cdr_start(buf):
    if len(buf) < 4 or buf[0] != 0 or buf[1] != 1:
        raise ValueError('not a CDR little-endian message')
    return 4


def _cdr_count(buf, o):
    """Read a uint32 (aligned to 4) at ``o``; return ``(value, offset after it)``."""
    o += -o & 3
    return _U32.unpack_from(buf, o)[0], o + 4


def _cdr_string(buf, o):
    """Skip a string (or a byte sequence) at ``o``; return the offset after it."""
    n, o = _cdr_count(buf, o)
    return o + n


def _cdr_header(buf, o):
    """Skip a ``std_msgs/Header`` (stamp, frame_id) at ``o``."""
    o += -o & 3
    return _cdr_string(buf, o + 8)


def _cdr_end(buf, o):
    if not 0 <= len(buf) - o < 4:
        raise ValueError(f'CDR: read {o} of {len(buf)} bytes')


def cdr_path_positions(buf):
    """The ``(N, 3)`` positions of a serialised ``nav_msgs/Path`` (as ``viz.path_positions``).

    :param buf: ``bytes`` of the message
    :raises ValueError: when the bytes are not such a message
    :raises struct.error: when they end early
    """
    o = _cdr_header(buf, _cdr_start(buf))
    n, o = _cdr_count(buf, o)
    out = np.empty((n, 3))
    for i in range(n):
        o = _cdr_header(buf, o)
        o += (4 - o) & 7
        out[i] = _XYZ.unpack_from(buf, o)
        o += 56                         # position, orientation
    _cdr_end(buf, o)
    return out


def cdr_marker_lines(buf):
    """Read the LINE_STRIPs of a serialised ``MarkerArray`` (as ``viz.marker_lines``).

    :param buf: ``bytes`` of the message
    :returns: ``(points (n, P, 3), rgb (n, 3))`` of the strips with the most common length
    :raises ValueError: when the bytes are not such a message
    :raises struct.error: when they end early
    """
    count, o = _cdr_count(buf, _cdr_start(buf))
    strips = []
    for _ in range(count):
        o = _cdr_header(buf, o)
        o = _cdr_string(buf, o)         # ns
        o += -o & 3
        _, kind, action = _MARKER_KIND.unpack_from(buf, o)
        o += 12
        o += ((4 - o) & 7) + 80         # pose (7 doubles), scale (3)
        rgb = _RGB.unpack_from(buf, o)
        o += 16 + 8 + 1                 # color (4 floats), lifetime, frame_locked
        n, o = _cdr_count(buf, o)       # points
        pts = None
        if n:
            o += (4 - o) & 7
            pts = np.frombuffer(buf, '<f8', 3 * n, o)
            o += 24 * n
        n, o = _cdr_count(buf, o)       # colors
        o += 16 * n
        o = _cdr_string(buf, o)         # texture_resource
        o = _cdr_header(buf, o)         # texture: header, format, data
        o = _cdr_string(buf, o)
        o = _cdr_string(buf, o)
        n, o = _cdr_count(buf, o)       # uv_coordinates
        o += 8 * n
        for _ in range(4):              # text, mesh_resource, mesh_file (filename, data)
            o = _cdr_string(buf, o)
        o += 1                          # mesh_use_embedded_materials
        if kind == _LINE_STRIP and action == _ADD and pts is not None and pts.size >= 6:
            strips.append((pts.reshape(-1, 3), rgb))
    _cdr_end(buf, o)
    if not strips:
        return np.zeros((0, 2, 3)), np.zeros((0, 3))
    lengths = [p.shape[0] for p, _ in strips]
    n = max(set(lengths), key=lengths.count)
    strips = [s for s in strips if s[0].shape[0] == n]
    return (np.stack([p for p, _ in strips]).astype(float),
            np.array([c for _, c in strips], dtype=float))


@dataclass
class Snapshot:
    """What changed since the last tick: newest message per key, merged diagnostics."""

    messages: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    time: float = None
    note: str = ''


# --------------------------------------------------------------------------------------------
# The robot model: meshes from yourdfpy, our own FK per actuated joint.

def mesh_path(fname):
    """Resolve a URDF mesh reference (``file://``, ``package://``, absolute) to a path.

    :param fname: the ``filename`` attribute (yourdfpy's handler keyword)
    """
    if fname.startswith('file://'):
        return fname[len('file://'):]
    if fname.startswith('package://'):
        rest = fname[len('package://'):]
        pkg, _, sub = rest.partition('/')
        try:
            from ament_index_python.packages import get_package_share_directory
            return os.path.join(get_package_share_directory(pkg), sub)
        except Exception:  # noqa: BLE001 - unknown package: let the loader report the file
            return rest
    return fname


def mesh_color(mesh, default=(190, 190, 196), brightest=215):
    """Return one RGB colour for a trimesh: its material's or face colour, never pure white.

    White links on the page's white background would vanish, so every channel is scaled
    down to at most ``brightest``.

    :param mesh: ``trimesh.Trimesh``
    :param default: colour when the mesh has none
    :param brightest: largest channel value
    """
    rgb = None
    visual = getattr(mesh, 'visual', None)
    material = getattr(visual, 'material', None)
    if material is not None:
        main = getattr(material, 'main_color', None)
        if main is not None:
            rgb = np.asarray(main[:3], dtype=float)
    elif getattr(visual, 'kind', None) in ('face', 'vertex'):
        colors = visual.face_colors if visual.kind == 'face' else visual.vertex_colors
        if len(colors):
            rgb = np.asarray(colors, dtype=float)[:, :3].mean(axis=0)
    if rgb is None or not np.all(np.isfinite(rgb)):
        rgb = np.asarray(default, dtype=float)
    top = rgb.max()
    if top > brightest:
        rgb = rgb * (brightest / top)
    return tuple(int(round(v)) for v in np.clip(rgb, 0, 255))


class RobotModel:
    """A URDF drawn in a viser scene: one frame per joint, nested as the kinematic tree.

    Fixed joints are placed once; each tick :meth:`update` sets one rotation (or translation)
    per actuated joint, so an arm costs seven small messages per update.

    :param scene: ``server.scene``
    :param urdf_text: URDF XML (``robot_description``)
    :param root: scene node of the robot root (its pose is the base pose)
    :param collision: draw collision meshes (coarse, fast in software WebGL) instead of visual
    """

    def __init__(self, scene, urdf_text, root='/robot', collision=False):
        import yourdfpy
        self.scene = scene
        self.root = root
        urdf = yourdfpy.URDF.load(
            io.StringIO(urdf_text), build_scene_graph=not collision, load_meshes=not collision,
            build_collision_scene_graph=collision, load_collision_meshes=collision,
            filename_handler=mesh_path)
        self.urdf = urdf
        graph = urdf.collision_scene if collision else urdf.scene
        self.base_link = urdf.base_link
        self.root_frame = scene.add_frame(root, show_axes=False)
        self.paths = {self.base_link: root}
        self.joints = {}  # actuated joint name -> (frame handle, type, origin (4, 4), axis)
        pending = list(urdf.robot.joints)
        # Parents before children, whatever the file's order.
        while pending:
            progressed = False
            for j in list(pending):
                if j.parent not in self.paths:
                    continue
                path = f'{self.paths[j.parent]}/{j.child}'
                self.paths[j.child] = path
                origin = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=float)
                handle = scene.add_frame(path, show_axes=False, position=origin[:3, 3],
                                         wxyz=matrix_to_wxyz(origin[:3, :3]))
                if j.type in ('revolute', 'continuous', 'prismatic') and j.mimic is None:
                    axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), float)
                    self.joints[j.name] = (handle, j.type, origin, axis)
                pending.remove(j)
                progressed = True
            if not progressed:
                raise ValueError('robot_description: joints do not form a tree from '
                                 f'{self.base_link}')
        self.meshes = []
        if graph is not None:
            for node_name, mesh in graph.geometry.items():
                link = self._link_of(graph, node_name)
                if link is None:
                    continue
                t = urdf.get_transform(node_name, link, collision_geometry=collision)
                m = mesh.copy()
                m.apply_transform(t)
                name = f'{self.paths[link]}/geom_{len(self.meshes)}'
                # One flat colour per mesh part: small messages, and the Panda's textured
                # OBJ materials (no image) would otherwise not show.
                self.meshes.append(scene.add_mesh_simple(name, m.vertices, m.faces,
                                                         color=mesh_color(m)))

    def _link_of(self, graph, node):
        parents = graph.graph.transforms.parents
        while node in parents:
            node = parents[node]
            if node in self.paths:
                return node
        return node if node in self.paths else None

    @property
    def joint_names(self):
        """Actuated joints the model moves."""
        return list(self.joints)

    def _arrays(self):
        """Per-joint constants of the one-pass FK, built on first use."""
        joints = list(self.joints.values())
        self._handles = [j[0] for j in joints]
        self._prismatic = np.array([j[1] == 'prismatic' for j in joints])
        axes = np.array([j[3] for j in joints], dtype=float).reshape(-1, 3)
        norm = np.linalg.norm(axes, axis=1, keepdims=True)
        self._axes = np.where(norm > 1e-12, axes / np.maximum(norm, 1e-12), 0.0)
        self._origin_q = np.array([matrix_to_wxyz(j[2][:3, :3]) for j in joints]).reshape(-1, 4)
        self._origin_t = np.array([j[2][:3, 3] for j in joints]).reshape(-1, 3)
        self._origin_r = np.array([j[2][:3, :3] for j in joints]).reshape(-1, 3, 3)
        self._last_q = np.full(len(joints), np.inf)
        self._index = {}

    def _columns(self, names):
        """Map a joint state's names to (its columns, our joints), cached per name list."""
        key = tuple(names)
        got = self._index.get(key)
        if got is None:
            order = {n: i for i, n in enumerate(self.joints)}
            pairs = [(c, order[n]) for c, n in enumerate(key) if n in order]
            got = (np.array([c for c, _ in pairs], dtype=int),
                   np.array([j for _, j in pairs], dtype=int))
            self._index[key] = got
        return got

    def update(self, names, positions, tol=1e-4):
        """Move the joints named in a joint state (others keep their pose).

        One numpy pass computes every moved joint's local rotation (the origin's quaternion
        times the axis-angle one) or translation; only joints that moved more than ``tol``
        since the last update are sent.

        :param names: joint names
        :param positions: their positions, rad (m for prismatic)
        :param tol: skip joints that moved less than this since the last update
        :returns: number of frames updated
        """
        if not hasattr(self, '_index'):
            self._arrays()
        cols, idx = self._columns(names)
        if not idx.size:
            return 0
        q = np.asarray(positions, dtype=float)[cols]
        moved = np.isfinite(q) & ~(np.abs(self._last_q[idx] - q) < tol)
        if not moved.any():
            return 0
        idx, q = idx[moved], q[moved]
        self._last_q[idx] = q
        # Revolute: origin (w, v) times (cos(q/2), sin(q/2) axis), Hamilton product.
        half = 0.5 * q
        bw, bv = np.cos(half), np.sin(half)[:, None] * self._axes[idx]
        aw, av = self._origin_q[idx, 0], self._origin_q[idx, 1:]
        wxyz = np.empty((idx.size, 4))
        wxyz[:, 0] = aw * bw - np.einsum('ij,ij->i', av, bv)
        wxyz[:, 1:] = aw[:, None] * bv + bw[:, None] * av + np.cross(av, bv)
        wxyz *= np.where(wxyz[:, :1] < 0.0, -1.0, 1.0)
        prismatic = self._prismatic[idx]
        if prismatic.any():
            shift = np.einsum('ijk,ik->ij', self._origin_r[idx], self._axes[idx] * q[:, None])
            pos = self._origin_t[idx] + shift
        for k, j in enumerate(idx.tolist()):
            if prismatic[k]:
                self._handles[j].position = pos[k]
            else:
                set_wxyz(self._handles[j], wxyz[k].tolist())
        return int(idx.size)

    def set_base(self, position, quat_xyzw):
        """Place the robot root (odom's base_link pose on the mobile base).

        :param position: ``(3,)``
        :param quat_xyzw: ``(4,)``
        """
        self.root_frame.position = np.asarray(position, dtype=float)
        self.root_frame.wxyz = quat_xyzw_to_wxyz(quat_xyzw)

    def remove(self):
        """Remove the robot from the scene."""
        self.root_frame.remove()


# --------------------------------------------------------------------------------------------
# The scene and the panel.

class SceneView:
    """The viser server, the scene objects and the panel; :meth:`apply` draws a snapshot.

    :param host: bind address
    :param port: port (viser tries the next ones when it is taken)
    :param actions: object with ``send_goal(position, quat_xyzw)`` and
        ``push(force, duration)`` (live), or None (replay: no buttons)
    :param shapes: world obstacles (:func:`world_shapes`)
    :param collision_meshes: draw collision meshes
    """

    def __init__(self, host='127.0.0.1', port=DEFAULT_PORT, actions=None, shapes=(),
                 collision_meshes=False, title='hmppi view'):
        import viser
        import yourdfpy  # noqa: F401 - the URDF loader's imports (trimesh) before serving
        self.viser = viser
        with contextlib.redirect_stdout(io.StringIO()):   # viser's banner; we print the URL
            self.server = viser.ViserServer(host=host, port=port, label=title, verbose=False)
        # No share button, and no share request served: a share URL tunnels the page through
        # viser's public relay, and nothing here may reach the network.
        self.server.request_share_url = lambda *args, **kwargs: None
        self.server.gui.configure_theme(control_width='medium', show_logo=False,
                                        show_share_button=False)
        sc = self.server.scene
        sc.set_up_direction('+z')
        self.server.initial_camera.position = CAMERA_POSITION
        self.server.initial_camera.look_at = CAMERA_LOOK_AT
        sc.add_grid('/grid', width=4.0, height=4.0, cell_size=0.1, section_size=1.0,
                    plane='xy', position=(0.0, 0.0, 0.0))
        self.actions = actions
        self.collision_meshes = collision_meshes
        self.robot = None
        self.description = None
        self.ee_link = None
        self.frames = 0
        self.t_start = time.monotonic()
        self.goal = sc.add_frame('/goal', axes_length=0.12, axes_radius=0.006,
                                 position=DEFAULT_GOAL, wxyz=(0.0, 1.0, 0.0, 0.0))
        self.path = sc.add_line_segments('/plan/optimal', np.zeros((1, 2, 3)), (20, 90, 255),
                                         thickness=0.006, visible=False)
        self.rollouts = sc.add_line_segments('/plan/rollouts', np.zeros((1, 2, 3)),
                                             (0, 200, 0), thickness=0.0025, visible=False)
        self.base_trail = Trail()
        self.hand_trail = Trail(step=0.002, max_age=HAND_TRAIL_S)
        self.base_line = sc.add_line_segments('/trails/base', np.zeros((1, 2, 3)),
                                              (140, 60, 200), thickness=0.008, visible=False)
        self.hand_line = sc.add_line_segments('/trails/hand', np.zeros((1, 2, 3)),
                                              (240, 170, 0), thickness=0.003, visible=False)
        self.push_arrows = None
        self.ft_arrow = None
        self.cdr_failed = set()
        self.ee_pose = None
        self.last_time = None
        for s in shapes:
            self._add_shape(s)
        self._build_panel()

    # ---------------------------------------------------------------------------- panel

    def _build_panel(self):
        gui = self.server.gui
        self.md_status = gui.add_markdown('**status:** waiting for `/diagnostics`')
        self.md_rate = gui.add_markdown('scene updates: -')
        self.layers = {}
        with gui.add_folder('Layers'):
            for key, label in (('robot', 'robot'), ('plan', 'plan and rollouts'),
                               ('trails', 'trails'), ('forces', 'pushes and F/T')):
                box = gui.add_checkbox(label, True)
                box.on_update(lambda _e, k=key: self._layer(k))
                self.layers[key] = box
        if self.actions is None:
            return
        with gui.add_folder('Goal'):
            self.in_goal = gui.add_vector3('position (m)', DEFAULT_GOAL, step=0.01)
            self.in_rpy = gui.add_vector3('rpy (rad)', (math.pi, 0.0, 0.0), step=0.05)
            send = gui.add_button('Send goal')
            send.on_click(lambda _e: self._send_goal())
        self.gizmo = self.server.scene.add_transform_controls(
            '/goal_gizmo', scale=0.18, position=DEFAULT_GOAL, disable_rotations=True)
        self.gizmo.on_update(lambda _e: self._gizmo_moved())
        with gui.add_folder('Push the hand'):
            self.in_force = gui.add_vector3('force (N, world)', DEFAULT_PUSH_N, step=5.0)
            self.in_duration = gui.add_number('duration (s)', DEFAULT_PUSH_S, min=0.01,
                                              max=5.0, step=0.05)
            push = gui.add_button('Push')
            push.on_click(lambda _e: self._push())
        self.md_action = gui.add_markdown('')

    def _layer(self, key):
        on = bool(self.layers[key].value)
        if key == 'robot' and self.robot is not None:
            self.robot.root_frame.visible = on
        elif key == 'plan':
            self.path.visible = on and self.path_has_data
            self.rollouts.visible = on and self.rollouts_has_data
        elif key == 'trails':
            self.base_line.visible = on and len(self.base_trail.points) > 1
            self.hand_line.visible = on and len(self.hand_trail.points) > 1
        elif key == 'forces':
            for h in (self.push_arrows, self.ft_arrow):
                if h is not None:
                    h.visible = on

    path_has_data = False
    rollouts_has_data = False

    def _gizmo_moved(self):
        self.in_goal.value = tuple(round(float(v), 3) for v in self.gizmo.position)

    def _send_goal(self):
        pos = [float(v) for v in self.in_goal.value]
        quat = common.rpy_quat([float(v) for v in self.in_rpy.value])
        msg = self.actions.send_goal(pos, quat)
        self.goal.position = pos
        self.goal.wxyz = quat_xyzw_to_wxyz(quat)
        self.md_action.content = msg

    def _push(self):
        force = [float(v) for v in self.in_force.value]
        duration = float(self.in_duration.value)
        self.md_action.content = f'pushing with {force} N for {duration:g} s ...'

        def done(text):
            self.md_action.content = text

        self.actions.push(force, duration, done)

    # ---------------------------------------------------------------------------- scene

    def _add_shape(self, s):
        from ..ros.msgs import yaw_to_quat
        wxyz = quat_xyzw_to_wxyz(yaw_to_quat(s.get('yaw', 0.0)))
        allowed = s.get('contact') == 'allowed'
        color = (150, 110, 70) if allowed else (200, 60, 60)
        name = f'/world/{s["name"]}'
        if s['type'] == 'box':
            self.server.scene.add_box(name, color=color, dimensions=tuple(s['size']),
                                      position=tuple(s['position']), wxyz=tuple(wxyz),
                                      opacity=1.0 if allowed else 0.6)
        else:
            self.server.scene.add_icosphere(name, radius=s['radius'], color=color,
                                            position=tuple(s['position']), opacity=0.6)

    def set_description(self, text):
        """(Re)build the robot from URDF text in the background; the loop keeps drawing.

        Loading the Panda's visual meshes takes seconds; a failure is shown in the panel and
        the view keeps running without the robot.

        :param text: URDF XML
        """
        if text == self.description:
            return
        self.description = text
        if self.robot is not None:
            self.robot.remove()
            self.robot = None

        def load():
            try:
                robot = RobotModel(self.server.scene, text, collision=self.collision_meshes)
            except Exception as exc:  # noqa: BLE001 - a bad URDF must not end the view
                self.robot_error = f'robot_description could not be drawn: {exc}'
                return
            robot.root_frame.visible = bool(self.layers['robot'].value)
            if self.description == text:
                self.robot = robot
            else:
                robot.remove()   # a newer description arrived meanwhile

        threading.Thread(target=load, daemon=True, name='hmppi_view_urdf').start()

    robot_error = ''

    def apply(self, snap):
        """Draw what changed in a :class:`Snapshot`.

        :param snap: the tick's snapshot
        """
        m = snap.messages
        with self.server.atomic():
            if 'description' in m:
                self.set_description(m['description'].data)
            if snap.time is not None and self.last_time is not None and \
                    snap.time < self.last_time - 0.5:
                self.base_trail.clear()   # the clock went back: a reset or a replay loop
                self.hand_trail.clear()
            if snap.time is not None:
                self.last_time = snap.time
            if 'odom' in m and self.robot is not None:
                p = m['odom'].pose.pose
                pos = (p.position.x, p.position.y, p.position.z)
                self.robot.set_base(pos, (p.orientation.x, p.orientation.y, p.orientation.z,
                                          p.orientation.w))
                self.base_trail.add((pos[0], pos[1], 0.005), snap.time or 0.0)
            if 'joint_states' in m and self.robot is not None:
                js = m['joint_states']
                self.robot.update(js.name, js.position)
            if 'ee_pose' in m:
                p = m['ee_pose'].pose
                self.ee_pose = (np.array([p.position.x, p.position.y, p.position.z]),
                                np.array([p.orientation.x, p.orientation.y, p.orientation.z,
                                          p.orientation.w]))
                self.ee_link = m['ee_pose'].header.frame_id
                self.hand_trail.add(self.ee_pose[0], snap.time or 0.0)
            if 'path' in m:
                self._draw_path(m['path'])
            if 'rollouts' in m:
                self._draw_rollouts(m['rollouts'])
            if 'pushes' in m:
                self._draw_pushes(m['pushes'])
            if 'ft' in m:
                self._draw_ft(m['ft'])
            if 'goal' in m:
                p = m['goal'].pose
                self.goal.position = (p.position.x, p.position.y, p.position.z)
                self.goal.wxyz = quat_xyzw_to_wxyz((p.orientation.x, p.orientation.y,
                                                    p.orientation.z, p.orientation.w))
            now = time.monotonic()
            self._draw_trails(now)
            if snap.diagnostics:
                self._draw_status(snap.diagnostics)
            self.frames += 1
            if now - self.counter_shown >= COUNTER_PERIOD_S:
                # The counter is text in the panel: re-rendered by the page at 5 Hz, not 30.
                self.counter_shown = now
                robot = 'robot drawn' if self.robot is not None else \
                    'loading the robot' if self.description else 'waiting for robot_description'
                self.md_rate.content = f'scene updates: {self.frames} · {robot}' + (
                    f' · {snap.note}' if snap.note else '')

    counter_shown = 0.0
    trails_shown = 0.0

    def _read(self, msg, cdr_reader, reader, key):
        """Decode a message the source may give serialised (:data:`RAW_KEYS`)."""
        if not isinstance(msg, (bytes, bytearray, memoryview)):
            return reader(msg)
        try:
            return cdr_reader(msg)
        except (ValueError, struct.error) as exc:   # a layout we do not know: rclpy's way
            if key not in self.cdr_failed:
                self.cdr_failed.add(key)
                print(f'[view] {key}: {exc}; deserialising with rclpy', file=sys.stderr,
                      flush=True)
            from rclpy.serialization import deserialize_message
            return reader(deserialize_message(bytes(msg),
                                              common.message_class(TOPICS[key][1])))

    @staticmethod
    def _same(a, b, tol=LINE_TOL_M):
        return a is not None and a.shape == b.shape and bool(np.all(np.abs(a - b) <= tol))

    def _draw_path(self, msg):
        from ..ros.viz import path_positions
        seg = polyline_segments(self._read(msg, cdr_path_positions, path_positions, 'path'))
        self.path_has_data = seg.shape[0] > 0
        if self.path_has_data and not self._same(self.path_sent, seg):
            self.path.points = seg
            self.path_sent = seg
        self.path.visible = self.path_has_data and bool(self.layers['plan'].value)

    def _draw_rollouts(self, msg):
        from ..ros.viz import marker_lines
        pts, rgb = self._read(msg, cdr_marker_lines, marker_lines, 'rollouts')
        self.rollouts_has_data = pts.shape[0] > 0
        if self.rollouts_has_data and not (self._same(self.rollouts_sent[0], pts)
                                           and self._same(self.rollouts_sent[1], rgb, 1e-3)):
            seg, col = strips_segments(pts, rgb)
            self.rollouts.points = seg
            self.rollouts.colors = col
            self.rollouts_sent = (pts, rgb)
        self.rollouts.visible = self.rollouts_has_data and bool(self.layers['plan'].value)

    path_sent = None
    rollouts_sent = (None, None)

    def _draw_pushes(self, msg):
        from ..ros.viz import marker_arrows
        a, b = marker_arrows(msg)
        if self.push_arrows is not None:
            self.push_arrows.remove()
            self.push_arrows = None
        if a.shape[0]:
            self.push_arrows = self.server.scene.add_arrows(
                '/forces/pushes', np.stack([a, b], axis=1), (255, 130, 0), shaft_radius=0.008,
                head_radius=0.02, head_length=0.05,
                visible=bool(self.layers['forces'].value))

    def _draw_ft(self, msg):
        if self.ee_pose is None:
            return
        f = np.array([msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z])
        if not np.all(np.isfinite(f)):
            return
        # The sensor frame is the hand (DESIGN §7); ee_pose gives its orientation.
        start, quat = self.ee_pose
        fw = quat_rotate(quat, f) if msg.header.frame_id in ('', self.ee_link) else f
        pts = np.stack([start, start + FT_ARROW_M_PER_N * fw])[None]
        if self.ft_arrow is None:
            self.ft_arrow = self.server.scene.add_arrows(
                '/forces/ft', pts, (0, 170, 220), shaft_radius=0.004, head_radius=0.01,
                head_length=0.025, visible=bool(self.layers['forces'].value))
        elif not self._same(self.ft_sent, pts):
            self.ft_arrow.points = pts
        else:
            return
        self.ft_sent = pts
        self.ft_text = f'F/T {np.linalg.norm(f):.1f} N'

    ft_text = ''
    ft_sent = None

    def _draw_trails(self, now):
        if now - self.trails_shown < TRAIL_PERIOD_S:
            return
        self.trails_shown = now
        on = bool(self.layers['trails'].value)
        for trail, line in ((self.base_trail, self.base_line), (self.hand_trail, self.hand_line)):
            if not trail.changed:
                continue
            trail.changed = False
            seg = polyline_segments(trail.array())
            if seg.shape[0]:
                line.points = seg
            line.visible = on and seg.shape[0] > 0

    def _draw_status(self, diag):
        line = common.status_line(diag)
        if self.robot_error:
            line += ' | ' + self.robot_error
        if self.ft_text:
            line += ' | ' + self.ft_text
        self.md_status.content = '**status:** ' + line.replace('|', '·')
        plan = next((v for k, v in diag.items() if k.startswith('hmppi_planner')), {})
        goal = plan.get('goal_position')
        if isinstance(goal, list) and len(goal) == 3:
            self.goal.position = goal
            quat = plan.get('goal_orientation')
            if isinstance(quat, list) and len(quat) == 4:
                self.goal.wxyz = quat_xyzw_to_wxyz(quat)

    def url(self):
        """Return the page's address."""
        host = self.server.get_host()
        host = '127.0.0.1' if host in ('0.0.0.0', '') else host
        return f'http://{host}:{self.server.get_port()}'

    def stop(self):
        """Stop the web server."""
        self.server.stop()


# --------------------------------------------------------------------------------------------
# Sources: the running stack, or a recording.

class LiveSource:
    """One rclpy node that is never spun: the render loop takes the newest samples itself.

    :param domain_id: ROS_DOMAIN_ID (default: the environment's)
    """

    def __init__(self, domain_id=None):
        import rclpy
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from ..ros import base_node as bn
        from ..ros import viz
        self.rclpy = rclpy
        self.context = rclpy.context.Context()
        kw = {} if domain_id is None else {'domain_id': int(domain_id)}
        rclpy.init(context=self.context, **kw)
        self.node = rclpy.create_node(f'hmppi_view_{os.getpid()}', context=self.context,
                                      start_parameter_services=False)
        newest = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                            reliability=ReliabilityPolicy.BEST_EFFORT)
        self.subs = {}
        for key, (topic, type_name) in TOPICS.items():
            if key == 'goal':
                continue  # we publish goals; other senders show through /diagnostics
            qos = viz.QOS_LATCHED if key == 'description' else newest
            self.subs[key] = self.node.create_subscription(
                common.message_class(type_name), topic, lambda _m: None, qos,
                raw=key in RAW_KEYS)
        self.diag_sub = self.node.create_subscription(
            common.message_class(DIAGNOSTICS[1]), DIAGNOSTICS[0], lambda _m: None,
            bn.QOS_RELIABLE)
        self.goal_pub = self.node.create_publisher(common.message_class(TOPICS['goal'][1]),
                                                   TOPICS['goal'][0], bn.QOS_RELIABLE)
        self.diag = {}
        self.lock = threading.Lock()

    @staticmethod
    def _take(sub):
        with sub.handle:
            got = sub.handle.take_message(sub.msg_type, sub.raw)
        return None if got is None else got[0]

    def poll(self):
        """Return a :class:`Snapshot` of what arrived since the last call (newest only)."""
        from ..ros import msgs
        snap = Snapshot()
        for key, sub in self.subs.items():
            msg = last = self._take(sub)
            while last is not None and key == 'description':
                msg, last = last, self._take(sub)
            if msg is not None:
                snap.messages[key] = msg
        fresh = False
        while True:
            d = self._take(self.diag_sub)
            if d is None:
                break
            self.diag.update(msgs.diagnostics_dict(d))
            fresh = True
        if fresh:
            snap.diagnostics = dict(self.diag)
        js = snap.messages.get('joint_states')
        if js is not None:
            snap.time = msgs.to_sec(js.header.stamp)
        return snap

    def send_goal(self, position, quat):
        """Publish a goal on ``goal_pose`` (world frame); return a line for the panel.

        :param position: ``(3,)`` m
        :param quat: ``(4,)`` x y z w
        """
        from ..ros import msgs
        if self.goal_pub.get_subscription_count() == 0:
            return 'no planner listens on goal_pose'
        with self.lock:
            self.goal_pub.publish(msgs.pose_stamped(self.node.get_clock().now().to_msg(),
                                                    position, quat))
        return f'goal sent: {[round(v, 3) for v in position]} m'

    def push(self, force, duration, done):
        """Run ``hmppi push`` in the background (its parameters, then ``~/push``).

        :param force: ``(3,)`` N, world frame
        :param duration: s
        :param done: ``f(text)`` called with the tool's answer
        """
        cmd = [sys.executable, '-m', 'hmppi_ros.tools.cli', 'push', '--force',
               *[repr(float(v)) for v in force], '--duration', repr(float(duration))]

        def run():
            try:
                p = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
                out = (p.stdout + p.stderr).strip().splitlines()
                done(('push: ' if p.returncode == 0 else 'push failed: ')
                     + ' '.join(out[-2:]))
            except (OSError, subprocess.TimeoutExpired) as exc:
                done(f'push failed: {exc}')

        threading.Thread(target=run, daemon=True).start()

    def close(self):
        """Destroy the node and its context."""
        self.node.destroy_node()
        self.context.try_shutdown()


class ReplaySource:
    """Plays an MCAP file of ROS 2 messages through the scene, in real time, looping.

    Messages stay serialised in memory (one list per topic) and only the newest one at the
    replay time is deserialised each tick.

    :param path: the ``.mcap`` file
    :param speed: replay speed (1 = real time)
    :param loop: start again at the end
    """

    def __init__(self, path, speed=1.0, loop=True):
        from mcap.reader import make_reader
        from rclpy.serialization import deserialize_message
        self.deserialize = deserialize_message
        self.speed = float(speed)
        self.loop = bool(loop)
        by_topic = {topic: key for key, (topic, _) in TOPICS.items()}
        by_topic.update({'/' + t: k for t, k in list(by_topic.items())})
        self.keys = {}
        self.streams = {}   # key -> (times ns list, data list, class)
        diag = ([], [], None)
        with open(path, 'rb') as f:
            reader = make_reader(f)
            for schema, channel, message in reader.iter_messages():
                topic = channel.topic
                key = 'diagnostics' if topic == DIAGNOSTICS[0] else by_topic.get(topic)
                if key is None or schema is None:
                    continue
                if key == 'diagnostics':
                    if diag[2] is None:
                        diag = (diag[0], diag[1], common.message_class(schema.name))
                    diag[0].append(message.log_time)
                    diag[1].append(message.data)
                    continue
                if key not in self.streams:
                    self.streams[key] = ([], [], common.message_class(schema.name))
                s = self.streams[key]
                s[0].append(message.log_time)
                s[1].append(message.data)
        if not self.streams:
            raise ValueError(f'{path}: no topics the view can draw '
                             f'({", ".join(t for t, _ in TOPICS.values())})')
        self.diag_stream = diag
        starts = [s[0][0] for s in self.streams.values()]
        ends = [s[0][-1] for s in self.streams.values()]
        self.t0, self.t1 = min(starts), max(ends)
        self.duration = (self.t1 - self.t0) * 1e-9
        self.wall0 = time.monotonic()
        self.last_index = {}
        self.diag_index = 0
        self.diag = {}
        self.desc_sent = False
        self.paused_at = None

    def now_ns(self):
        """Replay time, ns in the file's clock."""
        el = (time.monotonic() - self.wall0) * self.speed
        if self.loop and self.duration > 0:
            el = el % (self.duration + 1.0)
        return self.t0 + int(el * 1e9)

    def poll(self):
        """Return a :class:`Snapshot` of the newest messages at the replay time."""
        from ..ros import msgs
        snap = Snapshot()
        t = self.now_ns()
        for key, (times, data, cls) in self.streams.items():
            i = bisect_right(times, t) - 1
            if key == 'description':
                i = max(i, 0)   # the robot is drawn from the start
            if i < 0:
                continue
            if self.last_index.get(key) == i:
                continue
            if self.last_index.get(key, -1) > i:   # looped
                self.diag_index = 0
                self.diag = {}
            self.last_index[key] = i
            if key == 'description' and self.desc_sent:
                continue
            snap.messages[key] = self.deserialize(data[i], cls)
            if key == 'description':
                self.desc_sent = True
        times, data, cls = self.diag_stream
        j = bisect_right(times, t)
        if j < self.diag_index:
            self.diag_index, self.diag = 0, {}
        if j > self.diag_index:
            for k in range(max(self.diag_index, j - 6), j):
                self.diag.update(msgs.diagnostics_dict(self.deserialize(data[k], cls)))
            self.diag_index = j
            snap.diagnostics = dict(self.diag)
        snap.note = f'replay {(t - self.t0) * 1e-9:.1f} / {self.duration:.1f} s'
        js = snap.messages.get('joint_states')
        snap.time = msgs.to_sec(js.header.stamp) if js is not None else None
        return snap

    def close(self):
        """Nothing to release (the file is read at start)."""


# --------------------------------------------------------------------------------------------
# The loop and the command line.

def run_loop(source, view, rate, stop, duration=None, on_tick=None):
    """Poll the source and draw at ``rate`` Hz until ``stop()`` or ``duration`` s.

    :param source: :class:`LiveSource` or :class:`ReplaySource`
    :param view: :class:`SceneView`
    :param rate: ticks per second
    :param stop: callable, True to end
    :param duration: optional wall seconds
    :param on_tick: optional ``f(tick index)``
    """
    period = 1.0 / float(rate)
    start = next_t = time.monotonic()
    i = 0
    while not stop():
        view.apply(source.poll())
        if on_tick is not None:
            on_tick(i)
        i += 1
        now = time.monotonic()
        if duration is not None and now - start >= duration:
            break
        next_t += period
        if next_t < now:   # late (a slow tick): do not burst to catch up
            next_t = now
        time.sleep(max(0.0, next_t - now))
    return i


def build_parser():
    """Return the parser of ``hmppi view``."""
    p = argparse.ArgumentParser(
        prog='hmppi view',
        description='Live 3-D view of the running stack in the browser (or of an MCAP file).')
    p.add_argument('--replay', metavar='FILE.mcap', help='play a recording instead')
    p.add_argument('--view-port', '--port', dest='port', type=int, default=DEFAULT_PORT,
                   help=f'web server port (default {DEFAULT_PORT}; the next free one if taken)')
    p.add_argument('--host', default='127.0.0.1', help='bind address (default 127.0.0.1)')
    p.add_argument('--rate', type=float, default=DEFAULT_RATE_HZ,
                   help=f'scene updates per second (default {DEFAULT_RATE_HZ:g})')
    p.add_argument('--world', metavar='FILE',
                   help='world file (obstacles) or task file (table) to draw')
    p.add_argument('--collision-meshes', action='store_true',
                   help='draw the coarse collision meshes (faster without a GPU)')
    p.add_argument('--speed', type=float, default=1.0, help='replay speed (default 1)')
    p.add_argument('--no-loop', action='store_true', help='replay once, then hold the end')
    p.add_argument('--duration', type=float, help='exit after S seconds (tests)')
    return p


def main(argv=None):
    """Entry point of ``hmppi view``."""
    args = build_parser().parse_args(argv)
    if args.rate <= 0.0 or not math.isfinite(args.rate):
        print('hmppi view: --rate must be positive', file=sys.stderr)
        return common.EXIT_FAIL
    shapes = []
    if args.world:
        try:
            shapes = world_shapes(yaml.safe_load(Path(args.world).read_text()))
        except (OSError, ValueError, KeyError, TypeError, yaml.YAMLError) as exc:
            print(f'hmppi view: --world {args.world}: {exc}', file=sys.stderr)
            return common.EXIT_FAIL
    try:
        source = ReplaySource(args.replay, args.speed, not args.no_loop) if args.replay \
            else LiveSource()
    except (OSError, ValueError) as exc:
        print(f'hmppi view: {exc}', file=sys.stderr)
        return common.EXIT_FAIL
    stopping = threading.Event()
    old = {sig: signal.signal(sig, lambda *_: stopping.set())
           for sig in (signal.SIGINT, signal.SIGTERM)}
    stop = stopping.is_set
    view = SceneView(args.host, args.port, actions=None if args.replay else source,
                     shapes=shapes, collision_meshes=args.collision_meshes,
                     title='hmppi view' + (f' - {Path(args.replay).name}' if args.replay
                                           else ''))
    url = view.url()
    what = f'replaying {args.replay} ({source.duration:.1f} s)' if args.replay else \
        f'joining ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}'
    note = '' if view.server.get_port() == args.port else f' (port {args.port} was taken)'
    print(f'[view] {what}: open {url}{note}', flush=True)
    t0 = time.monotonic()
    ticks = 0

    def count(i):
        nonlocal ticks
        ticks = i + 1

    try:
        run_loop(source, view, args.rate, stop, args.duration, on_tick=count)
    except KeyboardInterrupt:
        pass
    finally:
        took = max(time.monotonic() - t0, 1e-9)
        print(f'[view] {ticks} scene updates in {took:.1f} s ({ticks / took:.1f}/s)',
              flush=True)
        view.stop()
        source.close()
        for sig, handler in old.items():
            signal.signal(sig, handler)
    return common.EXIT_OK


if __name__ == '__main__':
    raise SystemExit(main())
