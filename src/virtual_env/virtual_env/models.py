"""Force laws of the virtual environments (ROS-free, numpy/scipy only).

Every model gives the environment force ``F_e``: the force that the VE exerts on the body in
contact with it (the virtual object, or the tool), which is also the force the device must apply
to the operator's hand in impedance causality (the project's sign convention). The virtual
object obeys ``M x_dd = F_hand + F_e`` with ``F_hand`` the force of the hand on the tool.

- :class:`MBK`: ``F_e = -B x_d - K (x - x0)`` per axis, Wen's thesis eq 3.10
  (``-F_h - B X_d - K (X - X0) = M X_dd``, ``F_h = -F_hand``). At rest ``F_e = K (x0 - x)``.
- :class:`TwoSpring`: the mass block on two identical springs of Wen's thesis section 5.3.1
  (fig 5.4, eqs 5.1-5.6), exact non-linear geometry, plus the block's viscous damping ``-B x_d``.
- :class:`Wall`: unilateral spring-damper along a normal with Colgate's discrete damper,
  ``H(z) = K + B (z - 1) / (T z)`` (Bouri 2024; Colgate and Brown 1994), engaged only
  in penetration.
- :class:`Multisine`: no environment but a periodic force, ``F_e[k] = d r[k mod N]``, the
  multisine of Lee et al. 2004, eq 9 (``haptic_common.excitation``) along a direction ``d``: the
  excitation of identification (with the ``open_loop`` controller, ``F_cmd = F_e``) and the
  desired force of the isotropic-bandwidth runs (§3.1).

All positions and forces are (x, y) in base_link, [m] and [N].
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from haptic_common.excitation import multisine_period, random_phases, rising_amplitudes

__all__ = [
    'MBK',
    'Multisine',
    'TwoSpring',
    'Wall',
    'colgate_passivity_damping',
    'zoh_second_order',
]

# Below this spring length [m] the direction of a spring is undefined; its force is taken as 0.
MIN_SPRING_LENGTH = 1e-12


def zoh_second_order(m: float, b: float, k: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``m x_dd + b x_d + k x = u``.

    With the state ``s = [x, x_d]``, ``s_dot = A s + g u``, ``A = [[0, 1], [-k/m, -b/m]]``,
    ``g = [0, 1/m]``: ``s_{k+1} = Phi s_k + Gamma u_k``, ``Phi = e^{A dt}``,
    ``Gamma = int_0^dt e^{A t} dt g``, both read from the exponential of the augmented matrix
    ``[[A, g], [0, 0]] dt`` (Van Loan 1978).

    Args:
        m: mass [kg], > 0.
        b: damping [N s/m].
        k: stiffness [N/m].
        dt: sample period [s], > 0.

    Returns:
        ``Phi`` (2x2) and ``Gamma`` (2,).
    """
    aug = np.zeros((3, 3))
    aug[0, 1] = 1.0
    aug[1, 0] = -k / m
    aug[1, 1] = -b / m
    aug[1, 2] = 1.0 / m
    e = expm(aug * dt)
    return e[:2, :2].copy(), e[:2, 2].copy()


