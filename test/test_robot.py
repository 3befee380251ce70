"""Batched FK from robot descriptions: the fused fast path matches pytorch-kinematics and PyBullet.

Every shipped robot (``fixed``, ``mobile``, ``iiwa``) and a synthetic arm with joints about
x, y, -z and a skew axis, a prismatic joint and a held joint on the chain: end effector and
collision-sphere centres to 1e-5 m against PyBullet's ``getLinkState`` in the world the
simulator loads.
"""

import textwrap

import numpy as np
import pytest
import torch

from hmppi_ros.core.config import SimConfig
from hmppi_ros.core.description import ConfigError, load_robot
from hmppi_ros.core.robot import ArmKinematics, quat_to_matrix

ROBOTS = ('fixed', 'mobile', 'iiwa')


def random_q(robot, n, seed=0, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    lo = torch.as_tensor(robot.q_min, dtype=dtype)
    hi = torch.as_tensor(robot.q_max, dtype=dtype)
    return lo + (hi - lo) * torch.rand(n, robot.n_joints, dtype=dtype, generator=g)


@pytest.mark.parametrize('name', ROBOTS)
def test_fast_fk_matches_pytorch_kinematics(name):
    kin = ArmKinematics(name, dtype=torch.float64)
    q = random_q(kin.robot, 2000)
    p, r = kin.forward(q)
    p_ref, r_ref = kin.forward_reference(q)
    assert (p - p_ref).abs().max() < 1e-5
    assert (r - r_ref).abs().max() < 1e-5


@pytest.mark.parametrize('name', ROBOTS)
def test_fast_fk_float32_close_to_float64(name):
    robot = load_robot(name)
    q = random_q(robot, 500, seed=1)
    p64, r64 = ArmKinematics(robot, dtype=torch.float64).forward(q)
    p32, r32 = ArmKinematics(robot).forward(q.float())
    assert (p32.double() - p64).abs().max() < 1e-5
    assert (r32.double() - r64).abs().max() < 1e-5


def world_link_frames(world, links):
    """``{link: (pos (3,), rot (3, 3))}`` of the world's robot, PyBullet forward kinematics."""
    out = {}
    for link in links:
        pos, quat = world.link_pose(link)
        out[link] = (np.asarray(pos), quat_to_matrix(quat))
    return out


@pytest.mark.parametrize('name', ROBOTS)
def test_fk_and_sphere_centres_match_pybullet(name):
    pb = pytest.importorskip('pybullet')
    from hmppi_ros.sim.world import World
    robot = load_robot(name)
    kin = ArmKinematics(robot, dtype=torch.float64)
    q = random_q(robot, 40, seed=2)
    base = None
    if robot.mobile:
        g = torch.Generator().manual_seed(3)
        base = (torch.rand(len(q), 3, dtype=torch.float64, generator=g) - 0.5) * torch.tensor(
            [4.0, 4.0, 2 * np.pi], dtype=torch.float64)
    p, r = kin.forward(q, base)
    pts = kin.points(q, base)
    assert pts.shape == (len(q), kin.n_spheres, 3)
    links = sorted(set(kin.sphere_links) | {robot.ee_link})
    with World(SimConfig(robot=name)) as world:
        for i in range(len(q)):
            for j, v in zip(world._arm, q[i].tolist()):
                pb.resetJointState(world.body, j, v, physicsClientId=world.client_id)
            if base is not None:
                world.set_base_pose(*base[i].tolist())
            frames = world_link_frames(world, links)
            pos, rot = frames[robot.ee_link]
            np.testing.assert_allclose(p[i].numpy(), pos, atol=1e-5)
            np.testing.assert_allclose(r[i].numpy(), rot, atol=1e-5)
            spheres = list(robot.collision_spheres) + list(
                robot.base.collision_spheres if robot.base else [])
            for k, s in enumerate(spheres):
                link_pos, link_rot = frames[s.link]
                np.testing.assert_allclose(pts[i, k].numpy(), link_pos + link_rot @ s.center,
                                           atol=1e-5)


def test_sphere_radii_and_links_follow_the_description():
    kin = ArmKinematics('mobile')
    robot = kin.robot
    assert kin.n_spheres == len(robot.collision_spheres) + len(robot.base.collision_spheres)
    assert kin.sphere_links[-1] == robot.base.link
    np.testing.assert_allclose(kin.sphere_radii.numpy(),
                               [s.radius for s in robot.collision_spheres]
                               + [s.radius for s in robot.base.collision_spheres], rtol=1e-6)


def test_mobile_base_composition_eq7():
    kin = ArmKinematics('fixed', dtype=torch.float64, arm_mount=(0.1, 0.0, 0.34))
    q = random_q(kin.robot, 50, seed=4)
    base = torch.tensor([[1.0, -2.0, np.pi / 2]], dtype=torch.float64).expand(50, 3)
    p, r = kin.forward(q, base)
    p_arm, r_arm = kin.forward(q)
    rz = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    expected_p = (rz @ (p_arm + torch.tensor([0.1, 0.0, 0.34], dtype=torch.float64)).T).T
    expected_p = expected_p + torch.tensor([1.0, -2.0, 0.0], dtype=torch.float64)
    assert (p - expected_p).abs().max() < 1e-12
    assert (r - rz @ r_arm).abs().max() < 1e-12


# A synthetic arm: joints about x, -z, y, a skew axis and a prismatic joint, a held revolute
# joint in the middle of the chain and a branch (a second tip) off the chain.
SKEW_URDF = textwrap.dedent('''\
    <robot name="skew">
      <link name="root"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01"
        ixy="0" ixz="0" iyz="0"/></inertial></link>
      {links}
      {joints}
    </robot>''')
JOINTS = [  # name, type, axis, origin xyz, origin rpy
    ('a1', 'revolute', '1 0 0', '0 0 0.1', '0 0 0'),
    ('a2', 'revolute', '0 0 -1', '0.05 0 0.2', '0.3 0 0'),
    ('held', 'revolute', '0 1 0', '0 0.1 0.1', '0 0.2 0'),
    ('a3', 'revolute', '0 1 0', '0 0 0.15', '0 0 0.5'),
    ('a4', 'revolute', '0.6 0 0.8', '0.1 0 0.1', '0.1 0.2 0.3'),
    ('a5', 'prismatic', '0 0 1', '0 0 0.1', '0 0 0'),
]


def skew_files(tmp_path):
    links, joints = [], []
    parent = 'root'
    for k, (name, kind, axis, xyz, rpy) in enumerate(JOINTS):
        child = f'l{k}'
        links.append(f'<link name="{child}"><inertial><mass value="0.5"/><inertia ixx="0.001" '
                     'iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>')
        joints.append(f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child '
                      f'link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
                      '<limit lower="-3" upper="3" effort="10" velocity="1"/></joint>')
        parent = child
    links.append('<link name="tip"/>')
    joints.append(f'<joint name="tip_joint" type="fixed"><parent link="{parent}"/><child '
                  'link="tip"/><origin xyz="0.02 0.03 0.05" rpy="0 0.4 0"/></joint>')
    urdf = tmp_path / 'skew.urdf'
    urdf.write_text(SKEW_URDF.format(links='\n'.join(links), joints='\n'.join(joints)))
    desc = tmp_path / 'skew.yaml'
    moving = [j[0] for j in JOINTS if j[0] != 'held']
    desc.write_text(textwrap.dedent(f'''\
        name: skew
        description: synthetic test arm
        urdf: skew.urdf
        base_link: root
        ee_link: tip
        ft_link: tip
        joints: {moving}
        held_joints: {{held: 0.7}}
        q_min: [-3, -3, -3, -3, -0.1]
        q_max: [3, 3, 3, 3, 0.1]
        qd_max: [1, 1, 1, 1, 1]
        tau_max: [10, 10, 10, 10, 10]
        ready_q: [0, 0, 0, 0, 0]
        kp: [1, 1, 1, 1, 1]
        kd: [1, 1, 1, 1, 1]
        shoulder_height: 0.1
        reach: 0.5
        collision_spheres:
          - {{link: root, center: [0.0, 0.0, 0.05], radius: 0.05}}
          - {{link: l2, center: [0.01, 0.02, 0.03], radius: 0.05}}
          - {{link: tip, center: [0.0, 0.0, 0.01], radius: 0.02}}
        arm_mount: [0, 0, 0]
        base: null
        '''))
    return desc


def test_any_axis_prismatic_and_held_joints(tmp_path):
    pb = pytest.importorskip('pybullet')
    from hmppi_ros.sim.world import World
    desc = skew_files(tmp_path)
    kin = ArmKinematics(str(desc), dtype=torch.float64)
    robot = kin.robot
    q = random_q(robot, 60, seed=6)
    p, r = kin.forward(q)
    p_ref, r_ref = kin.forward_reference(q)
    assert (p - p_ref).abs().max() < 1e-6 and (r - r_ref).abs().max() < 1e-6
    pts = kin.points(q)
    with World(SimConfig(robot=str(desc), gravity=0.0)) as world:
        assert world.joint_names == list(robot.joints)   # 'held' is welded: not movable
        for i in range(len(q)):
            for j, v in zip(world._arm, q[i].tolist()):
                pb.resetJointState(world.body, j, v, physicsClientId=world.client_id)
            frames = world_link_frames(world, ['root', 'l2', 'tip'])
            np.testing.assert_allclose(p[i].numpy(), frames['tip'][0], atol=1e-6)
            np.testing.assert_allclose(r[i].numpy(), frames['tip'][1], atol=1e-6)
            for k, s in enumerate(robot.collision_spheres):
                lp, lr = frames[s.link]
                np.testing.assert_allclose(pts[i, k].numpy(), lp + lr @ s.center, atol=1e-6)


def test_chain_mismatch_is_reported(tmp_path):
    desc = skew_files(tmp_path)
    bad = tmp_path / 'bad.yaml'
    bad.write_text(desc.read_text().replace('held_joints: {held: 0.7}', 'held_joints: {}'))
    with pytest.raises(ConfigError, match=r"bad.yaml: URDF joint 'held' between root and tip "
                       r'is neither in joints nor in held_joints'):
        ArmKinematics(str(bad))
    bad2 = tmp_path / 'bad2.yaml'
    bad2.write_text(desc.read_text().replace('link: l2,', 'link: nowhere,'))
    with pytest.raises(ConfigError, match=r"collision spheres on links \['nowhere'\] outside "
                       r'the chain root -> tip'):
        ArmKinematics(str(bad2))


@pytest.mark.parametrize('name', ['fixed', 'iiwa', 'mobile'])
def test_sphere_jacobian_matches_central_differences_of_points(name):
    """sphere_jacobian (one numpy pass) against the batched points() and its differences."""
    robot = load_robot(name)
    kin = ArmKinematics(robot, dtype=torch.float64)
    q = np.asarray(robot.ready_q) + np.linspace(-0.4, 0.4, robot.n_joints)
    centres, jac = kin.sphere_jacobian(q)
    s_arm = len(robot.collision_spheres)
    mount = np.asarray(robot.arm_mount) if robot.base is not None else np.zeros(3)

    def pts(x):
        return kin.points(torch.as_tensor(x)[None])[0].numpy()[:s_arm] - mount

    assert np.abs(centres - pts(q)).max() < 1e-12
    eps = 1e-6
    for j in range(robot.n_joints):
        d = np.zeros(robot.n_joints)
        d[j] = eps
        column = (pts(q + d) - pts(q - d)) / (2 * eps)
        assert np.abs(jac[:, :, j] - column).max() < 1e-8, j
    assert np.all(jac[0, :, 1:] == 0.0)          # the first sphere moves with joint 1 at most
