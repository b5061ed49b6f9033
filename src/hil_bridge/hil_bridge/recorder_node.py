"""``recorder`` node: rosbag2 (MCAP) recording of the loop's topics and of every node's parameters.

Raw subscriptions (``create_subscription(..., raw=True)``) hand over the CDR bytes, which the
:class:`hil_bridge.recorder.BagRecorder` queues for its writer thread: the callback neither
deserializes nor touches the disk. In the loop's own process the stamped topics are served in
process (:mod:`haptic_common.intra`): the callback gets the message object and its stamp when it
is published, and the writer thread serializes it (:meth:`~hil_bridge.recorder.BagRecorder.
put_message`, with the serializers :mod:`hil_bridge.cdr` generates; rclpy's for the rest). Bag
timestamps are the messages' header stamps (the sample time t_k in lockstep) for the stamped
types of the loop, else the node's clock at reception.

Parameters of every node in the graph are stored with the bag, in two forms:

* topic ``~/parameters`` (``/recorder/parameters`` without a namespace;
  rcl_interfaces/msg/ParameterEvent): one message per node with
  all its parameters in ``new_parameters``, written when the node is first seen;
  ``/parameter_events`` is recorded too, so later changes are in the bag;
* the bag's ``custom_data['parameters']``: a ROS 2 params file (``/node: {ros__parameters: ...}``)
  of the last known values, usable with ``--params-file`` to run the experiment again.

Under a namespace (``-r __ns:=/arm1``) the relative topic names of ``topics`` resolve in it and
the bag holds the resolved names (``/arm1/joint_states``); the parameters are those of the nodes
in the recorder's namespace and below (every node without a namespace).

On SIGINT and SIGTERM the queue is written out and ``metadata.yaml`` closed (``on_shutdown``).
"""

from __future__ import annotations

import datetime
import importlib
from pathlib import Path

import yaml
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from haptic_common import intra
from haptic_common.readiness import add_ready_service
from haptic_common.ros_params import NodeParameters
from haptic_common.ros_util import refuse_unnamed_parameters, run_node
from hil_bridge.params import RECORDER
from hil_bridge.recorder import (
    DEFAULT_TOPICS,
    STAMPED_TYPES,
    BagRecorder,
    RecordingError,
    cdr_stamp_ns,
    haptic_typestore,
    parameter_event_cdr,
)

__all__ = ['RecorderNode', 'main', 'PARAMETERS_TOPIC']

# The bag topic of the parameter snapshots (``~/parameters`` of the recorder without namespace).
PARAMETERS_TOPIC = '/recorder/parameters'
PARAMETER_EVENTS = '/parameter_events'
# Service call timeout of a parameter snapshot before the node is asked again [s].
SNAPSHOT_TIMEOUT_S = 5.0


def _message_class(msgtype: str):
    package, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def _type_name(types: list[str]) -> str:
    return types[0] if types else ''


