"""Identification and the isotropic bandwidth through the ROS graph (Lee et al. 2004).

``haptic_experiment isotropic graph [--short] [--out DIR] [--no-core]`` runs the two scenarios
of the family in the lockstep graph of nodes (device, force sensor, VE, impedance controller,
torque guard, recorder), every run recorded to a bag, and analyses the bags:

1. ``isotropic_identify``: the VE's ``multisine`` model injects the multisine of eq 9 as
   ``F_e``; the ``open_loop`` controller commands it (``tau = J^T F_e``). Per pose, the two
   experiments' bags give ``F_cmd`` (the controller state's force command), ``F_meas``
   (``/force_sensor/wrench``) and ``X`` (forward kinematics of ``/joint_states``), and
   :func:`hil_bridge.workbench.isotropic_study.identify_records` fits ``Z_H`` and ``Z_T`` exactly
   as the ROS-free route does. The models file is written for the controller.
2. ``isotropic_metric``: the multisine is the desired force of ``isotropic_force`` (the models
   just identified) and ``siso_force``; ``T(jw)`` on ``/force_sensor/wrench`` and on the true
   interaction force of ``/device/ground_truth`` (:func:`metric_records`).
3. ``isotropic_grip_released``: the device's operator lets go of the handle; the device publishes
   it on ``grip`` and the controller's force loops command zero (:func:`grip_graph`): force
   command, torque and tool excursion per law, beside the ROS-free route with and without the
   grip switch.

Unless ``--no-core``, each result is compared with the ROS-free route of the same experiment
(:func:`identify_pose`, :func:`metric_run`): the graph's lockstep order is the core route's
(sample ``k`` read, the torque of stamp ``k`` held over ``[t_k, t_k+1)``), so both must give the
same models and bandwidths.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from haptic_controllers.impedance import ImpedanceParams
from haptic_controllers.isotropic import ImpedanceModel, ModelSchedule, save_models
from haptic_device_sim.arm import ArmModel
from hil_bridge.torque_guard import configured_torque_limits
from hil_bridge.workbench.analysis import load_bag
from hil_bridge.workbench.errors import WorkbenchError
from hil_bridge.workbench.isotropic_study import (
    WEIGHT_CORNER_HZ,
    StudyConfig,
    _errors,
    _fmt_bw,
    _mat_str,
    identify_pose,
    identify_records,
    metric_records,
    metric_run,
    metric_runs,
)
from hil_bridge.workbench.scenario import RunPoint, Scenario, load_scenario, run_points

__all__ = ['GRIP', 'IDENTIFY', 'METRIC', 'bag_record', 'device_overrides', 'grip_graph',
           'identify_graph', 'metric_graph', 'run_records', 'shorten', 'study_config', 'main']

IDENTIFY = 'isotropic_identify'
METRIC = 'isotropic_metric'
GRIP = 'isotropic_grip_released'
TOPICS = ('/virtual_env/wrench', '/force_sensor/wrench', '/joint_states',
          '/device/ground_truth', '/impedance_controller/state')
# DeviceConfig field -> the device node's parameter (the ones the truth and the lags use).
_DEVICE_PARAMS = {
    'viscous_friction': 'friction.viscous', 'coulomb_friction': 'friction.coulomb',
    'm_h': 'operator.m_h', 'b_h': 'operator.b_h', 'k_h': 'operator.k_h',
    'motor_bandwidth_hz': 'motor.bandwidth_hz', 'command_delay_steps': 'command_delay_steps',
    'substeps': 'substeps', 'noise_std_v': 'force_sensor.noise_std_v', 'seed': 'seed',
    'dac_bits': 'motor.dac_bits', 'grip': 'operator.grip',
}


class IsotropicGraphError(WorkbenchError):
    """A scenario of the family or one of its bags does not hold what the analysis needs."""


def device_overrides(params: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """DeviceConfig overrides equal to a run's device node parameters (for the core route)."""
    dev = params['haptic_device']
    out = {k: dev[p] for k, p in _DEVICE_PARAMS.items() if p in dev}
    for k in ('viscous_friction', 'coulomb_friction', 'motor_bandwidth_hz'):
        if k in out:
            out[k] = tuple(float(v) for v in out[k])
    return out


