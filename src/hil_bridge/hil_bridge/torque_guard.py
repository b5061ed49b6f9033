"""Torque guard: the last check of a torque command before the motors (ROS-free).

Wen's thesis, section 4.7: "only torque commands within the spec limit can be applied" (NSK motors:
88.2 Nm and 9.8 Nm, section 4.2.2), and the D/A channels are cleared before every run and must not
keep a torque after the program stops. Rules, applied in this order to every command:

1. wrong length (number of efforts differs from the joints, or from the names) -> zero ("length");
2. joint names that are not a permutation of the guarded joints -> zero ("names");
3. a NaN effort -> zero ("nan"); an infinite effort -> zero ("inf");
4. the software emergency stop is engaged (``enabled`` False) -> zero ("disabled");
5. an effort beyond its limit -> clipped to ``+-limit`` ("clip"); else forwarded ("none").

Commands passing rules 1-3 are *valid* and feed the watchdog. The loop clock is given by
:meth:`TorqueGuard.tick` (one call per sample, e.g. per ``/joint_states`` stamp): before the first
valid command ("startup", from the second sample on: the motors start at zero torque and in
lockstep the controller's first command is on its way for the first stamp) and once more than
``watchdog_timeout_samples`` samples have passed without a valid command ("stale"), the tick
itself returns a zero command stamped with the sample.
:meth:`TorqueGuard.shutdown` returns the final zero command ("shutdown").

Usage::

    guard = TorqueGuard(('joint1', 'joint2'), default_torque_limits(), watchdog_timeout_samples=10)
    out = guard.tick(stamp_ns)              # None, or a zero command to send
    out = guard.command(names, efforts, stamp_ns)   # always a command to send
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from haptic_common.joints import JointOrderError, values_by_name
from hil_bridge.errors import SignalLayerError

__all__ = [
    'GuardConfigError',
    'GuardOutput',
    'TorqueGuard',
    'INTERVENTIONS',
    'configured_torque_limits',
    'default_torque_limits',
    'DEFAULT_WATCHDOG_TIMEOUT_SAMPLES',
]

# Samples of the loop clock without a valid command before the watchdog zeroes the torque.
DEFAULT_WATCHDOG_TIMEOUT_SAMPLES = 10
# The kinds of intervention, as in haptic_msgs/GuardStatus.intervention.
INTERVENTIONS = (
    'none', 'clip', 'nan', 'inf', 'names', 'length', 'stale', 'disabled', 'startup', 'shutdown'
)


class GuardConfigError(SignalLayerError):
    """Joint names, limits or watchdog timeout the guard cannot work with."""



def default_torque_limits() -> tuple[float, ...]:
    """The motors' peak torques per joint [Nm] (thesis 4.2.2): the effort limits of the URDF.

    :func:`haptic_device_sim.arm.urdf_torque_limits`, imported on first use (it loads the arm's
    model) so that the reports and the fault suite start without it.
    """
    from haptic_device_sim.arm import urdf_torque_limits

    return urdf_torque_limits()


def configured_torque_limits(params: Mapping[str, Any] | None) -> tuple[float, ...]:
    """The limits a torque_guard node with the parameters ``params`` enforces [Nm].

    Its ``torque_limits`` when set, else :func:`default_torque_limits`.
    """
    value = (params or {}).get('torque_limits')
    if value is None:
        return default_torque_limits()
    return tuple(float(v) for v in value)

@dataclass(frozen=True)
class GuardOutput:
    """A command the guard sends, and why.

    Attributes:
        stamp_ns: stamp of the command [ns] (the command's, or the loop sample's for a tick).
        effort: torque to send per guarded joint, in the guard's joint order [Nm].
        requested: torque asked for per joint [Nm] (NaN where the command was unusable).
        intervention: one of :data:`INTERVENTIONS`.
    """

    stamp_ns: int
    effort: tuple[float, ...]
    requested: tuple[float, ...]
    intervention: str


@dataclass
class GuardCounts:
    """Interventions since start [samples]."""

    clip: int = 0
    nan: int = 0
    inf: int = 0
    names: int = 0
    length: int = 0
    stale: int = 0
    disabled: int = 0
    startup: int = 0
    shutdown: int = 0
    valid: int = 0


@dataclass
class TorqueGuard:
    """Limits, validity checks, watchdog and emergency stop of the torque commands.

    Args:
        joint_names: guarded joints, in the order of the output.
        torque_limits: per-joint limit [Nm], > 0.
        watchdog_timeout_samples: samples of the loop clock without a valid command after which
            zero torque is sent [samples], >= 1.
    """

    joint_names: tuple[str, ...]
    torque_limits: tuple[float, ...]
    watchdog_timeout_samples: int = DEFAULT_WATCHDOG_TIMEOUT_SAMPLES
    enabled: bool = True
    counts: GuardCounts = field(default_factory=GuardCounts)

    def __post_init__(self) -> None:
        self.joint_names = tuple(self.joint_names)
        self.torque_limits = tuple(float(x) for x in self.torque_limits)
        if not self.joint_names or len(set(self.joint_names)) != len(self.joint_names):
            raise GuardConfigError(f'joint names must be distinct and given: {self.joint_names}')
        if len(self.torque_limits) != len(self.joint_names):
            raise GuardConfigError(
                f'{len(self.torque_limits)} torque limits for {len(self.joint_names)} joints'
            )
        for name, lim in zip(self.joint_names, self.torque_limits, strict=True):
            if not math.isfinite(lim) or lim <= 0.0:
                raise GuardConfigError(f'torque limit of {name} must be finite and > 0 Nm: {lim}')
        self.set_params(watchdog_timeout_samples=self.watchdog_timeout_samples)
        self.reset()

    def reset(self) -> None:
        """Back to the start: no valid command yet (counters are kept)."""
        self.samples_since_valid = 0
        self.last_valid_stamp: int | None = None
        self.last_tick_stamp: int | None = None
        self.last_sent_stamp: int | None = None

    def set_params(self, watchdog_timeout_samples: int | None = None) -> None:
        """Change the watchdog timeout [samples] (>= 1); applies at the next sample."""
        if watchdog_timeout_samples is not None:
            t = watchdog_timeout_samples
            if isinstance(t, bool) or int(t) != t or t < 1:
                raise GuardConfigError(
                    f'watchdog_timeout_samples must be an integer >= 1, got {t!r}'
                )
            self.watchdog_timeout_samples = int(t)

    @property
    def n_joints(self) -> int:
        """Number of guarded joints."""
        return len(self.joint_names)

    def _zero(self, stamp_ns: int, requested: tuple[float, ...], why: str) -> GuardOutput:
        setattr(self.counts, why, getattr(self.counts, why) + 1)
        self.last_sent_stamp = stamp_ns
        return GuardOutput(stamp_ns, (0.0,) * self.n_joints, requested, why)

    def tick(self, stamp_ns: int) -> GuardOutput | None:
        """One sample of the loop clock: zero command on startup or stale commands, else None.

        A stamp not newer than the previous tick is ignored (returns None).
        """
        if self.last_tick_stamp is not None and stamp_ns <= self.last_tick_stamp:
            return None
        self.last_tick_stamp = stamp_ns
        if self.last_valid_stamp is None or stamp_ns > self.last_valid_stamp:
            self.samples_since_valid += 1
        nothing = (math.nan,) * self.n_joints
        if self.last_valid_stamp is None:
            # The motors start at zero torque; from the second sample without any valid command
            # the guard sends zero itself. Not on the first: in lockstep the controller's first
            # command is on its way for that very stamp and must not be pre-empted.
            if self.samples_since_valid <= 1:
                return None
            return self._zero(stamp_ns, nothing, 'startup')
        if self.samples_since_valid > self.watchdog_timeout_samples:
            return self._zero(stamp_ns, nothing, 'stale')
        return None

    def command(
        self, names: Sequence[str], effort: Sequence[float], stamp_ns: int
    ) -> GuardOutput:
        """Check one command; returns what to send in its place, stamped ``stamp_ns``.

        Args:
            names: joint names of the command (empty means the guard's order).
            effort: torque per joint [Nm].
            stamp_ns: stamp of the command [ns].
        """
        n = self.n_joints
        effort = [float(e) for e in effort]
        names = list(names)
        nothing = (math.nan,) * n
        if len(effort) != n or (names and len(names) != len(effort)):
            return self._zero(stamp_ns, nothing, 'length')
        if names and tuple(names) != self.joint_names:  # the guard's order needs no reordering
            try:
                effort = values_by_name(names, effort, self.joint_names, field='effort',
                                        exact=True, unnamed=True).tolist()
            except JointOrderError:
                return self._zero(stamp_ns, nothing, 'names')
        requested = tuple(effort)
        if not all(map(math.isfinite, effort)):
            if any(math.isnan(e) for e in effort):
                return self._zero(stamp_ns, requested, 'nan')
            return self._zero(stamp_ns, requested, 'inf')
        self.counts.valid += 1
        self.samples_since_valid = 0
        if self.last_valid_stamp is None or stamp_ns > self.last_valid_stamp:
            self.last_valid_stamp = stamp_ns
        if not self.enabled:
            return self._zero(stamp_ns, requested, 'disabled')
        sent = tuple([
            max(-lim, min(lim, e)) for e, lim in zip(effort, self.torque_limits, strict=True)
        ])
        self.last_sent_stamp = stamp_ns
        if sent != requested:
            self.counts.clip += 1
            return GuardOutput(stamp_ns, sent, requested, 'clip')
        return GuardOutput(stamp_ns, sent, requested, 'none')

    def set_enabled(self, enabled: bool) -> GuardOutput | None:
        """Engage (False) or release (True) the emergency stop.

        Returns a zero command stamped with the newest sample when the stop is engaged and no
        command has been sent for that sample yet (so a device applying its newest command stops
        now); else None, and the next command is replaced by zero.
        """
        self.enabled = bool(enabled)
        if (
            not self.enabled
            and self.last_tick_stamp is not None
            and self.last_sent_stamp != self.last_tick_stamp
        ):
            return self._zero(self.last_tick_stamp, (math.nan,) * self.n_joints, 'disabled')
        return None

    def shutdown(self) -> GuardOutput:
        """The zero command to send when the guard stops (clears the D/A, thesis 4.7)."""
        stamp = self.last_tick_stamp if self.last_tick_stamp is not None else 0
        return self._zero(stamp, (math.nan,) * self.n_joints, 'shutdown')
