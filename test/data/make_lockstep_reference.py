"""Record (or rerun) the lockstep reference trajectories of test_lockstep_reference.py.

Two short lockstep runs built from the shipped scenarios, every node in one process:
``impedance``: the first point of ``mb_sweep`` (short form), ``admittance``: the first point of
``admittance_mb_sweep`` (short form). Per sample it keeps the joint positions, velocities and
torques of ``/joint_states``, the controller's ``/torque_cmd``, the guarded ``/device/torque_cmd``
and the force-sensor and VE wrenches.

    python test/data/make_lockstep_reference.py            # writes test/data/lockstep_ref_*.npz

The test reruns :func:`record` on the current code and compares. The committed files were last
recorded when the device's interaction force started to use the acceleration of the sample
instant (see the test's docstring for the history).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CASES = {'impedance': 'mb_sweep', 'admittance': 'admittance_mb_sweep'}
DURATION_S = 0.6


def _context():
    """An rclpy context that hears no other graph."""
    try:
        from haptic_common.isolation import init_context

        return init_context(None, 'OFF')
    except ImportError:  # code before the isolation module: discovery off through the environment
        import rclpy

        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        return ctx


def record(case: str, duration: float = DURATION_S) -> dict[str, np.ndarray]:
    """Run ``case`` in lockstep for ``duration`` simulated seconds; arrays per topic."""
    import dataclasses

    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    from haptic_common.lockstep import LockstepGraph
    from hil_bridge.loop_nodes import node_classes
    from hil_bridge.workbench import experiment
    from hil_bridge.workbench.scenario import load_scenario, run_points

    point = run_points(load_scenario(CASES[case]), short=True)[0]
    point = dataclasses.replace(point, duration=duration)
    params = experiment.graph_params(point, False)
    # A lockstep command missing for command_timeout wall seconds is stepped with zero torque: on
    # a starved machine that would change the trajectory, so the wait is made long here.
    params['haptic_device']['command_timeout'] = 600.0
    classes = node_classes()
    ctx = _context()
    nodes = []
    try:
        for name, values in params.items():
            nodes.append(classes[name](context=ctx,
                                       parameter_overrides=experiment._overrides(values)))
        with LockstepGraph(nodes, context=ctx) as graph:
            probes = {
                'joint_states': graph.probe('/joint_states', JointState),
                'torque_cmd': graph.probe('/torque_cmd', JointState),
                'device_torque_cmd': graph.probe('/device/torque_cmd', JointState),
                'sensor_wrench': graph.probe('/force_sensor/wrench', WrenchStamped),
                've_wrench': graph.probe('/virtual_env/wrench', WrenchStamped),
            }
            graph.wait_for_matched(timeout=30.0)
            graph.run(point.n_samples, timeout=300.0)
            if nodes[0].missed_commands:
                raise RuntimeError(f'{nodes[0].missed_commands} lockstep commands missed')
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    out: dict[str, np.ndarray] = {}
    for key, recs in probes.items():
        out[f'{key}_stamp'] = np.array([s for s, _ in recs], dtype=np.int64)
        if key.endswith('wrench'):
            out[f'{key}_force'] = np.array(
                [[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for _, m in recs])
            out[f'{key}_torque'] = np.array(
                [[m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for _, m in recs])
        else:
            for field in ('position', 'velocity', 'effort'):
                out[f'{key}_{field}'] = np.array(
                    [list(getattr(m, field)) for _, m in recs], dtype=float)
    return out


def main() -> int:
    """Write ``lockstep_ref_<case>.npz`` for both cases."""
    for case in CASES:
        arrays = record(case)
        path = HERE / f'lockstep_ref_{case}.npz'
        np.savez_compressed(path, **arrays)
        n = {k: len(v) for k, v in arrays.items() if k.endswith('_stamp')}
        print(f'{path.name}: {n}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
