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


# --- a law that cannot leave the finite numbers (docs/faults.md, gap 13) -----------------------
@pytest.mark.parametrize(
    ('changes', 'message'),
    [
        # T / m_v = 1e297 s/kg: one sample of 1 N sends v_d to 1e297 m/s
        ({'m_v': [1e-300, 2.0]}, r'm_v must be >= 1e-06 kg'),
        ({'m_v': 5e-324}, r'm_v must be >= 1e-06 kg'),
        # expm of the sampled system matrix overflows: Phi and Gamma are NaN
        ({'b_v': [0.0, 1e300]}, r'b_v T\^1 / m_v at most 1e\+30, i.e. b_v <= \[2e\+33, 2e\+33\]'),
        ({'k_v': 1e100}, r'k_v T\^2 / m_v at most 1e\+30, i.e. k_v <= \[2e\+36, 2e\+36\]'),
    ],
)
def test_virtual_dynamics_the_floats_cannot_hold_are_refused(changes, message):
    params = AdmittanceParams(**{'m_v': 2.0, **changes})
    with pytest.raises(AdmittanceError, match=message):
        params.validate(2, 1000.0)
    # on the edge of what is allowed, the exact discretisation is finite
    edge = AdmittanceParams(m_v=2.0, b_v=2e33, k_v=2e36)
    edge.validate(2, 1000.0)
    vd = VirtualDynamics(np.full(2, 2.0), np.full(2, 2e33), np.full(2, 2e36), DT)
    assert np.isfinite(vd.phi).all() and np.isfinite(vd.gamma).all()
    tiny = VirtualDynamics(np.full(2, 1e-6), np.zeros(2), np.zeros(2), DT)
    assert np.isfinite(tiny.phi).all() and np.isfinite(tiny.gamma).all()


def _law_sequence(ctrl, steps, restarts=None):
    """(parameter changes, f_hand) per sample -> the outputs (the node fuzzing's sample)."""
    dq = np.array([0.1, -0.2])
    out = []
    for changes, f_hand in steps:
        if changes:
            ctrl.set_params(AdmittanceParams(**{**ctrl.params.__dict__, **changes}))
        out.append(ctrl.update(Q, dq, np.asarray(f_hand, float), DT))
        if restarts is not None:
            restarts.append(ctrl.restarts)
    return out


def test_a_state_driven_beyond_the_floats_restarts_at_rest_instead_of_nan():
    # What the node fuzzing met (gap 13): accepted changes and inputs left the law's state far
    # out (T / m_v times a large force), its products with the gains overflowed, and inf - inf
    # is NaN, which the torque clip keeps: a NaN torque (there at the sample after G_f = 1.0).
    # Here with values that are still accepted: m_v at its smallest with a reading of 1e300 N
    # (v_d = 1e303 m/s, the torque clipped), then k_p = 1e300 (before: torque_computed -inf
    # and force_command [nan, nan] on ~/state; later terms NaN).
    ctrl = AdmittanceController(AdmittanceParams())
    f, huge = [1.0, -0.5], [1e300, -1e300]
    restarts = []
    out = _law_sequence(ctrl, [({}, f), ({'m_v': [1e-6, 1e-6]}, huge), ({'m_v': [2.0, 2.0]}, f),
                               ({'k_p': 1e300}, f), ({'G_f': 1.0}, f)], restarts)
    for o in out:
        for name in ('torque', 'torque_computed', 'terms', 'force_command', 'v_ref', 'x_v'):
            assert np.isfinite(getattr(o, name)).all(), name
    assert restarts == [0, 0, 0, 1, 1]
    # The restarted sample is the law's first sample from rest at the tool: what a fresh
    # controller with the same parameters gives for the same input.
    fresh = AdmittanceController(AdmittanceParams(k_p=1e300))
    first = fresh.update(Q, np.array([0.1, -0.2]), np.asarray(f, float), DT)
    np.testing.assert_array_equal(out[3].torque_computed, first.torque_computed)
    np.testing.assert_array_equal(out[3].x_v, first.x_v)


def test_a_sample_not_finite_even_from_rest_is_an_error_and_the_law_rests():
    # A reading of 1e300 N through a force gain of 1e300: no torque can be computed; the node
    # then sends zero torque (AdmittanceError) and the law starts again at the next sample.
    ctrl = AdmittanceController(AdmittanceParams(G_f=1e300, k_d=1e300))
    _law_sequence(ctrl, [({}, [1.0, -0.5])])
    with pytest.raises(AdmittanceError, match='not finite .* even from rest'):
        _law_sequence(ctrl, [({}, [1e300, -1e300])])
    assert not ctrl.started
    out = _law_sequence(ctrl, [({}, [1.0, -0.5])])
    assert np.isfinite(out[0].torque_computed).all()
