"""Realtime scheduling of the loop's thread (ROS-free): SCHED_FIFO priority and CPU affinity.

A haptic loop at 1 kHz has one period of 1 ms; under Linux's normal scheduler another runnable
thread on the same core can hold it for a whole time slice (a few ms), which is a deadline miss.
A lab PC gives the loop's thread a realtime priority (``SCHED_FIFO``) and, where it can, a core of
its own (``isolcpus``, then this thread's affinity), as ros2_control's realtime tools do. Only
the calling thread changes: the DDS threads, the recorder's writer and anything started earlier
keep the normal scheduler; threads started later by this one inherit it.

The kernel's realtime throttling (``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default)
keeps a runaway realtime thread from locking the machine.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from hil_bridge.errors import SignalLayerError

__all__ = ['RealtimeError', 'apply', 'check']


class RealtimeError(SignalLayerError):
    """The operating system refused the scheduling asked for (the reason says what it needs)."""


def check(priority: int, cpus: Sequence[int] = ()) -> tuple[int, list[int]]:
    """The priority and the sorted CPUs, once checked against what this machine has.

    Raises:
        ValueError: a priority outside 0-99 or a CPU this machine does not have.
    """
    priority = int(priority)
    if not 0 <= priority <= 99:
        raise ValueError(f'realtime priority must be 0 (normal scheduler) to 99, got {priority}')
    cpus = sorted({int(c) for c in cpus})
    count = os.cpu_count() or 1
    bad = [c for c in cpus if not 0 <= c < count]
    if bad:
        raise ValueError(f'cpus {bad} do not exist: this machine has CPUs 0 to {count - 1}')
    return priority, cpus


def apply(priority: int, cpus: Sequence[int] = ()) -> str:
    """Give the calling thread ``SCHED_FIFO`` ``priority`` (1-99; 0: leave it) and ``cpus``.

    Returns:
        What the thread runs with now, for the log.

    Raises:
        ValueError: as :func:`check`.
        RealtimeError: the operating system refused (permission, or no such CPU allowed).
    """
    priority, cpus = check(priority, cpus)
    if cpus:
        try:
            os.sched_setaffinity(0, cpus)
        except OSError as exc:
            raise RealtimeError(f'CPU affinity {cpus} refused: {exc.strerror}') from exc
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except PermissionError as exc:
            raise RealtimeError(
                f'SCHED_FIFO priority {priority} refused ({exc.strerror}): the user '
                'needs CAP_SYS_NICE or an rtprio limit (e.g. "@realtime - rtprio 99" in '
                '/etc/security/limits.conf)') from exc
        except OSError as exc:
            raise RealtimeError(f'SCHED_FIFO priority {priority} refused: '
                                f'{exc.strerror}') from exc
    policy = os.sched_getscheduler(0)
    name = {os.SCHED_FIFO: 'SCHED_FIFO', os.SCHED_OTHER: 'SCHED_OTHER'}.get(policy,
                                                                           f'policy {policy}')
    return (f'{name} priority {os.sched_getparam(0).sched_priority}, '
            f'CPUs {sorted(os.sched_getaffinity(0))}')
