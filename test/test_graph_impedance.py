"""Impedance control on the whole simulated rig, lockstep, one process.

Graph: haptic_device (arm, motors, friction, sensors, the operator's hand) -> force_sensor ->
virtual_env -> impedance_controller -> torque_guard -> haptic_device. The figures are measured
from the device's ground truth (/device/ground_truth: the hand's interaction force and the tool's
acceleration) and from the loop's own topics. Each run is a few simulated seconds. Plots are
written to $HAPTIC_FIGURES_DIR when it is set (else to pytest's temporary directory).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from graph_util import impedance_graph, params, run_recorded
from haptic_msgs.msg import ControllerState, DeviceGroundTruth, GuardStatus
from rclpy.parameter import Parameter

from haptic_common.lockstep import LockstepGraph
from haptic_device_sim.arm import ArmModel

FS = 1000.0
# Device start: q = (0, pi/2), tool at (L1, L2) (device.yaml).
Q0 = np.array([0.0, np.pi / 2])
# The operator's hand in these runs: firmer than device.yaml's default so that it leads the tool.
HAND = {'operator.k_h': 1000.0, 'operator.b_h': 20.0}
# Samples discarded at the start of a dynamic run (transients of the hand and the filters).
SETTLE = 500
# First samples of a run during which the guard's start-up zero torque may step the device.
STARTUP_SAMPLES = 3


@pytest.fixture(scope='module')
def figures(tmp_path_factory):
    path = Path(os.environ.get('HAPTIC_FIGURES_DIR') or tmp_path_factory.mktemp('figures'))
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture(scope='module')
def arm():
    return ArmModel()


def run_graph(n, device=None, ve=None, controller=None, sensor=None):
    """Run the lockstep graph for n samples; returns the recorded topics as lists of messages."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = []
    try:
        nodes = impedance_graph(ctx, {**HAND, **(device or {})}, sensor, ve, controller)
        return run_recorded(ctx, nodes, {
            'truth': ('/device/ground_truth', DeviceGroundTruth),
            'sensor': ('/force_sensor/wrench', WrenchStamped),
            've': ('/virtual_env/wrench', WrenchStamped),
            'state': ('/impedance_controller/state', ControllerState),
            'guard': ('/torque_guard/status', GuardStatus),
        }, n)
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=ctx)


def xy(v):
    return np.array([v.x, v.y])


def truth_arrays(rec):
    stamps = sorted(rec['truth'])
    t = np.array(stamps) * 1e-9
    msgs = [rec['truth'][s] for s in stamps]
    f = np.array([xy(m.interaction_force) for m in msgs])
    x = np.array([xy(m.tool_position) for m in msgs])
    v = np.array([xy(m.tool_velocity) for m in msgs])
    a = np.array([xy(m.tool_acceleration) for m in msgs])
    return t, f, x, v, a


def check_loop_health(rec, missed, n):
    assert missed == 0
    states = rec['state']
    assert len(states) >= n - 2, f'{len(states)} controller states for {n} samples'
    last = rec['guard'][max(rec['guard'])]
    assert last.count_nan == last.count_inf == 0
    # In lockstep the controller answers within the sample it was given; only the first samples,
    # which the guard answers with its start-up zero torque before the controller's first
    # command, may already see the clock of the next one.
    latency = np.array([s.loop_latency for s in states.values()]) * 1e6
    print(f'controller loop latency: median {np.median(latency):.0f} us, '
          f'p99 {np.percentile(latency, 99):.0f} us')
    ages = [s.input_age_samples for s in states.values()]
    late = [k for k, age in enumerate(ages) if age != 0]
    assert all(k < STARTUP_SAMPLES for k in late), (late[:20], len(late))


def savefig(fig, figures, name):
    path = figures / name
    fig.savefig(path, dpi=90)
    print(f'figure: {path}')


# --- static two-spring holds ------------------------------------------------------------------

