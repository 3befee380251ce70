"""A trial as an MCAP recording (``hmppi experiment ... --record``), replayable in the view.

Both runners end a trial with a :class:`~hmppi_ros.experiments.lockstep.TrialRecord` (the ROS
runner builds it from what it received), so one writer serves both: the per-step series become
the topics ``hmppi view --replay`` draws and a full ROS install plays with ``ros2 bag play``
(DESIGN §3/§7 names, ROS 2 schemas through :class:`~hmppi_ros.ros.mcap.McapSink`'s schema
writer):

- ``/robot_description`` (std_msgs/String, once, at the start),
- ``/joint_states`` (sensor_msgs/JointState: q, qd and the applied torque as effort),
- ``/ee_pose`` (geometry_msgs/PoseStamped, world), ``/goal_pose`` (once, at the start),
- ``/odom`` (nav_msgs/Odometry, mobile base only),
- ``/hmppi_sim/pushes`` (visualization_msgs/MarkerArray: an arrow at the hand while a push
  acts, cleared when it ends).

Log times are sim time (the trial's own clock, starting at 0), so a replay runs at the trial's
pace. The series are thinned to ``rate`` (100 Hz by default: a 10 s trial is ~1 MB).
"""

from pathlib import Path

import numpy as np

PUSH_ARROW_M_PER_N = 0.01
DEFAULT_RATE_HZ = 100.0


def write_trial(path, rec, robot, urdf_text, rate=DEFAULT_RATE_HZ):
    """Write one trial to ``path`` (an ``.mcap`` file; parent folders are created).

    :param path: output file
    :param rec: :class:`~hmppi_ros.experiments.lockstep.TrialRecord` (full or thinned series)
    :param robot: :class:`~hmppi_ros.core.description.RobotDescription` (joint names, base)
    :param urdf_text: the robot's URDF (what ``/robot_description`` carries)
    :param rate: messages per second of sim time on the streamed topics, Hz
    :returns: ``{topic: message count}``
    """
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from ..ros import msgs
    from ..ros.viz import arrow_markers
    from ..ros.mcap import McapSink

    s = rec.series
    t = np.asarray(s['t'], dtype=float)
    if len(t) == 0:
        raise ValueError('the trial recorded no steps')
    t_rel = t - t[0]
    keep = _thin(t_rel, rate)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sink = McapSink(path)
    counts = {}

    def put(topic, type_name, msg, when):
        if topic not in counts:
            sink.channel(topic, type_name)
            counts[topic] = 0
        sink.write(topic, serialize_message(msg), int(round(when * 1e9)))
        counts[topic] += 1

    try:
        put('/robot_description', 'std_msgs/msg/String', String(data=urdf_text), 0.0)
        goal = rec.goal
        put('/goal_pose', 'geometry_msgs/msg/PoseStamped',
            msgs.pose_stamped(msgs.to_stamp(0.0), goal.position, goal.orientation), 0.0)
        pushes = list(getattr(goal, 'pushes', ()))
        windows = list(rec.push_windows)
        shown = False
        js, pose, odom = JointState(), PoseStamped(), Odometry()
        tau = s.get('tau')
        for i in keep:
            when = float(t_rel[i])
            stamp = msgs.to_stamp(when)
            effort = tau[i] if tau is not None else np.zeros_like(s['q'][i])
            put('/joint_states', 'sensor_msgs/msg/JointState',
                msgs.joint_state(stamp, s['q'][i], s['qd'][i], effort, robot.joints, js), when)
            put('/ee_pose', 'geometry_msgs/msg/PoseStamped',
                msgs.pose_stamped(stamp, s['ee_pos'][i], s['ee_quat'][i], msg=pose), when)
            if robot.mobile:
                put('/odom', 'nav_msgs/msg/Odometry',
                    msgs.odometry(stamp, s['base'][i], np.zeros(3), odom), when)
            active = [k for k, (a, b) in enumerate(windows) if a <= t[i] < b]
            if active or shown:
                hand = np.asarray(s['ee_pos'][i], dtype=float)
                arrows = [(hand, hand + PUSH_ARROW_M_PER_N * np.asarray(pushes[k].force, float))
                          for k in active if k < len(pushes)]
                put('/hmppi_sim/pushes', 'visualization_msgs/msg/MarkerArray',
                    arrow_markers(stamp, arrows), when)
                shown = bool(arrows)
    finally:
        sink.close()
    return counts


def _thin(t, rate):
    """Indices of ``t`` (s, increasing) about ``1 / rate`` apart, always the first and last.

    :param t: ``(N,)`` times, s
    :param rate: Hz
    """
    if rate <= 0:
        raise ValueError(f'recording rate must be > 0 Hz, got {rate}')
    slots = np.floor(t * rate + 1e-9)
    idx = np.flatnonzero(np.r_[True, slots[1:] != slots[:-1]])
    if idx[-1] != len(t) - 1:
        idx = np.r_[idx, len(t) - 1]
    return idx
