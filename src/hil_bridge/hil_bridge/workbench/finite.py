"""Figures that are finite numbers or explicit nulls with a reason (``metrics.json``, reports).

A relative error has no meaning where its reference is zero (a free-space scenario: the
theoretical force is zero); the analysis then reports the absolute error and leaves the relative
one ``None``, with the reason in the figure's ``null_reasons`` entry. :func:`finite_metrics`
enforces this for a whole metrics tree: a ``nan`` or ``inf`` becomes ``None`` with a reason, a
``None`` without a reason is given the generic one, so that a consumer of ``metrics.json`` never
meets ``NaN`` (which is not JSON) and always learns why a figure is missing.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    'NOT_FINITE',
    'NO_VALUE',
    'ZERO_REFERENCE',
    'finite_metrics',
    'fmt',
    'free_space_error',
    'relative_or_absolute',
]

# Reasons.
ZERO_REFERENCE = ('the theoretical force is zero (free space): a relative error has no meaning; '
                  'the absolute error is {absolute}')
NOT_FINITE = 'not a finite number (the run gave nan or inf)'
NO_VALUE = 'no value for this run'


def relative_or_absolute(rmse: float, rms_reference: float, absolute_key: str) -> tuple:
    """``(percent, reason)``: ``100 rmse / rms_reference``, or ``None`` and why (zero reference).

    Args:
        rmse: absolute error [N].
        rms_reference: root mean square of the reference [N].
        absolute_key: name of the figure that holds the absolute error (for the reason).
    """
    if rms_reference > 0.0 and math.isfinite(rms_reference) and math.isfinite(rmse):
        return 100.0 * rmse / rms_reference, None
    if rms_reference == 0.0:
        return None, ZERO_REFERENCE.format(absolute=absolute_key)
    return None, NOT_FINITE


def free_space_error(f_meas: np.ndarray, f_theory: np.ndarray) -> dict:
    """Absolute force error over a motion whose theoretical force may be zero.

    Returns:
        ``rmse`` = ``rms(|F_meas - F_theory|)`` [N], ``max_abs`` [N], ``rms_theory`` [N]: the
        figures of :func:`hil_bridge.workbench.analysis.motion_error` that need no reference.
    """
    f_meas = np.asarray(f_meas, dtype=float)
    f_theory = np.asarray(f_theory, dtype=float)
    if f_meas.shape != f_theory.shape or f_meas.size == 0:
        raise ValueError(f'force arrays must have the same non-empty shape, got {f_meas.shape} '
                         f'and {f_theory.shape}')
    err = np.linalg.norm(f_meas.reshape(len(f_meas), -1) - f_theory.reshape(len(f_meas), -1),
                         axis=1)
    ref = np.linalg.norm(f_theory.reshape(len(f_theory), -1), axis=1)
    return {'rmse': float(np.sqrt(np.mean(err**2))), 'max_abs': float(err.max()),
            'rms_theory': float(np.sqrt(np.mean(ref**2)))}


def _covered(path: str, reasons: dict) -> bool:
    while path:
        if path in reasons:
            return True
        cut = max(path.rfind('.'), path.rfind('['))
        path = path[:cut] if cut > 0 else ''
    return False


def _walk(value: Any, path: str, reasons: dict, found: dict) -> Any:
    if isinstance(value, dict):
        return {k: (v if k == 'null_reasons' else
                    _walk(v, f'{path}.{k}' if path else str(k), reasons, found))
                for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_walk(v, f'{path}[{i}]', reasons, found) for i, v in enumerate(value)]
    if isinstance(value, np.ndarray):
        return _walk(value.tolist(), path, reasons, found)
    if isinstance(value, (np.floating, float)) and not isinstance(value, bool):
        if math.isfinite(float(value)):
            return float(value)
        if not _covered(path, reasons):
            found[path] = NOT_FINITE
        return None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if value is None and not _covered(path, reasons):
        found[path] = NO_VALUE
    return value


def finite_metrics(metrics: dict) -> dict:
    """A copy of one run's metrics with only finite numbers and nulls explained.

    ``metrics['null_reasons']`` (``{path: reason}``, paths like ``fit.M[0]``; a reason for a
    path covers what lies below it) is kept and completed.
    """
    reasons = dict(metrics.get('null_reasons') or {})
    found: dict = {}
    out = _walk(metrics, '', reasons, found)
    reasons.update(found)
    out['null_reasons'] = reasons
    return out


def fmt(value, digits: int = 1, unit: str = '') -> str:
    """A number for a summary line; ``n/a`` for a missing one (never ``nan``)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 'n/a'
    return f'{value:.{digits}f}{unit}'
