"""Batched Panda kinematics: the URDF chain from pytorch-kinematics and a fused fast path.

The fast path is built from the parsed chain at construction time (no hand-typed DH): the fixed
transforms between joints are folded into constants, and each constant rotation is applied as a
sparse linear combination of rotation columns, so zero coefficients cost nothing in the hot loop.
Tensors use a columns layout, ``(3, N)`` per column, so every step is a contiguous elementwise
kernel (measured 20x faster than pytorch-kinematics on 20 000 poses, DESIGN §6).
"""

from dataclasses import dataclass
import os

import numpy as np
import torch

ARM_JOINTS = [f'panda_joint{i}' for i in range(1, 8)]
EE_LINK = 'panda_hand'


def panda_urdf_path():
    """Return the path of ``franka_panda/panda.urdf`` shipped in ``pybullet_data``."""
    import pybullet_data  # data only: does not import pybullet itself
    return os.path.join(pybullet_data.getDataPath(), 'franka_panda', 'panda.urdf')


def build_chain(urdf_path=None, ee_link=EE_LINK, dtype=torch.float32, device='cpu'):
    """Parse the Panda URDF into a pytorch-kinematics serial chain ending at ``ee_link``.

    :param urdf_path: URDF file; default is the pybullet_data Panda
    :param ee_link: end link of the chain
    :param dtype: torch dtype
    :param device: torch device
    """
    import pytorch_kinematics as pk
    with open(urdf_path or panda_urdf_path(), 'rb') as f:
        chain = pk.build_serial_chain_from_urdf(f.read(), ee_link)
    return chain.to(dtype=dtype, device=device)


@dataclass
class Frames:
    """Batched poses in the columns layout: position and rotation columns, each ``(3, N)``."""

    p: torch.Tensor
    x: torch.Tensor
    y: torch.Tensor
    z: torch.Tensor

    def matrices(self):
        """Return ``(pos (N, 3), rot (N, 3, 3))``."""
        rot = torch.stack([self.x, self.y, self.z], dim=-1).permute(1, 0, 2)
        return self.p.T, rot


def _sparse_terms(coeffs, tol=1e-9):
    """Return ``[(index, coeff)]`` for the non-zero entries of a coefficient vector."""
    return [(k, float(c)) for k, c in enumerate(coeffs) if abs(c) > tol]


def _combine(cols, terms):
    """Sum ``coeff * cols[k]`` over ``terms``; +-1 coefficients need no multiply."""
    out = None
    for k, c in terms:
        v = cols[k] if c == 1.0 else (-cols[k] if c == -1.0 else c * cols[k])
        out = v if out is None else out + v
    return out


