"""Realtime scheduling of the loop's thread (ROS-free): SCHED_FIFO priority and CPU affinity.

A haptic loop at 1 kHz has one period of 1 ms; under Linux's normal scheduler another runnable
thread on the same core can hold it for a whole time slice (a few ms), which is a deadline miss.
A lab PC gives the loop's thread a realtime priority (``SCHED_FIFO``) and, where it can, a core of
its own (``isolcpus``, then this thread's affinity), as ros2_control's realtime tools do. Only
the calling thread changes: the DDS threads, the recorder's writer and anything started earlier
keep the normal scheduler; threads started later by this one inherit it.

The kernel's realtime throttling (``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default)
keeps a runaway realtime thread from locking the machine.

A sleeping loop also waits for its core to wake: an idle CPU enters an idle state (a deep C-state
on a PC, a halt of the virtual CPU in a virtual machine) and the timer's interrupt must bring it
back. :func:`hold_cpu_latency` asks the kernel's power management (PM QoS,
``/dev/cpu_dma_latency``) for a wake-up latency bound as long as the request is held, as
``cyclictest`` does by default; 0 keeps idle CPUs polling (they then use a whole core each while
idle).
"""

from __future__ import annotations

import os
import struct
from collections.abc import Sequence
from typing import BinaryIO

from hil_bridge.errors import SignalLayerError

__all__ = ['RealtimeError', 'apply', 'check', 'hold_cpu_latency']

# The kernel's PM QoS interface for the CPUs' wake-up latency (a binary 32-bit value, held while
# the file stays open).
CPU_DMA_LATENCY = '/dev/cpu_dma_latency'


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


def hold_cpu_latency(latency_us: int, path: str = CPU_DMA_LATENCY) -> BinaryIO:
    """Ask that no CPU takes longer than ``latency_us`` [us] to wake, for as long as it is held.

    Returns:
        The open request: keep it while the loop runs; closing it (or the process ending)
        withdraws the request.

    Raises:
        ValueError: a negative latency.
        RealtimeError: the request could not be made (the file's permission, or no PM QoS).
    """
    latency_us = int(latency_us)
    if latency_us < 0:
        raise ValueError(f'cpu latency must be >= 0 us (0: idle CPUs poll), got {latency_us}')
    try:
        request = open(path, 'wb', buffering=0)  # noqa: SIM115 - held open by the caller
    except OSError as exc:
        raise RealtimeError(
            f'CPU wake-up latency {latency_us} us refused: {path}: {exc.strerror} (it needs '
            'write access, root by default, e.g. a udev rule giving the lab\'s group rw)') from exc
    try:
        request.write(struct.pack('i', latency_us))
    except OSError as exc:
        request.close()
        raise RealtimeError(f'CPU wake-up latency {latency_us} us refused: {path}: '
                            f'{exc.strerror}') from exc
    return request
