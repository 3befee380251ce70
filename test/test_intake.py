"""The newest-sample intake (hmppi_ros.ros.intake) and the sim's /clock decimation, without ROS.

A fake subscription stands in for rclpy's: its handle's ``take_message`` pops a queue the way
rcl takes from a reader's history, oldest first, None when empty.
"""

from collections import deque

import pytest

from hmppi_ros.core.config import config_path, ConfigError, load_config, SimConfig
from hmppi_ros.ros.intake import Reader
from hmppi_ros.ros.sim_node import clock_every


class FakeHandle:
    def __init__(self):
        self.queue = deque()
        self.calls = 0
        self.entered = 0

    def __enter__(self):
        self.entered += 1
        return self

    def __exit__(self, *exc):
        return False

    def take_message(self, msg_type, raw):
        self.calls += 1
        assert msg_type is str and raw is False
        return (self.queue.popleft(), {'info': True}) if self.queue else None


class FakeSubscription:
    msg_type = str
    raw = False

    def __init__(self):
        self.handle = FakeHandle()


def test_take_returns_the_newest_and_empties_the_history():
    sub = FakeSubscription()
    r = Reader(sub, depth=5)
    assert r.take() is None
    sub.handle.queue.extend(['a', 'b', 'c'])
    assert r.take() == 'c'
    assert not sub.handle.queue and r.taken == 3
    assert r.take() is None                 # nothing new since the last take
    assert sub.handle.entered == sub.handle.calls   # every take inside the handle's guard


def test_take_all_with_info_keeps_the_middleware_info_of_each_sample():
    sub = FakeSubscription()
    r = Reader(sub, depth=4)
    sub.handle.queue.extend(['a', 'b'])
    assert r.take_all_with_info() == [('a', {'info': True}), ('b', {'info': True})]
    assert r.taken == 2 and r.take_all_with_info() == []


def test_take_all_is_oldest_first_and_bounded_by_depth():
    sub = FakeSubscription()
    r = Reader(sub, depth=3)
    sub.handle.queue.extend(range(5))
    assert r.take_all() == [0, 1, 2]        # at most depth per call: a fast stream cannot
    assert r.take_all() == [3, 4]           # keep the caller in the loop
    assert r.take_all() == []


def test_depth_one_takes_a_single_message():
    sub = FakeSubscription()
    r = Reader(sub)                          # default depth 1, as rcl's KEEP_LAST 1
    sub.handle.queue.extend(['x'])
    assert r.take() == 'x'
    assert sub.handle.calls == 1


def test_a_closed_reader_takes_nothing():
    sub = FakeSubscription()
    r = Reader(sub, depth=2)
    sub.handle.queue.append('late')
    r.closed = True
    assert r.take() is None and r.take_all() == []
    assert sub.handle.calls == 0            # the destroyed handle is never touched


@pytest.mark.parametrize('physics, clock, every', [
    (1000.0, 100.0, 10), (1000.0, 1000.0, 1), (1000.0, 5000.0, 1), (1000.0, 300.0, 3),
    (500.0, 100.0, 5), (1000.0, 1.0, 1000)])
def test_clock_every(physics, clock, every):
    assert clock_every(physics, clock) == every


def test_clock_rate_parameter(tmp_path):
    cfg = SimConfig()
    assert cfg.clock_rate == 100.0
    assert clock_every(cfg.physics_rate, cfg.clock_rate) == 10
    for name in ('fixed', 'mobile', 'iiwa'):
        assert load_config(config_path(name), 'hmppi_sim').clock_rate == 100.0
    p = tmp_path / 'bad.yaml'
    for bad, why in (('0.0', '>= 1.0'), ('20000.0', '<= 10000.0')):
        p.write_text(f'hmppi_sim:\n  ros__parameters:\n    clock_rate: {bad}\n')
        with pytest.raises(ConfigError, match=f'"clock_rate": must be {why}'):
            load_config(p, 'hmppi_sim')
