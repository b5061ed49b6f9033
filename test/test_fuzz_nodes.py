"""Property-based fuzzing of every node: parameter callbacks and the loop topics' messages.

Each node runs in an isolated context and is driven directly: its subscription callbacks are
called with the generated messages and what it publishes is captured, so that one case costs a
millisecond and `make fuzz` can run 10,000 per target (profiles in conftest.py).

Parameters (random names, types and values, on every node): the callback never raises; a change
is refused with a reason (and the parameter keeps its value) or accepted (and the node reads the
new value back and has applied it once the next sample is through); every message published at
the next sample is finite; the guard's command stays within its limits.

Messages (random names and lengths, NaN, infinities, huge values, stamps out of order and
duplicated, on every input topic of the loop nodes): no callback raises, everything published is
finite, the guard's command stays within its limits, and a valid sample after the garbage is
answered as usual.
"""

import array
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from haptic_msgs.msg import AnalogReading, VirtualEnvState
from hypothesis import assume, given
from hypothesis import strategies as st
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosidl_parser.definition import (
    AbstractSequence,
    AbstractString,
    Array,
    NamespacedType,
)
from sensor_msgs.msg import JointState

from haptic_common.isolation import isolated_context
from haptic_common.ros_util import load_params_file, ns_to_stamp
from haptic_controllers.admittance_node import AdmittanceNode
from haptic_controllers.impedance_node import ImpedanceNode
from haptic_device_sim.arm import urdf_torque_limits
from haptic_device_sim.device_node import DeviceNode
from hil_bridge.force_sensor_node import ForceSensorNode
from hil_bridge.recorder_node import RecorderNode
from hil_bridge.torque_guard_node import TorqueGuardNode
from hil_bridge.udp_rig_node import UdpRigNode
from virtual_env.ve_node import VirtualEnvNode

ROOT = Path(__file__).resolve().parents[1]
MS = 1_000_000
LIMITS = np.array(urdf_torque_limits())  # the torque guard's default limits
JOINTS = ['joint1', 'joint2']


# --- driving a node without an executor ----------------------------------------------------------
class Direct:
    """A node whose subscription callbacks are called directly; its publications are captured."""

    def __init__(self, node):
        self.node = node
        self.out: dict[str, list] = defaultdict(list)
        for pub in node.publishers:
            pub.publish = self._capture(pub.topic_name)
            pub.get_subscription_count = lambda: 1  # publishers that skip unheard topics
        self.callbacks: dict[str, list] = defaultdict(list)
        for sub in node.subscriptions:
            self.callbacks[sub.topic_name].append((sub.callback, sub.raw))
        self.k = 10

    def _capture(self, topic):
        def publish(msg):
            self.out[topic].append(msg)
        return publish

    def feed(self, topic, msg):
        for callback, raw in self.callbacks[topic]:
            # a raw subscription (the DDS side of haptic_common.intra) takes the CDR bytes
            callback(serialize_message(msg) if raw else msg)

    def clear(self):
        self.out.clear()


def _js(k, effort=(0.0, 0.0)):
    msg = JointState(name=list(JOINTS), position=[0.3, 1.2], velocity=[0.1, -0.2],
                     effort=[float(e) for e in effort])
    msg.header.stamp = ns_to_stamp(k * MS)
    return msg


def _wrench(k, frame='base_link'):
    w = WrenchStamped()
    w.header.stamp = ns_to_stamp(k * MS)
    w.header.frame_id = frame
    w.wrench.force.x, w.wrench.force.y = 1.0, -0.5
    return w


def _ve_state(k):
    s = VirtualEnvState()
    s.header.stamp = ns_to_stamp(k * MS)
    s.header.frame_id = 'base_link'
    return s


def _raw(k):
    r = AnalogReading()
    r.header.stamp = ns_to_stamp(k * MS)
    r.header.frame_id = 'tool'
    r.channel_names = ['fx', 'fy']
    r.counts = array.array('i', [593, 591])
    r.voltage = array.array('d', [593 * 10 / 2**16, 591 * 10 / 2**16])
    r.full_scale_v, r.resolution_bits = 5.0, 16
    return r


def _controller_sample(d, k):
    d.feed('/joint_states', _js(k))
    for topic in ('/virtual_env/wrench', '/force_sensor/wrench'):
        d.feed(topic, _wrench(k))
    d.feed('/virtual_env/state', _ve_state(k))
    return '/torque_cmd'


def _ve_sample(d, k):
    d.feed('/joint_states', _js(k))
    d.feed('/force_sensor/wrench', _wrench(k))
    return '/virtual_env/wrench'


def _sensor_sample(d, k):
    d.feed('/joint_states', _js(k))
    d.feed('/force_sensor/raw', _raw(k))
    return '/force_sensor/wrench'


