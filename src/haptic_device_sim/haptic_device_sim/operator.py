"""The operator's hand: an impedance coupling the tool point to a voluntary motion (ROS-free).

Second-order hand model (the inertia-reduction paper section II.A, Keemink et al. 2018 Fig. 5:
``Z_h = m_h s^2 + b_h s + k_h``).
While the hand grips the handle its mass ``m_h`` moves with the tool (the plant carries it as a
point mass at the tool) and its muscles pull the tool towards the voluntary hand position
``x_v(t)``::

    F_hand = k_h (x_v - x) + b_h (xd_v - xd) + F_ext               force of the hand on the tool
    F_int  = m_h xdd - F_hand                                       force of the device on the hand

``F_int`` is what the force sensor measures (the project's sign convention). ``F_ext`` is an
extra force the operator applies to the handle (``/operator/wrench``); it acts even when the hand
does not grip (a push), while the impedance and the mass act only while ``grip`` is true. All
vectors are in base_link [m, m/s, m/s^2, N].

Profiles of the voluntary motion: :class:`HoldProfile`, :class:`WaypointProfile`,
:class:`SinusoidProfile`, :class:`FollowProfile`.

Usage::

    hand = OperatorHand(m_h=1.0, b_h=10.0, k_h=300.0)
    hand.set_profile(SinusoidProfile(amplitude=0.02, frequency_hz=0.5, direction=(1, 0)))
    hand.reset(x_tool, t0=0.0)
    f = hand.force(t, x, xd)               # integrated by the plant at the substep rate
"""

from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from haptic_device_sim.errors import DeviceSimError

__all__ = [
    'FollowProfile',
    'HoldProfile',
    'OperatorError',
    'OperatorHand',
    'PROFILES',
    'SinusoidProfile',
    'WaypointProfile',
]

PROFILES = ('hold', 'waypoints', 'sinusoid', 'follow')
# Farthest target of the 'follow' profile from the base accepted [m]: the arm reaches 0.38 m.
MAX_TARGET_DISTANCE_M = 1.0


class OperatorError(DeviceSimError):
    """An operator parameter or profile is invalid."""


def _points(values: Sequence[float], name: str) -> np.ndarray:
    a = np.asarray(values, dtype=float).reshape(-1)
    if a.size % 2 or not np.isfinite(a).all():
        raise OperatorError(
            f'{name} must be a flat list x1, y1, x2, y2, ... of finite values [m], got {values!r}'
        )
    return a.reshape(-1, 2)


def _same_instant(t: float, t_last: float) -> bool:
    """True when ``t`` is the instant a profile last computed (its state is kept for it).

    Per sample the plant (at the end of the sample and at the start of the next), the
    interaction force and the sample's hand target ask for the same instant. 0.0 is
    never taken for -0.0 (whose sine has the other sign): no instant 0 is kept.
    """
    return t == t_last and t != 0.0