# Offsets of the hand's hold points from the start point [m], each held HOLD_S seconds.
HOLD_OFFSETS = np.array([[0.02, 0.0], [0.0, 0.015], [-0.015, -0.01], [0.012, 0.02]])
HOLD_S = 0.8
# A well-damped grip for the holds (the heavy direction of the arm, 6.8 kg, on the springs and the
# hand rings at about 2 Hz with device.yaml's b_h).
HOLD_HAND = {'operator.b_h': 150.0}
# Last part of each hold that is averaged [s].
AVERAGE_S = 0.25


def error_budget(arm, q, noise_std_n, n_avg, truth):
    """What the measured force may differ from the VE force by, per axis [N].

    Residual motion: the mean inertial force Lambda(q) a and viscous friction J^-T B qd of the
    samples averaged (the hand settles slowly towards its hold point).
    Friction: at rest the joints can stick with up to the Coulomb torque tau_c, felt at the tool
    as J^-T tau_c; the D/A quantization of the torque (12 bits over +-limit) adds half an LSB.
    A/D quantization of the sensor (16 bits over +-5 V through the calibration gain) adds half
    an LSB, and noise 4 standard deviations of the mean of the (filtered, correlated) samples.
    """
    dev = {p.name: p.value for p in params('haptic_device', sim_time=False)}
    tau_c = np.array(dev['friction.coulomb'])
    dac_lsb = 2 * np.array(dev['motor.torque_limits']) / 2 ** dev[
        'motor.dac_bits']
    jinv_t = np.abs(np.linalg.inv(arm.jacobian(q)).T)
    gain_v_per_n = np.array(dev['force_sensor.gain_v_per_lb']) / 4.4482216152605
    adc_lsb_n = 2 * dev['force_sensor.adc_full_scale_v'] / 2 ** dev['force_sensor.adc_bits'] / (
        gain_v_per_n)
    # Correlation time of the 20 Hz Butterworth-filtered noise: about 1 / (2 * 20 Hz) = 25 samples.
    noise = 4 * noise_std_n / np.sqrt(n_avg / 25.0)
    acc = np.mean([[m.tool_acceleration.x, m.tool_acceleration.y] for m in truth], axis=0)
    dq = np.mean([m.velocity for m in truth], axis=0)
    motion = np.abs(arm.cartesian_inertia(q) @ acc) + jinv_t @ np.abs(
        np.array(dev['friction.viscous']) * dq)
    return {
        'friction': jinv_t @ tau_c,
        'motion': motion,
        'torque_dac': jinv_t @ (dac_lsb / 2),
        'sensor_adc': adc_lsb_n / 2,
        'noise': noise,
    }


