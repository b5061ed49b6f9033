"""Run every test of the workspace in one pytest session and print a summary.

Collects the packages' tests (src/*/test) and the workspace's integration tests (test/). Fails on
any failure and when no test was collected. Extra arguments are passed to pytest; test files or
folders among them (`make test PYTEST_ARGS=test/test_x.py`) replace the default collection.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


class _Counter:
    def __init__(self) -> None:
        self.collected = 0

    def pytest_collection_finish(self, session: pytest.Session) -> None:
        self.collected = len(session.items)


def main(argv: list[str]) -> int:
    """Run the tests in a ROS domain leased for this session; return pytest's exit code."""
    from haptic_common.isolation import process_environ, reserve_domain

    # The session's processes and harnesses share a domain that no other graph on this machine
    # holds (a second test run, a benchmark, an experiment), with localhost discovery; in-process
    # graphs are isolated further (discovery off, see haptic_common.isolation).
    lease = reserve_domain()
    os.environ.update(process_environ(lease.domain_id))
    print(f'make test: ROS domain {lease.domain_id}, discovery '
          f'{os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"]}')
    # Test files or folders among the arguments: run only those; otherwise every test.
    chosen = [a for a in argv if not a.startswith('-') and Path(a.split('::')[0]).exists()]
    if chosen:
        paths, argv = [], list(argv)
    else:
        paths = sorted(str(p) for p in ROOT.glob('src/*/test') if p.is_dir())
        paths.append(str(ROOT / 'test'))
    counter = _Counter()
    code = pytest.main(
        ['--import-mode=importlib', '-p', 'no:cacheprovider', '-q', '-rfEs', *paths, *argv],
        plugins=[counter],
    )
    print(f'make test: {counter.collected} tests collected, pytest exit code {int(code)}')
    if code == pytest.ExitCode.NO_TESTS_COLLECTED or counter.collected == 0:
        print('make test: FAILED, no test was collected', file=sys.stderr)
        return 1
    return int(code)


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
