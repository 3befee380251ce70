"""World files (core/world.py): parsing and errors, exact signed distances, sphere clearance.

Expected distances are worked out by hand from the geometry (box faces, edges, corners,
sphere surfaces), never with the module's own formulas.
"""

import math
from pathlib import Path

import pytest
import torch

from hmppi_ros.core.world import (empty_world, load_world, parse_world, resolve_world,
                                  world_from_yaml, WorldFileError, WorldGeometry, worlds_dir)

ROOT = Path(__file__).resolve().parents[1]

# A yawed box: centre (0.5, 0.2, 0.3), full size 0.4 x 0.2 x 0.6, turned 30 degrees, so its
# local x axis is u = (cos 30, sin 30, 0) and its local y axis v = (-sin 30, cos 30, 0).
YAW = math.pi / 6
U = (math.cos(YAW), math.sin(YAW), 0.0)
V = (-math.sin(YAW), math.cos(YAW), 0.0)
CENTRE = (0.5, 0.2, 0.3)
SCENE = {'obstacles': [
    {'name': 'crate', 'type': 'box', 'position': list(CENTRE), 'size': [0.4, 0.2, 0.6],
     'yaw': YAW},
    {'name': 'ball', 'type': 'sphere', 'position': [0.0, 0.0, 1.0], 'radius': 0.1},
    {'name': 'table', 'type': 'box', 'position': [2.0, 0.0, 0.1], 'size': [1.0, 1.0, 0.2],
     'contact': 'allowed'},
]}


def local(a, b, c):
    """World point at box-frame coordinates (a, b, c) of the crate."""
    return [CENTRE[i] + a * U[i] + b * V[i] + (c if i == 2 else 0.0) for i in range(3)]


def crate_distance(points):
    geo = WorldGeometry(parse_world(SCENE).obstacles[:1], torch.float64)
    return geo.distance(torch.tensor(points, dtype=torch.float64))[:, 0].tolist()


def test_yawed_box_inside_face_edge_corner():
    points = [
        local(0.0, 0.0, 0.0),       # centre: 0.1 to the nearest (y) faces
        local(0.0, 0.0, 0.25),      # inside, 0.05 below the top face
        local(0.25, 0.0, 0.0),      # 0.05 outside the +x face
        local(0.0, 0.1, 0.0),       # on the +y face
        local(-0.2, 0.05, -0.1),    # on the -x face
        local(0.23, 0.14, 0.0),     # beside the vertical +x+y edge: 0.03, 0.04 -> 0.05
        local(0.23, 0.14, 0.35),    # beyond the top corner: 0.03, 0.04, 0.05 -> 0.05 sqrt 2
        local(-0.2, -0.1, -0.3),    # exactly on a corner
    ]
    expected = [-0.1, -0.05, 0.05, 0.0, 0.0, 0.05, 0.05 * math.sqrt(2.0), 0.0]
    assert crate_distance(points) == pytest.approx(expected, abs=1e-12)


def test_turned_box_matches_the_axis_aligned_kernel():
    # yaw 2 pi: the same box through the rotating kernel and (yaw 0) the aligned one
    box = {'name': 'b', 'type': 'box', 'position': [0.1, -0.2, 0.3], 'size': [0.3, 0.5, 0.2]}
    g = torch.Generator().manual_seed(0)
    pts = torch.rand(500, 3, generator=g, dtype=torch.float64) - 0.5
    aligned = WorldGeometry(parse_world({'obstacles': [box]}).obstacles, torch.float64)
    turned = WorldGeometry(parse_world({'obstacles': [dict(box, yaw=2 * math.pi)]}).obstacles,
                           torch.float64)
    assert not aligned.turned and turned.turned
    assert torch.allclose(aligned.nearest(pts), turned.nearest(pts), atol=1e-12)


def test_sphere_distances_and_column_order():
    geo = WorldGeometry(parse_world(SCENE), torch.float64)
    assert geo.names == ('crate', 'table', 'ball')          # boxes first, then spheres
    pts = torch.tensor([[0.0, 0.3, 1.0], [0.0, 0.0, 1.0], [0.06, 0.08, 1.0]],
                       dtype=torch.float64)
    assert geo.distance(pts)[:, 2].tolist() == pytest.approx([0.2, -0.1, 0.0], abs=1e-12)
    # the table top is at z = 0.2: a point 0.3 above its centre is 0.1 away
    assert float(geo.distance(torch.tensor([[2.0, 0.0, 0.4]], dtype=torch.float64))[0, 1]) \
        == pytest.approx(0.2)


