"""Impedance laws against hand computations (Wen's thesis, eqs 3.9-3.20, 4.4-4.6; Bouri 2024; the
inertia-reduction paper)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from haptic_controllers.impedance import (
    CONDITION_HERE,
    CONDITION_WORKSPACE,
    ImpedanceController,
    ImpedanceError,
    ImpedanceInputs,
    ImpedanceParams,
    inertia_reduction_limit,
    required_inputs,
)
from haptic_device_sim.arm import ArmModel

# Wen's thesis, Appendix A.
L1, L2, M1, M2 = 0.2207, 0.1603, 12.88, 2.5

Q = np.array([0.4, 1.1])
DQ = np.array([0.8, -1.3])
F_E = np.array([3.0, -2.0])
F_MEAS = np.array([2.2, -1.1])


def jac_hand(q):
    """Thesis eq 4.4."""
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    s12, c12 = np.sin(q[0] + q[1]), np.cos(q[0] + q[1])
    return np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])


def inertia_hand(q):
    """Thesis eq 4.5, symmetric form of the errata."""
    c2 = np.cos(q[1])
    off = M2 * L2**2 / 3 + M2 * L1 * L2 * c2 / 2
    return np.array(
        [[M1 * L1**2 / 3 + M2 * L2**2 / 3 + M2 * L1**2 + M2 * L1 * L2 * c2, off],
         [off, M2 * L2**2 / 3]]
    )


def coriolis_hand(q, dq):
    """Thesis eq 4.6."""
    h = M2 * L1 * L2 * np.sin(q[1])
    return np.array([-h / 2 * dq[1] ** 2 - h * dq[0] * dq[1], h / 2 * dq[0] ** 2])


def jdot_qdot_hand(q, dq):
    """Time derivative of eq 3.13 at zero joint acceleration (eq 3.14's Jdot qd)."""
    w12 = dq[0] + dq[1]
    return np.array(
        [-L1 * np.cos(q[0]) * dq[0] ** 2 - L2 * np.cos(q[0] + q[1]) * w12**2,
         -L1 * np.sin(q[0]) * dq[0] ** 2 - L2 * np.sin(q[0] + q[1]) * w12**2]
    )


@pytest.fixture(scope='module')
def arm():
    return ArmModel()


def make(arm, **kw):
    return ImpedanceController(ImpedanceParams(**kw), arm=arm)


def settle_acceleration(ctrl, ddq, n=600, fs=1000.0, **inputs):
    """Feed dq(t) = DQ + ddq t until the filtered estimate equals ddq; returns the last output."""
    out = None
    for k in range(n):
        dq = DQ + ddq * (k - n + 1) / fs
        out = ctrl.update(ImpedanceInputs(q=Q, dq=dq, **inputs))
    np.testing.assert_allclose(out.acceleration_estimate, ddq, rtol=1e-6)
    return out


def test_open_loop_is_jt_fe(arm):
    # Thesis eq 3.9.
    out = make(arm).update(ImpedanceInputs(q=Q, dq=DQ, f_env=F_E))
    np.testing.assert_allclose(out.torque, jac_hand(Q).T @ F_E, atol=1e-12)
    assert list(out.terms) == ['environment']
    np.testing.assert_allclose(out.force_command, F_E)


def test_model_feedforward_adds_inertia_coriolis_friction(arm):
    # Bouri 2024: Z_d + Z_h - Z_h_hat; Z_h_hat = I(q) qdd_hat + N(q, qd) + b qd + f_c sign(qd).
    b_v, f_c, v_c = np.array([0.3, 0.05]), np.array([0.4, 0.1]), 0.02
    ctrl = make(arm, variant='model_feedforward', viscous_friction=b_v, coulomb_friction=f_c,
                coulomb_velocity=v_c, inertia_compensation=1.0)
    ddq = np.array([2.0, -5.0])
    out = settle_acceleration(ctrl, ddq, f_env=F_E)
    np.testing.assert_allclose(out.terms['environment'], jac_hand(Q).T @ F_E, atol=1e-12)
    np.testing.assert_allclose(out.terms['inertia'], inertia_hand(Q) @ ddq, rtol=1e-5)
    np.testing.assert_allclose(out.terms['coriolis'], coriolis_hand(Q, DQ), atol=1e-12)
    np.testing.assert_allclose(
        out.terms['friction'], b_v * DQ + f_c * np.tanh(DQ / v_c), atol=1e-12
    )
    np.testing.assert_allclose(out.torque, sum(out.terms.values()), atol=1e-12)


@pytest.mark.parametrize('k_f', [0.0, 0.5, 3.0])
def test_force_feedback_is_jt_of_fe_plus_kf_error(arm, k_f):
    # Carignan & Cleary, in Bouri 2024: tau = J^T (F_e + K_F (F_e - F_meas)).
    out = make(arm, variant='force_feedback', K_F=k_f).update(
        ImpedanceInputs(q=Q, dq=DQ, f_env=F_E, f_meas=F_MEAS)
    )
    np.testing.assert_allclose(
        out.torque, jac_hand(Q).T @ (F_E + k_f * (F_E - F_MEAS)), atol=1e-12
    )
    np.testing.assert_allclose(out.force_command, F_E + k_f * (F_E - F_MEAS), atol=1e-12)


def test_force_feedback_with_model_feedforward_is_the_sum_of_both(arm):
    ddq = np.array([-1.0, 4.0])
    ff = settle_acceleration(make(arm, variant='model_feedforward'), ddq, f_env=F_E)
    both = settle_acceleration(
        make(arm, variant='force_feedback', K_F=2.0, force_feedback_feedforward=True), ddq,
        f_env=F_E, f_meas=F_MEAS,
    )
    np.testing.assert_allclose(
        both.torque, ff.torque + jac_hand(Q).T @ (2.0 * (F_E - F_MEAS)), atol=1e-9
    )


def test_model_based_is_corrected_computed_torque(arm):
    # docs/architecture.md errata of eq 3.18: qdd_d = J^-1 (xdd_d - Jdot qd),
    # tau = I qdd_d + N - J^T F_hand, F_hand = -F_meas.
    xdd_d = np.array([0.7, -1.9])
    b_v = np.array([0.2, 0.1])
    out = make(arm, variant='model_based', viscous_friction=b_v).update(
        ImpedanceInputs(q=Q, dq=DQ, xdd_desired=xdd_d, f_meas=F_MEAS)
    )
    jac = jac_hand(Q)
    ddq_d = np.linalg.solve(jac, xdd_d - jdot_qdot_hand(Q, DQ))
    f_hand = -F_MEAS
    ref = inertia_hand(Q) @ ddq_d + coriolis_hand(Q, DQ) - jac.T @ f_hand + b_v * DQ
    np.testing.assert_allclose(out.torque, ref, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(out.terms['hand_force'], jac.T @ F_MEAS, atol=1e-12)
    assert not out.singularity_guard


def test_model_based_near_singularity_is_bounded_and_flagged(arm):
    ctrl = make(arm, variant='model_based')
    for q2 in (0.0, 1e-5, np.pi):
        out = ctrl.update(ImpedanceInputs(q=np.array([0.3, q2]), dq=np.zeros(2),
                                          xdd_desired=np.array([1.0, 1.0]), f_meas=np.zeros(2)))
        assert out.singularity_guard
        assert np.all(np.isfinite(out.torque))
        # Damped inverse norm <= 1 / (2 * damping) bounds qdd_d: |tau| <= |I| |xdd| / (2 lambda).
        assert np.linalg.norm(out.torque) <= np.linalg.norm(inertia_hand([0.3, q2]), 2) * (
            np.sqrt(2.0) / (2 * 0.01)
        )
        assert out.sigma_min < 0.01


def test_positive_feedback_feeds_back_mc_times_estimated_tool_acceleration(arm):
    # The inertia-reduction paper, Z_c = m_c s^2: F = F_e + m_c xdd_hat, xdd_hat = J qdd_hat +
    # Jdot qd (eq 3.14).
    m_c = 0.5
    ctrl = make(arm, variant='positive_feedback', m_c=m_c)
    ddq = np.array([1.5, 2.5])
    out = settle_acceleration(ctrl, ddq, f_env=F_E)
    jac = jac_hand(Q)
    xdd = jac @ ddq + jdot_qdot_hand(Q, DQ)
    np.testing.assert_allclose(out.torque, jac.T @ (F_E + m_c * xdd), rtol=1e-5)
    assert out.conditions == {CONDITION_WORKSPACE: True, CONDITION_HERE: True}


def test_positive_feedforward_variant_scales_the_environment(arm):
    # The inertia-reduction paper, Figs 5 and 7: F = (1 + K_f) F_e + K_f F_hand (scaled) or F_e +
    # K_f F_hand.
    k_f = 2.0
    jac = jac_hand(Q)
    inputs = ImpedanceInputs(q=Q, dq=DQ, f_env=F_E, f_meas=F_MEAS)
    scaled = make(arm, variant='positive_feedback', inertia_reduction='feedforward', K_f=k_f)
    np.testing.assert_allclose(scaled.update(inputs).torque,
                               jac.T @ ((1 + k_f) * F_E - k_f * F_MEAS), atol=1e-12)
    plain = make(arm, variant='positive_feedback', inertia_reduction='feedforward', K_f=k_f,
                 scale_environment=False)
    np.testing.assert_allclose(plain.update(inputs).torque, jac.T @ (F_E - k_f * F_MEAS),
                               atol=1e-12)
    # The inertia-reduction paper Fig 8 (gains ganged) is Carignan & Cleary's force feedback with
    # K_F = K_f.
    ff = make(arm, variant='force_feedback', K_F=k_f)
    np.testing.assert_allclose(scaled.update(inputs).torque, ff.update(inputs).torque,
                               atol=1e-12)


def lambda_min_hand(q2):
    """Smallest eigenvalue of (J I^-1 J^T)^-1 from eqs 4.4 and 4.5."""
    q = np.array([0.0, q2])
    jac = jac_hand(q)
    lam = np.linalg.inv(jac @ np.linalg.solve(inertia_hand(q), jac.T))
    return np.linalg.eigvalsh(lam)[0]


def test_stability_limit_is_smallest_cartesian_mass_plus_hand(arm):
    grid = np.linspace(0.01, np.pi - 0.01, 2000)
    m_m = min(lambda_min_hand(q2) for q2 in grid)
    assert inertia_reduction_limit(arm, 0.0) == pytest.approx(m_m, rel=1e-4)
    assert inertia_reduction_limit(arm, 0.4) == pytest.approx(m_m + 0.4, rel=1e-4)
    # Order of magnitude of the inertia-reduction paper's interface (m_m = 0.86 kg) and at most m2
    # / 3 + margin.
    assert 0.5 < m_m < M2 / 3


def test_mc_at_or_above_the_limit_is_refused_with_the_limit_in_the_reason(arm):
    ctrl = make(arm, variant='positive_feedback', m_h=0.3)
    limit = ctrl.stability_limit()
    ctrl.set_params(ctrl.params.replace(m_c=0.99 * limit))
    for m_c in (limit, 1.5 * limit):
        with pytest.raises(ImpedanceError, match=r'm_c .* stability limit m_m \+ m_h'):
            ctrl.set_params(ctrl.params.replace(m_c=m_c))
    assert ctrl.params.m_c == pytest.approx(0.99 * limit)
    # Lowering the assumed hand mass below what the accepted m_c needs is refused too.
    with pytest.raises(ImpedanceError, match='stability limit'):
        ctrl.set_params(ctrl.params.replace(m_h=0.0))


@pytest.mark.parametrize(
    ('change', 'match'),
    [({'variant': 'pid'}, 'allowed: open_loop'), ({'K_F': -1.0}, 'K_F must'),
     ({'K_f': float('nan')}, 'K_f must'), ({'inertia_reduction': 'x'}, 'allowed: feedback'),
     ({'acceleration_cutoff_hz': 600.0}, 'Nyquist'), ({'viscous_friction': [1.0]}, None),
     ({'coulomb_friction': [-1.0, 0.0]}, 'coulomb_friction must'),
     ({'inertia_compensation': 1.5}, r'\[0, 1\]')],
)
def test_bad_parameters_are_refused_and_previous_kept(arm, change, match):
    ctrl = make(arm, variant='force_feedback', K_F=1.0)
    if match is None:  # a scalar or 1-element list applies to both joints
        ctrl.set_params(ctrl.params.replace(**change))
        np.testing.assert_allclose(ctrl.params.viscous_friction, [1.0, 1.0])
        return
    with pytest.raises(ImpedanceError, match=match):
        ctrl.set_params(ctrl.params.replace(**change))
    assert ctrl.params.variant == 'force_feedback' and ctrl.params.K_F == 1.0


def test_saturation_predicted_per_joint(arm):
    q = np.array([0.0, np.pi / 2])
    out = make(arm).update(ImpedanceInputs(q=q, dq=np.zeros(2), f_env=np.array([0.0, 100.0])))
    # J^T [0, 100] at (0, pi/2): tau = [100 L1, 0]; neither exceeds 88.2 / 9.8 Nm.
    np.testing.assert_allclose(out.torque, [100 * L1, 0.0], atol=1e-9)
    assert out.saturation.tolist() == [False, False]
    out = make(arm).update(ImpedanceInputs(q=q, dq=np.zeros(2), f_env=np.array([-80.0, 420.0])))
    # tau = [80 L2 + 420 L1, 80 L2] = [105.5, 12.8] Nm: both above 88.2 / 9.8 Nm.
    assert out.saturation.tolist() == [True, True]


def test_variant_change_resets_the_acceleration_estimate(arm):
    ctrl = make(arm, variant='model_feedforward')
    settle_acceleration(ctrl, np.array([3.0, 3.0]), f_env=F_E)
    ctrl.set_params(ctrl.params.replace(variant='positive_feedback', m_c=0.2))
    out = ctrl.update(ImpedanceInputs(q=Q, dq=DQ, f_env=F_E))
    np.testing.assert_allclose(out.acceleration_estimate, 0.0)


def test_required_inputs_per_variant():
    assert required_inputs(ImpedanceParams()) == ('joint_states', 've_wrench')
    assert 'sensor_wrench' in required_inputs(ImpedanceParams(variant='force_feedback'))
    assert set(required_inputs(ImpedanceParams(variant='model_based'))) == {
        'joint_states', 've_state', 'sensor_wrench'}
    assert 'sensor_wrench' in required_inputs(
        ImpedanceParams(variant='positive_feedback', inertia_reduction='feedforward'))


def test_missing_input_is_an_error(arm):
    with pytest.raises(ImpedanceError, match='needs the input f_meas'):
        make(arm, variant='force_feedback').update(ImpedanceInputs(q=Q, dq=DQ, f_env=F_E))


def simulate_computed_torque(arm, dt, t_end, mass, damping, stiffness, x0, f_hand_of_t):
    """Arm under the model-based law, exact model, hand force known; returns t, x (tool)."""
    ctrl = make(arm, variant='model_based', sample_rate=1.0 / dt)
    q = arm.inverse_kinematics(x0 + np.array([0.01, -0.005]))
    dq = np.zeros(2)
    n = int(round(t_end / dt))
    xs = np.empty((n + 1, 2))
    xs[0] = arm.forward_kinematics(q)
    for k in range(n):
        t = k * dt
        f_hand = f_hand_of_t(t)
        x, xd = arm.forward_kinematics(q), arm.tool_velocity(q, dq)
        # The VE's desired acceleration (errata form of eq 3.19).
        xdd_d = (f_hand - damping * xd - stiffness * (x - x0)) / mass
        out = ctrl.update(ImpedanceInputs(q=q, dq=dq, xdd_desired=xdd_d, f_meas=-f_hand), dt)

        def rhs(state, tt, tau=out.torque):
            qq, vv = state[:2], state[2:]
            return np.concatenate([vv, arm.forward_dynamics(qq, vv, tau, f_tool=f_hand_of_t(tt))])

        # RK4 over the sample with the torque held (zero-order hold); the hand force is continuous.
        s = np.concatenate([q, dq])
        k1 = rhs(s, t)
        k2 = rhs(s + dt / 2 * k1, t + dt / 2)
        k3 = rhs(s + dt / 2 * k2, t + dt / 2)
        k4 = rhs(s + dt * k3, t + dt)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        q, dq = s[:2], s[2:]
        xs[k + 1] = arm.forward_kinematics(q)
    return np.arange(n + 1) * dt, xs


def test_computed_torque_makes_the_arm_follow_the_ve_dynamics(arm):
    # Thesis ch. 3.3: with an exact model the closed loop is M xdd + B xd + K (x - x0) = F_hand.
    mass, damping, stiffness = 2.0, 15.0, 300.0
    x0 = np.array([0.25, 0.15])

    def f_hand(t):
        return np.array([4.0 * np.sin(2 * np.pi * 1.5 * t), 2.0 + 3.0 * np.cos(2 * np.pi * t)])

    t_end = 0.5

    def ve(t, s):
        # Reference: the VE's ODE, M xdd + B xd + K (x - x0) = F_hand (eq 3.10, errata sign).
        return np.concatenate([s[2:], (f_hand(t) - damping * s[2:] - stiffness *
                                       (s[:2] - x0)) / mass])

    errors = {}
    for dt in (2e-3, 2e-4):
        t, xs = simulate_computed_torque(arm, dt, t_end, mass, damping, stiffness, x0, f_hand)
        ref = solve_ivp(ve, (0.0, t_end), np.concatenate([xs[0], np.zeros(2)]), t_eval=t,
                        rtol=1e-10, atol=1e-12)
        errors[dt] = np.max(np.abs(xs - ref.y[:2].T))
    excursion = np.max(np.abs(ref.y[:2].T - ref.y[:2, :1].T))
    # The law renders the VE up to the zero-order hold of the torque: first order in dt, so a
    # tenfold finer sampling gives a (nearly) tenfold smaller error, below 0.5 % here.
    assert errors[2e-4] < 5e-3 * excursion, (errors, excursion)
    assert errors[2e-4] < errors[2e-3] / 7, errors
