"""The Butterworth low-pass every node runs one sample at a time (ROS-free: numpy, scipy).

Wen, thesis, section 4.6, eqs 4.10-4.12: ``H(z) = sum(b_i z^-i) / (1 + sum(a_j z^-j))``; the
2nd-order filter with a 20 Hz cut-off has the coefficients of Tables 4.1 (1 kHz) and 5.4 (1000,
800, 500, 200 Hz), which are what ``scipy.signal.butter`` (as Matlab's ``butter``) gives for the
digital cut-off ``cutoff_hz / (sample_rate / 2)``. The force sensor filters its force with it, the
impedance controller its acceleration estimate, the admittance controller its hand force.

The filter is designed by ``scipy.signal.butter(..., output='sos')`` and runs in second-order
sections, each in transposed direct form II, on a vector of channels; its output equals
``scipy.signal.sosfilt`` (and ``lfilter`` on the same transfer function) sample by sample. The
state starts at the steady state of the first input (``sosfilt_zi``), so a constant input passes
without a transient; on a change of order, cut-off or sample rate it restarts at the steady state
of the new filter for the last output, so the output does not jump.

Usage::

    lp = ButterworthLowPass(order=2, cutoff_hz=20.0, sample_rate=1000.0, n_channels=2)
    y = lp.update(x)            # x, y: one sample per channel
    lp.set_params(cutoff_hz=10.0)
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal

__all__ = [
    'FilterConfigError',
    'ButterworthLowPass',
    'butterworth_sos',
    'design_butterworth',
    'sos_to_ba',
    'validate_filter_params',
    'MAX_FILTER_ORDER',
    'MIN_CUTOFF_RATIO',
]

# Highest order accepted (a 20 Hz cut-off at 1 kHz and beyond it has no use on the device).
MAX_FILTER_ORDER = 8

# Lowest cut-off accepted, as a fraction of the sample rate: far lower ones make the design's
# steady-state solve singular (scipy.signal.sosfilt_zi / lfilter_zi: LinAlgError at 1e-9).
MIN_CUTOFF_RATIO = 1e-4


class FilterConfigError(ValueError):
    """A filter order, cut-off frequency, sample rate or channel count that cannot be realised."""


def validate_filter_params(order: int, cutoff_hz: float, sample_rate: float) -> None:
    """Raise :class:`FilterConfigError` saying what is allowed when the parameters are invalid.

    Args:
        order: filter order [-], 0 (no filtering) to :data:`MAX_FILTER_ORDER`.
        cutoff_hz: -3 dB cut-off frequency [Hz], from ``MIN_CUTOFF_RATIO * sample_rate`` to
            below the Nyquist frequency.
        sample_rate: sampling frequency [Hz], > 0.
    """
    if isinstance(order, bool) or not isinstance(order, (int, float, np.integer, np.floating)) \
            or int(order) != order:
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


def butterworth_sos(order: int, cutoff_hz: float, sample_rate: float) -> np.ndarray:
    """Second-order sections ``[b0 b1 b2 1 a1 a2]`` of the digital Butterworth low-pass.

    ``scipy.signal.butter(order, cutoff_hz, fs=sample_rate, output='sos')``; order 0 gives no
    section (the identity).

    Raises:
        FilterConfigError: the parameters are invalid (see :func:`validate_filter_params`).
    """
    validate_filter_params(order, cutoff_hz, sample_rate)
    if int(order) == 0:
        return np.zeros((0, 6))
    sos = signal.butter(int(order), float(cutoff_hz), btype='low', fs=float(sample_rate),
                        output='sos')
    return np.asarray(sos, dtype=float)


def sos_to_ba(sos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Transfer-function coefficients ``(b, a)`` of a cascade; no section gives ``[1], [1]``."""
    if not len(sos):
        return np.ones(1), np.ones(1)
    b, a = signal.sos2tf(sos)
    return np.asarray(b, dtype=float), np.asarray(a, dtype=float)


