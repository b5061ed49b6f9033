"""Run every benchmark script bench/bench_*.py in turn; each prints its own figures."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    """Run the benchmarks in a ROS domain leased for this run; 1 if one failed."""
    from haptic_common.isolation import process_environ, reserve_domain

    lease = reserve_domain()  # no other graph on this machine is heard while measuring
    env = process_environ(lease.domain_id)
    scripts = sorted((ROOT / 'bench').glob('bench_*.py'))
    if not scripts:
        print('make bench: no benchmark found in bench/', file=sys.stderr)
        return 1
    failed = []
    for script in scripts:
        print(f'=== {script.name}', flush=True)
        if subprocess.run([sys.executable, str(script)], cwd=ROOT, env=env).returncode != 0:
            failed.append(script.name)
    if failed:
        print(f'make bench: failed: {", ".join(failed)}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
