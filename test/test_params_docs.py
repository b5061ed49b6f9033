"""The nodes' declarations against the documents and files that restate them.

- the generated parameter tables (docs, package READMEs) are those of the declarations
  (regenerate with ``python -m haptic_common.params_doc``), and every node has one;
- every shipped params file (config/*.yaml, config/lab/*.yaml, the scenarios' and maps' node
  parameters) names only declared parameters, with values the declaration allows, and a shipped
  value that differs from the default says why on its line;
- a shipped params file sets no value equal to the one it would have without it (a node's own
  file: its declared default; a lab or workstation file, loaded over the nodes' own files: the
  shipped value), unless its line says ``default, shown`` (a value the lab must see), and names
  its nodes ``/**/<node>`` (so that it applies in any namespace);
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
from haptic_common.ros_util import flatten_params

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


def _node_of(section: str) -> str:
    """The node a section names: ``/**/virtual_env`` -> ``virtual_env``."""
    return section.rsplit('/', 1)[-1]


def _params_files() -> list[Path]:
    return sorted(ROOT.glob('src/*/config/*.yaml')) + sorted(ROOT.glob('src/*/config/lab/*.yaml'))


def test_shipped_params_files_name_only_declared_parameters_with_valid_values():
    problems = []
    files = _params_files()
    assert len(files) >= 13
    for path in files:
        data = yaml.safe_load(path.read_text()) or {}
        for section, body in data.items():
            values = flatten_params((body or {}).get('ros__parameters') or {})
            where = f'{path.relative_to(ROOT)} [{section}]'
            if section in ('/**', '**'):
                for name, value in values.items():
                    owners = [n for n, d in DECLS.items() if name in d]
                    if name not in COMMON and not owners:
                        problems.append(f'{where}: no node declares {name!r}')
                    problems += [p for n in owners for p in _problems(n, {name: value}, where)]
            elif _node_of(section) in DECLS:
                problems += _problems(_node_of(section), values, where)
            else:
                problems.append(f'{where}: no node {section!r}')
    assert problems == []


def _node_params(tree: Any, out: list[tuple[str, dict]]) -> list[tuple[str, dict]]:
    """Every ``params: {node: {...}}`` of a scenario or map, anywhere in it."""
    if isinstance(tree, dict):
        for key, value in tree.items():
            if key == 'params' and isinstance(value, dict):
                out += [(node, flatten_params(v or {})) for node, v in value.items()]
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


def _lines(text: str) -> dict[tuple[str, str], str]:
    """(section, flattened parameter name) -> the text of the line that sets it."""
    lines = text.splitlines()
    out: dict[tuple[str, str], str] = {}

    def walk(section: str, prefix: str, node: yaml.Node) -> None:
        for key, value in node.value:
            name = f'{prefix}.{key.value}' if prefix else key.value
            if isinstance(value, yaml.MappingNode):
                walk(section, name, value)
            else:
                out[(section, name)] = lines[key.start_mark.line]

    root = yaml.compose(text)
    for key, body in (root.value if root is not None else []):
        for k, v in body.value:
            if k.value == 'ros__parameters' and isinstance(v, yaml.MappingNode):
                walk(key.value, '', v)
    return out


def _settings(path: Path) -> list[tuple[str, str, Any, str]]:
    """(section, name, value, line) of every value a params file sets."""
    text = path.read_text()
    data = yaml.safe_load(text) or {}
    lines = _lines(text)
    return [(section, name, value, lines[(section, name)])
            for section, body in data.items()
            for name, value in flatten_params((body or {}).get('ros__parameters') or {}).items()]


def _comment(line: str) -> str:
    return line.split('#', 1)[1] if '#' in line else ''


@pytest.mark.parametrize('node', sorted(SHIPPED))
def test_a_shipped_value_other_than_the_default_says_why(node):
    path = ROOT / SHIPPED[node]
    decl = DECLS[node]
    silent = []
    for section, name, value, line in _settings(path):
        if name in COMMON or _same(value, decl[name].default):
            continue
        if not _comment(line).strip():
            silent.append(f'{section} {name} = {value!r} (default {decl[name].default!r})')
    assert silent == [], f'{path.relative_to(ROOT)}: say why on the line of {silent}'


# Files loaded over the nodes' own (lab setups) or merged over them (the workstation's).
OVERLAYS = sorted(ROOT.glob('src/*/config/lab/*.yaml')) + sorted(
    ROOT.glob('src/hil_bridge/config/workstation_*.yaml'))
SHOWN = 'default, shown'


def _baseline(node: str, name: str, own: bool) -> Any:
    """The value ``name`` of ``node`` has without the file: the declaration's, or the shipped."""
    from hil_bridge.loop_nodes import shipped_params

    if name == 'use_sim_time':
        return False  # rclpy's default; no shipped file of a node sets it
    if own or node == 'workstation':
        return DECLS[node][name].default
    return shipped_params(node).get(name, DECLS[node][name].default)


@pytest.mark.parametrize('path', [ROOT / f for f in sorted(SHIPPED.values())] + OVERLAYS,
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_a_shipped_file_sets_no_value_equal_to_its_default(path):
    own = path.relative_to(ROOT).as_posix() in SHIPPED.values()
    settings = _settings(path)
    # What the file's /** section sets comes before a node's own section (the files' order).
    setup = {name: value for section, name, value, _ in settings if section in ('/**', '**')}
    restated = []
    for section, name, value, line in settings:
        if section in ('/**', '**'):
            nodes = [n for n, d in DECLS.items() if name in d] or ['*']
            equal = [n for n in nodes if n != '*' and _same(value, _baseline(n, name, own))]
        else:
            nodes = [_node_of(section)]
            base = setup[name] if name in setup else _baseline(nodes[0], name, own)
            equal = nodes if _same(value, base) else []
        if name == 'use_sim_time' and section in ('/**', '**'):
            equal = nodes = ['every node'] if _same(value, False) else []
        # A value under /** is the setup's: it restates a default only if it does so for every
        # node that declares it.
        if equal and len(equal) == len(nodes) and SHOWN not in _comment(line):
            restated.append(f'{section} {name} = {value!r} ({", ".join(equal)})')
    assert restated == [], (f'{path.relative_to(ROOT)}: values equal to their defaults, remove '
                            f'them (or write "{SHOWN}: <why>" on the line): {restated}')


@pytest.mark.parametrize('path', _params_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_shipped_files_name_their_nodes_in_any_namespace(path):
    """``/**/node``, not a bare ``node`` (which ROS applies only to a node in no namespace)."""
    data = yaml.safe_load(path.read_text()) or {}
    bare = [s for s in data if s not in ('/**', '**') and not s.startswith('/**/')]
    assert bare == [], f'{path.relative_to(ROOT)}: write /**/<node> for {bare}'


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
