"""Isotropic MIMO force control of Lee et al. 2004 and a diagonal SISO baseline (ROS-free).

Two force-loop laws for the impedance controller (variants ``isotropic_force`` and
``siso_force``), both from the force error ``e = F_e - F_meas`` (VE force as the desired force,
the sensor's as the measured one; both the force of the device on the hand, base_link) to the
commanded Cartesian force, ``tau = J^T F_cmd``:

- :class:`IsotropicForceLaw`: ``G(z) = g(z) Z_T_hat(z) Z_H_hat(z)^-1`` (Lee et al. 2004, eq 6).
  The plant from commanded to measured force is ``P = Z_H Z_T^-1`` (eq 3 in this project's sign
  convention), so ``P G = g`` where the models hold: the loop gain is the same scalar in every
  direction. The inverse model is realised in discrete time as in section 5.2: the integrators of
  ``Z_H_hat^-1`` are replaced by ``T z / (z - 1)`` (the undelayed rule, ``s -> (1 - z^-1) / T``),
  and the algebraic loop this makes is solved in closed form::

      (M_H + T B_H + T^2 K_H) a_k = e'_k - B_H v_{k-1} - K_H (y_{k-1} + T v_{k-1})
      v_k = v_{k-1} + T a_k,   y_k = y_{k-1} + T v_k
      F_cmd,k = M_T a_k + B_T v_k + K_T y_k                    (e' = g(z) e)

  ``y`` is the displacement the model hand would have under ``e'``; the output matrices
  ``M_T, B_T, K_T`` are scheduled over the workspace without touching that state.
- :class:`SisoForceLaw`: ``F_cmd,i = K_i g0(z) e_i`` per Cartesian axis, the diagonal design
  the paper compares with (Fig. 5), each axis with its own gain.

The scalar compensator :class:`ScalarCompensator` ``g(s) = K (1 + s/w_z)/(1 + s/w_p)
prod_i 1/(1 + s/w_i)`` (gain, lag, low-pass stages; Lee et al. 2004, section 5.3 without the
notches) is discretised by the bilinear rule.

Gain scheduling (:class:`ModelSchedule`): the arm's Cartesian inertia and its joint friction
mapped to the tool depend on ``theta2`` only, up to a rotation by ``theta1``:
``J(theta1, theta2) = R(theta1) J(0, theta2)``, so ``Lambda(q) = R Lambda(0, theta2) R^T`` and
``J^-T B_q J^-1`` alike. The total impedances identified at several poses are rotated back to
``theta1 = 0``, interpolated linearly in ``theta2`` (clamped at the ends), and rotated by the
current ``theta1``. The hand impedance is a property of the hand in base_link, not of the arm:
it is averaged over the poses and not rotated.

Models are loaded from a YAML file (:func:`save_models`, :func:`load_models`)::

    sample_rate: 1000.0
    hand: {M: [[..]], B: [[..]], K: [[..]]}
    poses:
      - {q: [q1, q2], M: [[..]], B: [[..]], K: [[..]]}      # total impedance Z_T at q
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from scipy import signal

from haptic_controllers.estimators import HapticControllerError

__all__ = [
    'ForceLoopError',
    'ImpedanceModel',
    'ModelSchedule',
    'ScalarCompensator',
    'InternalModelCompensator',
    'notch_section',
    'second_order_section',
    'InverseModel',
    'IsotropicForceLaw',
    'SisoForceLaw',
    'rotation',
    'save_models',
    'load_models',
]


class ForceLoopError(HapticControllerError):
    """A force-loop parameter or model is invalid; the message says what is allowed."""


def rotation(angle: float) -> np.ndarray:
    """Planar rotation matrix by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _mat(value, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != (2, 2) or not np.all(np.isfinite(a)):
        raise ForceLoopError(f'{name} must be a finite 2x2 matrix, got {value!r}')
    return a


@dataclass
class ImpedanceModel:
    """``M s^2 + B s + K`` (2x2 each) [kg, N s/m, N/m]."""

    M: np.ndarray
    B: np.ndarray
    K: np.ndarray

    def __post_init__(self) -> None:
        self.M, self.B, self.K = (_mat(v, n) for v, n in ((self.M, 'M'), (self.B, 'B'),
                                                            (self.K, 'K')))

    def rotated(self, angle: float) -> ImpedanceModel:
        """``R M R^T`` etc.: the model seen in a frame turned by ``angle``."""
        R = rotation(angle)
        return ImpedanceModel(R @ self.M @ R.T, R @ self.B @ R.T, R @ self.K @ R.T)

    def response(self, frequencies_hz: np.ndarray) -> np.ndarray:
        """``M s^2 + B s + K`` at ``s = j 2 pi f``, (n_freq, 2, 2)."""
        s = 2j * np.pi * np.asarray(frequencies_hz, dtype=float)[:, None, None]
        return s**2 * self.M + s * self.B + self.K

    def as_dict(self) -> dict:
        """Plain lists."""
        return {'M': self.M.tolist(), 'B': self.B.tolist(), 'K': self.K.tolist()}


class ModelSchedule:
    """Total impedances at several poses, interpolated in ``theta2`` and rotated by ``theta1``.

    Args:
        poses: joint angles of the identified models [rad].
        totals: identified ``Z_T`` at those poses (base_link).
        hand: ``Z_H`` (base_link); taken as it is.
    """

    def __init__(self, poses: Sequence[Sequence[float]], totals: Sequence[ImpedanceModel],
                 hand: ImpedanceModel) -> None:
        if len(poses) != len(totals) or not poses:
            raise ForceLoopError('one total impedance per pose, at least one pose')
        q = np.asarray(poses, dtype=float)
        if q.ndim != 2 or q.shape[1] != 2 or not np.all(np.isfinite(q)):
            raise ForceLoopError(f'poses must be a list of [theta1, theta2] [rad], got {poses!r}')
        order = np.argsort(q[:, 1])
        self.poses = q[order]
        self.theta2 = self.poses[:, 1]
        if np.any(np.diff(self.theta2) <= 1e-9):
            raise ForceLoopError(f'poses must have distinct theta2, got {self.theta2.tolist()}')
        base = [totals[i].rotated(-self.poses[k, 0]) for k, i in enumerate(order)]
        self._stack = {name: np.array([getattr(m, name) for m in base]) for name in 'MBK'}
        self.hand = hand
        self.totals = [totals[i] for i in order]

    def total_at(self, q: Sequence[float]) -> ImpedanceModel:
        """``Z_T_hat(q)``: interpolated in ``theta2`` (clamped), rotated by ``theta1``."""
        th1, th2 = float(q[0]), float(q[1])
        t = self.theta2
        if len(t) == 1 or th2 <= t[0]:
            i, w = 0, 0.0
        elif th2 >= t[-1]:
            i, w = len(t) - 2, 1.0
        else:
            i = int(np.searchsorted(t, th2) - 1)
            w = (th2 - t[i]) / (t[i + 1] - t[i])
        mats = {}
        for name, stack in self._stack.items():
            mats[name] = stack[i] if len(t) == 1 else (1 - w) * stack[i] + w * stack[i + 1]
        return ImpedanceModel(**mats).rotated(th1)


def save_models(path: str | Path, schedule: ModelSchedule, sample_rate: float,
                extra: dict | None = None) -> Path:
    """Write the models as the YAML file :func:`load_models` reads."""
    data = {'sample_rate': float(sample_rate), 'hand': schedule.hand.as_dict(),
            'poses': [{'q': q.tolist(), **m.as_dict()}
                      for q, m in zip(schedule.poses, schedule.totals, strict=True)]}
    if extra:
        data['identification'] = extra
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def shipped_models_dir() -> Path:
    """Folder of the shipped models files: ``share/haptic_controllers/models`` (or sources')."""
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory('haptic_controllers')) / 'models'
        if path.is_dir():
            return path
    except (ImportError, LookupError, ValueError):
        pass
    return Path(__file__).resolve().parents[1] / 'models'


