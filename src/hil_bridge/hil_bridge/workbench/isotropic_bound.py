"""What no compensator passes, and a richer g for both loops (Lee et al. 2004, 3.1 and 5.3).

``haptic_experiment isotropic bound [--models FILE] [--out DIR] [--short] [--no-measure]``
asks whether the MIMO loop's lead of 3x over the best SISO baseline (50 Hz force filter,
Coulomb friction on) is bounded by the lags the loops share or by the compensators tried:

1. **Bounds** (:mod:`haptic_controllers.loop_bounds`) for the common lags of the sampled loop
   (one sample of delay, the 200 Hz torque loop under the hold, the force filter; the plant,
   invertible, left out), for each force filter: the discrete Bode integral's upper bound on the
   isotropic bandwidth of the measured force for any stabilising compensator with
   ``max |S| <= MS_MAX``; the same with the true force's tracking peak bounded too,
   ``|T_true| <= MT_MAX``; and what FIR Youla parameters of :data:`TAPS` lengths reach
   (achievable designs, rising with the length towards the bound).
2. **A richer g for both loops**: gain, lag, low-pass and two second-order stages
   (:func:`haptic_controllers.isotropic.second_order_section`): one with its zeros at the force
   filter's poles (a lead over the filter), one a double real lead. Its seven corners are
   searched (Nelder-Mead from :data:`START`) for the largest smallest-over-the-poses predicted
   bandwidth under the study's rule (:func:`isotropic_study.design_gain`: predicted
   ``M_S <= 2`` at the identified poses) and the predicted true force's peak
   ``sigma_max(T_true) <= MT_MAX`` (without it the search inverts the filter: the measured force
   tracks to the top line while the hand feels many times the desired force above the filter's
   corner), for the MIMO loop and the SISO baseline alike.
3. **The richest g for the MIMO loop** (:func:`youla_design`): with the plant inverted the
   MIMO loop is ``L = H g``, ``H`` the common lags, so every stabilising ``g`` is
   ``Q / (1 - H Q)`` with ``Q`` stable; ``Q`` the FIR of the programme of step 1 with
   ``M_S <= MS_MAX``, ``|T_true| <= MT_MAX``, integral action and the band's threshold
   :data:`DESIGN_THRESHOLD`, realised as an internal model
   (:class:`haptic_controllers.isotropic.InternalModelCompensator`, parameters
   ``force_loop_imc_*``). The same ``g`` in a **per-axis loop** (:func:`diagonal_models`: each
   axis inverts its own ``Z_T,ii / Z_H,ii``; the MIMO law with the models' diagonals) is the
   best a diagonal compensator does with the same knowledge.
4. **Measured** (:func:`isotropic_study.metric_run`, lines to 99.5 Hz as the study's no-filter
   condition, the same rms desired force), at the identified poses and between them: the
   Youla MIMO loop, the per-axis loop with its ``g``, and each law's notch design of
   ``isotropic notch`` (the SISO one is the baseline of the 3x target).

Writes ``bound.json``, ``report.md`` and ``bound.png``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy import optimize, signal

from haptic_controllers.identification import ISOTROPIC_THRESHOLD, isotropic_bandwidth
from haptic_controllers.impedance import ImpedanceParams
from haptic_controllers.isotropic import (
    ImpedanceModel,
    ModelSchedule,
    ScalarCompensator,
    load_models,
    save_models,
)
from haptic_controllers.loop_bounds import bode_bandwidth_bound, common_lag, largest_bandwidth
from haptic_device_sim.device import DeviceConfig
from hil_bridge.workbench import isotropic_study as st

__all__ = ['TAPS', 'START', 'NOTCHED', 'MT_MAX', 'bounds', 'rich_design', 'search',
           'true_peak', 'youla_design', 'youla_params', 'diagonal_models', 'bound_study',
           'ratios', 'main']

FILTER = 'filter50'
LAWS = ('isotropic_force', 'siso_force')
# FIR lengths of the achievable designs.
TAPS = (16, 64)
# Bound on the true force's tracking peak |T_true| of the second set of bounds [-].
MT_MAX = 2.0
# The rich family's corners, searched in log10 within [lo, hi]: lag zero, lag pole [Hz]; the
# pole frequency [Hz] and damping of the section over the filter; the low-pass [Hz]; the double
# lead's zero and pole [Hz].
START = (40.0, 3.0, 70.0, 1.0, 200.0, 300.0, 450.0)
LOWER = (3.0, 0.2, 60.0, 0.3, 60.0, 5.0, 20.0)
UPPER = (150.0, 10.0, 450.0, 1.5, 450.0, 400.0, 450.0)
# The Youla design of the MIMO loop's g: FIR length and the band's threshold (below the
# metric's 0.293: the linear prediction leaves out Coulomb friction and the models' errors).
YOULA_TAPS = 128
DESIGN_THRESHOLD = 0.26
# Each loop's best notch design of ``haptic_experiment isotropic notch`` (its report): the
# baseline of the 3x target.
NOTCHED = {
    'isotropic_force': {'notches': ((45.0, 1.0, 0.5),), 'stages': ((30.0, 3.0),)},
    'siso_force': {'notches': ((30.0, 0.5, 0.3),), 'stages': ((40.0, 3.0),)},
}


def _device_lag(cfg: st.StudyConfig, filter_name: str) -> tuple[np.ndarray, np.ndarray]:
    fo, fc = st.FILTERS[filter_name]
    bw = cfg.device.get('motor_bandwidth_hz', DeviceConfig.motor_bandwidth_hz)
    delay = int(cfg.device.get('command_delay_steps', DeviceConfig.command_delay_steps))
    return common_lag(cfg.sample_rate, fo, fc, float(np.mean(bw)), delay)


def bounds(cfg: st.StudyConfig, taps=TAPS, grid: int = 300, log=print) -> list[dict[str, Any]]:
    """Step 1 of the module docstring, one row per force filter."""
    rows = []
    for name in ('filter20', 'filter50', 'nofilter'):
        fo, fc = st.FILTERS[name]
        filt = signal.butter(fo, fc, fs=cfg.sample_rate) if fo else None
        lag = _device_lag(cfg, name)
        row = {'filter': name, 'bode_hz': bode_bandwidth_bound(cfg.sample_rate, st.MS_MAX),
               'bode_true_peak_hz': bode_bandwidth_bound(cfg.sample_rate, st.MS_MAX,
                                                         mt_max=MT_MAX, true_force_filter=filt),
               'fir': []}
        for n in taps:
            for mt in (None, MT_MAX):
                d = largest_bandwidth(lag, cfg.sample_rate, st.MS_MAX, taps=n, grid=grid,
                                      mt_max=mt, true_force_filter=filt)
                row['fir'].append({'taps': n, 'mt_max': mt, 'bandwidth_hz': d.bandwidth_hz,
                                   'ms_peak': d.ms_peak, 'true_peak': d.mt_peak,
                                   'frequencies_hz': d.frequencies_hz, 'S': np.abs(d.S)})
                log(f'bound {name} taps {n} |T_true| <= {mt}: {d.bandwidth_hz:.2f} Hz (peak |S| '
                    f'{d.ms_peak:.3f}, |T_true| {d.mt_peak:.3g})')
        log(f'bound {name}: Bode {row["bode_hz"]:.2f} Hz, with |T_true| <= {MT_MAX} '
            f'{row["bode_true_peak_hz"]:.2f} Hz')
        rows.append(row)
    return rows


def rich_design(x) -> dict[str, Any]:
    """The rich family's stages for corners ``x`` (:data:`START`'s order)."""
    lag_z, lag_p, f2, z2, lp, lead_a, lead_b = (float(v) for v in x)
    fc = st.FILTERS[FILTER][1]
    return {'stages': ((lag_z, lag_p),), 'lowpass_hz': lp,
            'sections': ((fc, 1.0 / math.sqrt(2.0), f2, z2), (lead_a, 1.0, lead_b, 1.0))}


def _wide(cfg: st.StudyConfig) -> st.StudyConfig:
    """The metric's lines to 99.5 Hz (as the study's no-filter condition)."""
    return st._filter_config(cfg, 'nofilter')


def search(law: str, hand, totals, cfg: st.StudyConfig, evals: int, log=print) -> dict:
    """Step 2: Nelder-Mead over the rich family's corners (log10) for ``law``."""
    cw = _wide(cfg)
    fo, fc = st.FILTERS[FILTER]
    f_dense = np.geomspace(0.1, 0.49 * cfg.sample_rate, 600)
    f_metric = np.asarray(cw.metric_bins) * cw.sample_rate / cw.period_samples
    lags_d = st._lags(cw, f_dense, fo, cw.device, fc)
    lags_m = st._lags(cw, f_metric, fo, cw.device, fc)
    lo, hi = np.log10(LOWER), np.log10(UPPER)
    cache: dict[tuple, dict] = {}

    def design(y):
        x = 10.0 ** np.clip(y, lo, hi)
        key = tuple(np.round(x, 6))
        if key not in cache:
            d = {'predicted_bandwidth_hz': [-1.0]}  # not a lag and a lead: refused
            if key[1] < key[0] and key[5] < key[6]:
                r = rich_design(key)
                d = st.design_gain(law, hand, totals, cfg.sample_rate, lags_d, f_dense,
                                   f_metric, lags_m, stages=r['stages'], sections=r['sections'],
                                   lowpass_hz=r['lowpass_hz'], mt_max=MT_MAX)
                if 'gain' not in d:  # no gain met the sensitivity bound
                    d = {'predicted_bandwidth_hz': [-1.0]}
            d['corners'] = list(key)
            cache[key] = d
        return cache[key]

    def cost(y):
        return -min(design(y)['predicted_bandwidth_hz'])

    y0 = np.log10(START)
    if evals > 1:
        res = optimize.minimize(cost, y0, method='Nelder-Mead',
                                options={'maxfev': int(evals), 'xatol': 1e-3, 'fatol': 1e-3})
        y0 = res.x
    best = design(y0)
    if 'gain' not in best:
        raise ValueError(f'no design of the rich family meets M_S <= {st.MS_MAX} near the corners '
                         f'{np.round(best["corners"], 2).tolist()}: choose other START corners')
    log(f'rich design {law}: corners {np.round(best["corners"], 2).tolist()}, gain '
        f'{np.round(best["gain"], 2).tolist()}, predicted '
        f'{[round(v, 2) for v in best["predicted_bandwidth_hz"]]} Hz ({len(cache)} designs)')
    return best


