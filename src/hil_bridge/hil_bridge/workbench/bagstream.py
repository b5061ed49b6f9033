"""Streaming reader of rosbag2 bags into preallocated numpy arrays, one per topic and field.

:func:`hil_bridge.workbench.analysis.load_bag` is built on :func:`read_arrays`. Memory grows by the
arrays (tens of bytes per message), not by Python objects:

* the arrays of a topic are allocated once, with the message count of the bag's metadata (grown
  by half when a time window or a wrong count makes that too small);
* messages are read as their CDR bytes, cut out of the MCAP chunks with numpy (or collected in
  blocks of :data:`BLOCK` messages per topic from the ``rosbags`` reader for other bags); the
  byte offsets of every field are computed once per topic from the message definition stored
  in the bag and the first message (CDR: OMG DDS-XTYPES, plain CDR version 1, which
  rosbag2 writes), and the fields of a whole block are cut out of the bytes with numpy;
* a message whose strings or sequences have other lengths than the first one's (for example a
  controller that changed its variant) is decoded on its own with the ``rosbags`` deserializer,
  as are all messages of types with sequences of messages (parameter events);
* strings are stored once per distinct value (the same ``str``, or the same ``list`` of
  ``str``, is shared by all messages that carry it).

The arrays equal those of the message-by-message reader :func:`read_decoded` (same keys,
shapes, dtypes and values); the tests compare the two on recorded bags.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from hil_bridge.workbench.errors import WorkbenchError

__all__ = ['BLOCK', 'BagReadError', 'flatten_message', 'read_arrays', 'read_decoded']

# Messages of one topic whose bytes are collected before their fields are cut out.
BLOCK = 4096
# Fields of the message headers that are not data.
_SKIP = frozenset({'header', '__msgtype__'})
# CDR sizes and numpy kinds of the ROS 2 base types.
_BASE = {
    'bool': ('?', 1), 'byte': ('u1', 1), 'char': ('u1', 1), 'octet': ('u1', 1),
    'int8': ('i1', 1), 'uint8': ('u1', 1), 'int16': ('i2', 2), 'uint16': ('u2', 2),
    'int32': ('i4', 4), 'uint32': ('u4', 4), 'int64': ('i8', 8), 'uint64': ('u8', 8),
    'float32': ('f4', 4), 'float64': ('f8', 8),
}
_CDR_HEADER = 4


class BagReadError(WorkbenchError):
    """A message cannot be read with the layout of its topic (a bug or a corrupted bag)."""


# --- the reference: one decoded message at a time -----------------------------------------------

def flatten_message(msg, prefix: str, out: dict) -> None:
    """Fields of a decoded message as ``{'a.b': value}`` (vectors ``[x, y, z]``, times in ns)."""
    for name in getattr(msg, '__dataclass_fields__', {}):
        if name in _SKIP:
            continue
        value = getattr(msg, name)
        key = f'{prefix}{name}'
        if hasattr(value, '__dataclass_fields__'):
            fields = value.__dataclass_fields__
            if set(fields) >= {'x', 'y', 'z'} and 'w' not in fields:
                out[key] = np.array([value.x, value.y, value.z], dtype=float)
            elif set(fields) == {'sec', 'nanosec', '__msgtype__'} or set(fields) == {
                'sec', 'nanosec'
            }:
                out[key] = int(value.sec) * 1_000_000_000 + int(value.nanosec)
            else:
                flatten_message(value, key + '.', out)
        elif isinstance(value, np.ndarray):
            out[key] = value
        elif isinstance(value, (bool, int, float, np.number, np.bool_)):
            out[key] = value
        elif isinstance(value, list) and value and isinstance(value[0], str):
            out[key] = list(value)
        elif isinstance(value, str):
            out[key] = value


def _message_row(msg, msgtype: str, timestamp: int) -> dict:
    flat: dict = {}
    header = getattr(msg, 'header', None)
    stamp = getattr(header, 'stamp', None) if header is not None else None
    if stamp is None and msgtype == 'rosgraph_msgs/msg/Clock':
        stamp = msg.clock
    flat['stamp'] = (
        int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec) if stamp is not None
        else int(timestamp)
    )
    flatten_message(msg, '', flat)
    return flat


def _stack(rows: list) -> np.ndarray | list:
    first = rows[0]
    if isinstance(first, (list, str)):
        return rows
    if isinstance(first, np.ndarray):
        if any(r.shape != first.shape for r in rows):
            return rows
        return np.stack(rows)
    return np.asarray(rows)


def read_decoded(path: Path | str, topics: Iterable[str] | None = None
                 ) -> tuple[dict[str, dict], dict[str, str]]:
    """Arrays by topic and field, every message decoded into a Python dict first.

    The reference for :func:`read_arrays` (same result); memory grows by about 1.5 kB per
    message, so it suits short bags only.

    Returns:
        ``(arrays, types)``: ``arrays[topic][field]`` sorted by stamp, ``types[topic]``.
    """
    from rosbags.highlevel import AnyReader

    wanted = set(topics) if topics is not None else None
    rows: dict[str, list[dict]] = {}
    types: dict[str, str] = {}
    with AnyReader([Path(path)]) as reader:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for conn in conns:
            types[conn.topic] = conn.msgtype
            rows.setdefault(conn.topic, [])
        for conn, timestamp, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            rows[conn.topic].append(_message_row(msg, conn.msgtype, timestamp))
    arrays: dict[str, dict] = {}
    for topic, items in rows.items():
        if not items:
            arrays[topic] = {'stamp': np.zeros(0, np.int64), 't': np.zeros(0)}
            continue
        order = np.argsort([r['stamp'] for r in items], kind='stable')
        items = [items[i] for i in order]
        data: dict = {}
        for key in items[0]:
            values = [r.get(key) for r in items]
            if any(v is None for v in values):
                continue
            data[key] = _stack(values)
        data['stamp'] = np.asarray(data['stamp'], dtype=np.int64)
        data['t'] = data['stamp'] * 1e-9
        arrays[topic] = data
    return arrays, types


# --- layout of a message type in CDR ------------------------------------------------------------

class _UnsupportedError(Exception):
    """The type has a part the block reader does not cut out (sequences of messages)."""


class _Layout:
    """Byte offsets of the flattened fields of one message.

    Valid for every message of the topic with the same total length and the same string and
    sequence lengths (``prefixes``).
    """

    def __init__(self, store, msgtype: str, raw: bytes):
        self.raw = raw
        self.little = raw[1] in (1, 3)
        self.order = '<' if self.little else '>'
        self.length = len(raw)
        self.pos = _CDR_HEADER
        self.prefixes: list[int] = []
        # (key, kind, spec): kind 'num' (offset, dtype, count, scalar), 'vec' (offsets x, y, z),
        # 'time' (offset), 'str' (offset, length), 'strlist' ([(offset, length)], start, end)
        self.entries: list[tuple[str, str, tuple]] = []
        self.store = store
        self._walk(msgtype, '', top=True)
        if not self.pos <= self.length < self.pos + 8:  # CDR pads the end to 4 or 8 bytes
            raise _UnsupportedError(
                f'{msgtype}: layout ends at {self.pos}, message has {self.length}')

    def _align(self, n: int) -> None:
        rel = self.pos - _CDR_HEADER
        self.pos = _CDR_HEADER + -(-rel // n) * n

    def _u32(self) -> int:
        self._align(4)
        offset = self.pos
        self.prefixes.append(offset)
        self.pos += 4
        return int(np.frombuffer(self.raw, self.order + 'u4', 1, offset)[0])

    def _string(self) -> tuple[int, int]:
        n = self._u32()
        start = self.pos
        self.pos += n
        return start, max(n - 1, 0)  # without the terminating null

    def _base(self, name: str, count: int) -> int:
        kind, size = _BASE[name]
        self._align(size)
        offset = self.pos
        self.pos += size * count
        return offset

    def _walk(self, msgtype: str, prefix: str, top: bool = False, record: bool = True) -> None:
        _, fields = self.store.fielddefs[msgtype]
        for name, (nodetype, detail) in fields:
            key = f'{prefix}{name}'
            keep = record and (name != 'header' or top) and name != '__msgtype__'
            self._field(key, nodetype.value, detail, keep)

    def _field(self, key: str, nodetype: int, detail, keep: bool) -> None:
        if nodetype == 1:  # BASE
            base, _ = detail
            if base == 'string':
                start, n = self._string()
                if keep:
                    self.entries.append((key, 'str', (start, n)))
                return
            if base not in _BASE:
                raise _UnsupportedError(f'base type {base}')
            offset = self._base(base, 1)
            if keep:
                self.entries.append((key, 'num', (offset, _BASE[base][0], 1, True)))
            return
        if nodetype == 2:  # NAME: a nested message
            _, fields = self.store.fielddefs[detail]
            names = [f[0] for f in fields]
            if keep and set(names) >= {'x', 'y', 'z'} and 'w' not in names:
                offsets = {}
                for name, (nt, det) in fields:
                    if name in ('x', 'y', 'z') and nt.value == 1 and det[0] in _BASE:
                        offsets[name] = (self._base(det[0], 1), _BASE[det[0]][0])
                    else:
                        self._field(name, nt.value, det, False)
                self.entries.append((key, 'vec', tuple(offsets[n] for n in 'xyz')))
                return
            if keep and set(names) == {'sec', 'nanosec'}:
                start = self._base('int32', 1)
                self._base('uint32', 1)
                self.entries.append((key, 'time', (start,)))
                return
            self._walk(detail, key + '.', record=keep)
            return
        # ARRAY (3) or SEQUENCE (4): ((element nodetype, element detail), fixed length)
        (elem_type, elem_detail), fixed = detail
        count = fixed if nodetype == 3 else self._u32()
        if elem_type.value == 1 and elem_detail[0] == 'string':
            start = self.pos
            items = [self._string() for _ in range(count)]
            if keep and count:
                self.entries.append((key, 'strlist', (tuple(items), start, self.pos)))
            return
        if elem_type.value == 1 and elem_detail[0] in _BASE:
            if count == 0 and nodetype == 4:
                kind, _ = _BASE[elem_detail[0]]
                if keep:
                    self.entries.append((key, 'num', (self.pos, kind, 0, False)))
                return
            offset = self._base(elem_detail[0], count)
            if keep:
                self.entries.append((key, 'num', (offset, _BASE[elem_detail[0]][0], count, False)))
            return
        raise _UnsupportedError(f'{key}: sequence or array of {elem_detail}')

    def cut(self, block: np.ndarray) -> dict:
        """Fields of a block of messages with this layout (``block``: n x length bytes)."""
        out: dict = {}
        n = len(block)
        for key, kind, spec in self.entries:
            if kind == 'num':
                offset, code, count, scalar = spec
                size = np.dtype(code).itemsize
                dtype = np.dtype(self.order + code)
                values = np.ascontiguousarray(block[:, offset:offset + size * count])
                values = values.view(dtype).reshape(n, count).astype(dtype.newbyteorder('='))
                if scalar:
                    values = values[:, 0]
                    if code[0] in 'iu':
                        values = values.astype(np.int64)
                    elif code[0] == 'f':
                        values = values.astype(np.float64)
                elif code == 'f4':
                    values = values.astype(np.float32)
                out[key] = values
            elif kind == 'vec':
                cols = []
                for offset, code in spec:
                    size = np.dtype(code).itemsize
                    raw = np.ascontiguousarray(block[:, offset:offset + size])
                    cols.append(raw.view(np.dtype(self.order + code))[:, 0].astype(float))
                out[key] = np.stack(cols, axis=1)
            elif kind == 'time':
                (offset,) = spec
                sec = np.ascontiguousarray(block[:, offset:offset + 4]).view(self.order + 'i4')
                nsec = np.ascontiguousarray(block[:, offset + 4:offset + 8]).view(
                    self.order + 'u4')
                out[key] = sec[:, 0].astype(np.int64) * 1_000_000_000 + nsec[:, 0]
            elif kind == 'str':
                start, length = spec
                out[key] = ('str', self._distinct(block[:, start:start + length],
                                                  lambda b: bytes(b).decode()))
            else:
                items, start, end = spec

                def decode(b, items=items, start=start):
                    b = bytes(b)
                    return [b[s - start:s - start + m].decode() for s, m in items]

                out[key] = ('str', self._distinct(block[:, start:end], decode))
        return out

    @staticmethod
    def _distinct(region: np.ndarray, decode) -> np.ndarray:
        """Decoded values of byte rows, one Python object per distinct row."""
        n, width = region.shape
        values = np.empty(n, dtype=object)
        if width == 0:
            values[:] = [decode(b'')] * n
            return values
        rows = np.ascontiguousarray(region).view(f'V{width}')[:, 0]
        unique, inverse = np.unique(rows, return_inverse=True)
        decoded = np.empty(len(unique), dtype=object)
        decoded[:] = [decode(u.tobytes()) for u in unique]
        return decoded[inverse.reshape(-1)]


# --- columns ------------------------------------------------------------------------------------

class _Column:
    """One field of one topic.

    A preallocated array, or an object array for strings and rows of different shapes.
    """

    def __init__(self, capacity: int, sample):
        self.filled = 0
        self.objects = not isinstance(sample, np.ndarray) or sample.dtype == object
        if self.objects:
            self.data = np.empty(capacity, dtype=object)
        else:
            self.data = np.empty((capacity,) + sample.shape[1:], dtype=sample.dtype)
        self.ragged = False
        self.kind = 'str' if self.objects else 'array'

    def grow(self, capacity: int) -> None:
        new = np.empty((capacity,) + self.data.shape[1:], dtype=self.data.dtype)
        new[:len(self.data)] = self.data
        self.data = new

    def _to_ragged(self, rows: int) -> None:
        old = self.data
        self.data = np.empty(len(old), dtype=object)
        for i in range(rows):
            self.data[i] = old[i]
        self.objects = True
        self.ragged = True

    def put_block(self, start: int, values, total_rows: int) -> None:
        n = len(values)
        if not self.objects:
            if values.shape[1:] != self.data.shape[1:]:
                self._to_ragged(total_rows)
            else:
                self.data[start:start + n] = values
                self.filled += n
                return
        if self.ragged and isinstance(values, np.ndarray) and values.dtype != object:
            for i in range(n):
                self.data[start + i] = values[i]
        else:
            self.data[start:start + n] = values
        self.filled += n

    def put(self, row: int, value, total_rows: int) -> None:
        if not self.objects:
            value = np.asarray(value)
            if value.shape != self.data.shape[1:]:
                self._to_ragged(total_rows)
            else:
                self.data[row] = value
                self.filled += 1
                return
        self.data[row] = value
        self.filled += 1

    def result(self, n: int, order: np.ndarray | None):
        """The filled rows, in ``order``; the column's own storage is released."""
        data, self.data = self.data, None
        if order is not None:
            data = data[:n][order]
        elif len(data) != n:
            data = data[:n].copy()
        if self.objects:
            return data.tolist()
        return data


