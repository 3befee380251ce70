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
import signal
import sys
import time

from . import common
from ..ros.mcap import (field_types, McapSink, message_definition, msg_file,  # noqa: F401
                        read_counts, split_type)

EXCLUDED = {'/rosout', '/parameter_events'}
RESCAN_S = 1.0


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
        self.wanted = [common.absolute(t) for t in topics]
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
                cls = common.message_class(types[0])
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
        return common.EXIT_FAIL
    if args.duration is not None and not args.duration > 0.0:
        print('hmppi record: --duration must be positive', file=sys.stderr)
        return common.EXIT_FAIL
    sink = McapSink(out)
    rec = Recorder(sink, args.topics)
    rec.bn.install_signal_handlers()
    try:
        print(f'[record] writing {out} ({common._domain_hint()})'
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
        return common.EXIT_TIMEOUT
    return common.EXIT_OK


if __name__ == '__main__':
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    raise SystemExit(main())
