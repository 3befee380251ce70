"""Conversions between ROS messages and the plain numpy types of ``core/`` (no node code).

Everything here works on message objects only, so it needs no ``rclpy.init``. Times are float
seconds on the ROS clock of the stamp (sim time in this package).

Joint names are never assumed: the nodes pass their robot's (``RobotDescription.joints``
and, on a mobile base, ``base_joint_names``), so the same code carries any arm.

Base joints in a :class:`~trajectory_msgs.msg.JointTrajectory` (``base_x``, ``base_y``,
``base_yaw``, DESIGN §3): positions are the world pose; velocities are the time derivatives of
those positions (world frame), as for any joint; the :class:`~hmppi_ros.core.types.Reference`
keeps the base twist in the base frame, so the conversion rotates by the knot's yaw both ways.
"""

from builtin_interfaces.msg import Duration as DurationMsg
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ..core.rotations import quat_angle, quat_to_yaw, rpy_to_quat, yaw_to_quat  # noqa: F401
from ..core.types import Reference, RobotState

WORLD_FRAME = 'world'
ODOM_FRAME = 'odom'
BASE_FRAME = 'base_link'
#: Frames a goal may name: the world, and frames that coincide with it here (RViz's fixed
#: frame is often map; odom starts at the world origin on the mobile base). No TF is used.
WORLD_FRAMES = ('', WORLD_FRAME, 'map', ODOM_FRAME)


# --------------------------------------------------------------------------------------------
# Time.

def to_stamp(t):
    """Convert float seconds to a ``builtin_interfaces/Time``.

    :param t: time, s (>= 0)
    """
    ns = int(round(float(t) * 1e9))
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def to_sec(stamp):
    """Convert a ``Time`` or ``Duration`` message to float seconds.

    :param stamp: message with ``sec`` and ``nanosec``
    """
    return stamp.sec + stamp.nanosec * 1e-9


def to_duration(t):
    """Convert float seconds (>= 0) to a ``builtin_interfaces/Duration``.

    :param t: duration, s
    """
    ns = int(round(float(t) * 1e9))
    return DurationMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# --------------------------------------------------------------------------------------------
# Goals (rotations: hmppi_ros.core.rotations, re-exported above for the message code's users).

def check_goal(position, quaternion, tol=1e-3):
    """Validate a goal pose; normalise its quaternion.

    :param position: ``(3,)`` m
    :param quaternion: ``(4,)`` x y z w
    :param tol: largest ``| |q| - 1 |`` accepted without a note
    :returns: ``(position, unit quaternion, note or None)``
    :raises ValueError: non-finite values or a zero quaternion
    """
    p = np.asarray(position, dtype=float).reshape(3)
    q = np.asarray(quaternion, dtype=float).reshape(4)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise ValueError(f'non-finite goal: position {p.tolist()}, orientation {q.tolist()}')
    n = float(np.linalg.norm(q))
    if n < 1e-6:
        raise ValueError('zero quaternion in the goal orientation')
    note = None
    if abs(n - 1.0) > tol:
        note = f'goal quaternion had norm {n:.4g}; normalised it'
    return p, q / n, note


def goal_frame_problem(frame_id):
    """Return why a goal in ``frame_id`` cannot be used, or None for a world frame.

    :param frame_id: the goal's ``header.frame_id``
    """
    if frame_id in WORLD_FRAMES:
        return None
    return (f'frame "{frame_id}" is not the world frame (accepted: '
            f'{", ".join(repr(f) for f in WORLD_FRAMES)}; no TF here)')


def goal_from_pose(msg):
    """Validate a goal ``PoseStamped``: world frame, finite values, a non-zero quaternion.

    The checks the planner applies to ``goal_pose`` (:func:`goal_frame_problem`,
    :func:`check_goal`), for every reader of a goal.

    :param msg: ``geometry_msgs/PoseStamped``
    :returns: ``(position (3,), unit quaternion (4,), note or None)``
    :raises ValueError: with the reason
    """
    why = goal_frame_problem(msg.header.frame_id)
    if why is not None:
        raise ValueError(why)
    return check_goal(*pose_arrays(msg))


# --------------------------------------------------------------------------------------------
# Joint states and robot state.

def joint_state(stamp, q, qd, effort, names, msg=None):
    """Fill a ``sensor_msgs/JointState``.

    :param stamp: ``Time`` message
    :param q: ``(n,)`` positions, rad
    :param qd: ``(n,)`` velocities, rad/s
    :param effort: ``(n,)`` torques, N*m
    :param names: the ``n`` joint names (the robot description's ``joints``)
    :param msg: message to reuse (the sim publishes at 1 kHz)
    """
    msg = msg or JointState()
    msg.header.stamp = stamp
    if len(msg.name) != len(names):
        msg.name = list(names)
    msg.position = np.asarray(q, dtype=float).tolist()
    msg.velocity = np.asarray(qd, dtype=float).tolist()
    msg.effort = np.asarray(effort, dtype=float).tolist()
    return msg