def test_nearest_and_sphere_clearance_shapes():
    geo = WorldGeometry(parse_world(SCENE), torch.float64)
    # K = 2, H = 3, S = 2 robot spheres of radii 0.05 and 0.1; centres 0.3 above the table
    # centre (table 0.1 + 0.0 ...) and at the ball's centre
    c = torch.zeros(2, 3, 2, 3, dtype=torch.float64)
    c[..., 0, :] = torch.tensor([2.0, 0.0, 0.5], dtype=torch.float64)     # 0.3 above table
    c[..., 1, :] = torch.tensor([0.0, 0.0, 1.35], dtype=torch.float64)    # 0.25 above ball
    radii = torch.tensor([0.05, 0.1], dtype=torch.float64)
    per_sphere = geo.sphere_clearances(c, radii)
    assert per_sphere.shape == (2, 3, 2)
    assert per_sphere[0, 0].tolist() == pytest.approx([0.25, 0.15])
    clear = geo.clearance(c, radii)
    assert clear.shape == (2, 3)
    assert torch.allclose(clear, torch.full((2, 3), 0.15, dtype=torch.float64))


def test_forbidden_excludes_allowed_contact():
    world = parse_world(SCENE)
    assert [o.name for o in world.forbidden()] == ['crate', 'ball']
    geo = WorldGeometry(world.forbidden(), torch.float64)
    # on the table top: 0 to the table, but the table is not in the forbidden geometry
    d = geo.nearest(torch.tensor([[2.0, 0.0, 0.2]], dtype=torch.float64))
    assert float(d) > 1.0


def test_empty_world_has_infinite_clearance():
    geo = WorldGeometry(empty_world().obstacles)
    assert len(geo) == 0
    assert geo.distance(torch.zeros(4, 3)).shape == (4, 0)
    assert torch.isinf(geo.clearance(torch.zeros(2, 3, 5, 3), torch.ones(5))).all()
    assert parse_world({'obstacles': []}).obstacles == ()
    assert parse_world({'obstacles': None}).obstacles == ()


def test_round_trip_through_yaml():
    world = parse_world(SCENE, 'scene')
    again = world_from_yaml(world.to_yaml(), 'again')
    assert again.obstacles == world.obstacles
    assert again.obstacles[2].contact_allowed and not again.obstacles[0].contact_allowed


def test_default_names_and_fields():
    w = parse_world({'obstacles': [{'type': 'sphere', 'position': [0, 0, 1], 'radius': 0.2}]})
    o = w.obstacles[0]
    assert (o.name, o.kind, o.radius, o.yaw, o.contact_allowed) == \
        ('sphere0', 'sphere', 0.2, 0.0, False)