def load_models(path: str | Path) -> ModelSchedule:
    """Read a models file (module docstring).

    A bare file name that is not found in the working directory is looked for among the shipped
    models (``isotropic_models.yaml``: identified on the simulated rig by
    ``haptic_experiment isotropic``).

    Raises:
        ForceLoopError: when the file is missing or malformed.
    """
    path = Path(path)
    if not path.is_file() and not path.is_absolute() and len(path.parts) == 1:
        shipped = shipped_models_dir() / path
        if shipped.is_file():
            path = shipped
    if not path.is_file():
        raise ForceLoopError(f'isotropic model file {str(path)!r} not found: identify the models '
                             'first (haptic_experiment isotropic identify)')
    try:
        data = yaml.safe_load(path.read_text()) or {}
        hand = ImpedanceModel(**{k: data['hand'][k] for k in 'MBK'})
        poses = [p['q'] for p in data['poses']]
        totals = [ImpedanceModel(**{k: p[k] for k in 'MBK'}) for p in data['poses']]
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise ForceLoopError(f'{path}: not a models file (hand: M, B, K; poses: q, M, B, K): '
                             f'{exc}') from exc
    return ModelSchedule(poses, totals, hand)


class _Filter:
    """A discrete transfer function ``b(z) / a(z)`` on ``n`` channels (DF-II transposed)."""

    def __init__(self, b: np.ndarray, a: np.ndarray, channels: int = 2) -> None:
        a = np.atleast_1d(np.asarray(a, dtype=float))
        b = np.atleast_1d(np.asarray(b, dtype=float))
        n = max(len(a), len(b))
        self.b = np.pad(b, (0, n - len(b))) / a[0]
        self.a = np.pad(a, (0, n - len(a))) / a[0]
        self.order = n - 1
        self.z = np.zeros((self.order, channels))

    def reset(self) -> None:
        self.z[:] = 0.0

    def update(self, x: np.ndarray) -> np.ndarray:
        b, a, z = self.b, self.a, self.z
        y = b[0] * x + (z[0] if self.order else 0.0)
        for i in range(self.order - 1):
            z[i] = b[i + 1] * x + z[i + 1] - a[i + 1] * y
        if self.order:
            z[self.order - 1] = b[self.order] * x - a[self.order] * y
        return y


