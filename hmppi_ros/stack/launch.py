"""Start the three nodes as subprocesses and watch them from Python (tests, benchmarks).

There is no ``launch`` on PyPI (DESIGN §6); this is the small part of it the tests need:
an isolated domain per stack, one process group per node (so a stop reaches every child),
logs to files, a clean SIGTERM stop with a SIGKILL fallback, and ``fastdds shm clean`` after.
:class:`Observer` is an in-process rclpy node in a private context that records messages
and waits on counts, never on fixed sleeps.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from .domain import DomainLease

NODES = {'sim': 'hmppi_ros.ros.sim_node', 'planner': 'hmppi_ros.ros.planner_node',
         'controller': 'hmppi_ros.ros.controller_node'}


def ros_env(domain_id, base=None):
    """Return an environment for a child process in ``domain_id`` with localhost discovery.

    :param domain_id: ROS_DOMAIN_ID
    :param base: starting environment (default ``os.environ``)
    """
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    env['OMP_NUM_THREADS'] = '1'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def shm_clean():
    """Remove shared memory of dead FastDDS participants (live ones are kept)."""
    exe = Path(sys.prefix) / 'bin' / 'fastdds'
    try:
        subprocess.run([str(exe) if exe.exists() else 'fastdds', 'shm', 'clean'],
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=20,
                       check=False)
    except (OSError, subprocess.TimeoutExpired):
        pass


class Stack:
    """The nodes of one run, each in its own process group.

    :param params_file: ``--params-file`` for every node
    :param log_dir: directory for ``<node>.log``
    :param nodes: which of ``sim``, ``planner``, ``controller`` to start
    :param overrides: ``{node: ['name:=value', ...]}`` extra ``-p`` rules
    :param domain_id: ROS_DOMAIN_ID; default: lease a free one in ``domain_range``
    :param domain_range: ``(lo, hi)`` for the lease
    :param exclude: domain ids the lease must skip (the exported ROS_DOMAIN_ID always is)
    """

    def __init__(self, params_file, log_dir, nodes=('sim', 'planner', 'controller'),
                 overrides=None, domain_id=None, domain_range=(0, 101), exclude=()):
        self.params_file = str(params_file)
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.nodes = list(nodes)
        self.overrides = overrides or {}
        self.lease = None
        if domain_id is None:
            # Never join the caller's own domain by accident: its nodes would cross-talk.
            mine = os.environ.get('ROS_DOMAIN_ID', '')
            exclude = list(exclude) + ([int(mine)] if mine.isdigit() else [])
            self.lease = DomainLease(*domain_range, exclude=exclude)
            domain_id = self.lease.domain_id
        self.domain_id = int(domain_id)
        self.env = ros_env(self.domain_id)
        self.procs = {}
        self.exit_codes = {}

    def start(self):
        """Start every node; return self."""
        for name in self.nodes:
            self.start_node(name)
        return self

    def start_node(self, name):
        """Start one node (again, after :meth:`kill`); its log is appended to.

        :param name: node key (``sim``, ``planner``, ``controller``)
        :returns: the new ``Popen``
        """
        cmd = [sys.executable, '-m', NODES[name], '--ros-args', '--params-file',
               self.params_file]
        for rule in self.overrides.get(name, []):
            cmd += ['-p', rule]
        restart = name in self.procs
        env = self.env
        if restart:
            # Fast DDS's shared-memory transport can leave the surviving writers unable to
            # deliver to a participant that replaced a killed one (matched, but no data:
            # eProsima/Fast-DDS#5053, seen here about one restart in five); UDP always works.
            env = dict(env)
            env.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')
        log = open(self.log_dir / f'{name}.log', 'ab')
        if restart:
            log.write(f'--- restarted at {time.time():.6f} (transports '
                      f'{env["FASTDDS_BUILTIN_TRANSPORTS"]}) ---\n'.encode())
            log.flush()
        self.procs[name] = subprocess.Popen(cmd, env=env, stdout=log,
                                            stderr=subprocess.STDOUT, start_new_session=True)
        self.exit_codes.pop(name, None)
        log.close()
        return self.procs[name]

    def kill(self, name, sig=signal.SIGKILL, timeout=10.0):
        """Send ``sig`` to one node's process group and wait for it (fault injection).

        :param name: node key
        :param sig: the signal (default SIGKILL: no clean-up, as a crash)
        :param timeout: s to wait for the exit
        :returns: ``(exit code, wall time.time() when the signal was sent)``
        """
        p = self.procs[name]
        t_sent = time.time()
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            pass
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
        # A killed participant leaves its shared-memory segments and port locks behind
        # (DESIGN §6); clear them before anything starts again (live participants are kept).
        shm_clean()
        return p.returncode, t_sent

    def pid(self, name):
        """Return the pid of a node's current process.

        :param name: node key
        """
        return self.procs[name].pid

    def dead(self):
        """Return ``{name: exit code}`` of nodes that have exited."""
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None}

    def log_tail(self, name, lines=30):
        """Return the last lines of a node's log.

        :param name: node key
        :param lines: how many
        """
        try:
            text = (self.log_dir / f'{name}.log').read_text(errors='replace')
        except OSError:
            return ''
        return '\n'.join(text.splitlines()[-lines:])

    def logs(self, lines=30):
        """Return every node's log tail, labelled (for assertion messages)."""
        return '\n'.join(f'--- {n}.log ---\n{self.log_tail(n, lines)}' for n in self.procs)

    def stop(self, timeout=10.0):
        """SIGTERM every process group, wait, SIGKILL leftovers, clean shared memory.

        :param timeout: s to wait for a clean exit
        :returns: ``{name: exit code}`` (negative: killed by that signal)
        """
        for p in self.procs.values():
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout
        for name, p in self.procs.items():
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for name, p in self.procs.items():
            # The whole group goes: a node's own children must not outlive it.
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            if p.poll() is None:
                p.wait(5)
            self.exit_codes.setdefault(name, p.returncode)
        shm_clean()
        if self.lease is not None:
            self.lease.release()
            self.lease = None
        return dict(self.exit_codes)

    def __enter__(self):
        """Start the stack."""
        return self.start()

    def __exit__(self, *exc):
        """Stop the stack."""
        self.stop()