@pytest.mark.parametrize('data, message', [
    ([1, 2], 'expected a mapping with an "obstacles" list'),
    ({'obstacle': []}, 'unknown key(s) obstacle'),
    ({'description': 'x'}, 'missing "obstacles"'),
    ({'obstacles': {'a': 1}}, '"obstacles" must be a list'),
    ({'obstacles': ['box']}, 'obstacles[0]: expected a mapping'),
    ({'obstacles': [{'type': 'cylinder', 'position': [0, 0, 0]}]},
     'obstacles[0].type: expected one of box, sphere'),
    ({'obstacles': [{'name': 'w', 'type': 'box', 'position': [0, 0, 0]}]},
     'obstacles[0] (w): missing "size"'),
    ({'obstacles': [{'name': 'w', 'type': 'box', 'position': [0, 0], 'size': [1, 1, 1]}]},
     'obstacles[0] (w).position: expected a list of 3 numbers'),
    ({'obstacles': [{'name': 'w', 'type': 'box', 'position': [0, 0, 0], 'size': [1, 0, 1]}]},
     'obstacles[0] (w).size: must be > 0'),
    ({'obstacles': [{'name': 'w', 'type': 'box', 'position': [0, 0, 'a'], 'size': [1, 1, 1]}]},
     'obstacles[0] (w).position: expected finite numbers'),
    ({'obstacles': [{'name': 'w', 'type': 'box', 'position': [0, 0, 0], 'size': [1, 1, 1],
                     'yaw': float('nan')}]}, 'obstacles[0] (w).yaw: expected finite numbers'),
    ({'obstacles': [{'name': 'w', 'type': 'box', 'position': [0, 0, 0], 'size': [1, 1, 1],
                     'radius': 1.0}]}, 'unknown key(s) radius for a box'),
    ({'obstacles': [{'name': 'b', 'type': 'sphere', 'position': [0, 0, 0], 'radius': 0.1,
                     'yaw': 1.0}]}, 'unknown key(s) yaw for a sphere'),
    ({'obstacles': [{'name': 'b', 'type': 'sphere', 'position': [0, 0, 0], 'radius': -0.1}]},
     'obstacles[0] (b).radius: must be > 0'),
    ({'obstacles': [{'name': 'b', 'type': 'sphere', 'position': [0, 0, 0], 'radius': 150}]},
     'obstacles[0] (b).radius: 150 m is beyond'),
    ({'obstacles': [{'name': 'b', 'type': 'sphere', 'position': [0, 0, 0], 'radius': 0.1,
                     'contact': 'yes'}]}, 'obstacles[0] (b).contact: expected "allowed"'),
    ({'obstacles': [{'name': 'b', 'type': 'sphere', 'position': [0, 0, 0], 'radius': 0.1},
                    {'name': 'b', 'type': 'sphere', 'position': [1, 0, 0], 'radius': 0.1}]},
     'obstacles[1]: name "b" is already used by obstacles[0]'),
    ({'obstacles': [], 'goals': {'position': [0, 0, 0]}}, '"goals" must be a list'),
    ({'obstacles': [], 'robot': 3}, '"robot" must be a robot name'),
])
def test_errors_name_the_file_entry_and_key(data, message):
    with pytest.raises(WorldFileError) as err:
        parse_world(data, 'worlds/bad.yaml')
    text = str(err.value)
    assert text.startswith('worlds/bad.yaml: ')
    assert message in text


