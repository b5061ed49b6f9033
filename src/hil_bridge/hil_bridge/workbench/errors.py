"""Base of the errors of the experiment workbench (scenarios, runs, analysis, reports, maps)."""

from __future__ import annotations

__all__ = ['WorkbenchError']


class WorkbenchError(ValueError):
    """Base of the errors of the experiment workbench.

    A scenario, map or bag that cannot be used, an analysis or a classification that cannot be
    made. A ``ValueError``, as the signal layer's :class:`hil_bridge.errors.SignalLayerError`
    is, so callers that catch bad input as ``ValueError`` catch both.
    """
