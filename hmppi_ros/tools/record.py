"""``hmppi record``: write the stack's topics to an MCAP file with ROS 2 schemas.

``hmppi record --out FILE.mcap [--topics T ...] [--duration S]`` subscribes to the chosen topics
(default: every topic in the graph but ``/rosout`` and ``/parameter_events``, also those that
appear later) and writes each message as it arrives, still serialised (CDR): no message is
deserialised, so recording the 1 kHz ``joint_states`` costs one callback and one copy per
message. The file has the ``ros2`` profile, ``ros2msg`` schemas (the ``.msg`` text with every
nested definition appended, the layout ``ros2 bag`` writes) and ``cdr`` channels, so
``ros2 bag info/play``, Foxglove and ``mcap-ros2-support`` read it; ``hmppi view --replay FILE``
plays it in the browser. Latched topics (``robot_description``) are read transient local, so a
recording started after the simulator still has the robot.

Chunks are zstd-compressed (the ``zstandard`` wheel comes with the viewer's dependencies). The
file is finished (summary and index written) on ``--duration``, Ctrl-C or SIGTERM.
"""

import argparse
import os
from pathlib import Path
import re
import signal
import sys
import threading
import time

from . import cli

EXCLUDED = {'/rosout', '/parameter_events'}
PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
SEPARATOR = '=' * 80
RESCAN_S = 1.0
_SUFFIX_RE = re.compile(r'(<=\d+)?(\[[^\]]*\])?$')


# --------------------------------------------------------------------------------------------
# Message definitions (ROS-free apart from finding the .msg files).

def split_type(type_name):
    """Split ``pkg/msg/Name`` or ``pkg/Name`` into ``(pkg, Name)``.

    :param type_name: ROS type string
    :raises ValueError: on anything else
    """
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f'not a message type: {type_name!r}')


def msg_file(pkg, name):
    """Return the text of ``share/<pkg>/msg/<name>.msg`` (ament index).

    :param pkg: package
    :param name: message name
    :raises FileNotFoundError: when the package or file is missing
    """
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    try:
        share = get_package_share_directory(pkg)
    except PackageNotFoundError as exc:
        raise FileNotFoundError(f'no package {pkg} in the ament index') from exc
    return (Path(share) / 'msg' / f'{name}.msg').read_text()


def field_types(text, pkg):
    """Return the non-primitive field types of a ``.msg`` text as ``pkg/Name``, in order.

    Comments and constants (``TYPE NAME=VALUE``) are skipped; array (``[]``, ``[N]``,
    ``[<=N]``) and bound (``<=N``) suffixes are dropped; ``Header`` is ``std_msgs/Header``; an
    unqualified name is in ``pkg``.

    :param text: ``.msg`` file text
    :param pkg: the message's own package
    """
    out = []
    for line in text.splitlines():
        tokens = line.split('#', 1)[0].split()
        if len(tokens) < 2 or '=' in tokens[1] or (len(tokens) > 2 and
                                                     tokens[2].startswith('=')):
            continue
        t = _SUFFIX_RE.sub('', tokens[0])
        if t in PRIMITIVES:
            continue
        if t == 'Header':
            t = 'std_msgs/Header'
        elif '/' not in t:
            t = f'{pkg}/{t}'
        else:
            t = '/'.join(split_type(t))
        if t not in out:
            out.append(t)
    return out


def message_definition(type_name, reader=msg_file):
    """Return the full ``ros2msg`` definition of a type, nested definitions appended.

    The layout of ``ros2 bag`` (and ``mcap-ros2-support``): the type's own ``.msg`` text, then
    for every type it uses (depth first, each once) a line of 80 ``=``, ``MSG: pkg/Name`` and
    that type's text.

    :param type_name: ``pkg/msg/Name``
    :param reader: ``f(pkg, name) -> .msg text`` (tests pass their own)
    """
    pkg, name = split_type(type_name)
    root = reader(pkg, name)
    seen = []

    def visit(text, own_pkg):
        for dep in field_types(text, own_pkg):
            if dep in seen:
                continue
            seen.append(dep)
            dpkg, dname = split_type(dep)
            visit(reader(dpkg, dname), dpkg)

    visit(root, pkg)
    parts = [root.rstrip('\n')]
    for dep in seen:
        dpkg, dname = split_type(dep)
        parts.append(f'{SEPARATOR}\nMSG: {dep}\n{reader(dpkg, dname).rstrip(chr(10))}')
    return '\n'.join(parts) + '\n'


# --------------------------------------------------------------------------------------------
# The recorder.

class McapSink:
    """An MCAP writer of serialised ROS 2 messages, one channel per topic (thread-safe).

    :param path: output file
    """

    def __init__(self, path):
        from mcap.writer import CompressionType, Writer
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.file = open(self.path, 'wb')
        self.writer = Writer(self.file, compression=CompressionType.ZSTD)
        self.writer.start(profile='ros2', library='hmppi record (mcap)')
        self.schemas = {}
        self.channels = {}
        self.counts = {}
        self.lock = threading.Lock()
        self.closed = False

    def channel(self, topic, type_name):
        """Register ``topic`` (and its schema once per type); return the channel id.

        :param topic: absolute topic name
        :param type_name: ``pkg/msg/Name``
        """
        with self.lock:
            if topic in self.channels:
                return self.channels[topic]
            if type_name not in self.schemas:
                self.schemas[type_name] = self.writer.register_schema(
                    name=type_name, encoding='ros2msg',
                    data=message_definition(type_name).encode())
            cid = self.writer.register_channel(topic=topic, message_encoding='cdr',
                                               schema_id=self.schemas[type_name])
            self.channels[topic] = cid
            self.counts[topic] = 0
            return cid

    def write(self, topic, data, t_ns=None):
        """Write one serialised message.

        :param topic: a registered topic
        :param data: CDR bytes
        :param t_ns: log time, ns (default: now)
        """
        t = time.time_ns() if t_ns is None else int(t_ns)
        with self.lock:
            if self.closed:
                return
            self.writer.add_message(channel_id=self.channels[topic], log_time=t, data=data,
                                    publish_time=t, sequence=self.counts[topic])
            self.counts[topic] += 1

    def close(self):
        """Finish the file (summary, index) and close it."""
        with self.lock:
            if self.closed:
                return
            self.closed = True
            self.writer.finish()
            self.file.close()


