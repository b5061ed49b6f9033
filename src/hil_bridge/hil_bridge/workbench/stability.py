"""Classification of one contact run: stable, limit cycle or unstable (ROS-free).

A run of a wall (or any contact) is classified from the oscillation of one signal about its
equilibrium, usually the penetration along the wall normal, by the fitted **growth rate of its
envelope** (Bouri 2024: a wall "feels unstable" when it trembles; near the boundary of the
sampled-data loop the trembling grows or decays slowly, since the device's own damping is small
next to its mass, so neither the first peaks nor a doubling within the run decide it):

1. ``y = signal - equilibrium`` over the analysed window (after ``settle_s``), the equilibrium
   being the mean of the quarter of the window that oscillates least;
2. the envelope ``A``: the largest ``|y|`` of each half cycle (between sign changes), the first
   and last half cycle dropped (cut by the window);
3. ``sigma`` = least-squares slope of ``ln A`` over time [1/s], on the peaks above twice the
   noise floor (below it the oscillation has settled into the sensor's quantization);
4. oscillation frequency: the peak of the spectrum of ``y`` (Hann window) [Hz];
5. class:
   - ``unstable``: non-finite values, a saturated actuator (``saturation_samples > 0``), an
     amplitude beyond ``divergence_amplitude``, or ``sigma > growth_tolerance`` while the
     contact is kept; when contact is lost during the growth (a one-sided wall lets the tool
     leave it) the late envelope decides: growing still: unstable, flat: limit cycle;
   - ``stable``: ``sigma < -growth_tolerance``, or the envelope at the end of the run below the
     noise floor;
   - ``limit_cycle``: otherwise (constant amplitude above the floor).

Run length: a growth rate ``sigma`` changes the amplitude by ``exp(sigma T_run)``; with the
envelope's relative scatter ``e`` (a few percent) ``sigma`` is resolved to about
``e / T_run`` and needs at least :data:`MIN_CYCLES` oscillation periods in the window. With the
default tolerance 0.2 1/s a run must be long enough for ``exp(0.2 T_run) - 1`` to stand out
of that scatter: 1.5 s (a 35 % amplitude change) in the maps (docs/stability_maps.md).

Usage::

    from hil_bridge.workbench.stability import classify_run
    c = classify_run(t, penetration, saturation_samples=3)
    c.label, c.growth_rate, c.frequency_hz
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from hil_bridge.workbench.errors import WorkbenchError

__all__ = [
    'CLASSES',
    'Classification',
    'StabilityError',
    'classify_recording',
    'classify_run',
    'envelope_growth_rate',
    'peak_envelope',
    'penetration',
    'saturation_samples_of',
]

CLASSES = ('stable', 'limit_cycle', 'unstable')
# Envelope growth rates within +- this are "constant amplitude" [1/s].
GROWTH_TOLERANCE = 0.2
# Noise floor of the oscillation amplitude [m]: about the tool-point step of the thesis'
# resolvers (614400 counts/rev at 0.22 m: 2.3 um) times two.
NOISE_FLOOR_M = 5e-6
# Amplitude beyond which a run has diverged whatever its envelope [m].
DIVERGENCE_AMPLITUDE_M = 0.05
# Fewest oscillation periods in the window for a growth rate to be trusted.
MIN_CYCLES = 3
# Fewest periods in contact before the contact is lost for the growth to be fitted on them
# alone (three half-cycle peaks).
MIN_CONTACT_CYCLES = 1.5
# Fraction of the window at its end whose envelope decides a run that lost contact.
LATE_FRACTION = 0.4


class StabilityError(WorkbenchError):
    """Arrays that cannot be classified (lengths, too few samples, non-uniform time)."""


@dataclass
class Classification:
    """Class of one run and the figures it was decided from.

    Attributes:
        label: one of :data:`CLASSES`.
        growth_rate: fitted growth rate of the envelope ``sigma`` [1/s] (NaN: no fit).
        late_growth_rate: the same over the last :data:`LATE_FRACTION` of the window [1/s].
        frequency_hz: oscillation frequency [Hz] (0: none).
        amplitude_start, amplitude_end: envelope at the start and end of the fitted window.
        peak_amplitude: largest envelope value [same unit as the signal].
        saturation_samples: samples with a saturated actuator.
        contact_lost_samples: samples out of contact (signal below 0 when ``contact_level`` is
            given).
        reason: why the class was chosen.
        cycles: oscillation periods in the window.
    """

    label: str
    growth_rate: float
    late_growth_rate: float
    frequency_hz: float
    amplitude_start: float
    amplitude_end: float
    peak_amplitude: float
    saturation_samples: int
    contact_lost_samples: int
    reason: str
    cycles: float

    def as_dict(self) -> dict:
        """Plain dict (JSON)."""
        return {k: (float(v) if isinstance(v, (float, np.floating)) else v)
                for k, v in asdict(self).items()}


def _fit_slope(t: np.ndarray, log_a: np.ndarray) -> float:
    if len(t) < 3 or np.ptp(t) <= 0.0:
        return float('nan')
    slope, _ = np.polyfit(t, log_a, 1)
    return float(slope)


def peak_envelope(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Envelope of a zero-mean oscillation: the largest ``|y|`` of each half cycle.

    Half cycles are the stretches between sign changes of ``y``; the first and the last (cut by
    the window) are dropped. Returns the times of those peaks [s] and their amplitudes.
    """
    sign = np.signbit(y)
    cuts = np.flatnonzero(sign[1:] != sign[:-1]) + 1
    if len(cuts) < 2:
        return np.zeros(0), np.zeros(0)
    ts, amps = [], []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        seg = np.abs(y[a:b])
        i = int(np.argmax(seg))
        ts.append(t[a + i])
        amps.append(seg[i])
    return np.asarray(ts), np.asarray(amps)


