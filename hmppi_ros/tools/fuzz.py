"""Fuzzing a running stack: random messages on every topic and service its nodes take.

``hmppi faults --fuzz S`` (and ``test/test_fuzz_ros.py``) run :func:`fuzz` on a fresh stack:

1. **Discover** what each node takes from the ROS graph (its subscriptions and services, with
   their types), so a topic or service added to a node is fuzzed without touching this file.
2. **Learn** one real message per topic (from the stack's own publishers; a valid goal and a
   small wrench for the topics nobody in the stack publishes) and every node's parameters.
3. **Fuzz** for S wall seconds at a bounded rate (``rate`` messages and calls per second in all,
   targets drawn uniformly): half the messages are built from scratch (random lengths, NaN /
   inf / 1e308, extreme integers, random strings), half are the learned message with one to
   three mutations (a float leaf set to a special value, a sequence truncated or stretched, the
   stamp moved into the past or the future or left unnormalised, a wrong frame, joint names
   dropped / duplicated / renamed). Service calls get random requests; ``set_parameters`` gets
   the node's own parameter names with wrong types, non-finite and out-of-range values, and
   valid values too (those are accepted, and restored afterwards). At most ``max_pending``
   calls are in flight.
4. **Restore** the parameters that changed and clear every persistent wrench a fuzz message set
   (they are the operator's state, not damage), then send a reachable goal and wait for
   ``goal_reached``.

Checks: no node died, every torque the controller published on ``effort_controller/commands``
during and after the fuzz is finite, has one value per joint and lies within the robot's
``tau_max`` (from the robot description), and the goal is reached afterwards. The controller
publishes with depth 1, so a reader on a loaded machine misses some samples: the result says
how many of the controller's messages (its publication sequence numbers) were checked. The
fuzzer's own torque messages carry a ``layout.dim`` label :data:`TAG` so the monitor tells
them from the controller's.

Everything is seeded (``seed``): the same seed sends the same sequence of messages (what the
stack answers depends on timing). Traffic stays in the stack's own domain with localhost
discovery (:class:`~hmppi_ros.stack.launch.Stack`).
"""

import importlib
import math
import os
import time

import numpy as np

from ..stack import inspect as stack_inspect
from ..core.config import load_config

#: label of a ``layout.dim`` entry on every torque message the fuzzer sends
TAG = 'hmppi_fuzz'
NODES = ('hmppi_sim', 'hmppi_planner', 'hmppi_controller')
FLOAT64_SPECIAL = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 0.0, 1e-300)
FLOAT32_MAX = 3.4028234e38
FLOAT32_SPECIAL = (math.nan, math.inf, -math.inf, FLOAT32_MAX, -FLOAT32_MAX, 1e-45, -0.0, 0.0)
INT_RANGES = {
    'int8': (-2 ** 7, 2 ** 7 - 1), 'uint8': (0, 2 ** 8 - 1),
    'int16': (-2 ** 15, 2 ** 15 - 1), 'uint16': (0, 2 ** 16 - 1),
    'int32': (-2 ** 31, 2 ** 31 - 1), 'uint32': (0, 2 ** 32 - 1),
    'int64': (-2 ** 63, 2 ** 63 - 1), 'uint64': (0, 2 ** 64 - 1),
}
# ParameterValue.type: 0 not set, 1 bool, 2 int, 3 double, 4 string, 5-9 arrays.
PARAM_FIELDS = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
                5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
                8: 'double_array_value', 9: 'string_array_value'}
# Parameters rclpy declares on every node: changing them is a configuration, not input.
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')


# --------------------------------------------------------------------------------------------
# Random values (no ROS needed).

class Values:
    """Seeded random leaf values: numbers with the dangerous ones well represented.

    :param rng: ``numpy.random.Generator``
    :param max_len: usual longest sequence
    :param long_len: longest sequence of numbers, drawn with probability ``p_long``
    :param p_long: chance of a long numeric sequence
    :param p_special: chance a float is one of the special values
    """

    def __init__(self, rng, max_len=16, long_len=20000, p_long=0.02, p_special=0.5):
        self.rng = rng
        self.max_len = max_len
        self.long_len = long_len
        self.p_long = p_long
        self.p_special = p_special

    def chance(self, p):
        """Return True with probability ``p``."""
        return bool(self.rng.random() < p)

    def pick(self, seq):
        """Return one element of ``seq``."""
        return seq[int(self.rng.integers(len(seq)))]

    def real(self, float32=False):
        """A float: special (NaN, inf, 1e308, denormal, -0) or of random magnitude."""
        if self.chance(self.p_special):
            return self.pick(FLOAT32_SPECIAL if float32 else FLOAT64_SPECIAL)
        v = float(self.rng.normal() * 10.0 ** self.rng.uniform(-3.0, 6.0))
        return float(np.float32(v)) if float32 else v

    def integer(self, typename):
        """An integer of the type's range, the extremes and zero well represented."""
        lo, hi = INT_RANGES.get(typename, INT_RANGES['int64'])
        if self.chance(0.5):
            return self.pick((lo, hi, 0, 1, lo + 1, hi - 1) if lo < 0 else (lo, hi, 1, hi - 1))
        return int(self.rng.integers(max(lo, -10 ** 6), min(hi, 10 ** 6) + 1))

    def string(self, extra=()):
        """A string: empty, long (rarely), odd characters, or one of ``extra`` (likely names)."""
        if self.chance(self.p_long):
            return 'x' * int(self.rng.integers(1000, 20000))
        kind = int(self.rng.integers(5))
        if kind == 0 or (kind == 1 and not extra):
            return ''
        if kind == 1:
            return self.pick(tuple(extra))
        if kind == 2:
            return self.pick(('w\u00f6rld', '\u65e5\u672c', 'a b', '../..', '%s%n', '\t\n',
                              'world ', 'World'))
        n = int(self.rng.integers(1, 24))
        return ''.join(chr(int(c)) for c in self.rng.integers(33, 127, n))

    def length(self, numeric=True, maximum=None):
        """A sequence length: usually up to ``max_len``, sometimes long (numbers only)."""
        if numeric and self.chance(self.p_long):
            n = int(self.rng.integers(self.max_len, self.long_len + 1))
        else:
            n = int(self.rng.integers(0, self.max_len + 1))
        return n if maximum is None else min(n, maximum)


