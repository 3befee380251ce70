"""The PyBullet world: a torque-controlled arm from a robot description, fixed or on a base.

One interface for every robot description (``cfg.robot``: ``fixed``, ``mobile``, ``iiwa``, ...;
docs/ARCHITECTURE.md, "Simulation")::

    world = World(cfg)                        # DIRECT unless cfg.gui and a display exists
    world.step(tau (n,), base_twist (3,)|None)
    world.state() -> RobotState; world.ee_pose() -> (pos (3,), quat_xyzw (4,))

with ``n`` the description's arm joints. Torque control as DESIGN §4 asks: the default joint
motors are disabled once (VELOCITY_CONTROL with zero force), TORQUE_CONTROL is applied every
step (it lasts one step), torques are clipped to the description's ``tau_max`` here because
PyBullet enforces none, and the description's ``held_joints`` are welded (the Panda's fingers
open at 0.04 m, :mod:`~hmppi_ros.sim.assets`), which is exactly the held case the dynamics
model computes.

Frames: on a fixed base the description's ``base_link`` is the world origin. On a mobile robot
the base's ``link`` lies on the ground at the base centre, starting at ``initial_base`` (origin,
facing +x), and the arm's ``base_link`` sits at ``arm_mount`` in it, so the hand pose is eq. 7's
``T_base^w T_mount FK(q)`` (core ``ArmKinematics(robot)``). The base is a swerve base: its
steer and wheel joints are found in its URDF at the description's wheel positions.

PyBullet reports a free base by its centre-of-mass frame; :meth:`World.base_pose` converts to
the ``base_link`` frame, which is what ``state().base`` and odometry use.
"""

import logging
import math
import os

import numpy as np
import pybullet as pb
import pybullet_data

from . import wheels as wh
from . import contact as ct
from .assets import robot_urdf_text, swerve_joints, write_temp_urdf
from .dynamics import PyBulletDynamics
from .obstacles import CollisionMonitor, Obstacles
from .wrench import WrenchSchedule
from ..core.config import complete, ConfigError, SimConfig
from ..core.types import RobotState
from ..core.world import load_world, resolve_world

log = logging.getLogger(__name__)

# Base drive settings that track the commanded twist (DESIGN §6): a soft steer servo and a wheel
# velocity motor far stronger than the friction limit, so traction, not the motor, limits.
STEER_GAIN = 0.5
STEER_FORCE = 50.0
WHEEL_FORCE = 20.0
# Rubber on floor. Rolling and spinning friction stay 0: each would add a constraint row per
# wheel to every step, and the steer servos already hold the wheels' heading.
WHEEL_FRICTION = 1.0
GROUND_FRICTION = 1.0
# Sequential-impulse iterations. The arm has no constraint rows (torque control, welded
# held joints); only the wheel contacts and servos use the solver, and 10 iterations track the
# base commands as well as PyBullet's 50 while cutting the mobile step by about a quarter.
SOLVER_ITERATIONS = 10
STEER_INERTIA = [5e-4, 5e-4, 5e-4]

# Steer error below which a wheel counts as facing its target, rad (cos = 0.99995).
ALIGNED_TOLERANCE = 0.01
# Largest d_i dt / M_ii of a plain joint damping d applied explicitly each physics step. The
# iiwa's flange has M_77 = 6e-4 kg*m^2: 2 N*m*s/rad at 1 kHz is 3.3 there and the joint spins
# up within 50 ms (measured); the Panda's wrist (M_77 = 0.0045) keeps its 2 N*m*s/rad.
DAMPING_MARGIN = 0.5


def display_available():
    """Return True when an X11 or Wayland display is set (the PyBullet GUI needs one)."""
    return bool(os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY'))


def _yaw_quat(yaw):
    return [0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)]