class _Topic:
    """Arrays of one topic being filled."""

    def __init__(self, store, msgtype: str, capacity: int):
        self.store = store
        self.msgtype = msgtype
        self.capacity = max(int(capacity), 1)
        self.n = 0
        self.stamp = np.empty(self.capacity, np.int64)
        self.columns: dict[str, _Column] = {}
        self.layout: _Layout | bool | None = None
        self.raws: list = []
        self.timestamps: list[int] = []
        self.strings: dict = {}
        self.messages: list = []

    def add(self, timestamp: int, raw) -> None:
        self.raws.append(raw)
        self.timestamps.append(timestamp)
        if len(self.raws) >= BLOCK:
            self.flush()

    def _reserve(self, k: int) -> None:
        if self.n + k <= self.capacity:
            return
        self.capacity = max(self.n + k, int(self.capacity * 1.5) + 16)
        new = np.empty(self.capacity, np.int64)
        new[:self.n] = self.stamp[:self.n]
        self.stamp = new
        for col in self.columns.values():
            col.grow(self.capacity)

    def _column(self, key: str, sample) -> _Column:
        col = self.columns.get(key)
        if col is None:
            col = self.columns[key] = _Column(self.capacity, sample)
        return col

    def flush(self) -> None:
        raws, timestamps = self.raws, self.timestamps
        if not raws:
            return
        self.raws, self.timestamps = [], []
        k = len(raws)
        self._reserve(k)
        base = self.n
        if self.layout is None:
            try:
                self.layout = _Layout(self.store, self.msgtype, bytes(raws[0]))
            except (_UnsupportedError, KeyError, IndexError, ValueError):
                self.layout = False
        fast = np.zeros(k, bool)
        layout = self.layout
        if layout:
            length = layout.length
            same = np.fromiter((len(r) == length for r in raws), bool, k)
            if same.any():
                index = np.flatnonzero(same)
                block = np.frombuffer(b''.join(raws[i] for i in index), np.uint8).reshape(
                    len(index), length)
                template = np.frombuffer(layout.raw, np.uint8)
                ok = np.all(block[:, :2] == template[:2], axis=1)
                for offset in layout.prefixes:
                    ok &= np.all(block[:, offset:offset + 4] == template[offset:offset + 4],
                                 axis=1)
                index, block = index[ok], block[ok]
                fast[index] = True
                if len(index):
                    self._put_fast(base, index, block, timestamps, k)
        for i in np.flatnonzero(~fast):
            self._put_decoded(base + i, bytes(raws[i]), timestamps[i], self.n + k)
        self.n += k

    def _put_decoded(self, row_index: int, raw: bytes, timestamp: int, total: int) -> None:
        """One message decoded by the rosbags deserializer into row ``row_index``."""
        msg = self.store.deserialize_cdr(raw, self.msgtype)
        row = _message_row(msg, self.msgtype, int(timestamp))
        self.stamp[row_index] = row.pop('stamp')
        for key, value in row.items():
            if isinstance(value, str):
                value = self.strings.setdefault(value, value)
            elif isinstance(value, list):
                value = self.strings.setdefault(tuple(value), value)
            sample = value if isinstance(value, (str, list)) else np.asarray([value])
            self._column(key, sample).put(row_index, value, total)

    def add_block(self, timestamps: np.ndarray, block: np.ndarray) -> None:
        """Messages of one length at once: ``block`` (k x length bytes), their bag times."""
        self.flush()  # what came before, first
        k = len(block)
        if self.layout is None:
            try:
                self.layout = _Layout(self.store, self.msgtype, block[0].tobytes())
            except (_UnsupportedError, KeyError, IndexError, ValueError):
                self.layout = False
        layout = self.layout
        if not layout or layout.length != block.shape[1]:
            self.raws = [block[i].tobytes() for i in range(k)]
            self.timestamps = [int(t) for t in timestamps]
            self.flush()
            return
        self._reserve(k)
        base = self.n
        template = np.frombuffer(layout.raw, np.uint8)
        ok = np.all(block[:, :2] == template[:2], axis=1)
        for offset in layout.prefixes:
            ok &= np.all(block[:, offset:offset + 4] == template[offset:offset + 4], axis=1)
        index = np.flatnonzero(ok)
        if len(index):
            self._put_fast(base, index, block if len(index) == k else block[index],
                           timestamps, k)
        for i in np.flatnonzero(~ok):
            self._put_decoded(base + i, block[i].tobytes(), timestamps[i], self.n + k)
        self.n += k

    def _put_fast(self, base, index, block, timestamps, k) -> None:
        values = self.layout.cut(block)
        contiguous = len(index) == k
        if 'header.stamp' in values:
            stamps = values.pop('header.stamp')
        elif self.msgtype == 'rosgraph_msgs/msg/Clock' and 'clock' in values:
            stamps = values['clock']
        else:
            stamps = np.asarray(timestamps, np.int64)[index]
        if 'stamp' in values:
            stamps = values['stamp']
        rows = base + index
        self.stamp[rows] = stamps
        for key, value in values.items():
            if key.startswith('header.'):
                continue
            if isinstance(value, tuple):  # strings: intern across blocks
                _, objects = value
                for j, obj in enumerate(objects):
                    hashable = tuple(obj) if isinstance(obj, list) else obj
                    objects[j] = self.strings.setdefault(hashable, obj)
                value = objects
            col = self._column(key, value)
            if contiguous:
                col.put_block(base, value, self.n + k)
            else:
                for j, row in enumerate(rows):
                    col.put(row, value[j], self.n + k)

    def result(self) -> dict:
        self.flush()
        n = self.n
        if n == 0:
            return {'stamp': np.zeros(0, np.int64), 't': np.zeros(0)}
        stamp = self.stamp[:n]
        order = None
        if np.any(np.diff(stamp) < 0):
            order = np.argsort(stamp, kind='stable')
        data: dict = {'stamp': None}
        for key, col in self.columns.items():
            if col.filled == n:  # else missing in some message (an empty string list, ...)
                data[key] = col.result(n, order)
            col.data = None
        self.columns = {}
        if order is not None:
            stamp = stamp[order]
        elif len(self.stamp) != n:
            stamp = stamp.copy()
        self.stamp = None
        data['stamp'] = stamp
        data['t'] = stamp * 1e-9
        return data


