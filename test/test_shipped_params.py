"""shipped_params() of every loop node is what the node has after a start with its shipped file.

Each node is started in process as ``ros2 run <pkg> <exe> --ros-args --params-file <file>``
starts it (the file given to the context's ROS arguments, read by rcl), at the root and in a
namespace, spun, and asked for every declared parameter: the values must be those
:func:`hil_bridge.loop_nodes.shipped_params` gives, the overlay of the file on the declared
defaults. Its tools (the experiments, the maps, the workstation) pass those values to the nodes,
so a wrong overlay would silently run other parameters than a ``ros2 run`` does.
"""

from __future__ import annotations

import pytest
import rclpy
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import SingleThreadedExecutor

from haptic_common.params import plain
from hil_bridge.loop_nodes import (
    LOOP_NODES,
    START_ONLY,
    LoopNodeError,
    declaration,
    node_classes,
    shipped_params,
    shipped_params_file,
    start_defaults,
)


def _start(node: str, namespace: str, extra: dict, monkeypatch) -> dict:
    """Every declared parameter of ``node`` after a start with its shipped file (and ``extra``)."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')  # the node hears nothing else
    args = ['--ros-args', '--params-file', str(shipped_params_file(node))]
    if namespace != '/':
        args += ['-r', f'__ns:={namespace}']
    for name, value in extra.items():
        args += ['-p', f'{name}:={value}']
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=args)
    try:
        instance = node_classes()[node](context=ctx)
        try:
            assert instance.get_namespace() == namespace
            executor = SingleThreadedExecutor(context=ctx)
            executor.add_node(instance)
            executor.spin_once(timeout_sec=0.05)
            out = {}
            for name in declaration(node).names():
                try:
                    out[name] = plain(instance.get_parameter(name).value)
                except ParameterUninitializedException:  # declared without a value
                    out[name] = None
            return out
        finally:
            instance.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('namespace', ['/', '/arm1'])
@pytest.mark.parametrize('node', sorted(LOOP_NODES))
def test_shipped_params_are_what_the_node_starts_with(node, namespace, tmp_path, monkeypatch):
    extra: dict = {}
    if node == 'recorder':
        extra['output'] = str(tmp_path / 'bag')  # its default: a folder named after the time
    if node == 'udp_rig':
        extra['local_port'] = 0  # any free port: the test shares the machine
    actual = _start(node, namespace, extra, monkeypatch)
    expected = shipped_params(node, namespace)
    expected.update(extra)
    unset = sorted(set(actual) - set(expected))
    # Only parameters declared without a value (unset optional arrays) are not in the overlay.
    assert unset == sorted(n for n, s in zip(declaration(node).names(), declaration(node),
                                             strict=True) if s.default is None), unset
    assert all(actual[n] is None for n in unset)
    assert {n: actual[n] for n in expected} == expected


def test_the_recorders_output_is_named_at_start_and_left_out():
    assert 'output' not in shipped_params('recorder')
    assert START_ONLY == {'recorder': ('output',)}


def test_start_defaults_are_the_urdfs():
    from haptic_device_sim.arm import ArmModel

    arm = ArmModel()
    limits = [float(x) for x in arm.torque_limits]
    assert start_defaults('haptic_device') == {
        'motor.torque_limits': limits, 'arm.link_lengths': list(arm.link_lengths),
        'arm.link_masses': list(arm.link_masses)}
    assert start_defaults('udp_rig') == {'motor.torque_limits': limits}
    assert start_defaults('torque_guard') == {'torque_limits': limits}
    assert start_defaults('virtual_env') == {}


def test_shipped_params_are_a_new_dict_each_time():
    a = shipped_params('virtual_env')
    a['wall_position'].append(1.0)
    a['M'] = 7.0
    b = shipped_params('virtual_env')
    assert b['M'] == 2.0 and len(b['wall_position']) == 2


def test_an_unknown_node_is_refused_with_the_known_ones():
    with pytest.raises(LoopNodeError, match='known:.*haptic_device'):
        shipped_params('haptic_devic')
