"""Single-DOF discrete closed loop of Keemink et al. 2018 (Table 1 system) against the paper's
analysis."""

import numpy as np
import pytest
import scipy.signal

from haptic_controllers.admittance import AdmittanceError, AdmittanceParams
from haptic_controllers.admittance_model import (
    SingleDofPlant,
    discrete_admittance,
    frequency_response,
    is_discrete_stable,
    simulate,
)
from haptic_controllers.passivity import AxisModel, k_app, m_app

# Table 1: m_r = 10 kg, m_ps = 2 kg, b_r = 5 Ns/m (k_p = 100, k_i = 2000, m_v = 2: the defaults).
TABLE1 = SingleDofPlant(m_r=10.0, m_ps=2.0, b_r=5.0)


def apparent_mass(y, w, dt):
    """|j w Y_a|^-1 [kg]: the inertia an admittance 1/(m s) would have."""
    return np.abs(1.0 / (1j * w * frequency_response(y, w, dt)))


def discrete_poles(y):
    """Poles z of a rational function of z^-1 (roots w of the denominator, z = 1/w)."""
    return 1.0 / np.roots(y.den_coef[::-1])


@pytest.mark.parametrize(
    'options',
    [
        {},
        {'G_f': 2.0, 'mu_ff': 5.0, 'beta_ff': 5.0},
        {'filter_order': 2, 'cutoff_hz': 30.0},
        {'mu_c': 2.0, 'tau_c': 0.1},
        {'b_v': 2.0, 'k_v': 50.0},
        {'k_a': 0.01},
        {'k_d': 25.0, 'tau_d': 0.1},
    ],
)
def test_transfer_function_is_the_core_law(options):
    # The rational Y_a(z^-1) must be the law that ReferenceGenerator/VelocityLoop run.
    dt = 1e-3
    params = AdmittanceParams(**options)
    y = discrete_admittance(params, TABLE1, dt)
    f = np.zeros(2000)
    f[0] = 1.0
    v_sim = simulate(params, TABLE1, f, dt)
    v_tf = scipy.signal.lfilter(y.num_coef, y.den_coef, f)
    assert np.max(np.abs(v_sim - v_tf)) < 1e-6 * np.max(np.abs(v_sim))


def test_baseline_low_frequency_is_virtual_inertia_plus_post_sensor_inertia():
    # Section 5.3.1, Fig. 6a: Y_a -> Y_v at low frequency with a constant modulus offset, the
    # inertia m_ps that the naive controller cannot remove: Y_a -> 1 / ((m_v + m_ps) s).
    dt = 1e-3
    y = discrete_admittance(AdmittanceParams(), TABLE1, dt)
    w = np.array([0.01, 0.1, 0.3])
    m_low = apparent_mass(y, w, dt)
    np.testing.assert_allclose(m_low, 2.0 + 2.0, rtol=2e-3)
    # |Y_a / Y_v| = m_v / (m_v + m_ps) = 0.5 (-6 dB), phase of a pure inertia (-90 deg).
    y_v = 1.0 / (2.0 * 1j * w)
    np.testing.assert_allclose(np.abs(frequency_response(y, w, dt) / y_v), 0.5, rtol=2e-3)
    np.testing.assert_allclose(np.angle(frequency_response(y, w, dt), deg=True), -90.0, atol=1.0)


@pytest.mark.parametrize(('dt', 'w', 'rtol'), [(1e-3, 300.0, 0.05), (1e-4, 1000.0, 0.01)])
def test_baseline_high_frequency_falls_back_to_the_robot(dt, w, rtol):
    # Section 5.3.1: above the velocity loop's bandwidth Y_a -> Y_r = 1 / ((m_r + m_ps) s).
    y = discrete_admittance(AdmittanceParams(), TABLE1, dt)
    assert apparent_mass(y, np.array([w]), dt)[0] == pytest.approx(12.0, rel=rtol)
    assert np.all(np.abs(discrete_poles(y)) <= 1.0 + 1e-9)


