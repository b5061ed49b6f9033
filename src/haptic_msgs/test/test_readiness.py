"""~/ready of a node and the caller's wait (haptic_common.readiness), in an isolated context.

The processes graph (each node its own process, the harness waiting on ~/ready before it starts
the device) is tested by test/test_experiment.py (no sample lost at the start) and by the fault
suite as processes.
"""

import pytest
import rclpy
from haptic_msgs.srv import Ready
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64

from haptic_common.readiness import (
    ReadinessError,
    add_ready_service,
    endpoints,
    expected_graph,
    wait_until_ready,
    waiting_for,
)
from haptic_common.testing import private_context


@pytest.fixture
def graph():
    with private_context() as ctx:
        talker = rclpy.create_node('talker', context=ctx)
        listener = rclpy.create_node('listener', context=ctx)
        harness = rclpy.create_node('harness', context=ctx)
        talker.create_publisher(Float64, 'x', 10)
        listener.create_subscription(Float64, 'x', lambda _m: None, 10)
        listener.create_publisher(Float64, 'y', 10)  # nobody reads it: expected 0 readers
        for node in (talker, listener):
            add_ready_service(node)
        executor = SingleThreadedExecutor(context=ctx)
        for node in (talker, listener, harness):
            executor.add_node(node)
        yield executor, talker, listener, harness
        executor.shutdown()
        for node in (talker, listener, harness):
            node.destroy_node()


def test_endpoints_and_expected_graph(graph):
    _, talker, listener, _ = graph
    assert endpoints(talker) == (['/x'], [])  # /rosout and /parameter_events left out
    assert endpoints(listener) == (['/y'], ['/x'])
    g = expected_graph([endpoints(talker), endpoints(listener)])
    assert g == {'/x': (1, 1), '/y': (1, 0)}
    assert expected_graph([endpoints(talker)], require={'/x': (2, 0)}) == {'/x': (2, 0)}


def test_waiting_for_names_the_unmatched_endpoint(graph):
    _, _, listener, _ = graph
    lines = waiting_for(listener, {'/x': (3, 1), '/y': (1, 2)})
    assert lines[0] == 'publisher /y: 0/2 subscriptions'
    assert lines[1].startswith('subscription /x: ') and lines[1].endswith('/3 publishers')
    assert waiting_for(listener, {}) == []  # nothing expected: nothing to wait for


def test_service_answers_with_the_graph_it_is_given(graph):
    executor, _, _, harness = graph
    client = harness.create_client(Ready, 'listener/ready')
    assert client.wait_for_service(timeout_sec=10.0)
    request = Ready.Request(topics=['/x'], publishers=[5], subscriptions=[1])
    future = client.call_async(request)
    executor.spin_until_future_complete(future, timeout_sec=10.0)
    answer = future.result()
    assert not answer.ready
    assert answer.waiting[0].startswith('subscription /x: ')
    assert list(answer.subscribed) == ['/x'] and list(answer.published) == ['/y']


def test_wait_until_ready_returns_once_matched(graph):
    executor, _, _, harness = graph
    result = wait_until_ready(harness, ['talker', 'listener'],
                              lambda t: executor.spin_once(timeout_sec=t), timeout=20.0)
    assert result['graph'] == {'/x': (1, 1), '/y': (1, 0)}
    assert result['rounds'] >= 2  # the endpoints first, then the graph of the answers


def test_wait_until_ready_times_out_naming_who_is_not_ready(graph):
    executor, _, _, harness = graph
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    with pytest.raises(ReadinessError, match=r'listener: subscription /x: 1/2 publishers'):
        wait_until_ready(harness, ['talker', 'listener'], spin, timeout=2.0,
                         require={'/x': (2, 1)})
    with pytest.raises(ReadinessError, match=r'nobody: no ~/ready service found'):
        wait_until_ready(harness, ['talker', 'nobody'], spin, timeout=1.0)


def test_check_is_called_and_may_stop_the_wait(graph):
    executor, _, _, harness = graph

    def check():
        raise RuntimeError('a process died')
    with pytest.raises(RuntimeError, match='a process died'):
        wait_until_ready(harness, ['talker'], lambda t: executor.spin_once(timeout_sec=t),
                         timeout=5.0, check=check)
