"""Per-sample Butterworth low-pass and filtered derivative (ROS-free).

The thesis (section 4.6, eqs 4.10-4.12) low-passes its acceleration estimate with a
2nd-order Butterworth filter at 20 Hz (1 kHz sampling). The low-pass is the workstation's one
Butterworth, :class:`haptic_common.filters.ButterworthLowPass` (scipy-designed, second-order
sections, per-sample state; the name here is the same object); :class:`FilteredDerivative` runs
it on a backward difference, on scalars or on vectors (one filter per element).

Usage::

    acc = FilteredDerivative(sample_rate=1000.0, cutoff_hz=20.0, order=2)
    for dq in velocity_samples:            # [rad/s]
        ddq_hat = acc.update(dq)           # low-passed backward difference [rad/s^2]
"""

from __future__ import annotations

import numpy as np

from haptic_common.filters import ButterworthLowPass, FilterConfigError

__all__ = ['HapticControllerError', 'EstimatorError', 'FilteredDerivative']


class HapticControllerError(ValueError):
    """Base of the errors of the haptic_controllers package (bad parameters or inputs)."""


class EstimatorError(HapticControllerError):
    """A filter was given a design it cannot have (cutoff at or above Nyquist, bad order)."""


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
        if isinstance(order, bool) or int(order) != order or not 1 <= order:
            raise EstimatorError(f'order must be an integer in [1, 8], got {order}')
        try:
            self.lowpass = ButterworthLowPass(order, cutoff_hz, sample_rate, n_channels=None)
        except FilterConfigError as exc:
            raise EstimatorError(str(exc)) from exc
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