class _Profile(ABC):
    """Voluntary hand motion ``x_v(t), xd_v(t)``, ``t`` since the profile started [s]."""

    def start(self, x0: np.ndarray) -> None:
        """Begin at the hand position ``x0`` [m]."""
        self.x0 = np.array(x0, dtype=float)

    @abstractmethod
    def target(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Voluntary position [m] and velocity [m/s] at ``t`` [s] since the start."""

    def state(self, t: float) -> tuple[float, float, float, float]:
        """``(x, y, xd, yd)`` of :meth:`target` as floats [m, m/s]."""
        x, xd = self.target(t)
        return float(x[0]), float(x[1]), float(xd[0]), float(xd[1])


class HoldProfile(_Profile):
    """Hold each point for its duration, then stay at the last; no points: hold the start.

    Args:
        points: flat list ``x1, y1, x2, y2, ...`` in base_link [m].
        durations: time at each point [s] (one per point).
    """

    def __init__(self, points: Sequence[float] = (), durations: Sequence[float] = ()) -> None:
        self.points = _points(points, 'hold points')
        d = np.asarray(durations, dtype=float).reshape(-1)
        if d.size != len(self.points) or np.any(~np.isfinite(d)) or np.any(d < 0):
            raise OperatorError(
                f'hold durations must be one time >= 0 s per point ({len(self.points)}), '
                f'got {list(durations)!r}'
            )
        self.ends = np.cumsum(d)
        self.x0 = np.zeros(2)

    def start(self, x0: np.ndarray) -> None:
        """See :meth:`_Profile.start`."""
        super().start(x0)
        points = self.points if len(self.points) else self.x0[None, :]
        self._states = [(float(p[0]), float(p[1]), 0.0, 0.0) for p in points]
        self._ends = self.ends.tolist()

    def state(self, t: float) -> tuple[float, float, float, float]:
        """See :meth:`_Profile.state`."""
        i = bisect.bisect_right(self._ends, t)
        return self._states[min(i, len(self._states) - 1)]

    def target(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """See :meth:`_Profile.target`."""
        x, y, _, _ = self.state(t)
        return np.array((x, y)), np.zeros(2)


class WaypointProfile(_Profile):
    """Straight segments from the start through the waypoints at a constant speed, then hold.

    Args:
        waypoints: flat list ``x1, y1, x2, y2, ...`` in base_link [m].
        speed: speed along the path [m/s] (> 0).
    """

    def __init__(self, waypoints: Sequence[float], speed: float) -> None:
        self.waypoints = _points(waypoints, 'waypoints')
        if not (math.isfinite(speed) and speed > 0.0):
            raise OperatorError(f'waypoint speed must be > 0 m/s, got {speed!r}')
        self.speed = float(speed)
        self.start(np.zeros(2))

    def start(self, x0: np.ndarray) -> None:
        """See :meth:`_Profile.start`."""
        super().start(x0)
        self.path = np.vstack([self.x0[None, :], self.waypoints])
        seg = np.diff(self.path, axis=0)
        self.lengths = np.linalg.norm(seg, axis=1)
        self.arc = np.concatenate([[0.0], np.cumsum(self.lengths)])
        with np.errstate(invalid='ignore', divide='ignore'):
            self.units = np.where(self.lengths[:, None] > 0, seg / self.lengths[:, None], 0.0)
        self._t = math.nan

    def state(self, t: float) -> tuple[float, float, float, float]:
        """See :meth:`_Profile.state` (computed once per instant, see _same_instant)."""
        if not _same_instant(t, self._t):
            self._t, self._state = t, super().state(t)
        return self._state

    def target(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """See :meth:`_Profile.target`."""
        s = self.speed * t
        if len(self.lengths) == 0 or s >= self.arc[-1]:
            return self.path[-1], np.zeros(2)
        i = int(np.searchsorted(self.arc, s, side='right')) - 1
        u = self.units[i]
        return self.path[i] + (s - self.arc[i]) * u, self.speed * u


class SinusoidProfile(_Profile):
    """``x_v = c + A sin(2 pi f t) u``, centred on the start position.

    Args:
        amplitude: amplitude [m].
        frequency_hz: frequency [Hz].
        direction: direction ``u`` in base_link (normalised here).
    """

    def __init__(
        self, amplitude: float, frequency_hz: float, direction: Sequence[float] = (1.0, 0.0)
    ) -> None:
        u = np.asarray(direction, dtype=float).reshape(-1)
        if u.shape != (2,) or not np.isfinite(u).all() or np.linalg.norm(u) == 0.0:
            raise OperatorError(f'sinusoid direction must be a non-zero [x, y], got {direction!r}')
        if not (math.isfinite(amplitude) and amplitude >= 0.0):
            raise OperatorError(f'sinusoid amplitude must be >= 0 m, got {amplitude!r}')
        if not (math.isfinite(frequency_hz) and frequency_hz >= 0.0):
            raise OperatorError(f'sinusoid frequency must be >= 0 Hz, got {frequency_hz!r}')
        self.u = u / np.linalg.norm(u)
        self._u = tuple(self.u.tolist())
        self.amplitude = float(amplitude)
        self.omega = 2.0 * math.pi * float(frequency_hz)
        self.x0 = np.zeros(2)
        self._t = math.nan

    def state(self, t: float) -> tuple[float, float, float, float]:
        """See :meth:`_Profile.state`."""
        # Asked several times per instant (see _same_instant): computed once.
        if _same_instant(t, self._t):
            return self._state
        w = self.omega
        s = self.amplitude * math.sin(w * t)
        c = self.amplitude * w * math.cos(w * t)
        u0, u1 = self._u
        self._t = t
        self._state = (self._c0 + s * u0, self._c1 + s * u1, c * u0, c * u1)
        return self._state

    def start(self, x0: np.ndarray) -> None:
        """See :meth:`_Profile.start`."""
        super().start(x0)
        self._c0, self._c1 = self.x0.tolist()
        self._t = math.nan

    def target(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """See :meth:`_Profile.target`."""
        w = self.omega
        return (
            self.x0 + (self.amplitude * math.sin(w * t)) * self.u,
            (self.amplitude * w * math.cos(w * t)) * self.u,
        )


class FollowProfile(_Profile):
    """Follow an externally given target (``/operator/target``), velocity 0; start: hold."""

    def start(self, x0: np.ndarray) -> None:
        """See :meth:`_Profile.start`."""
        super().start(x0)
        self.set_target(self.x0)

    def set_target(self, x: Sequence[float]) -> None:
        """New voluntary position in base_link [m]."""
        p = np.asarray(x, dtype=float).reshape(-1)[:2]
        if p.shape != (2,) or not np.isfinite(p).all() or np.hypot(*p) > MAX_TARGET_DISTANCE_M:
            raise OperatorError(f'operator target must be a finite [x, y] in m within '
                                f'{MAX_TARGET_DISTANCE_M:g} m of the base, got {x!r}')
        self.point = p
        self._state = (float(p[0]), float(p[1]), 0.0, 0.0)

    def state(self, t: float) -> tuple[float, float, float, float]:  # noqa: ARG002
        """See :meth:`_Profile.state`."""
        return self._state

    def target(self, t: float) -> tuple[np.ndarray, np.ndarray]:  # noqa: ARG002
        """See :meth:`_Profile.target`."""
        return self.point, np.zeros(2)


class OperatorHand:
    """Impedance model of the operator's hand and arm gripping the handle (module docstring).

    Args:
        m_h: effective mass of the hand and arm at the handle [kg].
        b_h: damping [N s/m].
        k_h: stiffness [N/m].
        grip: True while the hand holds the handle.
    """

    def __init__(self, m_h: float, b_h: float, k_h: float, grip: bool = True) -> None:
        self.set_impedance(m_h, b_h, k_h)
        self.grip = bool(grip)
        self.profile: _Profile = HoldProfile()
        self.t0 = 0.0
        self.external_force = np.zeros(2)
        self.profile.start(np.zeros(2))

    def set_impedance(self, m_h: float, b_h: float, k_h: float) -> None:
        """Set the hand's mass [kg], damping [N s/m] and stiffness [N/m] (all >= 0, finite)."""
        for name, value in (('m_h', m_h), ('b_h', b_h), ('k_h', k_h)):
            if not (math.isfinite(value) and value >= 0.0):
                raise OperatorError(f'{name} must be finite and >= 0, got {value!r}')
        self.m_h, self.b_h, self.k_h = float(m_h), float(b_h), float(k_h)

    @property
    def external_force(self) -> np.ndarray:
        """Extra force of the operator on the handle, base_link [N]."""
        return np.array(self._external)

    @external_force.setter
    def external_force(self, f: Sequence[float]) -> None:
        self._external = (float(f[0]), float(f[1]))

    @property
    def acts(self) -> bool:
        """True when the hand exerts a force on the tool (it grips, or pushes with F_ext)."""
        return self.grip or self._external != (0.0, 0.0)

    @property
    def payload(self) -> float:
        """Mass the hand adds at the tool [kg]: ``m_h`` while gripping, else 0."""
        return self.m_h if self.grip else 0.0

    def set_profile(
        self, profile: _Profile, x_start: np.ndarray | None = None, t0: float = 0.0
    ) -> None:
        """Switch to ``profile`` from ``x_start`` (default: the current target) at time ``t0``."""
        if x_start is None:
            x_start = self.profile.target(t0 - self.t0)[0]
        self.profile = profile
        self.t0 = float(t0)
        profile.start(np.asarray(x_start, dtype=float))

    def reset(self, x_start: np.ndarray, t0: float = 0.0) -> None:
        """Restart the profile at the hand position ``x_start`` [m] at time ``t0`` [s]."""
        self.t0 = float(t0)
        self.profile.start(np.asarray(x_start, dtype=float))

    def target(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Voluntary position [m] and velocity [m/s] at plant time ``t`` [s]."""
        return self.profile.target(t - self.t0)

    def force(self, t: float, x: float, y: float, xd: float, yd: float) -> tuple[float, float]:
        """Force of the hand on the tool without its inertial term, base_link [N].

        Args:
            t: plant time [s].
            x: tool position along base_link x [m].
            y: tool position along base_link y [m].
            xd: tool velocity along x [m/s].
            yd: tool velocity along y [m/s].
        """
        fx, fy = self._external
        if not self.grip:
            return fx, fy
        xv, yv, xdv, ydv = self.profile.state(t - self.t0)
        k, b = self.k_h, self.b_h
        return k * (xv - x) + b * (xdv - xd) + fx, k * (yv - y) + b * (ydv - yd) + fy

    def interaction_force(
        self, t: float, x: np.ndarray, xd: np.ndarray, xdd: np.ndarray
    ) -> np.ndarray:
        """Force the device applies to the hand, base_link [N] (what the force sensor measures)."""
        x0, x1 = np.asarray(x, dtype=float).tolist()
        xd0, xd1 = np.asarray(xd, dtype=float).tolist()
        xdd0, xdd1 = np.asarray(xdd, dtype=float).tolist()
        return np.array(self.interaction_force_2(t, x0, x1, xd0, xd1, xdd0, xdd1))

    def interaction_force_2(
        self, t: float, x: float, y: float, xd: float, yd: float, xdd: float, ydd: float
    ) -> tuple[float, float]:
        """Scalar form of :meth:`interaction_force` (positions, velocities, accelerations).

        Args:
            t: plant time [s].
            x: tool position along base_link x [m].
            y: tool position along y [m].
            xd: tool velocity along x [m/s].
            yd: tool velocity along y [m/s].
            xdd: tool acceleration along x [m/s^2].
            ydd: tool acceleration along y [m/s^2].
        """
        if not self.grip:
            fx, fy = self._external
            return -fx, -fy
        fx, fy = self.force(t, x, y, xd, yd)
        return self.m_h * xdd - fx, self.m_h * ydd - fy
