"""Passivity conditions of Keemink et al. 2018 (eqs 7-12, Table 2, Appendix 3) against the
positive-real test.

Two checks per case: (1) the closed forms are the coefficients of the positive-real polynomial
``Re{N(jw) conj(D(jw))}`` of the single-DOF ``Y_a`` derived here (up to one positive factor per
case); (2) on both sides of each boundary the condition's verdict flips, and where the condition
is the one that binds, ``Re{Y_a(jw)} >= 0`` (evaluated numerically) flips with it.
"""

import numpy as np
import pytest

from haptic_controllers.admittance import AdmittanceParams
from haptic_controllers.passivity import (
    AxisModel,
    arm_axis_models,
    closed_form_conditions,
    continuous_admittance,
    is_positive_real,
    positive_real_coefficients,
)
from haptic_device_sim.arm import ArmModel

KP, KI, BR, MR = 100.0, 2000.0, 5.0, 10.0  # Table 1


def conds(model):
    return {c.name: c for c in closed_form_conditions(model)}


# (model, [(condition, power of w^2 it is the coefficient of, factor Keemink et al. divided by)])
CASES = {
    'eq7_8_inertia': (AxisModel(), [('eq7_c_m1', 2, 'm_v'), ('eq8_c_m2', 1, 'm_v')]),
    'guideline4_damping': (
        AxisModel(b_v=3.0), [('eq7_u1', 2, 'm_v'), ('g4_u2', 1, 1), ('g4_u3', 0, 1)]),
    'table2_mass_spring_damper': (
        AxisModel(b_v=20.0, k_v=100.0),
        [('eq7_lambda1', 3, 1), ('table2_lambda2', 2, 1), ('table2_lambda3', 1, 1)]),
    'table2_mass_spring': (
        AxisModel(k_v=100.0),
        [('eq7_lambda1', 3, 1), ('table2_lambda2', 2, 1), ('table2_lambda3', 1, 1)]),
    'eq9_10_feedforward': (
        AxisModel(G_f=1.3, mu_ff=3.0, beta_ff=7.0), [('eq9_g1', 2, 'm_v'), ('eq10_g2', 1, 'm_v')]),
    'eq11_filter': (
        AxisModel(k_i=0.0, filter_order=1, tau_f=0.05), [('eq11_n2', 1, 'm_v')]),
    'guideline3_compensation': (
        AxisModel(k_i=0.0, mu_c=2.0, tau_c=0.1), [('g3_r1', 2, 1), ('g3_r2', 1, 1)]),
    'eq12_phase_lead': (
        AxisModel(k_a=0.01), [('eq12_w1', 2, 'm_v'), ('eq12_w2', 1, 'm_v')]),
    'guideline6_derivative': (
        AxisModel(k_d=25.0, tau_d=0.1),
        [('g6_y1', 3, 'm_v'), ('g6_y2', 2, 'm_v'), ('eq8_y3', 1, 'm_v')]),
}


@pytest.mark.parametrize('case', sorted(CASES))
def test_closed_forms_are_the_positive_real_coefficients(case):
    model, table = CASES[case]
    c = positive_real_coefficients(continuous_admittance(model))
    found = conds(model)
    ratios = []
    for name, power, factor in table:
        paper_value = found[name].value * (model.m_v if factor == 'm_v' else factor)
        assert paper_value != 0.0
        ratios.append(c[power] / paper_value)
    # One positive common factor for all the coefficients of a case.
    assert ratios[0] > 0.0
    np.testing.assert_allclose(ratios, ratios[0], rtol=1e-9)


def _just(value, side):
    return value * (1.0 + 0.02 * side)


@pytest.mark.parametrize('side', [-1, 1])
def test_eq7_boundary(side):
    # Eq 7 (k_i = 0 so that eq 8 holds): m_v >= K_p m_r / (K_p + b_r) = 9.524 kg.
    bound = KP * MR / (KP + BR)
    m = AxisModel(k_i=0.0, m_v=_just(bound, side))
    assert conds(m)['eq7_c_m1'].holds == (side > 0)
    assert is_positive_real(continuous_admittance(m)) == (side > 0)


