"""Stability maps: Z-width of the impedance laws, ez-width of the admittance law.

``haptic_experiment map MAP [--short|--demo] [--out DIR] [--workers N] [--dask ADDRESS]`` runs a
map scenario (shipped ones in ``share/hil_bridge/maps/``) over its grid, once per condition:

* ``kind: wall`` (Bouri 2024, K-B plot; Colgate and Brown 1994): the virtual wall along
  ``normal`` through the start pose, wall stiffness ``K`` x wall damping ``B``; the tool starts in
  static equilibrium ``push_n / K`` deep in the wall, pushed in by an operator force of
  ``push_n`` newtons (``/operator/wrench``, so that contact is kept, also with the hand released)
  and kicked by an initial velocity ``v0`` into it. Signal: the signed penetration.
* ``kind: admittance`` (Keemink et al. 2018, ez-width): the hand's ``k_h`` x ``b_h`` at the
  scenario's ``m_h``, no wall; the tool is kicked along ``direction`` by ``v0``. Signal: the tool
  position along ``direction``.

Every point is a lockstep run of the whole graph (device, force sensor, virtual environment, the
controller, torque guard) in its own :func:`haptic_common.isolation.isolated_context`, without
a recorder: the device's ground truth is probed (:meth:`LockstepGraph.probe`) and the run is
classified by :func:`hil_bridge.workbench.stability.classify_run`. Points run on a local process
pool (``--workers``, default: the cores) or on a Dask cluster (``--dask tcp://host:8786``); each
result is appended to ``points.jsonl`` under a key of everything that defines the run, so a map
that is extended or resumed computes only the points it has not seen.

Per condition the analytic boundaries of :mod:`hil_bridge.workbench.boundaries` are computed for
the same device (the arm's ``Lambda(q)`` and joint friction along the normal, the hand, the sample
rate, the delay, the motor lag, the velocity filter) and drawn on the map; the output folder holds
``map_<condition>.png``, ``points.csv``, ``map.json`` and ``report.md`` (Z-width figures and the
agreement of the simulated classes with each boundary).

Usage::

    from hil_bridge.workbench.maps import load_map, run_map
    summary = run_map(load_map('zwidth_open_loop'), 'results/zwidth', form='short')
"""

from __future__ import annotations

import copy
import csv
import hashlib
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hil_bridge.torque_guard import configured_torque_limits
from hil_bridge.workbench.scenario import (
    ScenarioError,
    check_node_params,
    merge_node_params,
    read_scenario_file,
    shipped_dir,
)

__all__ = [
    'KINDS',
    'MapScenario',
    'list_maps',
    'load_map',
    'map_dir',
    'map_tasks',
    'run_map',
    'run_map_point',
    'run_tasks',
]

KINDS = ('wall', 'admittance')
FORMS = ('full', 'short', 'demo', 'custom')
# Wall time a point's graph may take to match [s] and to run [s per simulated s].
MATCH_TIMEOUT_S = 30.0
RUN_TIMEOUT_FACTOR = 60.0
# Samples per LockstepGraph.run() call.
CHUNK_SAMPLES = 500
# Fine grid of the analytic boundaries drawn on the maps [points per axis].
FINE_POINTS = 160
# Colours of the classes in the maps.
CLASS_COLOURS = {'stable': '#2ca02c', 'limit_cycle': '#ff7f0e', 'unstable': '#d62728'}
# Wall-clock wait of the lockstep device for a command in map runs [s].
COMMAND_TIMEOUT_S = 60.0
# Bisection runs refining the simulated largest stable K of the first grid row (B = 0).
DEFAULT_REFINE = 4
# A map runs without the recorder: its points are analysed from probes, not bags.
MAP_EXCLUDED = ('recorder',)


@dataclass
class MapScenario:
    """A validated map scenario file (module docstring)."""

    name: str
    title: str
    reference: str
    kind: str
    controller: str
    sample_rate: float
    duration: float
    settle_s: float
    params: dict[str, dict[str, Any]]
    excitation: dict[str, Any]
    grid: dict[str, dict[str, Any]]
    conditions: list[dict[str, Any]]
    forms: dict[str, dict[str, Any]] = field(default_factory=dict)
    classify: dict[str, float] = field(default_factory=dict)
    refine: int = DEFAULT_REFINE
    path: Path | None = None

    @property
    def axes(self) -> tuple[str, str]:
        """Names of the grid's x and y parameters."""
        return self.grid['x']['param'], self.grid['y']['param']


def map_dir() -> Path:
    """Shipped map scenarios: ``share/hil_bridge/maps`` or the package sources."""
    return shipped_dir('maps')


def list_maps() -> list[Path]:
    """Paths of the shipped map scenarios, sorted by name."""
    return sorted(map_dir().glob('*.yaml'))


_AXES = {'wall': ('K', 'B'), 'admittance': ('k_h', 'b_h')}


