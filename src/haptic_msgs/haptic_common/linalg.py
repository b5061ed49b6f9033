"""Linear algebra shared by the controllers: a Jacobian inverse bounded at singularities."""

from __future__ import annotations

import numpy as np

__all__ = ['damped_pseudo_inverse']


def damped_pseudo_inverse(
    jac: np.ndarray, sigma_min: float = 0.01, damping: float = 0.01
) -> tuple[np.ndarray, bool]:
    """Inverse of a square Jacobian that stays bounded near a singularity.

    Uses the plain inverse while the smallest singular value is at least ``sigma_min`` and the
    damped least-squares inverse ``J^T (J J^T + lambda^2 I)^-1`` below it, with ``lambda`` growing
    smoothly from 0 at ``sigma_min`` to ``damping`` at the singularity (Nakamura & Hanafusa 1986).

    Args:
        jac: square Jacobian [m/rad].
        sigma_min: smallest singular value below which damping is applied [m].
        damping: damping factor at the singularity [m].

    Returns:
        The (damped) inverse, and True when damping was active.
    """
    s = np.linalg.svd(jac, compute_uv=False)[-1]
    if s >= sigma_min:
        return np.linalg.inv(jac), False
    lam2 = (1.0 - (s / sigma_min) ** 2) * damping**2
    n = jac.shape[0]
    return jac.T @ np.linalg.inv(jac @ jac.T + lam2 * np.eye(n)), True