def _notched(law: str, hand, totals, cfg: st.StudyConfig) -> dict:
    cw = _wide(cfg)
    fo, fc = st.FILTERS[FILTER]
    f_dense = np.geomspace(0.1, 0.49 * cfg.sample_rate, 600)
    f_metric = np.asarray(cw.metric_bins) * cw.sample_rate / cw.period_samples
    return st.design_gain(law, hand, totals, cfg.sample_rate,
                          st._lags(cw, f_dense, fo, cw.device, fc), f_dense, f_metric,
                          st._lags(cw, f_metric, fo, cw.device, fc), **NOTCHED[law])


def true_peak(law: str, design: dict, hand, totals, cfg: st.StudyConfig) -> float:
    """Predicted ``max sigma_max(T_true)`` of a design over the identified poses [-]."""
    fo, fc = st.FILTERS[FILTER]
    f = np.geomspace(0.1, 0.49 * cfg.sample_rate, 600)
    lags = st._lags(cfg, f, fo, cfg.device, fc)
    law_g = st._params(law, design, cfg.sample_rate, Path('unused.yaml'))
    g = ScalarCompensator(1.0, law_g.force_loop_lag_zero_hz, law_g.force_loop_lag_pole_hz,
                          [law_g.force_loop_lowpass_hz], cfg.sample_rate,
                          notches=[tuple(n) for n in design.get('notches', ())],
                          sections=[tuple(c) for c in design.get('sections', ())])
    peak = 0.0
    for t in totals:
        P = st._plant(hand, t, f)
        if law == 'isotropic_force':
            G = design['gain'][0] * g.response(f)[:, None, None] * (
                t.response(f) @ np.linalg.inv(hand.response(f)))
        else:
            G = g.response(f)[:, None, None] * np.diag(design['gain'])[None]
        T = st.predicted(law, G, P, lags)['T_true']
        peak = max(peak, float(np.max(np.linalg.svd(T, compute_uv=False)[:, 0])))
    return peak


