"""UDP frame layout, sequence handling, encoder wrap-around and count conversions."""

import math
import struct
import zlib

import numpy as np
import pytest

from hil_bridge.udp_protocol import (
    COMMAND_SIZE,
    FLAG_ENABLE,
    FLAG_LOCKSTEP,
    NO_SEQUENCE,
    STATE_SIZE,
    CommandFrame,
    EncoderUnwrapper,
    FrameError,
    RigConversion,
    SequenceTracker,
    StateFrame,
    decode_command,
    decode_state,
    encode_command,
    encode_state,
)


def test_frame_sizes_are_the_documented_ones():
    assert STATE_SIZE == 48
    assert COMMAND_SIZE == 36


def test_state_layout_by_hand():
    frame = StateFrame(7, 123_000_000, (0xABCDEF, 5), (-3, 32767), 6, 2, FLAG_LOCKSTEP)
    data = encode_state(frame)
    # hil_bridge README table: offsets, big-endian
    assert data[0:4] == b'HAPT' and data[4] == 1 and data[5] == 1
    assert struct.unpack('!H', data[6:8])[0] == FLAG_LOCKSTEP
    assert struct.unpack('!I', data[8:12])[0] == 7
    assert struct.unpack('!Q', data[12:20])[0] == 123_000_000
    assert struct.unpack('!II', data[20:28]) == (0xABCDEF, 5)
    assert struct.unpack('!ii', data[28:36]) == (-3, 32767)
    assert struct.unpack('!II', data[36:44]) == (6, 2)
    assert struct.unpack('!I', data[44:48])[0] == zlib.crc32(data[:44])
    assert decode_state(data) == frame


def test_command_layout_by_hand():
    frame = CommandFrame(9, 8, 8_000_000, (-2048, 2047), FLAG_ENABLE)
    data = encode_command(frame)
    assert data[0:4] == b'HAPT' and data[4] == 1 and data[5] == 2
    assert struct.unpack('!HII', data[6:16]) == (FLAG_ENABLE, 9, 8)
    assert struct.unpack('!Q', data[16:24])[0] == 8_000_000
    assert struct.unpack('!ii', data[24:32]) == (-2048, 2047)
    assert struct.unpack('!I', data[32:36])[0] == zlib.crc32(data[:32])
    back = decode_command(data)
    assert back == frame and back.enable


@pytest.mark.parametrize(
    ('mutate', 'word'),
    [
        (lambda d: d[:-1], 'bytes'),
        (lambda d: d[:10] + bytes([d[10] ^ 1]) + d[11:], 'CRC'),
        (lambda d: b'XXXX' + d[4:-4] + struct.pack('!I', zlib.crc32(b'XXXX' + d[4:-4])), 'magic'),
        (lambda d: d[:4] + b'\x02' + d[5:-4] + struct.pack('!I', zlib.crc32(d[:4] + b'\x02'
                                                                           + d[5:-4])), 'version'),
    ],
)
def test_invalid_frames_refused(mutate, word):
    data = encode_state(StateFrame(1, 2, (3, 4), (5, 6)))
    with pytest.raises(FrameError, match=word):
        decode_state(mutate(data))


def test_command_is_not_a_state():
    with pytest.raises(FrameError):
        decode_state(encode_command(CommandFrame(1, 1, 1, (0, 0))) + bytes(12))


def test_sequence_tracker_counts_lost_duplicate_reordered():
    t = SequenceTracker()
    accepted = [s for s in [0, 1, 2, 2, 5, 4, 6, 6, 9] if t.accept(s)]
    assert accepted == [0, 1, 2, 5, 6, 9]
    assert (t.received, t.lost, t.duplicated, t.reordered) == (6, 2 + 2, 2, 1)


def test_sequence_wraps_at_2_32():
    t = SequenceTracker()
    assert t.accept(2**32 - 2)
    assert t.accept(2**32 - 1)
    assert t.accept(0)
    assert t.accept(2)
    assert not t.accept(2**32 - 1)
    assert (t.lost, t.reordered) == (1, 1)


@pytest.mark.parametrize('bits', [8, 16, 24])
def test_encoder_unwrap_through_many_wraps(bits):
    u = EncoderUnwrapper(bits)
    # a joint turning back and forth over several counter wrap-arounds, < half range per sample
    step = 2**bits // 3
    path = np.concatenate([np.arange(-5, 10 * 2**bits, step), np.arange(10 * 2**bits, -3 * 2**bits,
                                                                       -step)])
    got = [u.update(u.wrap(c)) for c in path]
    assert got == [int(c) for c in path]


def test_encoder_first_reading_is_signed():
    u = EncoderUnwrapper(24)
    assert u.update(2**24 - 10) == -10
    assert u.update(5) == 5


