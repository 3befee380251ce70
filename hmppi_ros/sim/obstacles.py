"""A world file's obstacles as static PyBullet bodies; collision counting and clearance.

:class:`Obstacles` loads every primitive of an :class:`~hmppi_ros.core.world.ObstacleWorld` as
a fixed (mass 0) multibody into a given physics client and answers, for a robot body:

- :meth:`Obstacles.contacts`: robot-world contact points of the last physics step
  (``getContactPoints``, penetration ``<= tolerance``) with obstacles that are not
  ``contact: allowed``. The floor is not an obstacle, so wheel and hand contacts with it never
  count.
- :meth:`Obstacles.min_clearance`: the smallest robot-obstacle distance over the forbidden
  obstacles (``getClosestPoints`` on the real collision meshes, negative in penetration).

:class:`CollisionMonitor` accumulates both per step for the experiments: ``collision_steps``
(physics steps with at least one forbidden contact, the trials' ``collisions``) and
``min_clearance_m``.
"""

import math

import pybullet as pb

from ..core.world import ObstacleWorld

# Colours of the visual shapes: forbidden obstacles red-brown, contact-allowed ones grey.
FORBIDDEN_RGBA = (0.75, 0.35, 0.25, 1.0)
ALLOWED_RGBA = (0.6, 0.6, 0.6, 1.0)
# Friction of the obstacle surfaces (a table the hand may wipe on).
LATERAL_FRICTION = 0.5


def _yaw_quat(yaw):
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


class Obstacles:
    """Static bodies of a world in one PyBullet client.

    :param world: :class:`~hmppi_ros.core.world.ObstacleWorld`
    :param client: PyBullet physics client id
    :param visual: also create visual shapes (off for DIRECT-only uses that never render)
    """

    def __init__(self, world, client, visual=True):
        if not isinstance(world, ObstacleWorld):
            raise TypeError(f'expected an ObstacleWorld, got {type(world).__name__}')
        self.world = world
        self.client = int(client)
        #: body id of each obstacle, in world-file order
        self.bodies = tuple(self._load(o, visual) for o in world.obstacles)
        self.name_of = dict(zip(self.bodies, world.names))
        self.forbidden_ids = tuple(b for b, o in zip(self.bodies, world.obstacles)
                                   if not o.contact_allowed)
        self._forbidden = frozenset(self.forbidden_ids)

    def _load(self, o, visual):
        cid = self.client
        if o.kind == 'box':
            half = list(o.half_extents)
            col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=cid)
            vis = (pb.createVisualShape(pb.GEOM_BOX, halfExtents=half,
                                        rgbaColor=self._rgba(o), physicsClientId=cid)
                   if visual else -1)
            orn = _yaw_quat(o.yaw)
        else:
            col = pb.createCollisionShape(pb.GEOM_SPHERE, radius=o.radius, physicsClientId=cid)
            vis = (pb.createVisualShape(pb.GEOM_SPHERE, radius=o.radius,
                                        rgbaColor=self._rgba(o), physicsClientId=cid)
                   if visual else -1)
            orn = (0.0, 0.0, 0.0, 1.0)
        body = pb.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col,
                                  baseVisualShapeIndex=vis, basePosition=list(o.position),
                                  baseOrientation=orn, physicsClientId=cid)
        pb.changeDynamics(body, -1, lateralFriction=LATERAL_FRICTION, physicsClientId=cid)
        return body

    @staticmethod
    def _rgba(o):
        return ALLOWED_RGBA if o.contact_allowed else FORBIDDEN_RGBA

    def contacts(self, robot, tolerance=0.0):
        """Forbidden robot-world contact points of the last physics step.

        :param robot: robot body id
        :param tolerance: largest contact distance counted, m (PyBullet also reports points
            within its contact threshold that do not touch yet; 0 keeps real contact only)
        :returns: list of ``(obstacle name, robot link index, distance m)``
        """
        out = []
        for c in pb.getContactPoints(bodyA=robot, physicsClientId=self.client):
            if c[2] in self._forbidden and c[8] <= tolerance:
                out.append((self.name_of[c[2]], c[3], c[8]))
        return out

    def contact_count(self, robot, tolerance=0.0):
        """Number of forbidden robot-world contact points of the last physics step.

        :param robot: robot body id
        :param tolerance: largest contact distance counted, m
        """
        forbidden = self._forbidden
        return sum(1 for c in pb.getContactPoints(bodyA=robot, physicsClientId=self.client)
                   if c[2] in forbidden and c[8] <= tolerance)

    def min_clearance(self, robot, max_distance=1.0):
        """Smallest distance between the robot and a forbidden obstacle, m.

        :param robot: robot body id
        :param max_distance: search radius, m; farther obstacles are not measured
        :returns: the distance (negative in penetration), or ``inf`` when nothing forbidden
            lies within ``max_distance``
        """
        best = math.inf
        for b in self.forbidden_ids:
            for p in pb.getClosestPoints(robot, b, max_distance, physicsClientId=self.client):
                if p[8] < best:
                    best = p[8]
        return best

    def remove(self):
        """Remove the bodies from the client."""
        for b in self.bodies:
            pb.removeBody(b, physicsClientId=self.client)
        self.bodies = ()
        self.forbidden_ids = ()
        self._forbidden = frozenset()


class CollisionMonitor:
    """Per-step collision statistics of one robot in a world (the trials' fields).

    Call :meth:`update` after every physics step. Counting contacts is cheap (about 2 us here);
    the clearance query is not (``getClosestPoints`` over every link and obstacle: 0.1 ms
    within 5 cm, 0.6 ms within 0.3 m, 1.4 ms within 1 m for the six-body shelf, measured on
    a loaded 2-core machine), so it runs every ``clearance_every`` steps and on every step in
    contact, and only looks ``max_distance`` far: a clearance beyond that reads as ``inf``
    (``None`` in :meth:`summary`).

    :param obstacles: :class:`Obstacles`
    :param robot: robot body id
    :param clearance_every: steps between clearance queries (>= 1)
    :param max_distance: clearance search radius, m
    """

    def __init__(self, obstacles, robot, clearance_every=10, max_distance=0.3):
        if int(clearance_every) < 1:
            raise ValueError(f'clearance_every must be >= 1 (got {clearance_every!r})')
        self.obstacles = obstacles
        self.robot = robot
        self.every = int(clearance_every)
        self.max_distance = float(max_distance)
        self.reset()

    def reset(self):
        """Zero the statistics (start of a trial)."""
        self.steps = 0
        self.collision_steps = 0
        self.contact_points = 0
        self.min_clearance_m = math.inf

    def update(self):
        """Account for the physics step just taken.

        :returns: number of forbidden contact points in that step
        """
        n = self.obstacles.contact_count(self.robot)
        if n:
            self.collision_steps += 1
            self.contact_points += n
        if n or self.steps % self.every == 0:
            d = self.obstacles.min_clearance(self.robot, self.max_distance)
            if d < self.min_clearance_m:
                self.min_clearance_m = d
        self.steps += 1
        return n

    def summary(self):
        """Return ``{'collisions': steps in contact, 'min_clearance_m': m}``.

        ``min_clearance_m`` is None when nothing forbidden came within ``max_distance``.
        """
        d = self.min_clearance_m
        return {'collisions': self.collision_steps,
                'min_clearance_m': None if math.isinf(d) else float(d)}
