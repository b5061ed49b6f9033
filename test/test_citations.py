"""Sources are cited by author and equation (docs/references.md), never by a file name outside
the repository.

A reader of the repository has docs/references.md, not the extracted texts or the design notes
the project was built from: a citation by a source's number or by a design file's name means
nothing to them. (The names are written in pieces below, so that this file does not cite them.)
Every tracked (or new, not ignored) text file is scanned; every "Author et al. YEAR" /
"Author and Author YEAR" citation must be a short form of docs/references.md.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
THIS = Path(__file__).resolve()
BINARY = {'.png', '.jpg', '.jpeg', '.pdf', '.mcap', '.db3', '.gz', '.zip', '.npz', '.npy'}
SKIP_DIRS = {'.git', '.venv', 'build', 'install', 'log', 'results', '__pycache__'}

# Names of documents that are not in the repository, and citations by such names.
FORBIDDEN = {
    'extracted source file name': re.compile(r'\b00[0-9]_[0-9a-f]{6,}'),
    'numbered source': re.compile(r'\b(?:seeds?|thesis|slides|paper|source)\s+0[0]\d\b',
                                  re.IGNORECASE),
    'a source called "the seed"':
        re.compile(r"\bseed's\b|\bthe seeds\b|\bseeds?\s+(?:eqs?|section|table|appendix|fig)\b",
                   re.IGNORECASE),
    'design note outside the repository':
        re.compile(r'\b(?:ARCHI[T]ECTURE|S[T]YLE)\.md\b|ROS2_FROM_[P]YPI'),
    'path outside the repository': re.compile(r'/work/s[h]ared|\.\./(?:s[e]eds|d[e]sign)\b'),
}
CITATION = re.compile(
    r"\b([A-Z][a-z]+(?:-[A-Z][a-z]+)?) (et al\.|(?:and|&) [A-Z][a-z]+(?:-[A-Z][a-z]+)?),? "
    r"\(?((?:19|20)\d\d)\b")


def tracked_files() -> list[Path]:
    try:
        cmd = ['git', 'ls-files', '-z', '--cached', '--others', '--exclude-standard']
        out = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True).stdout.decode()
        files = [ROOT / f for f in out.split('\0') if f]
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: the source tree
        files = [p for p in ROOT.rglob('*')
                 if p.is_file() and not SKIP_DIRS.intersection(p.relative_to(ROOT).parts)]
    texts = []
    for f in files:
        if f.resolve() == THIS or f.suffix.lower() in BINARY or not f.is_file():
            continue
        texts.append(f)
    return texts


def _text(path: Path) -> str | None:
    try:
        return path.read_text(encoding='utf-8')
    except UnicodeDecodeError:
        return None


def test_the_patterns_catch_what_they_are_for():
    """The check can fail: each pattern finds its example, and an RNG seed is left alone."""
    examples = {
        'extracted source file name': 'see 00' + '3_d507826da6a1566f.txt',
        'numbered source': 'as in thesis ' + '001, eq 3.18',
        'a source called "the seed"': "the seed" + "'s Table 1 baseline",
        'design note outside the repository': 'errata in ' + 'ARCHI' + 'TECTURE.md',
        'path outside the repository': 'see ../' + 'seeds/README.md',
    }
    for name, text in examples.items():
        assert FORBIDDEN[name].search(text), name
    for fine in ('seed of the sensor noise', 'the `seed` parameter', 'Keemink et al. 2018, eq 7',
                 'docs/architecture.md'):
        assert not any(p.search(fine) for p in FORBIDDEN.values()), fine
    assert CITATION.search('as Keemink et al. 2018, eq 7 shows').group(1, 3) == ('Keemink', '2018')


def test_no_file_cites_a_document_outside_the_repository():
    files = tracked_files()
    assert len(files) > 50, 'the scan found almost no files'
    hits = []
    for path in files:
        text = _text(path)
        if text is None:
            continue
        for lineno, line in enumerate(text.splitlines(), 1):
            for name, pattern in FORBIDDEN.items():
                m = pattern.search(line)
                if m:
                    hits.append(f'{path.relative_to(ROOT)}:{lineno}: {name}: {m.group(0)!r}')
    assert not hits, ('cite the sources by author and equation (docs/references.md):\n'
                      + '\n'.join(hits))


def test_every_author_year_citation_is_in_the_references():
    references = (ROOT / 'docs' / 'references.md').read_text()
    short_forms = set(re.findall(r'^\| ([^|]+?) \|', references, flags=re.MULTILINE))
    known = {(f.split()[0], f.split()[-1]) for f in short_forms if re.search(r'\d{4}$', f)}
    assert ('Keemink', '2018') in known and ('Wen,', 'thesis') not in known
    missing = []
    for path in tracked_files():
        if path == ROOT / 'docs' / 'references.md':
            continue  # the list itself (its venues read like citations)
        text = _text(path)
        if text is None:
            continue
        for m in CITATION.finditer(text):
            if (m.group(1), m.group(3)) not in known:
                missing.append(f'{path.relative_to(ROOT)}: {m.group(0)!r}')
    assert not missing, 'citations without an entry in docs/references.md:\n' + '\n'.join(missing)


@pytest.mark.parametrize('row', ['Wen, thesis', 'Bouri 2024', 'Lee et al. 2004',
                                 'Keemink et al. 2018', 'the inertia-reduction paper'])
def test_the_main_sources_have_full_citations(row):
    """Authors (where the source has them), title in quotes, venue and year."""
    references = (ROOT / 'docs' / 'references.md').read_text()
    line = next((ln for ln in references.splitlines() if ln.startswith(f'| {row} |')), None)
    assert line is not None, f'docs/references.md has no row {row!r}'
    cells = [c.strip() for c in line.strip('|').split('|')]
    assert re.search(r'"[^"]{10,}"', cells[1]), f'{row}: no title'
    assert re.search(r'\b(?:19|20)\d\d\b|year', cells[1]), f'{row}: no year'
