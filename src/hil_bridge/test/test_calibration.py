"""Force-sensor calibration against Wen's thesis section 5.2 (Table 5.1)."""

import numpy as np
import pytest

from hil_bridge.calibration import (
    NEWTON_PER_POUND,
    THESIS_GAIN_V_PER_LB,
    Calibration,
    CalibrationError,
    end_point_gain,
    fit_calibration,
    fit_channel,
    load_calibration,
    save_calibration,
)

# Thesis Table 5.1: weights [lb] and the mean of 500 readings [V], channels 1 (a) and 2 (b).
LOADS_LB = np.arange(8.0)
CH1_V = np.array([0.0903, 0.1034, 0.1204, 0.1365, 0.1542, 0.1732, 0.1892, 0.2064])
CH2_V = np.array([0.0902, 0.1065, 0.1238, 0.1412, 0.1583, 0.1765, 0.1922, 0.2186])
# The table prints voltages to 0.1 mV: each reading is known to +-0.05 mV.
TABLE_HALF_DIGIT_V = 0.5e-4


def _truncate(x, decimals):
    return np.trunc(x * 10**decimals) / 10**decimals


def test_thesis_k_is_the_end_point_slope_of_table_5_1():
    # Section 5.2: K = 0.0165 V/lb (ch 1) and 0.0183 V/lb (ch 2), four decimals, truncated as the
    # thesis prints all its coefficients (Tables 4.1, 5.4).
    for volts, k in zip((CH1_V, CH2_V), THESIS_GAIN_V_PER_LB, strict=True):
        slope = end_point_gain(LOADS_LB, volts)
        assert _truncate(slope, 4) == pytest.approx(k, abs=1e-12)
        # and the table's rounding of the two readings (+-0.05 mV over 7 lb) keeps it there
        assert abs(slope - k) < 1e-4 + 2 * TABLE_HALF_DIGIT_V / 7


def test_least_squares_fit_of_table_5_1():
    # v = K F + v0 by least squares (normal equations written out, independent of lstsq)
    for volts in (CH1_V, CH2_V):
        fit = fit_channel(LOADS_LB, volts)
        n = len(LOADS_LB)
        sx, sy = LOADS_LB.sum(), volts.sum()
        sxx, sxy = LOADS_LB @ LOADS_LB, LOADS_LB @ volts
        k = (n * sxy - sx * sy) / (n * sxx - sx**2)
        assert fit.gain_v_per_n == pytest.approx(k, rel=1e-12)
        assert fit.offset_v == pytest.approx((sy - k * sx) / n, rel=1e-12)
        assert 0.99 < fit.r_squared <= 1.0
    # The least-squares slopes differ from the thesis' K (the end-point slopes): 0.01688 and
    # 0.01789 V/lb against 0.0165 and 0.0183; both are within 0.0005 V/lb, i.e. 3 %.
    cal = fit_calibration(
        np.column_stack([LOADS_LB, LOADS_LB]), np.column_stack([CH1_V, CH2_V]), ['fx', 'fy']
    )
    np.testing.assert_allclose(cal.gain_v_per_n, [0.016879, 0.017887], atol=1e-6)
    np.testing.assert_allclose(cal.gain_v_per_n, THESIS_GAIN_V_PER_LB, atol=5e-4)


def test_fit_in_newtons_from_row_major_service_layout():
    f_n = LOADS_LB * NEWTON_PER_POUND
    flat_f = np.column_stack([f_n, f_n]).ravel()
    flat_v = np.column_stack([CH1_V, CH2_V]).ravel()
    cal = fit_calibration(flat_f, flat_v, ['fx', 'fy'])
    lb = fit_calibration(np.column_stack([LOADS_LB, LOADS_LB]), np.column_stack([CH1_V, CH2_V]),
                         n_channels=2)
    np.testing.assert_allclose(np.array(cal.gain_v_per_n) * NEWTON_PER_POUND, lb.gain_v_per_n)
    np.testing.assert_allclose(cal.offset_v, lb.offset_v)


