"""force_sensor node in one process: calibration, filter, rotation (eqs 5.7/5.8), services."""

import math
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from haptic_msgs.msg import AnalogReading
from haptic_msgs.srv import Calibrate
from rclpy.parameter import Parameter
from scipy.signal import lfilter, lfilter_zi
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from haptic_common.filters import design_butterworth
from haptic_common.ros_util import load_params_file, ns_to_stamp, stamp_to_ns
from haptic_common.testing import NodeHarness
from hil_bridge.force_sensor_node import ForceSensorNode

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'force_sensor.yaml'
GAIN = (0.0037, 0.0041)
OFFSET = (0.09, 0.1)
MS = 1_000_000


class Harness(NodeHarness):
    """Plays the device (/joint_states) and the A/D board (/force_sensor/raw)."""

    def setup(self, overrides):
        self.node = self.add(ForceSensorNode, parameter_overrides=overrides)
        self.raw = self.publisher(AnalogReading, '/force_sensor/raw')
        self.js = self.publisher(JointState, '/joint_states')
        self.out = self.record(WrenchStamped, '/force_sensor/wrench')
        self.wait_for_matched(self.raw, self.js, self.node._pub)

    def send(self, k, volts, q, js_first=True):
        stamp = ns_to_stamp(k * MS)
        raw = AnalogReading(channel_names=['fx', 'fy'], voltage=list(volts))
        raw.header.stamp = stamp
        js = JointState(name=['joint1', 'joint2'], position=list(q), velocity=[0.0, 0.0],
                        effort=[0.0, 0.0])
        js.header.stamp = stamp
        for pub, msg in ((self.js, js), (self.raw, raw))[:: 1 if js_first else -1]:
            pub.publish(msg)
        n = len(self.out)
        self.spin_until(lambda: len(self.out) > n)
        return self.out[-1]


@pytest.fixture
def harness(request):
    overrides = [
        Parameter('calibration.gain_v_per_n', value=list(GAIN)),
        Parameter('calibration.offset_v', value=list(OFFSET)),
    ] + list(getattr(request, 'param', []))
    with Harness(overrides) as h:
        yield h


@pytest.mark.parametrize('harness', [[Parameter('filter_order', value=0)]], indirect=True)
def test_calibration_and_rotation_eq_5_7_5_8(harness):
    f_tool = np.array([3.0, -1.5])  # force of the device on the hand, tool frame [N]
    volts = np.array(OFFSET) + np.array(GAIN) * f_tool
    for k, (t1, t2) in enumerate([(0.0, 0.0), (0.3, 1.1), (-0.7, 2.0), (math.pi / 2, 0.0)]):
        msg = harness.send(k, volts, (t1, t2))
        phi = t1 + t2
        assert msg.header.frame_id == 'base_link'
        assert stamp_to_ns(msg.header.stamp) == k * MS
        # eq 5.7, and eq 5.8 with the erratum (F_y = F_mx sin + F_my cos)
        assert msg.wrench.force.x == pytest.approx(
            f_tool[0] * math.cos(phi) - f_tool[1] * math.sin(phi), abs=1e-9)
        assert msg.wrench.force.y == pytest.approx(
            f_tool[0] * math.sin(phi) + f_tool[1] * math.cos(phi), abs=1e-9)
        assert msg.wrench.force.z == 0.0


def test_filtered_output_equals_lfilter(harness):
    rng = np.random.default_rng(1)
    f_tool = np.cumsum(rng.normal(0, 0.5, (60, 2)), axis=0) + [2.0, 1.0]
    got = []
    for k, f in enumerate(f_tool):
        msg = harness.send(k, np.array(OFFSET) + np.array(GAIN) * f, (0.0, 0.0), js_first=k % 2)
        got.append([msg.wrench.force.x, msg.wrench.force.y])
    b, a = design_butterworth(2, 20.0, 1000.0)
    zi = np.outer(lfilter_zi(b, a), f_tool[0])  # the node starts at steady state
    ref, _ = lfilter(b, a, f_tool, axis=0, zi=zi)
    np.testing.assert_allclose(got, ref, atol=1e-9)


def test_shipped_config_loads_and_gives_thesis_defaults():
    params = load_params_file(CONFIG, 'force_sensor')
    with Harness(params) as h:
        gain = h.node.get_parameter('calibration.gain_v_per_n').value
        assert np.array(gain) * 4.4482216152605 == pytest.approx([0.0165, 0.0183], rel=1e-12)
        assert h.node.get_parameter('cutoff_hz').value == 20.0
        assert h.node.get_parameter('filter_order').value == 2


