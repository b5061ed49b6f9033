"""The same lockstep graph on device_node and on udp_rig_node + udp_sim_target (loopback UDP).

Graph: device (or rig) -> force_sensor, a small joint-space PD controller that also feeds back the
measured force -> torque_guard -> device. The rig path runs the device's core in udp_sim_target, so
the trajectories must agree within one quantization step (resolver count, A/D code).
"""

import math
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from graph_util import params as graph_params
from haptic_msgs.msg import AnalogReading, GuardStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from haptic_common.lockstep import LockstepGraph
from haptic_common.ros_util import load_params_file, ns_to_stamp, stamp_to_ns
from haptic_common.timing import ExactTimeSync
from haptic_device_sim.device import DeviceSimulator
from haptic_device_sim.device_node import DeviceNode
from hil_bridge.force_sensor_node import ForceSensorNode
from hil_bridge.torque_guard_node import TorqueGuardNode
from hil_bridge.udp_rig_node import UdpRigNode
from hil_bridge.udp_sim_target import (
    DeviceTargetModel,
    LinkFaults,
    SimTarget,
    device_config_from_params_file,
)

ROOT = Path(__file__).resolve().parents[1]
DEVICE_YAML = ROOT / 'src' / 'haptic_device_sim' / 'config' / 'device.yaml'
BRIDGE_CONFIG = ROOT / 'src' / 'hil_bridge' / 'config'
N_SAMPLES = 1200
SIM_TIME = [Parameter('use_sim_time', value=True)]


class PdController(Node):
    """tau = Kp (q_ref(t) - q) - Kd qd + J^T-free force feedback k_f (F_y, -F_x) (test only)."""

    def __init__(self, **kwargs):
        super().__init__('test_controller', **kwargs)
        self.pub = self.create_publisher(JointState, 'torque_cmd', 10)
        self.sync = ExactTimeSync(('js', 'wrench'), self._on_sample)
        self.create_subscription(JointState, 'joint_states',
                                 lambda m: self.sync.add('js', stamp_to_ns(m.header.stamp), m), 10)
        self.create_subscription(
            WrenchStamped, 'force_sensor/wrench',
            lambda m: self.sync.add('wrench', stamp_to_ns(m.header.stamp), m), 10)

    def _on_sample(self, stamp_ns, inputs):
        js, w = inputs['js'], inputs['wrench']
        t = stamp_ns * 1e-9
        q_ref = np.array([0.3 * math.sin(2 * math.pi * t), math.pi / 2 + 0.2 * math.sin(3 * t)])
        q, qd = np.array(js.position), np.array(js.velocity)
        tau = np.array([40.0, 8.0]) * (q_ref - q) - np.array([2.0, 0.3]) * qd
        tau += 0.05 * np.array([w.wrench.force.y, -w.wrench.force.x])
        cmd = JointState(name=['joint1', 'joint2'], effort=tau.tolist())
        cmd.header.stamp = ns_to_stamp(stamp_ns)
        self.pub.publish(cmd)


def _loop_nodes(ctx):
    fs = ForceSensorNode(context=ctx, parameter_overrides=load_params_file(
        BRIDGE_CONFIG / 'force_sensor.yaml', 'force_sensor') + SIM_TIME)
    guard = TorqueGuardNode(context=ctx, parameter_overrides=load_params_file(
        BRIDGE_CONFIG / 'torque_guard.yaml', 'torque_guard') + SIM_TIME)
    return [fs, guard, PdController(context=ctx, parameter_overrides=SIM_TIME)]


