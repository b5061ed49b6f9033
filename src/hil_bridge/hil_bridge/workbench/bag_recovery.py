"""Recovery of a bag whose recorder was killed (ROS-free): ``haptic_experiment recover BAG``.

A recorder killed with SIGKILL (or by a power cut) leaves its MCAP file without the summary and
footer that a reader needs, and the bag without ``metadata.yaml``. The file is still a sequence of
complete records up to the point where the writer stopped (the recorder closes and flushes a chunk
every ``chunk_period_s``, :mod:`hil_bridge.recorder`). :func:`recover_bag` reads those records in
order (MCAP specification: magic, then ``opcode uint8, length uint64, body``; schemas, channels
and messages inside uncompressed chunks), stops at the first incomplete or malformed one, and
writes every message of the complete chunks into a new, closed bag (``<BAG>.recovered`` by
default) with the same topics, types and message definitions. Nothing is decoded or changed.

What is lost is what the writer held in memory when it was killed: the messages of the last chunk
period and of its queue. :func:`recover_bag` reports what it read and what it had to leave out.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

from hil_bridge.workbench.errors import WorkbenchError

__all__ = ['RecoveryError', 'RecoveryReport', 'recover_bag', 'scan_mcap']

MCAP_MAGIC = b'\x89MCAP0\r\n'
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_FOOTER, OP_DATA_END = 0x03, 0x04, 0x05, 0x06, \
    0x02, 0x0F
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')


class RecoveryError(WorkbenchError):
    """The bag cannot be recovered (no MCAP file, not MCAP, or the output exists)."""


@dataclass
class RecoveryReport:
    """What :func:`recover_bag` read and wrote."""

    source: Path
    output: Path
    chunks: int = 0
    messages: dict[str, int] = field(default_factory=dict)
    bytes_read: int = 0
    bytes_left: int = 0
    complete: bool = False
    stop_reason: str = ''
    skipped_topics: list[str] = field(default_factory=list)

    @property
    def total_messages(self) -> int:
        """Messages written to the recovered bag."""
        return sum(self.messages.values())

    def summary(self) -> str:
        """Lines for a person."""
        lines = [f'recovered {self.total_messages} messages from {self.chunks} complete chunks '
                 f'of {self.source} into {self.output}']
        lines += [f'  {topic}: {n}' for topic, n in sorted(self.messages.items())]
        if self.skipped_topics:
            lines.append(f'  left out (type unknown here): {", ".join(self.skipped_topics)}')
        if self.complete:
            lines.append('  the file was complete (its recorder closed it)')
        else:
            lines.append(f'  {self.bytes_left} bytes after the last complete chunk left out '
                         f'({self.stop_reason})')
        return '\n'.join(lines)


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise ValueError('string beyond its record')
    return buf[pos:pos + n].decode(), pos + n


def _records(buf: bytes, start: int, end: int):
    """(opcode, body) of the records in ``buf[start:end]``; stops at an incomplete one."""
    pos = start
    while pos + 9 <= end:
        op = buf[pos]
        (length,) = _U64.unpack_from(buf, pos + 1)
        if pos + 9 + length > end:
            return
        yield op, buf[pos + 9:pos + 9 + length], pos + 9 + length
        pos += 9 + length


def scan_mcap(path: Path):
    """Schemas, channels and messages of the complete chunks of an MCAP file, in file order.

    Returns:
        ``(schemas, channels, messages, report)``: schema id -> (name, encoding, text); channel
        id -> (topic, schema id, message encoding); a list of (channel id, log time, data); and a
        partly filled :class:`RecoveryReport`.
    """
    buf = Path(path).read_bytes()
    report = RecoveryReport(source=Path(path), output=Path())
    if not buf.startswith(MCAP_MAGIC):
        raise RecoveryError(f'{path} is not an MCAP file (no magic)')
    schemas: dict[int, tuple[str, str, str]] = {}
    channels: dict[int, tuple[str, int, str]] = {}
    messages: list[tuple[int, int, bytes]] = []
    pos = len(MCAP_MAGIC)
    good_end = pos
    report.stop_reason = 'end of file inside a record'
    for op, body, end in _records(buf, pos, len(buf)):
        if op in (OP_DATA_END, OP_FOOTER):
            report.complete = True
            good_end = len(buf)
            break
        if op != OP_CHUNK:
            good_end = end
            continue
        try:
            chunk_schemas, chunk_channels, chunk_messages = _read_chunk(body)
        except (ValueError, struct.error, UnicodeDecodeError) as exc:
            report.stop_reason = f'malformed chunk: {exc}'
            break
        schemas.update(chunk_schemas)
        channels.update(chunk_channels)
        messages.extend(chunk_messages)
        report.chunks += 1
        good_end = end
    report.bytes_read = good_end
    report.bytes_left = len(buf) - good_end
    if not report.bytes_left and not report.complete:
        report.stop_reason = 'the file ends after the last complete chunk'
    return schemas, channels, messages, report


def _read_chunk(body: bytes):
    # Chunk: start, end (uint64), uncompressed size (uint64), crc (uint32), compression (string),
    # records length (uint64), records.
    pos = 24
    (crc,) = _U32.unpack_from(body, pos)
    compression, pos = _string(body, pos + 4)
    if compression:
        raise ValueError(f'compressed chunk ({compression}) not supported')
    (size,) = _U64.unpack_from(body, pos)
    pos += 8
    records = body[pos:pos + size]
    if len(records) != size:
        raise ValueError('records beyond the chunk')
    if crc:
        import zlib

        if zlib.crc32(records) != crc:
            raise ValueError('chunk CRC mismatch')
    schemas, channels, messages = {}, {}, []
    for op, rec, _ in _records(records, 0, len(records)):
        if op == OP_SCHEMA:
            (sid,) = _U16.unpack_from(rec, 0)
            name, p = _string(rec, 2)
            encoding, p = _string(rec, p)
            (n,) = _U32.unpack_from(rec, p)
            schemas[sid] = (name, encoding, rec[p + 4:p + 4 + n].decode())
        elif op == OP_CHANNEL:
            cid, sid = _U16.unpack_from(rec, 0)[0], _U16.unpack_from(rec, 2)[0]
            topic, p = _string(rec, 4)
            encoding, p = _string(rec, p)
            channels[cid] = (topic, sid, encoding)
        elif op == OP_MESSAGE:
            (cid,) = _U16.unpack_from(rec, 0)
            (log_time,) = _U64.unpack_from(rec, 6)
            messages.append((cid, log_time, rec[22:]))
    return schemas, channels, messages


def recover_bag(bag: Path | str, output: Path | str | None = None) -> RecoveryReport:
    """Write the messages of the complete chunks of ``bag`` into the new bag ``output``.

    Args:
        bag: the bag folder (with its ``.mcap`` file) or the ``.mcap`` file itself.
        output: the new bag folder (must not exist; default ``<bag>.recovered``).

    Raises:
        RecoveryError: no MCAP file, not MCAP, or ``output`` exists.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    from hil_bridge.recorder import BAG_VERSION, haptic_typestore

    bag = Path(bag)
    files = [bag] if bag.is_file() else sorted(bag.glob('*.mcap'))
    if not files:
        raise RecoveryError(f'{bag}: no .mcap file to recover (only MCAP bags are recovered)')
    folder = bag.parent if bag.is_file() else bag
    out = Path(output) if output else folder.with_name(folder.name + '.recovered')
    if out.exists():
        raise RecoveryError(f'{out} exists already; give another output folder')
    store = haptic_typestore()
    total: RecoveryReport | None = None
    writer = Writer(out, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connections: dict[tuple[str, str], object] = {}
    try:
        for path in files:
            schemas, channels, messages, report = scan_mcap(path)
            report.output = out
            by_channel = {}
            for cid, (topic, sid, encoding) in channels.items():
                name = schemas.get(sid, ('', '', ''))[0]
                if name not in store.fielddefs:
                    report.skipped_topics.append(topic)  # the recorder writes no such type
                    continue
                key = (topic, name)
                if key not in connections:
                    connections[key] = writer.add_connection(
                        topic, name, typestore=store, serialization_format=encoding)
                by_channel[cid] = connections[key]
            for cid, log_time, data in messages:
                conn = by_channel.get(cid)
                if conn is None:
                    continue
                writer.write(conn, log_time, data)
                report.messages[conn.topic] = report.messages.get(conn.topic, 0) + 1
            if total is None:
                total = report
            else:
                total.chunks += report.chunks
                total.bytes_left += report.bytes_left
                total.bytes_read += report.bytes_read
                for topic, n in report.messages.items():
                    total.messages[topic] = total.messages.get(topic, 0) + n
                total.complete = total.complete and report.complete
        writer.set_custom_data('recovered_from', str(folder))
    finally:
        writer.close()
    return total
