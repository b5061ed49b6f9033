"""``haptic_experiment plot BAG``: the standard plots of an experiment's bag and of a rig's.

The first bag is recorded by a short in-process experiment (every loop topic); the second holds
what a rig without simulator ground truth records (joint states and the device timing only), so
the tool path comes from the arm model's forward kinematics and the force plot is skipped.
"""

from __future__ import annotations

import numpy as np
import pytest

from hil_bridge.recorder import BagRecorder, haptic_typestore
from hil_bridge.workbench import bagplot, experiment

PLOTS = {'forces.png', 'tool_path.png', 'torques.png', 'timing.png'}


@pytest.fixture(scope='module')
def experiment_bag(tmp_path_factory):
    out = tmp_path_factory.mktemp('plot')
    summary = experiment.run_scenario('slow_motion', out, short=True, progress=False,
                                      plots=False)
    return out / summary['points'][0]['bag']


def test_plot_of_an_experiment_bag(experiment_bag, tmp_path, capsys):
    rc = experiment.main(['plot', str(experiment_bag), '--out', str(tmp_path)])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    assert {p.name for p in tmp_path.iterdir()} == PLOTS
    for name in PLOTS:
        assert (tmp_path / name).stat().st_size > 10_000  # a drawn figure, not an empty one
    assert '/force_sensor/wrench' in printed and '1000.0 Hz' in printed
    assert 'skipped' not in printed


def test_plot_window_and_bad_bag(experiment_bag, tmp_path, capsys):
    figures, notes, rec = bagplot.plot_bag(experiment_bag, tmp_path, start=0.2, stop=0.5)
    t = rec['/joint_states']['t']
    assert t[0] >= 0.2 and t[-1] < 0.5 and len(figures) == 4 and not notes
    assert experiment.main(['plot', str(tmp_path / 'nope')]) == 2
    assert 'not a rosbag2 bag' in capsys.readouterr().err


def test_plot_of_a_rig_bag_without_ground_truth(tmp_path):
    from haptic_device_sim.arm import ArmModel

    store = haptic_typestore()
    t = store.types
    bag = tmp_path / 'rig'
    rec = BagRecorder(bag, {'/joint_states': 'sensor_msgs/msg/JointState',
                            '/device/timing': 'haptic_msgs/msg/LoopTiming'}, store)
    rec.open()
    qs = []
    for k in range(1, 501):
        ns = k * 2_000_000  # 500 Hz
        sec, nsec = divmod(ns, 1_000_000_000)
        header = t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id='')
        q = np.array([0.3 * np.sin(k / 100), np.pi / 2 + 0.2 * np.cos(k / 80)])
        qs.append(q)
        rec.put('/joint_states', ns, bytes(store.serialize_cdr(t['sensor_msgs/msg/JointState'](
            header=header, name=['joint1', 'joint2'], position=q, velocity=np.zeros(2),
            effort=np.zeros(2)), 'sensor_msgs/msg/JointState')))
        rec.put('/device/timing', ns, bytes(store.serialize_cdr(t['haptic_msgs/msg/LoopTiming'](
            header=header, clock_mode='realtime', sample=k, missed_commands=0,
            deadline_misses=k // 100, lateness=1e-5 * (k % 7), command_age_samples=1,
            refused_commands=0, samples_stepped=k, samples_not_published=0, late_commands=0,
            command_timeouts=0), 'haptic_msgs/msg/LoopTiming')))
    rec.close()
    figures, notes, rec = bagplot.plot_bag(bag)
    assert {p.name for p in figures} == {'tool_path.png', 'timing.png'}
    assert any(n.startswith('forces:') for n in notes)
    assert any(n.startswith('torques:') for n in notes)
    assert (bag / 'plots' / 'tool_path.png').is_file()
    # The path is the arm model's forward kinematics of the recorded joint positions.
    xy, target, source = bagplot.tool_path(rec)
    arm = ArmModel()
    expected = np.array([arm.forward_kinematics(q)[:2] for q in qs])
    assert source.startswith('forward kinematics') and target is None
    np.testing.assert_allclose(xy, expected, atol=1e-12)
