"""The simulator's own rigid-body model behind core's ``DynamicsModel`` interface.

A private PyBullet DIRECT client holds the robot description's arm URDF on a fixed base (the
same file as the world, same default flags: inertias recomputed from the collision shapes,
never ``URDF_USE_INERTIA_FROM_FILE``) under the same gravity, so the controller's computed
torque uses exactly the model the simulator integrates.

PyBullet's dynamics calls want a value for every movable joint of the URDF. The description's
``held_joints`` (the Panda's fingers) are welded in the world, so here they enter at their hold
value with zero velocity and acceleration: the arm block of the full mass matrix is then the
arm's exact mass matrix (the held links ride rigidly on their parents), and the arm entries of
the inverse dynamics are the arm's torques. Every other movable joint must be an arm joint.

On the mobile robot this is the fixed-base arm model: base motion is not in it.
"""

import numpy as np
import pybullet as pb

from ..core.description import ConfigError, load_robot


class PyBulletDynamics:
    """``M(q)`` and ``C(q, qd) qd + g(q)`` of a robot description's arm from PyBullet.

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription` or a robot name
    :param gravity: gravity magnitude, m/s^2 (acts along -z of the arm's ``base_link``)
    :raises ConfigError: the URDF has a movable joint that is neither an arm joint nor held
    """

    def __init__(self, robot='fixed', gravity=9.81):
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        r = self.robot
        self._cid = pb.connect(pb.DIRECT)
        cid = self._cid
        pb.setGravity(0.0, 0.0, -float(gravity), physicsClientId=cid)
        self.gravity = float(gravity)
        self._body = pb.loadURDF(str(r.urdf_path()), useFixedBase=True, physicsClientId=cid)
        movable = []
        link_index = {}
        for j in range(pb.getNumJoints(self._body, physicsClientId=cid)):
            info = pb.getJointInfo(self._body, j, physicsClientId=cid)
            link_index[info[12].decode()] = j
            if info[2] != pb.JOINT_FIXED:
                movable.append(info[1].decode())
        extra = [n for n in movable if n not in r.joints and n not in r.held_joints]
        if extra or any(n not in movable for n in r.joints):
            raise ConfigError(f'{r.source}: movable URDF joints {movable} must be the arm '
                              f'joints {list(r.joints)} plus held_joints {list(r.held_joints)}')
        n = r.n_joints
        self.n_joints = n
        self._n_dof = len(movable)
        # Dynamics calls index the movable joints in URDF order; the arm's positions in it.
        self._arm = [movable.index(name) for name in r.joints]
        self._contiguous = self._arm == list(range(n))
        self._held = [float(r.held_joints[m]) for m in movable if m not in r.joints]
        self._full_q = [float(r.held_joints.get(m, 0.0)) for m in movable]
        self._zeros = [0.0] * self._n_dof
        self._tail_zeros = [0.0] * (self._n_dof - n)
        self._ee = link_index[r.ee_link] if r.ee_link in link_index else -1
        self._idx = np.asarray(self._arm)

    def _qf(self, q):
        """Full joint vector: arm positions, held joints at their hold values."""
        if self._contiguous:
            return [float(v) for v in q] + self._held
        out = list(self._full_q)
        for i, v in zip(self._arm, q):
            out[i] = float(v)
        return out

    def _vf(self, v):
        """Full velocity or acceleration vector: held joints zero."""
        if self._contiguous:
            return [float(x) for x in v] + self._tail_zeros
        out = list(self._zeros)
        for i, x in zip(self._arm, v):
            out[i] = float(x)
        return out

    def _arm_part(self, tau):
        return np.asarray(tau[:self.n_joints]) if self._contiguous else np.asarray(tau)[self._idx]

    def mass_matrix(self, q):
        """Return the joint-space mass matrix.

        :param q: ``(n,)`` arm joint positions, rad
        :returns: ``(n, n)`` kg*m^2
        """
        m = np.asarray(pb.calculateMassMatrix(self._body, self._qf(q), physicsClientId=self._cid))
        if self._contiguous:
            return m[:self.n_joints, :self.n_joints]
        return m[np.ix_(self._idx, self._idx)]

    def bias(self, q, qd):
        """Return ``C(q, qd) qd + g(q)``.

        :param q: ``(n,)`` joint positions, rad
        :param qd: ``(n,)`` joint velocities, rad/s
        :returns: ``(n,)`` N*m
        """
        tau = pb.calculateInverseDynamics(self._body, self._qf(q), self._vf(qd), self._zeros,
                                          physicsClientId=self._cid)
        return self._arm_part(tau)

    def inverse_dynamics(self, q, qd, qdd):
        """Return ``M qdd + C qd + g`` in one call.

        :param q: ``(n,)`` rad
        :param qd: ``(n,)`` rad/s
        :param qdd: ``(n,)`` rad/s^2
        :returns: ``(n,)`` N*m
        """
        tau = pb.calculateInverseDynamics(self._body, self._qf(q), self._vf(qd), self._vf(qdd),
                                          physicsClientId=self._cid)
        return self._arm_part(tau)

    def gravity_torque(self, q):
        """Return ``g(q)``.

        :param q: ``(n,)`` rad
        :returns: ``(n,)`` N*m
        """
        return self.bias(q, np.zeros(self.n_joints))

    def ee_jacobian(self, q):
        """Geometric Jacobian of the ``ee_link`` frame origin, in the arm base frame's axes.

        PyBullet 3.2.7 takes ``localPosition`` in the link (URDF) frame, whatever its docs say
        about the centre of mass: ``[0, 0, 0]`` matches finite differences of the link frame
        origin (checked), which is also where the world applies link wrenches.

        :param q: ``(n,)`` rad
        :returns: ``(J_linear (3, n), J_angular (3, n))``
        """
        lin, ang = pb.calculateJacobian(self._body, self._ee, [0.0, 0.0, 0.0], self._qf(q),
                                        self._zeros, self._zeros, physicsClientId=self._cid)
        return np.asarray(lin)[:, self._idx], np.asarray(ang)[:, self._idx]

    #: The Jacobian of the hand (``ee_link``), the name the force controller uses.
    hand_jacobian = ee_jacobian

    def link_masses(self):
        """Masses of the links below ``base_link`` in URDF order, as PyBullet loaded them, kg.

        :returns: ``{link: mass}``
        """
        out = {}
        for j in range(pb.getNumJoints(self._body, physicsClientId=self._cid)):
            name = pb.getJointInfo(self._body, j, physicsClientId=self._cid)[12].decode()
            out[name] = pb.getDynamicsInfo(self._body, j, physicsClientId=self._cid)[0]
        return out

    def close(self):
        """Disconnect the private PyBullet client (idempotent)."""
        if self._cid is not None:
            try:
                pb.disconnect(physicsClientId=self._cid)
            except pb.error:
                pass
            self._cid = None

    def __del__(self):
        """Release the client when garbage-collected."""
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass
