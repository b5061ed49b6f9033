"""Impedance control laws of the haptic workstation (ROS-free core of ``impedance_node``).

One controller, seven variants (parameter ``variant``), all giving joint torques for the planar
2-link arm of Wen's thesis from its joint state and the virtual environment (VE):

- ``open_loop``: ``tau = J^T F_e`` (thesis eq 3.9). The hand feels ``Z_d + Z_h`` (Bouri 2024).
- ``model_feedforward``: ``tau = J^T F_e + I(q) qdd_hat + N(q, qd) + tau_f(qd)`` with the filtered
  acceleration estimate ``qdd_hat`` and viscous/Coulomb friction estimates ``tau_f``; the hand
  feels ``Z_d + Z_h - Z_h_hat`` (Bouri 2024, open-loop impedance control with model feed-forward).
- ``force_feedback``: ``tau = J^T (F_e + K_F (F_e - F_meas))`` (Carignan & Cleary 2000, in Bouri
2024),
  optionally plus the model feed-forward above; the hand feels ``Z_d + (I + K_F)^-1 Z_h``.
- ``model_based``: computed torque with the VE's M, B, K (thesis ch. 3.3, eqs 3.19, 3.20, 3.11 in
  the corrected form of docs/architecture.md): ``xdd_d = M^-1 (F_hand - B xd - K (x - x0))``
  (given by
  the VE as its desired acceleration), ``qdd_d = J^-1 (xdd_d - Jdot qd)``,
  ``tau = I(q) qdd_d + N(q, qd) - J^T F_hand`` (+ friction estimate), ``F_hand = -F_meas``.
- ``positive_feedback``: inertia reduction of the inertia-reduction paper, either by positive
feedback of the
  estimated tool acceleration, ``tau = J^T (F_e + m_c xdd_hat)`` (``Z_c = m_c s^2``, stable only
  for ``m_c < m_m + m_h``), or by its feed-forward alternative with the force-sensor gain ``K_f``
  and the environment scaled by ``1 + K_f``: ``tau = J^T ((1 + K_f) F_e + K_f F_hand)``.
- ``isotropic_force`` / ``siso_force``: force loops from ``F_e - F_meas`` to the commanded force,
  ``tau = J^T F_cmd``: the MIMO inverse-model loop ``G = g(z) Z_T_hat Z_H_hat^-1`` of Lee et al.
  2004 and a diagonal SISO baseline (:mod:`haptic_controllers.isotropic`).

Forces follow the project's convention: ``F_e`` (``/virtual_env/wrench``) and ``F_meas``
(``/force_sensor/wrench``) are forces the device applies to the operator's hand, in base_link;
the hand's force on the tool is ``F_hand = -F_meas``. The arm obeys
``I(q) qdd + N(q, qd) = tau + J^T F_hand`` (``haptic_device_sim.arm.ArmModel``).

Stability limit of the positive feedback (the inertia-reduction paper: ``m_c < m_m + m_h``): for
the 2-link arm the
device mass ``m_m`` is the tool's Cartesian inertia ``Lambda(q) = (J I^-1 J^T)^-1``, a 2x2 matrix.
Feeding back ``m_c xdd`` (isotropic) leaves ``Lambda(q) + m_h 1 - m_c 1`` as the mass of the
coupled device and hand, which must stay positive definite in every direction:
``m_c < lambda_min(Lambda(q)) + m_h``. ``Lambda`` depends on ``theta2`` only (``theta1`` rotates
it), so the workspace-wide limit is ``min over theta2 of lambda_min(Lambda) + m_h``, evaluated
once on a grid of ``theta2``; the controller refuses ``m_c`` at or above it.

Usage::

    ctrl = ImpedanceController(ImpedanceParams(variant='force_feedback', K_F=2.0))
    out = ctrl.update(ImpedanceInputs(q=q, dq=dq, f_env=f_e, f_meas=f_meas))
    out.torque, out.terms['force_feedback'], out.saturation
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from haptic_common.filters import ButterworthLowPass, FilterConfigError
from haptic_common.linalg import smallest_singular_value
from haptic_controllers.estimators import (
    EstimatorError,
    FilteredDerivative,
    HapticControllerError,
)
from haptic_controllers.isotropic import FORCE_LOOP_VARIANTS, ForceLoopError, build_force_loop
from haptic_controllers.lapack import damped_inverse
from haptic_device_sim.arm import ArmModel, urdf_torque_limits

__all__ = [
    'VARIANTS',
    'INERTIA_REDUCTION_MODES',
    'ImpedanceError',
    'ImpedanceParams',
    'ImpedanceInputs',
    'ImpedanceOutput',
    'ImpedanceController',
    'inertia_reduction_limit',
    'required_inputs',
]

VARIANTS = ('open_loop', 'model_feedforward', 'force_feedback', 'model_based', 'positive_feedback',
            *FORCE_LOOP_VARIANTS)
INERTIA_REDUCTION_MODES = ('feedback', 'feedforward')

# Inputs of one sample, by name: joint state, VE force, measured force, VE state.
JOINT_STATES = 'joint_states'
VE_WRENCH = 've_wrench'
SENSOR_WRENCH = 'sensor_wrench'
VE_STATE = 've_state'

# Grid of theta2 in (0, pi) on which the workspace-wide inertia-reduction limit is bracketed,
# then refined by a bounded scalar minimisation [samples].
LIMIT_GRID_POINTS = 181
# Distance from the singular theta2 = 0, pi skipped by that grid [rad].
LIMIT_GRID_SINGULAR_MARGIN = 1e-3
# Condition names published in ControllerState.
CONDITION_WORKSPACE = 'm_c < m_m + m_h (workspace)'
CONDITION_HERE = 'm_c < m_m(q) + m_h (here)'


class ImpedanceError(HapticControllerError):
    """An impedance-control parameter or input is invalid; the message says what is allowed."""


def _pair(value, name: str, nonnegative: bool = True) -> np.ndarray:
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.size == 1:
        a = np.repeat(a, 2)
    if a.shape != (2,) or not np.isfinite(a).all():
        raise ImpedanceError(f'{name} must be a finite scalar or [joint1, joint2], got {value}')
    if nonnegative and np.any(a < 0.0):
        raise ImpedanceError(f'{name} must be >= 0 per joint, got {a.tolist()}')
    return a


# The list-valued stages of the force loops' compensator g: notches (one value per notch
# each), second-order stages (four values per stage), the internal-model g's taps and model.
NOTCH_FIELDS = ('force_loop_notch_hz', 'force_loop_notch_q', 'force_loop_notch_depth',
                'force_loop_sections', 'force_loop_imc_q', 'force_loop_imc_model_b',
                'force_loop_imc_model_a')


def _values(value, name: str) -> tuple[float, ...]:
    """A list of finite numbers as a tuple (None or empty: none)."""
    if value is None:
        return ()
    a = np.asarray(value, dtype=float).reshape(-1)
    if not np.isfinite(a).all():
        raise ImpedanceError(f'{name} must hold finite numbers, got {value}')
    return tuple(float(v) for v in a)


@dataclass
class ImpedanceParams:
    """Parameters of :class:`ImpedanceController` (names as in the sources).

    Attributes:
        variant: one of :data:`VARIANTS`.
        sample_rate: loop rate [Hz]; designs the acceleration filters.
        K_F: force-feedback gain (>= 0), ``force_feedback``.
        force_feedback_feedforward: add the model feed-forward to ``force_feedback``.
        inertia_compensation: fraction (0..1) of ``I(q) qdd_hat`` fed forward. The default 0.5
            is what the 20 Hz acceleration estimate supports on the simulated rig: its lag makes
            the fed-forward inertia a negative damping (about -9 Ns/m at 0.5), and at 0.9 and
            above the rendering breaks down (test/test_graph_impedance.py).
        viscous_friction: viscous friction estimate per joint [N m s/rad].
        coulomb_friction: Coulomb friction estimate per joint [N m].
        coulomb_velocity: velocity scale of the smoothed sign ``tanh(qd / v)`` [rad/s].
        acceleration_cutoff_hz: Butterworth cut-off of the acceleration estimate [Hz].
        acceleration_filter_order: order of that filter.
        desired_acceleration_cutoff_hz: low-pass of the VE's desired acceleration in
            ``model_based`` [Hz]; 0 leaves it unfiltered.
        inertia_reduction: ``feedback`` (``Z_c = m_c s^2``) or ``feedforward`` (``K_f``).
        m_c: compensated mass of the positive feedback [kg], below the stability limit.
        m_h: hand mass assumed in the stability limit [kg] (0: hand may let go).
        K_f: force-sensor gain of the feed-forward inertia reduction (>= 0).
        scale_environment: scale the environment by ``1 + K_f`` (the inertia-reduction paper, Fig
        7).
        torque_limits: motor torque limits [N m] for the saturation prediction.
        singularity_sigma_min: smallest singular value of J below which J^-1 is damped [m].
        singularity_damping: damping of the pseudo-inverse at the singularity [m].
        isotropic_model_file, force_loop_gain, force_loop_lag_zero_hz, force_loop_lag_pole_hz,
            force_loop_lowpass_hz, force_loop_lowpass_order, siso_gains: the force loops
            ``isotropic_force`` and ``siso_force`` (Lee et al. 2004;
            :func:`haptic_controllers.isotropic.build_force_loop`).
        force_loop_notch_hz, force_loop_notch_q, force_loop_notch_depth: the notch stages of
            the force loops' ``g`` (Lee et al. 2004, 5.3), one value per notch: frequency [Hz],
            Q (-3 dB width of a full notch = f / Q) and depth (``|g|`` at the notch, 0 = full;
            the paper's 0.3 with Q = 0.5); None or empty = none.
        force_loop_sections: second-order stages of ``g`` of unit DC gain, four values each:
            zero [Hz], zero damping, pole [Hz], pole damping
            (:func:`haptic_controllers.isotropic.second_order_section`); None or empty = none.
        force_loop_imc_q, force_loop_imc_model_b, force_loop_imc_model_a: ``isotropic_force``
            only: ``g = Q / (1 - H Q)`` with ``Q`` these FIR taps and ``H`` this model of the
            common lags (:class:`haptic_controllers.isotropic.InternalModelCompensator`),
            replacing the gain, lag, low-pass, notch and section stages; None or empty = none.
    """

    variant: str = 'open_loop'
    sample_rate: float = 1000.0
    K_F: float = 0.0
    force_feedback_feedforward: bool = False
    inertia_compensation: float = 0.5
    viscous_friction: np.ndarray = field(default_factory=lambda: np.zeros(2))
    coulomb_friction: np.ndarray = field(default_factory=lambda: np.zeros(2))
    coulomb_velocity: float = 0.01
    acceleration_cutoff_hz: float = 20.0
    acceleration_filter_order: int = 2
    desired_acceleration_cutoff_hz: float = 0.0
    inertia_reduction: str = 'feedback'
    m_c: float = 0.0
    m_h: float = 0.0
    K_f: float = 0.0
    scale_environment: bool = True
    torque_limits: np.ndarray = field(default_factory=lambda: np.array(urdf_torque_limits()))
    singularity_sigma_min: float = 0.01
    singularity_damping: float = 0.01
    isotropic_model_file: str = ''
    force_loop_gain: float = 1.0
    force_loop_lag_zero_hz: float = 0.0
    force_loop_lag_pole_hz: float = 0.0
    force_loop_lowpass_hz: float = 0.0
    force_loop_lowpass_order: int = 1
    siso_gains: np.ndarray = field(default_factory=lambda: np.ones(2))
    force_loop_notch_hz: tuple[float, ...] | None = None
    force_loop_notch_q: tuple[float, ...] | None = None
    force_loop_notch_depth: tuple[float, ...] | None = None
    force_loop_sections: tuple[float, ...] | None = None
    force_loop_imc_q: tuple[float, ...] | None = None
    force_loop_imc_model_b: tuple[float, ...] | None = None
    force_loop_imc_model_a: tuple[float, ...] | None = None

    def replace(self, **changes) -> ImpedanceParams:
        """Copy with some fields changed (not validated; see ImpedanceController.check)."""
        return dataclasses.replace(self, **changes)


@dataclass
class ImpedanceInputs:
    """Inputs of one sample (arrays of shape (2,)).

    Attributes:
        q: joint angles [rad].
        dq: joint velocities [rad/s].
        f_env: force the VE wants displayed to the hand, base_link [N] (``/virtual_env/wrench``).
        f_meas: measured force of the device on the hand, base_link [N] (``/force_sensor/wrench``).
        xdd_desired: VE's desired tool acceleration, base_link [m/s^2] (``/virtual_env/state``).
        grip: the grip switch (a handle switch or dead-man): False = no hand on the handle. The
            force loops (``force_feedback``, ``isotropic_force``, ``siso_force``) then command
            zero force and restart their states: with no hand the measured force stays zero
            whatever the command, and a loop on it drives the tool away. None (the default):
            the controller's switch state (:meth:`ImpedanceController.set_grip`, gripped
            until told otherwise).
    """

    q: np.ndarray
    dq: np.ndarray
    f_env: np.ndarray | None = None
    f_meas: np.ndarray | None = None
    xdd_desired: np.ndarray | None = None
    grip: bool | None = None


@dataclass
class ImpedanceOutput:
    """Result of one sample.

    Attributes:
        torque: joint torque command [N m], the sum of ``terms``.
        terms: named torque terms [N m] (e.g. environment, inertia, coriolis, friction).
        force_command: Cartesian force the torque amounts to at the tool, base_link [N].
        saturation: per joint, True when ``|torque|`` exceeds the torque limit.
        sigma_min: smallest singular value of J [m].
        singularity_guard: True when the damped inverse of J was active.
        acceleration_estimate: filtered joint acceleration estimate [rad/s^2].
        conditions: stability conditions evaluated for the current parameters.
    """

    torque: np.ndarray
    terms: dict[str, np.ndarray]
    force_command: np.ndarray
    saturation: np.ndarray
    sigma_min: float
    singularity_guard: bool
    acceleration_estimate: np.ndarray
    conditions: dict[str, bool]


def required_inputs(params: ImpedanceParams) -> tuple[str, ...]:
    """Names of the inputs a variant needs at every sample (for the exact-time sync)."""
    v = params.variant
    if v in ('open_loop', 'model_feedforward'):
        return (JOINT_STATES, VE_WRENCH)
    if v == 'force_feedback' or v in FORCE_LOOP_VARIANTS:
        return (JOINT_STATES, VE_WRENCH, SENSOR_WRENCH)
    if v == 'model_based':
        return (JOINT_STATES, VE_STATE, SENSOR_WRENCH)
    if v == 'positive_feedback':
        if params.inertia_reduction == 'feedforward':
            return (JOINT_STATES, VE_WRENCH, SENSOR_WRENCH)
        return (JOINT_STATES, VE_WRENCH)
    raise ImpedanceError(f'unknown variant {v!r}; allowed: {", ".join(VARIANTS)}')


def cartesian_mass_min(arm: ArmModel, q: np.ndarray) -> float:
    """Smallest eigenvalue of the tool's Cartesian inertia ``Lambda(q)`` [kg] (inf if singular)."""
    try:
        return float(np.linalg.eigvalsh(arm.cartesian_inertia(np.asarray(q, dtype=float)))[0])
    except Exception:  # noqa: BLE001 - ArmModelError or LinAlgError at the singularity
        return float('inf')


