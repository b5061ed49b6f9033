"""Parameters of the virtual environment (VE) and their validation (ROS-free).

One frozen dataclass holds every parameter of :class:`~virtual_env.environment.VirtualEnvironment`;
:meth:`VirtualEnvParams.from_values` builds and validates it from loose values (scalars or
``[x, y]`` lists, as ROS parameters give them) and raises :class:`VirtualEnvParameterError`
with a message that says what is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from haptic_common.params import (
    DOUBLE,
    DOUBLE_ARRAY,
    INTEGER,
    INTEGER_ARRAY,
    NUMBER_OR_PAIR,
    STRING,
    NodeParams,
    ParameterError,
    ParamSpec,
)
from haptic_common.timing import MAX_SAMPLE_RATE, MIN_SAMPLE_RATE

__all__ = [
    'MODELS',
    'VirtualEnvError',
    'VirtualEnvParameterError',
    'VirtualEnvParams',
    'VIRTUAL_ENV',
    'as_axis_pair',
]

# Names of the VE models (parameter ``model``).
MODELS = ('mbk', 'two_spring', 'wall', 'multisine')

# Number of Cartesian axes the VE acts on (x, y of base_link; the arm is planar).
N_AXES = 2

# Open-closed range of the two-spring angle [deg]: at 0 deg both springs lie on the x axis.
SPRING_ANGLE_RANGE_DEG = (0.0, 90.0)

# Largest multisine period [samples] and number of lines: the period is computed once, as
# lines x samples sines (at most 1e8: about a second), and kept.
MAX_MULTISINE_PERIOD = 100000
MAX_MULTISINE_LINES = 1000

# Smallest accepted norm of the wall normal (it is normalised) [-].
MIN_NORMAL_NORM = 1e-9


class VirtualEnvError(ValueError):
    """Base class of the virtual environment's errors."""


class VirtualEnvParameterError(VirtualEnvError, ParameterError):
    """A VE parameter was given a value outside what is allowed; the message says what is."""


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def as_axis_pair(name: str, value: Any, *, minimum: float | None = None,
                 strict: bool = False, unit: str = '') -> tuple[float, float]:
    """A scalar or an ``[x, y]`` sequence as a per-axis pair of finite floats.

    Args:
        name: parameter name, for the error message.
        value: a number (same value on both axes) or a sequence of two numbers.
        minimum: smallest allowed value, if any.
        strict: True when the value must be strictly greater than ``minimum``.
        unit: unit shown in the error message.

    Raises:
        VirtualEnvParameterError: wrong type, length, non-finite or out of range.
    """
    bound = ''
    if minimum is not None:
        bound = f' {">" if strict else ">="} {minimum:g}'
    unit = f' {unit}' if unit else ''
    allowed = f'a finite number{bound}{unit}, or a list of 2 such numbers [x, y]'
    if _is_number(value):
        pair = (float(value), float(value))
    elif isinstance(value, Sequence | np.ndarray) and not isinstance(value, str | bytes):
        if len(value) != N_AXES or not all(_is_number(v) for v in value):
            raise VirtualEnvParameterError(name, value, allowed)
        pair = (float(value[0]), float(value[1]))
    else:
        raise VirtualEnvParameterError(name, value, allowed)
    if not all(math.isfinite(v) for v in pair):
        raise VirtualEnvParameterError(name, value, allowed)
    if minimum is not None and any((v <= minimum) if strict else (v < minimum) for v in pair):
        raise VirtualEnvParameterError(name, value, allowed)
    return pair


# Farthest point (x0, wall_position) from the base accepted [m]: the arm reaches 0.38 m; a spring
# rest 9.5e152 m away (accepted before, found by the node fuzzing) has an energy beyond the floats.
MAX_POINT_DISTANCE_M = 10.0


def _point(name: str, value: Any, unit: str) -> tuple[float, float]:
    allowed = (f'a list of 2 finite numbers [x, y] {unit}, within {MAX_POINT_DISTANCE_M:g} m '
               'of the base')
    if (
        not isinstance(value, Sequence | np.ndarray)
        or isinstance(value, str | bytes)
        or len(value) != N_AXES
        or not all(_is_number(v) and math.isfinite(float(v)) for v in value)
        or math.hypot(float(value[0]), float(value[1])) > MAX_POINT_DISTANCE_M
    ):
        raise VirtualEnvParameterError(name, value, allowed)
    return (float(value[0]), float(value[1]))