def test_fit_recovers_a_planted_line_exactly():
    rng = np.random.default_rng(3)
    f = rng.uniform(-30, 30, (12, 2))
    v = f * [0.0037, -0.0041] + [0.09, 0.11]
    cal = fit_calibration(f, v, n_channels=2)
    np.testing.assert_allclose(cal.gain_v_per_n, [0.0037, -0.0041], rtol=1e-10)
    np.testing.assert_allclose(cal.offset_v, [0.09, 0.11], atol=1e-12)
    np.testing.assert_allclose(cal.r_squared, [1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(cal.force(v), f, atol=1e-9)


def test_tare_removes_a_planted_offset():
    cal = Calibration((0.0037, 0.0041), (0.0903, 0.0902))
    drift = np.array([0.0125, -0.007])
    rng = np.random.default_rng(0)
    unloaded = np.array(cal.offset_v) + drift + rng.normal(0, 1e-4, (500, 2))
    tared = cal.tared(unloaded)
    np.testing.assert_allclose(tared.offset_v, np.array(cal.offset_v) + drift, atol=2e-5)
    # a later unloaded reading gives ~0 N; before tare it gave drift / gain (3.4 N, -1.7 N)
    reading = np.array(cal.offset_v) + drift
    np.testing.assert_allclose(tared.force(reading), [0, 0], atol=2e-5 / 0.0037)
    assert np.all(np.abs(cal.force(reading)) > 1.0)
    assert tared.gain_v_per_n == cal.gain_v_per_n


def test_save_and_load_round_trip(tmp_path):
    cal = fit_calibration(np.column_stack([LOADS_LB, LOADS_LB]) * NEWTON_PER_POUND,
                          np.column_stack([CH1_V, CH2_V]), ['fx', 'fy'])
    path = save_calibration(cal, tmp_path / 'sub' / 'cal.yaml')
    text = path.read_text()
    assert 'force_sensor:' in text and 'ros__parameters' in text and 'R^2' in text
    # a params file for the node in any namespace, read as ROS reads it
    from haptic_common.ros_util import load_params_file

    for namespace in ('/', '/arm1'):
        got = {q.name: q.value for q in load_params_file(path, 'force_sensor', namespace)}
        assert got['calibration.gain_v_per_n'] == list(cal.gain_v_per_n)
    back = load_calibration(path)
    assert back.gain_v_per_n == pytest.approx(cal.gain_v_per_n, rel=1e-15)
    assert back.offset_v == pytest.approx(cal.offset_v, rel=1e-15)


@pytest.mark.parametrize(
    ('gain', 'offset', 'word'),
    [
        ((0.0, 0.004), (0.0, 0.0), 'nonzero'),
        ((0.004,), (0.0, 0.0), 'one gain and one offset per channel'),
        ((float('nan'), 0.004), (0.0, 0.0), 'finite'),
        ((), (), 'one gain'),
    ],
)
def test_invalid_calibration_refused(gain, offset, word):
    with pytest.raises(CalibrationError, match=word):
        Calibration(gain, offset)


def test_degenerate_fits_refused(tmp_path):
    with pytest.raises(CalibrationError, match='two different'):
        fit_channel([1.0, 1.0], [0.1, 0.2])
    with pytest.raises(CalibrationError, match='does not respond'):
        fit_channel([0.0, 1.0, 2.0], [0.1, 0.1, 0.1])
    with pytest.raises(CalibrationError, match='rows of 2'):
        fit_calibration([1.0, 2.0, 3.0], [0.1, 0.2, 0.3], n_channels=2)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('foo: 1\n')
    with pytest.raises(CalibrationError, match='no calibration'):
        load_calibration(bad)


def test_force_uses_the_offsets_and_gains_as_given():
    # F = (v - offset) / gain (Wen, thesis, section 5.2) with the offsets and gains made into
    # arrays once: the same bits as converting them at every call, and they cannot be changed.
    cal = Calibration((0.05, -0.04), (0.013, 2.5e-3))
    rng = np.random.default_rng(3)
    for v in rng.normal(size=(50, 2)):
        expected = (v - np.asarray(cal.offset_v)) / np.asarray(cal.gain_v_per_n)
        assert cal.force(v).tobytes() == expected.tobytes()
    offset, gain = cal._arrays
    with pytest.raises(ValueError, match='read-only'):
        offset[0] = 1.0
    assert cal == Calibration((0.05, -0.04), (0.013, 2.5e-3))