def read_counts(path):
    """Return ``{topic: message count}`` of an MCAP file (its summary; tests, the report).

    :param path: ``.mcap`` file
    """
    from mcap.reader import make_reader
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        return {}
    counts = summary.statistics.channel_message_counts
    return {summary.channels[cid].topic: n for cid, n in counts.items()}


class Recorder:
    """Subscribes (raw) to topics and writes them to a :class:`McapSink`.

    :param sink: the MCAP sink
    :param topics: absolute topic names to record; empty: all but :data:`EXCLUDED`
    """

    def __init__(self, sink, topics=()):
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        from ..ros import base_node as bn
        self.rclpy = rclpy
        self.bn = bn
        self.sink = sink
        self.wanted = [cli.absolute(t) for t in topics]
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f'hmppi_record_{os.getpid()}',
                                      start_parameter_services=False)
        self.executor = bn.make_executor()
        self.executor.add_node(self.node)
        self.subs = {}
        self.skipped = {}

    def qos_for(self, topic):
        """Best effort for streams; reliable transient local when a writer latches."""
        from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                               ReliabilityPolicy)
        latched = any(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      for i in self.node.get_publishers_info_by_topic(topic))
        if latched:
            return QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
        return QoSProfile(depth=200, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.BEST_EFFORT)

    def scan(self):
        """Subscribe to topics that appeared since the last scan; return how many are new."""
        new = 0
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subs or topic in self.skipped:
                continue
            if self.wanted and topic not in self.wanted:
                continue
            if not self.wanted and topic in EXCLUDED:
                continue
            if not self.node.get_publishers_info_by_topic(topic):
                continue   # only subscribers so far (ours, or a tool's): wait for a writer
            if len(types) != 1:
                self.skipped[topic] = f'several types {types}'
                continue
            try:
                cls = cli.message_class(types[0])
                self.sink.channel(topic, types[0])
            except (ImportError, AttributeError, ValueError, OSError) as exc:
                self.skipped[topic] = str(exc)
                print(f'[record] not recording {topic}: {exc}', file=sys.stderr)
                continue
            self.subs[topic] = self.node.create_subscription(
                cls, topic, lambda data, t=topic: self.sink.write(t, data),
                self.qos_for(topic), raw=True)
            new += 1
        return new

    def run(self, duration=None, stop=None):
        """Record until ``duration`` s, ``stop()`` or a signal.

        :param duration: wall seconds, or None
        :param stop: optional callable
        """
        start = time.monotonic()
        next_scan = start
        while self.bn.ok(self.node.context) and not (stop and stop()):
            now = time.monotonic()
            if duration is not None and now - start >= duration:
                break
            if now >= next_scan:
                self.scan()
                next_scan = now + RESCAN_S
            self.executor.spin_once(timeout_sec=0.05)
        return time.monotonic() - start

    def close(self):
        """Destroy the node and shut rclpy down."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def build_parser():
    """Return the parser of ``hmppi record``."""
    p = argparse.ArgumentParser(
        prog='hmppi record',
        description='Record topics to an MCAP file (ROS 2 schemas, CDR), like ros2 bag record.')
    p.add_argument('--out', required=True, metavar='FILE.mcap', help='output file')
    p.add_argument('--topics', nargs='+', default=[], metavar='T',
                   help='topics to record (default: all but /rosout and /parameter_events)')
    p.add_argument('--duration', type=float, help='stop after S seconds (default: Ctrl-C)')
    p.add_argument('--force', action='store_true', help='overwrite an existing file')
    return p


def main(argv=None):
    """Entry point of ``hmppi record``."""
    args = build_parser().parse_args(argv)
    out = Path(args.out)
    if out.exists() and not args.force:
        print(f'hmppi record: {out} exists (use --force to overwrite)', file=sys.stderr)
        return cli.EXIT_FAIL
    if args.duration is not None and not args.duration > 0.0:
        print('hmppi record: --duration must be positive', file=sys.stderr)
        return cli.EXIT_FAIL
    sink = McapSink(out)
    rec = Recorder(sink, args.topics)
    rec.bn.install_signal_handlers()
    try:
        print(f'[record] writing {out} ({cli._domain_hint()})'
              + (f' for {args.duration:g} s' if args.duration else '; Ctrl-C to stop'),
              flush=True)
        took = rec.run(args.duration)
    finally:
        rec.close()
        sink.close()
    counts = dict(sink.counts)
    missing = [t for t in rec.wanted if t not in counts]
    for topic, n in sorted(counts.items()):
        print(f'{topic}: {n} messages')
    print(f'[record] {sum(counts.values())} messages on {len(counts)} topics in {took:.1f} s '
          f'-> {out}')
    if missing:
        print(f'[record] never seen: {" ".join(missing)}', file=sys.stderr)
        return cli.EXIT_TIMEOUT
    return cli.EXIT_OK


if __name__ == '__main__':
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    raise SystemExit(main())
