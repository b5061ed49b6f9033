"""In-process delivery of stamped topics (haptic_common.intra): once, in order, keep-last, and
the DDS side for everything that is not served in process."""

from __future__ import annotations

import threading
import time

import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from rcl_interfaces.msg import ParameterEvent
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from haptic_common import intra
from haptic_common.isolation import init_context
from haptic_common.timing import cdr_stamp_ns

try:
    from rclpy.experimental import EventsExecutor
except ImportError:  # pragma: no cover - rclpy without the events executor
    EventsExecutor = None

EXECUTORS = ['single'] + (['events'] if EventsExecutor is not None else [])


def _js(k: int) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
    msg.name = ['joint1']
    msg.effort = [float(k)]
    return msg


class Graph:
    """Two nodes in a private context, spun by one executor."""

    def __init__(self, kind: str) -> None:
        self.ctx = init_context()
        make = EventsExecutor if kind == 'events' else rclpy.executors.SingleThreadedExecutor
        self.executor = make(context=self.ctx)
        self.a = rclpy.create_node('a', context=self.ctx)
        self.b = rclpy.create_node('b', context=self.ctx)

    def spin(self, until=lambda: False, seconds: float = 2.0) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not until():
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.executor.shutdown()
        for node in (self.a, self.b):
            node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture(params=EXECUTORS)
def g(request):
    graph = Graph(request.param)
    yield graph
    graph.close()


def test_handed_over_once_in_order_without_dds(g):
    got = []
    pub = intra.create_publisher(g.a, JointState, 'js', 10)
    assert intra.served_in_process(pub)
    intra.create_subscription(g.b, JointState, 'js', got.append, 100)
    g.executor.add_node(g.a)
    g.executor.add_node(g.b)
    g.spin(lambda: pub.get_subscription_count() == 1)
    sent = [_js(k) for k in range(1, 51)]
    for msg in sent:
        pub.publish(msg)
    g.spin(lambda: len(got) == 50)
    g.spin(seconds=0.2)  # a DDS copy would arrive by now
    assert len(got) == 50
    assert all(x is y for x, y in zip(got, sent, strict=True))  # the objects themselves, in order


def test_other_subscribers_get_dds_and_served_ones_no_echo(g):
    served, plain = [], []
    pub = intra.create_publisher(g.a, JointState, 'js', 10)
    intra.create_subscription(g.b, JointState, 'js', served.append, 100)
    g.b.create_subscription(JointState, 'js', plain.append, 100)  # not served in process
    g.executor.add_node(g.a)
    g.executor.add_node(g.b)
    g.spin(lambda: pub.get_subscription_count() == 2)
    g.spin(seconds=0.1)
    for k in range(1, 21):
        pub.publish(_js(k))
    g.spin(lambda: len(plain) == 20)
    g.spin(seconds=0.2)
    assert [m.effort[0] for m in plain] == [float(k) for k in range(1, 21)]
    assert [m.effort[0] for m in served] == [float(k) for k in range(1, 21)]  # no DDS echo


def test_foreign_publisher_reaches_a_served_subscription(g):
    got = []
    intra.create_subscription(g.b, JointState, 'js', got.append, 10)
    foreign = g.a.create_publisher(JointState, 'js', 10)  # a plain rclpy publisher
    g.executor.add_node(g.a)
    g.executor.add_node(g.b)
    g.spin(lambda: foreign.get_subscription_count() == 1)
    foreign.publish(_js(7))
    g.spin(lambda: got)
    assert len(got) == 1 and got[0].effort[0] == 7.0 and got[0] is not None


def test_keep_last_depth(g):
    got = []
    pub = intra.create_publisher(g.a, JointState, 'js', 10)
    intra.create_subscription(g.b, JointState, 'js', got.append, 3)
    g.executor.add_node(g.a)
    g.executor.add_node(g.b)
    for k in range(1, 11):  # no spin in between: only the newest 3 wait
        pub.publish(_js(k))
    g.spin(lambda: len(got) >= 3)
    g.spin(seconds=0.1)
    assert [m.effort[0] for m in got] == [8.0, 9.0, 10.0]


def test_publication_order_kept_across_topics(g):
    order = []
    js = intra.create_publisher(g.a, JointState, 'js', 10)
    wr = intra.create_publisher(g.a, WrenchStamped, 'wrench', 10)
    intra.create_subscription(g.b, JointState, 'js', lambda m: order.append('js'), 10)
    intra.create_subscription(g.b, WrenchStamped, 'wrench', lambda m: order.append('w'), 10)
    g.executor.add_node(g.a)
    g.executor.add_node(g.b)
    for k in range(1, 6):
        js.publish(_js(k))
        w = WrenchStamped()
        w.header.stamp.sec = k
        wr.publish(w)
    g.spin(lambda: len(order) == 10)
    assert order == ['js', 'w'] * 5