@pytest.mark.parametrize('k_i', [0.0, 50.0])
def test_eq8_boundary(k_i):
    # Eq 8: -b_r K_i >= 0, i.e. k_i = 0, whatever m_v.
    m = AxisModel(k_i=k_i, m_v=20.0)
    assert conds(m)['eq8_c_m2'].holds == (k_i == 0.0)
    assert is_positive_real(continuous_admittance(m)) == (k_i == 0.0)


@pytest.mark.parametrize('side', [-1, 1])
def test_eq9_boundary(side):
    # Eq 9 with k_i = 0: m_v >= ((K_p + beta_ff) m_r - (K_p + b_r) mu_ff) / ((G_f + 1)(K_p + b_r)).
    g_f, mu, beta = 1.0, 4.0, 6.0
    bound = ((KP + beta) * MR - (KP + BR) * mu) / ((g_f + 1.0) * (KP + BR))
    m = AxisModel(k_i=0.0, G_f=g_f, mu_ff=mu, beta_ff=beta, m_v=_just(bound, side))
    assert conds(m)['eq9_g1'].holds == (side > 0)
    assert is_positive_real(continuous_admittance(m)) == (side > 0)


@pytest.mark.parametrize('side', [-1, 1])
def test_eq10_boundary(side):
    # Eq 10: beta_ff >= b_r allows k_i > 0 (here with a virtual inertia that meets eq 9).
    m = AxisModel(G_f=1.0, mu_ff=4.0, beta_ff=_just(BR, side), m_v=5.0)
    assert conds(m)['eq9_g1'].holds
    assert conds(m)['eq10_g2'].holds == (side > 0)
    assert is_positive_real(continuous_admittance(m)) == (side > 0)


@pytest.mark.parametrize('side', [-1, 1])
def test_eq11_boundary(side):
    # Eq 11 (first-order force filter, k_i = 0): m_v >= m_r K_p/(K_p + b_r) + K_p tau_f.
    tau_f = 0.01
    bound = MR * KP / (KP + BR) + KP * tau_f
    m = AxisModel(k_i=0.0, filter_order=1, tau_f=tau_f, m_v=_just(bound, side))
    assert conds(m)['eq11_n2'].holds == (side > 0)
    assert is_positive_real(continuous_admittance(m)) == (side > 0)


@pytest.mark.parametrize('side', [-1, 1])
def test_guideline3_boundary(side):
    # Section 6.3 / App. 3 (r_2):
    # m_v >= K_p (m_r + mu_c) / (K_p + b_r) + K_p^2 mu_c tau_c / ((K_p + b_r) m_v)
    mu_c, tau_c = 2.0, 0.1
    a, b, c = KP + BR, -KP * (MR + mu_c), -KP**2 * mu_c * tau_c
    bound = (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a)
    m = AxisModel(k_i=0.0, mu_c=mu_c, tau_c=tau_c, m_v=_just(bound, side))
    assert conds(m)['g3_r2'].holds == (side > 0)
    assert is_positive_real(continuous_admittance(m)) == (side > 0)


@pytest.mark.parametrize('side', [-1, 1])
def test_eq12_boundaries(side):
    # Eq 12, second line: k_a K_i >= b_r, i.e. k_a >= 2.5 ms; first line then bounds m_v.
    k_a = _just(BR / KI, side)
    bound = (KP * MR - k_a * (KP**2 + KP * BR - KI * MR)) / (KP + BR)
    m = AxisModel(k_a=k_a, m_v=bound * 1.05)
    assert conds(m)['eq12_w1'].holds
    assert conds(m)['eq12_w2'].holds == (side > 0)
    assert is_positive_real(continuous_admittance(m)) == (side > 0)
    k_a = 0.02
    bound = (KP * MR - k_a * (KP**2 + KP * BR - KI * MR)) / (KP + BR)
    m = AxisModel(k_a=k_a, m_v=_just(bound, side))
    assert conds(m)['eq12_w2'].holds
    assert conds(m)['eq12_w1'].holds == (side > 0)
    assert is_positive_real(continuous_admittance(m)) == (side > 0)


