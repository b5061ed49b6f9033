"""Time-domain passivity observer and controller at the device port (ROS-free).

Hannaford and Ryu 2002: the energy that has flowed into a one-port up to sample ``n`` is observed
as ``E_obs(n) = T sum_{k<=n} f(k) v(k)``; the port is passive while ``E_obs >= 0``. When it is
negative, the passivity controller adds a variable damper that dissipates the deficit over the
next sample: ``alpha(n) = -E_obs(n) / (T v(n)^2)``, ``f_pc(n) = -alpha(n) v(n)``.

Here the port is the one between the controller (with its virtual environment) and the device at
the motors, in joint space: the power the controller side absorbs is ``-tau . qd``, with ``tau``
the motor torque and ``qd`` the joint velocity. Over the sample ``[t_k-1, t_k]`` the observer
takes the work the motors did on the arm from the measured motor torques at both ends
(``/joint_states`` effort, the torque after the torque loop's lag) and the measured joint
displacement:

    E_obs(k) = E_obs(k-1) - (tau_m(k-1) + tau_m(k)) / 2 . (q(k) - q(k-1)),

i.e. the observer's ``T f v`` with ``v`` the backward-difference velocity of the sample and ``f``
the mean torque over it. (Pairing a zero-order-held force with the velocity of the *same* sample,
as a literal ``f(n) v(n)`` does, misses the energy the hold itself generates, the effect of
Colgate and Schenkel 1997.) Without measured torques the commanded torque of the previous sample,
held over the sample, is used.

The controller (``passivity_control: true``) adds, at sample k, the joint torque
``tau_pc = -alpha qd(k)``, ``alpha = min(-E_obs(k) / (T |qd(k)|^2), alpha_max)`` while
``E_obs(k) < 0`` [N m s/rad], and counts the energy it plans to dissipate ``alpha |qd|^2 T``.
Its effect on the energy is then observed at the next sample, like every other torque.

Usage::

    port = PortPassivity(control=True)
    s = port.update(q, dq, effort, dt, tau_command)    # each sample, before publishing
    torque = tau_command + s.torque_added              # s.energy, s.damping, s.dissipated
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from haptic_common.linalg import all_finite
from haptic_controllers.estimators import HapticControllerError

__all__ = ['DEFAULT_DAMPING_MAX', 'PassivityState', 'PortPassivity', 'TdpaError']

# Largest damping the passivity controller adds [N m s/rad]: about 2000 N s/m at the tool (lever
# 0.16 m); the torque guard clips what the motors cannot give.
DEFAULT_DAMPING_MAX = 50.0
# Joint speeds below this leave the damper off (alpha would be unbounded) [rad/s].
VELOCITY_FLOOR = 1e-6


class TdpaError(HapticControllerError):
    """Invalid passivity-controller parameters or inputs."""


@dataclass
class PassivityState:
    """Observer and controller at one sample.

    Attributes:
        energy: observed energy ``E_obs`` absorbed by the controller side [J].
        damping: damping ``alpha`` added this sample [N m s/rad].
        dissipated: energy the controller has planned to dissipate so far [J].
        torque_added: joint torque of the passivity controller [N m].
        active: the damper acts this sample.
    """

    energy: float
    damping: float
    dissipated: float
    torque_added: np.ndarray
    active: bool


class PortPassivity:
    """Passivity observer (and optional controller) of Hannaford and Ryu 2002 (module docstring).

    Args:
        control: add the variable damper when the observed energy is negative.
        damping_max: cap of the damper ``alpha`` [N m s/rad], > 0.
    """

    def __init__(self, control: bool = False, damping_max: float = DEFAULT_DAMPING_MAX) -> None:
        self.set_params(control, damping_max)
        self.reset()

    def set_params(self, control: bool, damping_max: float) -> None:
        """Change the controller's switch and cap (the observed energy is kept)."""
        if not (np.isfinite(damping_max) and damping_max > 0.0):
            raise TdpaError(f'passivity damping_max must be > 0 N m s/rad, got {damping_max}')
        self.control = bool(control)
        self.damping_max = float(damping_max)

    def reset(self) -> None:
        """Forget the history: the next sample starts the observation at 0 J."""
        self.energy = 0.0
        self.dissipated = 0.0
        self._q: np.ndarray | None = None
        self._tau: np.ndarray | None = None
        self._held: np.ndarray | None = None

    def update(self, q, dq, effort, dt: float, tau_command=None) -> PassivityState:
        """Observe the sample ending now and decide the damper for the next one.

        Args:
            q: measured joint angles at t_k [rad].
            dq: backward-difference joint velocity at t_k [rad/s].
            effort: measured motor torques at t_k [N m] (empty/None: not measured).
            dt: sample period [s], > 0.
            tau_command: torque the law commands at t_k [N m] (held over the next sample;
                used for the work when no torque is measured).
        """
        if not dt > 0.0:
            raise TdpaError(f'dt must be > 0 s, got {dt}')
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        tau = None if effort is None or len(effort) == 0 else np.asarray(effort, float)[:len(q)]
        checked = (q, dq) if tau is None else (q, dq, tau)
        if not (dq.shape == q.shape == (q.shape if tau is None else tau.shape)
                and all_finite(*checked)):
            for name, v in zip(('q', 'dq', 'effort'), checked, strict=False):
                if v.shape != q.shape or not all_finite(v):
                    raise TdpaError(f'{name} must be {len(q)} finite values, got {v}')
        if self._q is not None:
            dqk = q - self._q
            if tau is not None and self._tau is not None:
                work = 0.5 * float((self._tau + tau) @ dqk)
            elif self._held is not None:
                work = float(self._held @ dqk)
            else:
                work = 0.0
            self.energy -= work
        alpha = 0.0
        speed2 = float(dq @ dq)
        if self.control and self.energy < 0.0 and speed2 > VELOCITY_FLOOR ** 2:
            alpha = min(-self.energy / (dt * speed2), self.damping_max)
        added = -alpha * dq
        self.dissipated += alpha * speed2 * dt
        self._q = q.copy()
        self._tau = None if tau is None else tau.copy()
        if tau_command is not None:
            self._held = np.asarray(tau_command, dtype=float) + added
        return PassivityState(self.energy, alpha, self.dissipated, added, alpha > 0.0)
