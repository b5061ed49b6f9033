"""The passivity controller (Hannaford and Ryu 2002) makes an unstable wall stable (whole graph).

The wall of the Z-width map's linear condition at K = 20000 N/m, B = 0 is beyond the exact
boundary of the sampled loop (7.9e3 N/m at 1 kHz with the 200 Hz torque loop): the penetration
grows and the observed energy at the device port goes negative. With ``passivity_control: true``
the impedance controller adds the variable damping that keeps it from going negative: the run
settles. A point of the map runner is used (isolated lockstep graph, ground truth probed).
"""

import pytest

from hil_bridge.workbench import maps

K_UNSTABLE = 20000.0


@pytest.fixture(scope='module')
def setup():
    sc = maps.load_map('zwidth_open_loop')
    cond = maps.condition_setup(sc, sc.conditions[0])
    cond['duration'] = 1.0
    return sc, cond


def _run(sc, cond, control: bool):
    c = {**cond, 'params': {k: dict(v) for k, v in cond['params'].items()}}
    c['params']['impedance_controller']['passivity_control'] = control
    task = maps.point_task(sc, c, K_UNSTABLE, 0.0)
    task['probe_state'] = True
    return maps.run_map_point(task)


def test_passivity_controller_stabilises_the_wall(setup):
    sc, cond = setup
    off = _run(sc, cond, False)
    on = _run(sc, cond, True)
    assert off['class'] == 'unstable', off['reason']
    assert off['passivity_energy_min'] < -1e-4  # the port generated energy
    assert off['passivity_active_samples'] == 0 and off['passivity_dissipated'] == 0.0
    assert on['class'] == 'stable', on['reason']
    assert on['passivity_active_samples'] > 0
    assert on['passivity_dissipated'] > 0.0
    # The observer's energy stays near zero from below (the damper acts one sample late).
    assert on['passivity_energy_min'] > off['passivity_energy_min']
