"""The workstation's nodes by their default names: package, executable, shipped params file, class.

One table for every tool that starts the loop's nodes: the workstation, the experiments, the fault
suites and the maps. ``LOOP_NODES`` gives name -> (package, executable, params file in the
package's ``config/``); :func:`node_classes` the classes (imported on first use, so that reading
the table loads no controller or simulator); :func:`shipped_params` the values the shipped params
file gives a node.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hil_bridge.errors import SignalLayerError

__all__ = ['LOOP_NODES', 'LoopNodeError', 'node_classes', 'shipped_params']

LOOP_NODES: dict[str, tuple[str, str, str]] = {
    'haptic_device': ('haptic_device_sim', 'device_node', 'device.yaml'),
    'udp_rig': ('hil_bridge', 'udp_rig_node', 'udp_rig.yaml'),
    'force_sensor': ('hil_bridge', 'force_sensor_node', 'force_sensor.yaml'),
    'virtual_env': ('virtual_env', 've_node', 've.yaml'),
    'impedance_controller': ('haptic_controllers', 'impedance_node', 'impedance.yaml'),
    'admittance_controller': ('haptic_controllers', 'admittance_node', 'admittance.yaml'),
    'torque_guard': ('hil_bridge', 'torque_guard_node', 'torque_guard.yaml'),
    'recorder': ('hil_bridge', 'recorder_node', 'recorder.yaml'),
}


class LoopNodeError(SignalLayerError):
    """A node that is not in the table, or whose shipped params file cannot be found."""


def node_classes() -> dict[str, type]:
    """Name -> node class of every node in :data:`LOOP_NODES`."""
    from haptic_controllers.admittance_node import AdmittanceNode
    from haptic_controllers.impedance_node import ImpedanceNode
    from haptic_device_sim.device_node import DeviceNode
    from hil_bridge.force_sensor_node import ForceSensorNode
    from hil_bridge.recorder_node import RecorderNode
    from hil_bridge.torque_guard_node import TorqueGuardNode
    from hil_bridge.udp_rig_node import UdpRigNode
    from virtual_env.ve_node import VirtualEnvNode

    return {
        'haptic_device': DeviceNode,
        'udp_rig': UdpRigNode,
        'force_sensor': ForceSensorNode,
        'virtual_env': VirtualEnvNode,
        'impedance_controller': ImpedanceNode,
        'admittance_controller': AdmittanceNode,
        'torque_guard': TorqueGuardNode,
        'recorder': RecorderNode,
    }


def _share(package: str) -> Path | None:
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(package))
    except PackageNotFoundError:
        return None


def shipped_params(node: str) -> dict[str, Any]:
    """The parameters the shipped ``config/<file>`` gives ``node`` (flattened names).

    Looked up in the package's installed share folder, else in the source tree.
    """
    from haptic_common.ros_util import load_params_file

    if node not in LOOP_NODES:
        raise LoopNodeError(f'unknown node {node!r}; known: {sorted(LOOP_NODES)}')
    package, _, filename = LOOP_NODES[node]
    share = _share(package)
    candidates = ([share / 'config' / filename] if share else []) + [
        Path(__file__).resolve().parents[2] / package / 'config' / filename
    ]
    for path in candidates:
        if path.is_file():
            return {p.name: p.value for p in load_params_file(path, node)}
    raise LoopNodeError(f'cannot find config/{filename} of {package}')
