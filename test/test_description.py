"""Robot descriptions: the shipped ones load with their facts; bad ones name file and key."""

import textwrap

import numpy as np
import pytest

from hmppi_ros.core.description import (ConfigError, load_robot, resolve_urdf, robot_names,
                                        robots_dir)


def test_shipped_descriptions():
    assert robot_names() == ['fixed', 'iiwa', 'mobile']
    fixed = load_robot('fixed')
    assert fixed.joints == tuple(f'panda_joint{i}' for i in range(1, 8))
    assert fixed.n_joints == 7 and fixed.n_base == 0 and fixed.n_action == 7
    assert not fixed.mobile and fixed.base_joint_names == ()
    np.testing.assert_allclose(fixed.tau_max, [87.0] * 4 + [12.0] * 3)   # DESIGN §4
    np.testing.assert_allclose(fixed.qd_max, [2.175] * 4 + [2.61] * 3)
    assert fixed.held_joints == {'panda_finger_joint1': 0.04, 'panda_finger_joint2': 0.04}
    np.testing.assert_allclose(fixed.posture_weights, [1, 1, 1, 1, 1, 0.5, 0.5])
    mobile = load_robot('mobile')
    assert mobile.joints == fixed.joints and mobile.mobile and mobile.n_action == 10
    assert mobile.base_joint_names == ('base_x', 'base_y', 'base_yaw')
    assert mobile.arm_mount == (0.0, 0.0, 0.34) and mobile.base.wheel_radius == 0.05
    assert mobile.urdf_path().name == 'panda.urdf'
    assert mobile.base_urdf_path().name == 'tidybot_base.urdf'
    iiwa = load_robot('iiwa')
    assert iiwa.joints == tuple(f'lbr_iiwa_joint_{i}' for i in range(1, 8))
    assert iiwa.ee_link == 'lbr_iiwa_link_7' and iiwa.held_joints == {} and not iiwa.mobile
    # LBR iiwa 7 R800 datasheet (DESIGN §7), not the URDF's 300 N*m and 10 rad/s.
    np.testing.assert_allclose(iiwa.tau_max, [176, 176, 110, 110, 110, 40, 40])
    np.testing.assert_allclose(np.degrees(iiwa.q_max), [170, 120, 170, 120, 170, 120, 175],
                               atol=0.01)   # 4 decimals of rad in the file
    np.testing.assert_allclose(np.degrees(iiwa.qd_max), [98, 98, 100, 130, 140, 180, 180],
                               atol=0.01)
    np.testing.assert_allclose(iiwa.q_min, -iiwa.q_max)
    np.testing.assert_allclose(iiwa.posture_weights, 1.0)
    assert load_robot('iiwa') is iiwa     # cached


def write(tmp_path, text, name='arm.yaml'):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return str(p)


def test_unknown_robot_lists_the_known_ones():
    with pytest.raises(ConfigError, match=r"unknown robot 'tank'; robots: \['fixed', 'iiwa', "
                       r"'mobile'\] \(or a path to a description YAML\)"):
        load_robot('tank')
    with pytest.raises(ConfigError, match=r'robot description .*nowhere.yaml not found'):
        load_robot('/nowhere.yaml')


def test_unknown_and_missing_keys(tmp_path):
    p = write(tmp_path, 'inherit: iiwa\nname: arm\nee_lnk: lbr_iiwa_link_7\n')
    with pytest.raises(ConfigError, match=r"arm.yaml: unknown keys \['ee_lnk'\], missing keys "
                       r'\[\]'):
        load_robot(p)
    p = write(tmp_path, 'name: arm\n', 'bare.yaml')
    with pytest.raises(ConfigError, match=r"bare.yaml: unknown keys \[\], missing keys "
                       r"\['arm_mount', 'base', 'base_link'"):
        load_robot(p)


def test_wrong_length(tmp_path):
    p = write(tmp_path, 'inherit: iiwa\nname: arm\ntau_max: [1.0, 2.0]\n')
    with pytest.raises(ConfigError, match=r'arm.yaml: tau_max must be 7 finite numbers, got '
                       r'\[1.0, 2.0\]'):
        load_robot(p)
    p = write(tmp_path, 'inherit: iiwa\nname: arm\nposture_weights: [1.0]\n', 'w.yaml')
    with pytest.raises(ConfigError, match=r'w.yaml: posture_weights must be 7 finite numbers'):
        load_robot(p)


