"""Batched arm kinematics from a robot description: the URDF chain and a fused fast path.

:class:`ArmKinematics` reads everything from a :class:`~hmppi_ros.core.description.
RobotDescription`: the URDF, the chain from ``base_link`` to ``ee_link``, the controlled joints
(in the description's order), the held joints (folded in as constants at their hold value), the
arm mount on a mobile base and the collision spheres.

The fast path is built from the parsed chain at construction time (no hand-typed DH): the fixed
transforms between joints are folded into constants, and each constant rotation is applied as a
sparse linear combination of rotation columns, so zero coefficients cost nothing in the hot loop.
A revolute joint about any axis ``a`` becomes ``A Rz(q) A^T`` with a constant ``A`` whose third
column is ``a``; both constants fold into their neighbours, so every joint costs one z-rotation
(axes ``+-z``, as on the Panda and the iiwa, need no ``A`` at all). Prismatic joints add
``q`` times a constant direction. Tensors use a columns layout, ``(3, N)`` per column, so every
step is a contiguous elementwise kernel (measured 20x faster than pytorch-kinematics on 20 000
poses, DESIGN §6).

Collision-sphere centres ride the same recursion: a centre ``c`` on link ``L`` is the running
frame at ``L`` applied to a constant, so :meth:`ArmKinematics.points` costs one sparse
combination per sphere and stops at the last link that carries one.
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import math

import numpy as np
import torch

from .description import ConfigError, load_robot, RobotDescription
from .rotations import matrix_to_quat, quat_to_matrix, rotation_angle  # noqa: F401 re-export

__all__ = ['ArmKinematics', 'Frames', 'build_chain', 'matrix_to_quat',
           'quat_to_matrix', 'rotation_angle']


def build_chain(urdf_path=None, ee_link=None, dtype=torch.float32, device='cpu', base_link=''):
    """Parse a URDF into a pytorch-kinematics serial chain from ``base_link`` to ``ee_link``.

    :param urdf_path: URDF file; default: the ``fixed`` robot's
    :param ee_link: end link of the chain; default: the ``fixed`` robot's ``ee_link``
    :param dtype: torch dtype
    :param device: torch device
    :param base_link: first link of the chain ('' = the URDF's root link)
    """
    import pytorch_kinematics as pk
    if urdf_path is None or ee_link is None:
        fixed = load_robot('fixed')
        urdf_path = urdf_path or fixed.urdf_path()
        ee_link = ee_link or fixed.ee_link
    with open(urdf_path, 'rb') as f:
        chain = pk.build_serial_chain_from_urdf(f.read(), ee_link, base_link)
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


@dataclass
class SphereFrames:
    """The link frames that carry collision spheres, straight from one chain pass.

    Nothing is computed for them: they are the chain's intermediate frames at each run of
    spheres, kept by reference, so a fused kernel can place the spheres and measure them in one
    loop without an ``(S, 3, N)`` tensor ever being written (the obstacle term's ``compile``).
    :meth:`ArmKinematics.centres_from_frames` gives the dense centres.

    :param links: ``[(a, b, centres (b - a, 3), frame)]``: spheres ``a:b`` (arm order) sit at
        ``centres`` in ``frame`` (:class:`Frames`, ``(3, N)``, arm base frame)
    :param base: ``(N, 3)`` base poses ``x, y, yaw`` (world) or None
    :param n: number of states ``N``
    """

    links: list
    base: Optional[torch.Tensor]
    n: int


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


def _signed_combine(cols, terms):
    """Sum ``coeff * sign * tensor`` over ``terms`` of ``(tensor, sign)`` columns.

    A single +-1 term is the column itself with a new sign (no tensor operation).

    :returns: ``(tensor, sign)``
    """
    if len(terms) == 1 and terms[0][1] in (1.0, -1.0):
        col, sign = cols[terms[0][0]]
        return col, sign * terms[0][1]
    out = None
    for k, c in terms:
        col, sign = cols[k]
        out = col * (c * sign) if out is None else torch.add(out, col, alpha=c * sign)
    return out, 1.0


def _materialize(col):
    """Return a ``(tensor, sign)`` column as a tensor."""
    t, sign = col
    return t if sign > 0 else -t


def _dense(col, n):
    """Return a ``(tensor, sign)`` column as a contiguous ``(3, n)`` tensor."""
    return _materialize(col).expand(3, n).contiguous()


def _axis_frame(axis):
    """A rotation ``A`` (4x4) with ``A e_z = axis``, so ``R_axis(q) = A Rz(q) A^T``."""
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    m = np.eye(4)
    m[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    return m


def _offset(t):
    return np.eye(4) if t is None else t.get_matrix()[0].numpy()


def _resolve(robot):
    if isinstance(robot, RobotDescription):
        return robot
    if isinstance(robot, (str, Path)):
        return load_robot(str(robot))
    raise TypeError(f'expected a RobotDescription or a robot name, got {robot!r}')


class ArmKinematics:
    """Forward kinematics of a robot description's arm, batched, with its mobile base (eq. 7).

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription` or a robot name
        (``fixed``, ``mobile``, ``iiwa`` or a description path)
    :param dtype: torch dtype
    :param device: torch device
    :param arm_mount: ``(3,)`` position of the arm base in the base frame, m; default the
        description's ``arm_mount`` (used only when a base pose is given)
    :raises ConfigError: the URDF chain does not match the description's joints, or a
        collision sphere sits on a link outside the chain
    """

    def __init__(self, robot, dtype=torch.float32, device='cpu', arm_mount=None):
        self.robot = _resolve(robot)
        self.dtype = dtype
        self.device = torch.device(device)
        r = self.robot
        self.chain = build_chain(r.urdf_path(), r.ee_link, torch.float64, 'cpu', r.base_link)
        mount = r.arm_mount if arm_mount is None else arm_mount
        self.arm_mount = torch.as_tensor(tuple(float(v) for v in mount), dtype=dtype,
                                         device=self.device)
        self.joint_names = list(r.joints)
        spheres = list(r.collision_spheres)
        self._program, self._point_program, self._full_program = self._compile_chain(
            spheres)
        base_spheres = r.base.collision_spheres if r.base is not None else ()
        self._base_centers = torch.as_tensor([s.center for s in base_spheres],
                                             dtype=dtype, device=self.device).reshape(-1, 3)
        self.sphere_links = [s.link for s in spheres] + [s.link for s in base_spheres]
        self.sphere_radii = torch.as_tensor([s.radius for s in spheres + list(base_spheres)],
                                            dtype=dtype, device=self.device)

    def _compile_chain(self, spheres):
        """Fold fixed transforms into constants; record one z-rotation step per joint.

        :returns: ``(ee program, point program)``; the second computes sphere centres
        """
        r = self.robot
        src = r.source or r.name
        program = []  # ('const', R, p) | ('rotz', j, sign) | ('slide', j, dir) | ('pt', k, c)
        pending = np.eye(4)
        order = []
        pending_spheres = {i: s for i, s in enumerate(spheres)}
        for frame in self.chain._serial_frames:
            joint = frame.joint
            # pytorch-kinematics composes link offset @ joint offset, then the joint motion.
            pending = pending @ _offset(frame.link.offset) @ _offset(joint.offset)
            kind = joint.joint_type
            if kind != 'fixed':
                name = joint.name
                axis = joint.axis.numpy().astype(float)
                if name in r.held_joints:
                    value = r.held_joints[name]
                    motion = np.eye(4)
                    if kind == 'revolute':
                        a = _axis_frame(axis)
                        c, s = np.cos(value), np.sin(value)
                        rz = np.eye(4)
                        rz[:2, :2] = [[c, -s], [s, c]]
                        motion = a @ rz @ a.T
                    else:
                        motion[:3, 3] = value * axis
                    pending = pending @ motion
                elif name not in r.joints:
                    raise ConfigError(f'{src}: URDF joint {name!r} between {r.base_link} and '
                                      f'{r.ee_link} is neither in joints nor in held_joints')
                else:
                    j = r.joints.index(name)
                    order.append(name)
                    if kind == 'revolute':
                        if np.allclose(axis, [0, 0, 1]):
                            program.append(('const', pending))
                            program.append(('rotz', j, 1.0))
                            pending = np.eye(4)
                        elif np.allclose(axis, [0, 0, -1]):
                            program.append(('const', pending))
                            program.append(('rotz', j, -1.0))
                            pending = np.eye(4)
                        else:
                            a = _axis_frame(axis)
                            program.append(('const', pending @ a))
                            program.append(('rotz', j, 1.0))
                            pending = a.T.copy()
                    elif kind == 'prismatic':
                        program.append(('const', pending))
                        program.append(('slide', j, axis / np.linalg.norm(axis)))
                        pending = np.eye(4)
                    else:
                        raise ConfigError(f'{src}: joint {name!r}: type {kind} not supported')
            # Sphere centres on this link: the running frame applied to pending @ centre.
            for i in [i for i, s in pending_spheres.items() if s.link == frame.link.name]:
                c = pending[:3, :3] @ np.asarray(pending_spheres.pop(i).center) + pending[:3, 3]
                program.append(('pt', i, c))
        program.append(('const', pending))
        if order != list(r.joints):
            raise ConfigError(f'{src}: the URDF chain {r.base_link} -> {r.ee_link} moves '
                              f'{order}, not the description\'s joints {list(r.joints)}')
        if pending_spheres:
            links = sorted({s.link for s in pending_spheres.values()})
            raise ConfigError(f'{src}: collision spheres on links {links} outside the chain '
                              f'{r.base_link} -> {r.ee_link}')
        compiled = []
        for op in program:
            if op[0] == 'const':
                m = op[1]
                rot, pos = m[:3, :3], m[:3, 3]
                if np.allclose(rot, np.eye(3)) and np.allclose(pos, 0):
                    continue
                compiled.append(('const', [_sparse_terms(rot[:, j]) for j in range(3)],
                                 _sparse_terms(pos)))
            elif op[0] in ('slide', 'pt'):
                compiled.append((op[0], op[1], _sparse_terms(op[2])))
            else:
                compiled.append(op)
        ee = [op for op in compiled if op[0] != 'pt']
        # The same steps with dense 4x4 constants, for the one-configuration numpy pass of
        # sphere_jacobian (a matmul per constant instead of a dozen 3-vector operations).
        self._dense_program, self._sphere_after = self._dense_points(program, len(spheres))
        grouped = self._group_points(compiled)
        last = max((k for k, op in enumerate(grouped) if op[0] == 'pts'), default=-1)
        return ee, grouped[:last + 1], grouped

    def _dense_points(self, program, n_spheres):
        """The dense program of :meth:`sphere_jacobian`, and which joints move each sphere.

        Identity constants are dropped and each run of sphere centres on one frame becomes
        ``('pts', a, b, C (b - a, 3))``.

        :returns: ``(program, after)``; ``after`` is ``(S_arm, n_joints, 1)``, 1.0 where the
            sphere's link comes after the joint along the chain
        """
        dense = []
        after = np.zeros((n_spheres, self.robot.n_joints, 1))
        seen = []
        for op in program:
            if op[0] == 'const' and np.allclose(op[1], np.eye(4)):
                continue
            if op[0] in ('rotz', 'slide'):
                seen.append(op[1])
            if op[0] != 'pt':
                dense.append(op)
                continue
            _, k, c = op
            after[k, seen] = 1.0
            prev = dense[-1] if dense else None
            if prev is not None and prev[0] == 'pts' and prev[2] == k:
                dense[-1] = ('pts', prev[1], k + 1, np.vstack([prev[3], c]))
            else:
                dense.append(('pts', k, k + 1, np.asarray(c, dtype=float)[None]))
        return dense, after

    def _group_points(self, compiled):
        """Merge runs of sphere-centre ops on one frame into ``('pts', a, b, C)`` ops.

        ``C`` is the ``(b - a, 3)`` matrix of the centres in that frame, so the run becomes
        one ``addmm`` into rows ``a:b`` of the output buffer instead of a few column
        multiply-adds per sphere (spheres are listed link by link along the chain, so a link's
        spheres are one contiguous run).
        """
        out = []
        for op in compiled:
            if op[0] != 'pt':
                out.append(op)
                continue
            _, k, terms = op
            row = [0.0, 0.0, 0.0]
            for j, c in terms:
                row[j] = c
            prev = out[-1] if out else None
            if prev is not None and prev[0] == 'pts' and prev[2] == k:
                out[-1] = ('pts', prev[1], k + 1, prev[3] + [row])
            else:
                out.append(('pts', k, k + 1, [row]))
        # ('pts', a, b, centres as a torch constant, the same as float64 numpy)
        return [op if op[0] != 'pts' else
                (op[0], op[1], op[2], torch.as_tensor(op[3], dtype=self.dtype,
                                                      device=self.device),
                 np.asarray(op[3], dtype=float))
                for op in out]

    @property
    def n_joints(self):
        """Number of controlled arm joints."""
        return self.robot.n_joints

    @property
    def n_spheres(self):
        """Number of collision spheres :meth:`points` returns (arm, then base)."""
        return len(self.sphere_links)

    def sphere_jacobian(self, q):
        """Arm sphere centres and their Jacobian at one configuration (numpy, float64).

        Runs the compiled point program once on 3-vectors and records each moving joint's
        origin ``o_j`` and axis ``a_j`` as it passes them; a sphere centre ``c`` after joint
        ``j`` moves with ``dc/dq_j = a_j x (c - o_j)`` (revolute) or ``a_j`` (prismatic). About
        a hundred small numpy operations: far cheaper than a batched torch pass, whose cost
        at the controller's sizes is per-op overhead (the linearised obstacle term).

        :param q: ``(n_joints,)`` joint positions, rad
        :returns: ``(centres (S_arm, 3), jacobian (S_arm, 3, n_joints))`` in the arm base
            frame, m and m/rad
        """
        q = [float(v) for v in q]
        n = self.robot.n_joints
        t = np.eye(4)
        origins = np.zeros((n, 3))
        axes = np.zeros((n, 3))
        revolute = np.zeros((n, 1), dtype=bool)
        centres = np.zeros((len(self.robot.collision_spheres), 3))
        for op in self._dense_program:
            tag = op[0]
            if tag == 'const':
                t = t @ op[1]
            elif tag == 'rotz':
                _, j, sign = op
                origins[j], axes[j], revolute[j] = t[:3, 3], sign * t[:3, 2], True
                c, sn = math.cos(q[j]), sign * math.sin(q[j])
                x, y = t[:3, 0].copy(), t[:3, 1].copy()
                t[:3, 0] = c * x + sn * y
                t[:3, 1] = c * y - sn * x
            elif tag == 'slide':
                _, j, direction = op
                axes[j] = t[:3, :3] @ (direction / np.linalg.norm(direction))
                t[:3, 3] += q[j] * axes[j]
            else:
                _, a, b, local = op
                centres[a:b] = local @ t[:3, :3].T + t[:3, 3]
        # dc/dq_j = a_j x (c - o_j) (revolute) or a_j (prismatic), zero before the joint
        lx, ly, lz = (centres[:, None, k] - origins[None, :, k] for k in range(3))  # (S, n)
        ax, ay, az = axes[:, 0], axes[:, 1], axes[:, 2]
        rot = np.stack([ay * lz - az * ly, az * lx - ax * lz, ax * ly - ay * lx], -1)
        moved = np.where(revolute, rot, axes)                              # (S, n, 3)
        jac = (moved * self._sphere_after).transpose(0, 2, 1)             # (S, 3, n)
        return centres, np.ascontiguousarray(jac)

    def _run(self, q, program, frames=None):
        """Run a compiled program; each run of spheres appends its frame to ``frames``.

        The rotation columns are carried as ``(tensor, sign)``: a signed permutation of the
        columns (the twist between most joints) costs no tensor operation, and the columns stay
        ``(3, 1)`` constants until the first joint moves them. A z-rotation is
        ``x' = c x + s y``, ``y' = c y - s x`` in two ``mul`` + two ``addcmul`` kernels (the
        signs folded into the ``addcmul``), a constant offset one ``add`` per non-zero entry,
        and ``cos`` / ``sin`` run once on all joints.

        :returns: ``(p (3, N), [x, y, z])``
        """
        qt = q.T  # (n_joints, N) so each joint angle is a contiguous row
        n = q.shape[0]
        eye = torch.eye(3, dtype=q.dtype, device=q.device)
        cols = [(eye[:, j:j + 1], 1.0) for j in range(3)]
        p = None                    # zero until a constant or a slide moves it
        own = False                 # p is a (3, N) tensor of this call that nothing else holds
        trig = None                 # (cos, sin) of every joint, (n_joints, N), at the first joint
        for op in program:
            tag = op[0]
            if tag == 'const':
                _, col_terms, pos_terms = op
                for k, c in pos_terms:
                    col, sign = cols[k]
                    if p is None:
                        p = col * (c * sign)
                    elif own:
                        p.add_(col, alpha=c * sign)
                    else:
                        p = torch.add(p, col, alpha=c * sign)
                    own = p.shape[-1] == n and n > 1
                cols = [_signed_combine(cols, t) for t in col_terms]
            elif tag == 'rotz':
                _, j, sign = op
                if trig is None:
                    trig = (torch.cos(qt), torch.sin(qt))
                c, s = trig[0][j], trig[1][j]
                (x, sx), (y, sy) = cols[0], cols[1]
                # x' = c x + s y and y' = c y - s x with x = sx X, y = sy Y, s -> sign * s:
                # x' = sx (c X + r s Y), y' = sy (c Y - r s X), r = sign * sx * sy
                r = sign * sx * sy
                cols = [((x * c).addcmul_(s, y, value=r), sx),
                        ((y * c).addcmul_(s, x, value=-r), sy), cols[2]]
            elif tag == 'slide':
                d = _materialize(_signed_combine(cols, op[2]))
                p = qt[op[1]] * d if p is None else torch.addcmul(p, qt[op[1]], d)
                own = p.shape[-1] == n and n > 1
            elif frames is not None:
                _, a, b, centers, _ = op
                frame = [_dense(c, n) for c in cols]
                pos = q.new_zeros(3, n) if p is None else p.expand(3, n).contiguous()
                own = False                             # the frame holds p now
                frames.append((a, b, centers, Frames(pos, *frame)))
        p = q.new_zeros(3, n) if p is None else p.expand(3, n)
        return p, [_materialize(c).expand(3, n) for c in cols]

    def forward_columns(self, q):
        """Forward kinematics of the arm to ``ee_link``, in the arm base frame (``base_link``).

        :param q: ``(N, n_joints)`` joint positions (rad, m for prismatic joints)
        :returns: :class:`Frames` with ``(3, N)`` tensors
        """
        p, cols = self._run(q, self._program)
        return Frames(p, cols[0], cols[1], cols[2])

    def forward_world(self, q, base=None):
        """End-effector frames in the world, composing eq. 7 when a base pose is given.

        :param q: ``(N, n_joints)`` joint positions, rad
        :param base: ``(N, 3)`` base poses ``x, y, yaw`` in the world (m, m, rad), or None for
            the arm base at the world origin (a fixed base)
        :returns: :class:`Frames` with ``(3, N)`` tensors
        """
        return self._in_world(self.forward_columns(q), base)

    def _in_world(self, f, base):
        """Arm-base frames to the world: eq. 7 with the planar base pose (None: unchanged)."""
        if base is None:
            return f
        rot, shift = self._planar(base)
        local = f.p + self.arm_mount[:, None]
        return Frames(shift(rot(local)), rot(f.x), rot(f.y), rot(f.z))

    @staticmethod
    def _planar(base):
        c = torch.cos(base[:, 2])
        s = torch.sin(base[:, 2])

        def rot(v):
            return torch.stack([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])

        def shift(v):
            return torch.stack([v[0] + base[:, 0], v[1] + base[:, 1], v[2]])

        return rot, shift

    def forward(self, q, base=None):
        """End-effector pose as matrices.

        :param q: ``(N, n_joints)`` joint positions, rad
        :param base: optional ``(N, 3)`` base poses
        :returns: ``(pos (N, 3), rot (N, 3, 3))``
        """
        return self.forward_world(q, base).matrices()

    def points(self, q, base=None):
        """World positions of the collision-sphere centres (arm spheres, then base spheres).

        Order and radii: :attr:`sphere_links`, :attr:`sphere_radii` (``(S,)``, m).

        :param q: ``(N, n_joints)`` joint positions, rad
        :param base: ``(N, 3)`` base poses ``x, y, yaw`` (mobile); None puts the base (or the
            fixed arm base) at the world origin
        :returns: ``(N, S, 3)`` tensor, m
        """
        links = []
        self._run(q, self._point_program, links)
        return self.centres_from_frames(SphereFrames(links, base, q.shape[0])).permute(2, 0, 1)

    def _sphere_points(self, arm, base):
        """Arm sphere centres ``(S_arm, 3, N)`` (arm base frame) to ``(S, 3, N)``.

        Adds the base spheres on a mobile robot, and places everything with the planar base
        pose when one is given (else the base frame, the world for a fixed base).
        """
        n = arm.shape[-1]
        if self.robot.base is None:
            return arm
        arm = arm + self.arm_mount.to(arm.dtype)[None, :, None]
        base_pts = self._base_centers.to(arm.dtype)[:, :, None].expand(-1, -1, n)
        local = torch.cat([arm, base_pts], dim=0)                          # (S, 3, N)
        if base is None:
            return local
        c = torch.cos(base[:, 2])
        s = torch.sin(base[:, 2])
        x = c * local[:, 0] - s * local[:, 1] + base[:, 0]
        y = s * local[:, 0] + c * local[:, 1] + base[:, 1]
        return torch.stack([x, y, local[:, 2]], dim=1)

    def forward_world_with_frames(self, q, base=None):
        """End-effector frames in the world and the sphere-carrying link frames, one pass.

        :param q: ``(N, n_joints)`` joint positions, rad
        :param base: ``(N, 3)`` base poses ``x, y, yaw`` or None
        :returns: ``(frames, sphere_frames)``: :class:`Frames` ``(3, N)`` in the world and
            :class:`SphereFrames` (arm base frame, with ``base``)
        """
        links = []
        p, cols = self._run(q, self._full_program, links)
        return (self._in_world(Frames(p, cols[0], cols[1], cols[2]), base),
                SphereFrames(links, base, q.shape[0]))

    def centres_from_frames(self, spheres):
        """Dense sphere centres from :meth:`forward_world_with_frames`'s link frames.

        :param spheres: :class:`SphereFrames`
        :returns: ``(S, 3, N)`` centres (arm, then base spheres), world, m
        """
        n = spheres.n
        like = spheres.links[0][3].p if spheres.links else self.arm_mount    # dtype, device
        arm = like.new_empty(len(self.robot.collision_spheres), 3, n)
        for a, b, centers, f in spheres.links:
            frame = torch.stack([f.x, f.y, f.z]).view(3, 3 * n)
            torch.addmm(f.p.reshape(1, 3 * n), centers.to(f.p.dtype), frame,
                        out=arm[a:b].view(b - a, 3 * n))
        return self._sphere_points(arm, spheres.base)

    def forward_reference(self, q):
        """The same FK through pytorch-kinematics (slow; for tests and the benchmark peer).

        :param q: ``(N, n_joints)`` joint positions, rad
        :returns: ``(pos (N, 3), rot (N, 3, 3))``
        """
        m = self.chain.forward_kinematics(self._chain_input(q)).get_matrix()
        return m[:, :3, 3].to(q.dtype), m[:, :3, :3].to(q.dtype)

    def link_poses_reference(self, q):
        """Every chain link's pose through pytorch-kinematics (tests).

        :param q: ``(N, n_joints)`` joint positions, rad
        :returns: ``{link: (pos (N, 3), rot (N, 3, 3))}`` in the arm base frame
        """
        out = self.chain.forward_kinematics(self._chain_input(q), end_only=False)
        return {k: (v.get_matrix()[:, :3, 3].to(q.dtype), v.get_matrix()[:, :3, :3].to(q.dtype))
                for k, v in out.items()}

    def _chain_input(self, q):
        """Joint vector in the chain's order, held joints at their hold values (float64)."""
        names = self.chain.get_joint_parameter_names()
        q = q.to(torch.float64)
        cols = []
        for name in names:
            if name in self.robot.held_joints:
                cols.append(torch.full_like(q[:, 0], self.robot.held_joints[name]))
            else:
                cols.append(q[:, self.robot.joints.index(name)])
        return torch.stack(cols, dim=1)
