"""CDR bytes of a ROS message object, written in Python from the type's definition (ROS-free).

The recorder writes each message handed over in process as the CDR bytes a DDS subscription
would have received (:mod:`hil_bridge.recorder`). rclpy's ``serialize_message`` converts the
Python message to its C struct and has the middleware serialize that (about 8 us for one of the
loop's messages), and returns its size estimate, which must then be cut to the exact CDR size
(about 2 us more, with rosbags' ``getsize_cdr``). :func:`cdr_serializer` instead compiles, once
per type, a function that reads the message's fields and packs them with :mod:`struct`: the
fixed-size runs of fields in one ``Struct.pack`` each, with their alignment padding, strings
and sequences between them (XCDR1 little endian as ROS 2 writes it: every primitive aligned to
its size from the start of the payload, a sequence's elements aligned only when there are
some). The layout comes from the rosbags typestore's field definitions; nested messages are
laid out in place.

The bytes are those a DDS subscription gets from rclpy's serializer, but for the alignment
padding, which rclpy leaves uninitialised and these write as zeros; also where rclpy's
conversion has its own rules: a ``bool`` is true only when it is Python's ``True`` (as rclpy's
``item == Py_True``), a string ends at its first NUL (rclpy copies it as a C string; cutting
rclpy's bytes to rosbags' size of the message given was wrong there), a primitive sequence is
the bytes of its buffer (``array.array``, numpy) with the count its length in bytes gives. What
it cannot pack (an integer out of its type's range, a sequence that is a plain list) raises, and
the caller then takes rclpy's serializer, which decides. Types with fields it does
not lay out (``byte``, ``char``, ``wstring``, fixed-size arrays, sequences of messages) get no
serializer (:func:`cdr_serializer` returns None).

Usage::

    ser = cdr_serializer(typestore, 'sensor_msgs/msg/JointState')
    data = ser(msg)            # bytes: 4-byte encapsulation header + CDR payload
"""

from __future__ import annotations

import struct
import sys
from collections.abc import Callable

__all__ = ['ENCAPSULATION', 'cdr_serializer']

# CDR little endian, no options: the encapsulation header rclpy writes on this machine.
ENCAPSULATION = b'\x00\x01\x00\x00'
# struct codes and sizes of the primitive types laid out.
_CODES = {
    'bool': '?', 'int8': 'b', 'uint8': 'B', 'int16': 'h', 'uint16': 'H', 'int32': 'i',
    'uint32': 'I', 'int64': 'q', 'uint64': 'Q', 'float32': 'f', 'float64': 'd',
}
_SIZES = {name: struct.calcsize(code) for name, code in _CODES.items()}
_ZEROS = tuple(b'\0' * n for n in range(8))
# Nodetype values of rosbags' field definitions (rosbags.interfaces.Nodetype).
_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4


class _UnsupportedFieldError(Exception):
    """A field of the type is not laid out here (the caller uses rclpy's serializer)."""


def _bools(value) -> bytes:
    """A bool sequence as rclpy copies it: a buffer's bytes, else each item ``is True``."""
    if isinstance(value, (list, tuple)):
        return bytes([item is True for item in value])
    return memoryview(value).tobytes()


def _string(value: str) -> bytes:
    """A string's UTF-8 bytes up to its first NUL (rclpy copies it as a C string)."""
    data = value.encode()
    return data[:data.index(b'\0')] if b'\0' in data else data


# The CDR of string sequences seen (joint names, term names), by their items: the count and the
# strings, each 4-aligned from the count's start, which is 4-aligned in the payload.
_STRING_SEQUENCES: dict[tuple, bytes] = {}
_STRING_SEQUENCES_MAX = 256
_U32 = struct.Struct('<I')


def _string_sequence(value) -> bytes:
    key = tuple(value)
    data = _STRING_SEQUENCES.get(key)
    if data is None:
        out = bytearray(_U32.pack(len(key)))
        for item in key:
            out += _ZEROS[-len(out) & 3]
            encoded = _string(item)
            out += _U32.pack(len(encoded) + 1)
            out += encoded
            out += b'\0'
        data = bytes(out)
        if len(_STRING_SEQUENCES) >= _STRING_SEQUENCES_MAX:
            _STRING_SEQUENCES.clear()
        _STRING_SEQUENCES[key] = data
    return data


