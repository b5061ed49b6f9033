"""Bounds on the isotropic bandwidth (Lee et al. 2004, 3.1) that no compensator passes.

Known answers: the discrete Bode sensitivity integral's closed form for a stable loop with a
sample of delay, the deadbeat sensitivity ``1 - z^-1``, and the linear programme over FIR Youla
parameters rising towards (never above) the integral's bound.
"""

import math

import numpy as np
import pytest
from scipy import signal

from haptic_controllers.identification import ISOTROPIC_THRESHOLD
from haptic_controllers.loop_bounds import (
    BoundError,
    bode_bandwidth_bound,
    common_lag,
    deadbeat_bandwidth,
    largest_bandwidth,
)

FS = 1000.0
EPS = ISOTROPIC_THRESHOLD


def test_bode_bound_closed_form():
    # t_b ln eps + (pi - t_b) ln M = 0: f_b = (fs / 2) ln 2 / ln(2 / eps) = 180.404 Hz for M = 2.
    assert bode_bandwidth_bound(FS) == pytest.approx(
        0.5 * FS * math.log(2.0) / math.log(2.0 / EPS), rel=1e-12)
    assert bode_bandwidth_bound(FS) == pytest.approx(180.404, abs=1e-3)
    # An unstable open-loop pole p raises the integral by ln|p| (Jensen's formula).
    p = 1.2
    assert bode_bandwidth_bound(FS, unstable_poles=(p,)) == pytest.approx(
        0.5 * FS * (math.log(2.0) - math.log(p)) / math.log(2.0 / EPS), rel=1e-12)
    # With the true-force peak bounded through a filter the bound falls, never rises; without a
    # filter and M_T >= M_S - 1 it is the plain bound (to the grid's one cell).
    assert bode_bandwidth_bound(FS, mt_max=1.0) == pytest.approx(bode_bandwidth_bound(FS),
                                                                 abs=0.5 * FS / 20000 + 1e-9)
    b20, b50 = (bode_bandwidth_bound(FS, mt_max=2.0, true_force_filter=signal.butter(2, fc,
                                                                                     fs=FS))
                for fc in (20.0, 50.0))
    assert b20 < b50 < bode_bandwidth_bound(FS)
    with pytest.raises(BoundError, match='outside the unit circle'):
        bode_bandwidth_bound(FS, unstable_poles=(0.5,))
    with pytest.raises(BoundError, match='must be > 1'):
        bode_bandwidth_bound(FS, ms_max=1.0)


def test_deadbeat_is_one_fir_tap_on_a_pure_delay():
    # S = 1 - z^-1: |S| = 2 sin(w T / 2) < eps below fs asin(eps / 2) / pi = 46.78 Hz, peak 2.
    assert deadbeat_bandwidth(FS) == pytest.approx(FS * math.asin(EPS / 2) / math.pi, rel=1e-12)
    d = largest_bandwidth(common_lag(FS), FS, taps=1, grid=400)
    np.testing.assert_allclose(d.taps, [1.0], atol=0.05)  # the LP's polygon tolerance
    # Within the grid's and the polygon's resolution.
    assert d.bandwidth_hz == pytest.approx(deadbeat_bandwidth(FS), abs=1.5)
    assert d.ms_peak <= 2.0 + 1e-6


def test_fir_designs_rise_towards_the_bode_bound_and_meet_their_constraints():
    lag = common_lag(FS, filter_order=2, cutoff_hz=50.0, motor_bandwidth_hz=200.0)
    found = [largest_bandwidth(lag, FS, taps=n, grid=200) for n in (2, 8, 24)]
    bws = [d.bandwidth_hz for d in found]
    assert bws[0] < bws[1] < bws[2] < bode_bandwidth_bound(FS)
    assert bws[2] > 0.75 * bode_bandwidth_bound(FS)
    for d in found:
        # The check grid is 8 times finer than the programme's: the peak may exceed M_S there
        # by a little only.
        assert d.ms_peak <= 2.0 * 1.02
        s = np.abs(d.S[d.frequencies_hz <= d.band_hz])
        assert np.all(s <= EPS * 1.02)
    # S = 1 - H Q with H the lag: the design's T is the lag times the FIR's response.
    d = found[-1]
    z = np.exp(-2j * np.pi * d.frequencies_hz / FS)
    h = signal.freqz(*lag, worN=d.frequencies_hz, fs=FS)[1]
    np.testing.assert_allclose(d.T, h * np.polynomial.polynomial.polyval(z, d.taps), rtol=1e-9)


