"""Contact for force tasks: a table the hand may touch, soft tool contact, a wrist F/T sensor.

Everything here works on an existing :class:`~hmppi_ros.sim.world.World` through its PyBullet
client (``world.client_id``, ``world.body``); the world uses it through
:meth:`~hmppi_ros.sim.world.World.add_task_table` and its contact methods (issue 12;
docs/force.md):

- :func:`add_table`: a static box standing on the floor, its top at ``height``, the world-file
  ``contact: allowed`` semantics (DESIGN §7): the tool may touch it, any other robot link
  touching it counts as a collision (:meth:`ContactSensor.disallowed_contacts`).
- Tool contact stiffness and damping (:data:`CONTACT_STIFFNESS`, :data:`CONTACT_DAMPING`) on
  every link at and below the sensor link (the hand and the fingers). PyBullet's default rigid
  contact gives spikes of thousands of newtons under a 200 Hz torque hold;
  3e4 N/m with 1e3 N*s/m gives a sub-newton force ripple (measured,
  ``shared/research/force.md``). The stiffness is the compliance of a wiping pad: 10 N press
  it about 0.3 mm.
- A wrist force/torque sensor: ``enableJointForceTorqueSensor`` on the joint into the robot
  description's ``ft_link``. :meth:`ContactSensor.wrench` returns what a real wrist sensor
  reports, the wrench the tool exerts on the sensor, in the ``ft_link`` frame (DESIGN §7
  ``ft_sensor``); :meth:`ContactSensor.tool_force_world` removes the tool's weight (known
  masses, as a real F/T driver removes a calibrated tool load) and returns the external force
  on the tool in the world frame.
- The ground truth for experiments: :meth:`ContactSensor.table_force`, the summed contact
  normal force between the robot and the table from PyBullet's contact points.
"""

import math

import numpy as np
import pybullet as pb

# Soft tool contact (force.md: 1e4/300 and 3e4/1e3 both track 10 N to < 0.3 N RMS under a
# 200 Hz hold; 1e6 gives 5.7 N, the rigid default 25.7 N with kN spikes).
CONTACT_STIFFNESS = 3.0e4   # N/m
CONTACT_DAMPING = 1.0e3     # N*s/m
# Table top friction; PyBullet multiplies the two bodies' coefficients, and the Panda's finger
# pads carry 1.0 in its URDF, so sliding costs 0.3 x the normal force.
TABLE_FRICTION = 0.3
TABLE_COLOR = (0.55, 0.42, 0.3, 1.0)


def add_table(world, spec, friction=TABLE_FRICTION, color=TABLE_COLOR):
    """Add a static table box to the world.

    :param world: :class:`~hmppi_ros.sim.world.World`
    :param spec: the table top: ``position`` (2,) centre x, y, ``size`` (2,) full edge
        lengths, ``height`` of the top, m (:class:`~hmppi_ros.core.task.Table`)
    :param friction: lateral friction coefficient of the top
    :param color: RGBA of the box in snapshots
    :returns: the PyBullet body id
    :raises ValueError: non-positive size or height
    """
    sx, sy = (float(v) for v in spec.size)
    h = float(spec.height)
    if sx <= 0 or sy <= 0 or h <= 0:
        raise ValueError(f'table size and height must be positive, got {spec}')
    cid = world.client_id
    half = [sx / 2.0, sy / 2.0, h / 2.0]
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=cid)
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=list(color),
                               physicsClientId=cid)
    x, y = (float(v) for v in spec.position)
    body = pb.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col,
                              baseVisualShapeIndex=vis, basePosition=[x, y, h / 2.0],
                              physicsClientId=cid)
    pb.changeDynamics(body, -1, lateralFriction=float(friction), physicsClientId=cid)
    return body


def _link_table(body, cid):
    """Return ``{link name: index}`` and ``{index: parent index}`` of a multibody."""
    names = {pb.getBodyInfo(body, physicsClientId=cid)[0].decode(): -1}
    parent = {}
    for j in range(pb.getNumJoints(body, physicsClientId=cid)):
        info = pb.getJointInfo(body, j, physicsClientId=cid)
        names[info[12].decode()] = j
        parent[j] = info[16]
    return names, parent


