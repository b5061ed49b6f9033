"""The VE in both causalities: admittance free response, x0, parameter changes, validation."""

import math

import numpy as np
import pytest

from virtual_env.environment import VirtualEnvInputError, VirtualEnvironment
from virtual_env.params import VirtualEnvError, VirtualEnvParameterError, VirtualEnvParams

DT = 1e-3           # 1 kHz, thesis 5.4
DURATION = 2.0      # [s]
M, K = 2.0, 200.0   # thesis 5.4.3: K = 200 N/m, M = 2 kg; omega_n = 10 rad/s, B_crit = 40 Ns/m


def damped_oscillator(t, m, b, k, x0, v0):
    """Analytic free response of m x_dd + b x_d + k x = 0, x(0) = x0, x_d(0) = v0."""
    wn = math.sqrt(k / m)
    zeta = b / (2.0 * math.sqrt(k * m))
    if zeta < 1.0:
        wd = wn * math.sqrt(1.0 - zeta**2)
        return np.exp(-zeta * wn * t) * (
            x0 * np.cos(wd * t) + (v0 + zeta * wn * x0) / wd * np.sin(wd * t))
    if zeta == 1.0:
        return (x0 + (v0 + wn * x0) * t) * np.exp(-wn * t)
    r1 = -zeta * wn + wn * math.sqrt(zeta**2 - 1.0)
    r2 = -zeta * wn - wn * math.sqrt(zeta**2 - 1.0)
    c1 = (v0 - r2 * x0) / (r1 - r2)
    return c1 * np.exp(r1 * t) + (x0 - c1) * np.exp(r2 * t)


@pytest.mark.parametrize(
    ('b', 'case'),
    [(8.0, 'under-damped (zeta 0.2, thesis fig 5.17)'),
     (40.0, 'critically damped (zeta 1)'),
     (120.0, 'over-damped (zeta 1.5)')],
)
def test_admittance_free_response_matches_the_damped_oscillator(b, case):
    """Eq 3.10 with F_hand = 0 from an initial offset: x(t) of the analytic oscillator.

    The object starts at the tool's first position (offset from x0) at rest at t = 0; the state
    of sample i is the object at t = (i + 1) T; the hand force is zero; 2 s at 1 kHz; error
    relative to the initial offset below 1e-3, on both axes.
    """
    x0 = np.array([0.30, 0.05])
    offset = np.array([0.02, -0.015])
    ve = VirtualEnvironment(VirtualEnvParams(model='mbk', M=M, B=b, K=K, x0=tuple(x0)))
    n = int(round(DURATION / DT)) + 1
    positions = np.empty((n, 2))
    velocities = np.empty((n, 2))
    tool = x0 + offset
    for i in range(n):
        state = ve.update(tool, np.zeros(2), np.zeros(2), DT)
        positions[i], velocities[i] = state.position, state.velocity
    t = np.arange(1, n + 1) * DT
    for axis in range(2):
        expected = damped_oscillator(t, M, b, K, offset[axis], 0.0)
        err = np.max(np.abs(positions[:, axis] - x0[axis] - expected)) / abs(offset[axis])
        assert err < 1e-3, f'{case}, axis {axis}: relative error {err:.2e}'
        # velocity: derivative of the analytic response, by central differences of it
        h = 1e-6
        v_expected = (damped_oscillator(t + h, M, b, K, offset[axis], 0.0)
                      - damped_oscillator(t - h, M, b, K, offset[axis], 0.0)) / (2 * h)
        v_scale = math.sqrt(K / M) * abs(offset[axis])
        assert np.max(np.abs(velocities[:, axis] - v_expected)) / v_scale < 1e-3


def test_admittance_step_force_settles_at_f_over_k():
    """Constant hand force F: the M-B-K object settles at x0 + F / K (static eq 3.10)."""
    x0 = np.array([0.30, 0.05])
    ve = VirtualEnvironment(VirtualEnvParams(model='mbk', M=(2.0, 4.0), B=(40.0, 60.0),
                                             K=(200.0, 400.0), x0=tuple(x0)))
    f = np.array([4.0, -2.0])
    for _ in range(3000):
        state = ve.update(x0, np.zeros(2), f, DT)
    np.testing.assert_allclose(state.position, x0 + f / np.array([200.0, 400.0]), atol=1e-7)
    assert state.potential_energy == pytest.approx(0.5 * (4.0**2 / 200 + 2.0**2 / 400), rel=1e-5)


