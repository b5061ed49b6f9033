"""The admittance law's float paths give the bits of the numpy form they replace.

The controller computes per axis in Python floats (``LinearFilter.step``/``step2``,
``VirtualDynamics.update2``, ``ReferenceGenerator.update2``, ``VelocityLoop.update2``), inverts
J and J^T with the ufunc ``np.linalg.inv`` wraps (``haptic_controllers.lapack``, also the
impedance controller's), and skips the matrix product of a zero vector.
The reference here is the numpy form on 2-vectors (the blocks' ``update`` methods, and the law
as it was written on arrays): compared bit for bit on random parameters and inputs, with every
option of the law (Hypothesis).
"""

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_common.linalg import all_finite, damped_pseudo_inverse, smallest_singular_value
from haptic_controllers.admittance import (
    AdmittanceController,
    AdmittanceParams,
    ControllerOutput,
    LinearFilter,
    ReferenceGenerator,
    VelocityLoop,
    _matvec,
)
from haptic_controllers.lapack import damped_inverse, inverse
from haptic_device_sim.arm import ArmModel

DT = 1e-3
ARM = ArmModel()

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
small = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False, allow_infinity=False)
gain = st.one_of(st.just(0.0), st.floats(min_value=1e-3, max_value=1e3))


def same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def numpy_filter_step(b, a, z, u):
    """DF-II transposed on arrays (the form LinearFilter.update had): returns y, new z."""
    if len(a) == 1:
        return b[0] * u, z
    z = z.copy()
    y = b[0] * u + z[0]
    for i in range(len(z) - 1):
        z[i] = b[i + 1] * u - a[i + 1] * y + z[i + 1]
    z[-1] = b[-1] * u - a[-1] * y
    return y, z


@settings(max_examples=150, deadline=None)
@given(st.lists(small, min_size=1, max_size=4), st.lists(small, min_size=1, max_size=4),
       st.integers(1, 3), st.lists(finite, min_size=3, max_size=3), st.data())
def test_linear_filter_is_the_numpy_form(b, a, n_axes, u_values, data):
    if abs(a[0]) < 0.1:
        a[0] = 1.0
    f = LinearFilter(b, a, n_axes)
    z = data.draw(st.lists(finite, min_size=f.z.size, max_size=f.z.size))
    f.z = np.reshape(z, f.z.shape)
    z = f.z
    for k, value in enumerate(u_values):
        u = np.full(n_axes, value) * (1.0 + np.arange(n_axes))
        y_ref, z = numpy_filter_step(f.b, f.a, z, u)
        if n_axes == 2 and k % 2:
            y = np.array(f.step2(*u.tolist()))
        elif k % 3 == 2:
            y = np.array(f.step(u.tolist()))
        else:
            y = f.update(u)
        assert same_bits(y, y_ref)
        assert same_bits(f.z, z)


def test_the_state_is_read_and_set_as_an_array():
    f = LinearFilter([1.0, -1.0], [1.0, -0.5], 2)
    f.reset(np.array([2.0, 3.0]))
    assert f.z.shape == (1, 2)
    g = LinearFilter([1.0, -1.0], [1.0, -0.5], 2)
    g.z = f.z
    assert same_bits(g.z, f.z)
    g.reset()
    assert same_bits(g.z, np.zeros((1, 2)))


@settings(max_examples=100, deadline=None)
@given(st.lists(small, min_size=4, max_size=4), st.lists(small, min_size=4, max_size=4))
def test_matvec_is_numpys_product(entries, vector):
    m = np.array(entries).reshape(2, 2)
    for mat in (m, m.T):
        assert same_bits(_matvec(mat, tuple(vector[:2])), (mat @ np.array(vector[:2])))
        for zero in itertools.product((0.0, -0.0), repeat=2):  # numpy's product: +0.0
            assert same_bits(_matvec(mat, zero), mat @ np.array(zero))


@settings(max_examples=200, deadline=None)
@given(st.lists(small, min_size=4, max_size=4))
def test_lapack_inverse_is_np_linalg_inv(entries):
    m = np.array(entries).reshape(2, 2)
    if abs(np.linalg.det(m)) < 1e-6:
        return
    for mat in (m, m.T, np.ascontiguousarray(m.T)):
        assert same_bits(inverse(mat), np.linalg.inv(mat))
        sigma = smallest_singular_value(mat)
        for sigma_min in (0.5 * sigma, 2.0 * sigma):  # plain and damped
            got, guard = damped_inverse(mat, sigma_min, 0.01, sigma)
            want, want_guard = damped_pseudo_inverse(mat, sigma_min, 0.01, sigma)
            assert same_bits(got, want) and guard == want_guard