def _scalar(name: str, value: Any, *, minimum: float, strict: bool, unit: str,
            maximum: float | None = None) -> float:
    rng = f'{">" if strict else ">="} {minimum:g}'
    if maximum is not None:
        rng += f' and <= {maximum:g}'
    allowed = f'a finite number {rng} {unit}'
    if not _is_number(value) or not math.isfinite(float(value)):
        raise VirtualEnvParameterError(name, value, allowed)
    v = float(value)
    if (v <= minimum if strict else v < minimum) or (maximum is not None and v > maximum):
        raise VirtualEnvParameterError(name, value, allowed)
    return v


@dataclass(frozen=True)
class VirtualEnvParams:
    """Validated parameters of the VE (units in brackets; per-axis pairs are (x, y) of base_link).

    Attributes:
        model: ``'mbk'``, ``'two_spring'`` or ``'wall'``.
        M: mass of the virtual object per axis [kg], > 0 (it is divided by).
        B: viscous damping per axis [N s/m], >= 0 (mbk, and the two-spring block's damping).
        K: stiffness per axis [N/m], >= 0 (mbk).
        x0: rest position of the mbk spring and start point of the two springs, base_link [m];
            None: the tool position at the first sample.
        spring_K: stiffness of each of the two springs [N/m] (thesis 5.3.1: 458).
        spring_rest_length: rest length of each spring [m] (thesis: 0.10).
        spring_angle_deg: angle of each spring to the x axis of base_link [deg] (thesis: 60).
        wall_position: a point of the wall surface, base_link [m].
        wall_normal: outward normal of the wall (from the wall into free space), normalised.
        wall_K: wall stiffness [N/m], >= 0.
        wall_B: wall damping of Colgate's discrete damper [N s/m], >= 0.
        wall_velocity_cutoff_hz: first-order low-pass of the wall damper's backward-difference
            velocity [Hz], >= 0; 0 = unfiltered (Colgate's ``B (z - 1) / (T z)``).
        multisine_bins: excited DFT bins of the multisine model, distinct integers in
            [1, N/2) (Lee et al. 2004, eq 9; odd bins for an odd multisine).
        multisine_period_samples: samples per period ``N`` of the multisine, >= 4.
        multisine_amplitude: amplitude per line at low frequency [N], > 0.
        multisine_corner_hz: the amplitudes rise as ``sqrt(1 + (f / corner)^2)`` [Hz], >= 0;
            0 = flat.
        multisine_seed: seed of the random phases, >= 0.
        multisine_direction: direction of the multisine force, base_link [x, y].
    """

    model: str = 'mbk'
    M: tuple[float, float] = (1.0, 1.0)
    B: tuple[float, float] = (0.0, 0.0)
    K: tuple[float, float] = (0.0, 0.0)
    x0: tuple[float, float] | None = None
    spring_K: float = 458.0
    spring_rest_length: float = 0.10
    spring_angle_deg: float = 60.0
    wall_position: tuple[float, float] = (0.30, 0.0)
    wall_normal: tuple[float, float] = (-1.0, 0.0)
    wall_K: float = 2000.0
    wall_B: float = 0.0
    wall_velocity_cutoff_hz: float = 0.0
    multisine_bins: tuple[int, ...] = tuple(range(1, 60, 2))
    multisine_period_samples: int = 2000
    multisine_amplitude: float = 0.4
    multisine_corner_hz: float = 0.0
    multisine_seed: int = 2
    multisine_direction: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        """Validate every field (the dataclass cannot hold an invalid set)."""
        if not isinstance(self.model, str) or self.model not in MODELS:
            raise VirtualEnvParameterError('model', self.model, f'one of {", ".join(MODELS)}')
        set_ = object.__setattr__
        set_(self, 'M', as_axis_pair('M', self.M, minimum=0.0, strict=True, unit='[kg]'))
        set_(self, 'B', as_axis_pair('B', self.B, minimum=0.0, unit='[N s/m]'))
        set_(self, 'K', as_axis_pair('K', self.K, minimum=0.0, unit='[N/m]'))
        x0 = self.x0
        if x0 is not None and not (
            isinstance(x0, Sequence | np.ndarray) and not isinstance(x0, str) and len(x0) == 0
        ):
            set_(self, 'x0', _point('x0', x0, '[m], or an empty list for the tool position at '
                                    'the first sample'))
        else:
            set_(self, 'x0', None)
        set_(self, 'spring_K', _scalar('spring_K', self.spring_K, minimum=0.0, strict=False,
                                       unit='[N/m]'))
        set_(self, 'spring_rest_length', _scalar('spring_rest_length', self.spring_rest_length,
                                                 minimum=0.0, strict=True, unit='[m]'))
        lo, hi = SPRING_ANGLE_RANGE_DEG
        set_(self, 'spring_angle_deg', _scalar('spring_angle_deg', self.spring_angle_deg,
                                               minimum=lo, strict=True, maximum=hi, unit='[deg]'))
        set_(self, 'wall_position', _point('wall_position', self.wall_position, '[m]'))
        normal = _point('wall_normal', self.wall_normal, '(any length > 0; it is normalised)')
        norm = math.hypot(*normal)
        if norm < MIN_NORMAL_NORM:
            raise VirtualEnvParameterError(
                'wall_normal', self.wall_normal, 'a list of 2 finite numbers [x, y] of non-zero '
                'length (it is normalised)')
        set_(self, 'wall_normal', (normal[0] / norm, normal[1] / norm))
        set_(self, 'wall_K', _scalar('wall_K', self.wall_K, minimum=0.0, strict=False,
                                     unit='[N/m]'))
        set_(self, 'wall_B', _scalar('wall_B', self.wall_B, minimum=0.0, strict=False,
                                     unit='[N s/m]'))
        set_(self, 'wall_velocity_cutoff_hz', _scalar(
            'wall_velocity_cutoff_hz', self.wall_velocity_cutoff_hz, minimum=0.0, strict=False,
            unit='[Hz] (0 = unfiltered)'))
        self._check_multisine()

    def _check_multisine(self) -> None:
        set_ = object.__setattr__
        n = self.multisine_period_samples
        if not (_is_number(n) and float(n) == int(n) and 4 <= int(n) <= MAX_MULTISINE_PERIOD):
            raise VirtualEnvParameterError('multisine_period_samples', n,
                                           f'an integer >= 4 and <= {MAX_MULTISINE_PERIOD}')
        n = int(n)
        set_(self, 'multisine_period_samples', n)
        bins = self.multisine_bins
        allowed = (f'a list of 1 to {MAX_MULTISINE_LINES} distinct integers in '
                   f'[1, {n // 2 + n % 2 - 1}] (DFT bins of one period: below half the period)')
        if (not isinstance(bins, Sequence | np.ndarray) or isinstance(bins, str | bytes)
                or not 0 < len(bins) <= MAX_MULTISINE_LINES
                or not all(_is_number(b) and float(b) == int(b) for b in bins)):
            raise VirtualEnvParameterError('multisine_bins', bins, allowed)
        ints = tuple(int(b) for b in bins)
        if len(set(ints)) != len(ints) or min(ints) < 1 or max(ints) >= n / 2:
            raise VirtualEnvParameterError('multisine_bins', bins, allowed)
        set_(self, 'multisine_bins', ints)
        set_(self, 'multisine_amplitude', _scalar(
            'multisine_amplitude', self.multisine_amplitude, minimum=0.0, strict=True, unit='[N]'))
        set_(self, 'multisine_corner_hz', _scalar(
            'multisine_corner_hz', self.multisine_corner_hz, minimum=0.0, strict=False,
            unit='[Hz] (0 = flat)'))
        seed = self.multisine_seed
        if not (_is_number(seed) and float(seed) == int(seed) and int(seed) >= 0):
            raise VirtualEnvParameterError('multisine_seed', seed, 'an integer >= 0')
        set_(self, 'multisine_seed', int(seed))
        set_(self, 'multisine_direction', _point('multisine_direction', self.multisine_direction,
                                                 '[-]'))

    def multisine_signature(self) -> tuple:
        """The values that define the multisine signal (a change restarts its period)."""
        return (self.model, self.multisine_bins, self.multisine_period_samples,
                self.multisine_amplitude, self.multisine_corner_hz, self.multisine_seed,
                self.multisine_direction)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Names of the parameters, in declaration order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> VirtualEnvParams:
        """Validated parameters from a mapping of name to loose value (missing: default).

        Raises:
            VirtualEnvParameterError: for the first value that is not allowed, or an unknown name.
        """
        known = set(cls.names())
        for name in values:
            if name not in known:
                raise VirtualEnvParameterError(name, values[name],
                                               f'not a VE parameter; known: {sorted(known)}')
        return cls(**dict(values))

    def replace(self, **changes: Any) -> VirtualEnvParams:
        """A validated copy with some values changed."""
        current = {f.name: getattr(self, f.name) for f in fields(self)}
        current.update(changes)
        return self.from_values(current)

    def as_arrays(self) -> dict[str, np.ndarray]:
        """The per-axis values as numpy arrays (M, B, K)."""
        return {'M': np.array(self.M), 'B': np.array(self.B), 'K': np.array(self.K)}


