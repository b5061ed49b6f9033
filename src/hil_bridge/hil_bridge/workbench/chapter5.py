"""Chapter 5 measures: three force errors side by side, and the linear model of the rendering.

Definitions (docs/chapter5.md), over the motion after ``settle_s``, with ``F_meas`` the calibrated,
20 Hz-filtered force of ``/force_sensor/wrench`` and ``rms(y) = sqrt(mean(|y|^2))`` over samples:

* ``error_project``: ``100 rms(F_meas - F_p) / rms(F_p)``, ``F_p = F_e - M a`` with ``F_e`` the
  VE's force (``-B v - K (x - x0)`` from the resolvers) and ``a`` the tool's true acceleration
  (simulator ground truth; no rig measures it);
* ``error_thesis``: the same with ``F_t = F_e - M a_hat``, ``a_hat = J(q) qdd_hat + Jdot qd`` from
  the joint states with the filtered acceleration estimate ``qdd_hat`` (backward difference of the
  DSP velocity, 2nd-order Butterworth at the controller's ``acceleration_cutoff_hz``, 20 Hz; Wen,
  thesis, section 4.6 and 5.4.2): eq 3.10 from the tool's motion as a rig computes it;
* ``error_magnitude``: ``100 rms(|F_meas| - |F_t|) / rms(|F_t|)``, the magnitude comparison of
  Table 5.2 (``| |F_meas| - |F_theory| | / |F_theory|``) taken sample by sample over the motion.

Model-based impedance law: the linear model of :mod:`hil_bridge.workbench.rendered_impedance`
predicts the force on the hand from the recorded tool motion, the arm's ``Lambda(q)``, the force
filter and the residual friction; ``model_force_error_percent`` is
``100 rms(F_model - F_true) / rms(F_true)`` against the simulator's interaction force.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hil_bridge.workbench.analysis import AnalysisError, acceleration_estimate, motion_error
from hil_bridge.workbench.rendered_impedance import (
    RenderedImpedanceError,
    filter_error,
    fundamental,
    predict_force,
    rendered_impedance,
)

__all__ = [
    'chapter5_metrics',
    'chapter5_plots',
    'chapter5_report_lines',
    'magnitude_motion_error',
    'rig_tool_acceleration',
    'three_errors',
]

# Largest fraction of the sample rate a Butterworth cut-off may take here.
MAX_CUTOFF_FRACTION = 0.45


def magnitude_motion_error(f_meas: np.ndarray, f_theory: np.ndarray) -> float:
    """``100 rms(|F_meas| - |F_theory|) / rms(|F_theory|)`` [%] over samples (Table 5.2's kind)."""
    fm = np.linalg.norm(np.asarray(f_meas, dtype=float), axis=1)
    ft = np.linalg.norm(np.asarray(f_theory, dtype=float), axis=1)
    if fm.shape != ft.shape or fm.size == 0:
        raise AnalysisError('force arrays must have the same non-empty shape (N x 2)')
    ref = float(np.sqrt(np.mean(ft**2)))
    if ref == 0.0:
        raise AnalysisError('the theoretical force is zero over the whole motion')
    return 100.0 * float(np.sqrt(np.mean((fm - ft) ** 2))) / ref


def rig_tool_acceleration(t: np.ndarray, q: np.ndarray, dq: np.ndarray, cutoff_hz: float,
                          order: int = 2, arm=None) -> np.ndarray:
    """Tool acceleration as a rig estimates it: ``J(q) qdd_hat + Jdot(q, qd) qd`` [m/s^2].

    ``qdd_hat``: backward difference of the measured joint velocity, Butterworth-filtered
    (:func:`hil_bridge.workbench.analysis.acceleration_estimate`); ``q, dq`` from
    ``/joint_states``.
    """
    from haptic_device_sim.arm import ArmModel

    arm = arm or ArmModel()
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    ddq = acceleration_estimate(t, dq, cutoff_hz=cutoff_hz, order=order)
    return np.array([arm.jacobian(qk) @ ak + arm.jacobian_dot_times_qdot(qk, vk)
                     for qk, vk, ak in zip(q, dq, ddq, strict=True)])


def three_errors(f_meas: np.ndarray, f_project: np.ndarray, f_thesis: np.ndarray) -> dict:
    """The three errors [%] of one motion (module docstring)."""
    return {
        'error_project_percent': motion_error(f_meas, f_project)['nrmse_percent'],
        'error_thesis_percent': motion_error(f_meas, f_thesis)['nrmse_percent'],
        'error_magnitude_percent': magnitude_motion_error(f_meas, f_thesis),
    }


def _term(state: dict, name: str) -> np.ndarray | None:
    names = state.get('term_names')
    terms = state.get('terms')
    if not names or name not in names[0] or not isinstance(terms, np.ndarray):
        return None
    i = list(names[0]).index(name)
    return np.asarray(terms[:, 2 * i:2 * i + 2], dtype=float)


def _scalar(value, default: float = 0.0) -> float:
    if value is None:
        return default
    a = np.asarray(value, dtype=float).reshape(-1)
    return float(a[0]) if a.size else default


def _lowpass(y: np.ndarray, cutoff_hz: float, order: int, rate: float) -> np.ndarray:
    """The force sensor's causal Butterworth on ``y`` (N x 2), started at steady state."""
    from scipy.signal import butter, lfilter, lfilter_zi

    if not order:
        return np.array(y, dtype=float)
    b, a = butter(order, cutoff_hz / (0.5 * rate))
    out, _ = lfilter(b, a, y, axis=0, zi=lfilter_zi(b, a)[:, None] * y[0][None, :])
    return out


def chapter5_metrics(point, rec, common: np.ndarray, series: dict, params: dict
                     ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Three errors and, for model-based impedance, the linear model's prediction, of one run.

    Args:
        point: the run point (its ``settle_s``, ``sample_rate``, ``controller``).
        rec: the run's :class:`hil_bridge.workbench.analysis.Recording`.
        common: stamps [ns] common to ground truth, sensor and VE force (the series' samples).
        series: the aligned series of ``experiment.analyse_point`` (``t, x, v, a, f_meas,
            f_theory, f_true``).
        params: every node's parameters of the run.

    Returns:
        ``(metrics, series)`` to add to the run's.
    """
    from haptic_device_sim.arm import ArmModel

    out: dict[str, Any] = {}
    extra: dict[str, np.ndarray] = {}
    joints = rec['/joint_states']
    if len(joints['stamp']) < 3:
        return out, extra
    t = series['t']
    moving = t > point.settle_s
    if np.sum(moving) < 10:
        return out, extra
    ve = params['virtual_env']
    M = _scalar(ve['M'])
    ctrl = params[f'{point.controller}_controller']
    # The rig's acceleration estimate: filtered as the impedance controller filters its own; the
    # admittance controller estimates none, so the thesis' filter then (the impedance defaults).
    if point.controller == 'impedance':
        cutoff = float(ctrl['acceleration_cutoff_hz'])
        order = int(ctrl['acceleration_filter_order'])
    else:
        from haptic_controllers.params import IMPEDANCE  # loads the arm: imported when needed

        cutoff = float(IMPEDANCE['acceleration_cutoff_hz'].default)  # thesis 4.6: 20 Hz
        order = int(IMPEDANCE['acceleration_filter_order'].default)
    cutoff = min(cutoff, MAX_CUTOFF_FRACTION * point.sample_rate)
    arm = ArmModel()
    ij = np.clip(np.searchsorted(joints['stamp'], common), 0, len(joints['stamp']) - 1)
    jt = joints['t']
    q_all = np.asarray(joints['position'], dtype=float)
    dq_all = np.asarray(joints['velocity'], dtype=float)
    a_hat = rig_tool_acceleration(jt, q_all, dq_all, cutoff, order, arm)[ij]
    f_ve = series['f_theory'] + M * series['a']  # the VE's force at the common stamps
    f_thesis = f_ve - M * a_hat
    extra['a_hat'] = a_hat
    extra['f_thesis'] = f_thesis
    try:
        out.update(three_errors(series['f_meas'][moving], series['f_theory'][moving],
                                f_thesis[moving]))
    except AnalysisError:
        return out, extra
    out['acc_estimate_cutoff_hz'] = cutoff
    if point.controller != 'impedance' or ctrl['variant'] != 'model_based' or M <= 0.0:
        return out, extra
    # --- the linear model of the model-based law ---
    truth = rec['/device/ground_truth']
    it = np.searchsorted(truth['stamp'], common)
    q = np.asarray(truth['position'], dtype=float)[it]
    lam = np.array([arm.cartesian_inertia(qk) for qk in q])
    tau_f = np.asarray(truth['friction_torque'], dtype=float)[it]
    comp = np.zeros_like(tau_f)
    state_topic = '/impedance_controller/state'
    if rec.counts.get(state_topic):
        state = rec[state_topic]
        friction_term = _term(state, 'friction')
        if friction_term is not None:
            # the command of stamp t_k-1 acted over [t_k-1, t_k), where the friction of t_k acts
            ic = np.searchsorted(state['stamp'], common) - 1
            ok = ic >= 0
            comp[ok] = friction_term[np.clip(ic[ok], 0, None)]
    residual = tau_f + comp
    d = np.array([np.linalg.solve(arm.jacobian(qk).T, rk) for qk, rk in zip(q, residual,
                                                                         strict=True)])
    fs = params['force_sensor']
    f_cut = float(fs['cutoff_hz'])
    f_order = int(fs['filter_order'])
    if f_order > 0 and f_cut >= 0.5 * point.sample_rate:
        return out, extra
    B = _scalar(ve['B'])
    K = _scalar(ve['K'])
    x0 = ve['x0'] or None
    x0 = np.asarray(x0, dtype=float) if x0 is not None and len(x0) == 2 else None
    # the VE's spring rest x0: its parameter, else the tool's first position
    g_cut = float(ctrl['desired_acceleration_cutoff_hz'])
    kwargs = dict(M=M, B=B, K=K, cutoff_hz=f_cut if f_order else 0.0,
                  sample_rate=point.sample_rate, order=f_order, x0=x0, desired_cutoff_hz=g_cut,
                  desired_order=order)
    f_true = series['f_true']
    # the sensor's error beyond its filter (noise, quantization): F_meas - H F_true
    e = series['f_meas'] - _lowpass(f_true, f_cut, f_order, point.sample_rate)
    try:
        f_model = predict_force(series['x'], series['v'], series['a'], lam, disturbance=d,
                                sensor_error=e, **kwargs)
        f_model_nf = predict_force(series['x'], series['v'], series['a'], lam, sensor_error=e,
                                   **kwargs)
    except RenderedImpedanceError as exc:  # only the frequency response then
        out['model_note'] = str(exc)
        f_model = f_model_nf = None
    sel = moving
    if f_model is not None:
        out['model_force_error_percent'] = motion_error(f_model[sel],
                                                        f_true[sel])['nrmse_percent']
        out['model_force_error_no_friction_percent'] = motion_error(
            f_model_nf[sel], f_true[sel])['nrmse_percent']
    out['residual_friction_rms_n'] = float(np.sqrt(np.mean(np.sum(d[sel] ** 2, axis=1))))
    lam_mean = lam[sel].mean(axis=0)
    sinusoid = point.operator.get('profile') == 'sinusoid'
    freq = point.operator.get('frequency_hz') if sinusoid else None
    # the axis the hand moves along (x unless the sinusoid's direction is nearer y)
    j = int(np.argmax(np.abs(point.operator.get('direction', [1.0, 0.0])))) if sinusoid else 0
    lam_j = float(lam_mean[j, j])
    out['motion_axis'] = 'xy'[j]
    out['lambda_axis_kg'] = lam_j
    out['M_over_lambda'] = M / lam_j
    if freq:
        out['f_over_fc'] = float(freq) / f_cut if f_order else 0.0
        out['filter_error_predicted_percent'] = 100.0 * float(filter_error(
            freq, M, lam_j, f_cut if f_order else 0.0, point.sample_rate, f_order)[0])
        out['filter_error_approx_percent'] = (
            100.0 * np.sqrt(2.0) * out['f_over_fc'] * out['M_over_lambda'] if f_order == 2
            else None)
        # rendered impedance along the motion at the drive frequency: simulated (fundamentals of
        # the interaction force and the tool motion) and the linear model's, with the residual
        # friction as the damping it amounts to at this motion
        periods = np.floor((t[-1] - point.settle_s) * float(freq))
        whole = t > t[-1] - periods / float(freq)  # whole periods at the end of the run
        ts = t[whole]
        enough = periods >= 1 and np.sum(whole) >= 4
        X = fundamental(ts, series['x'][whole, j], freq) if enough else 0.0
        V = fundamental(ts, series['v'][whole, j], freq) if enough else 0.0
        if enough and abs(X) > 1e-6 and abs(V) > 0.0:
            z_sim = -fundamental(ts, f_true[whole, j], freq) / X
            b_eq = float(-np.real(fundamental(ts, d[whole, j], freq) / V))
            z_mod = rendered_impedance(freq, M, B, K, lam_j,
                                       f_cut if f_order else 0.0, point.sample_rate, f_order,
                                       friction_damping=b_eq, desired_cutoff_hz=g_cut,
                                       desired_order=order)[0]
            out['tool_amplitude_m'] = float(abs(X))
            out['friction_damping_eq'] = b_eq
            out['z_sim'] = [float(z_sim.real), float(z_sim.imag)]
            out['z_model'] = [float(z_mod.real), float(z_mod.imag)]
            out['z_model_error_percent'] = 100.0 * float(abs(z_mod - z_sim) / abs(z_sim))
    out['sensor_error_rms_n'] = float(np.sqrt(np.mean(np.sum(e[sel] ** 2, axis=1))))
    if f_model is not None:
        # the measured force the model predicts: the sensor's filter on the model's force
        f_model_meas = _lowpass(f_model, f_cut, f_order, point.sample_rate) + e
        out['model_error_project_percent'] = motion_error(
            f_model_meas[sel], series['f_theory'][sel])['nrmse_percent']
        extra['f_model'] = f_model
    return out, extra


# --- report -------------------------------------------------------------------------------------

def _fmt(value, digits: int = 1) -> str:
    if value is None:
        return '-'
    if isinstance(value, float):
        return f'{value:.{digits}f}'
    return str(value)


def _table(header: list[str], rows: list[list]) -> list[str]:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    return lines + ['| ' + ' | '.join(_fmt(c) for c in row) + ' |' for row in rows]


def _z_abs_phase(z) -> tuple[float | None, float | None]:
    if not z:
        return None, None
    c = complex(z[0], z[1])
    return abs(c), float(np.degrees(np.angle(c)))


def chapter5_report_lines(points: list[dict]) -> list[str]:
    """Markdown of the three errors and the linear model per run (docs/chapter5.md)."""
    pts = [p for p in points if 'error_project_percent' in p]
    if not pts:
        return []
    lines = ['Three force errors over the motion [%] (definitions and formulas: '
             'docs/chapter5.md): *project* = measured force against -(M a + B v + K (x - x0)) '
             'with the true acceleration; *thesis-style* = against eq 3.10 with the 20 Hz '
             'filtered acceleration estimate from the joint states, as a rig computes it; '
             '*magnitude* = rms(|F_meas| - |F_t|) / rms(|F_t|), Table 5.2\'s comparison of '
             'magnitudes, sample by sample.', '']
    model = any('model_force_error_percent' in p for p in pts)
    header = ['run', 'project', 'thesis-style', 'magnitude']
    if model:
        header += ['model vs sim. force', 'model, no friction', 'model: project error',
                   'filter alone |H/D-1|', 'M/Lambda', 'f/f_c', 'residual friction [N]',
                   'sensor error [N]']
    rows = []
    for p in pts:
        row = [p['label'], p['error_project_percent'], p['error_thesis_percent'],
               p['error_magnitude_percent']]
        if model:
            row += [p.get('model_force_error_percent'),
                    p.get('model_force_error_no_friction_percent'),
                    p.get('model_error_project_percent'),
                    p.get('filter_error_predicted_percent'),
                    _fmt(p.get('M_over_lambda'), 2), _fmt(p.get('f_over_fc'), 3),
                    _fmt(p.get('residual_friction_rms_n'), 2),
                    _fmt(p.get('sensor_error_rms_n'), 2)]
        rows.append(row)
    lines += _table(header, rows) + ['']
    if model:
        lines += ['*model vs sim. force*: 100 rms(F_model - F_true) / rms(F_true), F_model the '
                  'linear model\'s force on the hand (rendered_impedance.predict_force) from the '
                  "recorded tool motion, the arm's Lambda(q), the force sensor's filter, the "
                  'residual joint friction (the rig\'s friction less the law\'s compensation) '
                  'and the sensor error beyond its filter (F_meas - H F_true: noise, '
                  'quantization); '
                  '*no friction*: the same without the friction input; *model: project error*: '
                  'the project error the model predicts; *filter alone*: |H/D - 1| at the drive '
                  'frequency, ~ sqrt(2) (f/f_c) M/Lambda, the error with no friction, for '
                  'every B.',
                  '']
    saturated = [p['label'] for p in pts if model and sum(p.get('saturation_samples') or [0])]
    if saturated:
        lines += ['The linear model does not hold where the torque saturates (' +
                  ', '.join(saturated) + '): its figures there are not predictions.', '']
    notes = [p for p in pts if p.get('model_note')]
    if notes:
        lines += ['No time-domain prediction for ' + ', '.join(p['label'] for p in notes)
                  + ': ' + notes[0]['model_note'] + '.', '']
    zs = [p for p in pts if p.get('z_sim')]
    if zs:
        rows = []
        for p in zs:
            a_s, ph_s = _z_abs_phase(p['z_sim'])
            a_m, ph_m = _z_abs_phase(p['z_model'])
            rows.append([p['label'], 1000.0 * p['tool_amplitude_m'], a_s, ph_s, a_m, ph_m,
                         p['z_model_error_percent'], p['friction_damping_eq']])
        lines += ['Rendered impedance along the motion at the drive frequency, Z = -F/X '
                  '(fundamentals over whole periods): simulated, and the linear model '
                  'Z = (Z_d + (M/Lambda) b_f j w) / [1 + (M/Lambda - 1)(1 - H)] with b_f the '
                  'residual friction as the damping it amounts to at this motion:', '']
        lines += _table(['run', 'tool amplitude [mm]', '|Z| sim [N/m]', 'phase sim [deg]',
                         '|Z| model [N/m]', 'phase model [deg]', '|Z_model - Z_sim|/|Z_sim| [%]',
                         'b_f [Ns/m]'], rows) + ['']
        worst = max(p['z_model_error_percent'] for p in zs)
        lines += [f'Largest |Z_model - Z_sim| / |Z_sim|: {worst:.1f} %.', '']
    return lines


def chapter5_plots(kind: str, results: list[dict], out) -> list:
    """PNG plots of the chapter 5 measures (names returned).

    ``mb_sweep``: the three errors against B, the error against f/f_c with the linear model;
    ``mechanism``: the rendered impedance over frequency, the error against B per
    additive-error level.
    """
    import matplotlib.pyplot as plt

    from hil_bridge.workbench.rendered_impedance import filter_error as fe

    figs = []
    pts = [r for r in results if 'error_project_percent' in r]
    if not pts:
        return figs

    def save(fig, name):
        path = out / name
        fig.tight_layout()
        fig.savefig(path, dpi=90)
        plt.close(fig)
        return path

    grid = [r for r in pts if 'B' in r and 'fc=' not in r['label']]
    if kind == 'mb_sweep' and grid:
        fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), sharey=True)
        keys = [('error_project_percent', 'project (true acceleration)'),
                ('error_thesis_percent', 'thesis-style (filtered estimate)'),
                ('error_magnitude_percent', 'magnitude (Table 5.2 kind)')]
        from hil_bridge.workbench.report import THESIS_TABLE_5_3

        for ax, (key, title) in zip(axes, keys, strict=True):
            for law, style in (('thesis law', 'o-'), ('project law', 's--')):
                for m in sorted({r['M'] for r in grid}):
                    rows = sorted((r for r in grid if r['M'] == m and
                                   (('project law' in r['label']) == (law == 'project law'))),
                                  key=lambda r: r['B'])
                    if rows:
                        ax.plot([r['B'] for r in rows], [r[key] for r in rows], style,
                                label=f'M = {m:g}, {law}')
            for m in (2.0, 4.0):
                th = sorted((b, v) for (mm, b), v in THESIS_TABLE_5_3.items() if mm == m)
                ax.plot([b for b, _ in th], [v for _, v in th], 'k:', alpha=0.5,
                        marker='x', label=f'M = {m:g}, thesis Table 5.3')
            ax.set_title(title, fontsize=9)
            ax.set_xlabel('B [Ns/m]')
            ax.grid(alpha=0.3)
        axes[0].set_ylabel('force error [%]')
        axes[0].legend(fontsize=7)
        figs.append(save(fig, 'three_errors_vs_B.png'))
    cut = [r for r in pts if r.get('f_over_fc') and ('fc=' in r['label'] or
                                                      'project law' in r['label'])
           and r.get('z_sim') is not None]
    if kind == 'mb_sweep' and cut:
        fig, ax = plt.subplots(figsize=(7, 4.2))
        for m in sorted({r['M'] for r in cut}):
            rows = sorted((r for r in cut if r['M'] == m and r.get('B') == 30.0),
                          key=lambda r: r['f_over_fc'])
            if not rows:
                continue
            ratio = float(np.mean([r['M_over_lambda'] for r in rows]))
            lam = m / ratio
            line, = ax.plot([r['f_over_fc'] for r in rows],
                            [r['error_project_percent'] for r in rows], 'o',
                            label=f'M = {m:g} kg (M/Lambda = {ratio:.2f}), simulated')
            ax.plot([r['f_over_fc'] for r in rows],
                    [r['model_error_project_percent'] for r in rows], 'x',
                    color=line.get_color(), label='linear model on the recorded motion')
            fc = np.geomspace(5.0, 200.0, 60)
            ax.plot(1.0 / fc, 100.0 * np.array([fe(1.0, m, lam, c, 1000.0)[0] for c in fc]),
                    '-', color=line.get_color(), label='|H/D - 1| (linear model)')
            ax.plot(1.0 / fc, 100.0 * np.sqrt(2.0) * ratio / fc, ':', color=line.get_color(),
                    label='sqrt(2) (f/f_c) M/Lambda')
        ax.set_xlabel('f / f_c (f = 1 Hz, f_c the force filter cut-off)')
        ax.set_ylabel('project force error [%]')
        ax.set_title('Force filter cut-off sweep, project law, B = 30 Ns/m')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        figs.append(save(fig, 'error_vs_f_over_fc.png'))
    freq = [r for r in pts if r.get('z_sim') and ' Hz' in r['label'] and 'law' in r['label']]
    if kind == 'mechanism' and freq:
        fig, (ax, bx) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        for law, c in (('thesis law', 'tab:red'), ('project law', 'tab:blue')):
            rows = sorted((r for r in freq if r['label'].startswith(law)),
                          key=lambda r: r['fit']['dynamic_stiffness_hz'] if r.get('fit') else 0)
            if not rows:
                continue
            f = [float(r['label'].split()[-2]) for r in rows]
            zs = [complex(*r['z_sim']) for r in rows]
            zm = [complex(*r['z_model']) for r in rows]
            ax.loglog(f, np.abs(zs), 'o', color=c, label=f'{law}, simulated')
            ax.loglog(f, np.abs(zm), 'x--', color=c, label=f'{law}, linear model')
            bx.semilogx(f, np.degrees(np.angle(zs)), 'o', color=c)
            bx.semilogx(f, np.degrees(np.angle(zm)), 'x--', color=c)
        r0 = freq[0]
        ff = np.geomspace(0.8, 10.0, 50)
        w = 2 * np.pi * ff
        zd = r0['K'] + 1j * w * r0['B'] - r0['M'] * w**2
        ax.loglog(ff, np.abs(zd), 'k:', label='Z_d = M s^2 + B s + K (set)')
        bx.semilogx(ff, np.degrees(np.angle(zd)), 'k:')
        ax.set_ylabel('|Z| [N/m]')
        bx.set_ylabel('phase [deg]')
        bx.set_xlabel('frequency [Hz]')
        ax.set_title(f'Rendered impedance along x, M = {r0["M"]:g}, B = {r0["B"]:g}, '
                     f'K = {r0["K"]:g}')
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3, which='both')
        bx.grid(alpha=0.3, which='both')
        figs.append(save(fig, 'rendered_impedance.png'))
    levels = [r for r in pts if r['label'].startswith('B=')]
    if kind == 'mechanism' and levels:
        fig, ax = plt.subplots(figsize=(7, 4.2))
        groups: dict[str, list] = {}
        for r in levels:
            groups.setdefault(r['label'].split(' ', 1)[1], []).append(r)
        for name, rows in groups.items():
            rows = sorted(rows, key=lambda r: r['B'])
            ax.plot([r['B'] for r in rows], [r['error_thesis_percent'] for r in rows], 'o-',
                    label=name)
        from hil_bridge.workbench.report import THESIS_TABLE_5_3

        for m, style in ((2.0, 'k:'), (4.0, 'k--')):
            th = sorted((b, v) for (mm, b), v in THESIS_TABLE_5_3.items() if mm == m)
            ax.plot([b for b, _ in th], [v for _, v in th], style, marker='x', alpha=0.6,
                    label=f'thesis Table 5.3, M = {m:g}')
        ax.set_xlabel('B [Ns/m]')
        ax.set_ylabel('thesis-style force error [%]')
        ax.set_title('Thesis law, M = 2 kg unless named: error against B per additive error',
                     fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        figs.append(save(fig, 'error_vs_B_levels.png'))
    return figs