def study_config(scenario: Scenario, point: RunPoint) -> StudyConfig:
    """The study configuration one run of the family stands for (period, lines, transients)."""
    ve = point.params.get('virtual_env', {})
    if ve.get('model') != 'multisine':
        raise IsotropicGraphError(f'{scenario.name}: the VE model must be multisine, got '
                                  f'{ve.get("model")!r}')
    n = int(ve['multisine_period_samples'])
    skip = int((scenario.raw.get('isotropic') or {}).get('skip_periods', 1))
    periods = point.n_samples // n
    if periods <= skip:
        raise IsotropicGraphError(f'{scenario.name} {point.label}: {point.n_samples} samples hold '
                                  f'{periods} period(s) of {n}; need more than the {skip} '
                                  'transient period(s)')
    bins = tuple(int(b) for b in ve['multisine_bins'])
    return StudyConfig(sample_rate=point.sample_rate, period_samples=n, periods=periods, skip=skip,
                       ident_bins=bins, metric_bins=bins,
                       ident_force_n=float(ve['multisine_amplitude']),
                       metric_force_n=float(ve['multisine_amplitude']))


def shorten(scenario: Scenario | str | Path, period_samples: int = 1000, periods: int = 4,
            skip: int = 2, top_bin: int = 30, poses: list | None = None) -> Scenario:
    """A shorter form of a scenario of the family: period, periods, transients, lines, poses.

    The default is the study's short form (1 s periods, 4 of them, 2 discarded, lines to
    14.5 Hz); ``poses`` keeps only the runs at those poses.
    """
    sc = copy.deepcopy(scenario if isinstance(scenario, Scenario) else load_scenario(scenario))
    ve = sc.params.setdefault('virtual_env', {})
    ve['multisine_period_samples'] = int(period_samples)
    ve['multisine_bins'] = list(range(1, int(top_bin), 2))
    sc.operator['hold_s'] = int(period_samples) * int(periods) / sc.sample_rate
    sc.settle_s = int(period_samples) * int(skip) / sc.sample_rate
    sc.raw = dict(sc.raw, isotropic={**(sc.raw.get('isotropic') or {}), 'skip_periods': skip})
    if poses is not None:
        keep = [tuple(float(v) for v in p) for p in poses]
        sc.sweep = [e for e in sc.sweep if tuple(float(v) for v in e['pose']) in keep]
        if not sc.sweep:
            raise IsotropicGraphError(f'{sc.name}: no run at the poses {keep}')
    return sc


def bag_record(bag: Path, params: dict[str, dict[str, Any]], arm: ArmModel | None = None
               ) -> dict[str, np.ndarray]:
    """One run's samples from its bag, from the multisine's first sample on.

    Keys as :func:`identify_records` and :func:`metric_records` read them: ``f_d`` and
    ``f_cmd`` (``/virtual_env/wrench`` and the controller state's force command), ``f_meas``,
    ``f_true``, ``x`` (forward kinematics of ``/joint_states``), ``x_true``, ``tau`` (the
    controller's computed torque) and ``saturated`` (samples beyond the torque guard's limits).

    Raises:
        IsotropicGraphError: a topic missing, or samples missing inside the run.
    """
    arm = arm or ArmModel()
    rec = load_bag(bag, TOPICS)
    for topic in TOPICS:
        if not rec.counts.get(topic):
            raise IsotropicGraphError(f'{bag}: no {topic} recorded')
    ve, sensor = rec['/virtual_env/wrench'], rec['/force_sensor/wrench']
    joints, truth = rec['/joint_states'], rec['/device/ground_truth']
    state = rec['/impedance_controller/state']
    common = ve['stamp']
    for topic in (sensor, joints, truth, state):
        common = np.intersect1d(common, topic['stamp'])
    # The multisine counts samples from the VE's first one: every sample from there on is needed.
    start = int(np.searchsorted(common, ve['stamp'][0]))
    common = common[start:]
    steps = np.diff(common)
    if len(common) < 2 or common[0] != ve['stamp'][0] or np.any(steps != steps[0]):
        raise IsotropicGraphError(f'{bag}: samples missing (the analysis needs every sample from '
                                  'the multisine\'s first one)')

    def at(topic: dict, key: str) -> np.ndarray:
        return np.asarray(topic[key], dtype=float)[np.searchsorted(topic['stamp'], common)]

    q = at(joints, 'position')[:, :2]
    tau = at(state, 'torque_computed')[:, :2]
    limits = np.asarray(configured_torque_limits(params['torque_guard']), dtype=float)
    return {
        'f_d': at(ve, 'wrench.force')[:, :2],
        'f_cmd': at(state, 'force_command')[:, :2],
        'f_meas': at(sensor, 'wrench.force')[:, :2],
        'f_true': at(truth, 'interaction_force')[:, :2],
        'x_true': at(truth, 'tool_position')[:, :2],
        'x': np.array([arm.forward_kinematics(qk) for qk in q]),
        'tau': tau,
        'saturated': np.array(int(np.sum(np.any(np.abs(tau) > limits, axis=1)))),
    }