# --------------------------------------------------------------------------------------------
# Random and mutated ROS messages.

def _class_of(namespaced):
    """Import the class of a ``rosidl_parser.definition.NamespacedType``."""
    module = importlib.import_module('.'.join(namespaced.namespaces))
    return getattr(module, namespaced.name)


def _fields(cls):
    """``[(name, slot type)]`` of a message class, in declaration order."""
    return list(zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES))


def _basic(typename, vals, names=()):
    if typename in ('double', 'long double'):
        return vals.real()
    if typename == 'float':
        return vals.real(float32=True)
    if typename == 'boolean':
        return vals.chance(0.5)
    if typename == 'octet':
        return bytes([int(vals.rng.integers(256))])
    if typename in ('char', 'wchar'):
        return chr(int(vals.rng.integers(32, 127)))
    return vals.integer(typename)


def random_value(slot, vals, depth=0, names=()):
    """A random value for one field, valid for the field's Python setter.

    :param slot: ``rosidl_parser.definition`` type of the field
    :param vals: :class:`Values`
    :param depth: nesting depth (nested messages past 4 levels stay default; elements of a
        sequence of messages count two levels)
    :param names: likely strings (joint, link and frame names)
    """
    from rosidl_parser import definition as d
    if isinstance(slot, d.BasicType):
        return _basic(slot.typename, vals)
    if isinstance(slot, d.AbstractGenericString):
        s = vals.string(names)
        limit = getattr(slot, 'maximum_size', None)
        return s[:limit] if limit else s
    if isinstance(slot, d.NamespacedType):
        return random_message(_class_of(slot), vals, depth + 1, names)
    if isinstance(slot, (d.Array, d.AbstractSequence)):
        inner = slot.value_type
        numeric = isinstance(inner, d.BasicType) and inner.typename not in ('boolean',)
        if isinstance(slot, d.Array):
            n = slot.size
        else:
            # Long sequences only at the top level (not in each of many nested elements).
            n = vals.length(numeric and depth == 0, getattr(slot, 'maximum_size', None))
        if isinstance(inner, d.NamespacedType):
            n = min(n, 4) if depth >= 2 else n
            return [random_message(_class_of(inner), vals, depth + 2, names) for _ in range(n)]
        if isinstance(inner, d.BasicType) and inner.typename in ('double', 'float'):
            f32 = inner.typename == 'float'
            # Mostly ordinary numbers with a few special ones, or all special.
            out = vals.rng.normal(size=n) * 10.0 ** vals.rng.uniform(-3.0, 3.0)
            k = int(vals.rng.integers(0, min(n, 4) + 1)) if n else 0
            for i in vals.rng.integers(0, max(n, 1), k):
                out[int(i)] = vals.real(f32) if n else 0.0
            return [float(np.float32(x)) if f32 else float(x) for x in out]
        return [random_value(inner, vals, depth + 1, names) for _ in range(n)]
    raise TypeError(f'unknown field type {slot!r}')


def random_message(cls, vals, depth=0, names=()):
    """A message of ``cls`` with every field random (fields the setter refuses stay default).

    :param cls: message (or service request) class
    :param vals: :class:`Values`
    :param depth: nesting depth
    :param names: likely strings
    """
    msg = cls()
    if depth > 4:
        return msg
    for name, slot in _fields(cls):
        try:
            setattr(msg, name, random_value(slot, vals, depth, names))
        except (AssertionError, ValueError, TypeError, OverflowError):
            pass
    return msg


def copy_message(msg):
    """A deep copy through serialisation (exactly what a subscriber would receive)."""
    from rclpy.serialization import deserialize_message, serialize_message
    return deserialize_message(serialize_message(msg), type(msg))


def leaves(msg, path=()):
    """Yield ``(owner, key, slot, path)`` for every field inside ``msg``, depth first.

    ``owner[key]`` (a list element) or ``getattr(owner, key)`` (a field) is the value; sequences
    are yielded themselves and element by element.

    :param msg: a message
    :param path: prefix of the dotted path
    """
    from rosidl_parser import definition as d
    for name, slot in _fields(type(msg)):
        value = getattr(msg, name)
        yield msg, name, slot, path + (name,)
        if isinstance(slot, d.NamespacedType):
            yield from leaves(value, path + (name,))
        elif isinstance(slot, (d.Array, d.AbstractSequence)):
            for i in range(len(value)):
                if isinstance(slot.value_type, d.NamespacedType):
                    yield from leaves(value[i], path + (name, i))
                else:
                    yield value, i, slot.value_type, path + (name, i)


def _get(owner, key):
    return owner[key] if isinstance(key, int) else getattr(owner, key)


def _set(owner, key, value):
    if isinstance(key, int):
        owner[key] = value
    else:
        setattr(owner, key, value)


