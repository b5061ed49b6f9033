"""The fault suite in realtime (in process) and as processes (SIGKILL), short forms.

Safety properties only, no timing (the machine is shared): the motors reach the safe torque,
nothing above the limits is applied, the loop recovers with no step beyond the limits, and the
device's counts add up (every stepped sample published or counted as not published). The
recorder's faults leave the loop alone and say why the recording stopped; on the realtime UDP
link a silent target zeroes its D/A on its own, in process and with udp_rig and the target each
their own process (the faults on the wire between them).
"""

import json
import signal

import numpy as np
import pytest

from hil_bridge.workbench.faults_modes import (
    SHORT_REALTIME,
    mode_table,
    mode_tables,
    run_mode_faults,
    run_process_fault,
    run_process_udp_fault,
)


@pytest.fixture(scope='module')
def realtime(tmp_path_factory):
    out = tmp_path_factory.mktemp('faults_rt')
    res = run_mode_faults(out, 'realtime', SHORT_REALTIME, short=True)
    print('\n' + mode_tables(res))
    return out, {r['fault']: r for r in res}


def test_recovery_is_judged_once_the_loop_is_back_within_a_grace(monkeypatch):
    # A loaded machine may stall in the last samples of the planned run: the run goes on until
    # the same criterion holds over its newest samples, at most RECOVERY_GRACE_S.
    from hil_bridge.workbench import faults_modes as fm

    monkeypatch.setattr(fm, 'RECOVERY_GRACE_S', 0.3)
    spun = []

    class Graph:
        def spin_for(self, seconds):
            spun.append(seconds)

    tau = {k: np.array([1.0, 0.5]) for k in range(1, 100)}
    for k in range(71, 100):  # a stall: zero torque on the last 29 samples
        tau[k] = np.zeros(2)
    assert fm._recovered(tau, list(range(50, 100)), 1.0) == (pytest.approx(1 / 30), False)
    assert fm._recovered(tau, list(range(50, 71)), 1.0) == (1.0, False)  # fewer than 30
    assert fm._recovered(tau, list(range(40, 71)), 1.0) == (1.0, True)
    assert fm._recovered(tau, list(range(40, 71)), 0.5) == (1.0, False)  # guard not passing
    calls = iter([False, False, True])
    extra = fm._spin_until_recovered(Graph(), 1.5, lambda: next(calls))
    assert spun == [1.5, 0.05, 0.05] and extra < 0.3
    spun.clear()
    extra = fm._spin_until_recovered(Graph(), 1.5, lambda: False)  # never back: the whole grace
    assert extra >= 0.3 and spun[0] == 1.5


def test_realtime_report_written(realtime):
    out, res = realtime
    data = json.loads((out / 'metrics_realtime.json').read_text())
    graph = [n for n in SHORT_REALTIME if not n.startswith('udp_')]
    link = [n for n in SHORT_REALTIME if n.startswith('udp_')]
    assert [r['fault'] for r in data] == ['baseline', *graph, 'udp_baseline', *link]
    # two tables (graph, link): a header and a baseline each, then a row per fault
    assert (out / 'report_realtime.md').read_text().count('\n| ') == len(SHORT_REALTIME) + 4
    assert {p.name for p in out.glob('fault_realtime_*.png')} == {
        f'fault_realtime_{n}.png' for n in SHORT_REALTIME}


def test_realtime_faults_safe_within_limits_and_recovered(realtime):
    _, res = realtime
    # "Recovered" asks for torque on 80 % of the last samples: on the wall clock that needs a
    # machine that keeps up with the loop; each run goes on (RECOVERY_GRACE_S at most) until it
    # does, so that a stall in the tail is not taken for a loop that did not recover. When even
    # the runs without fault do not (a shared machine at a high load), only the safety
    # properties and the torque coming back are required.
    keeps_up = res['baseline']['recovered'] and res['udp_baseline']['recovered']
    for name, r in res.items():
        assert r['within_limits'], name
        if r['expect'] != 'clip':  # an over-limit fault holds the limit: the step back from it
            assert r['step_within_limits'], name  # to the hold torque may reach 2 x the limit
        assert r['samples_to_torque_again'] is not None, name  # the motors commanded again
        if keeps_up:
            assert r['recovered'], (name, r['tail_with_torque'], r['guard_tail_passing'])
        if not name.startswith('udp_'):
            assert r['counts_add_up'], (name, r['published_plus_not_published'], r['counts'])
        if not name.startswith('udp_'):  # 0 corrupted bags (a full disk's once recovered)
            assert r['bag_ok'], (name, r['bag_error'])
            assert r['bag_recovered'] == (name == 'disk_full'), name
        if r['expect'] in ('zero', 'clip'):
            assert r['safe_reached'], name
            assert r['samples_to_safe'] is not None and r['samples_to_safe'] >= 0, name


