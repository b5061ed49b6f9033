"""Base of the errors of the signal layer (the nodes that run in a lab's loop and their cores)."""

from __future__ import annotations

__all__ = ['SignalLayerError']


class SignalLayerError(ValueError):
    """Base of the errors of the signal layer.

    Filter, calibration, torque guard, UDP frames, recording, graph client.
    """
