"""Identification core of Lee et al. 2004 (multisine, FRF, WLS, positizing, metric), known data."""

import math

import numpy as np
import pytest
from scipy import signal

from haptic_controllers.identification import (
    DEFAULT_DIRECTIONS,
    ISOTROPIC_THRESHOLD,
    IdentificationError,
    divide_lags,
    evaluate,
    fit_second_order,
    frf_matrix,
    isotropic_bandwidth,
    isotropic_error,
    known_lags,
    make_physical,
    multisine,
    positize,
    rhp_roots,
    spectra,
)

FS = 1000.0
M0 = np.array([[1.5, 0.3], [0.3, 3.0]])
B0 = np.array([[40.0, 5.0], [5.0, 60.0]])
K0 = np.array([[400.0, 50.0], [50.0, 600.0]])


def _admittance_dss(M, B, K, fs):
    """ZOH discretisation of M xdd + B xd + K x = f (input f, output x)."""
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ B]])
    Bm = np.vstack([np.zeros((n, n)), Minv])
    C = np.hstack([np.eye(n), np.zeros((n, n))])
    return signal.cont2discrete((A, Bm, C, np.zeros((n, n))), 1.0 / fs, method='zoh')


def test_multisine_eq9_whole_periods():
    # Lee et al. 2004, eq 9: frequencies are integer multiples of 2 pi / tau: one period repeats.
    ms = multisine([1, 3, 7], period_samples=500, sample_rate=FS, amplitudes=[1, 2, 3], seed=4)
    np.testing.assert_allclose(ms.frequencies_hz, [2.0, 6.0, 14.0])
    u = ms.signals(DEFAULT_DIRECTIONS, periods=3)
    assert u.shape == (2, 1500, 2)
    np.testing.assert_allclose(u[0, :500], u[0, 1000:], atol=1e-12)
    # Experiment c excites direction column c; the DFT at the bins returns the amplitudes.
    spec = spectra(u[1], 500, ms.freq_bins, skip_periods=0)
    np.testing.assert_allclose(np.abs(spec[:, 0]), [1, 2, 3], rtol=1e-12)
    np.testing.assert_allclose(spec[:, 1], -spec[:, 0], rtol=1e-12)


def test_bad_inputs_say_what_is_allowed():
    with pytest.raises(IdentificationError, match='not invertible'):
        multisine([1], 100, FS).signals([[1, 1], [1, 1]])
    with pytest.raises(IdentificationError, match=r'freq_bins must be distinct integers'):
        multisine([0, 1], 100, FS)
    with pytest.raises(IdentificationError, match='whole period'):
        spectra(np.zeros((150, 2)), 100, [1], skip_periods=1)
    with pytest.raises(IdentificationError, match='singular'):
        frf_matrix(np.ones((1, 2, 2)), np.ones((1, 2, 2)))
    with pytest.raises(IdentificationError, match='a must be > 0'):
        fit_second_order([1, 2, 3], np.ones((3, 2, 2)), a=0.0)


def test_frf_of_known_2x2_system_recovered_to_1e6():
    # Eq 10: Z(jw) = F X^-1 from two multisine experiments with independent directions; noise-free
    # data of a known coupled 2x2 second-order system give its (discrete-time) FRF exactly.
    dss = _admittance_dss(M0, B0, K0, FS)
    ms = multisine(np.arange(1, 41), period_samples=1000, sample_rate=FS, amplitudes=10.0,
                   seed=2)
    u = ms.signals(DEFAULT_DIRECTIONS, periods=6)
    F, X = [], []
    for c in range(2):
        _, y, _ = signal.dlsim(dss[:4] + (dss[4],), u[c])
        F.append(spectra(u[c], 1000, ms.freq_bins, skip_periods=3))
        X.append(spectra(y, 1000, ms.freq_bins, skip_periods=3))
    Z = frf_matrix(np.stack(F, axis=2), np.stack(X, axis=2))
    # Exact discrete admittance C (zI - A)^-1 B at z = e^{jwT}.
    A, Bd, C = dss[0], dss[1], dss[2]
    z = np.exp(2j * np.pi * ms.frequencies_hz / FS)
    H = np.array([C @ np.linalg.solve(zk * np.eye(4) - A, Bd) for zk in z])
    Z_true = np.linalg.inv(H)
    err = np.max(np.abs(Z - Z_true) / np.abs(Z_true).max(axis=(1, 2))[:, None, None])
    assert err < 1e-6
    # ... and, with the zero-order hold divided out (known_lags), the continuous M s^2 + B s + K
    # to within the hold's aliasing (< 1 % up to 40 Hz at 1 kHz); the plain one is off by > 10 %.
    Zc = evaluate(M0, B0, K0, ms.frequencies_hz)
    scale = np.abs(Zc).max(axis=(1, 2))[:, None, None]
    assert np.max(np.abs(Z - Zc) / scale) > 0.1
    hold = known_lags(ms.frequencies_hz, FS, hold=True)['actuation']
    assert np.max(np.abs(divide_lags(Z, 1 / hold) - Zc) / scale) < 0.01


