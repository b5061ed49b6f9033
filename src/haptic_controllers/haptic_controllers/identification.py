"""Impedance identification by multisine and weighted least squares (Lee et al. 2004, ROS-free).

The steps of Lee et al. 2004, section 4, for the planar arm (two Cartesian axes):

1. :func:`multisine` - excitation of eq 9: a sum of sines at integer multiples of ``2 pi / tau``
   with random phases and chosen amplitudes; the experiments differ in their direction vector.
   Eq 9's direction matrix degenerates for two axes, so an invertible one is used
   (:data:`DEFAULT_DIRECTIONS`, ``[[1, 1], [1, -1]]``: column ``c`` is the direction of
   experiment ``c``).
2. :func:`spectra` - FFT over whole periods only, the transient periods discarded.
3. :func:`frf_matrix` - frequency-response matrices from the experiments, eq 10:
   ``Z(jw) = F(jw) X(jw)^-1``, ``F`` and ``X`` holding one experiment per column. The project's
   sign convention (the wrench topics carry the force the device applies to the hand, and the
   device obeys ``Lambda xdd = F_cmd - F_meas`` at the tool) gives ``F_meas = Z_H X`` and
   ``F_cmd = Z_T X`` with ``Z_T = Z_M + Z_H`` (eq 1) and no minus signs: the paper's
   ``R_I = -Z_H L`` has ``R_I`` the force of the hand on the mechanism.
4. :func:`known_lags` / :func:`divide_lags` - scalar lags known from the rig's data sheet (the
   motors' torque loop, the zero-order hold of the command, the force sensor's low-pass) are
   divided out of the spectra before fitting; a fit of ``M s^2 + B s + K`` to data with a lag in
   it turns the lag's phase into (negative) damping.
5. :func:`fit_second_order` - weighted least squares of eq 11 per matrix element, with the weight
   ``1 / (jw + a)^2`` (``a`` settable), real parameters from the stacked real and imaginary parts.
6. :func:`positize`, :func:`rhp_roots`, :func:`make_physical` - section 5.1: replace the
   eigenvalues of M, B and K by their magnitudes (``V |D| V^-1``), check the roots of
   ``det(M s^2 + B s + K)``, and when right-half-plane roots remain, symmetrise, then positize.

Usage::

    ms = multisine(freq_bins=range(1, 41), period_samples=2000, sample_rate=1000.0, seed=1)
    u = ms.signals(DEFAULT_DIRECTIONS, periods=5)           # (2 experiments, n, 2 axes)
    # ... run each experiment, record f (n, 2) and x (n, 2) ...
    Z = frf_matrix(F, X)                                       # (n_freq, 2, 2)
    fit = fit_second_order(ms.frequencies_hz, Z, a=2 * pi * 5)
    model = make_physical(fit.M, fit.B, fit.K)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from haptic_common.excitation import multisine_period, random_phases
from haptic_controllers.estimators import HapticControllerError

__all__ = [
    'DEFAULT_DIRECTIONS',
    'IdentificationError',
    'Multisine',
    'SecondOrderFit',
    'PhysicalModel',
    'multisine',
    'spectra',
    'frf_matrix',
    'known_lags',
    'divide_lags',
    'fit_second_order',
    'evaluate',
    'positize',
    'rhp_roots',
    'make_physical',
    'tracking_frf',
    'isotropic_error',
    'isotropic_bandwidth',
    'ISOTROPIC_THRESHOLD',
]

# Directions of the two experiments (columns): eq 9 of Lee et al. 2004 degenerates for two axes.
DEFAULT_DIRECTIONS = np.array([[1.0, 1.0], [1.0, -1.0]])
# Lee et al. 2004, section 3.1: the isotropic bandwidth ends where sigma_max(T - I) reaches
# 1 - 1/sqrt(2) (the 3 dB criterion applied to the error).
ISOTROPIC_THRESHOLD = 1.0 - 1.0 / math.sqrt(2.0)
# Condition number of the excitation matrix X(jw) above which a frequency is refused [-].
MAX_CONDITION = 1e8


class IdentificationError(HapticControllerError):
    """Bad input to the identification; the message says what is allowed."""


@dataclass
class Multisine:
    """One period of a multisine (Lee et al. 2004, eq 9), repeated as a whole number of periods.

    Attributes:
        freq_bins: DFT bins of the excited frequencies, ``f_k = bin_k / tau`` [-].
        amplitudes: amplitude per frequency [signal units].
        phases: phase per frequency, uniform in [0, 2 pi) [rad].
        period_samples: samples per period ``N`` (``tau = N t_s``) [-].
        sample_rate: [Hz].
    """

    freq_bins: np.ndarray
    amplitudes: np.ndarray
    phases: np.ndarray
    period_samples: int
    sample_rate: float

    @property
    def period_s(self) -> float:
        """``tau`` [s]."""
        return self.period_samples / self.sample_rate

    @property
    def frequencies_hz(self) -> np.ndarray:
        """The excited frequencies ``bin_k / tau`` [Hz]."""
        return self.freq_bins / self.period_s

    def period(self) -> np.ndarray:
        """One period of the scalar multisine ``sum_k b_k sin(w_k t + alpha_k)``, shape (N,)."""
        return multisine_period(self.freq_bins, self.period_samples, self.sample_rate,
                                self.amplitudes, self.phases)

    def signals(self, directions: np.ndarray = DEFAULT_DIRECTIONS, periods: int = 1
                ) -> np.ndarray:
        """Excitations ``directions[:, c] * r(t)``, shape (n_exp, N periods, n_axes).

        Raises:
            IdentificationError: for a singular direction matrix or fewer than one period.
        """
        d = _directions(directions)
        if int(periods) != periods or periods < 1:
            raise IdentificationError(f'periods must be an integer >= 1, got {periods!r}')
        r = np.tile(self.period(), int(periods))
        return np.stack([np.outer(r, d[:, c]) for c in range(d.shape[1])])


def _directions(directions) -> np.ndarray:
    d = np.asarray(directions, dtype=float)
    if d.ndim != 2 or d.shape[0] != d.shape[1] or not np.all(np.isfinite(d)):
        raise IdentificationError(f'directions must be a square finite matrix, got {directions!r}')
    if np.linalg.cond(d) > 1e6:
        raise IdentificationError(
            f'directions {d.tolist()} are not invertible: the experiments must excite '
            'independent directions (e.g. [[1, 1], [1, -1]])')
    return d


def multisine(freq_bins: Sequence[int], period_samples: int, sample_rate: float,
              amplitudes: Sequence[float] | float = 1.0, seed: int = 0) -> Multisine:
    """A multisine on DFT bins of one period (eq 9: integer multiples of ``2 pi / tau``).

    Args:
        freq_bins: excited bins, integers in [1, N/2).
        period_samples: samples per period N.
        sample_rate: [Hz].
        amplitudes: one per frequency, or one for all.
        seed: seed of the uniform random phases.
    """
    bins = np.asarray(freq_bins)
    n = int(period_samples)
    if n != period_samples or n < 4:
        raise IdentificationError(f'period_samples must be an integer >= 4, got {period_samples}')
    if bins.ndim != 1 or bins.size == 0 or not np.all(bins == np.round(bins)):
        raise IdentificationError('freq_bins must be a non-empty list of integers')
    bins = bins.astype(int)
    if np.any(bins < 1) or np.any(bins >= n / 2) or len(set(bins.tolist())) != bins.size:
        raise IdentificationError(f'freq_bins must be distinct integers in [1, {n / 2}), got '
                                  f'{bins.tolist()}')
    if not sample_rate > 0:
        raise IdentificationError(f'sample_rate must be > 0 Hz, got {sample_rate}')
    amp = np.broadcast_to(np.asarray(amplitudes, dtype=float), bins.shape).copy()
    if not np.all(np.isfinite(amp)) or np.any(amp <= 0):
        raise IdentificationError('amplitudes must be finite and > 0')
    phases = random_phases(bins.size, seed)
    return Multisine(bins, amp, phases, n, float(sample_rate))


def spectra(x: np.ndarray, period_samples: int, freq_bins: Sequence[int],
            skip_periods: int = 1) -> np.ndarray:
    """DFT of whole periods at the excited bins, averaged over the periods kept.

    Args:
        x: samples, shape (n, channels) (or (n,)); ``n`` need not be a whole number of periods:
            the tail is dropped.
        period_samples: samples per period N.
        freq_bins: bins to return.
        skip_periods: leading periods discarded (transient).

    Returns:
        Complex spectra, shape (n_freq, channels): ``(2/N) sum x[k] e^{-j 2 pi b k / N}``
        (the complex amplitude of a sine at that bin).
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    n = int(period_samples)
    periods = a.shape[0] // n - int(skip_periods)
    if periods < 1:
        raise IdentificationError(
            f'{a.shape[0]} samples hold {a.shape[0] // n} whole period(s) of {n}; need at least '
            f'{int(skip_periods) + 1} (skip_periods = {skip_periods} transient periods + 1)')
    start = int(skip_periods) * n
    seg = a[start:start + periods * n].reshape(periods, n, a.shape[1]).mean(axis=0)
    spec = np.fft.rfft(seg, axis=0) * (2.0 / n)
    return spec[np.asarray(freq_bins, dtype=int)]


