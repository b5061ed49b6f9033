"""The faults family, short form: one fault of each kind injected into the running graph.

Every fault within a sample (NaN, over-limit, e-stop) gives the safe torque at that very sample;
a killed controller gives zero torque at once (the device steps with zero when no command
comes); nothing above the limits is ever applied; the loop recovers when the fault ends; every
refusal is counted where it happened; a full disk stops the recording, not the loop.
"""

import json

import pytest

from hil_bridge.workbench.faults import (
    FAULT_NAMES,
    RIG_TARGET_TIMEOUT_S,
    SHORT_FAULTS,
    fault_table,
    run_faults,
    udp_fault_table,
)


@pytest.fixture(scope='module')
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp('faults')
    res = run_faults(out, SHORT_FAULTS, short=True, plots=True)
    print('\n' + fault_table([r for r in res if r['fault'] in FAULT_NAMES]))
    print('\n' + udp_fault_table([r for r in res if r['fault'] not in FAULT_NAMES]))
    return out, {r['fault']: r for r in res}


def test_outputs_written(results):
    out, res = results
    assert (out / 'report.md').read_text().count('| ') > len(SHORT_FAULTS)
    data = json.loads((out / 'metrics.json').read_text())
    assert [f['fault'] for f in data['faults']] == list(SHORT_FAULTS)
    for name in SHORT_FAULTS:
        assert (out / f'fault_{name}.png').stat().st_size > 1000


def test_every_fault_safe_within_limits_and_recovered(results):
    _, res = results
    for name, r in res.items():
        assert r['samples_reached'] >= r['samples'], name
        assert r['within_limits'], name
        assert r['recovered'], name
        if name not in FAULT_NAMES:
            continue
        assert r['within_limits'], name
        assert r['step_within_limits'], name
        assert r['recovered'], name
        if r['expect'] in ('zero', 'clip'):
            assert r['samples_to_safe'] == 0, (name, r['samples_to_safe'])


def test_counted_where_refused(results):
    _, res = results
    length = res['torque_nan']['k1'] - res['torque_nan']['k0']
    assert res['torque_nan']['guard_counts']['nan'] >= length
    assert res['torque_over_limit']['guard_counts']['clip'] >= length
    assert res['estop']['guard_counts']['disabled'] >= length
    assert res['kill_controller']['device_missed_commands'] >= 1
    burst = res['param_burst']['parameter_changes']
    assert burst['raised'] == 0 and burst['refused'] > 0 and burst['accepted'] > 0
    assert res['disk_full']['recorder']['failed'].startswith('disk full')
    assert res['disk_full']['recorder']['dropped'] > 0
    assert res['torque_nan']['recorder']['dropped'] == 0


def test_every_bag_reads_completely(results):
    # 0 corrupted bags: every run's bag opens and reads completely with rosbags; the one a full
    # disk stopped after `haptic_experiment recover`, with at least what the recorder kept.
    out, res = results
    graph = [r for r in res.values() if r['fault'] in FAULT_NAMES]
    for r in graph:
        assert r['bag_ok'], (r['fault'], r['bag_error'])
        assert r['bag_recovered'] == bool(r['recorder']['failed']), r['fault']
    assert res['torque_nan']['bag_read'] == res['torque_nan']['recorder']['written']
    assert res['disk_full']['bag_recovered'] and res['disk_full']['bag_read'] > 0
    assert ', 0 corrupted.' in (out / 'report.md').read_text()


def test_link_faults_counted_and_silence_stops_the_loop(results):
    _, res = results
    loss = res['udp_loss']
    assert loss['link']['frames_lost'] + loss['link']['frames_duplicated'] > 0
    assert loss['link']['frames_lost'] <= loss['target']['frames_dropped']
    # the judge of the graph's faults on the target's steps: the silence gives the target's
    # zero, the loss expects no safe torque; nothing beyond the limits, during or after
    assert loss['samples_to_safe'] is None and loss['step_within_limits']
    silence = res['udp_silence']
    assert silence['samples_to_safe'] is not None and silence['zero_steps_during'] > 0
    assert silence['max_abs_tau_during'] is not None and silence['step_within_limits']
    assert silence['link']['silences'] == 1
    assert RIG_TARGET_TIMEOUT_S <= silence['silence_detected_s'] < RIG_TARGET_TIMEOUT_S + 1.0