def _axis_values(spec: dict[str, Any], where: str) -> np.ndarray:
    if 'values' in spec:
        values = np.asarray(spec['values'], dtype=float)
    else:
        try:
            lo, hi, n = float(spec['min']), float(spec['max']), int(spec['n'])
        except (KeyError, TypeError, ValueError) as exc:
            raise ScenarioError(f'{where}: a grid axis needs values or min, max, n') from exc
        if n < 1 or hi < lo:
            raise ScenarioError(f'{where}: grid axis needs n >= 1 and max >= min')
        scale = spec.get('scale', 'linear')
        if scale == 'log':
            if lo <= 0.0:
                raise ScenarioError(f'{where}: a log axis needs min > 0')
            values = np.geomspace(lo, hi, n)
        elif scale == 'linear':
            values = np.linspace(lo, hi, n)
        else:
            raise ScenarioError(f"{where}: scale must be 'log' or 'linear', got {scale!r}")
    if values.ndim != 1 or values.size == 0 or np.any(values < 0) or not np.all(
            np.isfinite(values)):
        raise ScenarioError(f'{where}: grid values must be finite and >= 0')
    return values


def load_map(path_or_name: str | Path) -> MapScenario:
    """Read and validate a map scenario by path or shipped name (``zwidth_open_loop``)."""
    path, data = read_scenario_file(path_or_name, map_dir(), 'map')
    where = str(path)
    kind = data.get('kind')
    if kind not in KINDS:
        raise ScenarioError(f'{where}: kind must be one of {KINDS}, got {kind!r}')
    controller = data.get('controller', 'impedance' if kind == 'wall' else 'admittance')
    if controller not in ('impedance', 'admittance'):
        raise ScenarioError(f'{where}: controller must be impedance or admittance')
    grid = data.get('grid') or {}
    for axis, name in zip(('x', 'y'), _AXES[kind], strict=True):
        spec = grid.get(axis)
        if not isinstance(spec, dict):
            raise ScenarioError(f'{where}: grid.{axis} missing')
        spec['param'] = spec.get('param', name)
        if spec['param'] != name:
            raise ScenarioError(f'{where}: grid.{axis} of a {kind} map is {name}')
        _axis_values(spec, f'{where} grid.{axis}')
    rate = float(data.get('sample_rate', 1000.0))
    duration = float(data.get('duration', 1.5))
    if not 50.0 <= rate <= 10000.0 or not duration > 0.0:
        raise ScenarioError(f'{where}: sample_rate in [50, 10000] Hz and duration > 0 s')
    conditions = data.get('conditions') or [{'label': 'default'}]
    for i, c in enumerate(conditions):
        if not isinstance(c, dict) or 'label' not in c:
            raise ScenarioError(f'{where}: conditions[{i}] needs a label')
        check_node_params(c.get('params'), f'{where} conditions[{i}]', MAP_EXCLUDED)
    exc = dict(data.get('excitation') or {})
    exc.setdefault('v0', 0.02)
    if kind == 'wall':
        exc.setdefault('normal', [-1.0, 0.0])
        exc.setdefault('push_n', 10.0)
    else:
        exc.setdefault('direction', [0.0, 1.0])
    forms = {f: dict(data.get(f) or {}) for f in ('short', 'demo')}
    return MapScenario(
        name=str(data.get('name', path.stem)), title=str(data.get('title', path.stem)),
        reference=str(data.get('reference', '')), kind=kind, controller=controller,
        sample_rate=rate, duration=duration, settle_s=float(data.get('settle_s', 0.05)),
        params=check_node_params(data.get('params'), where, MAP_EXCLUDED), excitation=exc,
        grid=grid,
        conditions=conditions, forms=forms, classify=dict(data.get('classify') or {}),
        refine=int(data.get('refine', DEFAULT_REFINE)), path=path,
    )


# --- tasks ----------------------------------------------------------------------------------


def _form(sc: MapScenario, form: str) -> dict[str, Any]:
    if form not in FORMS:
        raise ScenarioError(f'form must be one of {FORMS}, got {form!r}')
    return sc.forms.get(form, {}) if form != 'full' else {}


def custom_form(sc: MapScenario, base: str = 'full', grid: str | None = None,
                conditions: str | None = None) -> str:
    """Register the form ``custom``: ``base`` with another grid and/or conditions."""
    f = dict(_form(sc, base))
    if grid:
        try:
            nx, ny = (int(v) for v in grid.lower().split('x'))
        except ValueError as exc:
            raise ScenarioError(f"--grid must be NXxNY, e.g. 20x15, got {grid!r}") from exc
        if nx < 1 or ny < 1:
            raise ScenarioError(f'--grid needs at least 1 x 1, got {grid!r}')
        f['x'], f['y'] = nx, ny
    if conditions:
        try:
            f['conditions'] = [int(v) for v in conditions.split(',')]
        except ValueError as exc:
            raise ScenarioError(f'--conditions must be indices like 0,3, got {conditions!r}') \
                from exc
        bad = [i for i in f['conditions'] if not 0 <= i < len(sc.conditions)]
        if bad:
            raise ScenarioError(f'--conditions: {bad} not in 0..{len(sc.conditions) - 1}')
    sc.forms['custom'] = f
    return 'custom'


def grid_values(sc: MapScenario, form: str = 'full') -> tuple[np.ndarray, np.ndarray]:
    """The x and y values of the map's grid in a form (``short:``/``demo:`` may set x, y: n)."""
    f = _form(sc, form)
    out = []
    for axis in ('x', 'y'):
        spec = dict(sc.grid[axis])
        if axis in f:
            spec.pop('values', None)
            spec['n'] = int(f[axis])
        out.append(_axis_values(spec, f'{sc.name} grid.{axis}'))
    return out[0], out[1]


