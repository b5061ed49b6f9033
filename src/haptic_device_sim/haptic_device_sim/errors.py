"""The exception base of the haptic_device_sim package."""

from __future__ import annotations

__all__ = ['DeviceSimError']


class DeviceSimError(ValueError):
    """Base of every error raised by haptic_device_sim: a bad model, parameter or argument."""