def youla_design(cfg: st.StudyConfig, taps: int = YOULA_TAPS,
                 design_threshold: float = DESIGN_THRESHOLD, grid: int = 300,
                 log=print) -> dict[str, Any]:
    """Step 4: the MIMO loop's ``g`` from an FIR Youla parameter (50 Hz filter).

    :func:`haptic_controllers.loop_bounds.largest_bandwidth` for the common lags with
    ``M_S <= MS_MAX``, ``|T_true| <= MT_MAX``, integral action, and the band's threshold
    ``design_threshold`` below the metric's (a margin for what the linear prediction leaves out:
    Coulomb friction, the models' errors, noise). Realised by
    :class:`haptic_controllers.isotropic.InternalModelCompensator` with the lag as its model.
    """
    lag = _device_lag(cfg, FILTER)
    fo, fc = st.FILTERS[FILTER]
    d = largest_bandwidth(lag, cfg.sample_rate, st.MS_MAX, design_threshold, taps=taps,
                          grid=grid, mt_max=MT_MAX,
                          true_force_filter=signal.butter(fo, fc, fs=cfg.sample_rate),
                          integral=True)
    bw = isotropic_bandwidth(d.frequencies_hz[1:], np.abs(d.S[1:]))
    out = {'taps': d.taps.tolist(), 'model_b': lag[0].tolist(), 'model_a': lag[1].tolist(),
           'design_threshold': design_threshold, 'band_hz': d.band_hz,
           'predicted_bandwidth_hz': [0.0 if bw is None else float(bw)] * len(cfg.poses),
           'ms_peak': d.ms_peak, 'true_peak': d.mt_peak}
    log(f'youla design: {taps} taps, |S| <= {design_threshold} to {d.band_hz:.2f} Hz, predicted '
        f'isotropic bandwidth {out["predicted_bandwidth_hz"][0]:.2f} Hz, peak |S| '
        f'{d.ms_peak:.3f}, |T_true| {d.mt_peak:.3f}')
    return out