def _chunk_messages(reader, conns, start_ns, stop_ns):
    """Messages of an indexed MCAP rosbag2 bag, per chunk and connection.

    Yields ``(connection, times, block, raws)``: the messages' bag times and either their bytes
    as one ``block`` (n x length, when they have one length) or a list ``raws``. The records of
    each chunk are walked with ``struct`` over the decompressed bytes and the messages are cut
    out with one numpy gather (the ``rosbags`` reader builds a file object and a tuple per
    message, most of the reading time). Per connection they come in the order of the ``rosbags``
    reader (chunks in time order, a chunk's messages sorted by time), so the arrays are the same.
    ``None`` when the bag is not one this handles (another storage, several files, message
    compression, chunks overlapping in time): then the ``rosbags`` reader is used.
    """
    import struct

    try:
        from rosbags.rosbag2.storage_mcap import McapReader, decompress

        (bag,) = reader.readers
        storage = bag.storage
        (mcap,) = storage.storages
        if not isinstance(mcap, McapReader) or not mcap.chunks or mcap.bio is None:
            return None
        meta = storage.metadata
        mode = meta.get('compression_mode', '') if isinstance(meta, dict) else getattr(
            meta, 'compression_mode', '')
        if mode == 'message':
            return None
    except (AttributeError, ImportError, TypeError, ValueError):
        return None
    cmap = {}
    for x in mcap.connections:
        for c in conns:
            if c.topic == x.topic and c.msgtype == x.msgtype:
                cmap[x.id] = c
    chunks = sorted((c for c in mcap.chunks
                     if any(c.channel_count.get(cid, 0) for cid in cmap)),
                    key=lambda c: c.message_start_time)
    pairs = zip(chunks, chunks[1:], strict=False)
    if any(b.message_start_time < a.message_end_time for a, b in pairs):
        return None
    lo = -(2**63) if start_ns is None else start_ns
    hi = 2**63 if stop_ns is None else stop_ns
    record = struct.Struct('<BQ').unpack_from
    message = struct.Struct('<HIQ').unpack_from

    def generate():
        bio = mcap.bio
        for chunk in chunks:
            if chunk.message_end_time < lo or chunk.message_start_time >= hi:
                continue
            bio.seek(chunk.chunk_start_offset + 9 + 24)
            crc = struct.unpack('<I', bio.read(4))[0]
            bio.seek(chunk.chunk_start_offset + 9 + 40 + len(chunk.compression))
            raw = decompress(bio.read(chunk.compressed_size), chunk.compression,
                             chunk.uncompressed_size, crc)
            found: dict[int, list] = {cid: [] for cid in cmap}
            pos, end = 0, len(raw)
            while pos < end:
                op, size = record(raw, pos)
                pos += 9
                if op == 0x05:
                    channel, _, log_time = message(raw, pos)
                    rows = found.get(channel)
                    if rows is not None and lo <= log_time < hi:
                        rows.append((log_time, pos + 22, size - 22))
                pos += size
            data = np.frombuffer(raw, np.uint8)
            for cid, rows in found.items():
                if not rows:
                    continue
                rows = np.array(rows, dtype=np.int64)
                rows = rows[np.argsort(rows[:, 0], kind='stable')]  # as the rosbags reader
                times, starts, sizes = rows[:, 0], rows[:, 1], rows[:, 2]
                if np.all(sizes == sizes[0]):
                    block = data[starts[:, None] + np.arange(int(sizes[0]))]
                    yield cmap[cid], times, block, None
                else:
                    yield cmap[cid], times, None, [raw[a:a + n] for a, n in
                                                   zip(starts, sizes, strict=True)]

    return generate()


