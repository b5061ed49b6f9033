"""Butterworth low-pass core against Wen's thesis Tables 4.1 and 5.4 and scipy's lfilter."""

import numpy as np
import pytest
from scipy.signal import freqz, lfilter, lfilter_zi

from haptic_common.filters import (
    ButterworthLowPass,
    FilterConfigError,
    design_butterworth,
    validate_filter_params,
)

# Thesis Table 5.4 (20 Hz cut-off): sample rate -> b(1), b(2), b(3), a(2), a(3), as printed.
TABLE_5_4 = {
    1000.0: ('0.00362168', '0.00724336', '0.00362168', '-1.82269495', '0.83718165'),
    800.0: ('0.0055427', '0.0110854', '0.0055427', '-1.7786317', '0.8008026'),
    500.0: ('0.01335920', '0.02671840', '0.01335920', '-1.64745998', '0.70089678'),
    200.0: ('0.06745527', '0.13491054', '0.06745527', '-1.14298050', '0.41280159'),
}
# Thesis Table 4.1 (1 kHz): cut-off -> b(1), b(2), b(3), a(2), a(3), as printed.
TABLE_4_1 = {
    10.0: ('0.0009', '0.0018', '0.0009', '-1.9111', '0.9149'),
    20.0: ('0.00362', '0.0072', '0.00362', '-1.8226', '0.83718'),
}
# The one printed digit the design does not give: Table 5.4, 1 kHz, a(2) prints ...495 where
# the 2nd-order Butterworth has -1.8226949252 (Table 4.1 prints -1.8226 for the same number).
TABLE_5_4_LAST_DIGIT_OFF = {(1000.0, 3): 3}


def _ulp(printed: str) -> float:
    decimals = len(printed.split('.')[1])
    return 10.0**-decimals


def _coefficients(b, a):
    return [b[0], b[1], b[2], a[1], a[2]]


@pytest.mark.parametrize('rate', sorted(TABLE_5_4))
def test_table_5_4_coefficients_to_the_printed_digits(rate):
    # eq 4.12 coefficients, 2nd order, 20 Hz. The thesis truncates (Matlab's digits cut, not
    # rounded): |printed - exact| < one unit of the last printed digit.
    b, a = design_butterworth(2, 20.0, rate)
    assert a[0] == 1.0
    for i, (printed, value) in enumerate(zip(TABLE_5_4[rate], _coefficients(b, a), strict=True)):
        units = TABLE_5_4_LAST_DIGIT_OFF.get((rate, i), 1)
        assert abs(float(printed) - value) < units * _ulp(printed), (rate, i, printed, value)


@pytest.mark.parametrize('cutoff', sorted(TABLE_4_1))
def test_table_4_1_coefficients_to_the_printed_digits(cutoff):
    b, a = design_butterworth(2, cutoff, 1000.0)
    for printed, value in zip(TABLE_4_1[cutoff], _coefficients(b, a), strict=True):
        assert abs(float(printed) - value) < _ulp(printed), (cutoff, printed, value)


def test_unit_dc_gain():
    for rate in TABLE_5_4:
        b, a = design_butterworth(2, 20.0, rate)
        assert b.sum() / a.sum() == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize('order', [1, 2, 4])
def test_running_filter_step_equals_lfilter(order):
    lp = ButterworthLowPass(order, 20.0, 1000.0, n_channels=2)
    x = np.zeros((400, 2))
    x[50:, 0] = 1.0
    x[100:, 1] = -2.5
    y = np.array([lp.update(row) for row in x])
    ref = lfilter(lp.b, lp.a, x, axis=0)
    np.testing.assert_allclose(y, ref, atol=1e-13)
    # 2nd-order Butterworth step: overshoot about 4.3 %, settles at the step height.
    assert y[-1, 0] == pytest.approx(1.0, abs=1e-6)


