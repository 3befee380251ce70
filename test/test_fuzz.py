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

from hmppi_ros.ros import validation as v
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


# --------------------------------------------------------------------------------------------
# The rules behind the four node bugs the fuzz found (validation, no ROS graph).

def test_stamp_gate_ignores_far_future_stamps_and_keeps_accepting():
    g = v.StampGate()
    assert g.accept(10.0, now=10.0)
    assert g.accept(10.5, now=10.0)                   # ahead, within FUTURE_STAMP_S
    assert not g.accept(1e6, now=10.0)                # far ahead: ignored, gate not moved
    assert g.future == 1 and g.ignored == 1 and g.last == 10.5
    assert 'in the future' in g.reason
    assert g.accept(10.6, now=10.6)                   # later valid messages still pass
    assert not g.accept(10.55, now=10.6) and 'older' in g.reason
    assert g.accept(1e6)                               # no clock known: order only
    h = v.StampGate()
    assert h.accept(50.0, now=0.0)                     # clock not started: no future check


def test_stamp_gate_foreign_stamps_pass_unordered():
    g = v.StampGate(unstamped_ok=True, foreign_ok=True)
    assert g.accept(20.0, now=20.0)
    assert g.check(1.8e9, now=20.0)                    # a tool's wall-clock stamp
    g.commit(1.8e9, now=20.0)
    assert g.last == 20.0 and g.future == 0           # ... does not move the order
    assert g.accept(20.5, now=20.5)
    assert not g.check(19.0, now=20.5)


def test_clock_problem_refuses_only_negative_times():
    assert v.clock_problem(0, 0) is None
    assert v.clock_problem(2 ** 31 - 1, 2 ** 32 - 1) is None   # odd but a valid time
    assert 'negative' in v.clock_problem(-5, 0)
    assert 'negative' in v.clock_problem(-(2 ** 31), 999999999)


def test_wrench_problem_bounds_force_and_torque():
    lim = v.MAX_WRENCH_TORQUE_NM
    assert v.wrench_problem([0, 0, -30.0], [0, 0, 0.5 * lim], 200.0) is None
    assert v.wrench_problem([0, 0, 0], [0, 0, lim], 200.0) is None          # the limit itself
    assert 'non-finite' in v.wrench_problem([math.nan, 0, 0], [0, 0, 0], 200.0)
    assert 'non-finite' in v.wrench_problem([0, 0, 0], [0, math.inf, 0], 200.0)
    why = v.wrench_problem([0, 0, 0], [0, 0, 1e308], 200.0)
    assert why.startswith('|torque| = 1e+308 N*m or more') and f'{lim:g} N*m' in why
    # 3-4-12 triangle: |t| = 13 * k, just over the limit although each component is under.
    k = lim / 13.0 * 1.01
    assert '|torque|' in v.wrench_problem([0, 0, 0], [3 * k, 4 * k, 12 * k], 200.0)
    assert 'max_push_force = 200 N' in v.wrench_problem([0, 0, -1e308], [0, 0, 0], 200.0)
    assert 'max_push_force' in v.wrench_problem([150.0, 150.0, 0], [0, 0, 0], 200.0)
    assert '3 values' in v.wrench_problem([0, 0], [0, 0, 0], 200.0)


def test_parameter_type_and_locked_parameter_rules():
    for t in range(1, 10):
        assert v.parameter_type_problem('x', t) is None
    assert 'NOT_SET' in v.parameter_type_problem('x', 0)
    assert 'invalid type 10' in v.parameter_type_problem('x', 10)
    assert 'invalid type 255' in v.parameter_type_problem('x', 255)
    assert v.locked_parameter_problem('use_sim_time', True, True) is None
    assert 'read-only after start' in v.locked_parameter_problem('use_sim_time', True, False)
    assert 'read-only' in v.locked_parameter_problem('use_sim_time', True, 1)   # not a bool
    assert v.locked_parameter_problem('goal_tolerance', 0.01, 0.02) is None
