"""Throughput of a stability map: seconds per point with 1 and 2 local workers.

Also the projected time of the 20 x 15 Z-width map at 1 kHz with 1.5 s per point (target: under
5 minutes on 2 cores).

The points are those of ``zwidth_open_loop``'s linear condition (a 4 x 2 corner of the grid by
default); the load average of the machine is printed with the figures, since the machine is
shared.

    python bench/bench_maps.py [--points 8] [--duration 1.5]
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def main() -> int:
    """Run the points with 1 and 2 workers and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--points', type=int, default=8, help='points per case')
    parser.add_argument('--duration', type=float, default=1.5, help='simulated s per point')
    args = parser.parse_args()
    from hil_bridge.workbench import maps

    sc = maps.load_map('zwidth_open_loop')
    setup = maps.condition_setup(sc, sc.conditions[0])
    setup['duration'] = args.duration
    xs, ys = maps.grid_values(sc)
    tasks = [maps.point_task(sc, setup, x, y) for y in ys[:2] for x in xs[::3]][:args.points]
    per_point = {}
    for workers in (1, 2):
        load = os.getloadavg()[0]
        t0 = time.monotonic()
        results = maps.run_tasks(tasks, workers=workers)
        wall = time.monotonic() - t0
        per_point[workers] = wall / len(tasks)
        errors = sum(r['class'] == 'error' for r in results)
        print(f'{workers} worker(s): {len(tasks)} points x {args.duration:g} s in {wall:.1f} s '
              f'wall, {per_point[workers]:.2f} s/point ({errors} errors; load average '
              f'{load:.1f} at the start)')
    speedup = per_point[1] / per_point[2]
    print(f'speed-up of 2 workers over 1: {speedup:.2f}')
    total = 20 * 15 * per_point[2]
    print(f'20 x 15 map projected on 2 workers: {total / 60:.1f} min (target < 5 min)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
