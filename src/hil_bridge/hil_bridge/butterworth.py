"""Butterworth low-pass filter run one sample at a time (ROS-free).

Wen's thesis, section 4.6, eqs 4.10-4.12: ``H(z) = sum(b_i z^-i) / (1 + sum(a_j z^-j))``, i.e.
``y(n) = sum_i b(i) x(n - i) - sum_j a(j) y(n - j)``; the coefficients of the 2nd-order filter
with a 20 Hz cut-off are those of Tables 4.1 (1 kHz) and 5.4 (1000, 800, 500, 200 Hz), which are
what ``scipy.signal.butter`` (as Matlab's ``butter``) gives for the digital cut-off
``cutoff_hz / (sample_rate / 2)``.

The filter runs in transposed direct form II on a vector of channels, with the state of
``scipy.signal.lfilter`` (``zi``), so its output equals ``lfilter(b, a, x, zi=...)`` sample by
sample. On a change of order, cut-off or sample rate the state is re-initialised at the steady
state of the new filter for the last output, so the output does not jump.

Usage::

    lp = ButterworthLowPass(order=2, cutoff_hz=20.0, sample_rate=1000.0, n_channels=2)
    y = lp.update(x)            # x, y: one sample per channel
    lp.set_params(cutoff_hz=10.0)
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import butter, lfilter_zi

__all__ = [
    'SignalLayerError',
    'FilterConfigError',
    'ButterworthLowPass',
    'design_butterworth',
    'validate_filter_params',
    'MAX_FILTER_ORDER',
]

# Highest order accepted: beyond it the transfer-function form loses precision at low cut-offs.
MAX_FILTER_ORDER = 8


class SignalLayerError(ValueError):
    """Base of the errors of the signal layer: filter, calibration, torque guard, UDP frames."""


class FilterConfigError(SignalLayerError):
    """A filter order, cut-off frequency or sample rate that cannot be realised."""


# Lowest cut-off accepted, as a fraction of the sample rate: far lower ones make the design's
# steady-state solve singular (scipy.signal.lfilter_zi / sosfilt_zi: LinAlgError at 1e-9).
MIN_CUTOFF_RATIO = 1e-4


def validate_filter_params(order: int, cutoff_hz: float, sample_rate: float) -> None:
    """Raise :class:`FilterConfigError` saying what is allowed when the parameters are invalid.

    Args:
        order: filter order [-], 0 (no filtering) to :data:`MAX_FILTER_ORDER`.
        cutoff_hz: -3 dB cut-off frequency [Hz], strictly between 0 and the Nyquist frequency.
        sample_rate: sampling frequency [Hz], > 0.
    """
    if isinstance(order, bool) or int(order) != order:
        raise FilterConfigError(f'filter_order must be an integer, got {order!r}')
    if order < 0 or order > MAX_FILTER_ORDER:
        raise FilterConfigError(
            f'filter_order must be 0 (off) to {MAX_FILTER_ORDER}, got {order}'
        )
    if not math.isfinite(sample_rate) or sample_rate <= 0.0:
        raise FilterConfigError(f'sample_rate must be a finite value > 0 Hz, got {sample_rate}')
    nyquist = sample_rate / 2.0
    floor = MIN_CUTOFF_RATIO * sample_rate
    if not math.isfinite(cutoff_hz) or cutoff_hz < floor or cutoff_hz >= nyquist:
        raise FilterConfigError(
            f'cutoff_hz must be >= {floor:g} Hz (1e-4 sample_rate: below it the design is '
            f'numerically singular) and below the Nyquist frequency sample_rate/2 = '
            f'{nyquist:g} Hz, got {cutoff_hz:g} Hz'
        )


def design_butterworth(
    order: int, cutoff_hz: float, sample_rate: float
) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients ``(b, a)`` of the digital Butterworth low-pass, ``a[0] = 1`` (eq 4.10).

    Args:
        order: filter order [-] (0 gives the identity ``b = [1], a = [1]``).
        cutoff_hz: cut-off frequency [Hz].
        sample_rate: sampling frequency [Hz].

    Returns:
        ``b`` (numerator, ``b(1)..b(order+1)`` of the thesis) and ``a`` (denominator).
    """
    validate_filter_params(order, cutoff_hz, sample_rate)
    if order == 0:
        return np.ones(1), np.ones(1)
    b, a = butter(int(order), cutoff_hz, btype='low', fs=sample_rate)
    return np.asarray(b, dtype=float), np.asarray(a, dtype=float)


