"""Experiment scenarios: YAML files naming the graph, the operator, the sweep and the metrics.

A scenario (shipped ones in ``share/hil_bridge/scenarios/``) is::

    name: static_holds
    title: Static two-spring holds under open-loop impedance
    reference: Wen's thesis, Table 5.2 and Fig. 5.7
    controller: impedance              # impedance | admittance
    sample_rate: 1000.0                # [Hz], every node
    params:                            # overrides of the shipped config/<node>.yaml, per node
      virtual_env: {model: two_spring, x0: [0.411, 0.0597]}
      impedance_controller: {variant: open_loop}
    operator:                          # the voluntary motion of the hand
      profile: hold                    # hold | sinusoid | waypoints
      points: [[0.3624, 0.07919], ...] # hold: tool positions [m]; the hand aims beyond them
      hold_s: 1.5                      #   by F_e / k_h (compensate: true): the tool settles there
    duration: 4.0                      # [s] (hold: points x hold_s)
    settle_s: 0.5                      # [s] left out of the motion measures
    theory: ve_wrench                  # reference force: ve_wrench | mbk (adds -M a of the tool)
    sweep:                             # optional: one run per entry, merged over the above
      - {label: 'M=2 B=16', params: {virtual_env: {M: 2.0, B: 16.0}}}
    report: holds                      # holds | motion | noise | mb_sweep | rates | extremes |
                                       #   mechanism
    short: {duration: 1.0, points: 3, sweep: [0, -1]}   # the test suite's short form

:func:`load_scenario` validates it; :func:`run_points` expands it into :class:`RunPoint` s.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hil_bridge.loop_nodes import LOOP_NODES
from hil_bridge.workbench.errors import WorkbenchError

__all__ = [
    'CONTROLLERS',
    'NODES',
    'REPORTS',
    'RunPoint',
    'Scenario',
    'ScenarioError',
    'load_scenario',
    'run_points',
    'scenario_dir',
    'list_scenarios',
    'flatten_params',
    'check_node_params',
    'read_scenario_file',
    'merge_node_params',
]

# Node name -> (package, executable, shipped params file).
# The nodes a scenario configures: the loop's nodes but the UDP rig (scenarios run the simulator).
NODES = {name: row for name, row in LOOP_NODES.items() if name != 'udp_rig'}
CONTROLLERS = {'impedance': 'impedance_controller', 'admittance': 'admittance_controller'}
REPORTS = ('holds', 'motion', 'noise', 'mb_sweep', 'rates', 'extremes', 'mechanism')
PROFILES = ('hold', 'sinusoid', 'waypoints')
THEORIES = ('ve_wrench', 'mbk')


class ScenarioError(WorkbenchError):
    """A scenario file is missing, malformed or names something unknown."""


def flatten_params(tree: dict, prefix: str = '') -> dict[str, Any]:
    """``{'operator': {'k_h': 1}}`` -> ``{'operator.k_h': 1}`` (ROS 2 params-file nesting)."""
    out: dict[str, Any] = {}
    for key, value in (tree or {}).items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, dict):
            out.update(flatten_params(value, name))
        else:
            out[name] = value
    return out


@dataclass
class Scenario:
    """A validated scenario file (module docstring)."""

    name: str
    title: str
    reference: str
    controller: str
    sample_rate: float
    params: dict[str, dict[str, Any]]
    operator: dict[str, Any]
    duration: float
    settle_s: float
    theory: str
    sweep: list[dict[str, Any]]
    report: str
    short: dict[str, Any]
    path: Path | None = None
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def controller_node(self) -> str:
        """Node name of the scenario's controller."""
        return CONTROLLERS[self.controller]


@dataclass
class RunPoint:
    """One run of a scenario: the graph's parameters, the operator and the duration."""

    index: int
    label: str
    sample_rate: float
    params: dict[str, dict[str, Any]]
    operator: dict[str, Any]
    duration: float
    settle_s: float
    theory: str
    controller: str
    extra: dict[str, Any] = field(default_factory=dict)
    index_in_run: int = 0

    @property
    def n_samples(self) -> int:
        """Samples of the run."""
        return int(round(self.duration * self.sample_rate))


def scenario_dir() -> Path:
    """Shipped scenarios: ``share/hil_bridge/scenarios`` or the package sources."""
    return shipped_dir('scenarios')


