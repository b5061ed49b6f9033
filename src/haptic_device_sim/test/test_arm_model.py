"""ArmModel against the thesis' closed forms (eqs 4.2-4.6, errata of docs/architecture.md)."""

import numpy as np
import pytest

from haptic_device_sim.arm import ArmModel, ArmModelError

L1, L2, M1, M2 = 0.2207, 0.1603, 12.88, 2.5  # thesis Appendix A
TOL = 1e-9


@pytest.fixture(scope='module')
def arm():
    return ArmModel()


def states(n=50, seed=3):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5.0, 5.0, 2)) for _ in range(n)]


def test_parameters_are_appendix_a(arm):
    assert arm.link_lengths == pytest.approx((L1, L2), abs=1e-12)
    assert arm.link_masses == pytest.approx((M1, M2), abs=1e-12)
    assert arm.torque_limits.tolist() == [88.2, 9.8]  # thesis 4.2.1


@pytest.mark.parametrize(('q', 'dq'), states())
def test_forward_kinematics_and_jacobian_eqs_4_2_to_4_4(arm, q, dq):
    t1, t12 = q[0], q[0] + q[1]
    # eqs 4.2, 4.3
    x = [L1 * np.cos(t1) + L2 * np.cos(t12), L1 * np.sin(t1) + L2 * np.sin(t12)]
    np.testing.assert_allclose(arm.forward_kinematics(q), x, rtol=0, atol=TOL)
    # eq 4.4
    jac = [
        [-L1 * np.sin(t1) - L2 * np.sin(t12), -L2 * np.sin(t12)],
        [L1 * np.cos(t1) + L2 * np.cos(t12), L2 * np.cos(t12)],
    ]
    np.testing.assert_allclose(arm.jacobian(q), jac, rtol=0, atol=TOL)


@pytest.mark.parametrize(('q', 'dq'), states())
def test_mass_matrix_eq_4_5_symmetric(arm, q, dq):
    c2 = np.cos(q[1])
    off = M2 * L2**2 / 3 + M2 * L1 * L2 * c2 / 2  # both off-diagonal terms (errata)
    expected = [
        [M1 * L1**2 / 3 + M2 * L2**2 / 3 + M2 * L1**2 + M2 * L1 * L2 * c2, off],
        [off, M2 * L2**2 / 3],
    ]
    np.testing.assert_allclose(arm.mass_matrix(q), expected, rtol=0, atol=TOL)


@pytest.mark.parametrize(('q', 'dq'), states())
def test_nonlinear_effects_eq_4_6(arm, q, dq):
    s2 = np.sin(q[1])
    h = M2 * L1 * L2 * s2
    expected = [-0.5 * h * dq[1] ** 2 - h * dq[0] * dq[1], 0.5 * h * dq[0] ** 2]
    np.testing.assert_allclose(arm.nonlinear_effects(q, dq), expected, rtol=0, atol=TOL)


@pytest.mark.parametrize(('q', 'dq'), states(10))
def test_aba_inverts_eq_3_11(arm, q, dq):
    # I qdd + N = tau + J^T f_tool  (eq 3.11 with the errata sign)
    tau = np.array([3.0, -0.7])
    f = np.array([5.0, -2.0])
    qdd = arm.forward_dynamics(q, dq, tau, f_tool=f)
    lhs = arm.mass_matrix(q) @ qdd + arm.nonlinear_effects(q, dq)
    np.testing.assert_allclose(lhs, tau + arm.jacobian(q).T @ f, rtol=0, atol=1e-9)


def test_tool_payload_is_a_point_mass_at_the_tool():
    arm, ref = ArmModel(), ArmModel()
    q = np.array([0.3, 1.1])
    arm.set_tool_payload(1.5)
    jac = ref.jacobian(q)
    np.testing.assert_allclose(
        arm.mass_matrix(q), ref.mass_matrix(q) + 1.5 * jac.T @ jac, rtol=0, atol=1e-12
    )
    arm.set_tool_payload(0.0)
    np.testing.assert_allclose(arm.mass_matrix(q), ref.mass_matrix(q), rtol=0, atol=1e-12)
    with pytest.raises(ArmModelError, match='>= 0 kg'):
        arm.set_tool_payload(-1.0)


def test_the_torque_limits_everyone_reads_are_the_urdfs():
    from haptic_device_sim.arm import urdf_torque_limits

    # The one place the motors' limits are written: the URDF's effort limits (thesis 4.2.1).
    assert urdf_torque_limits() == (88.2, 9.8)
    assert urdf_torque_limits() == tuple(ArmModel().torque_limits.tolist())