class Mutator:
    """Mutations of a valid message that keep it well-formed enough to reach validation.

    :param vals: :class:`Values`
    :param names: joint, link and frame names of the robot (for plausible wrong values)
    :param sim_now: callable returning the current sim time estimate, s
    """

    KINDS = ('special_float', 'sequence_length', 'stamp', 'frame', 'names', 'field')

    def __init__(self, vals, names, sim_now):
        self.vals = vals
        self.names = tuple(names)
        self.sim_now = sim_now

    def stamp_value(self, kind=None):
        """``(sec, nanosec)``: now, the past, the future, zero, unnormalised or extreme."""
        v = self.vals
        now = self.sim_now()
        kind = kind or v.pick(('old', 'future', 'far_future', 'zero', 'unnormalised', 'max',
                               'negative', 'now'))
        if kind == 'old':
            t = max(now - float(v.rng.uniform(0.001, 100.0)), 0.0)
        elif kind == 'future':
            t = now + float(v.rng.uniform(0.001, 10.0))
        elif kind == 'far_future':
            t = now + float(v.rng.uniform(10.0, 1e6))
        elif kind == 'zero':
            return 0, 0
        elif kind == 'unnormalised':
            return int(now), int(v.rng.integers(10 ** 9, 2 ** 32))
        elif kind == 'max':
            return 2 ** 31 - 1, 2 ** 32 - 1
        elif kind == 'negative':
            return -int(v.rng.integers(1, 2 ** 31)), 0
        else:
            t = now
        return int(math.floor(t)), int(min((t - math.floor(t)) * 1e9, 999999999))

    def restamp(self, msg):
        """Give every header the current sim time (so the message passes the stamp gates)."""
        for owner, key, slot, path in list(leaves(msg)):
            if path[-1:] == ('stamp',) and hasattr(_get(owner, key), 'nanosec'):
                st = _get(owner, key)
                st.sec, st.nanosec = self.stamp_value('now')

    def mutate(self, msg, n=None):
        """Apply 1-3 random mutations in place; return their names.

        :param msg: a (copied) valid message
        :param n: how many (default 1-3)
        """
        done = []
        for _ in range(n or int(self.vals.rng.integers(1, 4))):
            kind = self.vals.pick(self.KINDS)
            try:
                if getattr(self, '_' + kind)(msg):
                    done.append(kind)
            except (AssertionError, ValueError, TypeError, OverflowError, IndexError):
                pass
        return done

    # Each returns True when it found something to change.
    def _special_float(self, msg):
        from rosidl_parser import definition as d
        spots = [(o, k, s) for o, k, s, _ in leaves(msg)
                 if isinstance(s, d.BasicType) and s.typename in ('double', 'float')]
        if not spots:
            return False
        o, k, s = self.vals.pick(spots)
        _set(o, k, self.vals.pick(FLOAT32_SPECIAL if s.typename == 'float' else FLOAT64_SPECIAL))
        return True

    def _sequence_length(self, msg):
        from rosidl_parser import definition as d
        spots = [(o, k, s) for o, k, s, _ in leaves(msg) if isinstance(s, d.AbstractSequence)]
        if not spots:
            return False
        o, k, s = self.vals.pick(spots)
        seq = list(_get(o, k))
        if seq and self.vals.chance(0.5):
            seq = seq[:int(self.vals.rng.integers(0, len(seq)))]
        else:
            extra = random_value(s, self.vals, 2, self.names)
            seq = seq + list(extra)[:max(1, int(self.vals.rng.integers(1, 8)))] \
                if len(extra) else seq + seq[:1]
        _set(o, k, seq)
        return True

    def _stamp(self, msg):
        spots = [(o, k) for o, k, s, p in leaves(msg)
                 if p[-1:] == ('stamp',) and hasattr(_get(o, k), 'nanosec')]
        if not spots:
            return False
        o, k = self.vals.pick(spots)
        st = _get(o, k)
        st.sec, st.nanosec = self.stamp_value()
        return True

    def _frame(self, msg):
        spots = [(o, k) for o, k, s, p in leaves(msg) if p[-1:] in (('frame_id',),
                                                                   ('child_frame_id',))]
        if not spots:
            return False
        o, k = self.vals.pick(spots)
        _set(o, k, self.vals.string(self.names + ('world', 'map', 'odom', 'base_link')))
        return True

    def _names(self, msg):
        if not hasattr(msg, 'joint_names') and not hasattr(msg, 'name'):
            return False
        field = 'joint_names' if hasattr(msg, 'joint_names') else 'name'
        names = list(getattr(msg, field))
        if not isinstance(getattr(msg, field), list):
            return False
        op = self.vals.pick(('drop', 'duplicate', 'rename', 'shuffle', 'empty'))
        if op == 'drop' and names:
            del names[int(self.vals.rng.integers(len(names)))]
        elif op == 'duplicate' and names:
            names[int(self.vals.rng.integers(len(names)))] = names[0]
        elif op == 'rename' and names:
            names[int(self.vals.rng.integers(len(names)))] = self.vals.string(self.names)
        elif op == 'shuffle':
            names = [names[i] for i in self.vals.rng.permutation(len(names))]
        else:
            names = []
        setattr(msg, field, names)
        return True

    def _field(self, msg):
        spots = list(leaves(msg))
        if not spots:
            return False
        o, k, s, _ = self.vals.pick(spots)
        _set(o, k, random_value(s, self.vals, 2, self.names))
        return True


# --------------------------------------------------------------------------------------------
# Parameter requests.

