"""Reports of experiment runs: Markdown tables and PNG plots in the style of Wen's thesis, ch. 5.

Plots (matplotlib, Agg backend): per report kind of the scenario,

* ``holds``: theoretical and measured force vectors at the hold positions (Fig. 5.7) and the
  error per point (Table 5.2);
* ``motion``: tool displacement, theoretical force and measured force over time (Fig. 5.8);
* ``noise``: acceleration estimate raw and filtered (Figs 5.10, 5.12), computed and sent torque
  (Figs 5.11, 5.13);
* ``mb_sweep``: error versus B for each M (Fig. 5.18), with the damping ratio;
* ``rates``: error versus sampling rate (Fig. 5.23);
* ``extremes``: force and torque of the very stiff and very soft environments (Figs 5.25, 5.26).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hil_bridge.workbench.chapter5 import chapter5_plots, chapter5_report_lines

__all__ = [
    'THESIS_TABLE_5_3',
    'THESIS_TABLE_5_4',
    'demo_report',
    'demo_table',
    'headline',
    'plot',
    'scenario_table',
    'write_report',
]

# Wen's thesis Table 5.3: error [%] per (M [kg], B [Ns/m]).
THESIS_TABLE_5_3 = {
    (2.0, 16.0): 31.2, (2.0, 20.0): 22.9, (2.0, 24.0): 17.2, (2.0, 30.0): 14.8,
    (2.0, 32.0): 13.9, (4.0, 18.0): 27.8, (4.0, 24.0): 21.2, (4.0, 30.0): 15.9,
    (4.0, 32.0): 16.8, (4.0, 40.0): 12.8, (4.0, 60.0): 14.0,
}
# Wen's thesis Table 5.4: 2nd-order Butterworth at 20 Hz, b1 b2 b3 a2 a3 per sampling rate.
THESIS_TABLE_5_4 = {
    1000.0: (0.00362168, 0.00724336, 0.00362168, -1.82269495, 0.83718165),
    800.0: (0.0055427, 0.0110854, 0.0055427, -1.7786317, 0.8008026),
    500.0: (0.01335920, 0.02671840, 0.01335920, -1.64745998, 0.70089678),
    200.0: (0.06745527, 0.13491054, 0.06745527, -1.14298050, 0.41280159),
}
# Wen's thesis Table 5.2: (X, Y) [m], theoretical and measured magnitude [N], error [%].
THESIS_TABLE_5_2 = [
    (0.3624, 0.07919, 23.1033, 22.096, 4.36), (0.353, 0.09599, 32.6553, 28.829, 11.72),
    (0.343, 0.1046, 41.087, 36.744, 10.57), (0.3443, 0.1167, 44.043, 40.748, 7.48),
    (0.3379, 0.1186, 48.587, 46.2579, 4.79), (0.3504, 0.09359, 33.506, 27.995, 16.44),
    (0.3608, 0.1089, 32.082, 29.323, 8.60), (0.3528, 0.1286, 43.032, 39.528, 8.14),
]
DPI = 90


def _fmt(value, digits=2) -> str:
    if value is None:
        return '-'
    if isinstance(value, float):
        return f'{value:.{digits}f}'
    if isinstance(value, (list, tuple)):
        return ', '.join(_fmt(v, digits) for v in value)
    return str(value)


def _table(header: list[str], rows: list[list]) -> str:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(_fmt(c) for c in row) + ' |' for row in rows]
    return '\n'.join(lines)


def headline(scenario, summary: dict) -> str:
    """One line: the scenario's main figure."""
    pts = summary['points']
    kind = scenario.report
    if kind == 'holds':
        errs = [p['hold_error_mean_percent'] for p in pts
                if p.get('hold_error_mean_percent') is not None]
        n_points = sum(len(p['holds']) for p in pts)
        if not errs:
            return f'hold error n/a: the theoretical force is zero at all {n_points} points'
        worst = max(p['hold_error_max_percent'] for p in pts
                    if p.get('hold_error_max_percent') is not None)
        return f'hold error mean {np.mean(errs):.1f} %, max {worst:.1f} % ({n_points} points)'
    if kind in ('mb_sweep', 'rates', 'motion'):
        return _motion_headline(pts)
    if kind == 'noise':
        return 'peak law acceleration [rad/s^2] / torque [Nm]: ' + '; '.join(
            f'{p["label"]} {max(p.get("acc_law_peak", [0])):.0f} / '
            f'{max(p.get("torque_computed_peak", [0])):.1f}' for p in pts)
    if kind == 'mechanism':
        zs = [p['z_model_error_percent'] for p in pts if 'z_model_error_percent' in p]
        fs = [p['model_force_error_percent'] for p in pts if 'model_force_error_percent' in p]
        return (f'linear model vs simulated: rendered impedance within {max(zs):.1f} %, '
                f'force within {max(fs):.1f} % over {len(pts)} run(s)') if zs and fs else ''
    if kind == 'extremes':
        return '; '.join(
            f'{p["label"]}: peak {p["f_meas_peak_n"]:.3g} N at {1000 * p["motion_peak_m"]:.0f} mm,'
            f' {sum(p.get("saturation_samples", [0]))} saturated samples' for p in pts)
    return ''


