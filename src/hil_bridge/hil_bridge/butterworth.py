"""The signal layer's error base and the force sensor's Butterworth low-pass.

The filter is the workstation's one Butterworth implementation, :mod:`haptic_common.filters`
(Wen, thesis, section 4.6, eqs 4.10-4.12; scipy-designed, second-order sections, per-sample
state), which the controllers' estimators use as well; the names below are the same objects.
"""

from __future__ import annotations

from haptic_common.filters import (
    MAX_FILTER_ORDER,
    ButterworthLowPass,
    FilterConfigError,
    design_butterworth,
    validate_filter_params,
)

__all__ = [
    'SignalLayerError',
    'FilterConfigError',
    'ButterworthLowPass',
    'design_butterworth',
    'validate_filter_params',
    'MAX_FILTER_ORDER',
]


class SignalLayerError(ValueError):
    """Base of the errors of the signal layer: calibration, torque guard, UDP frames."""
