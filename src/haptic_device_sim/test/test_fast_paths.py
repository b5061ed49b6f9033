"""The per-sample fast paths give the same bits as the forms they replace.

The device's core and the arm model are called every sample by the device, the virtual
environment and the controllers; their fast paths (Python floats instead of numpy scalars,
comparisons instead of min/max, a Pinocchio result reused at the same q) must not change a bit
of a lockstep result. Each is compared here with the straightforward form on random inputs.
"""

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_device_sim.arm import ArmModel, urdf_torque_limits
from haptic_device_sim.device import DeviceConfig, DeviceSample, DeviceSimulator
from haptic_device_sim.errors import DeviceSimError
from haptic_device_sim.operator import SinusoidProfile, WaypointProfile
from haptic_device_sim.plant import (
    ArmPlant,
    JointFriction,
    MotorModel,
    PlantError,
    coulomb_impulse_2,
)
from haptic_device_sim.sensors import StrainGauge

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
ANGLES = st.floats(-20.0, 20.0, allow_nan=False) | st.sampled_from([0.0, -0.0, math.pi])
ANY_FLOAT = st.floats(width=64) | st.sampled_from([math.nan, math.inf, -math.inf, -0.0])
ARM = ArmModel()


def bits(a) -> bytes:
    return np.asarray(a, dtype=float).tobytes()


@settings(max_examples=60, deadline=None)
@given(q=st.tuples(ANGLES, ANGLES))
def test_forward_kinematics_and_jacobian_are_pinocchios_frame_results(q):
    q = np.array(q)
    model = ARM.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    x_ref = data.oMf[ARM.tool_id].translation[:2].copy()
    jac_ref = pin.computeFrameJacobian(model, data, q, ARM.tool_id, LWA)[:2, :].copy()
    x = ARM.forward_kinematics(q)
    assert x.flags['OWNDATA'] and bits(x) == bits(x_ref)
    jac = ARM.jacobian(q)
    assert jac.flags['C_CONTIGUOUS'] and bits(jac) == bits(jac_ref)


def test_the_arm_models_results_are_the_callers_own():
    # Results handed out without a copy (Pinocchio's new arrays) are not changed by the next
    # call, and changing one changes nothing the model keeps.
    arm = ArmModel()
    q1, q2, dq = np.array((0.3, 1.2)), np.array((-0.7, 2.0)), np.array((0.5, -0.4))
    calls = {
        'forward_kinematics': lambda q: arm.forward_kinematics(q),
        'jacobian': lambda q: arm.jacobian(q),
        'mass_matrix': lambda q: arm.mass_matrix(q),
        'nonlinear_effects': lambda q: arm.nonlinear_effects(q, dq),
        'forward_dynamics': lambda q: arm.forward_dynamics(q, dq, dq),
        'jacobian_dot_times_qdot': lambda q: arm.jacobian_dot_times_qdot(q, dq),
    }
    for name, call in calls.items():
        first = call(q1)
        kept = first.copy()
        call(q2)
        assert bits(first) == bits(kept), name
        first[...] = 1e9
        assert bits(call(q1)) == bits(kept), name


@settings(max_examples=60, deadline=None)
@given(q=st.tuples(ANGLES, ANGLES), payload=st.floats(0.0, 5.0))
def test_mass_matrix_is_crbas_upper_triangle_mirrored_as_numpy_does(q, payload):
    arm = ArmModel()
    arm.set_tool_payload(payload)
    q = np.array(q)
    m = pin.crba(arm.model, arm.model.createData(), q)
    expected = np.triu(m) + np.triu(m, 1).T
    got = arm.mass_matrix(q)
    assert got.flags['C_CONTIGUOUS'] and got.dtype == float
    assert bits(got) == bits(expected)


def _quantize_reference(motor: MotorModel, tau0: float, tau1: float) -> tuple[float, float]:
    """MotorModel.quantize_2 as min/max (its form before the clamps were written out)."""
    l0, l1 = motor._limits
    tau0 = min(l0, max(-l0, tau0))
    tau1 = min(l1, max(-l1, tau1))
    if not motor.dac_bits:
        return tau0, tau1
    s0, s1 = motor._lsb
    lo, hi = motor._code_min, motor._code_max
    return min(hi, max(lo, round(tau0 / s0))) * s0, min(hi, max(lo, round(tau1 / s1))) * s1


@settings(max_examples=200, deadline=None)
@given(tau0=ANY_FLOAT, tau1=ANY_FLOAT, dac_bits=st.sampled_from([0, 1, 2, 12, 32]))
def test_motor_clamps_are_min_max(tau0, tau1, dac_bits):
    motor = MotorModel(urdf_torque_limits(), dac_bits=dac_bits)
    got = motor.quantize_2(tau0, tau1)
    assert bits(got) == bits(_quantize_reference(motor, tau0, tau1))


@settings(max_examples=200, deadline=None)
@given(f0=st.floats(-1e6, 1e6), f1=st.floats(-1e6, 1e6), adc_bits=st.sampled_from([2, 8, 16]))
def test_strain_gauge_clamps_are_min_max(f0, f1, adc_bits):
    gauge = StrainGauge(adc_bits=adc_bits)
    c0, c1, v0, v1 = gauge.read_2(f0, f1)
    g0, g1 = gauge._gain
    z0, z1 = gauge._zero
    lsb, lo, hi = gauge.lsb, gauge._code_min, gauge._code_max
    r0 = min(hi, max(lo, round((z0 + g0 * f0) / lsb)))
    r1 = min(hi, max(lo, round((z1 + g1 * f1) / lsb)))
    assert (c0, c1) == (r0, r1)
    assert bits((v0, v1)) == bits((r0 * lsb, r1 * lsb))