def design_butterworth(
    order: int, cutoff_hz: float, sample_rate: float
) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients ``(b, a)`` of the digital Butterworth low-pass, ``a[0] = 1`` (eq 4.12).

    Args:
        order: filter order [-] (0 gives the identity ``b = [1], a = [1]``).
        cutoff_hz: cut-off frequency [Hz].
        sample_rate: sampling frequency [Hz].

    Returns:
        ``b`` (numerator, ``b(1)..b(order+1)`` of the thesis) and ``a`` (denominator).
    """
    return sos_to_ba(butterworth_sos(order, cutoff_hz, sample_rate))


class ButterworthLowPass:
    """Multi-channel Butterworth low-pass, one sample per :meth:`update` (thesis eq 4.12).

    Args:
        order: filter order [-], 0 = pass-through (default 2, as in the thesis).
        cutoff_hz: cut-off frequency [Hz] (default 20, as in the thesis).
        sample_rate: sampling frequency [Hz].
        n_channels: number of channels filtered in parallel; a scalar input is broadcast to
            them and the output is always a vector. None: the channels follow the input's shape
            (set by the first sample after a reset), a scalar input gives a float.

    Raises:
        FilterConfigError: invalid design or channel count.
    """

    def __init__(
        self,
        order: int = 2,
        cutoff_hz: float = 20.0,
        sample_rate: float = 1000.0,
        n_channels: int | None = 1,
    ) -> None:
        if n_channels is not None and (
            isinstance(n_channels, bool) or int(n_channels) != n_channels or n_channels < 1
        ):
            raise FilterConfigError(
                f'n_channels must be an integer >= 1 or None, got {n_channels}'
            )
        self.n_channels = None if n_channels is None else int(n_channels)
        self.order = int(order)
        self.cutoff_hz = float(cutoff_hz)
        self.sample_rate = float(sample_rate)
        self._design(butterworth_sos(order, cutoff_hz, sample_rate))
        # Section states in Python floats: per section, per channel ``[z0, z1]`` (the ``zi`` of
        # sosfilt); None until the first sample. :attr:`_z` gives them as an ndarray.
        self._zc: list[list[list[float]]] | None = None
        # The last output per channel, as floats.
        self._y_last: list[float] | None = None

    def _design(self, sos: np.ndarray) -> None:
        self.sos = sos
        self._zi_unit = signal.sosfilt_zi(sos) if len(sos) else np.zeros((0, 2))
        # The coefficients (b0, b1, b2, a1, a2) of each section, and each section's unit steady
        # state (z0, z1), as Python floats: a sample is stepped in floats (a 2-vector through
        # numpy's scalar machinery cost about five times as much), the same IEEE operations in
        # the same order as the ndarray form (:meth:`_step`), so the same bits.
        self._sections = tuple(
            (float(b0), float(b1), float(b2), float(a1), float(a2))
            for b0, b1, b2, _a0, a1, a2 in sos.tolist())
        self._zi_floats = tuple((float(z0), float(z1)) for z0, z1 in self._zi_unit.tolist())

    def _steady(self, level: list[float]) -> list[list[list[float]]]:
        """Section states at the steady state of the input ``level`` (``sosfilt_zi * level``)."""
        return [[[z0 * x, z1 * x] for x in level] for z0, z1 in self._zi_floats]

    @property
    def _z(self) -> np.ndarray | None:
        """The section states as an ndarray ``(n_sections, 2, channels)`` (a copy), or None."""
        if self._zc is None:
            return None
        z = np.empty((len(self._zc), 2, len(self._y_last)))
        for i, section in enumerate(self._zc):
            for c, (z0, z1) in enumerate(section):
                z[i, 0, c] = z0
                z[i, 1, c] = z1
        return z

    # -- the design ----------------------------------------------------------------------------

    @property
    def ba(self) -> tuple[np.ndarray, np.ndarray]:
        """Transfer-function coefficients ``(b, a)``, ``a[0] = 1`` (thesis eq 4.12, Table 4.1)."""
        return sos_to_ba(self.sos)

    @property
    def b(self) -> np.ndarray:
        """Numerator ``b(1)..b(order+1)`` of the thesis (eq 4.12)."""
        return self.ba[0]

    @property
    def a(self) -> np.ndarray:
        """Denominator of the thesis (eq 4.12): ``1``, then ``a(2)..a(order+1)``."""
        return self.ba[1]

    # -- the state -----------------------------------------------------------------------------

    def _channels(self, x) -> np.ndarray:
        xa = np.asarray(x, dtype=float)
        if self.n_channels is None or xa.shape == (self.n_channels,):
            return xa.reshape(-1)
        return np.broadcast_to(xa, (self.n_channels,)).reshape(-1)

    @property
    def state(self) -> np.ndarray:
        """The state as ``scipy.signal.lfilter``'s ``zi`` on :attr:`ba`: ``(order, channels)``.

        Computed from the sections' free response: with zero input the cascade outputs
        ``y_k``, and the transfer-function state is ``z_k = sum_{j <= k} a_j y_{k-j}``.
        """
        channels = self.n_channels or (0 if self._z is None else self._z.shape[2])
        if self._z is None or self.order == 0:
            return np.zeros((self.order, channels))
        z = self._z.copy()
        free = np.empty((self.order, z.shape[2]))
        for k in range(self.order):
            free[k] = self._step(z, np.zeros(z.shape[2]))
        a = self.a
        return np.array([sum(a[j] * free[k - j] for j in range(k + 1)) for k in range(self.order)])

    def reset(self, x0: np.ndarray | float | None = None) -> None:
        """Forget the past: steady state at the input ``x0``; None: the next sample sets it."""
        if x0 is None:
            self._zc = None
            self._y_last = None
            return
        level = self._channels(x0).tolist()
        self._zc = self._steady(level)
        self._y_last = level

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
        order = self.order if order is None else order
        cutoff_hz = self.cutoff_hz if cutoff_hz is None else float(cutoff_hz)
        sample_rate = self.sample_rate if sample_rate is None else float(sample_rate)
        sos = butterworth_sos(order, cutoff_hz, sample_rate)
        self.order, self.cutoff_hz, self.sample_rate = int(order), cutoff_hz, sample_rate
        self._design(sos)
        self.reset(self._y_last)

    def take_state(self, other: ButterworthLowPass) -> None:
        """Continue from ``other``'s state.

        Its section states when the order is the same, else the steady state of this filter for
        ``other``'s last output.
        """
        if other._zc is not None and self.order == other.order:
            self._zc = [[list(zc) for zc in section] for section in other._zc]
            self._y_last = None if other._y_last is None else list(other._y_last)
        else:
            self.reset(other._y_last)

    # -- one sample ----------------------------------------------------------------------------

    def _step(self, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        """One sample through the sections on ndarrays (``z`` changed in place).

        The general form, used for the free response of :attr:`state`; :meth:`_step_floats` is
        the same arithmetic in Python floats (bit-identical, tested), used per sample.
        """
        for i, (b0, b1, b2, _a0, a1, a2) in enumerate(self.sos):
            y = b0 * v + z[i, 0]
            z[i, 0] = b1 * v - a1 * y + z[i, 1]
            z[i, 1] = b2 * v - a2 * y
            v = y
        return v

    def _step_floats(self, v: list[float]) -> list[float]:
        """One sample per channel through the sections, in transposed direct form II."""
        for (b0, b1, b2, a1, a2), section in zip(self._sections, self._zc, strict=True):
            out = []
            for x, zc in zip(v, section, strict=True):
                y = b0 * x + zc[0]
                zc[0] = b1 * x - a1 * y + zc[1]
                zc[1] = b2 * x - a2 * y
                out.append(y)
            v = out
        return v

    def update(self, x: np.ndarray | list[float] | float) -> np.ndarray | float:
        """Filter one sample per channel and return the outputs (same units as ``x``)."""
        xa = np.asarray(x, dtype=float)
        v = (xa.tolist() if xa.shape == (self.n_channels,) else self._channels(xa).tolist())
        if self._zc is None or (self._zc and len(self._zc[0]) != len(v)):
            self._zc = self._steady(v)
        y = self._step_floats(v) if self.order else v
        self._y_last = y
        if self.n_channels is None:
            if xa.ndim == 0:
                return y[0]
            return np.array(y).reshape(xa.shape)
        return np.array(y)
