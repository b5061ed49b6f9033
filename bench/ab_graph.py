"""The graph in one process, lockstep, recorder off / on, code variants run alternately.

The machine's speed varies from one minute to the next (it is shared), so a before/after
comparison runs each case several times, the variants one after the other, and compares medians.
A variant is the code as built (``now``) or a folder of sources put first on ``PYTHONPATH``
(e.g. a ``git archive`` of an earlier commit's ``src/hil_bridge``: ``NAME=FOLDER``). Each run is
a process of its own (:func:`bench_speed.bench_graph`, 2000 samples after a warm-up); its CPU
time per sample counts every thread of the graph's process and, for the recorder on, the
processes it started (a writer process).

    python bench/ab_graph.py [--runs 5] [--samples 2000] [--variant before=/tmp/src/hil_bridge]
                             [--controllers impedance,admittance] [--cases off,on]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

ONE_RUN = """
import json, sys, time
import psutil
sys.path.insert(0, {bench!r})
import bench_speed
_me = psutil.Process()


def _cpu():  # this process's CPU time and its children's (a writer process)
    t = _me.cpu_times()
    total = t.user + t.system
    for child in _me.children(recursive=True):
        try:
            c = child.cpu_times()
            total += c.user + c.system
        except psutil.Error:
            pass
    return total


time.process_time = _cpu
out = bench_speed.bench_graph({controller!r}, {samples}, {record})
print('RESULT ' + json.dumps(out))
"""


def run_once(path: str | None, controller: str, samples: int, record: bool) -> dict:
    """One bench_graph run in a fresh process, with ``path`` first on PYTHONPATH."""
    env = dict(os.environ)
    if path:
        env['PYTHONPATH'] = path + os.pathsep + env.get('PYTHONPATH', '')
    code = ONE_RUN.format(bench=str(ROOT / 'bench'), controller=controller, samples=samples,
                          record=record)
    proc = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                          text=True, timeout=900)
    for line in proc.stdout.splitlines():
        if line.startswith('RESULT '):
            return json.loads(line[7:])
    return {'error': (proc.stderr or proc.stdout)[-2000:]}


def main() -> int:
    """Run the cases alternately, print each run and the medians."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=5)
    ap.add_argument('--samples', type=int, default=2000)
    ap.add_argument('--variant', action='append', default=[],
                    help='NAME=FOLDER put first on PYTHONPATH (repeatable); "now" always runs')
    ap.add_argument('--controllers', default='impedance,admittance')
    ap.add_argument('--cases', default='off,on', help='recorder off and/or on')
    ap.add_argument('--no-now', action='store_true', help='only the --variant folders')
    ap.add_argument('--out', default='')
    args = ap.parse_args()
    variants = [tuple(v.split('=', 1)) for v in args.variant]
    if not args.no_now:
        variants.append(('now', ''))
    cases = [(c, r == 'on') for c in args.controllers.split(',') for r in args.cases.split(',')]
    results: dict = {}
    print(f'load average {os.getloadavg()[0]:.2f}', flush=True)
    for i in range(args.runs):
        for controller, record in cases:
            for name, path in variants:
                key = f'{controller} recorder {"on" if record else "off"} {name}'
                r = run_once(path or None, controller, args.samples, record)
                results.setdefault(key, []).append(r)
                if 'error' in r:
                    print(f'{i} {key}: ERROR {r["error"]}', flush=True)
                    continue
                print(f'{i} {key:<34} wall {r["us_per_sample"]:6.0f} cpu '
                      f'{r["cpu_us_per_sample"]:6.0f} us/sample'
                      + (f' dropped {r["recorder_dropped"]}' if record else '')
                      + f'  (load {os.getloadavg()[0]:.2f})', flush=True)
    print(f'\nmedians of {args.runs} runs ({time.strftime("%H:%M:%S")}, load '
          f'{os.getloadavg()[0]:.2f}):')
    print('| case | wall us/sample | sim-s/wall-s | CPU us/sample | dropped |')
    print('|---|---|---|---|---|')
    for key, runs in results.items():
        ok = [r for r in runs if 'error' not in r]
        if not ok:
            print(f'| {key} | error | | | |')
            continue
        wall = statistics.median(r['us_per_sample'] for r in ok)
        cpu = statistics.median(r['cpu_us_per_sample'] for r in ok)
        dropped = max(r.get('recorder_dropped', 0) for r in ok)
        print(f'| {key} | {wall:.0f} | {1e3 / wall:.2f} | {cpu:.0f} | '
              f'{dropped if "on" in key.split()[2] else ""} |')
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
