"""Input checks and watchdog bookkeeping for the nodes, as pure Python (no rclpy, no messages).

Everything here is a plain function or a small class over floats and numpy arrays, so the
rules the nodes apply (which stamps count as stale, which goals are reachable, when a clock has
stalled, what a bad parameter message says) are unit-tested without starting ROS.

Reach (ours, from the robot description): the end-effector frame is at most ``reach`` from the
shoulder (the second joint's axis, ``shoulder_height`` above the arm's base link, shifted by
``arm_mount`` on a mobile base). The ground plane of every world is ``z = 0``, and the hand
extends beyond its frame: pointing straight down (the goals' usual pose) its collision spheres
reach :func:`hand_clearance` below the frame (the Panda's hand and fingers 0.124 m with the
fitted spheres' padding, its TCP offset being 0.1034 m; the iiwa's flange 0.067 m), so no hand
goal below ``FLOOR_Z_M + hand_clearance`` counts as reachable.
"""

from dataclasses import dataclass
import difflib
import math
import re

import numpy as np

FLOOR_Z_M = 0.0
# An unreachable goal is replaced by the closest point this far inside the reachable set: the
# boundary itself is the fully stretched (singular) arm, where computed torque misbehaves.
REACH_MARGIN_M = 0.03
# Parameters rclpy or the RMW may own that no config dataclass lists.
FOREIGN_PARAMETER_PREFIXES = ('qos_overrides.',)
# A stamp this far ahead of the reader's clock is not from this clock (StampGate). A starved
# reader's clock may lag its newest message by a few control periods, never by a second.
FUTURE_STAMP_S = 1.0


# --------------------------------------------------------------------------------------------
# Header stamps.

class StampGate:
    """Accept messages in stamp order: one older than the last accepted is ignored.

    Equal stamps pass (a repeated message is harmless). With ``unstamped_ok`` a zero stamp
    (a publisher that never fills the header, as many goal tools do) passes without moving the
    gate. :meth:`reset` forgets the order, e.g. after the clock jumped back (a restarted sim
    starts its stamps at zero again).

    A stamp more than ``max_ahead`` seconds after the reader's clock (``now``, when given and
    positive) would move the gate past every real message to come: it is ignored and counted
    in :attr:`future` (and :attr:`ignored`), or, with ``foreign_ok``, it passes without moving
    the gate (a goal tool stamping with its own wall clock is not wrong, just unordered).

    :param unstamped_ok: let zero stamps through
    :param max_ahead: s a stamp may lead the reader's clock (None: no limit)
    :param foreign_ok: pass stamps beyond ``max_ahead`` unordered instead of ignoring them
    """

    def __init__(self, unstamped_ok=False, max_ahead=FUTURE_STAMP_S, foreign_ok=False):
        self.unstamped_ok = unstamped_ok
        self.max_ahead = max_ahead
        self.foreign_ok = foreign_ok
        self.last = None
        self.ignored = 0
        self.future = 0
        self.reason = ''

    def _unordered(self, t, now):
        """Return True when ``t`` is exempt from the order (unstamped, or foreign and ahead)."""
        if self.unstamped_ok and t == 0.0:
            return True
        return self.foreign_ok and self.ahead(t, now)

    def ahead(self, t, now):
        """Return True when ``t`` leads the clock ``now`` by more than ``max_ahead``.

        :param t: header stamp, s
        :param now: the reader's clock, s (None or <= 0: not known yet, never ahead)
        """
        return (self.max_ahead is not None and now is not None and now > 0.0
                and t > now + self.max_ahead)

    def check(self, t, now=None):
        """Return True when a message stamped ``t`` is in order; remember nothing.

        On False, :attr:`reason` says why (older than the last accepted, or in the future).

        :param t: header stamp, s
        :param now: the reader's clock, s (for the future check)
        """
        if self._unordered(t, now):
            return True
        if self.ahead(t, now):
            self.ignored += 1
            self.future += 1
            self.reason = (f'{t - now:.3f} s in the future (clock {now:.3f} s; more than '
                           f'{self.max_ahead:g} s ahead)')
            return False
        if self.last is not None and t < self.last:
            self.ignored += 1
            self.reason = f'older than the last accepted ({self.last:.3f} s)'
            return False
        return True

    def commit(self, t, now=None):
        """Remember ``t`` as the last accepted stamp (after the message itself was accepted).

        :param t: header stamp, s
        :param now: the reader's clock, s (a foreign stamp is not remembered)
        """
        if not self._unordered(t, now):
            self.last = t

    def accept(self, t, now=None):
        """Return True when a message stamped ``t`` is in order, and remember its stamp.

        :param t: header stamp, s
        :param now: the reader's clock, s (for the future check)
        """
        if not self.check(t, now):
            return False
        self.commit(t, now)
        return True

    def reset(self):
        """Forget the last accepted stamp (the ignored counts are kept)."""
        self.last = None


