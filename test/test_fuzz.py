"""The fuzzer's generators (no ROS graph): seeded, well-formed, and dangerous where it counts.

Every generated message must serialise (a message the middleware refuses tests nothing), the
same seed must give the same bytes, and the values the nodes must survive (NaN, inf, 1e308,
old / future / unnormalised stamps, wrong joint names, wrong parameter types) must come up.
"""

import math

import numpy as np
import pytest
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from hmppi_ros.tools import fuzz

TYPES = (JointState, JointTrajectory, Float64MultiArray, SetParameters.Request)


def values(seed=0):
    return fuzz.Values(np.random.default_rng(seed))


@pytest.mark.parametrize('cls', TYPES, ids=[c.__name__ for c in TYPES])
def test_random_messages_serialise_and_repeat_with_the_seed(cls):
    # Compared by repr: CDR padding bytes are not zeroed, and NaN != NaN.
    v1, v2 = values(3), values(3)
    a = [fuzz.random_message(cls, v1) for _ in range(30)]
    b = [fuzz.random_message(cls, v2) for _ in range(30)]
    for m in a:
        assert len(serialize_message(m)) > 0
    assert [repr(m) for m in a] == [repr(m) for m in b]
    c = [fuzz.random_message(cls, values(4)) for _ in range(30)]
    assert [repr(m) for m in a] != [repr(m) for m in c]


def test_random_floats_cover_the_dangerous_values():
    v = values()
    seen = [fuzz.random_message(Float64MultiArray, v).data for _ in range(400)]
    flat = np.concatenate([np.asarray(s, float) for s in seen if len(s)])
    assert np.isnan(flat).any()
    assert np.isposinf(flat).any() and np.isneginf(flat).any()
    assert np.any(np.abs(flat[np.isfinite(flat)]) >= 1e308)
    lengths = [len(s) for s in seen]
    # Random lengths: empty, short, and now and then very long.
    assert 0 in lengths and max(lengths) > 1000
    assert len(set(lengths)) > 10


def test_float32_fields_get_float32_specials():
    v = values()
    vals = {v.real(float32=True) for _ in range(300)}
    assert fuzz.FLOAT32_MAX in vals and -fuzz.FLOAT32_MAX in vals
    assert all(math.isnan(x) or abs(x) <= fuzz.FLOAT32_MAX or math.isinf(x) for x in vals)


def test_stamps_old_future_and_unnormalised():
    m = fuzz.Mutator(values(), ('j1',), lambda: 100.0)
    sec, _ = m.stamp_value('old')
    assert sec < 100
    sec, _ = m.stamp_value('future')
    assert 100 <= sec <= 110
    sec, _ = m.stamp_value('far_future')
    assert sec >= 110
    _, nsec = m.stamp_value('unnormalised')
    assert nsec >= 10 ** 9
    assert m.stamp_value('now') == (100, 0)


def joint_state():
    js = JointState()
    js.name = [f'j{i}' for i in range(7)]
    js.position = [0.1] * 7
    js.velocity = [0.0] * 7
    js.effort = [0.0] * 7
    return js


def test_mutations_change_a_valid_message_and_keep_it_sendable():
    m = fuzz.Mutator(values(1), ('j1', 'j2'), lambda: 50.0)
    original = serialize_message(joint_state())
    kinds = set()
    changed = 0
    for _ in range(200):
        msg = fuzz.copy_message(joint_state())
        m.restamp(msg)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (50, 0)
        kinds.update(m.mutate(msg))
        data = serialize_message(msg)
        changed += data != original
    assert kinds >= {'special_float', 'sequence_length', 'stamp', 'frame', 'names'}
    assert changed >= 190  # a restamp alone already changes it; mutations on top


def test_name_mutations_break_the_joint_list():
    m = fuzz.Mutator(values(2), (), lambda: 0.0)
    outcomes = set()
    for _ in range(100):
        msg = joint_state()
        m._names(msg)
        names = list(msg.name)
        if len(names) < 7:
            outcomes.add('shorter')
        elif len(set(names)) < len(names):
            outcomes.add('duplicate')
        elif set(names) != {f'j{i}' for i in range(7)}:
            outcomes.add('renamed')
        elif names != [f'j{i}' for i in range(7)]:
            outcomes.add('shuffled')
    assert outcomes >= {'shorter', 'duplicate', 'renamed', 'shuffled'}


def test_parameter_values_include_wrong_and_invalid_types():
    like = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                          double_array_value=[1.0, 2.0])
    v = values()
    got = [fuzz.parameter_value(v, like) for _ in range(300)]
    types = {g.type for g in got}
    assert ParameterType.PARAMETER_DOUBLE_ARRAY in types
    assert types - {ParameterType.PARAMETER_DOUBLE_ARRAY}     # other, valid types
    assert any(t > ParameterType.PARAMETER_STRING_ARRAY for t in types)  # not a type at all
    same = [list(g.double_array_value) for g in got
            if g.type == ParameterType.PARAMETER_DOUBLE_ARRAY]
    assert any(len(s) != 2 for s in same)                      # wrong length
    assert any(any(not math.isfinite(x) for x in s) for s in same)
    assert [1.0, 2.0] in same                                   # and the unchanged value


def test_same_compares_parameter_values():
    nan = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=math.nan)
    assert fuzz._same(nan, nan)
    one = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1.0)
    assert not fuzz._same(nan, one)
    arr = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0])
    assert fuzz._same(arr, ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                          double_array_value=[1.0]))
    assert not fuzz._same(arr, one)


def test_fuzz_refuses_anything_but_localhost_discovery():
    fuzz.local_only({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    for env in ({}, {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'},
                {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '10.0.0.2'}):
        with pytest.raises(RuntimeError, match='only on this machine'):
            fuzz.local_only(env)
