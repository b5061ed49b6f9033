"""UDP frames between the graph and a rig's real-time I/O target, and their conversions (ROS-free).

Versions 1 and 2 of the protocol; every field big-endian (network order); one frame per
datagram; fixed layout for the 2-joint arm with 2 force channels. The state frame (target ->
host) carries the sample the target took; the command frame (host -> target) the torque to apply
until the next one. In version 1 the last field of both is the CRC-32 (IEEE 802.3, as
``zlib.crc32``) of all the bytes before it.

State frame, 48 bytes (``STATE_FORMAT``)::

    offset size type     field
     0     4    char[4]  magic "HAPT"
     4     1    uint8    version = 1
     5     1    uint8    kind = 1 (state)
     6     2    uint16   flags: bit 0 amplifiers enabled, bit 1 target fault,
                                bit 2 lockstep target (steps on each command)
     8     4    uint32   sequence of this state, +1 per sample (wraps at 2^32)
    12     8    uint64   target time of the sample t_k [ns]
    20     4    uint32   encoder counter, joint1 (free-running, modulo 2^encoder_counter_bits)
    24     4    uint32   encoder counter, joint2
    28     4    int32    A/D code, channel 1 (fx, tool frame) [counts]
    32     4    int32    A/D code, channel 2 (fy, tool frame) [counts]
    36     4    uint32   applied: sequence of the state whose command was applied over
                         [t_k-1, t_k) (0xFFFFFFFF = none yet)
    40     4    uint32   missed commands: steps the target took without a fresh command [count]
    44     4    uint32   CRC-32 of bytes 0-43

Command frame, 36 bytes (``COMMAND_FORMAT``)::

     0     4    char[4]  magic "HAPT"
     4     1    uint8    version = 1
     5     1    uint8    kind = 2 (command)
     6     2    uint16   flags: bit 0 enable (0 = amplifiers off, D/A at zero)
     8     4    uint32   sequence of this command, +1 per frame sent (wraps at 2^32)
    12     4    uint32   sequence of the state this command answers (0xFFFFFFFF = none: a
                         "hello" that registers the host and asks for the current state)
    16     8    uint64   target time of that state t_k [ns] (the command's stamp)
    24     4    int32    D/A code, joint1 [counts] (torque = code * 2 limit_1 / 2^dac_bits)
    28     4    int32    D/A code, joint2 [counts]
    32     4    uint32   CRC-32 of bytes 0-31

Version 2 (authenticated) has the same fields with version = 2, and in place of the CRC-32 the
HMAC-SHA256 (RFC 2104, ``hmac`` of the standard library) of all the bytes before it under a key
both ends share: a state frame is 44 + 32 = 76 bytes (``STATE_SIZE_V2``), a command frame 32 + 32
= 64 bytes (``COMMAND_SIZE_V2``). An end given a key accepts version 2 frames with a valid tag
only; an end without a key accepts version 1 only. The CRC-32 protects against noise; only the tag
protects against a sender that does not hold the key. Replayed frames are caught by the sequence
numbers within a session (late or duplicate), not across restarts of the target: change the key
when a recording of the link could have been made.

Sequence numbers compare in serial-number arithmetic (RFC 1982): a frame ``d = (s - s_last) mod
2^32`` ahead is new when ``0 < d < 2^31`` (``d - 1`` frames were lost), a duplicate when ``d = 0``,
and late (reordered) otherwise; late and duplicate frames are discarded and counted.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import os
import stat
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from hil_bridge.errors import SignalLayerError
from hil_bridge.torque_guard import default_torque_limits

__all__ = [
    'FrameError',
    'StateFrame',
    'CommandFrame',
    'SequenceTracker',
    'EncoderUnwrapper',
    'RigConversion',
    'encode_state',
    'decode_state',
    'encode_command',
    'decode_command',
    'PROTOCOL_VERSION',
    'PROTOCOL_VERSION_AUTH',
    'STATE_SIZE_V2',
    'COMMAND_SIZE_V2',
    'TAG_SIZE',
    'MIN_KEY_BYTES',
    'load_key',
    'MAGIC',
    'KIND_STATE',
    'KIND_COMMAND',
    'STATE_FORMAT',
    'COMMAND_FORMAT',
    'STATE_SIZE',
    'COMMAND_SIZE',
    'NO_SEQUENCE',
    'FLAG_ENABLED',
    'FLAG_FAULT',
    'FLAG_LOCKSTEP',
    'FLAG_ENABLE',
]

MAGIC = b'HAPT'
PROTOCOL_VERSION = 1
PROTOCOL_VERSION_AUTH = 2
KIND_STATE = 1
KIND_COMMAND = 2
NO_SEQUENCE = 0xFFFFFFFF
SEQUENCE_MODULUS = 2**32
# State flags.
FLAG_ENABLED = 1 << 0
FLAG_FAULT = 1 << 1
FLAG_LOCKSTEP = 1 << 2
# Command flags.
FLAG_ENABLE = 1 << 0

STATE_FORMAT = '!4sBBHIQIIiiII'
COMMAND_FORMAT = '!4sBBHIIQii'
_CRC = struct.Struct('!I')
_STATE = struct.Struct(STATE_FORMAT)
_COMMAND = struct.Struct(COMMAND_FORMAT)
STATE_SIZE = _STATE.size + _CRC.size
COMMAND_SIZE = _COMMAND.size + _CRC.size
TAG_SIZE = hashlib.sha256().digest_size
STATE_SIZE_V2 = _STATE.size + TAG_SIZE
COMMAND_SIZE_V2 = _COMMAND.size + TAG_SIZE
MIN_KEY_BYTES = 16
N_JOINTS = 2
N_CHANNELS = 2


class FrameError(SignalLayerError):
    """A datagram that is not a valid frame of this protocol version."""


@dataclass(frozen=True)
class StateFrame:
    """Sample of the rig (target -> host); see the module docstring for the layout."""

    sequence: int
    time_ns: int
    encoder_counts: tuple[int, int]
    adc_counts: tuple[int, int]
    applied_sequence: int = NO_SEQUENCE
    missed_commands: int = 0
    flags: int = 0


@dataclass(frozen=True)
class CommandFrame:
    """Torque command (host -> target); see the module docstring for the layout."""

    sequence: int
    state_sequence: int
    time_ns: int
    dac_counts: tuple[int, int]
    flags: int = 0

    @property
    def enable(self) -> bool:
        """True when the command enables the amplifiers."""
        return bool(self.flags & FLAG_ENABLE)


def load_key(path: str) -> bytes:
    """Shared key of protocol version 2 from a file: its bytes, without trailing white space.

    Raises :class:`FrameError` when the file cannot be read or holds fewer than
    ``MIN_KEY_BYTES`` bytes. A file that group or others may read is refused too: the key is what
    tells the rig's frames from anybody else's (``chmod 600``).
    """
    try:
        mode = os.stat(path).st_mode
        with open(path, 'rb') as f:
            key = f.read().rstrip()
    except OSError as exc:
        raise FrameError(f'cannot read the key file {path!r}: {exc.strerror}') from exc
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise FrameError(f'key file {path!r} is readable by group or others '
                         f'(mode {stat.S_IMODE(mode):o}): chmod 600 it')
    if len(key) < MIN_KEY_BYTES:
        raise FrameError(f'key file {path!r} holds {len(key)} bytes, at least {MIN_KEY_BYTES} '
                         'are needed (e.g. `head -c 32 /dev/urandom | base64 > FILE`)')
    return key


def _tag(key: bytes, body: bytes) -> bytes:
    return hmac.new(key, body, hashlib.sha256).digest()


def _seal(body: bytes, key: bytes | None) -> bytes:
    if key is None:
        return body + _CRC.pack(zlib.crc32(body))
    return body + _tag(key, body)


def _check(data: bytes, layout: struct.Struct, kind: int, key: bytes | None) -> None:
    version = PROTOCOL_VERSION if key is None else PROTOCOL_VERSION_AUTH
    size = layout.size + (_CRC.size if key is None else TAG_SIZE)
    if len(data) > 4 and data[:4] == MAGIC and data[4] != version:
        hint = {PROTOCOL_VERSION: ' (unauthenticated: the other end has no key)',
                PROTOCOL_VERSION_AUTH: ' (authenticated: give this end the shared key)'}
        raise FrameError(f'protocol version {data[4]}{hint.get(data[4], "")}, '
                         f'this end speaks {version}')
    if len(data) != size:
        raise FrameError(f'frame of {len(data)} bytes, expected {size} (version {version})')
    body, seal = data[:layout.size], data[layout.size:]
    if key is None:
        if zlib.crc32(body) != _CRC.unpack(seal)[0]:
            raise FrameError('CRC-32 mismatch: corrupted frame')
    elif not hmac.compare_digest(_tag(key, body), seal):
        raise FrameError('HMAC-SHA256 mismatch: frame corrupted or not signed with the shared key')
    if data[:4] != MAGIC:
        raise FrameError(f'bad magic {data[:4]!r}, expected {MAGIC!r}')
    if data[5] != kind:
        raise FrameError(f'frame kind {data[5]}, expected {kind}')


def encode_state(frame: StateFrame, key: bytes | None = None) -> bytes:
    """State frame -> datagram bytes (version 2, signed with ``key``, when a key is given)."""
    version = PROTOCOL_VERSION if key is None else PROTOCOL_VERSION_AUTH
    try:
        body = _STATE.pack(
            MAGIC, version, KIND_STATE, frame.flags, frame.sequence % SEQUENCE_MODULUS,
            frame.time_ns, *frame.encoder_counts, *frame.adc_counts,
            frame.applied_sequence, frame.missed_commands % SEQUENCE_MODULUS,
        )
    except (struct.error, TypeError) as exc:
        raise FrameError(f'cannot encode {frame}: {exc}') from exc
    return _seal(body, key)


def decode_state(data: bytes, key: bytes | None = None) -> StateFrame:
    """Datagram bytes -> state frame; raises :class:`FrameError` when invalid.

    With ``key``, only a version 2 frame with a valid HMAC-SHA256 tag is accepted.
    """
    _check(data, _STATE, KIND_STATE, key)
    _, _, _, flags, seq, t, e1, e2, a1, a2, applied, missed = _STATE.unpack(data[:_STATE.size])
    return StateFrame(seq, t, (e1, e2), (a1, a2), applied, missed, flags)


def encode_command(frame: CommandFrame, key: bytes | None = None) -> bytes:
    """Command frame -> datagram bytes (version 2, signed with ``key``, when a key is given)."""
    version = PROTOCOL_VERSION if key is None else PROTOCOL_VERSION_AUTH
    try:
        body = _COMMAND.pack(
            MAGIC, version, KIND_COMMAND, frame.flags,
            frame.sequence % SEQUENCE_MODULUS, frame.state_sequence, frame.time_ns,
            *frame.dac_counts,
        )
    except (struct.error, TypeError) as exc:
        raise FrameError(f'cannot encode {frame}: {exc}') from exc
    return _seal(body, key)


def decode_command(data: bytes, key: bytes | None = None) -> CommandFrame:
    """Datagram bytes -> command frame; raises :class:`FrameError` when invalid.

    With ``key``, only a version 2 frame with a valid HMAC-SHA256 tag is accepted.
    """
    _check(data, _COMMAND, KIND_COMMAND, key)
    _, _, _, flags, seq, state_seq, t, d1, d2 = _COMMAND.unpack(data[:_COMMAND.size])
    return CommandFrame(seq, state_seq, t, (d1, d2), flags)


class SequenceTracker:
    """Classifies received sequence numbers as new, duplicate or late and counts them."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget the last sequence and zero the counters."""
        self.last: int | None = None
        self.received = 0
        self.lost = 0
        self.duplicated = 0
        self.reordered = 0

    def accept(self, sequence: int) -> bool:
        """True when ``sequence`` is newer than every one seen (count the gap as lost)."""
        if self.last is None:
            self.last = sequence
            self.received += 1
            return True
        d = (sequence - self.last) % SEQUENCE_MODULUS
        if d == 0:
            self.duplicated += 1
            return False
        if d >= SEQUENCE_MODULUS // 2:
            self.reordered += 1
            return False
        self.lost += d - 1
        self.last = sequence
        self.received += 1
        return True


