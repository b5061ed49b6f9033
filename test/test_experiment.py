"""haptic_experiment: every shipped scenario in its short form, one with every node as a process.

Each short run goes through the whole path a user takes (graph, recorder, bag, analysis,
metrics.json, report.md, plots) and its metrics are checked against what the scenario is about:
the Table 5.2 columns of the holds, the damping ratio of the M-B sweep, the Butterworth redesign
at each rate, saturation under the stiff environment, and a clean loop (no missed command, no
recorder drop, every sample in the bag).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from hil_bridge.workbench import experiment
from hil_bridge.workbench.analysis import load_bag
from hil_bridge.workbench.scenario import ScenarioError, list_scenarios, load_scenario, run_points

SCENARIOS = [p.stem for p in list_scenarios()]


def test_the_thesis_scenarios_are_shipped():
    assert set(experiment.DEMO_SCENARIOS) <= set(SCENARIOS)
    assert {'static_holds', 'slow_motion', 'noise_filter', 'mb_sweep', 'sampling_rate',
            'extremes', 'admittance_static', 'admittance_mb_sweep'} <= set(SCENARIOS)


def test_static_holds_cover_table_5_2_and_mb_sweep_table_5_3():
    holds = load_scenario('static_holds')
    points = [tuple(p) for p in holds.operator['points']]
    assert len(points) >= 8
    for xy in [(0.3624, 0.07919), (0.353, 0.09599), (0.343, 0.1046), (0.3443, 0.1167),
               (0.3379, 0.1186), (0.3504, 0.09359), (0.3608, 0.1089), (0.3528, 0.1286)]:
        assert xy in points
    runs = run_points(load_scenario('mb_sweep'))
    pairs = {(r.extra['M'], r.extra['B']) for r in runs}
    assert {(2.0, 16.0), (2.0, 20.0), (2.0, 24.0), (2.0, 30.0), (2.0, 32.0), (4.0, 18.0),
            (4.0, 24.0), (4.0, 30.0), (4.0, 32.0), (4.0, 40.0), (4.0, 60.0)} <= pairs
    for r in runs:  # zeta = B / (2 sqrt(K M)), K = 200 N/m
        assert r.extra['zeta'] == pytest.approx(r.extra['B'] / (2 * math.sqrt(200 * r.extra['M'])))
    rates = sorted({r.sample_rate for r in run_points(load_scenario('sampling_rate'))})
    assert rates == [200.0, 500.0, 800.0, 1000.0]
    # chapter 5 scenarios run the thesis' law (no friction compensation), the project's law
    # (friction compensated) as runs named so
    for name in ('mb_sweep', 'noise_filter', 'sampling_rate', 'extremes'):
        for r in run_points(load_scenario(name)):
            comp = r.params['impedance_controller']['coulomb_friction']
            assert (comp != [0.0, 0.0]) == ('project law' in r.label or 'fc=' in r.label), r.label


def test_bad_scenarios_are_refused(tmp_path):
    with pytest.raises(ScenarioError, match='no scenario'):
        load_scenario('no_such_scenario')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: bad\nparams: {no_such_node: {a: 1}}\noperator: {profile: hold, '
                   'points: [[0.3, 0.1]], hold_s: 1.0}\n')
    with pytest.raises(ScenarioError, match='unknown node'):
        load_scenario(bad)
    bad.write_text('name: bad\nsample_rate: 20000\n')
    with pytest.raises(ScenarioError, match='sample_rate'):
        load_scenario(bad)
    bad.write_text('just a string\n')
    with pytest.raises(ScenarioError, match='a scenario file must be a mapping of keys, got str'):
        load_scenario(bad)


def _check_run(summary, out):
    assert (out / 'metrics.json').is_file() and (out / 'report.md').is_file()
    assert list(out.glob('*.png'))
    stored = json.loads((out / 'metrics.json').read_text())
    assert stored['scenario'] == summary['scenario']
    for point in summary['points']:
        n = round(point['duration'] * point['sample_rate'])
        assert point['samples'] == n, point['label']
        assert point['run']['missed_commands'] == 0
        assert point['recorder_dropped'] == 0
        assert (out / point['bag'] / 'metadata.yaml').is_file()
    return stored


@pytest.mark.parametrize('name', SCENARIOS)
def test_scenario_short_form_runs_and_produces_its_metrics(name, tmp_path):
    scenario = load_scenario(name)
    summary = experiment.run_scenario(scenario, tmp_path, short=True, progress=False)
    _check_run(summary, tmp_path)
    points = summary['points']
    assert len(points) == len(run_points(scenario, short=True))
    if scenario.report == 'holds':
        for row in points[0]['holds']:
            assert row['f_theory'] > 5.0  # the springs are stretched at every hold point
            # The tool settles near the hold point the hand aims at (compensated for F / k_h).
            assert math.hypot(row['x'] - row['x_target'], row['y'] - row['y_target']) < 0.01
            assert 0.0 <= row['error_percent'] < 50.0
    else:
        for p in points:
            assert math.isfinite(p['motion_error_percent'])
            assert p['acc_raw_peak'] and p['acc_filtered_peak']
    if scenario.theory == 'mbk':  # the three errors of docs/chapter5.md, side by side
        for p in points:
            for key in ('error_project_percent', 'error_thesis_percent',
                        'error_magnitude_percent'):
                assert math.isfinite(p[key]), (p['label'], key)
        assert 'thesis-style' in (tmp_path / 'report.md').read_text()
    if scenario.report == 'mb_sweep' and scenario.controller == 'impedance':
        for p in points:  # the linear model of the model-based law predicts the rendered force
            assert p['model_force_error_percent'] < 10.0, p['label']
    if scenario.report == 'noise':
        by = {p['label']: p for p in points}
        assert max(by['unfiltered']['torque_computed_peak']) > max(
            by['filtered 20 Hz']['torque_computed_peak'])
    if scenario.report == 'extremes':
        stiff = points[0]
        assert sum(stiff['saturation_samples']) > 0  # a motor at its torque limit (Fig 5.25)
    if scenario.report == 'rates':
        text = (tmp_path / 'report.md').read_text()
        assert '0.00362168' in text  # Table 5.4 at 1 kS/s, redesigned Butterworth beside it


def test_processes_mode_runs_every_node_as_its_own_process(tmp_path):
    code = experiment.main(['run', 'static_holds', '--short', '--processes', '--out',
                            str(tmp_path)])
    assert code == 0
    stored = json.loads((tmp_path / 'metrics.json').read_text())
    assert stored['mode'] == 'processes'
    point = stored['points'][0]
    assert all(rc == 0 for rc in point['run']['returncodes'].values()), point['run']
    assert set(point['run']['returncodes']) == {
        'recorder', 'torque_guard', 'impedance_controller', 'virtual_env', 'force_sensor',
        'haptic_device'}
    # Separate processes match each other pair by pair and each side on its own: the device is
    # started only once every node answered ~/ready (its readers and writers matched), so no
    # sample is lost at the start, and each node delivers what it published before it stops.
    n = round(point['duration'] * point['sample_rate'])
    assert point['samples'] == n, point['run']
    assert point['run']['missed_commands'] == 0, point['run']
    assert point['run']['ready_rounds'] >= 2, point['run']  # endpoints asked, then the graph
    assert len(point['holds']) == 2
    # The recorder, in its own process, found every node and stored its parameters.
    rec = load_bag(tmp_path / point['bag'], ['/recorder/parameters'])
    assert {'/haptic_device', '/force_sensor', '/virtual_env', '/impedance_controller',
            '/torque_guard', '/recorder'} <= set(rec.parameters)
    assert rec.parameters['/virtual_env']['model'] == 'two_spring'


def test_processes_without_recorder_run_the_loop_alone(tmp_path):
    """``run_processes(record=False)`` (the bench's recorder-off row): the loop's five processes
    only, every sample stepped and answered, no bag written."""
    point = run_points(load_scenario('static_holds'), short=True)[0]
    point = dataclasses.replace(point, duration=0.3)
    bag = tmp_path / 'runs' / 'bag'
    info = experiment.run_processes(point, bag, record=False)
    assert set(info['returncodes']) == {
        'torque_guard', 'impedance_controller', 'virtual_env', 'force_sensor', 'haptic_device'}
    assert all(rc == 0 for rc in info['returncodes'].values()), info
    assert info['samples'] == point.n_samples and info['missed_commands'] == 0, info
    assert not bag.exists()


def test_realtime_short_run_produces_its_metrics_and_the_device_timing(tmp_path):
    """static_holds short (1.2 s) with the device on the wall clock, every node in this process.

    The in-process graph need not keep up with 1 kHz: deadline misses are a figure to print, not a
    pass/fail on speed. What must hold: the metrics, report and plots are written, the hold table
    has its rows, and the device published its realtime timing (clock mode, sample index, stamps
    one period apart per sample, a non-decreasing deadline-miss count).
    """
    summary = experiment.run_scenario('static_holds', tmp_path, realtime=True, short=True,
                                      progress=False)
    assert (tmp_path / 'metrics.json').is_file() and (tmp_path / 'report.md').is_file()
    assert list(tmp_path.glob('*.png'))
    stored = json.loads((tmp_path / 'metrics.json').read_text())
    assert stored['mode'] == summary['mode'] == 'in-process, realtime'
    (point,) = stored['points']
    assert point['recorder_dropped'] == 0
    assert len(point['holds']) == 2
    for row in point['holds']:
        assert row['f_theory'] > 5.0  # the springs are stretched at every hold point
        assert math.isfinite(row['f_meas']) and math.isfinite(row['error_percent'])
    timing = load_bag(tmp_path / point['bag'], ['/device/timing'])['/device/timing']
    samples, stamps = timing['sample'], timing['stamp']
    assert len(samples) > 0 and set(timing['clock_mode']) == {'realtime'}
    assert np.all(np.diff(samples) > 0)
    period_ns = round(1e9 / point['sample_rate'])
    assert np.array_equal(np.diff(stamps), np.diff(samples) * period_ns)
    misses = timing['deadline_misses']
    # missed deadlines never decrease; periods the loop had to skip count too, so they may
    # outnumber the samples published
    assert np.all(np.diff(misses) >= 0) and misses[0] >= 0
    assert np.all(np.isfinite(timing['lateness']))
    assert point['run']['samples'] >= samples[-1]
    print(f'\nrealtime static_holds short: {point["run"]["samples"]} device samples in '
          f'{point["run"]["run_wall_s"]:.2f} s wall, deadline misses {misses[-1]} of '
          f'{samples[-1]}, lateness median {np.median(timing["lateness"]) * 1e3:.3f} ms, '
          f'{point["samples"]} complete samples analysed')


def test_cli_list(capsys):
    assert experiment.main(['list']) == 0
    out = capsys.readouterr().out
    for name in SCENARIOS:
        assert name in out
