"""MIMO force loop of Lee et al. 2004 (inverse model, compensator, schedule), SISO baseline."""

import math

import numpy as np
import pytest

from haptic_controllers.identification import frf_matrix, multisine, spectra
from haptic_controllers.impedance import (
    ImpedanceController,
    ImpedanceError,
    ImpedanceInputs,
    ImpedanceParams,
    required_inputs,
)
from haptic_controllers.isotropic import (
    ForceLoopError,
    ImpedanceModel,
    InverseModel,
    ModelSchedule,
    ScalarCompensator,
    load_models,
    rotation,
    save_models,
)
from haptic_device_sim.arm import ArmModel

FS = 1000.0
HAND = ImpedanceModel(np.eye(2), 10.0 * np.eye(2), 300.0 * np.eye(2))
TOTAL = ImpedanceModel([[1.8, 0.2], [0.2, 7.8]], [[10.2, 0.1], [0.1, 11.1]], 300 * np.eye(2))


def test_inverse_model_is_the_backward_rule_of_section_5_2():
    # Lee et al. 2004, section 5.2: integrators -> T z / (z - 1), i.e. s -> (1 - z^-1) / T, with
    # the algebraic loop solved: the recursion's FRF equals Z_T(s_d) Z_H(s_d)^-1 to 1e-6.
    inv = InverseModel(HAND, FS)
    ms = multisine(np.arange(1, 31), 1000, FS, 1.0, seed=3)
    u = ms.signals(periods=6)
    out_spec, in_spec = [], []
    for c in range(2):
        inv.reset()
        y = np.array([inv.update(e, TOTAL) for e in u[c]])
        out_spec.append(spectra(y, 1000, ms.freq_bins, skip_periods=4))
        in_spec.append(spectra(u[c], 1000, ms.freq_bins, skip_periods=4))
    G = frf_matrix(np.stack(out_spec, 2), np.stack(in_spec, 2))
    ref = inv.response(TOTAL, ms.frequencies_hz)
    assert np.max(np.abs(G - ref)) < 1e-6 * np.max(np.abs(ref))
    # Relative degree zero: a step of e gives M_T M_H^-1 e at once, K_T K_H^-1 e at the end.
    inv.reset()
    e = np.array([1.0, -2.0])
    first = inv.update(e, TOTAL)
    T = 1 / FS
    lhs = HAND.M + T * HAND.B + T**2 * HAND.K
    a = np.linalg.solve(lhs, e)
    np.testing.assert_allclose(first, TOTAL.M @ a + TOTAL.B @ (T * a) + TOTAL.K @ (T * T * a))
    for _ in range(20000):
        last = inv.update(e, TOTAL)
    np.testing.assert_allclose(last, TOTAL.K @ np.linalg.solve(HAND.K, e), rtol=1e-6)
    # Z_T = Z_H: the identity.
    inv.reset()
    np.testing.assert_allclose(inv.update(e, HAND), e, atol=1e-12)


def test_scalar_compensator_gain_lag_lowpass():
    g = ScalarCompensator(5.0, 20.0, 1.0, [150.0], FS)
    r = g.response(np.array([1e-4, 5.0, 60.0]))
    assert abs(r[0]) == pytest.approx(5.0, rel=1e-6)  # DC: the gain
    s = 2j * math.pi * np.array([5.0, 60.0])
    cont = 5.0 * (1 + s / (2 * math.pi * 20)) / (1 + s / (2 * math.pi)) / (1 + s / (2 * math.pi
                                                                                    * 150))
    np.testing.assert_allclose(r[1:], cont, rtol=0.03)  # bilinear rule, f << fs
    # The per-sample filter is the designed transfer function.
    x = np.ones(3000)
    y = np.array([g.update(np.array([v, -v]))[0] for v in x])
    assert y[-1] == pytest.approx(5.0, rel=1e-6)
    with pytest.raises(ForceLoopError, match='pole < zero'):
        ScalarCompensator(1.0, 1.0, 20.0, [], FS)
    with pytest.raises(ForceLoopError, match='gain must be > 0'):
        ScalarCompensator(0.0, 0.0, 0.0, [], FS)


def test_schedule_rotates_with_theta1_and_interpolates_theta2():
    # J(theta1, theta2) = R(theta1) J(0, theta2): Lambda(q) = R Lambda(0, theta2) R^T.
    arm = ArmModel()
    arm.set_tool_payload(1.0)
    poses = [(0.3, 1.1), (0.0, math.pi / 2), (-0.4, 2.1)]

    def model(q):
        return ImpedanceModel(arm.cartesian_inertia(np.array(q)), 10 * np.eye(2),
                              300 * np.eye(2))

    sched = ModelSchedule(poses, [model(q) for q in poses], HAND)
    for q in poses:  # at the identified poses: the models themselves
        np.testing.assert_allclose(sched.total_at(q).M, model(q).M, atol=1e-9)
    q = (1.2, math.pi / 2)  # same theta2, another theta1: exact by the rotation
    np.testing.assert_allclose(sched.total_at(q).M, model(q).M, atol=1e-9)
    q = (0.1, 1.33)  # between: linear in theta2, within 10 % of the true inertia
    err = np.abs(sched.total_at(q).M - model(q).M) / np.max(np.abs(model(q).M))
    assert np.max(err) < 0.1
    np.testing.assert_allclose(rotation(0.4) @ rotation(-0.4), np.eye(2), atol=1e-15)


