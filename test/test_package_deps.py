"""Every package.xml declares what its code and its tests import, and the packages form no cycle.

The imports of each package's Python files (``ast``: module-level and lazy ones, in functions)
are mapped to ROS package or rosdep keys (:data:`KEYS`); the code's keys must be ``<depend>`` or
``<exec_depend>``, the tests' (``src/<package>/test``) also may be ``<test_depend>``. The
standard library and the package's own modules need no declaration; ``setup.py`` is the
ament_python build's and is left out. A module that is not in :data:`KEYS` fails the test, so a
new third-party import is given its key here and in the package.xml.

The dependency graph: ``haptic_msgs`` (interfaces and ``haptic_common``) depends on no other
package of the workspace; the simulator, the virtual environment and the controllers never run
on ``hil_bridge``; and ``haptic_common`` pulls in neither the simulator, the controllers, the
workbench nor Pinocchio, so that a rig deployment gets the generic helpers without them.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'src'
PROJECT = ('haptic_msgs', 'haptic_device_sim', 'virtual_env', 'haptic_controllers', 'hil_bridge')
# Top-level Python module -> the key that a package.xml declares for it.
KEYS = {
    # ROS 2 packages
    **{m: m for m in ('rclpy', 'sensor_msgs', 'std_msgs', 'geometry_msgs', 'builtin_interfaces',
                      'rcl_interfaces', 'rosgraph_msgs', 'std_srvs', 'diagnostic_msgs',
                      'ament_index_python', 'rosidl_parser', 'launch', 'launch_ros')},
    # the workspace's packages; haptic_common is installed by haptic_msgs
    **{m: m for m in PROJECT},
    'haptic_common': 'haptic_msgs',
    # rosdep keys of the Python libraries
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'pinocchio': 'pinocchio',
    'rosbags': 'python3-rosbags-pip',
    'hypothesis': 'python3-hypothesis',
    'dask': 'python3-dask',
    'distributed': 'python3-dask',
    'control': 'python3-control',
    'psutil': 'python3-psutil',
    'pytest': 'python3-pytest',
}
STDLIB = frozenset(sys.stdlib_module_names) | {'__future__'}


def manifest(package: str, src: Path = SRC) -> dict[str, set[str]]:
    """``{'exec': keys, 'test': keys}`` of ``src/<package>/package.xml`` (``<depend>`` is both)."""
    pkg = parse_package(src / package / 'package.xml')
    pkg.evaluate_conditions(os.environ)

    def keys(deps) -> set[str]:
        return {d.name for d in deps if d.evaluated_condition is not False}

    return {'exec': keys(pkg.exec_depends), 'test': keys(pkg.test_depends)}


def own_modules(package: str, src: Path = SRC) -> set[str]:
    """The top-level Python packages that ``src/<package>`` installs."""
    return {p.parent.name for p in (src / package).glob('*/__init__.py')}


def imports(path: Path) -> set[str]:
    """Top-level names of the absolute imports of a Python file, lazy ones included."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split('.')[0])
    return out


def python_files(package: str, tests: bool, src: Path = SRC) -> list[Path]:
    """The package's code (``tests=False``, setup.py left out) or its test files."""
    base = src / package
    files = sorted(base.rglob('*.py'))
    in_test = [f for f in files if f.relative_to(base).parts[0] == 'test']
    if tests:
        return in_test
    return [f for f in files if f not in in_test and f.name != 'setup.py']


def required(package: str, tests: bool, src: Path = SRC) -> dict[str, list[str]]:
    """``{key: [file, ...]}`` of the keys that the package's code or tests need declared."""
    own = own_modules(package, src)
    out: dict[str, list[str]] = {}
    for path in python_files(package, tests, src):
        for module in sorted(imports(path) - STDLIB - own):
            if module not in KEYS:
                pytest.fail(f'{path} imports {module!r}, which has no '
                            f'package.xml key in {Path(__file__).name} KEYS: add it there and '
                            f'declare it in src/{package}/package.xml')
            if KEYS[module] != package:
                out.setdefault(KEYS[module], []).append(str(path.relative_to(src / package)))
    return out


def missing(package: str, tests: bool, src: Path = SRC) -> list[str]:
    """What src/<package>/package.xml lacks for its code or tests, one line per key."""
    declared = manifest(package, src)
    allowed = declared['exec'] | (declared['test'] if tests else set())
    tag = 'test_depend' if tests else 'exec_depend'
    return [f'<{tag}>{key}</{tag}> (imported by {", ".join(sorted(set(files)))})'
            for key, files in sorted(required(package, tests, src).items())
            if key not in allowed]


