"""The installed ``ve_node`` executable, as ``ros2 run virtual_env ve_node`` starts it.

Runs ``<prefix>/lib/virtual_env/ve_node --ros-args --params-file share/virtual_env/config/ve.yaml``
in its own process, checks one impedance output against the file's M-B-K values, and that SIGINT
ends it cleanly; also under a namespace (``-r __ns:=/arm1``), where the file's ``/**/virtual_env``
section must still apply (a bare ``virtual_env:`` one would not: the node would run with K = 0).
"""

import signal

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from haptic_common.ros_util import ns_to_stamp, stamp_to_ns
from haptic_common.testing import NodeHarness, RosProcess, installed
from haptic_device_sim.arm import ArmModel

ARM = ArmModel()
K = 200.0   # ve.yaml
START_TIMEOUT_S = 60.0


def _joint_state(k, x):
    js = JointState(name=['joint1', 'joint2'],
                    position=ARM.inverse_kinematics(np.array(x)).tolist(), velocity=[0.0, 0.0])
    js.header.stamp = ns_to_stamp(k * 1_000_000)
    return js


@pytest.mark.parametrize('namespace', [None, '/arm1'])
def test_installed_executable_with_its_params_file(namespace):
    exe, config = installed('virtual_env', 've_node', 'config/ve.yaml', on_missing=pytest.skip)
    ros_args = ['-r', f'__ns:={namespace}'] if namespace else []
    ns = {'namespace': namespace} if namespace else {}
    with RosProcess(exe, params_file=config, ros_args=ros_args) as proc:
        with NodeHarness(io_name='ve_process_probe', **ns) as h:
            pub = h.publisher(JointState, 'joint_states')  # relative: in the namespace
            received = h.record(WrenchStamped, 'virtual_env/wrench')
            h.spin_until(lambda: h.matched(pub, received), timeout=START_TIMEOUT_S,
                         message='ve_node did not come up', process=proc)
            pub.publish(_joint_state(1, (0.31, 0.08)))   # x0 = the first tool position
            pub.publish(_joint_state(2, (0.32, 0.06)))
            h.spin_until(lambda: len(received) >= 2, timeout=10.0,
                         message=lambda: f'{len(received)} wrenches received')
            assert [stamp_to_ns(w.header.stamp) for w in received] == [1_000_000, 2_000_000]
            f = received[1].wrench.force
            # K (x0 - x) = 200 * (-0.01, 0.02) = (-2, 4) N
            np.testing.assert_allclose([f.x, f.y], [-2.0, 4.0], atol=1e-9)
        assert proc.stop(signal.SIGINT) == 0, proc.output
