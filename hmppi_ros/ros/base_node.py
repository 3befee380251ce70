"""Scaffolding shared by the three nodes: QoS profiles, main(), spin loop, rate statistics.

Runtime facts behind these choices are in DESIGN §6: the EventsExecutor costs ~3x less CPU per
callback than the single-threaded one but busy-loops and ignores SIGINT when spun without a
timeout, so every spin here passes one; high-rate topics are read best-effort with depth 1 so a
slow reader always gets the newest sample instead of a queue of stale ones.
"""

import os
import signal
import sys
import threading
import time

import numpy as np
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from ..core.config import ConfigError

# Readers of 1 kHz/200 Hz streams: newest sample only; also matches reliable writers.
QOS_SENSOR = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                        reliability=ReliabilityPolicy.BEST_EFFORT)
# Writers of high-rate topics: reliable (so reliable readers such as tools can match), depth 1
# so a slow reader never makes the writer queue stale samples.
QOS_STREAM = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                        reliability=ReliabilityPolicy.RELIABLE)
# Low-rate messages where every sample matters (references, goals, diagnostics).
QOS_RELIABLE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE)
# State that a late or restarted reader must still get: the newest sample is kept for it.
QOS_LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: The down channel of the hierarchy: the planner's active goal for the controller's
#: goal-aware cost terms (``task_pose``), geometry_msgs/PoseStamped in the world frame,
#: :data:`QOS_LATCHED` (DESIGN §7).
PLANNER_GOAL_TOPIC = 'hmppi_planner/goal'

SPIN_TIMEOUT_S = 0.1

_stop = threading.Event()
_sigint_seen = threading.Event()


def _on_signal(signum, frame):
    # rclpy's own handler raises KeyboardInterrupt in whatever Python code runs next; inside an
    # EventsExecutor callback that aborts the process (pybind11 error_already_set -> terminate)
    # and leaves shared memory behind. So a signal only asks the spin loop to stop. A second
    # SIGINT (Ctrl-C twice on a stuck process) interrupts for real; SIGTERM never does, so a
    # supervisor's SIGTERM after the terminal's Ctrl-C still ends cleanly.
    if _stop.is_set() and signum == signal.SIGINT and _sigint_seen.is_set():
        raise KeyboardInterrupt
    if signum == signal.SIGINT:
        _sigint_seen.set()
    _stop.set()


def install_signal_handlers():
    """Make SIGINT and SIGTERM stop the spin loops cleanly (see :func:`_on_signal`)."""
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)


def ok(context=None):
    """Return True while no stop signal arrived and the context is up.

    :param context: rclpy context (default context if None)
    """
    return not _stop.is_set() and rclpy.ok(context=context)