def run_graph() -> dict[str, set[str]]:
    """``{package: {project package it depends on at run time}}``."""
    return {p: manifest(p)['exec'] & set(PROJECT) for p in PROJECT}


@pytest.mark.parametrize('package', PROJECT)
def test_code_imports_are_declared(package):
    lacking = missing(package, tests=False)
    assert not lacking, f'src/{package}/package.xml lacks ' + '; '.join(lacking)


@pytest.mark.parametrize('package', PROJECT)
def test_test_imports_are_declared(package):
    lacking = missing(package, tests=True)
    assert not lacking, f'src/{package}/package.xml lacks ' + '; '.join(lacking)


def test_the_scan_reports_what_a_package_xml_lacks(tmp_path):
    """A lazy import counts; relative imports, the standard library and own modules do not."""
    pkg = tmp_path / 'demo_pkg'
    (pkg / 'demo_pkg').mkdir(parents=True)
    (pkg / 'test').mkdir()
    (pkg / 'package.xml').write_text(
        '<package format="3"><name>demo_pkg</name><version>0.1.0</version>'
        '<description>d</description><maintainer email="m@example.org">m</maintainer>'
        '<license>Apache-2.0</license><exec_depend>rclpy</exec_depend>'
        '<test_depend>python3-pytest</test_depend></package>')
    (pkg / 'demo_pkg' / '__init__.py').write_text('')
    (pkg / 'demo_pkg' / 'core.py').write_text(
        'import os\nimport rclpy\nfrom . import sibling\nfrom demo_pkg import core\n\n\n'
        'def f():\n    import scipy.signal\n    from haptic_common.timing import ExactTimeSync\n')
    (pkg / 'test' / 'test_core.py').write_text(
        'import pytest\nfrom hil_bridge.workbench import experiment\n')
    (pkg / 'setup.py').write_text('from setuptools import setup\n')
    assert imports(pkg / 'demo_pkg' / 'core.py') == {'os', 'rclpy', 'demo_pkg', 'scipy',
                                                     'haptic_common'}
    assert missing('demo_pkg', False, tmp_path) == [
        '<exec_depend>haptic_msgs</exec_depend> (imported by demo_pkg/core.py)',
        '<exec_depend>python3-scipy</exec_depend> (imported by demo_pkg/core.py)']
    assert missing('demo_pkg', True, tmp_path) == [
        '<test_depend>hil_bridge</test_depend> (imported by test/test_core.py)']
    (pkg / 'test' / 'test_core.py').write_text('import left_pad\n')
    with pytest.raises(pytest.fail.Exception, match="'left_pad', which has no package.xml key"):
        missing('demo_pkg', True, tmp_path)


def test_no_cycle_between_the_packages():
    graph = run_graph()
    state: dict[str, str] = {}

    def visit(p: str, path: list[str]) -> None:
        state[p] = 'open'
        for q in sorted(graph[p]):
            assert state.get(q) != 'open', f'dependency cycle: {" -> ".join(path + [p, q])}'
            if q not in state:
                visit(q, path + [p])
        state[p] = 'done'

    for p in PROJECT:
        if p not in state:
            visit(p, [])
    assert not graph['haptic_msgs'], f'haptic_msgs depends on {graph["haptic_msgs"]}'
    for p in ('haptic_device_sim', 'virtual_env', 'haptic_controllers'):
        assert 'hil_bridge' not in graph[p], f'{p} must not run on hil_bridge'


def test_haptic_common_imports_no_simulator_controller_workbench_or_pinocchio():
    forbidden = {'haptic_device_sim', 'haptic_controllers', 'virtual_env', 'hil_bridge',
                 'pinocchio'}
    for path in sorted((SRC / 'haptic_msgs' / 'haptic_common').rglob('*.py')):
        found = imports(path) & forbidden
        assert not found, f'{path.relative_to(ROOT)} imports {sorted(found)}'
    # Transitively too: importing every module loads none of them.
    modules = sorted(p.stem for p in (SRC / 'haptic_msgs' / 'haptic_common').glob('*.py')
                     if p.stem != '__init__')
    code = ('import importlib, sys\n'
            f'for m in {modules!r}:\n'
            '    importlib.import_module("haptic_common." + m)\n'
            'print(" ".join(sorted({n.split(".")[0] for n in sys.modules})))\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120, env=dict(os.environ), check=True).stdout
    loaded = set(out.split()) & forbidden
    assert not loaded, f'importing haptic_common loads {sorted(loaded)}'
