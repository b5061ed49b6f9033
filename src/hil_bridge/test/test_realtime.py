"""hil_bridge.realtime: SCHED_FIFO priority and CPU affinity of the calling thread only."""

from __future__ import annotations

import os
import struct
import threading

import pytest

from hil_bridge import realtime


def _in_a_thread(fn):
    """fn() in a new thread (its scheduling changes only that thread): its result or error."""
    out = {}

    def run():
        try:
            out['value'] = fn()
        except Exception as exc:  # noqa: BLE001 - handed back to the test
            out['error'] = exc

    t = threading.Thread(target=run)
    t.start()
    t.join()
    return out


def test_check_refuses_what_the_machine_cannot_do():
    with pytest.raises(ValueError, match='0 \\(normal scheduler\\) to 99, got 100'):
        realtime.check(100)
    with pytest.raises(ValueError, match=f'this machine has CPUs 0 to {os.cpu_count() - 1}'):
        realtime.check(0, [0, os.cpu_count()])
    assert realtime.check(5, [0, 0]) == (5, [0])


def test_priority_zero_and_no_cpus_leave_the_thread_as_it_is():
    before = (os.sched_getscheduler(0), sorted(os.sched_getaffinity(0)))
    text = realtime.apply(0, [])
    assert (os.sched_getscheduler(0), sorted(os.sched_getaffinity(0))) == before
    assert text.startswith('SCHED_OTHER priority 0')


def test_fifo_and_affinity_of_one_thread_or_the_reason_it_was_refused():
    main_policy = os.sched_getscheduler(0)
    out = _in_a_thread(lambda: realtime.apply(10, [0]))
    if 'value' in out:  # permitted (root or CAP_SYS_NICE): that thread only
        assert out['value'] == 'SCHED_FIFO priority 10, CPUs [0]'
    else:
        assert isinstance(out['error'], realtime.RealtimeError)
        assert 'CAP_SYS_NICE' in str(out['error']) or 'affinity' in str(out['error'])
    assert os.sched_getscheduler(0) == main_policy  # the calling thread here is unchanged


def test_a_refusal_names_what_the_user_needs(monkeypatch):
    def refuse(*_args):
        raise PermissionError(1, 'Operation not permitted')

    monkeypatch.setattr(os, 'sched_setscheduler', refuse)
    with pytest.raises(realtime.RealtimeError, match='needs CAP_SYS_NICE or an rtprio limit'):
        realtime.apply(50)


def test_cpu_latency_request_is_the_kernels_binary_value(tmp_path):
    """PM QoS (/dev/cpu_dma_latency) takes a 32-bit native integer, held while the file is open."""
    target = tmp_path / 'cpu_dma_latency'
    target.write_bytes(b'')
    request = realtime.hold_cpu_latency(50, path=str(target))
    request.close()
    assert target.read_bytes() == struct.pack('i', 50)
    with pytest.raises(ValueError, match='must be >= 0 us'):
        realtime.hold_cpu_latency(-1, path=str(target))
    with pytest.raises(realtime.RealtimeError, match='needs write access'):
        realtime.hold_cpu_latency(0, path=str(tmp_path / 'missing' / 'cpu_dma_latency'))


def test_cpu_latency_held_then_withdrawn_on_this_machine():
    def current() -> int:  # the kernel's aggregate: the strictest request held
        with open(realtime.CPU_DMA_LATENCY, 'rb') as f:
            return struct.unpack('i', f.read(4))[0]

    try:
        before = current()
        request = realtime.hold_cpu_latency(0)
    except (OSError, realtime.RealtimeError) as exc:  # no PM QoS here, or no access
        pytest.skip(str(exc))
    try:
        assert current() == 0
    finally:
        request.close()
    assert current() == before