def youla_params(design: dict, sample_rate: float, model_file: Path | str) -> ImpedanceParams:
    """``isotropic_force`` with the internal-model ``g`` of :func:`youla_design`."""
    return ImpedanceParams(variant='isotropic_force', sample_rate=sample_rate,
                           isotropic_model_file=str(model_file),
                           force_loop_imc_q=tuple(design['taps']),
                           force_loop_imc_model_b=tuple(design['model_b']),
                           force_loop_imc_model_a=tuple(design['model_a']))


def diagonal_models(schedule: ModelSchedule, q, path: Path) -> Path:
    """A one-pose models file of the diagonals of ``Z_H`` and ``Z_T(q)``: a per-axis loop.

    ``isotropic_force`` with it is a diagonal (SISO-type) compensator in which each Cartesian
    axis inverts its own ``Z_T,ii / Z_H,ii`` with the MIMO loop's ``g``: the best a per-axis
    loop can do with the same knowledge, without the coupling (at ``q`` only; one pose, no
    schedule).
    """
    def diag(m: ImpedanceModel) -> ImpedanceModel:
        return ImpedanceModel(*(np.diag(np.diag(getattr(m, k))) for k in 'MBK'))
    return save_models(path, ModelSchedule([q], [diag(schedule.total_at(q))],
                                           diag(schedule.hand)), 1000.0,
                       extra={'source': 'diagonals, haptic_experiment isotropic bound'})