def test_wls_recovers_m_b_k():
    # Eq 11 with the weight 1 / (jw + a)^2: exact data give the parameters; noisy data give them
    # within their standard errors (a few sigma).
    f = np.arange(1.0, 41.0)
    Z = evaluate(M0, B0, K0, f)
    fit = fit_second_order(f, Z, a=2 * math.pi * 7.0)
    for est, true in ((fit.M, M0), (fit.B, B0), (fit.K, K0)):
        np.testing.assert_allclose(est, true, rtol=1e-9, atol=1e-9)
    rng = np.random.default_rng(0)
    noisy = Z * (1 + 0.01 * (rng.normal(size=Z.shape) + 1j * rng.normal(size=Z.shape)))
    fit = fit_second_order(f, noisy, a=2 * math.pi * 7.0)
    for est, std, true in ((fit.M, fit.std_M, M0), (fit.B, fit.std_B, B0),
                           (fit.K, fit.std_K, K0)):
        assert np.all(np.abs(est - true) < 5 * std + 1e-12)
        np.testing.assert_allclose(np.diag(est), np.diag(true), rtol=0.05)


def test_lag_division_removes_the_negative_damping():
    # A fit to data with the hold and torque loop in it turns their phase into damping; divided
    # out first, M, B, K come back.
    f = np.arange(1.0, 41.0)
    lags = known_lags(f, FS, motor_bandwidth_hz=200.0, hold=True)
    Z = evaluate(M0, B0, K0, f)
    measured = Z / lags['actuation'][:, None, None]  # X = lag F / Z  ->  F / X = Z / lag
    biased = fit_second_order(f, measured, a=2 * math.pi * 7.0)
    assert abs(biased.B[0, 0] - B0[0, 0]) > 0.05 * B0[0, 0]
    fixed = fit_second_order(f, divide_lags(measured, 1 / lags['actuation']), a=2 * math.pi * 7)
    np.testing.assert_allclose(fixed.B, B0, rtol=1e-9)
    # The sensor filter is scipy's Butterworth: unity at DC, -3 dB at the cut-off.
    sens = known_lags([1e-3, 20.0], FS, filter_order=2, filter_cutoff_hz=20.0)['sensor']
    np.testing.assert_allclose(np.abs(sens), [1.0, 1 / math.sqrt(2)], rtol=1e-6)
    # A transport delay of d samples: e^{-j w d T}.
    d = known_lags([10.0], FS, hold=False, delay_samples=3)['actuation']
    np.testing.assert_allclose(d, np.exp(-2j * math.pi * 10.0 * 3 / FS))


def test_positize_section_5_1():
    # Lee et al. 2004, section 5.1: M_P = V |D| V^-1, eigenvectors kept.
    V = np.array([[1.0, 0.4], [0.2, 1.0]])
    A = V @ np.diag([-2.0, 3.0]) @ np.linalg.inv(V)
    np.testing.assert_allclose(positize(A), V @ np.diag([2.0, 3.0]) @ np.linalg.inv(V),
                               atol=1e-12)
    # A negative damping: RHP roots -> positized, OLHP.
    model = make_physical(np.eye(2), np.diag([-1.0, 2.0]), np.eye(2))
    assert model.method == 'positized' and model.rhp_before == 2
    np.testing.assert_allclose(model.B, np.diag([1.0, 2.0]))
    assert np.all(model.roots.real < 0)
    # Eigenvalues of B and K positive yet RHP roots (non-symmetric B, K): positizing changes
    # nothing, the symmetrising fallback gives positive definite matrices (Bellman 1970).
    B = np.array([[-1.2, 3.7], [-2.2, 4.7]])
    K = np.array([[0.4, -1.7], [-0.1, 2.4]])
    assert rhp_roots(np.eye(2), B, K).size > 0
    np.testing.assert_allclose(positize(B), B, atol=1e-12)
    model = make_physical(np.eye(2), B, K)
    assert model.method == 'symmetrised and positized'
    for mat in (model.M, model.B, model.K):
        np.testing.assert_allclose(mat, mat.T, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(mat) > 0)
    assert np.all(model.roots.real < 0)
    assert make_physical(M0, B0, K0).method == 'as fitted'


def test_isotropic_bandwidth_on_a_known_t():
    # Lee et al. 2004, section 3.1 on T = R diag(1 / (1 + s / w_i)) R^T: sigma(T - I) are
    # (w / w_i) / sqrt(1 + (w / w_i)^2), and the bandwidth is min_i w_i t / sqrt(1 - t^2)
    # with t = 1 - 1/sqrt(2).
    f = np.linspace(0.05, 30.0, 3000)
    s = 2j * np.pi * f
    fi = np.array([5.0, 12.0])
    th = 0.7
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    T = np.array([R @ np.diag(1 / (1 + sk / (2 * np.pi * fi))) @ R.T for sk in s])
    sig = isotropic_error(T)
    r = f[:, None] / fi[None, :]
    np.testing.assert_allclose(np.sort(sig, axis=1), np.sort(r / np.sqrt(1 + r**2), axis=1),
                               rtol=1e-9)
    t = ISOTROPIC_THRESHOLD
    bw = isotropic_bandwidth(f, sig[:, 0])
    assert bw == pytest.approx(fi.min() * t / math.sqrt(1 - t**2), rel=1e-4)
    assert isotropic_bandwidth(f, np.full_like(f, 0.5)) is None
    assert isotropic_bandwidth(f, np.full_like(f, 0.1)) == pytest.approx(30.0)
