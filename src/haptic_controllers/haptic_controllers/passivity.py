"""Passivity of the admittance-controlled single-DOF system of Keemink et al. 2018 (ROS-free).

Keemink et al. 2018, section 4.2: a single-DOF LTI apparent admittance ``Y_a = N / D`` is passive
iff it is
stable and ``Re{Y_a(jw)} >= 0`` for all w, i.e. iff the even polynomial
``Re{N(jw)} Re{D(jw)} + Im{N(jw)} Im{D(jw)}`` is non-negative; Keemink et al. 2018 demand, more
strictly, that each of its coefficients is non-negative. This module gives

* :func:`continuous_admittance`: ``Y_a(s)`` of the single-DOF model (Fig. 4 / Appendix 2 with
  ideal sensors, ``k_r = 1``) for every option of the admittance law;
* :func:`positive_real_coefficients` and :func:`is_positive_real`: the numerical test;
* :func:`closed_form_conditions`: the closed-form conditions of Keemink et al. 2018 (eqs 7-12,
  Table 2, Appendix 3) that apply to the active options, each re-derived (see the notes on each
  condition);
* :func:`arm_axis_models`: the single-DOF robot of each Cartesian axis of the arm at a
  configuration (inertia from :class:`haptic_device_sim.arm.ArmModel`).

Re-derivations that differ from the extracted text (the tests check the forms used here):

* Table 2 / Appendix 3, mass-spring-damper, ``omega^4`` coefficient ``lambda_2``: its ``K_i``
  part is ``-K_i (b_r m_v + b_v m_r)`` (so that it reduces to ``u_2`` of guideline 4 for
  ``k_v = 0`` and to eq 8 times ``m_v`` for ``b_v = 0``), not ``-b_r K_i m_r``:
  ``lambda_2 = u_2 + K_p k_v m_r - 2 (K_p + b_r) k_v m_v``.
* Guideline 4, ``omega^0`` coefficient: ``u_3 = b_v K_i^2`` (as ``d_2`` of section 5.4), not
  ``K_i b_v``; the condition ``b_v >= 0`` is the same.
* The positive-real polynomial does not depend on ``m_ps`` in any of these cases.
* Guideline 1: with the force gain acting on the measured force (as in Appendix 2 and in the
  ``m_app`` of Keemink et al.), eqs 9 and 10 hold unchanged; Appendix 3's ``g_2`` is
  ``(beta_ff - b_r) K_i m_v`` (eq 10 is ``g_2 / m_v``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.signal

from haptic_common.linalg import damped_pseudo_inverse
from haptic_controllers.estimators import HapticControllerError
from haptic_device_sim.arm import ArmModel

__all__ = [
    'AxisModel',
    'Condition',
    'PassivityError',
    'Rational',
    'continuous_admittance',
    'positive_real_coefficients',
    'is_positive_real',
    'is_stable',
    'closed_form_conditions',
    'm_app',
    'k_app',
    'arm_axis_models',
]



class PassivityError(HapticControllerError):
    """Invalid arguments to a passivity evaluation."""


def _coefs(x) -> list:
    if isinstance(x, (int, float, Fraction)):
        return [x]
    return list(x)


def _strip(c: list) -> list:
    c = list(c)
    while len(c) > 1 and c[-1] == 0:
        c.pop()
    return c


def _pmul(a: list, b: list) -> list:
    out = [0] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        if x == 0:
            continue
        for j, y in enumerate(b):
            out[i + j] += x * y
    return _strip(out)


def _padd(a: list, b: list) -> list:
    n = max(len(a), len(b))
    return _strip([(a[i] if i < len(a) else 0) + (b[i] if i < len(b) else 0) for i in range(n)])


def _pdivmod(a: list, b: list) -> tuple[list, list]:
    a, b = _strip(a), _strip(b)
    q = [Fraction(0)] * max(1, len(a) - len(b) + 1)
    r = list(a)
    while len(r) >= len(b) and any(x != 0 for x in r):
        k = len(r) - len(b)
        f = r[-1] / b[-1]
        q[k] = f
        for i, y in enumerate(b):
            r[i + k] -= f * y
        r = _strip(r[:-1]) if len(r) > 1 else [Fraction(0)]
    return _strip(q), _strip(r)


def _pgcd(a: list, b: list) -> list:
    a, b = _strip(a), _strip(b)
    while any(x != 0 for x in b):
        _, r = _pdivmod(a, b)
        a, b = b, r
    return a


class Rational:
    """Ratio of two polynomials, coefficients in ascending powers of one variable.

    With :class:`fractions.Fraction` coefficients the arithmetic is exact and :meth:`reduced`
    cancels common factors exactly (polynomial GCD); with floats it is plain arithmetic.
    """

    def __init__(self, num, den=1) -> None:
        self.num = _strip(_coefs(num))
        self.den = _strip(_coefs(den))

    @staticmethod
    def _of(x) -> Rational:
        return x if isinstance(x, Rational) else Rational(x)

    def __add__(self, o) -> Rational:
        o = self._of(o)
        if self.den == o.den:
            return Rational(_padd(self.num, o.num), self.den)
        return Rational(
            _padd(_pmul(self.num, o.den), _pmul(o.num, self.den)), _pmul(self.den, o.den)
        )

    __radd__ = __add__

    def __neg__(self) -> Rational:
        return Rational([-x for x in self.num], self.den)

    def __sub__(self, o) -> Rational:
        return self + (-self._of(o))

    def __rsub__(self, o) -> Rational:
        return self._of(o) - self

    def __mul__(self, o) -> Rational:
        o = self._of(o)
        return Rational(_pmul(self.num, o.num), _pmul(self.den, o.den))

    __rmul__ = __mul__

    def __truediv__(self, o) -> Rational:
        o = self._of(o)
        return Rational(_pmul(self.num, o.den), _pmul(self.den, o.num))

    def __rtruediv__(self, o) -> Rational:
        return self._of(o) / self

    @property
    def num_coef(self) -> np.ndarray:
        """Numerator coefficients as floats (ascending powers)."""
        return np.array([float(x) for x in self.num])

    @property
    def den_coef(self) -> np.ndarray:
        """Denominator coefficients as floats (ascending powers)."""
        return np.array([float(x) for x in self.den])

    def __call__(self, x: complex | np.ndarray) -> np.ndarray:
        """Value at ``x`` (``s = jw``, or ``z^-1`` for discrete systems)."""
        return np.polyval(self.num_coef[::-1], x) / np.polyval(self.den_coef[::-1], x)

    def reduced(self) -> Rational:
        """Common factors of numerator and denominator cancelled (exact coefficients only)."""
        if not all(isinstance(x, (int, Fraction)) for x in self.num + self.den):
            return self
        num = [Fraction(x) for x in self.num]
        den = [Fraction(x) for x in self.den]
        g = _pgcd(num, den)
        num, _ = _pdivmod(num, g)
        den, _ = _pdivmod(den, g)
        lead = den[-1]
        return Rational([x / lead for x in num], [x / lead for x in den])


@dataclass
class AxisModel:
    """Single-DOF robot and admittance controller of Keemink et al. 2018 (Fig. 5, Table 1).

    ``k_r = 1``.

    Defaults are Table 1's baseline. Symbols as in
    :class:`~haptic_controllers.admittance.AdmittanceParams`; ``tau_f`` [s] is the time
    constant of a force filter of order ``filter_order`` (cutoff ``1 / (2 pi tau_f)``).

    Attributes:
        m_r: pre-sensor robot inertia [kg].
        m_ps: post-sensor inertia [kg].
        b_r: robot damping [Ns/m].
    """

    m_r: float = 10.0
    m_ps: float = 2.0
    b_r: float = 5.0
    m_v: float = 2.0
    b_v: float = 0.0
    k_v: float = 0.0
    k_p: float = 100.0
    k_i: float = 2000.0
    k_d: float = 0.0
    tau_d: float = 0.0
    G_f: float = 0.0
    mu_ff: float = 0.0
    beta_ff: float = 0.0
    filter_order: int = 0
    tau_f: float = 0.0
    mu_c: float = 0.0
    tau_c: float = 0.0
    k_a: float = 0.0

    @classmethod
    def from_params(
        cls, params, axis: int, m_r: float, m_ps: float, b_r: float, n_axes: int = 2
    ) -> AxisModel:
        """Axis ``axis`` of an :class:`AdmittanceParams` with the robot ``m_r, m_ps, b_r``."""
        from haptic_controllers.admittance import _axis_array

        def ax(name: str) -> float:
            return float(_axis_array(getattr(params, name), n_axes, name)[axis])

        order = int(params.filter_order)
        return cls(
            m_r=m_r,
            m_ps=m_ps,
            b_r=b_r,
            m_v=ax('m_v'),
            b_v=ax('b_v'),
            k_v=ax('k_v'),
            k_p=float(params.k_p),
            k_i=float(params.k_i),
            k_d=float(params.k_d),
            tau_d=float(params.tau_d),
            G_f=float(params.G_f),
            mu_ff=ax('mu_ff'),
            beta_ff=ax('beta_ff'),
            filter_order=order,
            tau_f=1.0 / (2.0 * np.pi * params.cutoff_hz) if order > 0 else 0.0,
            mu_c=ax('mu_c'),
            tau_c=float(params.tau_c),
            k_a=float(params.k_a),
        )


AXIS_FIELDS = (
    'm_r', 'm_ps', 'b_r', 'm_v', 'b_v', 'k_v', 'k_p', 'k_i', 'k_d', 'tau_d', 'G_f', 'mu_ff',
    'beta_ff', 'mu_c', 'tau_c', 'k_a',
)


def continuous_admittance(m: AxisModel) -> Rational:
    """``Y_a(s) = v / F_ext`` of the single-DOF model with every option.

    Keemink et al. 2018, Appendix 2.

    ``(m_r + m_ps) s v + b_r v = F_ext + F_c``, ``F_m = S_f (F_ext - m_ps s v)``,
    ``v_d = Y_v (F_m + mu_c s v / (tau_c s + 1))``,
    ``Y_v = (k_a s^2 + s) / (m_v s^2 + b_v s + k_v)``,
    ``F_c = C_fb (v_d - v) + C_ff v_d + G_f F_m``; ideal velocity sensor, no sampling.
    """
    f = Fraction
    s = Rational([f(0), f(1)])
    if m.filter_order > 0:
        if m.tau_f <= 0.0:
            raise PassivityError('a force filter needs tau_f > 0 s')
        b, a = scipy.signal.butter(m.filter_order, 1.0 / m.tau_f, analog=True)
        s_f = Rational([f(float(x)) for x in b[::-1]], [f(float(x)) for x in a[::-1]])
    else:
        s_f = Rational(f(1))
    p = {k: f(float(getattr(m, k))) for k in AXIS_FIELDS}
    y_v = (p['k_a'] * s * s + s) / (p['m_v'] * s * s + p['b_v'] * s + p['k_v'])
    c_fb = p['k_p'] + p['k_i'] / s + p['k_d'] * s / (p['tau_d'] * s + 1)
    c_ff = p['mu_ff'] * s + p['beta_ff']
    c_ps = p['mu_c'] * s / (p['tau_c'] * s + 1)
    a_coef = (c_fb + c_ff) * y_v * s_f + p['G_f'] * s_f
    b_coef = (
        (c_fb + c_ff) * y_v * (c_ps - s_f * p['m_ps'] * s)
        - c_fb
        - p['G_f'] * s_f * p['m_ps'] * s
    )
    z_r = (p['m_r'] + p['m_ps']) * s + p['b_r']
    return ((1 + a_coef) / (z_r - b_coef)).reduced()


def positive_real_coefficients(y: Rational) -> np.ndarray:
    """Coefficients of ``Re{N(jw) conj(D(jw))}`` in powers ``w^0, w^2, w^4, ...`` (section 4.2).

    ``Re{N(jw) D(-jw)}`` is the even part of ``N(s) D(-s)`` at ``s = jw``.
    """
    d_minus = [x * (-1) ** k for k, x in enumerate(y.den)]
    c = _pmul(y.num, d_minus)
    return np.array([float(x) * (-1) ** k for k, x in enumerate(c[0::2])])


def is_stable(y: Rational) -> bool:
    """Keemink et al. 2018, section 4.2, conditions 1 and 2 (on the reduced ``Y_a``).

    No pole in the right half-plane; on the imaginary axis only a simple pole at ``s = 0`` with
    a positive residue (a free inertia).
    """
    y = y.reduced()
    den = list(y.den)
    n_zero = 0
    while len(den) > 1 and den[0] == 0:
        den.pop(0)
        n_zero += 1
    if n_zero > 1:
        return False
    rest = np.array([float(x) for x in den])
    if len(rest) > 1:
        poles = np.roots(rest[::-1])
        if np.any(np.real(poles) >= -1e-12 * max(1.0, float(np.max(np.abs(poles))))):
            return False
    if n_zero == 1:
        return float(y.num[0]) / float(den[0]) > 0.0
    return True


def is_positive_real(y: Rational, w: np.ndarray | None = None) -> bool:
    """``Re{Y_a(jw)} >= 0`` on a log grid (default 1e-3..1e5 rad/s) and stability."""
    w = np.logspace(-3, 5, 4000) if w is None else w
    val = np.real(y(1j * w))
    scale = np.max(np.abs(y(1j * w)))
    return is_stable(y) and bool(np.all(val >= -1e-9 * scale))


@dataclass
class Condition:
    """One passivity condition ``value >= 0`` and where it comes from."""

    name: str
    value: float
    reference: str

    @property
    def holds(self) -> bool:
        """True when the condition is met (value >= 0, up to rounding)."""
        return bool(self.value >= -1e-12 * max(1.0, abs(self.value)))


def m_app(m: AxisModel) -> float:
    """High-frequency apparent inertia with feed-forward, section 6.1 [kg].

    ``m_app = m_ps + m_r / (mu_ff / m_v + G_f + 1)`` (``k_r = 1``).
    """
    return m.m_ps + m.m_r / (m.mu_ff / m.m_v + m.G_f + 1.0)


def k_app(m: AxisModel) -> float:
    """Apparent stiffness of stiffness control, section 5.4: ``(1/k_v + 1/K_i)^-1`` [N/m]."""
    if m.k_v <= 0.0:
        return 0.0
    if m.k_i <= 0.0:
        return m.k_v
    return 1.0 / (1.0 / m.k_v + 1.0 / m.k_i)


def _active_options(m: AxisModel) -> list[str]:
    opts = []
    if m.G_f > 0 or m.mu_ff > 0 or m.beta_ff > 0:
        opts.append('feedforward')
    if m.filter_order > 0:
        opts.append('force_filter')
    if m.mu_c > 0:
        opts.append('post_sensor_compensation')
    if m.k_a > 0:
        opts.append('phase_lead')
    if m.k_d > 0:
        opts.append('derivative')
    return opts


def closed_form_conditions(m: AxisModel) -> list[Condition]:
    """The passivity conditions of Keemink et al. 2018 that apply to the model's active options.

    Without options (PI loop): Table 2 / Appendix 3 for the virtual elements present. With one
    option and a pure virtual inertia (the setting Keemink et al. analyse each guideline in): that
    guideline's conditions. With several options, or an option combined with virtual damping or
    stiffness, Keemink et al. give no closed form; then only ``m_v > 0`` and the numerical
    positive-real test of :func:`continuous_admittance` (condition ``positive_real_numeric``) are
    returned.
    Each condition is ``value >= 0``.
    """
    kp, ki, kd, br, mr, mv = m.k_p, m.k_i, m.k_d, m.b_r, m.m_r, m.m_v
    bv, kv = m.b_v, m.k_v
    conds = [Condition('m_v_positive', mv, 'eq 7, m_v > 0')]
    opts = _active_options(m)
    pure_inertia = bv == 0.0 and kv == 0.0
    if not opts:
        if pure_inertia:
            conds += [
                Condition('eq7_c_m1', (kp + br) * mv - kp * mr, 'eq 7 (App. 3 c_1 / m_v)'),
                Condition('eq8_c_m2', -br * ki, 'eq 8 (App. 3 c_2 / m_v)'),
            ]
        elif kv == 0.0:
            conds += [
                Condition('eq7_u1', (kp + br) * mv - kp * mr, 'eq 7 (App. 3 guideline 4, u_1)'),
                Condition(
                    'g4_u2',
                    bv * (kp + bv) * (kp + br) - ki * (br * mv + bv * mr),
                    'section 6.4 / App. 3 guideline 4, u_2',
                ),
                Condition('g4_u3', bv * ki**2, 'App. 3 guideline 4, u_3 = b_v K_i^2'),
            ]
        else:
            lam1 = (br + kp) * mv**2 - kp * mr * mv
            lam2 = (
                br * bv**2
                + bv * kp**2
                + bv**2 * kp
                + br * bv * kp
                - ki * (br * mv + bv * mr)
                + kp * kv * mr
                - 2.0 * (kp + br) * kv * mv
            )
            lam3 = bv * ki**2 + (br + kp) * kv**2 + br * ki * kv
            conds += [
                Condition('eq7_lambda1', lam1, 'eq 7, Table 2 c_m1 (App. 3 lambda_1)'),
                Condition('table2_lambda2', lam2, 'Table 2 c_mk + c_b (App. 3 lambda_2)'),
                Condition('table2_lambda3', lam3, 'Table 2 (App. 3 lambda_3)'),
            ]
        return conds
    if len(opts) > 1 or not pure_inertia:
        conds.append(
            Condition(
                'positive_real_numeric',
                1.0 if is_positive_real(continuous_admittance(m)) else -1.0,
                'section 4.2, Re{Y_a(jw)} >= 0 (no closed form in the paper for this combination)',
            )
        )
        return conds
    opt = opts[0]
    if opt == 'feedforward':
        conds += [
            Condition(
                'eq9_g1',
                (m.G_f + 1.0) * (kp + br) * mv
                - (kp + m.beta_ff) * mr
                + (kp + br) * m.mu_ff,
                'eq 9 (App. 3 guideline 1, g_1 / m_v)',
            ),
            Condition('eq10_g2', (m.beta_ff - br) * ki, 'eq 10 (App. 3 guideline 1, g_2)'),
        ]
    elif opt == 'force_filter':
        conds.append(Condition('eq8_c_m2', -br * ki, 'eq 8 (the filter only adds phase lag)'))
        if m.filter_order == 1:
            conds.append(
                Condition(
                    'eq11_n2',
                    (kp + br) * mv - kp * (mr + (kp + br) * m.tau_f),
                    'eq 11 (App. 3 guideline 2, n_2 / m_v), first-order filter, k_i = 0',
                )
            )
        else:
            conds.append(
                Condition(
                    'g2_filter_order',
                    1.0 - m.filter_order,
                    'section 6.2: an order n > 1 adds n pi/2 phase lag to Y_v',
                )
            )
    elif opt == 'post_sensor_compensation':
        tc = m.tau_c
        conds += [
            Condition('eq8_c_m2', -br * ki, 'eq 8 (guideline 3 is analysed with k_i = 0)'),
            Condition(
                'g3_q2_stability',
                (kp + br) * mv + kp * (m.m_ps - m.mu_c),
                'App. 3 guideline 3, q_2 (uncoupled stability)',
            ),
            Condition(
                'g3_r1', ((kp + br) * mv - kp * mr) * tc**2 * mv, 'App. 3 guideline 3, r_1'
            ),
            Condition(
                'g3_r2',
                (kp + br) * mv**2 - kp * mv * (mr + m.mu_c) - kp**2 * m.mu_c * tc,
                'section 6.3 (App. 3 guideline 3, r_2)',
            ),
        ]
    elif opt == 'phase_lead':
        ka = m.k_a
        conds += [
            Condition(
                'eq12_w1',
                (kp + br) * mv + (kp**2 + br * kp - ki * mr) * ka - kp * mr,
                'eq 12 first line (App. 3 guideline 5, w_1 / m_v)',
            ),
            Condition('eq12_w2', (ka * ki - br) * ki, 'eq 12 second line (w_2 / m_v)'),
        ]
    elif opt == 'derivative':
        td = m.tau_d
        conds += [
            Condition(
                'g6_y1',
                ((kd + (kp + br) * td) * mv - (kp * td + kd) * mr) * td,
                'section 6.6.1 (App. 3 guideline 6, y_1 / m_v)',
            ),
            Condition(
                'g6_y2',
                (kp + br) * mv + br * (kd - ki * td**2) - kp * mr,
                'section 6.6.1 (App. 3 guideline 6, y_2 / m_v)',
            ),
            Condition('eq8_y3', -br * ki, 'eq 8 (App. 3 guideline 6, y_3 / m_v)'),
        ]
    return conds


def arm_axis_models(
    arm: ArmModel,
    q: np.ndarray,
    params,
    m_ps: Sequence[float],
    joint_damping: Sequence[float],
    sigma_min: float = 0.02,
    damping: float = 0.02,
) -> list[AxisModel]:
    """Single-DOF models of the x and y axes of the arm at ``q``.

    The single-DOF form of Keemink et al. 2018.

    ``m_r`` of axis i is the diagonal element of the Cartesian inertia ``(J I^-1 J^T)^-1``
    (the inertia felt along the axis while the other axis is held by its loop) and ``b_r`` the
    diagonal element of ``J^-T B J^-1`` with ``B`` the joint viscous friction.

    Args:
        arm: the arm model.
        q: joint angles [rad].
        params: the controller's :class:`~haptic_controllers.admittance.AdmittanceParams`.
        m_ps: post-sensor inertia per axis [kg].
        joint_damping: joint viscous friction [Nms/rad].
        sigma_min: singular value below which the damped inverse is used [m].
        damping: damping of the damped inverse [m].
    """
    jac = arm.jacobian(np.asarray(q, float))
    jinv, _ = damped_pseudo_inverse(jac, sigma_min, damping)
    lam = np.linalg.inv(jac @ np.linalg.solve(arm.mass_matrix(q), jac.T) + 1e-12 * np.eye(2))
    b_c = jinv.T @ np.diag(np.asarray(joint_damping, float)) @ jinv
    m_ps = np.broadcast_to(np.asarray(m_ps, float), (2,))
    return [
        AxisModel.from_params(params, i, float(lam[i, i]), float(m_ps[i]), float(b_c[i, i]))
        for i in range(2)
    ]
