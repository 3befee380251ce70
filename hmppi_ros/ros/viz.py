"""Visualisation topics for RViz, Foxglove and ``hmppi view``: builders and node helpers.

The topics (DESIGN §7) are the ones a full ROS install would display:

- ``robot_description`` (std_msgs/String, transient local): the URDF the simulator loaded, its
  mesh paths as ``file://`` URIs (RViz's resource retriever and ``hmppi view`` read them);
- ``hmppi_planner/optimal_trajectory`` (nav_msgs/Path, world): the hand along the reference;
- ``hmppi_planner/rollouts`` (visualization_msgs/MarkerArray): one LINE_STRIP per sampled hand
  path, coloured by cost (green = cheapest, red = dearest, by rank);
- ``hmppi_controller/desired_state`` (sensor_msgs/JointState): eq. 1's desired ``q``, ``qd``,
  effort = the commanded torque;
- ``hmppi_sim/pushes`` (visualization_msgs/MarkerArray, ours): one ARROW per link while a push
  or a held wrench acts on it, from the link origin along the force, world frame.

Nothing here runs unless someone listens: every helper checks ``get_subscription_count()``
before it builds a message, so a stack nobody watches pays one integer read per cycle. The
pure functions (colours, file URIs, shares) take numpy arrays and import no ROS.
"""

import os
import re

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from . import msgs

WORLD_FRAME = 'world'
ROBOT_DESCRIPTION = 'robot_description'
OPTIMAL_TRAJECTORY = 'hmppi_planner/optimal_trajectory'
ROLLOUTS = 'hmppi_planner/rollouts'
DESIRED_STATE = 'hmppi_controller/desired_state'
PUSHES = 'hmppi_sim/pushes'
# robot_state_publisher's profile: a late subscriber still gets the description.
QOS_LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Visualisation streams: reliable (RViz's default reader), newest only.
QOS_VIZ = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE)
# Cheapest to dearest rollout (by rank).
CHEAP_RGB = np.array([0.10, 0.80, 0.25])
DEAR_RGB = np.array([0.90, 0.15, 0.10])
ROLLOUT_WIDTH_M = 0.002
PUSH_ARROW_M_PER_N = 0.01
_MESH_RE = re.compile(r'(<mesh\b[^>]*\bfilename=")([^"]+)(")')


# --------------------------------------------------------------------------------------------
# Pure functions (numpy only).

def cost_colors(costs):
    """Return one RGB colour per rollout from its cost, by rank (robust to cost outliers).

    :param costs: ``(n,)`` costs
    :returns: ``(n, 3)`` floats in [0, 1]: :data:`CHEAP_RGB` for the cheapest, :data:`DEAR_RGB`
        for the dearest, linear in rank between
    """
    c = np.asarray(costs, dtype=float).reshape(-1)
    n = c.shape[0]
    if n == 0:
        return np.zeros((0, 3))
    rank = np.empty(n)
    # Non-finite costs sort last (dearest).
    rank[np.argsort(np.where(np.isfinite(c), c, np.inf), kind='stable')] = np.arange(n)
    t = (rank / max(n - 1, 1))[:, None]
    return (1.0 - t) * CHEAP_RGB + t * DEAR_RGB


def file_uris(urdf_text):
    """Turn absolute mesh paths of a URDF into ``file://`` URIs (relative ones are kept).

    PyBullet wants plain paths; RViz and yourdfpy resolve ``file://`` (and ``package://``).

    :param urdf_text: URDF XML
    """
    def fix(m):
        name = m.group(2)
        if os.path.isabs(name):
            name = 'file://' + name
        return m.group(1) + name + m.group(3)

    return _MESH_RE.sub(fix, urdf_text)


def cost_share_values(shares):
    """Return ``{'cost_share_<term>': share}`` for the planner's ``/diagnostics``.

    :param shares: ``{term name: share of the total cost}`` (``Plan.info['cost_terms']``)
    """
    return {f'cost_share_{name}': float(v) for name, v in (shares or {}).items()}


def subscribed(pub):
    """Return True when anyone listens to ``pub`` (one integer read)."""
    return pub.get_subscription_count() > 0


# --------------------------------------------------------------------------------------------
# Message builders.

