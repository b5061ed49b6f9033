"""Property-based fuzzing of the byte-level inputs: UDP frames, recorded bags, calibration data.

Hypothesis generates the inputs (profiles in conftest.py: `make test` runs a few dozen cases per
target, `make fuzz` 10,000). Each target either accepts an input with a finite result or refuses
it with the package's own error, whose message says what was wrong; nothing else may escape.
"""

import math
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from hil_bridge.calibration import CalibrationError, fit_calibration
from hil_bridge.recorder import BagRecorder, RecordingError, cdr_stamp_ns, haptic_typestore
from hil_bridge.udp_protocol import (
    COMMAND_SIZE,
    COMMAND_SIZE_V2,
    MAGIC,
    STATE_SIZE,
    STATE_SIZE_V2,
    CommandFrame,
    FrameError,
    StateFrame,
    decode_command,
    decode_state,
    encode_command,
    encode_state,
)
from hil_bridge.workbench.analysis import AnalysisError, load_bag

KEY = b'fuzzing key of 32 bytes, shared!'
U32 = st.integers(0, 2**32 - 1)
I32 = st.integers(-2**31, 2**31 - 1)


# --- UDP decoder ---------------------------------------------------------------------------------
def _mutations(valid: bytes):
    """Random bytes, and valid frames truncated, extended or with bytes overwritten."""
    return st.one_of(
        st.binary(max_size=128),
        st.binary(max_size=128).map(lambda b: MAGIC + b),
        st.tuples(st.integers(0, len(valid)), st.binary(max_size=8)).map(
            lambda t: valid[:t[0]] + t[1]),
        st.tuples(st.integers(0, len(valid) - 1), st.integers(1, 255)).map(
            lambda t: valid[:t[0]] + bytes([valid[t[0]] ^ t[1]]) + valid[t[0] + 1:]),
    )


state_frames = st.builds(StateFrame, U32, st.integers(0, 2**64 - 1), st.tuples(U32, U32),
                         st.tuples(I32, I32), U32, U32, st.integers(0, 2**16 - 1))
command_frames = st.builds(CommandFrame, U32, U32, st.integers(0, 2**64 - 1),
                           st.tuples(I32, I32), st.integers(0, 2**16 - 1))


@given(frame=state_frames, key=st.sampled_from([None, KEY]))
def test_state_frames_round_trip(frame, key):
    data = encode_state(frame, key)
    assert len(data) == (STATE_SIZE if key is None else STATE_SIZE_V2)
    assert decode_state(data, key) == frame


@given(frame=command_frames, key=st.sampled_from([None, KEY]))
def test_command_frames_round_trip(frame, key):
    data = encode_command(frame, key)
    assert len(data) == (COMMAND_SIZE if key is None else COMMAND_SIZE_V2)
    assert decode_command(data, key) == frame


@given(data=st.data(), key=st.sampled_from([None, KEY]), kind=st.sampled_from(['state', 'cmd']))
def test_decoder_on_random_bytes_refuses_with_frame_error(data, key, kind):
    frame = StateFrame(5, 6, (7, 8), (9, 10)) if kind == 'state' else CommandFrame(1, 2, 3, (4, 5))
    encode, decode = (encode_state, decode_state) if kind == 'state' else (
        encode_command, decode_command)
    valid = encode(frame, key)
    raw = data.draw(_mutations(valid))
    assume(raw != valid)
    try:
        decoded = decode(raw, key)
    except FrameError as exc:
        assert str(exc)
        return
    # accepted: only a frame whose check (CRC-32 or HMAC tag) holds, i.e. not a corruption of it
    assert encode(decoded, key) == raw


# --- recorder: stamps of serialized messages and the bag reader ---------------------------------
@given(raw=st.binary(max_size=64))
def test_stamp_reader_on_random_bytes(raw):
    try:
        stamp = cdr_stamp_ns(raw)
    except RecordingError:
        assert len(raw) < 12
        return
    sec, nanosec = struct.unpack_from('<iI' if raw[1] in (1, 3) and raw[0] == 0 else '>iI', raw, 4)
    assert stamp == sec * 1_000_000_000 + nanosec