@settings(max_examples=200, deadline=None)
@given(v=st.tuples(st.floats(-10, 10), st.floats(-10, 10)), q2=ANGLES,
       c=st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)))
def test_friction_impulse_in_python_floats_is_the_numpy_scalars_result(v, q2, c):
    # The plant reads M^-1 as Python floats; numpy's float64 scalars give the same IEEE results.
    minv = pin.computeMinverse(ARM.model, ARM.model.createData(), np.array((0.0, q2)))
    h = 1e-3
    w_np = (minv[0, 0] * h, minv[0, 1] * h, minv[1, 1] * h)
    (m00, m01), (_, m11) = minv.tolist()
    w_py = (m00 * h, m01 * h, m11 * h)
    assert all(type(w) is float for w in w_py)
    got = coulomb_impulse_2(*v, *w_py, *c)
    expected = coulomb_impulse_2(*(np.float64(x) for x in v), *w_np, *c)
    assert bits(got[:2]) == bits(expected[:2]) and got[2:] == expected[2:]


def _hand(t, x, y, xd, yd):
    return (300.0 * (0.2 - x) - 10.0 * xd + math.sin(t), 300.0 * (0.15 - y) - 10.0 * yd)


@pytest.mark.parametrize('substeps', [1, 3])
def test_kinematics_reused_from_the_previous_sample_change_no_bit(substeps):
    def plant():
        p = ArmPlant(ArmModel(), MotorModel(urdf_torque_limits()),
                     JointFriction([0.05, 0.005], [0.2, 0.03]), substeps)
        p.set_payload(1.0)
        p.reset(q0=[0.4, 1.3], v0=[0.2, -0.1])
        return p

    reused, fresh = plant(), plant()
    rng = np.random.default_rng(7)
    data = fresh.model.createData()
    for k in range(300):
        tau = rng.normal(0.0, 2.0, 2) if k % 50 < 40 else np.zeros(2)  # stops and slides
        reused.update(tau, 1e-3, _hand)
        fresh._kin_q = None  # nothing kept: every Jacobian and placement computed
        fresh.update(tau, 1e-3, _hand)
        for name in ('q', 'v', 'a', 'friction_torque'):
            assert bits(getattr(reused, name)) == bits(getattr(fresh, name)), (k, name)
        pin.forwardKinematics(fresh.model, data, fresh.q)
        x = pin.updateFramePlacement(fresh.model, data, fresh.arm.tool_id).translation[:2]
        assert bits(reused.cached_tool_position()) == bits(x)
    reused.q = reused.q.copy()  # a new state: nothing cached for it
    assert reused.cached_tool_position() is None


def test_the_plant_refuses_a_step_that_is_not_positive():
    p = ArmPlant(ArmModel(), MotorModel(urdf_torque_limits()), JointFriction([0.05, 0.005],
                                                                             [0.2, 0.03]))
    p.reset(q0=[0.4, 1.3])
    for dt in (0.0, -1e-3, math.nan):
        with pytest.raises(PlantError, match='dt must be > 0'):
            p.update(np.zeros(2), dt, _hand)


def test_device_sample_fields_are_their_views_of_the_buffer():
    sim = DeviceSimulator(DeviceConfig(profile='sinusoid'))
    for _ in range(20):
        s = sim.update(np.array((0.5, 0.05)), 1e-3)
    assert len(DeviceSample.VECTORS) * 2 == DeviceSample.SIZE == s.buffer.shape[0]
    for i, name in enumerate(DeviceSample.VECTORS):
        field = getattr(s, name)
        assert field.shape == (2,) and np.shares_memory(field, s.buffer), name
        assert bits(field) == bits(s.buffer[2 * i:2 * i + 2]), name
    assert bits(s.tool_position) == bits(sim.arm.forward_kinematics(s.true_position))
    with pytest.raises(DeviceSimError, match='takes 28 values'):
        DeviceSample(0.0, [0.0] * 27, np.zeros(2, dtype=np.int64), True)


@settings(max_examples=60, deadline=None)
@given(times=st.lists(st.sampled_from([0.0, -0.0, 1e-3, 0.25, 0.25, 3.0, 7.5, -2.0]),
                      min_size=1, max_size=30))
def test_profiles_keep_the_state_of_an_instant_with_the_same_bits(times):
    # The plant, the interaction force and the sample ask a profile for the same instant several
    # times per sample; the state kept for it is the one computed anew (0 and -0 included).
    def profiles():
        sinusoid = SinusoidProfile(0.02, 0.5, (1.0, 0.3))
        at_zero = SinusoidProfile(0.02, 0.5, (1.0, 0.3))  # where the sign of sin(-0) shows
        waypoints = WaypointProfile([0.25, 0.1, 0.2, 0.2], 0.05)
        sinusoid.start(np.array((0.22, 0.16)))
        at_zero.start(np.array((-0.0, -0.0)))
        waypoints.start(np.array((0.22, 0.16)))
        return sinusoid, at_zero, waypoints

    kept = profiles()
    for t in [0.0, -0.0, 0.0, *times]:
        for p, fresh in zip(kept, profiles(), strict=True):
            assert bits(p.state(t)) == bits(fresh.state(t)), (type(p).__name__, t)
    for p, fresh in zip(kept, profiles(), strict=True):  # a new start forgets the kept state
        p.state(times[-1])
        p.start(np.array((0.1, 0.3)))
        fresh.start(np.array((0.1, 0.3)))
        assert bits(p.state(times[-1])) == bits(fresh.state(times[-1]))
