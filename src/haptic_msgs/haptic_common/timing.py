"""Sample clock and exact-time synchronisation of the loop's inputs (ROS-free).

Stamps are integer nanoseconds. The device stamps its samples by accumulating an integer period,
``t_k+1 = t_k + period_ns(sample_rate)``, ``t_1 = period_ns(sample_rate)`` (so that a change of
``sample_rate`` at run time takes effect at the next sample); every other node stamps its outputs
with its inputs' stamp. For rates whose period is a whole number of nanoseconds (1000, 800, 500
and 200 Hz: 1, 1.25, 2 and 5 ms) this equals ``sample_stamp_ns(k, sample_rate)``,
``round(k * 1e9 / sample_rate)`` computed exactly with rationals.
"""

from __future__ import annotations

import struct
from collections import OrderedDict
from collections.abc import Callable, Hashable
from fractions import Fraction
from typing import Any

__all__ = ['ExactTimeSync', 'cdr_stamp_ns', 'period_ns', 'sample_stamp_ns', 'MIN_SAMPLE_RATE',
           'MAX_SAMPLE_RATE']

MIN_SAMPLE_RATE = 50.0
MAX_SAMPLE_RATE = 10000.0
# CDR encapsulation header, then the stamp of a std_msgs/Header.
_CDR_HEADER = 4
_TIME_LE = struct.Struct('<iI')
_TIME_BE = struct.Struct('>iI')


def period_ns(sample_rate: float) -> int:
    """Sample period [ns] at ``sample_rate`` [Hz], rounded to the nanosecond."""
    return int(round(1e9 / sample_rate))


def sample_stamp_ns(k: int, sample_rate: float) -> int:
    """Stamp of sample ``k`` [ns] for a loop at ``sample_rate`` [Hz]."""
    period = Fraction(10**9) / Fraction(sample_rate).limit_denominator(10**6)
    return int(round(k * period))


def cdr_stamp_ns(data: bytes | memoryview) -> int:
    """Stamp [ns] of a serialized message whose first field is a builtin_interfaces/Time.

    The first field of a std_msgs/Header (and of rosgraph_msgs/Clock) is ``int32 sec`` then
    ``uint32 nanosec``, right after the 4-byte CDR encapsulation header (whose second byte is odd
    for little-endian data), so the stamp is read without deserializing the message.

    Raises:
        ValueError: fewer than 12 bytes.
    """
    if len(data) < _CDR_HEADER + _TIME_LE.size:
        raise ValueError(f'serialized message of {len(data)} bytes is too short for a stamp')
    little = data[0] == 0 and data[1] in (1, 3)
    sec, nanosec = (_TIME_LE if little else _TIME_BE).unpack_from(data, _CDR_HEADER)
    return sec * 1_000_000_000 + nanosec


class ExactTimeSync:
    """Calls back when every named input of one stamp has arrived (message_filters' ExactTime).

    Inputs of a stamp older than the newest completed stamp are dropped and counted, as are
    stamps evicted when more than ``queue_size`` are pending.

    Args:
        names: the inputs to synchronise, e.g. ``('joint_states', 'wrench')``.
        callback: called as ``callback(stamp_ns, {name: message})``.
        queue_size: pending stamps kept at most.
    """

    def __init__(
        self,
        names: tuple[Hashable, ...],
        callback: Callable[[int, dict[Hashable, Any]], None],
        queue_size: int = 50,
    ) -> None:
        if not names:
            raise ValueError('ExactTimeSync needs at least one input name')
        if queue_size < 1:
            raise ValueError(f'queue_size must be >= 1, got {queue_size}')
        self.names = tuple(names)
        self.callback = callback
        self.queue_size = queue_size
        self._pending: OrderedDict[int, dict[Hashable, Any]] = OrderedDict()
        self.last_stamp: int | None = None
        self.dropped = 0

    def reset(self) -> None:
        """Forget the pending inputs (counters are kept)."""
        self._pending.clear()
        self.last_stamp = None

    def add(self, name: Hashable, stamp_ns: int, msg: Any) -> None:
        """Add the input ``name`` of stamp ``stamp_ns``; fires the callback when complete."""
        if name not in self.names:
            raise KeyError(f'unknown input {name!r}; known: {self.names}')
        last = self.last_stamp
        if last is not None and stamp_ns <= last:
            self.dropped += 1
            return
        pending = self._pending
        slot = pending.get(stamp_ns)
        if slot is None:
            slot = pending[stamp_ns] = {}
        slot[name] = msg
        if len(slot) == len(self.names):
            del pending[stamp_ns]
            if pending:  # older incomplete stamps are dropped (none in lockstep)
                for old in [s for s in pending if s < stamp_ns]:
                    del pending[old]
                    self.dropped += 1
            self.last_stamp = stamp_ns
            self.callback(stamp_ns, slot)
            return
        while len(pending) > self.queue_size:
            pending.popitem(last=False)
            self.dropped += 1
