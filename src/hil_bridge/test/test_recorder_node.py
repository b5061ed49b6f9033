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