def _run(device_factory, n=N_SAMPLES):
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = []
    try:
        device = device_factory(ctx)
        nodes = [device, *_loop_nodes(ctx)]
        with LockstepGraph(nodes, context=ctx) as graph:
            js = graph.probe('/joint_states', JointState)
            raw = graph.probe('/force_sensor/raw', AnalogReading)
            wrench = graph.probe('/force_sensor/wrench', WrenchStamped)
            status = graph.probe('/torque_guard/status', GuardStatus)
            link = graph.probe('/udp_rig/status', DiagnosticArray)
            graph.wait_for_matched(timeout=20.0)
            graph.run(n, timeout=120.0)
            out = {
                'stamps': np.array([s for s, _ in js]),
                'q': np.array([m.position for _, m in js]),
                'qd': np.array([m.velocity for _, m in js]),
                'counts': np.array([m.counts for _, m in raw]),
                'wrench': np.array([[m.wrench.force.x, m.wrench.force.y] for _, m in wrench]),
                'guard': status[-1][1],
                'link': link,
                'device': device,
            }
            if isinstance(device, UdpRigNode):
                out['link_counts'] = device.link_counts()
        return out
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=ctx)


def _device(ctx):
    return DeviceNode(context=ctx,
                      parameter_overrides=graph_params('haptic_device', sim_time=False))


def _rig_factory(target):
    def make(ctx):
        params = load_params_file(BRIDGE_CONFIG / 'udp_rig.yaml', 'udp_rig') + [
            Parameter('target_port', value=target.port), Parameter('local_port', value=0),
            Parameter('status_period_samples', value=100)]
        return UdpRigNode(context=ctx, parameter_overrides=params)
    return make


def _target(**kwargs):
    config, rate = device_config_from_params_file(str(DEVICE_YAML))
    return SimTarget(DeviceTargetModel(DeviceSimulator(config), rate), port=0, **kwargs).start()


def test_rig_and_device_give_the_same_trajectories():
    ref = _run(_device)
    target = _target(command_timeout=30.0)
    try:
        rig = _run(_rig_factory(target))
    finally:
        target.stop()
    assert len(ref['stamps']) == len(rig['stamps']) == N_SAMPLES
    np.testing.assert_array_equal(rig['stamps'], ref['stamps'])
    # the arm moved (the comparison is not of two resting arms)
    assert np.ptp(ref['q'][:, 0]) > 0.1
    # within one resolver count, one A/D code, and the force of one A/D code
    resolution = 2 * math.pi / np.array([614400, 409600])
    assert np.all(np.abs(rig['q'] - ref['q']) <= resolution + 1e-12)
    assert np.all(np.abs(rig['counts'] - ref['counts']) <= 1)
    gain = np.array([0.0165, 0.0183]) / 4.4482216152605
    lsb_force = (10.0 / 2**16) / gain.min()
    assert np.all(np.abs(rig['wrench'] - ref['wrench']) <= lsb_force)
    print(f"max |dq| = {np.abs(rig['q'] - ref['q']).max():.3g} rad, "
          f"max |d counts| = {np.abs(rig['counts'] - ref['counts']).max()}, "
          f"max |dF| = {np.abs(rig['wrench'] - ref['wrench']).max():.3g} N")
    assert rig['link_counts']['frames_lost'] == 0
    assert rig['link_counts']['target_missed_commands'] == 0
    assert rig['guard'].count_valid == ref['guard'].count_valid


def test_rig_keeps_running_with_5_percent_drops_and_1_percent_duplicates():
    target = _target(command_timeout=0.02,
                     faults=LinkFaults(drop_rate=0.05, duplicate_rate=0.01, seed=7))
    try:
        rig = _run(_rig_factory(target), n=800)
    finally:
        target.stop()
    counts = rig['link_counts']
    # the target steps on without a command when the graph holds at the end: 800 or more
    assert len(rig['stamps']) >= 800
    assert np.all(np.diff(rig['stamps']) > 0)
    # about 5 % of the state frames lost, 1 % duplicated (binomial bounds for 800+ frames)
    assert 10 <= counts['frames_lost'] <= 90
    assert 1 <= counts['frames_duplicated'] <= 25
    assert counts['target_missed_commands'] >= 10  # the commands dropped on the way out
    # reported on /udp_rig/status
    values = {kv.key: int(kv.value) for kv in rig['link'][-1][1].status[0].values}
    assert values['frames_lost'] > 0 and values['frames_duplicated'] > 0
    assert np.all(np.isfinite(rig['q']))

    print(counts)
