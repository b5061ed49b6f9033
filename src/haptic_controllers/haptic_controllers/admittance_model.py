"""Discrete-time single-DOF model of Keemink et al. 2018 with this package's admittance law.

ROS-free.

The robot of Fig. 5 / eq 2, ``(m_r + m_ps) vd + b_r v = F_ext + F_c`` (``k_r = 1``), sampled at
period ``T`` with both forces held over the sample (zero-order hold):
``v_{k+1} = a v_k + b (F_ext,k + F_c,k)``, ``a = exp(-b_r T / (m_r + m_ps))``. The force sensor
sits between the robot and the post-sensor inertia: ``F_s,k = F_ext,k - m_ps (v_k - v_{k-1}) / T``
(eq 5's ``F_ext - m_ps v s``). The controller is the one of
:mod:`haptic_controllers.admittance` with ``J = 1``: the same discrete blocks, so that
:func:`discrete_admittance` is the exact transfer function of :func:`simulate`.

Usage::

    plant = SingleDofPlant()                         # Table 1: m_r 10 kg, m_ps 2 kg, b_r 5 Ns/m
    y_a = discrete_admittance(AdmittanceParams(), plant, dt=1e-3)
    resp = frequency_response(y_a, w, dt)           # Y_a(e^{jwT}) [m/(N s)]
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from haptic_controllers.admittance import (
    AdmittanceError,
    AdmittanceParams,
    ReferenceGenerator,
    VelocityLoop,
    VirtualDynamics,
    _axis_array,
    derivative_coefficients,
    first_order_lowpass_coefficients,
    force_filter_coefficients,
    integrator_coefficients,
)
from haptic_controllers.passivity import Rational

__all__ = [
    'SingleDofPlant',
    'discrete_admittance',
    'discrete_poles',
    'frequency_response',
    'is_discrete_stable',
    'simulate',
]


@dataclass
class SingleDofPlant:
    """Rigid single-DOF robot of Keemink et al. 2018 (Fig. 5, Table 1).

    Attributes:
        m_r: pre-sensor inertia [kg].
        m_ps: post-sensor inertia [kg].
        b_r: viscous damping [Ns/m].
    """

    m_r: float = 10.0
    m_ps: float = 2.0
    b_r: float = 5.0

    def discrete(self, dt: float) -> tuple[float, float]:
        """``(a, b)`` of ``v_{k+1} = a v_k + b F_k`` (exact for a force held over the sample)."""
        m = self.m_r + self.m_ps
        if self.b_r == 0.0:
            return 1.0, dt / m
        a = float(np.exp(-self.b_r * dt / m))
        return a, (1.0 - a) / self.b_r


def _fr(x: float) -> Fraction:
    x = float(x)
    if not np.isfinite(x):
        raise AdmittanceError(
            f'a coefficient of the closed loop is {x}: the parameters overflow the exact model')
    return Fraction(x)


def _tf(ba: tuple[np.ndarray, np.ndarray]) -> Rational:
    b, a = ba
    return Rational([_fr(x) for x in b], [_fr(x) for x in a])


def discrete_admittance(params: AdmittanceParams, plant: SingleDofPlant, dt: float) -> Rational:
    """``Y_a = v / F_ext`` as a rational function of ``z^-1`` (axis 0 of ``params``)."""
    params.validate(1, 1.0 / dt)
    w = Rational([Fraction(0), Fraction(1)])  # z^-1
    diff = (1 - w) * (1 / _fr(dt))
    a, b = plant.discrete(dt)
    p_v = _fr(b) * w / (1 - _fr(a) * w)  # v / F_total
    s_f = _tf(force_filter_coefficients(int(params.filter_order), params.cutoff_hz, 1.0 / dt))
    lp_c = _tf(first_order_lowpass_coefficients(float(params.tau_c), dt))
    vd = VirtualDynamics(
        _axis_array(params.m_v, 1, 'm_v'),
        _axis_array(params.b_v, 1, 'b_v'),
        _axis_array(params.k_v, 1, 'k_v'),
        dt,
    )
    y_v = _tf(vd.transfer_function(0))
    lead = 1 + _fr(params.k_a) * diff
    c_fb = (
        _fr(params.k_p)
        + _tf(integrator_coefficients(float(params.k_i), dt))
        + _tf(derivative_coefficients(float(params.k_d), float(params.tau_d), dt))
    )
    mu_ff = _fr(_axis_array(params.mu_ff, 1, 'mu_ff')[0])
    beta_ff = _fr(_axis_array(params.beta_ff, 1, 'beta_ff')[0])
    mu_c = _fr(_axis_array(params.mu_c, 1, 'mu_c')[0])
    g_f = _fr(params.G_f)
    # Signals as (coefficient of F_ext, coefficient of v).
    f_m = (s_f, -s_f * _fr(plant.m_ps) * diff)
    f_in = (f_m[0], f_m[1] + mu_c * lp_c * diff)
    v_ref = (y_v * lead * f_in[0], y_v * lead * f_in[1])
    c_ref = c_fb + mu_ff * diff + beta_ff  # acting on v_ref
    f_c_ext = c_ref * v_ref[0] + g_f * f_m[0]
    f_c_v = c_ref * v_ref[1] - c_fb + g_f * f_m[1]
    return (p_v * (1 + f_c_ext) / (1 - p_v * f_c_v)).reduced()


def discrete_poles(y: Rational) -> np.ndarray:
    """Poles ``z`` of a rational function of ``z^-1`` (``z = 1 / w`` for the roots ``w``)."""
    den = y.den_coef
    if len(den) < 2:
        return np.zeros(0, dtype=complex)
    return 1.0 / np.roots(den[::-1])


def is_discrete_stable(params: AdmittanceParams, plant: SingleDofPlant, dt: float) -> bool:
    """Uncoupled stability of the sampled loop, in discrete time.

    Keemink et al. 2018, section 4.2, condition 1.

    All poles of ``Y_a(z)`` inside the unit circle, or on it at ``z = 1`` (the free virtual
    inertia), with a relative tolerance of 1e-6.
    """
    poles = discrete_poles(discrete_admittance(params, plant, dt))
    return bool(np.all(np.abs(poles) <= 1.0 + 1e-6))


def frequency_response(y: Rational, w: np.ndarray, dt: float) -> np.ndarray:
    """``Y(e^{j w T})`` of a rational function of ``z^-1`` at angular frequencies ``w`` [rad/s]."""
    return y(np.exp(-1j * np.asarray(w, float) * dt))


def simulate(
    params: AdmittanceParams, plant: SingleDofPlant, f_ext: np.ndarray, dt: float
) -> np.ndarray:
    """Velocity ``v_k`` [m/s] of the plant under the law for the force sequence ``f_ext`` [N].

    Runs the package's :class:`ReferenceGenerator` and :class:`VelocityLoop` with ``J = 1`` (no
    torque limit), from rest.
    """
    params.validate(1, 1.0 / dt)
    ref_gen = ReferenceGenerator(params, 1, dt)
    loop = VelocityLoop(params, 1, dt)
    ref_gen.reset()
    loop.reset()
    a, b = plant.discrete(dt)
    v = np.zeros(1)
    v_prev = np.zeros(1)
    f_i = np.zeros(1)
    out = np.zeros(len(f_ext))
    for k, fe in enumerate(np.asarray(f_ext, float)):
        out[k] = v[0]
        f_s = fe - plant.m_ps * (v - v_prev) / dt
        ref = ref_gen.update(f_s, v)
        f_p, f_i_inc, f_d, f_ff, f_gf = loop.update(ref.v_ref - v, ref)
        f_i = f_i + f_i_inc
        f_c = f_p + f_i + f_d + f_ff + f_gf
        v_prev = v
        v = a * v + b * (fe + f_c)
    return out
