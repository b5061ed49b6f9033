"""Butterworth low-pass and filtered derivative (Wen's thesis, section 4.6, Table 4.1)."""

import numpy as np
import pytest
from scipy import signal

from haptic_common.filters import ButterworthLowPass
from haptic_controllers.estimators import EstimatorError, FilteredDerivative


def test_coefficients_match_thesis_table_4_1():
    # Thesis Table 4.1, 2nd-order Butterworth at 1 kS/s, eq 4.12: b(1..3), a(2..3).
    table = {
        10.0: ([0.0009, 0.0018, 0.0009], [-1.9111, 0.9149]),
        20.0: ([0.00362, 0.0072, 0.00362], [-1.8226, 0.83718]),
    }
    for cutoff, (b_ref, a_ref) in table.items():
        b, a = ButterworthLowPass(2, cutoff, 1000.0).ba
        assert a[0] == pytest.approx(1.0)
        # The table is rounded to 4 decimals (b at 10 Hz: 0.000945 printed as 0.0009).
        np.testing.assert_allclose(b, b_ref, rtol=0.0, atol=1e-4)
        np.testing.assert_allclose(a[1:], a_ref, rtol=0.0, atol=1e-4)


def test_per_sample_update_equals_lfilter_on_vectors():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(400, 2))
    lp = ButterworthLowPass(3, 35.0, 1000.0, n_channels=None)
    y = np.array([lp.update(row) for row in x])
    # The first sample initialises the state at steady state for x[0] (scipy's lfilter_zi).
    b, a = signal.butter(3, 35.0, fs=1000.0)
    zi = signal.lfilter_zi(b, a)
    ref = np.column_stack([signal.lfilter(b, a, x[:, j], zi=zi * x[0, j])[0] for j in range(2)])
    np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-12)


def test_constant_input_passes_without_transient_and_reset_restarts():
    lp = ButterworthLowPass(2, 20.0, 1000.0, n_channels=None)
    assert all(lp.update(1.5) == pytest.approx(1.5, abs=1e-12) for _ in range(50))
    lp.reset()
    assert lp.update(-2.0) == pytest.approx(-2.0, abs=1e-12)


def test_filtered_derivative_of_a_ramp_converges_to_its_slope():
    fs = 1000.0
    d = FilteredDerivative(fs, 20.0, 2)
    assert d.update(0.7) == 0.0  # no previous sample
    slope = np.array([3.0, -0.5])
    out = [d.update(0.7 + slope * k / fs) for k in range(1, 400)]
    np.testing.assert_allclose(out[-1], slope, rtol=1e-6)
    # The 20 Hz filter lags: the first samples are well below the slope.
    assert abs(out[0][0]) < 0.1 * slope[0]


def test_filtered_derivative_of_a_slow_sine_is_its_cosine_with_the_filter_delay():
    fs, f0 = 1000.0, 1.0
    d = FilteredDerivative(fs, 20.0, 2)
    t = np.arange(3000) / fs
    y = np.array([d.update(np.sin(2 * np.pi * f0 * tk)) for tk in t])
    # Group delay of the 2nd-order Butterworth at low frequency: sqrt(2) / (2 pi fc), plus half a
    # sample for the backward difference.
    delay = np.sqrt(2.0) / (2 * np.pi * 20.0) + 0.5 / fs
    ref = 2 * np.pi * f0 * np.cos(2 * np.pi * f0 * (t - delay))
    np.testing.assert_allclose(y[1000:], ref[1000:], atol=0.01 * 2 * np.pi * f0)


@pytest.mark.parametrize(
    ('fs', 'fc', 'order'),
    [(1000.0, 500.0, 2), (1000.0, 0.0, 2), (1000.0, -3.0, 2), (0.0, 10.0, 2), (1000.0, 20.0, 0),
     (1000.0, 20.0, 2.5)],
)
def test_bad_designs_are_refused_with_reason(fs, fc, order):
    with pytest.raises(EstimatorError, match='must'):
        FilteredDerivative(fs, fc, order)


def test_the_low_pass_is_the_workstations_one_butterworth():
    assert isinstance(FilteredDerivative(1000.0, 35.0, 3).lowpass, ButterworthLowPass)
