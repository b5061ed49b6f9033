"""Analytic stability boundaries of the virtual wall and of admittance control (ROS-free).

Three boundaries, computed from the project's own models, to draw on the simulated maps
(:mod:`hil_bridge.workbench.maps`):

* **Colgate's passivity line** (Colgate and Schenkel 1997, as presented in Bouri 2024): the
  sampled wall ``H(z) = K + B (z - 1) / (T z)`` on a device of physical damping ``b`` is passive
  iff ``b > K T / 2 + |B|``, i.e. ``K < 2 (b - |B|) / T``. ``b`` (and the mass, for the other
  boundary) along the wall normal ``n`` come from the arm at the wall's pose
  (:func:`device_along_normal`): Pinocchio's Cartesian inertia ``Lambda(q)``, the joint viscous
  friction mapped to the tool ``J^-T B_j J^-1``, plus the hand's ``m_h``, ``b_h`` when it holds.
  ``n^T Lambda n`` and ``n^T J^-T B_j J^-1 n`` are the values along ``n`` only when the tangential
  motion is blocked; on a wall the tool can slide along, the projected values are the Schur
  complements (``1 / (n^T Lambda^-1 n)`` and ``b_nn - b_nt^2 / b_tt``), and the exact answer is
  the linear 2-DOF loop below, which needs no projection.
* **The exact boundary of the linear sampled-data loop** (:class:`LinearWallLoop`): the 2-DOF
  tool point ``M xdd + B_c xd + K_c x = n f`` (``M = Lambda + m_h 1``, ``B_c = J^-T B_j J^-1 +
  b_h 1``, ``K_c = k_h 1`` when the hand holds), the motors' first-order torque lag
  ``tau_m fd = u - f``, the command held over the sample (zero-order hold, exact
  discretisation with python-control's ``c2d``), ``command_delay_steps`` samples of transport
  delay, and the wall ``u_k = K d_k + B v_k`` on the measured penetration ``d_k = -n^T x_k`` with
  the backward-difference velocity ``v_k = (d_k - d_{k-1}) / T`` (or that difference through a
  first-order low-pass). The loop is stable iff every eigenvalue of its closed-loop matrix, the
  roots of its characteristic polynomial, lies inside the unit circle (``z = 1`` of a free
  tangential position is neutral); its envelope grows at ``ln(rho) / T`` with ``rho`` the
  spectral radius, the figure the run classification fits.
* **ez-width of admittance control** (Keemink et al. 2018, section 4.3): the coupled system of
  the apparent admittance ``Y_a`` and the passive hand ``Z_h = m_h s + b_h + k_h / s`` is stable
  iff the phase margin of the loop gain ``Z_h Y_a`` is positive (:func:`ez_phase_margin`). ``Y_a``
  is the sampled single-DOF model of :mod:`haptic_controllers.admittance_model` (the project's
  discrete law, exact), evaluated at ``z = exp(j w T)``; ``Z_h`` at ``s = j w``.

Not in the linear models (what the simulated maps add): Coulomb friction, D/A and resolver
quantization, the torque limits, the one-sided wall (contact lost), the arm's changing
configuration.

Usage::

    dev = device_along_normal(ArmModel(), q, normal=(-1, 0), joint_damping=(0.05, 0.005),
                              m_h=1.0, b_h=10.0, k_h=300.0, grip=True)
    colgate_k_max(B=0.0, b=dev.b_projected, T=1e-3)
    loop = LinearWallLoop.from_device(dev, T=1e-3, motor_bandwidth_hz=200.0)
    loop.max_stable_k(B=0.0)        # largest stable K [N/m] at B = 0
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hil_bridge.workbench.errors import WorkbenchError

__all__ = [
    'BoundaryError',
    'DeviceAlongNormal',
    'LinearWallLoop',
    'colgate_k_max',
    'device_along_normal',
    'ez_phase_margin',
    'ez_stable',
]

# Eigenvalues within this distance of z = 1 belong to a free (undamped-position) mode [-].
NEUTRAL_TOLERANCE = 1e-7
# Stability margin on the spectral radius [-].
RADIUS_TOLERANCE = 1e-9
# Bisection of the largest stable K: relative width of the final bracket [-].
K_BISECTION_RTOL = 1e-4
# Frequencies of the phase-margin evaluation, from this fraction of the Nyquist frequency [-].
EZ_W_MIN = 1e-3
EZ_W_POINTS = 4000


class BoundaryError(WorkbenchError):
    """Invalid arguments to a boundary computation (the message says what is allowed)."""


@dataclass
class DeviceAlongNormal:
    """The device (and hand) at the wall's pose, in Cartesian coordinates (base_link).

    Attributes:
        normal: unit outward wall normal.
        mass: ``Lambda(q) + m_h 1`` [kg] (2x2).
        damping: ``J^-T B_j J^-1 + b_h 1`` [N s/m] (2x2).
        stiffness: ``k_h 1`` (hand holding) or 0 [N/m] (2x2).
        m_blocked, b_blocked: ``n^T M n``, ``n^T B_c n``: along n, tangential motion blocked.
        m_projected, b_projected: ``1 / (n^T M^-1 n)`` and the Schur complement of ``B_c``:
            along n with the tangential motion free.
    """

    normal: np.ndarray
    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    m_blocked: float
    b_blocked: float
    m_projected: float
    b_projected: float


def _unit(normal: Sequence[float]) -> np.ndarray:
    n = np.asarray(normal, dtype=float).reshape(-1)
    if n.shape != (2,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) == 0.0:
        raise BoundaryError(f'normal must be 2 finite numbers, not both 0, got {normal!r}')
    return n / np.linalg.norm(n)


def _projected(a: np.ndarray, n: np.ndarray) -> float:
    """Schur complement of the tangential block of ``a`` in the (n, t) basis."""
    t = np.array([-n[1], n[0]])
    ann, ant, att = n @ a @ n, n @ a @ t, t @ a @ t
    return float(ann - ant * ant / att) if att > 0.0 else float(ann)


def device_along_normal(
    arm, q: Sequence[float], normal: Sequence[float], joint_damping: Sequence[float],
    m_h: float = 0.0, b_h: float = 0.0, k_h: float = 0.0, grip: bool = False,
) -> DeviceAlongNormal:
    """Mass, damping and stiffness of the device (and hand) at ``q`` along and across ``normal``.

    Args:
        arm: :class:`haptic_device_sim.arm.ArmModel` (Pinocchio).
        q: joint angles [rad].
        normal: outward wall normal, base_link.
        joint_damping: joint viscous friction [N m s/rad].
        m_h: the hand's mass [kg] (used if ``grip``).
        b_h: the hand's damping [N s/m] (used if ``grip``).
        k_h: the hand's stiffness [N/m] (used if ``grip``).
        grip: the hand holds the handle.
    """
    n = _unit(normal)
    q = np.asarray(q, dtype=float)
    lam = arm.cartesian_inertia(q)
    jinv = np.linalg.inv(arm.jacobian(q))
    b_c = jinv.T @ np.diag(np.asarray(joint_damping, dtype=float)) @ jinv
    eye = np.eye(2)
    mass = lam + (m_h * eye if grip else 0.0)
    damping = b_c + (b_h * eye if grip else 0.0)
    stiffness = k_h * eye if grip else np.zeros((2, 2))
    return DeviceAlongNormal(
        normal=n, mass=mass, damping=damping, stiffness=stiffness,
        m_blocked=float(n @ mass @ n), b_blocked=float(n @ damping @ n),
        m_projected=float(1.0 / (n @ np.linalg.solve(mass, n))),
        b_projected=_projected(damping, n),
    )


def colgate_k_max(B: float | np.ndarray, b: float, T: float) -> np.ndarray:
    """Largest passive wall stiffness ``K = 2 (b - |B|) / T`` [N/m] (Colgate and Schenkel 1997).

    ``b > K T / 2 + |B|`` (Bouri 2024); negative where ``|B| > b`` (no K is passive).
    """
    if not T > 0.0:
        raise BoundaryError(f'T must be > 0 s, got {T}')
    return 2.0 * (b - np.abs(np.asarray(B, dtype=float))) / T


class LinearWallLoop:
    """The linear sampled-data loop of the wall on the 2-DOF tool point (module docstring).

    Args:
        mass, damping, stiffness: 2x2 Cartesian matrices of the device and hand [kg, N s/m, N/m].
        normal: outward wall normal.
        T: sample period [s].
        delay_steps: samples of transport delay of the command (the device's
            ``command_delay_steps``).
        motor_time_constant: first-order torque lag ``tau_m`` [s] (0: ideal torque source).
        velocity_cutoff_hz: first-order low-pass of the wall's backward-difference velocity
            (backward Euler, ``alpha = tau / (tau + T)``) [Hz]; 0 = unfiltered.
    """

    def __init__(
        self, mass: np.ndarray, damping: np.ndarray, stiffness: np.ndarray,
        normal: Sequence[float], T: float, delay_steps: int = 0,
        motor_time_constant: float = 0.0, velocity_cutoff_hz: float = 0.0,
    ) -> None:
        import control

        if not T > 0.0:
            raise BoundaryError(f'T must be > 0 s, got {T}')
        if int(delay_steps) != delay_steps or delay_steps < 0:
            raise BoundaryError(f'delay_steps must be an integer >= 0, got {delay_steps}')
        if motor_time_constant < 0.0 or velocity_cutoff_hz < 0.0:
            raise BoundaryError('motor_time_constant and velocity_cutoff_hz must be >= 0')
        self.T = float(T)
        self.delay_steps = int(delay_steps)
        self.normal = _unit(normal)
        m = np.asarray(mass, float).reshape(2, 2)
        minv = np.linalg.inv(m)
        b_c = np.asarray(damping, float).reshape(2, 2)
        k_c = np.asarray(stiffness, float).reshape(2, 2)
        lag = motor_time_constant > 0.0
        ns = 5 if lag else 4
        a = np.zeros((ns, ns))
        a[0:2, 2:4] = np.eye(2)
        a[2:4, 0:2] = -minv @ k_c
        a[2:4, 2:4] = -minv @ b_c
        b = np.zeros((ns, 1))
        if lag:
            a[2:4, 4] = minv @ self.normal
            a[4, 4] = -1.0 / motor_time_constant
            b[4, 0] = 1.0 / motor_time_constant
        else:
            b[2:4, 0] = minv @ self.normal
        c = np.zeros((1, ns))
        c[0, 0:2] = -self.normal  # penetration change d = -n . x
        sysd = control.c2d(control.ss(a, b, c, np.zeros((1, 1))), self.T, method='zoh')
        self.phi = np.asarray(sysd.A)
        self.gamma = np.asarray(sysd.B).reshape(-1)
        self.c = np.asarray(sysd.C).reshape(-1)
        self.alpha = 0.0
        if velocity_cutoff_hz > 0.0:
            tau = 1.0 / (2.0 * np.pi * velocity_cutoff_hz)
            self.alpha = tau / (tau + self.T)

    @classmethod
    def from_device(
        cls, dev: DeviceAlongNormal, T: float, delay_steps: int = 0,
        motor_bandwidth_hz: float = float('inf'), velocity_cutoff_hz: float = 0.0,
    ) -> LinearWallLoop:
        """The loop of a :class:`DeviceAlongNormal`, torque loop of ``motor_bandwidth_hz`` [Hz]."""
        tau = 0.0 if np.isinf(motor_bandwidth_hz) else 1.0 / (2.0 * np.pi * motor_bandwidth_hz)
        return cls(dev.mass, dev.damping, dev.stiffness, dev.normal, T, delay_steps, tau,
                   velocity_cutoff_hz)

    def closed_loop_matrix(self, K: float, B: float) -> np.ndarray:
        """State matrix of the closed loop: plant, previous penetration, filter, delay line."""
        ns = len(self.phi)
        nd = self.delay_steps
        filt = self.alpha > 0.0
        n = ns + 1 + int(filt) + nd
        i_prev, i_filt, i_buf = ns, ns + 1, ns + 1 + int(filt)
        T, al = self.T, self.alpha
        # u_k = K d_k + B v_k as a row over the state.
        u = np.zeros(n)
        if filt:
            # v_k = al v_{k-1} + (1 - al) (d_k - d_{k-1}) / T
            v_row = np.zeros(n)
            v_row[:ns] = (1.0 - al) / T * self.c
            v_row[i_prev] = -(1.0 - al) / T
            v_row[i_filt] = al
        else:
            v_row = np.zeros(n)
            v_row[:ns] = self.c / T
            v_row[i_prev] = -1.0 / T
        u[:ns] = K * self.c
        u += B * v_row
        a = np.zeros((n, n))
        a[:ns, :ns] = self.phi
        if nd == 0:
            a[:ns, :] += np.outer(self.gamma, u)
        else:
            a[:ns, i_buf + nd - 1] = self.gamma
            a[i_buf, :] = u
            for j in range(1, nd):
                a[i_buf + j, i_buf + j - 1] = 1.0
        a[i_prev, :ns] = self.c
        if filt:
            a[i_filt, :] = v_row
        return a

    def eigenvalues(self, K: float, B: float) -> np.ndarray:
        """Closed-loop poles (roots of the characteristic polynomial) [-]."""
        return np.linalg.eigvals(self.closed_loop_matrix(K, B))

    def spectral_radius(self, K: float, B: float) -> float:
        """Largest pole modulus, the neutral pole at ``z = 1`` (free position) left out."""
        z = self.eigenvalues(K, B)
        z = z[np.abs(z - 1.0) > NEUTRAL_TOLERANCE]
        return float(np.max(np.abs(z))) if z.size else 0.0

    def growth_rate(self, K: float, B: float, oscillatory: bool = False) -> float:
        """Growth rate of the slowest-decaying (or fastest-growing) mode ``ln(rho) / T`` [1/s].

        ``oscillatory``: over the complex poles only (the wall's oscillation, the figure the
        envelope fit of a run measures), when there are any.
        """
        if not oscillatory:
            return float(np.log(max(self.spectral_radius(K, B), 1e-300)) / self.T)
        z = self.eigenvalues(K, B)
        z = z[np.abs(z - 1.0) > NEUTRAL_TOLERANCE]
        osc = z[np.abs(z.imag) > NEUTRAL_TOLERANCE]
        z = osc if osc.size else z
        return float(np.log(max(float(np.max(np.abs(z))) if z.size else 0.0, 1e-300)) / self.T)

    def frequency_hz(self, K: float, B: float) -> float:
        """Frequency of the least-damped oscillatory pole [Hz] (0 without one)."""
        z = self.eigenvalues(K, B)
        osc = z[np.abs(z.imag) > NEUTRAL_TOLERANCE]
        if not osc.size:
            return 0.0
        p = osc[np.argmax(np.abs(osc))]
        return float(abs(np.angle(p)) / (2.0 * np.pi * self.T))

    def stable(self, K: float, B: float) -> bool:
        """All poles inside the unit circle (``z = 1`` of a free position neutral)."""
        return self.spectral_radius(K, B) < 1.0 - RADIUS_TOLERANCE

    def max_stable_k(self, B: float, k_max: float = 1e7, k_min: float = 1.0) -> float:
        """Largest K [N/m] below which every K (down to ``k_min``) is stable at this ``B``.

        Scans a log grid from ``k_min`` to the first unstable K, then bisects. Returns 0 when
        ``k_min`` is unstable, ``k_max`` when everything up to it is stable.
        """
        if not self.stable(k_min, B):
            return 0.0
        grid = np.geomspace(k_min, k_max, 120)
        lo = k_min
        for k in grid[1:]:
            if not self.stable(k, B):
                hi = k
                break
            lo = k
        else:
            return float(k_max)
        while hi - lo > K_BISECTION_RTOL * hi:
            mid = 0.5 * (lo + hi)
            if self.stable(mid, B):
                lo = mid
            else:
                hi = mid
        return float(lo)

    def simulate(self, K: float, B: float, d0: float, n: int) -> np.ndarray:
        """Penetration change ``d_k`` over ``n`` samples from an initial displacement ``d0`` [m].

        Steps the discretised plant and the wall law sample by sample (no closed-loop matrix):
        the independent check of :meth:`stable`.
        """
        s = np.zeros(len(self.phi))
        s[0:2] = -d0 * self.normal
        d_prev = float(self.c @ s)
        v_f = 0.0
        queue = [0.0] * self.delay_steps
        out = np.zeros(n)
        for k in range(n):
            d = float(self.c @ s)
            out[k] = d
            diff = (d - d_prev) / self.T
            v_f = self.alpha * v_f + (1.0 - self.alpha) * diff if self.alpha > 0 else diff
            u = K * d + B * v_f
            queue.append(u)
            applied = queue.pop(0)
            d_prev = d
            s = self.phi @ s + self.gamma * applied
        return out


# --- admittance: ez-width --------------------------------------------------------------------


def ez_phase_margin(
    y_a, T: float, m_h: float, b_h: float, k_h: float, w: np.ndarray | None = None
) -> float:
    """Phase margin [deg] of ``Z_h Y_a`` (Keemink et al. 2018, section 4.3).

    Args:
        y_a: discrete apparent admittance, a :class:`haptic_controllers.passivity.Rational` in
            powers of ``z^-1`` (:func:`haptic_controllers.admittance_model.discrete_admittance`).
        T: its sample period [s].
        m_h: hand mass of ``Z_h = m_h s + b_h + k_h / s`` [kg].
        b_h: hand damping [N s/m].
        k_h: hand stiffness [N/m].
        w: angular frequencies [rad/s]; default: log-spaced up to the Nyquist frequency.

    Returns:
        The smallest phase margin ``180 deg + arg(Z_h Y_a)`` (phase unwrapped from the lowest
        frequency) over the gain crossovers ``|Z_h Y_a| = 1``; ``+inf`` without a crossover.
    """
    if min(m_h, b_h, k_h) < 0.0:
        raise BoundaryError(f'm_h, b_h, k_h must be >= 0, got {m_h}, {b_h}, {k_h}')
    wn = np.pi / T
    w = np.geomspace(EZ_W_MIN * wn, 0.999 * wn, EZ_W_POINTS) if w is None else np.asarray(w)
    s = 1j * w
    z_h = m_h * s + b_h + k_h / s
    y = y_a(np.exp(-s * T))
    loop = z_h * y
    mag = np.abs(loop)
    # Phase of Z_h in [-90, 90] deg (passive hand), continuous for b_h > 0 and stepping by
    # +180 deg at its resonance for b_h = 0 (the limit b_h -> 0+); phase of Y_a unwrapped from
    # the lowest frequency, started in (-270, 90] deg.
    phase_y = np.unwrap(np.angle(y))
    if phase_y[0] > np.pi / 2:
        phase_y -= 2.0 * np.pi
    phase = np.arctan2(z_h.imag, z_h.real) + phase_y
    above = mag >= 1.0
    idx = np.flatnonzero(above[1:] != above[:-1])
    if idx.size == 0:
        return float('inf')
    margins = []
    for i in idx:
        # Interpolate the crossover in log|L| and take the phase there.
        l0, l1 = np.log(mag[i]), np.log(mag[i + 1])
        f = -l0 / (l1 - l0) if l1 != l0 else 0.0
        ph = phase[i] + f * (phase[i + 1] - phase[i])
        margins.append(180.0 + np.degrees(ph))
    return float(min(margins))


def ez_stable(y_a, T: float, m_h: float, b_h: float, k_h: float) -> bool:
    """Coupled stability by the phase-margin criterion: a positive margin (Keemink et al. 2018)."""
    return ez_phase_margin(y_a, T, m_h, b_h, k_h) > 0.0