def test_limits_checked(tmp_path):
    p = write(tmp_path, 'inherit: iiwa\nname: arm\nq_min: [0, 0, 0, 0, 0, 0, 3.1]\n')
    with pytest.raises(ConfigError, match=r'arm.yaml: q_min must be below q_max for every '
                       r'joint'):
        load_robot(p)
    p = write(tmp_path, 'inherit: iiwa\nname: arm\nqd_max: [1, 1, 1, 0, 1, 1, 1]\n', 'v.yaml')
    with pytest.raises(ConfigError, match=r'v.yaml: qd_max must be positive'):
        load_robot(p)
    p = write(tmp_path, 'inherit: iiwa\nname: arm\nready_q: [3.0, 0, 0, 0, 0, 0, 0]\n', 'r.yaml')
    with pytest.raises(ConfigError, match=r'r.yaml: ready_q lies outside \[q_min, q_max\]'):
        load_robot(p)


def test_inherit_cycle_and_bad_urdf(tmp_path):
    write(tmp_path, f'inherit: {tmp_path}/b.yaml\n', 'a.yaml')
    write(tmp_path, f'inherit: {tmp_path}/a.yaml\n', 'b.yaml')
    with pytest.raises(ConfigError, match='inherit cycle'):
        load_robot(str(tmp_path / 'a.yaml'))
    with pytest.raises(ConfigError, match=r"URDF reference 'http://x' must start with "
                       r'pybullet_data: or package:'):
        resolve_urdf('http://x')
    p = write(tmp_path, 'inherit: iiwa\nname: arm\nurdf: missing.urdf\n', 'u.yaml')
    with pytest.raises(ConfigError, match=r"URDF 'file:.*missing.urdf' not found"):
        load_robot(p).urdf_path()


def test_descriptions_ship_no_machine_paths():
    for path in robots_dir().glob('*.yaml'):
        text = path.read_text()
        assert '/home/' not in text and '/work/' not in text and '/tmp/' not in text


def mesh_vertices(path):
    """Vertices of an OBJ or binary STL collision mesh, ``(V, 3)``."""
    data = path.read_bytes()
    if path.suffix == '.obj':
        return np.array([[float(x) for x in line.split()[1:4]]
                         for line in data.decode().splitlines() if line.startswith('v ')])
    n = int.from_bytes(data[80:84], 'little')
    tri = np.frombuffer(data[84:84 + 50 * n], dtype=np.dtype([('n', '<3f4'), ('v', '<9f4'),
                                                               ('a', '<u2')]))
    return tri['v'].reshape(-1, 3).astype(float)


@pytest.mark.parametrize('name', ['fixed', 'iiwa'])
def test_collision_spheres_cover_every_collision_mesh(name):
    """Every collision-mesh vertex of every link (held fingers too) lies in a sphere of its link
    (fingers: of the end-effector link), at the ready pose and two random ones."""
    import xml.etree.ElementTree as ET
    import torch
    from hmppi_ros.core.config import SimConfig
    from hmppi_ros.core.robot import ArmKinematics
    from hmppi_ros.core.rotations import quat_to_matrix
    from hmppi_ros.sim.assets import _floats, _rpy_matrix
    from hmppi_ros.sim.world import World
    pb = pytest.importorskip('pybullet')
    robot = load_robot(name)
    kin = ArmKinematics(robot, dtype=torch.float64)
    urdf = robot.urdf_path()
    meshes = {}
    for link in ET.parse(urdf).getroot().iter('link'):
        for col in link.findall('collision'):
            v = mesh_vertices(urdf.parent / col.find('geometry/mesh').get('filename').replace(
                'package://', ''))
            o = col.find('origin')
            if o is not None:
                v = v @ _rpy_matrix(*_floats(o.get('rpy'))).T + np.array(_floats(o.get('xyz')))
            meshes[link.get('name')] = v
    rng = np.random.default_rng(7)
    poses = [robot.ready_q] + [rng.uniform(robot.q_min, robot.q_max) for _ in range(2)]
    with World(SimConfig(robot=name)) as world:
        for q in poses:
            for j, v in zip(world._arm, q):
                pb.resetJointState(world.body, j, float(v), physicsClientId=world.client_id)
            centres = kin.points(torch.as_tensor(q[None]))[0].numpy()
            radii = kin.sphere_radii.numpy()
            for link, v in meshes.items():
                owner = link if link in kin.sphere_links else robot.ee_link
                mine = [k for k, s in enumerate(kin.sphere_links) if s == owner]
                pos, quat = world.link_pose(link)
                pts = v @ quat_to_matrix(quat).T + pos
                gap = (np.linalg.norm(pts[:, None] - centres[None, mine], axis=-1)
                       - radii[None, mine]).min(axis=1)
                assert gap.max() < 2e-3, f'{name}: {link} sticks out {gap.max():.3f} m'