def test_true_force_peak_bounds_the_band_through_the_filter():
    filt = signal.butter(2, 50.0, fs=FS)
    lag = common_lag(FS, filter_order=2, cutoff_hz=50.0, motor_bandwidth_hz=200.0)
    d = largest_bandwidth(lag, FS, taps=16, grid=200, mt_max=2.0, true_force_filter=filt)
    assert d.mt_peak <= 2.0 * 1.02
    free = largest_bandwidth(lag, FS, taps=16, grid=200)
    # Achieved below the rigorous bound with the same constraint, which is below the free one.
    bound = bode_bandwidth_bound(FS, mt_max=2.0, true_force_filter=filt)
    assert d.bandwidth_hz < bound < bode_bandwidth_bound(FS)
    assert d.bandwidth_hz < free.bandwidth_hz


def test_common_lag_is_the_sampled_torque_loop_and_the_filter():
    b, a = common_lag(FS, filter_order=2, cutoff_hz=50.0, motor_bandwidth_hz=200.0)
    alpha = math.exp(-2 * math.pi * 200.0 / FS)
    bf, af = signal.butter(2, 50.0, fs=FS)
    # The torque loop under the hold, exactly: its step response at the samples is
    # 1 - alpha^k (the first-order lag's), one sample late.
    step = signal.lfilter(np.convolve([0.0, 1.0 - alpha], [1.0]), [1.0, -alpha], np.ones(6))
    np.testing.assert_allclose(step, [0.0] + [1 - alpha**k for k in range(1, 6)], rtol=1e-12)
    f = np.array([0.0, 10.0, 100.0])
    expected = (signal.freqz([0.0, 1.0 - alpha], [1.0, -alpha], worN=f, fs=FS)[1]
                * signal.freqz(bf, af, worN=f, fs=FS)[1])
    np.testing.assert_allclose(signal.freqz(b, a, worN=f, fs=FS)[1], expected, rtol=1e-12)
    with pytest.raises(BoundError, match='one sample of delay'):
        largest_bandwidth(([1.0], [1.0]), FS)
    with pytest.raises(BoundError, match='stable'):
        largest_bandwidth(([0.0, 1.0], [1.0, -1.5]), FS)
    with pytest.raises(BoundError, match='delay_samples'):
        common_lag(FS, delay_samples=-1)


def test_internal_model_compensator_realises_the_youla_parameter():
    # g = Q / (1 - H Q) around the loop H itself: the closed loop from r to y is H Q, sample for
    # sample (the Youla parametrisation), and g's response is that ratio.
    from haptic_controllers.isotropic import ForceLoopError, InternalModelCompensator

    lag = common_lag(FS, filter_order=2, cutoff_hz=50.0, motor_bandwidth_hz=200.0)
    q = largest_bandwidth(lag, FS, taps=8, grid=100, integral=True).taps
    g = InternalModelCompensator(q, *lag, FS, channels=1)
    b, a = lag
    rng = np.random.default_rng(4)
    r = rng.standard_normal(400)
    u_hist, y_hist, y = np.zeros(len(b)), np.zeros(len(a)), np.zeros(len(r))
    for k in range(len(r)):
        # y_k = (sum b_i u_{k-i} - sum_{i>0} a_i y_{k-i}) / a_0, with b_0 = 0: past u only.
        y[k] = (b[1:] @ u_hist[:-1] - a[1:] @ y_hist[:-1]) / a[0]
        u = g.update(np.array([r[k] - y[k]]))[0]
        u_hist = np.concatenate([[u], u_hist[:-1]])
        y_hist = np.concatenate([[y[k]], y_hist[:-1]])
    expected = signal.lfilter(np.convolve(b, q), a, r)
    np.testing.assert_allclose(y, expected, atol=1e-9)
    f = np.array([1.0, 20.0, 80.0])
    h = signal.freqz(b, a, worN=f, fs=FS)[1]
    qf = signal.freqz(q, [1.0], worN=f, fs=FS)[1]
    np.testing.assert_allclose(g.response(f), qf / (1 - h * qf), rtol=1e-12)
    # Integral action: T(1) = 1, so g has a pole at DC.
    assert abs(g.response(np.array([1e-4]))[0]) > 1e3
    with pytest.raises(ForceLoopError, match='a sample of delay'):
        InternalModelCompensator(q, [1.0, 0.5], [1.0], FS)
    with pytest.raises(ForceLoopError, match='stable'):
        InternalModelCompensator(q, [0.0, 1.0], [1.0, -1.2], FS)
    # Only the MIMO law inverts the plant: the per-axis law refuses the internal-model g.
    from haptic_controllers.impedance import ImpedanceController, ImpedanceError, ImpedanceParams

    with pytest.raises(ImpedanceError, match='isotropic_force only'):
        ImpedanceController(ImpedanceParams(variant='siso_force', siso_gains=np.ones(2),
                                            force_loop_imc_q=tuple(q),
                                            force_loop_imc_model_b=tuple(b),
                                            force_loop_imc_model_a=tuple(a)))
