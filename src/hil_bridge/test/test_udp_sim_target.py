"""udp_sim_target's link faults (FaultyLink) and its record of the applied D/A codes."""

import time

import numpy as np

from hil_bridge.udp_sim_target import FaultyLink, LinkFaults, SimTarget, TargetSample

FRAMES = [bytes([i]) * 8 for i in range(200)]


def _through(link, frames=FRAMES):
    out = []
    for f in frames:
        out += link.outgoing(f)
    return out


def test_a_link_without_faults_passes_every_frame_once_in_order():
    link = FaultyLink()
    assert _through(link) == FRAMES
    assert not any(link.drop_incoming() for _ in range(100))
    assert (link.frames_dropped, link.frames_duplicated, link.frames_corrupted,
            link.frames_reordered, link.commands_dropped) == (0, 0, 0, 0, 0)


def test_each_fault_does_what_it_says_and_is_counted():
    silent = FaultyLink(LinkFaults(drop_rate=1.0))
    assert _through(silent) == [] and silent.frames_dropped == len(FRAMES)
    assert all(silent.drop_incoming() for _ in range(10)) and silent.commands_dropped == 10
    # every frame held back and sent after the next one: pairs swapped
    swapped = FaultyLink(LinkFaults(reorder_rate=1.0))
    assert _through(swapped, FRAMES[:4]) == [FRAMES[1], FRAMES[0], FRAMES[3], FRAMES[2]]
    assert swapped.frames_reordered == 2
    doubled = FaultyLink(LinkFaults(duplicate_rate=1.0))
    assert _through(doubled, FRAMES[:3]) == [f for f in FRAMES[:3] for _ in (0, 1)]
    corrupt = FaultyLink(LinkFaults(corrupt_rate=1.0))
    for frame, sent in zip(FRAMES, _through(corrupt), strict=True):
        diff = [a ^ b for a, b in zip(frame, sent, strict=True) if a != b]
        assert diff == [0x10]  # one byte, one bit flipped
    assert corrupt.frames_corrupted == len(FRAMES)


def test_rates_are_seeded_and_near_their_value():
    faults = LinkFaults(drop_rate=0.05, duplicate_rate=0.01, seed=1)
    frames = FRAMES * 50  # 10,000
    a, b = FaultyLink(faults), FaultyLink(faults)
    assert _through(a, frames) == _through(b, frames)  # same seed, same link
    # binomial, n = 10,000: 5 % +- 4 sigma (0.9 %), 1 % of the 95 % passed +- 4 sigma
    assert abs(a.frames_dropped / len(frames) - 0.05) < 0.009
    assert abs(a.frames_duplicated / (len(frames) - a.frames_dropped) - 0.01) < 0.004


def test_a_target_window_replaces_the_faults_of_its_link():
    target = SimTarget(_Model(), port=0, faults=LinkFaults(seed=3))
    try:
        target.faults = LinkFaults(drop_rate=1.0)
        assert target.link.faults.drop_rate == 1.0
        assert target.link.outgoing(b'x') == [] and target.frames_dropped == 1
        assert target.counts()['frames_dropped'] == 1
    finally:
        target.stop()


class _Model:
    def __init__(self):
        self.k = 0

    def reset(self):
        return TargetSample(0, (0, 0), (0, 0))

    def step(self, codes):  # noqa: ARG002
        self.k += 1
        return TargetSample(self.k, (0, 0), (0, 0))


def test_a_realtime_target_records_every_step_with_its_wall_time():
    target = SimTarget(_Model(), port=0, mode='realtime', command_timeout=0.05, record=True)
    t0 = time.monotonic()
    target.start()
    time.sleep(0.2)
    target.stop()
    log = target.applied_log
    assert len(log) == target.steps > 0
    times = np.array([t for t, *_ in log])
    assert np.all(np.diff(times) >= 0) and times[0] >= t0
    # nobody commanded it: every step at zero torque, nothing stale (no command ever came)
    assert all(c is None and s == 0 and m == 0 for _, c, s, m in log)
