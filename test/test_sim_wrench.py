"""Wrench schedule: Gazebo ApplyLinkWrench durations, persistent wrenches, link validation."""

import numpy as np
import pytest

from hmppi_ros.sim.wrench import WrenchSchedule

LINKS = ['panda_link0', 'panda_hand']


def steps_active(sched, link, n):
    return sum(link in sched.active(k) for k in range(n))


def test_duration_semantics():
    s = WrenchSchedule(0.001, LINKS)
    assert s.push('panda_hand', (0, 0, -30), duration=0.2) == 200
    assert steps_active(s, 'panda_hand', 400) == 200
    s = WrenchSchedule(0.001, LINKS)
    assert s.push('panda_hand', (1, 0, 0), duration=0.0) == 0
    assert not s and s.active(0) == {}
    assert s.push('panda_hand', (1, 0, 0), duration=1e-5) == 1  # shorter than a step: one step
    assert steps_active(s, 'panda_hand', 10) == 1
    s = WrenchSchedule(0.001, LINKS)
    assert s.push('panda_hand', (1, 0, 0), duration=-1.0) == -1  # continuous
    assert steps_active(s, 'panda_hand', 5000) == 5000
    s.clear()
    assert s.active(5001) == {}


def test_push_starts_at_its_step_and_pushes_add_up():
    s = WrenchSchedule(0.001, LINKS)
    s.push('panda_hand', (0, 0, -30), (0, 0, 1), duration=0.003, step=10)
    s.push('panda_hand', (10, 0, 0), duration=0.001, step=11)
    assert s.active(9) == {}
    f, t = s.active(10)['panda_hand']
    np.testing.assert_allclose(f, (0, 0, -30))
    np.testing.assert_allclose(t, (0, 0, 1))
    f, _ = s.active(11)['panda_hand']
    np.testing.assert_allclose(f, (10, 0, -30))
    f, _ = s.active(12)['panda_hand']
    np.testing.assert_allclose(f, (0, 0, -30))
    assert s.active(13) == {}
    assert not s  # expired pushes are dropped


def test_persistent_wrench_until_zero():
    s = WrenchSchedule(0.001, LINKS)
    s.set_wrench('panda_hand', (0, 5, 0))
    s.set_wrench('panda_hand', (0, 7, 0))  # replaces, does not add
    s.push('panda_hand', (1, 0, 0), duration=0.001, step=0)
    f, _ = s.active(0)['panda_hand']
    np.testing.assert_allclose(f, (1, 7, 0))
    f, _ = s.active(1000)['panda_hand']
    np.testing.assert_allclose(f, (0, 7, 0))
    s.set_wrench('panda_hand', (0, 0, 0), (0, 0, 0))
    assert s.active(1001) == {}


def test_unknown_link_names_the_valid_ones():
    s = WrenchSchedule(0.001, LINKS)
    with pytest.raises(ValueError, match='panda_link0, panda_hand'):
        s.push('gripper', (1, 0, 0), duration=0.1)
    with pytest.raises(ValueError, match='valid links'):
        s.set_wrench('gripper', (1, 0, 0))


def test_bad_values_rejected():
    s = WrenchSchedule(0.001, LINKS)
    with pytest.raises(ValueError):
        s.push('panda_hand', (1, 0), duration=0.1)
    with pytest.raises(ValueError):
        s.push('panda_hand', (1, 0, float('inf')), duration=0.1)
    with pytest.raises(ValueError):
        s.push('panda_hand', (1, 0, 0), duration=float('nan'))