def test_lapack_inverse_of_a_singular_matrix_raises_as_np_linalg_inv():
    import pytest

    with pytest.raises(np.linalg.LinAlgError), np.errstate(invalid='ignore'):
        inverse(np.array([[1.0, 2.0], [2.0, 4.0]]))


params_strategy = st.builds(
    AdmittanceParams,
    m_v=st.tuples(st.floats(0.05, 20.0), st.floats(0.05, 20.0)),
    b_v=st.tuples(gain, gain), k_v=st.tuples(gain, gain),
    k_p=st.floats(0.0, 500.0), k_i=st.floats(0.0, 5000.0), k_d=gain,
    tau_d=st.one_of(st.just(0.0), st.floats(1e-4, 0.1)), G_f=st.floats(0.0, 3.0),
    mu_ff=st.tuples(gain, gain), beta_ff=st.tuples(gain, gain),
    filter_order=st.integers(0, 3), cutoff_hz=st.floats(5.0, 200.0),
    mu_c=st.tuples(gain, gain), tau_c=st.one_of(st.just(0.0), st.floats(1e-4, 0.1)),
    k_a=st.one_of(st.just(0.0), st.floats(1e-4, 0.05)),
    torque_limits=st.tuples(st.floats(0.05, 20.0), st.floats(0.05, 20.0)),
)


@settings(max_examples=60, deadline=None)
@given(params_strategy, st.lists(st.tuples(small, small), min_size=4, max_size=4),
       st.lists(st.tuples(small, small), min_size=4, max_size=4))
def test_reference_generator_and_velocity_loop_are_the_numpy_form(params, forces, speeds):
    fast, ref = ReferenceGenerator(params, 2, DT), ReferenceGenerator(params, 2, DT)
    loop_fast, loop_ref = VelocityLoop(params, 2, DT), VelocityLoop(params, 2, DT)
    for g in (fast, ref):
        g.reset(np.array(forces[0]), np.array(speeds[0]))
    for k, (f, v) in enumerate(zip(forces, speeds, strict=True)):
        external = None if k % 2 else (np.array(v) * 0.01, np.array(f) * 0.001)
        r = ref.update(np.array(f), np.array(v), external)
        f_m, fm, x_v, v_ref, a_ref = fast.update2(
            np.array(f), v, None if external is None else tuple(
                tuple(e.tolist()) for e in external))
        assert same_bits(f_m, r.f_m) and same_bits(np.array(fm), r.f_m)
        assert same_bits(np.array(x_v), r.x_v)
        assert same_bits(np.array(v_ref), r.v_ref) and same_bits(np.array(a_ref), r.a_ref)
        e = r.v_ref - np.array(v)
        for got, want in zip(loop_fast.update2(tuple(e.tolist()), fm, v_ref, a_ref),
                             loop_ref.update(e, r), strict=True):
            assert same_bits(np.array(got), want)


