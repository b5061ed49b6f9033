"""In-process delivery of the loop's topics: rclpy's counterpart of rclcpp's intra-process comms.

When several of the loop's nodes share one process (``workstation``, ``haptic_experiment`` in
process, the integration tests), a message published on a topic that a node of the same rclpy
context subscribes to is handed to that subscription as the Python object itself: no
serialization, no DDS, no deserialization. Everything else is as with separate processes:

* every publisher and subscription also exists on DDS, so ``ros2 topic``, a recorder in another
  process, ``unmatched()`` and ``get_subscription_count()`` see the graph as before;
* a publication also goes out on DDS when a subscription that is not served here exists (another
  process, a plain rclpy subscription, a node not yet added to an executor); the subscriptions
  served here drop the DDS copy of a message they were handed already (same header stamp);
* a publication from a node's callback is delivered after that callback returns, by a task of the
  subscribing node's executor, in publication order; a task delivers what waited when it began
  and what its callbacks publish for the same samples (stamps), at most
  :data:`DELIVERIES_PER_TASK`; a message of a later sample waits for the next task, so what the
  executor got meanwhile (DDS messages, timers, services) runs first on the events executor the
  loop uses (first in, first out), as over DDS;
* a subscription's history depth is kept: when more messages than its depth wait for it, the
  oldest is dropped, as a keep-last DDS reader would;
* only stamped messages travel this way (a ``header``, or ``rosgraph_msgs/Clock``, whose CDR
  begins with its time as a header's does); the others take DDS.

What a publisher hands over is shared: a node must not change a message after publishing it, and a
subscriber must not change one it received (every node of the loop builds a new message per
sample). ``HAPTIC_INTRA_PROCESS=0`` in the environment turns it off for the nodes created after
(every topic then takes DDS), which is how the benchmark measures what it buys.
"""

from __future__ import annotations

import os
import threading
import weakref
from collections import deque
from collections.abc import Callable
from typing import Any

from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription

from haptic_common.timing import cdr_stamp_ns

__all__ = ['BusPublish', 'DELIVERIES_PER_TASK', 'ENV_VAR', 'create_publisher',
           'create_subscription', 'enabled', 'served_in_process', 'stamp_getter']

ENV_VAR = 'HAPTIC_INTRA_PROCESS'
# Messages one executor task delivers at most before it gives the executor back.
DELIVERIES_PER_TASK = 256
# Stamps a subscription remembers to recognise the DDS copy of a message it was handed.
ECHO_MEMORY = 64


def enabled() -> bool:
    """True unless ``HAPTIC_INTRA_PROCESS`` is ``0``, ``false``, ``off`` or ``no``."""
    return os.environ.get(ENV_VAR, '1').strip().lower() not in ('0', 'false', 'off', 'no')


def _header_stamp_ns(msg: Any) -> int:
    stamp = msg.header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _header_slots_stamp_ns(msg: Any) -> int:
    # The same, read from the generated classes' slots (_header, _stamp, _sec, _nanosec) where
    # their properties return them: once per publication, without four property calls.
    stamp = msg._header._stamp
    return stamp._sec * 1_000_000_000 + stamp._nanosec


def _has_slots(cls: type, *names: str) -> bool:
    return all(name in getattr(cls, '__slots__', ()) for name in names)


def _time_stamp_getter(field: str) -> Callable[[Any], int]:
    def stamp_ns(msg: Any) -> int:
        stamp = getattr(msg, field)
        return stamp.sec * 1_000_000_000 + stamp.nanosec

    return stamp_ns


def stamp_getter(msg_type: type) -> Callable[[Any], int] | None:
    """The function giving a message's stamp [ns] when ``msg_type`` travels in process, else None.

    A type travels in process when its first field is a ``std_msgs/Header`` (its stamp) or a
    ``builtin_interfaces/Time`` (``rosgraph_msgs/Clock``): either way the stamp is the first
    thing of the CDR, which :func:`haptic_common.timing.cdr_stamp_ns` reads from a DDS copy.
    """
    fields = getattr(msg_type, 'get_fields_and_field_types', dict)()
    first = next(iter(fields.items()), (None, None))
    if first[1] == 'std_msgs/Header':
        if first[0] != 'header':
            return None
        from builtin_interfaces.msg import Time
        from std_msgs.msg import Header

        if (_has_slots(msg_type, '_header') and _has_slots(Header, '_stamp')
                and _has_slots(Time, '_sec', '_nanosec')):
            return _header_slots_stamp_ns
        return _header_stamp_ns
    if first[1] == 'builtin_interfaces/Time':
        return _time_stamp_getter(first[0])
    return None


