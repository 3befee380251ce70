"""World obstacles in PyBullet (sim/obstacles.py): bodies, contact counting, clearance.

PyBullet's own collision queries are the independent check of core/world.py's distances; the
arm is a plain PyBullet Panda driven by its position servos, so nothing here depends on the
rest of the sim.
"""

import math
import os

import numpy as np
import pybullet as pb
import pybullet_data
import pytest
import torch

from hmppi_ros.core.description import load_robot
from hmppi_ros.core.world import parse_world, WorldGeometry
from hmppi_ros.sim.obstacles import CollisionMonitor, Obstacles

SCENE = {'obstacles': [
    {'name': 'crate', 'type': 'box', 'position': [0.5, 0.2, 0.3], 'size': [0.4, 0.2, 0.6],
     'yaw': math.pi / 6},
    {'name': 'slab', 'type': 'box', 'position': [-0.4, 0.5, 0.7], 'size': [0.3, 0.5, 0.1],
     'yaw': -1.2},
    {'name': 'ball', 'type': 'sphere', 'position': [0.0, 0.0, 1.0], 'radius': 0.1},
]}


@pytest.fixture
def client():
    cid = pb.connect(pb.DIRECT)
    yield cid
    pb.disconnect(cid)


def probe(cid, radius):
    shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=radius, physicsClientId=cid)
    return pb.createMultiBody(0.0, shape, -1, [0.0, 0.0, 0.0], physicsClientId=cid)


def test_bodies_are_static_and_placed(client):
    world = parse_world(SCENE)
    obs = Obstacles(world, client)
    assert len(obs.bodies) == 3 and obs.forbidden_ids == obs.bodies
    for body, o in zip(obs.bodies, world.obstacles):
        pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=client)
        assert pos == pytest.approx(o.position)
        assert pb.getEulerFromQuaternion(orn)[2] == pytest.approx(o.yaw, abs=1e-9)
        assert pb.getDynamicsInfo(body, -1, physicsClientId=client)[0] == 0.0   # mass 0
    obs.remove()
    assert pb.getNumBodies(physicsClientId=client) == 0


def test_pybullet_closest_points_agree_with_the_signed_distances(client):
    """A small probe sphere at random points: PyBullet's distance + radius is the SDF."""
    world = parse_world(SCENE)
    obs = Obstacles(world, client, visual=False)
    geo = WorldGeometry(world.obstacles, torch.float64)
    r = 0.01
    body = probe(client, r)
    rng = np.random.default_rng(0)
    points = np.concatenate(
        [rng.uniform([-0.7, -0.3, 0.0], [0.9, 0.9, 1.2], (150, 3))]
        + [o.position + rng.uniform(-w, w, (50, 3))
           for o, w in zip(world.obstacles, (0.3, 0.3, 0.12))])
    ours = geo.distance(torch.as_tensor(points)).numpy()       # (M, P): crate, slab, ball
    order = [geo.names.index(n) for n in world.names]
    theirs = np.empty_like(ours)
    for i, p in enumerate(points):
        pb.resetBasePositionAndOrientation(body, p.tolist(), [0, 0, 0, 1],
                                           physicsClientId=client)
        for k, b in enumerate(obs.bodies):
            hits = pb.getClosestPoints(body, b, 5.0, physicsClientId=client)
            theirs[i, order[k]] = min(h[8] for h in hits) + r
    inside = ours < 0
    assert inside.any(axis=0).all()             # points inside every obstacle, too
    # GJK's outside distances carry ~1e-3 relative error; penetration depths are exact
    assert np.abs(theirs - ours)[~inside].max() < 1.5e-3
    assert np.abs(theirs - ours)[inside].max() < 1e-6


def test_min_clearance_of_a_probe(client):
    world = parse_world({'obstacles': [
        {'name': 'wall', 'type': 'box', 'position': [0.0, 0.0, 0.5], 'size': [0.02, 1.0, 1.0]},
        {'name': 'table', 'type': 'box', 'position': [0.3, 0.0, 0.5], 'size': [0.1, 0.1, 0.1],
         'contact': 'allowed'}]})
    obs = Obstacles(world, client)
    body = probe(client, 0.05)
    pb.resetBasePositionAndOrientation(body, [0.31, 0.0, 0.5], [0, 0, 0, 1],
                                       physicsClientId=client)
    # 0.31 - 0.01 (wall face) - 0.05 (radius) = 0.25; the allowed table would be closer
    assert obs.min_clearance(body) == pytest.approx(0.25, abs=1e-3)
    assert math.isinf(obs.min_clearance(body, max_distance=0.2))


def panda(cid):
    pb.setGravity(0.0, 0.0, -9.81, physicsClientId=cid)
    plane = pb.loadURDF(os.path.join(pybullet_data.getDataPath(), 'plane.urdf'),
                        physicsClientId=cid)
    arm = pb.loadURDF(load_robot('fixed').urdf_path().as_posix(), useFixedBase=True,
                      physicsClientId=cid)
    return plane, arm


def drive_hand_to(cid, arm, target, steps):
    """Servo the arm from the ready pose toward a hand position; yield after each step."""
    robot = load_robot('fixed')
    for j, v in enumerate(robot.ready_q):
        pb.resetJointState(arm, j, v, physicsClientId=cid)
    hand = [pb.getJointInfo(arm, j, physicsClientId=cid)[12].decode()
            for j in range(pb.getNumJoints(arm, physicsClientId=cid))].index(robot.ee_link)
    q = pb.calculateInverseKinematics(arm, hand, target, [1.0, 0.0, 0.0, 0.0],
                                      physicsClientId=cid)
    pb.setJointMotorControlArray(arm, list(range(7)), pb.POSITION_CONTROL,
                                 targetPositions=list(q[:7]),
                                 forces=[float(t) for t in robot.tau_max],
                                 physicsClientId=cid)
    for _ in range(steps):
        pb.stepSimulation(physicsClientId=cid)
        yield


