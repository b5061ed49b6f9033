"""DeviceSimulator: the sample pipeline (delay, hand coupling, sensor), parameters, determinism."""

import numpy as np
import pytest

from haptic_device_sim.arm import urdf_torque_limits
from haptic_device_sim.device import DeviceConfig, DeviceSimulator
from haptic_device_sim.errors import DeviceSimError
from haptic_device_sim.sensors import LBF_N

DT = 1e-3


def quiet(**kw):
    base = dict(noise_std_v=0.0, coulomb_friction=(0.0, 0.0), viscous_friction=(0.0, 0.0))
    base.update(kw)
    return DeviceConfig(**base)


def test_static_hand_force_balances_the_motor_torque():
    # In equilibrium tau = -J^T F_hand = J^T F_int (eq 3.11 with the errata sign).
    sim = DeviceSimulator(quiet(k_h=300.0, b_h=60.0))
    sim.reset()
    tau = np.array([2.0, 0.5])
    for _ in range(6000):
        s = sim.update(tau, DT)
    jac = sim.arm.jacobian(s.true_position)
    f_expected = np.linalg.solve(jac.T, s.effort)
    np.testing.assert_allclose(s.interaction_force, f_expected, rtol=1e-4, atol=1e-4)
    # the sensor sees the same force in the tool frame, through its calibration
    th = s.true_position.sum()
    rot = np.array([[np.cos(th), np.sin(th)], [-np.sin(th), np.cos(th)]])
    f_tool = rot @ f_expected
    volts = np.array([0.0903, 0.0902]) + np.array([0.0165, 0.0183]) * f_tool / LBF_N
    np.testing.assert_allclose(s.volts, volts, atol=10.0 / 65536)


def test_command_delay_steps():
    sim = DeviceSimulator(quiet(command_delay_steps=3, motor_bandwidth_hz=(np.inf, np.inf)))
    sim.reset()
    efforts, ages = [], []
    for k in range(6):
        s = sim.update(np.array([float(k + 1), 0.0]), DT)
        efforts.append(s.effort[0])
        ages.append(s.applied_command_age)
    assert efforts[:3] == [0.0, 0.0, 0.0]
    lsb = 2 * urdf_torque_limits()[0] / 4096  # 12 bits over +-limit, the URDF's effort
    np.testing.assert_allclose(efforts[3:], np.rint(np.array([1.0, 2.0, 3.0]) / lsb) * lsb)
    assert ages == [-1, -1, -1, 3, 3, 3]


def test_release_grip_reads_zero_load():
    sim = DeviceSimulator(quiet(grip=False))
    s = sim.reset()
    for _ in range(10):
        s = sim.update(np.array([1.0, 0.2]), DT)
    np.testing.assert_array_equal(s.interaction_force, [0.0, 0.0])
    np.testing.assert_allclose(s.volts, [0.0903, 0.0902], atol=10.0 / 65536 / 2)
    sim.set_operator_force([3.0, 0.0])
    s = sim.update(np.zeros(2), DT)
    np.testing.assert_allclose(s.interaction_force, [-3.0, 0.0])


def test_identical_runs_are_identical_and_seed_matters():
    def run(seed):
        sim = DeviceSimulator(DeviceConfig(seed=seed, profile='sinusoid'))
        sim.reset()
        out = []
        for k in range(300):
            s = sim.update(np.array([np.sin(k / 30.0), 0.1]), DT)
            out.append(np.concatenate([s.position, s.velocity, s.volts, s.true_position]))
        return np.array(out)

    a, b, c = run(1), run(1), run(2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[:, 4:6], c[:, 4:6])


def test_set_params_validates_and_keeps_old_values():
    sim = DeviceSimulator(quiet())
    with pytest.raises(DeviceSimError, match='structural'):
        sim.set_params(torque_limits=(1.0, 1.0))
    with pytest.raises(DeviceSimError, match='m_h'):
        sim.set_params(m_h=-1.0)
    assert sim.config.m_h == 1.0
    sim.set_params(m_h=2.0, substeps=3)
    assert sim.hand.m_h == 2.0 and sim.plant.substeps == 3
    assert sim.arm.tool_payload == 2.0
    sim.set_params(grip=False)
    assert sim.arm.tool_payload == 0.0