def steady_clock():
    """Return a steady clock for wall-time timers (diagnostics run at 1 Hz of wall time)."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def sim_seconds(node):
    """Return the node clock's time in float seconds (sim time with ``use_sim_time``).

    :param node: an rclpy node
    """
    return node.get_clock().now().nanoseconds * 1e-9


def on_clock_jump_back(node, callback):
    """Call ``callback(seconds)`` whenever the node's clock jumps backwards.

    With ``use_sim_time`` that happens when a restarted simulator publishes ``/clock`` from zero
    again. Measured with rclpy Jazzy (EventsExecutor and SingleThreadedExecutor alike): sim-time
    timers keep firing after such a jump (rcl re-arms them one period after the new time), and
    this jump callback runs once, in the executor thread, from the ``/clock`` subscription. What
    does not recover by itself is node state keyed by time (last stamps, reference ages, warm
    starts), so the nodes reset it here.

    :param node: an rclpy node
    :param callback: ``f(seconds_back)``
    :returns: the jump handle; keep a reference (dropping it unregisters the callback)
    """
    def post(jump):
        delta = jump.delta.nanoseconds * 1e-9
        if delta < 0.0:
            callback(-delta)

    threshold = JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1),
                              on_clock_change=False)
    return node.get_clock().create_jump_callback(threshold, post_callback=post)


class InputGuards:
    """What :func:`harden` refused on one node (counts for its diagnostics).

    :param node: the rclpy node (for the log)
    """

    def __init__(self, node):
        from . import validation
        self.node = node
        self.refused_parameters = 0
        self.dropped_clocks = 0
        self.clock_guarded = False
        self.throttle = validation.LogThrottle(1.0)

    def warn(self, text):
        """Log ``text`` at most once a second per kind of fault.

        :param text: the warning
        """
        from . import validation
        key = validation.reason_key(text)
        if self.throttle.ready(key, time.monotonic()):
            more = self.throttle.take_suppressed(key)
            self.node.get_logger().warn(text + (f' ({more} more since the last note)'
                                                if more else ''))

    def refuse(self, reason):
        """Count and log a refused parameter set; return its ``SetParametersResult``.

        :param reason: why
        """
        from rcl_interfaces.msg import SetParametersResult
        self.refused_parameters += 1
        self.warn(f'refused set_parameters: {reason}')
        return SetParametersResult(successful=False, reason=reason)


def harden(node):
    """Guard a node against inputs that rclpy itself does not survive; return the guards.

    The fuzz (``hmppi faults --fuzz``) found them; each is refused with a log line instead:

    - a ``set_parameters`` (or ``set_parameters_atomically``) value whose type is not a
      ``ParameterType`` made rclpy's parameter service raise out of the executor, and a NOT_SET
      value would undeclare the parameter (:func:`guard_parameter_services`);
    - ``use_sim_time`` changed at runtime switched the node's clock under its timers and
      stamps (:func:`lock_parameters`);
    - a ``/clock`` with negative seconds made rclpy's time source raise
      (:func:`guard_clock`).

    :param node: an rclpy node, before it is added to an executor
    :returns: :class:`InputGuards`, also kept as ``node.input_guards``
    """
    guards = InputGuards(node)
    guard_parameter_services(node, guards)
    lock_parameters(node, guards)
    guards.clock_guarded = guard_clock(node, guards)
    node.input_guards = guards
    return guards


def mppi_values(info):
    """The ``/diagnostics`` values of an MPPI step's ``info``: cost, ESS, the non-finite guard.

    :param info: the info dict of a planner plan or a controller command
    :returns: ``cost`` and ``ess`` (float), ``nonfinite_resets`` (so far) and
        ``nonfinite_samples`` (the last cycle's; int), those present
    """
    out = {k: float(info[k]) for k in ('cost', 'ess') if k in info}
    out.update({k: int(info[k]) for k in ('nonfinite_resets', 'nonfinite_samples') if k in info})
    return out


def guard_values(node):
    """The ``/diagnostics`` values of a node's :class:`InputGuards` (none before :func:`harden`).

    :param node: an rclpy node
    :returns: ``{'refused_parameter_sets': n, 'dropped_clocks': n}`` or ``{}``
    """
    guards = getattr(node, 'input_guards', None)
    if guards is None:
        return {}
    return {'refused_parameter_sets': guards.refused_parameters,
            'dropped_clocks': guards.dropped_clocks}


def guard_parameter_services(node, guards):
    """Check the value types of parameter set requests before rclpy converts them.

    Wraps the callbacks of the node's ``~/set_parameters`` and ``~/set_parameters_atomically``
    services (rclpy's :class:`~rclpy.parameter_service.ParameterService`): a value of an
    invalid type or NOT_SET gets a failed result with the reason
    (:func:`~hmppi_ros.validation.parameter_type_problem`); the others go to rclpy one by one,
    as before. Anything rclpy or an on-set callback still raises becomes a failed result too.

    :param node: the rclpy node
    :param guards: :class:`InputGuards`
    """
    from rcl_interfaces.srv import SetParameters, SetParametersAtomically

    from . import validation

    def problem(p):
        return validation.parameter_type_problem(p.name, p.value.type)

    def failed(p, exc):
        node.get_logger().error(f'set_parameters of "{p.name}" raised {type(exc).__name__}: '
                                f'{exc}')
        return guards.refuse(f'parameter "{p.name}": {type(exc).__name__}: {exc}')

    def each(inner):
        def callback(request, response):
            for p in request.parameters:
                why = problem(p)
                if why is not None:
                    response.results.append(guards.refuse(why))
                    continue
                try:
                    one = inner(SetParameters.Request(parameters=[p]),
                                SetParameters.Response())
                    response.results.extend(one.results)
                except Exception as exc:  # never out of the executor: the node would die
                    response.results.append(failed(p, exc))
            return response
        return callback

    def atomic(inner):
        def callback(request, response):
            for p in request.parameters:
                why = problem(p)
                if why is not None:
                    response.result = guards.refuse(why)
                    return response
            try:
                return inner(request, response)
            except Exception as exc:  # never out of the executor
                response.result = failed(request.parameters[0], exc)
                return response
        return callback

    for srv in node.services:
        if srv.srv_type is SetParameters:
            srv.callback = each(srv.callback)
        elif srv.srv_type is SetParametersAtomically:
            srv.callback = atomic(srv.callback)


def lock_parameters(node, guards):
    """Refuse runtime changes of :data:`~hmppi_ros.validation.LOCKED_PARAMETERS`.

    The on-set callback goes first (rclpy runs the newest first), so the time source never
    sees a refused ``use_sim_time``. Setting the current value again passes.

    :param node: the rclpy node
    :param guards: :class:`InputGuards`
    """
    from rcl_interfaces.msg import SetParametersResult

    from . import validation

    def on_set(params):
        for p in params:
            if p.name in validation.LOCKED_PARAMETERS and node.has_parameter(p.name):
                why = validation.locked_parameter_problem(p.name, node.get_parameter(p.name).value,
                                                          p.value)
                if why is not None:
                    return guards.refuse(why)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)


def guard_clock(node, guards):
    """Drop ``/clock`` messages rclpy cannot turn into a time (negative seconds), with a log.

    rclpy's time source subscribes to ``/clock`` when ``use_sim_time`` is on (locked after
    start, so the subscription stays the same); its callback is wrapped. Backward jumps (a
    restarted simulator) still pass: :func:`on_clock_jump_back` handles them.

    :param node: the rclpy node
    :param guards: :class:`InputGuards`
    :returns: True when a ``/clock`` subscription was guarded
    """
    from . import validation
    sub = getattr(getattr(node, '_time_source', None), '_clock_sub', None)
    if sub is None:
        return False
    inner = sub.callback

    def on_clock(msg):
        why = validation.clock_problem(msg.clock.sec, msg.clock.nanosec)
        if why is not None:
            guards.dropped_clocks += 1
            guards.warn(f'dropped /clock: {why}; keeping the current time')
            return
        inner(msg)

    sub.callback = on_clock
    return True


def world_label(name):
    """Return how a ``world_file`` value reads in logs and diagnostics (``-`` for none).

    :param name: the parameter value
    """
    return name or '-'


def read_world(name):
    """Load the world a ``world_file`` value names (a shipped name or a path); '' is none.

    :param name: the parameter value
    :returns: :class:`~hmppi_ros.core.world.ObstacleWorld` or None
    :raises WorldFileError: unknown name, unreadable or invalid file
    """
    # Here, not at the top: core.world imports torch, which the tools using this module skip.
    from ..core.world import load_world, resolve_world
    return load_world(resolve_world(name)) if name else None


class WorldParameter:
    """Runtime changes of a node's ``world_file`` parameter: checked when set, applied after.

    A value whose file does not load (unknown name, missing file, invalid entry) is refused
    with the loader's reason and the current world stays. An accepted one is handed to
    ``apply(world)`` (None: no obstacles) from the node's post-set callback, with the world
    loaded at the check, so the file is read once.

    :param node: the rclpy node, after its config parameters are declared
    :param current: the ``world_file`` in force
    :param apply: ``f(world)``; raise ``ValueError`` to report a world the node cannot use
    """

    def __init__(self, node, current, apply):
        self.node = node
        self.current = current
        self.apply_world = apply
        self.changes = 0
        self._pending = None
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params):
        from rcl_interfaces.msg import SetParametersResult

        from ..core.world import WorldFileError
        for p in params:
            if p.name != 'world_file' or not isinstance(p.value, str):
                continue   # a wrong type is the config binder's to refuse
            try:
                world = read_world(p.value)
            except (WorldFileError, OSError, TypeError) as exc:
                reason = (f'world_file {p.value!r} refused: {exc}; keeping '
                          f'{world_label(self.current)!r}')
                self.node.get_logger().error(reason)
                return SetParametersResult(successful=False, reason=reason)
            self._pending = (p.value, world)
        return SetParametersResult(successful=True)

    def apply(self, name):
        """Use the world ``name`` names (call after ``world_file`` was set to it).

        :param name: the new parameter value
        """
        if self._pending is not None and self._pending[0] == name:
            world = self._pending[1]
        else:
            world = read_world(name)
        self._pending = None
        self.apply_world(world)
        old, self.current = self.current, name
        self.changes += 1
        self.node.get_logger().info(
            f'world_file {world_label(old)!r} -> {world_label(name)!r}: '
            f'{0 if world is None else len(world)} obstacle(s)')


def set_torch_threads(n=1):
    """Limit torch to ``n`` intra-op threads (DESIGN §6: 2-thread ops slow 15-20x on 2 cores).

    :param n: thread count
    """
    try:
        import torch
    except ImportError:  # the sim does not need torch
        return
    torch.set_num_threads(int(n))


def try_sched_fifo(priority=50):
    """Try to put the calling thread on SCHED_FIFO.

    :param priority: real-time priority (1-99)
    :returns: ``(ok, message)``
    """
    if not hasattr(os, 'sched_setscheduler'):
        return False, 'SCHED_FIFO not available on this platform'
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        return False, f'SCHED_FIFO refused ({exc}); running at normal priority'
    return True, f'running with SCHED_FIFO priority {priority}'


class OrderedInputs:
    """Mixin for nodes: drop messages older than the last accepted one, warn at most 1/s.

    The node sets ``self.gates`` (topic -> :class:`~hmppi_ros.validation.StampGate`) and
    ``self.throttle`` (:class:`~hmppi_ros.validation.LogThrottle`) before subscribing.
    """

    def _in_order(self, topic, msg):
        """Return True when ``msg``'s stamp is in order (not older than the topic's last
        accepted one, not far ahead of the node's clock: :class:`~hmppi_ros.validation.StampGate`).

        :param topic: gate name
        :param msg: a message with a header
        """
        from . import msgs
        gate = self.gates[topic]
        t = msgs.to_sec(msg.header.stamp)
        if gate.accept(t, sim_seconds(self)):
            return True
        self._warn_throttled(f'ignored {topic} stamped {t:.3f} s: {gate.reason}', key=topic)
        return False

    def _warn_throttled(self, text, key=None):
        """Log ``text`` at most once a second per kind of fault.

        :param text: the warning
        :param key: throttle key (default :func:`~hmppi_ros.validation.reason_key` of text)
        """
        from . import validation
        key = key or validation.reason_key(text)
        if self.throttle.ready(key, time.monotonic()):
            more = self.throttle.take_suppressed(key)
            self.get_logger().warn(text + (f' ({more} more since the last note)' if more else ''))


class Window:
    """Counts events and samples values between two diagnostics publications.

    :param capacity: most samples kept per window (older ones are dropped)
    """

    def __init__(self, capacity=5000):
        self.capacity = capacity
        self.samples = []
        self.count = 0
        self.t0_wall = time.monotonic()
        self.t0_sim = None

    def tick(self, value=None):
        """Count one event, optionally with a sample value.

        :param value: e.g. compute time in ms
        """
        self.count += 1
        if value is not None and len(self.samples) < self.capacity:
            self.samples.append(value)

    def stats(self, prefix, percentiles=(50, 99)):
        """Return ``{prefix_pNN: ..., prefix_max: ...}`` of the samples (empty dict if none).

        :param prefix: key prefix
        :param percentiles: which percentiles
        """
        if not self.samples:
            return {}
        a = np.asarray(self.samples)
        out = {f'{prefix}_p{p}': float(np.percentile(a, p)) for p in percentiles}
        out[f'{prefix}_max'] = float(a.max())
        return out

    def rate(self, sim_now=None):
        """Return ``(events per wall s, events per sim s or None)`` since the window start.

        :param sim_now: current sim time, s, to also get the sim-time rate
        """
        dt = max(time.monotonic() - self.t0_wall, 1e-9)
        sim_rate = None
        if sim_now is not None and self.t0_sim is not None and sim_now > self.t0_sim:
            sim_rate = self.count / (sim_now - self.t0_sim)
        return self.count / dt, sim_rate

    def reset(self, sim_now=None):
        """Start a new window.

        :param sim_now: current sim time, s
        """
        self.samples = []
        self.count = 0
        self.t0_wall = time.monotonic()
        self.t0_sim = sim_now


def spin_forever(node, executor):
    """Spin until shutdown, always with a timeout (see the module docstring).

    :param node: the node (its ``context`` decides when to stop)
    :param executor: an executor holding the node
    """
    # Callbacks run inside one C++ call per SPIN_TIMEOUT_S (a future that never completes)
    # rather than one Python round trip per event: ~20 % less CPU per 500 Hz control tick
    # (docs/performance.md, B1); a signal is seen within SPIN_TIMEOUT_S.
    forever = Future()
    while ok(node.context):
        executor.spin_until_future_complete(forever, timeout_sec=SPIN_TIMEOUT_S)


def make_executor():
    """Return an EventsExecutor, or the single-threaded one where it is missing."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    except ImportError:  # older rclpy
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()


def run(node_factory, args=None, spin=None):
    """Run a node the ros2/demos way; return the process exit code.

    :param node_factory: callable returning the node (after ``rclpy.init``)
    :param args: command-line arguments for ``rclpy.init`` (default ``sys.argv``)
    :param spin: optional ``f(node, executor)`` replacing :func:`spin_forever`
    """
    set_torch_threads(1)
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as exc:
        # A missing or malformed --params-file, a bad --ros-args rule: rcl says which.
        print(f'[error] could not start: {str(exc).split(", at ")[0]}', file=sys.stderr)
        return 2
    install_signal_handlers()
    node = None
    code = 0
    try:
        node = node_factory()
        harden(node)
        executor = make_executor()
        executor.add_node(node)
        (spin or spin_forever)(node, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, ParameterException) as exc:
        # Bad parameters are a user error: one clear line, no traceback.
        print(f'[error] invalid configuration: {exc}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
