"""A node's sim-time clock set from its joint_states stamps (haptic_common.stamp_clock) and the
executor choice of node processes (haptic_common.ros_util.node_executor)."""

from __future__ import annotations

import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from haptic_common import intra
from haptic_common.isolation import init_context
from haptic_common.ros_util import clock_now_ns, node_executor
from haptic_common.stamp_clock import attach_stamp_clock, stamp_clock_enabled


def _js(ns: int) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    msg.name = ['joint1']
    return msg


@pytest.fixture
def ctx():
    context = init_context()
    yield context
    rclpy.try_shutdown(context=context)


def _clock_subs(node) -> list:
    return [s for s in node.subscriptions if s.topic_name == '/clock']


@pytest.mark.parametrize('raw', [False, True])
def test_clock_follows_the_stamps_and_never_goes_back(ctx, raw):
    sim = [Parameter('use_sim_time', value=True)]
    node = rclpy.create_node('listener', context=ctx, parameter_overrides=sim)
    source = rclpy.create_node('device', context=ctx)
    seen = []  # the node's clock when its own callback runs
    if raw:
        node.create_subscription(JointState, 'joint_states',
                                 lambda data: seen.append(node.get_clock().now().nanoseconds),
                                 10, raw=True)
    else:
        intra.create_subscription(node, JointState, 'joint_states',
                                  lambda m: seen.append(node.get_clock().now().nanoseconds), 10)
    assert len(_clock_subs(node)) == 1
    assert attach_stamp_clock(node)
    assert _clock_subs(node) == []  # no /clock delivery to this node any more
    pub = source.create_publisher(JointState, 'joint_states', 10)
    clock_pub = source.create_publisher(Clock, '/clock', 10)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    executor.add_node(source)
    try:
        end = time.monotonic() + 5.0
        while pub.get_subscription_count() < 1 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        stamps = [1_000_000, 2_000_000, 1_500_000, 3_000_000_000 + 7]
        for ns in stamps:
            pub.publish(_js(ns))
            end = time.monotonic() + 5.0
            count = len(seen)
            while len(seen) == count and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
        # set before the node's callback; an older stamp leaves the clock where it was
        assert seen == [1_000_000, 2_000_000, 2_000_000, 3_000_000_007]
        clock_pub.publish(Clock())  # nobody listens: the node keeps the stamps' time
        for _ in range(5):
            executor.spin_once(timeout_sec=0.02)
        assert node.get_clock().now().nanoseconds == 3_000_000_007
    finally:
        executor.shutdown()
        node.destroy_node()
        source.destroy_node()


def test_not_attached_without_sim_time_or_without_the_topic(ctx):
    wall = rclpy.create_node('wall', context=ctx)
    wall.create_subscription(JointState, 'joint_states', lambda m: None, 10)
    assert not attach_stamp_clock(wall)
    sim = rclpy.create_node('sim', context=ctx,
                            parameter_overrides=[Parameter('use_sim_time', value=True)])
    sim.create_subscription(JointState, 'other', lambda m: None, 10)
    assert not attach_stamp_clock(sim)
    assert len(_clock_subs(sim)) == 1  # left on /clock
    best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    sim.create_subscription(JointState, 'joint_states', lambda m: None, best_effort)
    assert attach_stamp_clock(sim)
    wall.destroy_node()
    sim.destroy_node()


def test_switch_from_the_environment(monkeypatch):
    monkeypatch.delenv('HAPTIC_STAMP_CLOCK', raising=False)
    assert stamp_clock_enabled()
    for off in ('0', 'off', 'False'):
        monkeypatch.setenv('HAPTIC_STAMP_CLOCK', off)
        assert not stamp_clock_enabled()


def test_node_executor_choice(ctx, monkeypatch):
    monkeypatch.setenv('HAPTIC_EXECUTOR', 'single')
    assert isinstance(node_executor(context=ctx), SingleThreadedExecutor)
    monkeypatch.delenv('HAPTIC_EXECUTOR')
    events = node_executor(context=ctx)
    try:
        from rclpy.experimental import EventsExecutor  # noqa: F401
    except ImportError:  # pragma: no cover - rclpy without the events executor
        assert isinstance(events, SingleThreadedExecutor)
    else:
        assert not isinstance(events, SingleThreadedExecutor)
    events.shutdown()
    monkeypatch.setenv('HAPTIC_EXECUTOR', 'multi')
    with pytest.raises(ValueError, match='allowed events, single'):
        node_executor(context=ctx)


def test_shared_sim_clock_sets_every_attached_clock_and_fires_their_timers(ctx):
    # SharedSimClock (the in-process graph's clock): the node's /clock subscription taken away,
    # its clock set to each stamp given, and a timer on that clock fires on the sim time.
    from haptic_common.shared_clock import SharedSimClock

    sim = [Parameter('use_sim_time', value=True)]
    node = rclpy.create_node('listener', context=ctx, parameter_overrides=sim)
    plain = rclpy.create_node('wall', context=ctx)  # no sim time: left alone
    fired = []
    node.create_timer(0.5, lambda: fired.append(node.get_clock().now().nanoseconds))
    shared = SharedSimClock()
    assert shared.attach(node) and not shared.attach(node)  # once
    assert not shared.attach(plain)
    assert _clock_subs(node) == []
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    for ns in (1_000_000_000, 1_250_000_000, 1_500_000_000, 1_750_000_000):
        shared(ns)
        assert node.get_clock().now().nanoseconds == ns
        assert clock_now_ns(node.get_clock()) == ns  # the same time without rclpy's Time
        executor.spin_once(timeout_sec=0.05)
    # created at time 0: due at the first time set, then 0.5 s of sim time after its last call
    assert fired == [1_000_000_000, 1_500_000_000]
    assert plain.get_clock().now().nanoseconds > 1_000_000_000_000_000_000  # wall time
    before = plain.get_clock().now().nanoseconds
    assert before <= clock_now_ns(plain.get_clock()) <= plain.get_clock().now().nanoseconds
    # the time a clock attached later starts from: the last one set, as rclpy's own Time
    source = node._time_source
    assert isinstance(source._last_time_set, Time)
    assert source._last_time_set.nanoseconds == 1_750_000_000
    assert source._last_time_set.clock_type == Time(nanoseconds=1).clock_type
    executor.shutdown()
    node.destroy_node()
    plain.destroy_node()
