"""The ``hmppi`` command: the parts of the ``ros2`` CLI this project needs, in plain rclpy.

PyPI has no ``ros2cli``, ``launch`` or ``rosidl_runtime_py`` (DESIGN §6), so this tool covers
topic listing and echo (any message type, printed as YAML), goals, pushes (parameters plus a
service call), a live status line from ``/diagnostics`` and the bench, experiment, soak and
fault-injection entry points.

Every wait here is on a graph event or a message with a timeout, never a fixed sleep: discovery
takes 0.1 s usually and 2-2.6 s about one time in six (DESIGN §6).
"""

import argparse
import array
import importlib
import math
import os
import sys
import time

from .common import (_domain_hint, absolute, EXIT_CRASH, EXIT_FAIL, EXIT_OK,  # noqa: F401
                     EXIT_TIMEOUT, message_class, rpy_quat, status_line)

OWN_TOPICS = {'/rosout', '/parameter_events'}


# --------------------------------------------------------------------------------------------
# Helpers that need no ROS.

def to_plain(msg):
    """Turn a ROS message into plain dicts/lists/numbers (like rosidl_runtime_py).

    :param msg: a message, or any field value inside one
    """
    if hasattr(msg, 'get_fields_and_field_types'):
        return {f: to_plain(getattr(msg, f)) for f in msg.get_fields_and_field_types()}
    if isinstance(msg, bytes):
        # byte / uint8 fields such as DiagnosticStatus.level arrive as bytes
        return msg[0] if len(msg) == 1 else list(msg)
    if isinstance(msg, array.array) or hasattr(msg, 'tolist'):
        return msg.tolist()
    if isinstance(msg, (list, tuple)):
        return [to_plain(x) for x in msg]
    return msg


def to_yaml(msg, field=None):
    """Render a message (or one dotted field of it) as YAML.

    :param msg: a ROS message
    :param field: optional dotted path, e.g. ``pose.position`` or ``status.0.values``
    """
    import yaml
    data = to_plain(msg)
    if field:
        for part in field.split('.'):
            data = data[int(part)] if isinstance(data, list) else data[part]
    if not isinstance(data, (dict, list)):
        return f'{data}\n'
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=99)


# --------------------------------------------------------------------------------------------
# A small rclpy session: one node, one executor, waits with timeouts.

class Session:
    """One rclpy context with a node for this command.

    :param name: node name prefix (the pid is appended so several tools can run at once)
    """

    def __init__(self, name='hmppi_cli'):
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        from ..ros import base_node as bn
        self.rclpy = rclpy
        self.bn = bn
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        bn.install_signal_handlers()
        self.node = rclpy.create_node(f'{name}_{os.getpid()}')
        self.executor = bn.make_executor()
        self.executor.add_node(self.node)

    def ok(self):
        """Return True until Ctrl-C / SIGTERM."""
        return self.bn.ok(self.node.context)

    def spin_for(self, seconds):
        """Serve callbacks for up to ``seconds`` (returns early on Ctrl-C).

        :param seconds: wall time
        """
        end = time.monotonic() + seconds
        while self.ok():
            left = end - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.1))

    def wait(self, predicate, timeout):
        """Spin until ``predicate()`` is true; return False on timeout or Ctrl-C.

        :param predicate: callable
        :param timeout: s
        """
        end = time.monotonic() + timeout
        while self.ok():
            if predicate():
                return True
            left = end - time.monotonic()
            if left <= 0:
                return False
            self.executor.spin_once(timeout_sec=min(left, 0.05))
        return False

    def wait_future(self, future, timeout):
        """Spin until the future is done; return its result or None.

        :param future: rclpy Future
        :param timeout: s
        """
        if not self.wait(future.done, timeout):
            return None
        return future.result()

    def topic_types(self):
        """Return ``{topic: [types]}`` as the graph knows it now."""
        return dict(self.node.get_topic_names_and_types())

    def close(self):
        """Destroy the node and shut the context down."""
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def _find_topic(s, topic, timeout):
    """Wait until ``topic`` has exactly one type in the graph; return it or None."""
    found = {}

    def seen():
        types = s.topic_types().get(topic)
        if types:
            found['types'] = types
            return True
        return False

    if not s.wait(seen, timeout):
        print(f'topic {topic} not found within {timeout:g} s ({_domain_hint()})',
              file=sys.stderr)
        return None
    if len(found['types']) > 1:
        print(f'topic {topic} has several types {found["types"]}; cannot echo',
              file=sys.stderr)
        return None
    return found['types'][0]