def test_conversions_follow_the_device_model():
    conv = RigConversion()
    # resolver: 614400 and 409600 counts/rev (thesis 4.2.3)
    q = conv.position([614400 // 4, -409600 // 2])
    np.testing.assert_allclose(q, [math.pi / 2, -math.pi], rtol=1e-15)
    np.testing.assert_array_equal(conv.position_counts(q), [153600, -204800])
    # A/D: 16 bits over +-5 V (DS2002)
    assert conv.adc_lsb == pytest.approx(10.0 / 65536)
    # D/A: 12 bits over +-limit (DS2101): lsb 0.0431 Nm and 0.00479 Nm
    np.testing.assert_allclose(conv.dac_lsb, [176.4 / 4096, 19.6 / 4096])
    assert conv.dac_codes([0.0, 0.0]) == (0, 0)
    assert conv.dac_codes([1000.0, -1000.0]) == (2047, -2048)
    tau = np.array([12.34, -3.21])
    back = conv.torque(conv.dac_codes(tau))
    assert np.all(np.abs(back - tau) <= conv.dac_lsb / 2 + 1e-12)


def test_invalid_conversion_parameters():
    with pytest.raises(FrameError, match='counts_per_rev'):
        RigConversion(counts_per_rev=(0, 409600))
    with pytest.raises(FrameError, match='dac_bits'):
        RigConversion(dac_bits=1)


def test_no_sequence_marker_round_trips():
    f = CommandFrame(0, NO_SEQUENCE, 0, (0, 0))
    assert decode_command(encode_command(f)).state_sequence == NO_SEQUENCE


# --- protocol version 2: HMAC-SHA256 under a shared key ------------------------------------------
KEY = b'0123456789abcdef-shared'


def test_authenticated_state_layout_by_hand():
    import hashlib
    import hmac

    from hil_bridge.udp_protocol import STATE_SIZE_V2

    frame = StateFrame(7, 123_000_000, (0xABCDEF, 5), (-3, 32767), 6, 2, FLAG_LOCKSTEP)
    data = encode_state(frame, KEY)
    assert len(data) == STATE_SIZE_V2 == 76
    assert data[4] == 2  # version 2
    # the body is version 1's but for the version byte; the tag is RFC 2104 HMAC-SHA256 of it
    v1 = encode_state(frame)
    assert data[:4] + data[5:44] == v1[:4] + v1[5:44]
    assert data[44:] == hmac.new(KEY, data[:44], hashlib.sha256).digest()
    assert decode_state(data, KEY) == frame


def test_authenticated_command_round_trip():
    from hil_bridge.udp_protocol import COMMAND_SIZE_V2

    frame = CommandFrame(9, 8, 8_000_000, (-2048, 2047), FLAG_ENABLE)
    data = encode_command(frame, KEY)
    assert len(data) == COMMAND_SIZE_V2 == 64
    assert decode_command(data, KEY) == frame


@pytest.mark.parametrize(
    ('data', 'key', 'word'),
    [
        (encode_state(StateFrame(1, 2, (3, 4), (5, 6))), KEY, 'unauthenticated'),
        (encode_state(StateFrame(1, 2, (3, 4), (5, 6)), b'another key, 16+ bytes'), KEY, 'HMAC'),
        (encode_state(StateFrame(1, 2, (3, 4), (5, 6)), KEY), None, 'shared key'),
        (encode_state(StateFrame(1, 2, (3, 4), (5, 6)), KEY)[:-1], KEY, 'bytes'),
    ],
)
def test_frames_without_a_valid_tag_refused(data, key, word):
    with pytest.raises(FrameError, match=word):
        decode_state(data, key)


def test_a_flipped_bit_anywhere_breaks_the_tag():
    data = encode_state(StateFrame(1, 2, (3, 4), (5, 6)), KEY)
    for i in range(6, len(data)):  # past magic and version, which are checked first
        for bit in (0, 7):
            bad = data[:i] + bytes([data[i] ^ (1 << bit)]) + data[i + 1:]
            with pytest.raises(FrameError, match='HMAC'):
                decode_state(bad, KEY)


def test_load_key(tmp_path):
    from hil_bridge.udp_protocol import load_key

    path = tmp_path / 'key'
    path.write_bytes(KEY + b'\n')
    path.chmod(0o600)
    assert load_key(str(path)) == KEY
    path.chmod(0o644)
    with pytest.raises(FrameError, match='chmod 600'):
        load_key(str(path))
    path.write_bytes(b'short\n')
    path.chmod(0o600)
    with pytest.raises(FrameError, match='at least 16'):
        load_key(str(path))
    with pytest.raises(FrameError, match='cannot read'):
        load_key(str(tmp_path / 'missing'))