def _motion_headline(pts: list[dict]) -> str:
    """Relative force error over the runs; runs in free space by their absolute error."""
    rel = [p['motion_error_percent'] for p in pts if p.get('motion_error_percent') is not None]
    free = [p.get('motion_rmse_n') for p in pts if p.get('motion_error_percent') is None]
    parts = []
    if rel:
        parts.append(f'force error {min(rel):.1f} .. {max(rel):.1f} % over {len(rel)} run(s)')
    absolute = [v for v in free if v is not None]
    if absolute:
        parts.append(f'force error {min(absolute):.3g} .. {max(absolute):.3g} N RMS (absolute: '
                     f'the theoretical force is zero) over {len(absolute)} run(s)')
    if len(absolute) < len(free):
        parts.append(f'no force error for {len(free) - len(absolute)} run(s) (too short)')
    return '; '.join(parts)


def scenario_table(summary: dict) -> str:
    """Markdown table of the run points of one scenario."""
    pts = summary['points']
    if pts and 'holds' in pts[0] and len(pts) == 1:
        rows = [[f'{r["x"]:.4f}', f'{r["y"]:.4f}', r['f_theory'], r['f_meas'],
                 r['error_percent']] for r in pts[0]['holds']]
        return _table(['X [m]', 'Y [m]', 'F theory [N]', 'F measured [N]', 'error [%]'],
                      rows)
    header = ['run', 'rate [Hz]']
    if any('zeta' in p for p in pts):
        header.append('zeta')
    header += ['error [%]', 'RMSE [N]', 'peak F [N]', 'saturated [samples]', 'sim/wall']
    rows = []
    for p in pts:
        row = [p['label'], p['sample_rate']]
        if 'zeta' in header:
            row.append(p.get('zeta', ''))
        err = p.get('hold_error_mean_percent', p.get('motion_error_percent'))
        row += [err, p.get('motion_rmse_n'), p['f_meas_peak_n'],
                sum(p.get('saturation_samples', [0])), p['run']['sim_per_wall']]
        rows.append(row)
    return _table(header, rows)


def _fit_titles(fig) -> None:
    """Wrap each axes' title to the width of its axes, so that no title is cut off."""
    import textwrap

    for ax in fig.axes:
        title = ax.get_title()
        if not title:
            continue
        size = ax.title.get_fontsize()
        width_pt = ax.get_position().width * fig.get_figwidth() * 72.0
        chars = max(int(width_pt / (0.55 * size)), 20)
        if len(title) > chars:
            ax.set_title(textwrap.fill(title, chars), fontsize=size)


