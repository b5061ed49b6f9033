"""The lockstep graph under a namespace, and two namespaced graphs side by side in one process.

Every node's topics and services are relative (``/clock``, ``/rosout`` and ``/parameter_events``
stay global, as ROS has them), so a namespace moves the whole graph: ``/arm1/joint_states``,
``/arm1/haptic_device/start``. Checked here on the graph of the first point of ``mb_sweep``
(device, force sensor, virtual environment, impedance controller, torque guard, recorder), in
lockstep, over ``N`` samples:

- without a namespace the resolved names are exactly the public ones of docs/architecture.md;
- under ``/arm1`` every name is the same with ``/arm1`` in front, the bag holds the ``/arm1``
  topics, and the trajectory is the one without namespace, sample for sample (exactly equal:
  the same code computes the same floats);
- the ``workstation`` under ``/arm1`` gives the same trajectory too;
- ``/arm1`` and ``/arm2`` (virtual stiffness 200 and 600 N/m) in one process and one context,
  run in alternating chunks: each gives exactly its own solo trajectory, the two differ, every
  endpoint sees only the peers of its own graph, and each recorder stores only its own
  namespace's nodes' parameters; ``haptic_monitor`` and the graph client in ``/arm2`` find
  ``/arm2``'s device, show ``/arm2``'s parameters only and e-stop ``/arm2``'s guard;
- the test harness in a namespace plays a namespaced node's peers with relative names.
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from haptic_common.isolation import isolated_context
from haptic_common.lockstep import LockstepGraph
from haptic_common.ros_util import ns_to_stamp, stamp_to_ns
from haptic_common.testing import NodeHarness
from hil_bridge.graph_client import GraphClient
from hil_bridge.loop_nodes import node_classes
from hil_bridge.monitor import MonitorNode
from hil_bridge.torque_guard_node import TorqueGuardNode
from hil_bridge.workbench import experiment
from hil_bridge.workbench.scenario import load_scenario, run_points
from hil_bridge.workstation import Workstation

# Samples per run (0.3 s at 1 kHz).
N = 300
# Samples per chunk when two graphs take turns.
CHUNK = 50
# Virtual stiffness of the second graph [N/m] (the scenario's is 200 N/m).
K_B = 600.0
# Names every node has, which ROS keeps global.
GLOBAL = frozenset({'/clock', '/rosout', '/parameter_events'})
# The public names of the graph without a namespace (docs/architecture.md, README): topics
# published or subscribed by the graph's nodes, and their services (parameter services aside).
TOPICS = frozenset({
    '/joint_states', '/force_sensor/raw', '/force_sensor/wrench', '/virtual_env/wrench',
    '/virtual_env/state', '/torque_cmd', '/device/torque_cmd', '/device/ground_truth',
    '/device/timing', '/operator/target', '/operator/wrench', '/torque_guard/status',
    '/impedance_controller/state',
    '/admittance_controller/state',  # recorded when there (the recorder's default topics)
    '/grip',  # the handle switch (haptic_msgs/Grip), device -> impedance controller
})
SERVICES = frozenset({
    '/haptic_device/start', '/force_sensor/tare', '/force_sensor/calibrate',
    '/virtual_env/reset', '/torque_guard/enable',
    # every node's ~/ready (haptic_common.readiness)
    '/haptic_device/ready', '/force_sensor/ready', '/virtual_env/ready',
    '/impedance_controller/ready', '/torque_guard/ready', '/recorder/ready',
})
PARAMETER_SERVICES = ('/describe_parameters', '/get_parameter_types', '/get_parameters',
                      '/list_parameters', '/set_parameters', '/set_parameters_atomically',
                      '/get_type_description')
PROBED = {'joint_states': JointState, 'torque_cmd': JointState,
          'device/torque_cmd': JointState, 'virtual_env/wrench': WrenchStamped}


def _params(bag: Path, k: float | None = None) -> dict[str, dict]:
    point = run_points(load_scenario('mb_sweep'), short=True)[0]
    point = dataclasses.replace(point, duration=N / point.sample_rate)
    params = experiment.graph_params(point, False)
    # A lockstep command missing for command_timeout wall seconds is stepped with zero torque:
    # on a loaded machine that would change the trajectory, so the wait is made long.
    params['haptic_device']['command_timeout'] = 600.0
    if k is not None:
        params['virtual_env']['K'] = k
    params['recorder'] = experiment._recorder_params(bag, False)
    return params


class Graph:
    """The nodes of one graph in ``ctx`` (under ``namespace`` unless None) and its probes."""

    def __init__(self, ctx, params: dict[str, dict], namespace: str | None = None) -> None:
        classes = node_classes()
        extra = {} if namespace is None else {'namespace': namespace}
        self.nodes = []
        for name, values in params.items():
            self.nodes.append(classes[name](
                context=ctx, parameter_overrides=experiment._overrides(values), **extra))
        self.recorder = self.nodes[-1]
        self.lockstep = LockstepGraph(self.nodes, context=ctx)
        # Relative names: resolved in the graph's namespace (the first node's).
        self.probes = {t: self.lockstep.probe(t, msg_type) for t, msg_type in PROBED.items()}

    def snapshot(self) -> None:
        """Wait until the recorder holds the parameters of every node of its namespace."""
        for _ in range(500):
            if self.recorder.snapshot_complete():
                return
            self.recorder.request_snapshots()
            self.lockstep.spin_for(0.02)
        raise AssertionError('the recorder did not get every node\'s parameters')

    def arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for topic, recs in self.probes.items():
            out[f'{topic} stamp'] = np.array([s for s, _ in recs], dtype=np.int64)
            if topic.endswith('wrench'):
                out[f'{topic} force'] = np.array(
                    [[m.wrench.force.x, m.wrench.force.y] for _, m in recs])
            else:
                for field in ('position', 'velocity', 'effort'):
                    out[f'{topic} {field}'] = np.array(
                        [list(getattr(m, field)) for _, m in recs], dtype=float)
        return out

    def names(self) -> tuple[set[str], set[str]]:
        """Topics and services (parameter services aside) of the graph's nodes, resolved."""
        topics, services = set(), set()
        for node in self.nodes:
            topics.update(p.topic_name for p in node.publishers)
            topics.update(s.topic_name for s in node.subscriptions)
            resolved = (node.resolve_service_name(s.srv_name) for s in node.services)
            services.update(s for s in resolved if not s.endswith(PARAMETER_SERVICES))
        return topics, services

    def close(self) -> dict:
        stats = self.recorder.close_bag()
        self.lockstep.close()
        for node in self.nodes:
            node.destroy_node()
        return stats