def test_x0_defaults_to_the_first_tool_position():
    ve = VirtualEnvironment(VirtualEnvParams(model='mbk', M=1.0, B=0.0, K=100.0))
    first = np.array([0.31, 0.02])
    ve.update(first, np.zeros(2), np.zeros(2), DT)
    np.testing.assert_array_equal(ve.start_point, first)
    # impedance: F = K (x0 - x) at rest, with x0 the first position
    tool = ve.impedance(first + np.array([0.01, -0.02]), np.zeros(2), DT)
    np.testing.assert_allclose(tool.force, [-1.0, 2.0], atol=1e-12)


def test_desired_acceleration_is_at_the_tools_state():
    """x_dd_d = M^-1 (F_hand - B xd - K (x - x0)) with the tool's x, xd (not the object's)."""
    p = VirtualEnvParams(model='mbk', M=(2.0, 4.0), B=(30.0, 44.0), K=200.0, x0=(0.30, 0.10))
    ve = VirtualEnvironment(p)
    state = ve.update(np.array([0.31, 0.08]), np.array([0.1, 0.05]), np.array([5.0, -1.0]), DT)
    # by hand (test_models): F_e = (-5, 1.8) N, x_dd_d = ((5 - 5)/2, (-1 + 1.8)/4) = (0, 0.2)
    np.testing.assert_allclose(state.force, [-5.0, 1.8], atol=1e-12)
    np.testing.assert_allclose(state.desired_acceleration, [0.0, 0.2], atol=1e-12)


def test_two_spring_admittance_conserves_energy_without_damping():
    """Undamped block on the two springs released from an offset: kinetic + potential constant."""
    start = (0.33, 0.05)
    ve = VirtualEnvironment(VirtualEnvParams(model='two_spring', M=1.0, B=0.0, x0=start))
    tool = np.array(start) + np.array([-0.03, 0.02])
    energies = []
    for _ in range(2000):
        s = ve.update(tool, np.zeros(2), np.zeros(2), DT)
        energies.append(s.kinetic_energy + s.potential_energy)
    assert energies[0] > 0.1
    assert np.max(np.abs(np.array(energies) - energies[0])) / energies[0] < 1e-6


def test_wall_admittance_object_rebounds_and_contact_is_the_tools():
    """A free virtual mass pushed into the wall is pushed back out; contact follows the tool."""
    p = VirtualEnvParams(model='wall', M=1.0, wall_position=(0.30, 0.0), wall_normal=(-1.0, 0.0),
                         wall_K=2000.0, wall_B=10.0)
    ve = VirtualEnvironment(p)
    tool_out = np.array([0.29, 0.0])
    state = ve.update(tool_out, np.zeros(2), np.array([2.0, 0.0]), DT)
    assert not state.contact and state.penetration == 0.0
    np.testing.assert_array_equal(state.force, [0.0, 0.0])
    max_x = 0.0
    for _ in range(1500):
        state = ve.update(tool_out, np.zeros(2), np.array([2.0, 0.0]), DT)
        max_x = max(max_x, state.position[0])
    # 2 N on 1 kg over 0.01 m: 0.02 J at impact; without damping the wall would stop it at d
    # with K d^2 / 2 = 0.02 + 2 d, d = 5.6 mm; the damper (zeta = 0.11) stops it earlier.
    assert 0.30 + 0.002 < max_x < 0.30 + 0.0056
    # it settles where K d = 2 N: 1 mm inside
    assert state.position[0] == pytest.approx(0.30 + 2.0 / 2000.0, abs=5e-5)
    assert not state.contact
    tool_in = ve.impedance(np.array([0.305, 0.0]), np.zeros(2), DT)
    assert tool_in.contact and tool_in.penetration == pytest.approx(0.005)


