"""Every command block a user is meant to type, run as written, with the outcome it promises.

Convention (docs/install.md, "Contributing: command blocks"):

* only fenced blocks tagged ``bash`` are commands to type; other blocks (no tag, ``python``,
  ``yaml``, ``text``) are not run;
* a bash block may be preceded (on the line just above its fence) by a marker
  ``<!-- readme-test: KEY=VALUE ... -->`` (shell quoting):

  - ``skip="why"``: illustrative, not run (a usage synopsis, a command that needs a lab);
  - ``expect="REGEX"`` (repeatable): the block's output must match (Python ``re.search``);
  - ``file=PATH``: the block must leave this file (relative to the working directory);
  - ``timeout=S``: the block must finish within S seconds (default 120);
  - ``stop-after=S``: the block runs a foreground program that runs until Ctrl-C: after S
    seconds what the block started gets SIGINT (Ctrl-C), then the checks apply;
  - ``stop-when="REGEX"``: with ``stop-after``, the S seconds count from when the output first
    matches (the program says it is ready; a busy machine may take long to start it);
  - ``new-session``: stop everything the earlier blocks left running first;

* the blocks of one file run in order in one bash session (variables and programs started with
  ``&`` carry over from block to block, as in a terminal), in a scratch folder that links the
  workspace's ``tools``, ``install``, ``.venv`` and ``src``; the last command of a block must exit
  0 unless an ``expect`` says what it prints;
* blocks that call ``ros2`` run only where ros2cli is installed.

The files: README.md, docs/lab.md and every package's README.md. The session runs in a ROS domain
of its own (``haptic_common.isolation.reserve_domain``).
"""

from __future__ import annotations

import os
import queue
import re
import shlex
import shutil
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import psutil
import pytest

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(r'^\s*<!--\s*readme-test:(.*?)-->\s*$')
FENCE = re.compile(r'^(\s*)```(\S*)\s*$')
KEYS = {'skip', 'expect', 'file', 'timeout', 'stop-after', 'stop-when', 'new-session'}
DEFAULT_TIMEOUT_S = 120.0
SENTINEL = '__readme_block_done__'


@dataclass
class Block:
    path: Path
    line: int
    lang: str
    text: str
    options: dict = field(default_factory=dict)
    expects: list[str] = field(default_factory=list)

    @property
    def where(self) -> str:
        return f'{self.path.relative_to(ROOT)}:{self.line}'


def _parse_marker(text: str, where: str) -> tuple[dict, list[str]]:
    options: dict = {}
    expects: list[str] = []
    for token in shlex.split(text):
        key, eq, value = token.partition('=')
        if key not in KEYS:
            raise ValueError(f'{where}: unknown readme-test key {key!r}; allowed: {sorted(KEYS)}')
        if key == 'expect':
            expects.append(value)
        elif key == 'new-session':
            options[key] = True
        else:
            if not eq or not value:
                raise ValueError(f'{where}: readme-test {key} needs a value')
            options[key] = value
    return options, expects


def blocks_of(path: Path) -> list[Block]:
    """The fenced blocks of a Markdown file with their markers."""
    lines = path.read_text().splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        start, lang = i, m.group(2)
        j = i + 1
        while j < len(lines) and not re.match(r'^\s*```\s*$', lines[j]):
            j += 1
        block = Block(path, start + 1, lang, '\n'.join(lines[start + 1:j]))
        k = start - 1
        while k >= 0 and not lines[k].strip():
            k -= 1
        marker = MARKER.match(lines[k]) if k >= 0 else None
        if marker:
            block.options, block.expects = _parse_marker(marker.group(1), block.where)
        out.append(block)
        i = j + 1
    return out


def documents() -> list[Path]:
    docs = [ROOT / 'README.md', ROOT / 'docs' / 'lab.md']
    docs += sorted(ROOT.glob('src/*/README.md'))
    return [d for d in docs if d.is_file()]


