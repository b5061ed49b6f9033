"""The installed ``device_node`` executable, started the way ``ros2 run`` starts it.

Runs ``<prefix>/lib/haptic_device_sim/device_node --ros-args --params-file
share/haptic_device_sim/config/device.yaml`` in its own process, starts it through ``~/start``,
closes the lockstep loop from this process for a few samples, and checks that SIGINT ends it
cleanly.
"""

import signal

import pytest
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from haptic_common.ros_util import stamp_to_ns
from haptic_common.testing import NodeHarness, RosProcess, installed

START_TIMEOUT_S = 60.0
SAMPLES = 20


def test_installed_executable_runs_the_lockstep_loop():
    exe, config, _urdf = installed('haptic_device_sim', 'device_node', 'config/device.yaml',
                                   'urdf/two_link_arm.urdf', on_missing=pytest.fail)
    with RosProcess(exe, params_file=config) as proc:
        with NodeHarness(io_name='device_process_probe') as h:
            pub = h.publisher(JointState, '/device/torque_cmd')

            def on_state(msg):
                cmd = JointState(name=['joint1', 'joint2'], effort=[0.5, 0.05])
                cmd.header.stamp = msg.header.stamp
                if len(states) < SAMPLES:
                    pub.publish(cmd)

            states = h.record(JointState, '/joint_states', callback=on_state)
            client = h.io.create_client(Trigger, '/haptic_device/start')
            h.spin_until(lambda: h.matched(pub, states) and client.service_is_ready(),
                         timeout=START_TIMEOUT_S, message='device_node did not come up',
                         process=proc)
            future = client.call_async(Trigger.Request())
            h.spin_until(lambda: len(states) >= SAMPLES, timeout=20.0,
                         message=lambda: f'{len(states)} samples received')
            assert future.done() and future.result().success
            assert [stamp_to_ns(s.header.stamp) for s in states] == [
                k * 1_000_000 for k in range(1, SAMPLES + 1)
            ]
            assert states[-1].effort[0] > 0.0
        assert proc.stop(signal.SIGINT) == 0, proc.output
