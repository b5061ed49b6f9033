"""BagRecorder.put_message: message objects serialized by the writer, to their exact CDR size."""

from __future__ import annotations

import importlib
import math

import pytest
from haptic_msgs.msg import GuardStatus
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState

from hil_bridge.cdr import cdr_serializer
from hil_bridge.recorder import DEFAULT_TOPICS, BagRecorder, RecordingError, haptic_typestore

TYPESTORE = haptic_typestore()
JS = 'sensor_msgs/msg/JointState'

names = st.lists(st.text(st.characters(codec='utf-8', exclude_characters='\x00'), max_size=12),
                 max_size=4)
doubles = st.lists(st.floats(allow_nan=False), max_size=4)


def joint_state(frame: str, name: list, position: list, velocity: list, effort: list,
                sec: int, nanosec: int) -> JointState:
    msg = JointState(name=name, position=position, velocity=velocity, effort=effort)
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return msg


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(frame=st.text(st.characters(codec='utf-8', exclude_characters='\x00'), max_size=8),
       name=names, position=doubles, velocity=doubles, effort=doubles,
       sec=st.integers(0, 2**31 - 1), nanosec=st.integers(0, 999_999_999),
       generated=st.booleans())
def test_exact_size_is_what_rosbags_writes_and_reads(tmp_path_factory, frame, name, position,
                                                     velocity, effort, sec, nanosec, generated):
    # rclpy's serialize_message returns its size estimate: longer than the CDR of a JointState
    # with an empty sequence (the torque commands leave position and velocity empty); the
    # generated serializer (hil_bridge.cdr) writes the exact size
    msg = joint_state(frame, name, position, velocity, effort, sec, nanosec)
    rec = BagRecorder(tmp_path_factory.mktemp('bag') / 'b', {'/js': JS}, TYPESTORE,
                      serializer=serialize_message, generated_cdr=generated)
    rec.open()
    data = rec.serialize('/js', msg)
    rec.close()
    ours = TYPESTORE.deserialize_cdr(data, JS)  # rosbags refuses a size that does not match
    assert len(data) == len(TYPESTORE.serialize_cdr(ours, JS))
    back = deserialize_message(data, JointState)
    assert back.header == msg.header and list(back.name) == list(msg.name)
    for field in ('position', 'velocity', 'effort'):
        assert list(getattr(back, field)) == list(getattr(msg, field))


def test_put_message_written_and_read_back_as_put_bytes(tmp_path):
    cmd = joint_state('', ['joint1', 'joint2'], [], [], [0.5, -math.inf], 3, 7)
    status = GuardStatus()
    status.header.stamp.sec = 3
    status.torque_requested = [math.nan, 1.0]
    bag = tmp_path / 'bag'
    rec = BagRecorder(bag, {'/torque_cmd': JS, '/status': 'haptic_msgs/msg/GuardStatus'},
                      TYPESTORE, serializer=serialize_message)
    rec.open()
    assert rec.put_message('/torque_cmd', 3_000_000_007, cmd)
    assert rec.put('/torque_cmd', 3_000_000_008, rec.serialize('/torque_cmd', cmd))
    assert rec.put_message('/status', 3_000_000_000, status)
    stats = rec.close()
    assert stats['total_written'] == 3 and stats['total_dropped'] == 0 and not stats['write_error']
    with Reader(bag) as reader:
        got = [(c.topic, t, TYPESTORE.deserialize_cdr(raw, c.msgtype))
               for c, t, raw in reader.messages()]
    by_topic = {}
    for topic, stamp, msg in got:
        by_topic.setdefault(topic, []).append((stamp, msg))
    (t1, a), (t2, b) = by_topic['/torque_cmd']
    assert (t1, t2) == (3_000_000_007, 3_000_000_008)
    assert list(a.effort) == [0.5, -math.inf] and a.position.size == 0
    assert list(a.effort) == list(b.effort) and list(a.name) == list(b.name)
    (_, s), = by_topic['/status']
    assert math.isnan(s.torque_requested[0]) and s.torque_requested[1] == 1.0


def test_put_message_needs_a_serializer(tmp_path):
    rec = BagRecorder(tmp_path / 'bag', {'/js': JS}, TYPESTORE)
    rec.open()
    try:
        with pytest.raises(RecordingError, match='serializer'):
            rec.put_message('/js', 0, JointState())
    finally:
        rec.close()


def test_a_serializer_too_short_is_a_counted_write_error(tmp_path):
    rec = BagRecorder(tmp_path / 'bag', {'/js': JS}, TYPESTORE, serializer=lambda m: b'\0' * 8)
    rec.open()
    rec.put_message('/js', 0, joint_state('', ['a'], [1.0], [], [], 0, 0))
    stats = rec.close()
    assert stats['total_written'] == 0 and stats['dropped'] == {'/js': 1}
    assert 'serializer gave 8 bytes' in stats['write_error']


