"""Typed parameter declarations of the workstation's nodes (ROS-free).

One :class:`ParamSpec` per parameter (name, type, default, unit, range or choices, read-only,
description) and one :class:`NodeParams` per node, the ordered collection of its specs. A
declaration is the single source of a node's defaults: :mod:`haptic_common.ros_params` declares it
on the node (descriptors with ranges, read-only, description) and validates every change with
:meth:`ParamSpec.check`, and :mod:`haptic_common.params_doc` writes the parameter tables of the
documentation from it.

A spec checks what one value alone must be (type, length, bounds, choices). A rule a node's core
checks (a cut-off below the Nyquist frequency, a mass below a stability limit, a bound the core
states in its own words) is written in ``constraint``: it is shown in the tables, and the core
refuses the value with its reason.

Usage::

    GUARD = NodeParams('torque_guard', (
        ParamSpec('watchdog_timeout_samples', INTEGER, 10, unit='samples', minimum=1,
                  maximum=100_000, description='samples without a valid command before zero'),
    ))
    GUARD.check('watchdog_timeout_samples', 0)
    # 'watchdog_timeout_samples = 0 refused: an integer >= 1 and <= 100000 [samples]'
"""

from __future__ import annotations

import array
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = [
    'BOOL',
    'DOUBLE',
    'DOUBLE_ARRAY',
    'INTEGER',
    'INTEGER_ARRAY',
    'NUMBER_OR_PAIR',
    'STRING',
    'STRING_ARRAY',
    'TYPES',
    'NodeParams',
    'ParamSpec',
    'ParameterError',
    'plain',
]

# Parameter types, as the tables name them. NUMBER_OR_PAIR: a number (both axes) or [x, y]; it
# is declared dynamically typed.
BOOL = 'bool'
INTEGER = 'integer'
DOUBLE = 'double'
STRING = 'string'
INTEGER_ARRAY = 'integer[]'
DOUBLE_ARRAY = 'double[]'
STRING_ARRAY = 'string[]'
NUMBER_OR_PAIR = 'double or double[2]'
TYPES = (BOOL, INTEGER, DOUBLE, STRING, INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY,
         NUMBER_OR_PAIR)
_ARRAYS = (INTEGER_ARRAY, DOUBLE_ARRAY, STRING_ARRAY)


class ParameterError(ValueError):
    """A parameter was given a value outside what is allowed; the message says what is."""

    def __init__(self, name: str, value: Any, allowed: str) -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f'{name} = {value!r} refused: {allowed}')


def plain(value: Any) -> Any:
    """A parameter value as plain Python: arrays (``array.array``, tuples, bytes) as lists."""
    if isinstance(value, array.array | tuple | bytes | list):
        return list(value)
    return value


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return (isinstance(v, int | float) and not isinstance(v, bool)) or (
        type(v).__module__ == 'numpy' and hasattr(v, 'dtype') and v.dtype.kind in 'iuf')