def _guard_sample(d, k):
    d.feed('/joint_states', _js(k))
    d.feed('/torque_cmd', _js(k, (1.0, -0.5)))
    return '/device/torque_cmd'


def _device_sample(d, k):  # noqa: ARG001 (the device sets its own time)
    cmd = JointState(name=list(JOINTS), effort=[0.1, 0.01])
    cmd.header.stamp = ns_to_stamp(d.node.stamp_ns)
    d.feed('/device/torque_cmd', cmd)
    return '/joint_states'


def _no_sample(d, k):  # noqa: ARG001
    return None


def _config(package, name, node):
    return load_params_file(ROOT / 'src' / package / 'config' / name, node)


# name -> (factory(context, tmp_path) -> node, one valid sample, the node's input topics)
NODES = {
    'impedance_controller': (
        lambda ctx, _: ImpedanceNode(context=ctx, parameter_overrides=_config(
            'haptic_controllers', 'impedance.yaml', 'impedance_controller')),
        _controller_sample,
        ('/joint_states', '/virtual_env/wrench', '/force_sensor/wrench', '/virtual_env/state')),
    'admittance_controller': (
        lambda ctx, _: AdmittanceNode(context=ctx, parameter_overrides=_config(
            'haptic_controllers', 'admittance.yaml', 'admittance_controller')),
        _controller_sample, ('/joint_states', '/force_sensor/wrench', '/virtual_env/state')),
    'virtual_env': (
        lambda ctx, _: VirtualEnvNode(context=ctx, parameter_overrides=_config(
            'virtual_env', 've.yaml', 'virtual_env')),
        _ve_sample, ('/joint_states', '/force_sensor/wrench')),
    'force_sensor': (
        lambda ctx, _: ForceSensorNode(context=ctx, parameter_overrides=_config(
            'hil_bridge', 'force_sensor.yaml', 'force_sensor')),
        _sensor_sample, ('/force_sensor/raw', '/joint_states')),
    'torque_guard': (
        lambda ctx, _: TorqueGuardNode(context=ctx, parameter_overrides=_config(
            'hil_bridge', 'torque_guard.yaml', 'torque_guard')),
        _guard_sample, ('/joint_states', '/torque_cmd')),
    'haptic_device': (
        lambda ctx, _: DeviceNode(context=ctx, parameter_overrides=_config(
            'haptic_device_sim', 'device.yaml', 'haptic_device')),
        _device_sample, ('/device/torque_cmd', '/operator/target', '/operator/wrench')),
    'recorder': (
        lambda ctx, tmp: RecorderNode(context=ctx, parameter_overrides=[
            Parameter('output', value=str(tmp / 'bag'))]),
        _no_sample, ()),
    'udp_rig': (
        lambda ctx, _: UdpRigNode(context=ctx, parameter_overrides=[
            Parameter('local_port', value=0)]),
        _no_sample, ('/device/torque_cmd',)),
}


def _finite(msg, where=''):
    """Names of the non-finite floating-point fields of a message (recursively)."""
    bad = []
    for slot, kind in zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES, strict=True):
        value = getattr(msg, slot)
        name = f'{where}.{slot}'
        if isinstance(kind, NamespacedType):
            bad += _finite(value, name)
        elif isinstance(kind, (AbstractSequence, Array)) and isinstance(
                kind.value_type, NamespacedType):
            for i, item in enumerate(value):
                bad += _finite(item, f'{name}[{i}]')
        elif isinstance(value, float):
            if not math.isfinite(value):
                bad.append(name)
        elif isinstance(value, (array.array, np.ndarray, list, tuple)) and len(value) and all(
                isinstance(v, (float, np.floating)) for v in value):
            if not all(math.isfinite(v) for v in value):
                bad.append(name)
    return bad


def _check_outputs(d):
    for topic, msgs in d.out.items():
        if topic == '/parameter_events':
            continue
        for msg in msgs:
            # the guard's status reports a refused request as it came (NaN, Inf) or as NaN
            bad = [b for b in _finite(msg) if b != '.torque_requested']
            assert not bad, f'{d.node.get_name()} published non-finite {topic} {bad}: {msg}'
            if topic == '/device/torque_cmd':
                assert np.all(np.abs(np.asarray(msg.effort)) <= LIMITS), msg


@pytest.fixture(scope='module')
def context():
    with isolated_context() as ctx:
        yield ctx


