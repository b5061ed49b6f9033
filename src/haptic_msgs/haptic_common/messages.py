"""The loop's messages built field by field, without rclpy's default construction (ROS-free API).

A generated rclpy message's ``__init__`` builds a default for every field (a ``Header`` and its
``Time``, empty ``array.array`` sequences, sub-messages) even when the caller then sets them all,
and imports its sub-message types on every call. The loop builds about seven messages per
sample (every one new: the in-process delivery hands them over, :mod:`haptic_common.intra`), and
that construction was about a sixth of the graph's Python time per sample. :func:`build` creates
the message with the type's ``__new__`` and sets each field as the type's own property setter
stores it (so a list still becomes the ``array.array`` the setter makes of it; learnt from the
setters once per type, :func:`_plan`): every field must be given, none that is not one.

With ``ROS_PYTHON_CHECK_FIELDS=1`` (rclpy's switch for type checks of every field) the plain
constructor is used, with its checks.

Usage::

    js = build(JointState, header=header(stamp_ns, ''), name=names, position=q, velocity=dq,
               effort=tau)
"""

from __future__ import annotations

import os
from array import array
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Vector3
from std_msgs.msg import Header

__all__ = ['build', 'header', 'point', 'point_xy', 'time', 'vector3', 'vector3_xy']

_CHECK_FIELDS = os.environ.get('ROS_PYTHON_CHECK_FIELDS', '') == '1'
# type -> {field: (attribute, typecode)}: how build() sets each field (see _plan).
_plans: dict[type, dict[str, tuple[str, str | None]]] = {}


def _plan(cls: type) -> dict[str, tuple[str, str | None]]:
    """How :func:`build` sets each field of ``cls``, learnt from the type's own setters.

    A generated setter, with its checks off, either stores the value in the field's slot
    (``_name``) as it is, or stores ``array.array(typecode, value)`` (sequences of numbers), or
    converts otherwise (fixed-size arrays to numpy). Each setter is run once on the field's
    default value: the first kind is then set in the slot directly, the second as the same
    ``array.array``, the rest through the setter itself.
    """
    default = cls()
    plan = {}
    for name in cls.get_fields_and_field_types():
        value = getattr(default, name)
        probe = cls.__new__(cls)
        probe._check_fields = False
        setattr(probe, name, value)
        slot = '_' + name
        stored = getattr(probe, slot, None)
        if stored is value:
            plan[name] = (slot, None)
        elif type(stored) is array and type(value) is array:
            plan[name] = (slot, stored.typecode)
        else:
            plan[name] = (name, None)  # through the setter
    _plans[cls] = plan
    return plan


def build(cls: type, **fields: Any) -> Any:
    """A new ``cls`` message with ``fields`` set (all of its fields).

    Each field is set as the type's setter sets it (a list given for a sequence of numbers
    becomes its ``array.array``), learnt once per type (:func:`_plan`).

    Raises:
        TypeError: a field of the type is not given, or a name is not one of its fields.
    """
    if _CHECK_FIELDS:
        return cls(**fields)
    plan = _plans.get(cls)
    if plan is None:
        plan = _plan(cls)
    if len(fields) != len(plan):  # as many names as fields, each one of them: all given
        _refuse(cls, plan, fields)
    msg = cls.__new__(cls)
    msg._check_fields = False
    for name, value in fields.items():
        try:
            attr, typecode = plan[name]
        except KeyError:
            _refuse(cls, plan, fields)
        setattr(msg, attr, value if typecode is None else array(typecode, value))
    return msg


def _refuse(cls: type, plan: dict, fields: dict) -> None:
    missing, unknown = sorted(plan.keys() - fields.keys()), sorted(fields.keys() - plan.keys())
    raise TypeError(f'{cls.__name__}: fields missing {missing}, not fields {unknown}; '
                    f'give exactly {sorted(plan)}')


def time(ns: int) -> Time:
    """``builtin_interfaces/Time`` of a time [ns] >= 0."""
    if _CHECK_FIELDS:
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    t = Time.__new__(Time)
    t._check_fields = False
    t._sec, t._nanosec = divmod(ns, 1_000_000_000)  # as the setters store them unchecked
    return t


def header(ns: int, frame_id: str = '') -> Header:
    """``std_msgs/Header`` stamped ``ns`` [ns] in ``frame_id``."""
    if _CHECK_FIELDS:
        return Header(stamp=time(ns), frame_id=frame_id)
    h = Header.__new__(Header)
    h._check_fields = False
    h._stamp = time(ns)
    h._frame_id = frame_id
    return h


def _xyz(cls: type, x: float, y: float, z: float) -> Any:
    if _CHECK_FIELDS:
        return cls(x=x, y=y, z=z)
    v = cls.__new__(cls)
    v._check_fields = False
    v._x, v._y, v._z = x, y, z
    return v


def vector3(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Vector3:
    """``geometry_msgs/Vector3`` (as ``Vector3(x=x, y=y, z=z)``, a third of its cost)."""
    return _xyz(Vector3, x, y, z)


def point(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Point:
    """``geometry_msgs/Point`` (as ``Point(x=x, y=y, z=z)``)."""
    return _xyz(Point, x, y, z)


def _xy(v: Any) -> list[float]:
    """The first two entries of a vector (ndarray or sequence) as floats, in one conversion."""
    return np.asarray(v, dtype=float).tolist()[:2]


def vector3_xy(v: Any) -> Vector3:
    """:func:`vector3` of the first two entries of ``v`` (z = 0)."""
    return vector3(*_xy(v))


def point_xy(v: Any) -> Point:
    """:func:`point` of the first two entries of ``v`` (z = 0)."""
    return point(*_xy(v))