def _solo(bag: Path, k: float | None = None, namespace: str | None = None):
    """One graph alone in its context: its trajectory, names and bag topics."""
    with isolated_context() as ctx:
        graph = Graph(ctx, _params(bag, k), namespace)
        try:
            graph.lockstep.wait_for_matched(timeout=30.0)
            graph.snapshot()  # the run can be over before the recorder's discovery would be
            graph.lockstep.run(N, timeout=120.0)
            assert graph.nodes[0].missed_commands == 0
            names = graph.names()
        finally:
            graph.close()
    return graph.arrays(), names


def _check_tools_in_namespace(ctx, graphs: dict[str, Graph]) -> None:
    """The monitor and the graph client in /arm2 see and act on /arm2 only."""
    arm1, arm2 = graphs['/arm1'], graphs['/arm2']
    node = Node('haptic_monitor', namespace='/arm2', context=ctx,
                start_parameter_services=False)
    monitor = MonitorNode(node)
    arm2.lockstep.add(node)
    client = GraphClient(node)
    assert client.device_node(timeout=5.0) == '/arm2/haptic_device'
    assert client._name('torque_guard') == '/arm2/torque_guard'
    assert client._name('/arm1/torque_guard') == '/arm1/torque_guard'
    view = monitor.view
    assert _spin_until(arm2, lambda: view.device and view.ve_params.get('K') == K_B), view
    assert view.device == '/arm2/haptic_device'
    # A parameter event of /arm1 (the events topic is global) does not reach /arm2's view.
    arm1.nodes[2].set_parameters([Parameter('K', value=111.0)])
    arm2.lockstep.spin_for(0.2)
    assert view.ve_params.get('K') == K_B
    # The e-stop goes to /arm2/torque_guard, not to /arm1's.
    monitor.key('e')
    assert _spin_until(arm2, lambda: 'emergency stop' in view.message), view.message
    assert arm2.nodes[4].guard.enabled is False
    assert arm1.nodes[4].guard.enabled is True
    # The monitor's subscriptions are /arm2's topics.
    assert {s.topic_name for s in node.subscriptions} - GLOBAL <= {'/arm2' + t for t in TOPICS}


