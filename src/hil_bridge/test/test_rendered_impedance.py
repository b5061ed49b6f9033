"""The model-based law's linear model (hil_bridge.workbench.rendered_impedance), hand-checked.

The law is Wen, thesis, eqs 3.11, 3.17-3.20 (errata form) with the force sensor's 2nd-order
Butterworth ``H`` (thesis section 4.6) on the hand force it feeds back; the linear model is
``F_h = Z_d X / [1 + (M / Lambda - 1)(1 - H)]`` (module docstring).
"""

from __future__ import annotations

import numpy as np
import pytest

from hil_bridge.workbench.rendered_impedance import (
    RenderedImpedanceError,
    coulomb_damping,
    desired_impedance,
    filter_error,
    filter_response,
    fundamental,
    model_factor,
    predict_force,
    rendered_impedance,
    tool_motion,
)

FS = 1000.0
# The arm's Cartesian inertia along x at the start pose: m2 / 3 (a uniform link 2 along y,
# link 1 along x; haptic_controllers README, inertia reduction) [kg].
LAMBDA_X = 2.5 / 3.0


def test_filter_response_is_the_thesis_butterworth_at_1_khz():
    # 2nd-order Butterworth, continuous H = 1 / (1 - r^2 + j sqrt(2) r), r = f / f_c; the
    # discrete one (Table 4.1 coefficients, bilinear) differs by O((f / f_s)^2) at 1 Hz.
    r = 1.0 / 20.0
    h_cont = 1.0 / (1.0 - r**2 + 1j * np.sqrt(2.0) * r)
    h = filter_response(1.0, 20.0, FS)[0]
    assert h == pytest.approx(h_cont, abs=2e-4)
    assert filter_response([0.0], 20.0, FS)[0] == pytest.approx(1.0)
    assert filter_response([5.0], 20.0, FS, order=0)[0] == 1.0
    assert abs(filter_response(20.0, 20.0, FS)[0]) == pytest.approx(1 / np.sqrt(2), rel=2e-3)


def test_rendered_impedance_equals_the_hand_computation_at_1_hz():
    # M = 2, B = 30, K = 200, Lambda = 2.5/3 (M / Lambda = 2.4), f = 1 Hz, f_c = 20 Hz.
    # By hand: H = 0.997494 - 0.070710 j; 1 - H = 0.002506 + 0.070710 j;
    # D = 1 + 1.4 (1 - H) = 1.003509 + 0.098994 j; Z_d = 200 - 2 (2 pi)^2 + j 2 pi 30
    # = 121.0432 + 188.4956 j; Z_r = Z_d / D = 137.81 + 174.24 j [N/m].
    z = rendered_impedance(1.0, 2.0, 30.0, 200.0, LAMBDA_X, 20.0, FS)[0]
    assert z.real == pytest.approx(137.81, rel=2e-3)
    assert z.imag == pytest.approx(174.24, rel=2e-3)
    assert desired_impedance(1.0, 2.0, 30.0, 200.0)[0] == pytest.approx(121.0432 + 188.4956j,
                                                                          rel=1e-6)
    d = model_factor(2.0, LAMBDA_X, filter_response(1.0, 20.0, FS))[0]
    assert d == pytest.approx(1.003509 + 0.098994j, abs=2e-4)


def test_no_filter_or_matched_mass_renders_the_set_impedance():
    f = np.array([0.5, 1.0, 4.0])
    zd = desired_impedance(f, 2.0, 16.0, 200.0)
    # H = 1: D = 1
    assert np.allclose(rendered_impedance(f, 2.0, 16.0, 200.0, LAMBDA_X, 0.0, FS), zd)
    # M = Lambda: D = 1 whatever H (the law feeds back nothing it does not feel)
    assert np.allclose(rendered_impedance(f, 0.9, 16.0, 200.0, 0.9, 20.0, FS),
                       desired_impedance(f, 0.9, 16.0, 200.0))