def test_static_two_spring_holds_measured_force_equals_ve_force(arm, figures):
    x_start = arm.forward_kinematics(Q0)
    points = (x_start + HOLD_OFFSETS).reshape(-1).tolist()
    n = int(HOLD_S * FS * len(HOLD_OFFSETS))
    rec, missed = run_graph(
        n,
        device={**HOLD_HAND, 'operator.profile': 'hold', 'operator.hold_points': points,
                'operator.hold_durations': [HOLD_S] * len(HOLD_OFFSETS)},
        ve={'model': 'two_spring', 'B': 0.0},
        controller={'variant': 'open_loop'},
    )
    check_loop_health(rec, missed, n)
    stamps = sorted(set(rec['sensor']) & set(rec['ve']))
    t = np.array(stamps) * 1e-9
    f_meas = np.array([xy(rec['sensor'][s].wrench.force) for s in stamps])
    f_ve = np.array([xy(rec['ve'][s].wrench.force) for s in stamps])
    rows = []
    for i in range(len(HOLD_OFFSETS)):
        end = (i + 1) * HOLD_S
        sel = (t > end - AVERAGE_S) & (t <= end - 0.002)
        truth = [m for s, m in rec['truth'].items() if end - AVERAGE_S < s * 1e-9 <= end - 0.002]
        q = np.mean([m.position for m in truth], axis=0)
        speed = max(np.hypot(m.tool_velocity.x, m.tool_velocity.y) for m in truth)
        noise_std = np.std(f_meas[sel] - f_ve[sel], axis=0)
        budget = error_budget(arm, q, noise_std, sel.sum(), truth)
        bound = sum(budget.values())
        err = f_meas[sel].mean(axis=0) - f_ve[sel].mean(axis=0)
        rows.append((i, f_ve[sel].mean(axis=0), err, bound, budget, speed))
        print(f'hold {i}: VE force {f_ve[sel].mean(axis=0).round(3)} N, measured - VE '
              f'{err.round(4)} N, bound {bound.round(4)} N '
              f'({ {k: v.round(4).tolist() for k, v in budget.items()} }), '
              f'max tool speed {speed:.2e} m/s')
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for j, name in enumerate('xy'):
        axes[j].plot(t, f_ve[:, j], label=f'VE F{name}')
        axes[j].plot(t, f_meas[:, j], lw=0.6, label=f'measured F{name}')
        axes[j].set_ylabel('[N]')
        axes[j].legend(loc='upper right')
    axes[1].set_xlabel('t [s]')
    fig.suptitle('two-spring holds, open loop: /force_sensor/wrench vs /virtual_env/wrench')
    savefig(fig, figures, 'impedance_static_two_spring.png')
    plt.close(fig)
    for i, f_ve_mean, err, bound, _budget, speed in rows:
        # The holds press the springs: forces of several newtons, the tool (nearly) at rest.
        assert np.linalg.norm(f_ve_mean) > 2.0, (i, f_ve_mean)
        assert speed < 5e-3, (i, speed)
        assert np.all(np.abs(err) <= bound), (i, err, bound)


# --- free space: apparent inertia ---------------------------------------------------------------

FREE_N = 2000
FREE_SINE = {'operator.profile': 'sinusoid', 'operator.sinusoid_frequency': 2.0,
             'operator.sinusoid_amplitude': 0.01}
K_F_VALUES = (1.0, 2.0, 4.0)


def apparent_mass(t, f, v, a, d):
    """Least-squares fit of the hand's force along d: -F_int.d = m a.d + b v.d + c sign(v.d) + e.

    -F_int is the force of the hand on the tool; ``m`` is the apparent inertia along d, ``b`` and
    ``c`` take up damping (and the phase of the sensor filter) and friction.
    """
    sel = slice(SETTLE, None)
    fd, ad, vd = -(f[sel] @ d), a[sel] @ d, v[sel] @ d
    regressors = np.column_stack([ad, vd, np.sign(vd), np.ones_like(ad)])
    coef, *_ = np.linalg.lstsq(regressors, fd, rcond=None)
    resid = fd - regressors @ coef
    return coef[0], coef, float(np.std(resid) / np.std(fd))


