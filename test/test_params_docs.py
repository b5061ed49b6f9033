"""The nodes' declarations against the documents and files that restate them.

- the generated parameter tables (docs, package READMEs) are those of the declarations
  (regenerate with ``python -m haptic_common.params_doc``), and every node has one;
- every shipped params file (config/*.yaml, config/lab/*.yaml, the scenarios' and maps' node
  parameters) names only declared parameters, with values the declaration allows, and a shipped
  value that differs from the default says why on its line;
- the declarations' defaults are those of the cores they feed.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from haptic_common.params_doc import COMMAND, declarations, doc_files, drifted, marked_nodes

ROOT = Path(__file__).resolve().parents[1]
DECLS = declarations()
# Parameters every rclpy node has.
COMMON = {'use_sim_time'}


def test_generated_tables_are_up_to_date():
    stale = drifted(doc_files(ROOT), DECLS)
    assert not stale, (f'parameter tables out of date in {[str(f) for f in stale]}; '
                       f'regenerate with: {COMMAND}')


def test_every_declared_node_has_a_table():
    marked = [n for f in doc_files(ROOT) for n in marked_nodes(f.read_text())]
    assert sorted(set(DECLS) - set(marked)) == [], f'add the markers; then run {COMMAND}'
    twice = sorted({n for n in marked if marked.count(n) > 1})
    assert twice == [], f'tables of {twice} in more than one place'


def _flatten(prefix: str, tree: dict, out: dict) -> dict:
    for key, value in tree.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, dict):
            _flatten(name, value, out)
        else:
            out[name] = value
    return out


def _problems(node: str, values: dict[str, Any], where: str) -> list[str]:
    decl = DECLS[node]
    out = []
    for name, value in values.items():
        if name in COMMON:
            continue
        if name not in decl:
            out.append(f'{where}: {node} declares no parameter {name!r}')
        elif decl.check(name, value):
            out.append(f'{where}: {decl.check(name, value)}')
    return out


def _params_files() -> list[Path]:
    return sorted(ROOT.glob('src/*/config/*.yaml')) + sorted(ROOT.glob('src/*/config/lab/*.yaml'))


def test_shipped_params_files_name_only_declared_parameters_with_valid_values():
    problems = []
    files = _params_files()
    assert len(files) >= 13
    for path in files:
        data = yaml.safe_load(path.read_text()) or {}
        for section, body in data.items():
            values = _flatten('', (body or {}).get('ros__parameters') or {}, {})
            where = f'{path.relative_to(ROOT)} [{section}]'
            if section in ('/**', '**'):
                for name, value in values.items():
                    owners = [n for n, d in DECLS.items() if name in d]
                    if name not in COMMON and not owners:
                        problems.append(f'{where}: no node declares {name!r}')
                    problems += [p for n in owners for p in _problems(n, {name: value}, where)]
            elif section.lstrip('/') in DECLS:
                problems += _problems(section.lstrip('/'), values, where)
            else:
                problems.append(f'{where}: no node {section!r}')
    assert problems == []


def _node_params(tree: Any, out: list[tuple[str, dict]]) -> list[tuple[str, dict]]:
    """Every ``params: {node: {...}}`` of a scenario or map, anywhere in it."""
    if isinstance(tree, dict):
        for key, value in tree.items():
            if key == 'params' and isinstance(value, dict):
                out += [(node, _flatten('', v or {}, {})) for node, v in value.items()]
            else:
                _node_params(value, out)
    elif isinstance(tree, list):
        for item in tree:
            _node_params(item, out)
    return out


def test_scenario_and_map_node_parameters_are_declared_and_valid():
    problems, seen = [], 0
    for path in sorted(ROOT.glob('src/hil_bridge/scenarios/*.yaml')) + sorted(
            ROOT.glob('src/hil_bridge/maps/*.yaml')):
        for node, values in _node_params(yaml.safe_load(path.read_text()), []):
            seen += 1
            where = str(path.relative_to(ROOT))
            if node not in DECLS:
                problems.append(f'{where}: no node {node!r}')
            else:
                problems += _problems(node, values, where)
    assert seen > 20 and problems == []


SHIPPED = {
    'haptic_device': 'src/haptic_device_sim/config/device.yaml',
    'virtual_env': 'src/virtual_env/config/ve.yaml',
    'impedance_controller': 'src/haptic_controllers/config/impedance.yaml',
    'admittance_controller': 'src/haptic_controllers/config/admittance.yaml',
    'force_sensor': 'src/hil_bridge/config/force_sensor.yaml',
    'torque_guard': 'src/hil_bridge/config/torque_guard.yaml',
    'udp_rig': 'src/hil_bridge/config/udp_rig.yaml',
    'recorder': 'src/hil_bridge/config/recorder.yaml',
}


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, list | tuple) or isinstance(b, list | tuple):
        return (isinstance(a, list | tuple) and isinstance(b, list | tuple) and len(a) == len(b)
                and all(_same(x, y) for x, y in zip(a, b, strict=True)))
    if isinstance(a, float | int) and isinstance(b, float | int):
        return float(a) == float(b)
    return a == b


@pytest.mark.parametrize('node', sorted(SHIPPED))
def test_a_shipped_value_other_than_the_default_says_why(node):
    path = ROOT / SHIPPED[node]
    text = path.read_text()
    data = yaml.safe_load(text)
    values = {}
    for section in ('/**', node):
        values.update(_flatten('', (data.get(section) or {}).get('ros__parameters') or {}, {}))
    decl = DECLS[node]
    lines = text.splitlines()
    silent = []
    for name, value in values.items():
        if name in COMMON or _same(value, decl[name].default):
            continue
        leaf = name.rsplit('.', 1)[-1]
        line = next((ln for ln in lines if ln.strip().startswith(f'{leaf}:')), '')
        if '#' not in line:
            silent.append(f'{name} = {value!r} (default {decl[name].default!r})')
    assert silent == [], f'{path.relative_to(ROOT)}: say why on the line of {silent}'


def test_defaults_are_those_of_the_cores():
    from haptic_controllers.admittance import AdmittanceParams
    from haptic_controllers.impedance import ImpedanceParams
    from haptic_device_sim.arm import ArmModel
    from virtual_env.params import VirtualEnvParams

    ve = DECLS['virtual_env'].defaults()
    assert VirtualEnvParams.from_values(
        {n: ve[n] for n in VirtualEnvParams.names()}) == VirtualEnvParams()
    for node, core in (('impedance_controller', ImpedanceParams()),
                       ('admittance_controller', AdmittanceParams())):
        decl = DECLS[node]
        for field in dataclasses.fields(core):
            if field.name in decl and field.name != 'torque_limits':
                ours = decl[field.name].default
                theirs = np.asarray(getattr(core, field.name))  # a scalar: on every axis
                if isinstance(ours, list) and theirs.ndim == 0:
                    theirs = np.full(len(ours), theirs)
                assert _same(theirs.tolist(), ours), (node, field.name)
    arm = ArmModel()
    device = DECLS['haptic_device']
    assert _same(device['motor.torque_limits'].default, arm.torque_limits.tolist())
    assert _same(device['arm.link_lengths'].default, list(arm.link_lengths))
    assert _same(device['arm.link_masses'].default, list(arm.link_masses))
    for node in ('impedance_controller', 'admittance_controller', 'torque_guard'):
        assert _same(DECLS[node]['torque_limits'].default, arm.torque_limits.tolist())
    assert _same(DECLS['udp_rig']['motor.torque_limits'].default, arm.torque_limits.tolist())
