"""The exception base of the signal layer (the workbench has its own, ``WorkbenchError``)."""

from __future__ import annotations

__all__ = ['SignalLayerError']


class SignalLayerError(ValueError):
    """Base of the errors of the signal layer: calibration, torque guard, UDP frames."""
