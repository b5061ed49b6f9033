"""Plant: integration accuracy, motors (saturation, D/A, lag) and joint friction."""

import math

import numpy as np
import pytest

from haptic_device_sim.arm import ArmModel, urdf_torque_limits
from haptic_device_sim.plant import (
    ArmPlant,
    JointFriction,
    MotorModel,
    PlantError,
    coulomb_impulse,
)

LIMITS = urdf_torque_limits()  # the motors' peak torques, thesis 4.2.1
DT = 1e-3


def plant(viscous=(0.0, 0.0), coulomb=(0.0, 0.0), bandwidth=math.inf, dac_bits=12, substeps=1):
    return ArmPlant(
        ArmModel(), MotorModel(LIMITS, dac_bits, bandwidth), JointFriction(viscous, coulomb),
        substeps,
    )


@pytest.mark.parametrize('v0', [(1.0, -2.0), (3.0, 4.0), (-0.2, 0.05)])
def test_energy_drift_zero_torque_no_friction(v0):
    p = plant()
    p.reset([0.3, 1.0], v0)
    e0 = p.arm.kinetic_energy(p.q, p.v)
    worst = 0.0
    for _ in range(10_000):  # 10 s at 1 kHz
        p.update(np.zeros(2), DT)
        worst = max(worst, abs(p.arm.kinetic_energy(p.q, p.v) / e0 - 1.0))
    assert worst < 1e-6


def test_rk4_converges_at_fourth_order():
    def final(n):
        p = plant(substeps=n)
        p.reset([0.3, 1.0], [4.0, -6.0])
        for _ in range(200):
            p.update(np.array([2.0, 0.5]), DT)
        return p.q.copy()

    ref = final(16)
    e1 = np.linalg.norm(final(1) - ref)
    e2 = np.linalg.norm(final(2) - ref)
    assert e1 < 1e-7
    assert e1 / e2 > 12.0  # 2^4 = 16 for an exact fourth-order method


def test_dac_quantization_step_and_saturation():
    m = MotorModel(LIMITS, 12)
    lsb = 2 * np.array(LIMITS) / 4096  # 12 bits over +-limit
    np.testing.assert_allclose(m.dac_lsb, lsb, rtol=0, atol=1e-15)
    np.testing.assert_allclose(m.quantize([1000.0, -1000.0]), [2047 * lsb[0], -2048 * lsb[1]])
    np.testing.assert_allclose(m.quantize([-1000.0, 1000.0]), [-LIMITS[0], 2047 * lsb[1]])
    q = m.quantize([0.3 * lsb[0], 2.6 * lsb[1]])
    np.testing.assert_allclose(q, [0.0, 3 * lsb[1]], rtol=0, atol=1e-15)
    tau = np.random.default_rng(1).uniform(-LIMITS[1], LIMITS[1], (100, 2))
    for t in tau:
        err = m.quantize(t) - t
        assert np.all(np.abs(err) <= lsb / 2 + 1e-15)


def test_motor_torque_never_exceeds_the_limits():
    p = plant(bandwidth=200.0)
    p.reset([0.0, 1.5])
    for k in range(300):
        cmd = np.array([500.0, -500.0]) * (1 if (k // 50) % 2 else -1)
        p.update(cmd, DT)
        assert abs(p.motor.torque[0]) <= LIMITS[0] and abs(p.motor.torque[1]) <= LIMITS[1]


def test_first_order_lag_step_response():
    bw = 50.0
    p = plant(bandwidth=bw, dac_bits=0)
    p.reset([0.0, 1.5])
    p.update(np.array([10.0, 1.0]), DT)
    frac = 1.0 - math.exp(-2 * math.pi * bw * DT)  # T dtau/dt = tau_cmd - tau
    np.testing.assert_allclose(p.motor.torque, [10.0 * frac, 1.0 * frac], rtol=1e-12)


def test_lag_enters_the_dynamics_exactly():
    # Constant lag input from zero: joint velocity integrates the exact torque history.
    bw = 20.0
    tc = 1.0 / (2 * math.pi * bw)
    p = plant(bandwidth=bw, dac_bits=0, substeps=4)
    p.reset([0.0, 0.0])
    cmd = np.array([1.0, 0.0])
    for _ in range(5):
        p.update(cmd, DT)
    t = 5 * DT
    # impulse of tau(t) = 1 - exp(-t/T)
    impulse = t - tc * (1.0 - math.exp(-t / tc))
    # small motion: I(q) ~ I(q0); M^-1 impulse gives the velocity
    arm = ArmModel()
    v_expected = np.linalg.solve(arm.mass_matrix([0.0, 0.0]), [impulse, 0.0])
    np.testing.assert_allclose(p.v, v_expected, rtol=1e-3)


def test_coulomb_sticks_without_chatter_below_breakaway():
    p = plant(coulomb=(0.5, 0.1))
    p.reset([0.2, 1.2])
    for _ in range(2000):
        p.update(np.array([0.3, 0.05]), DT)  # below the Coulomb torques
        assert p.v[0] == 0.0 and p.v[1] == 0.0
    np.testing.assert_allclose(p.q, [0.2, 1.2], rtol=0, atol=0)


def test_coulomb_slides_above_breakaway_and_stops_once():
    p = plant(coulomb=(0.5, 0.1))
    p.reset([0.2, 1.2], [2.0, 0.0])
    signs = []
    for _ in range(3000):
        p.update(np.zeros(2), DT)
        signs.append(np.sign(p.v[0]))
    # decelerates monotonically to rest, no sign reversal (no chatter)
    assert p.v[0] == 0.0
    changes = np.count_nonzero(np.diff([s for s in signs if s != 0]))
    assert changes == 0
    p2 = plant(coulomb=(0.5, 0.1))
    p2.reset([0.2, 1.2])
    p2.update(np.array([5.0, 0.0]), DT)
    assert p2.v[0] > 0.0


def test_coulomb_impulse_is_bounded_and_opposes_motion():
    minv = np.linalg.inv(ArmModel().mass_matrix([0.0, 1.0]))
    tau = coulomb_impulse(np.array([1.0, -1.0]), minv, DT, np.array([0.5, 0.1]))
    np.testing.assert_allclose(tau, [-0.5, 0.1])  # sliding: full friction against motion
    v = np.array([1e-5, 0.0])
    tau = coulomb_impulse(v, minv, DT, np.array([0.5, 0.1]))
    np.testing.assert_allclose(v + DT * minv @ tau, [0.0, 0.0], atol=1e-12)  # sticks


def test_viscous_friction_decays_velocity():
    p = plant(viscous=(0.5, 0.0))
    p.reset([0.0, 1.0], [1.0, 0.0])
    p.update(np.zeros(2), DT)
    assert p.friction_torque[0] == pytest.approx(-0.5 * p.v[0])


def test_bad_parameters_are_refused():
    with pytest.raises(PlantError, match='>= 0'):
        JointFriction([-1.0, 0.0], [0.0, 0.0])
    with pytest.raises(PlantError, match='> 0 Hz'):
        MotorModel(LIMITS, 12, 0.0)
    with pytest.raises(PlantError, match='integer >= 1'):
        plant(substeps=0)