def envelope_growth_rate(
    t: np.ndarray, y: np.ndarray, noise_floor: float = NOISE_FLOOR_M
) -> tuple[float, np.ndarray, np.ndarray]:
    """Growth rate ``sigma`` [1/s] of the peak envelope of a zero-mean oscillation ``y``.

    Returns ``(sigma, t_peaks, amplitudes)``; ``sigma`` is the least-squares slope of the log of
    the half-cycle peaks above twice ``noise_floor`` (NaN when fewer than 3 are).
    """
    te, ae = peak_envelope(t, y)
    keep = ae > 2.0 * noise_floor
    if np.sum(keep) < 3:
        return float('nan'), te, ae
    # Positive and negative peaks fitted apart and averaged: an error of the equilibrium shifts
    # their logs in opposite directions, which cancels to first order.
    positive = np.zeros(len(te), dtype=bool)
    if len(te):
        i0 = int(np.searchsorted(t, te[0]))
        positive[0::2] = y[min(i0, len(y) - 1)] > 0
        positive[1::2] = not positive[0]
    slopes = [_fit_slope(te[keep & m], np.log(ae[keep & m])) for m in (positive, ~positive)
              if np.sum(keep & m) >= 3]
    if not slopes:
        return _fit_slope(te[keep], np.log(ae[keep])), te, ae
    return float(np.mean(slopes)), te, ae