def _save(fig, out: Path, name: str) -> Path:
    path = out / name
    _fit_titles(fig)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def _plot_holds(results, series, out: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    figs = []
    for res in results:
        rows = res['holds']
        fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4.2))
        xy = np.array([[r['x'], r['y']] for r in rows])
        data = series[results.index(res)]
        t, x = data['t'], data['x']
        ax.plot(x[:, 0], x[:, 1], color='0.8', lw=0.8, label='tool path')
        scale = 0.0005
        for r in rows:
            sel = np.argmin(np.abs(x[:, 0] - r['x']) + np.abs(x[:, 1] - r['y']))
            ft, fm = data['f_theory'][sel], data['f_meas'][sel]
            ax.arrow(r['x'], r['y'], scale * ft[0], scale * ft[1], color='tab:blue',
                     width=0.0004, length_includes_head=True)
            ax.arrow(r['x'], r['y'], scale * fm[0], scale * fm[1], color='tab:red',
                     width=0.0002, length_includes_head=True)
        ax.scatter(xy[:, 0], xy[:, 1], c='k', s=12, zorder=3)
        ax.plot([], [], color='tab:blue', label='theory F (0.5 mm/N)')
        ax.plot([], [], color='tab:red', label='measured F')
        ax.set_xlabel('X [m]')
        ax.set_ylabel('Y [m]')
        ax.set_aspect('equal', adjustable='datalim')
        ax.set_title('Measured and theoretical force vs position (cf. Fig 5.7)')
        ax.legend(fontsize=8)
        idx = np.arange(len(rows))
        bx.bar(idx - 0.2, [r['f_theory'] for r in rows], 0.4, label='F theory')
        bx.bar(idx + 0.2, [r['f_meas'] for r in rows], 0.4, label='F measured')
        for i, r in enumerate(rows):
            label = ('n/a' if r['error_percent'] is None else f'{r["error_percent"]:.1f}%')
            bx.text(i, max(r['f_theory'], r['f_meas']) * 1.02, label, ha='center', fontsize=7)
        bx.set_xlabel('hold point')
        bx.set_ylabel('force magnitude [N]')
        bx.set_title('Error per point (cf. Table 5.2)')
        bx.legend(fontsize=8)
        figs.append(_save(fig, out, f'holds_{len(figs)}.png'))
        fig, axes = plt.subplots(3, 1, figsize=(9, 6), sharex=True)
        axes[0].plot(t, x[:, 0] - x[0, 0], label='X_m')
        axes[0].plot(t, x[:, 1] - x[0, 1], label='Y_m')
        axes[0].set_ylabel('motion [m]')
        axes[1].plot(t, data['f_theory'][:, 0], label='f_x')
        axes[1].plot(t, data['f_theory'][:, 1], label='f_y')
        axes[1].set_ylabel('theory [N]')
        axes[2].plot(t, data['f_meas'][:, 0], label='f_xcal')
        axes[2].plot(t, data['f_meas'][:, 1], label='f_ycal')
        axes[2].set_ylabel('measured [N]')
        axes[2].set_xlabel('t [s]')
        for a in axes:
            a.legend(fontsize=8, loc='upper right')
            a.grid(alpha=0.3)
        axes[0].set_title('Static holds: motion, theoretical and measured force '
                          '(cf. Figs 5.5, 5.6)')
        figs.append(_save(fig, out, f'holds_time_{len(figs)}.png'))
    return figs


def _plot_motion(results, series, out: Path, title: str) -> list[Path]:
    import matplotlib.pyplot as plt

    figs = []
    for res, data in zip(results, series, strict=True):
        t, x = data['t'], data['x']
        fig, axes = plt.subplots(3, 1, figsize=(9, 6), sharex=True)
        axes[0].plot(t, x[:, 0] - x[0, 0], label='dx')
        axes[0].plot(t, x[:, 1] - x[0, 1], label='dy')
        axes[0].set_ylabel('motion [m]')
        for j, n in enumerate('xy'):
            axes[1].plot(t, data['f_theory'][:, j], label=f'f_{n}')
            axes[2].plot(t, data['f_meas'][:, j], label=f'f_{n}cal')
        axes[1].set_ylabel('theory [N]')
        axes[2].set_ylabel('measured [N]')
        axes[2].set_xlabel('t [s]')
        for a in axes:
            a.legend(fontsize=8, loc='upper right')
            a.grid(alpha=0.3)
        err = res.get('motion_error_percent')
        if err is not None:
            what = f'error {err:.1f} %'
        elif res.get('motion_rmse_n') is not None:
            what = f'RMS error {res["motion_rmse_n"]:.3g} N (theoretical force zero)'
        else:
            what = 'no force error (run too short)'
        axes[0].set_title(f'{title}: {res["label"]}, {what}')
        figs.append(_save(fig, out, f'motion_{_slug(res["label"])}.png'))
    return figs