def path_msg(stamp, positions, frame_id=WORLD_FRAME, rotations=None, times=None, msg=None):
    """Fill a ``nav_msgs/Path`` with hand positions (and orientations).

    :param stamp: ``Time`` message
    :param positions: ``(N, 3)`` m
    :param frame_id: frame of the points
    :param rotations: optional ``(N, 3, 3)`` rotation matrices (identity pose orientation
        otherwise)
    :param times: optional ``(N,)`` s, each pose's stamp (the knot times)
    :param msg: message to reuse
    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    msg = msg or Path()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    quats = None
    if rotations is not None:
        from ..core.rotations import matrix_to_quat
        quats = matrix_to_quat(np.asarray(rotations, dtype=float).reshape(-1, 3, 3))
    poses = []
    for i in range(p.shape[0]):
        ps = PoseStamped()
        ps.header.frame_id = frame_id
        ps.header.stamp = stamp if times is None else msgs.to_stamp(float(times[i]))
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (float(v) for v in p[i])
        if quats is not None:
            o = ps.pose.orientation
            o.x, o.y, o.z, o.w = (float(v) for v in quats[i])
        poses.append(ps)
    msg.poses = poses
    return msg


def path_positions(msg):
    """Return the ``(N, 3)`` positions of a ``nav_msgs/Path``."""
    return np.array([[ps.pose.position.x, ps.pose.position.y, ps.pose.position.z]
                     for ps in msg.poses], dtype=float).reshape(-1, 3)


def _point(v):
    p = Point()
    p.x, p.y, p.z = (float(x) for x in v)
    return p


def _color(rgb, alpha=1.0):
    return ColorRGBA(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(alpha))


def _marker(stamp, frame_id, ns, marker_id, action, kind=0):
    """A ``Marker`` with its header, namespace, id, action and type set.

    :param stamp: ``Time`` message
    :param frame_id: frame of the points
    :param ns: marker namespace
    :param marker_id: id within ``ns``
    :param action: ``Marker.ADD`` or ``Marker.DELETEALL``
    :param kind: ``Marker.LINE_STRIP``, ``Marker.ARROW``, ... (0 for DELETEALL)
    """
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.ns = ns
    m.id = marker_id
    m.type = kind
    m.action = action
    return m


def rollout_markers(stamp, positions, costs, frame_id=WORLD_FRAME, ns='rollouts',
                    width=ROLLOUT_WIDTH_M, alpha=0.6):
    """Build a ``MarkerArray``: DELETEALL, then one LINE_STRIP per rollout coloured by cost.

    :param stamp: ``Time`` message
    :param positions: ``(n, P, 3)`` hand positions along each rollout, m
    :param costs: ``(n,)`` rollout costs (colours by rank, :func:`cost_colors`)
    :param frame_id: frame of the points
    :param ns: marker namespace
    :param width: line width, m
    :param alpha: opacity
    """
    pos = np.asarray(positions, dtype=float)
    colors = cost_colors(costs)
    out = MarkerArray(markers=[_marker(stamp, frame_id, ns, 0, Marker.DELETEALL)])
    for i in range(pos.shape[0]):
        m = _marker(stamp, frame_id, ns, i, Marker.ADD, Marker.LINE_STRIP)
        m.pose.orientation.w = 1.0
        m.scale.x = float(width)
        m.color = _color(colors[i], alpha)
        m.points = [_point(v) for v in pos[i]]
        m.lifetime = Duration(sec=1)
        out.markers.append(m)
    return out


def arrow_markers(stamp, arrows, frame_id=WORLD_FRAME, ns='pushes', rgb=(1.0, 0.5, 0.0),
                  shaft=0.012):
    """Build a ``MarkerArray``: DELETEALL, then one ARROW per ``(start, end)`` pair.

    :param stamp: ``Time`` message
    :param arrows: iterable of ``(start (3,), end (3,))`` in ``frame_id``, m
    :param frame_id: frame of the points
    :param ns: marker namespace
    :param rgb: colour
    :param shaft: shaft diameter, m (head: twice as wide, a quarter of the length)
    """
    out = MarkerArray(markers=[_marker(stamp, frame_id, ns, 0, Marker.DELETEALL)])
    for i, (a, b) in enumerate(arrows):
        m = _marker(stamp, frame_id, ns, i, Marker.ADD, Marker.ARROW)
        m.pose.orientation.w = 1.0
        length = float(np.linalg.norm(np.asarray(b, float) - np.asarray(a, float)))
        m.scale.x, m.scale.y, m.scale.z = shaft, 2.0 * shaft, max(0.25 * length, 1e-3)
        m.color = _color(rgb)
        m.points = [_point(a), _point(b)]
        out.markers.append(m)
    return out


def marker_lines(msg):
    """Read LINE_STRIP markers of a ``MarkerArray`` back (what the view draws).

    :param msg: ``visualization_msgs/MarkerArray``
    :returns: ``(points (n, P, 3), rgb (n, 3))`` of the strips with the most common length
        (all of them, for the planner's rollouts); empty arrays when there are none
    """
    strips = [m for m in msg.markers if m.type == Marker.LINE_STRIP and m.action == Marker.ADD
              and len(m.points) >= 2]
    if not strips:
        return np.zeros((0, 2, 3)), np.zeros((0, 3))
    lengths = [len(m.points) for m in strips]
    n = max(set(lengths), key=lengths.count)
    strips = [m for m in strips if len(m.points) == n]
    pts = np.array([[[p.x, p.y, p.z] for p in m.points] for m in strips], dtype=float)
    rgb = np.array([[m.color.r, m.color.g, m.color.b] for m in strips], dtype=float)
    return pts, rgb


def marker_arrows(msg):
    """Read ARROW markers given by two points back: ``(starts (n, 3), ends (n, 3))``.

    :param msg: ``visualization_msgs/MarkerArray``
    """
    arrows = [m for m in msg.markers if m.type == Marker.ARROW and m.action == Marker.ADD
              and len(m.points) == 2]
    a = np.array([[m.points[0].x, m.points[0].y, m.points[0].z] for m in arrows], float)
    b = np.array([[m.points[1].x, m.points[1].y, m.points[1].z] for m in arrows], float)
    return a.reshape(-1, 3), b.reshape(-1, 3)


# --------------------------------------------------------------------------------------------
# Node helpers: each owns its publishers and builds nothing while nobody subscribes.

def declare_planner_params(node):
    """Declare ``visualize`` (bool) and ``rollout_samples`` (int) on the planner node.

    Called before the config binder so that ``-p visualize:=false`` counts as declared.

    :param node: the planner node
    :returns: ``(visualize, rollout_samples)``
    """
    from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
    if not node.has_parameter('visualize'):
        node.declare_parameter('visualize', True, ParameterDescriptor(
            description='publish hmppi_planner/optimal_trajectory and hmppi_planner/rollouts '
                        'when subscribed', read_only=True))
    if not node.has_parameter('rollout_samples'):
        node.declare_parameter('rollout_samples', 32, ParameterDescriptor(
            description='rollouts drawn per cycle on hmppi_planner/rollouts', read_only=True,
            integer_range=[IntegerRange(from_value=1, to_value=1000, step=1)]))
    return (bool(node.get_parameter('visualize').value),
            int(node.get_parameter('rollout_samples').value))


class PlannerViz:
    """The planner's ``optimal_trajectory`` and ``rollouts`` (only when subscribed).

    :param node: the planner node (its ``planner`` is a :class:`StormPlanner`)
    :param enabled: the ``visualize`` parameter
    :param samples: the ``rollout_samples`` parameter
    """

    def __init__(self, node, enabled=True, samples=32):
        self.node = node
        self.enabled = bool(enabled)
        self.samples = int(samples)
        self.pub_path = self.pub_rollouts = None
        if self.enabled:
            self.pub_path = node.create_publisher(Path, OPTIMAL_TRAJECTORY, QOS_VIZ)
            self.pub_rollouts = node.create_publisher(MarkerArray, ROLLOUTS, QOS_VIZ)
        self.warned = False

    def publish(self, plan):
        """Publish what is subscribed after one planning cycle.

        :param plan: the cycle's :class:`~hmppi_ros.core.storm.Plan`
        """
        if not self.enabled:
            return
        planner = self.node.planner
        stamp = msgs.to_stamp(float(plan.reference.times[0]))
        try:
            if subscribed(self.pub_path):
                pos, rot = self.hand_path(planner, plan.reference)
                self.pub_path.publish(path_msg(stamp, pos, rotations=rot,
                                               times=plan.reference.times))
            if subscribed(self.pub_rollouts) and hasattr(planner, 'rollout_sample'):
                pos, costs = planner.rollout_sample(self.samples)
                self.pub_rollouts.publish(rollout_markers(stamp, pos, costs))
        except (ValueError, RuntimeError, AttributeError, TypeError) as exc:
            if not self.warned:  # a visualisation fault never stops planning
                self.node.get_logger().warn(f'visualisation skipped: {exc}')
                self.warned = True

    @staticmethod
    def hand_path(planner, reference):
        """Hand poses along a reference through the planner's own kinematics (eq. 7).

        :param planner: :class:`~hmppi_ros.core.storm.StormPlanner`
        :param reference: :class:`~hmppi_ros.core.types.Reference`, ``(N, n)`` knots
        :returns: ``(positions (N, 3), rotations (N, 3, 3))`` in the world
        """
        import torch
        opts = {'dtype': planner.dtype, 'device': planner.device}
        q = torch.as_tensor(np.asarray(reference.q, dtype=float), **opts)
        base = None
        if reference.base is not None:
            base = torch.as_tensor(np.asarray(reference.base, dtype=float), **opts)
        with torch.no_grad():
            pos, rot = planner.kinematics.forward(q, base)
        return pos.cpu().numpy().astype(float), rot.cpu().numpy().astype(float)


class ControllerViz:
    """The controller's ``desired_state`` (only when subscribed).

    :param node: the controller node
    :param names: arm joint names
    """

    def __init__(self, node, names):
        self.names = list(names)
        self.pub = node.create_publisher(JointState, DESIRED_STATE, QOS_VIZ)
        self.msg = JointState()

    def publish(self, t, cmd, tau):
        """Publish eq. 1's desired state and the torque sent, when subscribed.

        :param t: sim time of the cycle, s
        :param cmd: :class:`~hmppi_ros.core.types.ControlCommand` (``q_des``, ``qd_des``)
        :param tau: ``(n,)`` commanded torque, N*m
        """
        if not subscribed(self.pub):
            return
        self.pub.publish(msgs.joint_state(msgs.to_stamp(t), cmd.q_des, cmd.qd_des, tau,
                                          self.names, msg=self.msg))


class SimViz:
    """The simulator's ``robot_description`` (latched) and ``hmppi_sim/pushes``.

    :param node: the sim node (its ``world`` is a :class:`~hmppi_ros.sim.world.World`)
    :param urdf_text: the URDF the world loaded (absolute mesh paths)
    :param every: publish pushes every this many physics steps (50 Hz at 1 kHz)
    """

    def __init__(self, node, urdf_text, every=20):
        self.node = node
        self.every = max(1, int(every))
        self.pub_description = node.create_publisher(String, ROBOT_DESCRIPTION, QOS_LATCHED)
        self.pub_pushes = node.create_publisher(MarkerArray, PUSHES, QOS_VIZ)
        if urdf_text:
            self.pub_description.publish(String(data=file_uris(urdf_text)))
        self.shown = False  # arrows on screen: one empty array clears them after a push

    def step(self, steps, stamp):
        """Publish push arrows every ``every`` steps while someone listens.

        :param steps: physics step counter
        :param stamp: ``Time`` message of this step
        """
        if steps % self.every or not subscribed(self.pub_pushes):
            return
        world = self.node.world
        active = world.wrenches.active(world.steps) if world.wrenches else {}
        if not active and not self.shown:
            return
        arrows = []
        for link, (force, _) in active.items():
            start = np.asarray(world.link_pose(link)[0], dtype=float)
            arrows.append((start, start + PUSH_ARROW_M_PER_N * np.asarray(force, float)))
        self.pub_pushes.publish(arrow_markers(stamp, arrows))
        self.shown = bool(arrows)


def world_urdf_text(world, cfg):
    """Return the URDF text the world loaded (``world.urdf_text``), else rebuild it.

    :param world: :class:`~hmppi_ros.sim.world.World`
    :param cfg: :class:`~hmppi_ros.core.config.SimConfig`
    :returns: URDF XML with absolute mesh paths, or '' when it cannot be had
    """
    text = getattr(world, 'urdf_text', None)
    if text:
        return text
    from ..sim import assets
    try:
        return assets.robot_urdf_text(cfg.robot, getattr(cfg, 'arm_mount', None))
    except (OSError, ValueError, KeyError, AttributeError, TypeError):
        return ''
