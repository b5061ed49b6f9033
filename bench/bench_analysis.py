"""Memory and time of the analysis of long recordings, and memory of ``haptic_experiment run``.

1. A recording of the whole loop at 1 kHz (the recorder's default topics, one message per topic
   and sample, 13 topics) is synthesised by writing serialized messages with rosbags, for
   ``--minutes`` minutes (default 10: 7.8 million messages). Each reading runs in a fresh
   process that reports its peak resident memory (``ru_maxrss``) above the interpreter with
   numpy, rosbags and the analysis imported, and its wall time:
   ``load_bag`` of the whole bag, of three topics, and of a 10 s window; the message-by-message
   reader (``bagstream.read_decoded``, what ``load_bag`` was) on the first 20 s only, for
   comparison.
2. ``haptic_experiment run`` (in process, lockstep, with the report and plots) of one scenario
   at two durations: peak resident memory of the process and its growth per simulated second.

    python bench/bench_analysis.py [--minutes 10] [--skip-experiment]

Targets (the lab's): analysing 10 minutes peaks below 1.5 GB and takes under a minute;
``haptic_experiment run`` grows by at most 2 MB per simulated second.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RATE = 1000.0
# Topics of the loop, one message per sample each (the recorder's defaults without the operator
# topics, which an experiment does not always publish, and the parameter events).
SKIP = ('/operator/target', '/operator/wrench', '/parameter_events')


def _default_message(store, msgtype: str):
    """A message of ``msgtype`` with two-joint arrays, names and zeros."""
    _, fields = store.fielddefs[msgtype]
    values = {}
    for name, (nodetype, detail) in fields:
        kind = nodetype.value
        if kind == 1:
            base = detail[0]
            values[name] = ('base_link' if name == 'frame_id' else name) if base == 'string' else (
                False if base == 'bool' else 0.0 if base.startswith('float') else 0)
        elif kind == 2:
            values[name] = _default_message(store, detail)
        else:
            (elem, elem_detail), _ = detail
            if elem.value == 1 and elem_detail[0] == 'string':
                values[name] = ['joint1', 'joint2']
            elif elem.value == 1:
                base = elem_detail[0]
                dtype = {'bool': bool, 'byte': 'u1', 'char': 'u1', 'octet': 'u1'}.get(base, base)
                values[name] = np.zeros(2, dtype=dtype)
            else:
                values[name] = []
    return store.types[msgtype](**values)


def write_bag(path: Path, seconds: float) -> tuple[int, float]:
    """The synthetic whole-loop recording; returns (messages, wall time [s])."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from hil_bridge.recorder import BAG_VERSION, DEFAULT_TOPICS, haptic_typestore

    store = haptic_typestore()
    # The recorder's topics as a graph without a namespace resolves them.
    resolved = {t if t.startswith('/') else f'/{t}': m for t, m in DEFAULT_TOPICS.items()}
    topics = {t: m for t, m in resolved.items() if t not in SKIP}
    templates = {t: np.frombuffer(bytes(store.serialize_cdr(_default_message(store, m), m)),
                                  np.uint8) for t, m in topics.items()}
    varying = {t for t, m in topics.items()
               if store.fielddefs[m][1][-1][1][0].value == 1
               and store.fielddefs[m][1][-1][1][1][0] in ('float64', 'uint64', 'int64')}
    n = int(seconds * RATE)
    t0 = time.monotonic()
    writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns = {t: writer.add_connection(t, m, typestore=store) for t, m in topics.items()}
    chunk = 20_000
    rng = np.random.default_rng(0)
    for first in range(0, n, chunk):
        k = np.arange(first + 1, min(first + chunk, n) + 1)
        ns = (k * (1e9 / RATE)).astype(np.int64)
        sec, nsec = (ns // 1_000_000_000).astype('<i4'), (ns % 1_000_000_000).astype('<u4')
        blocks = {}
        for topic, tpl in templates.items():
            block = np.tile(tpl, (len(k), 1))
            block[:, 4:8] = sec.view(np.uint8).reshape(-1, 4)
            block[:, 8:12] = nsec.view(np.uint8).reshape(-1, 4)
            if topic in varying:  # changing data in the last field, a float64 or a count

                block[:, -8:] = rng.random(len(k)).view(np.uint8).reshape(-1, 8)
            blocks[topic] = block
        for i in range(len(k)):
            stamp = int(ns[i])
            for topic, block in blocks.items():
                writer.write(conns[topic], stamp, block[i].tobytes())
    writer.close()
    return n * len(topics), time.monotonic() - t0


_CHILD = r'''
import json, resource, sys, time
import numpy as np
import rosbags.highlevel
from hil_bridge.workbench.analysis import load_bag
from hil_bridge.workbench.bagstream import read_decoded
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
args = json.loads(sys.argv[1])
t0 = time.monotonic()
if args.get('reader') == 'decoded':
    arrays, _ = read_decoded(args['path'], args.get('topics'))
    counts = {t: len(a['stamp']) for t, a in arrays.items()}
else:
    rec = load_bag(args['path'], args.get('topics'), start=args.get('start'),
                   stop=args.get('stop'))
    arrays, counts = rec.topics, rec.counts
wall = time.monotonic() - t0
nbytes = sum(v.nbytes for a in arrays.values() for v in a.values() if isinstance(v, np.ndarray))
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({'wall_s': wall, 'messages': sum(counts.values()), 'base_mb': base / 1024,
                  'peak_mb': peak / 1024, 'arrays_mb': nbytes / 2**20}))
'''


def _measure(**args) -> dict:
    out = subprocess.run([sys.executable, '-c', _CHILD, json.dumps(args)], capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


_EXPERIMENT = r'''
import resource, sys
import matplotlib
matplotlib.use('Agg')
from hil_bridge.workbench.experiment import main
rc = main(['run', sys.argv[1], '--out', sys.argv[2]])
print('PEAK_KB', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, 'RC', rc)
'''


def _experiment_peak(tmp: Path, seconds: float) -> float:
    import yaml

    from hil_bridge.workbench.scenario import list_scenarios

    source = next(p for p in list_scenarios() if p.stem == 'slow_motion')
    spec = yaml.safe_load(source.read_text())
    spec.update(name=f'bench_{seconds:g}s', duration=float(seconds))
    spec['operator'] = {'profile': 'sinusoid', 'amplitude': 0.02, 'frequency_hz': 0.5,
                        'direction': [1.0, 0.0], 'start': spec['operator']['start']}
    path = tmp / f'bench_{seconds:g}s.yaml'
    path.write_text(yaml.safe_dump(spec))
    out = subprocess.run([sys.executable, '-c', _EXPERIMENT, str(path), str(tmp / path.stem)],
                         capture_output=True, text=True, check=True)
    line = [s for s in out.stdout.splitlines() if s.startswith('PEAK_KB')][-1].split()
    if line[3] != '0':
        raise RuntimeError(f'haptic_experiment run failed: {out.stdout}\n{out.stderr}')
    return int(line[1]) / 1024


def main() -> int:
    """Write the recording, read it several ways, run the experiment; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--minutes', type=float, default=10.0, help='length of the recording')
    parser.add_argument('--skip-experiment', action='store_true')
    parser.add_argument('--durations', type=float, nargs=2, default=(3.0, 12.0),
                        help='simulated seconds of the two experiment runs')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        bag = tmp / 'loop'
        messages, wall = write_bag(bag, args.minutes * 60.0)
        size = sum(f.stat().st_size for f in bag.iterdir()) / 2**20
        print(f'synthetic whole-loop recording: {args.minutes:g} min at {RATE:g} Hz, '
              f'{messages} messages, {size:.0f} MB on disk, written in {wall:.0f} s', flush=True)
        short = tmp / 'loop20'
        write_bag(short, 20.0)
        cases = [
            ('load_bag, whole bag', dict(path=str(bag))),
            ('load_bag, 3 topics', dict(path=str(bag), topics=[
                '/device/ground_truth', '/force_sensor/wrench', '/virtual_env/wrench'])),
            ('load_bag, 10 s window', dict(path=str(bag), start=60.0, stop=70.0)),
            ('load_bag, first 20 s only', dict(path=str(short))),
            ('message-by-message reader, 20 s', dict(path=str(short), reader='decoded')),
        ]
        print(f'{"reading":<34} {"messages":>9} {"wall [s]":>9} {"peak [MB]":>10} '
              f'{"arrays [MB]":>12} {"B/message":>10}')
        for name, case in cases:
            r = _measure(**case)
            growth = r['peak_mb'] - r['base_mb']
            per = growth * 2**20 / max(r['messages'], 1)
            print(f'{name:<34} {r["messages"]:>9} {r["wall_s"]:>9.1f} {growth:>10.0f} '
                  f'{r["arrays_mb"]:>12.0f} {per:>10.0f}', flush=True)
        print('(peak: resident memory above the interpreter with the imports, '
              f'{r["base_mb"]:.0f} MB)')
        if not args.skip_experiment:
            a, b = args.durations
            peak_a, peak_b = _experiment_peak(tmp, a), _experiment_peak(tmp, b)
            print(f'haptic_experiment run (in process, report and plots): peak {peak_a:.0f} MB at '
                  f'{a:g} s, {peak_b:.0f} MB at {b:g} s simulated: '
                  f'{(peak_b - peak_a) / (b - a):.2f} MB per simulated second')
    return 0


if __name__ == '__main__':
    sys.exit(main())
