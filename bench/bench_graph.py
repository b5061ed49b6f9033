"""Simulated seconds per wall second of the whole graph at 1 kHz (open-loop impedance, holds).

In one process (all nodes in one EventsExecutor, lockstep), without and with the recorder, and
with every node as its own process (``--processes`` of haptic_experiment, recorder on).

    python bench/bench_graph.py [--seconds 3] [--skip-processes]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    """Run the cases and print their figures."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--seconds', type=float, default=3.0, help='simulated seconds per run')
    parser.add_argument('--skip-processes', action='store_true')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from hil_bridge import experiment
    from hil_bridge.scenario import RunPoint

    def point(duration: float) -> RunPoint:
        return RunPoint(
            index=0, label='bench', sample_rate=1000.0,
            params={'virtual_env': {'model': 'mbk', 'K': 200.0, 'B': 40.0, 'M': 2.0},
                    'impedance_controller': {'variant': 'open_loop'}},
            operator={'profile': 'sinusoid', 'amplitude': 0.02, 'frequency_hz': 0.5,
                      'direction': [1.0, 0.0]},
            duration=duration, settle_s=0.1, theory='ve_wrench', controller='impedance',
        )

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cases = [('in-process, recorder off', False, False),
                 ('in-process, recorder on', False, True)]
        if not args.skip_processes:
            cases.append(('processes, recorder on', True, True))
        print(f'whole graph at 1 kHz, {args.seconds:g} s simulated per case, '
              f'{os.cpu_count()} CPUs')
        for i, (name, processes, record) in enumerate(cases):
            bag = tmp / f'bag{i}'
            p = point(args.seconds)
            if processes:
                info = experiment.run_processes(p, bag)
            else:
                info = experiment.run_in_process(p, bag, record=record)
            ratio = args.seconds / info['run_wall_s']
            dropped = (info.get('recorder') or {}).get('total_dropped', 0)
            print(f'{name:<28} {ratio:6.2f} sim-s/wall-s  ({info["run_wall_s"]:.2f} s wall, '
                  f'missed commands {info["missed_commands"]}, recorder drops {dropped})',
                  flush=True)
    return 0


if __name__ == '__main__':
    t0 = time.monotonic()
    code = main()
    print(f'bench_graph: {time.monotonic() - t0:.0f} s')
    sys.exit(code)
