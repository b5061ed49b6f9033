"""The virtual environment (VE) in both causalities, sample by sample (ROS-free).

Usage::

    ve = VirtualEnvironment(VirtualEnvParams(model='mbk', M=2.0, B=40.0, K=200.0))
    tool = ve.impedance(x_tool, xd_tool, dt)      # force to display for the tool's motion
    state = ve.admittance(f_hand, tool, dt)       # virtual object driven by the hand's force
    # or both at once: state = ve.update(x_tool, xd_tool, f_hand, dt)

Impedance causality: ``F_e(x_tool, xd_tool)``, the model's environment force (see
:mod:`virtual_env.models`), is what the device must apply to the hand. The inertial term of the
object is not part of it (it needs the tool's acceleration); model-based control renders it
through the desired acceleration ``x_dd_d = M^-1 (F_hand + F_e(x_tool, xd_tool))``, for the M-B-K
model ``M^-1 (F_hand - B xd - K (x - x0))`` (Wen's thesis, eq 3.19 with the errata).

Admittance causality: the virtual object ``M x_dd = F_hand + F_e(x, xd)`` is integrated from the
measured hand force held over each sample (zero-order hold): exactly (matrix exponential) for
M-B-K, with the sampled wall force held for the wall (a free mass between samples), with
sub-stepped RK4 for the non-linear two springs. :meth:`VirtualEnvironment.admittance` returns the
object's state at t_k+1, after the hand force of t_k has acted over [t_k, t_k+1): the reference
for the next period, as a discrete admittance's own virtual dynamics gives it (no extra sample
of delay).

The ``multisine`` model is no environment but a periodic force (``virtual_env.models.Multisine``)
injected as ``F_e``: identification's excitation under the ``open_loop`` controller and the
desired force of the isotropic-bandwidth runs (Lee et al. 2004, eq 9 and §3.1). Its sample count
starts at the first sample and restarts when a multisine parameter or the model changes.

Parameter changes (:meth:`VirtualEnvironment.set_params`) take effect at the next sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from haptic_common.linalg import all_finite
from virtual_env.models import MBK, Multisine, TwoSpring, Wall
from virtual_env.params import VirtualEnvError, VirtualEnvParams

__all__ = [
    'ToolSample',
    'VirtualEnvInputError',
    'VirtualEnvState',
    'VirtualEnvironment',
]

# RK4 sub-steps of the two-spring object are kept below this fraction of 1/omega [-].
RK4_OMEGA_H = 0.5
# Upper bound of RK4 sub-steps per sample.
MAX_SUBSTEPS = 1000


class VirtualEnvInputError(VirtualEnvError):
    """An input sample (position, velocity, force, period) is malformed or not finite."""


def _vec2(name: str, v: np.ndarray) -> tuple[np.ndarray, list[float]]:
    """The 2-vector ``v`` as a float array and as a list of its floats; checked finite."""
    a = np.asarray(v, dtype=float)
    if a.shape != (2,):
        raise VirtualEnvInputError(f'{name} must have shape (2,), got {a.shape}')
    values = a.tolist()
    if not all_finite(values):
        raise VirtualEnvInputError(f'{name} must be finite, got {values}')
    return a, values


def _period(dt: float) -> float:
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
        raise VirtualEnvInputError(f'the sample period dt must be a finite number > 0 s, got {dt}')
    return float(dt)


@dataclass(frozen=True)
class ToolSample:
    """Impedance output for the tool at one sample (base_link).

    Attributes:
        position: tool position [m].
        velocity: tool velocity [m/s].
        force: environment force to display to the hand [N].
        contact: True while the tool penetrates the wall (wall model only).
        penetration: penetration depth of the tool along the wall normal [m] (0 outside).
    """

    position: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    contact: bool
    penetration: float


@dataclass(frozen=True)
class VirtualEnvState:
    """Full VE output at one sample (base_link).

    Attributes:
        model: active model name.
        position: virtual object position at t_k+1 (``F_hand(t_k)`` held over the period) [m].
        velocity: virtual object velocity at t_k+1 [m/s].
        desired_acceleration: ``M^-1 (F_hand + F_e)`` at the tool's state [m/s^2].
        force: environment force at the tool's state [N].
        kinetic_energy: ``sum M v^2 / 2`` of the virtual object [J].
        potential_energy: energy in the VE's springs at the object's position [J].
        contact: True while the tool penetrates the wall.
        penetration: tool penetration depth [m].
    """

    model: str
    position: np.ndarray
    velocity: np.ndarray
    desired_acceleration: np.ndarray
    force: np.ndarray
    kinetic_energy: float
    potential_energy: float
    contact: bool
    penetration: float


class VirtualEnvironment:
    """M-B-K, two-spring and wall environments for impedance and admittance causality.

    Args:
        params: validated parameters; defaults when None.
    """

    def __init__(self, params: VirtualEnvParams | None = None) -> None:
        self._params = VirtualEnvParams() if params is None else params
        # times the virtual object's integration left the finite numbers and was restarted
        self.object_restarts = 0
        self.reset()

    # -- configuration -------------------------------------------------------------------------

    @property
    def params(self) -> VirtualEnvParams:
        """The active parameters."""
        return self._params

    @property
    def start_point(self) -> np.ndarray | None:
        """x0 / start point in use [m]; None before the first sample when ``x0`` is automatic."""
        return None if self._start is None else self._start.copy()

    def reset(self) -> None:
        """Forget the start point, the virtual object's state and the wall's history."""
        self._start: np.ndarray | None = (
            None if self._params.x0 is None else np.array(self._params.x0)
        )
        self._object_x: np.ndarray | None = None
        self._object_v: np.ndarray | None = None
        self._tool_d_prev: float | None = None
        self._object_d_prev: float | None = None
        self._tool_v_prev = 0.0
        self._object_v_prev = 0.0
        self._model: MBK | TwoSpring | Wall | None = None
        self._wall: Wall | None = None
        self._multisine: Multisine | None = None
        self._multisine_k = 0

    def set_params(self, params: VirtualEnvParams) -> None:
        """Use ``params`` from the next sample on.

        The virtual object keeps its position and velocity. An explicit ``x0`` replaces the start
        point; going back to the automatic ``x0`` (None) takes the tool position at the next
        sample. A change of the wall's geometry restarts the wall damper's history.

        Raises:
            VirtualEnvError: if ``params`` is not a :class:`VirtualEnvParams`.
        """
        if not isinstance(params, VirtualEnvParams):
            raise VirtualEnvError(
                f'set_params needs VirtualEnvParams, got {type(params).__name__}')
        old = self._params
        self._params = params
        if params.x0 is not None:
            self._start = np.array(params.x0)
        elif old.x0 is not None:
            self._start = None
        if (params.wall_position, params.wall_normal) != (old.wall_position, old.wall_normal):
            self._tool_d_prev = None
            self._object_d_prev = None
            self._tool_v_prev = 0.0
            self._object_v_prev = 0.0
        self._model = None
        self._wall = None
        if params.multisine_signature() != old.multisine_signature():
            self._multisine, self._multisine_k = None, 0

    def _tool_wall(self) -> Wall:
        if self._wall is None:
            p = self._params
            self._wall = Wall(p.wall_position, p.wall_normal, p.wall_K, p.wall_B)
        return self._wall

    def _active_model(self) -> MBK | TwoSpring | Wall:
        if self._model is None:
            p = self._params
            a = p.as_arrays()
            if p.model == 'mbk':
                self._model = MBK(a['M'], a['B'], a['K'], self._start)
            elif p.model == 'multisine':
                # The virtual object of the admittance side: a free mass driven by the hand and
                # the multisine force.
                self._model = MBK(a['M'], np.zeros(2), np.zeros(2), self._start)
            elif p.model == 'two_spring':
                self._model = TwoSpring(p.spring_K, p.spring_rest_length, p.spring_angle_deg,
                                        self._start, a['B'])
            else:
                self._model = self._tool_wall()
        return self._model

    # -- samples -------------------------------------------------------------------------------

    def impedance(self, x: np.ndarray, xd: np.ndarray, dt: float) -> ToolSample:
        """Environment force for the tool's position ``x`` [m] and velocity ``xd`` [m/s].

        Call once per sample (the wall's damper keeps the tool's previous penetration).

        Args:
            x: tool position, base_link [m].
            xd: tool velocity, base_link [m/s].
            dt: sample period [s].

        Raises:
            VirtualEnvInputError: malformed or non-finite input.
        """
        (x, x_f), (xd, xd_f), dt = _vec2('x', x), _vec2('xd', xd), _period(dt)
        if self._start is None:
            self._start = x.copy()
            self._model = None
        model = self._active_model()
        # The tool's wall history is kept whatever the model, so that switching to the wall
        # model does not see a stale penetration.
        wall = model if isinstance(model, Wall) else self._tool_wall()
        cutoff = self._params.wall_velocity_cutoff_hz
        if cutoff > 0.0:
            f_wall, d, self._tool_v_prev = wall.force_filtered(
                x, self._tool_d_prev, self._tool_v_prev, dt, cutoff)
        else:
            f_wall, d = wall.force(x, self._tool_d_prev, dt)
        self._tool_d_prev = d
        if isinstance(model, Wall):
            force, contact, depth = f_wall, d > 0.0, d
        elif self._params.model == 'multisine':
            force, contact, depth = self._multisine_force(dt), False, 0.0
        elif isinstance(model, MBK) and model.is_planar:
            force, contact, depth = np.array(model.force2(x_f, xd_f)), False, 0.0
        else:
            force, contact, depth = model.force(x, xd), False, 0.0
        return ToolSample(x, xd, force, contact, depth)

    def _multisine_force(self, dt: float) -> np.ndarray:
        """The multisine's force of this sample; the sample count starts with the model."""
        if self._multisine is None:
            p = self._params
            self._multisine = Multisine(p.multisine_bins, p.multisine_period_samples, 1.0 / dt,
                                        p.multisine_amplitude, p.multisine_corner_hz,
                                        p.multisine_seed, p.multisine_direction)
        force = self._multisine.force_at(self._multisine_k)
        self._multisine_k += 1
        return force

    def admittance(self, f_hand: np.ndarray, tool: ToolSample, dt: float) -> VirtualEnvState:
        """Virtual object driven by the hand's force ``f_hand`` [N], and the desired acceleration.

        The object starts at the tool's position at rest at the first call (and is then advanced
        over the first period); it restarts there if an integration step ever leaves the finite
        numbers (counted in ``object_restarts``).

        Args:
            f_hand: force of the hand on the tool, base_link [N] (minus /force_sensor/wrench).
            tool: the impedance output of the same sample.
            dt: sample period [s]; the object is advanced by it.

        Returns:
            The object at t_k + dt; the tool's force, contact and desired acceleration at t_k.

        Raises:
            VirtualEnvInputError: malformed or non-finite input.
        """
        (f_hand, f_hand_f), dt = _vec2('f_hand', f_hand), _period(dt)
        if self._object_x is None:
            self._object_x = np.array(tool.position, dtype=float)
            self._object_v = np.zeros(2)
        model = self._active_model()
        if isinstance(model, MBK) and model.is_planar:
            return self._admittance_mbk(model, f_hand_f, tool, dt)
        m = np.array(self._params.M)
        # The multisine model's object is a free mass that the multisine force drives too.
        drive = f_hand + tool.force if self._params.model == 'multisine' else f_hand
        with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
            x, v = self._step_object(model, self._object_x, self._object_v, drive, m, dt)
            acceleration = (f_hand + tool.force) / m
            kinetic = float(0.5 * (m * v * v).sum())
            potential = model.potential_energy(x)
        if not (all_finite(x, v, acceleration) and math.isfinite(kinetic)
                and math.isfinite(potential)):
            # Only reachable with extreme parameters (e.g. a block far too light for its springs
            # at this rate, or a mass of 1e-311 kg, whose F / M overflows) or a state earlier
            # ones left far out (1e296 m/s, whose energy overflows); restart at rest at the tool
            # rather than publish NaN or infinity.
            self.object_restarts += 1
            x, v = np.array(tool.position, dtype=float), np.zeros(2)
            acceleration = np.zeros(2)
            self._object_d_prev = None
            kinetic, potential = 0.0, model.potential_energy(x)
        self._object_x, self._object_v = x, v
        return VirtualEnvState(
            model=self._params.model,
            position=x.copy(),
            velocity=v.copy(),
            desired_acceleration=acceleration,
            force=np.array(tool.force),
            kinetic_energy=kinetic,
            potential_energy=potential,
            contact=tool.contact,
            penetration=tool.penetration,
        )

    def _admittance_mbk(self, model: MBK, f_hand: list[float], tool: ToolSample,
                        dt: float) -> VirtualEnvState:
        """:meth:`admittance` of the M-B-K (and multisine) object in Python floats.

        The same operations per axis, in the same order, as the numpy form on 2-vectors (the
        same bits; numpy sums two values as ``a + b``), with no numpy temporaries.
        """
        (h0, h1), (f0, f1) = f_hand, np.asarray(tool.force, dtype=float).tolist()
        m0, m1 = (float(v) for v in self._params.M)
        drive = [h0 + f0, h1 + f1] if self._params.model == 'multisine' else f_hand
        self._object_d_prev = None
        x, v = model.step2(self._object_x.tolist(), self._object_v.tolist(), drive, dt)
        acceleration = [(h0 + f0) / m0, (h1 + f1) / m1]
        (v0, v1) = v
        kinetic = 0.5 * (m0 * v0 * v0 + m1 * v1 * v1)
        potential = model.potential_energy2(x)
        if not all_finite(x, v, acceleration, (kinetic, potential)):
            # As in admittance(): restart at rest at the tool.
            self.object_restarts += 1
            x, v = np.asarray(tool.position, dtype=float).tolist(), [0.0, 0.0]
            acceleration = [0.0, 0.0]
            kinetic, potential = 0.0, model.potential_energy2(x)
        self._object_x, self._object_v = np.array(x), np.array(v)
        return VirtualEnvState(
            model=self._params.model,
            position=np.array(x),
            velocity=np.array(v),
            desired_acceleration=np.array(acceleration),
            force=np.array(tool.force),
            kinetic_energy=kinetic,
            potential_energy=potential,
            contact=tool.contact,
            penetration=tool.penetration,
        )

    def update(self, x: np.ndarray, xd: np.ndarray, f_hand: np.ndarray,
               dt: float) -> VirtualEnvState:
        """:meth:`impedance` then :meth:`admittance` for one sample."""
        return self.admittance(f_hand, self.impedance(x, xd, dt), dt)

    # -- integration of the virtual object -----------------------------------------------------

    def _step_object(
        self, model: MBK | TwoSpring | Wall, x: np.ndarray, v: np.ndarray, f_hand: np.ndarray,
        m: np.ndarray, dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        if isinstance(model, MBK):
            self._object_d_prev = None
            return model.step(x, v, f_hand, dt)
        if isinstance(model, Wall):
            cutoff = self._params.wall_velocity_cutoff_hz
            if cutoff > 0.0:
                f_wall, d, self._object_v_prev = model.force_filtered(
                    x, self._object_d_prev, self._object_v_prev, dt, cutoff)
            else:
                f_wall, d = model.force(x, self._object_d_prev, dt)
            self._object_d_prev = d
            a = (f_hand + f_wall) / m
            return x + v * dt + 0.5 * a * dt * dt, v + a * dt
        self._object_d_prev = None
        return self._rk4(model, x, v, f_hand, m, dt)

    @staticmethod
    def _rk4(model: TwoSpring, x: np.ndarray, v: np.ndarray, f_hand: np.ndarray, m: np.ndarray,
             dt: float) -> tuple[np.ndarray, np.ndarray]:
        m_min = float(np.min(m))
        omega = math.sqrt(2.0 * model.k / m_min) + float(np.max(model.B)) / m_min
        n = 1 if omega == 0.0 else min(MAX_SUBSTEPS, max(1, math.ceil(dt * omega / RK4_OMEGA_H)))
        h = dt / n

        def acc(xx: np.ndarray, vv: np.ndarray) -> np.ndarray:
            return (f_hand + model.force(xx, vv)) / m

        for _ in range(n):
            k1x, k1v = v, acc(x, v)
            k2x, k2v = v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v)
            k3x, k3v = v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v)
            k4x, k4v = v + h * k3v, acc(x + h * k3x, v + h * k3v)
            x = x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
            v = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        return x, v
