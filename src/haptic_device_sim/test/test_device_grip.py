"""The haptic_device node's handle switch: ``grip`` (haptic_msgs/Grip) and its sample."""

from pathlib import Path

import pytest
from haptic_msgs.msg import DeviceGroundTruth, Grip
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from haptic_common import intra
from haptic_common.lockstep import LockstepGraph
from haptic_common.ros_util import load_params_file, stamp_to_ns
from haptic_common.testing import private_context
from haptic_device_sim.device_node import DeviceNode

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'device.yaml'
MS = 1_000_000


class Listener(Node):
    """A loop node's view: the order in which ``grip`` and ``joint_states`` reach it, and the
    torque command of each sample (zero)."""

    def __init__(self, **kwargs):
        super().__init__('listener', **kwargs)
        self.events: list[tuple[str, int, object]] = []
        self.pub = self.create_publisher(JointState, 'device/torque_cmd', 10)
        intra.create_subscription(self, Grip, 'grip', self.on_grip, 10)
        intra.create_subscription(self, JointState, 'joint_states', self.on_state, 10)

    def on_grip(self, msg):
        self.events.append(('grip', stamp_to_ns(msg.header.stamp), bool(msg.grip)))

    def on_state(self, msg):
        self.events.append(('joint_states', stamp_to_ns(msg.header.stamp), None))
        cmd = JointState(name=['joint1', 'joint2'], effort=[0.0, 0.0])
        cmd.header.stamp = msg.header.stamp
        self.pub.publish(cmd)


@pytest.mark.parametrize('start_grip', [True, False])
def test_grip_goes_out_with_the_first_sample_and_each_change_before_its_joint_states(start_grip):
    with private_context() as ctx:
        overrides = load_params_file(CONFIG, 'haptic_device') + [
            Parameter('operator.grip', value=start_grip)]
        device = DeviceNode(context=ctx, parameter_overrides=overrides)
        listener = Listener(context=ctx)
        try:
            with LockstepGraph([device, listener], context=ctx) as graph:
                truth = graph.probe('/device/ground_truth', DeviceGroundTruth)
                graph.wait_for_matched(10.0)
                graph.run(5)
                # Change the grip twice; the simulator applies it with the next step (sample 6).
                device.set_parameters([Parameter('operator.grip', value=not start_grip)])
                graph.run(5)
                device.set_parameters([Parameter('operator.grip', value=start_grip)])
                graph.run(5)
                grips = [e for e in listener.events if e[0] == 'grip']
                # Once per state, stamped with the first sample of the state ...
                assert [(s, g) for _, s, g in grips] == [
                    (1 * MS, start_grip), (6 * MS, not start_grip), (11 * MS, start_grip)]
                # ... as the ground truth has it ...
                for _, stamp, grip in grips:
                    assert [m.grip for s, m in truth if s == stamp] == [grip]
                # ... and ahead of that sample's joint_states in the loop's delivery order.
                order = [(kind, s) for kind, s, _ in listener.events]
                for _, stamp, _ in grips:
                    assert order.index(('grip', stamp)) + 1 == order.index(('joint_states',
                                                                           stamp))
                assert sum(1 for kind, _ in order if kind == 'joint_states') == 15
        finally:
            listener.destroy_node()
            device.destroy_node()
