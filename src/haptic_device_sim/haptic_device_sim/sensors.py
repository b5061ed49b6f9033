"""Sensors of the NSK arm: resolvers, DSP velocity estimate, strain-gauge force sensor (ROS-free).

Wen's thesis: resolvers of 614400 and 409600 counts per revolution (section 4.2.3), the 2-D
strain-gauge force sensor at the tool with its calibration (section 5.2, Table 5.1: 0.0165 V/lb and
0.0183 V/lb, zero-load 0.0903 V and 0.0902 V), read by the 16-bit DS2002 A/D converter over
[-5 V, +5 V] (section 4.4.1).

Usage::

    joints = JointSensing([614400, 409600])
    q_meas, v_est = joints.update(q_true, dt)        # quantized angles, backward difference
    gauge = StrainGauge(noise_std_v=1e-3, seed=0)
    counts, volts = gauge.read(force_tool)    # force the device applies to the hand, tool frame
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from haptic_device_sim.errors import DeviceSimError

__all__ = [
    'LBF_N',
    'JointSensing',
    'SensorError',
    'StrainGauge',
    'THESIS_GAIN_V_PER_LB',
    'THESIS_RESOLVER_COUNTS',
    'THESIS_ZERO_LOAD_V',
]

# One pound-force [N] (exact by definition: 0.45359237 kg x 9.80665 m/s^2).
LBF_N = 4.4482216152605
# Thesis section 4.2.3: resolver resolution of the joint1 and joint2 motors [counts/rev].
THESIS_RESOLVER_COUNTS = (614400, 409600)
# Thesis section 5.2: sensitivity [V/lb] and zero-load output [V] of channels 1 (tool x) and 2 (y).
THESIS_GAIN_V_PER_LB = (0.0165, 0.0183)
THESIS_ZERO_LOAD_V = (0.0903, 0.0902)
TWO_PI = 2.0 * math.pi
# Gaussian noise is drawn in blocks of this many values (same sequence for a given seed).
NOISE_BLOCK = 4096


class SensorError(DeviceSimError):
    """A sensor parameter is invalid."""


class JointSensing:
    """Resolver quantization and the DSP's backward-difference velocity.

    ``counts = round(q N / 2 pi)``, ``q_meas = counts 2 pi / N``,
    ``v_k = (q_meas_k - q_meas_{k-1}) / dt`` (0 at the first sample).

    Args:
        counts_per_rev: resolver resolution per joint [counts/rev]; 0 = no quantization.
    """

    def __init__(self, counts_per_rev: Sequence[int] = THESIS_RESOLVER_COUNTS) -> None:
        counts = np.asarray(counts_per_rev)
        if counts.shape != (2,) or np.any(counts < 0) or np.any(counts != np.round(counts)):
            raise SensorError(
                f'counts_per_rev must be 2 integers >= 0 counts/rev, got {counts_per_rev!r}'
            )
        self.counts_per_rev = counts.astype(np.int64)
        self._quantized = self.counts_per_rev > 0
        self.resolution = np.where(
            self._quantized, TWO_PI / np.where(self._quantized, self.counts_per_rev, 1), 0.0
        )
        self._res = tuple(float(r) for r in self.resolution)
        self._previous: tuple[float, float] | None = None

    def reset(self) -> None:
        """Forget the previous reading (the next velocity is 0)."""
        self._previous = None

    def quantize(self, q: np.ndarray) -> np.ndarray:
        """Angles the resolvers report for the true angles ``q`` [rad]."""
        q0, q1 = np.asarray(q, dtype=float).tolist()
        r0, r1 = self._res
        return np.array((round(q0 / r0) * r0 if r0 else q0, round(q1 / r1) * r1 if r1 else q1))

    def update(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Quantized angles [rad] and backward-difference velocity [rad/s] at a new sample.

        Args:
            q: true joint angles [rad].
            dt: time since the previous sample [s].
        """
        m0, m1, v0, v1 = self.update_2(*np.asarray(q, dtype=float).tolist(), dt)
        return np.array((m0, m1)), np.array((v0, v1))

    def update_2(self, q0: float, q1: float, dt: float) -> tuple[float, float, float, float]:
        """Scalar form of :meth:`update`: ``(q0_meas, q1_meas, v0, v1)`` [rad, rad/s]."""
        r0, r1 = self._res
        m0 = round(q0 / r0) * r0 if r0 else q0
        m1 = round(q1 / r1) * r1 if r1 else q1
        prev = self._previous
        self._previous = (m0, m1)
        if prev is None:
            return m0, m1, 0.0, 0.0
        return m0, m1, (m0 - prev[0]) / dt, (m1 - prev[1]) / dt