# --------------------------------------------------------------------------------------------
# Subcommands.

def cmd_topics(args):
    """List topics (with types), once the graph has settled."""
    s = Session()
    try:
        state = {'last': None, 'since': time.monotonic()}

        def settled():
            names = {t for t in s.topic_types() if t not in OWN_TOPICS}
            if names != state['last']:
                state['last'], state['since'] = names, time.monotonic()
            # Stable for 1 s after something foreign appeared: discovery is done enough.
            return bool(names) and time.monotonic() - state['since'] > 1.0

        s.wait(settled, args.timeout)
        for name, types in sorted(s.topic_types().items()):
            print(f'{name} {" ".join(types)}' if args.types else name)
        return EXIT_OK
    finally:
        s.close()


def cmd_echo(args):
    """Print messages of any topic as YAML, or their rate with ``--hz``."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    topic = absolute(args.topic)
    s = Session()
    try:
        type_name = _find_topic(s, topic, args.timeout)
        if type_name is None:
            return EXIT_TIMEOUT
        cls = message_class(type_name)
        # Best effort matches reliable and best-effort writers; depth 10 keeps simultaneous
        # samples from several publishers (/diagnostics has three).
        qos = QoSProfile(depth=10 if not args.hz else 100, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        st = {'n': 0, 'stamps': [], 'reports': 0}

        def on_msg(msg):
            st['n'] += 1
            if args.hz:
                st['stamps'].append(time.monotonic())
                return
            if args.count and st['n'] > args.count:
                return
            sys.stdout.write(to_yaml(msg, args.field) + '---\n')
            sys.stdout.flush()

        s.node.create_subscription(cls, topic, on_msg, qos, raw=args.hz)
        if not s.wait(lambda: st['n'] > 0, args.timeout):
            if s.ok():
                print(f'no message on {topic} ({type_name}) within {args.timeout:g} s',
                      file=sys.stderr)
                return EXIT_TIMEOUT
            return EXIT_OK
        if not args.hz:
            s.wait(lambda: bool(args.count) and st['n'] >= args.count, math.inf)
            return EXIT_OK
        while s.ok():
            s.spin_for(1.0)
            stamps, st['stamps'] = st['stamps'], st['stamps'][-1:]
            if len(stamps) < 2:
                print(f'{topic}: no new messages')
            else:
                periods = [b - a for a, b in zip(stamps, stamps[1:])]
                mean = sum(periods) / len(periods)
                sd = math.sqrt(sum((p - mean) ** 2 for p in periods) / len(periods))
                print(f'{topic}: average rate {1.0 / mean:.1f} Hz  min {1e3 * min(periods):.2f}'
                      f' ms  max {1e3 * max(periods):.2f} ms  std dev {1e3 * sd:.2f} ms  '
                      f'window {len(periods)}')
            sys.stdout.flush()
            st['reports'] += 1
            if args.count and st['reports'] >= args.count:
                break
        return EXIT_OK
    finally:
        s.close()


def cmd_goal(args):
    """Publish one goal pose (world frame) on goal_pose."""
    from geometry_msgs.msg import PoseStamped
    from ..ros import base_node as bn
    from ..ros import msgs
    xyz = [args.x, args.y, args.z]
    quat = rpy_quat(args.rpy)
    s = Session()
    try:
        pub = s.node.create_publisher(PoseStamped, args.topic, bn.QOS_RELIABLE)
        if not s.wait(lambda: pub.get_subscription_count() > 0, args.timeout):
            print(f'no subscriber on {args.topic} within {args.timeout:g} s (is hmppi_planner '
                  f'running? {_domain_hint()})', file=sys.stderr)
            return EXIT_TIMEOUT
        msg = msgs.pose_stamped(s.node.get_clock().now().to_msg(), xyz, quat,
                                frame_id=args.frame)
        pub.publish(msg)
        from rclpy.duration import Duration
        acked = pub.wait_for_all_acked(Duration(seconds=args.timeout))
        print(f'goal sent: position {xyz} m, orientation (xyzw) '
              f'{[round(float(v), 6) for v in quat]}, frame {args.frame}'
              + ('' if acked else ' (delivery not acknowledged)'))
        return EXIT_OK if acked else EXIT_FAIL
    finally:
        s.close()


def cmd_task(args):
    """Validate a task file and publish one task on ``wipe_task`` (docs/force.md).

    The message is the task's YAML (std_msgs/String, reliable, transient local); the sim puts
    the table in, the controller and the planner run it. With ``--wait`` it follows
    ``hmppi_controller/wipe_state`` (a fresh run starts with its hover state) until the task
    finishes, prints the scores on the wrist sensor and exits 0 when the trial succeeded.
    """
    import json
    from std_msgs.msg import String
    import yaml
    from ..core.task import load_tasks, task_path, TaskFileError
    from ..ros import viz
    try:
        tasks = load_tasks(task_path(args.file))
    except TaskFileError as exc:
        print(f'hmppi task: {exc}', file=sys.stderr)
        return EXIT_FAIL
    if args.name:
        chosen = [t for t in tasks if t.name == args.name]
        if not chosen:
            print(f'hmppi task: no task {args.name!r} in {args.file}; it has '
                  f'{", ".join(t.name for t in tasks)}', file=sys.stderr)
            return EXIT_FAIL
        task = chosen[0]
    else:
        task = tasks[0]
        if len(tasks) > 1:
            print(f'{args.file} has {len(tasks)} tasks: sending the first, {task.name!r} '
                  '(--name picks another)')
    states = []
    s = Session()
    try:
        pub = s.node.create_publisher(String, args.topic, viz.QOS_LATCHED)
        if args.wait:
            s.node.create_subscription(String, args.state_topic,
                                       lambda m: states.append(json.loads(m.data)),
                                       viz.QOS_LATCHED)
        if not s.wait(lambda: pub.get_subscription_count() >= args.subscribers, args.timeout):
            print(f'fewer than {args.subscribers} subscribers on {args.topic} within '
                  f'{args.timeout:g} s (is the stack running? {_domain_hint()})',
                  file=sys.stderr)
            return EXIT_TIMEOUT
        pub.publish(String(data=yaml.safe_dump(task.to_dict(), sort_keys=False)))
        from rclpy.duration import Duration
        acked = pub.wait_for_all_acked(Duration(seconds=args.timeout))
        print(f'task {task.name!r} sent on {args.topic}: {task.force:g} N at {task.speed:g} m/s,'
              f' path {task.geometry.length:.3f} m' + ('' if acked else ' (not acknowledged)'))
        if not args.wait:
            return EXIT_OK if acked else EXIT_FAIL
        # A stale state of an earlier run may arrive first: wait for this run's hover.
        armed = []

        def finished():
            while states:
                st = states.pop(0)
                if st.get('task') != task.name:
                    continue
                if st.get('phase') == 0 and not st.get('finished'):
                    armed.append(st)
                    print(f'task {task.name!r} started at t = {st.get("t0", 0.0):.3f} s')
                elif armed and st.get('phase') != armed[-1].get('phase'):
                    armed.append(st)
                    print(f'  {st.get("phase_name")} at t = {st.get("t_phase", 0.0):.3f} s')
                if armed and st.get('finished'):
                    armed.append(st)
                    return True
            dead = [p for p in args.pid if not _pid_alive(p)]
            if dead:
                armed.append({'dead': dead})
                return True
            return False
        wait_s = args.wait_timeout or (task.timeout + 60.0)
        if not s.wait(finished, wait_s):
            print(f'task {task.name!r} did not finish within {wait_s:g} s', file=sys.stderr)
            return EXIT_TIMEOUT
        last = armed[-1]
        if 'dead' in last:
            print(f'process(es) {last["dead"]} exited during the task', file=sys.stderr)
            return EXIT_CRASH
        r = last.get('result', {})
        print(json.dumps(r, indent=1))
        ok = bool(r.get('success'))
        print(f'task {task.name!r}: ' + ('success' if ok else 'not within tolerance') +
              f' (force RMS {r.get("force_rms_error_n")} N, contact {r.get("contact_fraction")}'
              f', path RMS {r.get("path_rms_error_m")} m, completed {r.get("completed")}; '
              'wrist sensor)')
        return EXIT_OK if ok else EXIT_FAIL
    finally:
        s.close()


def cmd_push(args):
    """Set hmppi_sim's push.* parameters, then call its ~/push service."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from std_srvs.srv import Trigger
    node_name = absolute(args.node)
    s = Session()
    try:
        pc = AsyncParameterClient(s.node, node_name)
        if not pc.wait_for_services(timeout_sec=args.timeout):
            print(f'{node_name} parameter services not found within {args.timeout:g} s '
                  f'({_domain_hint()})', file=sys.stderr)
            return EXIT_TIMEOUT
        params = [Parameter('push.force', Parameter.Type.DOUBLE_ARRAY,
                            [float(v) for v in args.force]),
                  Parameter('push.torque', Parameter.Type.DOUBLE_ARRAY,
                            [float(v) for v in (args.torque or (0.0, 0.0, 0.0))])]
        if args.duration is not None:
            params.append(Parameter('push.duration', Parameter.Type.DOUBLE,
                                    float(args.duration)))
        if args.link is not None:
            params.append(Parameter('push.link', Parameter.Type.STRING, args.link))
        res = s.wait_future(pc.set_parameters(params), args.timeout)
        if res is None:
            print('setting push parameters timed out', file=sys.stderr)
            return EXIT_TIMEOUT
        bad = [(p.name, r.reason) for p, r in zip(params, res.results) if not r.successful]
        if bad:
            for name, reason in bad:
                print(f'parameter {name} rejected: {reason}', file=sys.stderr)
            return EXIT_FAIL
        cli = s.node.create_client(Trigger, f'{node_name}/push')
        if not s.wait(cli.service_is_ready, args.timeout):
            print(f'service {node_name}/push not available', file=sys.stderr)
            return EXIT_TIMEOUT
        result = s.wait_future(cli.call_async(Trigger.Request()), args.timeout)
        if result is None:
            print('push service call timed out', file=sys.stderr)
            return EXIT_TIMEOUT
        print(f'success: {str(result.success).lower()}\nmessage: {result.message}')
        return EXIT_OK if result.success else EXIT_FAIL
    finally:
        s.close()


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # A zombie (exited, not yet reaped by its parent) counts as dead.
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return True