def frf_matrix(outputs: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """``Z(jw) = F(jw) X(jw)^-1`` per frequency (Lee et al. 2004, eq 10).

    Args:
        outputs: spectra of the outputs, shape (n_freq, n_axes, n_exp) (column = experiment).
        inputs: spectra of the inputs (e.g. the displacement), same shape.

    Raises:
        IdentificationError: when ``X(jw)`` is singular at some frequency (the experiments did not
            excite independent directions there).
    """
    f = np.asarray(outputs, dtype=complex)
    x = np.asarray(inputs, dtype=complex)
    if f.shape != x.shape or f.ndim != 3 or f.shape[1] != f.shape[2]:
        raise IdentificationError(
            f'outputs and inputs must both have shape (n_freq, n, n), got {f.shape}, {x.shape}')
    cond = np.linalg.cond(x)
    if np.any(~np.isfinite(cond)) or np.any(cond > MAX_CONDITION):
        bad = int(np.argmax(np.where(np.isfinite(cond), cond, np.inf)))
        raise IdentificationError(
            f'input matrix singular at frequency index {bad} (condition {cond[bad]:.3g}): the '
            'experiments must excite independent directions at every frequency')
    # F X^-1 = (X^-T F^T)^T
    return np.swapaxes(np.linalg.solve(np.swapaxes(x, 1, 2), np.swapaxes(f, 1, 2)), 1, 2)


def known_lags(frequencies_hz: np.ndarray, sample_rate: float,
               motor_bandwidth_hz: float | None = None, hold: bool = True,
               filter_order: int = 0, filter_cutoff_hz: float = 0.0,
               delay_samples: int = 0) -> dict[str, np.ndarray]:
    """Frequency responses of the rig's known scalar lags.

    Returns a dict with ``'actuation'`` (command to the force on the arm: first-order torque loop
    ``1 / (1 + s / (2 pi f_m))`` times the zero-order hold ``(1 - e^{-sT}) / (sT)`` times
    ``e^{-s d T}`` for a transport delay of ``d`` samples) and
    ``'sensor'`` (the force sensor's digital Butterworth low-pass, ``scipy.signal.butter`` as
    the force_sensor node designs it; 1 when ``filter_order`` is 0).
    """
    f = np.asarray(frequencies_hz, dtype=float)
    s = 2j * np.pi * f
    ts = 1.0 / float(sample_rate)
    act = np.ones_like(s)
    if motor_bandwidth_hz is not None and np.isfinite(motor_bandwidth_hz):
        act = act / (1.0 + s / (2.0 * np.pi * float(motor_bandwidth_hz)))
    if hold:
        act = act * (1.0 - np.exp(-s * ts)) / (s * ts)
    if int(delay_samples) != delay_samples or delay_samples < 0:
        raise IdentificationError(f'delay_samples must be an integer >= 0, got {delay_samples}')
    act = act * np.exp(-s * ts * int(delay_samples))
    sensor = np.ones_like(s)
    if filter_order:
        b, a = signal.butter(int(filter_order), float(filter_cutoff_hz), fs=float(sample_rate))
        sensor = signal.freqz(b, a, worN=f, fs=float(sample_rate))[1]
    return {'actuation': act, 'sensor': sensor}


def divide_lags(spec: np.ndarray, lag: np.ndarray) -> np.ndarray:
    """Spectra (n_freq, ...) divided by a scalar frequency response per frequency (n_freq,)."""
    spec = np.asarray(spec, dtype=complex)
    lag = np.asarray(lag, dtype=complex)
    if lag.shape != spec.shape[:1]:
        raise IdentificationError(f'lag has shape {lag.shape}; need ({spec.shape[0]},)')
    return spec / lag.reshape((-1,) + (1,) * (spec.ndim - 1))


@dataclass
class SecondOrderFit:
    """``M s^2 + B s + K`` fitted per element (Lee et al. 2004, eq 11).

    Attributes:
        M, B, K: fitted matrices [kg, N s/m, N/m].
        std_M, std_B, std_K: standard errors of the parameters from the weighted residuals.
        fit_error: relative weighted residual per element ``||W (Z - Z_hat)|| / ||W Z||`` [-].
        a: the weight's corner ``a`` [rad/s].
    """

    M: np.ndarray
    B: np.ndarray
    K: np.ndarray
    std_M: np.ndarray
    std_B: np.ndarray
    std_K: np.ndarray
    fit_error: np.ndarray
    a: float

    def as_dict(self) -> dict:
        """Plain lists, for JSON and params files."""
        return {k: np.asarray(getattr(self, k)).tolist()
                for k in ('M', 'B', 'K', 'std_M', 'std_B', 'std_K', 'fit_error')} | {'a': self.a}


def fit_second_order(frequencies_hz: np.ndarray, Z: np.ndarray, a: float) -> SecondOrderFit:
    """Weighted least squares of ``z_ij(jw) = m (jw)^2 + b jw + k`` per element (eq 11).

    The regressor ``[(jw)^2, jw, 1]`` and the data are weighted by ``h(w) = 1 / (jw + a)^2``
    (Lee et al. 2004, eq 11: a simple model of the inverse of the data's frequency response, so
    that every frequency counts alike); the real parameters solve the stacked real and imaginary
    parts (``numpy.linalg.lstsq``).

    Args:
        frequencies_hz: (n_freq,).
        Z: (n_freq, n, n) complex FRF matrices.
        a: weight corner [rad/s] (> 0).
    """
    w = 2.0 * np.pi * np.asarray(frequencies_hz, dtype=float)
    Z = np.asarray(Z, dtype=complex)
    if Z.ndim != 3 or Z.shape[0] != w.size or Z.shape[1] != Z.shape[2]:
        raise IdentificationError(f'Z must have shape ({w.size}, n, n), got {Z.shape}')
    if w.size < 3:
        raise IdentificationError('at least 3 frequencies are needed to fit M, B, K')
    if not (np.isfinite(a) and a > 0):
        raise IdentificationError(f'weight corner a must be > 0 rad/s, got {a}')
    s = 1j * w
    h = 1.0 / (s + a) ** 2
    phi = np.stack([s**2, s, np.ones_like(s)], axis=1) * h[:, None]
    A = np.vstack([phi.real, phi.imag])
    n = Z.shape[1]
    out = {k: np.zeros((n, n)) for k in ('M', 'B', 'K', 'sM', 'sB', 'sK', 'err')}
    dof = max(1, A.shape[0] - 3)
    cov_base = np.linalg.inv(A.T @ A)
    for i in range(n):
        for j in range(n):
            y = Z[:, i, j] * h
            rhs = np.concatenate([y.real, y.imag])
            theta, *_ = np.linalg.lstsq(A, rhs, rcond=None)
            res = rhs - A @ theta
            sigma2 = float(res @ res) / dof
            std = np.sqrt(np.diag(cov_base) * sigma2)
            out['M'][i, j], out['B'][i, j], out['K'][i, j] = theta
            out['sM'][i, j], out['sB'][i, j], out['sK'][i, j] = std
            norm = float(np.linalg.norm(rhs))
            out['err'][i, j] = float(np.linalg.norm(res)) / norm if norm > 0 else 0.0
    return SecondOrderFit(out['M'], out['B'], out['K'], out['sM'], out['sB'], out['sK'],
                          out['err'], float(a))


def evaluate(M: np.ndarray, B: np.ndarray, K: np.ndarray, frequencies_hz: np.ndarray
             ) -> np.ndarray:
    """``M s^2 + B s + K`` at ``s = j 2 pi f``, shape (n_freq, n, n)."""
    s = 2j * np.pi * np.asarray(frequencies_hz, dtype=float)
    return (s[:, None, None] ** 2 * np.asarray(M) + s[:, None, None] * np.asarray(B)
            + np.asarray(K))


def positize(A: np.ndarray) -> np.ndarray:
    """Lee et al. 2004, section 5.1: ``A_P = V |D| V^-1`` for ``A = V D V^-1``.

    The eigenvalues are replaced by their magnitudes, the eigenvectors kept. The result is real
    for a real ``A`` (a complex pair has one magnitude).
    """
    A = np.asarray(A, dtype=float)
    d, V = np.linalg.eig(A)
    out = V @ np.diag(np.abs(d)) @ np.linalg.inv(V)
    if np.max(np.abs(out.imag)) > 1e-9 * max(1.0, np.max(np.abs(out.real))):
        raise IdentificationError(f'positized matrix is not real: {out}')
    return out.real


def rhp_roots(M: np.ndarray, B: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Roots of ``det(M s^2 + B s + K)`` with real part >= 0 (closed right half-plane).

    The roots are the eigenvalues of the companion matrix ``[[0, I], [-M^-1 K, -M^-1 B]]``.
    """
    M, B, K = (np.asarray(v, dtype=float) for v in (M, B, K))
    n = M.shape[0]
    if abs(np.linalg.det(M)) < 1e-12 * max(1.0, np.max(np.abs(M))) ** n:
        raise IdentificationError(f'mass matrix is singular: {M.tolist()}')
    Minv = np.linalg.inv(M)
    comp = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ B]])
    roots = np.linalg.eigvals(comp)
    return roots[roots.real >= 0.0]


@dataclass
class PhysicalModel:
    """A second-order impedance model with its roots in the open left half-plane.

    Attributes:
        M, B, K: [kg, N s/m, N/m].
        method: ``'as fitted'``, ``'positized'`` or ``'symmetrised and positized'``.
        roots: roots of ``det(M s^2 + B s + K)`` [rad/s].
        rhp_before: number of closed-RHP roots of the fit as it came.
    """

    M: np.ndarray
    B: np.ndarray
    K: np.ndarray
    method: str
    roots: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rhp_before: int = 0

    def as_dict(self) -> dict:
        """Plain lists, for JSON and params files."""
        return {'M': self.M.tolist(), 'B': self.B.tolist(), 'K': self.K.tolist(),
                'method': self.method, 'rhp_before': int(self.rhp_before),
                'roots_real_max': float(np.max(self.roots.real)) if self.roots.size else None}


def _all_roots(M, B, K) -> np.ndarray:
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    return np.linalg.eigvals(np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ B]]))


def _has_rhp(M, B, K) -> bool:
    try:
        return rhp_roots(M, B, K).size > 0
    except IdentificationError:
        return True


def make_physical(M: np.ndarray, B: np.ndarray, K: np.ndarray) -> PhysicalModel:
    """A model with OLHP roots from a fit (Lee et al. 2004, section 5.1).

    The fit as it is if its roots are in the OLHP, else M, B and K positized, and if
    right-half-plane roots remain, symmetrised then positized (positive definite M, B, K: OLHP
    roots, Bellman 1970).

    Raises:
        IdentificationError: when even the symmetrised model has a singular mass matrix.
    """
    M, B, K = (np.asarray(v, dtype=float) for v in (M, B, K))
    before = 0
    try:
        before = int(rhp_roots(M, B, K).size)
    except IdentificationError:
        before = -1
    if before == 0:
        return PhysicalModel(M, B, K, 'as fitted', _all_roots(M, B, K), 0)
    Mp, Bp, Kp = positize(M), positize(B), positize(K)
    if not _has_rhp(Mp, Bp, Kp):
        return PhysicalModel(Mp, Bp, Kp, 'positized', _all_roots(Mp, Bp, Kp), before)
    sym = [positize(0.5 * (A + A.T)) for A in (M, B, K)]
    if _has_rhp(*sym):
        raise IdentificationError('symmetrised and positized model still has RHP roots '
                                  '(a zero eigenvalue in M, B or K): excite more, or fit less')
    return PhysicalModel(*sym, 'symmetrised and positized', _all_roots(*sym), before)


# --- the isotropic force-tracking metric (Lee et al. 2004, section 3.1) ---

def tracking_frf(measured: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """``T(jw) = R_I(jw) R_D(jw)^-1`` from (n_freq, n, n_exp) spectra (eq 10 applied to T)."""
    return frf_matrix(measured, desired)


def isotropic_error(T: np.ndarray) -> np.ndarray:
    """``sigma(T(jw) - I)`` per frequency, shape (n_freq, n), largest first."""
    T = np.asarray(T, dtype=complex)
    n = T.shape[1]
    return np.linalg.svd(T - np.eye(n), compute_uv=False)


def isotropic_bandwidth(frequencies_hz: np.ndarray, sigma_max: np.ndarray,
                        threshold: float = ISOTROPIC_THRESHOLD) -> float | None:
    """Highest frequency below which ``sigma_max(T - I)`` stays under ``threshold`` [Hz].

    Lee et al. 2004, section 3.1 (``1 - 1/sqrt(2)``). The crossing is interpolated linearly
    between the two measured frequencies that bracket it; ``None`` ("none") when the first
    frequency is already at or above the threshold; the highest frequency when it never reaches
    it (then the bandwidth is at least that).
    """
    f = np.asarray(frequencies_hz, dtype=float)
    s = np.asarray(sigma_max, dtype=float)
    if f.shape != s.shape or f.ndim != 1 or f.size == 0:
        raise IdentificationError('frequencies and sigma_max must be 1-D of equal length')
    if np.any(np.diff(f) <= 0):
        raise IdentificationError('frequencies must increase')
    above = np.nonzero(s >= threshold)[0]
    if above.size == 0:
        return float(f[-1])
    i = int(above[0])
    if i == 0:
        return None
    f0, f1, s0, s1 = f[i - 1], f[i], s[i - 1], s[i]
    return float(f0 + (threshold - s0) / (s1 - s0) * (f1 - f0))