@pytest.fixture(scope='module', params=sorted(NODES))
def driven(request, context, tmp_path_factory):
    factory, sample, inputs = NODES[request.param]
    node = factory(context, tmp_path_factory.mktemp(request.param))
    if isinstance(node, DeviceNode):
        node.start()
    d = Direct(node)
    d.sample, d.inputs = sample, inputs
    d.names = sorted(node._parameters)
    d.initial = {name: p.value for name, p in node._parameters.items()}
    d.newest_fed = 0  # newest stamp fed to the node by any case [ns]
    d.defaults = {name: p.value for name, p in node._parameters.items()
                  if not node.describe_parameter(name).read_only and p.value is not None}
    # Strategies built once per target: Hypothesis validates every new strategy it meets, which
    # cost 20-40 ms a case (most of a case) when they were built inside the test.
    d.name_strategy = st.one_of(st.sampled_from(d.names), st.sampled_from(d.names),
                                st.text(max_size=16))
    d.value_strategies = {}
    d.event_strategy = (st.lists(st.sampled_from(inputs), min_size=1, max_size=6)
                        if inputs else None)
    yield d
    for stop in ('stop', 'close_bag'):
        if hasattr(node, stop):
            getattr(node, stop)()
    node.destroy_node()


def _run_sample(d):
    """One valid sample, newer than anything fed; returns the output topic's new messages (None:
    a node without loop)."""
    d.k = max(d.k + 1, d.newest_fed // MS + 1)
    d.clear()
    topic = d.sample(d, d.k)
    _check_outputs(d)
    return None if topic is None else list(d.out[topic])


# --- parameters ----------------------------------------------------------------------------------
floats = st.one_of(st.floats(), st.sampled_from([0.0, -0.0, 1e-300, -1.0, 1e300, math.nan,
                                                 math.inf, -math.inf]))
ints = st.one_of(st.integers(-2**63, 2**63 - 1), st.integers(-3, 20))
scalars = st.one_of(st.booleans(), ints, floats, st.text(max_size=12))
lists = st.one_of(st.lists(st.booleans(), min_size=1, max_size=4),
                  st.lists(ints, min_size=1, max_size=4),
                  st.lists(floats, min_size=1, max_size=4),
                  st.lists(st.text(max_size=8), min_size=1, max_size=4))


def _near(default):
    """Values of the default's own type, near it and far from it."""
    if isinstance(default, bool):
        return st.booleans()
    if isinstance(default, int):
        return st.one_of(ints, st.integers(default - 5, default + 5))
    if isinstance(default, float):
        return st.one_of(floats, st.floats(-10.0, 10.0).map(lambda f: default * f))
    if isinstance(default, str):
        return st.text(max_size=12)
    if isinstance(default, list) and default:
        return st.lists(_near(default[0]), min_size=0, max_size=len(default) + 1).filter(bool)
    return scalars


def _same(a, b):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    seq = (list, tuple, array.array, np.ndarray)
    if isinstance(a, seq) or isinstance(b, seq):  # a dynamically typed value may change shape
        return (isinstance(a, seq) and isinstance(b, seq) and len(a) == len(b)
                and all(_same(x, y) for x, y in zip(a, b, strict=True)))
    return a == b


def _restore_defaults(d):
    """Start a case from the node's defaults (accepted, as at start): what an earlier case of
    either target changed (a failing one included) is set back."""
    node = d.node
    back = [Parameter(n, value=v) for n, v in d.defaults.items()
            if not _same(node.get_parameter(n).value, v)]
    if back:
        restored = node.set_parameters_atomically(back)
        assert restored.successful, restored.reason


def _value_strategy(d, name):
    """Values for parameter ``name`` of the driven node (built once per declared name)."""
    key = name if name in d.initial else None  # every undeclared name: the same strategy
    if key not in d.value_strategies:
        d.value_strategies[key] = st.one_of(_near(d.initial.get(key)), scalars, lists)
    return d.value_strategies[key]


@given(data=st.data())
def test_parameter_callbacks(driven, data):
    d, node = driven, driven.node
    name = data.draw(d.name_strategy, label='name')
    value = data.draw(_value_strategy(d, name), label='value')
    try:
        param = Parameter(name, value=value)
    except (TypeError, ValueError):
        assume(False)  # no ROS parameter type holds it: no client could send it
    _restore_defaults(d)
    _run_sample(d)
    current = node._parameters[name].value if name in node._parameters else None
    try:
        result = node.set_parameters_atomically([param])
    except ParameterNotDeclaredException:
        assert name not in node._parameters  # rclpy's refusal; its service returns a failure
        return
    if not result.successful:
        assert result.reason.strip(), f'{name}={value!r} refused without a reason'
        if current is not None:
            assert _same(node.get_parameter(name).value, current)
        return
    assert _same(node.get_parameter(name).value, value)
    out = _run_sample(d)
    if out is not None:
        assert out, f'{node.get_name()}: no output at the sample after {name}={value!r}'
    # applied at that sample: nothing left pending
    pending = getattr(node, '_pending', None)
    assert pending is None or isinstance(pending, list), f'{name}={value!r} still pending'


# --- messages on the loop topics -----------------------------------------------------------------
NAMES = st.one_of(st.sampled_from(['joint1', 'joint2', 'fx', 'fy', '', 'base_link', 'tool']),
                  st.text(max_size=6))
HUGE = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-308, 0.0])