class EncoderUnwrapper:
    """Position in counts from a free-running counter of ``bits`` bits that wraps around.

    The first reading is taken as a signed (two's-complement) value; then each new reading moves
    the position by the difference to the previous one taken modulo ``2^bits`` into
    ``[-2^(bits-1), 2^(bits-1))``, so the counter may wrap any number of times as long as it moves
    by less than half its range between samples.

    Args:
        bits: width of the counter [bits], 2..32 (DS3001: 24).
    """

    def __init__(self, bits: int = 24) -> None:
        if int(bits) != bits or not 2 <= bits <= 32:
            raise FrameError(f'encoder_counter_bits must be an integer in [2, 32], got {bits!r}')
        self.bits = int(bits)
        self.modulus = 2**self.bits
        self.reset()

    def reset(self) -> None:
        """The next reading starts the count afresh."""
        self._raw: int | None = None
        self.position = 0

    def wrap(self, counts: int) -> int:
        """Counter value a target reports for the position ``counts`` [counts]."""
        return int(counts) % self.modulus

    def update(self, raw: int) -> int:
        """New counter reading -> unwrapped position [counts]."""
        raw = int(raw) % self.modulus
        half = self.modulus // 2
        if self._raw is None:
            self.position = raw - self.modulus if raw >= half else raw
        else:
            d = (raw - self._raw) % self.modulus
            self.position += d - self.modulus if d >= half else d
        self._raw = raw
        return self.position


