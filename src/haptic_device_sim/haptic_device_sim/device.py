"""The simulated haptic device, one sample at a time: plant, sensors and operator (ROS-free).

One sample of the thesis' rig (ch. 4): the DSP reads the resolvers and the force sensor at
``t_k``, the controller's torque command is held over ``[t_k, t_k+1)`` (after
``command_delay_steps`` samples of transport delay), the plant (:mod:`haptic_device_sim.plant`)
integrates the arm with the operator's hand (:mod:`haptic_device_sim.operator`), and the sensors
(:mod:`haptic_device_sim.sensors`) produce the readings of ``t_k+1``.

Usage::

    sim = DeviceSimulator(DeviceConfig(noise_std_v=0.0))
    s = sim.reset()                       # the sample at t0
    for _ in range(1000):
        s = sim.update(tau_cmd, 1e-3)     # next sample; s.position, s.volts, s.tool_position, ...

What the integration can take at a sample period (:meth:`DeviceSimulator.check_step`): the
viscous friction enters the RK4 stages, which are stable for ``h rho(M^-1 B) <= 2.785`` on every
configuration (``h`` the substep); the hand's force is evaluated at the start of a substep and
held over it, which on the tool's mass ``m`` (the arm's smallest Cartesian inertia plus the
hand's) is the map ``x' = (1 - a/2) x + h (1 - c/2) v, v' = -(a/h) x + (1 - c) v`` with
``a = k_h h^2 / m`` and ``c = b_h h / m``, stable (Jury) for ``a / 2 <= c < 2``, i.e.
``k_h h / 2 <= b_h < 2 m / h``. A state that diverges anyway (a sequence of changes, a value
set past the checks) restarts at rest at the initial configuration (``restarts``).
"""

from __future__ import annotations

import collections
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from haptic_device_sim.arm import ArmModel
from haptic_device_sim.errors import DeviceSimError
from haptic_device_sim.operator import (
    PROFILES,
    FollowProfile,
    HoldProfile,
    OperatorHand,
    SinusoidProfile,
    WaypointProfile,
)
from haptic_device_sim.plant import ArmPlant, JointFriction, MotorModel
from haptic_device_sim.sensors import (
    THESIS_GAIN_V_PER_LB,
    THESIS_RESOLVER_COUNTS,
    THESIS_ZERO_LOAD_V,
    JointSensing,
    StrainGauge,
)

__all__ = ['DeviceConfig', 'DeviceSample', 'DeviceSimulator']

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# Largest extra operator force accepted [N]: far above what a hand exerts on a handle (and above
# the force sensor's range), far below what would overflow the integration.
MAX_OPERATOR_FORCE_N = 1000.0
# Classical RK4 is stable on the negative real axis for h |lambda| <= 2.78529 (the real root
# of |R(z)| = 1 for its stability function R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24),
# rounded down.
RK4_REAL_STABILITY = 2.7852
# Joint speed beyond which the integration is taken to have diverged [rad/s]: the motors at their
# peak torque against the default viscous friction end below 2000 rad/s (88.2 / 0.05 and
# 9.8 / 0.005); a simulated arm far beyond that has left the physics, and its next sample would
# leave the finite numbers.
MAX_JOINT_SPEED = 1e4
# Most integration substeps per sample (the node's declared maximum).
MAX_SUBSTEPS = 1000
# Elbow angles over which the smallest inertias of the arm are taken (M depends on q2 only).
_ELBOW_GRID = np.linspace(-math.pi, math.pi, 721)