# --- the generated serializers (hil_bridge.cdr) ------------------------------------------------

_INT_RANGES = {'int8': 8, 'int16': 16, 'int32': 32, 'int64': 64}
_TEXT = st.text(st.characters(codec='utf-8', exclude_characters='\x00'), max_size=10)
_FLOAT32 = st.floats(width=32) | st.sampled_from([math.inf, -math.inf])


def _primitive(kind: str):
    if kind == 'bool':
        return st.booleans()
    if kind == 'string':
        return _TEXT | st.sampled_from(['a\x00b', '\x00'])  # rclpy ends a string at a NUL
    if kind == 'float64':
        return st.floats()
    if kind == 'float32':
        return _FLOAT32
    if kind in _INT_RANGES:
        bits = _INT_RANGES[kind]
        return st.integers(-2**(bits - 1), 2**(bits - 1) - 1)
    return st.integers(0, 2**int(kind[4:]) - 1)  # uint8 .. uint64


def _msg_class(msgtype: str) -> type:
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _message(msgtype: str):
    """rclpy messages of ``msgtype`` with every field drawn (a strategy)."""
    cls = _msg_class(msgtype)
    fields = []
    for field, desc in TYPESTORE.fielddefs[msgtype][1]:
        node = int(desc[0])
        if node == 2:
            fields.append((field, _message(desc[1])))
        elif node == 1:
            fields.append((field, _primitive(desc[1][0])))
        else:  # a sequence of primitives (the recorded types have no other)
            assert node == 4 and int(desc[1][0][0]) == 1, (msgtype, field)
            fields.append((field, st.lists(_primitive(desc[1][0][1][0]), max_size=3)))

    @st.composite
    def build(draw):
        msg = cls()
        for field, strategy in fields:
            setattr(msg, field, draw(strategy))
        return msg

    return build()


# every recorded type but ParameterEvent (taken raw over DDS, never handed over in process)
RECORDED_TYPES = sorted(set(DEFAULT_TOPICS.values()) - {'rcl_interfaces/msg/ParameterEvent'})


@pytest.mark.parametrize('msgtype', RECORDED_TYPES)
def test_generated_cdr_is_rclpy_cut_to_size(msgtype):
    """Every recorded type handed over in process: generated CDR == rclpy's, cut to size.

    The size is that of what rclpy wrote (of the message it reads back: a string ends at a NUL
    there, so rosbags' size of the message given would be too long). rclpy leaves the alignment
    padding of its buffer uninitialised: both are compared with their padding zeroed (rosbags'
    serialization of what rclpy wrote); the sizes exactly.
    """
    generated = cdr_serializer(TYPESTORE, msgtype)
    assert generated is not None
    size = TYPESTORE.get_msgdef(msgtype).getsize_cdr
    cls = _msg_class(msgtype)

    @settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(msg=_message(msgtype))
    def check(msg):
        ours = generated(msg)
        rclpy_bytes = serialize_message(msg)
        sent = deserialize_message(rclpy_bytes, cls)
        rclpy_bytes = rclpy_bytes[:4 + size(0, sent, TYPESTORE)]
        assert len(ours) == len(rclpy_bytes)
        decoded = TYPESTORE.deserialize_cdr(rclpy_bytes, msgtype)
        assert ours == bytes(TYPESTORE.serialize_cdr(decoded, msgtype))

    check()


def test_put_message_does_not_hold_the_message(tmp_path):
    """Serialized at once: the queue holds bytes, never the object (a queue of live messages
    kept the cyclic garbage collector busy, full collections of the heap included)."""
    import sys
    import threading

    rec = BagRecorder(tmp_path / 'bag', {'/js': JS}, TYPESTORE, serializer=serialize_message,
                      generated_cdr=True)
    rec.open()
    rec._stop.set()  # the writer pauses: what put_message queues stays in the queue
    rec._thread.join()
    msg = joint_state('', ['joint1', 'joint2'], [1.0, 2.0], [], [0.5], 1, 2)
    held = sys.getrefcount(msg)
    assert rec.put_message('/js', 1_000_000_002, msg)
    assert sys.getrefcount(msg) == held
    (topic, stamp, data), = rec._queue
    assert (topic, stamp) == ('/js', 1_000_000_002) and isinstance(data, bytes)
    rec._stop.clear()
    rec._thread = threading.Thread(target=rec._run, daemon=True)
    rec._thread.start()
    stats = rec.close()
    assert stats['total_written'] == 1
    with Reader(tmp_path / 'bag') as reader:
        (_, stamp, raw), = reader.messages()
    assert stamp == 1_000_000_002 and TYPESTORE.deserialize_cdr(raw, JS).effort.tolist() == [0.5]