def joint_state_arrays(msg, names=None):
    """Read positions, velocities and efforts of ``names`` from a ``JointState``, by name.

    Messages whose names match ``names`` in order take a fast path; others are reordered.

    :param msg: ``sensor_msgs/JointState``
    :param names: the joints wanted, in order; None: every joint, in the message's order
    :returns: ``(q, qd, effort)`` arrays; missing velocity/effort fields become zeros
    :raises ValueError: a joint is missing or the arrays are inconsistent
    """
    n = len(msg.name)
    if names is None:
        names = list(msg.name)
    if list(msg.name) == list(names):
        idx = None
    else:
        lookup = {name: i for i, name in enumerate(msg.name)}
        missing = [j for j in names if j not in lookup]
        if missing:
            raise ValueError(f'joint_states lacks {missing}')
        idx = [lookup[j] for j in names]

    def field(values, what, required):
        if len(values) == 0 and not required:
            return np.zeros(len(names))
        if len(values) != n:
            raise ValueError(f'joint_states has {n} names but {len(values)} {what}')
        a = np.asarray(values, dtype=float)
        return a if idx is None else a[idx]

    return (field(msg.position, 'positions', True), field(msg.velocity, 'velocities', False),
            field(msg.effort, 'efforts', False))


def robot_state(js, odom=None, names=None):
    """Build a :class:`RobotState` from a ``JointState`` and, on a mobile base, an ``Odometry``.

    :param js: ``sensor_msgs/JointState``
    :param odom: ``nav_msgs/Odometry`` or None on a fixed base
    :param names: the arm joints, in order (see :func:`joint_state_arrays`)
    :returns: :class:`RobotState`, ``time`` from the joint state's stamp
    """
    q, qd, _ = joint_state_arrays(js, names)
    base = base_vel = None
    if odom is not None:
        base, base_vel = odometry_arrays(odom)
    return RobotState(q=q, qd=qd, base=base, base_vel=base_vel, time=to_sec(js.header.stamp))


# --------------------------------------------------------------------------------------------
# Poses, odometry, twists.

def pose_stamped(stamp, position, quaternion, frame_id=WORLD_FRAME, msg=None):
    """Fill a ``geometry_msgs/PoseStamped``.

    :param stamp: ``Time`` message
    :param position: ``(3,)`` m
    :param quaternion: ``(4,)`` x y z w
    :param frame_id: frame of the pose
    :param msg: message to reuse
    """
    msg = msg or PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(v) for v in position)
    q.x, q.y, q.z, q.w = (float(v) for v in quaternion)
    return msg


def pose_arrays(msg):
    """Return ``(position (3,), quaternion (4,))`` of a ``PoseStamped`` or ``Pose``.

    :param msg: ``geometry_msgs/PoseStamped`` or ``geometry_msgs/Pose``
    """
    pose = getattr(msg, 'pose', msg)
    p, q = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w])


def odometry(stamp, base, base_vel, msg=None):
    """Fill a ``nav_msgs/Odometry``: frame ``odom`` -> ``base_link`` (REP 105).

    The pose is the planar base pose in ``odom`` (which coincides with the world at start); the
    twist is in ``base_link``, the child frame, as REP 105 asks.

    :param stamp: ``Time`` message
    :param base: ``(3,)`` x, y, yaw (m, m, rad)
    :param base_vel: ``(3,)`` vx, vy, w in the base frame (m/s, m/s, rad/s)
    :param msg: message to reuse
    """
    msg = msg or Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = ODOM_FRAME
    msg.child_frame_id = BASE_FRAME
    x, y, yaw = (float(v) for v in base)
    msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = x, y, 0.0
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = yaw_to_quat(yaw).tolist()
    t = msg.twist.twist
    t.linear.x, t.linear.y, t.linear.z = float(base_vel[0]), float(base_vel[1]), 0.0
    t.angular.x, t.angular.y, t.angular.z = 0.0, 0.0, float(base_vel[2])
    return msg


def odometry_arrays(msg):
    """Return ``(base (3,), base_vel (3,))`` of an ``Odometry`` (see :func:`odometry`).

    :param msg: ``nav_msgs/Odometry``
    """
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    t = msg.twist.twist
    base = np.array([p.x, p.y, quat_to_yaw((o.x, o.y, o.z, o.w))])
    return base, np.array([t.linear.x, t.linear.y, t.angular.z])