class _Queue:
    """The messages waiting for the subscriptions of one executor, delivered by its tasks.

    An entry is ``[subscription, message, stamp]``; a dropped one has ``None`` as its
    subscription.
    """

    __slots__ = ('executor', 'items', 'scheduled', 'lock')

    def __init__(self, executor: Any) -> None:
        self.executor = weakref.ref(executor)
        self.items: deque = deque()
        self.scheduled = False
        # A publisher may run on another thread (udp_rig's receive thread).
        self.lock = threading.Lock()

    def offer(self, sub: _BusSubscription, msg: Any, stamp: int) -> None:
        with self.lock:
            entries = sub.entries
            while entries and entries[0][0] is None:  # delivered or dropped since
                entries.popleft()
            if sub.waiting >= sub.depth and entries:  # keep-last: the oldest waiting one goes
                entries.popleft()[0] = None
                sub.waiting -= 1
            entry = [sub, msg, stamp]
            entries.append(entry)
            sub.waiting += 1
            self.items.append(entry)
            if not self.scheduled:
                self._schedule()

    def _schedule(self) -> None:
        executor = self.executor()
        if executor is not None:
            self.scheduled = True
            try:
                executor.create_task(self.deliver)
                return
            except Exception:  # noqa: BLE001, S110 - shut down: as a DDS reader never taken
                pass
        for entry in self.items:
            if entry[0] is not None:
                entry[0].waiting -= 1
                entry[0] = None
        self.items.clear()
        self.scheduled = False

    def deliver(self) -> None:
        # What waited when the task began, and what its callbacks publish for the samples (the
        # stamps) it delivered; a message of a later sample waits for the next task, behind
        # whatever the executor got meanwhile (DDS messages, timers, services), as over DDS.
        items = self.items
        lock = self.lock
        first = min(len(items), DELIVERIES_PER_TASK)
        stamps: set[int] = set()
        try:
            for i in range(DELIVERIES_PER_TASK):
                if not items:
                    break
                stamp = items[0][2]
                if i >= first and stamp not in stamps:
                    break
                stamps.add(stamp)
                with lock:  # the next entry (a publisher may append on another thread)
                    entry = items.popleft()
                    sub = entry[0]
                    if sub is not None:
                        entry[0] = None
                        sub.waiting -= 1
                if sub is not None and sub.subscription in sub.owner:  # not destroyed since
                    if sub.with_stamp:
                        sub.callback(entry[1], entry[2])
                    else:
                        sub.callback(entry[1])
        finally:
            with self.lock:
                if items:
                    self._schedule()
                else:
                    self.scheduled = False


# One queue per executor (an executor takes no attributes of its own).
_queues: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _queue(executor: Any) -> _Queue:
    q = _queues.get(executor)
    if q is None:
        q = _queues[executor] = _Queue(executor)
    return q


class _BusSubscription:
    """A subscription served in process: its node, callback, depth and remembered stamps."""

    __slots__ = ('node', 'subscription', 'callback', 'with_stamp', 'depth', 'waiting', 'entries',
                 'recent', 'recent_order', 'owner', 'queue', 'at_publication')

    def __init__(self, node: Node, callback: Callable[..., None], depth: int,
                 with_stamp: bool = False, at_publication: bool = False) -> None:
        self.node = node
        self.subscription: Subscription | None = None
        self.callback = callback
        self.with_stamp = with_stamp  # callback(msg, stamp_ns) instead of callback(msg)
        self.at_publication = at_publication  # called by publish(), not by an executor task
        self.depth = max(1, depth)
        self.waiting = 0  # messages queued for it, not yet delivered
        self.entries: deque = deque()  # its queue entries, oldest first
        self.recent: set[int] = set()
        self.recent_order: deque = deque()
        # The node's own list of subscriptions (destroy_subscription removes from it).
        self.owner: list = node._subscriptions
        # The queue of the executor it was last offered on (looked up again when that changes).
        self.queue: _Queue | None = None

    def alive(self) -> bool:
        """False once its subscription is destroyed."""
        return self.subscription in self.owner

    def remember(self, stamp: int) -> None:
        self.recent.add(stamp)
        self.recent_order.append(stamp)
        if len(self.recent_order) > ECHO_MEMORY:
            self.recent.discard(self.recent_order.popleft())


class _Route:
    """The subscriptions of one topic and type in one context."""

    __slots__ = ('subs',)

    def __init__(self) -> None:
        self.subs: list[_BusSubscription] = []


# context -> {(resolved topic, type): route}
_routes: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _route(node: Node, topic: str, msg_type: type) -> _Route:
    table = _routes.get(node.context)
    if table is None:
        table = _routes[node.context] = {}
    key = (topic, msg_type)
    route = table.get(key)
    if route is None:
        route = table[key] = _Route()
    return route


def _depth(qos: Any) -> int:
    return int(qos) if isinstance(qos, int) else int(getattr(qos, 'depth', 10) or 10)


