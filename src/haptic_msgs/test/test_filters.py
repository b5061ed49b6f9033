"""The one Butterworth low-pass (Wen, thesis, section 4.6, eqs 4.10-4.12) against scipy.signal."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from haptic_common.filters import (
    ButterworthLowPass,
    FilterConfigError,
    butterworth_sos,
    design_butterworth,
)


@pytest.mark.parametrize('order', [1, 2, 3, 4, 6])
def test_per_sample_output_equals_sosfilt_and_lfilter(order):
    # Per-sample sections equal scipy.signal.sosfilt from the steady state of the first input
    # (sosfilt_zi), and lfilter on the same transfer function (lfilter_zi), to rounding.
    rng = np.random.default_rng(order)
    x = 0.3 + rng.normal(size=(500, 3))
    lp = ButterworthLowPass(order, 35.0, 1000.0, n_channels=3)
    y = np.array([lp.update(row) for row in x])
    sos = signal.butter(order, 35.0, fs=1000.0, output='sos')
    zi = signal.sosfilt_zi(sos)[:, :, None] * x[0][None, None, :]
    ref_sos, _ = signal.sosfilt(sos, x, axis=0, zi=zi)
    np.testing.assert_allclose(y, ref_sos, rtol=1e-12, atol=1e-12)
    # The transfer-function form loses digits as the order grows (why the filter runs in
    # sections): 1e-9 up to order 4, 1e-7 at order 6.
    tol = 1e-9 if order <= 4 else 1e-7
    b, a = signal.butter(order, 35.0, fs=1000.0)
    ref_ba, _ = signal.lfilter(b, a, x, axis=0, zi=np.outer(signal.lfilter_zi(b, a), x[0]))
    np.testing.assert_allclose(y, ref_ba, rtol=tol, atol=tol)


@pytest.mark.parametrize('order', [1, 2, 4, 8])
@pytest.mark.parametrize('rate', [200.0, 500.0, 1000.0])
def test_magnitude_at_the_cutoff_is_minus_3_db(order, rate):
    # Butterworth magnitude |H| = 1 / sqrt(1 + (f / fc)^(2n)) of the analog prototype; the
    # bilinear design pre-warps the cut-off, so the digital filter has exactly 1/sqrt(2) at fc
    # (Wen, thesis, section 4.6: the force sensor's 2nd-order filter at 20 Hz).
    fc = 20.0
    _, h = signal.sosfreqz(butterworth_sos(order, fc, rate), worN=[fc], fs=rate)
    assert abs(h[0]) == pytest.approx(1.0 / np.sqrt(1.0 + (fc / fc) ** (2 * order)), rel=1e-9)


def test_magnitude_of_the_running_filter_follows_the_butterworth_curve():
    # Steady-state gain of the running filter at f against |H| = 1/sqrt(1+(f_w/fc_w)^(2n)) with
    # the bilinear transform's warped frequencies f_w = tan(pi f / fs) (exact for the digital
    # Butterworth, Wen thesis eq 4.10).
    rate, fc, order = 1000.0, 20.0, 2
    n = 4000
    t = np.arange(n) / rate
    for f in (5.0, 20.0, 60.0):
        lp = ButterworthLowPass(order, fc, rate)
        y = np.array([lp.update(v)[0] for v in np.sin(2 * np.pi * f * t)])
        tail = slice(n // 2, n)
        basis = np.column_stack([np.sin(2 * np.pi * f * t[tail]), np.cos(2 * np.pi * f * t[tail])])
        (c_s, c_c), *_ = np.linalg.lstsq(basis, y[tail], rcond=None)
        ratio = np.tan(np.pi * f / rate) / np.tan(np.pi * fc / rate)
        assert np.hypot(c_s, c_c) == pytest.approx(1.0 / np.sqrt(1.0 + ratio ** (2 * order)),
                                                   rel=1e-6), f


def test_thesis_table_5_4_at_1_khz():
    # Wen, thesis, Table 5.4 (20 Hz, 1 kS/s): b = 0.00362168 0.00724336 0.00362168,
    # a = 1 -1.82269495 0.83718165 (the thesis truncates; a(2) is off by 3 in its last digit).
    b, a = design_butterworth(2, 20.0, 1000.0)
    np.testing.assert_allclose(b, [0.00362168, 0.00724336, 0.00362168], atol=1e-8)
    np.testing.assert_allclose(a, [1.0, -1.82269495, 0.83718165], atol=4e-8)


def test_state_is_lfilters_state_of_the_transfer_function():
    # The sections' state expressed as lfilter's zi of (b, a): continuing with lfilter from it
    # gives the running filter's next outputs.
    rng = np.random.default_rng(1)
    lp = ButterworthLowPass(4, 50.0, 1000.0, n_channels=2)
    for row in rng.normal(size=(100, 2)):
        lp.update(row)
    nxt = rng.normal(size=(20, 2))
    expected, _ = signal.lfilter(lp.b, lp.a, nxt, axis=0, zi=lp.state)
    np.testing.assert_allclose([lp.update(r) for r in nxt], expected, rtol=1e-9, atol=1e-12)


def test_channels_follow_the_input_when_not_given():
    lp = ButterworthLowPass(2, 20.0, 1000.0, n_channels=None)
    assert isinstance(lp.update(1.5), float)
    assert lp.update(1.5) == pytest.approx(1.5, abs=1e-12)
    lp.reset()
    assert lp.update(np.array([1.0, 2.0, 3.0])).shape == (3,)


def test_parameter_change_restarts_at_the_last_output():
    lp = ButterworthLowPass(2, 20.0, 1000.0)
    for _ in range(100):
        y = lp.update(0.7)[0]
    lp.set_params(order=4, cutoff_hz=10.0)
    assert lp.update(0.7)[0] == pytest.approx(y, abs=1e-12)
    lp.set_params(order=0)
    assert lp.update(-3.0)[0] == -3.0


def test_take_state_continues_the_same_order_and_restarts_another():
    a = ButterworthLowPass(2, 20.0, 1000.0, n_channels=2)
    ref = ButterworthLowPass(2, 20.0, 1000.0, n_channels=2)
    for k in range(50):
        a.update([np.sin(0.1 * k), 1.0])
        ref.update([np.sin(0.1 * k), 1.0])
    b = ButterworthLowPass(2, 20.0, 1000.0, n_channels=2)
    b.take_state(a)
    np.testing.assert_array_equal(b.update([0.3, 1.0]), ref.update([0.3, 1.0]))
    c = ButterworthLowPass(3, 20.0, 1000.0, n_channels=2)
    c.take_state(a)
    np.testing.assert_allclose(c.update(a._y_last), a._y_last, atol=1e-12)


_values = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False) | st.sampled_from(
    [0.0, -0.0, 1e-300, -1e300, float('inf'), float('nan')])


@settings(max_examples=60, deadline=None)
@given(order=st.integers(0, 8), channels=st.integers(1, 4),
       cutoff=st.floats(1.0, 400.0), data=st.data())
def test_samples_stepped_in_floats_equal_the_ndarray_sections_bit_for_bit(
        order, channels, cutoff, data):
    # The per-sample path steps the sections in Python floats; the ndarray form (_step, the
    # transposed direct form II of sosfilt on every channel at once, from sosfilt_zi times the
    # first input) must give the same bits, NaN and infinities included.
    lp = ButterworthLowPass(order, cutoff, 1000.0, n_channels=channels)
    rows = data.draw(st.lists(st.lists(_values, min_size=channels, max_size=channels),
                              min_size=1, max_size=40))
    first = np.array(rows[0])
    with np.errstate(all='ignore'):  # NaN and infinities on purpose
        z = lp._zi_unit[:, :, None] * first[None, None, :]
    for row in rows:
        v = np.array(row)
        with np.errstate(all='ignore'):
            expected = lp._step(z, v) if order else v
        got = lp.update(v)
        assert isinstance(got, np.ndarray) and got.shape == (channels,)
        np.testing.assert_array_equal(got, expected)
        np.testing.assert_array_equal(lp._z, z)


@settings(max_examples=30, deadline=None)
@given(order=st.integers(1, 4), x=st.lists(_values, min_size=1, max_size=30))
def test_a_scalar_channel_follows_the_ndarray_sections_bit_for_bit(order, x):
    # n_channels=None and a scalar input (the acceleration estimates): a float out, the same
    # bits as the ndarray sections on one channel.
    lp = ButterworthLowPass(order, 20.0, 1000.0, n_channels=None)
    with np.errstate(all='ignore'):  # NaN and infinities on purpose
        z = lp._zi_unit[:, :, None] * np.array([x[0]])[None, None, :]
    for value in x:
        with np.errstate(all='ignore'):
            expected = lp._step(z, np.array([value]))[0]
        got = lp.update(value)
        assert type(got) is float
        np.testing.assert_array_equal(got, expected)


@pytest.mark.parametrize(
    ('args', 'word'),
    [
        ((-1, 20.0, 1000.0), 'filter_order'),
        ((9, 20.0, 1000.0), 'filter_order'),
        ((2.5, 20.0, 1000.0), 'filter_order'),
        ((2, 500.0, 1000.0), 'Nyquist'),
        ((2, 1e-6, 1000.0), 'cutoff_hz'),
        ((2, float('nan'), 1000.0), 'cutoff_hz'),
        ((2, 20.0, 0.0), 'sample_rate'),
    ],
)
def test_invalid_designs_refused_with_reason(args, word):
    with pytest.raises(FilterConfigError, match=word):
        ButterworthLowPass(*args)


def test_bad_channel_count_refused():
    with pytest.raises(FilterConfigError, match='n_channels'):
        ButterworthLowPass(2, 20.0, 1000.0, n_channels=0)
