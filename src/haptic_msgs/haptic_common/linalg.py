"""Linear algebra shared by the cores: a Jacobian inverse bounded at singularities, finiteness."""

from __future__ import annotations

import math

import numpy as np

__all__ = ['all_finite', 'damped_pseudo_inverse', 'smallest_singular_value']


def all_finite(*values) -> bool:
    """True when every number of ``values`` (float arrays of any shape, flat sequences) is finite.

    The same answer as ``np.isfinite(v).all()`` for each, a fifth of its cost on the 2-vectors
    of a sample (no temporary array, no reduction).
    """
    isfinite = math.isfinite
    for v in values:
        if isinstance(v, np.ndarray):
            v = (v if v.ndim == 1 else v.ravel()).tolist()
        if not all(map(isfinite, v)):
            return False
    return True


def smallest_singular_value(jac: np.ndarray) -> float:
    """The smallest singular value of a matrix; closed form for the 2 x 2 of a planar arm.

    For ``J = [[a, b], [c, d]]``: ``s_max^2 + s_min^2 = a^2 + b^2 + c^2 + d^2`` and
    ``s_max s_min = |ad - bc|``, so ``s_max = sqrt((F + sqrt(F^2 - 4 det^2)) / 2)`` and
    ``s_min = |det| / s_max`` (no cancellation near a singularity). Other shapes: numpy's SVD.
    """
    if jac.shape != (2, 2):
        return float(np.linalg.svd(jac, compute_uv=False)[-1])
    (a, b), (c, d) = jac.tolist()
    frob = a * a + b * b + c * c + d * d
    det = abs(a * d - b * c)
    s_max = math.sqrt(0.5 * (frob + math.sqrt(max(frob * frob - 4.0 * det * det, 0.0))))
    return det / s_max if s_max > 0.0 else 0.0


def damped_pseudo_inverse(
    jac: np.ndarray, sigma_min: float = 0.01, damping: float = 0.01,
    sigma: float | None = None,
) -> tuple[np.ndarray, bool]:
    """Inverse of a square Jacobian that stays bounded near a singularity.

    Uses the plain inverse while the smallest singular value is at least ``sigma_min`` and the
    damped least-squares inverse ``J^T (J J^T + lambda^2 I)^-1`` below it, with ``lambda`` growing
    smoothly from 0 at ``sigma_min`` to ``damping`` at the singularity (Nakamura & Hanafusa 1986).

    Args:
        jac: square Jacobian [m/rad].
        sigma_min: smallest singular value below which damping is applied [m].
        damping: damping factor at the singularity [m].
        sigma: :func:`smallest_singular_value` of ``jac`` when the caller has it already (it is
            also that of ``jac.T``) [m].

    Returns:
        The (damped) inverse, and True when damping was active.
    """
    s = smallest_singular_value(jac) if sigma is None else sigma
    if s >= sigma_min:
        return np.linalg.inv(jac), False
    lam2 = (1.0 - (s / sigma_min) ** 2) * damping**2
    n = jac.shape[0]
    return jac.T @ np.linalg.inv(jac @ jac.T + lam2 * np.eye(n)), True