def test_file_errors(tmp_path):
    with pytest.raises(WorldFileError, match='cannot read world file'):
        load_world(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('obstacles: [ {name: a\n')
    with pytest.raises(WorldFileError, match=f'{bad}: invalid YAML'):
        load_world(bad)
    bad.write_text('obstacles:\n  - {name: a, type: box, position: [0, 0, 0]}\n')
    with pytest.raises(WorldFileError, match=r'bad.yaml: obstacles\[0\] \(a\): missing "size"'):
        load_world(bad)
    # a world-file error is a config error, which the nodes already report and reject
    from hmppi_ros.core.description import ConfigError
    assert issubclass(WorldFileError, ConfigError)


def test_resolve_world_by_name_or_path(tmp_path):
    assert resolve_world('wall') == worlds_dir() / 'wall.yaml'
    assert resolve_world(str(tmp_path / 'x.yaml')) == tmp_path / 'x.yaml'
    with pytest.raises(WorldFileError, match="unknown world 'nowhere'; shipped worlds: \\["):
        resolve_world('nowhere')


def test_differentiable_kernels_agree_and_give_the_surface_normal():
    world = parse_world(SCENE)
    fast = WorldGeometry(world.obstacles, torch.float64)
    smooth = WorldGeometry(world.obstacles, torch.float64, differentiable=True)
    g = torch.Generator().manual_seed(3)
    pts = torch.rand(400, 3, generator=g, dtype=torch.float64) * 2.0 - 0.5
    assert torch.allclose(fast.distance(pts), smooth.distance(pts), atol=1e-12)
    # 0.05 outside the crate's +x face and 0.2 above the ball: gradients u and +z
    p = torch.tensor([local(0.25, 0.0, 0.0), [0.0, 0.0, 1.3]], dtype=torch.float64,
                     requires_grad=True)
    smooth.nearest(p).sum().backward()
    assert p.grad.tolist() == [pytest.approx(list(U)), pytest.approx([0.0, 0.0, 1.0])]


# --------------------------------------------------------------------------------------------
# The collision cost terms (core/costs/obstacle.py).

from hmppi_ros.core.config import ObstacleCostConfig, SelfCollisionCostConfig  # noqa: E402
from hmppi_ros.core.costs import CostContext, Rollout  # noqa: E402
from hmppi_ros.core.costs.obstacle import (link_joint_depths, ObstacleCost,  # noqa: E402
                                           self_collision_pairs, SelfCollisionCost)
from hmppi_ros.core.description import load_robot  # noqa: E402
from hmppi_ros.core.robot import ArmKinematics  # noqa: E402


def cost_context(robot, world=None, dtype=torch.float32, horizon=20):
    """A cost context on a uniform 0.02 s grid of ``horizon`` steps."""
    robot = load_robot(robot) if isinstance(robot, str) else robot
    return CostContext(robot=robot, dtype=dtype, dt=torch.full((horizon,), 0.02, dtype=dtype),
                       world=world)


class ReferenceSpheres:
    """Collision-sphere centres through pytorch-kinematics, every link frame (slow, independent).

    :param robot: robot description or name
    :param dtype: torch dtype
    """

    def __init__(self, robot, dtype=torch.float64):
        self.robot = load_robot(robot) if isinstance(robot, str) else robot
        self.kin = ArmKinematics(self.robot, dtype=dtype)
        r = self.robot
        spheres = list(r.collision_spheres)
        base = list(r.base.collision_spheres) if r.base is not None else []
        self.links = [s.link for s in spheres]
        self.centers = torch.tensor([s.center for s in spheres], dtype=dtype)
        self.base_centers = torch.tensor([s.center for s in base], dtype=dtype).reshape(-1, 3)
        self.radii = torch.tensor([s.radius for s in spheres + base], dtype=dtype)
        self.mount = torch.tensor(r.arm_mount, dtype=dtype)

    def points(self, q, base=None):
        """World positions of the sphere centres (arm spheres, then base spheres).

        :param q: ``(N, n_joints)`` joint positions, rad
        :param base: ``(N, 3)`` base poses ``x, y, yaw`` or None
        :returns: ``(N, S, 3)``
        """
        frames = self.kin.chain.forward_kinematics(self.kin._chain_input(q), end_only=False)
        arm = []
        for link, c in zip(self.links, self.centers):
            m = frames[link].get_matrix().to(q.dtype)                    # (N, 4, 4)
            arm.append(m[:, :3, :3] @ c + m[:, :3, 3])
        n = q.shape[0]
        local = torch.stack(arm, 1) if arm else q.new_zeros(n, 0, 3)
        if self.robot.base is None:
            return local
        local = torch.cat([local + self.mount, self.base_centers.expand(n, -1, -1)], 1)
        if base is None:
            return local
        c, s = torch.cos(base[:, 2:3]), torch.sin(base[:, 2:3])
        x = c * local[..., 0] - s * local[..., 1] + base[:, 0:1]
        y = s * local[..., 0] + c * local[..., 1] + base[:, 1:2]
        return torch.stack([x, y, local[..., 2]], -1)


def rollout_of(q, base=None):
    """A (K, H) rollout with only positions (the terms read q and base)."""
    return Rollout(q, q, q, torch.zeros(q.shape[1], dtype=q.dtype), base, base, None)


@pytest.mark.parametrize('name', ['fixed', 'mobile', 'iiwa'])
def test_sphere_centres_match_pytorch_kinematics(name):
    robot = load_robot(name)
    ctx = cost_context(robot, None, torch.float64, horizon=4)
    term = ObstacleCost(ObstacleCostConfig(), ctx)
    g = torch.Generator().manual_seed(2)
    q = torch.as_tensor(robot.ready_q) + 0.7 * torch.randn(3, 4, robot.n_joints, generator=g,
                                                           dtype=torch.float64)
    base = None
    if robot.mobile:
        base = torch.randn(3, 4, 3, generator=g, dtype=torch.float64)
    ref = ReferenceSpheres(robot).points(q.reshape(12, -1),
                                         None if base is None else base.reshape(12, 3))
    keep = moving(robot)
    assert sum(keep) < len(keep) or robot.mobile        # a fixed base's own spheres are left out
    assert torch.allclose(term.centers(rollout_of(q, base)), ref[:, keep], atol=1e-12)


def moving(robot):
    """Mask of the spheres that move with the joints or the base (the obstacle term's)."""
    arm = [robot.mobile or s.link != robot.base_link for s in robot.collision_spheres]
    return torch.tensor(arm + [True] * (len(robot.base.collision_spheres) if robot.mobile
                                        else 0))


def ready_spheres(robot, base=None):
    """Sphere centres (pytorch-kinematics) and radii at the ready pose, ``(S, 3)``, ``(S,)``."""
    ref = ReferenceSpheres(robot)
    q = torch.as_tensor(robot.ready_q, dtype=torch.float64)[None]
    b = None if base is None else torch.as_tensor(base, dtype=torch.float64)[None]
    return ref.points(q, b)[0], ref.radii


def ball_cost(centres, radii, ball, ball_radius, weight, margin):
    """The obstacle cost of one ball, sphere by sphere with plain sphere-sphere distances."""
    ball = torch.as_tensor(ball, dtype=torch.float64)
    gaps = (centres - ball).norm(dim=-1) - radii - ball_radius
    return weight * torch.relu(margin - gaps).sum().item(), gaps


def test_obstacle_cost_is_weighted_intrusion_into_the_margin():
    robot = load_robot('fixed')
    centres, radii = ready_spheres(robot)
    keep = moving(robot)
    centres, radii = centres[keep], radii[keep]
    k = int(torch.argmin(centres[:, 2] - radii))          # the lowest sphere (hand pointing down)
    # a ball 0.02 below that sphere: clearance 0.02, 0.03 inside the 0.05 margin
    ball = (centres[k] - torch.tensor([0.0, 0.0, radii[k] + 0.05 + 0.02],
                                      dtype=torch.float64)).tolist()
    expected, gaps = ball_cost(centres, radii, ball, 0.05, 200.0, 0.05)
    assert float(gaps.min()) == pytest.approx(0.02)
    world = parse_world({'obstacles': [{'name': 'ball', 'type': 'sphere', 'position': ball,
                                        'radius': 0.05}]})
    term = ObstacleCost(ObstacleCostConfig(weight=200.0, margin=0.05),
                        cost_context(robot, world, torch.float64, horizon=2))
    q = torch.as_tensor(robot.ready_q, dtype=torch.float64).expand(1, 2, -1)
    clear = term.clearances(rollout_of(q))
    # The term checks the spheres that can reach the ball (the rest are culled): among them
    # the costing ones, and every sphere it leaves out is beyond the margin here too.
    rows = term.sphere_rows
    index = torch.nonzero(keep).flatten().tolist()
    checked = [index.index(i) for i in rows]
    assert clear[0, 0].tolist() == pytest.approx(gaps[checked].tolist(), abs=1e-9)
    assert 0 < len(rows) < len(index)
    left_out = [i for i in range(len(index)) if i not in checked]
    assert float(gaps[left_out].min()) > 0.05
    assert expected >= 200.0 * 0.03
    assert term(rollout_of(q)).tolist() == [pytest.approx([expected] * 2)]


def test_obstacle_cost_world_switch_and_allowed_contact():
    robot = load_robot('fixed')
    centres, radii = ready_spheres(robot)
    keep = moving(robot)
    centres, radii = centres[keep], radii[keep]
    k = int(torch.argmin(centres[:, 2] - radii))
    top = float(centres[k, 2] - radii[k]) - 0.01      # 0.01 below the lowest sphere
    table = {'name': 'table', 'type': 'box', 'position': [0.0, 0.0, top - 0.05],
             'size': [2.0, 2.0, 0.1], 'contact': 'allowed'}     # under every sphere
    world = parse_world({'obstacles': [table]})
    q = torch.as_tensor(robot.ready_q, dtype=torch.float64).expand(2, 3, -1)
    ctx = cost_context(robot, world, torch.float64, horizon=3)
    assert torch.all(ObstacleCost(ObstacleCostConfig(), ctx)(rollout_of(q)) == 0.0)
    strict = ObstacleCost(ObstacleCostConfig(weight=100.0, include_allowed=True), ctx)
    heights = centres[:, 2] - radii - top                # each sphere's gap above the top
    expected = 100.0 * torch.relu(0.05 - heights).sum().item()
    assert expected >= 100.0 * 0.04
    assert strict(rollout_of(q))[0, 0].item() == pytest.approx(expected)
    strict.set_world(empty_world())
    assert torch.all(strict(rollout_of(q)) == 0.0)
    strict.set_world(None)
    assert torch.all(strict(rollout_of(q)) == 0.0)


def test_mobile_obstacle_cost_follows_the_base():
    robot = load_robot('mobile')
    pose = [1.0, 2.0, math.pi / 2]
    centres, radii = ready_spheres(robot, pose)
    # turned 90 degrees at (1, 2): the base sphere at (0.15, 0.15, 0.22) in the base frame
    # sits at (1 - 0.15, 2 + 0.15, 0.22) in the world
    k = len(robot.collision_spheres) + [s.center for s in robot.base.collision_spheres].index(
        (0.15, 0.15, 0.22))
    assert centres[k].tolist() == pytest.approx([0.85, 2.15, 0.22])
    ball = [0.85, 2.15, 0.22 + float(radii[k]) + 0.04 + 0.1]     # 0.04 above that sphere
    expected, gaps = ball_cost(centres, radii, ball, 0.1, 10.0, 0.05)
    assert float(gaps[k]) == pytest.approx(0.04)
    world = parse_world({'obstacles': [{'name': 'post', 'type': 'sphere', 'position': ball,
                                        'radius': 0.1}]})
    term = ObstacleCost(ObstacleCostConfig(weight=10.0, margin=0.05),
                        cost_context(robot, world, torch.float64, horizon=1))
    q = torch.as_tensor(robot.ready_q, dtype=torch.float64).view(1, 1, -1)
    base = torch.tensor([[pose]], dtype=torch.float64)
    assert term.clearances(rollout_of(q, base))[0, 0].tolist() == pytest.approx(
        gaps.tolist(), abs=1e-9)
    assert float(term(rollout_of(q, base))) == pytest.approx(expected)
    assert expected >= 10.0 * 0.01
    # at the origin the same post is far away
    assert float(term(rollout_of(q, torch.zeros(1, 1, 3, dtype=torch.float64)))) == 0.0


def test_self_collision_pairs_skip_neighbours_and_ready_overlaps():
    robot = load_robot('mobile')
    kin = ArmKinematics(robot, dtype=torch.float64)
    depth = link_joint_depths(kin)
    assert depth['panda_link8'] == depth['panda_link7'] == depth['panda_hand'] == 7
    assert depth['base_link'] == depth['panda_link0'] == 0
    i, j = self_collision_pairs(robot, margin=0.02, kin=kin)
    links = kin.sphere_links
    pairs = [(links[a], links[b]) for a, b in zip(i.tolist(), j.tolist())]
    assert pairs
    assert all(abs(depth[a] - depth[b]) >= 2 for a, b in pairs)
    assert not {('panda_link7', 'panda_hand'), ('panda_link1', 'base_link')} & set(pairs)
    assert ('panda_hand', 'base_link') in pairs                  # the hand can hit the base
    centres, radii = ready_spheres(robot)
    gaps = [(centres[a] - centres[b]).norm().item() - radii[a].item() - radii[b].item()
            for a, b in zip(i.tolist(), j.tolist())]
    assert min(gaps) >= 0.02                                   # clear at the ready pose


def test_self_collision_cost_zero_at_ready_positive_when_folded():
    robot = load_robot('fixed')
    term = SelfCollisionCost(SelfCollisionCostConfig(weight=100.0, margin=0.02),
                             cost_context(robot, None, torch.float64, horizon=2))
    ready = torch.as_tensor(robot.ready_q, dtype=torch.float64)
    folded = ready.clone()
    folded[1], folded[3], folded[5] = 1.7, -3.0, 0.0     # elbow folded, hand swung to the base
    q = torch.stack([ready, folded]).view(2, 1, -1).expand(2, 2, -1)
    cost = term(rollout_of(q))
    assert torch.all(cost[0] == 0.0)
    assert float(term.gaps(rollout_of(q))[1, 0].min()) < 0.0
    assert torch.all(cost[1] > 1.0)


# --------------------------------------------------------------------------------------------
# The shipped worlds (worlds/*.yaml): valid, the robot starts clear, every built-in goal's
# straight path is blocked, and the hand fits at the goal.

SHIPPED = sorted(p.stem for p in (ROOT / 'worlds').glob('*.yaml'))
MARGIN = 0.05      # the obstacle term's default margin, m


def hand_spheres(robot):
    """End-effector spheres: centres ``(E, 3)`` in the ee frame and radii ``(E,)``."""
    spheres = [s for s in robot.collision_spheres if s.link == robot.ee_link]
    return (torch.tensor([s.center for s in spheres], dtype=torch.float64),
            torch.tensor([s.radius for s in spheres], dtype=torch.float64))


def quat_matrix(q):
    x, y, z, w = (v / math.sqrt(sum(c * c for c in q)) for v in q)
    return torch.tensor([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]],
                        dtype=torch.float64)