@dataclass
class DeviceConfig:
    """Parameters of the simulated device (units in the names' docs; defaults: the package README).

    Attributes:
        urdf_path: URDF of the arm; '' = the shipped one.
        substeps: integration substeps per sample.
        initial_position: joint angles at reset [rad].
        initial_velocity: joint velocities at reset [rad/s].
        torque_limits: motor peak torques [Nm]; empty = the URDF's effort limits (88.2, 9.8).
        dac_bits: D/A resolution over [-limit, +limit] [bits].
        motor_bandwidth_hz: torque-loop bandwidth per motor [Hz].
        viscous_friction: viscous friction per joint [Nm s/rad].
        coulomb_friction: Coulomb friction per joint [Nm].
        resolver_counts_per_rev: resolver resolution per joint [counts/rev].
        gain_v_per_lb: force-sensor sensitivity per channel [V/lbf].
        zero_load_v: force-sensor output at zero load [V].
        noise_std_v: force-sensor voltage noise, standard deviation [V].
        adc_bits: A/D resolution [bits].
        adc_full_scale_v: A/D range +- [V].
        seed: seed of the sensor noise.
        m_h: hand mass [kg].
        b_h: hand damping [N s/m].
        k_h: hand stiffness [N/m].
        grip: the hand holds the handle.
        profile: voluntary motion: 'hold', 'waypoints', 'sinusoid' or 'follow'.
        hold_points: flat x, y list of hold points in base_link [m].
        hold_durations: time at each hold point [s].
        waypoints: flat x, y list of waypoints in base_link [m].
        waypoint_speed: speed along the waypoints [m/s].
        sinusoid_amplitude: [m].
        sinusoid_frequency: [Hz].
        sinusoid_direction: direction in base_link.
        command_delay_steps: samples between a command's stamp and its application.
    """

    urdf_path: str = ''
    substeps: int = 1
    initial_position: Sequence[float] = (0.0, 1.5707963267948966)
    initial_velocity: Sequence[float] = (0.0, 0.0)
    torque_limits: Sequence[float] = ()
    dac_bits: int = 12
    motor_bandwidth_hz: Sequence[float] = (200.0, 200.0)
    viscous_friction: Sequence[float] = (0.05, 0.005)
    coulomb_friction: Sequence[float] = (0.2, 0.03)
    resolver_counts_per_rev: Sequence[int] = THESIS_RESOLVER_COUNTS
    gain_v_per_lb: Sequence[float] = THESIS_GAIN_V_PER_LB
    zero_load_v: Sequence[float] = THESIS_ZERO_LOAD_V
    noise_std_v: float = 0.001
    adc_bits: int = 16
    adc_full_scale_v: float = 5.0
    seed: int = 0
    m_h: float = 1.0
    b_h: float = 10.0
    k_h: float = 300.0
    grip: bool = True
    profile: str = 'hold'
    hold_points: Sequence[float] = ()
    hold_durations: Sequence[float] = ()
    waypoints: Sequence[float] = ()
    waypoint_speed: float = 0.05
    sinusoid_amplitude: float = 0.02
    sinusoid_frequency: float = 0.5
    sinusoid_direction: Sequence[float] = (1.0, 0.0)
    command_delay_steps: int = 0


class _Pair:
    """A 2-vector field of :class:`DeviceSample`: a view of the sample's buffer, made when read."""

    __slots__ = ('start', 'stop')

    def __init__(self, start: int) -> None:
        self.start, self.stop = start, start + 2

    def __get__(self, sample, owner=None):
        if sample is None:
            return self
        return sample.buffer[self.start:self.stop]