class BusPublish:
    """``publish`` of a publisher whose messages are handed to the subscriptions of its process.

    :func:`create_publisher` puts it in place of the rclpy publisher's own ``publish``, and its
    :meth:`subscription_count` in place of ``get_subscription_count``; the publisher is otherwise
    unchanged (its type, QoS and ``destroy``).
    """

    __slots__ = ('publisher', 'count', '_route', '_stamp_ns')

    def __init__(self, publisher: Publisher, route: _Route,
                 stamp_ns: Callable[[Any], int]) -> None:
        self.publisher = publisher
        self._route = route
        self._stamp_ns = stamp_ns
        # DDS subscriptions matched (those served here included), kept by the matched events.
        self.count = Publisher.get_subscription_count(publisher)

    def matched(self, status: Any) -> None:
        """Publisher matched event: the count of matched subscriptions changed."""
        self.count = int(status.current_count)

    def subscription_count(self) -> int:
        """Subscriptions matched on DDS, as of the last matched event the executor handled.

        rclpy's own count asks the middleware (a few microseconds, several times per sample);
        this one is what the executor has been told.
        """
        return self.count

    def __call__(self, msg: Any) -> None:
        """Hand ``msg`` to the subscriptions here, and publish it on DDS if others exist.

        ``msg`` must not be changed afterwards: the subscriptions hold it.
        """
        served = []
        dds = False
        stamp = self._stamp_ns(msg)
        for sub in self._route.subs:
            executor = sub.node.executor
            if executor is None or sub.subscription not in sub.owner:
                dds = True  # not spun here (yet): it takes the DDS copy
                continue
            served.append(sub)
            if sub.at_publication:
                sub.callback(msg, stamp)
                continue
            queue = sub.queue
            if queue is None or queue.executor() is not executor:
                queue = sub.queue = _queue(executor)
            queue.offer(sub, msg, stamp)
        if dds or self.count > len(served):
            if served:
                for sub in served:
                    sub.remember(stamp)
            Publisher.publish(self.publisher, msg)


def served_in_process(publisher: Publisher) -> bool:
    """True when ``publisher`` hands its messages to the subscriptions of its process."""
    return isinstance(publisher.__dict__.get('publish'), BusPublish)


def create_publisher(node: Node, msg_type: type, topic: str, qos: Any) -> Publisher:
    """``node.create_publisher`` with in-process delivery for a stamped type (module docstring).

    The publisher's ``publish`` becomes a :class:`BusPublish`, unless the type has no header or
    ``HAPTIC_INTRA_PROCESS=0``.
    """
    stamp_ns = stamp_getter(msg_type)
    if not enabled() or stamp_ns is None:
        return node.create_publisher(msg_type, topic, qos)
    holder: list[BusPublish] = []
    events = PublisherEventCallbacks(matched=lambda status: holder[0].matched(status))
    publisher = node.create_publisher(msg_type, topic, qos, event_callbacks=events)
    bus = BusPublish(publisher, _route(node, publisher.topic_name, msg_type), stamp_ns)
    holder.append(bus)
    publisher.publish = bus
    publisher.get_subscription_count = bus.subscription_count
    return publisher


def create_subscription(
    node: Node,
    msg_type: type,
    topic: str,
    callback: Callable[[Any], None],
    qos: Any,
    *,
    raw: bool = False,
    handed: Callable[[Any, int], None] | None = None,
    at_publication: bool = False,
    stamped: bool = False,
    **kwargs: Any,
) -> Subscription:
    """``node.create_subscription`` that is also served in process (module docstring).

    ``callback`` gets each message once, handed over in process or taken from DDS. The DDS side
    is taken raw: a copy of a message already handed over is recognised from its stamp and
    dropped without being deserialized; any other is deserialized for ``callback``.

    With ``raw=True`` (a recorder's subscription) ``callback`` gets the CDR bytes of what comes
    over DDS, not deserialized, and the messages handed over in process go to
    ``handed(msg, stamp_ns)``, with their stamp [ns]; with ``at_publication=True`` right in the
    publisher's ``publish`` (no executor task, no history depth: for a recorder's callback that
    only queues the message).

    With ``stamped=True`` (a stamped type, not raw) ``callback`` gets ``(msg, stamp_ns)``: the
    stamp [ns] of its header (the publisher's, computed once per publication in process; read
    from the CDR or the message otherwise), so that a node need not read it again.
    """
    if raw and handed is None:
        raise ValueError('a raw subscription served in process needs handed= for the messages')
    getter = stamp_getter(msg_type)
    if stamped and (raw or getter is None):
        raise ValueError(f'stamped=True needs a stamped type and no raw=True: {msg_type}')
    if not enabled() or getter is None or not hasattr(node, '_subscriptions'):
        if stamped:
            return node.create_subscription(
                msg_type, topic, lambda msg: callback(msg, getter(msg)), qos, **kwargs)
        return node.create_subscription(msg_type, topic, callback, qos, raw=raw, **kwargs)
    bus = _BusSubscription(node, handed if raw else callback, _depth(qos),
                           with_stamp=raw or stamped, at_publication=raw and at_publication)

    def from_dds(data: bytes) -> None:
        if bus.recent and cdr_stamp_ns(data) in bus.recent:
            return  # the DDS copy of a message handed over in process
        if raw:
            callback(data)
        elif stamped:
            callback(deserialize_message(data, msg_type), cdr_stamp_ns(data))
        else:
            callback(deserialize_message(data, msg_type))

    subscription = node.create_subscription(msg_type, topic, from_dds, qos, raw=True, **kwargs)
    bus.subscription = subscription
    route = _route(node, subscription.topic_name, msg_type)
    route.subs = [s for s in route.subs if s.alive()] + [bus]
    return subscription
