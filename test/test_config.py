"""Config loading: the shipped files load, bad values fail with the key and file named."""

import pytest

from hmppi_ros.core import config as c


@pytest.mark.parametrize('name', ['fixed', 'mobile'])
def test_shipped_configs_load(name):
    sim, planner, ctrl = c.load_all(c.config_path(name))
    assert sim.robot == planner.robot == ctrl.robot == name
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
    with pytest.raises(c.ConfigError, match='expected 7 values'):
        c.load_config(p, 'hmppi_sim')
    p = write(tmp_path, 'hmppi_sim:\n  ros__parameters:\n    robot: tank\n')
    with pytest.raises(c.ConfigError, match='must be one of fixed, mobile'):
        c.load_config(p, 'hmppi_sim')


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
