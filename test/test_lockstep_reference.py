"""Lockstep determinism: two short runs match trajectories recorded before the speed work.

``test/data/lockstep_ref_{impedance,admittance}.npz`` are recorded by
``test/data/make_lockstep_reference.py``. The same runs on the current code must give every
sample of ``/joint_states``, ``/torque_cmd``, ``/device/torque_cmd``, ``/force_sensor/wrench`` and
``/virtual_env/wrench`` to 1e-9 relative.

History of the recorded files:

- First recorded on the code before the graph was made faster (reused messages, diagnostics only
  when subscribed, no ``/clock`` deliveries, plain-float cores); the speed work reproduced them.
- Re-recorded, deliberately, when the simulated device started to report the acceleration of the
  sample instant (``ArmPlant.a``: one ABA at the final state) instead of the mean acceleration of
  the last substep, which is half a substep behind. The interaction force the force sensor
  measures, ``m_h a - F_hand``, used that late acceleration; its ``m_h a' h / 2`` error read as
  hand damping (+41 % on the identified ``B_H`` of the isotropic study) and is now gone (test:
  ``haptic_device_sim/test/test_interaction_force.py``). The new files differ from the old ones
  by at most 0.07 N of the 6.5 N sensor force (impedance; 0.04 N admittance), 0.15 N m of torque
  command and 0.3 mrad of joint angle: the force the controllers see changed, so the loop did.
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