def twist(v, msg=None):
    """Fill a ``geometry_msgs/Twist`` from a planar base twist.

    :param v: ``(3,)`` vx, vy, w in the base frame
    :param msg: message to reuse
    """
    msg = msg or Twist()
    msg.linear.x, msg.linear.y, msg.linear.z = float(v[0]), float(v[1]), 0.0
    msg.angular.x, msg.angular.y, msg.angular.z = 0.0, 0.0, float(v[2])
    return msg


def twist_array(msg):
    """Return the planar twist ``(3,)`` vx, vy, w of a ``Twist``.

    :param msg: ``geometry_msgs/Twist``
    """
    return np.array([msg.linear.x, msg.linear.y, msg.angular.z])


def wrench_arrays(msg):
    """Return ``(link, force (3,), torque (3,))`` of a ``WrenchStamped`` (link = frame_id).

    :param msg: ``geometry_msgs/WrenchStamped``
    """
    f, t = msg.wrench.force, msg.wrench.torque
    return msg.header.frame_id, np.array([f.x, f.y, f.z]), np.array([t.x, t.y, t.z])


# --------------------------------------------------------------------------------------------
# Torque commands (ros2_controllers' effort_controller convention).

def float64_array(values, msg=None):
    """Fill a ``std_msgs/Float64MultiArray`` with a flat vector (empty layout, as ros2_control).

    :param values: the numbers
    :param msg: message to reuse
    """
    msg = msg or Float64MultiArray()
    msg.data = np.asarray(values, dtype=float).tolist()
    return msg


def effort_command(msg, n):
    """Validate a torque command.

    :param msg: ``std_msgs/Float64MultiArray``
    :param n: required length (one torque per arm joint)
    :returns: ``(n,)`` array
    :raises ValueError: wrong length or non-finite values, with the reason
    """
    if len(msg.data) != n:
        raise ValueError(f'expected {n} torques, got {len(msg.data)}')
    tau = np.asarray(msg.data, dtype=float)
    if not np.all(np.isfinite(tau)):
        raise ValueError(f'non-finite torque in {tau.tolist()}')
    return tau


# --------------------------------------------------------------------------------------------
# Reference trajectories.

def _base_rates_world(base, base_vel):
    """Rotate base-frame twists into world-frame pose rates (x', y', yaw')."""
    c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
    vx, vy, w = base_vel[:, 0], base_vel[:, 1], base_vel[:, 2]
    return np.stack([c * vx - s * vy, s * vx + c * vy, w], axis=1)


def _base_twist_from_rates(base, rates):
    """Rotate world-frame pose rates back into base-frame twists."""
    c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
    dx, dy, w = rates[:, 0], rates[:, 1], rates[:, 2]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, w], axis=1)


def reference_to_trajectory(ref, joints, base_joints=(), stamp=None):
    """Convert a :class:`Reference` into a ``trajectory_msgs/JointTrajectory``.

    ``header.stamp`` is the first knot's time (unless given) and every point's
    ``time_from_start`` is relative to it.

    :param ref: :class:`Reference` with absolute (sim) times, ``q`` of shape ``(T, n)``
    :param joints: the ``n`` arm joint names
    :param base_joints: names of the base coordinates x, y, yaw (mobile), or empty
    :param stamp: header time, s; default ``ref.times[0]``
    """
    mobile = len(base_joints) > 0
    if mobile and ref.base is None:
        raise ValueError('a mobile trajectory needs ref.base')
    if np.shape(ref.q)[-1] != len(joints):
        raise ValueError(f'reference has {np.shape(ref.q)[-1]} joints, names {len(joints)}')
    t0 = float(ref.times[0]) if stamp is None else float(stamp)
    msg = JointTrajectory()
    msg.header.stamp = to_stamp(t0)
    msg.header.frame_id = WORLD_FRAME
    msg.joint_names = list(joints) + list(base_joints)
    pos, vel, acc = np.asarray(ref.q, float), np.asarray(ref.qd, float), np.asarray(ref.qdd, float)
    if mobile:
        base = np.asarray(ref.base, dtype=float)
        bvel = np.zeros_like(base) if ref.base_vel is None else np.asarray(ref.base_vel, float)
        rates = _base_rates_world(base, bvel)
        # The Reference carries no base acceleration: differentiate the world-frame rates.
        if len(ref.times) > 1:
            bacc = np.gradient(rates, np.asarray(ref.times, float), axis=0)
        else:
            bacc = np.zeros_like(rates)
        pos = np.hstack([pos, base])
        vel = np.hstack([vel, rates])
        acc = np.hstack([acc, bacc])
    for i, t in enumerate(ref.times):
        pt = JointTrajectoryPoint()
        pt.positions = pos[i].tolist()
        pt.velocities = vel[i].tolist()
        pt.accelerations = acc[i].tolist()
        pt.time_from_start = to_duration(max(0.0, float(t) - t0))
        msg.points.append(pt)
    return msg