def read_arrays(
    path: Path | str,
    topics: Iterable[str] | None = None,
    start: float | None = None,
    stop: float | None = None,
    keep_messages: bool = False,
) -> tuple[dict[str, dict], dict[str, str], dict[str, int], dict[str, list]]:
    """Arrays by topic and field of a bag, streamed (module docstring).

    Args:
        path: bag folder.
        topics: topics to read (default: all).
        start: beginning of the time window [s] of bag time (the header stamps of the
            recorder's bags), ``start <= t``; ``None``: from the beginning.
        stop: end of the window [s], ``t < stop``; ``None``: to the end.
        keep_messages: also return the decoded messages (costs their memory).

    Returns:
        ``(arrays, types, counts, messages)``.
    """
    from rosbags.highlevel import AnyReader

    wanted = set(topics) if topics is not None else None
    start_ns = None if start is None else int(round(start * 1e9))
    stop_ns = None if stop is None else int(round(stop * 1e9))
    states: dict[int, _Topic] = {}
    by_topic: dict[str, list[_Topic]] = {}
    messages: dict[str, list] = {}
    with AnyReader([Path(path)]) as reader:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        span = max(reader.end_time - reader.start_time, 1)
        fraction = 1.0
        if start_ns is not None or stop_ns is not None:
            lo = max(start_ns if start_ns is not None else reader.start_time, reader.start_time)
            hi = min(stop_ns if stop_ns is not None else reader.end_time, reader.end_time)
            fraction = min(1.0, max(0.0, (hi - lo) / span) * 1.05 + 0.01)
        store = _typestore(reader)
        for conn in conns:
            state = _Topic(store, conn.msgtype, int(np.ceil(conn.msgcount * fraction)))
            states[conn.id] = state
            by_topic.setdefault(conn.topic, []).append(state)
        chunks = None if keep_messages or not conns else _chunk_messages(
            reader, conns, start_ns, stop_ns)
        if chunks is not None:
            for conn, times, block, raws in chunks:
                if block is not None:
                    states[conn.id].add_block(times, block)
                else:
                    for timestamp, raw in zip(times, raws, strict=True):
                        states[conn.id].add(int(timestamp), raw)
        else:
            for conn, timestamp, raw in reader.messages(connections=conns, start=start_ns,
                                                        stop=stop_ns):
                states[conn.id].add(timestamp, raw)
                if keep_messages:
                    messages.setdefault(conn.topic, []).append(
                        reader.deserialize(raw, conn.msgtype))
    arrays: dict[str, dict] = {}
    types: dict[str, str] = {}
    counts: dict[str, int] = {}
    for topic, parts in by_topic.items():
        if len(parts) > 1:  # one topic over several connections: merge them in one
            merged = parts[0]
            arrays[topic] = _merge([p.result() for p in parts])
            counts[topic] = sum(p.n for p in parts)
            types[topic] = merged.msgtype
            continue
        arrays[topic] = parts[0].result()
        counts[topic] = parts[0].n
        types[topic] = parts[0].msgtype
    return arrays, types, counts, messages


def _merge(parts: list[dict]) -> dict:
    parts = [p for p in parts if len(p['stamp'])]
    if not parts:
        return {'stamp': np.zeros(0, np.int64), 't': np.zeros(0)}
    keys = [k for k in parts[0] if all(k in p for p in parts)]
    stamp = np.concatenate([p['stamp'] for p in parts])
    order = np.argsort(stamp, kind='stable')
    out = {}
    for key in keys:
        values = [p[key] for p in parts]
        if all(isinstance(v, np.ndarray) for v in values) and len(
                {v.shape[1:] for v in values}) == 1:
            out[key] = np.concatenate(values)[order]
        else:
            flat = [x for v in values for x in list(v)]
            out[key] = [flat[i] for i in order]
    return out


def _typestore(reader):
    """The typestore of an open AnyReader, with the types the bag defines."""
    store = getattr(reader, 'typestore', None)
    if store is None:
        raise BagReadError('the rosbags reader has no typestore')
    return store