@pytest.mark.parametrize(
    ('name', 'value', 'word'),
    [
        ('cutoff_hz', 500.0, 'Nyquist'),
        ('cutoff_hz', 0.0, 'cutoff_hz'),
        ('filter_order', -1, 'filter_order'),
        ('calibration.gain_v_per_n', [0.0, 0.004], 'nonzero'),
        ('calibration.offset_v', [0.1], 'one gain and one offset'),
        ('sample_rate', 30.0, ''),
    ],
)
def test_invalid_parameters_refused_with_reason(harness, name, value, word):
    before = harness.node.get_parameter(name).value
    result = harness.node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful
    assert word in result.reason
    assert harness.node.get_parameter(name).value == before


def test_sample_rate_change_with_cutoff_above_new_nyquist_refused(harness):
    result = harness.node.set_parameters([Parameter('cutoff_hz', value=40.0)])[0]
    assert result.successful
    result = harness.node.set_parameters([Parameter('sample_rate', value=60.0)])[0]
    assert not result.successful and 'Nyquist' in result.reason


def test_parameter_change_applies_at_next_sample_without_jump(harness):
    f = np.array([4.0, -2.0])
    v = np.array(OFFSET) + np.array(GAIN) * f
    for k in range(20):
        harness.send(k, v, (0.0, 0.0))
    assert harness.node.set_parameters([Parameter('cutoff_hz', value=5.0)])[0].successful
    msg = harness.send(20, v, (0.0, 0.0))
    assert harness.node._filter.cutoff_hz == 5.0
    assert [msg.wrench.force.x, msg.wrench.force.y] == pytest.approx(f, abs=1e-9)


def test_tare_service_zeroes_a_planted_offset(harness):
    drift = np.array([0.012, -0.006])
    unloaded = np.array(OFFSET) + drift
    reply = harness.call(Trigger, '/force_sensor/tare', Trigger.Request())
    assert not reply.success and 'tare_samples' in reply.message  # nothing received yet
    assert harness.node.set_parameters([Parameter('tare_samples', value=20)])[0].successful
    for k in range(25):
        msg = harness.send(k, unloaded, (0.0, 0.0))
    assert abs(msg.wrench.force.x) > 3.0  # 0.012 V / 0.0037 V/N
    reply = harness.call(Trigger, '/force_sensor/tare', Trigger.Request())
    assert reply.success, reply.message
    np.testing.assert_allclose(
        harness.node.get_parameter('calibration.offset_v').value, unloaded, atol=1e-12)
    # applied at the next sample; the 20 Hz filter then settles on 0 N within 0.4 s
    for k in range(25, 400):
        msg = harness.send(k, unloaded, (0.0, 0.0))
    assert msg.wrench.force.x == pytest.approx(0.0, abs=1e-6)
    assert msg.wrench.force.y == pytest.approx(0.0, abs=1e-6)


def test_calibrate_service_fits_applies_and_saves(harness, tmp_path):
    loads = np.array([[0.0, 0.0], [10.0, 5.0], [20.0, 10.0], [30.0, 15.0]])
    gain, offset = np.array([0.004, 0.0045]), np.array([0.08, 0.095])
    volts = loads * gain + offset
    req = Calibrate.Request(channel_names=['fx', 'fy'], known_force_n=loads.ravel().tolist(),
                            mean_voltage_v=volts.ravel().tolist(),
                            save_path=str(tmp_path / 'cal.yaml'))
    reply = harness.call(Calibrate, '/force_sensor/calibrate', req)
    assert reply.success, reply.message
    np.testing.assert_allclose(reply.gain_v_per_n, gain, rtol=1e-10)
    np.testing.assert_allclose(reply.offset_v, offset, atol=1e-12)
    np.testing.assert_allclose(reply.r_squared, [1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(harness.node.get_parameter('calibration.gain_v_per_n').value, gain)
    assert (tmp_path / 'cal.yaml').is_file()
    # the saved file is loaded by a new node through calibration_file
    with Harness([Parameter('calibration_file', value=str(tmp_path / 'cal.yaml'))]) as h2:
        np.testing.assert_allclose(h2.node.get_parameter('calibration.offset_v').value, offset)
    bad = Calibrate.Request(channel_names=['fx', 'fy'], known_force_n=[1.0, 1.0, 1.0, 1.0],
                            mean_voltage_v=[0.1, 0.1, 0.2, 0.2])
    reply = harness.call(Calibrate, '/force_sensor/calibrate', bad)
    assert not reply.success and 'two different' in reply.message
