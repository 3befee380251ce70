"""Newest-sample intake: topic readers that no executor spins, read on the node's own tick.

Why: a node that uses one sample of a stream per cycle (the planner: one ``joint_states`` per
10 Hz plan out of 1000 a second) pays rclpy's Python-side dispatch and message conversion for
every sample when it subscribes with a callback, about 150 us of CPU per message on these
machines (docs/performance.md section 3): most of the planner's CPU went to messages it dropped.

How: :class:`Intake` owns a second rclpy node in the same process and context, created with
the readers on it and never added to an executor. Fast DDS still receives every sample into
each reader's history (its threads are C++, no GIL); nothing reaches Python until the owner
asks. :meth:`Reader.take` then takes what the history holds with
``subscription.handle.take_message`` (what rclpy's executors call before they run a
callback) and returns the newest message; with ``depth=1`` the history holds only that one,
so one message is converted per take, whatever the stream's rate. :meth:`Reader.take_all`
returns every held sample, oldest first (up to the reader's depth), for a consumer that wants
a short recent history at its tick instead of only the newest sample.

Names and options: the intake node is ``<owner>_intake`` in the owner's namespace, built
without the global command-line arguments (a ``__node:=`` rule must not give it the owner's
name) and without parameter, type-description or rosout services, so it adds no services to
the graph; topic names are resolved on the owner (:meth:`rclpy.node.Node.resolve_topic_name`),
so the owner's remappings apply. Its clock is never used. :meth:`Intake.close` destroys the
node (and with it the readers); a reader of a closed intake returns None.
"""

from rclpy.node import Node
from rclpy.parameter import Parameter

SUFFIX = '_intake'


def _never_called(msg):
    """The readers' callback: no executor spins the intake node, so this never runs."""


class Reader:
    """One topic's reader on an :class:`Intake` node: newest sample on demand.

    :param subscription: an rclpy ``Subscription`` (anything with ``handle``, ``msg_type``
        and ``raw`` as rclpy's executors use them)
    :param depth: the reader's history depth (the most samples one take can return)
    """

    def __init__(self, subscription, depth=1):
        self.subscription = subscription
        self.depth = max(1, int(depth))
        self.taken = 0
        self.closed = False

    def _take_one(self):
        """Return the oldest held ``(sample, info)`` and remove it from the history, or None."""
        sub = self.subscription
        with sub.handle:
            return sub.handle.take_message(sub.msg_type, sub.raw)

    def take_all_with_info(self):
        """Return the held ``(sample, info)`` pairs, oldest first (see :meth:`take_all`).

        ``info`` is the middleware's message info as rclpy gives it: ``source_timestamp`` and
        ``received_timestamp`` (ns, system clock), the publication sequence number.
        """
        out = []
        if self.closed:
            return out
        for _ in range(self.depth):
            got = self._take_one()
            if got is None:
                break
            out.append(got)
        self.taken += len(out)
        return out

    def take_all(self):
        """Return the held samples, oldest first (empty when none arrived since the last take).

        At most ``depth`` samples: one that arrives while they are taken waits for the next
        call, so a fast stream never keeps the caller in this loop.
        """
        return [msg for msg, _ in self.take_all_with_info()]

    def take(self):
        """Return the newest sample since the last take, or None when none arrived."""
        got = self.take_all()
        return got[-1] if got else None


class Intake:
    """A node no executor spins, holding :class:`Reader` objects for an owner node.

    :param owner: the rclpy node the readers serve (its context, namespace and remappings)
    :param suffix: appended to the owner's name for the intake node's name
    """

    def __init__(self, owner, suffix=SUFFIX):
        self.owner = owner
        self.node = Node(owner.get_name() + suffix, context=owner.context,
                         namespace=owner.get_namespace(), use_global_arguments=False,
                         enable_rosout=False, start_parameter_services=False,
                         parameter_overrides=[Parameter('start_type_description_service',
                                                        value=False)])
        self.readers = []

    def reader(self, msg_type, topic, qos):
        """Create a reader of ``topic`` (resolved and remapped as the owner would).

        :param msg_type: message class
        :param topic: topic name, relative or absolute
        :param qos: ``rclpy.qos.QoSProfile``; its depth bounds :meth:`Reader.take_all`
        :returns: :class:`Reader`
        """
        name = self.owner.resolve_topic_name(topic)
        sub = self.node.create_subscription(msg_type, name, _never_called, qos)
        reader = Reader(sub, qos.depth)
        self.readers.append(reader)
        return reader

    def close(self):
        """Destroy the intake node and its readers (idempotent); later takes return None."""
        for reader in self.readers:
            reader.closed = True
        if self.node is not None:
            self.node.destroy_node()
            self.node = None
