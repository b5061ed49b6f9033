"""Linear calibration of the strain-gauge force sensor, per channel (ROS-free).

Wen's thesis, section 5.2: in the elastic range each channel reads ``v = K F + v0`` (Table 5.1:
known weights 0-7 lb, mean of 500 readings each). The gain ``K`` [V/N] and offset ``v0`` [V] of
each channel are fitted by linear least squares, with the coefficient of determination ``R^2``;
the force is then ``F = (v - v0) / K``. Tare replaces the offsets by the mean of unloaded readings.

The thesis reports ``K = 0.0165`` V/lb (channel 1) and ``0.0183`` V/lb (channel 2). These are the
slopes between the zero-load and the full-load (7 lb) readings, truncated to four decimals as the
thesis truncates every coefficient it prints (Tables 4.1, 5.4): :func:`end_point_gain`. The
least-squares slopes of the same table are 0.01688 and 0.01789 V/lb (2.3 % apart from them).

Calibrations are stored as ROS 2 parameter files (``calibration.gain_v_per_n``,
``calibration.offset_v`` of the ``force_sensor`` node), so that a saved calibration can be loaded
by the node's ``calibration_file`` parameter or given to it with ``--params-file``.

Usage::

    cal = fit_calibration(known_force_n, mean_voltage_v, channel_names=['fx', 'fy'])
    f = cal.force(v)            # [N] per channel
    cal = cal.tared(unloaded_voltages)
    save_calibration(cal, 'force_sensor_calibration.yaml')
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import yaml

from hil_bridge.errors import SignalLayerError

__all__ = [
    'CalibrationError',
    'ChannelFit',
    'Calibration',
    'fit_channel',
    'fit_calibration',
    'end_point_gain',
    'save_calibration',
    'load_calibration',
    'validate_calibration',
    'NEWTON_PER_POUND',
    'THESIS_GAIN_V_PER_LB',
    'THESIS_ZERO_LOAD_V',
    'THESIS_GAIN_V_PER_N',
    'CALIBRATION_NODE_NAME',
]

# One pound-force [N] (exact by definition of the avoirdupois pound and standard gravity).
NEWTON_PER_POUND = 4.4482216152605
# Thesis section 5.2, summary of the calibration: K of channels 1 and 2 [V/lb].
THESIS_GAIN_V_PER_LB = (0.0165, 0.0183)
# Thesis Table 5.1 (a) and (b): mean voltage of channels 1 and 2 without load [V].
THESIS_ZERO_LOAD_V = (0.0903, 0.0902)
THESIS_GAIN_V_PER_N = tuple(k / NEWTON_PER_POUND for k in THESIS_GAIN_V_PER_LB)
# Smallest voltage change over the range of loads that counts as a response [V] (far below any A/D
# step): a flatter channel is not connected or not loaded.
MIN_RESPONSE_V = 1e-9
# Node whose parameters a calibration file sets.
CALIBRATION_NODE_NAME = 'force_sensor'


class CalibrationError(SignalLayerError):
    """A calibration that cannot be fitted, applied, saved or loaded."""


@dataclass(frozen=True)
class ChannelFit:
    """Result of the fit of one channel: ``v = gain_v_per_n * F + offset_v``."""

    gain_v_per_n: float
    offset_v: float
    r_squared: float


@dataclass(frozen=True)
class Calibration:
    """Gain [V/N] and offset [V] of every channel; ``F = (v - offset) / gain``."""

    gain_v_per_n: tuple[float, ...]
    offset_v: tuple[float, ...]
    channel_names: tuple[str, ...] = field(default=())
    r_squared: tuple[float, ...] = field(default=())

    def __post_init__(self) -> None:
        validate_calibration(self.gain_v_per_n, self.offset_v)
        if self.channel_names and len(self.channel_names) != len(self.gain_v_per_n):
            raise CalibrationError(
                f'{len(self.channel_names)} channel names for {len(self.gain_v_per_n)} channels'
            )

    @property
    def n_channels(self) -> int:
        """Number of channels."""
        return len(self.gain_v_per_n)

    def force(self, voltage_v: Sequence[float] | np.ndarray) -> np.ndarray:
        """Force per channel [N] from the voltage per channel [V]."""
        v = np.asarray(voltage_v, dtype=float)
        if v.shape[-1] != self.n_channels:
            raise CalibrationError(
                f'{v.shape[-1]} voltages for a calibration of {self.n_channels} channels'
            )
        offset, gain = self._arrays
        return (v - offset) / gain

    @cached_property
    def _arrays(self) -> tuple[np.ndarray, np.ndarray]:
        # The offsets and gains as read-only arrays, made once (a calibration is immutable).
        offset, gain = np.asarray(self.offset_v), np.asarray(self.gain_v_per_n)
        offset.flags.writeable = gain.flags.writeable = False
        return offset, gain

    def tared(self, unloaded_voltage_v: Sequence[Sequence[float]] | np.ndarray) -> Calibration:
        """Same gains, offsets = mean of the unloaded readings (shape ``(N, n_channels)``) [V]."""
        v = np.atleast_2d(np.asarray(unloaded_voltage_v, dtype=float))
        if v.shape[0] < 1 or v.shape[1] != self.n_channels:
            raise CalibrationError(
                f'tare needs N >= 1 readings of {self.n_channels} channels, got shape {v.shape}'
            )
        if not np.isfinite(v).all():
            raise CalibrationError('tare readings contain NaN or Inf')
        return Calibration(
            self.gain_v_per_n,
            tuple(float(x) for x in v.mean(axis=0)),
            self.channel_names,
            self.r_squared,
        )


def validate_calibration(gain_v_per_n: Sequence[float], offset_v: Sequence[float]) -> None:
    """Raise :class:`CalibrationError` unless every gain is finite, nonzero, offsets finite."""
    if len(gain_v_per_n) == 0:
        raise CalibrationError('calibration.gain_v_per_n needs one gain [V/N] per channel')
    if len(gain_v_per_n) != len(offset_v):
        raise CalibrationError(
            f'calibration.gain_v_per_n has {len(gain_v_per_n)} values and calibration.offset_v '
            f'{len(offset_v)}: one gain and one offset per channel'
        )
    for i, g in enumerate(gain_v_per_n):
        if not math.isfinite(g) or g == 0.0:
            raise CalibrationError(
                f'calibration.gain_v_per_n[{i}] = {g}: a gain must be finite and nonzero [V/N]'
            )
    for i, o in enumerate(offset_v):
        if not math.isfinite(o):
            raise CalibrationError(
                f'calibration.offset_v[{i}] = {o}: an offset must be finite [V]'
            )


def fit_channel(force_n: Sequence[float], voltage_v: Sequence[float]) -> ChannelFit:
    """Least-squares line ``v = K F + v0`` through the points of one channel (thesis 5.2).

    Args:
        force_n: known loads [N] (any unit: the gain is in V per that unit).
        voltage_v: mean voltage read for each load [V].
    """
    f = np.asarray(force_n, dtype=float)
    v = np.asarray(voltage_v, dtype=float)
    if f.shape != v.shape or f.ndim != 1:
        raise CalibrationError(f'loads {f.shape} and voltages {v.shape} must be 1-D and equal')
    if f.size < 2 or np.ptp(f) == 0.0:
        raise CalibrationError('a fit needs at least two different known loads')
    if not (np.isfinite(f).all() and np.isfinite(v).all()):
        raise CalibrationError('loads and voltages must be finite')
    design = np.column_stack([f, np.ones_like(f)])
    (gain, offset), *_ = np.linalg.lstsq(design, v, rcond=None)
    residual = v - (gain * f + offset)
    ss_tot = float(np.sum((v - v.mean()) ** 2))
    r2 = 1.0 - float(np.sum(residual**2)) / ss_tot if ss_tot > 0.0 else 0.0
    if abs(gain) * np.ptp(f) < MIN_RESPONSE_V:
        raise CalibrationError('the fitted gain is zero: the channel does not respond to the load')
    return ChannelFit(float(gain), float(offset), r2)


def end_point_gain(force_n: Sequence[float], voltage_v: Sequence[float]) -> float:
    """Slope between the smallest and the largest load [V per unit of load] (thesis 5.2's K)."""
    f = np.asarray(force_n, dtype=float)
    v = np.asarray(voltage_v, dtype=float)
    lo, hi = int(np.argmin(f)), int(np.argmax(f))
    if f[hi] == f[lo]:
        raise CalibrationError('the end-point gain needs two different loads')
    return float((v[hi] - v[lo]) / (f[hi] - f[lo]))


def fit_calibration(
    known_force_n: Sequence[float] | np.ndarray,
    mean_voltage_v: Sequence[float] | np.ndarray,
    channel_names: Sequence[str] = (),
    n_channels: int | None = None,
) -> Calibration:
    """Fit every channel; arrays are row-major ``(n_loads, n_channels)`` (haptic_msgs/Calibrate).

    Args:
        known_force_n: load applied along each channel [N], one row per load.
        mean_voltage_v: mean voltage of each channel [V], same layout.
        channel_names: names of the channels (sets ``n_channels`` when given).
        n_channels: number of channels of flat arrays, when no names are given.
    """
    n = len(channel_names) if channel_names else n_channels
    f = np.asarray(known_force_n, dtype=float)
    v = np.asarray(mean_voltage_v, dtype=float)
    if f.shape != v.shape:
        raise CalibrationError(f'{f.size} known loads but {v.size} voltages: same layout needed')
    if f.ndim == 1:
        if not n or f.size % n:
            raise CalibrationError(
                f'{f.size} values cannot be split in rows of {n} channels'
            )
        f, v = f.reshape(-1, n), v.reshape(-1, n)
    fits = [fit_channel(f[:, j], v[:, j]) for j in range(f.shape[1])]
    return Calibration(
        tuple(x.gain_v_per_n for x in fits),
        tuple(x.offset_v for x in fits),
        tuple(channel_names),
        tuple(x.r_squared for x in fits),
    )


def save_calibration(cal: Calibration, path: str | Path, node_name: str = '') -> Path:
    """Write ``cal`` as a ROS 2 params file for the force-sensor node; returns the path.

    The section is ``/**/<node_name>``, so that the file applies to the node in any namespace.
    """
    path = Path(path).expanduser()
    params = {
        'calibration': {
            'gain_v_per_n': [float(g) for g in cal.gain_v_per_n],
            'offset_v': [float(o) for o in cal.offset_v],
        }
    }
    lines = ['# Force-sensor calibration: voltage = gain_v_per_n * force + offset_v per channel.']
    if cal.channel_names:
        lines.append(f'# channels: {", ".join(cal.channel_names)}')
    if cal.r_squared:
        lines.append('# R^2: ' + ', '.join(f'{r:.6f}' for r in cal.r_squared))
    body = yaml.safe_dump(
        {'/**/' + (node_name or CALIBRATION_NODE_NAME): {'ros__parameters': params}},
        sort_keys=False,
    )
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text('\n'.join(lines) + '\n' + body)
    except OSError as exc:
        raise CalibrationError(f'cannot write the calibration to {path}: {exc}') from exc
    return path


def load_calibration(path: str | Path) -> Calibration:
    """Read a file written by :func:`save_calibration` (any node section, or a bare mapping)."""
    path = Path(path).expanduser()
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise CalibrationError(f'cannot read the calibration file {path}: {exc}') from exc
    section = None
    if isinstance(data, dict) and 'calibration' in data:
        section = data['calibration']
    elif isinstance(data, dict):
        for value in data.values():
            params = (value or {}).get('ros__parameters') if isinstance(value, dict) else None
            if isinstance(params, dict) and 'calibration' in params:
                section = params['calibration']
                break
    if not isinstance(section, dict) or not {'gain_v_per_n', 'offset_v'} <= set(section):
        raise CalibrationError(
            f'{path} has no calibration.gain_v_per_n and calibration.offset_v'
        )
    return Calibration(
        tuple(float(g) for g in section['gain_v_per_n']),
        tuple(float(o) for o in section['offset_v']),
    )