class Session:
    """One bash session in a scratch folder: blocks are typed into it one after the other."""

    def __init__(self, cwd: Path, env: dict):
        self.proc = subprocess.Popen(
            ['bash', '--norc', '--noprofile', '-s'], cwd=cwd, env=env, text=True,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            start_new_session=True, bufsize=1)
        self.lines: queue.Queue = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line)
        self.lines.put(None)

    def children(self) -> set[int]:
        try:
            return {p.pid for p in psutil.Process(self.proc.pid).children()}
        except psutil.NoSuchProcess:
            return set()

    def run(self, text: str, timeout: float, stop_after: float | None,
            stop_when: str | None = None) -> tuple[int | None, str]:
        """Type ``text``; returns (exit status of its last command or None on timeout, output)."""
        before = self.children()
        self.proc.stdin.write(f'{text}\necho "{SENTINEL} $?"\n')
        self.proc.stdin.flush()
        out: list[str] = []
        deadline = time.monotonic() + timeout
        interrupt_at = time.monotonic() + stop_after if stop_after and not stop_when else None
        while True:
            now = time.monotonic()
            if stop_when and interrupt_at is None and re.search(stop_when, ''.join(out)):
                interrupt_at, stop_when = now + stop_after, None
            if interrupt_at and now >= interrupt_at:
                for pid in self.children() - before:
                    _signal_tree(pid, signal.SIGINT)
                interrupt_at = None
                deadline = max(deadline, now + 30.0)
            if now >= deadline:
                return None, ''.join(out)
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            if line is None:
                return -1, ''.join(out)
            if line.startswith(SENTINEL):
                return int(line.split()[1]), ''.join(out)
            out.append(line)

    def stop_children(self) -> None:
        """Ctrl-C for everything the session left running, then kill what is left."""
        try:
            procs = psutil.Process(self.proc.pid).children(recursive=True)
        except psutil.NoSuchProcess:
            return
        for p in procs:
            try:
                p.send_signal(signal.SIGINT)
            except psutil.NoSuchProcess:
                pass
        _, alive = psutil.wait_procs(procs, timeout=10.0)
        for p in alive:
            try:
                p.kill()
            except psutil.NoSuchProcess:
                pass

    def close(self) -> None:
        self.stop_children()
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)


def _signal_tree(pid: int, sig: int) -> None:
    try:
        proc = psutil.Process(pid)
        for p in [proc, *proc.children(recursive=True)]:
            p.send_signal(sig)
    except psutil.NoSuchProcess:
        pass


def test_markers_are_well_formed():
    """Every bash block parses; a skipped one says why; tests would otherwise pass silently."""
    runnable = 0
    for doc in documents():
        for block in blocks_of(doc):
            if block.lang != 'bash' and block.options:
                pytest.fail(f'{block.where}: readme-test marker on a {block.lang or "plain"} '
                            'block (only bash blocks are run)')
            if block.lang == 'bash' and 'skip' not in block.options:
                runnable += 1
                float(block.options.get('timeout', DEFAULT_TIMEOUT_S))
                if 'stop-after' in block.options:
                    float(block.options['stop-after'])
                elif 'stop-when' in block.options:
                    pytest.fail(f'{block.where}: stop-when needs stop-after')
    assert runnable >= 3, 'the README has no command block that is run'


@pytest.mark.parametrize('doc', documents(), ids=lambda p: str(p.relative_to(ROOT)))
def test_command_blocks_work_as_written(doc, tmp_path):
    from haptic_common.isolation import process_environ, reserve_domain

    blocks = [b for b in blocks_of(doc) if b.lang == 'bash']
    if not blocks:
        pytest.skip(f'{doc.name} has no bash block')
    for name in ('tools', 'install', '.venv', 'src'):
        (tmp_path / name).symlink_to(ROOT / name)
    lease = reserve_domain()
    env = process_environ(lease.domain_id)
    env.pop('PYTEST_CURRENT_TEST', None)
    has_ros2 = shutil.which('ros2', path=env.get('PATH')) is not None
    session = Session(tmp_path, env)
    failures: list[str] = []
    ran = 0
    try:
        for block in blocks:
            if 'skip' in block.options:
                continue
            if re.search(r'(^|[\s;&|(])ros2\s', block.text) and not has_ros2:
                continue  # needs ros2cli, which the PyPI installation does not have
            if block.options.get('new-session'):
                t0 = time.monotonic()
                session.stop_children()
                print(f'{block.where}: earlier programs stopped in {time.monotonic() - t0:.1f} s')
            timeout = float(block.options.get('timeout', DEFAULT_TIMEOUT_S))
            stop_after = block.options.get('stop-after')
            t0 = time.monotonic()
            status, output = session.run(block.text, timeout,
                                         float(stop_after) if stop_after else None,
                                         block.options.get('stop-when'))
            print(f'{block.where}: exit {status} after {time.monotonic() - t0:.1f} s')
            ran += 1
            problems = []
            if status is None:
                problems.append(f'did not finish within {timeout:g} s')
            elif status != 0 and not block.expects and not stop_after:
                problems.append(f'exit status {status}')
            for pattern in block.expects:
                if not re.search(pattern, output):
                    problems.append(f'output does not match {pattern!r}')
            if 'file' in block.options and not (tmp_path / block.options['file']).exists():
                problems.append(f'{block.options["file"]} was not written')
            if problems:
                failures.append(f'{block.where}: {"; ".join(problems)}\n--- block:\n'
                                f'{block.text}\n--- output:\n{output[-3000:]}')
                break  # later blocks of a session depend on this one
    finally:
        t0 = time.monotonic()
        session.close()
        print(f'{doc.name}: session closed in {time.monotonic() - t0:.1f} s')
        lease.close()
    assert not failures, '\n\n'.join(failures)
    if not ran:
        pytest.skip(f'every bash block of {doc.name} is marked skip or needs ros2')