class StepGrid:
    """Decide which incoming states a fixed-rate loop steps on (the controller, issue 14).

    The loop runs on the states themselves instead of a timer: a state is due when its stamp
    reaches the next grid time less ``slack`` (stamp rounding and jitter), and stepping on it
    advances the grid by one period. A state that comes a whole period or more after the grid
    time (a gap: dropped states, a starved reader) restarts the grid at its own stamp, so the
    loop never steps twice on one state nor tries to catch up. At 500 Hz on 1 kHz states it
    steps on every second one; at 200 Hz on every fifth; at 1 kHz on each.

    :param period: loop period, s of the states' clock
    :param slack: fraction of a period a state may come early and still be due
    """

    def __init__(self, period, slack=0.1):
        if not period > 0 or not 0 <= slack < 1:
            raise ValueError(f'StepGrid: period must be > 0 and slack in [0, 1) (got {period}, '
                             f'{slack})')
        self.period = float(period)
        self.slack = float(slack) * self.period
        self.next = None

    def due(self, stamp):
        """Return True when the state stamped ``stamp`` (s) is to be stepped on."""
        if self.next is not None and stamp < self.next - self.slack:
            return False
        if self.next is None or stamp >= self.next + self.period:
            self.next = stamp + self.period
        else:
            self.next += self.period
        return True

    def reset(self):
        """Forget the grid (a clock that jumped back): the next state is due."""
        self.next = None


def clock_problem(sec, nanosec):
    """Return why a ``/clock`` message cannot be a ROS time, or None when it can.

    rclpy's ``Time`` refuses negative seconds (and raised inside the time source's callback,
    which killed the node); an unnormalised ``nanosec`` is a valid (if odd) time.

    :param sec: ``clock.sec`` (int32)
    :param nanosec: ``clock.nanosec`` (uint32)
    """
    if sec < 0 or nanosec < 0:
        return f'negative time ({sec} s, {nanosec} ns)'
    return None


# --------------------------------------------------------------------------------------------
# Goals.

@dataclass
class Reach:
    """Outcome of :func:`reach_check`.

    :param reachable: the position is inside the arm's (or the mobile robot's) workspace
    :param target: where the planner should go: the goal itself, or the closest reachable point
    :param shortfall: distance from ``target`` to the goal, m (0 when reachable)
    :param reason: why it is unreachable (None when reachable)
    """

    reachable: bool
    target: np.ndarray
    shortfall: float
    reason: str = None


def hand_clearance(robot):
    """Return how far below its frame the hand reaches when pointing straight down, m.

    The largest ``centre_z + radius`` over the collision spheres on ``robot.ee_link``, in that
    link's frame (its z axis points out of the flange; 0 when the description lists none).

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription`
    """
    ext = [float(s.center[2]) + s.radius for s in robot.collision_spheres
           if s.link == robot.ee_link]
    return max(ext + [0.0])