def condition_list(sc: MapScenario, form: str = 'full') -> list[tuple[int, dict[str, Any]]]:
    """``(index, condition)`` of the form (``conditions: [0, 2]`` in a form picks some)."""
    f = _form(sc, form)
    picks = f.get('conditions')
    indices = range(len(sc.conditions)) if picks is None else [int(i) % len(sc.conditions)
                                                                for i in picks]
    return [(i, sc.conditions[i]) for i in dict.fromkeys(indices)]


def condition_setup(sc: MapScenario, condition: dict[str, Any], form: str = 'full'
                    ) -> dict[str, Any]:
    """Sample rate, duration and node parameters of a condition (without the grid's values)."""
    from hil_bridge.loop_nodes import shipped_params

    f = _form(sc, form)
    rate = float(condition.get('sample_rate', sc.sample_rate))
    duration = float(f.get('duration', condition.get('duration', sc.duration)))
    params = merge_node_params(sc.params, check_node_params(condition.get('params'), sc.name,
                                                        MAP_EXCLUDED))
    nodes = ['haptic_device', 'force_sensor', 'virtual_env', f'{sc.controller}_controller',
             'torque_guard']
    full: dict[str, dict[str, Any]] = {}
    for node in nodes:
        values = shipped_params(node)
        values.update(params.get(node, {}))
        values['sample_rate'] = rate
        if node != 'haptic_device':
            values['use_sim_time'] = True
        full[node] = values
    device = full['haptic_device']
    device['autostart'] = False
    device['clock_mode'] = 'lockstep'
    # A loaded machine must not turn a late command into a missed one (zero torque for a
    # sample): lockstep waits, however long the sample takes.
    device['command_timeout'] = COMMAND_TIMEOUT_S
    return {'sample_rate': rate, 'duration': duration, 'params': full,
            'settle_s': float(condition.get('settle_s', sc.settle_s))}


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def point_task(sc: MapScenario, setup: dict[str, Any], x: float, y: float) -> dict[str, Any]:
    """Everything one map point needs (picklable, JSON-able), its key included."""
    from haptic_device_sim.arm import ArmModel

    params = copy.deepcopy(setup['params'])
    device = params['haptic_device']
    arm = ArmModel()
    q0 = np.asarray(device['initial_position'], dtype=float)
    x0 = arm.forward_kinematics(q0)
    jinv = np.linalg.inv(arm.jacobian(q0))
    exc = sc.excitation
    v0 = float(exc['v0'])
    push = np.zeros(2)
    if sc.kind == 'wall':
        n = np.asarray(exc['normal'], dtype=float)
        n = n / np.linalg.norm(n)
        K, B = float(x), float(y)
        depth = float(exc['push_n']) / K if K > 0 else 0.0
        wall_position = (x0 + depth * n).tolist()
        ve = params['virtual_env']
        ve.update({'model': 'wall', 'wall_K': K, 'wall_B': B, 'wall_position': wall_position,
                   'wall_normal': n.tolist()})
        push = -float(exc['push_n']) * n
        direction = -n
        signal = {'kind': 'penetration', 'wall_position': wall_position, 'normal': n.tolist()}
    else:
        direction = np.asarray(exc['direction'], dtype=float)
        direction = direction / np.linalg.norm(direction)
        device['operator.k_h'] = float(x)
        device['operator.b_h'] = float(y)
        device['operator.grip'] = True
        signal = {'kind': 'position', 'origin': x0.tolist(), 'direction': direction.tolist()}
    device['initial_velocity'] = (jinv @ (v0 * direction)).tolist()
    task = {
        'kind': sc.kind, 'x': float(x), 'y': float(y),
        'sample_rate': setup['sample_rate'], 'n_samples': int(round(setup['duration']
                                                                   * setup['sample_rate'])),
        'settle_s': setup['settle_s'], 'params': _plain(params), 'push': push.tolist(),
        'signal': signal, 'classify': dict(sc.classify),
        'torque_limits': list(configured_torque_limits(params['torque_guard'])),
    }
    # The key: what defines the run's result (not how long lockstep may wait for a command).
    keyed = _plain(task)
    keyed['params']['haptic_device'].pop('command_timeout', None)
    task['key'] = hashlib.sha1(json.dumps(keyed, sort_keys=True).encode()).hexdigest()
    return task


def map_tasks(sc: MapScenario, form: str = 'full') -> list[dict[str, Any]]:
    """The tasks of every grid point of every condition of the form."""
    xs, ys = grid_values(sc, form)
    tasks = []
    for ci, cond in condition_list(sc, form):
        setup = condition_setup(sc, cond, form)
        for iy, y in enumerate(ys):
            for ix, x in enumerate(xs):
                t = point_task(sc, setup, x, y)
                t.update({'condition': ci, 'label': cond['label'], 'ix': ix, 'iy': iy})
                tasks.append(t)
    return tasks


# --- one point ------------------------------------------------------------------------------


def _signal(task: dict[str, Any], pos: np.ndarray) -> np.ndarray:
    from hil_bridge.workbench.stability import penetration

    sig = task['signal']
    if sig['kind'] == 'penetration':
        return penetration(pos, sig['wall_position'], sig['normal'])
    return (pos - np.asarray(sig['origin'])[None, :]) @ np.asarray(sig['direction'])


