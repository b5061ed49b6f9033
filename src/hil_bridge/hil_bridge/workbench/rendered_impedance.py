"""Rendered impedance of the model-based law from its linear model (ROS-free).

The model-based law (Wen, thesis, eqs 3.11, 3.17-3.20, errata form) asks for the desired
acceleration ``xdd_d = M^-1 (F_hm - B xd - K (x - x0))`` of the virtual M-B-K object and commands
``tau = I(q) qdd_d + N - J^T F_hm`` (+ a friction estimate, in the project's law), where ``F_hm``
is the hand's force as the sensor gives it: filtered, ``F_hm = H F_h`` (the 2nd-order 20 Hz
Butterworth of the force sensor, thesis section 4.6). The arm, of Cartesian inertia
``Lambda(q) = (J I^-1 J^T)^-1``, feels the true hand force ``F_h`` and the residual joint friction
``d`` (the friction torque the law does not cancel, as a force at the tool)::

    Lambda xdd = Lambda xdd_d - F_hm + F_h + d

Multiplying by ``M Lambda^-1`` and writing ``Z_d = M s^2 + B s + K`` (the desired impedance)::

    [1 + (M Lambda^-1 - 1)(1 - H)] F_h = Z_d X - M Lambda^-1 d

so with the project's sign convention (``F = -F_h``, the force of the device on the hand) the
operator feels, per axis with the scalar ``Lambda`` of that axis,

    F = -Z_d X / D + (M / Lambda) d / D,      D = 1 + (M / Lambda - 1)(1 - H).

``D`` has no B in it: the filter's error ``H / D - 1`` is the same for every B and grows with
``M / Lambda``; for ``f << f_c``, ``1 - H ~ j sqrt(2) f / f_c`` (2nd-order Butterworth) and the
project's force error is ``|H / D - 1| ~ sqrt(2) (f / f_c) M / Lambda``. The residual friction
``d`` is amplified by ``M / Lambda`` and adds an error that does not depend on B, on a force that
grows with B: an error falling with B. The hand (``Z_h = m_h s^2 + b_h s + k_h`` towards its
voluntary position ``X_v``, outside the sensor) sets the motion: ``X = (b_h s + k_h) X_v /
(Z_r + Z_h)`` with ``Z_r = F / (-X)`` the rendered impedance.

Functions: frequency responses (:func:`filter_response`, :func:`desired_impedance`,
:func:`rendered_impedance`, :func:`filter_error`, :func:`coulomb_damping`,
:func:`tool_motion`), the time-domain prediction of the rendered force from a recorded motion
(:func:`predict_force`) and the complex amplitude of a recorded sinusoid (:func:`fundamental`).
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from hil_bridge.workbench.errors import WorkbenchError

__all__ = [
    'RenderedImpedanceError',
    'coulomb_damping',
    'desired_impedance',
    'filter_error',
    'filter_response',
    'fundamental',
    'model_factor',
    'predict_force',
    'rendered_impedance',
    'tool_motion',
]


class RenderedImpedanceError(WorkbenchError):
    """Bad input to the linear model; the message says what is allowed."""


def _positive(value: float, name: str) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise RenderedImpedanceError(f'{name} must be a finite number > 0, got {value}')
    return value


def _butter(cutoff_hz: float, sample_rate: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    if order == 0 or cutoff_hz == 0.0:
        return np.array([1.0]), np.array([1.0])
    rate = _positive(sample_rate, 'sample_rate')
    cutoff = _positive(cutoff_hz, 'cutoff_hz')
    if cutoff >= 0.5 * rate:
        raise RenderedImpedanceError(
            f'cutoff_hz = {cutoff} must be below Nyquist ({0.5 * rate} Hz); 0 = no filter')
    if int(order) != order or order < 0:
        raise RenderedImpedanceError(f'order must be an integer >= 0, got {order}')
    return signal.butter(int(order), cutoff / (0.5 * rate))


def filter_response(f_hz, cutoff_hz: float, sample_rate: float, order: int = 2) -> np.ndarray:
    """``H(e^{j 2 pi f T})`` of the discrete Butterworth low-pass the force sensor runs.

    ``cutoff_hz = 0`` or ``order = 0``: no filter (``H = 1``).
    """
    b, a = _butter(cutoff_hz, sample_rate, order)
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    if order == 0 or cutoff_hz == 0.0:
        return np.ones(f.shape, dtype=complex)
    _, h = signal.freqz(b, a, worN=2.0 * np.pi * f / float(sample_rate))
    return h


def desired_impedance(f_hz, M: float, B: float, K: float) -> np.ndarray:
    """``Z_d(j w) = K + j w B - M w^2`` [N/m], the VE of thesis eq 3.10 (``F_h = Z_d X``)."""
    w = 2.0 * np.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))
    return K + 1j * w * B - M * w**2


def model_factor(M: float, Lambda: float, H) -> np.ndarray:
    """``D = 1 + (M / Lambda - 1)(1 - H)`` of the model-based law with a filtered force."""
    ratio = float(M) / _positive(Lambda, 'Lambda')
    return 1.0 + (ratio - 1.0) * (1.0 - np.asarray(H, dtype=complex))


def coulomb_damping(coulomb_force: float, velocity_amplitude: float) -> float:
    """Equivalent viscous damping of a Coulomb force on a sinusoid (describing function).

    ``4 F_c / (pi V)`` [Ns/m]: the damping that dissipates the same energy per cycle as the
    constant force ``F_c`` on a motion of velocity amplitude ``V``.
    """
    v = _positive(velocity_amplitude, 'velocity_amplitude')
    return 4.0 * float(coulomb_force) / (np.pi * v)


def rendered_impedance(f_hz, M: float, B: float, K: float, Lambda: float, cutoff_hz: float,
                       sample_rate: float, order: int = 2, friction_damping: float = 0.0,
                       desired_cutoff_hz: float = 0.0, desired_order: int = 2) -> np.ndarray:
    """Impedance ``Z_r = F_h / X`` the model-based law renders, per axis (module docstring).

    ``Z_r = (Z_d + (M / Lambda) b_f j w) / D``: ``friction_damping`` ``b_f`` [Ns/m] is the
    uncompensated friction at the tool as a damping (viscous plus :func:`coulomb_damping`), 0 for
    the project's law, which cancels the rig's friction. With the desired acceleration low-passed
    by ``G`` (``desired_cutoff_hz`` > 0, Butterworth of ``desired_order``), ``Z_r = (M s^2 +
    G (B s + K) + (M / Lambda) b_f s) / (G H + (M / Lambda)(1 - H))``; ``G = 1`` gives the former.
    """
    w = 2.0 * np.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))
    h = filter_response(f_hz, cutoff_hz, sample_rate, order)
    g = (filter_response(f_hz, desired_cutoff_hz, sample_rate, desired_order)
         if desired_cutoff_hz else np.ones_like(h))
    ratio = float(M) / _positive(Lambda, 'Lambda')
    z = (-float(M) * w**2 + g * (float(K) + 1j * w * float(B))
         + ratio * float(friction_damping) * 1j * w)
    return z / (g * h + ratio * (1.0 - h))


def filter_error(f_hz, M: float, Lambda: float, cutoff_hz: float, sample_rate: float,
                 order: int = 2) -> np.ndarray:
    """The project's force error on a sinusoid from the filter alone, ``|H / D - 1|`` [-].

    The measured force is ``H F``, the theory ``Z_d X`` at the true motion; independent of B
    and K. For ``f << f_c`` it tends to ``sqrt(2) (f / f_c) M / Lambda`` (2nd order).
    """
    h = filter_response(f_hz, cutoff_hz, sample_rate, order)
    return np.abs(h / model_factor(M, Lambda, h) - 1.0)


def tool_motion(f_hz, z_rendered, m_h: float, b_h: float, k_h: float) -> np.ndarray:
    """Tool motion per unit voluntary hand motion, ``X / X_v = (b_h s + k_h) / (Z_r + Z_h)``.

    The hand ``Z_h = m_h s^2 + b_h s + k_h`` pulls the handle towards ``X_v`` and carries its own
    mass beyond the sensor; ``z_rendered`` is what :func:`rendered_impedance` returns.
    """
    w = 2.0 * np.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))
    z_h = k_h + 1j * w * b_h - m_h * w**2
    return (k_h + 1j * w * b_h) / (np.asarray(z_rendered, dtype=complex) + z_h)


def predict_force(x: np.ndarray, v: np.ndarray, a: np.ndarray, Lambda: np.ndarray, M: float,
                  B, K, cutoff_hz: float, sample_rate: float, order: int = 2,
                  disturbance: np.ndarray | None = None, x0: np.ndarray | None = None,
                  sensor_error: np.ndarray | None = None, desired_cutoff_hz: float = 0.0,
                  desired_order: int = 2) -> np.ndarray:
    """Force of the device on the hand the linear model predicts for a recorded motion [N].

    Solves, sample by sample, the law and the arm for the force ``F`` on the hand (project
    convention) at the recorded motion: ``F_meas = H F + e``, ``xdd_d = M^-1 (-F_meas - B v -
    K (x - x0))`` low-passed by ``G`` (``desired_cutoff_hz``, 0 = none), and
    ``Lambda a = Lambda G xdd_d + F_meas - F + d``; ``H`` and ``G`` causal discrete
    Butterworths started at steady state. With ``G = 1`` this is ``M Lambda^-1 F +
    (1 - M Lambda^-1)(H F + e) = -(M a + B v + K (x - x0)) + M Lambda^-1 d`` (module docstring).

    Args:
        x: tool position [m] (N x 2).
        v: tool velocity [m/s] (N x 2).
        a: tool acceleration [m/s^2] (N x 2).
        Lambda: the arm's Cartesian inertia per sample (N x 2 x 2) or one (2 x 2) [kg].
        M: the VE's mass [kg] (> 0).
        B: the VE's damping [Ns/m], a number or per axis.
        K: the VE's stiffness [N/m], a number or per axis.
        cutoff_hz: the force sensor's filter cut-off [Hz] (0: no filter).
        sample_rate: the loop's rate [Hz].
        order: the force filter's order (0: no filter).
        disturbance: residual friction force at the tool ``d`` (N x 2) [N], the force the rig's
            friction exerts on the arm less what the law cancels; None = 0.
        x0: rest position of the spring [m]; default ``x[0]``.
        sensor_error: what the measured force carries beyond ``H F`` (noise and quantization
            after the filter) ``e`` (N x 2) [N]; it enters the law like the force; None = 0.
        desired_cutoff_hz: low-pass ``G`` of the desired acceleration [Hz] (the controller's
            ``desired_acceleration_cutoff_hz``), 0 = none.
        desired_order: the order of ``G`` (the controller's ``acceleration_filter_order``).
    """
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    a = np.asarray(a, dtype=float)
    if x.ndim != 2 or x.shape[1] != 2 or v.shape != x.shape or a.shape != x.shape:
        raise RenderedImpedanceError('x, v, a must be arrays of shape (N, 2) [m, m/s, m/s^2]')
    n = len(x)
    lam = np.asarray(Lambda, dtype=float)
    if lam.shape == (2, 2):
        lam = np.broadcast_to(lam, (n, 2, 2))
    if lam.shape != (n, 2, 2):
        raise RenderedImpedanceError(f'Lambda must be (2, 2) or ({n}, 2, 2), got {lam.shape}')
    M = _positive(M, 'M')
    d = np.zeros_like(x) if disturbance is None else np.asarray(disturbance, dtype=float)
    e = np.zeros_like(x) if sensor_error is None else np.asarray(sensor_error, dtype=float)
    if d.shape != x.shape or e.shape != x.shape:
        raise RenderedImpedanceError('disturbance and sensor_error must have the shape of x')
    rest = x[0] if x0 is None else np.asarray(x0, dtype=float)
    zx = np.asarray(B, float) * v + np.asarray(K, float) * (x - rest)
    hb, ha = _butter(cutoff_hz, sample_rate, order)
    gb, ga = _butter(desired_cutoff_hz, sample_rate, desired_order if desired_cutoff_hz else 0)
    hb, ha, gb, ga = hb / ha[0], ha / ha[0], gb / ga[0], ga / ga[0]
    # The recursion's poles are the zeros of G H + r (1 - H), r = eigenvalues of M Lambda^-1: a
    # rendered impedance with a pole outside the unit circle cannot be computed causally from X.
    for r in np.linalg.eigvals(M * np.linalg.inv(lam[n // 2])).real:
        num = np.polyadd(np.polymul(gb, hb), r * np.polymul(ga, np.polysub(ha, hb)))
        if len(num) > 1 and np.max(np.abs(np.roots(num))) >= 1.0:
            raise RenderedImpedanceError(
                f'the rendered impedance has a pole outside the unit circle (M / Lambda = {r:.3g},'
                f' desired_cutoff_hz = {desired_cutoff_hz:g}): the force cannot be predicted '
                'causally from the motion; use rendered_impedance() at the drive frequency')
    # steady-state starts: F at the force of the first sample, xdd_d at the first acceleration
    f_first = -(M * a[0] + zx[0]) + M * np.linalg.solve(lam[0], d[0])
    zh = _steady_state(hb, ha, f_first)
    zg = _steady_state(gb, ga, a[0])
    eye = np.eye(2)
    out = np.empty_like(x)
    for k in range(n):
        lk = lam[k]
        sh = zh[0] if len(zh) else np.zeros(2)
        sg = zg[0] if len(zg) else np.zeros(2)
        g0 = gb[0]
        # [(g0 b0 / M) Lambda + (1 - b0)] F = -Lambda a - Lambda g0 (sH + e + Zx) / M
        #                                      + Lambda sG + sH + e + d
        lhs = (g0 * hb[0] / M) * lk + (1.0 - hb[0]) * eye
        rhs = (-lk @ a[k] - lk @ (g0 * (sh + e[k] + zx[k]) / M) + lk @ sg + sh + e[k] + d[k])
        f = np.linalg.solve(lhs, rhs)
        y_h = hb[0] * f + sh
        xdd = (-(y_h + e[k]) - zx[k]) / M
        y_g = g0 * xdd + sg
        _advance(zh, hb, ha, f, y_h)
        _advance(zg, gb, ga, xdd, y_g)
        out[k] = f
    return out


def _steady_state(b: np.ndarray, a: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Direct-form II transposed state (order x 2) of a filter at rest at the input ``u``."""
    if len(b) == 1:
        return np.zeros((0, 2))
    return signal.lfilter_zi(b, a)[:, None] * np.asarray(u, dtype=float)[None, :]


def _advance(z: np.ndarray, b: np.ndarray, a: np.ndarray, u: np.ndarray, y: np.ndarray) -> None:
    """One step of a direct-form II transposed state, input ``u``, output ``y`` (in place)."""
    nz = len(z)
    for i in range(nz):
        nxt = z[i + 1] if i + 1 < nz else 0.0
        z[i] = b[i + 1] * u - a[i + 1] * y + nxt


def fundamental(t: np.ndarray, y: np.ndarray, f_hz: float) -> np.ndarray:
    """Complex amplitude of the ``f_hz`` component of ``y`` (N or N x n), least squares.

    ``y ~ c + Re(A e^{j w t})``, fitted with an offset; ``A`` per column.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    w = 2.0 * np.pi * _positive(f_hz, 'f_hz')
    if len(t) < 4 or len(y) != len(t):
        raise RenderedImpedanceError('fundamental() needs at least 4 samples of t and y')
    design = np.column_stack([np.cos(w * t), -np.sin(w * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(design, y.reshape(len(t), -1), rcond=None)
    amp = coef[0] + 1j * coef[1]
    return amp if y.ndim > 1 else amp[0]