def test_node_not_spun_takes_dds_then_delivery_resumes(g):
    got = []
    pub = intra.create_publisher(g.a, JointState, 'js', 10)
    intra.create_subscription(g.b, JointState, 'js', got.append, 10)
    g.executor.add_node(g.a)  # b not spun yet: its copy goes over DDS
    g.spin(lambda: pub.get_subscription_count() == 1)
    pub.publish(_js(1))
    g.executor.add_node(g.b)
    g.spin(lambda: got)
    pub.publish(_js(2))  # b is spun now: handed over
    g.spin(lambda: len(got) == 2)
    g.spin(seconds=0.1)
    assert [m.effort[0] for m in got] == [1.0, 2.0]


def test_destroyed_subscription_gets_nothing(g):
    got = []
    pub = intra.create_publisher(g.a, JointState, 'js', 10)
    sub = intra.create_subscription(g.b, JointState, 'js', got.append, 10)
    g.executor.add_node(g.a)
    g.executor.add_node(g.b)
    pub.publish(_js(1))
    g.b.destroy_subscription(sub)
    pub.publish(_js(2))
    g.spin(seconds=0.2)
    assert got == []


def test_publisher_on_another_thread_delivers_on_the_executor_thread(g):
    threads = []
    pub = intra.create_publisher(g.a, JointState, 'js', 10)
    intra.create_subscription(g.b, JointState, 'js',
                              lambda m: threads.append(threading.get_ident()), 100)
    g.executor.add_node(g.a)
    g.executor.add_node(g.b)

    def publish_all():
        for k in range(1, 31):
            pub.publish(_js(k))

    t = threading.Thread(target=publish_all)
    t.start()
    g.spin(lambda: len(threads) == 30 and not t.is_alive(), seconds=5.0)
    t.join()
    assert threads == [threading.get_ident()] * 30


def test_unstamped_types_and_switch_off_take_plain_rclpy(g, monkeypatch):
    assert not intra.served_in_process(intra.create_publisher(g.a, String, 's', 10))
    monkeypatch.setenv(intra.ENV_VAR, '0')
    assert not intra.enabled()
    assert not intra.served_in_process(intra.create_publisher(g.a, JointState, 'js', 10))


def test_stamp_getters_read_what_the_cdr_begins_with():
    # served in process: the types whose first CDR field is the stamp cdr_stamp_ns reads
    for msg in (_js(0), Clock(), ParameterEvent()):
        stamp = msg.clock if isinstance(msg, Clock) else (
            msg.stamp if isinstance(msg, ParameterEvent) else msg.header.stamp)
        stamp.sec, stamp.nanosec = 12, 345_678_901
        getter = intra.stamp_getter(type(msg))
        assert getter(msg) == cdr_stamp_ns(serialize_message(msg)) == 12_345_678_901
    assert intra.stamp_getter(String) is None


def test_clock_is_served_in_process(g):
    got = []
    pub = intra.create_publisher(g.a, Clock, '/clock', 10)
    assert intra.served_in_process(pub)
    intra.create_subscription(g.b, Clock, '/clock', got.append, 100)
    g.executor.add_node(g.a)
    g.executor.add_node(g.b)
    g.spin(lambda: pub.get_subscription_count() == 1)
    sent = []
    for k in range(1, 11):
        sent.append(Clock())
        sent[-1].clock.sec = k
        pub.publish(sent[-1])
    g.spin(lambda: len(got) == 10)
    g.spin(seconds=0.2)
    assert len(got) == 10 and all(x is y for x, y in zip(got, sent, strict=True))


def test_raw_subscription_gets_objects_handed_and_bytes_from_dds(g):
    handed, raw = [], []
    pub = intra.create_publisher(g.a, JointState, 'js', 10)
    foreign = g.a.create_publisher(JointState, 'js', 10)  # a plain rclpy publisher: over DDS
    intra.create_subscription(g.b, JointState, 'js', raw.append, 100, raw=True,
                              handed=lambda msg, stamp: handed.append((msg, stamp)))
    with pytest.raises(ValueError, match='handed'):
        intra.create_subscription(g.b, JointState, 'js', raw.append, 100, raw=True)
    g.executor.add_node(g.a)
    g.executor.add_node(g.b)
    g.spin(lambda: pub.get_subscription_count() == 1 and foreign.get_subscription_count() == 1)
    mine = _js(1)
    pub.publish(mine)
    foreign.publish(_js(2))
    g.spin(lambda: handed and raw)
    g.spin(seconds=0.2)
    assert handed == [(mine, 1_000_000)] and handed[0][0] is mine
    assert len(raw) == 1 and isinstance(raw[0], bytes) and cdr_stamp_ns(raw[0]) == 2_000_000


def test_cdr_stamp_of_a_serialized_header():
    msg = _js(0)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345_678_901
    assert cdr_stamp_ns(serialize_message(msg)) == 12_345_678_901
    with pytest.raises(ValueError, match='too short'):
        cdr_stamp_ns(b'\x00\x01\x00\x00\x01')