class Observer:
    """An rclpy node in a private context that records messages of chosen topics.

    :param domain_id: ROS_DOMAIN_ID to join
    :param name: node name
    """

    def __init__(self, domain_id, name='hmppi_observer'):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.context = Context()
        # Localhost only, as the stack: set before init, read by the RMW at participant start.
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        rclpy.init(context=self.context, domain_id=int(domain_id))
        self.node = rclpy.create_node(f'{name}_{os.getpid()}', context=self.context)
        # Single-threaded on purpose: an exception in an EventsExecutor callback aborts the
        # process, and test callbacks only append to lists.
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages = {}
        self.subs = {}

    def watch(self, topic, msg_type, keep=2000, qos=None):
        """Start recording ``topic`` (at most ``keep`` messages, newest last).

        :param topic: topic name
        :param msg_type: message class
        :param keep: how many to keep
        :param qos: QoS profile; default best effort, depth 10 (matches any writer)
        """
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        qos = qos or QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                                reliability=ReliabilityPolicy.BEST_EFFORT)
        box = self.messages.setdefault(topic, [])

        def cb(msg):
            box.append(msg)
            if len(box) > keep:
                del box[0]

        self.subs[topic] = self.node.create_subscription(msg_type, topic, cb, qos)
        return box

    def unwatch(self, topic):
        """Stop recording ``topic`` (keeps what was recorded).

        :param topic: topic name
        """
        sub = self.subs.pop(topic, None)
        if sub is not None:
            self.node.destroy_subscription(sub)

    def spin_until(self, predicate, timeout, stack=None):
        """Spin until ``predicate()``; return False on timeout.

        :param predicate: callable
        :param timeout: s
        :param stack: a :class:`Stack`; a node death raises ``RuntimeError`` with its log
        """
        end = time.monotonic() + timeout
        while True:
            if predicate():
                return True
            if stack is not None and stack.dead():
                raise RuntimeError(f'node(s) died: {stack.dead()}\n{stack.logs()}')
            left = end - time.monotonic()
            if left <= 0:
                return False
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def close(self):
        """Destroy the node and shut the private context down."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()
