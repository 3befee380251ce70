"""MCAP files of ROS 2 messages: ``ros2msg`` schemas from the ``.msg`` files, a writer, counts.

The writer (:class:`McapSink`) takes messages still serialised (CDR), so a recorder copies bytes
and never deserialises; the schemas carry the ``.msg`` text with every nested definition
appended (the layout ``ros2 bag`` writes), so ``ros2 bag info/play``, Foxglove and
``mcap-ros2-support`` read the files. ``hmppi record`` (live topics) and ``hmppi experiment
--record`` (a trial's series) both write through it. Chunks are zstd-compressed.
"""

from pathlib import Path
import re
import threading
import time

PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
SEPARATOR = '=' * 80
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