@pytest.fixture(scope='module')
def small_bag(tmp_path_factory):
    """A valid bag of 50 JointState messages."""
    store = haptic_typestore()
    js = store.types['sensor_msgs/msg/JointState']
    header = store.types['std_msgs/msg/Header']
    time = store.types['builtin_interfaces/msg/Time']
    path = tmp_path_factory.mktemp('bag') / 'run'
    with BagRecorder(path, {'/joint_states': 'sensor_msgs/msg/JointState'}, store) as rec:
        for k in range(1, 51):
            msg = js(header=header(stamp=time(sec=0, nanosec=k * 1_000_000), frame_id=''),
                     name=['joint1', 'joint2'], position=np.array([0.1 * k, 0.2]),
                     velocity=np.zeros(2), effort=np.zeros(2))
            rec.put('/joint_states', k * 1_000_000,
                    bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/JointState')))
    return path


def _files(bag: Path):
    return {p.name: p.read_bytes() for p in bag.iterdir()}


@given(data=st.data())
def test_bag_reader_on_damaged_bags(small_bag, data, tmp_path_factory):
    files = _files(small_bag)
    name = data.draw(st.sampled_from(sorted(files)), label='file')
    valid = files[name]
    damage = data.draw(st.one_of(
        st.integers(0, len(valid)).map(lambda n: ('truncate', n)),
        st.tuples(st.integers(0, len(valid) - 1), st.binary(min_size=1, max_size=16)).map(
            lambda t: ('overwrite', t)),
        st.binary(max_size=256).map(lambda b: ('replace', b)),
    ), label='damage')
    how, arg = damage
    if how == 'truncate':
        new = valid[:arg]
    elif how == 'overwrite':
        new = valid[:arg[0]] + arg[1] + valid[arg[0] + len(arg[1]):]
    else:
        new = arg
    assume(new != valid)
    bag = tmp_path_factory.mktemp('damaged') / 'run'
    shutil.copytree(small_bag, bag)
    (bag / name).write_bytes(new)
    try:
        rec = load_bag(bag)
    except AnalysisError as exc:
        assert str(exc)
        return
    finally:
        pass
    n = rec.counts.get('/joint_states', 0)
    assert 0 <= n <= 50
    # a cut bag gives what was written, in order, or is refused; overwritten message bytes cannot
    # be told from the data (the reader checks no checksum of the messages)
    if n and how == 'truncate':
        position = rec.topics['/joint_states']['position']
        stamps = rec.topics['/joint_states']['stamp']
        assert np.all(np.isfinite(position))
        np.testing.assert_allclose(position[:, 0], 0.1 * stamps / 1_000_000, rtol=1e-12)
    shutil.rmtree(bag.parent, ignore_errors=True)


# --- force-sensor calibration on degenerate inputs ----------------------------------------------
weird = st.one_of(st.floats(), st.sampled_from([0.0, 1.0, 1e-300, 1e300, math.nan, math.inf]))


@given(n_loads=st.integers(0, 6), n_channels=st.integers(1, 3), data=st.data())
def test_calibration_fit_on_degenerate_inputs(n_loads, n_channels, data):
    shape = n_loads * n_channels
    mode = data.draw(st.sampled_from(['random', 'equal_loads', 'one_load', 'nan', 'linear']))
    f = data.draw(st.lists(weird, min_size=shape, max_size=shape))
    v = data.draw(st.lists(weird, min_size=shape, max_size=shape))
    if mode == 'equal_loads' and shape:
        f = [f[0]] * shape
    elif mode == 'one_load':
        f, v = f[:n_channels], v[:n_channels]
    elif mode == 'nan' and shape:
        v[data.draw(st.integers(0, shape - 1))] = math.nan
    elif mode == 'linear':
        f = [float(i // n_channels) for i in range(shape)]
        v = [0.01 * x + 0.1 for x in f]
    try:
        cal = fit_calibration(f, v, n_channels=n_channels)
    except CalibrationError as exc:
        assert str(exc)
        return
    gains, offsets = np.array(cal.gain_v_per_n), np.array(cal.offset_v)
    assert np.all(np.isfinite(gains)) and np.all(gains != 0.0)
    assert np.all(np.isfinite(offsets))
    assert np.all(np.isfinite(cal.force(np.zeros(n_channels))))
