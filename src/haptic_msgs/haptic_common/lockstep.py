"""In-process lockstep graphs for tests and experiments.

A :class:`LockstepGraph` holds nodes that share one private rclpy context, spins them with
``rclpy.experimental.EventsExecutor`` (``SingleThreadedExecutor`` where that is not available),
waits until every subscription of the graph is matched with the graph's publishers of its topic and
vice versa, starts the device, and spins until the device has published a given number of samples.
The device (``haptic_device``) holds at that sample, so that every node has processed it when
:meth:`LockstepGraph.run` returns and a later :meth:`LockstepGraph.run` goes on exactly where it
stopped (the results do not depend on how a run is cut into pieces). Messages of any topic can be
recorded with :meth:`LockstepGraph.probe`.

Namespaces: the graph's nodes may live in a namespace (``namespace=`` of each node, or
``cli_args=['--ros-args', '-r', '__ns:=/arm1']``). The probe node is created in the graph's
namespace (by default the first node's), so a relative topic (``graph.probe('joint_states', ...)``)
is the graph's own and an absolute one (``'/joint_states'``) is exactly that name. Several graphs
may share one context; matching counts only the endpoints of this graph's nodes, and ``/clock``
(global, ROS convention) is not needed by a graph whose clocks are shared (``share_clock``).

Usage::

    import rclpy
    from haptic_device_sim.device_node import DeviceNode
    from haptic_common.lockstep import LockstepGraph
    from haptic_common.ros_util import load_params_file
    from sensor_msgs.msg import JointState

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        params = load_params_file(device_yaml, 'haptic_device')
        device = DeviceNode(context=ctx, parameter_overrides=params)
        controller = MyControllerNode(context=ctx, parameter_overrides=[...use_sim_time...])
        with LockstepGraph([device, controller], context=ctx) as graph:
            states = graph.probe('/joint_states', JointState)    # list of (stamp_ns, msg)
            graph.wait_for_matched(timeout=10.0)                 # raises LockstepError on timeout
            graph.run(2000, timeout=60.0)                        # starts the device, 2000 samples
            graph.run(1000)                                      # 1000 more, same as one run(3000)
    finally:
        device.destroy_node(); controller.destroy_node()
        rclpy.shutdown(context=ctx)
"""

from __future__ import annotations

import gc
import time
from collections import Counter
from collections.abc import Iterable
from typing import Any, Protocol, runtime_checkable

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from haptic_common import intra
from haptic_common.ros_util import stamp_to_ns
from haptic_common.shared_clock import SharedSimClock

__all__ = ['LockstepDevice', 'LockstepError', 'LockstepGraph', 'LockstepHold', 'message_stamp_ns']

# Topics every node has, which no node of the loop needs matched.
IGNORED_TOPICS = frozenset({'/rosout', '/parameter_events'})
# After the device holds, wait at most this long for the command of the held sample [s].
DRAIN_TIMEOUT_S = 0.5
# Then keep spinning this long so that recorders get the last messages [s].
SETTLE_S = 0.02
SPIN_TIMEOUT_S = 0.01

try:
    from rclpy.experimental import EventsExecutor
except ImportError:  # pragma: no cover - older rclpy
    EventsExecutor = None


class LockstepError(ValueError):
    """The graph could not be matched or did not advance in time."""


def message_stamp_ns(msg: Any) -> int:
    """Stamp [ns] of a message with a ``header`` (or of a rosgraph_msgs/Clock); -1 otherwise."""
    header = getattr(msg, 'header', None)
    if header is not None:
        return stamp_to_ns(header.stamp)
    clock = getattr(msg, 'clock', None)
    if clock is not None:
        return stamp_to_ns(clock)
    return -1


@runtime_checkable
class LockstepDevice(Protocol):
    """What :class:`LockstepGraph` needs of the graph's device: start, hold at a sample, go on.

    The simulator's ``DeviceNode`` and the rig's ``UdpRigNode`` are such devices.

    Attributes:
        started: the device has published its first sample.
        k: index of the last sample published (1 = the first).
        pause_at: the sample to hold at (None: no hold); the device publishes no sample after it.
    """

    started: bool
    k: int
    pause_at: int | None

    def start(self) -> bool:
        """Publish sample 1 and begin; False if already started."""

    def resume(self, pause_at: int | None = None) -> None:
        """Go on up to sample ``pause_at`` (None: without end), handling a held command."""

    @property
    def pending_command(self) -> bool:
        """True when the command of the held sample arrived during the hold."""