def parameter_value(vals, like=None):
    """A random ``rcl_interfaces/ParameterValue``: wrong type, non-finite, out of range, or
    a plausible change of ``like`` (the current value).

    :param vals: :class:`Values`
    :param like: the current ``ParameterValue`` or None
    """
    from rcl_interfaces.msg import ParameterValue
    v = ParameterValue()
    kind = vals.pick(('random', 'wrong_type', 'same_type', 'same_type', 'mismatch'))
    if like is None or kind == 'random':
        return random_message(ParameterValue, vals)
    if kind == 'wrong_type':
        t = vals.pick([t for t in PARAM_FIELDS if t != like.type] + [0, 10, 255])
    else:
        t = like.type
    v.type = t
    field = PARAM_FIELDS.get(t)
    if kind == 'mismatch':
        # Type says one thing, the filled field is another.
        field = vals.pick([f for k, f in PARAM_FIELDS.items() if k != t])
    if field is None:
        return v
    old = getattr(like, field) if kind == 'same_type' else None
    if field == 'double_value':
        val = vals.real() if old is None or vals.chance(0.5) else \
            old * float(vals.pick((-1.0, 0.0, 0.5, 1.0, 1.01, 2.0, 10.0, 1e6)))
    elif field == 'integer_value':
        val = vals.integer('int64') if old is None or vals.chance(0.5) else \
            old * int(vals.pick((-1, 0, 1, 2, 10)))
    elif field == 'bool_value':
        val = vals.chance(0.5)
    elif field == 'string_value':
        val = vals.string((old,) if old else ())
    elif field == 'double_array_value':
        base = list(old) if old is not None and len(old) else [vals.real()]
        op = vals.pick(('special', 'shorter', 'longer', 'scaled', 'same'))
        if op == 'special':
            base[int(vals.rng.integers(len(base)))] = vals.pick(FLOAT64_SPECIAL)
        elif op == 'shorter':
            base = base[:-1]
        elif op == 'longer':
            base = base + [vals.real()]
        elif op == 'scaled':
            base = [float(x) * float(vals.pick((-1.0, 0.9, 1.1, 100.0))) for x in base]
        val = base
    else:
        from rosidl_parser import definition as d
        slot = dict(_fields(ParameterValue))[field]
        val = random_value(slot, vals)
    try:
        setattr(v, field, val)
    except (AssertionError, ValueError, TypeError, OverflowError):
        pass
    return v


# --------------------------------------------------------------------------------------------
# The fuzz run.

def _type_class(type_name):
    """Message or service class of a graph type string ``pkg/msg/Name`` / ``pkg/srv/Name``."""
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def discover(node, nodes=NODES, timeout=30.0, spin=None):
    """Return ``{node: {'topics': {topic: type}, 'services': {service: type}}}``.

    Waits until every node shows its parameter services (the last a node creates) and the
    lists stop changing for a second.

    :param node: an rclpy node in the stack's domain
    :param nodes: node names
    :param timeout: wall s
    :param spin: ``f(seconds)`` that serves callbacks while waiting
    """
    own = node.get_name()
    state = {'last': None, 'since': time.monotonic()}
    end = time.monotonic() + timeout
    out = {}
    while time.monotonic() < end:
        out = {}
        for n in nodes:
            try:
                subs = node.get_subscriber_names_and_types_by_node(n, '/')
                srvs = node.get_service_names_and_types_by_node(n, '/')
            except Exception:  # rclpy raises NodeNameNonExistentError before discovery
                subs, srvs = [], []
            out[n] = {'topics': {t: ty[0] for t, ty in subs if ty},
                      'services': {s: ty[0] for s, ty in srvs if ty}}
        sig = repr(out)
        complete = all(f'/{n}/set_parameters' in out[n]['services'] for n in nodes)
        if sig != state['last']:
            state['last'], state['since'] = sig, time.monotonic()
        elif complete and time.monotonic() - state['since'] > 1.0:
            break
        (spin or time.sleep)(0.1)
    for n in out:
        out[n]['topics'].pop(f'/{own}', None)
    return out


