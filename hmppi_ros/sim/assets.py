"""The URDF a world loads, built from a robot description.

The shipped files hold no machine paths; a description names its URDF as ``pybullet_data:REL``
or ``package:REL`` (:func:`~hmppi_ros.core.description.resolve_urdf`), its mesh paths are
resolved against the URDF's own directory at run time, and the generated text goes to a
temporary file.

- :func:`arm_tree`: the arm URDF with the description's ``held_joints`` welded (fixed joints
  at their hold values; the Panda's fingers at 0.04 m). Held joints are what the dynamics model
  assumes (their velocity and acceleration zero), so welding them is exact, and it drops their
  DoF and constraint rows (motor and joint limit) from every physics step.
- :func:`robot_urdf_text`: that arm alone (fixed base), or grafted onto the description's base
  URDF with a fixed ``base.mount_joint`` at ``arm_mount``: one multibody, a rigid mount (no soft
  constraint between base and arm).
- :func:`swerve_joints`: the steer and wheel joints of a swerve base URDF, matched to the
  description's wheel positions.
"""

import math
import os
from pathlib import Path
import tempfile
import xml.etree.ElementTree as ET

import numpy as np

from ..core.description import ConfigError, load_robot


def _floats(text, n=3):
    vals = [float(v) for v in (text or '').split()]
    return vals if len(vals) == n else [0.0] * n


def _rpy_matrix(r, p, y):
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y),
                              math.sin(y))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _matrix_rpy(m):
    """Fixed-axis roll, pitch, yaw of a rotation matrix (URDF ``rpy``)."""
    from ..core.rotations import matrix_to_quat, quat_to_rpy
    return quat_to_rpy(matrix_to_quat(m))


def _axis_rotation(axis, angle):
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _absolute_meshes(tree, urdf_path):
    here = Path(urdf_path).parent
    for mesh in tree.iter('mesh'):
        name = mesh.get('filename', '')
        if name.startswith('package://'):
            name = name[len('package://'):]
        if not os.path.isabs(name):
            mesh.set('filename', str(here / name))


def weld_joint(joint, value):
    """Turn a revolute or prismatic ``<joint>`` into a fixed one at position ``value``.

    :param joint: the ``<joint>`` element (changed in place)
    :param value: joint position, rad or m
    """
    origin = joint.find('origin')
    if origin is None:
        origin = ET.SubElement(joint, 'origin', xyz='0 0 0', rpy='0 0 0')
    axis_el = joint.find('axis')
    axis = _floats(axis_el.get('xyz')) if axis_el is not None else [1.0, 0.0, 0.0]
    xyz = np.asarray(_floats(origin.get('xyz')))
    rot = _rpy_matrix(*_floats(origin.get('rpy')))
    # The joint axis is in the joint frame, i.e. after the origin's rotation.
    if joint.get('type') == 'prismatic':
        xyz = xyz + value * (rot @ np.asarray(axis))
    else:
        rot = rot @ _axis_rotation(axis, value)
        origin.set('rpy', ' '.join(repr(float(v)) for v in _matrix_rpy(rot)))
    joint.set('type', 'fixed')
    origin.set('xyz', ' '.join(repr(float(v)) for v in xyz))
    for tag in ('axis', 'limit', 'mimic', 'dynamics', 'safety_controller', 'calibration'):
        for el in joint.findall(tag):
            joint.remove(el)


def arm_tree(robot, weld=True):
    """Parse the robot's arm URDF with absolute mesh paths and its held joints welded.

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription` or a robot name
    :param weld: weld the ``held_joints`` at their hold values
    :returns: the ``<robot>`` element
    :raises ConfigError: a description joint or held joint is not in the URDF
    """
    robot = load_robot(robot) if isinstance(robot, str) else robot
    path = robot.urdf_path()
    tree = ET.parse(path).getroot()
    _absolute_meshes(tree, path)
    joints = {j.get('name'): j for j in tree.iter('joint')}
    missing = [n for n in list(robot.joints) + list(robot.held_joints) if n not in joints]
    if missing:
        raise ConfigError(f'{robot.source}: joints {missing} are not in {path}')
    if weld:
        for name, value in robot.held_joints.items():
            weld_joint(joints[name], value)
    return tree


def robot_urdf_text(robot, arm_mount=None, weld=True):
    """URDF text of the robot a world loads: the arm, on its base when the robot has one.

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription` or a robot name
    :param arm_mount: ``(3,)`` arm base in the base frame, m (identity rotation); default the
        description's ``arm_mount`` (mobile only)
    :param weld: weld the held joints
    :returns: URDF XML string with absolute mesh paths (valid on this machine only)
    """
    robot = load_robot(robot) if isinstance(robot, str) else robot
    arm = arm_tree(robot, weld)
    if robot.base is None:
        return ET.tostring(arm, encoding='unicode')
    b = robot.base
    base_path = robot.base_urdf_path()
    base = ET.parse(base_path).getroot()
    _absolute_meshes(base, base_path)
    base.set('name', f'{base.get("name", "base")}_{arm.get("name", "arm")}')
    for child in list(arm):
        base.append(child)
    joint = ET.SubElement(base, 'joint', name=b.mount_joint, type='fixed')
    ET.SubElement(joint, 'parent', link=b.link)
    ET.SubElement(joint, 'child', link=robot.base_link)
    x, y, z = (float(v) for v in (robot.arm_mount if arm_mount is None else arm_mount))
    ET.SubElement(joint, 'origin', xyz=f'{x!r} {y!r} {z!r}', rpy='0 0 0')
    return ET.tostring(base, encoding='unicode')


def swerve_joints(robot, tolerance=1e-3):
    """Steer and wheel joints of the robot's swerve base, in ``base.wheel_positions`` order.

    A steer joint is a revolute joint about z from ``base.link`` whose origin lies at a wheel
    position (x, y); its wheel joint is the continuous or revolute joint below it.

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription` with a base
    :param tolerance: largest xy mismatch, m
    :returns: ``(steer names, wheel names)`` tuples
    :raises ConfigError: a wheel position without a matching steer and wheel joint
    """
    b = robot.base
    tree = ET.parse(robot.base_urdf_path()).getroot()
    joints = list(tree.iter('joint'))
    steer, wheel = [], []
    for pos in b.wheel_positions:
        found = None
        for j in joints:
            axis = j.find('axis')
            if (j.get('type') != 'revolute' or j.find('parent').get('link') != b.link
                    or axis is None or not np.allclose(_floats(axis.get('xyz')), [0, 0, 1])):
                continue
            o = j.find('origin')
            xy = _floats(o.get('xyz') if o is not None else '')[:2]
            if np.hypot(xy[0] - pos[0], xy[1] - pos[1]) <= tolerance:
                found = j
                break
        below = [j for j in joints if found is not None and j.get('type') in (
            'continuous', 'revolute') and j.find('parent').get('link') ==
            found.find('child').get('link')]
        if found is None or len(below) != 1:
            raise ConfigError(f'{robot.source}: no steer joint with one wheel joint below it at '
                              f'wheel position {list(pos)} in {robot.base_urdf_path()}')
        steer.append(found.get('name'))
        wheel.append(below[0].get('name'))
    return tuple(steer), tuple(wheel)


def write_temp_urdf(text, prefix='hmppi_'):
    """Write URDF text to a new temporary file (the caller deletes it once loaded).

    :param text: URDF XML
    :param prefix: file name prefix
    :returns: the file path
    """
    fd, path = tempfile.mkstemp(prefix=prefix, suffix='.urdf')
    with os.fdopen(fd, 'w') as f:
        f.write(text)
    return path
