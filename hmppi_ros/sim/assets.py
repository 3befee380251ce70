"""Robot description files: the shipped base URDF and the Panda variants the worlds load.

The shipped files hold no machine paths; the Panda's mesh files are resolved against
``pybullet_data`` at run time and the generated text goes to a temporary file.

- :func:`panda_urdf_text`: the pybullet_data Panda with its fingers welded open (fixed joints
  at ``finger_position``). Held fingers are what the 9-DoF dynamics model assumes (finger
  velocity and acceleration zero), so welding them is exact, and it drops two DoF and four
  constraint rows (motor and joint limit) from every physics step.
- :func:`mobile_urdf_text`: that Panda grafted onto ``urdf/tidybot_base.urdf`` with a fixed
  ``panda_mount_joint`` at ``arm_mount``: one multibody, a rigid mount (no soft constraint
  between base and arm).
"""

import math
import os
from pathlib import Path
import tempfile
import xml.etree.ElementTree as ET

import pybullet_data

BASE_URDF = 'tidybot_base.urdf'
PANDA_URDF = os.path.join('franka_panda', 'panda.urdf')
MOUNT_JOINT = 'panda_mount_joint'
FINGER_JOINTS = ('panda_finger_joint1', 'panda_finger_joint2')
# Open gripper, the URDF's upper limit.
FINGER_HOLD = 0.04


def urdf_dir():
    """Return the directory holding the package's ``urdf/`` files (installed share or source)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory('hmppi_ros')) / 'urdf'
        if (share / BASE_URDF).is_file():
            return share
    except Exception:  # noqa: BLE001 - no ament index (plain checkout): use the source tree
        pass
    return Path(__file__).resolve().parents[2] / 'urdf'


def base_urdf_path():
    """Return the path of the TidyBot++-like base URDF."""
    return urdf_dir() / BASE_URDF


def panda_urdf_path():
    """Return the path of the pybullet_data Panda URDF."""
    return Path(pybullet_data.getDataPath()) / PANDA_URDF


def _floats(text, n=3):
    vals = [float(v) for v in (text or '').split()]
    return vals if len(vals) == n else [0.0] * n


def _rpy_matrix(r, p, y):
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y),
                              math.sin(y))
    return [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr]]


def panda_tree(fixed_fingers=True, finger_position=FINGER_HOLD):
    """Parse the pybullet_data Panda with absolute mesh paths.

    :param fixed_fingers: weld both finger joints at ``finger_position``
    :param finger_position: finger opening per finger, m (0 to 0.04)
    :returns: the ``<robot>`` element
    """
    panda_path = panda_urdf_path()
    panda = ET.parse(panda_path).getroot()
    panda_dir = panda_path.parent
    for mesh in panda.iter('mesh'):
        name = mesh.get('filename', '')
        if name.startswith('package://'):
            name = name[len('package://'):]
        if not os.path.isabs(name):
            mesh.set('filename', str(panda_dir / name))
    if fixed_fingers:
        for joint in panda.iter('joint'):
            if joint.get('name') not in FINGER_JOINTS:
                continue
            origin = joint.find('origin')
            axis = joint.find('axis')
            xyz = _floats(origin.get('xyz'))
            rot = _rpy_matrix(*_floats(origin.get('rpy')))
            a = _floats(axis.get('xyz'))
            # The joint axis is in the joint frame, i.e. after the origin's rotation.
            xyz = [xyz[i] + finger_position * sum(rot[i][k] * a[k] for k in range(3))
                   for i in range(3)]
            joint.set('type', 'fixed')
            origin.set('xyz', ' '.join(repr(v) for v in xyz))
            for tag in ('axis', 'limit', 'mimic', 'dynamics', 'safety_controller'):
                for el in joint.findall(tag):
                    joint.remove(el)
    return panda


def panda_urdf_text(fixed_fingers=True, finger_position=FINGER_HOLD):
    """URDF text of the fixed-base Panda (see :func:`panda_tree`).

    :param fixed_fingers: weld both finger joints at ``finger_position``
    :param finger_position: finger opening per finger, m
    :returns: URDF XML string with absolute mesh paths (valid on this machine only)
    """
    return ET.tostring(panda_tree(fixed_fingers, finger_position), encoding='unicode')


def mobile_urdf_text(arm_mount=(0.0, 0.0, 0.34), fixed_fingers=True,
                     finger_position=FINGER_HOLD):
    """Build the URDF text of the Panda mounted on the base.

    :param arm_mount: ``(3,)`` position of ``panda_link0`` in ``base_link``, m (identity rotation)
    :param fixed_fingers: weld both finger joints at ``finger_position``
    :param finger_position: finger opening per finger, m
    :returns: URDF XML string with absolute mesh paths (valid on this machine only)
    """
    base = ET.parse(base_urdf_path()).getroot()
    panda = panda_tree(fixed_fingers, finger_position)
    base.set('name', 'tidybot_panda')
    for child in list(panda):
        base.append(child)
    joint = ET.SubElement(base, 'joint', name=MOUNT_JOINT, type='fixed')
    ET.SubElement(joint, 'parent', link='base_link')
    ET.SubElement(joint, 'child', link='panda_link0')
    x, y, z = (float(v) for v in arm_mount)
    ET.SubElement(joint, 'origin', xyz=f'{x!r} {y!r} {z!r}', rpy='0 0 0')
    return ET.tostring(base, encoding='unicode')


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