def test_model_switch_and_parameter_change_take_effect_at_the_next_sample():
    ve = VirtualEnvironment(VirtualEnvParams(model='mbk', M=1.0, B=0.0, K=100.0,
                                             x0=(0.30, 0.0)))
    x = np.array([0.31, 0.0])
    assert ve.impedance(x, np.zeros(2), DT).force[0] == pytest.approx(-1.0)
    ve.set_params(ve.params.replace(K=(300.0, 100.0)))
    assert ve.impedance(x, np.zeros(2), DT).force[0] == pytest.approx(-3.0)
    ve.set_params(ve.params.replace(model='wall', wall_position=(0.305, 0.0)))
    tool = ve.impedance(x, np.zeros(2), DT)
    assert tool.contact and tool.force[0] == pytest.approx(-2000.0 * 0.005)
    ve.set_params(ve.params.replace(model='two_spring'))
    tool = ve.impedance(np.array([0.25, 0.0]), np.zeros(2), DT)
    assert tool.force[0] == pytest.approx(22.35691, abs=1e-4)  # test_models, dx = (-0.05, 0)
    for model in ('mbk', 'wall', 'two_spring', 'mbk'):
        ve.set_params(ve.params.replace(model=model, M=1e-3, K=1e4, B=0.0))
        for _ in range(50):
            s = ve.update(np.array([0.31, 0.0]), np.array([0.5, 0.0]), np.array([1.0, 0.0]), DT)
            assert np.all(np.isfinite(s.position)) and np.all(np.isfinite(s.velocity))
            assert np.all(np.isfinite(s.desired_acceleration)) and np.isfinite(s.kinetic_energy)


def test_a_diverging_object_restarts_at_the_tool_instead_of_producing_nan():
    """Two springs on a 1e-12 kg block: omega = sqrt(2 k / M) = 3e7 rad/s, so even the largest
    number of RK4 sub-steps leaves omega h = 30, far beyond RK4's stability limit (2.8).

    The integration overflows within a few samples; the object then restarts at the tool at rest
    and every output stays finite.
    """
    start = np.array([0.33, 0.05])
    ve = VirtualEnvironment(VirtualEnvParams(model='two_spring', M=1e-12, x0=tuple(start)))
    tool = start + np.array([-0.01, 0.0])
    for _ in range(100):
        s = ve.update(tool, np.zeros(2), np.zeros(2), DT)
        assert np.all(np.isfinite(s.position)) and np.all(np.isfinite(s.velocity))
        assert np.isfinite(s.kinetic_energy) and np.isfinite(s.potential_energy)
        if ve.object_restarts:
            break
    assert ve.object_restarts == 1
    np.testing.assert_array_equal(s.position, tool)
    np.testing.assert_array_equal(s.velocity, [0.0, 0.0])


def test_a_mass_whose_acceleration_overflows_restarts_the_object_and_publishes_finite():
    """M = 2.2e-311 kg (a subnormal, accepted as > 0; found by the node fuzzing): F / M overflows
    to infinity although the integration itself stays finite. The object restarts at the tool at
    rest, as for a diverging integration, and the published acceleration is finite (zero)."""
    ve = VirtualEnvironment(VirtualEnvParams(model='mbk', M=2.225073858507e-311, K=100.0,
                                             x0=(0.30, 0.0)))
    s = ve.update(np.array([0.31, 0.0]), np.zeros(2), np.array([3.0, 0.5]), DT)
    assert np.all(np.isfinite(s.desired_acceleration)), s.desired_acceleration
    assert np.all(np.isfinite(s.position)) and np.all(np.isfinite(s.velocity))
    assert ve.object_restarts >= 1


def test_going_back_to_automatic_x0_takes_the_next_tool_position():
    ve = VirtualEnvironment(VirtualEnvParams(model='mbk', K=100.0, x0=(0.30, 0.0)))
    ve.impedance(np.array([0.31, 0.0]), np.zeros(2), DT)
    ve.set_params(ve.params.replace(x0=[]))
    assert ve.start_point is None
    tool = ve.impedance(np.array([0.32, 0.01]), np.zeros(2), DT)
    np.testing.assert_array_equal(ve.start_point, [0.32, 0.01])
    np.testing.assert_allclose(tool.force, [0.0, 0.0], atol=1e-15)


