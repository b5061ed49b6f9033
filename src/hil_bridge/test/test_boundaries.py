"""Analytic stability boundaries (hil_bridge.workbench.boundaries) against hand-checked points.

- Colgate's line ``b > K T / 2 + |B|`` (Colgate and Schenkel 1997, Bouri 2024).
- The sampled spring on an undamped mass: with ``a = K T^2 / (2 m)`` the characteristic
  polynomial of the zero-order-hold loop is ``z^2 + (a - 2) z + (1 + a)`` (plant
  ``T^2 (z + 1) / (2 m (z - 1)^2)``), so ``|z| = sqrt(1 + a) > 1`` for every K > 0: a pure
  sampled spring is never stable (Bouri 2024: passivity needs physical damping).
- The exact boundary of the loop with damping, lag and delay, checked by stepping the sampled
  loop sample by sample and fitting the growth of its envelope (hil_bridge.workbench.stability).
- The phase margin of ``Z_h Y_a`` (Keemink et al. 2018, section 4.3) for ``Y_a = T / (m (1 -
  z^-1))`` and ``Z_h = b_h``: crossover at ``sin(w T / 2) = b_h T / (2 m)``, phase margin
  ``90 deg + w T / 2``.
"""

import math
from fractions import Fraction

import numpy as np
import pytest

from haptic_controllers.passivity import Rational
from haptic_device_sim.arm import ArmModel
from hil_bridge.workbench.boundaries import (
    BoundaryError,
    LinearWallLoop,
    colgate_k_max,
    device_along_normal,
    ez_phase_margin,
)
from hil_bridge.workbench.stability import classify_run

T = 1e-3
START = (0.0, math.pi / 2)


def test_colgate_line_hand_points():
    # b = 12 N s/m at 1 kHz: K < 24000 N/m at B = 0, < 14000 at B = 5; none at B > b.
    assert colgate_k_max(0.0, 12.0, T) == pytest.approx(24000.0)
    assert colgate_k_max(5.0, 12.0, T) == pytest.approx(14000.0)
    assert colgate_k_max(-5.0, 12.0, T) == pytest.approx(14000.0)  # |B|
    assert colgate_k_max(13.0, 12.0, T) < 0.0
    with pytest.raises(BoundaryError):
        colgate_k_max(0.0, 12.0, 0.0)


@pytest.mark.parametrize('K', [100.0, 1000.0, 20000.0])
def test_undamped_sampled_spring_radius(K):
    m = 2.0
    loop = LinearWallLoop(np.diag([m, m]), np.diag([0.0, 5.0]), np.diag([0.0, 100.0]),
                          (-1.0, 0.0), T)
    a = K * T * T / (2 * m)
    assert loop.spectral_radius(K, 0.0) == pytest.approx(math.sqrt(1 + a), rel=1e-9)
    assert not loop.stable(K, 0.0)


def test_ideal_loop_close_to_colgate_at_small_T():
    # Ideal torque source, no delay: for b T / m << 1 the exact stability limit at B = 0 is
    # K T / 2 = b (the passivity line of the same b), within 1 %.
    dev = device_along_normal(ArmModel(), START, (-1.0, 0.0), (0.05, 0.005), 1.0, 10.0, 300.0,
                              grip=True)
    loop = LinearWallLoop.from_device(dev, T)
    assert loop.max_stable_k(0.0) == pytest.approx(colgate_k_max(0.0, dev.b_projected, T),
                                                   rel=0.01)


def test_device_along_normal_projection():
    arm = ArmModel()
    q = (0.3, 1.2)
    dev = device_along_normal(arm, q, (1.0, 1.0), (0.05, 0.005))
    lam = arm.cartesian_inertia(np.asarray(q))
    n = np.array([1.0, 1.0]) / math.sqrt(2)
    assert dev.m_blocked == pytest.approx(n @ lam @ n)
    assert dev.m_projected == pytest.approx(1.0 / (n @ np.linalg.solve(lam, n)))
    assert dev.m_projected <= dev.m_blocked + 1e-12  # free tangential motion: less mass
    assert dev.b_projected <= dev.b_blocked + 1e-12


@pytest.mark.parametrize('delay, bandwidth', [(0, 200.0), (1, 200.0), (0, math.inf)])
def test_exact_boundary_against_the_stepped_loop(delay, bandwidth):
    dev = device_along_normal(ArmModel(), START, (-1.0, 0.0), (0.05, 0.005), 1.0, 10.0, 300.0,
                              grip=True)
    loop = LinearWallLoop.from_device(dev, T, delay, bandwidth)
    k_max = loop.max_stable_k(0.0)
    t = np.arange(1, 3001) * T
    for factor, label in ((0.9, 'stable'), (1.1, 'unstable')):
        d = loop.simulate(factor * k_max, 0.0, 1e-3, len(t))
        c = classify_run(t, d, growth_tolerance=0.05, noise_floor=1e-12)
        assert c.label == label, (factor, c.reason)
        # The fitted envelope grows at ln(rho) / T (5 % or 0.05 1/s).
        assert c.growth_rate == pytest.approx(
            loop.growth_rate(factor * k_max, 0.0, oscillatory=True), rel=0.05, abs=0.05)


def test_closed_loop_matrix_matches_stepping_with_filter_and_delay():
    dev = device_along_normal(ArmModel(), START, (-1.0, 0.0), (0.05, 0.005))
    loop = LinearWallLoop.from_device(dev, T, 2, 200.0, velocity_cutoff_hz=30.0)
    K, B = 500.0, 3.0
    d = loop.simulate(K, B, 1e-3, 4000)
    t = np.arange(len(d)) * T
    c = classify_run(t, d, growth_tolerance=0.0, noise_floor=1e-12)
    assert c.growth_rate == pytest.approx(loop.growth_rate(K, B, oscillatory=True), rel=0.05,
                                          abs=0.05)
    assert c.frequency_hz == pytest.approx(loop.frequency_hz(K, B), abs=0.5)


def test_ez_phase_margin_hand_check():
    m, b_h = 1.0, 10.0
    y_a = Rational([Fraction(T / m)], [Fraction(1), Fraction(-1)])
    x = math.asin(b_h * T / (2 * m))
    expected = 90.0 + math.degrees(x)
    assert ez_phase_margin(y_a, T, 0.0, b_h, 0.0) == pytest.approx(expected, abs=0.01)
    with pytest.raises(BoundaryError):
        ez_phase_margin(y_a, T, -1.0, b_h, 0.0)