def run_map_point(task: dict[str, Any]) -> dict[str, Any]:
    """Run one map point as an isolated in-process lockstep graph and classify it.

    Returns the task's identity (key, condition, x, y) with the classification's figures and
    the run's wall time; a graph that fails gives class ``error`` with the reason.
    """
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from haptic_msgs.msg import DeviceGroundTruth

    from haptic_common.isolation import isolated_context
    from haptic_common.lockstep import LockstepGraph
    from hil_bridge.loop_nodes import node_classes
    from hil_bridge.workbench.experiment import _overrides
    from hil_bridge.workbench.stability import StabilityError, classify_run, saturation_samples_of

    wall0 = time.monotonic()
    ident = {k: task[k] for k in ('key', 'condition', 'label', 'ix', 'iy', 'x', 'y')
             if k in task}
    classes = node_classes()
    nodes = []
    for name in (*task['params'], 'map_operator', 'lockstep_probe'):
        # The nodes' start-up messages would flood a sweep's progress line.
        rclpy.logging.set_logger_level(name, rclpy.logging.LoggingSeverity.WARN)
    try:
        with isolated_context() as ctx:
            try:
                for name, values in task['params'].items():
                    nodes.append(classes[name](context=ctx,
                                               parameter_overrides=_overrides(values)))
                operator = rclpy.create_node('map_operator', context=ctx)
                nodes.append(operator)
                pub = operator.create_publisher(WrenchStamped, 'operator/wrench', 10)
                with LockstepGraph(nodes, context=ctx) as graph:
                    truth = graph.probe('device/ground_truth', DeviceGroundTruth)
                    states = None
                    if task.get('probe_state'):
                        from haptic_msgs.msg import ControllerState

                        ctrl = next(n for n in task['params'] if n.endswith('_controller'))
                        states = graph.probe(f'{ctrl}/state', ControllerState)
                    graph.wait_for_matched(timeout=MATCH_TIMEOUT_S)
                    msg = WrenchStamped()
                    msg.header.frame_id = 'base_link'
                    msg.wrench.force.x, msg.wrench.force.y = (float(v) for v in task['push'])
                    pub.publish(msg)
                    device = next(n for n in nodes if n.get_name() == 'haptic_device')
                    deadline = time.monotonic() + 5.0
                    while (not np.allclose(device.sim.hand.external_force, task['push'])
                           and time.monotonic() < deadline):
                        graph.spin_for(0.01)
                    n = int(task['n_samples'])
                    timeout = max(30.0, RUN_TIMEOUT_FACTOR * n / task['sample_rate'])
                    done = 0
                    while done < n:
                        step = min(CHUNK_SAMPLES, n - done)
                        graph.run(step, timeout=timeout)
                        done += step
                    missed = int(getattr(device, 'missed_commands', 0))
            finally:
                for node in nodes:
                    node.destroy_node()
    except Exception as exc:  # noqa: BLE001 - a failed point is reported, the map goes on
        return {**ident, 'class': 'error', 'reason': f'{type(exc).__name__}: {exc}',
                'wall_s': time.monotonic() - wall0}
    if missed:
        return {**ident, 'class': 'error', 'reason': f'{missed} missed torque commands',
                'wall_s': time.monotonic() - wall0}
    truth = truth[:int(task['n_samples'])]
    t = np.array([s for s, _ in truth], dtype=float) * 1e-9
    pos = np.array([[m.tool_position.x, m.tool_position.y] for _, m in truth])
    effort = np.array([list(m.motor_torque) for _, m in truth])
    sig = _signal(task, pos)
    sat = saturation_samples_of(effort, task['torque_limits'])
    kwargs = dict(task.get('classify') or {})
    if task['signal']['kind'] == 'penetration':
        kwargs['contact_level'] = 0.0
    try:
        c = classify_run(t, sig, saturation_samples=sat, settle_s=task['settle_s'], **kwargs)
    except (StabilityError, ValueError, IndexError) as exc:
        return {**ident, 'class': 'error', 'reason': f'classification: {exc}',
                'wall_s': time.monotonic() - wall0}
    out = {**ident, 'class': c.label, **{k: v for k, v in c.as_dict().items() if k != 'label'},
           'samples': int(len(t)), 'wall_s': time.monotonic() - wall0}
    if states:
        # The passivity observer at the device port (Hannaford and Ryu 2002), from ~/state.
        e = np.array([m.passivity_energy for _, m in states])
        out.update({'passivity_energy_min': float(e.min()), 'passivity_energy_end': float(e[-1]),
                    'passivity_dissipated': float(states[-1][1].passivity_dissipated_energy),
                    'passivity_active_samples': int(sum(m.passivity_control_active
                                                        for _, m in states))})
    return out


# --- running many ---------------------------------------------------------------------------


class MapProgress:
    """One line on stderr: points done, wall time per point, ETA."""

    def __init__(self, name: str, total: int, enabled: bool = True) -> None:
        self.name, self.total, self.enabled = name, total, enabled and total > 0
        self.t0 = time.monotonic()
        self.done = 0

    def step(self, result: dict[str, Any]) -> None:
        """Count one finished point."""
        self.done += 1
        if not self.enabled:
            return
        wall = time.monotonic() - self.t0
        rate = wall / self.done
        eta = rate * (self.total - self.done)
        width = 24
        frac = self.done / self.total
        bar = '#' * int(frac * width) + '-' * (width - int(frac * width))
        sys.stderr.write(f'\r{self.name[:22]:<22} [{bar}] {self.done}/{self.total} points  '
                         f'{rate:5.2f} s/point  ETA {int(eta // 60)}:{int(eta % 60):02d}  '
                         f'last {result.get("class", "?"):<11}')
        sys.stderr.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled:
            sys.stderr.write('\n')
            sys.stderr.flush()