class Fuzz:
    """One fuzz run on a running stack (see the module docstring).

    :param probe: :class:`~hmppi_ros.tools.faults.Probe` on a running stack (it is up)
    :param seed: random seed
    :param rate: messages and service calls per wall second, all targets together
    :param max_pending: most service calls in flight
    :param skip: topic or service names left out
    :param max_len: usual longest random sequence
    """

    def __init__(self, probe, seed=0, rate=100.0, max_pending=8, skip=(), max_len=16):
        self.probe, self.node, self.stack = probe, probe.node, probe.stack
        self.rng = np.random.default_rng(seed)
        self.vals = Values(self.rng, max_len=max_len)
        self.seed = seed
        self.rate = float(rate)
        self.max_pending = int(max_pending)
        self.skip = set(skip)
        self.robot = probe.robot
        self.tau_max = np.asarray(self.robot.tau_max, dtype=float)
        names = set(self.robot.joints) | set(self.robot.held_joints) | {
            self.robot.ee_link, self.robot.ft_link, self.robot.base_link} | {
            s.link for s in self.robot.collision_spheres}
        self.names = tuple(sorted(names)) + self.robot.base_joint_names
        self.mutator = Mutator(self.vals, self.names, self.sim_now)
        self.targets = []      # (kind, node, name, class)
        self.templates = {}    # topic -> message
        self.params = {}       # node -> {name: ParameterValue}
        self.pubs, self.clients = {}, {}
        self.pending = []      # (wall t, target, future)
        self.sent = {}         # target name -> {'random': n, 'mutated': n, 'calls': n, ...}
        self.torques = {'n': 0, 'nonfinite': 0, 'wrong_length': 0, 'over_limit': 0,
                        'max_ratio': 0.0, 'first_bad': None, 'seq_first': None,
                        'seq_last': None, 'during': 0, 'after': 0}
        self.phase = 'before'
        self.errors = {}

    # ------------------------------------------------------------------ time
    def sim_now(self):
        """Sim time estimate from the sim's diagnostics (``/clock`` and ``ee_pose`` are fuzzed).

        The last reported ``sim_time_s`` plus the wall time since, times the reported RTF.
        """
        box = self.probe.diags.get('hmppi_sim: physics')
        if not box:
            return 0.0
        wall, d = box[-1]
        rtf = d.get('real_time_factor', 1.0)
        rtf = rtf if isinstance(rtf, float) and math.isfinite(rtf) else 1.0
        return float(d.get('sim_time_s', 0.0)) + max(0.0, time.time() - wall) * min(rtf, 2.0)

    # ------------------------------------------------------------------ monitor
    def _on_torque(self, msg, info):
        if any(dim.label == TAG for dim in msg.layout.dim):
            return
        t = self.torques
        t['n'] += 1
        t[self.phase if self.phase in ('during', 'after') else 'before'] = \
            t.get(self.phase, 0) + 1
        seq = info.get('publication_sequence_number')
        if isinstance(seq, int):
            # A restarted controller would start again at 1; there is none here.
            t['seq_first'] = seq if t['seq_first'] is None else min(t['seq_first'], seq)
            t['seq_last'] = seq if t['seq_last'] is None else max(t['seq_last'], seq)
        tau = np.asarray(msg.data, dtype=float)
        bad = None
        if tau.shape != self.tau_max.shape:
            t['wrong_length'] += 1
            bad = f'{tau.size} values'
        elif not np.all(np.isfinite(tau)):
            t['nonfinite'] += 1
            bad = f'non-finite {tau.tolist()}'
        else:
            ratio = float(np.max(np.abs(tau) / self.tau_max))
            t['max_ratio'] = max(t['max_ratio'], ratio)
            if ratio > 1.0 + 1e-9:
                t['over_limit'] += 1
                bad = f'beyond tau_max: {tau.tolist()}'
        if bad and t['first_bad'] is None:
            t['first_bad'] = f'{self.phase}: {bad}'

    def monitor(self):
        """Start checking the controller's torque commands (reliable, deep queue)."""
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray
        qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(Float64MultiArray, 'effort_controller/commands',
                                      self._on_torque, qos)

    # ------------------------------------------------------------------ set-up
    def setup(self, timeout=60.0):
        """Discover the targets, learn templates and parameters; return the target table."""
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        spin = self.probe.obs.executor.spin_once
        graph = discover(self.node, timeout=timeout,
                         spin=lambda s: spin(timeout_sec=s))
        self.graph = graph
        topics, services = {}, {}
        for n, g in graph.items():
            for t, ty in g['topics'].items():
                topics.setdefault(t, [ty, []])[1].append(n)
            for s, ty in g['services'].items():
                services[s] = (ty, n)
        for t, (ty, takers) in sorted(topics.items()):
            if t in self.skip:
                continue
            self.targets.append(('topic', tuple(takers), t, _type_class(ty)))
        for s, (ty, n) in sorted(services.items()):
            if s in self.skip:
                continue
            self.targets.append(('service', (n,), s, _type_class(ty)))
        qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        # Templates from the stack's own publishers, before any fuzz message exists.
        learned = {}
        subs = []
        for kind, _, name, cls in self.targets:
            if kind != 'topic':
                continue
            if self.node.count_publishers(name) > 0:
                subs.append(self.node.create_subscription(
                    cls, name, lambda m, name=name: learned.setdefault(name, m),
                    QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                               reliability=ReliabilityPolicy.BEST_EFFORT)))
            self.pubs[name] = self.node.create_publisher(cls, name, qos)
        want = [n for k, _, n, _ in self.targets if k == 'topic'
                and self.node.count_publishers(n) > 1]
        self.probe.wait(lambda: all(n in learned for n in want), timeout)
        for s in subs:
            self.node.destroy_subscription(s)
        for kind, _, name, cls in self.targets:
            if kind == 'topic':
                self.templates[name] = learned.get(name) or self._synthetic(name, cls)
            else:
                self.clients[name] = self.node.create_client(cls, name)
        self._learn_parameters(timeout)
        for kind, takers, name, _ in self.targets:
            self.sent[name] = {'kind': kind, 'nodes': list(takers), 'random': 0, 'mutated': 0,
                               'answered': 0, 'timed_out': 0, 'accepted_params': 0,
                               'rejected_params': 0}
        return self.targets

    def _synthetic(self, name, cls):
        """A valid message for a topic nobody in the stack publishes (goal, wrench)."""
        msg = cls()
        if hasattr(msg, 'header'):
            msg.header.frame_id = 'world'
        if hasattr(msg, 'pose') and hasattr(msg.pose, 'position'):
            d = self.probe.diag('planner') or {}
            p = d.get('goal_position') or [0.0, 0.0, 0.0]
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = \
                (float(v) for v in p)
            msg.pose.orientation.w = 1.0
        if hasattr(msg, 'wrench'):
            msg.header.frame_id = self.robot.ee_link
            msg.wrench.force.z = -1.0
        return msg

    def _call(self, client, request, timeout):
        if not client.wait_for_service(timeout_sec=timeout):
            return None
        fut = client.call_async(request)
        self.probe.wait(fut.done, timeout)
        return fut.result() if fut.done() else None

    def _learn_parameters(self, timeout):
        """Every node's parameter names and values (the three nodes asked at once)."""
        from rcl_interfaces.srv import GetParameters, ListParameters
        lists = {n: self.node.create_client(ListParameters, f'/{n}/list_parameters')
                 for n in NODES}
        gets = {n: self.node.create_client(GetParameters, f'/{n}/get_parameters')
                for n in NODES}
        self.probe.wait(lambda: all(c.service_is_ready() for c in
                                    list(lists.values()) + list(gets.values())), timeout)
        futs = {n: c.call_async(ListParameters.Request()) for n, c in lists.items()
                if c.service_is_ready()}
        self.probe.wait(lambda: all(f.done() for f in futs.values()), timeout)
        names = {n: list(f.result().result.names) for n, f in futs.items() if f.done()}
        gfuts = {}
        for n, c in gets.items():
            if names.get(n):
                req = GetParameters.Request()
                req.names = names[n]
                gfuts[n] = c.call_async(req)
        self.probe.wait(lambda: all(f.done() for f in gfuts.values()), timeout)
        for n in NODES:
            f = gfuts.get(n)
            self.params[n] = dict(zip(names[n], f.result().values)) \
                if f is not None and f.done() else {}

    # ------------------------------------------------------------------ sending
    def _message(self, name, cls):
        if self.vals.chance(0.5):
            msg = random_message(cls, self.vals, names=self.names)
            how = 'random'
        else:
            msg = copy_message(self.templates[name])
            self.mutator.restamp(msg)
            self.mutator.mutate(msg)
            how = 'mutated'
        if hasattr(msg, 'layout') and hasattr(msg.layout, 'dim'):
            from std_msgs.msg import MultiArrayDimension
            msg.layout.dim = list(msg.layout.dim) + [MultiArrayDimension(label=TAG)]
        return msg, how

    def _request(self, name, cls):
        node = name.rsplit('/', 1)[0].lstrip('/')
        if name.endswith('/set_parameters') or name.endswith('/set_parameters_atomically'):
            if self.vals.chance(0.8):
                from rcl_interfaces.msg import Parameter
                req = cls.Request()
                known = self.params.get(node, {})
                names = list(known) or ['x']
                plist = []
                for _ in range(int(self.rng.integers(1, 4))):
                    pname = self.vals.pick(names) if self.vals.chance(0.85) else \
                        self.vals.string(tuple(names))
                    plist.append(Parameter(name=pname, value=parameter_value(
                        self.vals, known.get(pname))))
                req.parameters = plist
                return req, 'mutated'
        return random_message(cls.Request, self.vals, names=self.names), 'random'

    def send_one(self):
        """Send one random message or service call to a target drawn uniformly."""
        kind, _, name, cls = self.targets[int(self.rng.integers(len(self.targets)))]
        box = self.sent[name]
        if kind == 'topic':
            msg, how = self._message(name, cls)
            try:
                self.pubs[name].publish(msg)
            except Exception as exc:  # a message the serialiser refuses is not sent
                self.errors[type(exc).__name__] = self.errors.get(type(exc).__name__, 0) + 1
                return
            box[how] += 1
            return
        if len(self.pending) >= self.max_pending:
            return
        client = self.clients[name]
        if not client.service_is_ready():
            return
        req, how = self._request(name, cls)
        try:
            fut = client.call_async(req)
        except Exception as exc:
            self.errors[type(exc).__name__] = self.errors.get(type(exc).__name__, 0) + 1
            return
        box[how] += 1
        self.pending.append((time.monotonic(), name, fut))

    def _reap(self, timeout=5.0):
        now = time.monotonic()
        keep = []
        for t0, name, fut in self.pending:
            if fut.done():
                box = self.sent[name]
                box['answered'] += 1
                res = fut.result()
                results = getattr(res, 'results', None)
                if results is None and hasattr(res, 'result') and \
                        hasattr(res.result, 'successful'):
                    results = [res.result]
                for r in results or ():
                    box['accepted_params' if r.successful else 'rejected_params'] += 1
            elif now - t0 > timeout:
                self.sent[name]['timed_out'] += 1
            else:
                keep.append((t0, name, fut))
        self.pending = keep

    def run(self, seconds):
        """Fuzz for ``seconds`` of wall time; return ``{name: exit code}`` of dead nodes."""
        self.phase = 'during'
        period = 1.0 / self.rate
        t_end = time.monotonic() + seconds
        nxt = time.monotonic()
        spin = self.probe.obs.executor.spin_once
        while True:
            now = time.monotonic()
            if now >= t_end:
                break
            if nxt < now - 1.0:
                nxt = now  # fell behind (a loaded machine): never burst to catch up
            while nxt <= now:
                self.send_one()
                nxt += period
            self._reap()
            dead = self.stack.dead()
            if dead:
                return dead
            spin(timeout_sec=max(0.0, min(nxt - time.monotonic(), 0.01)))
        return {}

    # ------------------------------------------------------------------ clean-up
    def restore(self, timeout=30.0):
        """Set back the parameters the fuzz changed; clear persistent wrenches.

        :returns: ``{'changed': [...], 'restored': [...], 'failed': [...],
            'wrenches_cleared': [...]}``
        """
        from rcl_interfaces.msg import Parameter
        from rcl_interfaces.srv import GetParameters, SetParameters
        self.phase = 'after'
        # Outstanding calls first: a late set_parameters must not land after the restore.
        self.probe.wait(lambda: (self._reap(timeout=timeout) or not self.pending),
                                  timeout)
        out = {'changed': [], 'restored': [], 'failed': [], 'wrenches_cleared': []}
        for n, before in self.params.items():
            gc = self.node.create_client(GetParameters, f'/{n}/get_parameters')
            sc = self.node.create_client(SetParameters, f'/{n}/set_parameters')
            req = GetParameters.Request()
            req.names = list(before)
            got = self._call(gc, req, timeout)
            if got is None:
                out['failed'].append(f'{n}: get_parameters timed out')
                continue
            for pname, now_v in zip(before, got.values):
                if _same(now_v, before[pname]):
                    continue
                out['changed'].append(f'{n}.{pname}')
                sreq = SetParameters.Request()
                sreq.parameters = [Parameter(name=pname, value=before[pname])]
                res = self._call(sc, sreq, timeout)
                ok = res is not None and res.results[0].successful
                (out['restored'] if ok else out['failed']).append(f'{n}.{pname}')
        out['wrenches_cleared'] = self.clear_wrenches()
        return out

    def clear_wrenches(self):
        """Publish a zero wrench on every link the sim logged as holding one."""
        log_events = stack_inspect.log_events
        wrench_topics = [name for kind, _, name, cls in self.targets
                         if kind == 'topic' and hasattr(cls(), 'wrench')]
        held = set()
        for _, line in log_events(self.stack, 'sim', '~/apply_wrench holding on'):
            held.add(line.split(' on ', 1)[1].split(':', 1)[0])
        for topic in wrench_topics:
            cls = self.templates[topic].__class__
            for link in sorted(held):
                msg = cls()
                msg.header.frame_id = link
                self.pubs[topic].publish(msg)
        if held:
            # Delivered before anything else happens (reliable; wait for the sim's log line).
            self.probe.wait(lambda: all(
                log_events(self.stack, 'sim', f'~/apply_wrench cleared on {link}')
                for link in held), 10.0)
        return sorted(held)

    def summary(self):
        """Counts of what was sent and what the torque monitor saw."""
        t = dict(self.torques)
        if t['seq_first'] is not None:
            t['published'] = t['seq_last'] - t['seq_first'] + 1
            t['checked_share'] = t['n'] / max(t['published'], 1)
        return {'seed': self.seed, 'rate': self.rate, 'sent': self.sent, 'torques': t,
                'send_errors': self.errors,
                'targets': [f'{k} {n} ({"/".join(tk)})' for k, tk, n, _ in self.targets]}