class _Generator:
    """Writes the source of one type's serializer (module docstring).

    The function appends to ``out`` (a bytearray that begins with the 4-byte encapsulation
    header, so the payload offset is ``len(out) - 4``). The offset modulo ``mod`` is known to
    be ``off`` while the code is written: padding is written into the fixed-size runs where it
    is known, computed at run time after a string or a sequence.
    """

    def __init__(self, typestore) -> None:
        self.typestore = typestore
        self.lines: list[str] = []
        self.consts: dict[str, object] = {'_Z': _ZEROS, '_bools': _bools, '_string': _string,
                                          '_string_sequence': _string_sequence}
        self.run_codes: list[str] = []  # the fixed-size run being collected
        self.run_values: list[str] = []
        self.mod, self.off = 8, 0  # the payload offset is off modulo mod
        self.locals: dict[str, str] = {'m': 'm'}
        self.count = 0

    def var(self, prefix: str) -> str:
        self.count += 1
        return f'{prefix}{self.count}'

    def emit(self, line: str) -> None:
        self.lines.append('    ' + line)

    def value(self, path: tuple[str, ...]) -> str:
        """A local holding the object at ``path`` (attribute chain from the message)."""
        key = '.'.join(('m', *path))
        if key not in self.locals:
            parent = self.value(path[:-1])
            name = self.var('v')
            self.emit(f'{name} = {parent}.{path[-1]}')
            self.locals[key] = name
        return self.locals[key]

    def flush(self) -> None:
        if not self.run_codes:
            return
        name = self.var('S')
        self.consts[name] = struct.Struct('<' + ''.join(self.run_codes))
        self.emit(f'out += {name}.pack({", ".join(self.run_values)})')
        self.run_codes, self.run_values = [], []

    def align(self, size: int) -> None:
        """Pad to ``size`` (1, 2, 4 or 8): in the run when the offset is known well enough."""
        if size <= self.mod:
            pad = -self.off % size
            if pad:
                self.run_codes.append(f'{pad}x')
            self.off = (self.off + pad) % self.mod
            return
        self.flush()
        # payload offset len(out) - 4; 4 is a multiple of every size but 8
        self.emit(f'out += _Z[(4 - len(out)) & {size - 1}]')
        self.mod, self.off = size, 0

    def primitive(self, kind: str, expr: str) -> None:
        size = _SIZES[kind]
        self.align(size)
        self.run_codes.append(_CODES[kind])
        self.run_values.append(f'({expr} is True)' if kind == 'bool' else expr)
        self.off = (self.off + size) % self.mod

    def unknown(self) -> None:
        """After a string or a sequence the offset is not known."""
        self.flush()
        self.mod, self.off = 1, 0

    def string(self, expr: str) -> None:
        data = self.var('s')
        self.emit(f'{data} = _string({expr})')
        self.primitive('uint32', f'len({data}) + 1')
        self.flush()
        self.emit(f'out += {data}')
        self.emit("out += b'\\0'")
        self.unknown()

    def message(self, msgtype: str, path: tuple[str, ...]) -> None:
        for field, desc in self.typestore.fielddefs[msgtype][1]:
            node = int(desc[0])
            here = (*path, field)
            if node == _NAME:
                self.message(desc[1], here)
            elif node == _BASE:
                kind = desc[1][0]
                if kind == 'string':
                    self.string(f'{self.value(path)}.{field}')
                elif kind in _CODES:
                    self.primitive(kind, f'{self.value(path)}.{field}')
                else:
                    raise _UnsupportedFieldError(f'{msgtype}.{field}: {kind}')
            elif node == _SEQUENCE and int(desc[1][0][0]) == _BASE:
                self.sequence(desc[1][0][1][0], f'{self.value(path)}.{field}',
                              f'{msgtype}.{field}')
            else:
                raise _UnsupportedFieldError(f'{msgtype}.{field}: {desc}')

    def sequence(self, kind: str, expr: str, where: str) -> None:
        if kind == 'string':
            self.align(4)
            self.flush()
            self.emit(f'out += _string_sequence({expr})')
            self.unknown()
            return
        if kind not in _CODES:
            raise _UnsupportedFieldError(f'{where}: sequence of {kind}')
        size = _SIZES[kind]
        data = self.var('d')
        if kind == 'bool':
            self.emit(f'{data} = _bools({expr})')
        else:
            # rclpy copies a buffer's bytes and counts len(bytes) // size elements
            self.emit(f'{data} = {expr}.tobytes()')
        self.primitive('uint32', f'len({data}) // {size}' if size > 1 else f'len({data})')
        self.flush()
        if size > 4:  # after the count the offset is 4-aligned; elements align if there are any
            self.emit(f'if {data}:')
            self.emit(f'    out += _Z[(4 - len(out)) & {size - 1}]')
        self.emit(f'out += {data}')
        self.flush()
        self.mod, self.off = min(4, size), 0

    def compile(self, msgtype: str) -> Callable[[object], bytes]:
        self.message(msgtype, ())
        self.flush()
        body = ['def serialize(m):', '    out = bytearray(_ENCAPSULATION)', *self.lines,
                '    return bytes(out)']
        namespace = dict(self.consts, _ENCAPSULATION=ENCAPSULATION)
        exec(compile('\n'.join(body), f'<cdr {msgtype}>', 'exec'), namespace)  # noqa: S102
        fn = namespace['serialize']
        fn.source = '\n'.join(body)
        return fn


def cdr_serializer(typestore, msgtype: str) -> Callable[[object], bytes] | None:
    """A function message -> CDR bytes (with the encapsulation header) for ``msgtype``.

    Args:
        typestore: a rosbags typestore that knows ``msgtype`` and the types it uses.
        msgtype: ``pkg/msg/Name``.

    Returns:
        The serializer, or None when the type has a field not laid out here (module docstring)
        or the machine is big endian.
    """
    if sys.byteorder != 'little':
        return None
    try:
        return _Generator(typestore).compile(msgtype)
    except _UnsupportedFieldError:
        return None