def notch_section(frequency_hz: float, q: float, depth: float, sample_rate: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Analog zeros and poles of one notch stage of ``g`` (Lee et al. 2004, 5.3), prewarped.

    ``(s^2 + 2 z1 w s + w^2) / (s^2 + 2 z2 w s + w^2)`` with ``z2 = 1 / (2 q)`` and
    ``z1 = depth z2``: unit gain at DC and far above, ``|g| = depth`` at the notch, and (for
    ``depth = 0``) a -3 dB width of ``w / q``. The paper's shallow notches have ``z1 = 0.3``,
    ``z2 = 1`` (``q = 0.5``, ``depth = 0.3``) at 17, 55 and 100 Hz. ``w`` is prewarped,
    ``w = 2 fs tan(pi f / fs)``, so that the bilinear rule puts the notch at ``f`` exactly.

    Raises:
        ForceLoopError: ``f`` outside (0, Nyquist), ``q <= 0`` or ``depth`` outside [0, 1].
    """
    nyq = 0.5 * sample_rate
    if not 0 < frequency_hz < nyq:
        raise ForceLoopError(f'notch frequencies must lie in (0, {nyq}) Hz, got {frequency_hz}')
    if not (np.isfinite(q) and q > 0):
        raise ForceLoopError(f'notch Q must be > 0, got {q}')
    if not 0.0 <= depth <= 1.0:
        raise ForceLoopError(f'notch depth (|g| at the notch) must lie in [0, 1], got {depth}')
    w = 2.0 * sample_rate * math.tan(math.pi * frequency_hz / sample_rate)
    z2 = 1.0 / (2.0 * q)
    z1 = depth * z2
    return np.roots([1.0, 2.0 * z1 * w, w * w]), np.roots([1.0, 2.0 * z2 * w, w * w])


def second_order_section(zero_hz: float, zero_damping: float, pole_hz: float,
                         pole_damping: float, sample_rate: float
                         ) -> tuple[np.ndarray, np.ndarray, float]:
    """Analog zeros, poles and gain of a second-order stage of ``g`` with unit DC gain.

    ``(w_p^2 / w_z^2) (s^2 + 2 z_z w_z s + w_z^2) / (s^2 + 2 z_p w_p s + w_p^2)``, both
    frequencies prewarped (``w = 2 fs tan(pi f / fs)``) so that the bilinear rule puts them at
    ``f``. With the zeros at a force filter's poles (its cut-off, damping ``1/sqrt(2)`` for a
    2nd-order Butterworth) and the poles higher, it trades the filter's phase lag below
    ``pole_hz`` for gain above ``zero_hz`` (a lead); damping ``>= 1`` gives real roots (two
    first-order stages at ``f (z +- sqrt(z^2 - 1))``).

    Raises:
        ForceLoopError: frequencies outside (0, Nyquist) or dampings <= 0.
    """
    nyq = 0.5 * sample_rate
    for f in (zero_hz, pole_hz):
        if not 0 < f < nyq:
            raise ForceLoopError(f'section frequencies must lie in (0, {nyq}) Hz, got {f}')
    for z in (zero_damping, pole_damping):
        if not (np.isfinite(z) and z > 0):
            raise ForceLoopError(f'section dampings must be > 0, got {z}')
    wz = 2.0 * sample_rate * math.tan(math.pi * zero_hz / sample_rate)
    wp = 2.0 * sample_rate * math.tan(math.pi * pole_hz / sample_rate)
    return (np.roots([1.0, 2.0 * zero_damping * wz, wz * wz]),
            np.roots([1.0, 2.0 * pole_damping * wp, wp * wp]), wp * wp / (wz * wz))


class ScalarCompensator:
    """``g(s) = K (1 + s/w_z)/(1 + s/w_p) prod_i 1/(1 + s/w_i) prod_j N_j(s) prod_k C_k(s)``.

    Bilinear rule. Lee et al. 2004, 5.3: a gain, a lag, first-order low-pass stages and notch
    stages ``N_j`` (:func:`notch_section`); and second-order stages ``C_k`` of unit DC gain
    (:func:`second_order_section`: e.g. a lead that trades the force filter's phase lag).

    Args:
        gain: ``K`` [-] (> 0).
        lag_zero_hz, lag_pole_hz: the lag stage's zero and pole [Hz]; 0, 0 = no lag stage;
            ``pole < zero`` (a lag boosts the low-frequency gain by ``zero / pole``).
        lowpass_hz: corner of each first-order low-pass stage [Hz] (< Nyquist).
        sample_rate: [Hz].
        channels: signals filtered in parallel.
        notches: ``(frequency [Hz], Q, depth)`` of each notch stage.
        sections: ``(zero [Hz], zero damping, pole [Hz], pole damping)`` of each second-order
            stage.
    """

    def __init__(self, gain: float, lag_zero_hz: float, lag_pole_hz: float,
                 lowpass_hz: Sequence[float], sample_rate: float, channels: int = 2,
                 notches: Sequence[tuple[float, float, float]] = (),
                 sections: Sequence[tuple[float, float, float, float]] = ()) -> None:
        if not (np.isfinite(gain) and gain > 0):
            raise ForceLoopError(f'force-loop gain must be > 0, got {gain}')
        if not sample_rate > 0:
            raise ForceLoopError(f'sample_rate must be > 0 Hz, got {sample_rate}')
        nyq = 0.5 * sample_rate
        zeros, poles = [], []
        k = float(gain)
        if lag_zero_hz or lag_pole_hz:
            if not 0 < lag_pole_hz < lag_zero_hz < nyq:
                raise ForceLoopError(
                    f'lag stage needs 0 < pole < zero < {nyq} Hz, got pole {lag_pole_hz}, zero '
                    f'{lag_zero_hz} (both 0 = no lag stage)')
            wz, wp = 2 * np.pi * lag_zero_hz, 2 * np.pi * lag_pole_hz
            zeros.append(-wz)
            poles.append(-wp)
            k *= wp / wz
        for f in lowpass_hz:
            if not 0 < f < nyq:
                raise ForceLoopError(f'low-pass corners must lie in (0, {nyq}) Hz, got {f}')
            w = 2 * np.pi * f
            poles.append(-w)
            k *= w
        for f, q, depth in notches:
            nz, npl = notch_section(float(f), float(q), float(depth), sample_rate)
            zeros.extend(nz)
            poles.extend(npl)
        for fz, dz, fp, dp in sections:
            sz, sp, sk = second_order_section(float(fz), float(dz), float(fp), float(dp),
                                              sample_rate)
            zeros.extend(sz)
            poles.extend(sp)
            k *= sk
        self.sections = tuple(tuple(float(v) for v in c) for c in sections)
        self.notches = tuple((float(f), float(q), float(d)) for f, q, d in notches)
        self.gain = float(gain)
        self.lag = (float(lag_zero_hz), float(lag_pole_hz))
        self.lowpass_hz = tuple(float(f) for f in lowpass_hz)
        self.sample_rate = float(sample_rate)
        zd, pd, kd = signal.bilinear_zpk(zeros, poles, k, fs=sample_rate)
        self.b, self.a = signal.zpk2tf(zd, pd, kd)
        self._filter = _Filter(self.b, self.a, channels)

    def reset(self) -> None:
        """Zero state."""
        self._filter.reset()

    def update(self, x: np.ndarray) -> np.ndarray:
        """One sample of each channel."""
        return self._filter.update(np.asarray(x, dtype=float))

    def response(self, frequencies_hz: np.ndarray) -> np.ndarray:
        """Frequency response of the discrete ``g(z)`` (n_freq,)."""
        return signal.freqz(self.b, self.a, worN=np.asarray(frequencies_hz, dtype=float),
                            fs=self.sample_rate)[1]


class InternalModelCompensator:
    """``g(z) = Q(z) / (1 - H(z) Q(z))`` in internal-model form: ``Q`` FIR, ``H`` a model lag.

    The loop's lags common to every direction (the sample's delay, the torque loop, the force
    filter: :func:`haptic_controllers.loop_bounds.common_lag`) are ``H``; with the plant inverted
    by the MIMO law the predicted loop is ``L = H g`` and its sensitivity ``S = 1 - H Q``, so a
    ``Q`` from :func:`haptic_controllers.loop_bounds.largest_bandwidth` is realised exactly. Per
    sample: ``y_hat = H e'`` (from past outputs: ``H`` holds a sample of delay),
    ``w = e + y_hat``, ``e' = Q w``; hence ``e' (1 - Q H) = Q e``. Realised this way (FIR plus a
    low-order model) it stays well conditioned where the polynomial ``Q / (1 - H Q)`` would not.

    Args:
        taps: FIR coefficients of ``Q`` (``z^0, z^-1, ...``).
        model_b, model_a: ``H(z^-1)``; ``model_b[0]`` must be 0 and ``H`` stable.
        sample_rate: [Hz].
        channels: signals filtered in parallel.
    """

    def __init__(self, taps: Sequence[float], model_b: Sequence[float],
                 model_a: Sequence[float], sample_rate: float, channels: int = 2) -> None:
        q = np.asarray(taps, dtype=float).reshape(-1)
        b = np.asarray(model_b, dtype=float).reshape(-1)
        a = np.asarray(model_a, dtype=float).reshape(-1)
        if q.size == 0 or not np.all(np.isfinite(q)):
            raise ForceLoopError('force_loop_imc_q needs finite FIR taps')
        if b.size == 0 or a.size == 0 or not (np.all(np.isfinite(b)) and np.all(np.isfinite(a))):
            raise ForceLoopError('force_loop_imc_model_b and _a need finite coefficients')
        if b[0] != 0.0 or a[0] == 0.0:
            raise ForceLoopError('the internal model H needs a sample of delay (model_b[0] = 0) '
                                 'and model_a[0] != 0')
        if a.size > 1 and np.any(np.abs(np.roots(a)) >= 1.0):
            raise ForceLoopError('the internal model H must be stable')
        if not sample_rate > 0:
            raise ForceLoopError(f'sample_rate must be > 0 Hz, got {sample_rate}')
        self.taps, self.model_b, self.model_a = q, b, a
        self.gain = 1.0
        self.sample_rate = float(sample_rate)
        self._q = _Filter(q, [1.0], channels)
        # H without its sample of delay, fed with the previous output: y_hat_k from e'_{k-1}...
        self._h = _Filter(b[1:] if b.size > 1 else np.zeros(1), a, channels)
        self._previous = np.zeros(channels)

    def reset(self) -> None:
        """Zero state."""
        self._q.reset()
        self._h.reset()
        self._previous = np.zeros_like(self._previous)

    def update(self, x: np.ndarray) -> np.ndarray:
        """One sample of each channel."""
        y_hat = self._h.update(self._previous)
        out = self._q.update(np.asarray(x, dtype=float) + y_hat)
        self._previous = out
        return out

    def response(self, frequencies_hz: np.ndarray) -> np.ndarray:
        """Frequency response ``Q / (1 - H Q)`` (n_freq,)."""
        f = np.asarray(frequencies_hz, dtype=float)
        q = signal.freqz(self.taps, [1.0], worN=f, fs=self.sample_rate)[1]
        h = signal.freqz(self.model_b, self.model_a, worN=f, fs=self.sample_rate)[1]
        return q / (1.0 - h * q)


class InverseModel:
    """``Z_T_hat Z_H_hat^-1`` in discrete time by the undelayed rule (Lee et al. 2004, 5.2).

    Args:
        hand: ``Z_H_hat`` (its mass matrix must be invertible with
            ``M_H + T B_H + T^2 K_H``).
        sample_rate: [Hz].
    """

    def __init__(self, hand: ImpedanceModel, sample_rate: float) -> None:
        self.T = 1.0 / float(sample_rate)
        self.hand = hand
        T = self.T
        lhs = hand.M + T * hand.B + T * T * hand.K
        if np.linalg.cond(lhs) > 1e10:
            raise ForceLoopError('hand model M_H + T B_H + T^2 K_H is singular: identify the hand '
                                 'with the grip on')
        self._lhs_inv = np.linalg.inv(lhs)
        self.y = np.zeros(2)
        self.v = np.zeros(2)

    def reset(self) -> None:
        """Zero state."""
        self.y = np.zeros(2)
        self.v = np.zeros(2)

    def update(self, e: np.ndarray, total: ImpedanceModel) -> np.ndarray:
        """One sample: ``F = (M_T s^2 + B_T s + K_T)(M_H s^2 + B_H s + K_H)^-1 e``."""
        h, T = self.hand, self.T
        v0, y0 = self.v, self.y
        a = self._lhs_inv @ (np.asarray(e, dtype=float) - h.B @ v0 - h.K @ (y0 + T * v0))
        v = v0 + T * a
        y = y0 + T * v
        self.v, self.y = v, y
        return total.M @ a + total.B @ v + total.K @ y

    def response(self, total: ImpedanceModel, frequencies_hz: np.ndarray) -> np.ndarray:
        """Frequency response: both models at ``s = (1 - z^-1) / T``, ``z = e^{jwT}``."""
        z = np.exp(2j * np.pi * np.asarray(frequencies_hz, dtype=float) * self.T)
        s = ((1 - 1 / z) / self.T)[:, None, None]
        zt = s**2 * total.M + s * total.B + total.K
        zh = s**2 * self.hand.M + s * self.hand.B + self.hand.K
        return zt @ np.linalg.inv(zh)


class IsotropicForceLaw:
    """``F_cmd = g(z) Z_T_hat(q) Z_H_hat^-1 (F_e - F_meas)`` (module docstring)."""

    def __init__(self, schedule: ModelSchedule, compensator: ScalarCompensator) -> None:
        self.schedule = schedule
        self.g = compensator
        self.inverse = InverseModel(schedule.hand, compensator.sample_rate)

    def reset(self) -> None:
        """Zero state."""
        self.g.reset()
        self.inverse.reset()

    def update(self, q: np.ndarray, f_env: np.ndarray, f_meas: np.ndarray) -> np.ndarray:
        """Commanded Cartesian force [N] of one sample."""
        e = self.g.update(np.asarray(f_env, dtype=float) - np.asarray(f_meas, dtype=float))
        return self.inverse.update(e, self.schedule.total_at(q))

    def response(self, q: np.ndarray, frequencies_hz: np.ndarray) -> np.ndarray:
        """``G(e^{jwT})`` at pose ``q`` (n_freq, 2, 2)."""
        inv = self.inverse.response(self.schedule.total_at(q), frequencies_hz)
        return self.g.response(frequencies_hz)[:, None, None] * inv


class SisoForceLaw:
    """``F_cmd,i = K_i g0(z) e_i``: one scalar loop per Cartesian axis (module docstring).

    Args:
        gains: ``[K_x, K_y]`` (> 0).
        compensator: ``g0`` with unit gain (its lag and low-pass stages are shared).
    """

    def __init__(self, gains: Sequence[float], compensator: ScalarCompensator) -> None:
        k = np.asarray(gains, dtype=float).reshape(-1)
        if k.shape != (2,) or not np.all(np.isfinite(k)) or np.any(k <= 0):
            raise ForceLoopError(f'siso_gains must be two gains > 0 [K_x, K_y], got {gains!r}')
        self.gains = k
        self.g = compensator

    def reset(self) -> None:
        """Zero state."""
        self.g.reset()

    def update(self, q: np.ndarray, f_env: np.ndarray, f_meas: np.ndarray) -> np.ndarray:
        """Commanded Cartesian force [N] of one sample."""
        del q
        e = np.asarray(f_env, dtype=float) - np.asarray(f_meas, dtype=float)
        return self.gains * self.g.update(e) / self.g.gain

    def response(self, q: np.ndarray, frequencies_hz: np.ndarray) -> np.ndarray:
        """``G(e^{jwT})`` (n_freq, 2, 2), diagonal."""
        del q
        g = self.g.response(frequencies_hz) / self.g.gain
        return g[:, None, None] * np.diag(self.gains)[None]


# Variants of the impedance controller served by this module.
FORCE_LOOP_VARIANTS = ('isotropic_force', 'siso_force')


def _schedule(params) -> ModelSchedule:
    if not params.isotropic_model_file:
        raise ForceLoopError('isotropic_force needs isotropic_model_file (the identified '
                             'models: haptic_experiment isotropic identify)')
    return load_models(params.isotropic_model_file)


def build_force_loop(params) -> IsotropicForceLaw | SisoForceLaw:
    """The force-loop law an :class:`~haptic_controllers.impedance.ImpedanceParams` describes.

    Fields used: ``variant``, ``sample_rate``, ``isotropic_model_file`` (``isotropic_force``),
    ``force_loop_gain``, ``force_loop_lag_zero_hz``, ``force_loop_lag_pole_hz``,
    ``force_loop_lowpass_hz`` with ``force_loop_lowpass_order`` stages (0 Hz = none),
    ``force_loop_notch_hz``, ``force_loop_notch_q``, ``force_loop_notch_depth`` (one per notch
    stage), ``force_loop_sections`` (four values per second-order stage: zero [Hz], zero
    damping, pole [Hz], pole damping), ``force_loop_imc_q`` with ``force_loop_imc_model_b``
    and ``force_loop_imc_model_a`` (``isotropic_force``: when set, ``g`` is the
    :class:`InternalModelCompensator`; the gain, lag, low-pass, notch and section stages are then
    not used), and
    ``siso_gains`` (``siso_force``).

    Raises:
        ForceLoopError: for an invalid parameter or model file.
    """
    order = int(params.force_loop_lowpass_order)
    if order != params.force_loop_lowpass_order or not 0 <= order <= 4:
        raise ForceLoopError(f'force_loop_lowpass_order must be an integer in [0, 4], got '
                             f'{params.force_loop_lowpass_order}')
    f_lp = float(params.force_loop_lowpass_hz)
    lowpass = [f_lp] * order if f_lp > 0 else []
    gain = float(params.force_loop_gain) if params.variant == 'isotropic_force' else 1.0
    notch = [tuple(getattr(params, f'force_loop_notch_{k}', ()) or ()) for k in
             ('hz', 'q', 'depth')]
    if not len(notch[0]) == len(notch[1]) == len(notch[2]):
        raise ForceLoopError(
            'force_loop_notch_hz, force_loop_notch_q and force_loop_notch_depth need one value '
            f'per notch, got {len(notch[0])}, {len(notch[1])} and {len(notch[2])}')
    flat = tuple(getattr(params, 'force_loop_sections', ()) or ())
    if len(flat) % 4:
        raise ForceLoopError('force_loop_sections needs four values per section (zero [Hz], zero '
                             f'damping, pole [Hz], pole damping), got {len(flat)} values')
    sections = [tuple(flat[i:i + 4]) for i in range(0, len(flat), 4)]
    imc = tuple(getattr(params, 'force_loop_imc_q', ()) or ())
    if imc and params.variant != 'isotropic_force':
        raise ForceLoopError('force_loop_imc_q (the internal-model g) needs the plant inverted: '
                             f'it applies to isotropic_force only, not {params.variant}')
    if imc:
        g = InternalModelCompensator(imc, tuple(params.force_loop_imc_model_b or ()),
                                     tuple(params.force_loop_imc_model_a or ()),
                                     float(params.sample_rate))
        return IsotropicForceLaw(_schedule(params), g)
    g = ScalarCompensator(gain, float(params.force_loop_lag_zero_hz),
                          float(params.force_loop_lag_pole_hz), lowpass,
                          float(params.sample_rate), notches=list(zip(*notch, strict=True)),
                          sections=sections)
    if params.variant == 'isotropic_force':
        return IsotropicForceLaw(_schedule(params), g)
    if params.variant == 'siso_force':
        return SisoForceLaw(params.siso_gains, g)
    raise ForceLoopError(f'{params.variant!r} is not a force-loop variant {FORCE_LOOP_VARIANTS}')
