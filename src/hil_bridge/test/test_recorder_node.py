"""recorder node in one process: parameters, validation, its own parameters in the bag."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from rclpy.parameter import Parameter

from haptic_common.ros_util import load_params_file
from haptic_common.testing import private_context
from hil_bridge.recorder import DEFAULT_TOPICS
from hil_bridge.recorder_node import RecorderNode

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'recorder.yaml'


@pytest.fixture
def context():
    with private_context() as ctx:
        yield ctx


def test_shipped_config_and_validation(context, tmp_path):
    params = load_params_file(CONFIG, 'recorder')
    params.append(Parameter('output', value=str(tmp_path / 'bag')))
    node = RecorderNode(context=context, parameter_overrides=params)
    try:
        assert node.topic_names == list(DEFAULT_TOPICS)
        bad = node.set_parameters([Parameter('discovery_period', value=0.001)])[0]
        assert not bad.successful and 'discovery_period' in bad.reason
        assert node.get_parameter('discovery_period').value == 0.5
        assert node.set_parameters([Parameter('discovery_period', value=0.2)])[0].successful
        assert node.discovery_period == 0.2
        assert node._timer.timer_period_ns == 200_000_000
        read_only = node.set_parameters([Parameter('queue_size', value=5)])[0]
        assert not read_only.successful
        node.request_snapshots()
        stats = node.close_bag()
        assert node.close_bag() == stats  # idempotent
    finally:
        node.destroy_node()
    meta = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    stored = yaml.safe_load(info['custom_data']['parameters'])
    assert stored['/recorder']['ros__parameters']['output'] == str(tmp_path / 'bag')
    assert stored['/recorder']['ros__parameters']['queue_size'] == 100000


def test_ready_only_once_every_configured_topic_with_publishers_is_subscribed(context, tmp_path):
    """~/ready's own condition of the recorder: a topic it would record is subscribed."""
    node = RecorderNode(context=context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'bag')),
        Parameter('topics', value=['joint_states', 'lab/extra'])])
    try:
        # /joint_states has a known type: subscribed at start; /lab/extra only once discovered
        assert node._ready_extra({'/joint_states': (1, 0)}) == []
        assert node._ready_extra({'/lab/extra': (0, 0)}) == []  # no publisher: nothing to wait
        assert node._ready_extra({'/lab/extra': (1, 0)}) == [
            'topic /lab/extra: not subscribed yet (1 publishers)']
    finally:
        node.close_bag()
        node.destroy_node()


def _record_in_process(tmp_path: Path, name: str) -> tuple[list, int]:
    """A publisher node and the recorder on one executor; the bag's messages, DDS publications."""
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.publisher import Publisher
    from rosbags.rosbag2 import Reader
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from haptic_common import intra

    calls = []
    original = Publisher.publish

    def counting(self, msg):
        calls.append(self.topic_name)
        return original(self, msg)

    Publisher.publish = counting
    try:
        with private_context() as ctx:
            recorder = RecorderNode(context=ctx, parameter_overrides=[
                Parameter('output', value=str(tmp_path / name)),
                Parameter('topics', value=['/clock', 'torque_cmd'])])
            source = rclpy.create_node('source', context=ctx)
            clock = intra.create_publisher(source, Clock, '/clock', 10)
            cmd = intra.create_publisher(source, JointState, 'torque_cmd', 10)
            executor = SingleThreadedExecutor(context=ctx)
            executor.add_node(recorder)
            executor.add_node(source)
            end = time.monotonic() + 10.0
            while time.monotonic() < end and not (
                    clock.get_subscription_count() and cmd.get_subscription_count()):
                executor.spin_once(timeout_sec=0.01)
            calls.clear()
            for k in range(1, 101):
                tick = Clock()
                tick.clock.nanosec = k * 1_000_000
                clock.publish(tick)
                msg = JointState(name=['joint1', 'joint2'], effort=[0.01 * k, -0.02 * k])
                msg.header.stamp = tick.clock  # empty position and velocity, as the controllers
                cmd.publish(msg)
                executor.spin_once(timeout_sec=0.0)
            end = time.monotonic() + 10.0
            while time.monotonic() < end and sum(recorder.bag.received.values()) < 200:
                executor.spin_once(timeout_sec=0.01)
            stats = recorder.close_bag()
            executor.shutdown()
            source.destroy_node()
            recorder.destroy_node()
    finally:
        Publisher.publish = original
    assert stats['total_dropped'] == 0 and not stats['write_error']
    typestore = recorder.typestore
    with Reader(tmp_path / name) as reader:
        got = [(c.topic, t, typestore.deserialize_cdr(raw, c.msgtype))  # exact sizes
               for c, t, raw in reader.messages() if c.topic in ('/clock', '/torque_cmd')]
    return got, len([c for c in calls if c in ('/clock', '/torque_cmd')])


def test_in_process_recording_equals_the_dds_recording(tmp_path, monkeypatch):
    """Handed over in process, the recorder's bag holds what DDS brings, and DDS carries none."""
    handed, published = _record_in_process(tmp_path, 'intra')
    monkeypatch.setenv('HAPTIC_INTRA_PROCESS', '0')
    over_dds, published_dds = _record_in_process(tmp_path, 'dds')
    assert published == 0 and published_dds == 200
    assert len(handed) == len(over_dds) == 200

    def key(row):
        topic, stamp, msg = row
        values = (msg.clock.nanosec,) if topic == '/clock' else (
            tuple(msg.name), msg.position.size, msg.velocity.size, tuple(msg.effort))
        return topic, stamp, values

    assert sorted(map(key, handed)) == sorted(map(key, over_dds))
