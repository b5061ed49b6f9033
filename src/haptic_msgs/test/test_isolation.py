"""Graphs kept apart: leased domains, discovery off for in-process graphs, child environments."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Int32

from haptic_common import isolation
from haptic_common.isolation import (
    IsolationError,
    init_context,
    isolated_context,
    process_environ,
    reserve_domain,
)


def test_leases_are_exclusive_and_released(tmp_path, monkeypatch):
    monkeypatch.setattr(isolation, 'LEASED_DOMAINS', range(5, 7))
    a = reserve_domain(tmp_path)
    b = reserve_domain(tmp_path)
    assert {a.domain_id, b.domain_id} == {5, 6}
    with pytest.raises(IsolationError, match='every ROS domain id 5..6 is leased'):
        reserve_domain(tmp_path)
    a.close()
    with reserve_domain(tmp_path) as c:
        assert c.domain_id == a.domain_id
    b.close()


def test_a_lease_held_by_another_process_is_not_given_out(tmp_path, monkeypatch):
    monkeypatch.setattr(isolation, 'LEASED_DOMAINS', range(9, 10))
    holder = subprocess.Popen(
        [sys.executable, '-c',
         'import sys, time\n'
         'from haptic_common import isolation\n'
         'isolation.LEASED_DOMAINS = range(9, 10)\n'
         f'lease = isolation.reserve_domain({str(tmp_path)!r})\n'
         'print(lease.domain_id, flush=True)\n'
         'time.sleep(30)\n'],
        stdout=subprocess.PIPE, text=True,
    )
    try:
        assert holder.stdout.readline().strip() == '9'
        with pytest.raises(IsolationError):
            reserve_domain(tmp_path)
    finally:
        holder.kill()
        holder.wait()
    # The OS releases the lock with the process.
    with reserve_domain(tmp_path) as lease:
        assert lease.domain_id == 9


def _exchange(contexts, publisher_ctx, value, seconds=1.5):
    """Publish ``value`` from a node in ``publisher_ctx``; what each context's listener got."""
    got = [set() for _ in contexts]
    executors, nodes = [], []
    for ctx, received in zip(contexts, got, strict=True):
        node = rclpy.create_node(f'listener_{len(nodes)}', context=ctx)
        node.create_subscription(Int32, 'isolation_probe',
                                 lambda m, into=received: into.add(m.data), 10)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        executors.append(ex)
        nodes.append(node)
    talker = rclpy.create_node('talker', context=publisher_ctx)
    pub = talker.create_publisher(Int32, 'isolation_probe', 10)
    executors[contexts.index(publisher_ctx)].add_node(talker)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pub.publish(Int32(data=value))
        for ex in executors:
            ex.spin_once(timeout_sec=0.01)
    for ex in executors:
        ex.shutdown()
    for node in [*nodes, talker]:
        node.destroy_node()
    return got


def test_isolated_contexts_hear_only_their_own_nodes():
    # Both contexts on the same domain, which would normally make them one graph.
    with isolated_context(domain_id=42) as a, isolated_context(domain_id=42) as b:
        got_a, got_b = _exchange([a, b], a, 7)
    assert got_a == {7}
    assert got_b == set()


def test_localhost_contexts_on_one_domain_do_hear_each_other():
    # The control experiment: without isolation the second context hears the first.
    with isolated_context(domain_id=43, discovery='LOCALHOST') as a, \
            isolated_context(domain_id=43, discovery='localhost') as b:
        got_a, got_b = _exchange([a, b], a, 3, seconds=3.0)
    assert got_a == {3}
    assert got_b == {3}


def test_init_context_refuses_an_unknown_range_and_restores_the_environment(monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    with pytest.raises(IsolationError, match='OFF, LOCALHOST, SUBNET, SYSTEM_DEFAULT'):
        init_context(discovery='everywhere')
    ctx = init_context(domain_id=44)
    try:
        assert ctx.get_domain_id() == 44
    finally:
        rclpy.shutdown(context=ctx)
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'


@pytest.mark.parametrize('given, expected', [
    (None, 'LOCALHOST'), ('OFF', 'LOCALHOST'), ('bogus', 'LOCALHOST'), ('SUBNET', 'SUBNET'),
    ('localhost', 'LOCALHOST'),
])
def test_process_environ(given, expected):
    base = {'PATH': '/bin', 'ROS_DOMAIN_ID': '0'}
    if given is not None:
        base['ROS_AUTOMATIC_DISCOVERY_RANGE'] = given
    env = process_environ(17, base)
    assert env['ROS_DOMAIN_ID'] == '17'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == expected
    assert env['PATH'] == '/bin'
    assert base['ROS_DOMAIN_ID'] == '0'  # the caller's mapping is not changed
