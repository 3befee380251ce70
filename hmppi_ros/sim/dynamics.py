"""The simulator's own rigid-body model behind core's ``DynamicsModel`` interface.

A private PyBullet DIRECT client holds the same fixed-base pybullet_data Panda as the world
(same file, same default flags: inertias recomputed from the collision meshes, never
``URDF_USE_INERTIA_FROM_FILE``) under the same gravity, so the controller's computed torque uses
exactly the model the simulator integrates. PyBullet's dynamics calls want all 9 movable joints;
the fingers are held in the world, so they enter at their hold position with zero velocity and
acceleration, and the 7x7 arm block of the 9x9 mass matrix is the arm's exact mass matrix (the
fingers ride rigidly on the hand).

On the mobile robot this is the fixed-base arm model: base motion is not in it.
"""

import numpy as np
import pybullet as pb

from .assets import FINGER_HOLD, FINGER_JOINTS, panda_urdf_path

ARM_JOINTS = tuple(f'panda_joint{i}' for i in range(1, 8))
HAND_LINK = 'panda_hand'


class PyBulletDynamics:
    """``M(q)`` and ``C(q, qd) qd + g(q)`` of the Panda arm from PyBullet.

    :param gravity: gravity magnitude, m/s^2 (acts along -z of ``panda_link0``)
    :param finger_position: finger joint positions used in the 9-vectors, m
    """

    def __init__(self, gravity=9.81, finger_position=FINGER_HOLD):
        self._cid = pb.connect(pb.DIRECT)
        cid = self._cid
        pb.setGravity(0.0, 0.0, -float(gravity), physicsClientId=cid)
        self.gravity = float(gravity)
        self._body = pb.loadURDF(str(panda_urdf_path()), useFixedBase=True,
                                 physicsClientId=cid)
        index = {}
        link_index = {}
        for j in range(pb.getNumJoints(self._body, physicsClientId=cid)):
            info = pb.getJointInfo(self._body, j, physicsClientId=cid)
            index[info[1].decode()] = (j, info[2])
            link_index[info[12].decode()] = j
        # Dynamics calls index the movable joints in joint order: arm 0..6, fingers 7, 8.
        movable = [name for name, (j, kind) in sorted(index.items(), key=lambda kv: kv[1][0])
                   if kind != pb.JOINT_FIXED]
        if movable != list(ARM_JOINTS + FINGER_JOINTS):
            raise RuntimeError(f'unexpected Panda joints {movable}')
        self._hand = link_index[HAND_LINK]
        self._fingers = [float(finger_position)] * 2
        self._zeros9 = [0.0] * 9

    def _q9(self, q):
        return [float(v) for v in q] + self._fingers

    @staticmethod
    def _v9(v):
        return [float(x) for x in v] + [0.0, 0.0]

    def mass_matrix(self, q):
        """Return the joint-space mass matrix.

        :param q: ``(7,)`` joint positions, rad
        :returns: ``(7, 7)`` kg*m^2
        """
        m = pb.calculateMassMatrix(self._body, self._q9(q), physicsClientId=self._cid)
        return np.asarray(m)[:7, :7]

    def bias(self, q, qd):
        """Return ``C(q, qd) qd + g(q)``.

        :param q: ``(7,)`` joint positions, rad
        :param qd: ``(7,)`` joint velocities, rad/s
        :returns: ``(7,)`` N*m
        """
        tau = pb.calculateInverseDynamics(self._body, self._q9(q), self._v9(qd), self._zeros9,
                                          physicsClientId=self._cid)
        return np.asarray(tau[:7])

    def inverse_dynamics(self, q, qd, qdd):
        """Return ``M qdd + C qd + g`` in one call.

        :param q: ``(7,)`` rad
        :param qd: ``(7,)`` rad/s
        :param qdd: ``(7,)`` rad/s^2
        :returns: ``(7,)`` N*m
        """
        tau = pb.calculateInverseDynamics(self._body, self._q9(q), self._v9(qd), self._v9(qdd),
                                          physicsClientId=self._cid)
        return np.asarray(tau[:7])

    def gravity_torque(self, q):
        """Return ``g(q)``.

        :param q: ``(7,)`` rad
        :returns: ``(7,)`` N*m
        """
        return self.bias(q, np.zeros(7))

    def hand_jacobian(self, q):
        """Geometric Jacobian of the ``panda_hand`` frame origin, in ``panda_link0`` axes.

        PyBullet 3.2.7 takes ``localPosition`` in the link (URDF) frame, whatever its docs say
        about the centre of mass: ``[0, 0, 0]`` matches finite differences of the link frame
        origin (checked), which is also where the world applies link wrenches.

        :param q: ``(7,)`` rad
        :returns: ``(J_linear (3, 7), J_angular (3, 7))``
        """
        lin, ang = pb.calculateJacobian(self._body, self._hand, [0.0, 0.0, 0.0], self._q9(q),
                                        self._zeros9, self._zeros9, physicsClientId=self._cid)
        return np.asarray(lin)[:, :7], np.asarray(ang)[:, :7]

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
