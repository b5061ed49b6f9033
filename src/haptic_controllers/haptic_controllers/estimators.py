"""Per-sample Butterworth low-pass and filtered derivative (ROS-free).

The thesis (section 4.6, eqs 4.10-4.12) low-passes its acceleration estimate with a
2nd-order Butterworth filter at 20 Hz (1 kHz sampling). These classes design the filter with
``scipy.signal.butter`` and run it one sample at a time (second-order sections, transposed direct
form II), on scalars or on vectors (one filter per element), keeping their state between calls.

Usage::

    acc = FilteredDerivative(sample_rate=1000.0, cutoff_hz=20.0, order=2)
    for dq in velocity_samples:            # [rad/s]
        ddq_hat = acc.update(dq)           # low-passed backward difference [rad/s^2]
"""

from __future__ import annotations

import numpy as np
from scipy import signal

__all__ = ['HapticControllerError', 'EstimatorError', 'ButterworthLowPass', 'FilteredDerivative']


class HapticControllerError(ValueError):
    """Base of the errors of the haptic_controllers package (bad parameters or inputs)."""


class EstimatorError(HapticControllerError):
    """A filter was given a design it cannot have (cutoff at or above Nyquist, bad order)."""


# Lowest cut-off accepted, as a fraction of the sample rate: far lower ones make the steady-state
# solve of the design singular (scipy.signal.sosfilt_zi: LinAlgError at 1e-9 and below).
MIN_CUTOFF_RATIO = 1e-4


def _validate(sample_rate: float, cutoff_hz: float, order: int) -> None:
    if not np.isfinite(sample_rate) or sample_rate <= 0.0:
        raise EstimatorError(f'sample_rate must be a positive number of Hz, got {sample_rate}')
    nyquist = 0.5 * sample_rate
    floor = MIN_CUTOFF_RATIO * sample_rate
    if not np.isfinite(cutoff_hz) or not floor <= cutoff_hz < nyquist:
        raise EstimatorError(
            f'cutoff_hz must lie in [{floor:g}, {nyquist:g}) Hz (below Nyquist at '
            f'{sample_rate:g} Hz; below 1e-4 sample_rate the design is numerically singular), '
            f'got {cutoff_hz}'
        )
    if int(order) != order or not 1 <= order <= 8:
        raise EstimatorError(f'order must be an integer in [1, 8], got {order}')


class ButterworthLowPass:
    """Butterworth low-pass ``H(z) = sum b_i z^-i / (1 + sum a_j z^-j)`` (thesis eqs 4.10-4.11).

    Designed by ``scipy.signal.butter(order, cutoff_hz, fs=sample_rate)`` as second-order
    sections. The first sample initialises the state at steady state for that input, so a
    constant input passes without a transient.

    Args:
        sample_rate: sampling frequency [Hz].
        cutoff_hz: -3 dB cut-off frequency [Hz], below the Nyquist frequency.
        order: filter order (1..8).
    """

    def __init__(self, sample_rate: float, cutoff_hz: float, order: int = 2) -> None:
        _validate(sample_rate, cutoff_hz, order)
        self.sample_rate = float(sample_rate)
        self.cutoff_hz = float(cutoff_hz)
        self.order = int(order)
        self.sos = signal.butter(self.order, self.cutoff_hz, fs=self.sample_rate, output='sos')
        # Steady-state state of each section for a unit step input, shape (n_sections, 2).
        self._zi_unit = signal.sosfilt_zi(self.sos)
        self._z: np.ndarray | None = None

    @property
    def ba(self) -> tuple[np.ndarray, np.ndarray]:
        """Transfer-function coefficients ``(b, a)`` with ``a[0] = 1`` (thesis Table 4.1)."""
        return signal.sos2tf(self.sos)

    def reset(self) -> None:
        """Forget the state; the next sample initialises it again."""
        self._z = None

    def update(self, x: float | np.ndarray) -> float | np.ndarray:
        """Filter one sample ``x`` (scalar or vector); returns the filtered sample, same shape."""
        xa = np.asarray(x, dtype=float)
        scalar = xa.ndim == 0
        v = xa.reshape(-1)
        if self._z is None or self._z.shape[2] != v.size:
            self._z = self._zi_unit[:, :, None] * v[None, None, :]
        z = self._z
        for i, (b0, b1, b2, _a0, a1, a2) in enumerate(self.sos):
            y = b0 * v + z[i, 0]
            z[i, 0] = b1 * v - a1 * y + z[i, 1]
            z[i, 1] = b2 * v - a2 * y
            v = y
        return float(v[0]) if scalar else v.reshape(xa.shape)


class FilteredDerivative:
    """Low-passed backward difference: ``y_k = H(z) (x_k - x_{k-1}) f_s`` (thesis 4.6).

    Used for the acceleration estimate from velocity samples (the DSP's velocity is itself a
    backward difference of the quantized resolver angle). The first sample gives 0.

    Args:
        sample_rate: sampling frequency [Hz].
        cutoff_hz: cut-off of the Butterworth low-pass [Hz], below Nyquist.
        order: order of the low-pass (1..8).
    """

    def __init__(self, sample_rate: float, cutoff_hz: float, order: int = 2) -> None:
        self.lowpass = ButterworthLowPass(sample_rate, cutoff_hz, order)
        self.sample_rate = self.lowpass.sample_rate
        self._previous: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the previous sample and the filter state."""
        self._previous = None
        self.lowpass.reset()

    def update(self, x: float | np.ndarray) -> float | np.ndarray:
        """Add sample ``x``; returns the filtered derivative [unit of x per s], same shape."""
        xa = np.array(x, dtype=float)
        if self._previous is None or self._previous.shape != xa.shape:
            diff = np.zeros_like(xa)
        else:
            diff = (xa - self._previous) * self.sample_rate
        self._previous = xa
        return self.lowpass.update(diff if xa.ndim else float(diff))