def test_free_space_apparent_inertia_open_loop_and_force_feedback(arm, figures):
    lam = arm.cartesian_inertia(Q0)
    w, u = np.linalg.eigh(lam)
    ve = {'model': 'mbk', 'M': 0.1, 'B': 0.0, 'K': 0.0}
    runs = []
    # Open loop along both principal directions of Lambda(q0); force feedback along the heavy one.
    cases = [('open_loop', 0.0, 0), ('open_loop', 0.0, 1)] + [
        ('force_feedback', k_f, 1) for k_f in K_F_VALUES]
    for variant, k_f, axis in cases:
        d = u[:, axis]
        rec, missed = run_graph(
            FREE_N, device={**FREE_SINE, 'operator.sinusoid_direction': d.tolist()}, ve=ve,
            controller={'variant': variant, 'K_F': k_f})
        check_loop_health(rec, missed, FREE_N)
        t, f, x, v, a = truth_arrays(rec)
        m_app, coef, rel_resid = apparent_mass(t, f, v, a, d)
        expected = w[axis] / (1.0 + k_f)
        runs.append((variant, k_f, axis, m_app, expected, coef, rel_resid, a @ d, -(f @ d)))
        print(f'{variant} K_F={k_f:g} along {d.round(3)}: apparent inertia {m_app:.4f} kg, '
              f'expected lambda/(1+K_F) = {expected:.4f} kg ({100 * (m_app / expected - 1):+.2f} '
              f'%), fit b {coef[1]:.3f} N s/m, c {coef[2]:.3f} N, residual {rel_resid:.3f}, '
              f'acceleration rms {np.std(a[SETTLE:] @ d):.2f} m/s^2')
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for variant, k_f, axis, m_app, _expected, _c, _r, acc, force in runs:
        axes[0].plot(acc[SETTLE:], force[SETTLE:], '.', ms=1,
                     label=f'{variant} K_F={k_f:g} dir {axis}: {m_app:.3f} kg')
    axes[0].set_xlabel('tool acceleration along d [m/s^2]')
    axes[0].set_ylabel('hand force on tool along d [N]')
    axes[0].legend(fontsize=7)
    k = np.linspace(0, max(K_F_VALUES), 50)
    axes[1].plot(k, w[1] / (1 + k), label='lambda_max / (1 + K_F)')
    axes[1].plot([r[1] for r in runs if r[2] == 1], [r[3] for r in runs if r[2] == 1], 'o',
                 label='measured')
    axes[1].set_xlabel('K_F')
    axes[1].set_ylabel('apparent inertia [kg]')
    axes[1].legend()
    fig.suptitle('free space: apparent tool inertia, open loop and force feedback (Bouri 2024)')
    savefig(fig, figures, 'impedance_free_space_inertia.png')
    plt.close(fig)
    for variant, k_f, axis, m_app, expected, _coef, rel_resid, _a, _f in runs:
        # Open loop: the Cartesian inertia (J I^-1 J^T)^-1; force feedback: divided by 1 + K_F.
        # 5 %: the tool moves +-1 cm around q0 (Lambda changes with theta2), and the sensor's
        # 20 Hz filter delays the fed-back force.
        assert m_app == pytest.approx(expected, rel=0.05), (variant, k_f, axis)
        assert rel_resid < 0.2, (variant, k_f, rel_resid)
    ff = [r[3] for r in runs if r[0] == 'force_feedback']
    assert all(a > b for a, b in zip(ff, ff[1:], strict=False))


# --- model feed-forward: Z_d + Z_h - Z_h_hat (Bouri 2024)
# ------------------------------------------

ALPHA = 0.5


def test_model_feedforward_removes_its_share_of_inertia_and_the_friction(arm):
    lam = arm.cartesian_inertia(Q0)
    w, u = np.linalg.eigh(lam)
    d = u[:, 1]
    ve = {'model': 'mbk', 'M': 0.1, 'B': 0.0, 'K': 0.0}
    fits = {}
    for variant in ('open_loop', 'model_feedforward'):
        rec, missed = run_graph(
            FREE_N, device={**FREE_SINE, 'operator.sinusoid_direction': d.tolist()}, ve=ve,
            controller={'variant': variant, 'inertia_compensation': ALPHA})
        check_loop_health(rec, missed, FREE_N)
        t, f, x, v, a = truth_arrays(rec)
        fits[variant] = apparent_mass(t, f, v, a, d)
        m_app, coef, rel_resid = fits[variant]
        print(f'{variant} (alpha = {ALPHA:g}) along {d.round(3)}: apparent inertia '
              f'{m_app:.4f} kg, Coulomb part {coef[2]:.3f} N, viscous {coef[1]:.3f} N s/m, '
              f'residual {rel_resid:.3f}')
    m_ff, coef_ff, resid_ff = fits['model_feedforward']
    # I(q) qdd_hat fed forward with alpha: the hand feels (1 - alpha) Lambda (+ the lag of the
    # 20 Hz filtered acceleration estimate, a few percent).
    assert m_ff == pytest.approx((1 - ALPHA) * w[1], rel=0.08)
    # The friction estimate (device.yaml's values) removes most of the Coulomb force felt.
    assert abs(coef_ff[2]) < 0.25 * abs(fits['open_loop'][1][2])
    assert resid_ff < 0.2


