"""rosbag2 recording of serialized messages off the loop's path (ROS-free core of ``recorder``).

The recorder writes a rosbag2 bag (``metadata.yaml`` version 9, MCAP storage) with the pure-Python
``rosbags`` library. Messages arrive already serialized (CDR bytes from a raw subscription) and are
written as received: nothing is deserialized. Or they arrive as message objects handed over in
process (:meth:`BagRecorder.put_message`), which the writer thread serializes: with the
functions :mod:`hil_bridge.cdr` generates from the types' definitions (``generated_cdr``), or
with the middleware's serializer given to the recorder, cut to the exact CDR size that rosbags
computes for the type (rclpy's ``serialize_message`` returns its size estimate, a few bytes
longer for a message with empty sequences, which a bag reader refuses). The writer takes the
queued messages in batches and appends their MCAP records to the pending chunk together, as
rosbags' writer would one by one. Every connection carries its full
message definition (the ``.msg`` text of the type and of every type it uses, as ``ros2 bag
record`` stores it), so any rosbag2 reader decodes the project's ``haptic_msgs`` types without
the workspace installed.

The loop never waits for the disk: :meth:`BagRecorder.put` only appends to a bounded queue and a
writer thread empties it. When the queue is full the message is dropped and counted per topic; the
counts are reported by :meth:`BagRecorder.stats` and stored in the bag's custom metadata.

A recording survives its recorder: the writer closes the MCAP chunk it fills and flushes it to the
file every ``chunk_period_s`` (0.25 s), so a recorder killed with SIGKILL (no ``metadata.yaml``,
no MCAP summary) leaves every message but those of the last ``chunk_period_s`` and of the queue in
complete chunks, which :func:`hil_bridge.workbench.bag_recovery.recover_bag` (``haptic_experiment
recover BAG``) writes into a readable bag. A write that fails for lack of space (or any other
``OSError``) stops the recording: :attr:`BagRecorder.failed` says what happened ("disk full",
"file size limit reached", ...), the bag and the messages kept; every later message is dropped
and counted, and the loop is not affected.

Usage::

    typestore = haptic_typestore()
    rec = BagRecorder('run1', {'/joint_states': 'sensor_msgs/msg/JointState'}, typestore)
    rec.open()
    rec.put('/joint_states', stamp_ns, cdr_bytes)       # from the subscription callback
    rec.put_message('/joint_states', stamp_ns, msg)      # (with serializer=serialize_message)
    rec.set_custom_data('parameters', yaml_text)
    rec.close()                                          # flushes the queue, writes metadata.yaml
"""

from __future__ import annotations

import errno
import struct
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import yaml
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from haptic_common import timing
from hil_bridge.cdr import cdr_serializer
from hil_bridge.errors import SignalLayerError

__all__ = [
    'BAG_VERSION',
    'BagRecorder',
    'DEFAULT_TOPICS',
    'RecordingError',
    'STAMPED_TYPES',
    'cdr_stamp_ns',
    'haptic_msg_dir',
    'haptic_typestore',
    'parameter_event_cdr',
]

# What a failed write says, by errno (the process fault suite's file limit, set with prlimit, is
# EFBIG); any other OSError is "write failed".
WRITE_FAILURES = {errno.ENOSPC: 'disk full', errno.EFBIG: 'file size limit reached',
                  errno.EDQUOT: 'disk quota exceeded'}
# rosbag2 metadata version written (Jazzy's rosbag2 reads 1..9).
BAG_VERSION = 9
# Period at which the writer thread empties the queue [s]. Polling (instead of a condition
# variable) keeps put() free of locks and thread wake-ups: the loop's thread never waits for it.
WRITER_POLL_S = 0.01
# Longest time a written message stays in the storage's pending MCAP chunk (memory) before the
# chunk is closed and flushed to the file [s]: what a SIGKILL of the recorder can lose, besides
# the queue.
CHUNK_PERIOD_S = 0.25
# Messages the writer thread takes from the queue at once (serialized, then written together).
WRITE_BATCH = 1024
# rosbags' MCAP writer: a message record (opcode 0x05, record length, channel id, sequence 0,
# log time, publish time) and the size of its pending chunk past which it closes the chunk.
_MCAP_MESSAGE = struct.Struct('<BQHIQQ')
MCAP_CHUNK_BYTES = 2**20