def bound_study(out: Path, models_file: Path, cfg: st.StudyConfig | None = None, taps=TAPS,
                evals: int = 40, measure: bool = True, grid: int = 300,
                youla_taps: int = YOULA_TAPS, log=print) -> dict[str, Any]:
    """Steps 1-4 of the module docstring; writes the folder ``out``."""
    cfg = cfg or st.StudyConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    schedule = load_models(models_file)
    totals = [schedule.total_at(q) for q in cfg.poses]
    summary: dict[str, Any] = {'models_file': str(models_file), 'filter': FILTER,
                               'ms_max': st.MS_MAX, 'mt_max': MT_MAX,
                               'bounds': bounds(cfg, taps, grid, log), 'designs': {},
                               'measured': []}
    for law in LAWS:
        summary['designs'][f'{law}_notch'] = _notched(law, schedule.hand, totals, cfg)
        summary['designs'][f'{law}_rich'] = search(law, schedule.hand, totals, cfg, evals, log)
        for kind in ('notch', 'rich'):
            d = summary['designs'][f'{law}_{kind}']
            d['true_peak'] = true_peak(law, d, schedule.hand, totals, cfg)
    youla = youla_design(cfg, youla_taps, grid=grid, log=log)
    summary['youla'] = youla
    if measure:
        fo, fc = st.FILTERS[FILTER]
        cw = _wide(cfg)
        runs = [('isotropic_force_youla', 'isotropic_force', None),
                ('diagonal_youla', 'isotropic_force', None),
                ('siso_force_notch', 'siso_force', summary['designs']['siso_force_notch']),
                ('isotropic_force_notch', 'isotropic_force',
                 summary['designs']['isotropic_force_notch'])]
        for key, law, d in runs:
            for i, q in enumerate(list(cfg.poses) + list(cfg.between)):
                if key == 'isotropic_force_youla':
                    params = youla_params(youla, cfg.sample_rate, models_file)
                elif key == 'diagonal_youla':
                    params = youla_params(youla, cfg.sample_rate, diagonal_models(
                        schedule, q, out / f'diagonal_models_{i}.yaml'))
                else:
                    params = st._params(law, d, cfg.sample_rate, Path(models_file))
                r = st.metric_run(q, params, cw, filter_order=fo, cutoff_hz=fc)
                row = {'design': key, 'law': law, 'q': list(q),
                       'pose_kind': 'identified' if tuple(q) in map(tuple, cfg.poses)
                       else 'between', 'bw_meas': r['bw_meas'], 'bw_true': r['bw_true'],
                       'saturated_samples': r['saturated_samples'],
                       'torque_peak': r['torque_peak'],
                       'force_command_peak_n': r['force_command_peak_n'],
                       'frequencies_hz': r['frequencies_hz'],
                       'sigma_meas_max': r['sigma_meas'][:, 0]}
                summary['measured'].append(row)
                log(f'metric {key} q={list(q)}: bw meas {st._fmt_bw(r["bw_meas"])} true '
                    f'{st._fmt_bw(r["bw_true"])} Hz, saturated {r["saturated_samples"]}, torque '
                    f'peak {np.round(r["torque_peak"], 2).tolist()}')
    summary['wall_s'] = time.monotonic() - t0
    (out / 'bound.json').write_text(json.dumps(summary, indent=1, default=st._json))
    (out / 'report.md').write_text(_report(summary))
    _plot(out / 'bound.png', summary, cfg)
    return summary


def ratios(summary: dict) -> list[dict[str, Any]]:
    """Per pose: the Youla MIMO loop over the SISO notch design and over the diagonal loop."""
    by = {(r['design'], tuple(r['q'])): r['bw_meas'] or 0.0 for r in summary['measured']}
    rows = []
    for q in dict.fromkeys(tuple(r['q']) for r in summary['measured']):
        m = by.get(('isotropic_force_youla', q), 0.0)
        sn, dg = by.get(('siso_force_notch', q), 0.0), by.get(('diagonal_youla', q), 0.0)
        rows.append({'q': list(q), 'mimo_youla': m, 'siso_notch': sn, 'diagonal_youla': dg,
                     'over_siso_notch': m / sn if sn else math.inf,
                     'over_diagonal': m / dg if dg else math.inf})
    return rows