@dataclass(frozen=True)
class RigConversion:
    """Counts <-> SI units, with the device model's conventions (haptic_device_sim.sensors/plant).

    Resolver: ``q = counts 2 pi / N`` [rad] (N counts/rev). A/D: ``V = code lsb_ad``,
    ``lsb_ad = 2 V_fs / 2^b_ad`` [V]. D/A: ``code = clip(round(clip(tau, -L, L) / lsb_da),
    -2^(b_da-1), 2^(b_da-1) - 1)``, ``lsb_da = 2 L / 2^b_da`` [Nm] over the motor's range ``+-L``.

    Args:
        counts_per_rev: resolver resolution per joint [counts/rev].
        adc_bits: A/D resolution [bits].
        adc_full_scale_v: A/D input range +- [V].
        dac_bits: D/A resolution [bits].
        torque_limits: torque range of the D/A per joint [Nm].
    """

    counts_per_rev: tuple[int, int] = (614400, 409600)
    adc_bits: int = 16
    adc_full_scale_v: float = 5.0
    dac_bits: int = 12
    torque_limits: tuple[float, float] = field(default_factory=default_torque_limits)

    def __post_init__(self) -> None:
        if len(self.counts_per_rev) != N_JOINTS or any(
            int(n) != n or n <= 0 for n in self.counts_per_rev
        ):
            raise FrameError(f'counts_per_rev must be 2 integers > 0, got {self.counts_per_rev}')
        if len(self.torque_limits) != N_JOINTS or any(
            not math.isfinite(x) or x <= 0.0 for x in self.torque_limits
        ):
            raise FrameError(f'torque_limits must be 2 values > 0 Nm, got {self.torque_limits}')
        for name, bits in (('adc_bits', self.adc_bits), ('dac_bits', self.dac_bits)):
            if int(bits) != bits or not 2 <= bits <= 32:
                raise FrameError(f'{name} must be an integer in [2, 32], got {bits!r}')
        if not (math.isfinite(self.adc_full_scale_v) and self.adc_full_scale_v > 0.0):
            raise FrameError(f'adc_full_scale_v must be > 0 V, got {self.adc_full_scale_v}')

    @property
    def resolver_resolution(self) -> np.ndarray:
        """Angle of one count per joint [rad]."""
        return 2.0 * math.pi / np.asarray(self.counts_per_rev, dtype=np.int64)

    @property
    def adc_lsb(self) -> float:
        """Voltage of one A/D code [V]."""
        return 2.0 * self.adc_full_scale_v / 2**self.adc_bits

    @property
    def dac_lsb(self) -> np.ndarray:
        """Torque of one D/A code per joint [Nm]."""
        return 2.0 * np.asarray(self.torque_limits, dtype=float) / 2**self.dac_bits

    def position(self, counts: Sequence[int]) -> np.ndarray:
        """Joint angles [rad] from unwrapped resolver counts."""
        return np.asarray(counts, dtype=float) * self.resolver_resolution

    def position_counts(self, q: Sequence[float]) -> np.ndarray:
        """Resolver counts [counts] of the joint angles ``q`` [rad]."""
        return np.rint(np.asarray(q, dtype=float) / self.resolver_resolution).astype(np.int64)

    def voltage(self, codes: Sequence[int]) -> np.ndarray:
        """A/D voltages [V] from A/D codes."""
        return np.asarray(codes, dtype=float) * self.adc_lsb

    def dac_codes(self, torque: Sequence[float]) -> tuple[int, int]:
        """D/A codes for the torques [Nm] (clipped to the range)."""
        limits = np.asarray(self.torque_limits, dtype=float)
        tau = np.clip(np.asarray(torque, dtype=float), -limits, limits)
        half = 2 ** (self.dac_bits - 1)
        codes = np.clip(np.rint(tau / self.dac_lsb), -half, half - 1).astype(np.int64)
        return int(codes[0]), int(codes[1])

    def torque(self, codes: Sequence[int]) -> np.ndarray:
        """Torque [Nm] that the D/A codes stand for."""
        return np.asarray(codes, dtype=float) * self.dac_lsb