def inertia_reduction_limit(arm: ArmModel, m_h: float = 0.0) -> float:
    """Workspace-wide stability limit ``m_m + m_h`` [kg] of the positive feedback.

    From the inertia-reduction paper.

    ``m_m = min over theta2 of lambda_min(Lambda(theta2))``, the smallest mass the tool presents
    in any direction anywhere in the workspace. ``Lambda(-theta2)`` is a mirror image of
    ``Lambda(theta2)``, so ``theta2`` spans (0, pi), less :data:`LIMIT_GRID_SINGULAR_MARGIN` at
    the singular ends: bracketed on a grid, refined by ``scipy.optimize.minimize_scalar``.

    Args:
        arm: the arm model.
        m_h: hand mass coupled to the tool [kg].
    """
    lo, hi = LIMIT_GRID_SINGULAR_MARGIN, np.pi - LIMIT_GRID_SINGULAR_MARGIN
    grid = np.linspace(lo, hi, LIMIT_GRID_POINTS)
    values = [cartesian_mass_min(arm, np.array([0.0, q2])) for q2 in grid]
    i = int(np.argmin(values))
    step = grid[1] - grid[0]
    res = optimize.minimize_scalar(
        lambda q2: cartesian_mass_min(arm, np.array([0.0, q2])),
        bounds=(max(lo, grid[i] - step), min(hi, grid[i] + step)),
        method='bounded',
        options={'xatol': 1e-9},
    )
    return min(values[i], float(res.fun)) + float(m_h)