def min_hand_height(robot):
    """Return the lowest reachable hand height, m (the hand would touch the floor below it).

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription`
    """
    return FLOOR_Z_M + hand_clearance(robot)


def shoulder_position(robot):
    """Return the shoulder in the frame the arm is mounted in (world, or the base frame), m.

    :param robot: :class:`~hmppi_ros.core.description.RobotDescription`
    """
    return np.asarray(robot.arm_mount, dtype=float) + np.array([0.0, 0.0,
                                                                 robot.shoulder_height])


def reach_check(position, robot, margin=REACH_MARGIN_M, floor=None):
    """Check a goal position against the workspace; return the point to plan for.

    A fixed arm reaches a ball of radius ``robot.reach`` around its shoulder, above
    ``floor``. A mobile robot can drive anywhere, so only the height band counts: from
    ``floor`` up to the shoulder height plus the reach. An unreachable goal maps to the
    closest point of the workspace shrunk by ``margin`` ("go as close as it can").

    :param position: ``(3,)`` goal position in the world, m
    :param robot: :class:`~hmppi_ros.core.description.RobotDescription` (reach, shoulder
        height, arm mount, end-effector spheres, base or none)
    :param margin: how far inside the boundary an unreachable goal is moved, m
    :param floor: lowest hand height, m; default :func:`min_hand_height`
    :returns: :class:`Reach`
    """
    p = np.asarray(position, dtype=float).reshape(3)
    reach = float(robot.reach)
    floor = min_hand_height(robot) if floor is None else float(floor)
    shoulder = shoulder_position(robot)
    if robot.mobile:
        lo, hi = floor, float(shoulder[2]) + reach
        if lo <= p[2] <= hi:
            return Reach(True, p.copy(), 0.0)
        target = p.copy()
        target[2] = min(max(p[2], lo + margin), hi - margin)
        where = (f'below {lo:.2f} m (the hand would touch the floor)' if p[2] < lo
                 else f'above the arm\'s reach ({hi:.3f} m)')
        return Reach(False, target, float(abs(p[2] - target[2])),
                     f'height {p[2]:.3f} m is {where}')
    d = float(np.linalg.norm(p - shoulder))
    if d <= reach and p[2] >= floor:
        return Reach(True, p.copy(), 0.0)
    r = reach - margin
    target = p.copy()
    # Closest point of {|x - shoulder| <= r, z >= floor + margin}: lift onto the floor plane
    # first, then pull in along the ray from the shoulder (within the plane when lifted).
    z_min = floor + margin
    if target[2] < z_min:
        target[2] = z_min
        horiz = target[:2] - shoulder[:2]
        h = float(np.linalg.norm(horiz))
        h_max = math.sqrt(max(r * r - (z_min - shoulder[2]) ** 2, 0.0))
        if h > h_max:
            target[:2] = shoulder[:2] + horiz * (h_max / h)
    else:
        v = target - shoulder
        n = float(np.linalg.norm(v))
        if n > r:
            target = shoulder + v * (r / n)
    why = []
    if d > reach:
        why.append(f'{d:.3f} m from the shoulder, beyond the arm\'s reach of {reach:.3f} m')
    if p[2] < floor:
        why.append(f'height {p[2]:.3f} m is below {floor:.2f} m (the hand would touch the '
                   'floor)')
    return Reach(False, target, float(np.linalg.norm(p - target)), '; '.join(why))


# --------------------------------------------------------------------------------------------
# Wrenches (the sim's ~/apply_wrench and ~/push).

#: largest accepted |torque| of a wrench, N*m: the sim's default max_push_force (200 N) at a
#: 0.25 m lever (about the hand's length). Beyond it (or non-finite) a wrench is rejected:
#: PyBullet integrates whatever it gets, and a 1e308 N*m torque turned the physics into NaN.
MAX_WRENCH_TORQUE_NM = 50.0


