"""Tests of the damped Jacobian inverse (Nakamura and Hanafusa 1986, damped least squares)
and of the finiteness check of the cores."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from haptic_common.linalg import all_finite, damped_pseudo_inverse, smallest_singular_value


def test_plain_inverse_away_from_the_singularity() -> None:
    jac = np.array([[0.3, -0.1], [0.2, 0.4]])
    inv, damped = damped_pseudo_inverse(jac, sigma_min=0.01, damping=0.01)
    assert not damped
    np.testing.assert_allclose(inv @ jac, np.eye(2), atol=1e-12)


def test_damped_least_squares_below_sigma_min() -> None:
    # J^T (J J^T + lambda^2 I)^-1 with lambda^2 = (1 - (s/sigma_min)^2) damping^2.
    jac = np.array([[1.0, 0.0], [0.0, 0.005]])
    inv, damped = damped_pseudo_inverse(jac, sigma_min=0.01, damping=0.02)
    lam2 = (1.0 - 0.5**2) * 0.02**2
    assert damped
    np.testing.assert_allclose(inv, np.diag([1.0 / (1.0 + lam2), 0.005 / (0.005**2 + lam2)]),
                               rtol=1e-12)


def test_bounded_at_the_singularity() -> None:
    inv, damped = damped_pseudo_inverse(np.array([[1.0, 1.0], [1.0, 1.0]]), 0.01, 0.01)
    assert damped
    assert np.all(np.isfinite(inv))
    # At s = 0 the gain along the singular direction is 0 and the largest gain is bounded.
    assert np.linalg.norm(inv, 2) == pytest.approx(2.0 / (4.0 + 1e-4), rel=1e-9)


@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=4, max_size=4))
def test_smallest_singular_value_of_2x2_equals_the_svd(values) -> None:
    # s_max s_min = |det J| and s_max^2 + s_min^2 = |J|_F^2 (closed form of the 2 x 2 case).
    jac = np.array(values).reshape(2, 2)
    expected = np.linalg.svd(jac, compute_uv=False)
    assert smallest_singular_value(jac) == pytest.approx(expected[-1], rel=1e-9,
                                                         abs=1e-12 * max(expected[0], 1.0))


def test_smallest_singular_value_cases() -> None:
    assert smallest_singular_value(np.zeros((2, 2))) == 0.0
    assert smallest_singular_value(np.array([[1.0, 1.0], [1.0, 1.0]])) == 0.0  # singular
    assert smallest_singular_value(np.diag([3.0, -2e-9])) == pytest.approx(2e-9, rel=1e-12)
    jac = np.arange(9.0).reshape(3, 3) + np.eye(3)  # other shapes: the SVD
    assert smallest_singular_value(jac) == pytest.approx(
        np.linalg.svd(jac, compute_uv=False)[-1], rel=1e-12)


def test_a_given_sigma_is_used_instead_of_computing_it() -> None:
    # the caller's smallest singular value decides the branch (it is also that of J^T)
    jac = np.array([[0.3, -0.1], [0.2, 0.4]])
    s = smallest_singular_value(jac)
    assert not damped_pseudo_inverse(jac, sigma_min=0.01, damping=0.01, sigma=s)[1]
    inv, damped = damped_pseudo_inverse(jac, sigma_min=0.01, damping=0.01, sigma=0.005)
    assert damped
    lam2 = (1.0 - 0.5**2) * 0.01**2
    np.testing.assert_allclose(inv, jac.T @ np.linalg.inv(jac @ jac.T + lam2 * np.eye(2)),
                               rtol=1e-12)
    np.testing.assert_array_equal(damped_pseudo_inverse(jac.T, 0.01, 0.01, s)[0],
                                  damped_pseudo_inverse(jac.T, 0.01, 0.01)[0])


@given(st.lists(st.lists(st.floats(width=64) | st.sampled_from([np.nan, np.inf, -np.inf]),
                         min_size=0, max_size=4), min_size=0, max_size=4),
       st.sampled_from(['array', 'list', 'matrix']))
def test_all_finite_answers_as_numpy(vectors, form) -> None:
    # The same answer as np.isfinite(v).all() over every vector, in every form it takes.
    expected = all(bool(np.isfinite(np.asarray(v, dtype=float)).all()) for v in vectors)
    if form == 'array':
        args = [np.asarray(v, dtype=float) for v in vectors]
    elif form == 'matrix':  # 2-D arrays (a stack of torque terms) are checked element-wise too
        args = [np.asarray(v, dtype=float).reshape(-1, 1) for v in vectors]
    else:
        args = vectors
    assert all_finite(*args) is expected


def test_all_finite_cases() -> None:
    assert all_finite()
    assert all_finite(np.zeros(2), [1.0, -2.0], np.ones((5, 2)))
    assert not all_finite(np.zeros(2), np.array([0.0, np.nan]))
    assert not all_finite(np.array([[0.0, 0.0], [np.inf, 0.0]]))
    assert not all_finite([1e308, -np.inf])