def shipped_dir(name: str) -> Path:
    """``share/hil_bridge/<name>`` when installed with YAML files in it, else the sources' one."""
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )

        try:
            path = Path(get_package_share_directory('hil_bridge')) / name
            if path.is_dir() and any(path.glob('*.yaml')):
                return path
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    return Path(__file__).resolve().parents[2] / name


def list_scenarios() -> list[Path]:
    """Paths of the shipped scenarios, sorted by name."""
    return sorted(scenario_dir().glob('*.yaml'))


def _require(data: dict, key: str, kind: type | tuple, where: str):
    if key not in data:
        raise ScenarioError(f'{where}: missing key {key!r}')
    value = data[key]
    if not isinstance(value, kind):
        raise ScenarioError(f'{where}: {key!r} must be {kind}, got {value!r}')
    return value


def check_node_params(params: Any, where: str, exclude: tuple[str, ...] = ()
                      ) -> dict[str, dict[str, Any]]:
    """A scenario's ``params`` (node -> nested parameters), flattened per node; nodes checked.

    Args:
        params: the mapping as read from YAML (``None``: no parameters).
        where: what the error messages name (file and key).
        exclude: nodes of :data:`NODES` that this kind of scenario may not configure.
    """
    if params is None:
        return {}
    if not isinstance(params, dict):
        raise ScenarioError(f'{where}: params must map node names to parameters')
    known = sorted(set(NODES) - set(exclude))
    out = {}
    for node, values in params.items():
        if node not in known:
            raise ScenarioError(f'{where}: unknown node {node!r}; known: {known}')
        if not isinstance(values, dict):
            raise ScenarioError(f'{where}: params of {node} must be a mapping')
        out[node] = flatten_params(values)
    return out


def merge_node_params(base: dict[str, dict], extra: dict[str, dict]) -> dict[str, dict]:
    """``base`` with ``extra``'s values set over it, node by node (``base`` unchanged)."""
    out = copy.deepcopy(base)
    for node, values in extra.items():
        out.setdefault(node, {}).update(values)
    return out


def _check_operator(op: Any, where: str) -> dict[str, Any]:
    if not isinstance(op, dict):
        raise ScenarioError(f'{where}: operator must be a mapping')
    profile = op.get('profile', 'hold')
    if profile not in PROFILES:
        raise ScenarioError(f'{where}: operator profile must be one of {PROFILES}, got {profile}')
    op = dict(op, profile=profile)
    if profile in ('hold', 'waypoints'):
        points = np.asarray(op.get('points', []), dtype=float)
        if points.ndim != 2 or points.shape[1] != 2 or len(points) == 0:
            raise ScenarioError(f'{where}: operator points must be a list of [x, y] [m]')
    if profile == 'hold' and not float(op.get('hold_s', 0.0)) > 0.0:
        raise ScenarioError(f'{where}: operator hold_s must be > 0 s')
    return op


