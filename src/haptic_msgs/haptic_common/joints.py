"""Per-joint values of a message put in the arm's joint order by name (ROS-free).

A ``sensor_msgs/JointState`` names its joints; its ``position``, ``velocity`` and ``effort``
arrays follow that order, or are empty. Every node that reads one (controllers, virtual
environment, force sensor, device, rig, torque guard) reorders it into the arm's order with
:func:`joint_state_by_name` (also in :mod:`haptic_common.ros_util`, the same function).

Usage::

    q, dq = joint_state_by_name(msg, ('joint1', 'joint2'))             # position, velocity
    effort = values_by_name(names, efforts, ('joint1', 'joint2'), field='effort')
"""

from __future__ import annotations

from array import array
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ['JointOrderError', 'joint_indices', 'joint_state_by_name', 'values_by_name']


class JointOrderError(ValueError):
    """Joint names that do not give the arm's joints once each, or arrays of another length."""


def joint_indices(
    names: Sequence[str],
    joint_names: Sequence[str],
    *,
    exact: bool = False,
    unnamed: bool = False,
    what: str = 'the message',
) -> list[int]:
    """Index in ``names`` of each of ``joint_names``, in the order of ``joint_names``.

    Args:
        names: the joint names of the message.
        joint_names: the arm's joints, in the order wanted.
        exact: the message must name the arm's joints and no other.
        unnamed: no names at all mean the arm's order.
        what: the message, as the error names it (e.g. ``'/joint_states'``).

    Raises:
        JointOrderError: a joint named twice, one of ``joint_names`` missing, or (``exact``) a
            joint the arm does not have.
    """
    names = list(names)
    wanted = list(joint_names)
    if names == wanted or (unnamed and not names):
        return list(range(len(wanted)))
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise JointOrderError(f'{what} names the joints {twice} more than once: {names}')
    missing = [n for n in wanted if n not in names]
    if missing:
        raise JointOrderError(f'{what} lacks the joints {missing}: it names {names}, the arm '
                              f'has {wanted}')
    if exact and len(names) != len(wanted):
        other = [n for n in names if n not in wanted]
        raise JointOrderError(f'{what} names joints the arm does not have, {other}: the arm has '
                              f'exactly {wanted}')
    return [names.index(n) for n in wanted]


def values_by_name(
    names: Sequence[str],
    values: Sequence[float],
    joint_names: Sequence[str],
    *,
    field: str = 'values',
    exact: bool = False,
    unnamed: bool = False,
    what: str = 'the message',
) -> np.ndarray:
    """``values`` (one per name of ``names``) in the order of ``joint_names``, as floats.

    Args:
        names: the joint names of the message.
        values: one value per name (``unnamed`` and no names: one per joint of the arm).
        joint_names: the arm's joints, in the order wanted.
        field: the array's name, as the error says it (``'position'``, ``'effort'``, ...).
        exact: the message must name the arm's joints and no other.
        unnamed: no names at all mean the arm's order.
        what: the message, as the error names it.

    Raises:
        JointOrderError: as :func:`joint_indices`, or ``values`` not one per name.
    """
    idx = joint_indices(names, joint_names, exact=exact, unnamed=unnamed, what=what)
    expected = len(names) if len(names) else len(joint_names)
    if len(values) != expected:
        raise JointOrderError(f'{what} has {len(values)} {field} for {expected} joints '
                              f'(one per name: {list(names)})')
    if idx == list(range(len(values))):
        return np.array(values, dtype=float)
    return np.array([values[i] for i in idx], dtype=float)


def _floats(values: Any) -> np.ndarray:
    """``np.array(values, dtype=float)``, an ``array('d')`` through its list of floats.

    The same float64 values, in half the time (a message's sequences are ``array('d')``).
    """
    if type(values) is array and values.typecode == 'd':
        return np.array(values.tolist())
    return np.array(values, dtype=float)


def joint_state_by_name(
    msg: Any,
    joint_names: Sequence[str],
    fields: Sequence[str] = ('position', 'velocity'),
    *,
    exact: bool = False,
    unnamed: bool = False,
    what: str = 'joint state',
) -> tuple[np.ndarray, ...]:
    """The ``fields`` of a JointState (position, velocity, effort) in the arm's joint order.

    ``msg`` is a ``sensor_msgs/JointState`` (or anything with ``name`` and the fields). The
    joints are matched by name (:func:`values_by_name`): ``exact``
    refuses names the arm does not have, ``unnamed`` takes no names as the arm's order.

    Raises:
        JointOrderError: a joint missing or named twice, or a field not one value per name.
    """
    names = msg.name
    n = len(names)
    if n == len(joint_names) and tuple(names) == tuple(joint_names):
        # the arm's own order (every message of the loop): no reordering to compute
        out = []
        for f in fields:
            a = getattr(msg, f)
            if len(a) != n:
                break  # the general path says what is wrong
            out.append(_floats(a))
        else:
            return tuple(out)
    return tuple(
        values_by_name(names, getattr(msg, f), joint_names, field=f, exact=exact,
                       unnamed=unnamed, what=what)
        for f in fields
    )