@pytest.mark.parametrize('side', [-1, 1])
def test_guideline6_boundary(side):
    # Section 6.6.1 (k_i = 0): m_v >= m_r (K_p tau_d + K_d) / ((K_p + b_r) tau_d + K_d), which
    # binds before m_v >= (K_p m_r - b_r K_d)/(K_p + b_r) for these values.
    k_d, tau_d = 25.0, 0.1
    bound = MR * (KP * tau_d + k_d) / ((KP + BR) * tau_d + k_d)
    assert bound > (KP * MR - BR * k_d) / (KP + BR)
    m = AxisModel(k_i=0.0, k_d=k_d, tau_d=tau_d, m_v=_just(bound, side))
    assert conds(m)['g6_y2'].holds
    assert conds(m)['g6_y1'].holds == (side > 0)
    assert is_positive_real(continuous_admittance(m)) == (side > 0)


@pytest.mark.parametrize('side', [-1, 1])
def test_accommodation_boundary(side):
    # Section 5.4 / guideline 4, u_2: K_i <= b_v (K_p + b_v)(K_p + b_r) / (b_r m_v + b_v m_r).
    # With m_v on the eq 7 bound (u_1 = 0) the condition on u_2 is exact.
    m_v = KP * MR / (KP + BR)
    b_v = 40.0
    bound = b_v * (KP + b_v) * (KP + BR) / (BR * m_v + b_v * MR)
    m = AxisModel(m_v=m_v, b_v=b_v, k_i=_just(bound, -side))
    assert conds(m)['g4_u2'].holds == (side > 0)
    assert is_positive_real(continuous_admittance(m)) == (side > 0)


@pytest.mark.parametrize(('b_v', 'passive'), [(200.0, True), (20.0, False)])
def test_mass_spring_damper_needs_damping(b_v, passive):
    # Table 2: a virtual spring with a virtual mass (m_v on the eq 7 bound) is passive only with
    # enough damping (lambda_2 >= 0); k_i = 0 keeps the K_i terms out.
    m = AxisModel(m_v=10.0, k_v=1000.0, k_i=0.0, b_v=b_v)
    assert all(c.holds for c in closed_form_conditions(m)) == passive
    assert conds(m)['table2_lambda2'].holds == passive
    assert is_positive_real(continuous_admittance(m)) == passive


def test_combinations_fall_back_to_the_numerical_test():
    m = AxisModel(G_f=1.0, k_a=0.01)
    names = [c.name for c in closed_form_conditions(m)]
    assert names == ['m_v_positive', 'positive_real_numeric']


def test_arm_axis_models_use_the_cartesian_inertia():
    arm = ArmModel()
    q = np.array([0.3, 1.2])
    jac = arm.jacobian(q)
    lam = np.linalg.inv(jac @ np.linalg.inv(arm.mass_matrix(q)) @ jac.T)
    jinv = np.linalg.inv(jac)
    b_c = jinv.T @ np.diag([0.05, 0.005]) @ jinv
    models = arm_axis_models(arm, q, AdmittanceParams(m_v=[1.0, 3.0]), [0.0, 0.1], [0.05, 0.005])
    for i, m in enumerate(models):
        assert m.m_r == pytest.approx(lam[i, i], rel=1e-9)
        assert m.b_r == pytest.approx(b_c[i, i], rel=1e-9)
    assert models[0].m_v == 1.0 and models[1].m_v == 3.0 and models[1].m_ps == 0.1