class World:
    """A robot description's arm under torque control in PyBullet, fixed or mobile.

    :param cfg: :class:`~hmppi_ros.core.config.SimConfig`; default config if None. Fields left
        empty (``initial_q``, ``arm_mount``, ``push.link``) are filled from the robot
        description (:func:`~hmppi_ros.core.config.complete`).
    :raises ConfigError: an unknown robot, or a description that does not match its URDF
    """

    def __init__(self, cfg=None):
        self.cfg = cfg if cfg is not None else SimConfig()
        cfg = self.cfg
        self.robot = complete(cfg, 'SimConfig')
        self.mobile = self.robot.mobile
        self.n_joints = self.robot.n_joints
        self._tau_list = [float(v) for v in self.robot.tau_max]
        # Copies: reset() restores what the world was built with, whatever cfg becomes.
        self._q0 = [float(v) for v in cfg.initial_q]
        self._base0 = [float(v) for v in cfg.initial_base]
        self.dt = 1.0 / float(cfg.physics_rate)
        self.gui = bool(cfg.gui) and display_available()
        if cfg.gui and not self.gui:
            log.warning('gui requested but no display is set: running headless (DIRECT)')
        self._cid = pb.connect(pb.GUI if self.gui else pb.DIRECT)
        cid = self._cid
        if self.gui:
            pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=cid)
        pb.setTimeStep(self.dt, physicsClientId=cid)
        pb.setPhysicsEngineParameter(numSubSteps=0, numSolverIterations=SOLVER_ITERATIONS,
                                     physicsClientId=cid)
        pb.setGravity(0.0, 0.0, -float(cfg.gravity), physicsClientId=cid)
        self._plane = pb.loadURDF(os.path.join(pybullet_data.getDataPath(), 'plane.urdf'),
                                  physicsClientId=cid)
        pb.changeDynamics(self._plane, -1, lateralFriction=GROUND_FRICTION, physicsClientId=cid)
        self.body = self._load_robot()
        self._index_joints()
        self._set_damping()
        if self.mobile:
            for j in self._wheel:
                pb.changeDynamics(self.body, j, lateralFriction=WHEEL_FRICTION,
                                  rollingFriction=0.0, spinningFriction=0.0,
                                  physicsClientId=cid)
            # The steer forks have no collision shape, so PyBullet gives them zero inertia;
            # use the URDF's small tensor instead.
            for j in self._steer:
                pb.changeDynamics(self.body, j, localInertiaDiagonal=STEER_INERTIA,
                                  physicsClientId=cid)
        # PyBullet reports the base link by its inertial frame; keep the offset to convert.
        info = pb.getDynamicsInfo(self.body, -1, physicsClientId=cid)
        self._base_inertial = (np.asarray(info[3]), info[4])
        self._put_initial_state()
        self.wrenches = WrenchSchedule(self.dt, self.link_names)
        self._dynamics = None
        #: wrist sensor and tool contact (:class:`~hmppi_ros.sim.contact.ContactSensor`),
        #: made by the first :meth:`add_task_table`
        self.contact = None
        self._tables = []
        #: the world file's static bodies (:class:`~hmppi_ros.sim.obstacles.Obstacles`) and
        #: their per-step collision statistics (:class:`~hmppi_ros.sim.obstacles.
        #: CollisionMonitor`, updated by :meth:`step`); None without a world file
        self.obstacles = None
        self.collisions = None
        self._reset_counters()
        if cfg.world_file:
            self.set_obstacles(load_world(resolve_world(cfg.world_file)))

    # ---------------------------------------------------------------------------------------
    # Loading.

    def _load_robot(self):
        text = robot_urdf_text(self.robot, self.cfg.arm_mount)
        #: The URDF text loaded (absolute mesh paths: valid on this machine only).
        self.urdf_text = text
        path = write_temp_urdf(text, prefix=f'hmppi_{self.robot.name}_')
        try:
            # Default flags: PyBullet recomputes the inertias from the collision meshes
            # (never URDF_USE_INERTIA_FROM_FILE, DESIGN §4), as the dynamics model does.
            return pb.loadURDF(path, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0],
                               useFixedBase=not self.mobile, physicsClientId=self._cid)
        finally:
            os.remove(path)  # PyBullet reads the file and its meshes at load time

    def _index_joints(self):
        cid = self._cid
        joints = {}
        names = [pb.getBodyInfo(self.body, physicsClientId=cid)[0].decode()]
        self._link_index = {names[0]: -1}
        for j in range(pb.getNumJoints(self.body, physicsClientId=cid)):
            info = pb.getJointInfo(self.body, j, physicsClientId=cid)
            joints[info[1].decode()] = j
            link = info[12].decode()
            names.append(link)
            self._link_index[link] = j
        self._link_names = names
        self._joint_index = joints
        r = self.robot
        missing = [n for n in r.joints if n not in joints] + [
            n for n in (r.ee_link, r.ft_link) if n not in self._link_index]
        if missing:
            raise ConfigError(f'{r.source}: {missing} not in the loaded URDF')
        self._arm = [joints[n] for n in r.joints]
        self._hand = self._link_index[r.ee_link]
        self._ft = self._link_index[r.ft_link]
        if self.mobile:
            self._swerve = wh.Swerve(r.base)
            steer, wheel = swerve_joints(r)
            self._steer = [joints[n] for n in steer]
            self._wheel = [joints[n] for n in wheel]
            for j in self._steer:
                info = pb.getJointInfo(self.body, j, physicsClientId=cid)
                if info[8] < info[9] and (info[8] > -wh.STEER_LIMIT or info[9] < wh.STEER_LIMIT):
                    raise ConfigError(f'{r.base.urdf}: steer joint {info[1].decode()} limits '
                                      f'[{info[8]}, {info[9]}] must include '
                                      f'+-{wh.STEER_LIMIT} rad')

    def _set_damping(self):
        """Apply the configured damping; PyBullet's own default (0.04) would slow motion ~7 %/s."""
        cid = self._cid
        ld = float(self.cfg.link_damping)
        for link in range(-1, pb.getNumJoints(self.body, physicsClientId=cid)):
            pb.changeDynamics(self.body, link, linearDamping=ld, angularDamping=ld,
                              physicsClientId=cid)
        for j in self._arm:
            pb.changeDynamics(self.body, j, jointDamping=float(self.cfg.joint_damping),
                              physicsClientId=cid)

    def _put_initial_state(self):
        cid = self._cid
        for j, v in zip(self._arm, self._q0):
            pb.resetJointState(self.body, j, v, 0.0, physicsClientId=cid)
        if self.mobile:
            self.set_base_pose(*self._base0)
            for j in self._steer + self._wheel:
                pb.resetJointState(self.body, j, 0.0, 0.0, physicsClientId=cid)
        self._init_motors()

    def _init_motors(self):
        cid = self._cid
        body = self.body
        # Disable the default velocity motors once, else they fight every torque command.
        pb.setJointMotorControlArray(body, self._arm, pb.VELOCITY_CONTROL,
                                     forces=[0.0] * self.n_joints, physicsClientId=cid)
        if self.mobile:
            w = len(self._steer)
            self._twist = np.zeros(3)
            self._twist_in = None
            self._steer_target = np.zeros(w)
            self._wheel_speed = np.zeros(w)
            self._aligned = True
            self._send_steer()
            self._send_wheels(np.zeros(w))

    def _reset_counters(self):
        self._steps = 0
        self._applied = [0.0] * self.n_joints
        self.clip_count = 0
        self.clip_counts = np.zeros(self.n_joints, dtype=int)
        self.twist_clip_count = 0

    # ---------------------------------------------------------------------------------------
    # Properties.

    @property
    def time(self):
        """Simulation time, s (whole steps times dt)."""
        return self._steps * self.dt

    @property
    def steps(self):
        """Number of physics steps taken since load or reset."""
        return self._steps

    @property
    def applied_torque(self):
        """Torques applied on the last step, after clipping, ``(n,)`` N*m."""
        return np.array(self._applied)

    @property
    def link_names(self):
        """Names of every link of the robot, the base link first."""
        return list(self._link_names)

    @property
    def joint_names(self):
        """The arm joint names, in the robot description's order."""
        return list(self.robot.joints)

    @property
    def tau_max(self):
        """Torque limits the world clips to, ``(n,)`` N*m (the description's)."""
        return np.array(self._tau_list)

    @property
    def ee_link(self):
        """Name of the end-effector link (goals, ``ee_pose``)."""
        return self.robot.ee_link

    @property
    def ft_link(self):
        """Name of the wrist force/torque sensor link (the joint into it carries the sensor)."""
        return self.robot.ft_link

    @property
    def client_id(self):
        """PyBullet physics client id of this world (for debugging tools)."""
        return self._cid

    # ---------------------------------------------------------------------------------------
    # Stepping.

    def step(self, tau, base_twist=None):
        """Advance one physics step of ``dt`` under joint torques.

        :param tau: ``(n,)`` arm joint torques, N*m; clipped to the description's ``tau_max``
        :param base_twist: ``(3,)`` ``vx, vy, w`` in the base frame (mobile only), clipped to
            the base's ``max_velocity``; None keeps the last commanded twist (ignored on a
            fixed base)
        :raises ValueError: if ``tau`` is not n finite numbers or ``base_twist`` not 3 (nothing
            is applied then)
        """
        # Plain floats: at 1 kHz the numpy call overhead would cost more than the checks.
        if isinstance(tau, np.ndarray):
            t = tau.tolist() if tau.ndim == 1 else None
        else:
            try:
                t = [float(v) for v in tau]
            except (TypeError, ValueError):
                t = None
        if t is None or len(t) != self.n_joints:
            raise ValueError(f'tau must be {self.n_joints} finite torques, got {tau!r}')
        over = None
        for i, lim in enumerate(self._tau_list):
            v = t[i]
            if not -lim <= v <= lim:  # also catches NaN
                if not math.isfinite(v):
                    raise ValueError(f'tau must be {self.n_joints} finite torques, got {tau!r}')
                t[i] = lim if v > 0 else -lim
                over = [i] if over is None else over + [i]
        if self.mobile:
            # Before anything is applied: a bad twist raises and leaves the step untaken.
            if base_twist is not None:
                key = tuple(base_twist.tolist() if isinstance(base_twist, np.ndarray)
                            else base_twist)
                if key != self._twist_in:
                    self.set_base_twist(key)
                    self._twist_in = key
            if not self._aligned:
                self._align_wheels()
        if over is not None:
            self.clip_count += 1
            self.clip_counts[over] += 1
        self._applied = t
        cid = self._cid
        pb.setJointMotorControlArray(self.body, self._arm, pb.TORQUE_CONTROL, forces=t,
                                     physicsClientId=cid)
        if self.wrenches:
            self._apply_wrenches()
        pb.stepSimulation(physicsClientId=cid)
        self._steps += 1
        if self.collisions is not None:
            self.collisions.update()

    def set_base_twist(self, twist):
        """Command the base twist held by the wheel servos until the next command.

        :param twist: ``(3,)`` ``vx, vy, w`` in the base frame; clipped to the base limits
        :raises ValueError: if the twist is not 3 finite numbers
        """
        if not self.mobile:
            return
        twist, was_clipped = self._swerve.clip_twist(twist)
        self.twist_clip_count += was_clipped
        self._twist_in = None
        if np.array_equal(twist, self._twist):
            return
        self._twist = twist
        steer, speed = self._swerve.twist_to_wheels(twist, self._steer_target)
        if not np.array_equal(steer, self._steer_target):
            self._steer_target = steer
            self._send_steer()
        self._wheel_speed = speed
        self._aligned = False

    def _send_steer(self):
        pb.setJointMotorControlArray(self.body, self._steer, pb.POSITION_CONTROL,
                                     targetPositions=self._steer_target.tolist(),
                                     positionGains=[STEER_GAIN] * len(self._steer),
                                     forces=[STEER_FORCE] * len(self._steer),
                                     physicsClientId=self._cid)

    def _send_wheels(self, speed):
        pb.setJointMotorControlArray(self.body, self._wheel, pb.VELOCITY_CONTROL,
                                     targetVelocities=speed.tolist(),
                                     forces=[WHEEL_FORCE] * len(self._wheel),
                                     physicsClientId=self._cid)

    def _align_wheels(self):
        """Scale the wheel speeds by the steer alignment until every wheel faces its target.

        Motor targets persist in PyBullet, so once aligned nothing is re-sent (and no steer
        state is read) until the next twist change.
        """
        states = pb.getJointStates(self.body, self._steer, physicsClientId=self._cid)
        steer = np.array([s[0] for s in states])
        if np.abs(steer - self._steer_target).max() < ALIGNED_TOLERANCE:
            self._aligned = True
            self._send_wheels(self._wheel_speed)
        else:
            self._send_wheels(self._wheel_speed * wh.alignment_scale(steer, self._steer_target))

    # ---------------------------------------------------------------------------------------
    # Wrenches.

    def push(self, link, force, torque=(0.0, 0.0, 0.0), duration=0.0):
        """Apply a wrench from the next step on (Gazebo ApplyLinkWrench semantics).

        :param link: link name (see :attr:`link_names`)
        :param force: ``(3,)`` world-frame force at the link frame origin, N
        :param torque: ``(3,)`` world-frame torque, N*m
        :param duration: s; ``< 0`` continuous until :meth:`clear_wrenches`, ``0`` nothing,
            shorter than a step one step
        :returns: number of steps it acts (``-1`` continuous)
        :raises ValueError: unknown link (the message names the valid ones) or bad values
        """
        return self.wrenches.push(link, force, torque, duration, step=self._steps)

    def set_wrench(self, link, force, torque=(0.0, 0.0, 0.0)):
        """Hold a persistent wrench on a link until a zero one is set.

        :param link: link name
        :param force: ``(3,)`` world-frame force, N
        :param torque: ``(3,)`` world-frame torque, N*m
        """
        self.wrenches.set_wrench(link, force, torque)

    def clear_wrenches(self):
        """Remove every scheduled and persistent wrench."""
        self.wrenches.clear()

    def _apply_wrenches(self):
        cid = self._cid
        for link, (force, torque) in self.wrenches.active(self._steps).items():
            idx = self._link_index[link]
            if idx == -1:
                pos = self.base_pose()[0] if self.mobile else np.zeros(3)
            else:
                pos = pb.getLinkState(self.body, idx, computeForwardKinematics=True,
                                      physicsClientId=cid)[4]
            pb.applyExternalForce(self.body, idx, force.tolist(), list(pos), pb.WORLD_FRAME,
                                  physicsClientId=cid)
            if torque.any():
                pb.applyExternalTorque(self.body, idx, torque.tolist(), pb.WORLD_FRAME,
                                       physicsClientId=cid)

    # ---------------------------------------------------------------------------------------
    # Read-out.

    def joint_state(self):
        """Arm joint positions and velocities.

        :returns: ``(q (n,), qd (n,))``
        """
        states = pb.getJointStates(self.body, self._arm, physicsClientId=self._cid)
        return (np.array([s[0] for s in states]), np.array([s[1] for s in states]))

    def state(self):
        """Return the measured :class:`~hmppi_ros.core.types.RobotState` (time = sim time)."""
        q, qd = self.joint_state()
        if not self.mobile:
            return RobotState(q=q, qd=qd, time=self.time)
        base, base_vel = self.base_state()
        return RobotState(q=q, qd=qd, base=base, base_vel=base_vel, time=self.time)

    def base_pose(self):
        """The URDF frame of the root link in the world (the base's ``link`` when mobile, else
        the arm's ``base_link``, at the origin).

        :returns: ``(pos (3,), quat_xyzw (4,))``
        """
        com, orn = pb.getBasePositionAndOrientation(self.body, physicsClientId=self._cid)
        ipos, iorn = self._base_inertial
        # PyBullet tracks the centre-of-mass frame: link = com * inverse(inertial offset).
        inv_pos, inv_orn = pb.invertTransform(ipos.tolist(), iorn)
        pos, quat = pb.multiplyTransforms(com, orn, inv_pos, inv_orn)
        return np.asarray(pos), np.asarray(quat)

    def base_state(self):
        """Planar base pose in the world and twist in the base frame (mobile only).

        :returns: ``(base (3,) x, y, yaw; base_vel (3,) vx, vy, w)``
        """
        cid = self._cid
        com, orn = pb.getBasePositionAndOrientation(self.body, physicsClientId=cid)
        rot = np.asarray(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        pos = np.asarray(com) - rot @ self._base_inertial[0]
        lin, ang = pb.getBaseVelocity(self.body, physicsClientId=cid)
        ang = np.asarray(ang)
        v_link = np.asarray(lin) + np.cross(ang, pos - np.asarray(com))
        v_b = rot.T @ v_link
        w_b = rot.T @ ang
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        return np.array([pos[0], pos[1], yaw]), np.array([v_b[0], v_b[1], w_b[2]])

    def base_twist_world(self):
        """Velocity of the ``base_link`` origin and angular velocity, world frame (mobile).

        :returns: ``(linear (3,), angular (3,))``
        """
        cid = self._cid
        com, orn = pb.getBasePositionAndOrientation(self.body, physicsClientId=cid)
        pos = self.base_pose()[0]
        lin, ang = pb.getBaseVelocity(self.body, physicsClientId=cid)
        return np.asarray(lin) + np.cross(ang, pos - np.asarray(com)), np.asarray(ang)

    def wheel_state(self):
        """Measured steer angles and wheel speeds (mobile only).

        :returns: ``(steer (W,) rad, speed (W,) rad/s)``, in ``base.wheel_positions`` order
        """
        cid = self._cid
        steer = pb.getJointStates(self.body, self._steer, physicsClientId=cid)
        wheel = pb.getJointStates(self.body, self._wheel, physicsClientId=cid)
        return np.array([s[0] for s in steer]), np.array([s[1] for s in wheel])

    @property
    def wheel_targets(self):
        """Commanded steer angles and (unscaled) wheel speeds, ``((W,), (W,))`` (mobile)."""
        return self._steer_target.copy(), self._wheel_speed.copy()

    def ee_pose(self):
        """The ``ee_link`` frame in the world.

        :returns: ``(pos (3,), quat_xyzw (4,))``
        """
        st = pb.getLinkState(self.body, self._hand, computeForwardKinematics=True,
                             physicsClientId=self._cid)
        return np.asarray(st[4]), np.asarray(st[5])

    def link_pose(self, link):
        """The URDF frame of any link in the world.

        :param link: link name
        :returns: ``(pos (3,), quat_xyzw (4,))``
        """
        self.wrenches.check_link(link)
        idx = self._link_index[link]
        if idx == -1:
            return self.base_pose()
        st = pb.getLinkState(self.body, idx, computeForwardKinematics=True,
                             physicsClientId=self._cid)
        return np.asarray(st[4]), np.asarray(st[5])

    # ---------------------------------------------------------------------------------------
    # Obstacles (issue 11, DESIGN §7): a world file's boxes and spheres, collision counting.

    def set_obstacles(self, world, clearance_every=10, max_distance=0.3):
        """Replace the static obstacles with a world's, and restart the collision statistics.

        Contacts with forbidden obstacles are counted after every :meth:`step` (about 2 us);
        the clearance is queried every ``clearance_every`` steps and on every step in contact
        (:class:`~hmppi_ros.sim.obstacles.CollisionMonitor`).

        :param world: :class:`~hmppi_ros.core.world.ObstacleWorld`, or None to remove them
        :param clearance_every: physics steps between clearance queries
        :param max_distance: clearance search radius, m
        """
        if self.obstacles is not None:
            self.obstacles.remove()
        self.obstacles = self.collisions = None
        if world is None or not len(world):
            return
        self.obstacles = Obstacles(world, self._cid, visual=True)
        self.collisions = CollisionMonitor(self.obstacles, self.body, clearance_every,
                                           max_distance)

    def collision_summary(self):
        """Return ``{'collisions': steps in forbidden contact, 'min_clearance_m': m | None}``.

        Counted since the obstacles were set or the last :meth:`reset`; zeros (and None)
        without obstacles.
        """
        if self.collisions is None:
            return {'collisions': 0, 'min_clearance_m': None}
        return self.collisions.summary()

    # ---------------------------------------------------------------------------------------
    # Force tasks (issue 12, docs/force.md): a table, the wrist sensor, the tool contact.

    def add_task_table(self, table):
        """Add a task's table (``contact: allowed`` for the tool) and the wrist sensor.

        The first table enables the F/T sensor on the joint into the description's
        ``ft_link`` and sets the tool links' contact stiffness and damping
        (``tool_contact_stiffness``, ``tool_contact_damping``); the top gets
        ``table_friction``.

        :param table: :class:`~hmppi_ros.core.task.Table` (``position``, ``size``,
            ``height``)
        :returns: the PyBullet body id
        :raises ValueError: a non-positive size or height
        """
        body = ct.add_table(self, table, friction=float(self.cfg.table_friction))
        if self.contact is None:
            self.contact = ct.ContactSensor(self, self.robot.ft_link, [body],
                                            stiffness=float(self.cfg.tool_contact_stiffness),
                                            damping=float(self.cfg.tool_contact_damping))
        else:
            self.contact.add_table(body)
        self._tables.append(body)
        return body

    def remove_task_tables(self):
        """Remove every task table (the sensor and the tool contact settings stay)."""
        for body in self._tables:
            pb.removeBody(body, physicsClientId=self._cid)
        self._tables = []
        if self.contact is not None:
            self.contact.tables = ()

    @property
    def has_table(self):
        """True while a task table is in the world."""
        return bool(self._tables)

    def _contact(self):
        if self.contact is None:
            raise RuntimeError('no task table: call add_task_table() first')
        return self.contact

    def wrench(self):
        """Wrist F/T reading in the ``ft_link`` frame: ``(force (3,), torque (3,))``, N, N*m."""
        return self._contact().wrench()

    def tool_force_world(self, wrench=None):
        """External force on the tool from the wrist sensor, world frame, ``(3,)`` N."""
        return self._contact().tool_force_world(wrench)

    def table_force(self):
        """True summed normal force between the robot and the task tables, N."""
        return self._contact().table_force()

    def contact_summary(self):
        """``(tool force N, centre (3,) or None, disallowed points, tool points)``."""
        return self._contact().contact_summary()

    def tool_length(self):
        """Sensor frame to the tool's lowest point (measured on the current pose), m."""
        return self._contact().tool_length()

    @property
    def tool_mass(self):
        """Mass of the tool (the ``ft_link`` and below), kg."""
        return self._contact().tool_mass

    def draw_path(self, points, height):
        """Draw a path on a table top (visual only) for snapshots.

        :param points: ``(N, 2)`` polyline, world, m
        :param height: table top, m
        :returns: the body ids
        """
        return ct.draw_path(self, points, height)

    # ---------------------------------------------------------------------------------------
    # Model, reset, pose edits.

    def dynamics_model(self):
        """The simulator's arm model for computed torque (created once, closed with the world).

        :returns: :class:`~hmppi_ros.sim.dynamics.PyBulletDynamics`
        """
        if self._dynamics is None:
            self._dynamics = PyBulletDynamics(self.robot, gravity=self.cfg.gravity)
        return self._dynamics

    def stable_damping(self, damping, q=None):
        """Per-joint joint damping capped so that explicit stepping stays stable.

        ``d_i = min(damping, DAMPING_MARGIN * M_ii(q) / dt)``: a light joint (the iiwa's
        flange) gets less damping than the configured value, the others get it unchanged.

        :param damping: wanted damping, N*m*s/rad (scalar or ``(n,)``)
        :param q: ``(n,)`` posture for ``M``; default the measured one
        :returns: ``(n,)`` N*m*s/rad
        """
        q = self.joint_state()[0] if q is None else np.asarray(q, dtype=float)
        m = np.diag(self.dynamics_model().mass_matrix(q))
        return np.minimum(np.broadcast_to(np.asarray(damping, dtype=float), m.shape),
                          DAMPING_MARGIN * m / self.dt)

    def hold_torque(self, damping=None):
        """Torque that holds the arm where it is: ``C qd + g - d * qd``.

        ``d`` is ``damping`` capped per joint by :meth:`stable_damping`.

        :param damping: joint damping, N*m*s/rad; default ``cfg.hold_damping``
        :returns: ``(n,)`` N*m (not clipped; :meth:`step` clips)
        """
        d = self.cfg.hold_damping if damping is None else float(damping)
        q, qd = self.joint_state()
        return self.dynamics_model().bias(q, qd) - self.stable_damping(d, q) * qd

    def set_base_pose(self, x, y, yaw):
        """Teleport the base (mobile only): ``base_link`` at ``(x, y, 0)`` with heading ``yaw``.

        :param x: m
        :param y: m
        :param yaw: rad
        """
        if not self.mobile:
            raise RuntimeError('set_base_pose needs the mobile robot')
        ipos, iorn = self._base_inertial
        com, orn = pb.multiplyTransforms([x, y, 0.0], _yaw_quat(yaw), ipos.tolist(), iorn)
        pb.resetBasePositionAndOrientation(self.body, com, orn, physicsClientId=self._cid)
        pb.resetBaseVelocity(self.body, [0.0] * 3, [0.0] * 3, physicsClientId=self._cid)

    def reset(self):
        """Restore the initial state: joints, base, velocities, motors; wrenches cleared.

        The state is re-set joint by joint rather than with ``restoreState``, which refuses to
        run once any other body (a goal marker, an obstacle) has been added to the world.
        """
        self._put_initial_state()
        self.wrenches.clear()
        self._reset_counters()
        if self.collisions is not None:
            self.collisions.reset()

    # ---------------------------------------------------------------------------------------
    # Pictures.

    def render(self, width=640, height=480, target=None, distance=None, yaw=45.0, pitch=-25.0,
               fov=60.0):
        """Render the scene with the TinyRenderer (CPU, no display needed).

        :param width: image width, px
        :param height: image height, px
        :param target: ``(3,)`` point the camera looks at, world; default in front of the arm
        :param distance: camera distance from the target, m
        :param yaw: camera yaw about world z, deg
        :param pitch: camera pitch, deg (negative looks down)
        :param fov: vertical field of view, deg
        :returns: ``(height, width, 3)`` uint8 RGB
        """
        if target is None:
            if self.mobile:
                base = self.base_state()[0]
                c, s = math.cos(base[2]), math.sin(base[2])
                target = [base[0] + 0.25 * c, base[1] + 0.25 * s, 0.45]
            else:
                target = [0.35 * self.robot.reach, 0.0, self.robot.shoulder_height]
        if distance is None:
            distance = 2.2 if self.mobile else 1.6
        view = pb.computeViewMatrixFromYawPitchRoll(list(map(float, target)), float(distance),
                                                    float(yaw), float(pitch), 0.0, 2)
        proj = pb.computeProjectionMatrixFOV(float(fov), width / height, 0.02, 20.0)
        img = pb.getCameraImage(int(width), int(height), view, proj,
                                renderer=pb.ER_TINY_RENDERER, lightDirection=[1.0, 1.0, 2.0],
                                shadow=1, physicsClientId=self._cid)
        rgba = np.reshape(np.asarray(img[2], dtype=np.uint8), (height, width, 4))
        return rgba[:, :, :3].copy()

    def render_png(self, path, width=640, height=480, **camera):
        """Render a snapshot to a PNG file (headless).

        :param path: output file path
        :param width: image width, px
        :param height: image height, px
        :param camera: ``target``, ``distance``, ``yaw``, ``pitch``, ``fov`` of :meth:`render`
        :returns: the ``(height, width, 3)`` uint8 image written
        """
        from PIL import Image
        rgb = self.render(width, height, **camera)
        Image.fromarray(rgb, 'RGB').save(str(path))
        return rgb

    # ---------------------------------------------------------------------------------------

    def close(self):
        """Disconnect the physics client and the dynamics model (idempotent)."""
        if self._dynamics is not None:
            self._dynamics.close()
            self._dynamics = None
        if self._cid is not None:
            try:
                pb.disconnect(physicsClientId=self._cid)
            except pb.error:
                pass
            self._cid = None

    def __enter__(self):
        """Use as a context manager that closes the world."""
        return self

    def __exit__(self, *exc):
        """Close the world."""
        self.close()