@pytest.mark.parametrize('next_stamp, expected', [
    (1, ['js 1', 'ws 1', 'other']),   # the same sample: delivered by the same task
    (2, ['js 1', 'other', 'ws 2']),   # a later sample waits behind what the executor got
])
@pytest.mark.skipif(EventsExecutor is None, reason='rclpy without the events executor')
def test_a_later_sample_waits_behind_other_ready_work(next_stamp, expected):
    """On the events executor (the loop's), ready work runs in the order it became ready (the
    single-threaded one picks among ready tasks in its own order)."""
    g = Graph('events')
    try:
        _later_sample(g, next_stamp, expected)
    finally:
        g.close()


def _later_sample(g, next_stamp, expected):
    order = []
    js = intra.create_publisher(g.a, JointState, 'js', 10)
    ws = intra.create_publisher(g.b, WrenchStamped, 'ws', 10)

    def on_js(msg):
        order.append(f'js {msg.header.stamp.nanosec // 1_000_000}')
        out = WrenchStamped()
        out.header.stamp.nanosec = next_stamp * 1_000_000
        ws.publish(out)

    intra.create_subscription(g.b, JointState, 'js', on_js, 10)
    intra.create_subscription(
        g.a, WrenchStamped, 'ws',
        lambda m: order.append(f'ws {m.header.stamp.nanosec // 1_000_000}'), 10)
    g.executor.add_node(g.a)
    g.executor.add_node(g.b)
    js.publish(_js(1))  # schedules the delivery task
    g.executor.create_task(lambda: order.append('other'))  # ready after it
    g.spin(lambda: len(order) == 3)
    assert order == expected


def test_raw_subscription_handed_at_publication(g):
    """``at_publication=True`` (the recorder's): handed in ``publish`` itself, in order, beyond
    the history depth, and not sent over DDS."""
    handed, raw = [], []
    pub = intra.create_publisher(g.a, JointState, 'js', 10)
    intra.create_subscription(g.b, JointState, 'js', raw.append, 2, raw=True,
                              handed=lambda msg, stamp: handed.append((msg, stamp)),
                              at_publication=True)
    g.executor.add_node(g.a)
    g.executor.add_node(g.b)
    g.spin(lambda: pub.get_subscription_count() == 1)
    sent = [_js(k) for k in range(1, 6)]
    for msg in sent:
        pub.publish(msg)
    assert [m for m, _ in handed] == sent  # before any spin, all five (depth 2)
    assert [s for _, s in handed] == [k * 1_000_000 for k in range(1, 6)]
    g.spin(seconds=0.2)
    assert len(handed) == 5 and raw == []


def test_stamped_subscription_gets_the_stamp_handed_and_from_dds(g):
    # stamped=True: (msg, stamp_ns), the header's stamp, whichever way the message came
    got = []
    pub = intra.create_publisher(g.a, JointState, 'js', 10)
    foreign = g.a.create_publisher(JointState, 'js', 10)  # a plain rclpy publisher: over DDS
    intra.create_subscription(g.b, JointState, 'js', lambda m, s: got.append((m, s)), 100,
                              stamped=True)
    with pytest.raises(ValueError, match='stamped'):
        intra.create_subscription(g.b, String, 's', got.append, 10, stamped=True)
    g.executor.add_node(g.a)
    g.executor.add_node(g.b)
    g.spin(lambda: pub.get_subscription_count() == 1 and foreign.get_subscription_count() == 1)
    mine = _js(3)
    pub.publish(mine)
    g.spin(lambda: got)
    foreign.publish(_js(4))
    g.spin(lambda: len(got) == 2)
    g.spin(seconds=0.2)
    assert len(got) == 2 and got[0] == (mine, 3_000_000) and got[0][0] is mine
    assert got[1][1] == 4_000_000 and got[1][0].effort[0] == 4.0


def test_stamped_subscription_without_the_delivery(g, monkeypatch):
    monkeypatch.setenv(intra.ENV_VAR, '0')
    got = []
    pub = intra.create_publisher(g.a, JointState, 'js', 10)
    intra.create_subscription(g.b, JointState, 'js', lambda m, s: got.append((m, s)), 100,
                              stamped=True)
    g.executor.add_node(g.a)
    g.executor.add_node(g.b)
    g.spin(lambda: pub.get_subscription_count() == 1)
    pub.publish(_js(5))
    g.spin(lambda: got)
    assert len(got) == 1 and got[0][1] == 5_000_000 and got[0][0].effort[0] == 5.0


@settings(max_examples=50, deadline=None)
@given(sec=st.integers(0, 2**31 - 1), nanosec=st.integers(0, 999_999_999))
def test_the_header_stamp_read_from_the_slots_is_the_properties(sec, nanosec):
    # A header's stamp is read from the generated classes' slots, once per publication: the
    # same as through the properties and as what the CDR begins with.
    for cls in (JointState, WrenchStamped):
        msg = cls()
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        getter = intra.stamp_getter(cls)
        assert getter is intra._header_slots_stamp_ns
        assert getter(msg) == intra._header_stamp_ns(msg) == sec * 1_000_000_000 + nanosec
        assert getter(msg) == cdr_stamp_ns(serialize_message(msg))