def start_hand(robot):
    """The hand position at the ready pose (base at the origin), via pytorch-kinematics."""
    kin = ArmKinematics(robot, dtype=torch.float64)
    p, _ = kin.forward_reference(torch.as_tensor(robot.ready_q, dtype=torch.float64)[None])
    return p[0] + torch.as_tensor(robot.arm_mount, dtype=torch.float64)


def test_every_kind_of_world_is_shipped():
    assert {'wall', 'shelf', 'table', 'mobile_wall', 'mobile_table'} <= set(SHIPPED)
    kinds = {load_world(ROOT / 'worlds' / f'{n}.yaml').robot for n in SHIPPED}
    assert {'fixed', 'mobile'} <= kinds


@pytest.mark.parametrize('name', SHIPPED)
def test_shipped_world_starts_clear_and_blocks_every_goal(name):
    world = load_world(ROOT / 'worlds' / f'{name}.yaml')
    robot = load_robot(world.robot)
    assert world.description and len(world.goals) >= 5
    geo = WorldGeometry(world.forbidden(), torch.float64)
    # the ready pose at the start is clear by more than the margin (every sphere)
    centres, radii = ready_spheres(robot, [0.0, 0.0, 0.0] if robot.mobile else None)
    assert float(geo.sphere_clearances(centres, radii).min()) > MARGIN
    local, r_hand = hand_spheres(robot)
    start = start_hand(robot)
    t = torch.linspace(0.0, 1.0, 201, dtype=torch.float64)[:, None]
    from hmppi_ros.experiments.goals import parse_goals
    goals = parse_goals(list(world.goals), f'{name}.yaml')   # the goal-file format
    for g in goals:
        rot = quat_matrix(g.orientation)
        goal = torch.tensor(g.position, dtype=torch.float64)
        at_goal = goal + local @ rot.T                          # hand spheres at the goal
        assert float(geo.sphere_clearances(at_goal, r_hand).min()) > MARGIN, g.name
        # the hand carried along the straight line (in the goal's orientation) hits something
        line = start + t * (goal - start)                       # (T, 3)
        hand = line[:, None, :] + (local @ rot.T)[None]         # (T, E, 3)
        blocked = float(geo.sphere_clearances(hand, r_hand).min()) < 0.0
        if robot.mobile:
            # or the base, driven straight at the goal, runs into it
            base_local = torch.tensor([s.center for s in robot.base.collision_spheres],
                                      dtype=torch.float64)
            base_r = torch.tensor([s.radius for s in robot.base.collision_spheres],
                                  dtype=torch.float64)
            xy = torch.cat([goal[:2], torch.zeros(1, dtype=torch.float64)])
            base = (t * xy)[:, None, :] + base_local[None]
            blocked |= float(geo.sphere_clearances(base, base_r).min()) < 0.0
        assert blocked, f'{name}: the straight path to {g.name} is free'


