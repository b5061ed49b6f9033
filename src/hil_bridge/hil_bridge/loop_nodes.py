"""The workstation's nodes by their default names: package, executable, shipped params file, class.

One table for every tool that starts the loop's nodes: the workstation, the experiments, the fault
suites and the maps. ``LOOP_NODES`` gives name -> (package, executable, params file in the
package's ``config/``); :func:`node_classes` the classes (imported on first use, so that reading
the table loads no controller or simulator); :func:`shipped_params` the parameters a node starts
with from its shipped params file: the file laid over the node's declared defaults
(:func:`declaration`, from ``<package>/params.py``), the single source of defaults. The shipped
files set only what differs from those.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

from hil_bridge.errors import SignalLayerError

__all__ = ['LOOP_NODES', 'START_ONLY', 'LoopNodeError', 'declaration', 'node_classes',
           'shipped_params', 'shipped_params_file', 'start_defaults']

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


# Defaults a node gives at start that cannot be known before (the recorder's output folder is
# named after the start time): left out of :func:`shipped_params` unless the file sets them.
START_ONLY: dict[str, tuple[str, ...]] = {'recorder': ('output',)}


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


def declaration(node: str):
    """The parameter declaration (:class:`haptic_common.params.NodeParams`) of ``node``."""
    from haptic_common.params_doc import declarations

    _known(node)
    return declarations()[node]


@functools.cache
def _start_defaults(node: str) -> tuple[tuple[str, Any], ...]:
    if node == 'haptic_device':
        from haptic_device_sim.arm import ArmModel

        arm = ArmModel(None)  # as DeviceNode: the shipped URDF's
        return (('motor.torque_limits', tuple(float(v) for v in arm.torque_limits)),
                ('arm.link_lengths', tuple(arm.link_lengths)),
                ('arm.link_masses', tuple(arm.link_masses)))
    if node == 'udp_rig':
        from haptic_device_sim.arm import urdf_torque_limits

        return (('motor.torque_limits', tuple(float(x) for x in urdf_torque_limits())),)
    if node == 'torque_guard':
        from hil_bridge.torque_guard import default_torque_limits

        return (('torque_limits', tuple(float(x) for x in default_torque_limits())),)
    return ()


def start_defaults(node: str) -> dict[str, Any]:
    """Defaults ``node`` computes at start in place of its declaration's, computed as it does.

    The URDF's values: ``haptic_device`` its ``motor.torque_limits``, ``arm.link_lengths`` and
    ``arm.link_masses`` (``ArmModel(None)``, the shipped URDF), ``udp_rig`` its
    ``motor.torque_limits`` (``haptic_device_sim.arm.urdf_torque_limits()``), ``torque_guard`` its
    ``torque_limits`` (``hil_bridge.torque_guard.default_torque_limits()``). Not here: the
    recorder's ``output``, named after the start time (:data:`START_ONLY`).
    """
    _known(node)
    return {name: list(value) for name, value in _start_defaults(node)}


def _known(node: str) -> None:
    if node not in LOOP_NODES:
        raise LoopNodeError(f'unknown node {node!r}; known: {sorted(LOOP_NODES)}')


def shipped_params_file(node: str) -> Path:
    """The shipped params file of ``node`` (its package's installed share folder, else source)."""
    _known(node)
    package, _, filename = LOOP_NODES[node]
    share = _share(package)
    candidates = ([share / 'config' / filename] if share else []) + [
        Path(__file__).resolve().parents[2] / package / 'config' / filename
    ]
    for path in candidates:
        if path.is_file():
            return path
    raise LoopNodeError(f'cannot find config/{filename} of {package}')


def shipped_params(node: str, namespace: str = '/') -> dict[str, Any]:
    """Every parameter ``node`` starts with from its shipped params file (flattened names).

    The declaration's defaults, with the start-time ones made explicit (:func:`start_defaults`:
    the URDF's torque limits, link lengths and masses, computed as the node computes them), and
    over them every value the file's sections for ``namespace/node`` set
    (:func:`haptic_common.ros_util.params_file_values`). Left out: parameters declared without a
    value (unset optional arrays such as ``operator.waypoints``) and the :data:`START_ONLY` ones
    (the recorder's ``output``, a folder named after the start time) unless the file sets them.
    ``use_sim_time`` is not included (rclpy's, not the declaration's).

    A caller gets a new dict each time; what it changes is its own.
    """
    from haptic_common.ros_util import params_file_values

    return params_file_values(shipped_params_file(node), declaration(node), namespace,
                              defaults=start_defaults(node), leave_out=START_ONLY.get(node, ()))
