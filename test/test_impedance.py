"""The controller's impedance presets: the config contract and the push they resist.

The physics check runs in the lock-step runner on sim time: the arm at rest on the ready pose,
the same 40 N x 0.2 s downward push on the hand, once per preset. Stiffer must give less (the
claim of the knob), and the stiff preset must keep the hand within the issue's 4 cm.
"""

import numpy as np
import pytest

from hmppi_ros.core.config import (ConfigError, ControllerConfig, from_params, IMPEDANCE,
                                   to_params)
from hmppi_ros.core.description import load_robot


def test_preset_sets_its_four_settings_and_survives_a_round_trip():
    c = from_params(ControllerConfig, {'impedance': 'stiff'})
    assert (c.pd_bandwidth, c.max_acceleration, c.desired_blend, c.desired_max_error) == \
        (20.0, 30.0, 0.05, 0.15)
    again = from_params(ControllerConfig, to_params(c))
    assert again.max_acceleration == 30.0 and again.impedance == 'stiff'
    # No preset: the four as given (the medium preset is the first round's defaults).
    plain = from_params(ControllerConfig, {})
    assert plain.impedance == ''
    assert {k: getattr(plain, k) for k in IMPEDANCE['medium']} == IMPEDANCE['medium']
    # The preset's own value is no contradiction.
    assert from_params(ControllerConfig, {'impedance': 'compliant',
                                          'max_acceleration': 3.0}).desired_blend == 0.6


def test_preset_contradicted_by_an_explicit_value_is_rejected():
    with pytest.raises(ConfigError, match='impedance "stiff" sets max_acceleration to 30.0, '
                                          'but max_acceleration is 12.0'):
        from_params(ControllerConfig, {'impedance': 'stiff', 'max_acceleration': 12.0})
    # Another preset's value (a config written out under it) is no contradiction.
    assert from_params(ControllerConfig, {'impedance': 'compliant',
                                          'pd_bandwidth': 20.0}).pd_bandwidth == 8.0
    with pytest.raises(ConfigError, match='must be one of'):
        from_params(ControllerConfig, {'impedance': 'soft'})


def test_every_preset_is_stable_at_the_default_control_rate():
    # Acceleration-space PD: w * dt must stay below gain_margin (DESIGN §6) at 200 Hz.
    margin = ControllerConfig().gain_margin
    for name, preset in IMPEDANCE.items():
        assert preset['pd_bandwidth'] / 200.0 <= margin, name


def _push_deviation(preset):
    from hmppi_ros.experiments.goals import ee_pose_of, Goal, Push
    from hmppi_ros.experiments.lockstep import LockstepRunner
    robot = load_robot('fixed')
    p, quat, _ = ee_pose_of(np.asarray(robot.ready_q))
    goal = Goal(position=list(p), orientation=list(quat), name='ready',
                pushes=[Push(time=1.0, force=[0.0, 0.0, -40.0], duration=0.2,
                             link=robot.ee_link)])
    r = LockstepRunner('fixed', 'hierarchical',
                       overrides={'hmppi_controller': {'impedance': preset}}, seed=0)
    rec = r.run(goal, timeout=2.0, stop_on_reach=False)
    s = rec.series
    t = s['t']
    # The hand's drop from where it rested just before the push (not from the plan).
    rest = s['ee_pos'][np.searchsorted(t, 0.99)]
    after = (t >= 1.0) & (t <= 2.0)
    return float(np.linalg.norm(s['ee_pos'][after] - rest, axis=1).max())


def test_stiffer_presets_give_less_under_the_same_push():
    stiff, compliant = _push_deviation('stiff'), _push_deviation('compliant')
    print(f'\n40 N x 0.2 s at the ready pose: stiff {100 * stiff:.2f} cm, '
          f'compliant {100 * compliant:.2f} cm')
    assert stiff < 0.04
    assert stiff < 0.5 * compliant
