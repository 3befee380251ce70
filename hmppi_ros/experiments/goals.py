"""Goals and scheduled pushes: the goal-file format and the built-in, seeded goal sets.

Goal files (DESIGN §3) are YAML lists of
``{position: [x, y, z], orientation: [qx, qy, qz, qw], pushes: [...], timeout: s}``, each push
``{time: s, force: [fx, fy, fz], duration: s, link: name}`` (``torque`` optional), with the push
time in sim seconds after the goal is issued; a push without ``link`` acts on the robot's end
effector. An optional ``name`` labels a goal in the report.

The built-in goal sets are drawn per robot from its description (ready pose, limits, arm
mount): every goal is the hand pose of a joint configuration, so it is reachable by
construction, whatever the arm.
"""

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import List, Optional

import numpy as np
import yaml

from ..core.description import load_robot, read_yaml_file
from ..core.rotations import matrix_to_quat


class GoalFileError(ValueError):
    """A goal file is malformed; the message names the file, the entry and the key."""


@dataclass
class Push:
    """A wrench applied to a link for a while (Gazebo ApplyLinkWrench semantics).

    :param time: start, sim seconds after the goal is issued
    :param force: ``(3,)`` force in the world frame, N
    :param duration: how long it acts, s
    :param link: link name ('': the robot's end effector)
    :param torque: ``(3,)`` torque in the world frame, N*m
    """

    time: float
    force: List[float]
    duration: float = 0.2
    link: str = ''
    torque: List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def to_dict(self):
        """Return the goal-file form of this push."""
        return {'time': self.time, 'force': list(self.force), 'duration': self.duration,
                'link': self.link, 'torque': list(self.torque)}

    @property
    def magnitude(self):
        """Norm of the force, N."""
        return float(np.linalg.norm(self.force))


@dataclass
class Goal:
    """One trial: an end-effector goal pose in the world, optional pushes and a timeout.

    :param position: ``(3,)`` m, world frame
    :param orientation: ``(4,)`` unit quaternion ``x, y, z, w``
    :param pushes: pushes to apply during the trial
    :param timeout: sim seconds before the trial is stopped (None: the experiment's default)
    :param name: label used in the report
    """

    position: List[float]
    orientation: List[float]
    pushes: List[Push] = field(default_factory=list)
    timeout: Optional[float] = None
    name: str = ''

    def to_dict(self):
        """Return the goal-file form of this goal."""
        out = {'name': self.name, 'position': [float(x) for x in self.position],
               'orientation': [float(x) for x in self.orientation]}
        if self.pushes:
            out['pushes'] = [p.to_dict() for p in self.pushes]
        if self.timeout is not None:
            out['timeout'] = float(self.timeout)
        return out


GOAL_KEYS = {'position', 'orientation', 'pushes', 'timeout', 'name'}
PUSH_KEYS = {'time', 'force', 'duration', 'link', 'torque'}


def _vector(value, n, where):
    """Check a list of ``n`` finite numbers.

    :param value: candidate
    :param n: required length
    :param where: location named in the error
    """
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise GoalFileError(f'{where}: expected a list of {n} numbers (got {value!r})')
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise GoalFileError(f'{where}: expected finite numbers (got {value!r})')
        out.append(float(v))
    return out