def run_records(scenario: Scenario, out: Path, form: str = 'full', run: bool = True
                ) -> list[tuple]:
    """Run every point of ``scenario`` in lockstep, recorded: (point, bag record, node params).

    ``run=False`` reads the bags an earlier run left in ``out`` (the analysis only).
    """
    from hil_bridge.workbench.experiment import _slug, graph_params, run_scenario

    if run:
        run_scenario(scenario, out, form=form, progress=False, plots=False)
    points = run_points(scenario, form=form)
    arm = ArmModel()
    rows = []
    for i, point in enumerate(points):
        params = graph_params(point)
        bag = Path(out) / 'bags' / _slug(f'{i:02d}_{point.label}')
        rows.append((point, bag_record(bag, params, arm), params))
    return rows


def _pairs(rows, key: str) -> dict[tuple, list]:
    """Runs grouped by ``key`` (``pose`` or ``law``) with their two experiments in order."""
    groups: dict[tuple, dict[int, tuple]] = {}
    for point, rec, params in rows:
        g = point.extra.get(key)
        if g is None or 'experiment' not in point.extra:
            raise IsotropicGraphError(f'{point.label}: a run of the family names its {key} and '
                                      'its experiment (0 or 1)')
        gk = tuple(g) if isinstance(g, list) else (g, tuple(point.extra['pose']))
        groups.setdefault(gk, {})[int(point.extra['experiment'])] = (point, rec, params)
    out = {}
    for gk, runs in groups.items():
        if sorted(runs) != [0, 1]:
            raise IsotropicGraphError(f'{key} {gk}: needs experiments 0 and 1, got {sorted(runs)}')
        out[gk] = [runs[0], runs[1]]
    return out


def _filter(params: dict) -> tuple[int, float]:
    fs = params['force_sensor']
    return int(fs.get('filter_order', 2)), float(fs.get('cutoff_hz', 20.0))


def _core_check(point: RunPoint, corner_hz: float) -> None:
    ve = point.params['virtual_env']
    if float(ve.get('multisine_corner_hz', 0.0)) != corner_hz:
        raise IsotropicGraphError(
            f'{point.label}: the ROS-free route uses amplitudes with a corner of {corner_hz:g} '
            f'Hz; the run has multisine_corner_hz {ve.get("multisine_corner_hz")} '
            '(use --no-core)')


