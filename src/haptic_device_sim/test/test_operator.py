"""The operator's hand model and its voluntary-motion profiles."""

import math

import numpy as np
import pytest

from haptic_device_sim.operator import (
    FollowProfile,
    HoldProfile,
    OperatorError,
    OperatorHand,
    SinusoidProfile,
    WaypointProfile,
)

X0 = np.array([0.22, 0.16])


def started(profile):
    profile.start(X0)
    return profile


def test_hold_points_for_their_durations():
    p = started(HoldProfile([0.1, 0.2, 0.3, 0.1], [1.0, 2.0]))
    np.testing.assert_allclose(p.target(0.5)[0], [0.1, 0.2])
    np.testing.assert_allclose(p.target(2.5)[0], [0.3, 0.1])
    np.testing.assert_allclose(p.target(10.0)[0], [0.3, 0.1])
    np.testing.assert_allclose(started(HoldProfile()).target(3.0)[0], X0)
    with pytest.raises(OperatorError, match='one time'):
        HoldProfile([0.1, 0.2], [1.0, 2.0])


def test_waypoints_at_constant_speed():
    p = started(WaypointProfile([0.22, 0.26, 0.12, 0.26], 0.05))
    x, v = p.target(1.0)  # 0.05 m along the first (0.1 m) segment, +y
    np.testing.assert_allclose(x, [0.22, 0.21])
    np.testing.assert_allclose(v, [0.0, 0.05])
    x, v = p.target(3.0)  # 0.15 m: halfway along the second segment, -x
    np.testing.assert_allclose(x, [0.17, 0.26])
    np.testing.assert_allclose(v, [-0.05, 0.0])
    x, v = p.target(10.0)
    np.testing.assert_allclose(x, [0.12, 0.26])
    np.testing.assert_allclose(v, [0.0, 0.0])


def test_sinusoid():
    p = started(SinusoidProfile(0.02, 0.5, (3.0, 4.0)))
    t = 0.3
    x, v = p.target(t)
    u = np.array([0.6, 0.8])
    np.testing.assert_allclose(x, X0 + 0.02 * math.sin(math.pi * t) * u)
    np.testing.assert_allclose(v, 0.02 * math.pi * math.cos(math.pi * t) * u)
    np.testing.assert_allclose(p.state(t), [*x, *v])


def test_follow():
    p = started(FollowProfile())
    np.testing.assert_allclose(p.target(1.0)[0], X0)
    p.set_target([0.3, 0.1])
    np.testing.assert_allclose(p.target(1.0)[0], [0.3, 0.1])


def test_hand_impedance_forces_and_sign():
    hand = OperatorHand(m_h=1.5, b_h=10.0, k_h=300.0)
    hand.set_profile(FollowProfile(), x_start=[0.2, 0.1])
    hand.profile.set_target([0.21, 0.1])
    x, xd, xdd = np.array([0.2, 0.1]), np.array([0.1, 0.0]), np.array([2.0, -1.0])
    # F_hand = k_h (x_v - x) + b_h (xd_v - xd): force of the hand on the tool
    fx, fy = hand.force(0.0, *x, *xd)
    assert (fx, fy) == pytest.approx((300.0 * 0.01 - 10.0 * 0.1, 0.0))
    # F_int = m_h xdd - F_hand: force of the device on the hand
    np.testing.assert_allclose(hand.interaction_force(0.0, x, xd, xdd), [1.5 * 2.0 - 2.0, -1.5])
    hand.external_force = [1.0, 2.0]
    np.testing.assert_allclose(hand.force(0.0, *x, *xd), [3.0, 2.0])
    hand.grip = False
    assert hand.payload == 0.0
    np.testing.assert_allclose(hand.force(0.0, *x, *xd), [1.0, 2.0])
    np.testing.assert_allclose(hand.interaction_force(0.0, x, xd, xdd), [-1.0, -2.0])
    with pytest.raises(OperatorError, match='k_h'):
        hand.set_impedance(1.0, 1.0, -1.0)