class StrainGauge:
    """2-D strain-gauge force sensor with its conditioning circuit and A/D converter.

    ``V_i = V0_i + K_i F_i / lbf + n_i``, ``n_i ~ N(0, sigma^2)`` (thesis section 5.2), then
    ``counts = clip(round(V / lsb), -2^(b-1), 2^(b-1) - 1)``, ``lsb = 2 V_fs / 2^b`` (16 bits over
    +-5 V, DS2002). ``F`` is the force that the device applies to the hand in the tool frame
    (x along link 2) [N].

    Args:
        gain_v_per_lb: sensitivity per channel [V/lbf].
        zero_load_v: output at zero load per channel [V].
        noise_std_v: standard deviation of the Gaussian voltage noise [V].
        adc_bits: A/D resolution [bits].
        full_scale_v: A/D input range is [-full_scale_v, +full_scale_v] [V].
        seed: seed of the noise generator.
    """

    def __init__(
        self,
        gain_v_per_lb: Sequence[float] = THESIS_GAIN_V_PER_LB,
        zero_load_v: Sequence[float] = THESIS_ZERO_LOAD_V,
        noise_std_v: float = 0.0,
        adc_bits: int = 16,
        full_scale_v: float = 5.0,
        seed: int = 0,
    ) -> None:
        if int(adc_bits) != adc_bits or not 2 <= int(adc_bits) <= 32:
            raise SensorError(f'adc_bits must be an integer in [2, 32], got {adc_bits!r}')
        if not full_scale_v > 0.0:
            raise SensorError(f'full_scale_v must be > 0 V, got {full_scale_v!r}')
        self.adc_bits = int(adc_bits)
        self.full_scale_v = float(full_scale_v)
        self.lsb = 2.0 * self.full_scale_v / 2**self.adc_bits
        self._code_min = -(2 ** (self.adc_bits - 1))
        self._code_max = 2 ** (self.adc_bits - 1) - 1
        self.seed = int(seed)
        self.set_calibration(gain_v_per_lb, zero_load_v)
        self.set_noise(noise_std_v)
        self.reset()

    def set_calibration(
        self, gain_v_per_lb: Sequence[float], zero_load_v: Sequence[float]
    ) -> None:
        """Set the sensitivity [V/lbf] and the zero-load output [V] per channel."""
        gain = np.asarray(gain_v_per_lb, dtype=float)
        zero = np.asarray(zero_load_v, dtype=float)
        if gain.shape != (2,) or not np.isfinite(gain).all() or np.any(gain == 0.0):
            raise SensorError(
                f'gain_v_per_lb must be 2 finite non-zero V/lb, got {gain_v_per_lb!r}'
            )
        if zero.shape != (2,) or np.any(np.abs(zero) > self.full_scale_v):
            raise SensorError(
                f'zero_load_v must be 2 values within +-{self.full_scale_v} V, got {zero_load_v!r}'
            )
        self.gain_v_per_lb = gain
        self.gain_v_per_n = gain / LBF_N
        self.zero_load_v = zero
        self._gain = tuple(self.gain_v_per_n.tolist())
        self._zero = tuple(zero.tolist())

    def set_noise(self, noise_std_v: float) -> None:
        """Set the standard deviation of the voltage noise [V] (>= 0)."""
        if not (np.isfinite(noise_std_v) and noise_std_v >= 0.0):
            raise SensorError(f'noise_std_v must be >= 0 V, got {noise_std_v!r}')
        self.noise_std_v = float(noise_std_v)

    def reset(self) -> None:
        """Restart the noise sequence from its seed (the ``seed`` parameter)."""
        self._rng = np.random.default_rng(self.seed)
        self._noise: list[float] = []

    def _standard_normal_pair(self) -> tuple[float, float]:
        if not self._noise:
            self._noise = self._rng.standard_normal(NOISE_BLOCK).tolist()[::-1]
        noise = self._noise
        return noise.pop(), noise.pop()

    def voltage(self, force_tool: np.ndarray) -> np.ndarray:
        """Noise-free analog output [V] for the force in the tool frame [N]."""
        return self.zero_load_v + self.gain_v_per_n * np.asarray(force_tool, dtype=float)

    def quantize(self, volts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A/D conversion: codes [counts] and the voltages they stand for [V]."""
        lsb, lo, hi = self.lsb, self._code_min, self._code_max
        codes = [min(hi, max(lo, round(v / lsb))) for v in np.asarray(volts, float).tolist()]
        return np.array(codes, dtype=np.int64), np.array(codes, dtype=float) * lsb

    def read(self, force_tool: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One reading: A/D codes [counts] and quantized voltages [V] for a tool-frame force."""
        c0, c1, v0, v1 = self.read_2(*np.asarray(force_tool, dtype=float).tolist())
        return np.array((c0, c1), dtype=np.int64), np.array((v0, v1))

    def read_2(self, f0: float, f1: float) -> tuple[int, int, float, float]:
        """Scalar form of :meth:`read`: ``(code0, code1, volts0, volts1)`` for ``F`` [N]."""
        g0, g1 = self._gain
        z0, z1 = self._zero
        v0, v1 = z0 + g0 * f0, z1 + g1 * f1
        if self.noise_std_v > 0.0:
            n0, n1 = self._standard_normal_pair()
            v0 += self.noise_std_v * n0
            v1 += self.noise_std_v * n1
        lsb, lo, hi = self.lsb, self._code_min, self._code_max
        # min(hi, max(lo, code)) written out (a fifth of the builtins' cost; the same result)
        c0, c1 = round(v0 / lsb), round(v1 / lsb)
        c0 = c0 if c0 > lo else lo
        c0 = c0 if c0 < hi else hi
        c1 = c1 if c1 > lo else lo
        c1 = c1 if c1 < hi else hi
        return c0, c1, c0 * lsb, c1 * lsb
