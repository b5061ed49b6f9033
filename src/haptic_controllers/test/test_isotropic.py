"""MIMO force loop of Lee et al. 2004 (inverse model, compensator, schedule), SISO baseline."""

import math

import numpy as np
import pytest
from scipy import signal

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
    build_force_loop,
    load_models,
    notch_section,
    rotation,
    save_models,
    second_order_section,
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


def _notch_analog(f_hz, f_n, q, depth):
    """Lee et al. 2004, 5.3: (s^2 + 2 z1 w s + w^2) / (s^2 + 2 z2 w s + w^2), z2 = 1/(2q),
    z1 = depth z2, at ``s = j w_f``."""
    s, w = 1j * np.asarray(f_hz, float), float(f_n)
    z2 = 1 / (2 * q)
    return (s**2 + 2 * depth * z2 * w * s + w**2) / (s**2 + 2 * z2 * w * s + w**2)


def _warp(f_hz):
    """The bilinear rule's frequency map: digital f -> analog 2 fs tan(pi f / fs) / (2 pi)."""
    return FS * np.tan(np.pi * np.asarray(f_hz, float) / FS) / np.pi


@pytest.mark.parametrize('f_n, q, depth', [(55.0, 2.0, 0.0), (17.0, 0.5, 0.3), (100.0, 0.5, 0.3),
                                           (300.0, 5.0, 0.1)])