@pytest.mark.parametrize('name', ['fixed', 'mobile'])
def test_level_shares_one_sphere_pass_with_the_terms(name):
    """The level's one chain pass (hand frames and sphere-carrying link frames) gives the
    terms the same costs as their own kinematics, and the hand frames of forward_world."""
    from hmppi_ros.core.config import config_path, load_config
    from hmppi_ros.core.storm import StormPlanner
    cfg = load_config(config_path(name), 'hmppi_planner')
    cfg.num_samples, cfg.world_file = 16, 'wall' if name == 'fixed' else 'mobile_wall'
    cfg.costs = [c for c in cfg.costs if c not in ('obstacle', 'self_collision')] + [
        'obstacle', 'self_collision']
    planner = StormPlanner(cfg)
    assert planner.needs_spheres
    g = torch.Generator().manual_seed(5)
    robot = planner.robot
    q0 = torch.as_tensor(robot.ready_q, dtype=torch.float32)
    actions = 2.0 * torch.randn(planner.actions.shape, generator=g)
    base0 = torch.tensor([0.3, -0.2, 0.4]) if robot.mobile else None
    costs, rollout = planner.evaluate(actions, q0, torch.zeros_like(q0), base0)
    assert rollout.sphere_frames is None and rollout.spheres is None     # dropped after use
    qr = rollout.q.reshape(-1, robot.n_joints)
    br = None if rollout.base is None else rollout.base.reshape(-1, 3)
    ee, frames = planner.kinematics.forward_world_with_frames(qr, br)
    shared = Rollout(rollout.q, rollout.qd, rollout.qdd, rollout.dt, rollout.base,
                     rollout.base_vel, ee, spheres=planner.kinematics.centres_from_frames(frames))
    assert shared.spheres.shape[0] == ArmKinematics(robot).n_spheres
    own = Rollout(rollout.q, rollout.qd, rollout.qdd, rollout.dt, rollout.base,
                  rollout.base_vel, None)
    for term in planner.terms:
        if term.name in ('obstacle', 'self_collision'):
            assert torch.allclose(term(shared), term(own), atol=1e-4), term.name
    ref = ArmKinematics(robot).forward_world(qr, br)
    assert torch.allclose(ee.p, ref.p, atol=1e-5)
    assert torch.allclose(ee.z, ref.z, atol=1e-5)


