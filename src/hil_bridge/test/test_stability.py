"""Classification of one run (hil_bridge.workbench.stability) on synthetic oscillations.

The envelope of ``A exp(sigma t) sin(2 pi f t)`` has the growth rate ``sigma`` exactly; the fit
must return it (tolerance 2 %, the Hilbert envelope of a sampled sinusoid over whole cycles), and
the class must follow its sign (Bouri 2024: a wall that trembles is unstable; stable: settles).
"""

import numpy as np
import pytest

from hil_bridge.workbench.stability import (
    StabilityError,
    classify_run,
    penetration,
    saturation_samples_of,
)

FS = 1000.0
T = np.arange(1, 1501) / FS


def _osc(sigma: float, f: float = 23.0, a0: float = 2e-4, offset: float = 1e-3):
    return offset + a0 * np.exp(sigma * T) * np.sin(2 * np.pi * f * T)


@pytest.mark.parametrize('sigma, label', [(-4.0, 'stable'), (0.0, 'limit_cycle'),
                                          (3.0, 'unstable'), (-1.0, 'stable'),
                                          (1.0, 'unstable')])
def test_growth_rate_and_class(sigma, label):
    c = classify_run(T, _osc(sigma))
    assert c.label == label, c.reason
    assert c.growth_rate == pytest.approx(sigma, abs=0.02 * max(1.0, abs(sigma)))
    assert c.frequency_hz == pytest.approx(23.0, abs=1.0)  # spectral resolution 1/1.5 s


def test_decay_into_the_noise_floor_is_stable():
    # Decays to below the floor (quantized like a resolver: 2.3 um steps) before the end.
    y = _osc(-12.0, a0=1e-3)
    step = 2.3e-6
    c = classify_run(T, np.round(y / step) * step)
    assert c.label == 'stable'
    assert c.growth_rate == pytest.approx(-12.0, rel=0.1)


def test_noise_without_oscillation_is_stable():
    rng = np.random.default_rng(0)
    c = classify_run(T, 1e-3 + 1e-6 * rng.standard_normal(T.size))
    assert c.label == 'stable'


def test_saturation_and_non_finite_are_unstable():
    assert classify_run(T, _osc(-4.0), saturation_samples=5).label == 'unstable'
    y = _osc(0.0)
    y[700] = np.nan
    assert classify_run(T, y).label == 'unstable'
    assert classify_run(T, _osc(0.0, a0=0.1)).label == 'unstable'  # beyond 5 cm


def test_growth_then_bouncing_is_a_limit_cycle():
    # Grows in contact, then leaves the wall and bounces with a constant amplitude.
    a = np.minimum(2e-4 * np.exp(4.0 * T), 1.5e-3)
    y = 1e-3 + a * np.sin(2 * np.pi * 23.0 * T)
    c = classify_run(T, y, contact_level=0.0)
    assert c.contact_lost_samples > 0
    assert c.growth_rate > 3.0
    assert c.label == 'limit_cycle', c.reason


def test_bad_input_is_refused():
    with pytest.raises(StabilityError, match='same length'):
        classify_run(T, T[:-1])
    with pytest.raises(StabilityError, match='16 samples'):
        classify_run(T[:10], T[:10])
    with pytest.raises(StabilityError, match='increasing'):
        classify_run(T[::-1], T)


def test_penetration_and_saturation_helpers():
    x = np.array([[0.30, 0.1], [0.31, 0.1]])
    # Wall at x = 0.305 with outward normal -x: the second point is 5 mm in.
    assert penetration(x, [0.305, 0.0], [-1.0, 0.0]) == pytest.approx([-0.005, 0.005])
    effort = np.array([[1.0, 9.8], [1.0, 9.0], [-88.2, 0.0]])
    assert saturation_samples_of(effort, (88.2, 9.8)) == 2


def test_classification_from_a_recording():
    # The arrays load_bag gives: ground truth when recorded, else the resolver angles through
    # the forward kinematics; saturation from the motor torques of /joint_states.
    from haptic_device_sim.arm import ArmModel
    from hil_bridge.workbench.analysis import Recording
    from hil_bridge.workbench.stability import classify_recording

    arm = ArmModel()
    x0 = arm.forward_kinematics(np.array([0.0, np.pi / 2]))
    d = _osc(3.0)  # growing penetration into a wall 1 mm behind x0 (outward normal -x)
    tool = np.column_stack([x0[0] - 1e-3 + d, np.full(T.size, x0[1]), np.zeros(T.size)])
    q = np.array([arm.inverse_kinematics(p[:2], elbow=1) for p in tool])
    effort = np.tile([1.0, 1.0], (T.size, 1))
    wall = ([x0[0] - 1e-3, 0.0], [-1.0, 0.0])
    truth = {'t': T, 'tool_position': tool}
    joints = {'t': T, 'position': q, 'effort': effort}
    rec = Recording(path=None, topics={'/device/ground_truth': truth, '/joint_states': joints},
                    counts={'/device/ground_truth': T.size, '/joint_states': T.size})
    c = classify_recording(rec, *wall)
    assert c.label == 'unstable' and c.growth_rate == pytest.approx(3.0, rel=0.05)
    rec = Recording(path=None, topics={'/joint_states': joints}, counts={'/joint_states': T.size})
    assert classify_recording(rec, *wall).growth_rate == pytest.approx(3.0, rel=0.05)
    joints['effort'] = np.tile([1.0, 9.8], (T.size, 1))
    assert classify_recording(rec, *wall).saturation_samples == T.size