# --- runtime change of variant in lockstep -----------------------------------------------------


def test_variant_switch_at_runtime_takes_effect_at_the_next_sample_without_a_missed_command():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = []
    try:
        nodes = impedance_graph(ctx, {**HAND, **FREE_SINE})
        controller = nodes[3]
        with LockstepGraph(nodes, context=ctx) as graph:
            states = graph.probe('/impedance_controller/state', ControllerState)
            graph.wait_for_matched(timeout=20.0)
            k1 = graph.run(300)
            result = controller.set_parameters_atomically(
                [Parameter('variant', value='force_feedback'), Parameter('K_F', value=2.0)])
            assert result.successful
            refused = controller.set_parameters([Parameter('K_F', value=-1.0)])[0]
            assert not refused.successful and 'K_F must be' in refused.reason
            graph.run(300)
            missed = nodes[0].missed_commands
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert missed == 0
    by_stamp = dict(states)
    variants = [by_stamp[s].variant for s in sorted(by_stamp)]
    switch = variants.index('force_feedback')
    assert variants[-1] == 'force_feedback'
    assert set(variants[:switch]) == {'open_loop'} and set(variants[switch:]) == {
        'force_feedback'}
    # Sample k1 (stamp k1 ms) was computed before the change; the next one uses the new variant.
    ms = 1_000_000
    assert by_stamp[k1 * ms].variant == 'open_loop'
    assert by_stamp[(k1 + 1) * ms].variant == 'force_feedback'
    assert list(by_stamp[(k1 + 1) * ms].term_names) == ['environment', 'force_feedback']


# --- positive feedback: inertia reduction Z_c = m_c s^2 (the inertia-reduction paper)
# -------------------------------

M_C = 0.4


def test_positive_feedback_reduces_the_light_direction_by_m_c(arm, figures):
    lam = arm.cartesian_inertia(Q0)
    w, u = np.linalg.eigh(lam)
    d = u[:, 0]
    rec, missed = run_graph(
        FREE_N, device={**FREE_SINE, 'operator.sinusoid_direction': d.tolist()},
        ve={'model': 'mbk', 'M': 0.1, 'B': 0.0, 'K': 0.0},
        controller={'variant': 'positive_feedback', 'm_c': M_C})
    check_loop_health(rec, missed, FREE_N)
    state = rec['state'][max(rec['state'])]
    assert all(state.condition_holds) and len(state.condition_names) == 2
    t, f, x, v, a = truth_arrays(rec)
    m_app, coef, rel_resid = apparent_mass(t, f, v, a, d)
    expected = w[0] - M_C
    print(f'positive_feedback m_c={M_C:g} along {d.round(3)}: apparent inertia {m_app:.4f} kg, '
          f'expected lambda_min - m_c = {expected:.4f} kg ({100 * (m_app / expected - 1):+.2f} '
          f'%), fit b {coef[1]:.3f} N s/m, residual {rel_resid:.3f}; stability limit '
          f'm_m(q0) + m_h = {w[0]:.4f} kg here (m_h = 0 assumed)')
    # The fed-back acceleration is a 20 Hz-filtered backward difference of the resolver
    # velocity: its lag at 2 Hz costs a few percent of m_c.
    assert m_app == pytest.approx(expected, rel=0.08)
    assert rel_resid < 0.2


# --- model-based: rendered M, B, K -------------------------------------------------------------