def classify_run(
    t: Sequence[float],
    signal: Sequence[float],
    saturation_samples: int = 0,
    settle_s: float = 0.0,
    noise_floor: float = NOISE_FLOOR_M,
    growth_tolerance: float = GROWTH_TOLERANCE,
    divergence_amplitude: float = DIVERGENCE_AMPLITUDE_M,
    contact_level: float | None = None,
) -> Classification:
    """Classify one run from a signal oscillating about an equilibrium (module docstring).

    Args:
        t: sample times [s], uniform.
        signal: e.g. the penetration along the wall normal [m] (signed: negative outside).
        saturation_samples: samples with an actuator at its limit.
        settle_s: time left out at the start [s].
        noise_floor: amplitude below which the run has settled [unit of ``signal``].
        growth_tolerance: growth rates within +- this are constant amplitude [1/s].
        divergence_amplitude: an amplitude beyond it is divergence [unit of ``signal``].
        contact_level: if given, samples with ``signal < contact_level`` are out of contact.

    Raises:
        StabilityError: arrays of different lengths, fewer than 16 samples in the window, or
            non-increasing times.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    x = np.asarray(signal, dtype=float).reshape(-1)
    if t.shape != x.shape:
        raise StabilityError(f't and signal must have the same length, got {t.size}, {x.size}')
    if t.size > 1 and np.any(np.diff(t) <= 0.0):
        raise StabilityError('t must be strictly increasing')
    sat = int(saturation_samples)
    if not np.all(np.isfinite(x)):
        return Classification('unstable', float('nan'), float('nan'), 0.0, float('nan'),
                              float('nan'), float('inf'), sat, 0, 'non-finite signal', 0.0)
    window = t >= t[0] + settle_s if t.size else t.astype(bool)
    tw, xw = t[window], x[window]
    if tw.size < 16:
        raise StabilityError(f'need at least 16 samples after settle_s, got {tw.size}')
    lost = int(np.sum(xw < contact_level)) if contact_level is not None else 0
    # Equilibrium: the mean of the quarter of the window that oscillates least (the end of a
    # decaying run, the start of a growing one).
    quarters = np.array_split(xw, 4)
    n_q = len(quarters[-1])
    center = float(np.mean(min(quarters, key=lambda q: float(np.std(q)))))
    y = xw - center
    dt = float(np.median(np.diff(tw)))
    spec = np.abs(np.fft.rfft(y * np.hanning(len(y))))
    freqs = np.fft.rfftfreq(len(y), dt)
    freq = float(freqs[1 + int(np.argmax(spec[1:]))]) if len(spec) > 1 else 0.0
    cycles = freq * float(tw[-1] - tw[0])
    # The growth is fitted over the stretch in contact (a one-sided wall the tool leaves is no
    # longer the linear loop); the late envelope tells a bounce limit cycle from divergence.
    first_loss = np.argmax(xw < contact_level) if lost else len(xw)
    fit_end = (first_loss if first_loss >= 16 and first_loss * dt * freq >= MIN_CONTACT_CYCLES
               else len(xw))
    sigma, te, ae = envelope_growth_rate(tw[:fit_end], y[:fit_end], noise_floor)
    _, te_all, ae_all = envelope_growth_rate(tw, y, noise_floor)
    if te_all.size:
        late = te_all >= te_all[0] + (1.0 - LATE_FRACTION) * (te_all[-1] - te_all[0])
    else:
        late = np.zeros(0, dtype=bool)
    keep = late & (ae_all > 2.0 * noise_floor)
    late_sigma = _fit_slope(te_all[keep], np.log(ae_all[keep])) if np.sum(keep) >= 3 else float(
        'nan')
    a_start = float(ae[0]) if ae.size else 0.0
    a_end = float(ae_all[-1]) if ae_all.size else float(np.max(np.abs(y[-n_q:])))
    peak = float(np.max(ae_all)) if ae_all.size else float(np.max(np.abs(y)))

    def result(label: str, reason: str) -> Classification:
        return Classification(label, sigma, late_sigma, freq, a_start, a_end, peak, sat, lost,
                              reason, cycles)

    if sat > 0:
        return result('unstable', f'{sat} saturated samples')
    if peak > divergence_amplitude or np.max(np.abs(y)) > divergence_amplitude:
        return result('unstable', f'amplitude {peak:.3g} beyond {divergence_amplitude:g}')
    if a_end < noise_floor:
        return result('stable', f'amplitude at the end {a_end:.2g} below the floor '
                      f'{noise_floor:g}')
    if np.isnan(sigma):
        # Fewer than 3 half-cycle peaks above the floor: no oscillation to speak of.
        return result('stable', f'no oscillation: {ae.size} half-cycle peaks in the window')
    if sigma > growth_tolerance:
        if lost and not np.isnan(late_sigma) and abs(late_sigma) <= growth_tolerance:
            return result('limit_cycle', f'grew at {sigma:.3g} 1/s until contact was lost, '
                          f'then constant ({late_sigma:.3g} 1/s)')
        return result('unstable', f'envelope grows at {sigma:.3g} 1/s')
    if sigma < -growth_tolerance:
        return result('stable', f'envelope decays at {sigma:.3g} 1/s')
    return result('limit_cycle', f'envelope constant ({sigma:.3g} 1/s, amplitude {a_end:.3g})')


def penetration(
    tool_position: np.ndarray, wall_position: Sequence[float], wall_normal: Sequence[float]
) -> np.ndarray:
    """Signed penetration ``(p_w - x) . n`` of tool positions (rows x, y) [m]; < 0 outside.

    The virtual wall's ``d = max(0, (p_w - x) . n)`` without the clipping (virtual_env Wall).
    """
    n = np.asarray(wall_normal, dtype=float)
    n = n / np.linalg.norm(n)
    x = np.asarray(tool_position, dtype=float)[:, :2]
    return (np.asarray(wall_position, dtype=float)[None, :] - x) @ n


def classify_recording(
    rec, wall_position: Sequence[float], wall_normal: Sequence[float],
    torque_limits: Sequence[float] | None = None, settle_s: float = 0.0, **kwargs
) -> Classification:
    """Classify a recorded wall run (:func:`hil_bridge.workbench.analysis.load_bag` result).

    Penetration from ``/device/ground_truth`` (tool position) when recorded, else from the
    resolver angles of ``/joint_states`` through the arm's forward kinematics; saturation: samples
    where the motor torque of ``/joint_states`` is at its limit (within one D/A step); the limits
    are the motors' (the URDF's) when None.
    """
    from haptic_device_sim.arm import ArmModel, urdf_torque_limits

    if torque_limits is None:
        torque_limits = urdf_torque_limits()
    joints = rec['/joint_states']
    if rec.counts.get('/device/ground_truth'):
        truth = rec['/device/ground_truth']
        t, x = truth['t'], np.asarray(truth['tool_position'], float)
    else:
        arm = ArmModel()
        t = joints['t']
        x = np.array([arm.forward_kinematics(q) for q in np.asarray(joints['position'], float)])
    sat = saturation_samples_of(np.asarray(joints['effort'], float), torque_limits)
    return classify_run(t, penetration(x, wall_position, wall_normal), saturation_samples=sat,
                        settle_s=settle_s, contact_level=0.0, **kwargs)


# One D/A step of a 12-bit converter over +- limit, relative to the limit.
DAC_STEP_FRACTION = 2.0 / 4096


def saturation_samples_of(effort: np.ndarray, torque_limits: Sequence[float]) -> int:
    """Samples where any motor torque is within one D/A step of its limit."""
    lim = np.asarray(torque_limits, dtype=float)
    e = np.asarray(effort, dtype=float).reshape(len(effort), -1)[:, :len(lim)]
    return int(np.sum(np.any(np.abs(e) >= lim * (1.0 - 1.5 * DAC_STEP_FRACTION), axis=1)))
