"""Figures and report of a stability map (:mod:`hil_bridge.workbench.maps`).

One PNG per condition in the style of the K-B plots of Bouri 2024 (Colgate and Brown 1994) and
the ez-width plots of Keemink et al. 2018: every simulated point coloured by its class (stable,
limit cycle, unstable), the exact boundary of the linear sampled-data loop (solid: the contour
``ln(rho) = 0``; ez-width: the contour of zero phase margin of ``Z_h Y_a``) and, for the wall,
Colgate's passivity line ``K = 2 (b - |B|) / T`` (dashed) drawn over them.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ['plot_map', 'write_report', 'summary_lines']

_MARKERS = {'stable': 'o', 'limit_cycle': 's', 'unstable': 'x', 'error': '?'}
_LABELS = {'K': 'wall stiffness K [N/m]', 'B': 'wall damping B [N s/m]',
           'k_h': 'hand stiffness k_h [N/m]', 'b_h': 'hand damping b_h [N s/m]'}


def _slug(text: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', text).strip('_') or 'condition'


def plot_map(sc, summary: dict[str, Any], results: list[dict[str, Any]], out: Path
             ) -> list[Path]:
    """One PNG per condition; returns their paths."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from hil_bridge.workbench.maps import CLASS_COLOURS

    figures = []
    xname, yname = summary['axes']
    for cond in summary['conditions']:
        a = cond['analysis']
        rows = [r for r in results if r['condition'] == cond['index']]
        fig, ax = plt.subplots(figsize=(8.4, 4.6))
        for cls, colour in CLASS_COLOURS.items():
            pts = [(r['x'], r['y']) for r in rows if r['class'] == cls]
            if pts:
                px, py = zip(*pts, strict=True)
                ax.scatter(px, py, c=colour, marker=_MARKERS[cls], s=28, label=cls,
                           linewidths=1.2)
        errs = [(r['x'], r['y']) for r in rows if r['class'] == 'error']
        if errs:
            px, py = zip(*errs, strict=True)
            ax.scatter(px, py, c='k', marker='+', s=30, label='error')
        fx, fy, fz = a['_fine']
        if sc.kind == 'wall':
            if np.nanmin(fz) < 0.0 < np.nanmax(fz):
                ax.contour(fx, fy, fz, levels=[0.0], colors='k', linewidths=1.5)
            ax.plot([], [], 'k-', label='exact linear boundary')
            ys, k_col = a['_colgate']
            keep = k_col > 0
            ax.plot(k_col[keep], ys[keep], 'b--', lw=1.3,
                    label=f'Colgate: b = {a["device"]["b_projected"]:.3g} N s/m')
            if a.get('refined'):
                ax.axvline(a['refined']['K_stable'], color='g', lw=0.8, ls=':')
        else:
            if np.nanmin(fz) < 0.0 < np.nanmax(fz):
                ax.contour(fx, fy, fz, levels=[0.0], colors='k', linewidths=1.5)
            ax.plot([], [], 'k-', label='phase margin of Z_h Y_a = 0')
        xs = np.asarray(summary['x'])
        if xs[0] > 0 and xs[-1] / xs[0] > 20:
            ax.set_xscale('log')
        ax.set_xlim(xs[0] / 1.1, xs[-1] * 1.1) if ax.get_xscale() == 'log' else None
        ax.set_xlabel(_LABELS.get(xname, xname))
        ax.set_ylabel(_LABELS.get(yname, yname))
        ax.set_title(f'{summary["title"]}\n{cond["label"]}', fontsize=9)
        ax.legend(fontsize=7, loc='upper left', bbox_to_anchor=(1.01, 1.0))
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        path = out / f'map_{_slug(cond["label"])}.png'
        fig.savefig(path, dpi=110)
        plt.close(fig)
        figures.append(path)
    return figures


def _f(v, digits: int = 3) -> str:
    if v is None:
        return '-'
    if isinstance(v, float):
        if not np.isfinite(v):
            return str(v)
        return f'{v:.{digits}g}'
    return str(v)