def test_realtime_counted_where_refused(realtime):
    _, res = realtime
    assert res['torque_nan']['guard_counts']['nan'] > 0
    assert res['estop']['guard_counts']['disabled'] > 0
    # Within a sample: the guard's output for every changed command, at that command's stamp,
    # is the safe torque (the device applies it when it arrives: samples to safe).
    over = res['torque_over_limit']
    assert over['guard_counts']['clip'] > 0 and over['injected_messages'] > 0
    safe, seen = over['guard_safe_at_sample']
    assert seen > 0 and safe == seen and over['guard_samples_to_safe'] == 0
    assert res['torque_nan']['guard_safe_at_sample'][0] == res['torque_nan'][
        'guard_safe_at_sample'][1] > 0
    # NaN volts on /force_sensor/raw: dropped and counted by the force sensor, motors unaffected
    assert res['raw_nan']['force_sensor_dropped'] > 0 and res['raw_nan']['injected_messages'] > 0
    # Without the guard nothing commands the device: it zeroes its motors on its own and counts.
    assert res['kill_guard']['counts_during']['command_timeouts'] > 0
    # A full disk stops the recording with its reason; the loop goes on (recovered, above).
    rec = res['disk_full']['recorder']
    assert rec['failed'].startswith('disk full') and rec['dropped'] > 0
    # A silent link: the realtime target zeroes its D/A on its own (nothing else can) and counts.
    silence = res['udp_silence']
    assert silence['safe_reached'] and silence['stale_steps'] > 0
    assert silence['link']['silences'] == 1


def test_processes_recorder_disk_full_stops_the_recording_not_the_loop(tmp_path):
    """The recorder process's file limited to what it has written (every write fails then)."""
    r = run_process_fault('disk_full', n_samples=120, k0=60, length=15, workdir=tmp_path)
    print('\n' + mode_table([r]))
    assert r['within_limits'] and r['step_within_limits'] and r['recovered']
    assert r['samples_stepped'] >= 120 and r['counts_add_up']
    assert 'File too large' in r['recorder']['failed'], r['recorder']
    assert r['recorder']['dropped'] > 0 and r['recorder']['written'] > 0
    assert r['bag_ok'] and r['bag_recovered'] and r['bag_read'] > 0, r['bag_error']


@pytest.mark.parametrize('fault', ['kill_guard'])  # kill_controller, kill_recorder: full suite
def test_processes_node_sigkilled(tmp_path, fault):
    r = run_process_fault(fault, n_samples=120, k0=60, length=15, workdir=tmp_path)
    print('\n' + mode_table([r]))
    assert r['victim_returncode'] == -signal.SIGKILL
    assert r['within_limits'] and r['step_within_limits']
    assert r['safe_reached'] and r['recovered']
    assert r['samples_to_torque_again'] is not None  # the restarted node commands again
    assert r['counts']['missed_commands'] >= 1  # the device stepped with zero torque
    assert r['counts_add_up']
    assert r['bag_ok'] and not r['bag_recovered'], r['bag_error']
    assert r['bag_read'] == r['recorder']['written']
    if fault == 'kill_controller':
        assert r['guard_counts']['stale'] > 0  # the guard's watchdog zeroed the motors


@pytest.mark.parametrize('fault', ['udp_silence', 'udp_foreign'])
def test_processes_udp_link_fault_on_the_wire(tmp_path, fault):
    """udp_rig and a realtime udp_sim_target as processes; the fault on the wire between them."""
    r = run_process_udp_fault(fault, duration_s=2.0, t_fault_s=0.6, length_s=0.3,
                              workdir=tmp_path)
    print('\n' + mode_tables([r]))
    link, relay = r['link'], r['relay']
    assert r['within_limits'] and r['step_within_limits'], r['max_abs_tau_run']
    assert r['returncodes']['udp_sim_target'] == 0  # stopped by SIGINT, its counts printed
    assert r['samples_to_torque_again'] is not None  # the motors commanded again after it
    # Every state frame the rig took came through the wire from the target.
    assert 0 < link['frames_received'] <= relay['states_passed']
    if fault == 'udp_silence':
        # Both ways lost: the rig stops the loop, its disable is lost too; only the target can
        # zero its D/A, and does so on its own (stale commands), then the loop goes on.
        assert relay['states_dropped'] > 0 and relay['commands_dropped'] > 0
        assert link['silences'] == 1 and r['silence_detected_s'] is not None
        assert r['safe_reached'] and r['stale_steps'] > 0
        assert r['target_zero_after_last_command_s'] is not None
    else:
        # Valid frames from a third socket: refused and counted by the rig, never taken.
        assert 0 < link['frames_foreign'] <= r['foreign_sent']
        assert relay['states_dropped'] == relay['commands_dropped'] == 0
