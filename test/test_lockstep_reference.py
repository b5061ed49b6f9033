"""Lockstep determinism: two short runs match trajectories recorded before the speed work.

``test/data/lockstep_ref_{impedance,admittance}.npz`` were recorded by
``test/data/make_lockstep_reference.py`` on the code before the graph was made faster (reused
messages, diagnostics only when subscribed, no ``/clock`` deliveries, plain-float cores). The
same runs on the current code must give every sample of ``/joint_states``, ``/torque_cmd``,
``/device/torque_cmd``, ``/force_sensor/wrench`` and ``/virtual_env/wrench`` to 1e-9 relative.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / 'data'
RTOL = 1e-9
# Absolute floor for entries that are zero in the reference (e.g. force z, a torque at rest).
ATOL = 1e-12


def _maker():
    spec = importlib.util.spec_from_file_location('make_lockstep_reference',
                                                  DATA / 'make_lockstep_reference.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize('case', ['impedance', 'admittance'])
def test_lockstep_matches_reference(case):
    ref = np.load(DATA / f'lockstep_ref_{case}.npz')
    got = _maker().record(case)
    assert sorted(got) == sorted(ref.files)
    for key in ref.files:
        expected, actual = ref[key], got[key]
        assert actual.shape == expected.shape, f'{case} {key}: {actual.shape} != {expected.shape}'
        if key.endswith('_stamp'):
            np.testing.assert_array_equal(actual, expected, err_msg=f'{case} {key}')
        else:
            np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=ATOL,
                                       err_msg=f'{case} {key}')
