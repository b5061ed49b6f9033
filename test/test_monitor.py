"""``haptic_monitor`` against a running in-process graph, and its frame rendering.

The graph (device, force sensor, VE, impedance controller, guard) runs in lockstep in one
isolated context; the monitor's node joins it after the loop's topics are matched, as it would
join a running lab graph, and is spun with it.
"""

from __future__ import annotations

import re
import time
from types import SimpleNamespace

import pytest
from rclpy.node import Node

from haptic_common.isolation import isolated_context
from haptic_common.lockstep import LockstepGraph
from hil_bridge.loop_nodes import node_classes
from hil_bridge.monitor import LoopView, MonitorNode, parse_set_command, render
from hil_bridge.workbench import experiment
from hil_bridge.workbench.scenario import RunPoint


def _point() -> RunPoint:
    return RunPoint(
        index=0, label='monitor', sample_rate=1000.0,
        params={'virtual_env': {'model': 'mbk', 'K': 200.0, 'B': 40.0, 'M': 2.0},
                'impedance_controller': {'variant': 'open_loop'}},
        operator={'profile': 'sinusoid', 'amplitude': 0.02, 'frequency_hz': 0.5,
                  'direction': [1.0, 0.0]},
        duration=1.0, settle_s=0.1, theory='ve_wrench', controller='impedance')