def trajectory_to_reference(msg, joints, base_joints=()):
    """Convert a ``JointTrajectory`` back into a :class:`Reference` with absolute times.

    Joints are matched by name, so extra joints and any order are fine.

    :param msg: ``trajectory_msgs/JointTrajectory``
    :param joints: the arm joint names wanted, in order
    :param base_joints: names of the base coordinates x, y, yaw, required when given
    :raises ValueError: missing arm or base joints, no points, inconsistent sizes,
        non-increasing or non-finite values
    """
    names = list(msg.joint_names)
    lookup = {n: i for i, n in enumerate(names)}
    missing = [j for j in list(joints) + list(base_joints) if j not in lookup]
    if missing:
        raise ValueError(f'reference_trajectory lacks {missing}')
    if not msg.points:
        raise ValueError('reference_trajectory has no points')
    n = len(names)
    mobile = len(base_joints) > 0
    t0 = to_sec(msg.header.stamp)
    times = np.empty(len(msg.points))
    pos = np.empty((len(msg.points), n))
    vel = np.zeros((len(msg.points), n))
    acc = np.zeros((len(msg.points), n))
    for k, pt in enumerate(msg.points):
        if len(pt.positions) != n:
            raise ValueError(f'point {k} has {len(pt.positions)} positions for {n} joints')
        times[k] = t0 + to_sec(pt.time_from_start)
        pos[k] = pt.positions
        for arr, src, what in ((vel, pt.velocities, 'velocities'),
                               (acc, pt.accelerations, 'accelerations')):
            if len(src) == n:
                arr[k] = src
            elif len(src):
                raise ValueError(f'point {k} has {len(src)} {what} for {n} joints')
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(acc))):
        raise ValueError('reference_trajectory has non-finite values')
    if len(times) > 1 and np.any(np.diff(times) <= 0.0):
        raise ValueError('reference_trajectory time_from_start must increase')
    arm = [lookup[j] for j in joints]
    base = base_vel = None
    if mobile:
        b = [lookup[j] for j in base_joints]
        base = pos[:, b]
        base_vel = _base_twist_from_rates(base, vel[:, b])
    return Reference(times=times, q=pos[:, arm], qd=vel[:, arm], qdd=acc[:, arm], base=base,
                     base_vel=base_vel)


# --------------------------------------------------------------------------------------------
# Diagnostics.

LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
          'error': DiagnosticStatus.ERROR, 'stale': DiagnosticStatus.STALE}


def _fmt(v):
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return f'{v:.6g}'
    if isinstance(v, (list, tuple, np.ndarray)):
        return '[' + ', '.join(_fmt(float(x)) for x in v) + ']'
    return str(v)


def diagnostic_status(name, values, level='ok', message='', hardware_id=''):
    """Build a ``DiagnosticStatus`` whose key/value pairs come from a dict.

    :param name: status name, e.g. ``hmppi_planner: planning``
    :param values: ``{key: value}``; bools print as true/false, floats with 6 digits
    :param level: ``ok``, ``warn``, ``error`` or ``stale``
    :param message: one-line summary
    :param hardware_id: optional hardware id
    """
    st = DiagnosticStatus()
    st.level = LEVELS[level]
    st.name = name
    st.message = message
    st.hardware_id = hardware_id
    st.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
    return st


def diagnostic_array(stamp, statuses):
    """Wrap statuses into a ``DiagnosticArray``.

    :param stamp: ``Time`` message
    :param statuses: list of ``DiagnosticStatus``
    """
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg


def parse_value(text):
    """Turn a diagnostic value string back into bool, float, list of floats or str.

    :param text: the value string
    """
    t = text.strip()
    if t in ('true', 'false'):
        return t == 'true'
    if t.startswith('[') and t.endswith(']'):
        try:
            return [float(x) for x in t[1:-1].split(',') if x.strip()]
        except ValueError:
            return t
    try:
        return float(t)
    except ValueError:
        return t


def diagnostics_dict(msg):
    """Return ``{status name: {key: parsed value}}`` of a ``DiagnosticArray``.

    The status level and message appear under the keys ``_level`` and ``_message``.

    :param msg: ``diagnostic_msgs/DiagnosticArray``
    """
    out = {}
    for st in msg.status:
        d = {kv.key: parse_value(kv.value) for kv in st.values}
        d['_level'] = int.from_bytes(st.level, 'little') if isinstance(st.level, bytes) \
            else int(st.level)
        d['_message'] = st.message
        out[st.name] = d
    return out
