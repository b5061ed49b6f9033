"""The installed ``device_node`` executable, started the way ``ros2 run`` starts it.

Runs ``<prefix>/lib/haptic_device_sim/device_node --ros-args --params-file
share/haptic_device_sim/config/device.yaml`` in its own process, starts it through ``~/start``,
closes the lockstep loop from this process for a few samples, and checks that SIGINT ends it
cleanly.
"""

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import rclpy
from ament_index_python.packages import PackageNotFoundError, get_package_prefix
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from haptic_device_sim.ros_util import stamp_to_ns

START_TIMEOUT_S = 60.0
SAMPLES = 20


def _installed():
    try:
        prefix = Path(get_package_prefix('haptic_device_sim'))
    except PackageNotFoundError:
        pytest.fail('haptic_device_sim is not installed (run through `make test`)')
    exe = prefix / 'lib' / 'haptic_device_sim' / 'device_node'
    config = prefix / 'share' / 'haptic_device_sim' / 'config' / 'device.yaml'
    urdf = prefix / 'share' / 'haptic_device_sim' / 'urdf' / 'two_link_arm.urdf'
    assert exe.is_file() and os.access(exe, os.X_OK), f'{exe} missing or not executable'
    assert config.is_file() and urdf.is_file(), f'{config} or {urdf} missing'
    return exe, config


def test_installed_executable_runs_the_lockstep_loop():
    exe, config = _installed()
    proc = subprocess.Popen([str(exe), '--ros-args', '--params-file', str(config)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('device_process_probe', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        states = []
        pub = node.create_publisher(JointState, '/device/torque_cmd', 10)

        def on_state(msg):
            states.append(msg)
            cmd = JointState(name=['joint1', 'joint2'], effort=[0.5, 0.05])
            cmd.header.stamp = msg.header.stamp
            if len(states) < SAMPLES:
                pub.publish(cmd)

        sub = node.create_subscription(JointState, '/joint_states', on_state, 10)
        client = node.create_client(Trigger, '/haptic_device/start')
        end = time.monotonic() + START_TIMEOUT_S
        while not (pub.get_subscription_count() and sub.get_publisher_count()
                   and client.service_is_ready()):
            assert proc.poll() is None, proc.communicate()[0]
            assert time.monotonic() < end, 'device_node did not come up'
            ex.spin_once(timeout_sec=0.05)
        future = client.call_async(Trigger.Request())
        end = time.monotonic() + 20.0
        while len(states) < SAMPLES:
            assert time.monotonic() < end, f'{len(states)} samples received'
            ex.spin_once(timeout_sec=0.05)
        assert future.done() and future.result().success
        assert [stamp_to_ns(s.header.stamp) for s in states] == [
            k * 1_000_000 for k in range(1, SAMPLES + 1)
        ]
        assert states[-1].effort[0] > 0.0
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
            pytest.fail(f'device_node did not stop on SIGINT:\n{out}')
    assert proc.returncode == 0, out