def _same(a, b):
    """Equal parameter values (NaN equals NaN, arrays element-wise)."""
    if a.type != b.type:
        return False
    field = PARAM_FIELDS.get(a.type)
    if field is None:
        return True
    x, y = getattr(a, field), getattr(b, field)
    if isinstance(x, float) and isinstance(y, float):
        return x == y or (math.isnan(x) and math.isnan(y))
    return list(x) == list(y) if not isinstance(x, (str, bool, int)) else x == y


def local_only(env=None):
    """Refuse to fuzz unless discovery stays on this machine (localhost, no static peers).

    The stack's nodes run with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in their own leased
    domain (:func:`~hmppi_ros.stack.launch.ros_env`); the fuzzing participant must too.

    :param env: environment to check (default ``os.environ``)
    :raises RuntimeError: discovery could reach other hosts
    """
    env = os.environ if env is None else env
    rng = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '')
    peers = env.get('ROS_STATIC_PEERS', '').strip()
    if rng != 'LOCALHOST' or peers:
        raise RuntimeError(f'the fuzz sends only on this machine: needs '
                           f'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and no ROS_STATIC_PEERS '
                           f'(have {rng or "unset"!r}, peers {peers or "none"!r})')


def fuzz(probe, seconds, seed=0, rate=100.0, goal=None, goal_timeout=180.0, skip=(),
         out=None):
    """Fuzz a running stack for ``seconds``, restore, then reach a goal; return the result.

    :param probe: :class:`~hmppi_ros.tools.faults.Probe` on a running, up stack
    :param seconds: wall seconds of fuzz
    :param seed: random seed
    :param rate: messages and calls per second
    :param goal: ``(position (3,), quaternion xyzw (4,))`` reached afterwards (default:
        :func:`goal_after`)
    :param goal_timeout: wall s to reach it
    :param skip: topics or services left out
    :param out: optional ``f(line)`` for progress
    :returns: dict; ``ok`` is True when every check passed
    """
    say = out or (lambda line: None)
    local_only()
    f = Fuzz(probe, seed=seed, rate=rate, skip=skip)
    f.monitor()
    say('[fuzz] discovering what the nodes take, learning templates and parameters')
    t_setup = time.monotonic()
    targets = f.setup()
    say(f'[fuzz] set up in {time.monotonic() - t_setup:.1f} s')
    say(f'[fuzz] {len(targets)} targets: ' + ', '.join(n for _, _, n, _ in targets))
    t0 = time.time()
    dead = f.run(seconds)
    fuzz_s = time.time() - t0
    say(f'[fuzz] {fuzz_s:.1f} s of fuzz; dead: {dead or "none"}')
    result = {'seconds': seconds, 'fuzz_wall_s': fuzz_s, 'dead_during': dead}
    if dead:
        result.update(f.summary(), ok=False, dead_after=dead)
        return result
    result['restore'] = f.restore()
    say(f'[fuzz] restored {result["restore"]}')
    if goal is None:
        # A clean hand position: wait for fresh ee_pose samples from the sim alone.
        n0 = len(probe.poses)
        probe.wait(lambda: len(probe.poses) >= n0 + 20, 30.0)
        hand = probe.hand()
        if hand is None or not np.all(np.isfinite(hand)):
            hand = np.zeros(3)
        goal = goal_after(f.robot, probe.stack.params_file, hand)
    position, quaternion = goal
    t_goal = time.time()
    # Stamped zero ("unstamped"): the goal gate lets it through whatever stamp a fuzz goal
    # left there; the ordering itself is checked in test_ros_fault_inputs.
    probe.send_goal(position, quaternion, stamp=0.0)
    reached, d = False, None
    try:
        probe.until_goal(position, timeout=60.0)
        d = probe.until_reached(timeout=goal_timeout, after=t_goal)
        reached = True
    except TimeoutError as exc:
        result['goal_error'] = str(exc)[:2000]
    # And a second more of torques at rest on the goal (200 commands at the control rate).
    n_after = f.torques['after']
    probe.wait(lambda: f.torques['after'] >= n_after + 200, 10.0)
    result['goal'] = {'position': list(position), 'orientation': list(quaternion),
                      'reached': reached, 'wall_s': time.time() - t_goal,
                      'time_to_goal_s': (d or {}).get('time_to_goal_s'),
                      'position_error_m': (d or {}).get('position_error_m')}
    result['dead_after'] = probe.stack.dead()
    result.update(f.summary())
    result['counters'] = {n: {k: v for k, v in (probe.diag(n) or {}).items()
                              if isinstance(v, (int, float)) and not isinstance(v, bool)
                              and any(w in k for w in ('rejected', 'refused', 'dropped',
                                                       'ignored', 'clipped', 'bad', 'jumps',
                                                       'hold', 'nonfinite'))}
                          for n in ('sim', 'planner', 'controller')}
    t = result['torques']
    result['ok'] = bool(not result['dead_after'] and reached and t['n'] > 0
                        and t['nonfinite'] == 0 and t['wrong_length'] == 0
                        and t['over_limit'] == 0 and t['during'] > 0 and t['after'] > 0
                        and not result['restore']['failed'])
    return result


