"""Admittance law core (Keemink et al. 2018): blocks, arm controller, limits, singularity,
parameters."""

import numpy as np
import pytest
import scipy.signal

from haptic_controllers.admittance import (
    AdmittanceController,
    AdmittanceError,
    AdmittanceParams,
    LinearFilter,
    VirtualDynamics,
    force_filter_coefficients,
)
from haptic_controllers.estimators import HapticControllerError
from haptic_device_sim.arm import ArmModel, urdf_torque_limits

DT = 1e-3
Q = np.array([0.3, 1.2])


@pytest.mark.parametrize(
    ('changes', 'message'),
    [
        ({'m_v': 0.0}, 'm_v must be > 0'),
        ({'m_v': [1.0, -1.0]}, 'm_v must be > 0'),
        ({'b_v': -1.0}, 'b_v must be >= 0'),
        ({'k_i': -5.0}, 'k_i must be'),
        ({'G_f': float('nan')}, 'G_f must be'),
        ({'filter_order': 2, 'cutoff_hz': 500.0}, 'Nyquist'),
        ({'filter_order': 9}, 'filter_order'),
        ({'m_v': [1.0, 2.0, 3.0]}, '2 values'),
    ],
)
def test_invalid_parameters_are_refused(changes, message):
    with pytest.raises(AdmittanceError, match=message) as err:
        AdmittanceParams(**changes).validate(2, 1000.0)
    assert isinstance(err.value, HapticControllerError)


def test_linear_filter_is_lfilter():
    b, a = force_filter_coefficients(3, 40.0, 1000.0)
    u = np.random.default_rng(1).normal(size=(300, 2))
    f = LinearFilter(b, a, 2)
    y = np.array([f.update(x) for x in u])
    np.testing.assert_allclose(y, scipy.signal.lfilter(b, a, u, axis=0), atol=1e-12)


def test_virtual_dynamics_are_exact_at_the_samples():
    # m_v vd + b_v v = F with F held: v(t) = F / b_v (1 - exp(-b_v t / m_v)), v_d = v_{k+1}.
    m_v, b_v, f = 0.5, 20.0, 3.0
    vd = VirtualDynamics(np.array([m_v]), np.array([b_v]), np.array([0.0]), DT)
    v = np.array([vd.update(np.array([f]))[1][0] for _ in range(100)])
    t = DT * np.arange(1, 101)
    np.testing.assert_allclose(v, f / b_v * (1 - np.exp(-b_v * t / m_v)), rtol=1e-12)


def test_virtual_spring_settles_at_f_over_k():
    vd = VirtualDynamics(np.array([1.0]), np.array([40.0]), np.array([400.0]), DT)
    for _ in range(3000):
        x, v, _ = vd.update(np.array([8.0]))
    assert x[0] == pytest.approx(8.0 / 400.0, rel=1e-9)


def test_at_rest_without_force_the_torque_is_zero():
    ctrl = AdmittanceController(AdmittanceParams())
    for _ in range(5):
        out = ctrl.update(Q, np.zeros(2), np.zeros(2), DT)
    np.testing.assert_allclose(out.torque, 0.0, atol=1e-12)


def test_anti_windup_at_the_torque_limits():
    # A hand force on a blocked arm for 2 s: the integral stops at the torque limits instead of
    # winding up, so after the force reverses it changes sign within a fraction of the 2 s an
    # unbounded integral would need.
    ctrl = AdmittanceController(AdmittanceParams(m_v=0.05, b_v=40.0))
    lim = np.array(urdf_torque_limits())  # the default limits: the URDF's efforts
    f = np.array([20.0, 20.0])
    for _ in range(2000):
        out = ctrl.update(Q, np.zeros(2), f, DT)
        assert np.all(np.abs(out.torque) <= lim + 1e-12)
        assert np.all(np.abs(out.terms[1]) <= lim + 1e-12)
    assert abs(out.torque[1]) > 0.95 * lim[1]  # joint2 held at its limit
    sign = np.sign(out.terms[1])
    k = 0
    for k in range(2000):  # noqa: B007
        out = ctrl.update(Q, np.zeros(2), -f, DT)
        if np.all(np.sign(out.terms[1]) != sign):
            break
    assert k * DT < 0.2


def test_singular_configuration_uses_the_damped_inverse():
    ctrl = AdmittanceController(AdmittanceParams())
    q = np.array([0.2, 0.0])  # stretched arm: J is singular
    out = ctrl.update(q, np.zeros(2), np.array([5.0, 5.0]), DT)
    out = ctrl.update(q, np.zeros(2), np.array([5.0, 5.0]), DT)
    assert out.guard_active
    assert out.sigma_min < 1e-9
    assert np.all(np.isfinite(out.torque)) and np.all(np.isfinite(out.dq_d))


def test_parameter_change_keeps_the_virtual_state():
    ctrl = AdmittanceController(AdmittanceParams(m_v=1.0))
    for _ in range(50):
        out = ctrl.update(Q, np.zeros(2), np.array([2.0, 0.0]), DT)
    v_before = out.v_ref.copy()
    ctrl.set_params(AdmittanceParams(m_v=1.0, k_p=150.0, k_i=1000.0))
    out = ctrl.update(Q, np.zeros(2), np.zeros(2), DT)
    np.testing.assert_allclose(out.v_ref, v_before, rtol=1e-12)  # no force: v_d holds
    with pytest.raises(AdmittanceError):
        ctrl.set_params(AdmittanceParams(m_v=-1.0))


def test_pure_damping_reference_on_the_arm():
    # Y_v = 1 / (m_v s + b_v): a constant hand force gives v_ref -> F / b_v along the force.
    ctrl = AdmittanceController(AdmittanceParams(m_v=0.05, b_v=40.0), ArmModel())
    for _ in range(200):
        out = ctrl.update(Q, np.zeros(2), np.array([4.0, -2.0]), DT)
    np.testing.assert_allclose(out.v_ref, [0.1, -0.05], rtol=1e-9)


def test_non_finite_inputs_are_refused():
    ctrl = AdmittanceController(AdmittanceParams())
    with pytest.raises(AdmittanceError, match='f_hand must be 2 finite values'):
        ctrl.update(Q, np.zeros(2), np.array([np.nan, 0.0]), DT)