def test_filter_error_is_independent_of_B_and_follows_f_over_fc_times_M_over_lambda():
    # |H / D - 1| ~ sqrt(2) (f / f_c) M / Lambda for f << f_c (2nd-order Butterworth):
    # 1.4142 * 0.05 * 2.4 = 0.1697 at M = 2, 0.3394 at M = 4.
    e2 = filter_error(1.0, 2.0, LAMBDA_X, 20.0, FS)[0]
    e4 = filter_error(1.0, 4.0, LAMBDA_X, 20.0, FS)[0]
    assert e2 == pytest.approx(np.sqrt(2) * 0.05 * 2.4, rel=0.03)
    assert e4 == pytest.approx(np.sqrt(2) * 0.05 * 4.8, rel=0.05)
    # at f_c = 100 Hz the bilinear map's prewarping (f_c / f_s = 0.1) shifts it by 3 %
    assert filter_error(1.0, 2.0, LAMBDA_X, 100.0, FS)[0] == pytest.approx(
        np.sqrt(2) * 0.01 * 2.4, rel=0.05)
    # the same ratio of rendered to set impedance for every B: no B in D
    ratios = [rendered_impedance(1.0, 2.0, b, 200.0, LAMBDA_X, 20.0, FS)[0]
              / desired_impedance(1.0, 2.0, b, 200.0)[0] for b in (16.0, 30.0, 60.0)]
    assert np.allclose(ratios, ratios[0])


def test_uncompensated_friction_is_amplified_by_M_over_lambda():
    # Z_r = (Z_d + (M / Lambda) b_f j w) / D: with H = 1 the hand feels B + 2.4 b_f at M = 2.
    w = 2 * np.pi
    z = rendered_impedance(1.0, 2.0, 30.0, 200.0, LAMBDA_X, 0.0, FS, friction_damping=1.5)[0]
    assert z.imag / w == pytest.approx(30.0 + 2.4 * 1.5)
    # Coulomb force 0.5 N on a motion of 0.2 m/s: 4 * 0.5 / (pi * 0.2) = 3.183 Ns/m
    assert coulomb_damping(0.5, 0.2) == pytest.approx(3.1831, rel=1e-4)


def test_tool_motion_of_the_hand():
    # static: X / X_v = k_h / (K + k_h) = 1000 / 1200
    zr = rendered_impedance(1e-6, 2.0, 30.0, 200.0, LAMBDA_X, 20.0, FS)
    assert abs(tool_motion(1e-6, zr, 1.0, 20.0, 1000.0)[0]) == pytest.approx(1000 / 1200,
                                                                             rel=1e-4)


def _sinusoid(f, amp=0.01, n=3000):
    t = np.arange(1, n + 1) / FS
    w = 2 * np.pi * f
    x = np.zeros((n, 2))
    v = np.zeros((n, 2))
    a = np.zeros((n, 2))
    x[:, 0] = amp * np.sin(w * t)
    v[:, 0] = amp * w * np.cos(w * t)
    a[:, 0] = -amp * w**2 * np.sin(w * t)
    return t, x, v, a


def test_predict_force_without_filter_is_the_set_impedance_plus_amplified_disturbance():
    t, x, v, a = _sinusoid(1.0)
    lam = np.diag([LAMBDA_X, 6.79])
    d = np.tile([0.3, -0.2], (len(t), 1))
    f = predict_force(x, v, a, lam, 2.0, 30.0, 200.0, 0.0, FS, disturbance=d, x0=np.zeros(2))
    expected = -(2.0 * a + 30.0 * v + 200.0 * x) + 2.0 * d / np.array([LAMBDA_X, 6.79])
    assert np.allclose(f, expected, atol=1e-12)


def test_predict_force_in_time_agrees_with_the_frequency_response():
    f_hz = 2.0
    t, x, v, a = _sinusoid(f_hz, n=4000)
    lam = np.diag([LAMBDA_X, 6.79])
    f = predict_force(x, v, a, lam, 4.0, 24.0, 200.0, 20.0, FS, x0=np.zeros(2))
    sel = t > 1.0  # past the filter's transient
    # device on hand: F = -Z_r X
    expected = -rendered_impedance(f_hz, 4.0, 24.0, 200.0, LAMBDA_X, 20.0, FS)[0] * (-0.01j)
    got = fundamental(t[sel], f[sel, 0], f_hz)
    assert got == pytest.approx(expected, rel=2e-3)