MBK = {'M': 2.0, 'B': 20.0, 'K': 200.0}
# Two frequencies of the hand's motion: one sinusoid only identifies K - M w^2 and B.
MBK_FREQUENCIES = (1.0, 3.0)
MBK_N = 2000
MBK_DIRECTION = np.array([0.6, 0.8])


def test_model_based_renders_the_set_mbk(arm, figures):
    dev = {p.name: p.value for p in params('haptic_device', sim_time=False)}
    x0 = arm.forward_kinematics(Q0)
    d = MBK_DIRECTION
    rows, traces = [], []
    for freq in MBK_FREQUENCIES:
        rec, missed = run_graph(
            MBK_N,
            device={'operator.profile': 'sinusoid', 'operator.sinusoid_frequency': freq,
                    'operator.sinusoid_amplitude': 0.02 / freq,
                    'operator.sinusoid_direction': d.tolist()},
            ve={'model': 'mbk', **MBK},
            controller={'variant': 'model_based',
                        'viscous_friction': list(dev['friction.viscous']),
                        'coulomb_friction': list(dev['friction.coulomb'])},
        )
        check_loop_health(rec, missed, MBK_N)
        t, f, x, v, a = truth_arrays(rec)
        sel = slice(SETTLE, None)
        # Force of the hand on the tool along d, and the impedance the VE is set to render.
        f_hand = -(f[sel] @ d)
        predicted = (MBK['M'] * a + MBK['B'] * v + MBK['K'] * (x - x0))[sel] @ d
        # At one frequency: f = (K - M w^2) (x - x0) + B v (+ offset).
        xd_, vd_ = (x[sel] - x0) @ d, v[sel] @ d
        regressors = np.column_stack([xd_, vd_, np.ones_like(xd_)])
        coef, *_ = np.linalg.lstsq(regressors, f_hand, rcond=None)
        rms = float(np.sqrt(np.mean((f_hand - predicted) ** 2)))
        rows.append((freq, coef[0], coef[1]))
        traces.append((freq, t[sel], f_hand, predicted))
        set_stiffness = MBK['K'] - MBK['M'] * (2 * np.pi * freq) ** 2
        print(f'{freq:g} Hz: K - M w^2 = {coef[0]:.2f} N/m (set {set_stiffness:.2f}), '
              f'B = {coef[1]:.3f} N s/m; hand force rms {np.std(f_hand):.3f} N, '
              f'rms error to the set impedance {rms:.4f} N')
    (f1, s1, b1), (f2, s2, b2) = rows
    w1, w2 = 2 * np.pi * f1, 2 * np.pi * f2
    m_r = (s1 - s2) / (w2**2 - w1**2)
    k_r = s1 + m_r * w1**2
    b_r = 0.5 * (b1 + b2)
    print(f'rendered M = {m_r:.3f} kg, B = {b_r:.3f} N s/m, K = {k_r:.2f} N/m (set {MBK})')
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(traces), 1, figsize=(8, 6))
    for ax, (freq, t, f_hand, predicted) in zip(axes, traces, strict=True):
        ax.plot(t, f_hand, label=f'hand force along d, {freq:g} Hz (ground truth)')
        ax.plot(t, predicted, '--', label='M a + B v + K (x - x0), set values')
        ax.set_ylabel('[N]')
        ax.legend(loc='upper right', fontsize=8)
    axes[-1].set_xlabel('t [s]')
    fig.suptitle(f'model-based control, set {MBK}; rendered M {m_r:.2f}, B {b_r:.2f}, '
                 f'K {k_r:.1f}', fontsize=10)
    savefig(fig, figures, 'impedance_model_based_mbk.png')
    plt.close(fig)
    assert m_r == pytest.approx(MBK['M'], rel=0.15)
    assert b_r == pytest.approx(MBK['B'], rel=0.10)
    assert k_r == pytest.approx(MBK['K'], rel=0.05)