def _spin_until(graph: Graph, condition, timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end and not condition():
        graph.lockstep.spin_for(0.05)
    return bool(condition())


def _bag_topics(bag: Path) -> dict[str, int]:
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {t['topic_metadata']['name']: t['message_count']
            for t in meta['topics_with_message_count']}


def _bag_parameters(bag: Path) -> dict:
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return yaml.safe_load(meta['custom_data']['parameters'])


def _assert_same(got: dict, want: dict, what: str) -> None:
    assert sorted(got) == sorted(want)
    for key in want:
        assert len(want[key]) == N, f'{what} {key}: {len(want[key])} samples'
        np.testing.assert_array_equal(got[key], want[key], err_msg=f'{what} {key}')


@pytest.fixture(scope='module')
def solo(tmp_path_factory):
    """The two configurations alone, without a namespace: (arrays, names, bag) each."""
    out = {}
    for label, k in (('a', None), ('b', K_B)):
        bag = tmp_path_factory.mktemp(f'solo_{label}') / 'bag'
        arrays, names = _solo(bag, k)
        out[label] = (arrays, names, bag)
    return out


def test_names_without_namespace_are_the_public_ones(solo):
    arrays, (topics, services), bag = solo['a']
    assert topics - GLOBAL == TOPICS
    assert services == SERVICES
    recorded = _bag_topics(bag)
    assert recorded['/joint_states'] == N
    assert {'/joint_states', '/torque_cmd', '/device/torque_cmd', '/virtual_env/wrench',
            '/recorder/parameters', '/clock', '/parameter_events'} <= set(recorded)
    assert all(not t.startswith('/arm') for t in recorded)


def test_namespaced_graph_gives_the_same_trajectory(solo, tmp_path):
    bag = tmp_path / 'bag'
    arrays, (topics, services) = _solo(bag, namespace='/arm1')
    _assert_same(arrays, solo['a'][0], '/arm1 against no namespace')
    # Every name moved into /arm1 but the global ones.
    assert topics - GLOBAL == {'/arm1' + t for t in TOPICS}
    assert services == {'/arm1' + s for s in SERVICES}
    recorded = _bag_topics(bag)
    assert recorded['/arm1/joint_states'] == N
    assert recorded['/arm1/recorder/parameters'] > 0
    solo_bag = _bag_topics(solo['a'][2])
    assert {t for t in recorded if t not in GLOBAL} == {
        '/arm1' + t for t in solo_bag if t not in GLOBAL}


def test_workstation_under_a_namespace_gives_the_same_trajectory(solo, tmp_path):
    overrides = _params(tmp_path / 'bag')
    overrides['workstation'] = {'device': 'haptic_device', 'controller': 'impedance',
                                'recorder': True}
    with isolated_context() as ctx:
        station = Workstation(ctx, overrides=overrides, namespace='/arm1')
        try:
            assert {n.get_fully_qualified_name() for n in [station.node, *station.nodes]} == {
                '/arm1/workstation', '/arm1/haptic_device', '/arm1/force_sensor',
                '/arm1/virtual_env', '/arm1/impedance_controller', '/arm1/torque_guard',
                '/arm1/recorder'}
            with LockstepGraph(station.nodes, context=ctx) as graph:
                probes = {t: graph.probe(t, msg_type) for t, msg_type in PROBED.items()}
                graph.wait_for_matched(timeout=30.0)
                graph.run(N, timeout=120.0)
        finally:
            station.destroy()
    got = Graph.arrays(SimpleNamespace(probes=probes))
    _assert_same(got, solo['a'][0], 'workstation in /arm1 against the graph without namespace')


def test_two_namespaced_graphs_in_one_context_do_not_hear_each_other(solo, tmp_path):
    bags = {ns: tmp_path / ns.strip('/') for ns in ('/arm1', '/arm2')}
    with isolated_context() as ctx:
        graphs = {'/arm1': Graph(ctx, _params(bags['/arm1']), '/arm1'),
                  '/arm2': Graph(ctx, _params(bags['/arm2'], K_B), '/arm2')}
        try:
            for graph in graphs.values():
                graph.lockstep.wait_for_matched(timeout=30.0)
            # No cross-talk: every endpoint counts exactly its own graph's peers.
            for ns, graph in graphs.items():
                nodes = graph.lockstep._all_nodes()
                pubs = Counter(p.topic_name for n in nodes for p in n.publishers)
                subs = Counter(s.topic_name for n in nodes for s in n.subscriptions)
                for topic in set(pubs) | set(subs):
                    if topic in GLOBAL:
                        continue
                    assert topic.startswith(ns + '/'), topic
                    assert nodes[0].count_publishers(topic) == pubs[topic], topic
                    assert nodes[0].count_subscribers(topic) == subs[topic], topic
                for node in nodes:
                    for p in node.publishers:
                        if p.topic_name not in GLOBAL:
                            assert p.get_subscription_count() == subs[p.topic_name]
                    for s in node.subscriptions:
                        if s.topic_name not in GLOBAL:
                            assert s.get_publisher_count() == pubs[s.topic_name]
                graph.snapshot()
            for _ in range(N // CHUNK):  # side by side: the graphs take turns
                for graph in graphs.values():
                    graph.lockstep.run(CHUNK, timeout=120.0)
            for graph in graphs.values():
                assert graph.nodes[0].missed_commands == 0
                assert graph.nodes[0].k == N
            _check_tools_in_namespace(ctx, graphs)
        finally:
            for graph in graphs.values():
                graph.close()
    arm1, arm2 = graphs['/arm1'].arrays(), graphs['/arm2'].arrays()
    _assert_same(arm1, solo['a'][0], '/arm1 beside /arm2')
    _assert_same(arm2, solo['b'][0], '/arm2 beside /arm1')
    # The stiffness differs, and so does the motion: the test would see a swap or a mix.
    gap = np.abs(arm1['joint_states position'] - arm2['joint_states position']).max()
    assert gap > 1e-6, gap
    for ns, bag in bags.items():
        recorded = _bag_topics(bag)
        assert recorded[f'{ns}/joint_states'] == N
        assert not any(t.startswith('/arm') and not t.startswith(ns + '/') for t in recorded)
        stored = _bag_parameters(bag)
        assert stored and all(full.startswith(ns + '/') for full in stored), sorted(stored)
        k = stored[f'{ns}/virtual_env']['ros__parameters']['K']
        assert k == (200.0 if ns == '/arm1' else K_B)


def test_node_harness_plays_the_peers_of_a_namespaced_node():
    """``NodeHarness(namespace=...)``: relative io names and service calls are the namespace's."""
    ms = 1_000_000
    joints = ['joint1', 'joint2']
    with NodeHarness(namespace='/arm1') as h:
        guard = h.add(TorqueGuardNode, parameter_overrides=[
            Parameter('joint_names', value=joints), Parameter('sample_rate', value=1000.0)])
        assert guard.get_fully_qualified_name() == '/arm1/torque_guard'
        js = h.publisher(JointState, 'joint_states')
        cmd = h.publisher(JointState, 'torque_cmd')
        out = h.record(JointState, 'device/torque_cmd')
        h.wait_for_matched(js, cmd, out)
        assert {js.topic_name, cmd.topic_name, out.subscription.topic_name} == {
            '/arm1/joint_states', '/arm1/torque_cmd', '/arm1/device/torque_cmd'}

        def sample(k, effort):
            state = JointState(name=joints, position=[0.0, 0.0], velocity=[0.0, 0.0],
                               effort=[0.0, 0.0])
            state.header.stamp = ns_to_stamp(k * ms)
            js.publish(state)
            h.spin_for(0.002)
            command = JointState(name=joints, effort=effort)
            command.header.stamp = state.header.stamp
            cmd.publish(command)
            h.spin_for(0.02)

        for k in range(4):  # the guard's start-up zero, then the command, stamp kept
            sample(k, [5.0, -1.0])
        h.spin_until(lambda: out and list(out[-1].effort) == [5.0, -1.0])
        assert stamp_to_ns(out[-1].header.stamp) == 3 * ms
        reply = h.call(SetBool, 'torque_guard/enable', SetBool.Request(data=False))
        assert reply.success and 'emergency stop' in reply.message
        assert guard.guard.enabled is False