def cmd_status(args):
    """Print a live status line from /diagnostics; optionally wait for goal_reached."""
    from diagnostic_msgs.msg import DiagnosticArray
    from ..ros import base_node as bn
    from ..ros import msgs
    s = Session()
    tty = sys.stdout.isatty()
    try:
        diag = {}
        st = {'reached': False, 'new': False}

        def on_diag(msg):
            d = msgs.diagnostics_dict(msg)
            diag.update(d)
            st['new'] = True
            for name, values in d.items():
                if name.startswith('hmppi_planner') and values.get('goal_reached') is True:
                    st['reached'] = True

        s.node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, bn.QOS_RELIABLE)
        start = time.monotonic()
        last_print = 0.0
        while s.ok():
            s.spin_for(0.2)
            dead = [p for p in args.pid if not _pid_alive(p)]
            if dead:
                if tty:
                    print()
                print(f'[status] process {dead} exited', file=sys.stderr)
                return EXIT_CRASH
            now = time.monotonic()
            if st['new'] and now - last_print >= args.period:
                st['new'] = False
                last_print = now
                line = status_line(diag)
                if tty:
                    sys.stdout.write('\r\033[K' + line)
                else:
                    sys.stdout.write(line + '\n')
                sys.stdout.flush()
                if args.once:
                    if tty:
                        print()
                    return EXIT_OK
            if args.wait_goal and st['reached']:
                if tty:
                    print()
                print('[status] goal reached: ' + status_line(diag))
                return EXIT_OK
            if args.timeout and now - start > args.timeout:
                if tty:
                    print()
                what = 'goal not reached' if args.wait_goal else 'stopped'
                print(f'[status] timeout after {args.timeout:g} s: {what}; last: '
                      + (status_line(diag) if diag else 'no /diagnostics received '
                         f'({_domain_hint()})'), file=sys.stderr)
                return EXIT_TIMEOUT if args.wait_goal else EXIT_OK
        if tty:
            print()
        return EXIT_OK
    finally:
        s.close()


