"""virtual_env in one process with the device and the force sensor, in lockstep.

The graph: haptic_device (operator moving the handle sinusoidally) -> force_sensor -> virtual_env;
a zero-torque commander closes the device's loop (every /joint_states sample is answered on
/device/torque_cmd with its stamp), so the VE's outputs are observed without a controller.
"""

from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from graph_util import params as graph_params
from haptic_msgs.msg import VirtualEnvState
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from haptic_common.lockstep import LockstepGraph
from haptic_common.ros_util import load_params_file
from haptic_common.testing import private_context
from haptic_device_sim.arm import ArmModel
from haptic_device_sim.device_node import DeviceNode
from hil_bridge.force_sensor_node import ForceSensorNode
from virtual_env.models import zoh_second_order
from virtual_env.ve_node import VirtualEnvNode

ROOT = Path(__file__).resolve().parents[1] / 'src'
VE_CONFIG = ROOT / 'virtual_env' / 'config' / 've.yaml'
DEVICE_CONFIG = ROOT / 'haptic_device_sim' / 'config' / 'device.yaml'
SENSOR_CONFIG = ROOT / 'hil_bridge' / 'config' / 'force_sensor.yaml'
SIM_TIME = [Parameter('use_sim_time', value=True)]
N_FIRST, N_SECOND = 300, 200
M, B, K, K_NEW = 2.0, 40.0, 200.0, 500.0   # ve.yaml, then a runtime change of K
ARM = ArmModel()


class ZeroTorque(Node):
    """Answers every /joint_states sample with zero torque of the same stamp."""

    def __init__(self, **kwargs):
        super().__init__('zero_torque', **kwargs)
        self.pub = self.create_publisher(JointState, 'device/torque_cmd', 10)
        self.create_subscription(JointState, 'joint_states', self._on_state, 10)

    def _on_state(self, msg):
        cmd = JointState(name=['joint1', 'joint2'], effort=[0.0, 0.0])
        cmd.header.stamp = msg.header.stamp
        self.pub.publish(cmd)


@pytest.fixture
def graph():
    device_params = graph_params('haptic_device', sim_time=False) + [
        Parameter('operator.profile', value='sinusoid'),
        Parameter('operator.sinusoid_frequency', value=2.0),
    ]
    with private_context() as ctx:
        nodes = [
            DeviceNode(context=ctx, parameter_overrides=device_params),
            ForceSensorNode(context=ctx, parameter_overrides=load_params_file(
                SENSOR_CONFIG, 'force_sensor') + SIM_TIME),
            VirtualEnvNode(context=ctx, parameter_overrides=load_params_file(
                VE_CONFIG, 'virtual_env') + SIM_TIME),
            ZeroTorque(context=ctx),
        ]
        g = LockstepGraph(nodes, context=ctx)
        try:
            yield g
        finally:
            g.close(destroy_nodes=True)


def test_ve_in_lockstep_with_the_device(graph):
    """Outputs carry the stamps of their inputs and follow eq 3.10; bad parameters are refused."""
    joints = graph.probe('/joint_states', JointState)
    sensor = graph.probe('/force_sensor/wrench', WrenchStamped)
    wrench = graph.probe('/virtual_env/wrench', WrenchStamped)
    state = graph.probe('/virtual_env/state', VirtualEnvState)
    ve = next(n for n in graph.nodes if isinstance(n, VirtualEnvNode))
    graph.wait_for_matched(timeout=20.0)
    last = graph.run(N_FIRST, timeout=120.0)
    assert last == N_FIRST

    refused = ve.set_parameters([Parameter('M', value=-1.0)])[0]
    assert not refused.successful and '> 0' in refused.reason
    refused = ve.set_parameters([Parameter('model', value='spring')])[0]
    assert not refused.successful and 'one of mbk, two_spring, wall' in refused.reason
    assert ve.set_parameters([Parameter('K', value=K_NEW)])[0].successful
    change_stamp = joints[-1][0]   # the held sample; the change applies from the next one
    graph.run(N_SECOND, timeout=120.0)

    # every input stamp has its output, in order, and nothing else
    js_stamps = [s for s, _ in joints]
    assert len(js_stamps) == N_FIRST + N_SECOND
    assert [s for s, _ in wrench] == js_stamps
    assert [s for s, _ in state] == [s for s, _ in sensor]
    assert len(state) >= N_FIRST + N_SECOND - 1
    assert ve.refused_joint_states == 0 and ve.period_mismatches == 0

    # impedance output: F = K (x0 - x) - B J qdot, x0 = tool position at the first sample
    x0 = ARM.forward_kinematics(np.array(joints[0][1].position))
    travel = 0.0
    for (stamp, js), (_, w) in zip(joints, wrench, strict=True):
        q, dq = np.array(js.position), np.array(js.velocity)
        x, xd = ARM.forward_kinematics(q), ARM.jacobian(q) @ dq
        k = K if stamp <= change_stamp else K_NEW
        np.testing.assert_allclose([w.wrench.force.x, w.wrench.force.y],
                                   k * (x0 - x) - B * xd, atol=1e-9, err_msg=f'stamp {stamp}')
        travel = max(travel, float(np.linalg.norm(x - x0)))
    assert travel > 5e-3   # the operator moved the handle: the check is not at rest only

    # admittance output: desired acceleration at the tool's state with F_hand = -sensor wrench
    ve_force = dict(wrench)
    for (stamp, s), (_, f) in zip(state, sensor, strict=True):
        f_hand = -np.array([f.wrench.force.x, f.wrench.force.y])
        f_e = np.array([ve_force[stamp].wrench.force.x, ve_force[stamp].wrench.force.y])
        np.testing.assert_allclose([s.desired_acceleration.x, s.desired_acceleration.y],
                                   (f_hand + f_e) / M, atol=1e-9)
        assert s.header.frame_id == 'base_link' and s.model == 'mbk' and not s.contact

    # the object starts at rest at x0 and is advanced over the first period with the first hand
    # force held (exact ZOH: x = x0 + Gamma_x F_hand, v = Gamma_v F_hand)
    first = state[0][1]
    gamma = zoh_second_order(M, B, K, 1e-3)[1]
    f_hand = -np.array([sensor[0][1].wrench.force.x, sensor[0][1].wrench.force.y])
    np.testing.assert_allclose([first.position.x, first.position.y], x0 + gamma[0] * f_hand,
                               atol=1e-12)
    np.testing.assert_allclose([first.velocity.x, first.velocity.y], gamma[1] * f_hand,
                               atol=1e-12)
