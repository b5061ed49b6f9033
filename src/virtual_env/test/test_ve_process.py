"""The installed ``ve_node`` executable, as ``ros2 run virtual_env ve_node`` starts it.

Runs ``<prefix>/lib/virtual_env/ve_node --ros-args --params-file share/virtual_env/config/ve.yaml``
in its own process, checks one impedance output against the file's M-B-K values, and that SIGINT
ends it cleanly.
"""

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from ament_index_python.packages import PackageNotFoundError, get_package_prefix
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from haptic_device_sim.arm import ArmModel
from haptic_device_sim.ros_util import ns_to_stamp, stamp_to_ns

ARM = ArmModel()
K = 200.0   # ve.yaml
START_TIMEOUT_S = 60.0


def _installed():
    try:
        prefix = Path(get_package_prefix('virtual_env'))
    except PackageNotFoundError:
        pytest.skip('virtual_env is not installed (run through `make test`)')
    exe = prefix / 'lib' / 'virtual_env' / 've_node'
    config = prefix / 'share' / 'virtual_env' / 'config' / 've.yaml'
    assert exe.is_file() and os.access(exe, os.X_OK), f'{exe} missing or not executable'
    assert config.is_file(), f'{config} missing'
    return exe, config


def _joint_state(k, x):
    js = JointState(name=['joint1', 'joint2'],
                    position=ARM.inverse_kinematics(np.array(x)).tolist(), velocity=[0.0, 0.0])
    js.header.stamp = ns_to_stamp(k * 1_000_000)
    return js


def test_installed_executable_with_its_params_file():
    exe, config = _installed()
    proc = subprocess.Popen([str(exe), '--ros-args', '--params-file', str(config)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('ve_process_probe', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        received = []
        pub = node.create_publisher(JointState, '/joint_states', 10)
        sub = node.create_subscription(WrenchStamped, '/virtual_env/wrench', received.append, 10)
        end = time.monotonic() + START_TIMEOUT_S
        while not (pub.get_subscription_count() and sub.get_publisher_count()):
            assert proc.poll() is None, proc.communicate()[0]
            assert time.monotonic() < end, 've_node did not come up'
            ex.spin_once(timeout_sec=0.05)
        pub.publish(_joint_state(1, (0.31, 0.08)))   # x0 = the first tool position
        pub.publish(_joint_state(2, (0.32, 0.06)))
        end = time.monotonic() + 10.0
        while len(received) < 2:
            assert time.monotonic() < end, f'{len(received)} wrenches received'
            ex.spin_once(timeout_sec=0.05)
        assert [stamp_to_ns(w.header.stamp) for w in received] == [1_000_000, 2_000_000]
        f = received[1].wrench.force
        # K (x0 - x) = 200 * (-0.01, 0.02) = (-2, 4) N
        np.testing.assert_allclose([f.x, f.y], [-2.0, 4.0], atol=1e-9)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            out = proc.communicate(timeout=15.0)[0]
        except subprocess.TimeoutExpired:
            proc.kill()
            out = proc.communicate()[0]
            pytest.fail(f've_node did not stop on SIGINT:\n{out}')
    assert proc.returncode == 0, out
