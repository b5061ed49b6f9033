"""The two layers of hil_bridge: the signal layer and the experiment workbench.

The signal layer is the nodes a lab's loop runs and their cores; the experiment workbench
(hil_bridge.workbench) runs and analyses experiments on them. The workbench uses the signal
layer, not the other way round: no signal-layer module imports the workbench. The loop's node
table (hil_bridge.loop_nodes) is the only signal-layer module that imports the controllers and the
virtual environment, inside a function, to start them. Each layer has its own error base, both
``ValueError``.
"""

from __future__ import annotations

import ast
import importlib
import inspect
from pathlib import Path

import pytest

from hil_bridge.errors import SignalLayerError
from hil_bridge.workbench.errors import WorkbenchError

PACKAGE = Path(__file__).resolve().parents[1] / 'hil_bridge'
SIGNAL = sorted(p.stem for p in PACKAGE.glob('*.py') if p.stem != '__init__')
WORKBENCH = sorted(p.stem for p in (PACKAGE / 'workbench').glob('*.py') if p.stem != '__init__')
# The signal-layer module that starts the controllers and the virtual environment (lazily).
NODE_TABLE = 'loop_nodes'


def _workbench_imports(path: Path) -> tuple[list[str], list[str]]:
    """(module-level, lazy) imports of hil_bridge.workbench in a file."""
    tree = ast.parse(path.read_text(), str(path))
    top = set()
    for node in tree.body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            top.add(id(node))
    module_level, lazy = [], []
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f'{node.module}.{a.name}' for a in node.names]
        hits = [n for n in names if n.startswith('hil_bridge.workbench')]
        if hits:
            (module_level if id(node) in top else lazy).append(hits[0])
    return module_level, lazy


def test_the_modules_are_split_between_the_layers():
    assert {'force_sensor_node', 'torque_guard_node', 'udp_rig_node', 'recorder_node',
            'workstation', 'errors', 'loop_nodes'} <= set(SIGNAL)
    assert {'experiment', 'scenario', 'analysis', 'report', 'maps', 'stability', 'faults',
            'errors'} <= set(WORKBENCH)
    # Each layer has its own error base, in its own ``errors`` module; nothing else is in both.
    assert set(SIGNAL) & set(WORKBENCH) == {'errors'}, 'a module in both layers'


@pytest.mark.parametrize('module', SIGNAL)
def test_signal_layer_does_not_import_the_workbench(module):
    module_level, lazy = _workbench_imports(PACKAGE / f'{module}.py')
    assert not module_level + lazy, f'hil_bridge.{module} imports {module_level + lazy}'


@pytest.mark.parametrize('module', sorted(set(SIGNAL) - {NODE_TABLE}))
def test_signal_layer_runs_without_controllers_or_virtual_env(module):
    tree = ast.parse((PACKAGE / f'{module}.py').read_text())
    found = {n.module.split('.')[0] for n in ast.walk(tree)
             if isinstance(n, ast.ImportFrom) and n.level == 0 and n.module}
    found |= {a.name.split('.')[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
              for a in n.names}
    assert not found & {'haptic_controllers', 'virtual_env'}, f'hil_bridge.{module}'


def _errors(package: str, modules: list[str]) -> list[type]:
    out = []
    for name in modules:
        mod = importlib.import_module(f'{package}.{name}')
        out += [cls for _, cls in inspect.getmembers(mod, inspect.isclass)
                if issubclass(cls, Exception) and cls.__module__ == mod.__name__
                and not cls.__name__.startswith('_')]
    return out


def test_workbench_errors_derive_from_workbench_error():
    errors = _errors('hil_bridge.workbench', WORKBENCH)
    names = {cls.__name__ for cls in errors}
    assert {'WorkbenchError', 'ScenarioError', 'AnalysisError', 'StabilityError', 'BoundaryError',
            'RenderedImpedanceError', 'RecoveryError', 'BagReadError'} <= names
    for cls in errors:
        assert issubclass(cls, WorkbenchError), f'{cls.__module__}.{cls.__name__}'
        assert not issubclass(cls, SignalLayerError), f'{cls.__module__}.{cls.__name__}'
        assert issubclass(cls, ValueError)


def test_signal_layer_errors_are_not_workbench_errors():
    errors = _errors('hil_bridge', SIGNAL)
    names = {cls.__name__ for cls in errors}
    assert {'SignalLayerError', 'CalibrationError', 'GuardConfigError', 'FrameError',
            'RecordingError', 'GraphClientError'} <= names
    for cls in errors:
        assert not issubclass(cls, WorkbenchError), f'{cls.__module__}.{cls.__name__}'
        assert issubclass(cls, ValueError)
    assert issubclass(SignalLayerError, ValueError) and issubclass(WorkbenchError, ValueError)
