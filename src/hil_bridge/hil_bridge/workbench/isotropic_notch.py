"""Notch stages in the force loops' compensator g (Lee et al. 2004, 5.3): designs and measurement.

``haptic_experiment isotropic notch [--models FILE] [--out DIR] [--short]`` asks whether a notch
stage in ``g`` raises the MIMO loop's lead over the SISO baseline with the 50 Hz force filter
(Coulomb friction on). The design rule is the study's (:func:`isotropic_study.design_gain`: the
predicted sensitivity peak at most ``MS_MAX`` at the identified poses, the largest
smallest-over-the-poses predicted isotropic bandwidth), applied to both loops alike, with one
notch stage from :data:`NOTCHES` (or none) and the lag stages :data:`LAG_STAGES`. The best design
of each loop with and without a notch is then measured (:func:`isotropic_study.metric_run`) at
the identified poses and between them. ``models.yaml`` of an earlier study
(``haptic_experiment isotropic``) gives the identified models.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from haptic_controllers.isotropic import load_models
from hil_bridge.workbench import isotropic_study as st

__all__ = ['LAG_STAGES', 'NOTCHES', 'notch_study', 'main']

# Notch stages tried: (frequency [Hz], Q, depth).
NOTCHES = tuple((f, q, d) for f in (5.0, 8.0, 12.0, 20.0, 30.0, 45.0)
                for q, d in ((0.5, 0.3), (1.0, 0.5), (2.0, 0.3)))
# Lag stages tried with them: (zero, pole) [Hz].
LAG_STAGES = tuple((z, p) for z in (30.0, 40.0, 60.0, 80.0) for p in (1.0, 2.0, 3.0))
FILTER = 'filter50'
LAWS = ('isotropic_force', 'siso_force')


def notch_study(out: Path, models_file: Path, cfg: st.StudyConfig | None = None,
                notches=NOTCHES, log=print) -> dict[str, Any]:
    """Design scan and measurement (module docstring); writes ``notch.json`` and ``report.md``."""
    cfg = cfg or st.StudyConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    schedule = load_models(models_file)
    totals = [schedule.total_at(q) for q in cfg.poses]
    f_dense = np.geomspace(0.1, 0.49 * cfg.sample_rate, 600)
    fo, fc = st.FILTERS[FILTER]
    f_metric = np.asarray(cfg.metric_bins) * cfg.sample_rate / cfg.period_samples
    lags_d = st._lags(cfg, f_dense, fo, cfg.device, fc)
    lags_m = st._lags(cfg, f_metric, fo, cfg.device, fc)
    designs: dict[str, list] = {}
    for law in LAWS:
        rows = []
        for n in ((),) + tuple((v,) for v in notches):
            stages = None if not n else LAG_STAGES  # no notch: the study's own lag stages
            d = st.design_gain(law, schedule.hand, totals, cfg.sample_rate, lags_d, f_dense,
                               f_metric, lags_m, notches=n, stages=stages)
            d['notches'] = [list(v) for v in n]
            rows.append(d)
            log(f'design {law} notch {n or "none"}: gain {np.round(d["gain"], 2).tolist()}, lag '
                f'{d["lag_zero_hz"]} / {d["lag_pole_hz"]} Hz, predicted '
                f'{[round(v, 2) for v in d["predicted_bandwidth_hz"]]} Hz')
        designs[law] = rows
    measured = []
    for law in LAWS:
        plain = designs[law][0]
        best = max(designs[law][1:], key=lambda d: min(d['predicted_bandwidth_hz']))
        for d in (plain, best):
            n = d['notches']
            p = st._params(law, d, cfg.sample_rate, Path(models_file)).replace(
                force_loop_notch_hz=[v[0] for v in n], force_loop_notch_q=[v[1] for v in n],
                force_loop_notch_depth=[v[2] for v in n])
            for q in list(cfg.poses) + list(cfg.between):
                r = st.metric_run(q, p, cfg, filter_order=fo, cutoff_hz=fc)
                row = {'law': law, 'notches': n, 'gain': d['gain'],
                       'lag': [d['lag_zero_hz'], d['lag_pole_hz']],
                       'predicted_hz': d['predicted_bandwidth_hz'], 'q': list(q),
                       'bw_meas': r['bw_meas'], 'bw_true': r['bw_true'],
                       'saturated_samples': r['saturated_samples'],
                       'torque_peak': r['torque_peak']}
                measured.append(row)
                log(f'metric {law} notch {n or "none"} q={list(q)}: bw meas '
                    f'{st._fmt_bw(r["bw_meas"])} true {st._fmt_bw(r["bw_true"])} Hz, saturated '
                    f'{r["saturated_samples"]}, torque peak '
                    f'{np.round(r["torque_peak"], 2).tolist()}')
    wall = time.monotonic() - t0
    summary = {'models_file': str(models_file), 'filter': FILTER, 'designs': designs,
               'measured': measured, 'wall_s': wall}
    (out / 'notch.json').write_text(json.dumps(summary, indent=1, default=st._json))
    (out / 'report.md').write_text(_report(summary))
    return summary


def _report(summary: dict) -> str:
    lines = ['# Notch stages in g, 50 Hz force filter, Coulomb on (Lee et al. 2004, 5.3)', '',
             f'Wall time {summary["wall_s"]:.0f} s. Models: `{summary["models_file"]}`.', '',
             '| law | notch (f, Q, depth) | gain | lag zero / pole [Hz] | predicted [Hz] | '
             'measured, per pose [Hz] | saturated |', '|---|---|---|---|---|---|---|']
    groups: dict[tuple, list] = {}
    for r in summary['measured']:
        groups.setdefault((r['law'], json.dumps(r['notches'])), []).append(r)
    for (law, _), rows in groups.items():
        r0 = rows[0]
        lines.append(f'| {law} | {r0["notches"] or "none"} | {np.round(r0["gain"], 2).tolist()} '
                     f'| {r0["lag"][0]:g} / {r0["lag"][1]:g} | '
                     f'{[round(v, 2) for v in r0["predicted_hz"]]} | '
                     f'{[st._fmt_bw(r["bw_meas"]) for r in rows]} | '
                     f'{sum(r["saturated_samples"] for r in rows)} |')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    """``haptic_experiment isotropic notch`` (module docstring)."""
    parser = argparse.ArgumentParser(prog='haptic_experiment isotropic notch')
    parser.add_argument('--models', default='results/isotropic/models.yaml',
                        help='models.yaml of an earlier haptic_experiment isotropic run')
    parser.add_argument('--out', default='results/isotropic_notch')
    parser.add_argument('--short', action='store_true',
                        help='the short form (1 s periods, two notches)')
    args = parser.parse_args(argv)
    models = Path(args.models)
    if not models.is_file():
        parser.error(f'{models}: no models file; run haptic_experiment isotropic first')
    cfg = st.StudyConfig.short() if args.short else st.StudyConfig()
    notches = NOTCHES if not args.short else ((30.0, 0.5, 0.3), (45.0, 1.0, 0.5))
    summary = notch_study(Path(args.out), models, cfg, notches)
    print(f'wall {summary["wall_s"]:.0f} s. Report: {Path(args.out) / "report.md"}')
    return 0