def test_notch_stage_is_the_analog_notch_at_the_prewarped_frequency(f_n, q, depth):
    g = ScalarCompensator(1.0, 0.0, 0.0, [], FS, notches=[(f_n, q, depth)])
    f = np.linspace(0.0, 0.499 * FS, 2000)
    # The bilinear rule with the notch prewarped: H(e^{jwT}) = H_a(j 2 fs tan(wT/2)) exactly,
    # the analog notch placed at the warped notch frequency.
    np.testing.assert_allclose(g.response(f), _notch_analog(_warp(f), _warp(f_n), q, depth),
                               rtol=1e-9, atol=1e-12)
    # |H| at DC 1, at the notch its depth.
    assert abs(g.response(np.array([0.0]))[0]) == pytest.approx(1.0, abs=1e-12)
    assert abs(g.response(np.array([f_n]))[0]) == pytest.approx(depth, abs=1e-9)
    # A sinusoid at the notch comes out scaled by the depth (the per-sample filter).
    n = np.arange(int(20 * FS))
    x = np.sin(2 * np.pi * f_n * n / FS)
    y = np.array([g.update(np.array([v, -v]))[0] for v in x])
    tail = slice(len(n) // 2, None)  # whole periods of every notch frequency here
    assert math.sqrt(2 * np.mean(y[tail] ** 2)) == pytest.approx(depth, abs=1e-3)


def test_full_notch_width_and_zeros():
    f_n, q = 55.0, 2.0
    g = ScalarCompensator(1.0, 0.0, 0.0, [], FS, notches=[(f_n, q, 0.0)])
    # -3 dB edges of the analog full notch: w+- = w (sqrt(1 + 1/(4 q^2)) +- 1/(2 q)), their
    # difference w / q; in digital they are the edges mapped back through the warp.
    w = _warp(f_n)
    edges_a = w * (np.sqrt(1 + 1 / (4 * q * q)) + np.array([-1, 1]) / (2 * q))
    assert edges_a[1] - edges_a[0] == pytest.approx(w / q, rel=1e-12)
    edges_d = FS * np.arctan(np.pi * edges_a / FS) / np.pi
    from scipy.optimize import brentq

    def db3(f):
        return abs(g.response(np.array([f]))[0]) ** 2 - 0.5
    found = [brentq(db3, 1.0, f_n - 1e-6, xtol=1e-12), brentq(db3, f_n + 1e-6, 400.0, xtol=1e-12)]
    np.testing.assert_allclose(found, edges_d, atol=1e-7)
    # Its zeros lie on the unit circle at the notch, where scipy's iirnotch puts them.
    b_ref, _ = signal.iirnotch(f_n, q, fs=FS)
    np.testing.assert_allclose(np.sort_complex(np.roots(g.b)), np.sort_complex(np.roots(b_ref)),
                               atol=1e-9)


def test_notches_multiply_into_g_and_are_parameters(tmp_path):
    notches = [(17.0, 0.5, 0.3), (55.0, 0.5, 0.3), (100.0, 0.5, 0.3)]  # Lee et al. 2004, 5.3
    f = np.array([0.5, 5.0, 17.0, 40.0, 55.0, 100.0, 300.0])
    base = ScalarCompensator(7.0, 14.0, 2.0, [150.0], FS)
    g = ScalarCompensator(7.0, 14.0, 2.0, [150.0], FS, notches=notches)
    expected = base.response(f)
    for fn, q, depth in notches:
        expected = expected * _notch_analog(_warp(f), _warp(fn), q, depth)
    # rtol: the rounding of the 8th-order polynomial form (b, a) near z = 1 (2 Hz pole).
    np.testing.assert_allclose(g.response(f), expected, rtol=1e-7)
    params = ImpedanceParams(variant='siso_force', force_loop_lag_zero_hz=14.0,
                             force_loop_lag_pole_hz=2.0, force_loop_lowpass_hz=150.0,
                             siso_gains=np.array([1.0, 1.0]),
                             force_loop_notch_hz=[n[0] for n in notches],
                             force_loop_notch_q=[n[1] for n in notches],
                             force_loop_notch_depth=[n[2] for n in notches])
    law = ImpedanceController(params)._force_loop
    np.testing.assert_allclose(law.g.response(f), g.response(f) / 7.0, rtol=1e-9)
    # No notch: the compensator of before (the lockstep references rest on it).
    plain = build_force_loop(params.replace(force_loop_notch_hz=(), force_loop_notch_q=(),
                                            force_loop_notch_depth=()))
    unit = ScalarCompensator(1.0, 14.0, 2.0, [150.0], FS)
    np.testing.assert_array_equal(plain.g.b, unit.b)
    np.testing.assert_array_equal(plain.g.a, unit.a)
    for bad, match in (((60.0, 0.0, 0.3), 'Q must be > 0'), ((600.0, 1.0, 0.3), r'\(0, 500.0\)'),
                       ((60.0, 1.0, 1.5), r'depth .* \[0, 1\]')):
        with pytest.raises(ForceLoopError, match=match):
            notch_section(*bad, FS)
    with pytest.raises(ImpedanceError, match='one value per notch, got 3, 1 and 3'):
        ImpedanceController(params.replace(force_loop_notch_q=[0.5]))


@pytest.mark.parametrize('section', [(50.0, 1 / math.sqrt(2), 200.0, 0.7), (8.0, 1.5, 40.0, 1.0),
                                     (120.0, 0.3, 450.0, 2.0)])
def test_second_order_section_is_the_analog_stage_at_the_prewarped_frequencies(section):
    fz, dz, fp, dp = section
    g = ScalarCompensator(1.0, 0.0, 0.0, [], FS, sections=[section])
    f = np.linspace(0.0, 0.499 * FS, 1500)
    wz, wp, s = 2 * np.pi * _warp(fz), 2 * np.pi * _warp(fp), 2j * np.pi * _warp(f)
    # Bilinear rule, both corners prewarped: H(e^{jwT}) = H_a(j 2 fs tan(wT/2)) with
    # H_a = (w_p^2 / w_z^2) (s^2 + 2 z_z w_z s + w_z^2) / (s^2 + 2 z_p w_p s + w_p^2).
    analog = (wp**2 / wz**2) * (s**2 + 2 * dz * wz * s + wz**2) / (s**2 + 2 * dp * wp * s + wp**2)
    np.testing.assert_allclose(g.response(f), analog, rtol=1e-9, atol=1e-12)
    assert abs(g.response(np.array([0.0]))[0]) == pytest.approx(1.0, abs=1e-12)


def test_section_over_the_force_filter_cancels_its_poles():
    # Zeros at the 2nd-order Butterworth's own poles (50 Hz, damping 1/sqrt(2)): the product of
    # filter and stage is the filter's zeros over the stage's poles, the filter's poles gone.
    b, a = signal.butter(2, 50.0, fs=FS)
    g = ScalarCompensator(1.0, 0.0, 0.0, [], FS, sections=[(50.0, 1 / math.sqrt(2), 200.0, 0.7)])
    np.testing.assert_allclose(np.sort_complex(np.roots(g.b)), np.sort_complex(np.roots(a)),
                               atol=1e-9)
    f = np.array([10.0, 50.0, 100.0])
    hs = signal.freqz(b, a, worN=f, fs=FS)[1]
    # Above the filter's corner the product has the phase of a 200 Hz stage, not of 50 Hz.
    assert np.all(np.abs(np.angle(hs * g.response(f))) < np.abs(np.angle(hs)))


def test_sections_are_a_parameter():
    params = ImpedanceParams(variant='siso_force', force_loop_lag_zero_hz=14.0,
                             force_loop_lag_pole_hz=2.0, force_loop_lowpass_hz=150.0,
                             siso_gains=np.array([1.0, 1.0]),
                             force_loop_sections=[50.0, 0.7071, 200.0, 0.7, 100.0, 1.0, 300.0,
                                                  1.0])
    law = ImpedanceController(params)._force_loop
    ref = ScalarCompensator(1.0, 14.0, 2.0, [150.0], FS, sections=[(50.0, 0.7071, 200.0, 0.7),
                                                                   (100.0, 1.0, 300.0, 1.0)])
    f = np.array([1.0, 20.0, 80.0])
    np.testing.assert_allclose(law.g.response(f), ref.response(f), rtol=1e-12)
    with pytest.raises(ImpedanceError, match='four values per section'):
        ImpedanceController(params.replace(force_loop_sections=[50.0, 0.7, 200.0]))
    for bad, match in (((50.0, 0.0, 200.0, 0.7), 'dampings must be > 0'),
                       ((50.0, 0.7, 500.0, 0.7), r'\(0, 500.0\)')):
        with pytest.raises(ForceLoopError, match=match):
            second_order_section(*bad, FS)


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
