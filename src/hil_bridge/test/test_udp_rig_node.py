"""udp_rig node against small in-test targets on loopback: conversion, losses, silence."""

import contextlib
import math
import socket
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from haptic_msgs.msg import AnalogReading, LoopTiming
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from haptic_common.lockstep import LockstepDevice, LockstepHold
from haptic_common.ros_util import ns_to_stamp, stamp_to_ns
from haptic_common.testing import NodeHarness
from hil_bridge.udp_protocol import (
    FLAG_ENABLE,
    FLAG_LOCKSTEP,
    NO_SEQUENCE,
    CommandFrame,
    RigConversion,
    StateFrame,
    decode_command,
    decode_state,
    encode_command,
    encode_state,
)
from hil_bridge.udp_rig_node import UdpRigNode
from hil_bridge.udp_sim_target import LinkFaults, SimTarget, TargetSample

MS = 1_000_000
BITS = 16  # a narrow counter, so that the test crosses its wrap-around
EFFORT = (10.0, -1.0)


class CountingModel:
    """A fake rig: each step moves joint1 by its D/A code and joint2 by minus it (counts)."""

    def __init__(self):
        self.start = (2**BITS - 40, 7)  # joint1 just below the counter's wrap

    def reset(self):
        self.t = MS
        self.enc = list(self.start)
        self.adc = [1000, -2000]
        return TargetSample(self.t, tuple(self.enc), tuple(self.adc))

    def step(self, codes):
        c = (0, 0) if codes is None else codes
        self.t += MS
        self.enc = [self.enc[0] + c[0] // 50, self.enc[1] - c[1] // 50]
        self.adc = [self.adc[0] + 1, self.adc[1] - 1]
        return TargetSample(self.t, tuple(self.enc), tuple(self.adc))


class Harness(NodeHarness):
    """The rig node plus a controller that answers each sample with EFFORT."""

    io_name = 'controller'
    spin_timeout = 10.0
    spin_step = 0.005

    def setup(self, target_port, **params):
        overrides = [Parameter('target_port', value=target_port),
                     Parameter('local_port', value=0),
                     Parameter('resolver.counter_bits', value=BITS),
                     Parameter('status_period_samples', value=50)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.node = self.add(UdpRigNode, parameter_overrides=overrides)
        self.cmd = self.publisher(JointState, '/device/torque_cmd')
        self.answer = True
        self.js = self.record(JointState, '/joint_states', callback=self._on_js)
        self.raw = self.record(AnalogReading, '/force_sensor/raw')
        self.clock = self.record(Clock, '/clock')
        self.timing = self.record(LoopTiming, '/device/timing')
        self.status = self.record(DiagnosticArray, '/udp_rig/status')
        self.wait_for_matched(self.cmd, self.node._pub_joints, self.node._pub_status,
                              self.node._pub_raw)

    def _on_js(self, msg):
        if self.answer:
            cmd = JointState(name=['joint1', 'joint2'], effort=list(EFFORT))
            cmd.header.stamp = msg.header.stamp
            self.cmd.publish(cmd)

    def recv(self, sock, timeout=2.0):
        """A datagram from the fake target's socket, spinning the graph meanwhile."""
        sock.settimeout(0.002)
        end = time.monotonic() + timeout
        while True:
            try:
                return sock.recvfrom(2048)
            except TimeoutError:
                assert time.monotonic() < end, 'no datagram'
                self.executor.spin_once(timeout_sec=0.002)


def test_conversion_and_lockstep_exchange():
    model = CountingModel()
    target = SimTarget(model, port=0, counter_bits=BITS).start()
    h = Harness(target.port)
    try:
        assert h.node.start()
        h.spin_until(lambda: len(h.js) >= 30)
        conv = RigConversion()
        code1, code2 = conv.dac_codes(EFFORT)
        assert (code1, code2) == (round(10.0 / conv.dac_lsb[0]), round(-1.0 / conv.dac_lsb[1]))
        for k, msg in enumerate(h.js[:30]):
            # target time: sample 1 at 1 ms
            assert stamp_to_ns(msg.header.stamp) == (k + 1) * MS
            # unwrapped through the 16-bit wrap (joint1 starts 40 counts below it)
            counts = np.array([model.start[0] - 2**BITS + k * (code1 // 50),
                               model.start[1] - k * (code2 // 50)])
            np.testing.assert_allclose(msg.position, counts * 2 * math.pi
                                       / np.array([614400, 409600]), rtol=0, atol=1e-15)
            if k:
                np.testing.assert_allclose(
                    msg.velocity, (np.array(msg.position) - h.js[k - 1].position) / 1e-3,
                    rtol=1e-12)
                # effort: the D/A torque the target applied over the previous period
                np.testing.assert_allclose(msg.effort, conv.torque((code1, code2)))
            else:
                assert list(msg.effort) == [0.0, 0.0]
        # the raw counter wrapped from 2^16 - 1 to 0 at sample 10: the position goes on
        assert h.js[20].position[0] > 0 > h.js[0].position[0]
        raw = h.raw[5]
        assert list(raw.counts) == [1005, -2005]
        np.testing.assert_allclose(raw.voltage, np.array([1005, -2005]) * 10.0 / 2**16)
        assert raw.header.frame_id == 'tool' and list(raw.channel_names) == ['fx', 'fy']
        assert stamp_to_ns(h.clock[3].clock) == 4 * MS
        assert h.timing[5].command_age_samples == 0 and h.timing[5].clock_mode == 'lockstep'
        counts = h.node.link_counts()
        assert counts['frames_lost'] == counts['frames_duplicated'] == 0
        assert counts['commands_sent'] >= 29
    finally:
        h.close()
        target.stop()


def test_drops_and_duplicates_keep_running_and_are_counted():
    model = CountingModel()
    target = SimTarget(model, port=0, counter_bits=BITS, command_timeout=0.01,
                       faults=LinkFaults(drop_rate=0.05, duplicate_rate=0.01, seed=4)).start()
    h = Harness(target.port)
    try:
        h.node.start()
        h.spin_until(lambda: len(h.js) >= 600, timeout=60.0)
        counts = h.node.link_counts()
        assert counts['frames_lost'] > 0
        assert counts['frames_duplicated'] > 0
        assert counts['target_missed_commands'] > 0
        # duplicates are the target's duplicated frames that arrived; losses its dropped states
        assert counts['frames_duplicated'] <= target.frames_duplicated
        assert counts['frames_lost'] <= target.frames_dropped
        stamps = [stamp_to_ns(m.header.stamp) for m in h.js]
        assert stamps == sorted(set(stamps))  # never twice, never backwards
        h.spin_until(lambda: h.status and int(dict(
            (kv.key, kv.value) for kv in h.status[-1].status[0].values)['frames_lost']) > 0)
        last = h.status[-1].status[0]
        assert last.level == DiagnosticStatus.WARN
        assert {'frames_lost', 'frames_duplicated', 'frames_reordered'} <= {
            kv.key for kv in last.values}
    finally:
        h.close()
        target.stop()


def test_target_silence_stops_the_loop_safely():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(('127.0.0.1', 0))
    sock.settimeout(2.0)
    h = Harness(sock.getsockname()[1], target_timeout=0.2)
    try:
        h.node.start()
        hello, host = h.recv(sock)
        assert decode_command(hello).state_sequence == NO_SEQUENCE
        for seq in range(3):
            sock.sendto(encode_state(StateFrame(seq, (seq + 1) * MS, (0, 0), (0, 0))), host)
            cmd = decode_command(h.recv(sock)[0])
            assert cmd.state_sequence == seq and cmd.enable
        h.spin_until(lambda: len(h.js) == 3)
        # the target goes silent: within target_timeout (+ the poll period) the loop stops
        t0 = time.monotonic()
        disable = decode_command(h.recv(sock)[0])
        assert time.monotonic() - t0 < 0.2 + 0.2
        assert not disable.enable and disable.dac_counts == (0, 0)
        h.spin_until(lambda: h.status and h.status[-1].status[0].level == DiagnosticStatus.ERROR)
        assert h.node.silent and h.node.link_counts()['silences'] == 1
        # frames after the silence are not published until ~/start
        sock.sendto(encode_state(StateFrame(3, 4 * MS, (0, 0), (0, 0))), host)
        h.spin_for(0.2, step=0.01)
        assert len(h.js) == 3
        # a command for an unknown stamp is refused
        bad = JointState(name=['joint1', 'joint2'], effort=[1.0, 1.0])
        bad.header.stamp = ns_to_stamp(123)
        n = h.node.refused_commands
        h.cmd.publish(bad)
        h.spin_until(lambda: h.node.refused_commands > n)
    finally:
        h.close()
        sock.close()


@pytest.mark.parametrize('effort', [[math.nan, 0.0], [1.0], [1e9, 0.0]])
def test_commands_checked_and_clipped_to_the_dac(effort):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(('127.0.0.1', 0))
    sock.settimeout(2.0)
    h = Harness(sock.getsockname()[1])
    h.answer = False
    try:
        h.node.start()
        _, host = h.recv(sock)
        sock.sendto(encode_state(StateFrame(0, MS, (0, 0), (0, 0))), host)
        h.spin_until(lambda: len(h.js) == 1)
        cmd = JointState(name=['joint1', 'joint2'][:len(effort)], effort=effort)
        cmd.header.stamp = h.js[0].header.stamp
        h.cmd.publish(cmd)
        if math.isfinite(effort[0]) and len(effort) == 2:
            frame = decode_command(h.recv(sock)[0])
            assert frame.dac_counts == (2047, 0)  # clipped to the D/A range
        else:
            h.spin_until(lambda: h.node.refused_commands == 1)
    finally:
        h.close()
        sock.close()


def test_reordered_duplicated_and_corrupt_frames_discarded_and_counted():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(('127.0.0.1', 0))
    h = Harness(sock.getsockname()[1])
    h.answer = False
    try:
        h.node.start()
        _, host = h.recv(sock)
        for seq in (0, 1, 3, 2, 3, 5):  # 2 arrives after 3 (reordered), 3 twice, 4 lost
            sock.sendto(encode_state(StateFrame(seq, (seq + 1) * MS, (seq, 0), (0, 0))), host)
        good = encode_state(StateFrame(6, 7 * MS, (6, 0), (0, 0)))
        sock.sendto(good[:-1] + bytes([good[-1] ^ 0xFF]), host)  # bad CRC
        h.spin_until(lambda: len(h.js) == 4 and h.node.link_counts()['frames_corrupt'] == 1)
        assert [stamp_to_ns(m.header.stamp) // MS for m in h.js] == [1, 2, 4, 6]
        c = h.node.link_counts()
        assert (c['frames_lost'], c['frames_duplicated'], c['frames_reordered']) == (2, 1, 1)
        # velocity over the real time step when a frame is missing (4 -> 6 ms)
        res = 2 * math.pi / 614400
        assert h.js[3].velocity[0] == pytest.approx((5 - 3) * res / 2e-3, rel=1e-12)
    finally:
        h.close()
        sock.close()


def test_realtime_target_streams_and_applies_newest_command():
    model = CountingModel()
    target = SimTarget(model, port=0, mode='realtime', sample_rate=200.0,
                       counter_bits=BITS).start()
    h = Harness(target.port)
    try:
        h.node.start()
        h.spin_until(lambda: len(h.js) >= 60, timeout=20.0)
        assert h.timing[-1].clock_mode == 'realtime'
        assert not h.clock  # no /clock from a realtime target
        # the commands reached the target: joint1 moves by code // 50 per applied step
        assert h.js[-1].position[0] > h.js[0].position[0]
        assert h.node.link_counts()['commands_sent'] >= 50
    finally:
        h.close()
        target.stop()


def test_realtime_target_zeroes_when_the_newest_command_is_older_than_its_timeout():
    """A realtime target must not hold the last torque when the commands stop (the rig, the
    link or the graph silent): it steps with zero D/A codes and counts each such step."""

    class Recording(CountingModel):
        def step(self, codes):
            self.applied.append(codes)
            return super().step(codes)

    model = Recording()
    model.applied = []
    target = SimTarget(model, port=0, mode='realtime', sample_rate=200.0, counter_bits=BITS,
                       command_timeout=0.05).start()
    host = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        host.sendto(encode_command(CommandFrame(1, 0, 0, (5000, -5000), FLAG_ENABLE)),
                    ('127.0.0.1', target.port))
        time.sleep(0.5)  # one command, then silence: 100 steps at 200 Hz
    finally:
        target.stop()
    host.settimeout(0.1)
    states = []
    with contextlib.suppress(TimeoutError):
        while True:
            states.append(decode_state(host.recvfrom(2048)[0]).applied_sequence)
    host.close()
    applied = list(model.applied)
    first = next(i for i, c in enumerate(applied) if c is not None)
    held = [c for c in applied[first:] if c is not None]
    assert held and all(c == (5000, -5000) for c in held)
    # the command is applied for at most command_timeout (10 steps, 1 of margin), then zero
    assert len(held) <= 11, len(held)
    assert applied[-1] is None and target.stale_commands >= len(applied) - first - 11
    # each state frame says which command was applied over its step: that one while it was
    # held, then none (zero torque), so that the rig publishes as effort what the motors got
    assert set(states) == {0, NO_SEQUENCE} and states.count(0) == len(held)
    assert states[-1] == NO_SEQUENCE
    assert target.counts()['stale_commands'] == target.stale_commands > 0


def test_lockstep_target_waiting_for_the_graph_is_not_silence():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(('127.0.0.1', 0))
    h = Harness(sock.getsockname()[1], target_timeout=0.2)
    h.answer = False
    try:
        h.node.start()
        _, host = h.recv(sock)
        sock.sendto(encode_state(StateFrame(0, MS, (0, 0), (0, 0), flags=FLAG_LOCKSTEP)), host)
        h.spin_until(lambda: len(h.js) == 1)
        h.spin_for(0.5, step=0.01)  # the graph is slow: the target waits for it, no fault
        assert not h.node.silent
        cmd = JointState(name=['joint1', 'joint2'], effort=[1.0, 0.0])
        cmd.header.stamp = h.js[0].header.stamp
        h.cmd.publish(cmd)
        assert decode_command(h.recv(sock)[0]).state_sequence == 0
        t0 = time.monotonic()
        # now the target owes the next state: silence counts from the command
        assert not decode_command(h.recv(sock)[0]).enable
        assert 0.2 <= time.monotonic() - t0 < 0.4
        assert h.node.silent
    finally:
        h.close()
        sock.close()


def test_binds_to_the_route_to_the_target_and_hears_only_the_target():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(('127.0.0.1', 0))
    foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    foreign.bind(('127.0.0.1', 0))
    h = Harness(sock.getsockname()[1])
    h.answer = False
    try:
        # default local_address: the route's address (loopback here), not every interface
        assert h.node.local_address == '127.0.0.1'
        h.node.start()
        _, host = h.recv(sock)
        # a valid frame (right CRC, next sequence) from another port of the same host is refused
        foreign.sendto(encode_state(StateFrame(0, MS, (100, 0), (0, 0))), host)
        h.spin_until(lambda: h.node.link_counts()['frames_foreign'] == 1)
        assert not h.js
        sock.sendto(encode_state(StateFrame(0, MS, (0, 0), (0, 0))), host)
        h.spin_until(lambda: len(h.js) == 1)
        assert h.js[0].position[0] == 0.0
        assert h.node.link_counts()['frames_received'] == 1
    finally:
        h.close()
        sock.close()
        foreign.close()


def test_authenticated_link_with_the_sim_target(tmp_path):
    key_file = tmp_path / 'rig.key'
    key_file.write_bytes(b'a key both ends share, 32 bytes!')
    key_file.chmod(0o600)
    key = key_file.read_bytes()
    model = CountingModel()
    target = SimTarget(model, port=0, counter_bits=BITS, key=key).start()
    h = Harness(target.port, auth_key_file=str(key_file))
    try:
        h.node.start()
        h.spin_until(lambda: len(h.js) >= 20)
        assert target.corrupt_frames == 0 and target.commands_received >= 20
        # the target's side: a command not signed with the key never moves the motors
        forger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        n = target.steps
        forger.sendto(encode_command(CommandFrame(1, target.sequence, 0, (2047, 2047),
                                                  FLAG_ENABLE)), ('127.0.0.1', target.port))
        forger.close()
        h.spin_until(lambda: target.corrupt_frames == 1)
        assert target.steps >= n
        assert h.node.link_counts()['frames_unauthenticated'] == 0
    finally:
        h.close()
        target.stop()


def test_unsigned_frames_refused_by_a_keyed_rig(tmp_path):
    key_file = tmp_path / 'rig.key'
    key_file.write_bytes(b'a key both ends share, 32 bytes!')
    key_file.chmod(0o600)
    key = key_file.read_bytes()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(('127.0.0.1', 0))
    h = Harness(sock.getsockname()[1], auth_key_file=str(key_file))
    h.answer = False
    try:
        h.node.start()
        hello, host = h.recv(sock)
        assert decode_command(hello, key).state_sequence == NO_SEQUENCE
        sock.sendto(encode_state(StateFrame(0, MS, (9, 0), (0, 0))), host)  # version 1
        sock.sendto(encode_state(StateFrame(0, MS, (9, 0), (0, 0)), b'x' * 32), host)  # wrong key
        h.spin_until(lambda: h.node.link_counts()['frames_unauthenticated'] == 2)
        assert not h.js
        sock.sendto(encode_state(StateFrame(0, MS, (0, 0), (0, 0)), key), host)
        h.spin_until(lambda: len(h.js) == 1)
    finally:
        h.close()
        sock.close()


def test_the_rig_node_is_a_lockstep_device():
    # LockstepGraph finds the device of a graph by the protocol; the rig node provides it.
    target = SimTarget(CountingModel(), port=0, counter_bits=BITS).start()
    h = Harness(target.port)
    try:
        assert isinstance(h.node, LockstepDevice) and isinstance(h.node, LockstepHold)
        assert not h.node.paused and h.node.pause_at is None
    finally:
        h.close()
        target.stop()