class MBK:
    """Mass-spring-damper environment per axis, Wen's thesis eq 3.10.

    ``M x_dd + B x_d + K (x - x0) = F_hand``; environment force ``F_e = -B x_d - K (x - x0)``;
    desired acceleration (eq 3.19 with the errata) ``x_dd_d = M^-1 (F_hand - B x_d - K (x - x0))``.

    Args:
        M: mass per axis [kg], > 0.
        B: damping per axis [N s/m].
        K: stiffness per axis [N/m].
        x0: rest position, base_link [m].
    """

    def __init__(self, M: np.ndarray, B: np.ndarray, K: np.ndarray, x0: np.ndarray) -> None:
        self.M = np.asarray(M, dtype=float)
        self.B = np.asarray(B, dtype=float)
        self.K = np.asarray(K, dtype=float)
        self.x0 = np.asarray(x0, dtype=float)
        self._zoh_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        # B, K, x0 as floats for the 2-axis paths (is_planar: every one of shape (2,)); per dt,
        # the ZOH coefficients of each axis (Phi_00, Phi_01, Phi_10, Phi_11, Gamma_0, Gamma_1)
        self.is_planar = self.B.shape == self.K.shape == self.x0.shape == self.M.shape == (2,)
        self._shape2 = (2,) if self.is_planar else None
        self._floats = (self.B.tolist(), self.K.tolist(), self.x0.tolist())
        self._zoh_floats: dict[float, list[tuple[float, ...]]] = {}

    def force(self, x: np.ndarray, xd: np.ndarray) -> np.ndarray:
        """Environment force ``-B x_d - K (x - x0)`` [N].

        Args:
            x: position, base_link [m].
            xd: velocity, base_link [m/s].
        """
        x, xd = np.asarray(x, dtype=float), np.asarray(xd, dtype=float)
        if x.shape == xd.shape == self._shape2:
            return np.array(self.force2(x.tolist(), xd.tolist()))
        return -self.B * xd - self.K * (x - self.x0)

    def force2(self, x: list[float], xd: list[float]) -> list[float]:
        """:meth:`force` on 2-axis floats: the same operations per axis, the same bits."""
        (b0, b1), (k0, k1), (r0, r1) = self._floats[:3]
        return [-b0 * xd[0] - k0 * (x[0] - r0), -b1 * xd[1] - k1 * (x[1] - r1)]

    def potential_energy(self, x: np.ndarray) -> float:
        """Energy stored in the springs ``sum K (x - x0)^2 / 2`` [J]."""
        d = np.asarray(x, dtype=float) - self.x0
        return float(0.5 * (self.K * d * d).sum())

    def potential_energy2(self, x: list[float]) -> float:
        """:meth:`potential_energy` of 2-axis floats (numpy sums 2 values as ``a + b``)."""
        _, (k0, k1), (r0, r1) = self._floats[:3]
        d0, d1 = x[0] - r0, x[1] - r1
        return 0.5 * (k0 * d0 * d0 + k1 * d1 * d1)

    def desired_acceleration(
        self, x: np.ndarray, xd: np.ndarray, f_hand: np.ndarray
    ) -> np.ndarray:
        """``M^-1 (F_hand - B x_d - K (x - x0))`` [m/s^2] (errata form of thesis eq 3.18/3.19)."""
        return (np.asarray(f_hand, dtype=float) + self.force(x, xd)) / self.M

    def _zoh(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        if dt not in self._zoh_cache:
            self._zoh_cache[dt] = tuple(
                np.stack(a) for a in zip(
                    *(zoh_second_order(self.M[i], self.B[i], self.K[i], dt) for i in range(2)),
                    strict=True,
                )
            )
        return self._zoh_cache[dt]

    def step2(self, x: list[float], xd: list[float], f_hand: list[float],
              dt: float) -> tuple[list[float], list[float]]:
        """:meth:`step` of 2-axis floats in floats: the same operations per axis, the same bits."""
        coefficients = self._zoh_floats.get(dt)
        if coefficients is None:
            # (the design of an extreme M, e.g. 1e-311 kg, overflows: the caller sees the state)
            with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
                phi, gamma = self._zoh(dt)
            coefficients = self._zoh_floats[dt] = [
                (*phi[i].reshape(-1).tolist(), *gamma[i].tolist()) for i in range(2)]
        x_next, v_next = [], []
        for (p00, p01, p10, p11, g0, g1), xi, vi, fi, ri in zip(
                coefficients, x, xd, f_hand, self._floats[2], strict=True):
            e = xi - ri
            x_next.append(ri + (p00 * e + p01 * vi + g0 * fi))
            v_next.append(p10 * e + p11 * vi + g1 * fi)
        return x_next, v_next

    def step(self, x: np.ndarray, xd: np.ndarray, f_hand: np.ndarray,
             dt: float) -> tuple[np.ndarray, np.ndarray]:
        """State after ``dt`` [s] with ``f_hand`` [N] held constant (exact ZOH, per axis)."""
        phi, gamma = self._zoh(dt)
        e = np.asarray(x, dtype=float) - self.x0
        v = np.asarray(xd, dtype=float)
        f = np.asarray(f_hand, dtype=float)
        e_next = phi[:, 0, 0] * e + phi[:, 0, 1] * v + gamma[:, 0] * f
        v_next = phi[:, 1, 0] * e + phi[:, 1, 1] * v + gamma[:, 1] * f
        return self.x0 + e_next, v_next


class Multisine:
    """A periodic force: ``F_e[k] = d r[k mod N]``, ``r`` one period of eq 9 (Lee et al. 2004).

    ``r[n] = sum_i b_i sin(2 pi bin_i n / N + alpha_i)``, ``alpha_i`` uniform in ``[0, 2 pi)``
    from ``seed``, ``b_i = amplitude sqrt(1 + (f_i / corner_hz)^2)`` (flat for ``corner_hz`` 0),
    ``f_i = bin_i f_s / N``. Sample ``k`` is the ``k``-th call of :meth:`force_at` since the
    model started.

    Args:
        bins: excited DFT bins, distinct integers in [1, N/2).
        period_samples: samples per period ``N``.
        sample_rate: ``f_s`` [Hz].
        amplitude: amplitude per line at low frequency [N].
        corner_hz: corner of the rising amplitudes [Hz]; 0 = flat.
        seed: seed of the phases.
        direction: ``d``, base_link [-].
    """

    def __init__(self, bins, period_samples: int, sample_rate: float, amplitude: float,
                 corner_hz: float, seed: int, direction) -> None:
        bins = np.asarray(bins, dtype=int)
        f = bins * float(sample_rate) / int(period_samples)
        amps = rising_amplitudes(f, amplitude, corner_hz)
        r = multisine_period(bins, period_samples, sample_rate, amps, random_phases(bins.size,
                                                                                   seed))
        self.frequencies_hz = f
        self.period = r
        self.values = np.outer(r, np.asarray(direction, dtype=float))

    def force_at(self, k: int) -> np.ndarray:
        """``F_e`` of sample ``k`` [N]."""
        return self.values[int(k) % len(self.values)].copy()

    def potential_energy(self, x: np.ndarray) -> float:  # noqa: ARG002
        """No energy is stored: 0 J."""
        return 0.0


class TwoSpring:
    """Mass block on two identical springs, Wen's thesis section 5.3.1 (fig 5.4), exact geometry.

    The springs (stiffness ``k``, rest length ``L``) are anchored at
    ``A_1 = s + L (cos a, sin a)`` and ``A_2 = s + L (cos a, -sin a)``, with ``s`` the start point
    and ``a`` the spring angle to the x axis of base_link: at the start point both springs have
    their rest length and the force is zero. With ``r_i = x - A_i`` the force of spring i on the
    block is ``-k (|r_i| - L) r_i / |r_i|`` (Hooke's law along the spring's current axis, no
    linearisation), the total force ``F = f_1 + f_2`` (eqs 5.5, 5.6), plus the block's viscous
    damping ``-B x_d``. Potential energy ``k sum (|r_i| - L)^2 / 2``.

    Near the start point the stiffness is ``k sum u_i u_i^T = diag(2 k cos^2 a, 2 k sin^2 a)``
    (``u_i`` the unit spring axes): 229 N/m in x and 687 N/m in y for the thesis' 60 deg.

    Args:
        k: stiffness of each spring [N/m].
        rest_length: rest length ``L`` of each spring [m], > 0.
        angle_deg: angle ``a`` of each spring to the x axis [deg].
        start: start point ``s`` of the block, base_link [m].
        B: viscous damping of the block per axis [N s/m].
    """

    def __init__(self, k: float, rest_length: float, angle_deg: float, start: np.ndarray,
                 B: np.ndarray | None = None) -> None:
        self.k = float(k)
        self.rest_length = float(rest_length)
        self.angle = math.radians(angle_deg)
        self.start = np.asarray(start, dtype=float)
        self.B = np.zeros(2) if B is None else np.asarray(B, dtype=float)
        c, s = math.cos(self.angle), math.sin(self.angle)
        self.anchors = np.array([
            self.start + self.rest_length * np.array([c, s]),
            self.start + self.rest_length * np.array([c, -s]),
        ])
        self._anchor_xy = [(float(p[0]), float(p[1])) for p in self.anchors]

    def _springs(self, x: np.ndarray) -> list[tuple[float, float, float]]:
        """``(r_x, r_y, |r|)`` of each spring at ``x``, in plain floats.

        The same operations as the vectorised form (``r = x - A_i``, ``sqrt(r_x^2 + r_y^2)``), in
        the same order: the same numbers, without numpy's overhead on 2-vectors (the RK4 of the
        block evaluates the force four times per substep).
        """
        x0, x1 = float(x[0]), float(x[1])
        out = []
        for a0, a1 in self._anchor_xy:
            r0, r1 = x0 - a0, x1 - a1
            out.append((r0, r1, math.sqrt(r0 * r0 + r1 * r1)))
        return out

    def _spring_force(self, r0: float, r1: float, length: float) -> tuple[float, float]:
        if not length > MIN_SPRING_LENGTH:
            return 0.0, 0.0
        c = -self.k * (length - self.rest_length) / length
        return c * r0, c * r1

    def spring_forces(self, x: np.ndarray) -> np.ndarray:
        """Force of each spring on the block at ``x`` [m], shape (2, 2) [N] (eqs 5.1-5.4)."""
        return np.array([self._spring_force(*spring) for spring in self._springs(x)])

    def elongations(self, x: np.ndarray) -> np.ndarray:
        """Length change ``|r_i| - L`` of each spring [m] (the thesis' ``Delta L_i``)."""
        return np.array([length - self.rest_length for _, _, length in self._springs(x)])

    def force(self, x: np.ndarray, xd: np.ndarray | None = None) -> np.ndarray:
        """Environment force ``f_1 + f_2 - B x_d`` [N] (eqs 5.5, 5.6 plus damping)."""
        (r0, r1, l1), (s0, s1, l2) = self._springs(x)
        f10, f11 = self._spring_force(r0, r1, l1)
        f20, f21 = self._spring_force(s0, s1, l2)
        f = np.array([f10 + f20, f11 + f21])
        if xd is not None:
            f = f - self.B * np.asarray(xd, dtype=float)
        return f

    def potential_energy(self, x: np.ndarray) -> float:
        """Energy stored in the two springs [J]."""
        (_, _, l1), (_, _, l2) = self._springs(x)
        d1, d2 = l1 - self.rest_length, l2 - self.rest_length
        return float(0.5 * self.k * (d1 * d1 + d2 * d2))


class Wall:
    """Unilateral virtual wall with Colgate's discrete damper (Bouri 2024; Colgate and Brown 1994).

    Penetration ``d = max(0, (p_w - x) . n)`` with ``p_w`` a point of the surface and ``n`` the
    outward unit normal. In penetration (``d_k > 0``) the wall pushes along ``n`` with
    ``F_k = n (K d_k + B (d_k - d_{k-1}) / T)``, i.e. ``H(z) = K + B (z - 1) / (T z)`` applied
    to the penetration (the damper is the backward difference of the penetration, which is zero
    outside); outside (``d_k = 0``) the force is zero. The sampled force acts as a zero-order hold.

    Args:
        position: point of the wall surface, base_link [m].
        normal: outward normal (from the wall into free space); normalised here.
        K: stiffness [N/m].
        B: virtual damping [N s/m].
    """

    def __init__(self, position: np.ndarray, normal: np.ndarray, K: float, B: float) -> None:
        self.position = np.asarray(position, dtype=float)
        n = np.asarray(normal, dtype=float)
        self.normal = n / np.linalg.norm(n)
        self.K = float(K)
        self.B = float(B)

    def penetration(self, x: np.ndarray) -> float:
        """Penetration depth along the normal [m]; 0 outside the wall."""
        return max(0.0, float((self.position - np.asarray(x, dtype=float)) @ self.normal))

    def force(self, x: np.ndarray, previous_penetration: float | None,
              dt: float) -> tuple[np.ndarray, float]:
        """Wall force at ``x`` [m] and the penetration, for the next call.

        Args:
            x: position of the body, base_link [m].
            previous_penetration: penetration at the previous sample [m]; None: no history (the
                damper term is zero this sample).
            dt: sample period ``T`` [s], > 0.

        Returns:
            Force on the body [N] and the penetration at ``x`` [m].
        """
        d = self.penetration(x)
        if d <= 0.0:
            return np.zeros(2), 0.0
        d_prev = d if previous_penetration is None else previous_penetration
        magnitude = self.K * d + self.B * (d - d_prev) / dt
        return magnitude * self.normal, d

    def force_filtered(self, x: np.ndarray, previous_penetration: float | None,
                       previous_velocity: float, dt: float, cutoff_hz: float
                       ) -> tuple[np.ndarray, float, float]:
        """Wall force with the damper's velocity low-passed (Bouri 2024: velocity filtering).

        ``v_k = a v_{k-1} + (1 - a) (d_k - d_{k-1}) / T``, ``a = tau / (tau + T)``,
        ``tau = 1 / (2 pi cutoff_hz)`` (backward Euler of ``1 / (tau s + 1)``); the force is
        ``n (K d_k + B v_k)`` inside, 0 outside (where the filter restarts at 0).

        Returns:
            Force on the body [N], the penetration and the filtered velocity, for the next call.
        """
        d = self.penetration(x)
        if d <= 0.0:
            return np.zeros(2), 0.0, 0.0
        d_prev = d if previous_penetration is None else previous_penetration
        tau = 1.0 / (2.0 * np.pi * cutoff_hz)
        a = tau / (tau + dt)
        v = a * previous_velocity + (1.0 - a) * (d - d_prev) / dt
        return (self.K * d + self.B * v) * self.normal, d, v

    def potential_energy(self, x: np.ndarray) -> float:
        """Energy stored in the wall spring ``K d^2 / 2`` [J]."""
        d = self.penetration(x)
        return 0.5 * self.K * d * d


def colgate_passivity_damping(K: float, B: float, dt: float) -> float:
    """Physical damping a device needs to render the wall passively: ``K T / 2 + |B|`` [N s/m].

    Colgate and Schenkel 1997 (as presented in Bouri 2024): the sampled wall
    ``H(z) = K + B (z - 1)/(T z)`` is passive iff the device's own damping ``b > K T / 2 + |B|``.

    Args:
        K: wall stiffness [N/m].
        B: wall virtual damping [N s/m].
        dt: sample period ``T`` [s].
    """
    return K * dt / 2.0 + abs(B)