def cmd_domain(args):
    """Print a ROS_DOMAIN_ID with no participant on this host."""
    from ..stack.domain import pick_domain
    try:
        print(pick_domain(args.lo, args.hi, exclude=args.exclude))
    except RuntimeError as exc:
        print(exc, file=sys.stderr)
        return EXIT_FAIL
    return EXIT_OK


def cmd_bench(argv):
    """Delegate to hmppi_ros.tools.bench.main(argv) (``--stack``: tools.stackbench)."""
    if '--stack' in argv:
        from . import stackbench
        return stackbench.main(argv) or 0
    try:
        from . import bench
    except ImportError as exc:
        print(f'hmppi bench: hmppi_ros.tools.bench is not available ({exc})', file=sys.stderr)
        return EXIT_FAIL
    return bench.main(argv) or 0


def cmd_experiment(argv):
    """Delegate to hmppi_ros.experiments.cli.main(argv)."""
    try:
        mod = importlib.import_module('hmppi_ros.experiments.cli')
    except ImportError as exc:
        print(f'hmppi experiment: the experiments package has no cli module yet ({exc})',
              file=sys.stderr)
        return EXIT_FAIL
    return mod.main(argv) or 0


def cmd_soak(argv):
    """Delegate to hmppi_ros.tools.soak.main(argv)."""
    from . import soak
    return soak.main(argv) or 0