def _number(value, where, lo=None, strict=False):
    """Check one finite number, optionally bounded below.

    :param value: candidate
    :param where: location named in the error
    :param lo: lower bound
    :param strict: the bound is exclusive
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise GoalFileError(f'{where}: expected a finite number (got {value!r})')
    if lo is not None and (value <= lo if strict else value < lo):
        raise GoalFileError(f'{where}: must be {">" if strict else ">="} {lo} (got {value!r})')
    return float(value)


def parse_push(entry, where):
    """Validate one push entry of a goal file.

    :param entry: the YAML mapping
    :param where: location named in errors
    :returns: :class:`Push`
    """
    if not isinstance(entry, dict):
        raise GoalFileError(f'{where}: expected a mapping with time, force, duration, link')
    unknown = set(entry) - PUSH_KEYS
    if unknown:
        raise GoalFileError(f'{where}: unknown key(s) {", ".join(sorted(map(str, unknown)))}; '
                            f'allowed: {", ".join(sorted(PUSH_KEYS))}')
    for key in ('time', 'force'):
        if key not in entry:
            raise GoalFileError(f'{where}: missing "{key}"')
    link = entry.get('link', '')
    if not isinstance(link, str):
        raise GoalFileError(f'{where}.link: expected a link name (got {link!r})')
    return Push(time=_number(entry['time'], f'{where}.time', lo=0.0),
                force=_vector(entry['force'], 3, f'{where}.force'),
                duration=_number(entry.get('duration', 0.2), f'{where}.duration', lo=0.0,
                                 strict=True),
                link=link,
                torque=_vector(entry.get('torque', [0.0, 0.0, 0.0]), 3, f'{where}.torque'))


def parse_goals(data, source='<goals>'):
    """Validate the parsed YAML of a goal file.

    :param data: a list of goal mappings
    :param source: file name used in errors
    :returns: list of :class:`Goal`
    :raises GoalFileError: naming the file, the entry index and the key
    """
    if not isinstance(data, list) or not data:
        raise GoalFileError(f'{source}: expected a non-empty YAML list of goals '
                            '({position: [x, y, z], orientation: [qx, qy, qz, qw], ...})')
    goals = []
    for i, entry in enumerate(data):
        where = f'{source}: goal {i}'
        if not isinstance(entry, dict):
            raise GoalFileError(f'{where}: expected a mapping with position and orientation')
        unknown = set(entry) - GOAL_KEYS
        if unknown:
            raise GoalFileError(f'{where}: unknown key(s) '
                                f'{", ".join(sorted(map(str, unknown)))}; '
                                f'allowed: {", ".join(sorted(GOAL_KEYS))}')
        for key in ('position', 'orientation'):
            if key not in entry:
                raise GoalFileError(f'{where}: missing "{key}"')
        position = _vector(entry['position'], 3, f'{where}.position')
        quat = np.asarray(_vector(entry['orientation'], 4, f'{where}.orientation'))
        norm = float(np.linalg.norm(quat))
        if norm < 1e-6:
            raise GoalFileError(f'{where}.orientation: zero quaternion (expected qx, qy, qz, qw)')
        pushes = entry.get('pushes') or []
        if not isinstance(pushes, list):
            raise GoalFileError(f'{where}.pushes: expected a list')
        timeout = entry.get('timeout')
        if timeout is not None:
            timeout = _number(timeout, f'{where}.timeout', lo=0.0, strict=True)
        name = entry.get('name', f'goal{i}')
        goals.append(Goal(position=position, orientation=list(quat / norm),
                          pushes=[parse_push(p, f'{where}.pushes[{j}]')
                                  for j, p in enumerate(pushes)],
                          timeout=timeout, name=str(name)))
    return goals


def load_goals(path):
    """Read and validate a goal file.

    :param path: YAML file
    :returns: list of :class:`Goal`
    :raises GoalFileError: unreadable file, invalid YAML or an invalid entry
    """
    return parse_goals(read_yaml_file(path, GoalFileError, 'goal file'), str(path))


def dump_goals(goals, path):
    """Write goals in the goal-file format.

    :param goals: list of :class:`Goal`
    :param path: output file
    """
    Path(path).write_text(yaml.safe_dump([g.to_dict() for g in goals], sort_keys=False))


def with_link(goals, link):
    """Return the goals with every push that names no link aimed at ``link``.

    :param goals: list of :class:`Goal`
    :param link: the link (the robot's end effector)
    """
    out = []
    for g in goals:
        pushes = [Push(p.time, list(p.force), p.duration, p.link or link, list(p.torque))
                  for p in g.pushes]
        out.append(Goal(list(g.position), list(g.orientation), pushes, g.timeout, g.name))
    return out


# --------------------------------------------------------------------------------------------
# Built-in goal sets.

# Joint-space spread of the goal draws around the ready pose, rad: larger on the joints that
# move the hand far (1, 2, 4 of a shoulder-elbow-wrist arm), smaller on the wrist. Arms with
# another joint count draw DEFAULT_SPREAD on every joint.
SPREAD_7DOF = (0.8, 0.5, 0.4, 0.7, 0.4, 0.5, 0.6)
DEFAULT_SPREAD = 0.5


def _robot(robot):
    return robot if hasattr(robot, 'joints') else load_robot(robot)


def _kinematics(robot='fixed', arm_mount=None):
    """Return a float64 FK of ``robot`` (imported lazily: it parses the URDF)."""
    import torch

    from ..core.robot import ArmKinematics
    return ArmKinematics(_robot(robot), dtype=torch.float64, arm_mount=arm_mount)


def ee_pose_of(q, kin=None, robot='fixed'):
    """End-effector pose of a fixed-base arm configuration.

    :param q: ``(n,)`` joint positions, rad
    :param kin: optional :class:`~hmppi_ros.core.robot.ArmKinematics` (float64)
    :param robot: robot name or description (when ``kin`` is None)
    :returns: ``(position (3,), quaternion xyzw (4,), rotation (3, 3))``
    """
    import torch

    kin = kin or _kinematics(robot)
    p, r = kin.forward(torch.as_tensor(np.asarray(q, dtype=float)[None], dtype=torch.float64))
    rot = r[0].numpy()
    return p[0].numpy(), matrix_to_quat(rot), rot


def spread_of(robot):
    """Joint-space spread of the built-in goal draws for ``robot``, rad, ``(n,)``.

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription`
    """
    if robot.n_joints == len(SPREAD_7DOF):
        return np.asarray(SPREAD_7DOF)
    return np.full(robot.n_joints, DEFAULT_SPREAD)


def fixed_goals(n=10, seed=0, min_dist=0.2, max_dist=0.5, max_tilt=0.5, timeout=None,
                robot='fixed'):
    """Seeded reachable fixed-base goals: FK of joint configurations near the ready pose.

    Joint configurations are drawn around the robot's ready pose (:func:`spread_of`) and kept
    when the hand lies ``min_dist``-``max_dist`` from its start position, in front of the
    robot (x >= 0.25 m) at 0.2-0.75 m height, points within ``max_tilt`` of straight down, and
    every joint keeps 10 % of its range from the limits, so each goal is reachable by
    construction.

    :param n: number of goals
    :param seed: random seed
    :param min_dist: smallest distance from the start hand position, m
    :param max_dist: largest distance from the start hand position, m
    :param max_tilt: largest angle between the hand's z axis and straight down, rad
    :param timeout: per-goal timeout, s (None: the experiment's default)
    :param robot: robot name or description (a fixed-base arm)
    :returns: list of :class:`Goal`, named ``<robot>0``, ``<robot>1``, ...
    """
    robot = _robot(robot)
    kin = _kinematics(robot)
    rng = np.random.default_rng(seed)
    ready = np.asarray(robot.ready_q)
    q_min, q_max = np.asarray(robot.q_min), np.asarray(robot.q_max)
    span = q_max - q_min
    lo, hi = q_min + 0.1 * span, q_max - 0.1 * span
    start, _, _ = ee_pose_of(ready, kin)
    spread = spread_of(robot)
    goals = []
    tries = 0
    while len(goals) < n:
        tries += 1
        if tries > 100000:  # pragma: no cover - the acceptance region is large
            raise RuntimeError('could not draw enough reachable goals')
        q = ready + rng.uniform(-1.0, 1.0, robot.n_joints) * spread
        if np.any(q < lo) or np.any(q > hi):
            continue
        p, quat, rot = ee_pose_of(q, kin)
        dist = float(np.linalg.norm(p - start))
        tilt = float(np.arccos(np.clip(-rot[2, 2], -1.0, 1.0)))
        # In front of the robot and at working height: goals above the base or behind it are
        # reachable but are not the task the report shows.
        if not (min_dist <= dist <= max_dist) or tilt > max_tilt:
            continue
        if p[0] < 0.25 or math.hypot(p[0], p[1]) < 0.3 or not (0.2 <= p[2] <= 0.75):
            continue
        goals.append(Goal(position=[float(x) for x in p], orientation=[float(x) for x in quat],
                          timeout=timeout, name=f'{robot.name}{len(goals)}'))
    return goals


def hand_down_quat(yaw):
    """Quaternion ``x, y, z, w`` of a hand pointing straight down, turned by ``yaw``.

    :param yaw: rotation about the world z axis, rad
    """
    # R = Rz(yaw) Rx(pi): the product of the two quaternions, written out.
    return [math.cos(yaw / 2.0), math.sin(yaw / 2.0), 0.0, 0.0]


def mobile_goals(n=5, seed=0, min_dist=1.0, max_dist=3.0, timeout=None, robot='mobile'):
    """Seeded mobile-base goals 1-3 m from the start hand position, outside the arm's reach.

    Horizontal distance from the arm base at the start is at least ``min_dist`` + the arm's
    start offset, so no goal can be reached without moving the base (min_dist is beyond the
    arm's reach).

    :param n: number of goals
    :param seed: random seed
    :param min_dist: smallest horizontal distance from the start hand position, m
    :param max_dist: largest horizontal distance from the start hand position, m
    :param timeout: per-goal timeout, s
    :param robot: robot name or description (an arm on a mobile base; base at the origin)
    :returns: list of :class:`Goal`
    """
    robot = _robot(robot)
    rng = np.random.default_rng(seed)
    # Start hand position of the ready pose on the base at the origin, facing +x, to the mm
    # (the Panda's (0.307, 0.0), as this set has always been drawn).
    start = np.round(ee_pose_of(robot.ready_q, robot=robot)[0][:2]
                     + np.asarray(robot.arm_mount[:2]), 3)
    goals = []
    while len(goals) < n:
        bearing = rng.uniform(-0.6 * math.pi, 0.6 * math.pi)
        dist = rng.uniform(min_dist, max_dist)
        xy = start + dist * np.array([math.cos(bearing), math.sin(bearing)])
        if np.linalg.norm(xy) < 1.0:
            continue
        z = rng.uniform(0.35, 0.8)
        yaw = rng.uniform(-math.pi / 2, math.pi / 2)
        goals.append(Goal(position=[float(xy[0]), float(xy[1]), float(z)],
                          orientation=hand_down_quat(yaw), timeout=timeout,
                          name=f'{robot.name}{len(goals)}'))
    return goals


def push_schedule(magnitudes=(10.0, 20.0, 30.0, 40.0, 50.0, 60.0), lateral=(20.0, 40.0),
                  time=0.4, duration=0.2, link=''):
    """The default pushes: downward ones of each magnitude, then lateral ones.

    :param magnitudes: downward force magnitudes, N
    :param lateral: lateral (+y) force magnitudes, N
    :param time: start, s after the goal is issued (during the motion)
    :param duration: length of each push, s
    :param link: pushed link ('': the robot's end effector)
    :returns: list of ``(label, Push)``
    """
    out = [(f'down{int(m)}N', Push(time=time, force=[0.0, 0.0, -float(m)], duration=duration,
                                   link=link)) for m in magnitudes]
    out += [(f'lateral{int(m)}N', Push(time=time, force=[0.0, float(m), 0.0], duration=duration,
                                       link=link)) for m in lateral]
    return out
