"""The ``workstation`` executable: the loop's nodes in one process on one executor.

- lockstep: the workstation's nodes give the same messages as the separate-node graph of the
  same parameters (the lockstep reference of test_lockstep_reference.py, recorded from separate
  nodes before the workstation existed);
- realtime (short): every published sample is answered and the counts of ``/device/timing`` add
  up (no assertion on timing: the machines are shared);
- the executable: started with a shipped params file, it runs, answers ``~/start`` and ends on
  SIGINT/SIGTERM with zero torque acknowledged (exit code 0).
"""

from __future__ import annotations

import dataclasses
import re
import signal
from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import WrenchStamped
from graph_util import lockstep_reference_maker, lockstep_workstation_params
from haptic_msgs.msg import LoopTiming
from rclpy.exceptions import ParameterException
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from haptic_common.isolation import isolated_context
from haptic_common.lockstep import LockstepGraph
from haptic_common.ros_util import stamp_to_ns
from haptic_common.testing import NodeHarness, RosProcess, installed
from hil_bridge.workbench import experiment
from hil_bridge.workbench.scenario import load_scenario, run_points
from hil_bridge.workstation import Workstation, WorkstationError, params_files

DATA = Path(__file__).resolve().parent / 'data'
CONFIG = Path(__file__).resolve().parents[1] / 'src' / 'hil_bridge' / 'config'
N_LOCKSTEP = 300


def test_params_files_are_read_from_the_ros_arguments():
    argv = ['workstation', '--ros-args', '--params-file', 'a.yaml', '-p', 'x:=1',
            '--params-file', 'b.yaml', '--', '--params-file', 'not_ros.yaml']
    assert params_files(argv) == [Path('a.yaml'), Path('b.yaml')]


def test_a_bad_selection_is_refused_with_what_is_allowed():
    with isolated_context() as ctx, pytest.raises(WorkstationError, match='one of'):
        Workstation(ctx, overrides={'workstation': {'controller': 'pid'}})


def test_realtime_scheduling_parameters_are_checked_at_start():
    with isolated_context() as ctx:
        with pytest.raises(WorkstationError, match='do not exist: this machine has CPUs 0 to'):
            Workstation(ctx, overrides={'workstation': {'cpus': [4096]}})
        with pytest.raises(ParameterException, match='realtime_priority'):  # rclpy's range
            Workstation(ctx, overrides={'workstation': {'realtime_priority': 120}})
        station = Workstation(ctx, overrides={'workstation': {'realtime_priority': 80,
                                                              'cpus': [0]}})
        try:
            assert (station.realtime_priority, station.cpus) == (80, [0])
        finally:
            station.destroy()


