"""What the workspace tests' lockstep graphs share (imported by them; not a test module).

The shipped parameter files of the nodes, the parameters of a node of a test graph, the
impedance graph of the thesis' rig (device, force sensor, virtual environment, impedance
controller, torque guard), a recorded lockstep run, and the recorder of the lockstep reference
trajectories.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import yaml
from rclpy.parameter import Parameter

from haptic_common.lockstep import LockstepGraph
from haptic_controllers.impedance_node import ImpedanceNode
from haptic_device_sim.device_node import DeviceNode
from hil_bridge.force_sensor_node import ForceSensorNode
from hil_bridge.loop_nodes import shipped_params
from hil_bridge.torque_guard_node import TorqueGuardNode
from hil_bridge.workbench.experiment import IN_PROCESS_COMMAND_TIMEOUT_S
from virtual_env.ve_node import VirtualEnvNode

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / 'data'


def params(node, extra=None, sim_time=True):
    """The node's shipped parameters, ``use_sim_time`` (not for the device), then ``extra``.

    The shipped parameters are :func:`hil_bridge.loop_nodes.shipped_params` (the shipped file
    over the declared defaults: every value the node starts with), as the experiments pass them.
    The device waits for a lockstep command as long as the experiments' in-process runs do
    (a loaded machine must not turn a slow answer into a missed command); ``extra`` may set it.
    """
    out = [Parameter(k, value=v) for k, v in shipped_params(node).items()
           if not (isinstance(v, list) and not v)]  # an empty array: the declared default
    if node == 'haptic_device':
        out.append(Parameter('command_timeout', value=IN_PROCESS_COMMAND_TIMEOUT_S))
    if sim_time:
        out.append(Parameter('use_sim_time', value=True))
    return out + [Parameter(k, value=v) for k, v in (extra or {}).items()]


def impedance_graph(ctx, device=None, sensor=None, ve=None, controller=None):
    """The nodes of the impedance graph in ``ctx``, each with its shipped parameters and extras.

    The device comes first (``nodes[0].missed_commands``), the controller fourth.
    """
    return [
        DeviceNode(context=ctx, parameter_overrides=params('haptic_device', device,
                                                           sim_time=False)),
        ForceSensorNode(context=ctx, parameter_overrides=params('force_sensor', sensor)),
        VirtualEnvNode(context=ctx, parameter_overrides=params('virtual_env', ve)),
        ImpedanceNode(context=ctx, parameter_overrides=params('impedance_controller',
                                                              controller)),
        TorqueGuardNode(context=ctx, parameter_overrides=params('torque_guard')),
    ]


def run_recorded(ctx, nodes, topics, n_samples):
    """Run ``nodes`` (in ``ctx``) lockstep for ``n_samples``, recording ``topics``.

    Args:
        topics: key -> (topic, message type) of the probes.

    Returns:
        key -> {stamp_ns: message}, and the device's missed commands.
    """
    with LockstepGraph(nodes, context=ctx) as graph:
        rec = {key: graph.probe(topic, kind) for key, (topic, kind) in topics.items()}
        graph.wait_for_matched(timeout=20.0)
        graph.run(n_samples, timeout=300.0)
        missed = graph.device.missed_commands
    return {key: dict(v) for key, v in rec.items()}, missed


def lockstep_reference_maker() -> ModuleType:
    """``test/data/make_lockstep_reference.py`` as a module (its ``CASES`` and ``record``)."""
    spec = importlib.util.spec_from_file_location('make_lockstep_reference',
                                                  DATA / 'make_lockstep_reference.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def lockstep_workstation_params(tmp_path: Path) -> Path:
    """The shipped realtime workstation file switched to lockstep (device started by ~/start)."""
    config = Path(__file__).resolve().parents[1] / 'src' / 'hil_bridge' / 'config'
    data = yaml.safe_load((config / 'workstation_realtime.yaml').read_text())
    data['/**/haptic_device']['ros__parameters'].update(clock_mode='lockstep', autostart=False)
    data['/**']['ros__parameters']['use_sim_time'] = True
    path = tmp_path / 'workstation.yaml'
    path.write_text(yaml.safe_dump(data))
    return path
