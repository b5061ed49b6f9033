"""Periodic excitation signals shared by identification and the nodes that inject them (numpy).

The multisine of Lee et al. 2004, eq 9: ``r(t) = sum_k b_k sin(w_k t + alpha_k)`` with the
frequencies integer multiples of ``2 pi / tau`` (DFT bins of one period of ``N`` samples, so
that a whole number of periods has no leakage), random phases ``alpha_k`` uniform in
``[0, 2 pi)`` and an amplitude ``b_k`` per frequency. One generator for the identification core
(``haptic_controllers.identification.multisine``) and for the virtual environment's ``multisine``
model, so that the signal injected in the running graph is the one the ROS-free route uses.

Usage::

    phases = random_phases(len(bins), seed=1)
    r = multisine_period(bins, 2000, 1000.0, amplitudes, phases)   # one period, shape (2000,)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ['random_phases', 'multisine_period', 'rising_amplitudes']


def random_phases(n: int, seed: int) -> np.ndarray:
    """``n`` phases uniform in ``[0, 2 pi)`` [rad] from ``numpy.random.default_rng(seed)``."""
    return np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, int(n))


def multisine_period(freq_bins: Sequence[int], period_samples: int, sample_rate: float,
                     amplitudes: np.ndarray, phases: np.ndarray) -> np.ndarray:
    """One period of ``sum_k b_k sin(2 pi (bin_k / tau) t + alpha_k)`` at ``t = n / f_s``.

    Args:
        freq_bins: DFT bins of the excited frequencies (``f_k = bin_k f_s / N``).
        period_samples: samples per period ``N``.
        sample_rate: ``f_s`` [Hz].
        amplitudes: ``b_k``, one per bin [signal units].
        phases: ``alpha_k``, one per bin [rad].

    Returns:
        Shape (N,).
    """
    n = int(period_samples)
    t = np.arange(n) / float(sample_rate)
    w = 2.0 * np.pi * (np.asarray(freq_bins) / (n / float(sample_rate)))
    b = np.asarray(amplitudes, dtype=float)
    a = np.asarray(phases, dtype=float)
    return np.sum(b[:, None] * np.sin(w[:, None] * t + a[:, None]), axis=0)


def rising_amplitudes(frequencies_hz: np.ndarray, amplitude: float, corner_hz: float
                      ) -> np.ndarray:
    """``amplitude sqrt(1 + (f / corner)^2)`` per frequency; flat when ``corner_hz`` is 0.

    A force multisine on a mass-dominated load moves it as ``1 / w^2``: amplitudes that rise
    above ``corner_hz`` keep the high lines' motion measurable.
    """
    f = np.asarray(frequencies_hz, dtype=float)
    if corner_hz <= 0.0:
        return np.full(f.shape, float(amplitude))
    return float(amplitude) * np.sqrt(1.0 + (f / float(corner_hz)) ** 2)