def _spin_until(graph, condition, timeout=5.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end and not condition():
        graph.spin_for(0.05)
    return condition()


def test_monitor_on_a_running_graph():
    params = experiment.graph_params(_point())
    classes = node_classes()
    with isolated_context() as ctx:
        nodes = [classes[name](context=ctx, parameter_overrides=experiment._overrides(values))
                 for name, values in params.items()]
        with LockstepGraph(nodes, context=ctx) as graph:
            graph.wait_for_matched(timeout=30.0)
            node = Node('haptic_monitor', context=ctx, start_parameter_services=False)
            monitor = MonitorNode(node, graph.spin_for)
            graph.add(node)
            graph.run(300, timeout=60.0)
            view = monitor.view
            assert _spin_until(graph, lambda: 'K' in view.ve_params and view.device)
            frame = render(view, time.monotonic(), width=200)
            assert '/haptic_device  lockstep  sample 300' in frame
            rate = float(re.search(r'LOOP   rate ([\d.]+) Hz', frame).group(1))
            assert rate > 0.0
            assert 'GUARD  ENABLED' in frame
            assert 'model mbk' in frame and 'K 200' in frame and 'M 2' in frame
            assert 'impedance_controller  variant open_loop' in frame
            assert re.search(r'FORCE  rendered \(VE\) \[ *-?\d', frame)
            # The monitor publishes nothing on the loop's topics.
            published = {t for t, _ in node.get_publisher_names_and_types_by_node(
                'haptic_monitor', '/')}
            assert published <= {'/rosout', '/parameter_events'}, published

            # e-stop, then enable again.
            assert monitor.key('e')
            assert _spin_until(graph, lambda: 'emergency stop' in view.message)
            graph.run(20)
            graph.spin_for(0.1)
            assert view.guard_enabled is False
            assert 'E-STOP' in render(view, time.monotonic(), width=200)
            monitor.key('n')
            assert _spin_until(graph, lambda: view.message == 'torque enabled')

            # A refused parameter shows the node's reason; an accepted one shows the new value.
            for ch in 'pvirtual_env K -5\n':
                monitor.key(ch)
            assert _spin_until(graph, lambda: view.message.startswith('refused'))
            assert 'K = -5' in view.message
            for ch in 'pvirtual_env K 300\n':
                monitor.key(ch)
            assert _spin_until(graph, lambda: view.message == 'virtual_env K = 300')
            assert _spin_until(graph, lambda: view.ve_params.get('K') == 300.0)
            assert 'K 300' in render(view, time.monotonic(), width=200)
            monitor.key('p')
            for ch in 'nosuchnode K 1\n':
                monitor.key(ch)
            assert 'does not answer' in view.message

            # s on a running loop: the graph is ready, the device's answer is shown.
            monitor.key('s')
            assert _spin_until(graph, lambda: view.message.startswith('start'))
            assert view.message == 'start refused: already started', view.message
            assert not monitor.key('q')


def test_start_waits_for_every_node_to_answer_ready(monkeypatch):
    # As haptic_ctl start: s asks every node's ~/ready first and starts only a ready graph;
    # --no-wait-ready (wait_ready=False) starts at once.
    from rclpy.executors import SingleThreadedExecutor

    from haptic_common.readiness import add_ready_service
    from haptic_device_sim.device_node import DeviceNode
    from hil_bridge import monitor as monitor_module

    monkeypatch.setattr(monitor_module, 'READY_TIMEOUT_S', 1.0)
    with isolated_context() as ctx:
        device = DeviceNode(context=ctx)
        blocker = Node('rig_check', context=ctx)
        waiting = ['the rig is not armed']
        add_ready_service(blocker, extra=lambda expected: list(waiting))
        node = Node('haptic_monitor', context=ctx, start_parameter_services=False)
        executor = SingleThreadedExecutor(context=ctx)
        for n in (device, blocker, node):
            executor.add_node(n)

        def spin_for(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.02)

        def spin_until(condition, timeout=10.0):
            end = time.monotonic() + timeout
            while time.monotonic() < end and not condition():
                spin_for(0.05)
            return condition()

        try:
            monitor = MonitorNode(node, spin_for)
            view = monitor.view
            assert spin_until(lambda: view.device == '/haptic_device')
            assert spin_until(lambda: len([n for n, _ in node.get_service_names_and_types()
                                           if n.endswith('/ready')]) == 2)
            monitor.key('s')
            assert view.message.startswith('start refused, graph not ready: '), view.message
            assert '/rig_check: the rig is not armed' in view.message
            spin_for(0.2)
            assert not device.started
            waiting.clear()  # ready now
            view.message = ''
            monitor.key('s')
            assert spin_until(lambda: view.message.startswith('start'))
            assert view.message == 'start: lockstep loop started at 1000 Hz', view.message
            assert device.started
            # The opt-out: a graph that is not ready is started anyway.
            other = DeviceNode(context=ctx, namespace='/arm2')
            executor.add_node(other)
            waiting.append('the rig is not armed')
            node2 = Node('haptic_monitor', namespace='/arm2', context=ctx,
                         start_parameter_services=False)
            executor.add_node(node2)
            quick = MonitorNode(node2, spin_for, wait_ready=False)
            quick.view.message = ''
            assert spin_until(lambda: quick.view.device == '/arm2/haptic_device')
            quick.key('s')
            assert spin_until(lambda: quick.view.message.startswith('start'))
            assert other.started
        finally:
            executor.shutdown()
            for n in list(executor.get_nodes()):
                n.destroy_node()


def test_render_of_a_silent_graph_and_of_the_prompt():
    view = LoopView()
    frame = render(view, 100.0)
    assert '(no device found)' in frame
    assert 'silent: no /device/timing yet' in frame
    assert 'GUARD  no /torque_guard/status' in frame
    timing = SimpleNamespace(clock_mode='realtime', sample=10, deadline_misses=2,
                             missed_commands=1, refused_commands=0, lateness=0.0012,
                             command_age_samples=1)
    view.on_timing(99.5, timing)
    timing.sample = 510
    view.on_timing(100.0, timing)
    frame = render(view, 100.2, width=200)
    assert 'rate 1000.0 Hz' in frame and 'deadline misses 2' in frame
    assert 'lateness 1.20 ms' in frame and 'sample 510' in frame
    assert 'silent: no /device/timing for 2.0 s' in render(view, 102.0, width=200)
    view.prompt = 'virtual_env K 3'
    assert 'set> virtual_env K 3_' in render(view, 100.2)
    force = SimpleNamespace(x=1.0, y=2.0)
    view.on_force(100.0, 've', 5, force)
    view.on_force(100.0, 'meas', 5, SimpleNamespace(x=1.0, y=2.5))
    assert view.force_rms(100.1) == pytest.approx(0.5)
    assert len(render(view, 100.1, width=40).splitlines()[0]) <= 40


def test_set_command_needs_node_name_value():
    assert parse_set_command('virtual_env x0 [0.3, 0.1]') == ('virtual_env', 'x0', '[0.3, 0.1]')
    with pytest.raises(ValueError, match='NODE NAME VALUE'):
        parse_set_command('virtual_env K')
