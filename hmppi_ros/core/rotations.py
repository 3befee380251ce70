"""Rotation math in one place: quaternions ``x, y, z, w`` (as in ROS and PyBullet).

The numpy functions wrap :class:`scipy.spatial.transform.Rotation` where it fits (it handles
the trace-negative branches of the matrix-to-quaternion conversion and normalises its input);
this module fixes the conventions on top of it:

- quaternions are ``x, y, z, w`` (scipy's default ``scalar_first=False``), and
  :func:`matrix_to_quat` returns the one with ``w >= 0`` (``q`` and ``-q`` are the same
  rotation; a canonical sign makes outputs comparable);
- roll, pitch, yaw are fixed-axis angles, ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (ROS's ``RPY``,
  scipy's extrinsic ``'xyz'``);
- angles are wrapped to ``[-pi, pi)``.

The torch helpers are batched, for cost terms; they import torch lazily.
"""

import math

import numpy as np
from scipy.spatial.transform import Rotation


def _quat(q):
    """Return ``q`` as a float ``(..., 4)`` array, refusing zero or non-finite quaternions."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f'a quaternion has 4 values x, y, z, w; got shape {q.shape}')
    n = np.linalg.norm(q, axis=-1)
    if not np.all(np.isfinite(q)) or np.any(n < 1e-12):
        raise ValueError(f'not a rotation quaternion: {q.tolist()}')
    return q


def quat_to_matrix(q):
    """Rotation matrix of a quaternion ``x, y, z, w`` (normalised here).

    :param q: ``(4,)`` or ``(N, 4)``
    :returns: ``(3, 3)`` or ``(N, 3, 3)`` numpy array
    :raises ValueError: for a zero, non-finite or wrongly shaped quaternion
    """
    return Rotation.from_quat(_quat(q)).as_matrix()


def matrix_to_quat(r):
    """Return the unit quaternion ``x, y, z, w`` of a rotation matrix, with ``w >= 0``.

    :param r: ``(3, 3)`` or ``(N, 3, 3)`` rotation matrix (orthonormalised by scipy)
    :returns: ``(4,)`` or ``(N, 4)`` numpy array
    """
    q = Rotation.from_matrix(np.asarray(r, dtype=float)).as_quat()
    return np.where(q[..., 3:4] < 0.0, -q, q)


def rotation_angle(r_a, r_b):
    """Geodesic angle between two rotation matrices, rad in ``[0, pi]``.

    ``acos((trace(R_a^T R_b) - 1) / 2)``, clipped against round-off.

    :param r_a: ``(3, 3)``
    :param r_b: ``(3, 3)``
    :returns: float
    """
    c = (np.trace(np.asarray(r_a, dtype=float).T @ np.asarray(r_b, dtype=float)) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def quat_angle(q_a, q_b):
    """Geodesic angle between quaternions ``x, y, z, w`` (normalised here), rad in ``[0, pi]``.

    ``2 acos |<q_a, q_b>|``: the sign of either quaternion does not matter.

    :param q_a: ``(4,)`` or ``(N, 4)``
    :param q_b: ``(4,)`` or ``(N, 4)``
    :returns: float for single quaternions, else ``(N,)`` array
    """
    q_a = _quat(q_a)
    q_b = _quat(q_b)
    q_a = q_a / np.linalg.norm(q_a, axis=-1, keepdims=True)
    q_b = q_b / np.linalg.norm(q_b, axis=-1, keepdims=True)
    a = 2.0 * np.arccos(np.clip(np.abs((q_a * q_b).sum(-1)), 0.0, 1.0))
    return float(a) if np.ndim(a) == 0 else a


def rpy_to_quat(roll, pitch, yaw):
    """Quaternion ``x, y, z, w`` of fixed-axis roll, pitch, yaw (``R = Rz Ry Rx``, as in ROS).

    :param roll: about x, rad
    :param pitch: about y, rad
    :param yaw: about z, rad
    :returns: ``(4,)`` numpy array
    """
    return Rotation.from_euler('xyz', [roll, pitch, yaw]).as_quat()


def quat_to_rpy(q):
    """Fixed-axis roll, pitch, yaw of a quaternion ``x, y, z, w`` (inverse of rpy_to_quat).

    :param q: ``(4,)``
    :returns: ``(3,)`` numpy array, rad (pitch in ``[-pi/2, pi/2]``)
    """
    return Rotation.from_quat(_quat(q)).as_euler('xyz')


def yaw_to_quat(yaw):
    """Quaternion ``x, y, z, w`` of a rotation about z.

    :param yaw: angle, rad
    :returns: ``(4,)`` numpy array
    """
    return np.array([0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)])


def quat_to_yaw(q):
    """Yaw (the rotation about z of the fixed-axis roll, pitch, yaw) of a quaternion.

    :param q: ``(4,)`` quaternion ``x, y, z, w``
    :returns: float, rad in ``[-pi, pi]``
    """
    x, y, z, w = (float(v) for v in q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def wrap_angle(a):
    """Wrap angles to ``[-pi, pi)``.

    :param a: float or numpy array, rad
    :returns: numpy array (0-d for a float)
    """
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def wrap_angle_torch(a):
    """Wrap a tensor of angles to ``[-pi, pi)`` (batched, for cost terms).

    :param a: tensor of any shape, rad
    :returns: tensor of the same shape
    """
    return (a + math.pi).remainder(2.0 * math.pi) - math.pi


def rotation_angle_torch(r_a, r_b):
    """Batched geodesic angle between rotation matrices, rad in ``[0, pi]``.

    :param r_a: ``(..., 3, 3)`` tensor
    :param r_b: ``(..., 3, 3)`` tensor (broadcast against ``r_a``)
    :returns: ``(...)`` tensor
    """
    import torch
    tr = (r_a * r_b).sum((-2, -1))   # trace(R_a^T R_b) without the product
    return torch.acos(((tr - 1.0) / 2.0).clamp(-1.0, 1.0))