def wrench_problem(force, torque, max_force, max_torque=MAX_WRENCH_TORQUE_NM):
    """Return why a wrench is not acceptable, or None.

    :param force: ``(3,)`` N
    :param torque: ``(3,)`` N*m
    :param max_force: largest accepted |force|, N (the sim's ``max_push_force``)
    :param max_torque: largest accepted |torque|, N*m
    """
    f = np.asarray(force, dtype=float)
    t = np.asarray(torque, dtype=float)
    if f.shape != (3,) or t.shape != (3,):
        return 'force and torque need 3 values each'
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(t))):
        return 'non-finite force or torque'
    # Norms of huge finite values overflow to inf: compare the largest component first.
    fn = float(np.linalg.norm(f)) if np.max(np.abs(f)) <= max_force else math.inf
    if fn > max_force:
        shown = f'{fn:.1f} N' if math.isfinite(fn) else f'{np.max(np.abs(f)):.3g} N or more'
        return f'|force| = {shown} exceeds max_push_force = {max_force:g} N'
    tn = float(np.linalg.norm(t)) if np.max(np.abs(t)) <= max_torque else math.inf
    if tn > max_torque:
        shown = f'{tn:.1f} N*m' if math.isfinite(tn) else f'{np.max(np.abs(t)):.3g} N*m or more'
        return f'|torque| = {shown} exceeds the limit of {max_torque:g} N*m'
    return None


# --------------------------------------------------------------------------------------------
# Clocks.

class ClockMonitor:
    """Tracks how long (wall time) the node's sim clock has not moved, and backward jumps.

    :param stall_after: wall seconds without progress counted as stalled
    """

    def __init__(self, stall_after=1.0):
        self.stall_after = stall_after
        self.last_sim = None
        self.last_wall = None
        self.jumps_back = 0

    def update(self, sim_now, wall_now):
        """Feed the current sim and wall times; return the backward jump in s (0 if none).

        :param sim_now: node clock, s
        :param wall_now: monotonic wall time, s
        """
        back = 0.0
        if self.last_sim is None or sim_now != self.last_sim:
            if self.last_sim is not None and sim_now < self.last_sim:
                back = self.last_sim - sim_now
                self.jumps_back += 1
            self.last_sim = sim_now
            self.last_wall = wall_now
        return back

    def stalled_for(self, wall_now):
        """Return the wall seconds since the sim clock last moved (0 before any reading).

        :param wall_now: monotonic wall time, s
        """
        return 0.0 if self.last_wall is None else wall_now - self.last_wall

    def stalled(self, wall_now):
        """Return True when the clock has not moved for ``stall_after`` wall seconds.

        :param wall_now: monotonic wall time, s
        """
        return self.stalled_for(wall_now) > self.stall_after


class LogThrottle:
    """Rate-limits log lines per key (rclpy's throttle is per call site, not per topic).

    :param period: s between two lines of the same key
    """

    def __init__(self, period=1.0):
        self.period = period
        self.last = {}
        self.suppressed = {}

    def ready(self, key, now):
        """Return True when a line for ``key`` may be logged at wall time ``now``.

        :param key: e.g. the topic name
        :param now: monotonic wall time, s
        """
        t = self.last.get(key)
        if t is not None and now - t < self.period:
            self.suppressed[key] = self.suppressed.get(key, 0) + 1
            return False
        self.last[key] = now
        return True

    def take_suppressed(self, key):
        """Return and clear how many lines of ``key`` were held back since the last one.

        :param key: the key
        """
        return self.suppressed.pop(key, 0)


def reason_key(text):
    """Return a throttle key for an error text: its words without numbers or value lists.

    ``expected 6 torques, got 5`` and ``expected 6 torques, got 8`` share a key; a NaN
    command does not share it with a short one, so each kind of fault gets its own log line.

    :param text: the reason
    """
    return re.sub(r'\d+(\.\d*)?', '#', re.split(r'[\[(]', text, maxsplit=1)[0]).strip()