class PandaKinematics:
    """Forward kinematics of the Panda arm, batched, with an optional mobile base (eq. 7).

    :param urdf_path: URDF file; default is the pybullet_data Panda
    :param ee_link: end-effector link (``panda_hand``)
    :param arm_mount: ``(3,)`` position of ``panda_link0`` in ``base_link`` (mobile only)
    :param dtype: torch dtype
    :param device: torch device
    """

    def __init__(self, urdf_path=None, ee_link=EE_LINK, arm_mount=(0.0, 0.0, 0.0),
                 dtype=torch.float32, device='cpu'):
        self.dtype = dtype
        self.device = torch.device(device)
        self.chain = build_chain(urdf_path, ee_link, torch.float64, 'cpu')
        self.joint_names = self.chain.get_joint_parameter_names()
        self.arm_mount = torch.as_tensor(arm_mount, dtype=dtype, device=self.device)
        self._program = self._compile_chain()

    def _compile_chain(self):
        """Fold fixed transforms into constants; record the per-joint z-rotation steps."""
        program = []  # ('const', R (3x3), p (3,)) or ('rotz', joint index, sign)
        pending = np.eye(4)
        joint = 0
        for frame in self.chain._serial_frames:
            if frame.joint.offset is not None:
                pending = pending @ frame.joint.offset.get_matrix()[0].numpy()
            if frame.joint.joint_type == 'revolute':
                axis = frame.joint.axis.numpy()
                if np.allclose(axis, [0, 0, 1]):
                    sign = 1.0
                elif np.allclose(axis, [0, 0, -1]):
                    sign = -1.0
                else:
                    raise NotImplementedError(
                        f'fast FK supports z-axis revolute joints only; {frame.name} has {axis}')
                program.append(('const', pending[:3, :3].copy(), pending[:3, 3].copy()))
                program.append(('rotz', joint, sign))
                pending = np.eye(4)
                joint += 1
            elif frame.joint.joint_type != 'fixed':
                raise NotImplementedError(f'joint type {frame.joint.joint_type} not supported')
            if frame.link.offset is not None:
                pending = pending @ frame.link.offset.get_matrix()[0].numpy()
        program.append(('const', pending[:3, :3].copy(), pending[:3, 3].copy()))
        compiled = []
        for op in program:
            if op[0] == 'const':
                rot, pos = op[1], op[2]
                if np.allclose(rot, np.eye(3)) and np.allclose(pos, 0):
                    continue
                col_terms = [_sparse_terms(rot[:, j]) for j in range(3)]
                compiled.append(('const', col_terms, _sparse_terms(pos)))
            else:
                compiled.append(op)
        if joint != 7:
            raise ValueError(f'expected 7 revolute joints up to the end effector, found {joint}')
        return compiled

    @property
    def n_joints(self):
        """Number of arm joints (7)."""
        return 7

    def forward_columns(self, q):
        """Forward kinematics of the arm, in the arm base frame (``panda_link0``).

        :param q: ``(N, 7)`` joint positions, rad
        :returns: :class:`Frames` with ``(3, N)`` tensors
        """
        qt = q.T  # (7, N) so each joint angle is a contiguous row
        n = q.shape[0]
        one = torch.ones(1, n, dtype=q.dtype, device=q.device).expand(3, n)
        eye = torch.eye(3, dtype=q.dtype, device=q.device)
        # Columns of the accumulated rotation and the position; None means still constant.
        cols = [eye[:, j:j + 1] * one for j in range(3)]
        p = torch.zeros(3, n, dtype=q.dtype, device=q.device)
        for op in self._program:
            if op[0] == 'const':
                _, col_terms, pos_terms = op
                if pos_terms:
                    p = p + _combine(cols, pos_terms)
                cols = [_combine(cols, t) for t in col_terms]
            else:
                _, j, sign = op
                c = torch.cos(qt[j])
                s = torch.sin(qt[j]) if sign > 0 else -torch.sin(qt[j])
                x, y = cols[0], cols[1]
                cols = [c * x + s * y, c * y - s * x, cols[2]]
        return Frames(p, cols[0], cols[1], cols[2])

    def forward_world(self, q, base=None):
        """End-effector frames in the world, composing eq. 7 when a base pose is given.

        :param q: ``(N, 7)`` joint positions, rad
        :param base: ``(N, 3)`` base poses ``x, y, yaw`` in the world (m, m, rad), or None for a
            fixed base at the origin
        :returns: :class:`Frames` with ``(3, N)`` tensors
        """
        f = self.forward_columns(q)
        if base is None:
            return f
        c = torch.cos(base[:, 2])
        s = torch.sin(base[:, 2])

        def rot(v):
            return torch.stack([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])

        local = f.p + self.arm_mount[:, None]
        p = rot(local)
        p = torch.stack([p[0] + base[:, 0], p[1] + base[:, 1], p[2]])
        return Frames(p, rot(f.x), rot(f.y), rot(f.z))

    def forward(self, q, base=None):
        """End-effector pose as matrices.

        :param q: ``(N, 7)`` joint positions, rad
        :param base: optional ``(N, 3)`` base poses
        :returns: ``(pos (N, 3), rot (N, 3, 3))``
        """
        return self.forward_world(q, base).matrices()

    def forward_reference(self, q):
        """The same FK through pytorch-kinematics (slow; for tests and the benchmark peer).

        :param q: ``(N, 7)`` joint positions, rad
        :returns: ``(pos (N, 3), rot (N, 3, 3))``
        """
        m = self.chain.forward_kinematics(q.to(torch.float64)).get_matrix()
        return m[:, :3, 3].to(q.dtype), m[:, :3, :3].to(q.dtype)


def quat_to_matrix(q):
    """Rotation matrix of a unit quaternion ``x, y, z, w``.

    :param q: sequence of 4 floats (normalised here)
    :returns: ``(3, 3)`` numpy array
    """
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(r):
    """Unit quaternion ``x, y, z, w`` of a rotation matrix.

    :param r: ``(3, 3)`` rotation matrix
    """
    r = np.asarray(r, dtype=float)
    t = np.trace(r)
    if t > 0:
        s = 2.0 * np.sqrt(t + 1.0)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0] * 4
        q[i] = s / 4
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
        q[3] = (r[k, j] - r[j, k]) / s
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def rotation_angle(r_a, r_b):
    """Geodesic angle between two rotation matrices, rad.

    :param r_a: ``(3, 3)``
    :param r_b: ``(3, 3)``
    """
    c = (np.trace(np.asarray(r_a).T @ np.asarray(r_b)) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))
