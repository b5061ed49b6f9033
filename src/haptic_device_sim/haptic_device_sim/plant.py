"""The NSK-driven arm as a plant: torque-mode motors, joint friction, rigid body (ROS-free).

Thesis 001, sections 4.1-4.2 and Appendix A. The arm's dynamics are those of
:class:`haptic_device_sim.arm.ArmModel` (Pinocchio, ABA), with the operator's gripping hand added
as a point mass at the tool (``ArmModel.set_tool_payload``)::

    I(q) qdd + N(q, qd) = tau_m - B qd - tau_c + J(q)^T F_h           (thesis eq 3.11, errata sign)

``tau_m`` is the motor torque (D/A quantization, first-order torque loop, saturation: see
:class:`MotorModel`), ``B`` the viscous friction, ``tau_c`` the Coulomb friction (stick-aware,
:func:`coulomb_impulse`), ``F_h`` the force of the operator's hand on the tool in base_link
*without* the hand's inertial term (that is carried by the payload mass).

Each sample is integrated in ``substeps`` equal substeps of classical Runge-Kutta 4 on the smooth
part, positions advanced with ``pinocchio.integrate``, followed by the Coulomb friction impulse
(time-stepping friction in the style of Stewart & Trinkle 1996: the friction impulse of a substep
is the one that stops the joint if it can, else the full ``tau_c h`` against the motion). Such a
model sticks exactly at rest and does not chatter at any step size, unlike ``sign(qd)``.

Usage::

    plant = ArmPlant(ArmModel(), MotorModel([88.2, 9.8]), JointFriction([0.05, 0.01], [0.2, 0.05]))
    plant.reset(q0=[0.5, 1.2])
    plant.update(tau_cmd, dt=1e-3, hand=None)    # integrates [t, t + dt)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import pinocchio as pin

from haptic_device_sim.arm import ArmModel
from haptic_device_sim.errors import DeviceSimError

__all__ = ['ArmPlant', 'JointFriction', 'MotorModel', 'PlantError', 'coulomb_impulse']

# Gauss-Seidel sweeps of the two-joint Coulomb friction problem (2x2: a few suffice).
COULOMB_SWEEPS = 4
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

HandForce = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


class PlantError(DeviceSimError):
    """A plant parameter or input is invalid."""


def _pair(value: Sequence[float] | float, name: str, minimum: float = 0.0) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape == ():
        a = np.full(2, float(a))
    if a.shape != (2,) or not np.all(np.isfinite(a)) or np.any(a < minimum):
        raise PlantError(f'{name} must be 2 finite values >= {minimum}, got {value!r}')
    return a


class MotorModel:
    """NSK Megatorque motor in torque mode: D/A quantization, first-order torque loop, saturation.

    ``tau_q = clip(round(tau_cmd / lsb), -2^(n-1), 2^(n-1) - 1) lsb`` with ``lsb = 2 limit / 2^n``
    (12-bit DS2101 D/A over the torque range, thesis 4.4.1), then
    ``T dtau_m/dt = tau_q - tau_m`` with ``T = 1 / (2 pi bandwidth)``, solved exactly over a
    substep, and ``|tau_m| <= limit`` (88.2 Nm and 9.8 Nm, thesis 4.2.1), the physical
    saturation.

    Args:
        torque_limits: per-joint peak torque [Nm].
        dac_bits: resolution of the D/A converter over [-limit, +limit] [bits]; 0 = ideal.
        bandwidth_hz: per-joint bandwidth of the torque loop [Hz]; ``inf`` = no lag.
    """

    def __init__(
        self,
        torque_limits: Sequence[float],
        dac_bits: int = 12,
        bandwidth_hz: Sequence[float] | float = 200.0,
    ) -> None:
        self.torque_limits = _pair(torque_limits, 'torque_limits', 1e-9)
        if int(dac_bits) != dac_bits or not 0 <= int(dac_bits) <= 32:
            raise PlantError(f'dac_bits must be an integer in [0, 32], got {dac_bits!r}')
        self.dac_bits = int(dac_bits)
        if self.dac_bits:
            self.dac_lsb = 2.0 * self.torque_limits / 2**self.dac_bits
            self._code_min = -(2 ** (self.dac_bits - 1))
            self._code_max = 2 ** (self.dac_bits - 1) - 1
        else:
            self.dac_lsb = np.zeros(2)
        self.set_bandwidth(bandwidth_hz)
        self.torque = np.zeros(2)

    def set_bandwidth(self, bandwidth_hz: Sequence[float] | float) -> None:
        """Set the torque-loop bandwidth [Hz] (``inf`` for an ideal torque source)."""
        bw = np.asarray(bandwidth_hz, dtype=float)
        if bw.shape == ():
            bw = np.full(2, float(bw))
        if bw.shape != (2,) or np.any(np.isnan(bw)) or np.any(bw <= 0.0):
            raise PlantError(f'bandwidth_hz must be 2 values > 0 Hz, got {bandwidth_hz!r}')
        self.bandwidth_hz = bw
        finite = np.where(np.isinf(bw), 1.0, bw)
        self.time_constant = np.where(np.isinf(bw), 0.0, 1.0 / (2.0 * math.pi * finite))

    def reset(self) -> None:
        """Zero torque."""
        self.torque = np.zeros(2)

    def quantize(self, tau_cmd: np.ndarray) -> np.ndarray:
        """Torque the D/A converter outputs for the command ``tau_cmd`` [Nm] (within the range)."""
        limits = self.torque_limits
        tau = np.minimum(np.maximum(np.asarray(tau_cmd, dtype=float), -limits), limits)
        if not self.dac_bits:
            return tau
        codes = np.minimum(np.maximum(np.rint(tau / self.dac_lsb), self._code_min), self._code_max)
        return codes * self.dac_lsb

    def decay(self, h: float) -> np.ndarray:
        """``exp(-h / T)`` per joint for a time ``h`` [s] (0 where there is no lag)."""
        tc = self.time_constant
        out = np.zeros(2)
        lag = tc > 0.0
        out[lag] = np.exp(-h / tc[lag])
        return out


class JointFriction:
    """Per-joint viscous and Coulomb friction ``tau_f = B qd + tau_c``, ``|tau_c| <= F_c``.

    Args:
        viscous: viscous coefficient per joint [Nm s/rad].
        coulomb: Coulomb (and break-away) friction torque per joint [Nm].
    """

    def __init__(self, viscous: Sequence[float], coulomb: Sequence[float]) -> None:
        self.viscous = _pair(viscous, 'viscous')
        self.coulomb = _pair(coulomb, 'coulomb')


def coulomb_impulse(
    v_free: np.ndarray, minv: np.ndarray, h: float, coulomb: np.ndarray
) -> np.ndarray:
    """Coulomb friction torque over a step ``h`` that stops the joints where it can.

    Solves, per joint i, ``v_i = v_free_i + h (M^-1 tau_c)_i`` with ``|tau_c_i| <= F_c_i`` and
    ``tau_c_i = -F_c_i sign(v_i)`` wherever ``v_i != 0`` (projected Gauss-Seidel), i.e. the
    velocity-level complementarity of Coulomb friction.

    Args:
        v_free: joint velocity at the end of the step without Coulomb friction [rad/s].
        minv: inverse joint-space inertia at the end of the step [1/(kg m^2)].
        h: step [s].
        coulomb: Coulomb friction torque per joint [Nm].

    Returns:
        ``tau_c`` [Nm], the (signed) friction torque acting on the joints over the step.
    """
    tau = np.zeros(2)
    w00, w01, w11 = h * minv[0, 0], h * minv[0, 1], h * minv[1, 1]
    v0, v1 = float(v_free[0]), float(v_free[1])
    c0, c1 = float(coulomb[0]), float(coulomb[1])
    t0 = t1 = 0.0
    for _ in range(COULOMB_SWEEPS):
        t0 = min(c0, max(-c0, -(v0 + w01 * t1) / w00))
        t1 = min(c1, max(-c1, -(v1 + w01 * t0) / w11))
    tau[0], tau[1] = t0, t1
    return tau


class ArmPlant:
    """Motors, friction and rigid-body dynamics of the arm, integrated over one sample.

    State: joint angles ``q`` [rad], velocities ``v`` [rad/s], motor torque [Nm], time [s].

    Args:
        arm: the arm model; this plant owns it (the hand's mass is attached to it as a payload).
        motor: motor model.
        friction: joint friction.
        substeps: integration substeps per sample.
    """

    def __init__(
        self, arm: ArmModel, motor: MotorModel, friction: JointFriction, substeps: int = 1
    ) -> None:
        self.arm = arm
        self.model = arm.model
        self.data = arm.model.createData()
        self.motor = motor
        self.friction = friction
        self.set_substeps(substeps)
        self.q = np.zeros(2)
        self.v = np.zeros(2)
        self.a = np.zeros(2)
        self.friction_torque = np.zeros(2)
        self.time = 0.0
        self._decay_h = -1.0
        self._decay_tc = None

    def set_substeps(self, substeps: int) -> None:
        """Set the number of integration substeps per sample (>= 1)."""
        if int(substeps) != substeps or int(substeps) < 1:
            raise PlantError(f'substeps must be an integer >= 1, got {substeps!r}')
        self.substeps = int(substeps)

    def set_payload(self, mass: float) -> None:
        """Point mass rigidly attached at the tool (the gripping hand) [kg]."""
        self.arm.set_tool_payload(mass)

    def reset(
        self, q0: Sequence[float], v0: Sequence[float] = (0.0, 0.0), t0: float = 0.0
    ) -> None:
        """Start at ``q0`` [rad], ``v0`` [rad/s], time ``t0`` [s], zero motor torque."""
        self.q = np.array(q0, dtype=float).reshape(2)
        self.v = np.array(v0, dtype=float).reshape(2)
        self.a = np.zeros(2)
        self.friction_torque = np.zeros(2)
        self.motor.reset()
        self.time = float(t0)

    def update(self, tau_cmd: np.ndarray, dt: float, hand: HandForce | None = None) -> None:
        """Integrate ``[t, t + dt)`` with the command ``tau_cmd`` [Nm] held (zero-order hold).

        Per substep ``h``: RK4 on the rigid body with the motor torque of the exact lag solution at
        the stage times and the viscous friction at the stage velocities; the hand's force is
        evaluated at the start of the substep and held over it (its dynamics, a few Hz, are slow
        against the substep); then the Coulomb friction impulse.

        Args:
            tau_cmd: commanded joint torques [Nm] (before D/A, lag and saturation).
            dt: sample period [s].
            hand: ``hand(t, x, xd) -> F`` the force of the hand on the tool in base_link [N] at
                time ``t`` [s], tool position ``x`` [m] and velocity ``xd`` [m/s], without the
                hand's inertial term; None when nothing touches the tool.
        """
        model, data = self.model, self.data
        aba, integrate = pin.aba, pin.integrate
        tau_q = self.motor.quantize(tau_cmd)
        n = self.substeps
        h = dt / n
        half = 0.5 * h
        sixth = h / 6.0
        if self._decay_h != h or self._decay_tc is not self.motor.time_constant:
            self._e_half = self.motor.decay(half)
            self._e_full = self._e_half * self._e_half
            self._decay_h, self._decay_tc = h, self.motor.time_constant
        e_half, e_full = self._e_half, self._e_full
        b = self.friction.viscous
        fc = self.friction.coulomb
        has_coulomb = bool(fc[0] > 0.0 or fc[1] > 0.0)
        q, v, t = self.q, self.v, self.time
        tau_m = self.motor.torque
        tool = self.arm.tool_id
        for _ in range(n):
            d = tau_m - tau_q
            base = tau_q
            if hand is not None:
                jac = pin.computeFrameJacobian(model, data, q, tool, _LWA)[:2]
                f = hand(t, data.oMf[tool].translation[:2], jac @ v)
                base = tau_q + jac.T @ f
            a1 = aba(model, data, q, v, base + d - b * v)
            v2 = v + half * a1
            tau_mid = base + d * e_half
            a2 = aba(model, data, integrate(model, q, half * v), v2, tau_mid - b * v2)
            v3 = v + half * a2
            a3 = aba(model, data, integrate(model, q, half * v2), v3, tau_mid - b * v3)
            v4 = v + h * a3
            a4 = aba(model, data, integrate(model, q, h * v3), v4, base + d * e_full - b * v4)
            q_new = integrate(model, q, sixth * (v + 2.0 * (v2 + v3) + v4))
            v_new = v + sixth * (a1 + 2.0 * (a2 + a3) + a4)
            if has_coulomb:
                minv = pin.computeMinverse(model, data, q_new)
                minv[1, 0] = minv[0, 1]
                tau_c = coulomb_impulse(v_new, minv, h, fc)
                v_new = v_new + h * (minv @ tau_c)
                self.friction_torque = tau_c - b * v_new
            else:
                self.friction_torque = -b * v_new
            self.a = (v_new - v) / h
            q, v, t = q_new, v_new, t + h
            # A convex combination of torques within the limits: the saturation holds.
            tau_m = tau_q + d * e_full
        self.q, self.v, self.motor.torque = q, v, tau_m
        self.time = t
