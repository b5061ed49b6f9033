"""Parameter tables of the documentation, generated from the nodes' declarations.

Every Markdown file of the project (``README.md``, ``docs/*.md``, ``src/*/README.md``) may hold,
once per node, a pair of markers::

    <!-- params:begin NODE_NAME -->
    <!-- params:end NODE_NAME -->

between which this module writes the node's table (name, type, default, unit, range or
choices, read-only, description) from its :class:`haptic_common.params.NodeParams`.

Usage (from the repository's root)::

    python -m haptic_common.params_doc            # rewrite the tables
    python -m haptic_common.params_doc --check    # exit 1 when a table differs from its node's

The declarations are imported by name (:data:`DECLARATIONS`), so this module itself imports no
other package of the workstation.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from collections.abc import Iterable
from pathlib import Path

from haptic_common.params import NodeParams, ParamSpec

__all__ = ['COMMAND', 'DECLARATIONS', 'declarations', 'doc_files', 'drifted', 'marked_nodes',
           'render', 'table', 'main']

# Where each node's declaration lives: 'module:attribute'.
DECLARATIONS = (
    'haptic_device_sim.params:DEVICE',
    'virtual_env.params:VIRTUAL_ENV',
    'haptic_controllers.params:IMPEDANCE',
    'haptic_controllers.params:ADMITTANCE',
    'hil_bridge.params:FORCE_SENSOR',
    'hil_bridge.params:TORQUE_GUARD',
    'hil_bridge.params:UDP_RIG',
    'hil_bridge.params:RECORDER',
    'hil_bridge.params:WORKSTATION',
)
COMMAND = 'python -m haptic_common.params_doc'
_MARKERS = re.compile(
    r'(<!-- params:begin (?P<node>[A-Za-z0-9_]+) -->\n)(?P<body>.*?)'
    r'(<!-- params:end (?P=node) -->)', re.DOTALL)
_HEADER = ('| Name | Type | Default | Unit | Range / choices | Read-only | Description |\n'
           '|---|---|---|---|---|---|---|\n')


def declarations() -> dict[str, NodeParams]:
    """Node name -> declaration, for every node of :data:`DECLARATIONS`."""
    out = {}
    for ref in DECLARATIONS:
        module, attr = ref.split(':')
        decl = getattr(importlib.import_module(module), attr)
        out[decl.node] = decl
    return out


def _cell(text: str) -> str:
    return text.replace('|', '\\|').replace('\n', ' ')


def _row(spec: ParamSpec) -> str:
    cells = (f'`{spec.name}`', spec.type, f'`{spec.default_text()}`', spec.unit,
             spec.range_text(), 'yes' if spec.read_only else '', spec.description)
    return '| ' + ' | '.join(_cell(c) for c in cells) + ' |\n'


def table(decl: NodeParams) -> str:
    """The Markdown table of one node's parameters (ends with a newline)."""
    return _HEADER + ''.join(_row(s) for s in decl)


def render(text: str, decls: dict[str, NodeParams]) -> str:
    """``text`` with the table of every marked node rewritten.

    Raises:
        KeyError: a marker names a node that has no declaration.
    """
    def fill(m: re.Match) -> str:
        node = m.group('node')
        if node not in decls:
            raise KeyError(f'params marker for {node!r}: no such node; declared: '
                           f'{", ".join(sorted(decls))}')
        return m.group(1) + table(decls[node]) + m.group(4)

    return _MARKERS.sub(fill, text)


def marked_nodes(text: str) -> list[str]:
    """The nodes whose markers ``text`` holds."""
    return [m.group('node') for m in _MARKERS.finditer(text)]


def doc_files(root: Path) -> list[Path]:
    """The project's Markdown files that may carry tables."""
    files = [root / 'README.md', *sorted((root / 'docs').glob('*.md')),
             *sorted(root.glob('src/*/README.md'))]
    return [f for f in files if f.is_file()]


def drifted(files: Iterable[Path], decls: dict[str, NodeParams]) -> list[Path]:
    """The files whose tables differ from what :func:`render` would write."""
    return [f for f in files if render(f.read_text(), decls) != f.read_text()]


def main(argv: list[str] | None = None) -> int:
    """Command line (module docstring)."""
    parser = argparse.ArgumentParser(prog=COMMAND, description=__doc__.splitlines()[0])
    parser.add_argument('root', nargs='?', default='.', type=Path,
                        help='repository root (default: the current directory)')
    parser.add_argument('--check', action='store_true',
                        help='write nothing; exit 1 when a table is out of date')
    args = parser.parse_args(argv)
    decls = declarations()
    files = doc_files(args.root)
    stale = drifted(files, decls)
    if args.check:
        for f in stale:
            print(f'{f}: parameter tables out of date; regenerate with: {COMMAND}',
                  file=sys.stderr)
        return 1 if stale else 0
    for f in stale:
        f.write_text(render(f.read_text(), decls))
        print(f'{f}: tables rewritten')
    marked = {n for f in files for n in marked_nodes(f.read_text())}
    for node in sorted(set(decls) - marked):
        print(f'note: no table of {node} (add the markers for it)', file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