# The loop's topics (docs/architecture.md) and the analysis topics, with their types: the
# recorder's default selection. Relative names resolve in the recorder's namespace (the names
# below without a namespace, a leading ``/`` added); ``/clock`` and ``/parameter_events`` are
# global. The type of a topic that is not listed here is looked up in the ROS graph.
DEFAULT_TOPICS: dict[str, str] = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    'joint_states': 'sensor_msgs/msg/JointState',
    'force_sensor/raw': 'haptic_msgs/msg/AnalogReading',
    'force_sensor/wrench': 'geometry_msgs/msg/WrenchStamped',
    'virtual_env/wrench': 'geometry_msgs/msg/WrenchStamped',
    'virtual_env/state': 'haptic_msgs/msg/VirtualEnvState',
    'torque_cmd': 'sensor_msgs/msg/JointState',
    'device/torque_cmd': 'sensor_msgs/msg/JointState',
    'device/ground_truth': 'haptic_msgs/msg/DeviceGroundTruth',
    'device/timing': 'haptic_msgs/msg/LoopTiming',
    'torque_guard/status': 'haptic_msgs/msg/GuardStatus',
    'impedance_controller/state': 'haptic_msgs/msg/ControllerState',
    'admittance_controller/state': 'haptic_msgs/msg/ControllerState',
    'operator/target': 'geometry_msgs/msg/PointStamped',
    'operator/wrench': 'geometry_msgs/msg/WrenchStamped',
    'grip': 'haptic_msgs/msg/Grip',
    '/parameter_events': 'rcl_interfaces/msg/ParameterEvent',
}

# Types whose serialized form begins with a builtin_interfaces/Time (a std_msgs/Header or a bare
# stamp): their stamp is read from the CDR bytes without deserializing the message.
STAMPED_TYPES = frozenset({
    'rosgraph_msgs/msg/Clock',
    'sensor_msgs/msg/JointState',
    'geometry_msgs/msg/WrenchStamped',
    'geometry_msgs/msg/PointStamped',
    'geometry_msgs/msg/PoseStamped',
    'geometry_msgs/msg/TwistStamped',
    'rcl_interfaces/msg/ParameterEvent',
    'haptic_msgs/msg/AnalogReading',
    'haptic_msgs/msg/VirtualEnvState',
    'haptic_msgs/msg/ControllerState',
    'haptic_msgs/msg/DeviceGroundTruth',
    'haptic_msgs/msg/GuardStatus',
    'haptic_msgs/msg/LoopTiming',
    'haptic_msgs/msg/Grip',
})


class RecordingError(SignalLayerError):
    """The bag cannot be opened or written, or a topic or type is unknown."""


def cdr_stamp_ns(data: bytes | memoryview) -> int:
    """Stamp [ns] of a serialized message of one of :data:`STAMPED_TYPES`, not deserialized.

    :func:`haptic_common.timing.cdr_stamp_ns`, with a :class:`RecordingError` for data too short.
    """
    try:
        return timing.cdr_stamp_ns(data)
    except ValueError as exc:
        raise RecordingError(str(exc)) from exc


def haptic_msg_dir() -> Path:
    """Folder of the haptic_msgs ``.msg`` files: ``share/haptic_msgs/msg`` or the sources."""
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )

        try:
            path = Path(get_package_share_directory('haptic_msgs')) / 'msg'
            if path.is_dir():
                return path
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    path = Path(__file__).resolve().parents[2] / 'haptic_msgs' / 'msg'
    if not path.is_dir():
        raise RecordingError(f'cannot find the haptic_msgs .msg files in share/ nor at {path}')
    return path


