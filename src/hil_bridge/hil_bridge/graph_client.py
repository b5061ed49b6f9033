"""A client of a running graph without ros2cli: parameters, the start and e-stop services, topics.

Built on rclpy's parameter client (``rclpy.parameter_client.AsyncParameterClient``) and service
clients; used by ``haptic_ctl`` and ``haptic_monitor``. Works with any graph of the workstation's
nodes (the in-process ``workstation``, one process per node, ``udp_rig`` on a rig), through the
nodes' names, services and topics only.

Names are ROS names: a relative node name (``torque_guard``) or topic (``joint_states``) resolves
in the namespace of the client's node (``haptic_ctl --namespace /arm1``), an absolute one
(``/arm1/torque_guard``) is used as it is. Without a namespace every name means what it meant
with absolute names (``torque_guard`` is ``/torque_guard``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import rclpy
import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python

from hil_bridge.errors import SignalLayerError

__all__ = ['DEVICE_NODES', 'GraphClient', 'GraphClientError', 'coerce_value', 'format_value',
           'message_class']

# Nodes that own the loop's clock and answer ~/start, in the order they are looked for.
DEVICE_NODES = ('haptic_device', 'udp_rig')
# Type of every loop node's ~/ready service (haptic_common.readiness).
READY_TYPE = 'haptic_msgs/srv/Ready'
# Default wall time to wait for a node's services [s].
SERVICE_TIMEOUT_S = 5.0

_TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: 'bool', ParameterType.PARAMETER_INTEGER: 'integer',
    ParameterType.PARAMETER_DOUBLE: 'double', ParameterType.PARAMETER_STRING: 'string',
    ParameterType.PARAMETER_BYTE_ARRAY: 'byte array',
    ParameterType.PARAMETER_BOOL_ARRAY: 'bool array',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'integer array',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double array',
    ParameterType.PARAMETER_STRING_ARRAY: 'string array',
}


class GraphClientError(SignalLayerError):
    """A node, service or parameter is not there, or a value cannot be given to it."""


def coerce_value(text: str, current: Any = None) -> Any:
    """The value a command-line string means (YAML, as ``ros2 param set`` reads it).

    When the parameter's current value is a float (or a list of floats), integers are turned
    into floats, so ``K 300`` sets a double parameter as a ROS user means it.

    Raises:
        GraphClientError: the text is not a value a parameter can hold.
    """
    try:
        value = yaml.safe_load(text) if text.strip() else ''
    except yaml.YAMLError as exc:
        raise GraphClientError(f'cannot read {text!r} as a value: {exc}') from None
    if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if (isinstance(current, (list, tuple)) and current and isinstance(current[0], float)
            and isinstance(value, list)):
        value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                 for v in value]
    if value is None or isinstance(value, dict):
        raise GraphClientError(f'{text!r} is not a parameter value (bool, number, string, list)')
    return value


def format_value(value: Any) -> str:
    """A parameter value as one short line."""
    if isinstance(value, float):
        return f'{value:g}'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(format_value(v) for v in value) + ']'
    return str(value)


def message_class(type_name: str):
    """The Python class of a ROS message type ``pkg/msg/Name``."""
    import importlib

    package, _, name = type_name.partition('/msg/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError):
        raise GraphClientError(f'message type {type_name} is not installed') from None


class GraphClient:
    """Parameter and service clients on one rclpy node (``haptic_ctl``'s and the monitor's).

    Args:
        node: the node the clients live on (spun by :meth:`_wait`, or by the caller's executor).
    """

    def __init__(self, node: Node):
        self.node = node
        self._param_clients: dict[str, Any] = {}
        self._service_clients: dict[tuple[str, Any], Any] = {}

    # --- plumbing -------------------------------------------------------------------------------

    def _wait(self, future, timeout: float, what: str):
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=timeout)
        if not future.done():
            raise GraphClientError(f'{what}: no answer within {timeout:g} s')
        if future.exception() is not None:
            raise GraphClientError(f'{what}: {future.exception()}')
        return future.result()

    def _name(self, node: str) -> str:
        """Fully qualified name of ``node``: relative names resolve in the client's namespace."""
        if node.startswith('/'):
            return node
        return self.node.get_namespace().rstrip('/') + '/' + node

    def nodes(self) -> list[str]:
        """Fully qualified names of the nodes discovered so far."""
        names = self.node.get_node_names_and_namespaces()
        return sorted((ns.rstrip('/') + '/' + n) for n, ns in names
                      if (ns.rstrip('/') + '/' + n) != self.node.get_fully_qualified_name())

    def stable_nodes(self, timeout: float = SERVICE_TIMEOUT_S, settle: float = 1.5) -> list[str]:
        """The nodes once discovery has found no new one for ``settle`` seconds (or at timeout)."""
        deadline = time.monotonic() + timeout
        seen = self.nodes()
        quiet_since = time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - quiet_since < settle:
            rclpy.spin_once(self.node, timeout_sec=0.05)
            now = self.nodes()
            if now != seen:
                seen, quiet_since = now, time.monotonic()
        return seen

    def wait_for_nodes(self, names: Sequence[str], timeout: float = SERVICE_TIMEOUT_S) -> bool:
        """True when every node of ``names`` is discovered within ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        want = {self._name(n) for n in names}
        while time.monotonic() < deadline:
            if want <= set(self.nodes()):
                return True
            rclpy.spin_once(self.node, timeout_sec=0.05)
        return False

    def _params(self, node: str, timeout: float):
        from rclpy.parameter_client import AsyncParameterClient

        name = self._name(node)
        client = self._param_clients.get(name)
        if client is None:
            client = self._param_clients[name] = AsyncParameterClient(self.node, name)
        if not client.wait_for_services(timeout_sec=timeout):
            known = ', '.join(self.nodes()) or 'none'
            raise GraphClientError(f'node {name} does not answer parameter requests within '
                                   f'{timeout:g} s (nodes seen: {known})')
        return client

    def _service(self, name: str, srv_type, timeout: float):
        key = (name, srv_type)
        client = self._service_clients.get(key)
        if client is None:
            client = self._service_clients[key] = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise GraphClientError(f'service {name} is not available within {timeout:g} s')
        return client

    # --- parameters -----------------------------------------------------------------------------

    def list_parameters(self, node: str, timeout: float = SERVICE_TIMEOUT_S) -> list[str]:
        """Names of the parameters of ``node``, sorted."""
        client = self._params(node, timeout)
        result = self._wait(client.list_parameters(), timeout, f'list parameters of {node}')
        return sorted(result.result.names)

    def get_parameters(self, node: str, names: Sequence[str],
                       timeout: float = SERVICE_TIMEOUT_S) -> dict[str, Any]:
        """Values of ``names`` of ``node`` (``None`` for a name the node does not have)."""
        client = self._params(node, timeout)
        result = self._wait(client.get_parameters(list(names)), timeout,
                            f'get parameters of {node}')
        out = {}
        for name, value in zip(names, result.values, strict=True):
            out[name] = (None if value.type == ParameterType.PARAMETER_NOT_SET
                         else parameter_value_to_python(value))
        return out

    def describe(self, node: str, name: str, timeout: float = SERVICE_TIMEOUT_S) -> str:
        """Type, read-only flag and description of one parameter."""
        client = self._params(node, timeout)
        result = self._wait(client.describe_parameters([name]), timeout,
                            f'describe {name} of {node}')
        (d,) = result.descriptors
        ro = ', read-only' if d.read_only else ''
        return f'{_TYPE_NAMES.get(d.type, "not set")}{ro}: {d.description}'.rstrip(': ')

    def set_parameter(self, node: str, name: str, value: Any,
                      timeout: float = SERVICE_TIMEOUT_S) -> tuple[bool, str]:
        """Set one parameter; ``(accepted, reason)`` with the node's reason for a refusal.

        ``value`` may be a string (read as YAML, floats where the current value is a float).
        """
        current = self.get_parameters(node, [name], timeout)[name]
        if current is None:
            return False, f'{self._name(node)} has no parameter {name!r}'
        if isinstance(value, str) and not isinstance(current, str):
            value = coerce_value(value, current)
        elif isinstance(current, float) and isinstance(value, int) and not isinstance(value,
                                                                                      bool):
            value = float(value)
        client = self._params(node, timeout)
        result = self._wait(client.set_parameters([Parameter(name, value=value)]), timeout,
                            f'set {name} of {node}')
        (res,) = result.results
        return bool(res.successful), res.reason

    # --- services -------------------------------------------------------------------------------

    def device_node(self, timeout: float = SERVICE_TIMEOUT_S) -> str:
        """The node that owns the loop (``haptic_device`` or ``udp_rig``), waited for.

        One in the client's namespace first; else, without a namespace, one in any namespace.
        """
        deadline = time.monotonic() + timeout
        root = self.node.get_namespace() == '/'
        while True:
            names = set(self.nodes())
            for candidate in DEVICE_NODES:
                if self._name(candidate) in names:
                    return self._name(candidate)
            for candidate in DEVICE_NODES:
                for name in sorted(names):
                    if root and name.rsplit('/', 1)[-1] == candidate:
                        return name
            if time.monotonic() > deadline:
                raise GraphClientError(
                    f'no {" or ".join(DEVICE_NODES)} node within {timeout:g} s (nodes seen: '
                    f'{", ".join(sorted(names)) or "none"})')
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def ready_nodes(self, timeout: float = SERVICE_TIMEOUT_S, settle: float = 1.5) -> list[str]:
        """Nodes of the client's namespace with a ``~/ready`` service.

        Waits until at least one is found and no new one appeared for ``settle`` seconds, or
        ``timeout`` seconds in all.
        """
        namespace = self.node.get_namespace().rstrip('/')

        def owners() -> list[str]:
            found = []
            for name, types in self.node.get_service_names_and_types():
                owner, _, leaf = name.rpartition('/')
                if (leaf == 'ready' and READY_TYPE in types
                        and owner.rpartition('/')[0] == namespace):
                    found.append(owner)
            return sorted(found)

        deadline = time.monotonic() + timeout
        seen, quiet_since = owners(), time.monotonic()
        while time.monotonic() < deadline and not (
                seen and time.monotonic() - quiet_since >= settle):
            rclpy.spin_once(self.node, timeout_sec=0.05)
            now = owners()
            if now != seen:
                seen, quiet_since = now, time.monotonic()
        return seen

    def wait_ready(self, nodes: Sequence[str] | None = None, timeout: float = SERVICE_TIMEOUT_S
                   ) -> dict[str, Any]:
        """Wait until every node (default: every node with ``~/ready``) answers ready.

        Returns the readiness wait's figures (``nodes``, ``rounds``, ``wall_s``, ``graph``).

        Raises:
            GraphClientError: no node has ``~/ready``, or not all are ready within ``timeout``
                (the message names each node that is not and what it waits for).
        """
        from haptic_common.readiness import ReadinessError, wait_until_ready

        t0 = time.monotonic()
        names = [self._name(n) for n in nodes] if nodes else self.ready_nodes(timeout)
        if not names:
            raise GraphClientError('no node with a ~/ready service found (is the graph up?)')
        left = max(0.5, timeout - (time.monotonic() - t0))
        try:
            result = wait_until_ready(self.node, names,
                                      lambda t: rclpy.spin_once(self.node, timeout_sec=t), left)
        except ReadinessError as exc:
            raise GraphClientError(str(exc)) from None
        return {'nodes': names, **result}

    def start(self, node: str | None = None, timeout: float = SERVICE_TIMEOUT_S
              ) -> tuple[bool, str]:
        """Call ``~/start`` (std_srvs/Trigger) of the device or rig: ``(success, message)``."""
        from std_srvs.srv import Trigger

        node = self._name(node) if node else self.device_node(timeout)
        client = self._service(f'{node}/start', Trigger, timeout)
        res = self._wait(client.call_async(Trigger.Request()), timeout, f'{node}/start')
        return bool(res.success), res.message

    def enable(self, on: bool, guard: str = 'torque_guard', timeout: float = SERVICE_TIMEOUT_S
               ) -> tuple[bool, str]:
        """``~/enable`` of the torque guard (std_srvs/SetBool): false is the e-stop."""
        from std_srvs.srv import SetBool

        client = self._service(f'{self._name(guard)}/enable', SetBool, timeout)
        res = self._wait(client.call_async(SetBool.Request(data=bool(on))), timeout,
                         f'{guard}/enable')
        return bool(res.success), res.message

    # --- topics ---------------------------------------------------------------------------------

    def topic_type(self, topic: str, timeout: float = SERVICE_TIMEOUT_S) -> str:
        """The type (``pkg/msg/Name``) of a topic of the graph, waited for.

        A relative ``topic`` resolves in the client's namespace.
        """
        deadline = time.monotonic() + timeout
        topic = self.node.resolve_topic_name(topic)
        while True:
            for name, types in self.node.get_topic_names_and_types():
                if name == topic and types:
                    return types[0]
            if time.monotonic() > deadline:
                raise GraphClientError(f'topic {topic} is not published within {timeout:g} s')
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def count_messages(self, topic: str, duration: float, timeout: float = SERVICE_TIMEOUT_S
                       ) -> tuple[int, float]:
        """Messages on ``topic`` over ``duration`` seconds from the first one, and their span [s].

        Returns:
            ``(count, seconds from the first message to the last)``; ``(0, 0.0)`` when nothing
            arrived within ``timeout``.
        """
        from rclpy.qos import qos_profile_sensor_data

        msg_type = message_class(self.topic_type(topic, timeout))
        arrivals: list[float] = []
        sub = self.node.create_subscription(msg_type, topic,
                                            lambda _m: arrivals.append(time.monotonic()),
                                            qos_profile_sensor_data, raw=True)
        try:
            deadline = time.monotonic() + timeout
            while not arrivals and time.monotonic() < deadline:
                rclpy.spin_once(self.node, timeout_sec=0.05)
            if arrivals:
                end = arrivals[0] + duration
                while time.monotonic() < end:
                    rclpy.spin_once(self.node, timeout_sec=0.02)
        finally:
            self.node.destroy_subscription(sub)
        if not arrivals:
            return 0, 0.0
        return len(arrivals), arrivals[-1] - arrivals[0]
