"""The workspace as a user meets it: interfaces that round-trip, executables `ros2 run` finds."""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.node import Node

ROOT = Path(__file__).resolve().parents[1]
INSTALL = Path(os.environ.get('HAPTIC_INSTALL_BASE', ROOT / 'install'))
PYTHON_PACKAGES = ('haptic_device_sim', 'hil_bridge', 'virtual_env', 'haptic_controllers')
ENTRY = re.compile(r"^\s*'([A-Za-z0-9_]+)\s*=\s*([A-Za-z0-9_.]+):([A-Za-z0-9_]+)'", re.M)


def console_scripts(package: str) -> list[tuple[str, str, str]]:
    return ENTRY.findall((ROOT / 'src' / package / 'setup.py').read_text())


@pytest.mark.parametrize('package', (*PYTHON_PACKAGES, 'haptic_msgs'))
def test_ament_index_lists_package(package):
    marker = INSTALL / package / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
    assert marker.is_file(), f'{marker} missing: `ros2 run {package} ...` would not find it'


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_console_scripts_installed_where_ros2_run_looks(package):
    for exe, module, func in console_scripts(package):
        path = INSTALL / package / 'lib' / package / exe
        assert path.is_file(), f'{path} missing'
        assert os.access(path, os.X_OK), f'{path} is not executable'
        mod = __import__(module, fromlist=[func])
        assert callable(getattr(mod, func)), f'{module}:{func} is not callable'


@pytest.mark.parametrize('package', PYTHON_PACKAGES)
def test_package_xml_and_config_installed(package):
    share = INSTALL / package / 'share' / package
    assert (share / 'package.xml').is_file()
    for src in (ROOT / 'src' / package / 'config').glob('*.yaml'):
        assert (share / 'config' / src.name).exists(), f'{src.name} not installed to {share}'


def _samples():
    from geometry_msgs.msg import Vector3
    from haptic_msgs.msg import (
        AnalogReading,
        ControllerState,
        DeviceGroundTruth,
        GuardStatus,
        LoopTiming,
        VirtualEnvState,
    )

    return [
        AnalogReading(channel_names=['fx', 'fy'], voltage=[0.0903, 0.0902], counts=[592, 591],
                      full_scale_v=5.0, resolution_bits=16),
        VirtualEnvState(model='two_spring', velocity=Vector3(x=0.1, y=-0.2), kinetic_energy=1.5,
                        contact=True, penetration=0.002),
        ControllerState(variant='open_loop', joint_names=['joint1', 'joint2'],
                        torque_computed=[1.0, -2.0], saturation_predicted=[False, True],
                        condition_names=['a'], condition_holds=[True], loop_latency=1e-4),
        GuardStatus(joint_names=['joint1', 'joint2'], enabled=True, intervention='clip',
                    torque_requested=[100.0, 1.0], torque_sent=[88.2, 1.0], count_clip=3),
        DeviceGroundTruth(joint_names=['joint1', 'joint2'], position=[0.1, 0.2], grip=True),
        LoopTiming(clock_mode='lockstep', sample=7, command_age_samples=-1),
    ]


def test_messages_round_trip_through_publisher_and_subscriber():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = Node('haptic_msgs_round_trip', context=context)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        samples = _samples()
        received: dict[str, object] = {}
        pubs = []
        for i, msg in enumerate(samples):
            topic = f'/round_trip_{i}'
            name = type(msg).__name__
            node.create_subscription(type(msg), topic, lambda m, n=name: received.setdefault(n, m),
                                     10)
            pubs.append(node.create_publisher(type(msg), topic, 10))
        deadline = time.monotonic() + 20.0
        while len(received) < len(samples) and time.monotonic() < deadline:
            for pub, msg in zip(pubs, samples, strict=True):
                if type(msg).__name__ not in received:
                    pub.publish(msg)
            executor.spin_once(timeout_sec=0.05)
        for msg in samples:
            assert received.get(type(msg).__name__) == msg, type(msg).__name__
    finally:
        rclpy.try_shutdown(context=context)


def test_calibrate_service_types_build():
    from haptic_msgs.srv import Calibrate

    req = Calibrate.Request(channel_names=['fx'], known_force_n=[0.0, 4.448],
                            mean_voltage_v=[0.0903, 0.1034])
    res = Calibrate.Response(success=True, gain_v_per_n=[0.0037], offset_v=[0.09],
                             r_squared=[0.999])
    assert list(req.known_force_n) == [0.0, 4.448]
    assert res.success and list(res.r_squared) == [0.999]
