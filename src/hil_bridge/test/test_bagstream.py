"""The streaming bag reader against the message-by-message reader, on the same bags (ROS-free).

Bags are written by :class:`hil_bridge.recorder.BagRecorder` with messages serialized by the
rosbags typestore: fixed layouts (wrenches, the clock), strings that change with the same and with
other lengths (the guard's intervention, a controller's variant), sequences whose lengths change
(the controller's terms), stamps out of order, an empty topic and a parameter event (sequences of
messages, decoded one by one).
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from hil_bridge.recorder import BagRecorder, haptic_typestore, parameter_event_cdr
from hil_bridge.workbench import bagstream
from hil_bridge.workbench.analysis import AnalysisError, load_bag
from hil_bridge.workbench.bagstream import read_arrays, read_decoded

TOPICS = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/force_sensor/wrench': 'geometry_msgs/msg/WrenchStamped',
    '/force_sensor/raw': 'haptic_msgs/msg/AnalogReading',
    '/torque_guard/status': 'haptic_msgs/msg/GuardStatus',
    '/impedance_controller/state': 'haptic_msgs/msg/ControllerState',
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/recorder/parameters': 'rcl_interfaces/msg/ParameterEvent',
    '/operator/target': 'geometry_msgs/msg/PointStamped',
}
N = 300


@pytest.fixture(scope='module')
def store():
    return haptic_typestore()


def _time(store, ns):
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return store.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)


def _header(store, ns, frame='base_link'):
    return store.types['std_msgs/msg/Header'](stamp=_time(store, ns), frame_id=frame)


def _vec(store, v):
    return store.types['geometry_msgs/msg/Vector3'](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _messages(store, k: int) -> dict:
    """One message per topic for sample k (1 kHz), with the variations of the module docstring."""
    t = store.types
    ns = k * 1_000_000
    rng = np.random.default_rng(k)
    out = {
        '/clock': t['rosgraph_msgs/msg/Clock'](clock=_time(store, ns)),
        '/force_sensor/wrench': t['geometry_msgs/msg/WrenchStamped'](
            header=_header(store, ns, 'base_link' if k % 50 else 'tool'),
            wrench=t['geometry_msgs/msg/Wrench'](force=_vec(store, rng.normal(size=3)),
                                                 torque=_vec(store, rng.normal(size=3)))),
        '/force_sensor/raw': t['haptic_msgs/msg/AnalogReading'](
            header=_header(store, ns), channel_names=['ch1', 'ch2'],
            voltage=rng.normal(size=2), counts=rng.integers(-3000, 3000, 2).astype(np.int32),
            full_scale_v=5.0, resolution_bits=16),
        '/torque_guard/status': t['haptic_msgs/msg/GuardStatus'](
            header=_header(store, ns), joint_names=['joint1', 'joint2'], enabled=k % 7 != 0,
            intervention=['none', 'clip', 'nan_'][k % 3] if k % 11 else 'watchdog',
            torque_requested=rng.normal(size=2), torque_sent=rng.normal(size=2),
            torque_limit=np.array([88.2, 9.8]), count_clip=k, count_nan=k // 3, count_inf=0,
            count_names=0, count_length=0, count_stale=2**40 + k, count_disabled=0,
            count_startup=1, count_shutdown=0, count_valid=k, samples_since_valid=k % 4),
        '/joint_states': t['sensor_msgs/msg/JointState'](
            header=_header(store, ns), name=['joint1', 'joint2'], position=rng.normal(size=2),
            velocity=rng.normal(size=2), effort=np.zeros(0)),
    }
    # The controller changes its variant, and with it its terms, after 120 samples.
    names = ['environment'] if k < 120 else ['environment', 'inertia', 'coriolis']
    out['/impedance_controller/state'] = t['haptic_msgs/msg/ControllerState'](
        header=_header(store, ns), variant='open_loop' if k < 120 else 'model_based',
        joint_names=['joint1', 'joint2'], torque_computed=rng.normal(size=2),
        torque_sent=rng.normal(size=2), term_names=names, terms=rng.normal(size=2 * len(names)),
        force_command=_vec(store, rng.normal(size=3)),
        saturation_predicted=rng.normal(size=2) > 0, loop_latency=1e-4 * k,
        input_age_samples=-(k % 3), jacobian_sigma_min=0.1, singularity_guard_active=k % 2 == 0,
        condition_names=[] if k % 5 else ['sigma'], condition_holds=np.zeros(0, bool),
        passivity_energy=0.01 * k, passivity_control_active=k % 4 == 0,
        passivity_damping=0.5 * (k % 3), passivity_dissipated_energy=1e-3 * k)
    return out


@pytest.fixture(scope='module')
def varied_bag(tmp_path_factory, store):
    path = tmp_path_factory.mktemp('bagstream') / 'bag'
    rec = BagRecorder(path, TOPICS, store)
    rec.open()
    order = list(range(1, N + 1))
    order[40], order[41] = order[41], order[40]   # two samples written out of order
    for k in order:
        for topic, msg in _messages(store, k).items():
            rec.put(topic, k * 1_000_000, bytes(store.serialize_cdr(msg, TOPICS[topic])))
    for i, node in enumerate(('/virtual_env', '/torque_guard')):
        rec.put('/recorder/parameters', i, parameter_event_cdr(
            store, node, i, {'K': 200.0 + i, 'model': 'mbk', 'x0': [0.1, 0.2]}))
    assert rec.close()['total_dropped'] == 0
    return path


def _assert_same(a: dict, b: dict) -> None:
    """Same topics, keys, types, dtypes, shapes and values."""
    assert set(a) == set(b)
    for topic in b:
        assert set(a[topic]) == set(b[topic]), topic
        for key, ref in b[topic].items():
            got = a[topic][key]
            where = f'{topic} {key}'
            if isinstance(ref, np.ndarray):
                assert isinstance(got, np.ndarray), where
                assert got.dtype == ref.dtype and got.shape == ref.shape, (
                    where, got.dtype, ref.dtype, got.shape, ref.shape)
                np.testing.assert_array_equal(got, ref, err_msg=where)
            else:
                assert type(got) is type(ref) and len(got) == len(ref), where
                for u, v in zip(got, ref, strict=True):
                    if isinstance(v, np.ndarray):
                        assert u.dtype == v.dtype, where
                        np.testing.assert_array_equal(u, v, err_msg=where)
                    else:
                        assert u == v, where


@pytest.mark.parametrize(('block', 'chunk_walk'), [(bagstream.BLOCK, True), (7, True),
                                                   (bagstream.BLOCK, False)])
def test_streaming_equals_decoded_reader(varied_bag, block, chunk_walk, monkeypatch):
    """Blocks across topics' boundaries; MCAP chunks walked here or by the rosbags reader."""
    monkeypatch.setattr(bagstream, 'BLOCK', block)
    if not chunk_walk:
        monkeypatch.setattr(bagstream, '_chunk_messages', lambda *args: None)
    else:
        from rosbags.highlevel import AnyReader

        with AnyReader([varied_bag]) as reader:  # the bag is one the chunk walk handles
            assert bagstream._chunk_messages(reader, reader.connections, None, None) is not None
    arrays, types, counts, _ = read_arrays(varied_bag)
    ref, ref_types = read_decoded(varied_bag)
    _assert_same(arrays, ref)
    assert types == ref_types
    assert counts['/force_sensor/wrench'] == N and counts['/operator/target'] == 0
    state = arrays['/impedance_controller/state']
    # Terms of two lengths are rows of different shapes: a list, as the decoded reader gives.
    assert isinstance(state['terms'], list) and state['terms'][0].shape == (2,)
    assert state['terms'][-1].shape == (6,)
    assert state['variant'][0] == 'open_loop' and state['variant'][-1] == 'model_based'
    # condition_names is empty in some messages: no such field, as in the decoded reader.
    assert 'condition_names' not in state
    guard = arrays['/torque_guard/status']
    assert guard['count_stale'].dtype == np.int64 and guard['count_stale'][-1] == 2**40 + N
    assert np.all(np.diff(arrays['/clock']['stamp']) > 0)
    assert arrays['/clock']['clock'][40] == 41 * 1_000_000  # sorted by stamp