def goal_after(robot, params_file, hand):
    """The goal reached after the fuzz: the planner's configured goal or the ready pose's hand
    pose, whichever is farther from the hand now (so that reaching it takes a real motion).

    :param robot: the stack's robot description
    :param params_file: the stack's parameter file
    :param hand: ``(3,)`` hand position now, m
    :returns: ``(position (3,), quaternion xyzw (4,))``
    """
    cfg = load_config(params_file, 'hmppi_planner')
    configured = (np.asarray(cfg.goal_position, float), np.asarray(cfg.goal_orientation, float))
    ready = stack_inspect.hand_pose(robot, robot.ready_q)
    hand = np.asarray(hand, float)
    if np.linalg.norm(configured[0] - hand) >= np.linalg.norm(ready[0] - hand):
        return configured
    return ready


def report(result, write=print):
    """Print a fuzz result.

    :param result: :func:`fuzz` output
    :param write: ``f(line)``
    """
    write(f'== fuzz {result["seconds"]:g} s (seed {result.get("seed")}, '
          f'{result.get("rate", 0):g} msg/s)')
    for name, s in result.get('sent', {}).items():
        extra = '' if s['kind'] == 'topic' else (
            f', answered {s["answered"]}, timed out {s["timed_out"]}' + (
                f', params accepted {s["accepted_params"]} rejected {s["rejected_params"]}'
                if s['accepted_params'] or s['rejected_params'] else ''))
        write(f'  {s["kind"]:7s} {name} ({"/".join(s["nodes"])}): random {s["random"]}, '
              f'mutated {s["mutated"]}{extra}')
    t = result.get('torques', {})
    write(f'  torques from the controller: {t.get("n")} checked (during {t.get("during")}, '
          f'after {t.get("after")}) of {t.get("published")} published '
          f'({100 * t.get("checked_share", 0):.0f} %); non-finite {t.get("nonfinite")}, '
          f'wrong length {t.get("wrong_length")}, beyond tau_max {t.get("over_limit")}, '
          f'max |tau|/tau_max {t.get("max_ratio", 0):.3f}'
          + (f'; first bad: {t["first_bad"]}' if t.get('first_bad') else ''))
    write(f'  nodes died: during {result.get("dead_during") or "none"}, after '
          f'{result.get("dead_after") or "none"}')
    r = result.get('restore')
    if r:
        write(f'  parameters changed by the fuzz: {len(r["changed"])} (restored '
              f'{len(r["restored"])}, failed {r["failed"] or "none"}); wrenches cleared on '
              f'{r["wrenches_cleared"] or "none"}')
    g = result.get('goal')
    if g:
        write(f'  goal after the fuzz {np.round(g["position"], 4).tolist()}: '
              + (f'reached in {g["time_to_goal_s"]:.2f} s sim ({g["wall_s"]:.1f} s wall), '
                 f'error {g["position_error_m"]:.4f} m' if g['reached'] else
                 f'NOT reached within {g["wall_s"]:.0f} s'))
    if result.get('counters'):
        write(f'  node counters after: {result["counters"]}')
    if result.get('send_errors'):
        write(f'  messages the serialiser refused (not sent): {result["send_errors"]}')
    write(f'  {"PASSED" if result.get("ok") else "FAILED"}')