def _report(summary: dict) -> str:
    lines = ['# What no compensator passes, and a richer g (50 Hz filter, Coulomb on)', '',
             f'Wall time {summary["wall_s"]:.0f} s. Models: `{summary["models_file"]}`. '
             f'M_S <= {summary["ms_max"]:g}, threshold {ISOTROPIC_THRESHOLD:.3f}.', '',
             '## Bounds for the common lags [Hz]', '',
             '| filter | Bode bound | FIR achieved (taps: Hz) | Bode bound, '
             f'|T_true| <= {summary["mt_max"]:g} | FIR achieved, |T_true| <= '
             f'{summary["mt_max"]:g} |', '|---|---|---|---|---|']
    for row in summary['bounds']:
        free = ', '.join(f'{f["taps"]}: {f["bandwidth_hz"]:.1f}' for f in row['fir']
                         if f['mt_max'] is None)
        peak = ', '.join(f'{f["taps"]}: {f["bandwidth_hz"]:.1f}' for f in row['fir']
                         if f['mt_max'] is not None)
        lines.append(f'| {row["filter"]} | {row["bode_hz"]:.1f} | {free} | '
                     f'{row["bode_true_peak_hz"]:.1f} | {peak} |')
    lines += ['', '## Designs (predicted, lines to 99.5 Hz)', '',
              '| design | gain | lag [Hz] | sections | notches | low-pass [Hz] | predicted [Hz] | '
              'predicted peak sigma_max(T_true) |', '|---|---|---|---|---|---|---|---|']
    for key, d in summary['designs'].items():
        lines.append(f'| {key} | {np.round(d["gain"], 2).tolist()} | {d["lag_zero_hz"]:.3g} / '
                     f'{d["lag_pole_hz"]:.3g} | '
                     f'{np.round(d.get("sections", []), 3).tolist() or "none"} | '
                     f'{d.get("notches", "none")} | {d.get("lowpass_hz", st.LOWPASS_HZ):.4g} | '
                     f'{[round(v, 2) for v in d["predicted_bandwidth_hz"]]} | '
                     f'{d.get("true_peak", math.nan):.2f} |')
    y = summary.get('youla')
    if y:
        lines += ['', f'Youla design ({len(y["taps"])} FIR taps, |S| <= {y["design_threshold"]} '
                  f'on the band, integral action): band {y["band_hz"]:.2f} Hz, predicted '
                  f'isotropic bandwidth {y["predicted_bandwidth_hz"][0]:.2f} Hz, peak |S| '
                  f'{y["ms_peak"]:.3f}, peak |T_true| {y["true_peak"]:.3f}.']
    if summary['measured']:
        lines += ['', '## Measured isotropic bandwidth [Hz] (measured / true force)', '',
                  '| design | ' + ' | '.join(str(np.round(q, 2).tolist()) for q in dict.fromkeys(
                      tuple(r['q']) for r in summary['measured'])) + ' | saturated | torque peak '
                  '[N m] |', '|---|' + '---|' * (2 + len({tuple(r['q'])
                                                            for r in summary['measured']}))]
        for key in dict.fromkeys(r['design'] for r in summary['measured']):
            rows = [r for r in summary['measured'] if r['design'] == key]
            lines.append(f'| {key} | ' + ' | '.join(
                f'{st._fmt_bw(r["bw_meas"])} / {st._fmt_bw(r["bw_true"])}' for r in rows)
                + f' | {sum(r["saturated_samples"] for r in rows)} | '
                f'{np.round(np.max([r["torque_peak"] for r in rows], axis=0), 2).tolist()} |')
        lines += ['', '| pose | MIMO Youla / SISO notch | MIMO Youla / diagonal Youla |',
                  '|---|---|---|']
        for r in ratios(summary):
            lines.append(f'| {np.round(r["q"], 2).tolist()} | {r["over_siso_notch"]:.2f} | '
                         f'{r["over_diagonal"]:.2f} |')
    return '\n'.join(lines) + '\n'