def summary_lines(summary: dict[str, Any]) -> list[str]:
    """A Markdown table of the conditions' headline figures."""
    if summary['kind'] == 'wall':
        head = ('| condition | K_max(B=0) sim | exact | sim/exact | Colgate | rows within one '
                'step | points agree (exact) | points agree (Colgate) | passive but not stable '
                '| area [dec N s/m] |')
        lines = [head, '|' + '---|' * 10]
        for c in summary['conditions']:
            a = c['analysis']
            ratio = a['K_max_B0_sim'] / a['K_max_B0_exact'] if a['K_max_B0_exact'] else None
            lines.append(
                f"| {c['label']} | {_f(a['K_max_B0_sim'])} | {_f(a['K_max_B0_exact'])} | "
                f"{_f(ratio)} | {_f(a['K_max_B0_colgate'])} | "
                f"{100 * a['rows_agree_fraction']:.0f} % | "
                f"{100 * a['points_agree_exact']:.0f} % | "
                f"{100 * a['points_agree_colgate']:.0f} % | "
                f"{a['colgate_passive_but_not_stable']} | {_f(a['area_decades_Ns_per_m'])} |")
    else:
        lines = ['| condition | stable sim | stable by phase margin | points agree |',
                 '|---|---|---|---|']
        for c in summary['conditions']:
            a = c['analysis']
            lines.append(f"| {c['label']} | {100 * a['stable_fraction_sim']:.0f} % | "
                         f"{100 * a['stable_fraction_pm']:.0f} % | "
                         f"{100 * a['points_agree_pm']:.0f} % |")
    return lines


def write_report(sc, summary: dict[str, Any], figures: list[Path], out: Path) -> Path:
    """``report.md`` of a map."""
    lines = [f'# {summary["title"]}', '']
    if summary['reference']:
        lines += [f'Reference: {summary["reference"]}.', '']
    lines += [
        f'Map `{summary["map"]}` ({summary["form"]} form), grid {len(summary["x"])} x '
        f'{len(summary["y"])} ({summary["axes"][0]} x {summary["axes"][1]}), '
        f'{len(summary["conditions"])} condition(s): {summary["points_total"]} points, '
        f'{summary["points_computed"]} computed and {summary["points_resumed"]} resumed, '
        f'sweep {summary["sweep_wall_s"]:.1f} s wall on {summary["workers"]} worker(s)'
        + (f', {summary["point_wall_s_mean"]:.2f} s per point' if summary[
            'point_wall_s_mean'] else '') + '.', '',
    ]
    lines += summary_lines(summary) + ['']
    if summary['kind'] == 'wall':
        lines += [
            'The simulated boundary is where the fitted growth rate of the envelope changes sign '
            '(the linear model\'s `ln(rho) = 0`; the classes\' tolerance band of limit cycles is '
            'left out; saturated runs are unstable). K_max(B=0): largest stable wall stiffness '
            'at the first B row (simulated: bisection between its grid points on the sign of '
            'the growth rate, then its zero interpolated, when `refine` > 0; exact: the linear '
            'sampled-data loop; Colgate: `2 b / T`, the passivity limit with the device\'s own '
            'damping `b` along the normal). Rows within one step: B rows whose simulated '
            'boundary lies within one grid step of the exact one. Passive but not stable: '
            'points below Colgate\'s line that did not settle (Colgate\'s condition is '
            'sufficient for stability with any passive operator; such points contradict it).',
            '']
        for c in summary['conditions']:
            a = c['analysis']
            d = a['device']
            lines += [f'### {c["label"]}', '',
                      f'{c["sample_rate"]:g} S/s, {c["duration"]:g} s per point. Device along '
                      f'the normal: m = {d["m_blocked"]:.4g} kg blocked / {d["m_projected"]:.4g} '
                      f'kg projected, b = {d["b_blocked"]:.4g} / {d["b_projected"]:.4g} N s/m.',
                      '', '| B | K sim | K exact | K Colgate | within one step |',
                      '|---|---|---|---|---|']
            for r in a['rows']:
                lines.append(f"| {_f(r['B'])} | {_f(r['K_sim'])} | {_f(r['K_exact'])} | "
                             f"{_f(r['K_colgate'])} | {'yes' if r['agree'] else 'no'} |")
            if a.get('refined'):
                lines += ['', 'Refinement at B = {:g}: '.format(a['B0']) + ', '.join(
                    f"K = {_f(r['K'])}: {r['class']} ({_f(r['growth_rate'])} 1/s)"
                    for r in a['refined']['runs'])
                    + f"; growth rate zero at K = {_f(a['refined']['K_stable'])} N/m."]
            lines.append('')
    else:
        lines += ['Stable by phase margin: points where the phase margin of `Z_h Y_a` '
                  '(Keemink et al. 2018, section 4.3) is positive; `Y_a` is the sampled '
                  'single-DOF model of the admittance law with the arm\'s mass and damping '
                  'along the excitation direction.', '']
        for c in summary['conditions']:
            d = c['analysis']['device']
            lines.append(f"- {c['label']}: m_r = {d['m_r']:.4g} kg, m_ps = {d['m_ps']:.4g} kg, "
                         f"b_r = {d['b_r']:.4g} N s/m, m_h = {d['m_h']:.4g} kg.")
        lines.append('')
    for f in figures:
        lines.append(f'![{f.stem}]({f.name})')
    path = out / 'report.md'
    path.write_text('\n'.join(lines) + '\n')
    return path