def haptic_typestore(msg_dirs: Iterable[Path | str] | None = None) -> Typestore:
    """The ROS 2 Jazzy typestore of ``rosbags`` with the haptic_msgs message types added.

    Args:
        msg_dirs: folders of ``<pkg>/msg/*.msg`` files to register, named ``<pkg>/msg/<Name>``
            after the folder's parent; default: :func:`haptic_msg_dir`.

    Returns:
        A typestore that serializes, deserializes and describes every type the loop uses.
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for folder in [Path(d) for d in (msg_dirs or [haptic_msg_dir()])]:
        package = folder.resolve().parent.name
        files = sorted(folder.glob('*.msg'))
        if not files:
            raise RecordingError(f'no .msg file in {folder}')
        for path in files:
            types.update(get_types_from_msg(path.read_text(), f'{package}/msg/{path.stem}'))
    store.register(types)
    return store


def _parameter_value(store: Typestore, value):
    """rcl_interfaces/msg/ParameterValue of a Python value (rcl_interfaces/ParameterType)."""
    import numpy as np

    fields = {
        'type': 0, 'bool_value': False, 'integer_value': 0, 'double_value': 0.0,
        'string_value': '', 'byte_array_value': np.zeros(0, np.uint8),
        'bool_array_value': np.zeros(0, bool), 'integer_array_value': np.zeros(0, np.int64),
        'double_array_value': np.zeros(0, np.float64), 'string_array_value': [],
    }
    if isinstance(value, bool):
        fields.update(type=1, bool_value=value)
    elif isinstance(value, int):
        fields.update(type=2, integer_value=value)
    elif isinstance(value, float):
        fields.update(type=3, double_value=value)
    elif isinstance(value, str):
        fields.update(type=4, string_value=value)
    elif isinstance(value, (bytes, bytearray)):
        fields.update(type=5, byte_array_value=np.frombuffer(bytes(value), np.uint8))
    elif isinstance(value, (list, tuple)) and value:
        if all(isinstance(v, bool) for v in value):
            fields.update(type=6, bool_array_value=np.array(value, bool))
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            fields.update(type=7, integer_array_value=np.array(value, np.int64))
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            fields.update(type=8, double_array_value=np.array(value, np.float64))
        elif all(isinstance(v, str) for v in value):
            fields.update(type=9, string_array_value=list(value))
        else:
            return None
    else:
        return None
    return store.types['rcl_interfaces/msg/ParameterValue'](**fields)


def parameter_event_cdr(
    store: Typestore, node: str, stamp_ns: int, values: Mapping[str, object]
) -> bytes:
    """CDR bytes of an rcl_interfaces/msg/ParameterEvent listing ``values`` as new parameters.

    Args:
        store: a typestore with the rcl_interfaces types (:func:`haptic_typestore`).
        node: fully qualified node name, e.g. ``/virtual_env``.
        stamp_ns: stamp of the event [ns].
        values: parameter name -> value (bool, int, float, str, bytes or a non-empty list of
            one of them); values without a ROS parameter type (an empty list) are left out.
    """
    time_cls = store.types['builtin_interfaces/msg/Time']
    param_cls = store.types['rcl_interfaces/msg/Parameter']
    params = []
    for name, value in values.items():
        pv = _parameter_value(store, value)
        if pv is not None:
            params.append(param_cls(name=str(name), value=pv))
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    msg = store.types['rcl_interfaces/msg/ParameterEvent'](
        stamp=time_cls(sec=sec, nanosec=nanosec),
        node=node,
        new_parameters=params,
        changed_parameters=[],
        deleted_parameters=[],
    )
    return bytes(store.serialize_cdr(msg, 'rcl_interfaces/msg/ParameterEvent'))


class BagRecorder:
    """Bounded-queue rosbag2 writer of serialized messages with a writer thread.

    Args:
        path: bag folder to create (must not exist).
        topics: topic name -> message type (``pkg/msg/Name``) of every connection.
        typestore: typestore that knows every type of ``topics`` (for its definition and hash).
        queue_size: messages held at most between :meth:`put` and the disk; more are dropped.
        storage: ``'mcap'`` (default) or ``'sqlite3'``.
        chunk_period_s: MCAP: longest time between two chunks closed and flushed to the file [s].
        serializer: message object -> CDR bytes (with the 4-byte encapsulation header; rclpy's
            ``serialize_message``), for :meth:`put_message`; may return more bytes than the
            message's size (they are cut).
        generated_cdr: serialize the message objects of :meth:`put_message` with the functions
            :func:`hil_bridge.cdr.cdr_serializer` compiles from the typestore's definitions (the
            serializer's bytes cut to size, with zeros for padding, in about a third of the
            time); a type they do not lay out, or a message they cannot pack, goes to
            ``serializer``.

    The writer thread takes up to :data:`WRITE_BATCH` messages from the queue at once and, with
    MCAP storage, writes their records into the pending chunk together: the records, chunk
    index and statistics rosbags' ``McapWriter.write`` gives them, byte for byte, without its
    per-message work (``test_recorder_batch.py`` compares the files).
    """

    def __init__(
        self,
        path: Path | str,
        topics: Mapping[str, str],
        typestore: Typestore,
        queue_size: int = 100_000,
        storage: str = 'mcap',
        chunk_period_s: float = CHUNK_PERIOD_S,
        serializer: Callable[[object], bytes] | None = None,
        generated_cdr: bool = False,
    ) -> None:
        if not chunk_period_s > 0.0:
            raise RecordingError(f'chunk_period_s must be > 0 s, got {chunk_period_s}')
        if queue_size < 1:
            raise RecordingError(f'queue_size must be >= 1 message, got {queue_size}')
        try:
            self._plugin = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}[storage]
        except KeyError:
            raise RecordingError(f"storage must be 'mcap' or 'sqlite3', got {storage!r}") from None
        self.path = Path(path)
        self.typestore = typestore
        self.topics: dict[str, str] = {}
        self.queue_size = int(queue_size)
        self._queue: deque = deque()
        self._busy = False
        self._writer: Writer | None = None
        self._connections: dict = {}
        self._serializer = serializer
        self._sizes: dict = {}  # topic -> rosbags' exact CDR size function of its type
        self._generated_cdr = bool(generated_cdr)
        self._cdr: dict = {}  # topic -> generated serializer of its type (hil_bridge.cdr)
        self._mcap = False  # MCAP records written by _write_mcap
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._custom: dict[str, str] = {}
        self.received: dict[str, int] = {}
        self.written: dict[str, int] = {}
        self.dropped: dict[str, int] = {}
        self.write_error: str = ''
        self.failed: str = ''
        self.chunk_period_s = float(chunk_period_s)
        self.chunks_flushed = 0
        self.kept = 0  # messages in the chunks flushed to the file
        self.closed = False
        self._pending_topics = dict(topics)

    def open(self) -> None:
        """Create the bag, its connections, and start the writer thread."""
        if self._writer is not None:
            raise RecordingError(f'bag {self.path} is already open')
        for topic, msgtype in self._pending_topics.items():
            if msgtype not in self.typestore.fielddefs:
                raise RecordingError(
                    f'type {msgtype!r} of topic {topic!r} is unknown to the typestore; register '
                    'its .msg definition (haptic_typestore(msg_dirs=...))'
                )
        try:
            writer = Writer(self.path, version=BAG_VERSION, storage_plugin=self._plugin)
            writer.open()
        except Exception as exc:  # noqa: BLE001 (rosbags raises several kinds)
            raise RecordingError(f'cannot create bag {self.path}: {exc}') from exc
        self._writer = writer
        storage = getattr(writer, 'storage', None)
        self._mcap = (isinstance(storage, McapWriter)
                      and writer.compression_mode == CompressionMode.NONE
                      and all(hasattr(storage, a) for a in (
                          'chunk', 'channel_stats', 'message_start_time', 'message_end_time'))
                      and all(hasattr(writer, a) for a in (
                          'counts', 'min_timestamp', 'max_timestamp')))
        for topic, msgtype in self._pending_topics.items():
            self.add_topic(topic, msgtype)
        self._thread = threading.Thread(target=self._run, name='bag_writer', daemon=True)
        self._thread.start()

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Add a connection (before or after :meth:`open`); its messages may then be put."""
        if msgtype not in self.typestore.fielddefs:
            raise RecordingError(
                f'type {msgtype!r} of topic {topic!r} is unknown to the typestore; register its '
                '.msg definition (haptic_typestore(msg_dirs=...))'
            )
        if topic in self.topics:
            if self.topics[topic] != msgtype:
                raise RecordingError(
                    f'topic {topic!r} is recorded as {self.topics[topic]}, not {msgtype}'
                )
            return
        if self._writer is None:
            self._pending_topics[topic] = msgtype
            return
        with self._lock:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=self.typestore
            )
        self._sizes[topic] = self.typestore.get_msgdef(msgtype).getsize_cdr
        if self._generated_cdr:
            self._cdr[topic] = cdr_serializer(self.typestore, msgtype)
        self.topics[topic] = msgtype
        self.received[topic] = 0
        self.written[topic] = 0
        self.dropped[topic] = 0

    def put(self, topic: str, timestamp_ns: int, data: bytes) -> bool:
        """Queue one serialized message; never blocks.

        Args:
            topic: a topic added with :meth:`add_topic`.
            timestamp_ns: the bag timestamp of the message [ns].
            data: its CDR bytes.

        Returns:
            False when the message was dropped (queue full, or the bag is closed).
        """
        self.received[topic] += 1
        if self.closed or self.failed or len(self._queue) >= self.queue_size:
            self.dropped[topic] += 1
            return False
        self._queue.append((topic, timestamp_ns, data))
        return True

    def put_message(self, topic: str, timestamp_ns: int, msg: object) -> bool:
        """Serialize one message object now and queue its bytes; never blocks.

        As :meth:`put`. The message is not held: a queue of live message objects (about 120
        of them between two passes of the writer at 1 kHz) keeps Python's cyclic garbage
        collector busy (young collections whose survivors are promoted, then full collections of
        the whole heap, tens of milliseconds each), where bytes cost it nothing. A message that
        cannot be serialized is dropped and counted (:attr:`write_error` says why). Needs the
        ``serializer`` of the constructor.
        """
        if self._serializer is None:
            raise RecordingError('put_message needs the serializer argument of BagRecorder')
        self.received[topic] += 1
        if self.closed or self.failed or len(self._queue) >= self.queue_size:
            self.dropped[topic] += 1
            return False
        try:
            data = self.serialize(topic, msg)
        except Exception as exc:  # noqa: BLE001 (the loop never sees a recording error)
            self.dropped[topic] += 1
            self.write_error = f'{type(exc).__name__}: {exc}'
            return False
        self._queue.append((topic, timestamp_ns, data))
        return True

    def serialize(self, topic: str, msg: object) -> bytes:
        """The exact CDR bytes of ``msg`` of ``topic``'s type (:meth:`put_message`)."""
        generated = self._cdr.get(topic)
        if generated is not None:
            try:
                return generated(msg)
            except Exception:  # noqa: BLE001, S110 - the serializer decides: it packs or raises
                pass
        data = self._serializer(msg)
        size = 4 + self._sizes[topic](0, msg, self.typestore)
        if len(data) < size:
            raise RecordingError(
                f'serializer gave {len(data)} bytes for a {self.topics[topic]} of {size} bytes')
        return data[:size]

    def set_custom_data(self, key: str, value: str) -> None:
        """Store ``key: value`` (text) in the bag's ``custom_data`` metadata at close."""
        self._custom[str(key)] = str(value)

    def _fail(self, exc: OSError) -> None:
        """Stop the recording after a failed write: drop (and count) what is queued.

        :attr:`failed` says what happened (``WRITE_FAILURES``: a full disk, a file size limit,
        a quota), the bag, and how many messages are kept: those in the chunks flushed to the
        file so far, which ``haptic_experiment recover`` reads back (it may find a few more).
        """
        reason = WRITE_FAILURES.get(exc.errno, 'write failed')
        self.failed = (f'{reason}: {exc.strerror or exc} ({self.path}); {self.kept} messages kept '
                       f'in complete chunks (haptic_experiment recover {self.path})')
        self.write_error = f'{type(exc).__name__}: {exc}'
        while self._queue:
            topic, _, _ = self._queue.popleft()
            self.dropped[topic] += 1

    def _flush_chunk(self) -> None:
        """Close the storage's pending MCAP chunk and push it to the file."""
        storage = getattr(self._writer, 'storage', None)
        if storage is None or not hasattr(storage, 'close_chunk'):
            return  # sqlite3 commits by itself
        with self._lock:
            if storage.chunk.bio.tell():
                storage.close_chunk()
                self.chunks_flushed += 1
            storage.bio.flush()
            self.kept = sum(self.written.values())  # every closed chunk is in the file

    def _write(self, batch: list) -> bool:
        """Serialize and write ``batch`` (queue entries), in order; True when one was written.

        A message that cannot be serialized or written is dropped and counted (the last error
        in :attr:`write_error`); a failed write to the file stops the recording (:meth:`_fail`).
        """
        records = []
        for topic, stamp, data in batch:
            if not isinstance(data, (bytes, memoryview)):
                try:
                    data = self.serialize(topic, data)
                except Exception as exc:  # noqa: BLE001 (keep recording the other messages)
                    self.write_error = f'{type(exc).__name__}: {exc}'
                    self.dropped[topic] += 1
                    continue
            records.append((topic, int(stamp), data))
        if self._mcap:
            return self._write_mcap(records)
        for i, (topic, stamp, data) in enumerate(records):
            try:
                with self._lock:
                    self._writer.write(self._connections[topic], stamp, data)
                self.written[topic] += 1
            except OSError as exc:
                for rest, _, _ in records[i:]:
                    self.dropped[rest] += 1
                self._fail(exc)
                break
            except Exception as exc:  # noqa: BLE001 (keep recording the other messages)
                self.write_error = f'{type(exc).__name__}: {exc}'
                self.dropped[topic] += 1
        return bool(records)

    def _write_mcap(self, records: list) -> bool:
        """Append ``records`` (topic, stamp, CDR) to the pending MCAP chunk, as rosbags would.

        What ``Writer.write`` and ``McapWriter.write`` do per message, for many at once: the
        message record in the chunk, its chunk index entry, the chunk's and the file's time
        range and message counts; the chunk closed once it holds more than
        :data:`MCAP_CHUNK_BYTES`, after the message that took it past them.
        """
        if not records:
            return False
        writer = self._writer
        storage = writer.storage
        connections, written = self._connections, self.written
        pack = _MCAP_MESSAGE.pack
        counts: dict[int, int] = {}
        done = 0
        with self._lock:
            chunk = storage.chunk
            bio, index = chunk.bio, chunk.msgs
            offset = bio.tell()
            start, end = chunk.message_start_time, chunk.message_end_time
            parts: list = []
            try:
                for topic, stamp, data in records:
                    cid = connections[topic].id
                    index[cid].append((stamp, offset))
                    size = len(data)
                    parts.append(pack(0x05, 22 + size, cid, 0, stamp, stamp))
                    parts.append(data)
                    offset += 31 + size
                    if stamp < start:
                        start = stamp
                    if stamp > end:
                        end = stamp
                    counts[cid] = counts.get(cid, 0) + 1
                    written[topic] += 1
                    done += 1
                    if offset > MCAP_CHUNK_BYTES:
                        bio.write(b''.join(parts))
                        parts = []
                        chunk.message_start_time, chunk.message_end_time = start, end
                        storage.close_chunk()
                        chunk = storage.chunk
                        bio, index = chunk.bio, chunk.msgs
                        offset = bio.tell()
                        start, end = chunk.message_start_time, chunk.message_end_time
            except OSError as exc:
                # the chunk of the message that filled it could not be written: that message
                # and those after it are dropped (the chunk's earlier messages stay in the
                # pending chunk, counted written, as with rosbags' own write)
                done -= 1
                topic = records[done][0]
                written[topic] -= 1
                counts[connections[topic].id] -= 1
                for rest, _, _ in records[done:]:
                    self.dropped[rest] += 1
                self._fail(exc)
            finally:
                if parts:
                    bio.write(b''.join(parts))
                chunk.message_start_time, chunk.message_end_time = start, end
                stamps = [r[1] for r in records[:done]]
                if stamps:
                    low, high = min(stamps), max(stamps)
                    storage.message_start_time = min(storage.message_start_time, low)
                    storage.message_end_time = max(storage.message_end_time, high)
                    writer.min_timestamp = min(writer.min_timestamp, low)
                    writer.max_timestamp = max(writer.max_timestamp, high)
                for cid, n in counts.items():
                    storage.channel_stats[cid] += n
                    writer.counts[cid] += n
        return done > 0

    def _run(self) -> None:
        queue = self._queue
        pop = queue.popleft
        last_flush = time.monotonic()
        dirty = False
        while True:
            stopping = self._stop.is_set()
            self._busy = True
            while queue and not self.failed:
                batch = [pop() for _ in range(min(len(queue), WRITE_BATCH))]
                dirty = self._write(batch) or dirty
            if dirty and not self.failed and not stopping and (
                    time.monotonic() - last_flush >= self.chunk_period_s):
                try:
                    self._flush_chunk()
                except OSError as exc:
                    self._fail(exc)
                last_flush, dirty = time.monotonic(), False
            self._busy = False
            if stopping:
                return
            time.sleep(WRITER_POLL_S)

    def pending(self) -> int:
        """Messages queued and not yet written."""
        return len(self._queue) + int(self._busy)

    def flush(self, timeout_s: float = 10.0) -> bool:
        """Wait until the queue is empty (at most ``timeout_s`` [s]); True when it is."""
        deadline = time.monotonic() + timeout_s
        while self.pending():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.005)
        return True

    def stats(self) -> dict:
        """Counts per topic: received, written, dropped; plus totals and the last write error."""
        return {
            'received': dict(self.received),
            'written': dict(self.written),
            'dropped': dict(self.dropped),
            'total_received': sum(self.received.values()),
            'total_written': sum(self.written.values()),
            'total_dropped': sum(self.dropped.values()),
            'write_error': self.write_error,
            'failed': self.failed,
            'kept': self.kept,
        }

    def close(self) -> dict:
        """Write every queued message, the custom metadata and ``metadata.yaml``; idempotent.

        Returns:
            :meth:`stats` after the last write.
        """
        if self.closed or self._writer is None:
            self.closed = True
            return self.stats()
        self.closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        stats = self.stats()
        with self._lock:
            for key, value in self._custom.items():
                self._writer.set_custom_data(key, value)
            self._writer.set_custom_data(
                'recorder_stats', yaml.safe_dump(stats, sort_keys=True, default_flow_style=False)
            )
            try:
                self._writer.close()
            except OSError as exc:
                if not self.failed:
                    self._fail(exc)
                stats = self.stats()  # the complete chunks stay recoverable
        return stats

    def __enter__(self) -> BagRecorder:
        """Open the bag."""
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        """Close the bag."""
        self.close()