def _plot(path: Path, summary: dict, cfg: st.StudyConfig) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    ax = axes[0]
    row = next(r for r in summary['bounds'] if r['filter'] == FILTER)
    longest = max(f['taps'] for f in row['fir'])
    for f in row['fir']:
        if f['taps'] != longest:
            continue
        label = (f'FIR {longest} taps, M_S <= 2' if f['mt_max'] is None
                 else f'FIR {longest} taps, M_S <= 2, |T_true| <= {f["mt_max"]:g}')
        ax.semilogx(f['frequencies_hz'][1:], f['S'][1:], label=label)
    ax.axhline(ISOTROPIC_THRESHOLD, color='gray', lw=0.8)
    ax.axhline(st.MS_MAX, color='gray', lw=0.8, ls='--')
    for key, ls in (('bode_hz', ':'), ('bode_true_peak_hz', '-.')):
        ax.axvline(row[key], color='k', lw=0.8, ls=ls, label=f'bound {row[key]:.1f} Hz')
    ax.set_xlabel('frequency [Hz]')
    ax.set_ylabel('|S| = sigma(T - I), measured force')
    ax.set_title('common lags, 50 Hz filter: achievable designs and bounds', fontsize=9)
    ax.set_ylim(0, 2.2)
    ax.legend(fontsize=7)
    ax = axes[1]
    centre = cfg.poses[min(1, len(cfg.poses) - 1)]
    colors = {'isotropic_force_youla': 'tab:red', 'isotropic_force_notch': 'salmon',
              'diagonal_youla': 'tab:purple', 'siso_force_notch': 'tab:blue'}
    for r in summary['measured']:
        if tuple(r['q']) == tuple(centre):
            ax.semilogx(r['frequencies_hz'], r['sigma_meas_max'], color=colors[r['design']],
                        label=f'{r["design"]} ({st._fmt_bw(r["bw_meas"])} Hz)')
    ax.axhline(ISOTROPIC_THRESHOLD, color='gray', lw=0.8)
    ax.set_ylim(0, 2.0)
    ax.set_xlabel('frequency [Hz]')
    ax.set_ylabel('sigma_max(T - I), measured force')
    ax.set_title(f'measured at q = {np.round(centre, 2).tolist()}, 50 Hz filter, Coulomb on',
                 fontsize=9)
    if summary['measured']:
        ax.legend(fontsize=7)
    fig.suptitle('Isotropic bandwidth: what no compensator passes (Lee et al. 2004, 3.1)')
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """``haptic_experiment isotropic bound`` (module docstring)."""
    parser = argparse.ArgumentParser(prog='haptic_experiment isotropic bound')
    parser.add_argument('--models', default='results/isotropic/models.yaml',
                        help='models.yaml of an earlier haptic_experiment isotropic run (or a '
                        'shipped models file name)')
    parser.add_argument('--out', default='results/isotropic_bound')
    parser.add_argument('--short', action='store_true',
                        help='the short form: 1 s periods, short FIRs, no search')
    parser.add_argument('--no-measure', action='store_true', help='bounds and designs only')
    args = parser.parse_args(argv)
    models = Path(args.models)
    try:
        load_models(models)
    except Exception as exc:  # noqa: BLE001 - the models error says what is missing
        parser.error(f'{models}: {exc}')
    if args.short:
        cfg = dataclasses.replace(st.StudyConfig.short(), poses=st.IDENT_POSES,
                                  between=st.BETWEEN_POSES[:1])
        summary = bound_study(Path(args.out), models, cfg, taps=(8, 16), evals=1,
                              measure=not args.no_measure, grid=150, youla_taps=24)
    else:
        summary = bound_study(Path(args.out), models, measure=not args.no_measure)
    print(f'wall {summary["wall_s"]:.0f} s. Report: {Path(args.out) / "report.md"}')
    return 0