# Graphs open in this process that keep the objects of their start out of the cyclic garbage
# collector (gc.freeze), as the node processes and the workstation do: a full collection scans
# the whole heap, which in a process that built several graphs (a test session, a benchmark, a
# sweep worker) took 100-150 ms, the loop stopped meanwhile. The last graph closed unfreezes
# them (they are collected again from then on).
_freezing_graphs = 0


class LockstepHold:
    """The hold at a sample that every :class:`LockstepDevice` shares (a mixin, before Node)."""

    k: int
    pause_at: int | None

    @property
    def paused(self) -> bool:
        """True while the loop holds at sample ``pause_at`` (see ``resume``)."""
        return self.pause_at is not None and self.k >= self.pause_at


class LockstepGraph:
    """Nodes of one in-process graph, spun together (module docstring).

    Args:
        nodes: the nodes; one of them must be the device
            (:class:`haptic_device_sim.device_node.DeviceNode`) unless only spinning is needed.
        context: the rclpy context the nodes were created in (default: the first node's).
        events_executor: use the EventsExecutor when available (else SingleThreadedExecutor).
        share_clock: set the sim-time clocks of the nodes from the device directly instead of
            over ``/clock`` (:mod:`haptic_common.shared_clock`; same times, fewer deliveries).
        namespace: namespace of the probe node, in which relative probe topics resolve
            (default: the first node's namespace, ``/`` without nodes).
    """

    def __init__(
        self,
        nodes: Iterable[Node] = (),
        context: Context | None = None,
        events_executor: bool = True,
        share_clock: bool = True,
        namespace: str | None = None,
    ) -> None:
        self.nodes: list[Node] = []
        nodes = list(nodes)
        if namespace is None:
            namespace = nodes[0].get_namespace() if nodes else '/'
        self.namespace = namespace
        self.context = context if context is not None else (
            nodes[0].context if nodes else rclpy.get_default_context()
        )
        if events_executor and EventsExecutor is not None:
            self.executor = EventsExecutor(context=self.context)
        else:
            self.executor = SingleThreadedExecutor(context=self.context)
        self._probe_node: Node | None = None
        # The nodes' simulated clocks are set by the device directly, not over /clock.
        self.sim_clock = SharedSimClock() if share_clock else None
        self._probes: dict[tuple[str, type], list[tuple[int, Any]]] = {}
        for node in nodes:
            self.add(node)
        global _freezing_graphs
        _freezing_graphs += 1
        self._freezing = True
        gc.freeze()

    # --- composition -----------------------------------------------------------------------------
    def add(self, node: Node) -> Node:
        """Add a node (created in this graph's context) and return it."""
        if node.context is not self.context:
            raise LockstepError(f'node {node.get_name()} is not in the graph context')
        self.nodes.append(node)
        self.executor.add_node(node)
        if self.sim_clock is not None:
            self.sim_clock.attach(node)
            listeners = getattr(node, 'clock_listeners', None)
            if listeners is not None and self.sim_clock not in listeners:
                listeners.append(self.sim_clock)
        return node

    @property
    def device(self) -> LockstepDevice:
        """The device node of the graph: the first node that is a :class:`LockstepDevice`."""
        for node in self.nodes:
            if isinstance(node, LockstepDevice):
                return node
        raise LockstepError('the graph has no device node (DeviceNode or UdpRigNode)')

    def probe(self, topic: str, msg_type: type) -> list[tuple[int, Any]]:
        """Record every message of ``topic``: returns the list ``[(stamp_ns, msg), ...]`` it fills.

        A relative ``topic`` resolves in the graph's :attr:`namespace`. Call before
        :meth:`wait_for_matched`. The same (topic, type) gives the same list.
        """
        key = (topic, msg_type)
        if key in self._probes:
            return self._probes[key]
        if self._probe_node is None:
            self._probe_node = rclpy.create_node('lockstep_probe', context=self.context,
                                                 namespace=self.namespace)
            self.executor.add_node(self._probe_node)
        records: list[tuple[int, Any]] = []

        def record(msg: Any) -> None:
            records.append((message_stamp_ns(msg), msg))

        intra.create_subscription(self._probe_node, msg_type, topic, record, 100)
        self._probes[key] = records
        return records

    def _all_nodes(self) -> list[Node]:
        return self.nodes + ([self._probe_node] if self._probe_node is not None else [])

    # --- matching --------------------------------------------------------------------------------
    def unmatched(self) -> list[str]:
        """Descriptions of the endpoints that do not yet see all their peers in the graph."""
        pubs, subs = Counter(), Counter()
        nodes = self._all_nodes()
        for node in nodes:
            for p in node.publishers:
                pubs[p.topic_name] += 1
            for s in node.subscriptions:
                subs[s.topic_name] += 1
        missing = []
        for node in nodes:
            # Each endpoint must see as many peers as the graph has on the other side.
            sides = (('publisher', node.publishers, 'get_subscription_count', subs,
                      'subscriptions'),
                     ('subscription', node.subscriptions, 'get_publisher_count', pubs,
                      'publishers'))
            for kind, endpoints, count, peers, peer_kind in sides:
                for endpoint in endpoints:
                    topic = endpoint.topic_name
                    if topic in IGNORED_TOPICS:
                        continue
                    have = getattr(endpoint, count)()
                    if have < peers[topic]:
                        missing.append(f'{node.get_name()} {kind} {topic}: '
                                       f'{have}/{peers[topic]} {peer_kind}')
        return missing

    def wait_for_matched(self, timeout: float = 10.0) -> None:
        """Spin until every endpoint sees all its peers of the graph.

        Raises:
            LockstepError: after ``timeout`` [s], naming what is still unmatched.
        """
        deadline = time.monotonic() + timeout
        while True:
            missing = self.unmatched()
            if not missing:
                return
            if time.monotonic() > deadline:
                raise LockstepError(f'not matched after {timeout} s: ' + '; '.join(missing))
            self.executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)

    # --- running ---------------------------------------------------------------------------------
    def start(self) -> None:
        """Start the device (publishes sample 1); nothing if it has started already."""
        gc.freeze()  # the probes and what was made since the graph was built (nothing scanned)
        self.device.start()

    def spin_for(self, seconds: float) -> None:
        """Spin the graph for ``seconds`` of wall-clock time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)

    def run(self, n_samples: int, timeout: float = 60.0) -> int:
        """Spin until the device has published ``n_samples`` more samples, then hold there.

        Starts the device if needed (sample 1 counts as one of the ``n_samples``). On return the
        device holds at its last sample and every node has processed it.

        Returns:
            The index of the device's last published sample.

        Raises:
            LockstepError: when the samples are not reached within ``timeout`` wall seconds.
        """
        device = self.device
        if n_samples < 1:
            raise LockstepError(f'n_samples must be >= 1, got {n_samples}')
        start_k = device.k if device.started else 0
        target = start_k + n_samples
        gc.freeze()
        device.pause_at = target
        if not device.started:
            device.start()
        else:
            device.resume(pause_at=target)
        deadline = time.monotonic() + timeout
        spin = self.executor.spin_once
        while device.k < target:
            if time.monotonic() > deadline:
                raise LockstepError(
                    f'device at sample {device.k} after {timeout} s, expected {target}'
                )
            spin(timeout_sec=SPIN_TIMEOUT_S)
        drain_end = time.monotonic() + DRAIN_TIMEOUT_S
        while not device.pending_command and time.monotonic() < drain_end:
            spin(timeout_sec=SPIN_TIMEOUT_S)
        self.spin_for(SETTLE_S)
        return device.k

    # --- teardown --------------------------------------------------------------------------------
    def close(self, destroy_nodes: bool = False) -> None:
        """Shut the executor down and destroy the probe node (and the graph's nodes if asked)."""
        for node in self._all_nodes():
            self.executor.remove_node(node)
            listeners = getattr(node, 'clock_listeners', None)
            if listeners is not None and self.sim_clock in listeners:
                listeners.remove(self.sim_clock)
        if self._probe_node is not None:
            self._probe_node.destroy_node()
            self._probe_node = None
        if destroy_nodes:
            for node in self.nodes:
                node.destroy_node()
            self.nodes = []
        self.executor.shutdown()
        global _freezing_graphs
        if self._freezing:
            self._freezing = False
            _freezing_graphs -= 1
            if _freezing_graphs == 0:
                gc.unfreeze()

    def __enter__(self) -> LockstepGraph:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
