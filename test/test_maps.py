"""Stability maps end to end (hil_bridge.workbench.maps): small Z-width map, resume, pool or Dask.

The map points are lockstep runs of the whole graph, so a point's result does not depend on
where it ran: one at a time in this process, two at once on the local process pool (concurrent
graphs on one machine, each in its own isolated context: if they heard each other, the wall of
one would push the tool of the other and the figures would differ), or on a dask.distributed
LocalCluster. The three must agree point for point.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from hil_bridge.workbench import maps
from hil_bridge.workbench.scenario import ScenarioError

TINY = """
name: tiny_wall
title: tiny wall map
kind: wall
controller: impedance
sample_rate: 1000.0
duration: 0.6
settle_s: 0.05
params:
  impedance_controller: {variant: open_loop}
  haptic_device:
    friction: {coulomb: [0.0, 0.0]}
    force_sensor: {noise_std_v: 0.0}
excitation: {normal: [-1.0, 0.0], push_n: 10.0, v0: 0.01}
grid:
  x: {param: K, values: [1000.0, 30000.0]}
  y: {param: B, values: [0.0, 40.0]}
refine: 0
conditions:
  - {label: linear}
"""
# Fields of a point result that depend on the machine, not on the run.
MACHINE = ('wall_s',)


@pytest.fixture(scope='module')
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp('maps') / 'tiny.yaml'
    path.write_text(TINY)
    return maps.load_map(path)


@pytest.fixture(scope='module')
def pool_run(tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp('tiny_out')
    summary = maps.run_map(tiny, out, workers=2, progress=False)
    return out, summary


def _strip(results):
    # As JSON text: NaN figures (no fit) compare equal, as they were stored.
    return [json.dumps({k: v for k, v in r.items() if k not in MACHINE}, sort_keys=True)
            for r in results]


def test_small_map_end_to_end(pool_run):
    out, summary = pool_run
    for name in ('points.csv', 'map.json', 'report.md', 'points.jsonl', 'map_linear.png'):
        assert (out / name).is_file(), name
    data = json.loads((out / 'map.json').read_text())
    classes = {(p['x'], p['y']): p['class'] for p in data['points']}
    # Linear loop at 1 kHz, 200 Hz torque lag: K_max(B=0) = 7.9e3 N/m.
    assert classes[(1000.0, 0.0)] == 'stable'
    assert classes[(30000.0, 0.0)] == 'unstable'
    assert classes[(1000.0, 40.0)] == 'stable'
    assert classes[(30000.0, 40.0)] == 'stable'  # K_max(B=40) = 3.8e4 N/m
    a = summary['conditions'][0]['analysis']
    assert a['K_max_B0_exact'] == pytest.approx(7894.0, rel=0.01)
    assert a['points_agree_exact'] == 1.0
    # The growth the run measured is the one the linear model predicts (10 %).
    p = next(p for p in data['points'] if (p['x'], p['y']) == (30000.0, 0.0))
    assert p['growth_rate'] == pytest.approx(p['exact_growth_rate'], rel=0.1)
    assert 'K_max(B=0)' in (out / 'report.md').read_text()


def test_resume_computes_nothing_twice(tiny, pool_run):
    out, first = pool_run
    again = maps.run_map(tiny, out, workers=2, progress=False, plots=False)
    assert again['points_computed'] == 0
    assert again['points_resumed'] == first['points_total']


def test_sequential_pool_and_dask_agree_point_for_point(tiny, pool_run):
    from dask.distributed import Client, LocalCluster

    out, _ = pool_run
    tasks = maps.map_tasks(tiny)
    pooled = {r['key']: r for r in map(json.loads, (out / 'points.jsonl').read_text()
                                       .splitlines())}
    pooled = [pooled[t['key']] for t in tasks]
    sequential = maps.run_tasks(tasks[:2], workers=1)
    assert _strip(sequential) == _strip(pooled[:2])
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        dasked = maps.run_tasks(tasks, client=client)
    assert _strip(dasked) == _strip(pooled)
    assert all(r['class'] in ('stable', 'unstable') for r in dasked)


def test_map_scenarios_are_shipped_and_validated(tmp_path):
    names = {p.stem for p in maps.list_maps()}
    assert {'zwidth_open_loop', 'zwidth_force_feedback', 'ezwidth_admittance'} <= names
    sc = maps.load_map('zwidth_open_loop')
    xs, ys = maps.grid_values(sc)
    assert (len(xs), len(ys)) == (20, 15)
    labels = [c['label'] for c in sc.conditions]
    assert any('500' in x for x in labels) and any('delay 1' in x for x in labels)
    # Keys do not depend on the grid index: an extended grid reuses the points it has.
    setup = maps.condition_setup(sc, sc.conditions[0])
    assert maps.point_task(sc, setup, 1000.0, 0.0)['key'] == maps.point_task(
        sc, setup, 1000.0, 0.0)['key']
    assert maps.point_task(sc, setup, 1000.0, 0.0)['key'] != maps.point_task(
        sc, setup, 1000.0, 1.0)['key']
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: bad\nkind: nope\n')
    with pytest.raises(ScenarioError, match='kind'):
        maps.load_map(bad)
    bad.write_text('name: bad\nkind: wall\ngrid: {x: {param: k_h, values: [1]}, '
                   'y: {param: B, values: [0]}}\n')
    with pytest.raises(ScenarioError, match='grid.x'):
        maps.load_map(bad)
    with pytest.raises(ScenarioError, match='no map'):
        maps.load_map('no_such_map')
    # The node parameters are checked as a scenario's, but a map may not configure the recorder.
    ok = maps.load_map('zwidth_open_loop').path.read_text()
    bad.write_text(ok + '\nparams: {recorder: {storage: mcap}}\n')
    with pytest.raises(ScenarioError, match="unknown node 'recorder'"):
        maps.load_map(bad)
    bad.write_text('- 1\n- 2\n')
    with pytest.raises(ScenarioError, match='a map file must be a mapping of keys, got list'):
        maps.load_map(bad)
    assert np.all(np.diff(xs) > 0)


def test_boundary_by_the_sign_of_the_growth_rate():
    # The boundary is sigma = 0 (the linear model's ln(rho) = 0), not the class's band.
    assert maps.boundary_stable({'class': 'limit_cycle', 'growth_rate': -0.1})
    assert not maps.boundary_stable({'class': 'limit_cycle', 'growth_rate': 0.1})
    assert not maps.boundary_stable({'class': 'unstable', 'growth_rate': -1.0,
                                     'saturation_samples': 3})
    assert maps.boundary_stable({'class': 'stable', 'growth_rate': float('nan')})
    assert not maps.boundary_stable({'class': 'unstable', 'growth_rate': float('nan')})