@pytest.mark.parametrize(
    ('changes', 'name', 'allowed'),
    [
        ({'model': 'spring'}, 'model', 'one of mbk, two_spring, wall'),
        ({'M': 0.0}, 'M', '> 0'),
        ({'M': [1.0, -2.0]}, 'M', '> 0'),
        ({'B': -1.0}, 'B', '>= 0'),
        ({'K': [1.0, 2.0, 3.0]}, 'K', 'list of 2'),
        ({'K': float('nan')}, 'K', 'finite'),
        ({'K': 'stiff'}, 'K', 'finite number'),
        ({'K': True}, 'K', 'finite number'),
        ({'x0': [0.3]}, 'x0', 'empty list'),
        ({'spring_K': -458.0}, 'spring_K', '>= 0'),
        ({'spring_rest_length': 0.0}, 'spring_rest_length', '> 0'),
        ({'spring_angle_deg': 120.0}, 'spring_angle_deg', '<= 90'),
        ({'wall_normal': [0.0, 0.0]}, 'wall_normal', 'non-zero'),
        ({'wall_position': [0.3, float('inf')]}, 'wall_position', 'finite'),
        ({'wall_K': -1.0}, 'wall_K', '>= 0'),
        ({'wall_B': -1.0}, 'wall_B', '>= 0'),
        ({'stiffness': 1.0}, 'stiffness', 'not a VE parameter'),
    ],
)
def test_bad_parameters_are_refused_with_what_is_allowed(changes, name, allowed):
    p = VirtualEnvParams()
    with pytest.raises(VirtualEnvParameterError) as info:
        p.replace(**changes) if name in VirtualEnvParams.names() else \
            VirtualEnvParams.from_values(changes)
    assert info.value.name == name
    assert allowed in str(info.value)
    assert isinstance(info.value, VirtualEnvError) and isinstance(info.value, ValueError)


def test_scalars_and_pairs_are_accepted():
    p = VirtualEnvParams.from_values({'M': 2, 'B': [30, 44.0], 'K': 200.0, 'x0': [0.3, 0],
                                      'wall_normal': [0.0, 3.0]})
    assert p.M == (2.0, 2.0) and p.B == (30.0, 44.0) and p.K == (200.0, 200.0)
    assert p.x0 == (0.3, 0.0) and p.wall_normal == (0.0, 1.0)
    assert VirtualEnvParams.from_values({'x0': []}).x0 is None


def test_bad_inputs_raise_instead_of_producing_nan():
    ve = VirtualEnvironment()
    with pytest.raises(VirtualEnvInputError):
        ve.impedance(np.array([np.nan, 0.0]), np.zeros(2), DT)
    with pytest.raises(VirtualEnvInputError):
        ve.impedance(np.zeros(3), np.zeros(2), DT)
    with pytest.raises(VirtualEnvInputError):
        ve.update(np.zeros(2), np.zeros(2), np.zeros(2), 0.0)
    with pytest.raises(VirtualEnvError):
        ve.set_params({'model': 'mbk'})


def test_an_object_whose_energy_overflows_restarts_and_publishes_finite():
    """Found by the node fuzzing (docs/faults.md, gap 15): earlier cases left the object at
    x = 5.2e295 m, v = -4.5e296 m/s, still finite numbers, whose kinetic and potential energies
    (m v^2 / 2, K x^2 / 2) overflow to infinity on /virtual_env/state. Set here as those cases
    left it; the object restarts at the tool at rest, as for a diverging integration."""
    ve = VirtualEnvironment(VirtualEnvParams(model='mbk', M=2.0, K=100.0, B=1.0,
                                             x0=(0.30, 0.0)))
    tool = np.array([0.31, 0.0])
    ve.update(tool, np.zeros(2), np.zeros(2), DT)
    ve._object_x = np.array([5.17101953497145e+295, 804852323753.4312])
    ve._object_v = np.array([-4.457282408294991e+296, -6937614680584.108])
    s = ve.update(tool, np.zeros(2), np.array([0.4, 0.8]), DT)
    assert np.isfinite(s.kinetic_energy) and np.isfinite(s.potential_energy)
    assert ve.object_restarts == 1
    np.testing.assert_array_equal(s.position, tool)
    np.testing.assert_array_equal(s.velocity, [0.0, 0.0])


def test_a_spring_rest_beyond_the_floats_energy_is_refused():
    """x0 = [0, 9.5e152] m was accepted (finite); K (x - x0)^2 / 2 is beyond the floats even with
    the object at rest at the tool (found by the node fuzzing): refused with what is allowed."""
    with pytest.raises(VirtualEnvParameterError, match='within 10 m of the base'):
        VirtualEnvParams(model='mbk', x0=(0.0, 9.481438755327995e+152))
    with pytest.raises(VirtualEnvParameterError, match='within 10 m of the base'):
        VirtualEnvParams(model='wall', wall_position=(11.0, 0.0))
    VirtualEnvParams(model='mbk', x0=(0.30, 0.0))