def test_lockstep_workstation_gives_the_messages_of_the_separate_node_graph():
    maker = lockstep_reference_maker()
    ref = np.load(DATA / 'lockstep_ref_impedance.npz')
    point = run_points(load_scenario(maker.CASES['impedance']), short=True)[0]
    point = dataclasses.replace(point, duration=N_LOCKSTEP / point.sample_rate)
    overrides = experiment.graph_params(point, False)
    overrides['haptic_device']['command_timeout'] = 600.0  # no zero-torque step on a slow machine
    overrides['workstation'] = {'device': 'haptic_device', 'controller': 'impedance'}
    with isolated_context() as ctx:
        station = Workstation(ctx, overrides=overrides)
        try:
            assert [n.get_name() for n in station.nodes] == [
                'haptic_device', 'force_sensor', 'virtual_env', 'impedance_controller',
                'torque_guard']
            with LockstepGraph(station.nodes, context=ctx) as graph:
                probes = {
                    'joint_states': graph.probe('/joint_states', JointState),
                    'device_torque_cmd': graph.probe('/device/torque_cmd', JointState),
                    'sensor_wrench': graph.probe('/force_sensor/wrench', WrenchStamped),
                    've_wrench': graph.probe('/virtual_env/wrench', WrenchStamped),
                }
                graph.wait_for_matched(timeout=30.0)
                graph.run(N_LOCKSTEP, timeout=300.0)
        finally:
            station.destroy()
    for key, recs in probes.items():
        assert len(recs) == N_LOCKSTEP, key
        np.testing.assert_array_equal([s for s, _ in recs], ref[f'{key}_stamp'][:N_LOCKSTEP])
        if key.endswith('wrench'):
            got = [[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for _, m in recs]
            np.testing.assert_allclose(got, ref[f'{key}_force'][:N_LOCKSTEP], rtol=1e-9,
                                       atol=1e-12, err_msg=key)
        else:
            for field in ('position', 'velocity', 'effort'):
                got = [list(getattr(m, field)) for _, m in recs]
                np.testing.assert_allclose(got, ref[f'{key}_{field}'][:N_LOCKSTEP], rtol=1e-9,
                                           atol=1e-12, err_msg=f'{key} {field}')


def test_realtime_workstation_records_every_published_sample_in_process(tmp_path):
    # the recorder's subscriptions are served in process (nothing of the loop goes over DDS):
    # every sample the device published is in the bag, with its command, none dropped
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader

    files = [CONFIG / 'workstation_realtime.yaml']
    bag = tmp_path / 'bag'
    with isolated_context() as ctx:
        station = Workstation(ctx, files, overrides={
            'haptic_device': {'autostart': False}, 'workstation': {'recorder': True},
            'recorder': {'output': str(bag)}})
        try:
            with LockstepGraph(station.nodes, context=ctx) as graph:
                graph.wait_for_matched(timeout=30.0)
                graph.start()
                graph.spin_for(1.0)
                station.device.destroy_timer(station.device._timer)  # stop stepping
                graph.spin_for(0.3)  # the commands of the last samples arrive
            stats = station.recorder.close_bag()
        finally:
            station.destroy()
    assert stats['total_dropped'] == 0 and not stats['write_error'], stats
    topics: dict[str, list] = {}
    with Reader(bag) as reader:
        for conn, stamp, raw in reader.messages():
            topics.setdefault(conn.topic, []).append((stamp, raw))
    timing = [deserialize_message(raw, LoopTiming) for _, raw in topics['/device/timing']]
    last = timing[-1]
    published = [stamp for stamp, _ in topics['/joint_states']]
    assert len(published) > 50
    assert len(published) == len(timing) == last.samples_stepped - last.samples_not_published
    answered = {stamp for stamp, _ in topics['/device/torque_cmd']}
    assert not [s for s in published if s not in answered]


def test_realtime_workstation_answers_every_published_sample_and_counts_add_up():
    files = [CONFIG / 'workstation_realtime.yaml']
    with isolated_context() as ctx:
        station = Workstation(ctx, files, overrides={'haptic_device': {'autostart': False}})
        try:
            assert station.device.clock_mode == 'realtime'
            with LockstepGraph(station.nodes, context=ctx) as graph:
                states = graph.probe('/joint_states', JointState)
                commands = graph.probe('/device/torque_cmd', JointState)
                timing = graph.probe('/device/timing', LoopTiming)
                graph.wait_for_matched(timeout=30.0)
                graph.start()
                graph.spin_for(1.5)
                station.device.destroy_timer(station.device._timer)  # stop stepping
                graph.spin_for(0.2)  # the commands of the last samples arrive
            stepped = station.device.k
        finally:
            station.destroy()
    published = [s for s, _ in states]
    answered = {s for s, _ in commands}
    assert len(published) > 50
    missing = [s for s in published if s not in answered]
    assert not missing, f'{len(missing)} of {len(published)} published samples not answered'
    msgs = [m for _, m in timing]
    assert [stamp_to_ns(m.header.stamp) for m in msgs] == published
    for i, m in enumerate(msgs):
        assert m.clock_mode == 'realtime' and m.samples_stepped == m.sample
        # every stepped sample is published or counted as not published
        assert (i + 1) + m.samples_not_published == m.samples_stepped
        assert m.late_commands + m.command_timeouts <= m.samples_stepped
    assert msgs[-1].sample == stepped
    last = msgs[-1]
    ages = np.array([m.command_age_samples for m in msgs if m.command_age_samples >= 0])
    print(f'\nworkstation realtime 1 kHz (in-process probe, shared machine): {stepped} stepped, '
          f'{len(published)} published, not published {last.samples_not_published}, deadline '
          f'misses {last.deadline_misses}, late commands {last.late_commands}, timeouts '
          f'{last.command_timeouts}, command age median {np.median(ages):.0f} '
          f'p99 {np.percentile(ages, 99):.0f} samples')


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_executable_runs_and_ends_with_zero_torque_acknowledged(tmp_path, sig):
    (exe,) = installed('hil_bridge', 'workstation', on_missing=pytest.skip)
    params = lockstep_workstation_params(tmp_path)
    data = yaml.safe_load(params.read_text())
    data['/**/workstation']['ros__parameters']['cpu_latency_us'] = 0
    params.write_text(yaml.safe_dump(data))
    with NodeHarness() as h, RosProcess(exe, params_file=params) as proc:
        states = h.record(JointState, '/joint_states')
        h.spin_until(lambda: h.matched(states), timeout=30.0, process=proc)
        reply = h.call(Trigger, '/haptic_device/start', Trigger.Request(), timeout=30.0)
        assert reply.success, reply.message
        h.spin_until(lambda: len(states) >= 20, timeout=30.0, process=proc,
                     message=lambda: f'{len(states)} samples')
        code = proc.stop(sig)
    assert code == 0, proc.output
    assert 'zero torque acknowledged' in proc.output
    # the CPU wake-up latency asked of the power management, or the reason it was refused
    assert ('CPU wake-up latency held at 0 us' in proc.output
            or 'the CPUs keep their idle states' in proc.output), proc.output
    # the start's objects frozen out of the cyclic garbage collector (its full collections)
    frozen = re.search(r'(\d+) objects of the start kept out of the garbage collector',
                       proc.output)
    assert frozen and int(frozen.group(1)) > 10_000, proc.output