def test_running_filter_frequency_response_equals_scipy():
    rate, cutoff = 1000.0, 20.0
    lp = ButterworthLowPass(2, cutoff, rate)
    n = 4000
    t = np.arange(n) / rate
    for f in (5.0, 20.0, 60.0):
        lp.reset()
        y = np.array([lp.update(v)[0] for v in np.sin(2 * np.pi * f * t)])
        tail = slice(n // 2, n)  # after the transient
        ref = np.sin(2 * np.pi * f * t[tail])
        # least-squares amplitude and phase of the steady-state output
        basis = np.column_stack([np.sin(2 * np.pi * f * t[tail]), np.cos(2 * np.pi * f * t[tail])])
        (c_s, c_c), *_ = np.linalg.lstsq(basis, y[tail], rcond=None)
        gain = np.hypot(c_s, c_c)
        _, h = freqz(lp.b, lp.a, worN=[f], fs=rate)
        assert gain == pytest.approx(abs(h[0]), rel=1e-6), f
        assert np.arctan2(c_c, c_s) == pytest.approx(np.angle(h[0]), abs=1e-6), f
        assert ref.shape == y[tail].shape
    # -3 dB at the cut-off (Butterworth)
    _, h = freqz(lp.b, lp.a, worN=[cutoff], fs=rate)
    assert abs(h[0]) == pytest.approx(1 / np.sqrt(2), rel=1e-9)


def test_reset_to_level_is_steady_state():
    lp = ButterworthLowPass(2, 20.0, 1000.0, n_channels=2)
    lp.reset([0.09, -0.3])
    for _ in range(10):
        np.testing.assert_allclose(lp.update([0.09, -0.3]), [0.09, -0.3], atol=1e-14)
    np.testing.assert_allclose(lp.state, np.outer(lfilter_zi(lp.b, lp.a), [0.09, -0.3]))


@pytest.mark.parametrize(
    'change', [{'cutoff_hz': 10.0}, {'order': 4}, {'sample_rate': 500.0}, {'order': 0}]
)
def test_parameter_change_does_not_jump(change):
    lp = ButterworthLowPass(2, 20.0, 1000.0)
    x = 1.0 + 0.01 * np.sin(np.arange(300) * 0.05)
    for v in x:
        y_prev = lp.update(v)[0]
    lp.set_params(**change)
    y_next = lp.update(x[-1])[0]
    # the output continues from where it was: a step of at most b0 * |x - y| plus the signal's
    # own motion, far below the 1.0 a restart from zero state would give
    assert abs(y_next - y_prev) < 0.01


def test_order_zero_is_pass_through():
    lp = ButterworthLowPass(0, 20.0, 1000.0, n_channels=2)
    np.testing.assert_array_equal(lp.update([3.0, -1.0]), [3.0, -1.0])


@pytest.mark.parametrize(
    ('order', 'cutoff', 'rate', 'word'),
    [
        (-1, 20.0, 1000.0, 'filter_order'),
        (2, 500.0, 1000.0, 'Nyquist'),
        (2, 600.0, 1000.0, 'Nyquist'),
        (2, 0.0, 1000.0, 'cutoff_hz'),
        (2, 20.0, 0.0, 'sample_rate'),
        (9, 20.0, 1000.0, 'filter_order'),
    ],
)
def test_invalid_parameters_refused_with_reason(order, cutoff, rate, word):
    with pytest.raises(FilterConfigError, match=word):
        validate_filter_params(order, cutoff, rate)


def test_failed_set_params_keeps_filter():
    lp = ButterworthLowPass(2, 20.0, 1000.0)
    b = lp.b.copy()
    with pytest.raises(FilterConfigError):
        lp.set_params(cutoff_hz=700.0)
    np.testing.assert_array_equal(lp.b, b)
    assert lp.cutoff_hz == 20.0


def test_the_filter_is_the_workstations_one_butterworth():
    import haptic_common.filters as shared

    assert ButterworthLowPass is shared.ButterworthLowPass
    assert FilterConfigError is shared.FilterConfigError
