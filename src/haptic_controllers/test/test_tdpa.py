"""Passivity observer and controller at the device port (Hannaford and Ryu 2002), by hand.

Observer: ``E_obs(k) = E_obs(k-1) - (tau(k-1) + tau(k)) / 2 . (q(k) - q(k-1))``; controller:
``alpha = -E_obs / (T |qd|^2)`` while ``E_obs < 0``, capped, torque ``-alpha qd``.
"""

import numpy as np
import pytest

from haptic_controllers.tdpa import PortPassivity, TdpaError

T = 1e-3


def test_observer_hand_computation():
    port = PortPassivity()
    q = [np.array([0.0, 0.0]), np.array([0.001, 0.0]), np.array([0.003, -0.001])]
    tau = [np.array([2.0, 1.0]), np.array([4.0, 1.0]), np.array([-2.0, 3.0])]
    dq = [np.zeros(2), (q[1] - q[0]) / T, (q[2] - q[1]) / T]
    s0 = port.update(q[0], dq[0], tau[0], T)
    assert s0.energy == 0.0
    s1 = port.update(q[1], dq[1], tau[1], T)
    # -(2 + 4)/2 * 0.001 - (1 + 1)/2 * 0 = -0.003 J: the motors did 3 mJ of work on the arm.
    assert s1.energy == pytest.approx(-0.003, abs=1e-15)
    s2 = port.update(q[2], dq[2], tau[2], T)
    # -(4 - 2)/2 * 0.002 - (1 + 3)/2 * (-0.001) = -0.002 + 0.002 = 0: total -0.003 J.
    assert s2.energy == pytest.approx(-0.003, abs=1e-15)
    assert s2.damping == 0.0 and not s2.active  # observing only
    assert np.all(s2.torque_added == 0.0)


def test_observer_uses_the_held_command_without_measured_torque():
    port = PortPassivity()
    port.update([0.0, 0.0], [0.0, 0.0], None, T, tau_command=[3.0, 0.0])
    s = port.update([0.002, 0.0], [2.0, 0.0], None, T, tau_command=[0.0, 0.0])
    assert s.energy == pytest.approx(-0.006)  # 3 N m held over 2 mrad


def test_controller_damping_dissipates_the_deficit():
    port = PortPassivity(control=True, damping_max=1e6)
    port.update([0.0, 0.0], [0.0, 0.0], [5.0, 0.0], T)
    dq = np.array([1.0, 0.5])
    s = port.update([0.001, 0.0005], dq, [5.0, 0.0], T)
    assert s.energy == pytest.approx(-0.005)
    alpha = 0.005 / (T * (1.0 + 0.25))  # -E_obs / (T |qd|^2) = 4 N m s/rad
    assert s.damping == pytest.approx(alpha)
    assert s.torque_added == pytest.approx(-alpha * dq)
    assert s.dissipated == pytest.approx(0.005)  # alpha |qd|^2 T: the whole deficit
    assert s.active


def test_controller_cap_and_positive_energy():
    port = PortPassivity(control=True, damping_max=2.0)
    port.update([0.0, 0.0], [0.0, 0.0], [5.0, 0.0], T)
    s = port.update([0.001, 0.0], [1.0, 0.0], [5.0, 0.0], T)
    assert s.damping == 2.0
    port = PortPassivity(control=True)
    port.update([0.0, 0.0], [0.0, 0.0], [-5.0, 0.0], T)
    s = port.update([0.001, 0.0], [1.0, 0.0], [-5.0, 0.0], T)
    assert s.energy > 0.0 and s.damping == 0.0  # passive: nothing added


def test_bad_input_is_refused():
    with pytest.raises(TdpaError, match='damping_max'):
        PortPassivity(damping_max=0.0)
    port = PortPassivity()
    with pytest.raises(TdpaError, match='dt'):
        port.update([0.0, 0.0], [0.0, 0.0], None, 0.0)
    with pytest.raises(TdpaError, match='finite'):
        port.update([0.0, np.nan], [0.0, 0.0], None, T)