class ImpedanceController:
    """Impedance control laws of Bouri 2024, Wen (ch. 3.3) and the inertia-reduction paper.

    See the module docstring.

    Args:
        params: the parameters (validated; :class:`ImpedanceError` if invalid).
        arm: the arm model; the shipped URDF when None.
    """

    def __init__(self, params: ImpedanceParams | None = None, arm: ArmModel | None = None) -> None:
        self.arm = arm if arm is not None else ArmModel()
        self._m_m = inertia_reduction_limit(self.arm, 0.0)
        self.params = ImpedanceParams()
        self._acc: FilteredDerivative | None = None
        self._xdd_filter: ButterworthLowPass | None = None
        self.grip = True  # the grip switch's last state (set_grip)
        self.set_params(params if params is not None else ImpedanceParams())

    def set_grip(self, grip: bool) -> None:
        """The grip switch's state, used by every later sample whose inputs give no ``grip``."""
        self.grip = bool(grip)

    @property
    def device_mass_min(self) -> float:
        """``m_m``: smallest Cartesian mass of the tool over the workspace [kg]."""
        return self._m_m

    def stability_limit(self, m_h: float | None = None) -> float:
        """Largest (excluded) ``m_c`` of the positive feedback, ``m_m + m_h`` [kg]."""
        return self._m_m + float(self.params.m_h if m_h is None else m_h)

    def check(self, params: ImpedanceParams) -> ImpedanceParams:
        """Validate ``params``; returns a normalised copy or raises :class:`ImpedanceError`."""
        p = params.replace(
            viscous_friction=_pair(params.viscous_friction, 'viscous_friction'),
            siso_gains=_pair(params.siso_gains, 'siso_gains'),
            coulomb_friction=_pair(params.coulomb_friction, 'coulomb_friction'),
            torque_limits=_pair(params.torque_limits, 'torque_limits'),
            **{name: _values(getattr(params, name), name) for name in NOTCH_FIELDS},
        )
        if p.variant not in VARIANTS:
            raise ImpedanceError(f'variant {p.variant!r} unknown; allowed: {", ".join(VARIANTS)}')
        if p.inertia_reduction not in INERTIA_REDUCTION_MODES:
            raise ImpedanceError(
                f'inertia_reduction {p.inertia_reduction!r} unknown; allowed: '
                f'{", ".join(INERTIA_REDUCTION_MODES)}'
            )
        for name in ('K_F', 'K_f', 'm_h', 'm_c'):
            value = getattr(p, name)
            if not np.isfinite(value) or value < 0.0:
                raise ImpedanceError(f'{name} must be a finite number >= 0, got {value}')
        if not 0.0 <= p.inertia_compensation <= 1.0:
            raise ImpedanceError(
                f'inertia_compensation must lie in [0, 1], got {p.inertia_compensation}'
            )
        if not p.coulomb_velocity > 0.0:
            raise ImpedanceError(f'coulomb_velocity must be > 0 rad/s, got {p.coulomb_velocity}')
        if np.any(p.torque_limits <= 0.0):
            raise ImpedanceError(f'torque_limits must be > 0 N m, got {p.torque_limits.tolist()}')
        if not (p.singularity_sigma_min > 0.0 and p.singularity_damping > 0.0):
            raise ImpedanceError('singularity_sigma_min and singularity_damping must be > 0 m')
        limit = self._m_m + p.m_h
        if p.m_c >= limit:
            raise ImpedanceError(
                f'm_c = {p.m_c:g} kg is at or above the stability limit m_m + m_h = '
                f'{self._m_m:.4f} + {p.m_h:g} = {limit:.4f} kg (m_m: smallest eigenvalue of the '
                "tool's Cartesian inertia over the workspace; the inertia-reduction paper "
                'requires m_c < m_m + m_h)'
            )
        try:
            FilteredDerivative(
                p.sample_rate, p.acceleration_cutoff_hz, p.acceleration_filter_order
            )
            if p.desired_acceleration_cutoff_hz != 0.0:
                ButterworthLowPass(
                    p.acceleration_filter_order, p.desired_acceleration_cutoff_hz, p.sample_rate,
                    n_channels=None,
                )
        except (EstimatorError, FilterConfigError) as exc:
            raise ImpedanceError(f'acceleration filter: {exc}') from exc
        if p.variant in FORCE_LOOP_VARIANTS:
            try:
                build_force_loop(p)
            except ForceLoopError as exc:
                raise ImpedanceError(f'{p.variant}: {exc}') from exc
        return p

    def set_params(self, params: ImpedanceParams) -> None:
        """Apply validated parameters; a change of variant (or of a filter) resets the state."""
        p = self.check(params)
        old = self.params
        self.params = p
        filters_changed = (
            self._acc is None
            or (old.sample_rate, old.acceleration_cutoff_hz, old.acceleration_filter_order,
                old.desired_acceleration_cutoff_hz)
            != (p.sample_rate, p.acceleration_cutoff_hz, p.acceleration_filter_order,
                p.desired_acceleration_cutoff_hz)
        )
        if filters_changed:
            self._acc = FilteredDerivative(
                p.sample_rate, p.acceleration_cutoff_hz, p.acceleration_filter_order
            )
            self._xdd_filter = (
                ButterworthLowPass(
                    p.acceleration_filter_order, p.desired_acceleration_cutoff_hz, p.sample_rate,
                    n_channels=None,
                )
                if p.desired_acceleration_cutoff_hz > 0.0
                else None
            )
        if filters_changed or old.variant != p.variant or (
            old.inertia_reduction != p.inertia_reduction
        ):
            self.reset()
        self._force_loop = build_force_loop(p) if p.variant in FORCE_LOOP_VARIANTS else None

    def reset(self) -> None:
        """Forget the filter states (acceleration estimate, desired-acceleration low-pass)."""
        if self._acc is not None:
            self._acc.reset()
        if self._xdd_filter is not None:
            self._xdd_filter.reset()

    def friction_estimate(self, dq: np.ndarray) -> np.ndarray:
        """Friction torque estimate ``b_v qd + f_c tanh(qd / v_c)`` [N m] (joint-wise)."""
        p = self.params
        return p.viscous_friction * dq + p.coulomb_friction * np.tanh(dq / p.coulomb_velocity)

    def _model_feedforward_terms(
        self, q: np.ndarray, dq: np.ndarray, ddq_hat: np.ndarray
    ) -> dict[str, np.ndarray]:
        inertia = self.params.inertia_compensation * (self.arm.mass_matrix(q) @ ddq_hat)
        return {
            'inertia': inertia,
            'coriolis': self.arm.nonlinear_effects(q, dq),
            'friction': self.friction_estimate(dq),
        }

    @staticmethod
    def _need(value: np.ndarray | None, name: str, variant: str) -> np.ndarray:
        if value is None:
            raise ImpedanceError(f'variant {variant} needs the input {name}')
        a = np.asarray(value, dtype=float).reshape(-1)[:2]
        if a.shape != (2,):
            raise ImpedanceError(f'{name} must have 2 components (x, y), got {value}')
        return a

    def update(self, inputs: ImpedanceInputs, dt: float | None = None) -> ImpedanceOutput:
        """Compute the torque of one sample.

        Args:
            inputs: joint state and the inputs the variant needs (see :func:`required_inputs`).
            dt: sample period [s]; must be ``1 / sample_rate`` when given.

        Returns:
            The torque, its terms, the Cartesian force command, the saturation prediction.
        """
        p = self.params
        if dt is not None and abs(dt * p.sample_rate - 1.0) > 1e-6:
            raise ImpedanceError(
                f'dt = {dt} s does not match sample_rate = {p.sample_rate} Hz; set sample_rate'
            )
        q = np.asarray(inputs.q, dtype=float)
        dq = np.asarray(inputs.dq, dtype=float)
        arm = self.arm
        jac = arm.jacobian(q)
        sigma_min = smallest_singular_value(jac)
        ddq_hat = np.asarray(self._acc.update(dq), dtype=float)
        terms: dict[str, np.ndarray] = {}
        force_command: np.ndarray | None = None
        jinv = None
        guard = False
        conditions: dict[str, bool] = {}
        v = p.variant

        if v in ('open_loop', 'model_feedforward'):
            f_env = self._need(inputs.f_env, 'f_env', v)
            terms['environment'] = jac.T @ f_env
            if v == 'open_loop':
                force_command = f_env
            else:
                terms.update(self._model_feedforward_terms(q, dq, ddq_hat))
        elif not (self.grip if inputs.grip is None else inputs.grip) and (
                v == 'force_feedback' or v in FORCE_LOOP_VARIANTS):
            force_command = np.zeros(2)
            terms['force_loop'] = np.zeros(2)
            if self._force_loop is not None:
                self._force_loop.reset()
        elif v == 'force_feedback':
            f_env = self._need(inputs.f_env, 'f_env', v)
            f_meas = self._need(inputs.f_meas, 'f_meas', v)
            terms['environment'] = jac.T @ f_env
            terms['force_feedback'] = jac.T @ (p.K_F * (f_env - f_meas))
            if p.force_feedback_feedforward:
                terms.update(self._model_feedforward_terms(q, dq, ddq_hat))
            else:
                force_command = f_env + p.K_F * (f_env - f_meas)
        elif v in FORCE_LOOP_VARIANTS:
            force_command = self._force_loop.update(q, self._need(inputs.f_env, 'f_env', v),
                                                    self._need(inputs.f_meas, 'f_meas', v))
            terms['force_loop'] = jac.T @ force_command
        elif v == 'model_based':
            xdd_d = self._need(inputs.xdd_desired, 'xdd_desired', v)
            f_hand = -self._need(inputs.f_meas, 'f_meas', v)
            if self._xdd_filter is not None:
                xdd_d = np.asarray(self._xdd_filter.update(xdd_d), dtype=float)
            jinv, guard = damped_inverse(
                jac, p.singularity_sigma_min, p.singularity_damping, sigma_min
            )
            ddq_d = jinv @ (xdd_d - arm.jacobian_dot_times_qdot(q, dq))
            terms['inertia'] = arm.mass_matrix(q) @ ddq_d
            terms['coriolis'] = arm.nonlinear_effects(q, dq)
            terms['hand_force'] = -jac.T @ f_hand
            terms['friction'] = self.friction_estimate(dq)
        else:  # positive_feedback
            f_env = self._need(inputs.f_env, 'f_env', v)
            terms['environment'] = jac.T @ f_env
            if p.inertia_reduction == 'feedback':
                xdd_hat = jac @ ddq_hat + arm.jacobian_dot_times_qdot(q, dq)
                terms['inertia_reduction'] = jac.T @ (p.m_c * xdd_hat)
                force_command = f_env + p.m_c * xdd_hat
                conditions[CONDITION_WORKSPACE] = p.m_c < self._m_m + p.m_h
                conditions[CONDITION_HERE] = p.m_c < cartesian_mass_min(arm, q) + p.m_h
            else:
                f_meas = self._need(inputs.f_meas, 'f_meas', v)
                scale = p.K_f if p.scale_environment else 0.0
                terms['environment_scaling'] = jac.T @ (scale * f_env)
                terms['force_feedforward'] = jac.T @ (-p.K_f * f_meas)
                force_command = (1.0 + scale) * f_env - p.K_f * f_meas

        # the terms' sum, in their order (as np.sum over axis 0 adds them, without its overhead)
        values = iter(terms.values())
        torque = np.array(next(values), dtype=float)
        for term in values:
            torque += term
        if force_command is None:
            if jinv is None:  # (model_based has it already: the same arguments)
                jinv, guard = damped_inverse(
                    jac, p.singularity_sigma_min, p.singularity_damping, sigma_min
                )
            force_command = jinv.T @ torque
        return ImpedanceOutput(
            torque=torque,
            terms=terms,
            force_command=np.asarray(force_command, dtype=float),
            saturation=np.abs(torque) > p.torque_limits,
            sigma_min=sigma_min,
            singularity_guard=bool(guard),
            acceleration_estimate=ddq_hat,
            conditions=conditions,
        )
