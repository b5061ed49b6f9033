"""Resolvers, DSP velocity and the strain-gauge sensor against Wen's thesis (4.2.3, 4.4.1, 5.2)."""

import math

import numpy as np
import pytest

from haptic_device_sim.sensors import LBF_N, JointSensing, SensorError, StrainGauge

ADC_LSB = 10.0 / 65536  # 16 bits over +-5 V (DS2002)


def test_resolver_steps_are_614400_and_409600_counts_per_rev():
    js = JointSensing()
    step = np.array([2 * math.pi / 614400, 2 * math.pi / 409600])  # thesis 4.2.3
    np.testing.assert_allclose(js.resolution, step, rtol=1e-15)
    q = np.array([0.123456789, -2.3456789])
    qm = js.quantize(q)
    np.testing.assert_allclose(qm / step, np.rint(q / step), rtol=0, atol=1e-6)
    assert np.all(np.abs(qm - q) <= step / 2 + 1e-15)
    # just below / above half a count
    np.testing.assert_allclose(js.quantize(step * np.array([0.49, 0.51])), [0.0, step[1]])


def test_velocity_is_backward_difference_of_quantized_positions():
    js = JointSensing()
    dt = 1e-3
    q_true = [np.array([0.1, 0.2]) + 0.01 * k * np.array([1.0, -0.5]) for k in range(4)]
    out = [js.update(q, dt) for q in q_true]
    np.testing.assert_array_equal(out[0][1], [0.0, 0.0])
    for k in range(1, 4):
        np.testing.assert_allclose(out[k][1], (out[k][0] - out[k - 1][0]) / dt, rtol=0, atol=0)
    # a motion smaller than one count reads as zero velocity
    js.reset()
    js.update(np.array([0.0, 0.0]), dt)
    _, v = js.update(np.array([1e-6, 1e-6]), dt)
    np.testing.assert_array_equal(v, [0.0, 0.0])


def test_calibration_voltage_for_a_known_force():
    g = StrainGauge(noise_std_v=0.0)
    # thesis 5.2: 0.0165 V/lb and 0.0183 V/lb, zero load 0.0903 V and 0.0902 V
    f = np.array([3.0 * LBF_N, 5.0 * LBF_N])  # 3 lbf along tool x, 5 lbf along tool y
    expected = [0.0903 + 3 * 0.0165, 0.0902 + 5 * 0.0183]
    np.testing.assert_allclose(g.voltage(f), expected, rtol=1e-12)
    counts, volts = g.read(f)
    np.testing.assert_array_equal(counts, np.rint(g.voltage(f) / ADC_LSB).astype(int))
    np.testing.assert_allclose(volts, counts * ADC_LSB, rtol=0, atol=1e-15)
    assert np.all(np.abs(volts - g.voltage(f)) <= ADC_LSB / 2)
    assert LBF_N == 0.45359237 * 9.80665


def test_adc_resolution_and_clipping():
    g = StrainGauge(noise_std_v=0.0)
    assert g.lsb == pytest.approx(ADC_LSB, rel=1e-15)
    counts, volts = g.quantize(np.array([7.0, -7.0]))
    np.testing.assert_array_equal(counts, [32767, -32768])
    np.testing.assert_allclose(volts, [32767 * ADC_LSB, -5.0])


def test_noise_is_gaussian_seeded_and_reproducible():
    f = np.zeros(2)
    a = [StrainGauge(noise_std_v=0.01, seed=7).read(f)[1] for _ in range(1)]
    g1, g2, g3 = (StrainGauge(noise_std_v=0.01, seed=s) for s in (7, 7, 8))
    r1 = np.array([g1.read(f)[1] for _ in range(5000)])
    r2 = np.array([g2.read(f)[1] for _ in range(5000)])
    r3 = np.array([g3.read(f)[1] for _ in range(5000)])
    np.testing.assert_array_equal(r1, r2)
    np.testing.assert_array_equal(r1[0], a[0])
    assert not np.array_equal(r1, r3)
    std = r1.std(axis=0)
    np.testing.assert_allclose(std, [0.01, 0.01], rtol=0.05)
    np.testing.assert_allclose(r1.mean(axis=0), [0.0903, 0.0902], atol=5e-4)
    g1.reset()
    np.testing.assert_array_equal(g1.read(f)[1], r1[0])


def test_bad_sensor_parameters_are_refused():
    with pytest.raises(SensorError, match='counts/rev'):
        JointSensing([614400])
    with pytest.raises(SensorError, match='>= 0 V'):
        StrainGauge(noise_std_v=-1.0)
    with pytest.raises(SensorError, match='non-zero'):
        StrainGauge(gain_v_per_lb=[0.0, 0.0183])
