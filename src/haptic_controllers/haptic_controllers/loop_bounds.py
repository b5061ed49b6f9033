"""What no force-loop compensator can pass: bounds on the isotropic bandwidth (ROS-free).

The isotropic bandwidth on the measured force (Lee et al. 2004, section 3.1) is the highest
frequency below which ``sigma_max(T - I) < 1 - 1/sqrt(2)``; on the measured force
``T - I = -S``, ``S = (I + L)^-1`` the loop's sensitivity. The design rule of the study also
bounds the sensitivity peak, ``max sigma_max(S) <= M_S`` (2: about 6 dB gain and 29 degrees phase
margin). This module answers: how far can *any* stabilising compensator take that bandwidth, given
the lags common to every law (the one-sample delay of the sampled loop, the force filter's zeros,
the torque loop)?

- :func:`bode_bandwidth_bound`: the rigorous upper bound of the sampled loop. The loop has at
  least one sample of delay (the force of sample ``k`` gives the torque held over
  ``[t_k, t_k+1)``, which the sensor sees at ``k + 1``), so ``S(z -> inf) = I``. For a stable
  open loop every scalar ``s(z) = u^T S(z) u`` (``u`` a real unit vector) is analytic outside the
  unit circle with ``s(inf) = 1``, and Jensen's formula (the discrete-time Bode sensitivity
  integral) gives ``(1/pi) int_0^pi ln|s(e^{jt})| dt >= sum ln|p_u| >= 0``. With
  ``|s| <= eps`` on ``[0, t_b]`` and ``|s| <= M_S`` elsewhere (``|s| <= sigma_max(S)``):
  ``t_b ln eps + (pi - t_b) ln M_S >= 0``, i.e. ``f_b <= (f_s / 2) ln M_S / ln(M_S / eps)``.
  Extra delay or lag cannot raise it; it holds for MIMO and diagonal (SISO) compensators alike.
- :func:`largest_bandwidth`: the achievable side. For a stable loop lag ``H`` every stabilising
  compensator gives ``T = H Q`` with ``Q`` stable (the Youla parametrisation; for the MIMO law
  with the plant inverted, ``H`` is the scalar :func:`common_lag`). With ``Q`` an FIR filter of
  ``taps`` coefficients the constraints ``|1 - H Q| <= eps`` on the band, ``<= M_S`` everywhere
  (and optionally ``|T / H_s| <= M_T``: the true force, before the filter ``H_s``, tracking the
  desired force without more than ``M_T`` of peak) are linear once each modulus is replaced by an
  inscribed polygon, so a linear programme (``scipy.optimize.linprog``, HiGHS) decides
  feasibility for a band, and the band is bisected over the frequency grid. The result is
  achievable (the FIR ``Q`` found meets it on the grid) and rises towards the supremum as
  ``taps`` grows; without the ``M_T`` bound it approaches :func:`bode_bandwidth_bound`.
- :func:`deadbeat_bandwidth`: ``S = 1 - z^-1`` (the measured force one sample behind the desired),
  the closed form ``f_b = f_s asin(eps / 2) / pi`` with ``M_S = 2`` exactly.
- :func:`common_lag`: ``H(z)`` of the rig's common lags (the sample's delay and any transport
  delay, the torque loop under the hold, the force filter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal

from haptic_controllers.estimators import HapticControllerError
from haptic_controllers.identification import ISOTROPIC_THRESHOLD, isotropic_bandwidth

__all__ = [
    'BoundError',
    'SensitivityDesign',
    'bode_bandwidth_bound',
    'deadbeat_bandwidth',
    'common_lag',
    'largest_bandwidth',
]


class BoundError(HapticControllerError):
    """An argument of a bound is out of range; the message says what is allowed."""


def _check(sample_rate: float, ms_max: float, threshold: float) -> None:
    if not (np.isfinite(sample_rate) and sample_rate > 0):
        raise BoundError(f'sample_rate must be > 0 Hz, got {sample_rate}')
    if not (np.isfinite(ms_max) and ms_max > 1.0):
        raise BoundError(f'the sensitivity peak bound must be > 1, got {ms_max}')
    if not 0.0 < threshold < 1.0:
        raise BoundError(f'the tracking threshold must lie in (0, 1), got {threshold}')


def bode_bandwidth_bound(sample_rate: float, ms_max: float = 2.0,
                         threshold: float = ISOTROPIC_THRESHOLD,
                         unstable_poles: tuple[complex, ...] = (), mt_max: float | None = None,
                         true_force_filter: tuple[np.ndarray, np.ndarray] | None = None,
                         grid: int = 20000) -> float:
    """Upper bound [Hz] on the isotropic bandwidth of any stabilising compensator (docstring).

    ``unstable_poles``: the open loop's poles outside the unit circle (z-plane); each raises the
    integral by ``ln|p|`` and lowers the bound. ``mt_max`` with ``true_force_filter``
    (``(b, a)`` of the force filter ``H_s``): the true force's tracking peak is bounded too,
    ``|T| <= mt_max |H_s|``, so off the band ``|S| = |1 - T| <= min(M_S, 1 + mt_max |H_s|)``
    and the integral's positive part shrinks where the filter cuts: the bound is the largest
    ``t_b`` with ``t_b ln eps + int_{t_b}^pi ln min(M_S, 1 + M_T |H_s|) dt >= pi sum ln|p_u|``
    (the integral on a grid of ``grid`` points, rounded so that the bound stays an upper one).
    """
    _check(sample_rate, ms_max, threshold)
    extra = 0.0
    for p in unstable_poles:
        if abs(p) <= 1.0:
            raise BoundError(f'unstable_poles must lie outside the unit circle, got {p}')
        extra += math.log(abs(p))
    if mt_max is None:
        # t_b ln eps + (pi - t_b) ln M >= pi * extra
        t_b = math.pi * (math.log(ms_max) - extra) / (math.log(ms_max) - math.log(threshold))
        return max(t_b, 0.0) * sample_rate / (2.0 * math.pi)
    if not mt_max > 0:
        raise BoundError(f'mt_max must be > 0, got {mt_max}')
    t = np.linspace(0.0, math.pi, int(grid) + 1)
    hs = np.ones_like(t)
    if true_force_filter is not None:
        hs = np.abs(signal.freqz(*true_force_filter, worN=t)[1])
    cap = np.log(np.minimum(ms_max, 1.0 + mt_max * hs))
    # Upper sums: on each cell take the largest value at its ends (|H_s| of a Butterworth falls
    # monotonically, so that is an upper bound of the cell's integral).
    cell = np.maximum(cap[:-1], cap[1:]) * np.diff(t)
    positive = np.concatenate([np.cumsum(cell[::-1])[::-1], [0.0]])  # int_{t_i}^pi
    ok = t * math.log(threshold) + positive >= math.pi * extra
    idx = np.nonzero(ok)[0]
    if idx.size == 0:
        return 0.0
    i = int(idx[-1])
    t_b = t[min(i + 1, len(t) - 1)]  # the next grid point: the bound stays an upper one
    return float(t_b * sample_rate / (2.0 * math.pi))


def deadbeat_bandwidth(sample_rate: float, threshold: float = ISOTROPIC_THRESHOLD) -> float:
    """Isotropic bandwidth [Hz] of ``S = 1 - z^-1``: ``|S| = 2 sin(t / 2)`` reaches ``eps``."""
    _check(sample_rate, 2.0, threshold)
    return sample_rate * math.asin(threshold / 2.0) / math.pi


def common_lag(sample_rate: float, filter_order: int = 0, cutoff_hz: float = 0.0,
               motor_bandwidth_hz: float | None = None, delay_samples: int = 0
               ) -> tuple[np.ndarray, np.ndarray]:
    """``H(z) = b(z^-1) / a(z^-1)``: the lags every force law's loop has in common (sampled).

    ``z^-(1 + delay_samples)`` (the force of sample ``k`` acts from ``t_k`` and is seen at
    ``k + 1``; a transport delay adds to it), the torque loop ``1 / (1 + s / w_m)`` under the
    zero-order hold (exactly, ``(1 - e^{-w_m T}) z^-1 / (1 - e^{-w_m T} z^-1)``; the hold alone
    without it) and the force filter's digital Butterworth (``scipy.signal.butter``, as the
    force_sensor node designs it; ``filter_order`` 0 = none). The plant ``P`` itself is left out:
    its zeros (the hand's resonance) and poles lie inside the unit circle, so a compensator that
    knows it can invert it, and the MIMO law does (``P G = g``).
    """
    if not (np.isfinite(sample_rate) and sample_rate > 0):
        raise BoundError(f'sample_rate must be > 0 Hz, got {sample_rate}')
    if int(delay_samples) != delay_samples or delay_samples < 0:
        raise BoundError(f'delay_samples must be an integer >= 0, got {delay_samples}')
    if int(filter_order) != filter_order or filter_order < 0:
        raise BoundError(f'filter_order must be an integer >= 0, got {filter_order}')
    b = np.zeros(int(delay_samples) + 1)
    b[-1] = 1.0
    a = np.ones(1)
    if motor_bandwidth_hz is not None:
        if not (np.isfinite(motor_bandwidth_hz) and motor_bandwidth_hz > 0):
            raise BoundError(f'motor_bandwidth_hz must be > 0, got {motor_bandwidth_hz}')
        alpha = math.exp(-2.0 * math.pi * float(motor_bandwidth_hz) / float(sample_rate))
        b = np.convolve(b, [0.0, 1.0 - alpha])
        a = np.convolve(a, [1.0, -alpha])
    else:
        b = np.convolve(b, [0.0, 1.0])
    if filter_order:
        if not 0 < cutoff_hz < 0.5 * sample_rate:
            raise BoundError(f'cutoff_hz must lie in (0, {0.5 * sample_rate}), got {cutoff_hz}')
        bf, af = signal.butter(int(filter_order), float(cutoff_hz), fs=float(sample_rate))
        b, a = np.convolve(b, bf), np.convolve(a, af)
    return b, a


@dataclass
class SensitivityDesign:
    """The best sensitivity :func:`largest_bandwidth` found.

    Attributes:
        bandwidth_hz: isotropic bandwidth of ``S`` on the dense check grid [Hz].
        band_hz: the band the programme met ``|S| <= threshold`` on (grid-resolved) [Hz].
        taps: FIR coefficients of ``Q`` (``T = H Q``).
        frequencies_hz, S, T: the dense check grid and the responses on it.
        ms_peak: ``max |S|`` on the dense grid; ``mt_peak``: ``max |T / H_s|`` (or ``|T|``).
    """

    bandwidth_hz: float
    band_hz: float
    taps: np.ndarray
    frequencies_hz: np.ndarray
    S: np.ndarray
    T: np.ndarray
    ms_peak: float
    mt_peak: float


def largest_bandwidth(lag: tuple[np.ndarray, np.ndarray], sample_rate: float,
                      ms_max: float = 2.0, threshold: float = ISOTROPIC_THRESHOLD,
                      taps: int = 32, grid: int = 400, sides: int = 16,
                      mt_max: float | None = None,
                      true_force_filter: tuple[np.ndarray, np.ndarray] | None = None,
                      integral: bool = False) -> SensitivityDesign:
    """The largest band an FIR Youla parameter reaches (module docstring).

    Args:
        lag: ``(b, a)`` of the stable loop lag ``H(z^-1)`` (:func:`common_lag`); it must hold at
            least one sample of delay (``b[0] = 0``).
        sample_rate: [Hz].
        ms_max: bound on ``|S|`` at every frequency.
        threshold: bound on ``|S|`` on the band (the isotropic threshold).
        taps: FIR length of ``Q``.
        grid: frequencies on ``[0, f_s / 2]`` the constraints hold at (the result is checked on
            a grid 8 times as fine).
        sides: sides of the polygon inscribed in each modulus constraint.
        mt_max: optional bound on ``|T / H_s|``: the true force's tracking peak.
        true_force_filter: ``(b, a)`` of the force filter ``H_s`` (None: 1).
        integral: also require ``S(1) = 0`` (``T(1) = 1``: the compensator
            ``Q / (1 - H Q)`` then has a pole at ``z = 1``, integral action, which a loop with
            friction needs at low frequency; a linear constraint).

    Raises:
        BoundError: for bad arguments, or when no design meets the bounds even at DC.
    """
    _check(sample_rate, ms_max, threshold)
    b_lag, a_lag = (np.atleast_1d(np.asarray(v, dtype=float)) for v in lag)
    if not (np.all(np.isfinite(b_lag)) and np.all(np.isfinite(a_lag)) and a_lag[0] != 0):
        raise BoundError('lag must be finite (b, a) coefficients in z^-1 with a[0] != 0')
    if b_lag[0] != 0.0:
        raise BoundError('a sampled loop lag holds at least one sample of delay: b[0] must be 0')
    if len(a_lag) > 1 and np.any(np.abs(np.roots(a_lag)) >= 1.0):
        raise BoundError('the loop lag must be stable (poles inside the unit circle)')
    if int(taps) != taps or taps < 1 or int(grid) != grid or grid < 16 or sides < 4:
        raise BoundError(f'need taps >= 1, grid >= 16, sides >= 4; got {taps}, {grid}, {sides}')
    if mt_max is not None and not mt_max > 0:
        raise BoundError(f'mt_max must be > 0, got {mt_max}')
    taps, grid, sides = int(taps), int(grid), int(sides)

    def lag_response(freqs):
        return signal.freqz(b_lag, a_lag, worN=freqs, fs=sample_rate)[1]

    def filter_response(freqs):
        if true_force_filter is None:
            return np.ones(len(freqs), complex)
        return signal.freqz(*true_force_filter, worN=freqs, fs=sample_rate)[1]

    f = np.linspace(0.0, 0.5 * sample_rate, grid)
    zinv = np.exp(-2j * np.pi * f / sample_rate)
    E = lag_response(f)[:, None] * zinv[:, None] ** np.arange(taps)[None]  # T = E q
    hs = filter_response(f)
    shrink = math.cos(math.pi / sides)
    w = np.exp(-2j * np.pi * np.arange(sides) / sides)

    def solve(n_band: int) -> np.ndarray | None:
        # Variables [q, t]; minimise t with |S| <= t on the band, |S| <= M_S off it, where
        # |z| <= c is Re(z e^{-j phi_m}) <= c cos(pi / sides) for every side m.
        rows, rhs = [], []
        band = np.arange(grid) < n_band
        for wm in w:
            A = -(E * wm).real  # Re((1 - E q) w) = Re(w) - Re(E w) q
            rows.append(np.hstack([A, np.where(band, -shrink, 0.0)[:, None]]))
            rhs.append(np.where(band, 0.0, ms_max * shrink) - wm.real)
            if mt_max is not None:
                At = ((E / hs[:, None]) * wm).real
                rows.append(np.hstack([At, np.zeros((grid, 1))]))
                rhs.append(np.full(grid, mt_max * shrink))
        cost = np.zeros(taps + 1)
        cost[-1] = 1.0
        eq = {}
        if integral:  # T(1) = H(1) sum(q) = 1
            eq = {'A_eq': np.concatenate([E[0].real, [0.0]])[None], 'b_eq': [1.0]}
        res = optimize.linprog(cost, A_ub=np.vstack(rows), b_ub=np.concatenate(rhs),
                               bounds=[(None, None)] * taps + [(0.0, None)], method='highs',
                               **eq)
        if res.status != 0 or res.x[-1] > threshold:
            return None
        return res.x[:taps]

    lo, hi, best = 1, grid, None
    r = solve(lo)
    if r is None:
        raise BoundError('no FIR design meets the bounds even at DC; raise taps or ms_max')
    best = r
    while hi - lo > 1:  # lo: feasible band (grid points), hi: infeasible
        mid = (lo + hi) // 2
        r = solve(mid)
        if r is None:
            hi = mid
        else:
            lo, best = mid, r
    fd = np.linspace(0.0, 0.5 * sample_rate, 8 * grid)
    zd = np.exp(-2j * np.pi * fd / sample_rate)
    T = lag_response(fd) * np.polynomial.polynomial.polyval(zd, best)
    S = 1.0 - T
    bw = isotropic_bandwidth(fd[1:], np.abs(S[1:]), threshold)
    return SensitivityDesign(bandwidth_hz=0.0 if bw is None else float(bw),
                             band_hz=float(f[lo - 1]), taps=best, frequencies_hz=fd, S=S, T=T,
                             ms_peak=float(np.max(np.abs(S))),
                             mt_peak=float(np.max(np.abs(T / filter_response(fd)))))
