"""Identification and the metric through the ROS graph give the ROS-free route's samples.

The scenarios ``isotropic_identify`` and ``isotropic_metric`` (Lee et al. 2004, eqs 9-11 and
section 3.1), shortened to one experiment each (0.5 s periods, 3 periods), run in the lockstep
graph of nodes with the recorder; the bag's samples (``/virtual_env/wrench``, the controller
state's force command, ``/force_sensor/wrench``, ``/joint_states`` through the forward
kinematics, ``/device/ground_truth``) must equal those of the ROS-free route
(``isotropic_study.identification_runs`` / ``metric_runs``) run with the same parameters. Both
follow the same lockstep order, so the tolerance is rounding only: 1e-9 relative (the arrays
came out bit-identical when this was written). Equal samples give equal identified models and
bandwidths (the FRF and the fit are the same functions of them).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil_bridge.workbench.isotropic_graph import (
    GRIP,
    IDENTIFY,
    METRIC,
    _impedance_params,
    device_overrides,
    run_records,
    shorten,
    study_config,
)
from hil_bridge.workbench.isotropic_study import identification_runs, metric_runs

CENTRE = [0.0, math.pi / 2]
RTOL = 1e-9


def _short(name):
    sc = shorten(name, period_samples=500, periods=3, skip=1, top_bin=30, poses=[CENTRE])
    sc.sweep = sc.sweep[:1]  # experiment 0: direction [1, 1]
    return sc


def _compare(graph: dict, core: dict, keys) -> None:
    n = min(len(graph['f_meas']), len(core['f_meas']))
    assert n >= 1500
    for key in keys:
        np.testing.assert_allclose(graph[key][:n], core[key][:n], rtol=RTOL, atol=1e-12,
                                   err_msg=key)


@pytest.mark.parametrize('kind', ['identify', 'metric'])
def test_graph_route_gives_the_core_route_samples(kind, tmp_path):
    sc = _short(IDENTIFY if kind == 'identify' else METRIC)
    [(point, rec, params)] = run_records(sc, tmp_path)
    cfg = study_config(sc, point)
    seed = int(point.params['virtual_env']['multisine_seed'])
    device = device_overrides(params)
    if kind == 'identify':
        [core] = identification_runs(CENTRE, cfg, 2, device, seed, experiments=(0,))
        # Open loop: the commanded force is the injected multisine.
        np.testing.assert_array_equal(rec['f_cmd'], rec['f_d'])
        _compare(rec, core, ('f_cmd', 'f_meas', 'x'))
    else:
        law = _impedance_params(params['impedance_controller'])
        assert law.variant == 'isotropic_force'
        [core] = metric_runs(CENTRE, law, cfg, 2, device, seed, experiments=(0,))
        _compare(rec, core, ('f_d', 'f_cmd', 'f_meas', 'f_true', 'x_true', 'tau'))
        assert int(rec['saturated']) == 0


def test_grip_released_through_the_graph_commands_zero_as_the_core_with_its_switch(tmp_path):
    """``isotropic_grip_released``: the device publishes the released grip on ``grip``, the
    controller's MIMO loop commands zero from the first sample (the ROS-free route with the grip
    switch, sample for sample); without the switch the same loop drives the free tool."""
    sc = _short(GRIP)
    [(point, rec, params)] = run_records(sc, tmp_path)
    assert point.extra['law'] == 'isotropic_force'
    cfg = study_config(sc, point)
    seed = int(point.params['virtual_env']['multisine_seed'])
    device = device_overrides(params)
    assert device['grip'] is False
    law = _impedance_params(params['impedance_controller'])
    [core] = metric_runs(CENTRE, law, cfg, 2, device, seed, grip_switch=True, experiments=(0,))
    _compare(rec, core, ('f_d', 'f_cmd', 'f_meas', 'f_true', 'x_true', 'tau'))
    assert np.max(np.abs(rec['f_d'])) > 1.0  # the desired force is there ...
    assert np.all(rec['f_cmd'] == 0.0) and np.all(rec['tau'] == 0.0)  # ... and ignored
    assert np.max(np.abs(rec['x_true'] - rec['x_true'][0])) < 1e-9
    [free] = metric_runs(CENTRE, law, cfg, 2, device, seed, grip_switch=False, experiments=(0,))
    assert np.max(np.linalg.norm(free['x_true'] - free['x_true'][0], axis=1)) > 0.01
