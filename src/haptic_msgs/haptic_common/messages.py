"""The loop's messages built field by field, without rclpy's default construction (ROS-free API).

A generated rclpy message's ``__init__`` builds a default for every field (a ``Header`` and its
``Time``, empty ``array.array`` sequences, sub-messages) even when the caller then sets them all,
and imports its sub-message types on every call. The loop builds about seven messages per
sample (every one new: the in-process delivery hands them over, :mod:`haptic_common.intra`), and
that construction was about a sixth of the graph's Python time per sample. :func:`build` creates
the message with the type's ``__new__`` and sets each field through the type's own property
setter (so a list still becomes the ``array.array`` the setter makes of it): every field must be
given, and the first build of each type and set of fields checks that none is missing.

With ``ROS_PYTHON_CHECK_FIELDS=1`` (rclpy's switch for type checks of every field) the plain
constructor is used, with its checks.

Usage::

    js = build(JointState, header=header(stamp_ns, ''), name=names, position=q, velocity=dq,
               effort=tau)
"""

from __future__ import annotations

import os
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Vector3
from std_msgs.msg import Header

__all__ = ['build', 'header', 'point', 'time', 'vector3']

_CHECK_FIELDS = os.environ.get('ROS_PYTHON_CHECK_FIELDS', '') == '1'
# (type, field names) whose completeness was checked.
_complete: set = set()


def build(cls: type, **fields: Any) -> Any:
    """A new ``cls`` message with ``fields`` set (all of its fields).

    Raises:
        TypeError: a field of the type is not given, or a name is not one of its fields.
    """
    if _CHECK_FIELDS:
        return cls(**fields)
    key = (cls, tuple(fields))
    if key not in _complete:
        names = set(cls.get_fields_and_field_types())
        missing, unknown = sorted(names - set(fields)), sorted(set(fields) - names)
        if missing or unknown:
            raise TypeError(f'{cls.__name__}: fields missing {missing}, not fields {unknown}; '
                            f'give exactly {sorted(names)}')
        _complete.add(key)
    msg = cls.__new__(cls)
    msg._check_fields = False
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


def time(ns: int) -> Time:
    """``builtin_interfaces/Time`` of a time [ns] >= 0."""
    if _CHECK_FIELDS:
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    t = Time.__new__(Time)
    t._check_fields = False
    t.sec, t.nanosec = divmod(ns, 1_000_000_000)
    return t


def header(ns: int, frame_id: str = '') -> Header:
    """``std_msgs/Header`` stamped ``ns`` [ns] in ``frame_id``."""
    if _CHECK_FIELDS:
        return Header(stamp=time(ns), frame_id=frame_id)
    h = Header.__new__(Header)
    h._check_fields = False
    h.stamp = time(ns)
    h.frame_id = frame_id
    return h


def _xyz(cls: type, x: float, y: float, z: float) -> Any:
    if _CHECK_FIELDS:
        return cls(x=x, y=y, z=z)
    v = cls.__new__(cls)
    v._check_fields = False
    v.x, v.y, v.z = x, y, z
    return v


def vector3(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Vector3:
    """``geometry_msgs/Vector3`` (as ``Vector3(x=x, y=y, z=z)``, a third of its cost)."""
    return _xyz(Vector3, x, y, z)


def point(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Point:
    """``geometry_msgs/Point`` (as ``Point(x=x, y=y, z=z)``)."""
    return _xyz(Point, x, y, z)
