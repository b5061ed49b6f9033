"""Sample stamps: integer-ns periods, exact for the thesis' sample rates (section 5.4.4)."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from haptic_common.timing import ExactTimeSync, period_ns, sample_stamp_ns


def test_stamp_periods_are_exact_for_the_thesis_rates():
    for rate, period in ((1000.0, 1_000_000), (800.0, 1_250_000), (500.0, 2_000_000),
                         (200.0, 5_000_000)):
        assert period_ns(rate) == period
        assert all(k * period == sample_stamp_ns(k, rate) for k in (1, 7, 10**6, 10**9))


class _ReferenceSync:
    """message_filters' ExactTime policy, written plainly (the reference of the tests below)."""

    def __init__(self, names, queue_size):
        self.names, self.queue_size = tuple(names), queue_size
        self.pending: dict[int, dict] = {}  # insertion order: oldest first
        self.last = None
        self.dropped = 0
        self.fired: list = []

    def add(self, name, stamp, msg):
        if self.last is not None and stamp <= self.last:
            self.dropped += 1
            return
        self.pending.setdefault(stamp, {})[name] = msg
        if len(self.pending[stamp]) == len(self.names):
            slot = self.pending.pop(stamp)
            for old in [s for s in self.pending if s < stamp]:
                del self.pending[old]
                self.dropped += 1
            self.last = stamp
            self.fired.append((stamp, slot))
            return
        while len(self.pending) > self.queue_size:
            del self.pending[next(iter(self.pending))]
            self.dropped += 1


def test_exact_sync_fires_once_per_complete_stamp_and_drops_the_older():
    fired = []
    sync = ExactTimeSync(('a', 'b'), lambda s, m: fired.append((s, dict(m))))
    sync.add('a', 2, 'a2')
    sync.add('a', 1, 'a1')
    sync.add('b', 2, 'b2')  # stamp 2 complete: stamp 1 (incomplete, older) is dropped
    assert fired == [(2, {'a': 'a2', 'b': 'b2'})] and sync.dropped == 1
    sync.add('b', 1, 'b1')  # older than the newest complete stamp
    assert sync.dropped == 2 and sync.last_stamp == 2
    with pytest.raises(KeyError, match='unknown input'):
        sync.add('c', 3, None)


@settings(max_examples=200, deadline=None)
@given(events=st.lists(st.tuples(st.sampled_from('abc'), st.integers(0, 12)), max_size=60),
       queue_size=st.integers(1, 4))
def test_exact_sync_follows_the_exact_time_policy(events, queue_size):
    # Random arrivals (out of order, repeated, missing inputs) against the plain reference.
    fired = []
    sync = ExactTimeSync(('a', 'b', 'c'), lambda s, m: fired.append((s, dict(m))),
                         queue_size=queue_size)
    ref = _ReferenceSync(('a', 'b', 'c'), queue_size)
    for k, (name, stamp) in enumerate(events):
        sync.add(name, stamp, k)
        ref.add(name, stamp, k)
        assert (sync.dropped, sync.last_stamp) == (ref.dropped, ref.last)
        assert list(sync._pending.items()) == list(ref.pending.items())
    assert fired == ref.fired