def test_fundamental_recovers_amplitude_and_phase():
    t = np.arange(2000) / FS
    y = 0.7 + 2.0 * np.cos(2 * np.pi * 3.0 * t + 0.4) + 0.1 * np.cos(2 * np.pi * 9.0 * t)
    assert fundamental(t, y, 3.0) == pytest.approx(2.0 * np.exp(0.4j), rel=1e-9)


def test_bad_input_is_refused_with_the_allowed_range():
    with pytest.raises(RenderedImpedanceError, match='below Nyquist'):
        filter_response(1.0, 600.0, FS)
    with pytest.raises(RenderedImpedanceError, match='Lambda must be a finite number > 0'):
        model_factor(2.0, 0.0, 1.0)
    t, x, v, a = _sinusoid(1.0, n=10)
    with pytest.raises(RenderedImpedanceError, match='shape'):
        predict_force(x[:, :1], v, a, np.eye(2), 2.0, 30.0, 200.0, 20.0, FS)
    with pytest.raises(RenderedImpedanceError, match='M must be'):
        predict_force(x, v, a, np.eye(2), -1.0, 30.0, 200.0, 20.0, FS)


def test_predict_force_takes_the_sensor_error_into_the_law():
    # No filter: g F + (1 - g)(F + e) = u, g = M Lambda^-1, so F = u - (1 - g) e: the error the
    # law feeds back as if it were force; at M = Lambda (g = 1) it has no effect.
    t, x, v, a = _sinusoid(1.0, n=50)
    lam = np.diag([LAMBDA_X, 6.79])
    e = np.tile([0.1, 0.2], (len(t), 1))
    f = predict_force(x, v, a, lam, 2.0, 30.0, 200.0, 0.0, FS, x0=np.zeros(2), sensor_error=e)
    u = -(2.0 * a + 30.0 * v + 200.0 * x)
    g = 2.0 / np.array([LAMBDA_X, 6.79])
    assert np.allclose(f, u - (1 - g) * e, atol=1e-12)


def test_desired_acceleration_low_pass_in_time_agrees_with_its_frequency_response():
    # Z_r = (M s^2 + G (B s + K)) / (G H + (M / Lambda)(1 - H)), G the 20 Hz low-pass of xdd_d
    # (the controller's desired_acceleration_cutoff_hz); G = 1 gives Z_d / D.
    # With G the recursion's poles are the zeros of G H + (M / Lambda)(1 - H): inside the unit
    # circle for M / Lambda = 2.4 and 2.2 (both axes here), outside for M / Lambda < 1.
    f_hz = 2.0
    t, x, v, a = _sinusoid(f_hz, n=4000)
    lam = np.diag([LAMBDA_X, 0.9])
    f = predict_force(x, v, a, lam, 2.0, 40.0, 200.0, 20.0, FS, x0=np.zeros(2),
                      desired_cutoff_hz=20.0)
    sel = t > 1.0
    z = rendered_impedance(f_hz, 2.0, 40.0, 200.0, LAMBDA_X, 20.0, FS, desired_cutoff_hz=20.0)[0]
    assert fundamental(t[sel], f[sel, 0], f_hz) == pytest.approx(-z * (-0.01j), rel=2e-3)
    assert abs(z - rendered_impedance(f_hz, 2.0, 40.0, 200.0, LAMBDA_X, 20.0, FS)[0]) > 1.0
    with pytest.raises(RenderedImpedanceError, match='outside the unit circle'):
        predict_force(x, v, a, np.diag([LAMBDA_X, 6.79]), 2.0, 40.0, 200.0, 20.0, FS,
                      desired_cutoff_hz=20.0)
