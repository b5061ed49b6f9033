"""The recorder's writer: batched MCAP records are rosbags' bytes; generated CDR falls back."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import yaml
from haptic_msgs.msg import ControllerState
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from sensor_msgs.msg import JointState

from hil_bridge import recorder as recorder_module
from hil_bridge.recorder import BagRecorder, haptic_typestore

TYPESTORE = haptic_typestore()
JS = 'sensor_msgs/msg/JointState'
WRENCH = 'geometry_msgs/msg/WrenchStamped'
CLOCK = 'rosgraph_msgs/msg/Clock'
TOPICS = {'/joint_states': JS, '/force_sensor/wrench': WRENCH, '/clock': CLOCK}


def _messages(n: int) -> list[tuple[str, int, bytes]]:
    """``n`` samples of three topics, CDR by rosbags, of varying sizes (frames of 0-80 chars)."""
    t = TYPESTORE.types
    out = []
    rng = np.random.default_rng(3)
    for k in range(n):
        stamp = 1_000_000 * k + 17
        sec, nanosec = divmod(stamp, 1_000_000_000)
        header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](
            sec=sec, nanosec=nanosec), frame_id='x' * int(rng.integers(0, 80)))
        js = t[JS](header=header, name=['joint1', 'joint2'], position=rng.normal(size=2),
                   velocity=rng.normal(size=int(rng.integers(0, 3))), effort=np.zeros(0))
        v3 = t['geometry_msgs/msg/Vector3']
        wrench = t[WRENCH](header=header, wrench=t['geometry_msgs/msg/Wrench'](
            force=v3(x=float(k), y=0.5, z=0.0), torque=v3(x=0.0, y=0.0, z=-1.0)))
        clock = t[CLOCK](clock=header.stamp)
        # not in stamp order within a sample, and a stamp that goes back once
        out += [('/clock', stamp, clock), ('/joint_states', stamp, js),
                ('/force_sensor/wrench', stamp - 5 if k == 7 else stamp, wrench)]
    return [(topic, stamp, bytes(TYPESTORE.serialize_cdr(msg, TOPICS[topic])))
            for topic, stamp, msg in out]


def test_batched_records_are_rosbags_bytes(tmp_path, monkeypatch):
    """The MCAP file and metadata.yaml of the batched writer are those of rosbags' write().

    Over 2 MiB of messages: chunks closed by the 1 MiB rule inside a batch, batches smaller
    than the queue (WRITE_BATCH), the pending chunk flushed by the writer's chunk period.
    """
    monkeypatch.setattr(recorder_module, 'WRITE_BATCH', 700)
    messages = _messages(10000)
    assert sum(len(d) for _, _, d in messages) > 2 * 2**20
    rec = BagRecorder(tmp_path / 'ours' / 'bag', TOPICS, TYPESTORE, chunk_period_s=1e9)
    rec.open()
    assert rec._mcap
    for i, (topic, stamp, data) in enumerate(messages):
        assert rec.put(topic, stamp, data)
        if i == 4000:
            assert rec.flush()
            rec._flush_chunk()  # as the writer does every chunk period
    stats = rec.close()
    assert stats['total_written'] == len(messages) and stats['total_dropped'] == 0
    assert rec.chunks_flushed == 1

    ref = Writer(tmp_path / 'rosbags' / 'bag', version=recorder_module.BAG_VERSION,
                 storage_plugin=StoragePlugin.MCAP)
    ref.open()
    conns = {topic: ref.add_connection(topic, msgtype, typestore=TYPESTORE)
             for topic, msgtype in TOPICS.items()}
    for i, (topic, stamp, data) in enumerate(messages):
        ref.write(conns[topic], stamp, data)
        if i == 4000:
            ref.storage.close_chunk()
    ref.set_custom_data('recorder_stats', yaml.safe_dump(stats, sort_keys=True,
                                                         default_flow_style=False))
    ref.close()
    for name in ('bag.mcap', 'metadata.yaml'):  # counts, times, connections
        ours = (tmp_path / 'ours' / 'bag' / name).read_bytes()
        theirs = (tmp_path / 'rosbags' / 'bag' / name).read_bytes()
        assert len(ours) == len(theirs) and ours == theirs, name
    with Reader(tmp_path / 'ours' / 'bag') as reader:
        assert reader.message_count == len(messages)
        got = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    assert sorted(got, key=lambda r: r[1]) == sorted(messages, key=lambda r: r[1])


def test_a_write_that_fails_inside_a_batch_drops_the_rest_counted(tmp_path):
    """A full disk while a batch closes a chunk: every message written or dropped, once."""
    messages = _messages(6000)
    rec = BagRecorder(tmp_path / 'full', TOPICS, TYPESTORE, chunk_period_s=1e9)
    rec.open()
    bio = rec._writer.storage.bio

    def full(data):
        raise OSError(28, 'No space left on device')

    bio.write = full
    for topic, stamp, data in messages:
        rec.put(topic, stamp, data)
    deadline = time.monotonic() + 10.0
    while not rec.failed and time.monotonic() < deadline:
        time.sleep(0.01)
    assert rec.failed.startswith('disk full: No space left on device')
    stats = rec.close()
    assert stats['total_received'] == len(messages)
    assert stats['total_written'] + stats['total_dropped'] == len(messages)
    # the chunk that could not be written holds the messages counted written (1 MiB of them)
    assert 0 < stats['total_written'] < len(messages) and stats['kept'] == 0


def _joint_state(sec, nanosec, frame, names, position, velocity, effort) -> JointState:
    msg = JointState(name=names, position=position, velocity=velocity, effort=effort)
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return msg


def _cut(topic_type: str, msg) -> bytes:
    """rclpy's bytes cut to rosbags' size, padding zeroed (rclpy leaves it uninitialised)."""
    data = serialize_message(msg)
    data = data[:4 + TYPESTORE.get_msgdef(topic_type).getsize_cdr(0, msg, TYPESTORE)]
    return bytes(TYPESTORE.serialize_cdr(TYPESTORE.deserialize_cdr(data, topic_type),
                                         topic_type))


def test_generated_cdr_falls_back_to_rclpy_for_what_it_cannot_pack(tmp_path):
    rec = BagRecorder(tmp_path / 'bag', {'/js': JS, '/c': 'haptic_msgs/msg/ControllerState'},
                      TYPESTORE, serializer=serialize_message, generated_cdr=True)
    rec.open()
    try:
        assert rec._cdr['/js'] is not None
        msg = _joint_state(1, 2, 'a\0b', ['j\0x', 'k'], [1.0], [], [math.inf])
        # a NUL ends a string, as rclpy copies it
        assert rec.serialize('/js', msg) == _cut(JS, msg)
        assert TYPESTORE.deserialize_cdr(rec.serialize('/js', msg), JS).name == ['j', 'k']
        # an integer out of its range: rclpy's serializer decides (it wraps it)
        state = ControllerState()
        state._check_fields = False
        state.input_age_samples = 2**33 + 5
        with pytest.raises(Exception):  # noqa: B017, PT011 - struct.error
            rec._cdr['/c'](state)
        assert rec.serialize('/c', state) == serialize_message(state)[
            :4 + TYPESTORE.get_msgdef('haptic_msgs/msg/ControllerState').getsize_cdr(
                0, state, TYPESTORE)]
        assert TYPESTORE.deserialize_cdr(
            rec.serialize('/c', state), 'haptic_msgs/msg/ControllerState').input_age_samples == 5
    finally:
        rec.close()
