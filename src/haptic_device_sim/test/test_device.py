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


# --- what the integration can take (docs/faults.md, gap 12) ------------------------------------
def _runs_finite(sim, n, tau=(0.1, 0.01)):
    for _ in range(n):
        s = sim.update(np.array(tau), DT)
        if not (np.isfinite(sim.plant.v).all() and np.abs(sim.plant.v).max() < 1e3):
            return False
    return np.isfinite(s.volts).all()


def test_rk4_real_axis_stability_limit():
    # Classical RK4's stability function R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24 (the Taylor
    # polynomial of exp(z) to order 4): |R(-x)| <= 1 on the real axis up to x = 2.78529.
    from haptic_device_sim.device import RK4_REAL_STABILITY

    def r(z):
        return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    assert abs(r(-RK4_REAL_STABILITY)) <= 1.0 + 1e-12
    assert abs(r(-RK4_REAL_STABILITY - 2e-4)) > 1.0
    assert RK4_REAL_STABILITY == pytest.approx(2.78529, abs=1e-4)


def test_viscous_friction_beyond_the_rk4_limit_is_refused_with_what_is_allowed():
    sim = DeviceSimulator(DeviceConfig(noise_std_v=0.0, initial_velocity=(0.1, -0.2)))
    sim.check_step(DT)  # the defaults
    with pytest.raises(DeviceSimError, match=r'friction.viscous.*substeps') as err:
        sim.check_step(DT, viscous_friction=(8.5e14, 8.5e14))  # the fuzzing's value
    assert 'at most' in str(err.value)
    assert 'more than the 1000 substeps allowed' in str(err.value)
    with pytest.raises(DeviceSimError, match='friction.viscous'):  # huge: rho would overflow
        sim.check_step(DT, viscous_friction=(0.0, 3.1210589033873074e+152))
    with pytest.raises(DeviceSimError, match='friction.viscous'):
        sim.check_step(DT, viscous_friction=(1e308, 1e308))
    with pytest.raises(DeviceSimError, match=r'or substeps >= 2'):
        sim.check_step(DT, viscous_friction=(0.05, 60.0))
    sim.check_step(DT, viscous_friction=(0.05, 60.0), substeps=2)
    # The bound is the step's: more substeps take the value the message names.
    sim.check_step(DT, viscous_friction=(0.05, 60.0), substeps=3)
    with pytest.raises(DeviceSimError, match='friction.viscous'):
        sim.check_step(DT, viscous_friction=(0.05, 60.0))
    with pytest.raises(DeviceSimError, match='friction.viscous'):
        sim.check_step(DT / 0.02, viscous_friction=(0.05, 1.0))  # 50 Hz
    # The bound is conservative (the smallest inertia over every elbow angle, no payload): on
    # the edge the arm stays finite, and 4 times beyond it the integration diverges.
    b = sim.max_viscous_friction(DT)
    assert 20.0 < b < 40.0  # joint2: h b / I_min <= 2.785 with I_min about 0.011 kg m^2
    edge = DeviceSimulator(DeviceConfig(noise_std_v=0.0, initial_velocity=(0.1, -0.2),
                                        viscous_friction=(b, b), coulomb_friction=(0.0, 0.0)))
    assert _runs_finite(edge, 500)
    beyond = DeviceSimulator(DeviceConfig(noise_std_v=0.0, initial_velocity=(0.1, -0.2),
                                          viscous_friction=(0.05, 4 * b),
                                          coulomb_friction=(0.0, 0.0)))
    beyond.max_joint_speed = np.inf  # the divergence itself, without the restart
    assert not _runs_finite(beyond, 500)


def test_a_hand_the_held_force_cannot_integrate_is_refused():
    # The hand's force is held over a substep h: on the tool's mass m that is stable for
    # k_h h / 2 <= b_h < 2 m / h (module docstring); the fuzzing's k_h = 1e6 with b_h = 10.
    sim = DeviceSimulator(DeviceConfig(noise_std_v=0.0))
    with pytest.raises(DeviceSimError, match=r'operator.k_h.*at most 20000 N/m'):
        sim.check_step(DT, k_h=1e6)
    with pytest.raises(DeviceSimError, match='operator.b_h'):
        sim.check_step(DT, b_h=9000.0, k_h=300.0)
    sim.check_step(DT, k_h=1e6, b_h=600.0)
    sim.check_step(DT, k_h=1e6, grip=False)  # a released hand is no coupling
    sim.check_step(DT, k_h=0.0, b_h=0.0)

    def run(**kw):
        s = DeviceSimulator(DeviceConfig(noise_std_v=0.0, initial_position=(0.3, 1.2),
                                         initial_velocity=(0.1, -0.2), **kw))
        s.max_joint_speed = np.inf
        return _runs_finite(s, 2000)
    assert not run(k_h=1e6, b_h=10.0)  # refused above: it diverges
    assert run(k_h=1e6, b_h=600.0)  # accepted: it does not
    assert not run(k_h=1e4, b_h=9000.0)


def test_a_diverging_state_restarts_at_rest_at_the_start_instead_of_producing_nan():
    # What the fuzzing met (gap 12): an integration that left the finite numbers ended the node
    # in the A/D conversion (ValueError: cannot convert float NaN to integer). A value the
    # checks refuse is forced here, past check_step, as a sequence of changes could leave it.
    config = DeviceConfig(noise_std_v=0.0, initial_velocity=(0.1, -0.2))
    sim = DeviceSimulator(config)
    for _ in range(5):
        sim.update(np.array((0.1, 0.01)), DT)
    sim.set_params(viscous_friction=(8.5e14, 8.5e14))
    restarted = sim.update(np.array((0.1, 0.01)), DT)
    assert sim.restarts == 1
    samples = [restarted] + [sim.update(np.array((0.1, 0.01)), DT) for _ in range(3)]
    for s in samples:
        for name in ('position', 'velocity', 'effort', 'volts', 'true_acceleration',
                     'tool_position', 'interaction_force'):
            assert np.isfinite(getattr(s, name)).all(), name
    np.testing.assert_allclose(restarted.true_position, config.initial_position, atol=1e-12)
    np.testing.assert_array_equal(restarted.true_velocity, [0.0, 0.0])
    np.testing.assert_array_equal(restarted.effort, [0.0, 0.0])
    assert restarted.time == pytest.approx(6 * DT)  # the clock goes on