class ContactSensor:
    """Wrist F/T sensing, tool contact settings and table contact forces for one world.

    :param world: :class:`~hmppi_ros.sim.world.World`
    :param ft_link: the sensor link (the robot description's ``ft_link``); the sensor sits on
        the joint into it, and it and every link below it form the tool
    :param tables: PyBullet body ids of the surfaces whose contact is allowed for the tool
    :param stiffness: tool contact stiffness, N/m (None: PyBullet's rigid default)
    :param damping: tool contact damping, N*s/m
    :raises ValueError: an unknown link, or one without a joint into it (the base)
    """

    def __init__(self, world, ft_link, tables=(), stiffness=CONTACT_STIFFNESS,
                 damping=CONTACT_DAMPING):
        self.world = world
        self.cid = world.client_id
        self.body = world.body
        names, parent = _link_table(self.body, self.cid)
        if ft_link not in names:
            raise ValueError(f'ft_link {ft_link!r} is not a link of the robot; links: '
                             f'{sorted(names)}')
        joint = names[ft_link]
        if joint < 0:
            raise ValueError(f'ft_link {ft_link!r} is the base link: no joint to sense on')
        self.ft_link = ft_link
        self.joint = joint
        # The tool: the sensor link and everything that hangs from it.
        tool = {joint}
        grew = True
        while grew:
            grew = False
            for j, p in parent.items():
                if p in tool and j not in tool:
                    tool.add(j)
                    grew = True
        self.tool_links = tuple(sorted(tool))
        self.tables = tuple(int(b) for b in tables)
        pb.enableJointForceTorqueSensor(self.body, joint, True, physicsClientId=self.cid)
        if stiffness is not None:
            for link in self.tool_links:
                pb.changeDynamics(self.body, link, contactStiffness=float(stiffness),
                                  contactDamping=float(damping), physicsClientId=self.cid)
        g = float(world.cfg.gravity)
        mass = sum(pb.getDynamicsInfo(self.body, j, physicsClientId=self.cid)[0]
                   for j in self.tool_links)
        self.tool_mass = float(mass)
        # The tool's weight in the world frame: what the sensor carries in free air at rest.
        self._weight = np.array([0.0, 0.0, -g * self.tool_mass])

    # ---------------------------------------------------------------------------------------
    def add_table(self, body):
        """Allow tool contact with one more body (a table added after construction).

        :param body: PyBullet body id
        """
        self.tables = self.tables + (int(body),)

    def _sensor_frame(self):
        """World orientation of the sensor joint frame (the link's URDF frame), ``(3, 3)``."""
        st = pb.getLinkState(self.body, self.joint, computeForwardKinematics=True,
                             physicsClientId=self.cid)
        return np.asarray(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)

    def wrench(self):
        """The wrist sensor reading, as a real F/T sensor reports it.

        PyBullet's joint reaction is the wrench of the parent on the child (the tool), in the
        joint frame; a wrist sensor reports the opposite, the load the tool puts on it. At rest
        in free air the force is the tool's weight.

        :returns: ``(force (3,), torque (3,))`` in the ``ft_link`` frame, N and N*m
        """
        r = pb.getJointState(self.body, self.joint, physicsClientId=self.cid)[2]
        return -np.asarray(r[:3], dtype=float), -np.asarray(r[3:], dtype=float)

    def tool_force_world(self, wrench=None):
        """External force on the tool (contacts, pushes), world frame, from the wrist sensor.

        ``f_ext = R f_sensor - m_tool g``: the sensor carries the tool's weight plus whatever
        else pushes on it (inertial forces of the tool are not removed: the hand weighs about
        1 kg, so 0.1 m/s^2 reads as 0.1 N).

        :param wrench: a :meth:`wrench` reading to convert (default: read now)
        :returns: ``(3,)`` N
        """
        f = (self.wrench() if wrench is None else wrench)[0]
        return self._sensor_frame() @ f - self._weight

    def table_contacts(self):
        """Contact points between the robot and the allowed tables.

        :returns: list of ``(link index, position_on_table (3,), normal_force N)``
        """
        out = []
        for table in self.tables:
            for c in pb.getContactPoints(self.body, table, physicsClientId=self.cid):
                out.append((c[3], np.asarray(c[6]), float(c[9])))
        return out

    def table_force(self):
        """Summed normal force of every robot-table contact point (ground truth), N."""
        return float(sum(c[2] for c in self.table_contacts()))

    def contact_summary(self):
        """Normal force, its centre on the table, and contacts that are not allowed.

        :returns: ``(force N, centre (3,) or None, n_disallowed, n_points)``: the tool's summed
            normal force, its force-weighted centre on the table, the number of robot-table
            contact points on links outside the tool (collisions) and on the tool
        """
        total = 0.0
        centre = np.zeros(3)
        bad = 0
        n = 0
        tool = set(self.tool_links)
        for link, pos, fn in self.table_contacts():
            if link in tool:
                total += fn
                centre += fn * pos
                n += 1
            else:
                bad += 1
        return total, (centre / total if total > 0 else None), bad, n

    def tool_length(self):
        """Distance from the sensor frame to the tool's lowest collision point, m.

        Measured on the current pose from the tool links' axis-aligned bounding boxes along
        world ``-z``, so it is exact when the tool points straight down (the Panda's ready
        pose does); the planner's hover height is derived from it.
        """
        st = pb.getLinkState(self.body, self.joint, computeForwardKinematics=True,
                             physicsClientId=self.cid)
        low = math.inf
        for link in self.tool_links:
            lo, _ = pb.getAABB(self.body, link, physicsClientId=self.cid)
            if lo[2] < low:
                low = lo[2]
        return float(st[4][2] - low)


def draw_path(world, points, height, width=0.006, color=(0.1, 0.6, 0.9, 1.0)):
    """Draw a path on a table top for snapshots: visual-only boxes (no collision shape).

    :param world: :class:`~hmppi_ros.sim.world.World`
    :param points: ``(N, 2)`` polyline, world, m
    :param height: the table top, m
    :param width: stripe width, m
    :param color: RGBA
    :returns: the PyBullet body ids
    """
    cid = world.client_id
    pts = np.asarray(points, dtype=float)
    bodies = []
    for a, b in zip(pts[:-1], pts[1:]):
        d = b - a
        length = float(np.linalg.norm(d))
        yaw = math.atan2(d[1], d[0])
        shape = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[length / 2, width / 2, 0.0005],
                                     rgbaColor=list(color), physicsClientId=cid)
        mid = (a + b) / 2.0
        bodies.append(pb.createMultiBody(
            baseMass=0.0, baseVisualShapeIndex=shape,
            basePosition=[float(mid[0]), float(mid[1]), float(height) + 0.0006],
            baseOrientation=[0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)],
            physicsClientId=cid))
    return bodies