# The node's declaration (haptic_common.params): the ROS view of the fields above, plus the loop
# rate. Per-axis values take a number or [x, y]; every value is dynamically typed so that an
# integer (`wall_K: 5000`) is taken. The bounds are those VirtualEnvParams checks, in its words.
VIRTUAL_ENV = NodeParams('virtual_env', (
    ParamSpec('model', STRING, 'mbk', choices=MODELS, description='VE model'),
    ParamSpec('M', NUMBER_OR_PAIR, 1.0, unit='kg', minimum=0.0, min_exclusive=True,
              dynamic=True,
              description='virtual object mass per axis (it is divided by): a number or [x, y]'),
    ParamSpec('B', NUMBER_OR_PAIR, 0.0, unit='N s/m', minimum=0.0, dynamic=True,
              description='viscous damping per axis: a number or [x, y] (mbk; damping of the '
                          'two-spring block)'),
    ParamSpec('K', NUMBER_OR_PAIR, 0.0, unit='N/m', minimum=0.0, dynamic=True,
              description='stiffness per axis: a number or [x, y] (mbk)'),
    ParamSpec('x0', DOUBLE_ARRAY, [], unit='m', length=(0, N_AXES), dynamic=True,
              description='rest position of the mbk spring and start point of the two springs, '
                          'base_link [x, y]; [] = the tool position at the first sample '
                          '(setting [] again re-takes it at the next sample)'),
    ParamSpec('spring_K', DOUBLE, 458.0, unit='N/m', minimum=0.0, dynamic=True,
              description='stiffness of each of the two springs (thesis 5.3.1)'),
    ParamSpec('spring_rest_length', DOUBLE, 0.10, unit='m', minimum=0.0, min_exclusive=True,
              dynamic=True, description='rest length of each spring (thesis 5.3.1)'),
    ParamSpec('spring_angle_deg', DOUBLE, 60.0, unit='deg', minimum=SPRING_ANGLE_RANGE_DEG[0],
              min_exclusive=True, maximum=SPRING_ANGLE_RANGE_DEG[1], dynamic=True,
              description='angle of each spring to the base_link x axis'),
    ParamSpec('wall_K', DOUBLE, 2000.0, unit='N/m', minimum=0.0, dynamic=True,
              description='wall stiffness'),
    ParamSpec('wall_B', DOUBLE, 0.0, unit='N s/m', minimum=0.0, dynamic=True,
              description="wall damping of Colgate's discrete damper B (z - 1) / (T z)"),
    ParamSpec('wall_velocity_cutoff_hz', DOUBLE, 0.0, unit='Hz', minimum=0.0, dynamic=True,
              description='first-order low-pass of the wall damper velocity; 0 = backward '
                          'difference unfiltered'),
    ParamSpec('wall_position', DOUBLE_ARRAY, [0.30, 0.0], unit='m', length=N_AXES,
              dynamic=True, description='a point of the wall surface, base_link [x, y]'),
    ParamSpec('wall_normal', DOUBLE_ARRAY, [-1.0, 0.0], length=N_AXES, dynamic=True,
              constraint='non-zero length (it is normalised)',
              description='outward wall normal (wall -> free space), base_link [x, y]'),
    ParamSpec('multisine_bins', INTEGER_ARRAY, list(range(1, 60, 2)), minimum=1, dynamic=True,
              constraint=f'1 to {MAX_MULTISINE_LINES} distinct values below '
                         'multisine_period_samples / 2',
              description='multisine model: excited DFT bins of one period (f = bin '
                          'sample_rate / N; Lee et al. 2004 eq 9)'),
    ParamSpec('multisine_period_samples', INTEGER, 2000, unit='samples', minimum=4,
              maximum=MAX_MULTISINE_PERIOD, dynamic=True,
              description='multisine model: samples per period N'),
    ParamSpec('multisine_amplitude', DOUBLE, 0.4, unit='N', minimum=0.0, min_exclusive=True,
              dynamic=True, description='multisine model: amplitude per line at low frequency'),
    ParamSpec('multisine_corner_hz', DOUBLE, 0.0, unit='Hz', minimum=0.0, dynamic=True,
              description='multisine model: amplitudes rise as sqrt(1 + (f / corner)^2); '
                          '0 = flat'),
    ParamSpec('multisine_seed', INTEGER, 2, minimum=0, dynamic=True,
              description='multisine model: seed of the random phases'),
    ParamSpec('multisine_direction', DOUBLE_ARRAY, [1.0, 1.0], length=N_AXES, dynamic=True,
              description='multisine model: direction of the force, base_link [x, y]'),
    ParamSpec('sample_rate', DOUBLE, 1000.0, unit='Hz', minimum=MIN_SAMPLE_RATE,
              maximum=MAX_SAMPLE_RATE,
              description='loop sample rate; the VE integrates with the period 1 / sample_rate'),
))