def read_scenario_file(path_or_name: str | Path, folder: Path, what: str
                       ) -> tuple[Path, dict[str, Any]]:
    """The path and the YAML mapping of a scenario file, by path or by name in ``folder``.

    Args:
        path_or_name: a file, or the name of a shipped one (its stem).
        folder: where the shipped files of this kind are.
        what: the kind, for the error messages (``'scenario'``, ``'map'``).
    """
    path = Path(path_or_name)
    if not path.is_file():
        candidate = folder / f'{path_or_name}.yaml'
        if not candidate.is_file():
            names = [p.stem for p in sorted(folder.glob('*.yaml'))]
            raise ScenarioError(f'no {what} {path_or_name!r}; shipped: {names}')
        path = candidate
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ScenarioError(f'{path}: not valid YAML: {exc}') from exc
    if not isinstance(data, dict):
        raise ScenarioError(f'{path}: a {what} file must be a mapping of keys, '
                            f'got {type(data).__name__}')
    return path, data


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Read and validate a scenario by path or by shipped name (``static_holds``)."""
    path, data = read_scenario_file(path_or_name, scenario_dir(), 'scenario')
    where = str(path)
    name = _require(data, 'name', str, where)
    controller = data.get('controller', 'impedance')
    if controller not in CONTROLLERS:
        raise ScenarioError(f'{where}: controller must be one of {sorted(CONTROLLERS)}')
    rate = float(data.get('sample_rate', 1000.0))
    if not 50.0 <= rate <= 10000.0:
        raise ScenarioError(f'{where}: sample_rate must be in [50, 10000] Hz, got {rate}')
    operator = _check_operator(data.get('operator', {'profile': 'hold', 'points': [[0.3, 0.1]],
                                                     'hold_s': 1.0}), where)
    if operator['profile'] == 'hold':
        duration = float(data.get('duration', len(operator['points']) * operator['hold_s']))
    else:
        duration = float(_require(data, 'duration', (int, float), where))
    if not duration > 0.0:
        raise ScenarioError(f'{where}: duration must be > 0 s')
    theory = data.get('theory', 've_wrench')
    if theory not in THEORIES:
        raise ScenarioError(f'{where}: theory must be one of {THEORIES}, got {theory!r}')
    report = data.get('report', 'motion')
    if report not in REPORTS:
        raise ScenarioError(f'{where}: report must be one of {REPORTS}, got {report!r}')
    sweep = data.get('sweep') or [{}]
    if not isinstance(sweep, list) or not all(isinstance(s, dict) for s in sweep):
        raise ScenarioError(f'{where}: sweep must be a list of mappings')
    for i, point in enumerate(sweep):
        check_node_params(point.get('params'), f'{where} sweep[{i}]')
        if 'operator' in point:
            _check_operator({**operator, **point['operator']}, f'{where} sweep[{i}]')
    return Scenario(
        name=name,
        title=str(data.get('title', name)),
        reference=str(data.get('reference', '')),
        controller=controller,
        sample_rate=rate,
        params=check_node_params(data.get('params'), where),
        operator=operator,
        duration=duration,
        settle_s=float(data.get('settle_s', 0.5)),
        theory=theory,
        sweep=sweep,
        report=report,
        short=dict(data.get('short') or {}),
        path=path,
        raw=data,
    )


def run_points(scenario: Scenario, short: bool = False, form: str | None = None
               ) -> list[RunPoint]:
    """The runs of a scenario (one per sweep entry).

    Args:
        scenario: the scenario.
        short: the short form (section ``short:``, for the test suite).
        form: ``'full'``, ``'short'`` or ``'demo'`` (section ``demo:``, the selection of
            ``haptic_experiment demo``); overrides ``short``.
    """
    form = form or ('short' if short else 'full')
    if form not in ('full', 'short', 'demo'):
        raise ScenarioError(f"form must be 'full', 'short' or 'demo', got {form!r}")
    sweep = list(enumerate(scenario.sweep))
    operator = dict(scenario.operator)
    duration = scenario.duration
    settle = scenario.settle_s
    section = {'short': scenario.short, 'demo': scenario.raw.get('demo') or {}}.get(form)
    if section:
        s = section
        if 'sweep' in s:
            picks = [int(i) for i in s['sweep']]
            sweep = [sweep[i] for i in dict.fromkeys(i % len(sweep) for i in picks)]
        if 'points' in s and operator['profile'] == 'hold':
            operator['points'] = operator['points'][: int(s['points'])]
        if 'hold_s' in s:
            operator['hold_s'] = float(s['hold_s'])
        if 'settle_s' in s:
            settle = float(s['settle_s'])
        if operator['profile'] == 'hold':
            duration = len(operator['points']) * float(operator['hold_s'])
        if 'duration' in s:
            duration = float(s['duration'])
    points = []
    for index, entry in sweep:
        op = {**operator, **(entry.get('operator') or {})}
        rate = float(entry.get('sample_rate', scenario.sample_rate))
        dur = float(entry.get('duration', duration))
        if op['profile'] == 'hold' and 'duration' not in entry:
            dur = len(op['points']) * float(op['hold_s'])
        params = merge_node_params(
            scenario.params, check_node_params(entry.get('params'), scenario.name))
        label = str(entry.get('label', scenario.name if len(scenario.sweep) == 1 else index))
        extra = {k: v for k, v in entry.items()
                 if k not in ('params', 'operator', 'label', 'sample_rate', 'duration')}
        ve = params.get('virtual_env', {})
        if 'M' in ve and 'K' in ve and 'B' in ve:
            m, k, b = float(_scalar(ve['M'])), float(_scalar(ve['K'])), float(_scalar(ve['B']))
            extra.setdefault('M', m)
            extra.setdefault('B', b)
            extra.setdefault('K', k)
            if m > 0 and k > 0:
                extra.setdefault('zeta', b / (2.0 * math.sqrt(k * m)))
        points.append(RunPoint(
            index=index, label=label, sample_rate=rate, params=params, operator=op,
            duration=dur, settle_s=min(settle, 0.5 * dur), theory=scenario.theory,
            controller=scenario.controller, extra=extra,
        ))
    return points


def _scalar(value):
    if isinstance(value, (list, tuple)):
        return value[0]
    return value