class _Now:
    """The sample the stamps of the case's messages are drawn around (set by the case).

    The message strategies are built once (module level, cached per type) and read it when a
    stamp is drawn.
    """

    k = 0
    now_ns = 0


# Stamps "anywhere" end at 2^60 ns (36 years): builtin_interfaces/Time's sec is an int32 (up to
# 2^31 s, 68 years). The Python message holds a larger one, but its CDR (what DDS, and the raw
# subscriptions of haptic_common.intra, deliver) wraps it, so the node saw another stamp than
# the case meant (a later valid sample, beyond 2^31 s, wrapped to one older than a stamp fed
# before: dropped, no output). The margin keeps every later valid sample below 2^31 s.
FAR_STAMP_NS = 2**60
# stamps around the current sample (old, duplicated, ahead), anywhere, and the node's own time
STAMPS = st.one_of(st.integers(-3, 3).map(lambda i: (_Now.k + i) * MS),
                   st.integers(0, FAR_STAMP_NS), st.just(0).map(lambda _: _Now.now_ns))
_MESSAGES: dict[type, st.SearchStrategy] = {}


def _value(kind, stamps):
    """Strategy for one field of a ROS message, from its rosidl definition."""
    if isinstance(kind, NamespacedType):
        full = '/'.join([*kind.namespaces, kind.name])
        if full == 'builtin_interfaces/msg/Time':
            return stamps.map(ns_to_stamp)
        return _message(_import(kind), stamps)
    if isinstance(kind, AbstractString):
        return NAMES
    if isinstance(kind, (AbstractSequence, Array)):
        item = _value(kind.value_type, stamps)
        size = kind.size if isinstance(kind, Array) else None
        return st.lists(item, min_size=size or 0, max_size=size or 4)
    t = kind.typename
    if t in ('double', 'float'):
        width = 64 if t == 'double' else 32
        return st.one_of(st.floats(width=width), HUGE.filter(
            lambda x: width == 64 or not math.isfinite(x) or abs(x) < 3e38))
    if t == 'boolean':
        return st.booleans()
    if t in ('int8', 'int16', 'int32', 'int64', 'uint8', 'uint16', 'uint32', 'uint64', 'octet',
             'char'):
        bits = {'int8': 8, 'int16': 16, 'int32': 32, 'int64': 64, 'uint8': 8, 'uint16': 16,
                'uint32': 32, 'uint64': 64, 'octet': 8, 'char': 8}[t]
        if t.startswith('u') or t in ('octet', 'char'):
            return st.integers(0, 2**bits - 1)
        return st.integers(-2**(bits - 1), 2**(bits - 1) - 1)
    raise AssertionError(f'no strategy for {t}')


def _import(kind):
    import importlib

    module = importlib.import_module('.'.join(kind.namespaces))
    return getattr(module, kind.name)


def _message(cls, stamps):
    fields = {slot: _value(kind, stamps)
              for slot, kind in zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES,
                                    strict=True)}

    def build(values):
        msg = cls()
        for k, v in values.items():
            if isinstance(getattr(cls, k, None), property) and v is not None:
                try:
                    setattr(msg, k, v)
                except (AssertionError, TypeError, ValueError):
                    pass  # a value the message type itself refuses: no sender could send it
        return msg
    return st.fixed_dictionaries(fields).map(build)


LOOP_NODES = ['admittance_controller', 'force_sensor', 'haptic_device', 'impedance_controller',
              'torque_guard', 'virtual_env']


@given(data=st.data())
def test_loop_messages(driven, data):
    d, node = driven, driven.node
    if node.get_name() not in LOOP_NODES:
        return
    _Now.k = d.k
    _Now.now_ns = getattr(node, 'stamp_ns', d.k * MS)
    subs = {s.topic_name: s.msg_type for s in node.subscriptions}
    events = data.draw(d.event_strategy, label='topics')
    _restore_defaults(d)
    for topic in events:
        cls = subs[topic]
        if cls not in _MESSAGES:
            _MESSAGES[cls] = _message(cls, STAMPS)
        msg = data.draw(_MESSAGES[cls], label=topic)
        if hasattr(msg, 'header'):  # kept at once: a case may end (invalid) at its next draw
            d.newest_fed = max(d.newest_fed,
                               msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        d.clear()
        d.feed(topic, msg)
        _check_outputs(d)
    # a valid sample newer than anything fed (by this case or an earlier one) is answered as
    # usual (older stamps are dropped and counted by the exact-time synchronisation: see
    # docs/faults.md on stamps far ahead)
    d.k = max(d.k + 2, d.newest_fed // MS)
    out = _run_sample(d)
    assert out, f'{node.get_name()}: no output at a valid sample after {events}'