class DeviceSample:
    """Everything the device shows at one sample (measurements) and its ground truth.

    Attributes:
        time: plant time [s].
        position: joint angles as the resolvers give them [rad].
        velocity: backward difference of ``position`` [rad/s].
        effort: torque the motors apply [Nm].
        counts: A/D codes of the force-sensor channels [counts].
        volts: quantized force-sensor voltages [V].
        true_position, true_velocity, true_acceleration: joint state [rad, rad/s, rad/s^2]; the
            acceleration is that of the sample instant (``ArmPlant.a``).
        friction_torque: friction torque acting on the joints [Nm].
        tool_position, tool_velocity, tool_acceleration: tool point in base_link [m, m/s, m/s^2].
        interaction_force: force the device applies to the hand, base_link [N], at the sample
            instant: ``m_h a - F_hand`` with the tool acceleration of that instant.
        interaction_force_tool: the same in the tool frame [N].
        hand_target: voluntary hand position, base_link [m].
        grip: the hand holds the handle.
        applied_command_age: samples between the applied command's stamp and this sample's
            predecessor (-1: no command applied yet).

    The 2-vectors are views of one float64 buffer (``buffer``, in the order of ``VECTORS``), made
    when read: a sample costs one array, and a reader pays only for the fields it reads.

    Args:
        time: plant time [s].
        values: the ``2 * len(VECTORS)`` floats of the 2-vectors, in the order of ``VECTORS``.
        counts: A/D codes of the force-sensor channels [counts].
        grip: the hand holds the handle.
        applied_command_age: see above.
    """

    VECTORS = (
        'position', 'velocity', 'effort', 'volts', 'true_position', 'true_velocity',
        'true_acceleration', 'friction_torque', 'tool_position', 'tool_velocity',
        'tool_acceleration', 'interaction_force', 'interaction_force_tool', 'hand_target',
    )
    SIZE = 2 * len(VECTORS)
    __slots__ = ('time', 'buffer', 'counts', 'grip', 'applied_command_age')

    position = _Pair(0)
    velocity = _Pair(2)
    effort = _Pair(4)
    volts = _Pair(6)
    true_position = _Pair(8)
    true_velocity = _Pair(10)
    true_acceleration = _Pair(12)
    friction_torque = _Pair(14)
    tool_position = _Pair(16)
    tool_velocity = _Pair(18)
    tool_acceleration = _Pair(20)
    interaction_force = _Pair(22)
    interaction_force_tool = _Pair(24)
    hand_target = _Pair(26)

    def __init__(
        self, time: float, values: Sequence[float], counts: np.ndarray, grip: bool,
        applied_command_age: int = -1,
    ) -> None:
        self.time = time
        self.buffer = np.array(values, dtype=float)
        if self.buffer.shape != (self.SIZE,):
            raise DeviceSimError(f'a DeviceSample takes {self.SIZE} values, '
                                 f'got shape {self.buffer.shape}')
        self.counts = counts
        self.grip = grip
        self.applied_command_age = applied_command_age

    def __repr__(self) -> str:
        fields = ', '.join(f'{name}={getattr(self, name).tolist()}' for name in self.VECTORS)
        return (f'DeviceSample(time={self.time!r}, {fields}, counts={self.counts.tolist()}, '
                f'grip={self.grip!r}, applied_command_age={self.applied_command_age!r})')


def make_profile(config: DeviceConfig):
    """The voluntary-motion profile that ``config`` describes."""
    if config.profile == 'hold':
        return HoldProfile(config.hold_points, config.hold_durations)
    if config.profile == 'waypoints':
        return WaypointProfile(config.waypoints, config.waypoint_speed)
    if config.profile == 'sinusoid':
        return SinusoidProfile(
            config.sinusoid_amplitude, config.sinusoid_frequency, config.sinusoid_direction
        )
    if config.profile == 'follow':
        return FollowProfile()
    raise DeviceSimError(f'profile must be one of {PROFILES}, got {config.profile!r}')