@pytest.mark.parametrize('contact', ['forbidden', 'allowed'])
def test_arm_pushed_into_a_box_counts_unless_allowed(client, contact):
    _, arm = panda(client)
    world = parse_world({'obstacles': [
        {'name': 'block', 'type': 'box', 'position': [0.307, 0.0, 0.35],
         'size': [0.2, 0.2, 0.2], 'contact': contact}]})
    obs = Obstacles(world, client)
    monitor = CollisionMonitor(obs, arm, clearance_every=5)
    for _ in drive_hand_to(client, arm, [0.307, 0.0, 0.3], 400):
        monitor.update()
    # the hand is pressed on the block's top (z = 0.45) by the servos
    touching = pb.getContactPoints(bodyA=arm, bodyB=obs.bodies[0], physicsClientId=client)
    assert touching
    summary = monitor.summary()
    if contact == 'allowed':
        assert summary == {'collisions': 0, 'min_clearance_m': None}
        assert obs.contacts(arm) == []
    else:
        # the hand descends 0.59 -> 0.45 in well under the 0.4 s, then stays pressed on
        assert 300 <= summary['collisions'] <= 400
        assert -0.02 < summary['min_clearance_m'] <= 0.0
        names = {name for name, _, _ in obs.contacts(arm)}
        assert names == {'block'}
        assert obs.contact_count(arm) == len(obs.contacts(arm)) > 0


def test_floor_contact_never_counts(client):
    plane, arm = panda(client)
    world = parse_world({'obstacles': [
        {'name': 'far', 'type': 'sphere', 'position': [-1.0, -1.0, 0.5], 'radius': 0.1}]})
    obs = Obstacles(world, client)
    monitor = CollisionMonitor(obs, arm)
    for _ in drive_hand_to(client, arm, [0.55, 0.0, -0.1], 600):
        monitor.update()
    assert pb.getContactPoints(bodyA=arm, bodyB=plane, physicsClientId=client)
    assert monitor.summary()['collisions'] == 0
    assert monitor.min_clearance_m > 0.5


def test_monitor_rejects_a_bad_interval(client):
    obs = Obstacles(parse_world({'obstacles': []}), client)
    with pytest.raises(ValueError, match='clearance_every must be >= 1'):
        CollisionMonitor(obs, 0, clearance_every=0)
    with pytest.raises(TypeError, match='expected an ObstacleWorld'):
        Obstacles({'obstacles': []}, client)


def test_obstacle_term_clearances_match_pybullet(client):
    """The cost term's sphere clearances against PyBullet: the description's spheres placed on
    PyBullet's own link frames, measured to the obstacle bodies with getClosestPoints."""
    from hmppi_ros.core.config import ObstacleCostConfig
    from hmppi_ros.core.costs import CostContext, ObstacleCost, Rollout
    robot = load_robot('fixed')
    block = {'name': 'block', 'type': 'box', 'position': [0.33, -0.02, 0.37],
             'size': [0.2, 0.2, 0.2], 'yaw': 0.3}                  # just under the hand
    world = parse_world({'obstacles': SCENE['obstacles'] + [block]})
    obs = Obstacles(world, client, visual=False)
    arm = pb.loadURDF(robot.urdf_path().as_posix(), useFixedBase=True, physicsClientId=client)
    info = [pb.getJointInfo(arm, j, physicsClientId=client)
            for j in range(pb.getNumJoints(arm, physicsClientId=client))]
    index = {i[12].decode(): i[0] for i in info}          # child link name -> index
    joint = {i[1].decode(): i[0] for i in info}
    ctx = CostContext(robot=robot, dtype=torch.float64,
                      dt=torch.full((1,), 0.02, dtype=torch.float64), world=world)
    term = ObstacleCost(ObstacleCostConfig(), ctx)
    spheres = [robot.collision_spheres[i] for i in term.sphere_rows]   # those it checks
    assert all(s.link != robot.base_link for s in spheres)
    assert len(spheres) == term.radii.shape[0]
    rng = np.random.default_rng(4)
    nearest = []
    for _ in range(3):
        q = np.asarray(robot.ready_q) + rng.uniform(-0.6, 0.6, 7)
        for name, v in list(zip(robot.joints, q)) + list(robot.held_joints.items()):
            pb.resetJointState(arm, joint[name], v, physicsClientId=client)
        ours = term.clearances(Rollout(*(torch.as_tensor(q).view(1, 1, 7),) * 3,
                                       torch.zeros(1, dtype=torch.float64)))[0, 0]
        theirs = []
        for s in spheres:
            state = pb.getLinkState(arm, index[s.link], computeForwardKinematics=True,
                                    physicsClientId=client)
            pos, orn = np.asarray(state[4]), state[5]
            rot = np.asarray(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
            centre = pos + rot @ np.asarray(s.center)
            body = probe(client, s.radius)
            pb.resetBasePositionAndOrientation(body, centre.tolist(), [0, 0, 0, 1],
                                               physicsClientId=client)
            theirs.append(min(h[8] for b in obs.bodies
                              for h in pb.getClosestPoints(body, b, 5.0,
                                                           physicsClientId=client)))
            pb.removeBody(body, physicsClientId=client)
        assert np.abs(np.asarray(theirs) - ours.numpy()).max() < 2e-3
        nearest.append(float(ours.min()))
    assert min(nearest) < 0.05          # the poses bring the arm near the block
