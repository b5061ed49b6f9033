"""The controllers' 2 x 2 Jacobian inverses by numpy's LAPACK call, without its Python wrapper.

``np.linalg.inv`` converts and checks its argument and sets up its error state around the
generalized ufunc ``numpy.linalg._umath_linalg.inv`` (LAPACK's ``dgesv``). For the float64
2 x 2 Jacobian of a sample that ufunc alone gives the same array, to the last bit, at about a
fifth of the cost; an adjugate formula would be cheaper still but rounds differently (up to
7e-13 relative in the lockstep trajectories), so the inverse stays LAPACK's.
"""

from __future__ import annotations

import numpy as np

from haptic_common.linalg import all_finite, damped_pseudo_inverse

try:
    from numpy.linalg._umath_linalg import inv as _ufunc_inv
except ImportError:  # pragma: no cover - another numpy layout: np.linalg.inv
    _ufunc_inv = None

__all__ = ['damped_inverse', 'inverse']


def inverse(m: np.ndarray) -> np.ndarray:
    """``np.linalg.inv(m)``: the same array; a float64 2 x 2 by the ufunc directly.

    A matrix the ufunc does not invert to finite numbers (a singular one: numpy's error state
    may have warned of the invalid value) goes to ``np.linalg.inv``, which raises
    ``LinAlgError`` as before.
    """
    if _ufunc_inv is not None and m.dtype == np.float64 and m.shape == (2, 2):
        inv = _ufunc_inv(m, signature='d->d')
        if all_finite(inv):
            return inv
    return np.linalg.inv(m)


def damped_inverse(jac: np.ndarray, sigma_min: float, damping: float,
                   sigma: float) -> tuple[np.ndarray, bool]:
    """:func:`haptic_common.linalg.damped_pseudo_inverse` with ``sigma`` given: the same arrays.

    Its plain inverse (``sigma >= sigma_min``) by :func:`inverse`; the damped one as there.
    """
    if sigma >= sigma_min:
        return inverse(jac), False
    return damped_pseudo_inverse(jac, sigma_min, damping, sigma)