def run_tasks(tasks: list[dict[str, Any]], workers: int | None = None,
              dask_address: str | None = None, client=None, progress: MapProgress | None = None,
              on_result=None) -> list[dict[str, Any]]:
    """Run tasks on a local process pool (default), a Dask scheduler or a given Dask client.

    Results come back in the order of ``tasks``; ``on_result(result)`` is called as each one
    finishes (resume files are written there).
    """
    results: dict[int, dict[str, Any]] = {}

    def finish(i: int, r: dict[str, Any]) -> None:
        results[i] = r
        if on_result is not None:
            on_result(r)
        if progress is not None:
            progress.step(r)

    if not tasks:
        return []
    if client is not None or dask_address:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed

        own = client is None
        client = Client(dask_address) if own else client
        try:
            futures = client.map(run_map_point, tasks, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            for fut in dask_completed(futures):
                finish(index[fut.key], fut.result())
        finally:
            if own:
                client.close()
    else:
        workers = workers or os.cpu_count() or 1
        if workers == 1:
            for i, t in enumerate(tasks):
                finish(i, run_map_point(t))
        else:
            import multiprocessing

            ctx = multiprocessing.get_context('spawn')
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                futures = {pool.submit(run_map_point, t): i for i, t in enumerate(tasks)}
                for fut in as_completed(futures):
                    finish(futures[fut], fut.result())
    return [results[i] for i in range(len(tasks))]


# --- analytic boundaries per condition --------------------------------------------------------


def _device_params(params: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The device's every parameter (:func:`condition_setup`: shipped, then the map's)."""
    return params['haptic_device']


def analytic_wall(sc: MapScenario, setup: dict[str, Any]):
    """The device along the normal and the linear loop of a wall condition."""
    from haptic_device_sim.arm import ArmModel
    from hil_bridge.workbench.boundaries import LinearWallLoop, device_along_normal

    dev_p = _device_params(setup['params'])
    q0 = dev_p['initial_position']
    grip = bool(dev_p['operator.grip'])
    dev = device_along_normal(
        ArmModel(), q0, sc.excitation['normal'], dev_p['friction.viscous'],
        float(dev_p['operator.m_h']), float(dev_p['operator.b_h']),
        float(dev_p['operator.k_h']), grip)
    bw = np.asarray(dev_p['motor.bandwidth_hz'], dtype=float)
    ve = setup['params']['virtual_env']
    loop = LinearWallLoop.from_device(
        dev, 1.0 / setup['sample_rate'], int(dev_p['command_delay_steps']),
        float(np.min(bw)), float(ve['wall_velocity_cutoff_hz']))
    return dev, loop


def analytic_admittance(sc: MapScenario, setup: dict[str, Any]):
    """The discrete apparent admittance ``Y_a`` of the arm along the excitation direction."""
    from haptic_controllers.admittance import AdmittanceParams
    from haptic_controllers.admittance_model import SingleDofPlant, discrete_admittance
    from haptic_device_sim.arm import ArmModel
    from hil_bridge.workbench.boundaries import device_along_normal

    dev_p = _device_params(setup['params'])
    ctrl = setup['params']['admittance_controller']
    dev = device_along_normal(ArmModel(), dev_p['initial_position'],
                              sc.excitation['direction'], dev_p['friction.viscous'])
    axis = int(np.argmax(np.abs(np.asarray(sc.excitation['direction'], dtype=float))))
    fields = ('m_v', 'b_v', 'k_v', 'k_p', 'k_i', 'k_d', 'tau_d', 'G_f', 'mu_ff', 'beta_ff',
              'filter_order', 'cutoff_hz', 'mu_c', 'tau_c', 'k_a')
    values = {}
    for f in fields:
        v = ctrl[f]
        values[f] = v[axis] if isinstance(v, (list, tuple)) else v
    params = AdmittanceParams(**values)
    m_ps = ctrl['model.m_ps']
    m_ps = float(m_ps[axis] if isinstance(m_ps, (list, tuple)) else m_ps)
    plant = SingleDofPlant(dev.m_projected, m_ps, dev.b_projected)
    T = 1.0 / setup['sample_rate']
    return dev, plant, discrete_admittance(params, plant, T), T


def _row_boundary(stable_row: np.ndarray) -> int:
    """Index of the last grid point of a row below which every point is stable (-1: none)."""
    bad = np.flatnonzero(~stable_row)
    return int(bad[0]) - 1 if bad.size else len(stable_row) - 1


def _grid_index(values: np.ndarray, v: float) -> int:
    """Index of the last grid value <= v (-1 below the grid)."""
    return int(np.searchsorted(values, v, side='right')) - 1


def analyse_condition(sc: MapScenario, setup: dict[str, Any], xs: np.ndarray, ys: np.ndarray,
                      results: list[dict[str, Any]], refined: dict[str, Any] | None = None
                      ) -> dict[str, Any]:
    """Analytic boundaries of a condition and the agreement of the simulated classes with them."""
    from hil_bridge.workbench.boundaries import colgate_k_max, ez_phase_margin

    cls = np.full((len(ys), len(xs)), 'missing', dtype=object)
    for r in results:
        cls[r['iy'], r['ix']] = r['class']
    sim_stable = cls == 'stable'
    # The boundary (rows, K_max) by the sign of the fitted growth rate (boundary_stable).
    sim_bound = np.zeros(cls.shape, dtype=bool)
    for r in results:
        sim_bound[r['iy'], r['ix']] = boundary_stable(r)
    out: dict[str, Any] = {'points': int(cls.size),
                           'classes': {c: int(np.sum(cls == c)) for c in
                                       (*CLASS_COLOURS, 'error')}}
    if sc.kind == 'wall':
        dev, loop = analytic_wall(sc, setup)
        T = loop.T
        exact = np.array([[loop.stable(x, y) for x in xs] for y in ys])
        for r in results:
            r['exact_stable'] = bool(exact[r['iy'], r['ix']])
            r['exact_growth_rate'] = loop.growth_rate(r['x'], r['y'])
            r['colgate_passive'] = bool(r['x'] < max(0.0, float(colgate_k_max(r['y'], (
                dev.b_projected), T))))
        k_exact = np.array([loop.max_stable_k(y, k_max=float(xs[-1]) * 10.0,
                                              k_min=float(min(xs[0], 1.0))) for y in ys])
        b_col = dev.b_projected
        k_col = np.maximum(colgate_k_max(ys, b_col, T), 0.0)
        colgate = np.array([[x < kc for x in xs] for kc in k_col])
        rows_ok = []
        row_table = []
        for iy in range(len(ys)):
            i_sim = _row_boundary(sim_bound[iy])
            i_ex = _grid_index(xs, k_exact[iy])
            rows_ok.append(abs(i_sim - i_ex) <= 1)
            row_table.append({'B': float(ys[iy]),
                              'K_sim': float(xs[i_sim]) if i_sim >= 0 else 0.0,
                              'K_exact': float(k_exact[iy]), 'K_colgate': float(k_col[iy]),
                              'agree': bool(rows_ok[-1])})
        log_x = np.log10(xs)
        dy = float(ys[1] - ys[0]) if len(ys) > 1 else 1.0
        area = float(sum(max(0.0, log_x[i] - log_x[0]) if (i := _row_boundary(
            sim_bound[iy])) >= 0 else 0.0 for iy in range(len(ys))) * dy)
        i0 = _row_boundary(sim_bound[0])
        k_sim0 = float(xs[i0]) if i0 >= 0 else 0.0
        if refined:
            k_sim0 = refined['K_stable']
        out.update({
            'device': {'m_blocked': dev.m_blocked, 'm_projected': dev.m_projected,
                       'b_blocked': dev.b_blocked, 'b_projected': dev.b_projected},
            'T': T, 'rows': row_table,
            'rows_agree_fraction': float(np.mean(rows_ok)),
            'points_agree_exact': float(np.mean(sim_bound == exact)),
            'points_agree_exact_class': float(np.mean(sim_stable == exact)),
            'points_agree_colgate': float(np.mean(sim_bound == colgate)),
            'colgate_passive_but_not_stable': int(np.sum(colgate & ~sim_bound)),
            'K_max_B0_sim': k_sim0, 'K_max_B0_exact': float(k_exact[0]),
            'K_max_B0_colgate': float(k_col[0]),
            'B0': float(ys[0]), 'area_decades_Ns_per_m': area,
            'refined': refined or {},
        })
        fx = np.geomspace(xs[0], xs[-1], FINE_POINTS) if xs[0] > 0 else np.linspace(
            xs[0], xs[-1], FINE_POINTS)
        fy = np.linspace(ys[0], ys[-1], FINE_POINTS // 2)
        out['_fine'] = (fx, fy, np.array([[loop.growth_rate(x, y) for x in fx] for y in fy]))
        out['_colgate'] = (fy, np.maximum(colgate_k_max(fy, b_col, T), 0.0))
        out['_exact_rows'] = (ys, k_exact)
    else:
        dev, plant, y_a, T = analytic_admittance(sc, setup)
        m_h = float(_device_params(setup['params'])['operator.m_h'])
        pm = np.array([[ez_phase_margin(y_a, T, m_h, y, x) for x in xs] for y in ys])
        exact = pm > 0.0
        for r in results:
            r['phase_margin_deg'] = float(pm[r['iy'], r['ix']])
            r['exact_stable'] = bool(exact[r['iy'], r['ix']])
        out.update({
            'device': {'m_r': plant.m_r, 'm_ps': plant.m_ps, 'b_r': plant.b_r, 'm_h': m_h},
            'T': T, 'points_agree_pm': float(np.mean(sim_bound == exact)),
            'points_agree_pm_class': float(np.mean(sim_stable == exact)),
            'stable_fraction_sim': float(np.mean(sim_bound)),
            'stable_fraction_pm': float(np.mean(exact)),
        })
        fx = np.geomspace(max(xs[0], 1e-3), xs[-1], FINE_POINTS // 2)
        fy = np.linspace(ys[0], ys[-1], FINE_POINTS // 4)
        out['_fine'] = (fx, fy, np.array([[ez_phase_margin(y_a, T, m_h, y, x) for x in fx]
                                          for y in fy]))
    return out


# --- refinement of the B = 0 row ------------------------------------------------------------


def boundary_stable(r: dict[str, Any]) -> bool:
    """Stable for the stable/unstable boundary: the fitted envelope decays (``sigma < 0``).

    The class's tolerance band (``limit_cycle`` for ``|sigma|`` below it) is left out, since the
    linear model's boundary is ``sigma = 0``; a saturated or diverged run is unstable, a run
    without a fitted rate keeps its class.
    """
    g = r.get('growth_rate')
    if r.get('class') == 'unstable' and (r.get('saturation_samples') or g is None or not (
            isinstance(g, float) and math.isfinite(g)) or g >= 0.0):
        return False
    if g is None or not math.isfinite(float(g)):
        return r.get('class') == 'stable'
    return float(g) < 0.0


def refine_first_row(sc: MapScenario, setup: dict[str, Any], xs: np.ndarray, y0: float,
                     row_results: list[dict[str, Any]], steps: int, run) -> dict[str, Any]:
    """Largest stable K of the first row (B = ``y0``) between its grid points.

    Bisection (in log K) on the sign of the fitted growth rate (:func:`boundary_stable`), then
    the zero of the growth rate interpolated between the last stable and unstable runs.
    """
    row = sorted(row_results, key=lambda r: r['ix'])
    stable = np.array([boundary_stable(r) for r in row])
    i = _row_boundary(stable)
    if i < 0 or i >= len(xs) - 1 or steps <= 0:
        return {}
    lo, hi = float(xs[i]), float(xs[i + 1])
    r_lo, r_hi = row[i], row[i + 1]
    runs = []
    for _ in range(steps):
        mid = math.sqrt(lo * hi)
        task = point_task(sc, setup, mid, y0)
        task.update({'condition': -1, 'label': 'refine', 'ix': -1, 'iy': -1})
        r = run([task])[0]
        runs.append({'K': mid, 'class': r['class'], 'growth_rate': r.get('growth_rate')})
        if boundary_stable(r):
            lo, r_lo = mid, r
        else:
            hi, r_hi = mid, r
    g_lo, g_hi = r_lo.get('growth_rate'), r_hi.get('growth_rate')
    k0 = lo
    if (g_lo is not None and g_hi is not None and math.isfinite(g_lo) and math.isfinite(g_hi)
            and g_hi > g_lo and not r_hi.get('saturation_samples')):
        f = -g_lo / (g_hi - g_lo)
        k0 = math.exp(math.log(lo) + f * (math.log(hi) - math.log(lo)))
    return {'K_stable': k0, 'K_lo': lo, 'K_hi': hi, 'runs': runs}


# --- whole map ------------------------------------------------------------------------------


def _load_done(path: Path) -> dict[str, dict[str, Any]]:
    done = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut by an interrupted run
            if r.get('class') not in (None, 'error'):
                done[r['key']] = r
    return done


def run_map(sc: MapScenario | str | Path, out: Path | str, form: str = 'full',
            workers: int | None = None, dask_address: str | None = None, client=None,
            progress: bool = True, plots: bool = True) -> dict[str, Any]:
    """Run (or resume) a map, analyse it, write ``points.csv``, ``map.json``, PNGs, report.md."""
    from hil_bridge.workbench import maps_report

    if not isinstance(sc, MapScenario):
        sc = load_map(sc)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    xs, ys = grid_values(sc, form)
    tasks = map_tasks(sc, form)
    resume = out / 'points.jsonl'
    done = _load_done(resume)
    todo = [t for t in tasks if t['key'] not in done]
    bar = MapProgress(sc.name, len(todo), enabled=progress)
    wall0 = time.monotonic()

    with resume.open('a') as fh:
        def keep(r: dict[str, Any]) -> None:
            fh.write(json.dumps(_plain(r)) + '\n')
            fh.flush()

        def run(ts):
            # Refinement runs one point at a time: in this process unless on Dask.
            return run_tasks(ts, workers=1, dask_address=dask_address, client=client,
                             on_result=keep)

        fresh = run_tasks(todo, workers=workers, dask_address=dask_address, client=client,
                          progress=bar, on_result=keep)
        bar.close()
        sweep_wall = time.monotonic() - wall0
        by_key = {**done, **{r['key']: r for r in fresh}}
        results = []
        for t in tasks:
            r = dict(by_key[t['key']])
            r.update({k: t[k] for k in ('condition', 'label', 'ix', 'iy', 'x', 'y')})
            results.append(r)
        conditions = []
        f = _form(sc, form)
        for ci, cond in condition_list(sc, form):
            setup = condition_setup(sc, cond, form)
            rows = [r for r in results if r['condition'] == ci]
            refined = {}
            steps = int(f.get('refine', sc.refine))
            if sc.kind == 'wall' and steps > 0:
                refined = refine_first_row(sc, setup, xs, float(ys[0]),
                                           [r for r in rows if r['iy'] == 0], steps, run)
            analysis = analyse_condition(sc, setup, xs, ys, rows, refined)
            conditions.append({'index': ci, 'label': cond['label'],
                               'sample_rate': setup['sample_rate'],
                               'duration': setup['duration'], 'analysis': analysis})
    wall = time.monotonic() - wall0
    computed = list(fresh)
    summary = {
        'map': sc.name, 'title': sc.title, 'reference': sc.reference, 'kind': sc.kind,
        'form': form, 'axes': list(sc.axes), 'x': xs.tolist(), 'y': ys.tolist(),
        'points_total': len(tasks), 'points_computed': len(computed),
        'points_resumed': len(tasks) - len(todo),
        'sweep_wall_s': sweep_wall, 'wall_s': wall,
        'point_wall_s_mean': float(np.mean([r['wall_s'] for r in computed])) if computed
        else None,
        'workers': 'dask' if (client is not None or dask_address) else (
            workers or os.cpu_count() or 1),
        'conditions': conditions,
    }
    _write_csv(out / 'points.csv', results, sc)
    figures = maps_report.plot_map(sc, summary, results, out) if plots else []
    (out / 'map.json').write_text(json.dumps(_plain(_public(summary) | {'points': results}),
                                             indent=1))
    maps_report.write_report(sc, summary, figures, out)
    return summary


def _public(summary: dict[str, Any]) -> dict[str, Any]:
    s = copy.deepcopy({k: v for k, v in summary.items() if k != 'conditions'})
    s['conditions'] = [{**c, 'analysis': {k: v for k, v in c['analysis'].items()
                                          if not k.startswith('_')}}
                       for c in summary['conditions']]
    return s


CSV_FIELDS = ('condition', 'label', 'ix', 'iy', 'x', 'y', 'class', 'exact_stable',
              'exact_growth_rate', 'colgate_passive', 'phase_margin_deg', 'growth_rate',
              'late_growth_rate', 'frequency_hz', 'amplitude_start', 'amplitude_end',
              'peak_amplitude', 'saturation_samples', 'contact_lost_samples', 'cycles',
              'samples', 'wall_s', 'reason', 'key')


def _write_csv(path: Path, results: list[dict[str, Any]], sc: MapScenario) -> None:
    with path.open('w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow([sc.axes[0] if f == 'x' else sc.axes[1] if f == 'y' else f
                    for f in CSV_FIELDS])
        for r in results:
            w.writerow([r.get(f, '') for f in CSV_FIELDS])


# --- command line ---------------------------------------------------------------------------


def add_map_parser(sub) -> None:
    """The ``map`` subcommand of ``haptic_experiment``."""
    p = sub.add_parser('map', help='stability map (Z-width, ez-width) of a map scenario')
    p.add_argument('map', nargs='?', default=None,
                   help='shipped map name or YAML path (none: list the shipped maps)')
    form = p.add_mutually_exclusive_group()
    form.add_argument('--short', action='store_true', help="the map's short form")
    form.add_argument('--demo', action='store_true', help="the map's demo form")
    p.add_argument('--out', default=None, help='output folder (default results/<map>)')
    p.add_argument('--workers', type=int, default=None,
                   help='local worker processes (default: the number of cores)')
    p.add_argument('--dask', default=None, metavar='SCHEDULER_ADDRESS',
                   help='run the points on this dask.distributed scheduler')
    p.add_argument('--no-plots', action='store_true', help='no PNG maps')
    p.add_argument('--grid', default=None, metavar='NXxNY', help='grid size, e.g. 20x15')
    p.add_argument('--conditions', default=None, metavar='I,J',
                   help='only these conditions (indices, as in `map` without a name)')


def map_command(args) -> int:
    """Run ``haptic_experiment map``; prints the summary table."""
    from hil_bridge.workbench.maps_report import summary_lines

    if args.map is None:
        for path in list_maps():
            sc = load_map(path)
            xs, ys = grid_values(sc)
            print(f'{sc.name:<24} {sc.kind:<10} {len(xs)}x{len(ys)} x {len(sc.conditions)} '
                  f'condition(s)  {sc.title}')
            for i, c in enumerate(sc.conditions):
                print(f'    {i}: {c["label"]}')
        return 0
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(f'--workers must be >= 1, got {args.workers}')
    sc = load_map(args.map)
    form = 'short' if args.short else 'demo' if args.demo else 'full'
    if args.grid or args.conditions:
        form = custom_form(sc, form, args.grid, args.conditions)
    out = Path(args.out) if args.out else Path('results') / sc.name
    summary = run_map(sc, out, form=form, workers=args.workers, dask_address=args.dask,
                      plots=not args.no_plots)
    print('\n'.join(summary_lines(summary)))
    print(f'\n{summary["points_total"]} points ({summary["points_computed"]} computed, '
          f'{summary["points_resumed"]} resumed), sweep {summary["sweep_wall_s"]:.1f} s wall. '
          f'Report: {out / "report.md"}')
    return 0


# The maps of `haptic_experiment demo` (their demo forms).
DEMO_MAPS = ('zwidth_open_loop', 'ezwidth_admittance')


def run_demo_maps(out: Path | str, short: bool = False) -> str:
    """Run the demo maps into ``out/<map>``; returns their summary tables as Markdown."""
    from hil_bridge.workbench.maps_report import summary_lines

    lines = ['## Stability maps', '']
    for name in DEMO_MAPS:
        sc = load_map(name)
        target = Path(out) / name
        summary = run_map(sc, target, form='short' if short else 'demo')
        lines += [f'### {sc.title}', '', *summary_lines(summary), '',
                  f'{summary["points_total"]} points, {summary["sweep_wall_s"]:.0f} s wall. '
                  f'Report: {target / "report.md"}', '']
    return '\n'.join(lines)
