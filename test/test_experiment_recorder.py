"""The recorder on the whole lockstep graph, and as its own process killed with SIGTERM.

* In one process: every message the loop published (counted by LockstepGraph probes) is in the
  bag, the bag reads back with the rosbags reader, decodes haptic_msgs in an interpreter that has
  neither ROS nor the workspace on its path, and carries every node's parameters.
* As a process (``recorder_node`` from the install, as ``ros2 run`` starts it): SIGTERM in the
  middle of a recording leaves a closed, readable bag with every message written so far.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import rclpy
import yaml
from geometry_msgs.msg import WrenchStamped
from haptic_msgs.msg import (
    AnalogReading,
    ControllerState,
    DeviceGroundTruth,
    GuardStatus,
    LoopTiming,
    VirtualEnvState,
)
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from haptic_common.lockstep import LockstepGraph
from hil_bridge.loop_nodes import node_classes
from hil_bridge.recorder_node import PARAMETERS_TOPIC, RecorderNode
from hil_bridge.workbench import experiment
from hil_bridge.workbench.analysis import load_bag
from hil_bridge.workbench.scenario import RunPoint

N_SAMPLES = 600
LOOP_TOPICS = {
    '/clock': Clock,
    '/joint_states': JointState,
    '/force_sensor/raw': AnalogReading,
    '/force_sensor/wrench': WrenchStamped,
    '/virtual_env/wrench': WrenchStamped,
    '/virtual_env/state': VirtualEnvState,
    '/torque_cmd': JointState,
    '/device/torque_cmd': JointState,
    '/device/ground_truth': DeviceGroundTruth,
    '/device/timing': LoopTiming,
    '/torque_guard/status': GuardStatus,
    '/impedance_controller/state': ControllerState,
}


def _point() -> RunPoint:
    return RunPoint(
        index=0, label='rec', sample_rate=1000.0,
        params={'virtual_env': {'model': 'mbk', 'K': 200.0, 'M': 2.0, 'B': 40.0},
                'impedance_controller': {'variant': 'model_based'}},
        operator={'profile': 'sinusoid', 'amplitude': 0.02, 'frequency_hz': 1.0},
        duration=N_SAMPLES / 1000.0, settle_s=0.1, theory='mbk', controller='impedance',
    )


@pytest.fixture(scope='module')
def lockstep_bag(tmp_path_factory):
    """Run the loop with the recorder for N_SAMPLES; returns (bag, published counts, params)."""
    bag = tmp_path_factory.mktemp('rec') / 'bag'
    params = experiment.graph_params(_point())
    classes = node_classes()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = []
    try:
        for name, values in params.items():
            nodes.append(classes[name](context=ctx, parameter_overrides=experiment._overrides(
                values)))
        recorder = RecorderNode(context=ctx, parameter_overrides=[
            Parameter('output', value=str(bag)), Parameter('use_sim_time', value=True)])
        nodes.append(recorder)
        with LockstepGraph(nodes, context=ctx) as graph:
            probes = {t: graph.probe(t, cls) for t, cls in LOOP_TOPICS.items()}
            graph.wait_for_matched(timeout=30.0)
            deadline = time.monotonic() + 10.0
            names = ['/' + n for n in params]
            while not recorder.snapshot_complete(names) and time.monotonic() < deadline:
                recorder.request_snapshots()
                graph.spin_for(0.02)
            graph.run(N_SAMPLES, timeout=300.0)
            published = {t: len(v) for t, v in probes.items()}
        stats = recorder.close_bag()
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=ctx)
    return bag, published, params, stats


def test_bag_has_every_published_message(lockstep_bag):
    bag, published, _, stats = lockstep_bag
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    for topic, n in published.items():
        assert n >= N_SAMPLES - 1, (topic, n)
        assert counts[topic] == n, f'{topic}: {counts[topic]} in the bag, {n} published'
    assert stats['total_dropped'] == 0
    rec = load_bag(bag, list(LOOP_TOPICS))
    for topic, n in published.items():
        assert rec.counts[topic] == n
    # Stamps are the sample times: one per sample, strictly increasing, 1 ms apart.
    stamps = rec['/joint_states']['stamp']
    assert (stamps[1:] - stamps[:-1] == 1_000_000).all()


def test_bag_carries_every_node_parameters(lockstep_bag):
    bag, _, params, _ = lockstep_bag
    rec = load_bag(bag, [PARAMETERS_TOPIC], keep_messages=True)
    for node, values in params.items():
        assert '/' + node in rec.parameters, sorted(rec.parameters)
        assert rec.parameters['/' + node]['sample_rate'] == pytest.approx(values['sample_rate'])
    assert rec.parameters['/virtual_env']['K'] == pytest.approx(200.0)
    assert rec.parameters['/impedance_controller']['variant'] == 'model_based'
    snapshots = {m.node: {p.name: p.value for p in m.new_parameters}
                 for m in rec.messages[PARAMETERS_TOPIC]}
    assert snapshots['/virtual_env']['K'].double_value == pytest.approx(200.0)
    assert snapshots['/haptic_device']['clock_mode'].string_value == 'lockstep'


# Runs in a bare interpreter: rosbags only, no ROS, no workspace.
_DECODE = r'''
import json, sys
try:
    import haptic_msgs  # noqa: F401
    print(json.dumps({"error": "haptic_msgs importable"})); sys.exit(0)
except ImportError:
    pass
from pathlib import Path
from rosbags.highlevel import AnyReader
out = {}
with AnyReader([Path(sys.argv[1])]) as reader:
    conns = [c for c in reader.connections if c.msgtype.startswith("haptic_msgs/")]
    for conn, _, raw in reader.messages(connections=conns):
        msg = reader.deserialize(raw, conn.msgtype)
        out.setdefault(conn.msgtype, []).append(msg.header.stamp.sec * 10**9
                                                + msg.header.stamp.nanosec)
    timing = [c for c in conns if c.msgtype == "haptic_msgs/msg/LoopTiming"]
    last = None
    for conn, _, raw in reader.messages(connections=timing):
        last = reader.deserialize(raw, conn.msgtype).sample
print(json.dumps({"counts": {k: len(v) for k, v in out.items()}, "last_sample": int(last)}))
'''


def test_haptic_msgs_decode_without_the_workspace(lockstep_bag, tmp_path):
    bag, published, _, _ = lockstep_bag
    script = tmp_path / 'decode.py'
    script.write_text(_DECODE)
    env = {'PATH': '/usr/bin:/bin', 'HOME': os.environ.get('HOME', '/tmp'),
           '_ROS_WHEELS_BOOTSTRAP_COMPLETE': '1'}
    result = subprocess.run([sys.executable, str(script), str(bag)], env=env,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout.strip().splitlines()[-1])
    assert 'error' not in data, data
    assert data['counts']['haptic_msgs/msg/LoopTiming'] == published['/device/timing']
    assert data['counts']['haptic_msgs/msg/DeviceGroundTruth'] == published['/device/ground_truth']
    assert data['counts']['haptic_msgs/msg/ControllerState'] == published[
        '/impedance_controller/state']
    assert data['last_sample'] == N_SAMPLES


def test_sigterm_mid_run_leaves_a_readable_bag(tmp_path):
    """recorder_node as a process; SIGTERM while messages still arrive."""
    exe = experiment.executable('hil_bridge', 'recorder_node')
    bag = tmp_path / 'bag'
    proc = subprocess.Popen(
        [str(exe), '--ros-args', '-p', f'output:={bag}', '-p',
         'topics:=[/joint_states, /device/timing]'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('sigterm_publisher', context=ctx)
    sent = 0
    try:
        pub_js = node.create_publisher(JointState, 'joint_states', 10)
        pub_t = node.create_publisher(LoopTiming, 'device/timing', 10)
        deadline = time.monotonic() + 30.0
        while pub_js.get_subscription_count() < 1 or pub_t.get_subscription_count() < 1:
            assert time.monotonic() < deadline, 'recorder did not subscribe'
            assert proc.poll() is None, proc.stdout.read()
            time.sleep(0.05)
        time.sleep(1.0)  # the recorder's side of the discovery completes too
        for k in range(1, 401):
            js = JointState(name=['joint1', 'joint2'], position=[0.001 * k, 0.0])
            js.header.stamp.sec, js.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
            pub_js.publish(js)
            timing = LoopTiming(sample=k)
            timing.header.stamp = js.header.stamp
            pub_t.publish(timing)
            sent = k
            time.sleep(0.001)
            if k == 300:
                time.sleep(0.3)  # let the first 300 arrive, then terminate mid-stream
                proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=30.0)
    finally:
        if proc.poll() is None:
            proc.kill()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert proc.returncode == 0, out
    assert (bag / 'metadata.yaml').is_file(), out
    rec = load_bag(bag)
    n = rec.counts['/device/timing']
    assert 300 <= n <= sent
    samples = rec.field('/device/timing', 'sample')
    assert list(samples) == list(range(1, n + 1))
    assert rec.counts['/joint_states'] >= 300
    assert '/recorder' in rec.parameters