@pytest.mark.parametrize('name', ['fixed', 'mobile'])
def test_linearised_obstacle_term_stays_close_to_the_exact_one(name):
    """The controller's first-order sphere model: costs within 2 % of the exact term over
    40 ms rollouts from a moving state, and a fresh model once the state moves on."""
    from hmppi_ros.core.config import ControllerObstacleCostConfig
    robot = load_robot(name)
    block = {'name': 'block', 'type': 'box', 'position': [0.45, 0.0, 0.45],
             'size': [0.3, 0.3, 0.05]}
    world = parse_world({'obstacles': [block]})
    ctx = cost_context(robot, world, torch.float32, horizon=2)
    exact = ObstacleCost(ObstacleCostConfig(weight=100.0, margin=0.3), ctx)
    lin = ObstacleCost(ControllerObstacleCostConfig(weight=100.0, margin=0.3), ctx)
    assert lin.linearize and not lin.needs_spheres and exact.needs_spheres
    g = torch.Generator().manual_seed(3)
    q0 = torch.as_tensor(robot.ready_q, dtype=torch.float32)
    qd = torch.full((robot.n_joints,), 1.0)                       # 1 rad/s on every joint
    t = torch.tensor([0.02, 0.04])
    q = (q0 + qd * t[:, None])[None] + 0.004 * torch.randn(64, 2, robot.n_joints, generator=g)
    q[0, 0] = q0 + qd * 0.02
    base = (torch.tensor([0.2, -0.1, 0.3]).expand(64, 2, 3).contiguous() if robot.mobile
            else None)
    r = rollout_of(q, base)
    a, b = exact(r), lin(r)
    assert float(a.min()) > 1.0                                  # every state is costed
    assert torch.allclose(a, b, rtol=0.02), float(((a - b).abs() / a).max())
    first = list(lin._q_lin)
    lin(rollout_of(q + 0.01, base))                               # within 0.02 rad: kept
    assert lin._q_lin == first
    lin(rollout_of(q + 0.05, base))                               # beyond: a new model
    assert lin._q_lin != first


