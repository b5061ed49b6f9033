"""The float paths of the M-B-K object give the bits of the numpy form they replace.

``MBK.force2``, ``step2``, ``potential_energy2`` and ``VirtualEnvironment.admittance`` of an
M-B-K or multisine object compute per axis in Python floats; the reference here is the numpy
form on 2-vectors (the same operations, in the same order). Compared bit for bit, on random
values of every magnitude (Hypothesis).
"""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from virtual_env.environment import ToolSample, VirtualEnvironment
from virtual_env.models import MBK
from virtual_env.params import VirtualEnvParams

DT = 1e-3

values = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)
positive = st.floats(min_value=1e-3, max_value=1e4)
nonnegative = st.one_of(st.just(0.0), st.floats(min_value=1e-6, max_value=1e5))
pairs = st.tuples(values, values)


def same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def numpy_force(m: MBK, x, xd):
    return -m.B * np.asarray(xd) - m.K * (np.asarray(x) - m.x0)


def numpy_step(m: MBK, x, xd, f, dt):
    phi, gamma = m._zoh(dt)
    e = np.asarray(x) - m.x0
    v = np.asarray(xd)
    f = np.asarray(f)
    return (m.x0 + (phi[:, 0, 0] * e + phi[:, 0, 1] * v + gamma[:, 0] * f),
            phi[:, 1, 0] * e + phi[:, 1, 1] * v + gamma[:, 1] * f)


@settings(max_examples=200, deadline=None)
@given(st.tuples(positive, positive), st.tuples(nonnegative, nonnegative),
       st.tuples(nonnegative, nonnegative), pairs, pairs, pairs, pairs)
def test_mbk_float_paths_are_the_numpy_form(M, B, K, x0, x, xd, f):
    m = MBK(np.array(M), np.array(B), np.array(K), np.array(x0))
    assert m.is_planar
    assert same_bits(m.force2(list(x), list(xd)), numpy_force(m, x, xd))
    assert same_bits(m.force(np.array(x), np.array(xd)), numpy_force(m, x, xd))
    x_next, v_next = m.step2(list(x), list(xd), list(f), DT)
    ref_x, ref_v = numpy_step(m, x, xd, f, DT)
    assert same_bits(x_next, ref_x) and same_bits(v_next, ref_v)
    assert same_bits(m.step(np.array(x), np.array(xd), np.array(f), DT), (ref_x, ref_v))
    d = np.array(x) - m.x0
    assert same_bits(m.potential_energy2(list(x)), float(0.5 * (m.K * d * d).sum()))


def numpy_admittance(env: VirtualEnvironment, model: MBK, state: dict, f_hand, tool, dt):
    """The numpy form of VirtualEnvironment.admittance for an M-B-K or multisine object."""
    m = np.array(env.params.M)
    drive = f_hand + tool.force if env.params.model == 'multisine' else f_hand
    x, v = numpy_step(model, state['x'], state['v'], drive, dt)
    acceleration = (f_hand + tool.force) / m
    kinetic = float(0.5 * (m * v * v).sum())
    d = x - model.x0
    potential = float(0.5 * (model.K * d * d).sum())
    state['x'], state['v'] = x, v
    return x, v, acceleration, kinetic, potential


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(['mbk', 'multisine']), st.tuples(positive, positive),
       st.tuples(nonnegative, nonnegative), st.tuples(nonnegative, nonnegative),
       st.lists(st.tuples(pairs, pairs, pairs), min_size=1, max_size=20))
def test_mbk_admittance_is_the_numpy_form(model, M, B, K, samples):
    params = VirtualEnvParams(model=model, M=M, B=B, K=K, multisine_bins=(1, 3),
                              multisine_period_samples=16)
    env = VirtualEnvironment(params)
    first = env.impedance(np.array(samples[0][0]), np.zeros(2), DT)
    state = {'x': np.array(first.position), 'v': np.zeros(2)}
    active = env._active_model()
    for x, xd, f_hand in samples:
        tool = env.impedance(np.array(x), np.array(xd), DT)
        if model == 'mbk':  # the tool's force: the numpy form of the environment force
            assert same_bits(tool.force, numpy_force(active, x, xd))
        restarts = env.object_restarts
        got = env.admittance(np.array(f_hand), tool, DT)
        ref = numpy_admittance(env, active, state, np.array(f_hand), tool, DT)
        assert env.object_restarts == restarts  # these magnitudes stay finite
        assert same_bits(got.position, ref[0]) and same_bits(got.velocity, ref[1])
        assert same_bits(got.desired_acceleration, ref[2])
        assert same_bits(got.kinetic_energy, ref[3]) and same_bits(got.potential_energy, ref[4])
        assert same_bits(got.force, tool.force)
        assert isinstance(got.kinetic_energy, float) and isinstance(got.potential_energy, float)


def test_the_float_path_restarts_a_non_finite_object_at_the_tool():
    # A mass whose F / M overflows (as test_environment's numpy-path case): the object restarts
    # at the tool at rest, the state published is finite.
    env = VirtualEnvironment(VirtualEnvParams(model='mbk', M=1e-311, B=0.0, K=0.0))
    tool = env.impedance(np.array([0.3, 0.1]), np.zeros(2), DT)
    s = env.admittance(np.array([5.0, 0.0]), tool, DT)
    assert env.object_restarts == 1
    assert same_bits(s.position, tool.position) and same_bits(s.velocity, np.zeros(2))
    assert all(math.isfinite(v) for v in (*s.desired_acceleration, s.kinetic_energy))


def test_a_tool_sample_with_a_list_force_is_taken():
    env = VirtualEnvironment(VirtualEnvParams(model='mbk', M=2.0, B=10.0, K=100.0))
    tool = env.impedance(np.array([0.3, 0.1]), np.zeros(2), DT)
    listed = ToolSample(tool.position, tool.velocity, [1.0, -2.0], False, 0.0)
    s = env.admittance(np.array([1.0, 0.0]), listed, DT)
    assert same_bits(s.force, [1.0, -2.0])