def level_max(*levels):
    """Return the most severe of ``ok``, ``warn``, ``error`` (diagnostics levels).

    :param levels: level names
    """
    order = ('ok', 'warn', 'error')
    return max(levels, key=order.index)


# --------------------------------------------------------------------------------------------
# Parameters.

def unknown_parameters(given, declared, prefixes=FOREIGN_PARAMETER_PREFIXES):
    """Return ``[(name, suggestion or None)]`` for given parameter names nobody declared.

    :param given: names from the command line and params files
    :param declared: names the node declared
    :param prefixes: name prefixes owned by rclpy or the RMW, never reported
    """
    declared = list(declared)
    out = []
    for name in sorted(given):
        if name in declared or name.startswith(prefixes):
            continue
        close = difflib.get_close_matches(name, declared, n=1)
        out.append((name, close[0] if close else None))
    return out


def describe_unknown(unknown, node_name):
    """Format :func:`unknown_parameters` output as one error line.

    :param unknown: ``[(name, suggestion)]``
    :param node_name: the node, for the message
    """
    parts = []
    for name, hint in unknown:
        parts.append(f'"{name}"' + (f' (did you mean "{hint}"?)' if hint else ''))
    return f'unknown parameter(s) for {node_name}: ' + ', '.join(parts)


#: ``rcl_interfaces/ParameterType`` values with a value field (0 is NOT_SET)
PARAMETER_TYPES = range(1, 10)
#: parameters no node may change after start: rclpy's time source switches clocks on
#: ``use_sim_time``, and every stamp, timer and gate of a running node assumes one clock
LOCKED_PARAMETERS = ('use_sim_time',)


def parameter_type_problem(name, type_):
    """Return why a set request's value type cannot be applied, or None.

    rclpy's parameter service converts the type with ``Parameter.Type(type)``, which raises on
    anything but 0-9 (the exception left the executor and killed the node); a NOT_SET value
    (0) would undeclare the parameter, which no node here supports.

    :param name: parameter name
    :param type_: ``ParameterValue.type``
    """
    if type_ == 0:
        return (f'parameter "{name}": no value (type NOT_SET); deleting a parameter is not '
                'supported')
    if type_ not in PARAMETER_TYPES:
        return f'parameter "{name}": invalid type {type_} (a ParameterType is 1-9)'
    return None


def locked_parameter_problem(name, old, new):
    """Return why a runtime change of a :data:`LOCKED_PARAMETERS` entry is refused, or None.

    Setting the same value again is no change and passes.

    :param name: parameter name
    :param old: its current value
    :param new: the requested value
    """
    if name in LOCKED_PARAMETERS and (type(new) is not type(old) or new != old):
        return (f'parameter "{name}" is read-only after start (is {old!r}, asked {new!r}); '
                'restart the node to change it')
    return None


_RANGE = re.compile(r'Parameter (\S+) out of range Min: (\S+), Max: (\S+), value: (.*)$')


def parameter_error(name, exc):
    """Turn an rclpy parameter exception into one clear line that names the key.

    rclpy's messages repeat the value and the name (``Invalid parameter value (50.0) for
    parameter. Reason: Parameter x out of range ...: x``); this keeps the reason only.

    :param name: parameter name
    :param exc: the exception raised by ``declare_parameter``
    """
    text = str(exc)
    suffix = f': {name}'
    if text.endswith(suffix):
        text = text[:-len(suffix)]
    if 'Reason: ' in text:
        text = text.split('Reason: ', 1)[1]
    m = _RANGE.match(text)
    if m:
        text = f'out of range [{m.group(2)}, {m.group(3)}] (got {m.group(4)})'
    # Our own on-set callback already names the key ('set: parameter "x": ...').
    m = re.match(r'^set: parameter "[^"]+": (.*)$', text)
    if m:
        text = m.group(1)
    return f'parameter "{name}": {text}'
