"""Facts about a running stack read from outside: its robot, hand poses, its nodes' log lines.

Shared by the fault scenarios (:mod:`hmppi_ros.tools.faults`) and the fuzzer
(:mod:`hmppi_ros.tools.fuzz`), which both probe a :class:`~hmppi_ros.stack.launch.Stack`.
"""

import re

import numpy as np

from ..core.config import load_config
from ..core.description import load_robot

_LOG_STAMP = re.compile(r'^\[(\w+)\] \[(\d+\.\d+)\] \[[^\]]+\]: (.*)$')


# --------------------------------------------------------------------------------------------
# Robot facts (from the robot description the stack's config names).

def stack_robot(params_file):
    """Return the :class:`~hmppi_ros.core.description.RobotDescription` a stack runs.

    :param params_file: the stack's parameter file
    """
    return load_robot(load_config(params_file, 'hmppi_sim').robot)


_KINEMATICS = {}


def kinematics(robot):
    """Core's float64 :class:`~hmppi_ros.core.robot.ArmKinematics` of a robot (cached: the
    URDF is parsed once per robot).

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription`
    """
    key = robot.source or robot.name
    if key not in _KINEMATICS:
        import torch

        from ..core.robot import ArmKinematics
        _KINEMATICS[key] = ArmKinematics(robot, dtype=torch.float64)
    return _KINEMATICS[key]


def hand_pose(robot, q, base=None):
    """The hand pose of joint positions ``q`` through core's kinematics.

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription`
    :param q: ``(n_joints,)`` rad
    :param base: ``(3,)`` base pose ``x, y, yaw`` (mobile; default the origin)
    :returns: ``(position (3,), quaternion xyzw (4,))``
    """
    import torch

    from ..core.rotations import matrix_to_quat
    kin = kinematics(robot)
    qt = torch.as_tensor(np.asarray(q, dtype=float)[None])
    b = None
    if robot.mobile:
        b = torch.as_tensor(np.zeros((1, 3)) if base is None else np.asarray(base, float)[None])
    p, r = kin.forward(qt, b)
    return p[0].numpy(), np.asarray(matrix_to_quat(r[0].numpy()), dtype=float)


def two_goals(params_file):
    """Two reachable goal positions of a stack: the planner's configured goal and the hand
    position of the robot's ready posture (where the sim starts).

    :param params_file: the stack's parameter file
    :returns: ``(configured (3,), ready (3,))``
    """
    cfg = load_config(params_file, 'hmppi_planner')
    robot = stack_robot(params_file)
    return (tuple(float(v) for v in cfg.goal_position),
            tuple(float(v) for v in hand_pose(robot, robot.ready_q)[0]))


def log_events(stack, name, text, after=0.0):
    """Return ``[(wall time, line)]`` of log lines of one node containing ``text``.

    ROS log lines carry the system time (``time.time()``) of the call, so they time events
    inside a node to the microsecond without any extra topic.

    :param stack: :class:`~hmppi_ros.stack.launch.Stack`
    :param name: node key
    :param text: substring to look for
    :param after: only lines stamped after this wall time
    """
    try:
        lines = (stack.log_dir / f'{name}.log').read_text(errors='replace').splitlines()
    except OSError:
        return []
    out = []
    for line in lines:
        m = _LOG_STAMP.match(line)
        if m and text in m.group(3) and float(m.group(2)) > after:
            out.append((float(m.group(2)), m.group(3)))
    return out