class RecorderNode(Node):
    """Records the configured topics to a rosbag2 bag (module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder', **kwargs)
        refuse_unnamed_parameters(self)
        add_ready_service(self, extra=self._ready_extra)  # ~/ready: haptic_common.readiness
        stamp = datetime.datetime.now().strftime('%Y%m%d_%H%M%S')
        self.params = NodeParameters(
            self, RECORDER, defaults={'output': f'recording_{stamp}'},
            immediate=('discovery_period',), on_immediate=self._on_discovery_period)
        self.topic_names = [str(t) for t in self.params['topics']]
        # Resolved (fully qualified) names: the graph's topics and the bag's.
        self.resolved_topics = [self.resolve_topic_name(t) for t in self.topic_names]
        self._types = {self.resolve_topic_name(t): typ for t, typ in DEFAULT_TOPICS.items()}
        self.parameters_topic = self.resolve_topic_name('~/parameters')
        self.output = str(self.params['output'])
        storage = str(self.params['storage'])
        queue_size = int(self.params['queue_size'])
        self.depth = int(self.params['subscription_depth'])
        self.discovery_period = float(self.params['discovery_period'])

        self.typestore = haptic_typestore()
        self.bag = BagRecorder(self.output, {}, self.typestore, queue_size, storage,
                               serializer=serialize_message, generated_cdr=True)
        self._failure_logged = False
        self.bag.open()
        self.bag.add_topic(self.parameters_topic, 'rcl_interfaces/msg/ParameterEvent')
        self.parameters: dict[str, dict] = {}
        self._snapshot_pending: dict[str, float] = {}
        self._snapshot_unwritten: set[str] = set()
        self._recording: dict[str, object] = {}
        self._last_dropped = 0
        self.incompatible_qos: dict[str, int] = {}
        for topic in self.resolved_topics:
            msgtype = self._types.get(topic)
            if msgtype is not None:
                self._subscribe(topic, msgtype)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(self.discovery_period, self.discover, clock=steady)
        self.get_logger().info(
            f'recording {len(self.topic_names)} topics to {Path(self.output).resolve()}'
        )

    def _ready_extra(self, expected: dict) -> list[str]:
        """~/ready: every configured topic that has publishers in the graph is subscribed."""
        return [f'topic {t}: not subscribed yet ({expected[t][0]} publishers)'
                for t in self.resolved_topics
                if expected.get(t, (0, 0))[0] and t not in self._recording]

    def _on_discovery_period(self, changes: dict) -> None:
        self.discovery_period = float(changes['discovery_period'])
        self.destroy_timer(self._timer)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(self.discovery_period, self.discover, clock=steady)

    def _subscribe(self, topic: str, msgtype: str) -> None:
        if topic in self._recording:
            return
        try:
            cls = _message_class(msgtype)
        except (ImportError, AttributeError, ValueError) as exc:
            self.get_logger().error(f'cannot record {topic}: type {msgtype} not importable: {exc}')
            return
        if msgtype not in self.typestore.fielddefs:
            self._register_package_types(msgtype)
        try:
            self.bag.add_topic(topic, msgtype)
        except RecordingError as exc:
            self.get_logger().error(str(exc))
            return
        stamped = msgtype in STAMPED_TYPES
        put = self.bag.put
        clock = self.get_clock()

        if stamped:
            put_message = self.bag.put_message

            def callback(data: bytes, topic: str = topic) -> None:
                put(topic, cdr_stamp_ns(data), data)

            def handed(msg, stamp_ns: int, topic: str = topic) -> None:
                # handed over in process at its publication (haptic_common.intra): serialized
                # at once (the bag's generated serializers), its bytes queued for the writer
                put_message(topic, stamp_ns, msg)

        else:

            def callback(data: bytes, topic: str = topic) -> None:
                put(topic, clock.now().nanoseconds, data)

        if topic == PARAMETER_EVENTS:
            raw_callback = callback

            def callback(data: bytes) -> None:
                raw_callback(data)
                self._on_parameter_event(deserialize_message(data, ParameterEvent))

        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.depth,
            reliability=ReliabilityPolicy.RELIABLE,
        )
        events = SubscriptionEventCallbacks(
            incompatible_qos=lambda _status, topic=topic: self._on_incompatible(topic)
        )
        if stamped:
            self._recording[topic] = intra.create_subscription(
                self, cls, topic, callback, qos, raw=True, handed=handed, at_publication=True,
                event_callbacks=events)
        else:
            self._recording[topic] = self.create_subscription(
                cls, topic, callback, qos, raw=True, event_callbacks=events)

    def _on_incompatible(self, topic: str) -> None:
        self.incompatible_qos[topic] = self.incompatible_qos.get(topic, 0) + 1
        self.get_logger().warning(
            f'{topic}: a publisher offers an incompatible QoS (best effort?); not recorded'
        )

    def _register_package_types(self, msgtype: str) -> None:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
        from rosbags.typesys import get_types_from_msg

        package = msgtype.split('/')[0]
        try:
            folder = Path(get_package_share_directory(package)) / 'msg'
        except PackageNotFoundError:
            return
        types: dict = {}
        for path in sorted(folder.glob('*.msg')):
            types.update(get_types_from_msg(path.read_text(), f'{package}/msg/{path.stem}'))
        self.typestore.register(types)

    def discover(self) -> None:
        """Subscribe to configured topics that appeared; snapshot the parameters of new nodes."""
        missing = [t for t in self.resolved_topics if t not in self._recording]
        if missing:
            for name, types in self.get_topic_names_and_types():
                if name in missing and _type_name(types):
                    self._subscribe(name, _type_name(types))
        self.request_snapshots()
        if self.bag.failed and not self._failure_logged:
            self._failure_logged = True
            self.get_logger().error(
                f'recording stopped, {self.bag.failed}; the loop goes on unrecorded (messages '
                'counted as dropped)')
        dropped = self.bag.stats()['total_dropped']
        if dropped > self._last_dropped and not self.bag.failed:
            self.get_logger().warning(
                f'{dropped - self._last_dropped} messages dropped (queue full); '
                f'{dropped} in total'
            )
            self._last_dropped = dropped

    def request_snapshots(self) -> list[str]:
        """Ask every node not yet snapshotted for its parameters; returns the nodes asked."""
        now = self.get_clock().now().nanoseconds
        steady = Clock(clock_type=ClockType.STEADY_TIME).now().nanoseconds * 1e-9
        asked = []
        for name, namespace in self.get_node_names_and_namespaces():
            if not self._in_namespace(namespace):
                continue
            full = (namespace.rstrip('/') + '/' + name) if namespace != '/' else '/' + name
            if full == self.get_fully_qualified_name():
                if full not in self.parameters:
                    self._store_snapshot(full, self._own_parameters(), now)
                continue
            if full in self.parameters:
                continue
            started = self._snapshot_pending.get(full)
            if started is not None and steady - started < SNAPSHOT_TIMEOUT_S:
                continue
            client = self.create_client(ListParameters, f'{full}/list_parameters')
            if not client.service_is_ready():
                self.destroy_client(client)
                continue
            self._snapshot_pending[full] = steady
            future = client.call_async(ListParameters.Request())
            future.add_done_callback(
                lambda f, full=full, client=client: self._on_list(full, client, f)
            )
            asked.append(full)
        return asked

    def _in_namespace(self, namespace: str) -> bool:
        """True for the recorder's namespace and those below it (every one under ``/``)."""
        own = self.get_namespace().rstrip('/')
        return namespace == (own or '/') or namespace.startswith(own + '/')

    def _own_parameters(self) -> dict:
        return {name: self.get_parameter(name).value for name in sorted(self._parameters)}

    def _on_list(self, full: str, list_client, future) -> None:
        self.destroy_client(list_client)
        result = future.result()
        if result is None:
            self._snapshot_pending.pop(full, None)
            return
        names = list(result.result.names)
        client = self.create_client(GetParameters, f'{full}/get_parameters')
        request = GetParameters.Request(names=names)
        get = client.call_async(request)
        get.add_done_callback(
            lambda f, full=full, names=names, client=client: self._on_get(full, names, client, f)
        )

    def _on_get(self, full: str, names: list[str], client, future) -> None:
        result = future.result()
        values = list(result.values) if result is not None else []
        if len(values) != len(names) and len(names) > 1:
            # A node answers nothing when one value cannot be sent: ask name by name.
            self._get_one_by_one(full, names, client)
            return
        self.destroy_client(client)
        self._snapshot_pending.pop(full, None)
        pairs = zip(names, values, strict=False)
        self._store_snapshot(full, {n: parameter_value_to_python(v) for n, v in pairs},
                             self.get_clock().now().nanoseconds)

    def _get_one_by_one(self, full: str, names: list[str], client) -> None:
        # A parameter declared without a value makes the node answer nothing for it: the values
        # arrive in the snapshot as they come, and its message is written when the last answer
        # is there or, at the latest, when the bag closes. One request at a time.
        collected: dict = {}
        self.parameters[full] = collected
        self._snapshot_unwritten.add(full)
        self._snapshot_pending.pop(full, None)
        queue = list(names)

        def ask_next() -> None:
            if not queue:
                self.destroy_client(client)
                self._store_snapshot(full, collected, self.get_clock().now().nanoseconds)
                return
            name = queue.pop(0)
            fut = client.call_async(GetParameters.Request(names=[name]))
            fut.add_done_callback(lambda f, name=name: done(name, f))

        def done(name: str, f) -> None:
            res = f.result()
            if res is not None and len(res.values) == 1:
                collected[name] = _jsonable(parameter_value_to_python(res.values[0]))
            ask_next()

        ask_next()

    def _store_snapshot(self, full: str, values: dict, stamp_ns: int) -> None:
        self._snapshot_unwritten.discard(full)
        self.parameters[full] = _jsonable(dict(sorted(values.items())))
        data = parameter_event_cdr(self.typestore, full, stamp_ns, self.parameters[full])
        self.bag.put(self.parameters_topic, int(stamp_ns), data)

    def _on_parameter_event(self, event: ParameterEvent) -> None:
        values = self.parameters.get(event.node)
        if values is None:
            return
        for param in list(event.new_parameters) + list(event.changed_parameters):
            values[param.name] = _jsonable(parameter_value_to_python(param.value))
        for param in event.deleted_parameters:
            values.pop(param.name, None)

    def snapshot_complete(self, nodes: list[str] | None = None) -> bool:
        """True when the parameters of ``nodes`` (default: the namespace's nodes) are stored.

        The namespace's nodes: those of the recorder's namespace and below.
        """
        if nodes is None:
            nodes = [
                (ns.rstrip('/') + '/' + n) if ns != '/' else '/' + n
                for n, ns in self.get_node_names_and_namespaces() if self._in_namespace(ns)
            ]
        return all(n in self.parameters for n in nodes)

    def params_yaml(self) -> str:
        """The stored parameters as a ROS 2 params file."""
        tree = {}
        for full, values in sorted(self.parameters.items()):
            tree[full] = {'ros__parameters': _jsonable(values)}
        return yaml.safe_dump(tree, sort_keys=True, default_flow_style=False)

    def close_bag(self) -> dict:
        """Write out the queue, the parameters metadata and ``metadata.yaml``; idempotent."""
        if self.bag.closed:
            return self.bag.stats()
        now = self.get_clock().now().nanoseconds
        for full in sorted(self._snapshot_unwritten):
            self._store_snapshot(full, dict(self.parameters[full]), now)
        self.bag.set_custom_data('parameters', self.params_yaml())
        self.bag.set_custom_data(
            'recorder_incompatible_qos', yaml.safe_dump(self.incompatible_qos)
        )
        stats = self.bag.close()
        self.get_logger().info(
            f"bag {self.output} closed: {stats['total_written']} messages written, "
            f"{stats['total_dropped']} dropped"
        )
        return stats

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        self.close_bag()
        super().destroy_node()


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, 'tolist'):
        return value.tolist()
    return value


def main(args=None) -> None:
    """Run the recorder until SIGINT/SIGTERM, then close the bag."""
    run_node(RecorderNode, args, on_shutdown=lambda node: node.close_bag())


if __name__ == '__main__':
    main()
