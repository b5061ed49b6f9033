"""Torque guard core: Wen's thesis section 4.7 (limits 88.2 / 9.8 Nm, D/A cleared)."""

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil_bridge.torque_guard import (
    GuardConfigError,
    TorqueGuard,
    default_torque_limits,
)

JOINTS = ('joint1', 'joint2')
MS = 1_000_000


def _guard(timeout=3):
    return TorqueGuard(JOINTS, default_torque_limits(), watchdog_timeout_samples=timeout)


def _run_valid(guard, k):
    assert guard.tick(k * MS) is None or k == 0
    return guard.command(JOINTS, [1.0, 0.5], k * MS)


def test_startup_zero_until_first_valid_command():
    g = _guard()
    # first sample: the motors are at zero and the controller's first command is awaited
    assert g.tick(0) is None
    for k in range(1, 3):
        out = g.tick(k * MS)
        assert out.effort == (0.0, 0.0) and out.intervention == 'startup'
        assert out.stamp_ns == k * MS
        assert g.counts.startup == k
    out = g.command(JOINTS, [1.0, -2.0], 2 * MS)
    assert out.intervention == 'none' and out.effort == (1.0, -2.0) and out.stamp_ns == 2 * MS
    assert g.tick(3 * MS) is None


@pytest.mark.parametrize(
    ('names', 'effort', 'kind'),
    [
        (JOINTS, [math.nan, 1.0], 'nan'),
        (JOINTS, [1.0, math.inf], 'inf'),
        (JOINTS, [-math.inf, 0.0], 'inf'),
        (('joint1', 'elbow'), [1.0, 1.0], 'names'),
        (('joint1', 'joint1'), [1.0, 1.0], 'names'),
        (JOINTS, [1.0], 'length'),
        (JOINTS, [1.0, 2.0, 3.0], 'length'),
        (('joint1',), [1.0, 2.0], 'length'),
    ],
)
def test_faulty_command_replaced_by_zero_with_its_stamp(names, effort, kind):
    g = _guard()
    g.tick(0)
    g.command(JOINTS, [1.0, 1.0], 0)
    g.tick(MS)
    before = getattr(g.counts, kind)
    out = g.command(names, effort, MS)
    assert out.effort == (0.0, 0.0)
    assert out.stamp_ns == MS
    assert out.intervention == kind
    assert getattr(g.counts, kind) == before + 1


def test_permuted_names_reordered():
    g = _guard()
    out = g.command(('joint2', 'joint1'), [0.5, 2.0], 0)
    assert out.effort == (2.0, 0.5) and out.intervention == 'none'


def _bits(values):
    return [struct.pack('<d', v) for v in values]


@settings(max_examples=100, deadline=None)
@given(effort=st.lists(st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [88.2, -88.2, 9.8, -9.8, 0.0, -0.0, 1e300]), min_size=2, max_size=2))
def test_a_command_in_the_guards_order_is_checked_as_a_reordered_one(effort):
    # Names in the guard's order (or none) skip the reordering; the result must be that of the
    # general path, which reorders a permuted command: the same efforts (bit for bit), the
    # same intervention and counts.
    outs, counts = [], []
    for names, values in ((JOINTS, effort), ((), effort),
                          (JOINTS[::-1], effort[::-1])):
        g = _guard()
        out = g.command(names, values, MS)
        outs.append((out.intervention, _bits(out.effort), _bits(out.requested), out.stamp_ns))
        counts.append(g.counts)
    assert outs[0] == outs[1] == outs[2]
    assert counts[0] == counts[1] == counts[2]


def test_over_limit_clipped_per_joint():
    g = _guard()
    out = g.command(JOINTS, [100.0, -12.0], 0)
    assert out.intervention == 'clip'
    lim = default_torque_limits()
    assert out.effort == (lim[0], -lim[1])
    assert out.requested == (100.0, -12.0)
    assert g.counts.clip == 1
    out = g.command(JOINTS, [lim[0], -lim[1]], MS)
    assert out.intervention == 'none' and g.counts.clip == 1


