"""The simulated clock of a lockstep graph in one process, set directly instead of over ``/clock``.

With ``use_sim_time`` every node's ``TimeSource`` subscribes to ``/clock``: in a graph of five
nodes each sample then costs one publication and five deliveries only to move the nodes' clocks.
When the device and its nodes share one process (a :class:`~haptic_common.lockstep.
LockstepGraph`, the ``workstation`` executable), :class:`SharedSimClock` takes the nodes' clock
subscriptions away and sets their ROS clocks to the device's stamp when the device publishes a
sample, in the same order as before (``/clock`` of sample k is published before the sample's
messages), so every node reads the same time at the same point as over ``/clock``. ``/clock`` is
still published when someone else subscribes to it (``ros2 topic echo /clock``, a recorder that
records it): the device publishes only topics that have subscribers.

A node whose ``use_sim_time`` is switched on later subscribes to ``/clock`` again (rclpy's own
``TimeSource``); it then gets the same time both ways.
"""

from __future__ import annotations

from rclpy.clock import ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.time import Time

__all__ = ['SharedSimClock', 'set_sim_time', 'take_sim_time_source']


def take_sim_time_source(node: Node):
    """``node``'s rclpy ``TimeSource`` when it uses sim time, its ``/clock`` subscription removed.

    None when the node does not use sim time (its clock is left as it is). The caller then sets
    the time with :func:`set_sim_time`.
    """
    source = getattr(node, '_time_source', None)
    if source is None or not source.ros_time_is_active:
        return None
    sub = source._clock_sub
    if sub is not None:
        node.destroy_subscription(sub)
        source._clock_sub = None
    return source


def _time(ns: int) -> Time:
    """``Time(nanoseconds=ns)`` (``ns`` an int >= 0) without ``Time.__init__``'s checks.

    A ``Time`` is its time point handle (the only attribute its constructor sets); building the
    handle directly halves the cost of the one ``Time`` per sample.
    """
    t = Time.__new__(Time)
    t._time_handle = _rclpy.rcl_time_point_t(int(ns), ClockType.SYSTEM_TIME)
    return t


def set_sim_time(sources, stamp_ns: int) -> None:
    """Set the clocks of ``sources`` to ``stamp_ns`` [ns], as ``TimeSource.clock_callback``.

    Each clock's handle is called as ``ROSClock.set_ros_time_override`` calls it, without that
    wrapper's type check of the time (made here), which was half the cost per clock.
    """
    t = _time(stamp_ns)
    point = t._time_handle
    for source in sources:
        source._last_time_set = t
        for clock in source._associated_clocks:
            handle = clock.handle
            with handle:
                handle.set_ros_time_override(point)


class SharedSimClock:
    """Sets the ROS clocks of in-process nodes to the device's sample stamp (module docstring)."""

    def __init__(self) -> None:
        self._sources: list = []

    def attach(self, node: Node) -> bool:
        """Drive ``node``'s clock from here if it uses sim time; True if attached."""
        source = getattr(node, '_time_source', None)
        if source is None or source in self._sources:
            return False
        source = take_sim_time_source(node)
        if source is None:
            return False
        self._sources.append(source)
        return True

    def detach_all(self) -> None:
        """Forget every node (their clocks keep the last time set)."""
        self._sources = []

    def __call__(self, stamp_ns: int) -> None:
        """Set every attached clock to ``stamp_ns`` [ns]."""
        if self._sources:
            set_sim_time(self._sources, stamp_ns)