def test_streaming_equals_decoded_reader_on_topic_selection(varied_bag):
    chosen = ['/force_sensor/wrench', '/recorder/parameters']
    arrays, *_ = read_arrays(varied_bag, chosen)
    ref, _ = read_decoded(varied_bag, chosen)
    _assert_same(arrays, ref)


def test_time_window_is_the_slice_of_the_whole(varied_bag):
    whole = load_bag(varied_bag)
    part = load_bag(varied_bag, ['/force_sensor/wrench', '/torque_guard/status'],
                    start=0.1, stop=0.2)
    for topic in ('/force_sensor/wrench', '/torque_guard/status'):
        sel = (whole[topic]['stamp'] >= 100_000_000) & (whole[topic]['stamp'] < 200_000_000)
        assert part.counts[topic] == int(sel.sum()) == 100
        for key, value in part[topic].items():
            ref = whole[topic][key]
            if isinstance(ref, np.ndarray):
                np.testing.assert_array_equal(value, ref[sel])
            else:
                assert value == [v for v, s in zip(ref, sel, strict=True) if s]
    with pytest.raises(AnalysisError, match='stop > start'):
        load_bag(varied_bag, start=0.2, stop=0.1)


def _long_bag(path, store, n):
    """n WrenchStamped messages, stamps k ms and force.x = k: one serialized template with the
    stamp and force.x bytes replaced (as the rosbags serializer would write them)."""
    t = store.types
    kind = 'geometry_msgs/msg/WrenchStamped'

    def raw(x):
        msg = t[kind](header=_header(store, 0), wrench=t['geometry_msgs/msg/Wrench'](
            force=_vec(store, (x, 1, 2)), torque=_vec(store, (0, 0, 0))))
        return np.frombuffer(bytes(store.serialize_cdr(msg, kind)), np.uint8)

    one, two = raw(1.0), raw(2.0)
    # 1.0 and 2.0 differ in the high bytes of the little-endian float64 force.x only.
    x_at = int(np.flatnonzero(one != two)[-1]) - 7
    k = np.arange(n)
    block = np.tile(one, (n, 1))
    ns = k * 1_000_000
    block[:, 4:8] = (ns // 1_000_000_000).astype('<i4').view(np.uint8).reshape(n, 4)
    block[:, 8:12] = (ns % 1_000_000_000).astype('<u4').view(np.uint8).reshape(n, 4)
    block[:, x_at:x_at + 8] = k.astype('<f8').view(np.uint8).reshape(n, 8)
    rec = BagRecorder(path, {'/w': kind}, store, queue_size=n + 1)
    rec.open()
    for i in range(n):
        rec.put('/w', int(ns[i]), block[i].tobytes())
    assert rec.close()['total_dropped'] == 0


def _peak(path) -> tuple[int, dict]:
    tracemalloc.start()
    try:
        arrays, *_ = read_arrays(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak, arrays


def test_memory_grows_by_the_arrays(tmp_path, store):
    """Each further message costs about its arrays' bytes, not a Python object.

    A WrenchStamped message becomes stamp, t (8 B each), force and torque (24 B each): 64 B.
    The decoded reader needs about 1.5 kB per message. Measured as the growth of the peak from a
    bag of 10,000 to one of 40,000 messages; at this size the block buffers (4096 messages per
    topic) and the decompressed MCAP chunks are not amortized yet, hence the 200 B bound (the
    10-minute benchmark: 99 B per message for 93 B of arrays).
    """
    _long_bag(tmp_path / 'short', store, 10_000)
    _long_bag(tmp_path / 'long', store, 40_000)
    small, _ = _peak(tmp_path / 'short')
    large, arrays = _peak(tmp_path / 'long')
    np.testing.assert_array_equal(arrays['/w']['wrench.force'][:, 0], np.arange(40_000))
    per_message = (large - small) / 30_000
    assert per_message < 200, f'{per_message:.0f} B per message'
