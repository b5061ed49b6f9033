"""The NSK-driven arm as a plant: torque-mode motors, joint friction, rigid body (ROS-free).

Wen's thesis, sections 4.1-4.2 and Appendix A. The arm's dynamics are those of
:class:`haptic_device_sim.arm.ArmModel` (Pinocchio, ABA), with the operator's gripping hand added
as a point mass at the tool (``ArmModel.set_tool_payload``)::

    I(q) qdd + N(q, qd) = tau_m - B qd - tau_c + J(q)^T F_h           (thesis eq 3.11, errata sign)

``tau_m`` is the motor torque (D/A quantization, first-order torque loop, saturation: see
:class:`MotorModel`), ``B`` the viscous friction, ``tau_c`` the Coulomb friction (stick-aware,
:func:`coulomb_impulse`), ``F_h`` the force of the operator's hand on the tool in base_link
*without* the hand's inertial term (that is carried by the payload mass).

Each sample is integrated in ``substeps`` equal substeps of classical Runge-Kutta 4 on the smooth
part, positions advanced with ``pinocchio.integrate``, followed by the Coulomb friction impulse
(time-stepping friction in the style of Stewart and Trinkle 1996: the friction impulse of a substep
is the one that stops the joint if it can, else the full ``tau_c h`` against the motion). Such a
model sticks exactly at rest and does not chatter at any step size, unlike ``sign(qd)``.

The acceleration ``a`` after a sample is that of the sample instant (one more ABA at the final
state), not the mean over the last substep, which lies half a substep behind: the force sensor
sees the hand's inertial force ``m_h a(t_k)`` of the instant, as a real sensor does.

Usage::

    limits = urdf_torque_limits()          # the motors' peak torques [Nm], from the URDF
    plant = ArmPlant(ArmModel(), MotorModel(limits), JointFriction([0.05, 0.01], [0.2, 0.05]))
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

__all__ = [
    'ArmPlant',
    'JointFriction',
    'MotorModel',
    'PlantError',
    'coulomb_impulse',
    'coulomb_impulse_2',
]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

HandForce = Callable[[float, float, float, float, float], tuple[float, float]]


class PlantError(DeviceSimError):
    """A plant parameter or input is invalid."""


def _pair(value: Sequence[float] | float, name: str, minimum: float = 0.0) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape == ():
        a = np.full(2, float(a))
    if a.shape != (2,) or not np.isfinite(a).all() or np.any(a < minimum):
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
        self._limits = tuple(self.torque_limits.tolist())
        self._lsb = tuple(self.dac_lsb.tolist())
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
        return np.array(self.quantize_2(*np.asarray(tau_cmd, dtype=float).tolist()))

    def quantize_2(self, tau0: float, tau1: float) -> tuple[float, float]:
        """Scalar form of :meth:`quantize` for the two joints [Nm]."""
        # min(hi, max(lo, x)) written out (a fifth of the builtins' cost): max(lo, x) is x
        # only when x > lo, min(hi, m) is m only when m < hi (the same result, NaN included).
        l0, l1 = self._limits
        tau0 = tau0 if tau0 > -l0 else -l0
        tau0 = tau0 if tau0 < l0 else l0
        tau1 = tau1 if tau1 > -l1 else -l1
        tau1 = tau1 if tau1 < l1 else l1
        if not self.dac_bits:
            return tau0, tau1
        s0, s1 = self._lsb
        lo, hi = self._code_min, self._code_max
        c0, c1 = round(tau0 / s0), round(tau1 / s1)
        c0 = c0 if c0 > lo else lo
        c1 = c1 if c1 > lo else lo
        return (c0 if c0 < hi else hi) * s0, (c1 if c1 < hi else hi) * s1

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


def coulomb_impulse_2(
    v0: float, v1: float, w00: float, w01: float, w11: float, c0: float, c1: float
) -> tuple[float, float, bool, bool]:
    """Coulomb friction torques over a step that stop the two joints where they can.

    Solves the velocity-level complementarity problem of Coulomb friction exactly:
    ``v_i' = v_i + (W tau_c)_i`` with ``W = h M^-1``, ``|tau_c_i| <= F_c_i``, ``v_i' = 0`` for a
    sticking joint and ``tau_c_i = -F_c_i sign(v_i')`` for a sliding one, by trying the four
    stick/slide combinations (most constrained first).

    Args:
        v0: joint1 velocity at the end of the step without Coulomb friction [rad/s].
        v1: the same for joint2 [rad/s].
        w00: ``(h M^-1)[0, 0]`` [s/(kg m^2)].
        w01: ``(h M^-1)[0, 1]`` [s/(kg m^2)].
        w11: ``(h M^-1)[1, 1]`` [s/(kg m^2)].
        c0: Coulomb friction torque of joint1 [Nm].
        c1: Coulomb friction torque of joint2 [Nm].

    Returns:
        ``(tau_c0, tau_c1, stick0, stick1)``: the signed friction torques acting on the joints
        over the step [Nm], and which joints end the step at rest.
    """
    det = w00 * w11 - w01 * w01
    # both stick: W tau = -v
    t0 = -(w11 * v0 - w01 * v1) / det
    t1 = -(w00 * v1 - w01 * v0) / det
    if abs(t0) <= c0 and abs(t1) <= c1:
        return t0, t1, True, True
    # joint1 slides, joint2 sticks
    for s0 in (1.0, -1.0):
        t0 = -c0 * s0
        t1 = -(v1 + w01 * t0) / w11
        if abs(t1) <= c1 and (v0 + w00 * t0 + w01 * t1) * s0 >= 0.0:
            return t0, t1, False, True
    # joint2 slides, joint1 sticks
    for s1 in (1.0, -1.0):
        t1 = -c1 * s1
        t0 = -(v0 + w01 * t1) / w00
        if abs(t0) <= c0 and (v1 + w01 * t0 + w11 * t1) * s1 >= 0.0:
            return t0, t1, True, False
    # both slide
    for s0 in (1.0, -1.0):
        for s1 in (1.0, -1.0):
            t0, t1 = -c0 * s0, -c1 * s1
            if (v0 + w00 * t0 + w01 * t1) * s0 >= 0.0 and (v1 + w01 * t0 + w11 * t1) * s1 >= 0.0:
                return t0, t1, False, False
    # Not reached for a positive-definite W; fall back on full friction against the motion.
    return -math.copysign(c0, v0), -math.copysign(c1, v1), False, False


def coulomb_impulse(
    v_free: np.ndarray, minv: np.ndarray, h: float, coulomb: np.ndarray
) -> np.ndarray:
    """Vector form of :func:`coulomb_impulse_2`: ``tau_c`` [Nm] for ``v_free`` [rad/s].

    Args:
        v_free: joint velocity at the end of the step without Coulomb friction [rad/s].
        minv: inverse joint-space inertia at the end of the step [1/(kg m^2)].
        h: step [s].
        coulomb: Coulomb friction torque per joint [Nm].
    """
    t0, t1, _, _ = coulomb_impulse_2(
        float(v_free[0]), float(v_free[1]), h * minv[0, 0], h * minv[0, 1], h * minv[1, 1],
        float(coulomb[0]), float(coulomb[1]),
    )
    return np.array((t0, t1))


class ArmPlant:
    """Motors, friction and rigid-body dynamics of the arm, integrated over one sample.

    State: joint angles ``q`` [rad], velocities ``v`` [rad/s], motor torque [Nm], time [s];
    ``a`` the joint acceleration at that time [rad/s^2].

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
        self._e = (0.0, 0.0, 0.0, 0.0, 1.0, 1.0)
        self._qb, self._vb, self._tb = np.zeros(2), np.zeros(2), np.zeros(2)
        # The tool's Jacobian and position at the end of the last sample, with the q they were
        # computed at (the next sample's first substep starts there).
        self._kin_q: np.ndarray | None = None
        self._kin_at = (0.0, 0.0)
        self._kin: tuple[float, ...] = ()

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

        Per substep ``h``: RK4 on the rigid body (ABA at each stage) with the motor torque of the
        exact lag solution at the stage times and the viscous friction at the stage velocities;
        the hand's force is evaluated at the start of the substep and held over it (its dynamics,
        a few Hz, are slow against the substep); the substep's displacement is applied with
        ``pinocchio.integrate`` (the RK4 stage points use the same map, which for the arm's two
        revolute joints is ``q + dq``); then the Coulomb friction impulse. The scalar arithmetic is
        unrolled over the two joints to keep the cost per sample small.

        Args:
            tau_cmd: commanded joint torques [Nm] (before D/A, lag and saturation).
            dt: sample period [s].
            hand: ``hand(t, x, y, xd, yd) -> (fx, fy)`` the force of the hand on the tool in
                base_link [N] at time ``t`` [s], tool position ``(x, y)`` [m] and velocity
                ``(xd, yd)`` [m/s], without the hand's inertial term; None when nothing touches
                the tool.
        """
        if not dt > 0.0:
            raise PlantError(f'dt must be > 0 s, got {dt!r}')
        model, data = self.model, self.data
        aba, integrate = pin.aba, pin.integrate
        qb, vb, tb = self._qb, self._vb, self._tb
        tq0, tq1 = self.motor.quantize_2(*np.asarray(tau_cmd, dtype=float).tolist())
        n = self.substeps
        h = dt / n
        half = 0.5 * h
        sixth = h / 6.0
        if self._decay_h != h or self._decay_tc is not self.motor.time_constant:
            e_half = self.motor.decay(half)
            lag = (self.motor.time_constant > 0.0).astype(float)
            self._e = (*e_half.tolist(), *(e_half * e_half).tolist(), *lag.tolist())
            self._decay_h, self._decay_tc = h, self.motor.time_constant
        eh0, eh1, ef0, ef1, lag0, lag1 = self._e
        b0, b1 = self.friction.viscous.tolist()
        fc0, fc1 = self.friction.coulomb.tolist()
        has_coulomb = fc0 > 0.0 or fc1 > 0.0
        q = self.q
        v0, v1 = self.v.tolist()
        t = self.time
        tm0, tm1 = self.motor.torque.tolist()
        fr0 = fr1 = 0.0
        for _ in range(n):
            q0, q1 = q.tolist()
            # Without lag (infinite bandwidth) the torque jumps to the command at once.
            d0, d1 = (tm0 - tq0) * lag0, (tm1 - tq1) * lag1
            c0, c1 = tq0, tq1
            if hand is not None:
                j00, j01, j10, j11, x, y = self._tool_kinematics(q, q0, q1)
                fx, fy = hand(t, x, y, j00 * v0 + j01 * v1, j10 * v0 + j11 * v1)
                c0 += j00 * fx + j10 * fy
                c1 += j01 * fx + j11 * fy
            # stage 1
            tb[0], tb[1] = c0 + d0 - b0 * v0, c1 + d1 - b1 * v1
            vb[0], vb[1] = v0, v1
            a10, a11 = aba(model, data, q, vb, tb).tolist()
            # stage 2
            v20, v21 = v0 + half * a10, v1 + half * a11
            m0, m1 = c0 + d0 * eh0, c1 + d1 * eh1
            qb[0], qb[1] = q0 + half * v0, q1 + half * v1
            vb[0], vb[1] = v20, v21
            tb[0], tb[1] = m0 - b0 * v20, m1 - b1 * v21
            a20, a21 = aba(model, data, qb, vb, tb).tolist()
            # stage 3
            v30, v31 = v0 + half * a20, v1 + half * a21
            qb[0], qb[1] = q0 + half * v20, q1 + half * v21
            vb[0], vb[1] = v30, v31
            tb[0], tb[1] = m0 - b0 * v30, m1 - b1 * v31
            a30, a31 = aba(model, data, qb, vb, tb).tolist()
            # stage 4
            v40, v41 = v0 + h * a30, v1 + h * a31
            qb[0], qb[1] = q0 + h * v30, q1 + h * v31
            vb[0], vb[1] = v40, v41
            tb[0], tb[1] = c0 + d0 * ef0 - b0 * v40, c1 + d1 * ef1 - b1 * v41
            a40, a41 = aba(model, data, qb, vb, tb).tolist()
            dq0 = sixth * (v0 + 2.0 * (v20 + v30) + v40)
            dq1 = sixth * (v1 + 2.0 * (v21 + v31) + v41)
            n0 = v0 + sixth * (a10 + 2.0 * (a20 + a30) + a40)
            n1 = v1 + sixth * (a11 + 2.0 * (a21 + a31) + a41)
            if has_coulomb:
                # Friction impulse over the substep (W = h M^-1 at its start); a constant torque
                # over h moves the joint by (h / 2) W tau_c; a joint held at rest does not move.
                (m00, m01), (_, m11) = pin.computeMinverse(model, data, q).tolist()
                w00, w01, w11 = m00 * h, m01 * h, m11 * h
                k0, k1, st0, st1 = coulomb_impulse_2(n0, n1, w00, w01, w11, fc0, fc1)
                dv0, dv1 = w00 * k0 + w01 * k1, w01 * k0 + w11 * k1
                n0 = 0.0 if st0 else n0 + dv0
                n1 = 0.0 if st1 else n1 + dv1
                dq0 = 0.0 if st0 and v0 == 0.0 else dq0 + half * dv0
                dq1 = 0.0 if st1 and v1 == 0.0 else dq1 + half * dv1
                fr0, fr1 = k0 - b0 * n0, k1 - b1 * n1
            else:
                fr0, fr1 = -b0 * n0, -b1 * n1
            vb[0], vb[1] = dq0, dq1
            q = integrate(model, q, vb)
            v0, v1 = n0, n1
            t += h
            # A convex combination of torques within the limits: the saturation holds.
            tm0, tm1 = tq0 + d0 * ef0, tq1 + d1 * ef1
        self.q = q
        self.v = np.array((v0, v1))
        self.friction_torque = np.array((fr0, fr1))
        self.motor.torque = np.array((tm0, tm1))
        self.time = t
        self.a = self._acceleration_at_end(hand, v0, v1, tm0, tm1, b0, b1, fc0, fc1)

    def cached_tool_position(self) -> tuple[float, float] | None:
        """The tool's position ``(x, y)`` at ``q`` [m] if the last update computed it, else None.

        It does when the hand acts on the tool (its force depends on the position).
        """
        q = self.q
        if q is self._kin_q and self._kin_at == tuple(q.tolist()):
            return self._kin[4], self._kin[5]
        return None

    def _tool_kinematics(self, q: np.ndarray, q0: float, q1: float) -> tuple[float, ...]:
        """``(J00, J01, J10, J11, x, y)``: the tool's linear Jacobian and position at ``q``.

        The end of a sample and the first substep of the next share their ``q`` (the same array,
        unchanged): computed once for both.
        """
        if q is self._kin_q and self._kin_at == (q0, q1):
            return self._kin
        model, data, tool = self.model, self.data, self.arm.tool_id
        (j00, j01), (j10, j11) = pin.computeFrameJacobian(model, data, q, tool, _LWA)[:2].tolist()
        x, y, _ = pin.updateFramePlacement(model, data, tool).translation.tolist()
        self._kin_q, self._kin_at = q, (q0, q1)
        self._kin = (j00, j01, j10, j11, x, y)
        return self._kin

    def _acceleration_at_end(
        self, hand: HandForce | None, v0: float, v1: float, tau0: float, tau1: float,
        b0: float, b1: float, fc0: float, fc1: float,
    ) -> np.ndarray:
        """Joint acceleration at the sample instant ``t`` [rad/s^2] (the state after a sample).

        ABA at the final state with the motor torque there (continuous through its lag), the
        viscous friction and the hand's force at the final state, and the Coulomb friction of the
        instant: ``-F_c sign(qd)`` for a sliding joint; for a joint at rest, the torque that keeps
        it at rest if it can (:func:`coulomb_impulse_2` on accelerations, ``W = M^-1``), else
        ``F_c`` against its acceleration. This is what the force sensor sees at ``t_k``; the
        difference of the last substep's velocities would be the acceleration half a substep
        earlier.

        Args:
            hand: as for :meth:`update`.
            v0: joint1 velocity at the end, ``v[0]`` [rad/s].
            v1: joint2 velocity at the end [rad/s].
            tau0: joint1 motor torque at the end [Nm].
            tau1: joint2 motor torque at the end [Nm].
            b0: joint1 viscous friction [Nm s/rad].
            b1: joint2 viscous friction [Nm s/rad].
            fc0: joint1 Coulomb friction [Nm].
            fc1: joint2 Coulomb friction [Nm].
        """
        model, data = self.model, self.data
        q = self.q
        tau0 -= b0 * v0
        tau1 -= b1 * v1
        if hand is not None:
            j00, j01, j10, j11, x, y = self._tool_kinematics(q, *q.tolist())
            fx, fy = hand(self.time, x, y, j00 * v0 + j01 * v1, j10 * v0 + j11 * v1)
            tau0 += j00 * fx + j10 * fy
            tau1 += j01 * fx + j11 * fy
        c0 = c1 = 0.0
        if fc0 > 0.0 or fc1 > 0.0:
            # A sliding joint's friction is known; only a joint at rest is left to the
            # complementarity problem (bound 0 for the sliding one).
            if v0 != 0.0:
                tau0 -= math.copysign(fc0, v0)
            else:
                c0 = fc0
            if v1 != 0.0:
                tau1 -= math.copysign(fc1, v1)
            else:
                c1 = fc1
        tb = self._tb
        tb[0], tb[1] = tau0, tau1
        a0, a1 = pin.aba(model, data, q, self.v, tb).tolist()
        if c0 > 0.0 or c1 > 0.0:
            (m00, m01), (_, m11) = pin.computeMinverse(model, data, q).tolist()
            k0, k1, _, _ = coulomb_impulse_2(a0, a1, m00, m01, m11, c0, c1)
            a0 += m00 * k0 + m01 * k1
            a1 += m01 * k0 + m11 * k1
        return np.array((a0, a1))