class NumpyLaw(AdmittanceController):
    """The law as it was written on numpy arrays (the reference of the float form)."""

    def _update(self, q, dq, f_hand, dt, external):
        q, dq, f_hand = (np.asarray(v, dtype=float) for v in (q, dq, f_hand))
        if self._pending or self._dt is None or abs(dt - self._dt) > 1e-12:
            self._rebuild(dt)
        jac = self.arm.jacobian(q)
        v = jac @ dq
        if not self.started:
            self.x_rest = (np.asarray(self.params.x0, float) if self.params.x0 is not None
                           else self.arm.forward_kinematics(q))
            self.reference.reset(np.zeros(2), v)
            self.reference.virtual.reset(self.arm.forward_kinematics(q) - self.x_rest)
            self.loop.reset()
            self.tau_i = np.zeros(2)
            self.started = True
        if external is not None:
            external = (np.asarray(external[0], float) - self.x_rest, external[1])
        ref = self.reference.update(f_hand, v, external)
        sigma = smallest_singular_value(jac)
        jac_inv, guard = damped_pseudo_inverse(jac, self.sigma_min, self.damping, sigma)
        dq_d = jac_inv @ ref.v_ref
        e = jac @ (dq_d - dq)
        f_p, f_i_inc, f_d, f_ff, f_gf = self.loop.update(e, ref)
        jt = jac.T
        tau_p, tau_d, tau_ff, tau_gf = jt @ f_p, jt @ f_d, jt @ f_ff, jt @ f_gf
        rest = tau_p + tau_d + tau_ff + tau_gf
        lim = np.asarray(self.params.torque_limits, dtype=float)
        tau_i_inc = jt @ f_i_inc
        candidate = self.tau_i + tau_i_inc
        total = candidate + rest
        frozen = (np.abs(total) > lim) & (np.sign(tau_i_inc) == np.sign(total))
        self.tau_i = (self.tau_i if frozen.any() else candidate).clip(-lim, lim)
        computed = self.tau_i + rest
        jt_inv, _ = damped_pseudo_inverse(jt, self.sigma_min, self.damping, sigma)
        out = ControllerOutput(
            torque=computed.clip(-lim, lim), torque_computed=computed,
            terms=np.array([tau_p, self.tau_i, tau_d, tau_ff, tau_gf]),
            saturated=np.abs(computed) > lim, v_ref=ref.v_ref, v=v,
            x_v=ref.x_v + self.x_rest, f_m=ref.f_m, force_command=jt_inv @ computed,
            dq_d=dq_d, sigma_min=sigma, guard_active=guard)
        ok = all_finite(out.torque_computed, out.terms, out.v_ref, out.v, out.x_v, out.f_m,
                        out.force_command, out.dq_d, self.tau_i, self.reference.virtual.x,
                        self.reference.virtual.v)
        return out, (() if ok else (float('nan'),))


samples = st.lists(
    st.tuples(st.floats(-1.0, 1.0), st.floats(0.2, 2.8), small, small, small, small),
    min_size=2, max_size=12)


@settings(max_examples=80, deadline=None)
@given(params_strategy, samples, st.booleans(), st.booleans())
def test_the_controller_is_the_numpy_form(params, trajectory, external_source, near_singular):
    fast = AdmittanceController(params, ARM)
    ref = NumpyLaw(AdmittanceParams(**vars(params)), ARM)
    for q0, q1, dq0, dq1, f0, f1 in trajectory:
        q = np.array([q0, 0.01 if near_singular else q1])  # damped inverse near theta2 = 0
        dq, f_hand = np.array([dq0, dq1]) * 0.1, np.array([f0, f1])
        external = ((ARM.forward_kinematics(q) + 0.001, np.array([f1, f0]) * 0.01)
                    if external_source else None)
        a = fast.update(q, dq, f_hand, DT, external)
        b = ref.update(q, dq, f_hand, DT, external)
        for name in ('torque', 'torque_computed', 'terms', 'saturated', 'v_ref', 'v', 'x_v',
                     'f_m', 'force_command', 'dq_d'):
            assert same_bits(getattr(a, name), getattr(b, name)), name
        assert a.sigma_min == b.sigma_min and a.guard_active == b.guard_active
        assert same_bits(fast.tau_i, ref.tau_i) and fast.restarts == ref.restarts


def test_the_controller_is_the_numpy_form_at_the_torque_limits():
    # A hand force on a blocked arm: the integral reaches the limits and freezes (the
    # conditional integration's branch), then the force reverses.
    params = AdmittanceParams(m_v=0.05, b_v=40.0, k_d=0.5, tau_d=0.002, mu_ff=0.2,
                              torque_limits=(0.5, 0.3))
    fast, ref = AdmittanceController(params, ARM), NumpyLaw(AdmittanceParams(**vars(params)), ARM)
    q, frozen = np.array([0.3, 1.2]), 0
    for k in range(600):
        f_hand = np.array([20.0, 20.0]) if k < 400 else np.array([-20.0, 5.0])
        a, b = fast.update(q, np.zeros(2), f_hand, DT), ref.update(q, np.zeros(2), f_hand, DT)
        frozen += bool(a.saturated.any())
        for name in ('torque', 'torque_computed', 'terms', 'saturated', 'force_command'):
            assert same_bits(getattr(a, name), getattr(b, name)), (k, name)
    assert frozen > 100