def _g(x: float) -> str:
    if float(x).is_integer() and abs(x) < 1e15:
        return str(int(x))
    return f'{x:g}'


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of a node.

    Attributes:
        name: ROS parameter name (public API), dotted for groups (``motor.dac_bits``).
        type: one of :data:`TYPES`.
        default: the value the node declares; None: declared without a value (an optional array).
        unit: unit of the value (of each element), e.g. ``'N/m'``; ``'-'`` dimensionless; ``''``
            none (names, paths, switches).
        description: what the parameter does (the unit is added from ``unit``).
        minimum, maximum: bounds of the value (of each element), checked here.
        min_exclusive, max_exclusive: True when the bound itself is not allowed.
        choices: the allowed values of a string.
        length: allowed number of elements of an array (an int or a tuple of ints).
        multiple_of: the number of elements must be a multiple of this (flat x, y lists).
        read_only: set at start only (structure, safety limits).
        constraint: a further rule the node's core checks, for the tables.
        dynamic: declared dynamically typed (an integer is taken where a double is expected).
    """

    name: str
    type: str
    default: Any
    unit: str = ''
    description: str = ''
    minimum: float | None = None
    maximum: float | None = None
    min_exclusive: bool = False
    max_exclusive: bool = False
    choices: tuple[str, ...] | None = None
    length: int | tuple[int, ...] | None = None
    multiple_of: int | None = None
    read_only: bool = False
    constraint: str = ''
    dynamic: bool = False

    def __post_init__(self) -> None:
        if self.type not in TYPES:
            raise ValueError(f'{self.name}: type {self.type!r} is not one of {TYPES}')
        if self.default is not None:
            reason = self.check(self.default)
            if reason:
                raise ValueError(f'default of {reason}')

    # --- what is allowed --------------------------------------------------------------------
    @property
    def lengths(self) -> tuple[int, ...] | None:
        """The allowed numbers of elements, or None."""
        if self.length is None:
            return None
        return (self.length,) if isinstance(self.length, int) else tuple(self.length)

    def bounds_text(self) -> str:
        """The bounds as ``'>= 0'``, ``'> 0 and <= 90'`` or ``''``."""
        parts = []
        if self.minimum is not None:
            parts.append(f'{">" if self.min_exclusive else ">="} {_g(self.minimum)}')
        if self.maximum is not None:
            parts.append(f'{"<" if self.max_exclusive else "<="} {_g(self.maximum)}')
        return ' and '.join(parts)

    def range_text(self) -> str:
        """Range or choices for a table: ``'50 .. 10000'``, ``'> 0'``, ``'lockstep, realtime'``."""
        if self.choices:
            text = ', '.join(self.choices)
        elif (self.minimum is not None and self.maximum is not None
              and not self.min_exclusive and not self.max_exclusive):
            text = f'{_g(self.minimum)} .. {_g(self.maximum)}'
        else:
            text = self.bounds_text()
        if self.lengths is not None:
            count = ' or '.join(str(n) for n in self.lengths if n) + ' elements'
            if 0 in self.lengths:
                count += ' or []'
            text = ', '.join(t for t in (count, text) if t)
        if self.multiple_of:
            text = ', '.join(t for t in (f'pairs x, y (multiple of {self.multiple_of})', text)
                             if t)
        if self.constraint:
            text = '; '.join(t for t in (text, self.constraint) if t)
        return text

    def allowed(self) -> str:
        """What a value must be, in words (the second half of a refusal)."""
        unit = f' [{self.unit}]' if self.unit and self.unit != '-' else ''
        bounds = f' {self.bounds_text()}' if self.bounds_text() else ''
        if self.type == BOOL:
            return 'true or false'
        if self.type == STRING:
            return f'one of {", ".join(self.choices)}' if self.choices else 'a string'
        if self.type == INTEGER:
            return f'an integer{bounds}{unit}'
        if self.type == DOUBLE:
            return f'a finite number{bounds}{unit}'
        if self.type == NUMBER_OR_PAIR:
            return f'a finite number{bounds}{unit}, or a list of 2 such numbers [x, y]'
        element = {INTEGER_ARRAY: f'an integer{bounds}', DOUBLE_ARRAY: f'a finite number{bounds}',
                   STRING_ARRAY: 'a string'}[self.type]
        if self.lengths is not None:
            count = ' or '.join(str(n) for n in self.lengths if n)
            text = f'a list of {count} elements, each {element}{unit}'
            if 0 in self.lengths:
                text += ', or an empty list'
        elif self.multiple_of:
            text = (f'a flat list x1, y1, x2, y2, ... (a multiple of {self.multiple_of} '
                    f'elements), each {element}{unit}')
        else:
            text = f'a list, each element {element}{unit}'
        return text

    # --- checks -----------------------------------------------------------------------------
    def _in_bounds(self, v: float) -> bool:
        if self.minimum is not None and (v <= self.minimum if self.min_exclusive
                                         else v < self.minimum):
            return False
        return not (self.maximum is not None and (v >= self.maximum if self.max_exclusive
                                                  else v > self.maximum))

    def _element_ok(self, v: Any, kind: str) -> bool:
        if kind == STRING:
            return isinstance(v, str)
        if kind == INTEGER:
            if not _is_int(v):
                return False
        elif not _is_number(v) or not math.isfinite(float(v)):
            return False
        elif _is_int(v) and not (self.dynamic or self.type == NUMBER_OR_PAIR):
            return False  # a static double parameter does not take an integer (rclpy refuses it)
        return self._in_bounds(float(v))

    def is_valid(self, value: Any) -> bool:
        """True when ``value`` is allowed (see :meth:`allowed`)."""
        value = plain(value)
        t = self.type
        if t == BOOL:
            return isinstance(value, bool)
        if t == STRING:
            return isinstance(value, str) and (not self.choices or value in self.choices)
        if t in (INTEGER, DOUBLE):
            return self._element_ok(value, t)
        if t == NUMBER_OR_PAIR:
            if _is_number(value):
                return self._element_ok(value, DOUBLE)
            return (isinstance(value, list) and len(value) == 2
                    and all(self._element_ok(v, DOUBLE) for v in value))
        if not isinstance(value, list):
            return False
        if self.lengths is not None and len(value) not in self.lengths:
            return False
        if self.multiple_of and len(value) % self.multiple_of:
            return False
        kind = {INTEGER_ARRAY: INTEGER, DOUBLE_ARRAY: DOUBLE, STRING_ARRAY: STRING}[t]
        return all(self._element_ok(v, kind) for v in value)

    def check(self, value: Any) -> str:
        """'' when ``value`` is allowed, else the refusal: ``'K = -5.0 refused: ...'``.

        None (a parameter declared without a value) is allowed for a spec whose default is None.
        """
        if value is None and self.default is None:
            return ''
        if self.is_valid(value):
            return ''
        return str(ParameterError(self.name, plain(value), self.allowed()))

    # --- tables -----------------------------------------------------------------------------
    def default_text(self) -> str:
        """The default for a table (YAML-like: ``[0.05, 0.005]``, ``true``, ``''``)."""
        return _yaml_text(self.default)

    def text(self) -> str:
        """The description with the unit, as the node's descriptor carries it."""
        if self.unit:
            return f'{self.description} [{self.unit}]'
        return self.description