def test_models_file_round_trip(tmp_path):
    sched = ModelSchedule([(0.0, 1.5)], [TOTAL], HAND)
    path = save_models(tmp_path / 'm.yaml', sched, FS)
    back = load_models(path)
    np.testing.assert_allclose(back.total_at((0.0, 1.5)).M, TOTAL.M)
    np.testing.assert_allclose(back.hand.K, HAND.K)
    with pytest.raises(ForceLoopError, match='not found'):
        load_models(tmp_path / 'missing.yaml')
    (tmp_path / 'bad.yaml').write_text('hand: {M: 1}\n')
    with pytest.raises(ForceLoopError, match='not a models file'):
        load_models(tmp_path / 'bad.yaml')


def test_impedance_controller_variants(tmp_path):
    # A critically damped model hand (poles at -30 rad/s) settles within 2000 samples.
    hand = ImpedanceModel(np.eye(2), 60 * np.eye(2), 900 * np.eye(2))
    total = ImpedanceModel(TOTAL.M, TOTAL.B, 900 * np.eye(2))
    path = save_models(tmp_path / 'm.yaml', ModelSchedule([(0.0, 1.5)], [total], hand), FS)
    params = ImpedanceParams(variant='isotropic_force', isotropic_model_file=str(path),
                             force_loop_gain=2.0)
    assert required_inputs(params) == ('joint_states', 've_wrench', 'sensor_wrench')
    ctrl = ImpedanceController(params)
    q = np.array([0.0, 1.5])
    e = np.array([1.0, 0.5])
    for _ in range(2000):
        out = ctrl.update(ImpedanceInputs(q=q, dq=np.zeros(2), f_env=e, f_meas=np.zeros(2)))
    # DC: G = K K_T K_H^-1 = K here; tau = J^T F_cmd.
    np.testing.assert_allclose(out.force_command, 2.0 * e, rtol=1e-6)
    np.testing.assert_allclose(out.torque, ctrl.arm.jacobian(q).T @ out.force_command)
    # The SISO baseline: its own gain per axis.
    ctrl.set_params(ImpedanceParams(variant='siso_force', siso_gains=np.array([3.0, 7.0]),
                                    force_loop_lag_zero_hz=20.0, force_loop_lag_pole_hz=2.0))
    for _ in range(2000):
        out = ctrl.update(ImpedanceInputs(q=q, dq=np.zeros(2), f_env=e, f_meas=np.zeros(2)))
    np.testing.assert_allclose(out.force_command, [3.0, 3.5], rtol=1e-6)
    with pytest.raises(ImpedanceError, match='needs isotropic_model_file'):
        ImpedanceController(ImpedanceParams(variant='isotropic_force'))
    with pytest.raises(ImpedanceError, match='siso_gains'):
        ImpedanceController(ImpedanceParams(variant='siso_force', siso_gains=np.array([1, 0])))


@pytest.mark.parametrize('variant', ['isotropic_force', 'siso_force', 'force_feedback'])
def test_grip_switch_turns_the_force_loop_off(tmp_path, variant):
    """Grip released: zero force command and torque; on re-grip the loop starts afresh."""
    hand = ImpedanceModel(np.eye(2), 60 * np.eye(2), 900 * np.eye(2))
    path = save_models(tmp_path / 'm.yaml', ModelSchedule([(0.0, 1.5)], [TOTAL], hand), FS)
    params = ImpedanceParams(variant=variant, isotropic_model_file=str(path), K_F=2.0,
                             force_loop_gain=2.0, siso_gains=np.array([3.0, 7.0]),
                             force_loop_lag_zero_hz=20.0, force_loop_lag_pole_hz=2.0)
    q, e = np.array([0.0, 1.5]), np.array([1.0, 0.5])

    def inputs(grip):
        return ImpedanceInputs(q=q, dq=np.zeros(2), f_env=e, f_meas=np.zeros(2), grip=grip)

    ctrl, fresh = ImpedanceController(params), ImpedanceController(params)
    for _ in range(50):
        out = ctrl.update(inputs(True))
    assert np.linalg.norm(out.force_command) > 0.5
    for _ in range(5):
        out = ctrl.update(inputs(False))
        np.testing.assert_array_equal(out.force_command, np.zeros(2))
        np.testing.assert_array_equal(out.torque, np.zeros(2))
    for _ in range(20):
        np.testing.assert_allclose(ctrl.update(inputs(True)).force_command,
                                   fresh.update(inputs(True)).force_command, rtol=1e-12)
