"""Admittance control of the 2-link arm: the framework of Keemink et al. 2018.

Keemink et al. 2018 (IJRR 2018), Fig. 4 and Appendix 2. The hand's force on the device ``F_hand``
(the
negative of /force_sensor/wrench) goes through

* the force filter ``S_f`` (Butterworth of order ``filter_order``, guideline 2; off by default),
* post-sensor inertia compensation ``F_in = F_m + mu_c / (tau_c s + 1) * a`` (guideline 3), with
  ``a`` the tool acceleration estimated from the measured tool velocity,
* the virtual dynamics ``Y_v = 1 / (m_v s + b_v + k_v / s)`` per Cartesian axis (eq 4 and
  Appendix 2), discretised exactly (zero-order hold of the force) at the sample rate,
* the phase lead ``v_ref = (k_a s + 1) v_d`` (guideline 5),

giving the Cartesian velocity reference ``v_ref``, mapped to joints with the guarded inverse
Jacobian ``qd_d = J^+ v_ref``. The joint velocity loop is

    tau = J^T ( C_fb (J qd_d - J qd) + C_ff v_ref + G_f F_m ),
    C_fb = k_p + k_i / s + k_d s / (tau_d s + 1),      C_ff = mu_ff s + beta_ff,

i.e. eq 6 (PI, with the band-limited D term of guideline 6) and the feed-forward of guideline 1,
with Cartesian gains (the units of Keemink et al. 2018, Ns/m and N/m) so that the joint gain
matrices are ``J^T k J``. The integral term is accumulated as a joint torque and frozen while a
joint's torque is at its limit and the increment would push it further (anti-windup, conditional
integration). Every option defaults to the baseline of Keemink et al. 2018 (Table 1:
``m_v = 2 kg``, ``k_p = 100 Ns/m``, ``k_i = 2000 N/m``, no feed-forward, no filter, no
compensation, no lead, no D term). The arm is direct drive:
transmission ratio ``k_r = 1``.

Discretisation (sample period ``T``), shared with :mod:`haptic_controllers.admittance_model`:
integrals by backward Euler (``T / (1 - z^-1)``), derivatives by backward differences, the
first-order low-pass ``1 / (tau s + 1)`` by backward Euler, the virtual dynamics by the exact
zero-order-hold solution, whose state at the end of the sample is the velocity reference.

Usage::

    ctrl = AdmittanceController(AdmittanceParams(m_v=(2.0, 2.0)), ArmModel())
    out = ctrl.update(q, dq, f_hand, dt=1e-3)   # out.torque [Nm], out.v_ref [m/s], ...
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.signal

from haptic_common.filters import ButterworthLowPass, design_butterworth
from haptic_common.linalg import all_finite, smallest_singular_value
from haptic_controllers.estimators import HapticControllerError
from haptic_controllers.lapack import damped_inverse
from haptic_device_sim.arm import ArmModel, urdf_torque_limits

__all__ = [
    'AdmittanceError',
    'AdmittanceParams',
    'AdmittanceController',
    'ControllerOutput',
    'LinearFilter',
    'VelocityLoop',
    'VirtualDynamics',
    'ReferenceGenerator',
    'force_filter_coefficients',
    'first_order_lowpass_coefficients',
    'derivative_coefficients',
    'integrator_coefficients',
    'TERM_NAMES',
]

# Continuous-torque limits of the NSK motors, joint1 and joint2 [Nm] (Wen's thesis, Appendix A).
# Names of the torque terms, in the order of ControllerOutput.terms.
TERM_NAMES = ('proportional', 'integral', 'derivative', 'feedforward', 'force_gain')
# Smallest singular value of J below which the damped inverse is used [m], and its damping [m].
DEFAULT_SIGMA_MIN = 0.02
DEFAULT_DAMPING = 0.02
# Smallest virtual inertia accepted [kg]: a milligram, far below any admittance a hand can feel
# (Keemink et al. 2018 go down to 0.05 kg), far above the 1e-300 kg whose T / m_v = 1e297 s/kg
# sent the velocity reference beyond the floating-point range (docs/faults.md, gap 13).
MIN_VIRTUAL_MASS = 1e-6
# Largest b_v T / m_v and k_v T^2 / m_v accepted: far beyond any physical virtual dynamics
# (a time constant of 1e-30 samples), within what the exact discretisation computes (expm of
# the sampled system matrix overflows from about 1e40).
MAX_DISCRETE_RATIO = 1e30


class AdmittanceError(HapticControllerError):
    """An admittance parameter or input is invalid (the message says what is allowed)."""


def _axis_array(value: float | Sequence[float], n_axes: int, name: str) -> np.ndarray:
    a = np.atleast_1d(np.asarray(value, dtype=float))
    if a.shape == (1,):
        a = np.full(n_axes, float(a[0]))
    if a.shape != (n_axes,):
        raise AdmittanceError(f'{name} must be a scalar or have {n_axes} values, got {a.tolist()}')
    if not np.isfinite(a).all():
        raise AdmittanceError(f'{name} must be finite, got {a.tolist()}')
    return a


@dataclass
class AdmittanceParams:
    """Parameters of the admittance law (Keemink et al. 2018 symbols; per-axis [x, y], base_link).

    Attributes:
        m_v: virtual inertia per axis [kg], > 0 (eq 4).
        b_v: virtual damping per axis [Ns/m], >= 0 (guideline 4).
        k_v: virtual stiffness per axis [N/m], >= 0 (section 5.4).
        x0: rest position of the virtual spring in base_link [m]; None: the tool position at
            the first sample after reset.
        k_p: proportional velocity gain [Ns/m], >= 0 (eq 6).
        k_i: integral velocity gain [N/m], >= 0 (eq 6).
        k_d: derivative velocity gain [Ns^2/m = kg], >= 0 (guideline 6).
        tau_d: time constant of the band-limited derivative [s], >= 0.
        G_f: force gain on the measured force [-], >= 0 (guideline 1).
        mu_ff: inertia feed-forward per axis [kg], >= 0 (guideline 1).
        beta_ff: damping feed-forward per axis [Ns/m], >= 0 (guideline 1).
        filter_order: order of the Butterworth force filter, 0 = off (guideline 2).
        cutoff_hz: cutoff of the force filter [Hz], below the Nyquist frequency.
        mu_c: post-sensor inertia compensation per axis [kg], >= 0 (guideline 3).
        tau_c: time constant of the compensation's low-pass filter [s], >= 0.
        k_a: phase lead on the velocity reference [s], >= 0 (guideline 5).
        torque_limits: per-joint torque limits [Nm] for the anti-windup, > 0.
    """

    m_v: float | Sequence[float] = 2.0
    b_v: float | Sequence[float] = 0.0
    k_v: float | Sequence[float] = 0.0
    x0: Sequence[float] | None = None
    k_p: float = 100.0
    k_i: float = 2000.0
    k_d: float = 0.0
    tau_d: float = 0.0
    G_f: float = 0.0
    mu_ff: float | Sequence[float] = 0.0
    beta_ff: float | Sequence[float] = 0.0
    filter_order: int = 0
    cutoff_hz: float = 100.0
    mu_c: float | Sequence[float] = 0.0
    tau_c: float = 0.0
    k_a: float = 0.0
    torque_limits: Sequence[float] = field(default_factory=urdf_torque_limits)

    def validate(self, n_axes: int, sample_rate: float | None = None) -> None:
        """Raise :class:`AdmittanceError` naming what is allowed if a value is out of range."""
        m_v = _axis_array(self.m_v, n_axes, 'm_v')
        if np.any(m_v <= 0.0):
            raise AdmittanceError(f'm_v must be > 0 kg on every axis, got {m_v.tolist()}')
        if np.any(m_v < MIN_VIRTUAL_MASS):
            raise AdmittanceError(f'm_v must be >= {MIN_VIRTUAL_MASS:g} kg on every axis, got '
                                  f'{m_v.tolist()}')
        for name in ('b_v', 'k_v', 'mu_ff', 'beta_ff', 'mu_c'):
            a = _axis_array(getattr(self, name), n_axes, name)
            if np.any(a < 0.0):
                raise AdmittanceError(f'{name} must be >= 0 on every axis, got {a.tolist()}')
        if sample_rate is not None:
            t = 1.0 / float(sample_rate)
            for name, power in (('b_v', 1), ('k_v', 2)):
                ratio = _axis_array(getattr(self, name), n_axes, name) * t**power / m_v
                if np.any(ratio > MAX_DISCRETE_RATIO):
                    most = [float(f'{v:.3g}') for v in MAX_DISCRETE_RATIO * m_v / t**power]
                    raise AdmittanceError(
                        f'{name} = {_axis_array(getattr(self, name), n_axes, name).tolist()} '
                        f'with m_v = {m_v.tolist()} at {float(sample_rate):g} Hz is beyond what '
                        f'the exact discretisation computes: {name} T^{power} / m_v at most '
                        f'{MAX_DISCRETE_RATIO:g}, i.e. {name} <= {most}')
        for name in ('k_p', 'k_i', 'k_d', 'tau_d', 'G_f', 'tau_c', 'k_a'):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0.0:
                raise AdmittanceError(f'{name} must be a finite value >= 0, got {v}')
        if int(self.filter_order) != self.filter_order or not 0 <= self.filter_order <= 8:
            raise AdmittanceError(
                f'filter_order must be an integer in [0, 8] (0 = off), got {self.filter_order}'
            )
        if not np.isfinite(self.cutoff_hz) or self.cutoff_hz <= 0.0:
            raise AdmittanceError(f'cutoff_hz must be > 0 Hz, got {self.cutoff_hz}')
        if sample_rate is not None and self.filter_order > 0 and self.cutoff_hz >= sample_rate / 2:
            raise AdmittanceError(
                f'cutoff_hz must be below the Nyquist frequency {sample_rate / 2:g} Hz, '
                f'got {self.cutoff_hz}'
            )
        if self.x0 is not None:
            _axis_array(self.x0, n_axes, 'x0')
        lim = np.asarray(self.torque_limits, dtype=float)
        if lim.ndim != 1 or np.any(~np.isfinite(lim)) or np.any(lim <= 0.0):
            raise AdmittanceError(f'torque_limits must be > 0 Nm, got {lim.tolist()}')


# --------------------------------------------------------------------------------------------
# Discrete blocks (coefficients in powers of z^-1, scipy's (b, a) convention)
# --------------------------------------------------------------------------------------------


def force_filter_coefficients(
    order: int, cutoff_hz: float, sample_rate: float
) -> tuple[np.ndarray, np.ndarray]:
    """Butterworth low-pass ``S_f = B_n^-1`` (Keemink et al. 2018, section 6.2), bilinear.

    Order 0: ``S_f = 1``. The transfer function of the filter :class:`ReferenceGenerator` runs
    (:class:`haptic_common.filters.ButterworthLowPass`).
    """
    return design_butterworth(int(order), float(cutoff_hz), float(sample_rate))


def first_order_lowpass_coefficients(tau: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``1 / (tau s + 1)`` by backward Euler: ``alpha / (1 - (1 - alpha) z^-1)``, a = T/(tau+T)."""
    alpha = dt / (tau + dt)
    return np.array([alpha]), np.array([1.0, -(1.0 - alpha)])