def cmd_faults(argv):
    """Delegate to hmppi_ros.tools.faults.main(argv)."""
    from . import faults
    return faults.main(argv) or 0


def cmd_view(argv):
    """Delegate to hmppi_ros.tools.view.main(argv)."""
    from . import view
    return view.main(argv) or 0


def cmd_record(argv):
    """Delegate to hmppi_ros.tools.record.main(argv)."""
    from . import record
    return record.main(argv) or 0


# Subcommands that parse their own arguments (everything after the name is handed over).
DELEGATED = {'bench': cmd_bench, 'experiment': cmd_experiment, 'soak': cmd_soak,
             'faults': cmd_faults, 'view': cmd_view, 'record': cmd_record}


# --------------------------------------------------------------------------------------------

def build_parser():
    """Return the argparse parser of ``hmppi``."""
    p = argparse.ArgumentParser(
        prog='hmppi', description='Tools for the hmppi_ros nodes (stand-in for the ros2 CLI).')
    sub = p.add_subparsers(dest='cmd', required=True, metavar='COMMAND')

    t = sub.add_parser('topics', help='list topics (waits for discovery)')
    t.add_argument('-t', '--types', action='store_true', help='also print message types')
    t.add_argument('--timeout', type=float, default=5.0, help='discovery wait, s')
    t.set_defaults(func=cmd_topics)

    e = sub.add_parser('echo', help='print messages of a topic as YAML')
    e.add_argument('topic', help='topic name, e.g. ee_pose or /diagnostics')
    e.add_argument('--count', '-n', type=int, default=0,
                   help='stop after N messages (with --hz: after N reports)')
    e.add_argument('--hz', action='store_true', help='print the receive rate once a second')
    e.add_argument('--field', help='print only this dotted field, e.g. pose.position')
    e.add_argument('--timeout', type=float, default=10.0,
                   help='wait for the topic and its first message, s')
    e.set_defaults(func=cmd_echo)

    g = sub.add_parser('goal', help='send an end-effector goal pose (world frame)')
    # Three positionals, not one with nargs=3: argparse cannot format a tuple metavar of a
    # positional in --help (ValueError: too many values to unpack, Python 3.11).
    g.add_argument('x', type=float, metavar='X', help='position x, m')
    g.add_argument('y', type=float, metavar='Y', help='position y, m')
    g.add_argument('z', type=float, metavar='Z', help='position z, m')
    g.add_argument('--rpy', nargs=3, type=float, default=(math.pi, 0.0, 0.0),
                   metavar=('R', 'P', 'Y'),
                   help='orientation roll pitch yaw, rad (default pi 0 0: gripper down)')
    g.add_argument('--frame', default='world', help='frame_id (the planner accepts world)')
    g.add_argument('--topic', default='goal_pose')
    g.add_argument('--timeout', type=float, default=10.0, help='wait for the planner, s')
    g.set_defaults(func=cmd_goal)

    u = sub.add_parser('push', help='push a link of the simulated robot')
    u.add_argument('--force', nargs=3, type=float, required=True, metavar=('FX', 'FY', 'FZ'),
                   help='force in the world frame, N')
    u.add_argument('--torque', nargs=3, type=float, metavar=('TX', 'TY', 'TZ'),
                   help='torque in the world frame, N*m (default 0)')
    u.add_argument('--duration', type=float, help='s (default: the sim\'s push.duration)')
    u.add_argument('--link',
                   help='link name (default: the sim\'s push.link, the robot\'s ee_link)')
    u.add_argument('--node', default='hmppi_sim', help='sim node name')
    u.add_argument('--timeout', type=float, default=10.0, help='wait for the sim, s')
    u.set_defaults(func=cmd_push)

    k = sub.add_parser('task', help='start a wipe task (DESIGN §7 task file) on the running '
                       'stack; --wait: until it ends, exit 0 on success')
    k.add_argument('file', metavar='FILE', help='task file or built-in name (tasks/)')
    k.add_argument('--name', help='which task of the file (default the first)')
    k.add_argument('--wait', action='store_true', help='wait for the end, print the scores')
    k.add_argument('--topic', default='wipe_task')
    k.add_argument('--state-topic', default='hmppi_controller/wipe_state')
    k.add_argument('--subscribers', type=int, default=1,
                   help='wait for this many subscribers before sending (3: sim, planner and '
                   'controller)')
    k.add_argument('--timeout', type=float, default=10.0, help='wait for subscribers, s')
    k.add_argument('--wait-timeout', type=float, default=0.0,
                   help='with --wait: give up after S wall seconds (default task timeout + 60)')
    k.add_argument('--pid', type=int, action='append', default=[],
                   help='with --wait: exit 3 when this process has exited (repeatable)')
    k.set_defaults(func=cmd_task)

    s = sub.add_parser('status', help='live one-line status from /diagnostics')
    s.add_argument('--wait-goal', action='store_true',
                   help='exit 0 once the planner reports goal_reached')
    s.add_argument('--timeout', type=float, default=0.0,
                   help='give up after S seconds (exit 2 with --wait-goal); 0 = never')
    s.add_argument('--pid', type=int, action='append', default=[],
                   help='exit 3 when this process has exited (repeatable)')
    s.add_argument('--period', type=float, default=1.0, help='seconds between lines')
    s.add_argument('--once', action='store_true', help='print one line and exit')
    s.set_defaults(func=cmd_status)

    d = sub.add_parser('domain', help='print a ROS_DOMAIN_ID unused on this host')
    d.add_argument('--lo', type=int, default=0)
    d.add_argument('--hi', type=int, default=101)
    d.add_argument('--exclude', type=int, action='append', default=[])
    d.set_defaults(func=cmd_domain)

    sub.add_parser('view', add_help=False,
                   help='live 3-D view in the browser: [--view-port N] [--replay FILE.mcap] '
                        '(hmppi view --help)')
    sub.add_parser('record', add_help=False,
                   help='record topics to MCAP: --out FILE.mcap [--topics T ...] '
                        '[--duration S] (hmppi record --help)')
    sub.add_parser('bench', add_help=False, help='benchmarks (hmppi bench --help)')
    sub.add_parser('experiment', add_help=False,
                   help='experiments: NAME [--config FILE] [--goals FILE] [--out DIR] [--ros]')
    sub.add_parser('soak', add_help=False,
                   help='long run with pushes and goal changes: [--minutes M] [--json FILE] '
                        '(hmppi soak --help)')
    sub.add_parser('faults', add_help=False,
                   help='fault injection on a fresh stack: bad input, nodes killed and '
                        'restarted (hmppi faults --help)')
    return p


def main(argv=None):
    """Entry point of the ``hmppi`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # bench, experiment, soak and faults own their arguments: hand the rest over untouched.
    if argv and argv[0] in DELEGATED:
        try:
            return DELEGATED[argv[0]](argv[1:])
        except KeyboardInterrupt:
            return 130
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    raise SystemExit(main())