class ButterworthLowPass:
    """Multi-channel Butterworth low-pass, one sample per :meth:`update` (thesis eq 4.12).

    Args:
        order: filter order [-], 0 = pass-through (default 2, as in the thesis).
        cutoff_hz: cut-off frequency [Hz] (default 20, as in the thesis).
        sample_rate: sampling frequency [Hz].
        n_channels: number of channels filtered in parallel.
    """

    def __init__(
        self,
        order: int = 2,
        cutoff_hz: float = 20.0,
        sample_rate: float = 1000.0,
        n_channels: int = 1,
    ) -> None:
        if n_channels < 1:
            raise FilterConfigError(f'n_channels must be >= 1, got {n_channels}')
        self.n_channels = int(n_channels)
        self.order = int(order)
        self.cutoff_hz = float(cutoff_hz)
        self.sample_rate = float(sample_rate)
        self.b, self.a = design_butterworth(self.order, self.cutoff_hz, self.sample_rate)
        self._z = np.zeros((max(self.order, 0), self.n_channels))
        self._y_last: np.ndarray | None = None

    @property
    def state(self) -> np.ndarray:
        """Copy of the ``lfilter`` state, shape ``(order, n_channels)``."""
        return self._z.copy()

    def reset(self, x0: np.ndarray | float | None = None) -> None:
        """Forget the past: steady state at the input ``x0`` (zero state when None)."""
        if x0 is None:
            self._z = np.zeros((self.order, self.n_channels))
            self._y_last = None
            return
        x0 = np.broadcast_to(np.asarray(x0, dtype=float), (self.n_channels,)).copy()
        self._z = self._steady_state(x0)
        self._y_last = x0

    def _steady_state(self, level: np.ndarray) -> np.ndarray:
        if self.order == 0:
            return np.zeros((0, self.n_channels))
        zi = lfilter_zi(self.b, self.a)
        return np.outer(zi, level)

    def set_params(
        self,
        order: int | None = None,
        cutoff_hz: float | None = None,
        sample_rate: float | None = None,
    ) -> None:
        """Redesign the filter; the state restarts at steady state for the last output.

        Raises:
            FilterConfigError: the new combination is invalid (the filter is left unchanged).
        """
        order = self.order if order is None else int(order)
        cutoff_hz = self.cutoff_hz if cutoff_hz is None else float(cutoff_hz)
        sample_rate = self.sample_rate if sample_rate is None else float(sample_rate)
        b, a = design_butterworth(order, cutoff_hz, sample_rate)
        self.order, self.cutoff_hz, self.sample_rate = order, cutoff_hz, sample_rate
        self.b, self.a = b, a
        if self._y_last is None:
            self._z = np.zeros((self.order, self.n_channels))
        else:
            self._z = self._steady_state(self._y_last)

    def update(self, x: np.ndarray | list[float] | float) -> np.ndarray:
        """Filter one sample per channel and return the outputs (same units as ``x``)."""
        x = np.broadcast_to(np.asarray(x, dtype=float), (self.n_channels,))
        if self.order == 0:
            y = x.copy()
        else:
            z = self._z
            b, a = self.b, self.a
            y = b[0] * x + z[0]
            for i in range(self.order - 1):
                z[i] = b[i + 1] * x + z[i + 1] - a[i + 1] * y
            z[self.order - 1] = b[self.order] * x - a[self.order] * y
        self._y_last = y.copy()
        return y