def test_compiled_obstacle_kernel_matches_the_eager_term():
    """obstacle.compile: the fused kernel (spheres placed from the link frames inside it)
    gives the eager term's costs on a planner's rollouts (float32 rounding only)."""
    from hmppi_ros.core.config import config_path, load_config
    from hmppi_ros.core.storm import StormPlanner
    cfg = load_config(config_path('fixed'), 'hmppi_planner')
    cfg.num_samples, cfg.world_file = 32, 'wall'
    cfg.obstacle.compile, cfg.obstacle.margin = True, 0.2     # a margin that costs many states
    planner = StormPlanner(cfg)
    term = next(t for t in planner.terms if t.name == 'obstacle')
    assert term.compile and term.needs_sphere_frames and not term.needs_spheres
    g = torch.Generator().manual_seed(9)
    q0 = torch.as_tensor(planner.robot.ready_q, dtype=torch.float32)
    actions = 3.0 * torch.randn(planner.actions.shape, generator=g)
    rollout = planner.integrator.rollout_joint_major(q0, torch.zeros_like(q0), actions)
    fused = term(rollout)                      # no frames on the rollout: its own pass
    term.needs_sphere_frames = False           # the eager path on the same rollout
    eager = term(rollout)
    assert int((eager > 0).sum()) > 100
    assert torch.allclose(fused, eager, rtol=1e-4, atol=1e-3)