def test_feedforward_high_frequency_inertia_is_m_app():
    # Section 6.1: m_app = m_ps + m_r / (mu_ff / m_v + G_f + 1) = 2 + 10 / 5.5 = 3.818 kg.
    options = {'G_f': 2.0, 'mu_ff': 5.0, 'beta_ff': 5.0}
    expected = m_app(AxisModel(**options))
    assert expected == pytest.approx(2.0 + 10.0 / (2.5 + 2.0 + 1.0))
    dt = 1e-4
    y = discrete_admittance(AdmittanceParams(**options), TABLE1, dt)
    assert np.all(np.abs(discrete_poles(y)) <= 1.0 + 1e-9)
    assert apparent_mass(y, np.array([1000.0]), dt)[0] == pytest.approx(expected, rel=0.01)
    # The low frequencies still go to m_v + m_ps.
    assert apparent_mass(y, np.array([0.05]), dt)[0] == pytest.approx(4.0, rel=2e-3)


def test_fig8_feedforward_is_unstable_with_a_sampled_post_sensor_force():
    # With F_s,k = F_ext - m_ps (v_k - v_k-1)/T, G_f and mu_ff / m_v feed the post-sensor
    # inertial force back one sample late: a pole near z = -m_ps (G_f + mu_ff/m_v) / (m_r + m_ps)
    # = -20/12, outside the unit circle whatever T. Fig. 8's values (G_f = 5, mu_ff = 10 kg) are
    # therefore not realisable in discrete time with this sensor; (2, 5 kg) above are.
    for dt in (1e-3, 1e-4):
        y = discrete_admittance(
            AdmittanceParams(G_f=5.0, mu_ff=10.0, beta_ff=2.0), TABLE1, dt
        )
        assert np.max(np.abs(discrete_poles(y))) > 1.5


def test_pure_virtual_damping_is_rendered_at_low_frequency():
    # Section 5.4, Fig. 7a: accommodation Y_v = 1/b_v (here with m_v = 0.05 kg, m_v > 0 being
    # required): Y_a -> 1 / b_v below the loop bandwidth.
    dt = 1e-3
    y = discrete_admittance(AdmittanceParams(m_v=0.05, b_v=80.0), TABLE1, dt)
    z = 1.0 / frequency_response(y, np.array([0.01, 0.1]), dt)
    np.testing.assert_allclose(z.real, 80.0, rtol=1e-3)


def test_pure_virtual_stiffness_gives_the_series_springs():
    # Section 5.4, Fig. 7b: k_app = (1/k_v + 1/K_i)^-1 = 666.7 N/m for k_v = 1000, k_i = 2000.
    dt = 1e-3
    params = AdmittanceParams(m_v=0.05, k_v=1000.0)
    y = discrete_admittance(params, TABLE1, dt)
    w = np.array([0.01, 0.1])
    k = np.abs(1j * w / frequency_response(y, w, dt))
    expected = k_app(AxisModel(m_v=0.05, k_v=1000.0))
    assert expected == pytest.approx(2000.0 / 3.0)
    np.testing.assert_allclose(k, expected, rtol=2e-3)


def test_parameters_that_overflow_the_exact_model_are_refused_with_a_reason():
    # b_v = 6.8e41 overflowed the closed loop's coefficients to nan ("cannot convert NaN to
    # integer ratio"); it is now beyond what the law accepts (b_v T / m_v <= 1e30): a clear
    # AdmittanceError saying what is allowed.
    params = AdmittanceParams(m_v=1.0, b_v=6.8e41, k_v=0.0)
    with pytest.raises(AdmittanceError, match=r'b_v <= \[1e\+33\]'):
        is_discrete_stable(params, SingleDofPlant(m_r=1.0, m_ps=0.1, b_r=0.1), 0.001)