class DeviceSimulator:
    """The device's plant, sensors and operator, stepped one sample at a time.

    Args:
        config: parameters; see :class:`DeviceConfig`.
    """

    def __init__(self, config: DeviceConfig | None = None) -> None:
        self.config = dataclasses.replace(config) if config is not None else DeviceConfig()
        c = self.config
        self.arm = ArmModel(c.urdf_path or None)
        self._inertia_grid()  # before any payload
        self.max_joint_speed = MAX_JOINT_SPEED
        self.restarts = 0
        limits = c.torque_limits if len(c.torque_limits) else self.arm.torque_limits
        self.motor = MotorModel(limits, c.dac_bits, c.motor_bandwidth_hz)
        self.friction = JointFriction(c.viscous_friction, c.coulomb_friction)
        self.plant = ArmPlant(self.arm, self.motor, self.friction, c.substeps)
        self.joints = JointSensing(c.resolver_counts_per_rev)
        self.gauge = StrainGauge(
            c.gain_v_per_lb, c.zero_load_v, c.noise_std_v, c.adc_bits, c.adc_full_scale_v, c.seed
        )
        self.hand = OperatorHand(c.m_h, c.b_h, c.k_h, c.grip)
        self.hand.profile = make_profile(c)
        self._tool = self.arm.tool_id
        self._data = self.arm.model.createData()
        self.reset()

    # --- parameters ------------------------------------------------------------------------------
    def set_params(self, **changes) -> None:
        """Change parameters by :class:`DeviceConfig` field name; effective at the next sample.

        Structural fields (urdf_path, torque_limits, dac_bits, resolver_counts_per_rev, adc_bits,
        adc_full_scale_v, seed, initial_position, initial_velocity) need a new simulator.

        Raises:
            DeviceSimError: for an unknown or structural field, or a bad value (then nothing
                is changed).
        """
        new, friction, probe, hand, profile = self._validated(changes)
        self.plant.set_substeps(new.substeps)
        self.friction.viscous, self.friction.coulomb = friction.viscous, friction.coulomb
        self.motor.set_bandwidth(probe.bandwidth_hz)
        self.gauge.set_calibration(new.gain_v_per_lb, new.zero_load_v)
        self.gauge.set_noise(new.noise_std_v)
        self.hand.set_impedance(hand.m_h, hand.b_h, hand.k_h)
        self.hand.grip = hand.grip
        self.plant.set_payload(self.hand.payload)
        if profile is not None:
            self.hand.set_profile(profile, x_start=self._last.tool_position, t0=self.plant.time)
        if new.command_delay_steps != self.config.command_delay_steps:
            self._resize_delay(int(new.command_delay_steps))
        self.config = new

    def check_params(self, **changes) -> None:
        """Raise DeviceSimError when :meth:`set_params` would refuse ``changes`` (none applied)."""
        self._validated(changes)

    def _validated(self, changes: dict):
        """The new config and its parts, built from ``changes`` without applying them."""
        structural = {
            'urdf_path', 'torque_limits', 'dac_bits', 'resolver_counts_per_rev', 'adc_bits',
            'adc_full_scale_v', 'seed', 'initial_position', 'initial_velocity',
        }
        names = {f.name for f in dataclasses.fields(DeviceConfig)}
        for name in changes:
            if name not in names:
                raise DeviceSimError(f'unknown device parameter {name!r}')
            if name in structural:
                raise DeviceSimError(f'{name} is structural: build a new DeviceSimulator')
        new = dataclasses.replace(self.config, **changes)
        # Validate everything first by building the parts, then commit.
        friction = JointFriction(new.viscous_friction, new.coulomb_friction)
        probe = MotorModel(self.motor.torque_limits, self.motor.dac_bits, new.motor_bandwidth_hz)
        hand = OperatorHand(new.m_h, new.b_h, new.k_h, new.grip)
        profile_changed = any(
            k in changes
            for k in (
                'profile', 'hold_points', 'hold_durations', 'waypoints', 'waypoint_speed',
                'sinusoid_amplitude', 'sinusoid_frequency', 'sinusoid_direction',
            )
        )
        profile = make_profile(new) if profile_changed else None
        gauge_probe = StrainGauge(
            new.gain_v_per_lb, new.zero_load_v, new.noise_std_v, new.adc_bits,
            new.adc_full_scale_v, new.seed,
        )
        del gauge_probe
        if int(new.command_delay_steps) != new.command_delay_steps or new.command_delay_steps < 0:
            raise DeviceSimError(
                f'command_delay_steps must be an integer >= 0, got {new.command_delay_steps!r}'
            )
        return new, friction, probe, hand, profile

    def _inertia_grid(self) -> None:
        """M^-1 over the elbow angles and the arm's smallest Cartesian inertia (no payload)."""
        model, data, tool = self.arm.model, self.arm.model.createData(), self.arm.tool_id
        minv, cart = [], []
        for q2 in _ELBOW_GRID:
            q = np.array((0.0, q2))
            m_inv = pin.computeMinverse(model, data, q)
            m_inv = np.triu(m_inv) + np.triu(m_inv, 1).T
            jac = pin.computeFrameJacobian(model, data, q, tool, _LWA)[:2]
            minv.append(m_inv)
            # smallest eigenvalue of Lambda = (J M^-1 J^T)^-1
            cart.append(1.0 / np.linalg.eigvalsh(jac @ m_inv @ jac.T)[-1])
        self._minv_grid = np.array(minv)
        self.min_cartesian_mass = float(min(cart))

    def _viscous_rate(self, viscous) -> float:
        """Largest eigenvalue of M^-1 B over the elbow angles [1/s] (real, >= 0)."""
        a = self._minv_grid * np.asarray(viscous, dtype=float)[None, None, :]
        tr = a[:, 0, 0] + a[:, 1, 1]
        det = a[:, 0, 0] * a[:, 1, 1] - a[:, 0, 1] * a[:, 1, 0]
        return float(np.max(0.5 * tr + np.sqrt(np.maximum(0.25 * tr * tr - det, 0.0))))

    def max_viscous_friction(self, dt: float, substeps: int | None = None) -> float:
        """Largest viscous friction of both joints the RK4 stages take at ``dt`` [Nm s/rad]."""
        n = int(self.config.substeps if substeps is None else substeps)
        return RK4_REAL_STABILITY / ((dt / n) * self._viscous_rate((1.0, 1.0)))

    def check_step(self, dt: float, **changes) -> None:
        """Raise DeviceSimError when the integration cannot take the parameters at ``dt``.

        ``changes`` (DeviceConfig fields) are checked with the current values of the others;
        nothing is applied. The bounds are those of the module docstring; the message says what
        is allowed.
        """
        new = dataclasses.replace(self.config, **changes)
        n = int(new.substeps)
        h = dt / n
        rate = 1.0 / dt
        b = np.asarray(new.viscous_friction, dtype=float)
        scale = float(np.max(b))
        # rho is linear in B: taken for B / max(B), so that a huge B cannot overflow it
        unit = self._viscous_rate(b / scale) if scale > 0.0 else 0.0
        if scale > 0.0 and unit * h * scale > RK4_REAL_STABILITY:  # inf beyond the floats
            allowed = (b / scale) * (RK4_REAL_STABILITY / (unit * h))
            need = unit * scale * dt / RK4_REAL_STABILITY  # substeps that would take it
            more = (f'or substeps >= {math.ceil(need)}' if need <= MAX_SUBSTEPS
                    else f'more than the {MAX_SUBSTEPS} substeps allowed would be needed')
            raise DeviceSimError(
                f'friction.viscous = {b.tolist()} Nm s/rad is beyond what the integration takes '
                f'at {rate:g} Hz with {n} substeps (RK4: h rho(M^-1 B) <= {RK4_REAL_STABILITY}): '
                f'at most {[float(f"{v:.4g}") for v in allowed]} in that ratio, {more}')
        if not new.grip:
            return
        m = self.min_cartesian_mass + float(new.m_h)
        b_max = 2.0 * m / h
        if not new.b_h < b_max:
            raise DeviceSimError(
                f'operator.b_h = {new.b_h:g} N s/m is beyond what the integration takes at '
                f'{rate:g} Hz with {n} substeps (the hand\'s force is held over a substep h: '
                f'b_h < 2 m / h, m = {m:.3g} kg the arm\'s smallest Cartesian inertia plus '
                f'm_h): below {b_max:.4g} N s/m, or more substeps')
        k_max = 2.0 * float(new.b_h) / h
        if new.k_h > k_max:
            raise DeviceSimError(
                f'operator.k_h = {new.k_h:g} N/m with operator.b_h = {new.b_h:g} N s/m is beyond '
                f'what the integration takes at {rate:g} Hz with {n} substeps (the hand\'s force '
                f'is held over a substep h: k_h <= 2 b_h / h): at most {k_max:.6g} N/m, or more '
                f'damping (b_h >= k_h h / 2 = {new.k_h * h / 2:.4g} N s/m) or more substeps')

    def _resize_delay(self, steps: int) -> None:
        old = list(self._queue)
        self._queue = collections.deque(maxlen=steps + 1)
        pad = steps + 1 - len(old)
        for _ in range(max(0, pad)):
            self._queue.append((np.zeros(2), -1))
        for item in old[-(steps + 1):]:
            self._queue.append(item)

    # --- stepping --------------------------------------------------------------------------------
    def reset(self, t0: float = 0.0) -> DeviceSample:
        """Back to the initial state at plant time ``t0`` [s]; returns the first sample."""
        c = self.config
        self.plant.set_payload(self.hand.payload)
        self.plant.reset(c.initial_position, c.initial_velocity, t0)
        self.joints.reset()
        self.gauge.reset()
        x0 = self.arm.forward_kinematics(self.plant.q)
        self.hand.reset(x0, t0)
        self._queue: collections.deque = collections.deque(maxlen=int(c.command_delay_steps) + 1)
        self._resize_delay(int(c.command_delay_steps))
        self._k = 0
        self._last = self._measure(1.0, -1)
        return self._last

    def _restart(self, t: float | None, dt: float) -> None:
        """The integration diverged: on at rest at the initial configuration, counted."""
        self.restarts += 1
        c = self.config
        plant = self.plant
        t_end = t if t is not None else self._last.time + dt
        plant.reset(c.initial_position, (0.0, 0.0), t_end)
        self.joints.reset()
        self.hand.reset(self.arm.forward_kinematics(plant.q), t_end)

    @property
    def sample(self) -> DeviceSample:
        """The newest sample."""
        return self._last

    def set_operator_target(self, x: Sequence[float]) -> None:
        """Target of the 'follow' profile, base_link [m] (ignored by the other profiles)."""
        if isinstance(self.hand.profile, FollowProfile):
            self.hand.profile.set_target(x)

    def set_operator_force(self, f: Sequence[float]) -> None:
        """Extra force of the operator on the handle, base_link [N]."""
        f = np.asarray(f, dtype=float).reshape(-1)[:2]
        if f.shape != (2,) or not np.isfinite(f).all() or np.any(
                np.abs(f) > MAX_OPERATOR_FORCE_N):
            raise DeviceSimError(f'operator force must be a finite [x, y] in N, each within '
                                 f'+-{MAX_OPERATOR_FORCE_N:g} N, got {f!r}')
        self.hand.external_force = f

    def update(
        self, tau_cmd: np.ndarray | None, dt: float, command_sample: int | None = None
    ) -> DeviceSample:
        """Apply a command over ``[t_k, t_k + dt)`` and return the sample at ``t_k + dt``.

        The command is applied ``command_delay_steps`` samples later (zero torque until then).

        Args:
            tau_cmd: torque command [Nm]; None = no command (zero torque).
            dt: sample period [s].
            command_sample: index of the sample the command was computed from (0 = the sample
                of :meth:`reset`); default: the current sample k.
        """
        k = self._k
        if tau_cmd is None:
            self._queue.append((np.zeros(2), -1))
        else:
            origin = k if command_sample is None else int(command_sample)
            self._queue.append((np.asarray(tau_cmd, dtype=float), origin))
        tau, k_cmd = self._queue[0]
        hand = self.hand
        plant = self.plant
        # The plant computes in Python floats and Pinocchio: a diverging state becomes inf or NaN
        # without numpy's floating-point warnings, and is caught here.
        plant.update(tau, dt, hand.force if hand.acts else None)
        vmax = self.max_joint_speed
        isfinite = math.isfinite
        q0, q1 = plant.q.tolist()
        a0, a1 = plant.a.tolist()
        m0, m1 = plant.motor.torque.tolist()
        v0, v1 = plant.v.tolist()
        # all_finite(q, a, torque) and |v| <= vmax, on the floats (False for a NaN)
        if not (isfinite(q0) and isfinite(q1) and isfinite(a0) and isfinite(a1)
                and isfinite(m0) and isfinite(m1) and abs(v0) <= vmax and abs(v1) <= vmax):
            self._restart(plant.time if math.isfinite(plant.time) else None, dt)
        self._k = k + 1
        self._last = self._measure(dt, k - k_cmd if k_cmd >= 0 else -1)
        return self._last

    def _measure(self, dt: float, age: int) -> DeviceSample:
        plant = self.plant
        model, data, tool = self.arm.model, self._data, self._tool
        q, v, a = plant.q, plant.v, plant.a
        pin.forwardKinematics(model, data, q, v, a)
        x = plant.cached_tool_position()  # the same product oMi * placement (bit-identical)
        if x is None:
            x = pin.updateFramePlacement(model, data, tool).translation.tolist()
        x0, x1 = x[0], x[1]
        xd0, xd1, _ = pin.getFrameVelocity(model, data, tool, _LWA).linear.tolist()
        xdd0, xdd1, _ = pin.getFrameClassicalAcceleration(model, data, tool, _LWA).linear.tolist()
        t = plant.time
        hand = self.hand
        f0, f1 = hand.interaction_force_2(t, x0, x1, xd0, xd1, xdd0, xdd1)
        q0, q1 = q.tolist()
        c, s = math.cos(q0 + q1), math.sin(q0 + q1)
        ft0, ft1 = c * f0 + s * f1, c * f1 - s * f0
        n0, n1, u0, u1 = self.gauge.read_2(ft0, ft1)
        m0, m1, w0, w1 = self.joints.update_2(q0, q1, dt)
        h0, h1 = hand.profile.state(t - hand.t0)[:2]
        return DeviceSample(
            t,
            (m0, m1, w0, w1, *plant.motor.torque.tolist(), u0, u1, q0, q1, *v.tolist(),
             *a.tolist(), *plant.friction_torque.tolist(), x0, x1, xd0, xd1, xdd0, xdd1, f0, f1,
             ft0, ft1, h0, h1),
            np.array((n0, n1), dtype=np.int64),
            hand.grip,
            age,
        )
