"""Analysis of a synthetic bag with known signals, and the recorder core (ROS-free).

The bag is written by :class:`hil_bridge.recorder.BagRecorder` from messages serialized with the
rosbags typestore, so these tests need neither rclpy nor a running graph.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import yaml

from hil_bridge.recorder import (
    BAG_VERSION,
    BagRecorder,
    RecordingError,
    cdr_stamp_ns,
    haptic_typestore,
    parameter_event_cdr,
)
from hil_bridge.workbench.analysis import (
    AnalysisError,
    acceleration_estimate,
    aligned,
    fit_impedance,
    hold_table,
    load_bag,
    magnitude_error_percent,
    motion_error,
    saturation_count,
    signal_range,
    windows_from_durations,
)

FS = 1000.0
HOLD_S = 1.0
# Forces the VE asks for in the three holds [N] and the relative error of the "measured" force.
HOLD_FORCES = np.array([[20.0, 5.0], [0.0, -30.0], [10.0, 10.0]])
HOLD_ERRORS = np.array([0.05, -0.10, 0.0436])
# Motion part: theory force amplitude [N], frequency [Hz] and constant measurement offset [N].
MOTION_AMPLITUDE = 12.0
MOTION_HZ = 2.0
MOTION_OFFSET = np.array([0.6, -0.8])
# Rendered impedance of the ground truth: F = -(M a + B v + K x) + c.
TRUE_M, TRUE_B, TRUE_K, TRUE_C = 2.5, 30.0, 200.0, 1.5
LIMITS = (88.2, 9.8)


@pytest.fixture(scope='module')
def store():
    return haptic_typestore()


def _stamp(store, ns):
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return store.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)


def _header(store, ns):
    return store.types['std_msgs/msg/Header'](stamp=_stamp(store, ns), frame_id='base_link')


def _vec(store, xy, kind='geometry_msgs/msg/Vector3'):
    return store.types[kind](x=float(xy[0]), y=float(xy[1]), z=0.0)


def _wrench(store, ns, f):
    t = store.types
    return t['geometry_msgs/msg/WrenchStamped'](
        header=_header(store, ns),
        wrench=t['geometry_msgs/msg/Wrench'](force=_vec(store, f), torque=_vec(store, [0, 0])))


def _truth(store, ns, x, v, a, f):
    t = store.types
    return t['haptic_msgs/msg/DeviceGroundTruth'](
        header=_header(store, ns), joint_names=['joint1', 'joint2'],
        position=np.zeros(2), velocity=np.zeros(2), acceleration=np.zeros(2),
        motor_torque=np.zeros(2), friction_torque=np.zeros(2),
        tool_position=_vec(store, x, 'geometry_msgs/msg/Point'), tool_velocity=_vec(store, v),
        tool_acceleration=_vec(store, a), interaction_force=_vec(store, f),
        hand_target=_vec(store, x, 'geometry_msgs/msg/Point'), grip=True)


def _state(store, ns, tau):
    t = store.types
    return t['haptic_msgs/msg/ControllerState'](
        header=_header(store, ns), variant='model_based', joint_names=['joint1', 'joint2'],
        torque_computed=np.asarray(tau, float), torque_sent=np.clip(tau, -1 * np.array(LIMITS),
                                                                    LIMITS),
        term_names=[], terms=np.zeros(0), force_command=_vec(store, [0, 0]),
        saturation_predicted=np.abs(tau) > LIMITS, loop_latency=0.0, input_age_samples=0,
        jacobian_sigma_min=0.1, singularity_guard_active=False, condition_names=[],
        condition_holds=np.zeros(0, bool), passivity_energy=0.0, passivity_control_active=False,
        passivity_damping=0.0, passivity_dissipated_energy=0.0)


def synthetic_signals():
    n_hold = int(HOLD_S * FS) * len(HOLD_FORCES)
    n_motion = 2000
    k = np.arange(1, n_hold + n_motion + 1)
    t = k / FS
    f_ve = np.zeros((len(k), 2))
    f_meas = np.zeros((len(k), 2))
    for i, (f, e) in enumerate(zip(HOLD_FORCES, HOLD_ERRORS, strict=True)):
        sel = slice(i * int(HOLD_S * FS), (i + 1) * int(HOLD_S * FS))
        f_ve[sel] = f
        f_meas[sel] = f * (1.0 + e)
    tm = t[n_hold:] - t[n_hold]
    f_ve[n_hold:, 0] = MOTION_AMPLITUDE * np.sin(2 * np.pi * MOTION_HZ * tm)
    f_ve[n_hold:, 1] = MOTION_AMPLITUDE * np.cos(2 * np.pi * MOTION_HZ * tm)
    f_meas[n_hold:] = f_ve[n_hold:] + MOTION_OFFSET
    # Two frequencies per axis, so that a is not proportional to x (M and K separable).
    x, v, a = (np.zeros((len(k), 2)) for _ in range(3))
    for j, (amp, hz, phase) in enumerate([((0.02, 0.005), (1.5, 7.0), 0.3),
                                          ((0.01, 0.004), (0.8, 5.0), 1.1)]):
        for aa, w in zip(amp, 2 * np.pi * np.array(hz), strict=True):
            x[:, j] += aa * np.sin(w * t + phase)
            v[:, j] += aa * w * np.cos(w * t + phase)
            a[:, j] += -aa * w**2 * np.sin(w * t + phase)
    f_true = -(TRUE_M * a + TRUE_B * v + TRUE_K * x) + TRUE_C
    tau = np.zeros((len(k), 2))
    tau[100:107, 1] = 12.0   # 7 samples above joint 2's 9.8 Nm
    tau[200:203, 0] = -90.0  # 3 samples below joint 1's -88.2 Nm
    return {'k': k, 't': t, 'f_ve': f_ve, 'f_meas': f_meas, 'x': x, 'v': v, 'a': a,
            'f_true': f_true, 'tau': tau, 'n_hold': n_hold}


@pytest.fixture(scope='module')
def synthetic_bag(tmp_path_factory, store):
    sig = synthetic_signals()
    path = tmp_path_factory.mktemp('analysis') / 'bag'
    topics = {
        '/force_sensor/wrench': 'geometry_msgs/msg/WrenchStamped',
        '/virtual_env/wrench': 'geometry_msgs/msg/WrenchStamped',
        '/device/ground_truth': 'haptic_msgs/msg/DeviceGroundTruth',
        '/impedance_controller/state': 'haptic_msgs/msg/ControllerState',
        '/recorder/parameters': 'rcl_interfaces/msg/ParameterEvent',
    }
    rec = BagRecorder(path, topics, store)
    rec.open()
    ser = store.serialize_cdr
    for i, k in enumerate(sig['k']):
        ns = int(k * 1_000_000)
        rec.put('/virtual_env/wrench', ns, bytes(ser(_wrench(store, ns, sig['f_ve'][i]),
                                                     topics['/virtual_env/wrench'])))
        # The sensor misses every 10th sample: alignment must keep the common stamps only.
        if k % 10:
            rec.put('/force_sensor/wrench', ns, bytes(ser(
                _wrench(store, ns, sig['f_meas'][i]), topics['/force_sensor/wrench'])))
        rec.put('/device/ground_truth', ns, bytes(ser(
            _truth(store, ns, sig['x'][i], sig['v'][i], sig['a'][i], sig['f_true'][i]),
            topics['/device/ground_truth'])))
        rec.put('/impedance_controller/state', ns, bytes(ser(
            _state(store, ns, sig['tau'][i]), topics['/impedance_controller/state'])))
    rec.put('/recorder/parameters', 0, parameter_event_cdr(
        store, '/virtual_env', 0, {'K': 200.0, 'model': 'mbk', 'x0': [0.1, 0.2], 'n': 3}))
    rec.set_custom_data('parameters', yaml.safe_dump(
        {'/virtual_env': {'ros__parameters': {'K': 200.0, 'model': 'mbk'}}}))
    stats = rec.close()
    assert stats['total_dropped'] == 0
    return path, sig


def test_bag_metadata_is_rosbag2_v9_mcap(synthetic_bag):
    path, sig = synthetic_bag
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == BAG_VERSION == 9
    assert meta['storage_identifier'] == 'mcap'
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert counts['/virtual_env/wrench'] == len(sig['k'])
    assert counts['/force_sensor/wrench'] == len(sig['k']) - len(sig['k']) // 10


def test_load_bag_arrays_and_parameters(synthetic_bag):
    path, sig = synthetic_bag
    rec = load_bag(path)
    np.testing.assert_allclose(rec['/virtual_env/wrench']['wrench.force'][:, :2], sig['f_ve'])
    np.testing.assert_array_equal(rec['/virtual_env/wrench']['stamp'], sig['k'] * 1_000_000)
    np.testing.assert_allclose(rec['/device/ground_truth']['tool_position'][:, :2], sig['x'])
    assert rec.parameters == {'/virtual_env': {'K': 200.0, 'model': 'mbk'}}
    with pytest.raises(AnalysisError, match='not in'):
        rec['/nope']
    with pytest.raises(AnalysisError, match='no field'):
        rec.field('/virtual_env/wrench', 'nope')


def test_parameter_snapshot_decodes(synthetic_bag):
    path, _ = synthetic_bag
    rec = load_bag(path, ['/recorder/parameters'], keep_messages=True)
    (msg,) = rec.messages['/recorder/parameters']
    values = {p.name: p.value for p in msg.new_parameters}
    assert msg.node == '/virtual_env'
    assert values['K'].type == 3 and values['K'].double_value == 200.0
    assert values['model'].string_value == 'mbk'
    np.testing.assert_allclose(values['x0'].double_array_value, [0.1, 0.2])
    assert values['n'].integer_value == 3


def test_hold_errors_are_the_known_errors(synthetic_bag):
    """Table 5.2 error | |F_meas| - |F_VE| | / |F_VE| of each hold equals the one put in."""
    path, sig = synthetic_bag
    rec = load_bag(path)
    t, f_meas, f_ve, x = aligned(rec, ('/force_sensor/wrench', 'wrench.force'),
                                 ('/virtual_env/wrench', 'wrench.force'),
                                 ('/device/ground_truth', 'tool_position'))
    assert len(t) == len(sig['k']) - len(sig['k']) // 10
    windows = windows_from_durations([HOLD_S] * len(HOLD_FORCES), average_s=0.4)
    rows = hold_table(t, x[:, :2], f_meas[:, :2], f_ve[:, :2], windows)
    for row, f, e in zip(rows, HOLD_FORCES, HOLD_ERRORS, strict=True):
        assert row['error_percent'] == pytest.approx(abs(e) * 100, rel=1e-9)
        assert row['f_theory'] == pytest.approx(np.linalg.norm(f), rel=1e-12)
        assert row['vector_error'] == pytest.approx(abs(e) * np.linalg.norm(f), rel=1e-9)
        assert row['samples'] == 360  # 400 samples of the window minus every 10th


def test_motion_error_is_the_known_error(synthetic_bag):
    """Constant offset c on a rotating force of magnitude A: NRMSE = |c| / A."""
    path, sig = synthetic_bag
    rec = load_bag(path)
    t, f_meas, f_ve = aligned(rec, ('/force_sensor/wrench', 'wrench.force'),
                              ('/virtual_env/wrench', 'wrench.force'))
    sel = t > sig['n_hold'] / FS
    err = motion_error(f_meas[sel, :2], f_ve[sel, :2])
    expected = np.linalg.norm(MOTION_OFFSET) / MOTION_AMPLITUDE * 100
    assert err['nrmse_percent'] == pytest.approx(expected, rel=1e-9)
    assert err['max_abs'] == pytest.approx(np.linalg.norm(MOTION_OFFSET), rel=1e-9)


def test_rendered_impedance_fit_recovers_m_b_k(synthetic_bag):
    path, _ = synthetic_bag
    gt = load_bag(path)['/device/ground_truth']
    fit = fit_impedance(gt['tool_position'][:, :2], gt['tool_velocity'][:, :2],
                        gt['tool_acceleration'][:, :2], gt['interaction_force'][:, :2])
    np.testing.assert_allclose(fit['M'], TRUE_M, rtol=1e-6)
    np.testing.assert_allclose(fit['B'], TRUE_B, rtol=1e-6)
    np.testing.assert_allclose(fit['K'], TRUE_K, rtol=1e-6)
    np.testing.assert_allclose(fit['offset'], TRUE_C, rtol=1e-6)
    assert min(fit['r2']) > 0.999999


def test_saturation_counts(synthetic_bag):
    path, _ = synthetic_bag
    state = load_bag(path)['/impedance_controller/state']
    assert saturation_count(state['torque_computed'], LIMITS) == [3, 7]
    assert int(np.sum(state['saturation_predicted'])) == 10


def test_acceleration_estimate_raw_and_filtered():
    """Backward difference of v = sin(w t): a_k = (v_k - v_k-1) / T, within w^2 T / 2 of cos."""
    t = np.arange(2000) / FS
    w = 2 * np.pi * 2.0
    v = np.sin(w * t)[:, None]
    raw = acceleration_estimate(t, v)
    exact = (np.sin(w * t[1:]) - np.sin(w * t[:-1])) * FS
    np.testing.assert_allclose(raw[1:, 0], exact, rtol=1e-9)
    assert np.max(np.abs(raw[1:, 0] - w * np.cos(w * t[1:]))) < w**2 / FS / 2 * 1.01
    # Noise of std s on v gives raw differences of std s sqrt(2) / T; the 20 Hz filter cuts them.
    rng = np.random.default_rng(1)
    noisy = v + 1e-3 * rng.standard_normal(v.shape)
    raw_n = acceleration_estimate(t, noisy)
    filt = acceleration_estimate(t, noisy, cutoff_hz=20.0)
    assert np.std(raw_n[500:, 0] - raw[500:, 0]) == pytest.approx(1e-3 * np.sqrt(2) * FS,
                                                                  rel=0.1)
    clean = acceleration_estimate(t, v, cutoff_hz=20.0)
    noise_filtered = np.std(filt[500:, 0] - clean[500:, 0])
    assert noise_filtered < 0.05 * np.std(raw_n[500:, 0] - raw[500:, 0])
    assert signal_range(raw_n[500:] - raw[500:])['peak'][0] > 2.5  # [rad/s^2], about 3 sigma
    with pytest.raises(AnalysisError, match='Nyquist'):
        acceleration_estimate(t, v, cutoff_hz=600.0)


def test_magnitude_error_of_zero_theory_is_refused():
    with pytest.raises(AnalysisError, match='undefined'):
        magnitude_error_percent(np.array([1.0, 0.0]), np.zeros(2))
    assert magnitude_error_percent(np.array([3.0, 4.0]), np.array([0.0, 4.0])) == 25.0


def test_cdr_stamp_is_read_without_deserializing(store):
    msg = _wrench(store, 1_234_567_891, [1.0, 2.0])
    data = bytes(store.serialize_cdr(msg, 'geometry_msgs/msg/WrenchStamped'))
    assert cdr_stamp_ns(data) == 1_234_567_891
    with pytest.raises(RecordingError, match='too short'):
        cdr_stamp_ns(b'\x00\x01\x00\x00')


def test_full_queue_drops_and_counts_never_blocks(tmp_path, store):
    rec = BagRecorder(tmp_path / 'bag', {'/w': 'geometry_msgs/msg/WrenchStamped'}, store,
                      queue_size=5)
    data = bytes(store.serialize_cdr(_wrench(store, 1, [0, 0]), 'geometry_msgs/msg/WrenchStamped'))
    rec.open()
    rec._lock.acquire()  # the writer thread is stuck on the disk
    try:
        t0 = time.monotonic()
        results = [rec.put('/w', k, data) for k in range(50)]
        assert time.monotonic() - t0 < 0.5
    finally:
        rec._lock.release()
    stats = rec.close()
    assert results.count(True) <= 6  # 5 queued + at most 1 taken by the writer
    assert stats['received']['/w'] == 50
    assert stats['written']['/w'] + stats['dropped']['/w'] == 50
    assert stats['dropped']['/w'] >= 44
    meta = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    recorded = yaml.safe_load(meta['rosbag2_bagfile_information']['custom_data']['recorder_stats'])
    assert recorded['total_dropped'] == stats['total_dropped']


def test_unknown_type_and_existing_bag_are_refused(tmp_path, store):
    with pytest.raises(RecordingError, match='unknown to the typestore'):
        BagRecorder(tmp_path / 'a', {'/x': 'nope_msgs/msg/Nope'}, store).open()
    (tmp_path / 'b').mkdir()
    with pytest.raises(RecordingError, match='cannot create'):
        BagRecorder(tmp_path / 'b', {}, store).open()
    with pytest.raises(RecordingError, match='queue_size'):
        BagRecorder(tmp_path / 'c', {}, store, queue_size=0)
