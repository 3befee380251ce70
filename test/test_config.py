"""Config loading: the shipped files load, bad values fail with the key and file named."""

import pytest

from hmppi_ros.core import config as c


@pytest.mark.parametrize('name', ['fixed', 'mobile', 'iiwa'])
def test_shipped_configs_load(name):
    sim, planner, ctrl = c.load_all(c.config_path(name))
    assert sim.robot == planner.robot == ctrl.robot == name
    robot = c.load_robot(name)
    assert sim.initial_q == list(robot.ready_q) and sim.push.link == robot.ee_link
    assert sim.arm_mount == planner.arm_mount == ctrl.arm_mount == list(robot.arm_mount)
    assert planner.num_samples == 1000 and planner.horizon == 20
    assert ctrl.num_samples == 500 and ctrl.horizon == 2


def write(tmp_path, text):
    p = tmp_path / 'bad.yaml'
    p.write_text(text)
    return p


def test_unknown_key_names_key_and_file(tmp_path):
    p = write(tmp_path, 'hmppi_planner:\n  ros__parameters:\n    pose:\n      weigth: 2.0\n')
    with pytest.raises(c.ConfigError, match=r'bad.yaml.*"pose.weigth"'):
        c.load_config(p, 'hmppi_planner')


def test_wrong_type(tmp_path):
    p = write(tmp_path, 'hmppi_controller:\n  ros__parameters:\n    rate: fast\n')
    with pytest.raises(c.ConfigError, match=r'"rate": expected a number'):
        c.load_config(p, 'hmppi_controller')


def test_out_of_range(tmp_path):
    p = write(tmp_path, 'hmppi_planner:\n  ros__parameters:\n    discount: 1.5\n')
    with pytest.raises(c.ConfigError, match=r'"discount": must be <= 1.0'):
        c.load_config(p, 'hmppi_planner')


def test_wrong_length_and_choice(tmp_path):
    p = write(tmp_path, 'hmppi_sim:\n  ros__parameters:\n    initial_q: [0.0, 1.0]\n')
    with pytest.raises(c.ConfigError, match=r'bad.yaml: parameter "initial_q": expected 7 '
                       r'values, one per joint of robot "fixed" \(panda_joint1'):
        c.load_config(p, 'hmppi_sim')
    p = write(tmp_path, 'hmppi_sim:\n  ros__parameters:\n    robot: tank\n')
    with pytest.raises(c.ConfigError, match=r'bad.yaml: parameter "robot": unknown robot '
                       r"'tank'; robots: \['fixed', 'iiwa', 'mobile'\]"):
        c.load_config(p, 'hmppi_sim')
    p = write(tmp_path, 'hmppi_planner:\n  ros__parameters:\n    robot: iiwa\n'
              '    equilibrium:\n      posture: [0.0, 0.0, 0.0]\n')
    with pytest.raises(c.ConfigError, match=r'"equilibrium.posture": expected 7 values, one '
                       r'per joint of robot "iiwa" \(lbr_iiwa_joint_1'):
        c.load_config(p, 'hmppi_planner')
    p = write(tmp_path, 'hmppi_sim:\n  ros__parameters:\n    arm_mount: [0.0, 0.3]\n')
    with pytest.raises(c.ConfigError, match=r'"arm_mount": expected 3 values'):
        c.load_config(p, 'hmppi_sim')


def test_robot_path_and_bad_description(tmp_path):
    desc = tmp_path / 'arm.yaml'
    desc.write_text('inherit: iiwa\nname: arm\nready_q: [0.0, 0.4, 0.0, -1.5, 0.0, 1.0, 0.0]\n')
    sim = c.from_params(c.SimConfig, {'robot': str(desc)})
    assert sim.initial_q == [0.0, 0.4, 0.0, -1.5, 0.0, 1.0, 0.0]
    bad = tmp_path / 'bad_arm.yaml'   # descriptions are cached by name: a new file
    bad.write_text('inherit: iiwa\nname: arm\nready_q: [0.0, 0.4]\n')
    with pytest.raises(c.ConfigError, match=r'src: parameter "robot": .*bad_arm.yaml: ready_q '
                       r'must be 7 finite numbers'):
        c.from_params(c.SimConfig, {'robot': str(bad)}, 'src')


def test_per_joint_defaults_come_from_the_robot():
    iiwa = c.load_robot('iiwa')
    sim = c.from_params(c.SimConfig, {'robot': 'iiwa'})
    assert sim.initial_q == [0.0, 0.5, 0.0, -1.6, 0.0, 1.0, 0.0] == list(iiwa.ready_q)
    assert sim.push.link == 'lbr_iiwa_link_7' and sim.arm_mount == [0.0, 0.0, 0.0]
    planner = c.PlannerConfig(robot='mobile')
    assert planner.arm_mount == [0.0, 0.0, 0.34]
    assert planner.base_max_velocity == [0.5, 0.5, 1.57]
    assert planner.noise_std == [0.6] * 7
    assert planner.equilibrium.joint_weights == [1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.5]
    assert planner.equilibrium.posture == [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    # Built for the default robot, then pointed at another: the filled values follow.
    ctrl = c.ControllerConfig()
    ctrl.robot = 'iiwa'
    ctrl.kp = [1.0] * 7         # explicit values stay
    c.validate(ctrl)
    assert ctrl.kp == [1.0] * 7 and ctrl.arm_mount == [0.0, 0.0, 0.0]
    sim = c.SimConfig()
    sim.robot = 'iiwa'
    c.validate(sim)
    assert sim.initial_q == list(iiwa.ready_q)
    # The ROS parameter default of such a field is empty ("from the robot").
    specs = {s.name: s for s in c.param_specs(c.SimConfig)}
    assert specs['initial_q'].default == [] and specs['initial_q'].from_robot
    assert 'empty: the robot description' in specs['initial_q'].describe()


def test_config_path_names():
    assert c.config_path('fixed').name == 'fixed_base.yaml'
    assert c.config_path('mobile').name == 'mobile_base.yaml'
    assert c.config_path('iiwa') == c.config_dir() / 'iiwa.yaml'
    assert str(c.config_path('some/file.yaml')) == 'some/file.yaml'


def test_unknown_cost_term(tmp_path):
    p = write(tmp_path, 'hmppi_planner:\n  ros__parameters:\n    costs: [pose, magic]\n')
    with pytest.raises(c.ConfigError, match='unknown cost term "magic"'):
        c.load_config(p, 'hmppi_planner')


def test_unknown_node_section(tmp_path):
    p = write(tmp_path, 'hmppi_plannr:\n  ros__parameters:\n    rate: 5.0\n')
    with pytest.raises(c.ConfigError, match='unknown node section'):
        c.load_config(p, 'hmppi_planner')


def test_nan_rejected(tmp_path):
    p = write(tmp_path, 'hmppi_planner:\n  ros__parameters:\n    temperature: .nan\n')
    with pytest.raises(c.ConfigError, match='must be finite'):
        c.load_config(p, 'hmppi_planner')


def test_round_trip_params():
    cfg = c.PlannerConfig()
    flat = c.to_params(cfg)
    assert flat['pose.position_weight'] == 100.0
    again = c.from_params(c.PlannerConfig, flat)
    assert again == cfg
    specs = {s.name: s for s in c.param_specs(c.PlannerConfig)}
    assert 'Hz' in specs['rate'].describe()