def _yaml_text(value: Any) -> str:
    if value is None:
        return '(unset)'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f"'{value}'" if value == '' else value
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list | tuple):
        return '[' + ', '.join(_yaml_text(v) for v in value) + ']'
    return str(value)


@dataclass(frozen=True)
class NodeParams:
    """The declaration of one node's parameters: its default ROS name and its ordered specs."""

    node: str
    specs: tuple[ParamSpec, ...]

    def __post_init__(self) -> None:
        names = [s.name for s in self.specs]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f'{self.node}: parameters declared twice: {twice}')

    def __iter__(self) -> Iterator[ParamSpec]:
        return iter(self.specs)

    def __len__(self) -> int:
        return len(self.specs)

    def __contains__(self, name: object) -> bool:
        return any(s.name == name for s in self.specs)

    def __getitem__(self, name: str) -> ParamSpec:
        for s in self.specs:
            if s.name == name:
                return s
        raise KeyError(f'{self.node} declares no parameter {name!r}; known: {self.names()}')

    def names(self) -> tuple[str, ...]:
        """The parameter names, in declaration order."""
        return tuple(s.name for s in self.specs)

    def defaults(self) -> dict[str, Any]:
        """Name -> default, in declaration order."""
        return {s.name: s.default for s in self.specs}

    def check(self, name: str, value: Any) -> str:
        """'' when ``value`` is allowed for ``name``, else the refusal with what is allowed."""
        if name not in self:
            return str(ParameterError(name, plain(value),
                                      f'not a parameter of {self.node}; known: '
                                      f'{", ".join(self.names())}'))
        return self[name].check(value)

    def validate(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """Every value, defaults filled in, as plain Python; unknown or bad values refused.

        Raises:
            ParameterError: for the first value that is not allowed, or an unknown name.
        """
        for name, value in values.items():
            if name not in self:
                raise ParameterError(name, plain(value), f'not a parameter of {self.node}; '
                                     f'known: {", ".join(self.names())}')
            spec = self[name]
            if spec.check(value):
                raise ParameterError(name, plain(value), spec.allowed())
        merged = self.defaults()
        merged.update({k: plain(v) for k, v in values.items()})
        return merged

    def with_specs(self, *specs: ParamSpec) -> NodeParams:
        """A declaration with ``specs`` appended (shared groups, e.g. the passivity port)."""
        return NodeParams(self.node, self.specs + tuple(specs))