def derivative_coefficients(gain: float, tau: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Band-limited derivative ``gain s / (tau s + 1)`` with ``s = (1 - z^-1) / T``.

    Gives ``gain (1 - z^-1) / ((tau + T) - tau z^-1)``; ``tau = 0`` is the backward difference.
    """
    c = gain / (tau + dt)
    return np.array([c, -c]), np.array([1.0, -tau / (tau + dt)])


def integrator_coefficients(gain: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``gain / s`` by backward Euler: ``gain T / (1 - z^-1)``."""
    return np.array([gain * dt]), np.array([1.0, -1.0])


class LinearFilter:
    """SISO IIR filter ``b(z^-1) / a(z^-1)`` on each of ``n_axes`` signals (DF-II transposed).

    The state is kept in Python floats and each sample is computed per axis in floats: the same
    operations, in the same order, as the vectorised form on numpy arrays (``y = b_0 u + z_0``,
    ``z_i = b_(i+1) u - a_(i+1) y + z_(i+1)``), so the same numbers, without numpy's overhead on
    the 2-vectors of a sample.

    Args:
        b: numerator coefficients in powers of z^-1.
        a: denominator coefficients in powers of z^-1, ``a[0] != 0``.
        n_axes: number of independent signals filtered.
    """

    def __init__(self, b: Sequence[float], a: Sequence[float], n_axes: int) -> None:
        b = np.atleast_1d(np.asarray(b, dtype=float))
        a = np.atleast_1d(np.asarray(a, dtype=float))
        if a[0] == 0.0:
            raise AdmittanceError('a filter needs a non-zero leading denominator coefficient')
        n = max(len(a), len(b))
        self.b = np.pad(b, (0, n - len(b))) / a[0]
        self.a = np.pad(a, (0, n - len(a))) / a[0]
        self.n_axes = n_axes
        self._b = self.b.tolist()
        self._a = self.a.tolist()
        self._z = [[0.0] * n_axes for _ in range(n - 1)]

    @property
    def z(self) -> np.ndarray:
        """The state, shape ``(len(b) - 1, n_axes)`` (a copy; assign to set it)."""
        return np.array(self._z, dtype=float).reshape(len(self._z), self.n_axes)

    @z.setter
    def z(self, value: np.ndarray) -> None:
        shape = (len(self._z), self.n_axes)
        self._z = np.broadcast_to(np.asarray(value, dtype=float), shape).tolist()

    def reset(self, value: np.ndarray | float | None = None) -> None:
        """Zero the state, or set the steady state reached for the constant input ``value``."""
        if value is not None and len(self.a) > 1:
            zi = scipy.signal.lfilter_zi(self.b, self.a)
            self.z = np.outer(zi, np.broadcast_to(np.asarray(value, float), (self.n_axes,)))
        else:
            self.z = 0.0

    def update(self, u: np.ndarray) -> np.ndarray:
        """Filter one sample ``u`` (shape ``(n_axes,)``) and return the output sample."""
        return np.array(self.step(np.asarray(u, dtype=float).tolist()))

    def step(self, u: list[float]) -> list[float]:
        """:meth:`update` on a list of ``n_axes`` floats, returning floats."""
        b, a, z = self._b, self._a, self._z
        b0 = b[0]
        if not z:
            return [b0 * x for x in u]
        y = [b0 * x + zx for x, zx in zip(u, z[0], strict=True)]
        last = len(z) - 1
        for i in range(last):
            bi, ai = b[i + 1], a[i + 1]
            z[i] = [bi * x - ai * yx + zx for x, yx, zx in zip(u, y, z[i + 1], strict=True)]
        bl, al = b[last + 1], a[last + 1]
        z[last] = [bl * x - al * yx for x, yx in zip(u, y, strict=True)]
        return y

    def step2(self, u0: float, u1: float) -> tuple[float, float]:
        """:meth:`step` on two axes, unrolled for the first-order filters of the law."""
        z = self._z
        if len(z) != 1:
            y = self.step([u0, u1])
            return y[0], y[1]
        b0, b1 = self._b
        a1 = self._a[1]
        z0, z1 = z[0]
        y0 = b0 * u0 + z0
        y1 = b0 * u1 + z1
        z[0] = [b1 * u0 - a1 * y0, b1 * u1 - a1 * y1]
        return y0, y1


class VirtualDynamics:
    """Virtual dynamics ``m_v xdd + b_v xd + k_v (x - x0) = F_in`` per axis.

    Keemink et al. 2018, eq 4 and Appendix 2.

    Discretised exactly with the force held over the sample (zero-order hold):
    ``[x; v]_{k+1} = Phi [x; v]_k + Gamma F_k``. The velocity reference of sample k is the
    velocity at the end of the sample, ``v_d = v_{k+1}`` (what the robot must reach while the
    torque of sample k is applied), and ``a_d = (v_{k+1} - v_k) / T``. Exact discretisation is
    stable for every m_v > 0, however small.

    Args:
        m_v, b_v, k_v: per-axis virtual inertia [kg], damping [Ns/m], stiffness [N/m].
        dt: sample period [s].
    """

    def __init__(self, m_v: np.ndarray, b_v: np.ndarray, k_v: np.ndarray, dt: float) -> None:
        self.n_axes = len(m_v)
        self.phi = np.zeros((self.n_axes, 2, 2))
        self.gamma = np.zeros((self.n_axes, 2))
        for i in range(self.n_axes):
            a_c = np.array([[0.0, 1.0], [-k_v[i] / m_v[i], -b_v[i] / m_v[i]]])
            b_c = np.array([0.0, 1.0 / m_v[i]])
            # Zero-order-hold discretisation through the exponential of the augmented matrix.
            aug = np.zeros((3, 3))
            aug[:2, :2] = a_c
            aug[:2, 2] = b_c
            e = scipy.linalg.expm(aug * dt)
            self.phi[i] = e[:2, :2]
            self.gamma[i] = e[:2, 2]
            if k_v[i] == 0.0:
                # No spring: the position is a pure integral (exact values keep the z = 1 pole).
                self.phi[i, 0, 0], self.phi[i, 1, 0] = 1.0, 0.0
        self.dt = dt
        # per axis (Phi_00, Phi_01, Phi_10, Phi_11, Gamma_0, Gamma_1) in floats, for update2
        self._coefficients = [
            (*self.phi[i].reshape(-1).tolist(), *self.gamma[i].tolist())
            for i in range(self.n_axes)
        ]
        self.x = np.zeros(self.n_axes)
        self.v = np.zeros(self.n_axes)

    def reset(self, x: np.ndarray | None = None, v: np.ndarray | None = None) -> None:
        """Set the state: displacement from the spring's rest position [m], velocity [m/s]."""
        self.x = np.zeros(self.n_axes) if x is None else np.array(x, dtype=float)
        self.v = np.zeros(self.n_axes) if v is None else np.array(v, dtype=float)

    def update(self, f_in: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance one sample with the force ``f_in`` [N]; return (x_{k+1}, v_d, a_d)."""
        x_new = self.phi[:, 0, 0] * self.x + self.phi[:, 0, 1] * self.v + self.gamma[:, 0] * f_in
        v_new = self.phi[:, 1, 0] * self.x + self.phi[:, 1, 1] * self.v + self.gamma[:, 1] * f_in
        a_d = (v_new - self.v) / self.dt
        self.x, self.v = x_new, v_new
        return x_new.copy(), v_new.copy(), a_d

    def update2(self, f0: float, f1: float) -> tuple[tuple[float, float], ...]:
        """:meth:`update` on two axes in floats (the same operations per axis, the same bits)."""
        x, v, dt = self.x.tolist(), self.v.tolist(), self.dt
        out = []
        for (p00, p01, p10, p11, g0, g1), xi, vi, fi in zip(
                self._coefficients, x, v, (f0, f1), strict=True):
            out.append((p00 * xi + p01 * vi + g0 * fi, p10 * xi + p11 * vi + g1 * fi))
        (x0, v0), (x1, v1) = out
        self.x, self.v = np.array([x0, x1]), np.array([v0, v1])
        return (x0, x1), (v0, v1), ((v0 - v[0]) / dt, (v1 - v[1]) / dt)

    def transfer_function(self, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``v_d / F_in`` of one axis in powers of z^-1 (the discrete ``Y_v``).

        ``v_d = e_2^T (I - Phi z^-1)^-1 Gamma F_in``.
        """
        phi, gam = self.phi[axis], self.gamma[axis]
        num = np.array([gam[1], phi[1, 0] * gam[0] - phi[0, 0] * gam[1]])
        den = np.array([1.0, -(phi[0, 0] + phi[1, 1]), np.linalg.det(phi)])
        if phi[1, 0] == 0.0:
            den = np.array([1.0, -(phi[0, 0] + phi[1, 1]), phi[0, 0] * phi[1, 1]])
        return num, den


@dataclass
class Reference:
    """Output of :class:`ReferenceGenerator` for one sample (Cartesian, base_link)."""

    f_m: np.ndarray  # measured (filtered) hand force [N]
    f_in: np.ndarray  # force into the virtual dynamics, after compensation [N]
    x_v: np.ndarray  # virtual position, displacement from the spring's rest position [m]
    v_d: np.ndarray  # velocity of the virtual dynamics [m/s]
    v_ref: np.ndarray  # velocity reference after the phase lead [m/s]
    a_ref: np.ndarray  # backward difference of v_ref [m/s^2]


class ReferenceGenerator:
    """Measured force to velocity reference: ``S_f``, ``mu_c`` compensation, ``Y_v``, ``k_a``.

    ``F_m = S_f F_hand``; ``F_in = F_m + mu_c a_f`` with ``a_f = (1 / (tau_c s + 1)) s v``;
    ``v_d = Y_v F_in``; ``v_ref = v_d + k_a s v_d``; ``a_ref = s v_ref`` (backward differences).
    With ``k_a = 0``, ``a_ref`` is the virtual dynamics' acceleration ``a_d``.

    Args:
        params: the law's parameters.
        n_axes: number of Cartesian axes.
        dt: sample period [s].
    """

    def __init__(self, params: AdmittanceParams, n_axes: int, dt: float) -> None:
        self.n_axes = n_axes
        self.dt = dt
        sr = 1.0 / dt
        self.m_v = _axis_array(params.m_v, n_axes, 'm_v')
        self.mu_c = _axis_array(params.mu_c, n_axes, 'mu_c')
        self._mu_c = self.mu_c.tolist()
        self.k_a = float(params.k_a)
        self.force_filter = ButterworthLowPass(
            int(params.filter_order), params.cutoff_hz, sr, n_channels=n_axes
        )
        self.acc_diff = LinearFilter(*derivative_coefficients(1.0, 0.0, dt), n_axes)
        self.acc_lowpass = LinearFilter(
            *first_order_lowpass_coefficients(params.tau_c, dt), n_axes
        )
        self.virtual = VirtualDynamics(
            self.m_v,
            _axis_array(params.b_v, n_axes, 'b_v'),
            _axis_array(params.k_v, n_axes, 'k_v'),
            dt,
        )
        self.lead_diff = LinearFilter(*derivative_coefficients(1.0, 0.0, dt), n_axes)
        self.ref_diff = LinearFilter(*derivative_coefficients(1.0, 0.0, dt), n_axes)
        self.last_f_m = np.zeros(n_axes)

    def reset(self, f_hand: np.ndarray | None = None, v_meas: np.ndarray | None = None) -> None:
        """Start from rest with the filters at steady state for the given inputs."""
        f = np.zeros(self.n_axes) if f_hand is None else np.asarray(f_hand, float)
        v = np.zeros(self.n_axes) if v_meas is None else np.asarray(v_meas, float)
        self.force_filter.reset(f)
        self.last_f_m = f.copy()
        self.acc_diff.reset(v)
        self.acc_lowpass.reset(0.0)
        self.virtual.reset()
        self.lead_diff.reset(0.0)
        self.ref_diff.reset(0.0)

    def take_state(self, other: ReferenceGenerator) -> None:
        """Continue from the state of ``other`` (after a parameter change: no jump)."""
        self.force_filter.take_state(other.force_filter)
        self.last_f_m = other.last_f_m.copy()
        self.acc_diff.z = other.acc_diff.z
        self.acc_lowpass.z = other.acc_lowpass.z
        self.virtual.reset(other.virtual.x, other.virtual.v)
        self.lead_diff.z = other.lead_diff.z
        self.ref_diff.z = other.ref_diff.z

    def update(
        self,
        f_hand: np.ndarray,
        v_meas: np.ndarray,
        external: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Reference:
        """One sample.

        Args:
            f_hand: hand force on the device [N].
            v_meas: measured tool velocity [m/s].
            external: (virtual position [m], virtual velocity [m/s]) computed elsewhere (the
                virtual environment's admittance output); replaces this generator's ``Y_v``.
        """
        f_m = self.force_filter.update(f_hand)
        self.last_f_m = f_m
        a_f = self.acc_lowpass.update(self.acc_diff.update(v_meas))
        f_in = f_m + self.mu_c * a_f
        if external is None:
            x_v, v_d, _ = self.virtual.update(f_in)
        else:
            x_v = np.asarray(external[0], dtype=float)
            v_d = np.asarray(external[1], dtype=float)
        v_ref = v_d + self.k_a * self.lead_diff.update(v_d)
        a_ref = self.ref_diff.update(v_ref)
        return Reference(f_m, f_in, x_v, v_d, v_ref, a_ref)

    def update2(
        self,
        f_hand: np.ndarray,
        v_meas: tuple[float, float],
        external: tuple[tuple[float, float], tuple[float, float]] | None = None,
    ) -> tuple:
        """:meth:`update` on two axes in floats: the same operations per axis, the same bits.

        Returns:
            ``f_m`` (the force filter's output array) and, as pairs of floats, ``f_m``,
            ``x_v``, ``v_ref`` and ``a_ref``.
        """
        f_m = self.force_filter.update(f_hand)
        self.last_f_m = f_m
        fm0, fm1 = f_m.tolist()
        a0, a1 = self.acc_lowpass.step2(*self.acc_diff.step2(*v_meas))
        mu0, mu1 = self._mu_c
        fi0, fi1 = fm0 + mu0 * a0, fm1 + mu1 * a1
        if external is None:
            x_v, v_d, _ = self.virtual.update2(fi0, fi1)
        else:
            x_v, v_d = external
        l0, l1 = self.lead_diff.step2(*v_d)
        k_a = self.k_a
        v_ref = (v_d[0] + k_a * l0, v_d[1] + k_a * l1)
        return f_m, (fm0, fm1), x_v, v_ref, self.ref_diff.step2(*v_ref)


class VelocityLoop:
    """Velocity controller ``C_fb e + C_ff v_ref + G_f F_m`` without the integral's state.

    ``C_fb = k_p + k_i / s + k_d s / (tau_d s + 1)`` (eq 6, guideline 6) and
    ``C_ff = mu_ff s + beta_ff`` (guideline 1). The integral is returned as an increment
    ``k_i T e`` so that the caller accumulates it where the anti-windup acts (joint torques).

    Args:
        params: the law's parameters.
        n_axes: number of Cartesian axes.
        dt: sample period [s].
    """

    def __init__(self, params: AdmittanceParams, n_axes: int, dt: float) -> None:
        self.k_p = float(params.k_p)
        self.k_i = float(params.k_i)
        self.dt = dt
        self.mu_ff = _axis_array(params.mu_ff, n_axes, 'mu_ff')
        self.beta_ff = _axis_array(params.beta_ff, n_axes, 'beta_ff')
        self._mu_ff, self._beta_ff = self.mu_ff.tolist(), self.beta_ff.tolist()
        self.g_f = float(params.G_f)
        self.d_term = LinearFilter(*derivative_coefficients(params.k_d, params.tau_d, dt), n_axes)

    def reset(self) -> None:
        """Zero the derivative's state."""
        self.d_term.reset(0.0)

    def take_state(self, other: VelocityLoop) -> None:
        """Continue from the state of ``other``."""
        self.d_term.z = other.d_term.z

    def update(self, e: np.ndarray, ref: Reference) -> tuple[np.ndarray, ...]:
        """Forces [N] (proportional, integral increment, derivative, feed-forward, force gain)."""
        f_p = self.k_p * e
        f_i_inc = self.k_i * self.dt * e
        f_d = self.d_term.update(e)
        f_ff = self.mu_ff * ref.a_ref + self.beta_ff * ref.v_ref
        f_gf = self.g_f * ref.f_m
        return f_p, f_i_inc, f_d, f_ff, f_gf

    def update2(self, e: tuple[float, float], f_m: tuple[float, float],
                v_ref: tuple[float, float], a_ref: tuple[float, float]) -> tuple:
        """:meth:`update` on two axes in floats (the same operations per axis, the same bits)."""
        e0, e1 = e
        k_p, k_i_dt, g_f = self.k_p, self.k_i * self.dt, self.g_f
        (mu0, mu1), (beta0, beta1) = self._mu_ff, self._beta_ff
        return ((k_p * e0, k_p * e1), (k_i_dt * e0, k_i_dt * e1), self.d_term.step2(e0, e1),
                (mu0 * a_ref[0] + beta0 * v_ref[0], mu1 * a_ref[1] + beta1 * v_ref[1]),
                (g_f * f_m[0], g_f * f_m[1]))


@dataclass
class ControllerOutput:
    """One sample of :class:`AdmittanceController` (torques per joint, vectors in base_link)."""

    torque: np.ndarray  # torque after the limits [Nm]
    torque_computed: np.ndarray  # torque before the limits [Nm]
    terms: np.ndarray  # (len(TERM_NAMES), 2) torque terms [Nm]
    saturated: np.ndarray  # per joint: computed torque beyond the limit
    v_ref: np.ndarray  # Cartesian velocity reference [m/s]
    v: np.ndarray  # measured tool velocity [m/s]
    x_v: np.ndarray  # virtual position [m]
    f_m: np.ndarray  # measured hand force after the filter [N]
    force_command: np.ndarray  # Cartesian force the law asks for, J^-T tau [N]
    dq_d: np.ndarray  # joint velocity reference [rad/s]
    sigma_min: float  # smallest singular value of J [m]
    guard_active: bool  # damped inverse used


def _matvec(m: np.ndarray, v: tuple[float, float]) -> list[float]:
    """``m @ v`` of a finite 2 x 2 matrix as floats: numpy's product (BLAS rounds it its own way).

    A zero ``v`` (either sign) gives numpy's ``+0.0, +0.0`` without the product.
    """
    if v[0] == 0.0 and v[1] == 0.0:
        return [0.0, 0.0]
    return (m @ np.array(v)).tolist()


def _sign(x: float) -> float:
    """``np.sign`` of a float (0 for zeros; NaN for NaN, which equals nothing)."""
    if x != x:
        return x
    return (x > 0.0) - (x < 0.0)


def _clip(x: float, limit: float) -> float:
    """``np.clip(x, -limit, limit)`` of a float, NaN kept."""
    if x != x:
        return x
    return -limit if x < -limit else (limit if x > limit else x)


class AdmittanceController:
    """Admittance controller of the planar arm (Keemink et al. 2018; see the module docstring).

    Args:
        params: the law's parameters.
        arm: kinematics of the arm.
        sigma_min: smallest singular value of J below which the damped inverse is used [m].
        damping: damping of the damped least-squares inverse at the singularity [m].
    """

    n_axes = 2

    def __init__(
        self,
        params: AdmittanceParams | None = None,
        arm: ArmModel | None = None,
        sigma_min: float = DEFAULT_SIGMA_MIN,
        damping: float = DEFAULT_DAMPING,
    ) -> None:
        self.arm = arm if arm is not None else ArmModel()
        self.params = params if params is not None else AdmittanceParams()
        self.params.validate(self.n_axes)
        self.sigma_min = sigma_min
        self.damping = damping
        self._dt: float | None = None
        self._pending = True
        self.reference: ReferenceGenerator | None = None
        self.loop: VelocityLoop | None = None
        self.tau_i = np.zeros(2)
        self.x_rest: np.ndarray | None = None
        self.started = False
        self.restarts = 0

    def reset(self) -> None:
        """Forget the state: the next update starts at rest at the tool's position."""
        self.started = False
        self.tau_i = np.zeros(2)
        self._pending = True
        self.reference = None
        self.loop = None

    def set_params(self, params: AdmittanceParams) -> None:
        """Validate and apply new parameters at the next sample, keeping the dynamic state."""
        params.validate(self.n_axes, None if self._dt is None else 1.0 / self._dt)
        self.params = dataclasses.replace(params)
        self._pending = True

    def _rebuild(self, dt: float) -> None:
        self.params.validate(self.n_axes, 1.0 / dt)
        ref = ReferenceGenerator(self.params, self.n_axes, dt)
        loop = VelocityLoop(self.params, self.n_axes, dt)
        if self.reference is not None and self.started:
            ref.take_state(self.reference)
            loop.take_state(self.loop)
        else:
            ref.reset()
            loop.reset()
        if self.started and self.x_rest is not None and self.params.x0 is not None:
            new_rest = np.asarray(self.params.x0, float)
            ref.virtual.x = ref.virtual.x + self.x_rest - new_rest
            self.x_rest = new_rest
        self.reference, self.loop = ref, loop
        self._limits = np.broadcast_to(
            np.asarray(self.params.torque_limits, dtype=float), (2,)).tolist()
        self._dt = dt
        self._pending = False

    def update(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        f_hand: np.ndarray,
        dt: float,
        external: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> ControllerOutput:
        """One sample of the law.

        A sample whose output or state leaves the finite numbers (a state driven far by earlier
        parameters and inputs, whose products with the gains overflow: inf - inf is NaN, and a
        clip keeps NaN) restarts the law at rest at the tool, counted in ``restarts``, and is
        computed again from there.

        Args:
            q: joint angles [rad].
            dq: measured joint velocities [rad/s].
            f_hand: force of the hand on the device, base_link (x, y) [N].
            dt: sample period [s].
            external: virtual object position [m] and velocity [m/s] in base_link from the
                virtual environment, used instead of this controller's virtual dynamics.

        Raises:
            AdmittanceError: for an invalid input, and when even the sample from rest is not
                finite (an input far beyond the floats' range for the gains); the law is then
                at rest.
        """
        with np.errstate(over='ignore', invalid='ignore'):
            out, numbers = self._update(q, dq, f_hand, dt, external)
            if all(map(math.isfinite, numbers)):
                return out
            self.restarts += 1
            self.reset()
            out, numbers = self._update(q, dq, f_hand, dt, external)
            if all(map(math.isfinite, numbers)):
                return out
        self.reset()
        raise AdmittanceError(
            'the law is not finite for this sample even from rest (input '
            f'f_hand = {np.asarray(f_hand).tolist()} N, external = {external}): no torque')

    def _update(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        f_hand: np.ndarray,
        dt: float,
        external: tuple[np.ndarray, np.ndarray] | None,
    ) -> tuple[ControllerOutput, tuple[float, ...]]:
        """One sample, and the numbers that must be finite for it to stand.

        Those are every number of the output but the saturation flags, sigma_min and the guard,
        and the law's state (integral torque, virtual object): every number that the check of
        each array with ``np.isfinite`` looked at before.
        """
        if not dt > 0.0:
            raise AdmittanceError(f'dt must be > 0 s, got {dt}')
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        f_hand = np.asarray(f_hand, dtype=float)
        if not (q.shape == dq.shape == f_hand.shape == (2,) and all_finite(q, dq, f_hand)):
            for name, value in (('q', q), ('dq', dq), ('f_hand', f_hand)):
                if value.shape != (2,) or not all_finite(value):
                    raise AdmittanceError(
                        f'{name} must be 2 finite values, got {value.tolist()}')
        if self._pending or self._dt is None or abs(dt - self._dt) > 1e-12:
            self._rebuild(dt)
        jac = self.arm.jacobian(q)
        v = jac @ dq
        if not self.started:
            self.x_rest = (
                np.asarray(self.params.x0, float)
                if self.params.x0 is not None
                else self.arm.forward_kinematics(q)
            )
            self.reference.reset(np.zeros(2), v)
            self.reference.virtual.reset(self.arm.forward_kinematics(q) - self.x_rest)
            self.loop.reset()
            self.tau_i = np.zeros(2)
            self.started = True
        # The law per axis in Python floats: the same operations in the same order as on numpy
        # 2-vectors (the same bits); the matrix products stay numpy's (BLAS: its own rounding).
        r0, r1 = self.x_rest.tolist()
        if external is not None:
            (e0, e1), (ev0, ev1) = np.asarray(external[0], float).tolist(), external[1]
            external = ((e0 - r0, e1 - r1), (float(ev0), float(ev1)))
        v_l = v.tolist()
        f_m, fm, x_v, v_ref, a_ref = self.reference.update2(f_hand, v_l, external)
        sigma = smallest_singular_value(jac)
        jac_inv, guard = damped_inverse(jac, self.sigma_min, self.damping, sigma)
        v_ref_a = np.array(v_ref)
        dq_d = jac_inv @ v_ref_a
        e = (jac @ (dq_d - dq)).tolist()
        f_p, f_i_inc, f_d, f_ff, f_gf = self.loop.update2(e, fm, v_ref, a_ref)
        jt = jac.T
        tau_p, tau_d = _matvec(jt, f_p), _matvec(jt, f_d)
        tau_ff, tau_gf = _matvec(jt, f_ff), _matvec(jt, f_gf)
        rest = [p + d + ff + gf for p, d, ff, gf in zip(tau_p, tau_d, tau_ff, tau_gf, strict=True)]
        lim = self._limits
        tau_i_inc = _matvec(jt, f_i_inc)
        tau_i_prev = self.tau_i.tolist()
        candidate = [i + inc for i, inc in zip(tau_i_prev, tau_i_inc, strict=True)]
        total = [c + r for c, r in zip(candidate, rest, strict=True)]
        # Conditional integration: while a joint is at its limit and the increment pushes it
        # further, the whole increment is dropped (so the integral keeps its Cartesian direction).
        (t0, t1), (m0, m1), (i0, i1) = total, lim, tau_i_inc
        frozen = ((abs(t0) > m0 and _sign(i0) == _sign(t0))
                  or (abs(t1) > m1 and _sign(i1) == _sign(t1)))
        kept = tau_i_prev if frozen else candidate
        tau_i = [_clip(x, m) for x, m in zip(kept, lim, strict=True)]
        self.tau_i = np.array(tau_i)
        computed = [i + r for i, r in zip(tau_i, rest, strict=True)]
        computed_a = np.array(computed)
        jt_inv, _ = damped_inverse(jt, self.sigma_min, self.damping, sigma)
        force_command = jt_inv @ computed_a
        x_v = [x_v[0] + r0, x_v[1] + r1]
        out = ControllerOutput(
            torque=np.array([_clip(x, m) for x, m in zip(computed, lim, strict=True)]),
            torque_computed=computed_a,
            terms=np.array([tau_p, tau_i, tau_d, tau_ff, tau_gf]),
            saturated=np.array([abs(x) > m for x, m in zip(computed, lim, strict=True)]),
            v_ref=v_ref_a,
            v=v,
            x_v=np.array(x_v),
            f_m=f_m,
            force_command=force_command,
            dq_d=dq_d,
            sigma_min=sigma,
            guard_active=guard,
        )
        virtual = self.reference.virtual
        return out, (*computed, *tau_p, *tau_i, *tau_d, *tau_ff, *tau_gf, *v_ref, *v_l, *x_v,
                     *fm, *force_command.tolist(), *dq_d.tolist(), *virtual.x.tolist(),
                     *virtual.v.tolist())
