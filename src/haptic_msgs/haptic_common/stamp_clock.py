"""A loop node's simulated clock in a process of its own, set from its ``joint_states`` stamps.

In lockstep every node runs on ``use_sim_time``, and the device publishes ``/clock`` of sample k
before the sample's messages. When the nodes share a process, :mod:`haptic_common.shared_clock`
sets their clocks directly. With one process per node the same idea takes the stamp of the
sample itself: every loop node already subscribes to ``joint_states``, whose stamp is the sample
time t_k (the device's clock), so :func:`attach_stamp_clock` sets the node's ROS clock to that
stamp right before the node's own ``joint_states`` callback runs, and removes the node's
``/clock`` subscription. Per sample that saves one ``/clock`` delivery to each loop node (a wake-up
of its process and of its DDS threads): 0.25 to 0.8 ms of the graph's 5.6 to 6.1 ms of CPU per
sample as processes on the development machine (docs/speed.md).

What a node reads is the time of the newest sample it received, the same as over ``/clock``
when its computation for sample k runs (every loop node computes only once the sample's
``joint_states`` arrived, with its other inputs of the same stamp). Over ``/clock`` in another
process the order of ``/clock`` and ``joint_states`` is not fixed (two writers), so a node could
read t_(k-1) there; here it always reads t_k, as in one process. The clock never goes back (a
stamp older than the last set is ignored).

``/clock`` is still published while someone subscribes to it (the recorder, ``ros2 topic echo``).
A node whose ``use_sim_time`` is switched off and on again subscribes to ``/clock`` again (rclpy's
``TimeSource``); it then gets the same time both ways. ``HAPTIC_STAMP_CLOCK=0`` turns this off
for the node processes started after (every node's clock over ``/clock``).
"""

from __future__ import annotations

import os

from rclpy.node import Node

from haptic_common.ros_util import stamp_to_ns
from haptic_common.shared_clock import set_sim_time, take_sim_time_source
from haptic_common.timing import cdr_stamp_ns

__all__ = ['STAMP_CLOCK_ENV', 'attach_stamp_clock', 'stamp_clock_enabled']

STAMP_CLOCK_ENV = 'HAPTIC_STAMP_CLOCK'


def stamp_clock_enabled() -> bool:
    """False when ``$HAPTIC_STAMP_CLOCK`` is ``0`` (or ``false``/``off``/``no``)."""
    return os.environ.get(STAMP_CLOCK_ENV, '1').strip().lower() not in ('0', 'false', 'off', 'no')


def attach_stamp_clock(node: Node, topic: str = 'joint_states') -> bool:
    """Drive ``node``'s sim-time clock from its ``topic`` subscription's stamps (module docstring).

    Applies when the node uses sim time and has a subscription on ``topic`` (raw or not); the
    node's ``/clock`` subscription is then removed. True if attached.
    """
    if not getattr(getattr(node, '_time_source', None), 'ros_time_is_active', False):
        return False
    name = node.resolve_topic_name(topic)
    subs = [s for s in node.subscriptions if s.topic_name == name]
    if not subs:
        return False
    sources = [take_sim_time_source(node)]
    last = [-1]

    def set_clock(ns: int) -> None:
        if ns <= last[0]:
            return
        last[0] = ns
        set_sim_time(sources, ns)

    for sub in subs:
        sub.callback = _wrapped(sub.callback, set_clock, bool(getattr(sub, 'raw', False)))
    return True


def _wrapped(callback, set_clock, raw: bool):
    if raw:
        def on_raw(data):
            set_clock(cdr_stamp_ns(data))
            return callback(data)
        return on_raw

    def on_msg(msg):
        set_clock(stamp_to_ns(msg.header.stamp))
        return callback(msg)
    return on_msg
