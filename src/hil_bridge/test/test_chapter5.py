"""The chapter 5 error measures (hil_bridge.workbench.chapter5) on signals with known answers.

Definitions: docs/chapter5.md. The magnitude error is Table 5.2's comparison of magnitudes
(Wen, thesis, Table 5.2: ``| |F_meas| - |F_theory| | / |F_theory|``) taken over a motion; the
thesis-style theory is eq 3.10 with the filtered acceleration estimate (thesis sections 4.6,
5.4.2).
"""

from __future__ import annotations

import numpy as np
import pytest

from hil_bridge.workbench.analysis import AnalysisError
from hil_bridge.workbench.chapter5 import (
    magnitude_motion_error,
    rig_tool_acceleration,
    three_errors,
)

FS = 1000.0


def _rotating(n=2000, f=1.0, amp=5.0, phase=0.0):
    t = np.arange(n) / FS
    w = 2 * np.pi * f
    return t, amp * np.column_stack([np.cos(w * t + phase), np.sin(w * t + phase)])


def test_magnitude_error_of_a_force_10_percent_too_large_is_10_percent():
    _, f = _rotating()
    assert magnitude_motion_error(1.1 * f, f) == pytest.approx(10.0, rel=1e-12)


def test_magnitude_error_ignores_phase_the_vector_errors_do_not():
    # A rotating force of constant magnitude, 0.1 rad late: magnitudes equal, vectors differ
    # by 2 sin(0.05) = 0.09996 of the magnitude.
    _, f = _rotating()
    _, late = _rotating(phase=-0.1)
    errs = three_errors(late, f, f)
    assert errs['error_magnitude_percent'] == pytest.approx(0.0, abs=1e-9)
    assert errs['error_project_percent'] == pytest.approx(200 * np.sin(0.05), rel=1e-9)
    assert errs['error_thesis_percent'] == pytest.approx(200 * np.sin(0.05), rel=1e-9)


def test_magnitude_error_refuses_zero_theory_and_bad_shapes():
    with pytest.raises(AnalysisError, match='zero'):
        magnitude_motion_error(np.ones((5, 2)), np.zeros((5, 2)))
    with pytest.raises(AnalysisError, match='shape'):
        magnitude_motion_error(np.ones((5, 2)), np.ones((4, 2)))


def test_rig_acceleration_of_a_constant_joint_acceleration_is_exact_after_the_transient():
    # qdd = c: the DSP's backward difference of qd is exactly c, the 20 Hz filter passes a
    # constant, so a_hat = J(q) c + Jdot(q, qd) qd at every sample after the filter settles.
    from haptic_device_sim.arm import ArmModel

    arm = ArmModel()
    t = np.arange(1, 801) / FS
    c = np.array([0.5, -0.8])
    q = np.array([0.0, np.pi / 2]) + 0.5 * c * t[:, None] ** 2
    dq = c * t[:, None]
    a_hat = rig_tool_acceleration(t, q, dq, 20.0, arm=arm)
    truth = np.array([arm.jacobian(qk) @ c + arm.jacobian_dot_times_qdot(qk, vk)
                      for qk, vk in zip(q, dq, strict=True)])
    late = t > 0.3  # 2nd-order 20 Hz Butterworth: transient below 1e-6 of the step by then
    assert np.allclose(a_hat[late], truth[late], rtol=1e-5, atol=1e-6)