def test_watchdog_zero_after_timeout_samples_then_recovers():
    g = _guard(timeout=3)
    g.tick(0)
    g.command(JOINTS, [1.0, 1.0], 0)
    # samples 1..3 without command: within the timeout
    for k in (1, 2, 3):
        assert g.tick(k * MS) is None
    out = g.tick(4 * MS)  # the 4th sample without a valid command
    assert out.intervention == 'stale' and out.effort == (0.0, 0.0) and out.stamp_ns == 4 * MS
    assert g.counts.stale == 1
    assert g.tick(5 * MS).intervention == 'stale'
    assert g.counts.stale == 2
    assert g.command(JOINTS, [1.0, 1.0], 5 * MS).intervention == 'none'
    assert g.tick(6 * MS) is None


def test_invalid_commands_do_not_feed_the_watchdog():
    g = _guard(timeout=2)
    g.tick(0)
    g.command(JOINTS, [1.0, 1.0], 0)
    for k in (1, 2):
        assert g.tick(k * MS) is None
        g.command(JOINTS, [math.nan, 1.0], k * MS)
    assert g.tick(3 * MS).intervention == 'stale'


def test_command_before_tick_of_same_stamp():
    g = _guard(timeout=1)
    g.tick(0)
    for k in range(1, 5):
        g.command(JOINTS, [1.0, 1.0], k * MS)  # the command may overtake the clock
        assert g.tick(k * MS) is None
        assert g.samples_since_valid == 0


def test_disable_and_enable():
    g = _guard()
    g.tick(0)
    g.command(JOINTS, [1.0, 1.0], 0)
    g.tick(MS)
    out = g.set_enabled(False)  # nothing sent yet for sample 1: zero now
    assert out.intervention == 'disabled' and out.stamp_ns == MS and out.effort == (0.0, 0.0)
    assert g.counts.disabled == 1
    out = g.command(JOINTS, [1.0, 1.0], MS)
    assert out.intervention == 'disabled' and out.effort == (0.0, 0.0)
    assert g.counts.disabled == 2
    # disabled commands are still valid: no stale zero while the controller runs
    g.tick(2 * MS)
    assert g.set_enabled(True) is None
    assert g.command(JOINTS, [1.0, 1.0], 2 * MS).effort == (1.0, 1.0)
    # engaging after the sample's command went out: the next command is zeroed
    assert g.set_enabled(False) is None
    assert g.command(JOINTS, [1.0, 1.0], 3 * MS).effort == (0.0, 0.0)


def test_shutdown_zero_with_last_sample_stamp():
    g = _guard()
    g.tick(0)
    g.command(JOINTS, [3.0, 1.0], 0)
    g.tick(7 * MS)
    out = g.shutdown()
    assert out.effort == (0.0, 0.0) and out.intervention == 'shutdown' and out.stamp_ns == 7 * MS
    assert g.counts.shutdown == 1


def test_duplicate_tick_ignored():
    g = _guard()
    assert g.tick(0) is None
    assert g.tick(MS) is not None
    assert g.tick(MS) is None
    assert g.counts.startup == 1


@pytest.mark.parametrize(
    ('kwargs', 'word'),
    [
        ({'joint_names': ('a',), 'torque_limits': (1.0, 2.0)}, 'torque limits'),
        ({'joint_names': ('a', 'a'), 'torque_limits': (1.0, 2.0)}, 'distinct'),
        ({'joint_names': JOINTS, 'torque_limits': (0.0, 2.0)}, '> 0'),
        ({'joint_names': JOINTS, 'torque_limits': (1.0, 2.0),
          'watchdog_timeout_samples': 0}, '>= 1'),
    ],
)
def test_invalid_configuration(kwargs, word):
    with pytest.raises(GuardConfigError, match=word):
        TorqueGuard(**kwargs)
