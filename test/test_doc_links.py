"""The documents' relative links lead somewhere: the file exists and, for ``file.md#anchor``, the
file has a heading with that anchor (GitHub's rule: lower case, punctuation dropped, spaces to
hyphens). The README's sections moved into docs/ and the package READMEs; a link to a section
that moved or was renamed fails here.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r'\[[^\]]*\]\(([^)\s]+)\)')
FENCE = re.compile(r'^\s*```')


def documents() -> list[Path]:
    return [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md')),
            *sorted(ROOT.glob('src/*/README.md'))]


def anchor(heading: str) -> str:
    text = heading.strip().lower()
    text = re.sub(r'[^\w\- ]', '', text)
    return text.replace(' ', '-')


def anchors_of(path: Path) -> set[str]:
    out, in_code = set(), False
    for line in path.read_text().splitlines():
        if FENCE.match(line):
            in_code = not in_code
        elif not in_code and line.startswith('#'):
            out.add(anchor(line.lstrip('#')))
    return out


def links_of(path: Path) -> list[str]:
    out, in_code = [], False
    for line in path.read_text().splitlines():
        if FENCE.match(line):
            in_code = not in_code
        elif not in_code:
            out += LINK.findall(line)
    return out


def test_anchor_rule():
    assert anchor(' The demo (`make demo`)') == 'the-demo-make-demo'
    assert anchor(' UDP frame, protocol version 1') == 'udp-frame-protocol-version-1'
    assert anchor(' Isolation: graphs kept apart') == 'isolation-graphs-kept-apart'


def test_relative_links_resolve():
    broken = []
    for doc in documents():
        for target in links_of(doc):
            if re.match(r'^[a-z]+:', target):
                continue  # http(s), mailto: not checked here
            file_part, _, frag = target.partition('#')
            dest = (doc.parent / file_part).resolve() if file_part else doc
            where = f'{doc.relative_to(ROOT)} -> {target}'
            if not dest.exists():
                broken.append(f'{where}: no such file')
            elif frag and dest.suffix == '.md' and frag not in anchors_of(dest):
                broken.append(f'{where}: no heading with that anchor')
    assert not broken, '\n'.join(broken)