def _slug(text: str) -> str:
    return ''.join(c if c.isalnum() or c in '._-' else '_' for c in str(text)).strip('_')


def _plot_noise(results, series, out: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    n = len(results)
    fig, axes = plt.subplots(2, n, figsize=(5 * n, 6), squeeze=False)
    for i, (res, data) in enumerate(zip(results, series, strict=True)):
        ax = axes[0][i]
        if 'acc_raw' in data:
            ax.plot(data['jt'], data['acc_raw'][:, 0], lw=0.5, label='acc_q1 raw difference')
            ax.plot(data['jt'], data['acc_filtered'][:, 0], lw=1.0, label='acc_q1 20 Hz filtered')
        if 'acc_law' in data:
            ax.plot(data['ct'], data['acc_law'][:, 0], lw=0.8, label='qdd_d1 of the law')
        ax.set_title(f'{res["label"]}: acceleration (cf. Figs 5.10, 5.12)', fontsize=9)
        ax.set_ylabel('[rad/s^2]')
        ax.legend(fontsize=7)
        bx = axes[1][i]
        if 'tau_computed' in data:
            for j in range(data['tau_computed'].shape[1]):
                bx.plot(data['ct'], data['tau_computed'][:, j], lw=0.6, label=f'tc_{j + 1}')
            if 'tau_guard' in data:
                for j in range(data['tau_guard'].shape[1]):
                    bx.plot(data['gt'], data['tau_guard'][:, j], '--', lw=0.8, label=f't_{j + 1}')
        bx.set_title('computed tc and sent t torques (cf. Figs 5.11, 5.13)', fontsize=9)
        bx.set_ylabel('[Nm]')
        bx.set_xlabel('t [s]')
        bx.legend(fontsize=7)
    return [_save(fig, out, 'noise.png')]


def _plot_mb(results, out: Path, title: str) -> list[Path]:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    by_m: dict[float, list] = {}
    for r in results:
        m = float(r.get('M', np.nan))
        by_m.setdefault(m, []).append(r)
    for m, rows in sorted(by_m.items()):
        rows = sorted(rows, key=lambda r: r.get('B', 0.0))
        b = [r['B'] for r in rows]
        e = [r.get('motion_error_percent', np.nan) for r in rows]
        line, = ax.plot(b, e, 'o-', label=f'M = {m:g} kg (simulated)')
        for r, bi, ei in zip(rows, b, e, strict=True):
            ax.annotate(f'zeta {r.get("zeta", np.nan):.2f}', (bi, ei), fontsize=7,
                        textcoords='offset points', xytext=(2, 4))
        thesis = sorted((bb, v) for (mm, bb), v in THESIS_TABLE_5_3.items() if mm == m)
        if thesis:
            ax.plot([t[0] for t in thesis], [t[1] for t in thesis], 's--',
                    color=line.get_color(), alpha=0.5, label=f'M = {m:g} kg (thesis Table 5.3)')
    ax.set_xlabel('B [Ns/m]')
    ax.set_ylabel('force error [%]')
    ax.set_title(f'{title} (cf. Fig 5.18)')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return [_save(fig, out, 'error_vs_B.png')]


def _plot_rates(results, out: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    rows = sorted(results, key=lambda r: r['sample_rate'])
    ax.plot([r['sample_rate'] for r in rows], [r.get('motion_error_percent', np.nan)
                                                for r in rows], 'o-')
    ax.set_xlabel('sampling rate [S/s]')
    ax.set_ylabel('force error [%]')
    ax.set_title('Error vs sampling rate (cf. Fig 5.23)')
    ax.grid(alpha=0.3)
    return [_save(fig, out, 'error_vs_rate.png')]


def plot(scenario, results: list[dict], series: list[dict], out: Path) -> list[Path]:
    """PNG plots of a scenario's runs (module docstring); returns their paths."""
    import matplotlib

    matplotlib.use('Agg')
    kind = scenario.report
    if kind == 'holds':
        return _plot_holds(results, series, out)
    if kind == 'noise':
        return _plot_noise(results, series, out)
    if kind == 'mb_sweep':
        grid = [r for r in results if 'project law' not in r['label'] and 'fc=' not in r['label']]
        return _plot_mb(grid, out, scenario.title) + chapter5_plots(
            kind, results, out) + _plot_motion(results[:1], series[:1], out, scenario.title)
    if kind == 'rates':
        return _plot_rates(results, out) + _plot_motion(results[-1:], series[-1:], out,
                                                        scenario.title)
    if kind == 'extremes':
        return _plot_motion(results, series, out, scenario.title) + _plot_noise(
            results, series, out) + chapter5_plots(kind, results, out)
    if kind == 'mechanism':
        return chapter5_plots(kind, results, out) + _plot_motion(results[:1], series[:1], out,
                                                                  scenario.title)
    return _plot_motion(results, series, out, scenario.title)


def _butter_rows(results) -> str:
    from scipy.signal import butter

    rows = []
    for r in sorted(results, key=lambda r: -r['sample_rate']):
        rate = r['sample_rate']
        b, a = butter(2, 20.0 / (rate / 2.0))
        thesis = THESIS_TABLE_5_4.get(rate)
        rows.append([f'{rate:g}', f'{b[0]:.8f}', f'{b[1]:.8f}', f'{a[1]:.8f}', f'{a[2]:.8f}',
                     ' '.join(f'{v:g}' for v in thesis) if thesis else '-'])
    return _table(['rate [S/s]', 'b(1)=b(3)', 'b(2)', 'a(2)', 'a(3)', 'thesis Table 5.4'], rows)


def write_report(scenario, summary: dict, figures: list[Path], out: Path) -> Path:
    """``report.md`` of one scenario."""
    lines = [f'# {scenario.title}', '']
    if scenario.reference:
        lines += [f'Reproduces {scenario.reference}.', '']
    lines += [f'Mode: {summary["mode"]}, {summary.get("form", "full")} form; '
              f'{len(summary["points"])} run(s) in {summary["wall_s"]:.1f} s wall.', '',
              f'**{summary["headline"]}**', '', scenario_table(summary), '']
    pts = summary['points']
    nulls = sorted({f'`{key}`: {why}' for p in pts
                    for key, why in (p.get('null_reasons') or {}).items()})
    if nulls:
        lines += ['Figures without a value (null in `metrics.json`), and why:', '']
        lines += [f'- {n}' for n in nulls] + ['']
    if scenario.report == 'holds':
        lines += ['Thesis Table 5.2 for comparison:', '',
                  _table(['X [m]', 'Y [m]', 'theory [N]', 'measured [N]', 'error [%]'],
                         [[f'{v:g}' for v in r] for r in THESIS_TABLE_5_2]), '']
    if scenario.report == 'mb_sweep':
        rows = []
        for p in pts:
            key = (float(p.get('M', np.nan)), float(p.get('B', np.nan)))
            rows.append([p['label'], p.get('M'), p.get('B'), p.get('zeta'),
                         p.get('motion_error_percent'), THESIS_TABLE_5_3.get(key, '-')])
        lines += ['Error per (M, B) with the damping ratio zeta = B / (2 sqrt(K M)). The thesis '
                  'calls M = 2, B = 30 and M = 4, B = 44 "critically damped"; zeta = 1 needs '
                  'B = 40 (M = 2) and B = 56.6 (M = 4) at K = 200 N/m.', '',
                  _table(['run', 'M [kg]', 'B [Ns/m]', 'zeta', 'error [%]', 'thesis [%]'], rows),
                  '']
    if scenario.report == 'rates':
        lines += ['Butterworth 2nd order, 20 Hz, redesigned per rate (force sensor and '
                  'acceleration estimate), against thesis Table 5.4:', '', _butter_rows(pts), '']
    if scenario.report == 'noise':
        rows = [[p['label'], p.get('acc_raw_peak'), p.get('acc_filtered_peak'),
                 p.get('acc_law_peak', '-'), p.get('torque_computed_peak'),
                 p.get('saturation_samples'), p.get('guard_clips')] for p in pts]
        lines += ['Acceleration (joint velocity backward difference, raw and 20 Hz filtered; '
                  'and the joint acceleration the model-based law asks for, I(q)^-1 times its '
                  'inertia term) and torques (peaks per joint):', '',
                  _table(['run', 'acc raw [rad/s^2]', 'acc 20 Hz [rad/s^2]',
                          'law qdd_d [rad/s^2]', 'peak tc [Nm]', 'saturated [samples]',
                          'guard clips'], rows), '']
    lines += chapter5_report_lines(pts)  # three errors side by side, the law's linear model
    fits = [p for p in pts if 'fit' in p]
    dynamic = [p for p in fits if p['fit'].get('dynamic_stiffness_hz')]
    if dynamic:
        hz = dynamic[0]['fit']['dynamic_stiffness_hz']
        rows = [[p['label'], p['fit']['B'], p['fit']['K'],
                 p['K'] - p['M'] * (2 * np.pi * p['fit']['dynamic_stiffness_hz']) ** 2
                 if isinstance(p.get('K'), float | int)
                 and isinstance(p.get('M'), float | int) else '-'] for p in dynamic]
        lines += [f'Rendered impedance, least squares F = -(B v + K_dyn x) + c on the ground '
                  f'truth (per axis x, y). The hand moves at one frequency ({hz:g} Hz in the '
                  'first run), where '
                  'a = -w^2 x: M and K cannot be separated, only the dynamic stiffness '
                  'K_dyn = K - M w^2 can.', '',
                  _table(['run', 'B [Ns/m]', 'K_dyn [N/m]', 'set K - M w^2 [N/m]'], rows), '']
    elif fits:
        rows = [[p['label'], p['fit']['M'], p['fit']['B'], p['fit']['K']] for p in fits]
        lines += ['Rendered impedance, least squares F = -(M a + B v + K x) + c on the '
                  'ground truth (per axis x, y):', '',
                  _table(['run', 'M [kg]', 'B [Ns/m]', 'K [N/m]'], rows), '']
    for fig in figures:
        lines += [f'![{fig.stem}]({fig.name})', '']
    lines += ['Bags (rosbag2, MCAP, with every node\'s parameters): '
              + ', '.join(f'`{p["bag"]}`' for p in pts), '']
    path = out / 'report.md'
    path.write_text('\n'.join(lines))
    return path


def demo_table(summaries: list[dict]) -> str:
    """Summary table of a demo: one row per scenario."""
    rows = [[s['scenario'], s['controller'], len(s['points']), s['headline'],
             f'{s["wall_s"]:.1f}'] for s in summaries]
    return _table(['scenario', 'controller', 'runs', 'result', 'wall [s]'], rows)


def demo_report(summaries: list[dict], wall_s: float) -> str:
    """``report.md`` of a demo: the summary table and links to each scenario's report."""
    lines = ['# Haptic workstation: thesis chapter 5 on the simulated rig', '',
             f'{len(summaries)} scenarios in {wall_s:.0f} s wall.', '', demo_table(summaries), '']
    by = {s['scenario']: s for s in summaries}
    if 'static_holds' in by and 'admittance_static' in by:
        rows = []
        for a, b in zip(by['static_holds']['points'][0]['holds'],
                        by['admittance_static']['points'][0]['holds'], strict=False):
            rows.append([f'{a["x_target"]:.4f}', f'{a["y_target"]:.4f}', a['error_percent'],
                         b['error_percent']])
        lines += ['Static holds, error per point (Table 5.2 definition):', '',
                  _table(['X [m]', 'Y [m]', 'impedance [%]', 'admittance [%]'], rows), '']
    if 'mb_sweep' in by and 'admittance_mb_sweep' in by:
        adm = {p['label']: p for p in by['admittance_mb_sweep']['points']}
        rows = []
        for p in by['mb_sweep']['points']:
            key = (float(p.get('M', np.nan)), float(p.get('B', np.nan)))
            rows.append([p['label'], p.get('zeta'), p.get('motion_error_percent'),
                         adm.get(p['label'], {}).get('motion_error_percent', '-'),
                         THESIS_TABLE_5_3.get(key, '-')])
        lines += ['M-B sweep at K = 200 N/m, force error over the motion:', '',
                  _table(['run', 'zeta', 'impedance [%]', 'admittance [%]', 'thesis [%]'], rows),
                  '']
    for s in summaries:
        lines.append(f'- [{s["title"]}]({s["scenario"]}/report.md)')
    return '\n'.join(lines) + '\n'
