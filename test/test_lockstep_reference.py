"""Lockstep determinism: two short runs match trajectories recorded before the speed work.

``test/data/lockstep_ref_{impedance,admittance}.npz`` were recorded by
``test/data/make_lockstep_reference.py`` on the code before the graph was made faster (reused
messages, diagnostics only when subscribed, no ``/clock`` deliveries, plain-float cores). The
same runs on the current code must give every sample of ``/joint_states``, ``/torque_cmd``,
``/device/torque_cmd``, ``/force_sensor/wrench`` and ``/virtual_env/wrench`` to 1e-9 relative.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from graph_util import lockstep_reference_maker

DATA = Path(__file__).resolve().parent / 'data'
RTOL = 1e-9
# Absolute floor for entries that are zero in the reference (e.g. force z, a torque at rest).
ATOL = 1e-12


@pytest.mark.parametrize('case', ['impedance', 'admittance'])
def test_lockstep_matches_reference(case):
    ref = np.load(DATA / f'lockstep_ref_{case}.npz')
    got = lockstep_reference_maker().record(case)
    assert sorted(got) == sorted(ref.files)
    for key in ref.files:
        expected, actual = ref[key], got[key]
        assert actual.shape == expected.shape, f'{case} {key}: {actual.shape} != {expected.shape}'
        if key.endswith('_stamp'):
            np.testing.assert_array_equal(actual, expected, err_msg=f'{case} {key}')
        else:
            np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=ATOL,
                                       err_msg=f'{case} {key}')