def identify_graph(out: Path, form: str = 'full', scenario: Scenario | str | Path = IDENTIFY,
                   core: bool = True, log=print, run: bool = True) -> dict[str, Any]:
    """Identification through the graph (module docstring, step 1); writes ``models.yaml``.

    ``run=False``: from the bags of an earlier run in ``out``.
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    rows = run_records(sc, Path(out) / 'identify', form, run)
    results = []
    for pose, pair in _pairs(rows, 'pose').items():
        point, _, params = pair[0]
        cfg = study_config(sc, point)
        fo, fc = _filter(params)
        if fc != 20.0 and fo:
            raise IsotropicGraphError('the identification divides out the 20 Hz filter only')
        device = device_overrides(params)
        r = identify_records(pose, [rec for _, rec, _ in pair], cfg, fo, device)
        row = {'pose': list(pose), 'graph': r}
        if core:
            _core_check(point, 4.0)
            ve = point.params['virtual_env']
            row['core'] = identify_pose(pose, cfg, fo, device, seed=int(ve['multisine_seed']))
            row['difference'] = _model_difference(r, row['core'])
        results.append(row)
        e_t = _errors(r['total'], r['truth']['total'])
        e_h = _errors(r['hand'], r['truth']['hand'])
        log(f'graph identify q={np.round(pose, 3).tolist()}: Z_T err M {e_t["M"]:.2f} % B '
            f'{e_t["B"]:.1f} % K {e_t["K"]:.2f} %, Z_H err M {e_h["M"]:.2f} % B {e_h["B"]:.1f} % '
            f'K {e_h["K"]:.2f} %' + (f'; graph vs core: FRF {row["difference"]["frf"]:.2e}, '
                                      f'models {row["difference"]["models"]:.2e} (relative)'
                                      if core else ''))
    hand = ImpedanceModel(*(np.mean([getattr(r['graph']['hand'], k) for r in results], axis=0)
                            for k in 'MBK'))
    totals = [ImpedanceModel(r['graph']['total'].M, r['graph']['total'].B, r['graph']['total'].K)
              for r in results]
    path = save_models(Path(out) / 'models.yaml',
                       ModelSchedule([r['pose'] for r in results], totals, hand),
                       float(rows[0][0].sample_rate),
                       extra={'weight_corner_hz': WEIGHT_CORNER_HZ,
                              'source': 'haptic_experiment isotropic graph'})
    return {'rows': results, 'models_file': str(path)}


def _model_difference(a: dict, b: dict) -> dict[str, float]:
    """Largest relative differences of the FRFs and of the fitted matrices, graph vs core."""
    frf = max(float(np.max(np.abs(a[k] - b[k]) / np.maximum(np.abs(b[k]), 1e-12)))
              for k in ('Z_H', 'Z_T'))
    models = 0.0
    for kind in ('hand', 'total'):
        for name in 'MBK':
            x, y = getattr(a[kind], name), getattr(b[kind], name)
            scale = np.sqrt(np.outer(np.abs(np.diag(y)), np.abs(np.diag(y))))
            models = max(models, float(np.max(np.abs(x - y) / scale)))
    return {'frf': frf, 'models': models}


def _impedance_params(values: dict[str, Any]) -> ImpedanceParams:
    names = {f.name for f in dataclasses.fields(ImpedanceParams)}
    kw = {k: (np.asarray(v, dtype=float) if isinstance(v, list) else v)
          for k, v in values.items() if k in names}
    return ImpedanceParams(**kw)


def metric_graph(out: Path, models_file: str | Path | None, form: str = 'full',
                 scenario: Scenario | str | Path = METRIC, core: bool = True, log=print,
                 run: bool = True) -> dict[str, Any]:
    """The isotropic bandwidth through the graph (module docstring, step 2).

    ``models_file``: the models the MIMO loop loads (None: the scenario's own).
    """
    sc = copy.deepcopy(scenario) if isinstance(scenario, Scenario) else load_scenario(scenario)
    if models_file is not None:
        sc.params.setdefault('impedance_controller', {})['isotropic_model_file'] = str(
            Path(models_file).resolve())
    rows = run_records(sc, Path(out) / 'metric', form, run)
    results = []
    for (law, pose), pair in _pairs(rows, 'law').items():
        point, _, params = pair[0]
        cfg = study_config(sc, point)
        r = metric_records([rec for _, rec, _ in pair], cfg)
        row = {'law': law, 'pose': list(pose), 'graph': r}
        if core:
            _core_check(point, 0.0)
            fo, fc = _filter(params)
            ve = point.params['virtual_env']
            law_params = _impedance_params(params['impedance_controller'])
            c = metric_run(pose, law_params, cfg, fo, device_overrides(params),
                           seed=int(ve['multisine_seed']), cutoff_hz=fc)
            row['core'] = c
            row['difference'] = float(max(
                np.max(np.abs(r[k] - c[k]) / np.maximum(np.abs(c[k]), 1e-12))
                for k in ('T_meas', 'T_true')))
        results.append(row)
        log(f'graph metric {law} q={np.round(pose, 3).tolist()}: bandwidth measured '
            f'{_fmt_bw(r["bw_meas"])} / true {_fmt_bw(r["bw_true"])} Hz, saturated '
            f'{r["saturated_samples"]}' + (
                f'; core {_fmt_bw(row["core"]["bw_meas"])} / {_fmt_bw(row["core"]["bw_true"])} Hz,'
                f' T graph vs core {row["difference"]:.2e} (relative)' if core else ''))
    return {'rows': results}


def _grip_figures(rec: dict) -> dict[str, Any]:
    """Force command peak [N], torque peak [N m], tool excursion [m], saturated samples."""
    return {'force_command_peak_n': float(np.max(np.linalg.norm(rec['f_cmd'], axis=1))),
            'torque_peak': np.max(np.abs(rec['tau']), axis=0).tolist(),
            'excursion_m': float(np.max(np.linalg.norm(rec['x_true'] - rec['x_true'][0],
                                                       axis=1))),
            'saturated_samples': int(rec['saturated'])}


def grip_graph(out: Path, models_file: str | Path | None, form: str = 'full',
               scenario: Scenario | str | Path = GRIP, core: bool = True, log=print,
               run: bool = True) -> dict[str, Any]:
    """The force loops with the grip released, through the graph (module docstring, step 3).

    Per run: the force command peak, torque peak, tool excursion and saturated samples of the
    graph; unless ``core`` is False also the ROS-free route's with the grip switch (the same
    samples: ``difference`` is the largest absolute difference of the force command and the
    torque) and without it (what the loop does when nothing tells it the hand is gone).
    """
    sc = copy.deepcopy(scenario) if isinstance(scenario, Scenario) else load_scenario(scenario)
    if models_file is not None:
        sc.params.setdefault('impedance_controller', {})['isotropic_model_file'] = str(
            Path(models_file).resolve())
    rows = run_records(sc, Path(out) / 'grip', form, run)
    results = []
    for point, rec, params in rows:
        law, pose = point.extra.get('law'), point.extra.get('pose')
        if law is None or pose is None:
            raise IsotropicGraphError(f'{point.label}: a run of {sc.name} names its law and pose')
        device = device_overrides(params)
        if device.get('grip', True):
            raise IsotropicGraphError(f'{point.label}: the device grips (operator.grip true); '
                                      f'{sc.name} releases the handle')
        row = {'law': law, 'pose': list(pose), 'graph': _grip_figures(rec)}
        if core:
            cfg = study_config(sc, point)
            fo, fc = _filter(params)
            ve = point.params['virtual_env']
            law_params = _impedance_params(params['impedance_controller'])
            direction = [float(v) for v in ve.get('multisine_direction', [1.0, 1.0])]
            if direction not in ([1.0, 1.0], [1.0, -1.0]):
                raise IsotropicGraphError(f'{point.label}: direction {direction} is not a column '
                                          'of the study\'s direction matrix (use --no-core)')
            exp = (0 if direction == [1.0, 1.0] else 1,)
            n = len(rec['f_cmd'])
            switch, = metric_runs(pose, law_params, cfg, fo, device, int(ve['multisine_seed']),
                                  fc, grip_switch=True, experiments=exp)
            free, = metric_runs(pose, law_params, cfg, fo, device, int(ve['multisine_seed']),
                                fc, grip_switch=False, experiments=exp)
            m = min(n, len(switch['f_cmd']))
            row['core_switch'] = _grip_figures(switch)
            row['core_no_switch'] = _grip_figures(free)
            row['difference'] = float(max(np.max(np.abs(rec[k][:m] - switch[k][:m]))
                                          for k in ('f_cmd', 'tau')))
        results.append(row)
        g = row['graph']
        log(f'graph grip released {law} q={np.round(pose, 3).tolist()}: force command peak '
            f'{g["force_command_peak_n"]:.1f} N, torque peak '
            f'{np.round(g["torque_peak"], 2).tolist()} N m, excursion '
            f'{g["excursion_m"] * 1000:.1f} mm, saturated {g["saturated_samples"]}' + (
                f'; core without the switch: {row["core_no_switch"]["force_command_peak_n"]:.1f}'
                f' N, {row["core_no_switch"]["excursion_m"] * 1000:.1f} mm; graph vs core with '
                f'it {row["difference"]:.1e}' if core else ''))
    return {'rows': results}


def _grip_lines(grip: dict) -> list[str]:
    lines = ['', '## Grip released (the device publishes it on `grip`)', '',
              '| law | pose | force command peak [N] | torque peak [N m] | excursion [mm] | '
              'saturated | ROS-free without the switch: force command peak [N], excursion '
              '[mm] | graph vs ROS-free with it |', '|---|---|---|---|---|---|---|---|']
    for row in grip['rows']:
        g, c = row['graph'], row.get('core_no_switch')
        lines.append(
            f'| {row["law"]} | {np.round(row["pose"], 3).tolist()} | '
            f'{g["force_command_peak_n"]:.1f} | {np.round(g["torque_peak"], 2).tolist()} | '
            f'{g["excursion_m"] * 1000:.1f} | {g["saturated_samples"]} | ' + (
                f'{c["force_command_peak_n"]:.1f}, {c["excursion_m"] * 1000:.1f} | '
                f'{row["difference"]:.1e}' if c else '- | -') + ' |')
    return lines


def _report(ident: dict, metric: dict, wall: float, grip: dict | None = None) -> str:
    lines = ['# Isotropic force control through the ROS graph (Lee et al. 2004)', '',
             f'Wall time {wall:.0f} s. Scenarios `{IDENTIFY}` and `{METRIC}`, lockstep, recorded.',
             '', '## Identified models (graph route) against the truth and the ROS-free route', '',
             '| pose | M_T | B_T | K_T | M_H | B_H | K_H | graph vs core: FRF, models |',
             '|---|---|---|---|---|---|---|---|']
    for row in ident['rows']:
        r = row['graph']
        e_t, e_h = _errors(r['total'], r['truth']['total']), _errors(r['hand'], r['truth']['hand'])
        d = row.get('difference')
        lines.append(f'| {np.round(row["pose"], 3).tolist()} | ' + ' | '.join(
            f'{e[n]:.2f} %' for e in (e_t, e_h) for n in 'MBK') + ' | ' + (
            f'{d["frf"]:.1e}, {d["models"]:.1e}' if d else '-') + ' |')
    for row in ident['rows']:
        r = row['graph']
        lines += ['', f'q = {np.round(row["pose"], 4).tolist()}: M_T {_mat_str(r["total"].M)}, '
                  f'B_T {_mat_str(r["total"].B)}, K_T {_mat_str(r["total"].K)}; M_H '
                  f'{_mat_str(r["hand"].M)}, B_H {_mat_str(r["hand"].B)}, K_H '
                  f'{_mat_str(r["hand"].K)}']
    lines += ['', f'Models file: `{ident["models_file"]}`', '',
              '## Isotropic bandwidth [Hz] (measured / true force)', '',
              '| law | pose | graph | ROS-free | T graph vs core | saturated samples |',
              '|---|---|---|---|---|---|']
    for row in metric['rows']:
        r, c = row['graph'], row.get('core')
        lines.append(f'| {row["law"]} | {np.round(row["pose"], 3).tolist()} | '
                     f'{_fmt_bw(r["bw_meas"])} / {_fmt_bw(r["bw_true"])} | ' + (
                         f'{_fmt_bw(c["bw_meas"])} / {_fmt_bw(c["bw_true"])} | '
                         f'{row["difference"]:.1e}' if c else '- | -') +
                     f' | {r["saturated_samples"]} |')
    if grip is not None:
        lines += _grip_lines(grip)
    return '\n'.join(lines) + '\n'


def _summary(ident: dict, metric: dict, grip: dict | None = None) -> dict[str, Any]:
    def model(m):
        return {k: np.asarray(getattr(m, k)).tolist() for k in 'MBK'}

    return {
        'identification': [{'pose': r['pose'], 'hand': model(r['graph']['hand']),
                            'total': model(r['graph']['total']),
                            'difference': r.get('difference')} for r in ident['rows']],
        'models_file': ident['models_file'],
        'metric': [{'law': r['law'], 'pose': r['pose'], 'bw_meas': r['graph']['bw_meas'],
                    'bw_true': r['graph']['bw_true'],
                    'saturated_samples': r['graph']['saturated_samples'],
                    'core_bw_meas': (r.get('core') or {}).get('bw_meas'),
                    'core_bw_true': (r.get('core') or {}).get('bw_true'),
                    'difference': r.get('difference')} for r in metric['rows']],
        'grip_released': (grip or {}).get('rows', []),
    }


def main(argv: list[str] | None = None) -> int:
    """``haptic_experiment isotropic graph`` (module docstring)."""
    parser = argparse.ArgumentParser(prog='haptic_experiment isotropic graph')
    parser.add_argument('--short', action='store_true',
                        help='1 s periods, 4 of them, lines to 14.5 Hz, the centre pose only')
    parser.add_argument('--out', default='results/isotropic_graph')
    parser.add_argument('--no-core', action='store_true',
                        help='leave out the comparison with the ROS-free route')
    parser.add_argument('--no-grip', action='store_true',
                        help=f'leave out the grip-released runs ({GRIP})')
    parser.add_argument('--only-grip', action='store_true',
                        help='only the grip-released runs, with the models of an earlier run '
                        'in --out (or the shipped ones)')
    parser.add_argument('--analyse', choices=('identify', 'all'), default=None,
                        help="read the bags an earlier run left in --out instead of running: "
                        "'identify' reruns the metric only, 'all' runs nothing")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    if args.short:  # the study's short form, at the centre pose
        centre = [[0.0, 1.5707963267948966]]
        ident_sc, metric_sc = shorten(IDENTIFY, poses=centre), shorten(METRIC, poses=centre)
        grip_sc = shorten(GRIP, poses=centre)
    else:
        ident_sc, metric_sc = load_scenario(IDENTIFY), load_scenario(METRIC)
        grip_sc = load_scenario(GRIP)
    if args.only_grip:
        models = out / 'models.yaml'
        grip = grip_graph(out, models if models.is_file() else None, 'full', grip_sc,
                          core=not args.no_core, run=args.analyse != 'all')
        wall = time.monotonic() - t0
        text = '\n'.join(['# Force loops with the grip released, through the ROS graph', '',
                          f'Wall time {wall:.0f} s. Scenario `{GRIP}`; models: '
                          f'{models if models.is_file() else "the shipped ones"}.']
                         + _grip_lines(grip)) + '\n'
        (out / 'grip_report.md').write_text(text)
        (out / 'grip_metrics.json').write_text(json.dumps(grip['rows'], indent=2))
        print(f'wall {wall:.0f} s. Report: {out / "grip_report.md"}')
        return 0
    ident = identify_graph(out, 'full', ident_sc, core=not args.no_core,
                           run=args.analyse is None)
    metric = metric_graph(out, ident['models_file'], 'full', metric_sc, core=not args.no_core,
                          run=args.analyse != 'all')
    grip = None
    if not args.no_grip:
        grip = grip_graph(out, ident['models_file'], 'full', grip_sc, core=not args.no_core,
                          run=args.analyse != 'all')
    wall = time.monotonic() - t0
    (out / 'report.md').write_text(_report(ident, metric, wall, grip))
    (out / 'metrics.json').write_text(json.dumps(_summary(ident, metric, grip), indent=2))
    print(f'wall {wall:.0f} s. Report: {out / "report.md"}')
    return 0
