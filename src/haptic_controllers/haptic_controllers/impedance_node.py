"""ROS 2 node ``impedance_controller``: the impedance laws of :mod:`haptic_controllers.impedance`.

Subscribes ``/joint_states``, ``/virtual_env/wrench``, ``/force_sensor/wrench`` and
``/virtual_env/state``; the inputs the current ``variant`` needs are synchronised by exact stamp
(``haptic_common.timing.ExactTimeSync``), and when all of one stamp have arrived the torque
is computed and published on ``/torque_cmd`` (sensor_msgs/JointState, effort, same stamp) with the
controller's state on ``~/state`` (haptic_msgs/ControllerState). Purely event-driven: no timer in
the loop path, so it runs in lockstep with the simulated device.

Parameters are validated in the on-set callback (the reason of a refusal says what is allowed)
and applied at the next sample; a change of ``variant`` resets the filters.
"""

from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import Vector3, WrenchStamped
from haptic_msgs.msg import ControllerState, VirtualEnvState
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from haptic_common.joints import JointOrderError, joint_state_by_name
from haptic_common.ros_util import (
    PUBLISHER_DEPTH,
    TorqueCommand,
    descriptor,
    ns_to_stamp,
    refuse_unnamed_parameters,
    run_node,
    stamp_to_ns,
)
from haptic_common.timing import MAX_SAMPLE_RATE, MIN_SAMPLE_RATE, ExactTimeSync
from haptic_controllers.impedance import (
    INERTIA_REDUCTION_MODES,
    JOINT_STATES,
    SENSOR_WRENCH,
    VARIANTS,
    VE_STATE,
    VE_WRENCH,
    ImpedanceController,
    ImpedanceError,
    ImpedanceInputs,
    ImpedanceParams,
    required_inputs,
)
from haptic_controllers.passivity_port import NodePassivity
from haptic_device_sim.arm import JOINT_NAMES, ArmModel, urdf_torque_limits

__all__ = ['ImpedanceNode', 'main']

NODE_NAME = 'impedance_controller'
# Loop topics: reliable, keep-last (rclpy default QoS), depth as everywhere in the graph.
QOS_DEPTH = 10
# Smallest interval between two singularity warnings [s].
WARN_PERIOD_S = 1.0

# ROS parameter name -> (ImpedanceParams field, default, description, extra descriptor keywords).
_PARAMS: dict[str, tuple[object, str, dict]] = {
    'sample_rate': (1000.0, 'loop rate [Hz]; designs the acceleration filters',
                    {'float_range': (MIN_SAMPLE_RATE, MAX_SAMPLE_RATE)}),
    'variant': ('open_loop', f'impedance law: {" | ".join(VARIANTS)}', {}),
    'K_F': (0.0, 'force-feedback gain K_F [-] (>= 0): tau = J^T (F_e + K_F (F_e - F_meas))', {}),
    'force_feedback_feedforward': (
        False, 'force_feedback: add the model feed-forward I qdd_hat + N + friction', {}),
    'inertia_compensation': (
        0.5, 'fraction of I(q) qdd_hat fed forward [-] (0..1); the lag of the acceleration '
        'estimate turns it into negative damping, 0.9 and above break the rendering',
        {'float_range': (0.0, 1.0)}),
    'viscous_friction': ([0.0, 0.0], 'viscous friction estimate per joint [N m s/rad] (>= 0)', {}),
    'coulomb_friction': ([0.0, 0.0], 'Coulomb friction estimate per joint [N m] (>= 0)', {}),
    'coulomb_velocity': (0.01, 'velocity scale of the smoothed sign tanh(qd / v) [rad/s] (> 0)',
                         {}),
    'acceleration_cutoff_hz': (
        20.0, 'Butterworth cut-off of the acceleration estimate [Hz] (< sample_rate / 2)', {}),
    'acceleration_filter_order': (2, 'order of the acceleration filters [-] (1..8)',
                                  {'int_range': (1, 8)}),
    'desired_acceleration_cutoff_hz': (
        0.0, 'model_based: low-pass of the VE desired acceleration [Hz]; 0 = unfiltered', {}),
    'inertia_reduction': (
        'feedback', f'positive_feedback mode: {" | ".join(INERTIA_REDUCTION_MODES)}', {}),
    'm_c': (0.0, 'positive feedback Z_c = m_c s^2: compensated mass [kg], < m_m + m_h', {}),
    'm_h': (0.0, 'hand mass assumed in the stability limit m_c < m_m + m_h [kg] (>= 0)', {}),
    'K_f': (0.0, 'feed-forward inertia reduction: force-sensor gain K_f [-] (>= 0)', {}),
    'scale_environment': (True, 'feed-forward inertia reduction: environment times 1 + K_f', {}),
    'singularity_sigma_min': (
        0.01, 'smallest singular value of J below which J^-1 is damped [m] (> 0)', {}),
    'singularity_damping': (0.01, 'damping of the pseudo-inverse at the singularity [m] (> 0)',
                            {}),
    # Force loops isotropic_force / siso_force (Lee et al. 2004; haptic_controllers.isotropic).
    'isotropic_model_file': ('', 'isotropic_force: identified models (YAML of haptic_experiment '
                             'isotropic identify)', {}),
    'force_loop_gain': (1.0, 'isotropic_force: gain K of g(z) [-] (> 0)', {}),
    'force_loop_lag_zero_hz': (0.0, 'force loops: lag-stage zero [Hz]; 0 and 0 = no lag', {}),
    'force_loop_lag_pole_hz': (0.0, 'force loops: lag-stage pole [Hz] (< zero)', {}),
    'force_loop_lowpass_hz': (0.0, 'force loops: corner of the low-pass stages [Hz]; 0 = none',
                              {}),
    'force_loop_lowpass_order': (1, 'force loops: first-order low-pass stages [-] (0..4)',
                                 {'int_range': (0, 4)}),
    'siso_gains': ([1.0, 1.0], 'siso_force: gain per Cartesian axis [K_x, K_y] (> 0)', {}),
}
# Read-only parameters (structure and safety): name -> (default, description).
_READ_ONLY = {
    'torque_limits': (list(urdf_torque_limits()),
                      'motor torque limits per joint [N m] (saturation prediction)'),
    'sync_queue_size': (50, 'pending stamps kept by the exact-time synchronisation [-]'),
}


def _vec2(v) -> np.ndarray:
    return np.array([v.x, v.y], dtype=float)


class ImpedanceNode(Node):
    """Impedance controller node (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        refuse_unnamed_parameters(self)
        for name, (default, text, extra) in _PARAMS.items():
            self.declare_parameter(name, default, descriptor(text, **extra))
        for name, (default, text) in _READ_ONLY.items():
            self.declare_parameter(name, default, descriptor(text, read_only=True))
        self.arm = ArmModel()
        try:
            params = self._params_from({})
            self.core = ImpedanceController(params, arm=self.arm)
        except ImpedanceError as exc:
            raise ImpedanceError(f'{self.get_name()}: invalid parameters at start: {exc}') from exc
        self._pending: ImpedanceParams | None = None
        # Newest message of each input, so that a change of the synchronised set mid-sample
        # does not lose the inputs of that sample already there: name -> (stamp_ns, msg).
        self._latest: dict[str, tuple[int, object]] = {}
        self._newest_arrival = 0.0
        self._last_warning = -np.inf
        self._sync: ExactTimeSync | None = None
        self._make_sync()
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.passivity = NodePassivity(self)  # observer/controller at the device port
        self._torque_msg = TorqueCommand(JOINT_NAMES)  # reused each sample
        self.pub_torque = self.create_publisher(JointState, 'torque_cmd', PUBLISHER_DEPTH)
        self.pub_state = self.create_publisher(ControllerState, '~/state', PUBLISHER_DEPTH)
        self.create_subscription(
            JointState, 'joint_states', lambda m: self._on_input(JOINT_STATES, m), QOS_DEPTH)
        self.create_subscription(
            WrenchStamped, 'virtual_env/wrench', lambda m: self._on_input(VE_WRENCH, m),
            QOS_DEPTH)
        self.create_subscription(
            WrenchStamped, 'force_sensor/wrench', lambda m: self._on_input(SENSOR_WRENCH, m),
            QOS_DEPTH)
        self.create_subscription(
            VirtualEnvState, 'virtual_env/state', lambda m: self._on_input(VE_STATE, m),
            QOS_DEPTH)
        self.get_logger().info(
            f'variant {params.variant}, inputs {", ".join(self._sync.names)}; positive-feedback '
            f'stability limit m_m + m_h = {self.core.stability_limit():.4f} kg'
        )

    # Parameters ---------------------------------------------------------------------------

    def _params_from(self, changes: dict[str, object], base: ImpedanceParams | None = None):
        """ImpedanceParams from the node's parameters with ``changes`` applied (not validated)."""
        values = {name: self.get_parameter(name).value for name in _PARAMS}
        if base is not None:
            values.update({name: getattr(base, name) for name in _PARAMS})
        values.update(changes)
        values['torque_limits'] = list(self.get_parameter('torque_limits').value)
        for name in ('viscous_friction', 'coulomb_friction', 'torque_limits', 'siso_gains'):
            values[name] = np.asarray(values[name], dtype=float)
        return ImpedanceParams(**values)

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        changes = {}
        for p in parameters:
            if p.name in _READ_ONLY:
                return SetParametersResult(successful=False, reason=f'{p.name} is read-only')
            if p.name in _PARAMS:
                changes[p.name] = p.value
        if not changes:
            return SetParametersResult(successful=True)
        for name in ('viscous_friction', 'coulomb_friction', 'siso_gains'):
            if name in changes and len(changes[name]) != 2:
                return SetParametersResult(
                    successful=False,
                    reason=f'{name} must have 2 elements [joint1, joint2], got {changes[name]}')
        try:
            candidate = self.core.check(
                self._params_from(changes, base=self._pending or self.core.params))
        except (ImpedanceError, TypeError) as exc:
            self.get_logger().warning(f'parameter change refused: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending = candidate
        return SetParametersResult(successful=True)

    def _apply_pending(self) -> None:
        pending, self._pending = self._pending, None
        old_inputs = required_inputs(self.core.params)
        old_variant = self.core.params.variant
        self.core.set_params(pending)
        if required_inputs(pending) != old_inputs or pending.variant != old_variant:
            self._make_sync()
            self.get_logger().info(
                f'variant {pending.variant}, inputs {", ".join(self._sync.names)} (state reset)')

    def _make_sync(self) -> None:
        last = self._sync.last_stamp if self._sync is not None else None
        self._sync = ExactTimeSync(
            required_inputs(self.core.params), self._on_synced,
            queue_size=int(self.get_parameter('sync_queue_size').value))
        # Carry the inputs of a sample not yet computed over to the new set (applied at the
        # next input, a change can fall between the inputs of one sample).
        for name in self._sync.names:
            if name in self._latest:
                stamp, msg = self._latest[name]
                if last is None or stamp > last:
                    self._sync.add(name, stamp, msg)

    # Loop ---------------------------------------------------------------------------------

    def _on_input(self, name: str, msg) -> None:
        arrival = time.perf_counter()
        stamp = stamp_to_ns(msg.header.stamp)
        if self._pending is not None:
            self._apply_pending()
        self._latest[name] = (stamp, msg)
        if name not in self._sync.names:
            return
        self._newest_arrival = arrival
        self._sync.add(name, stamp, msg)

    def _joint_state(self, msg: JointState) -> tuple[np.ndarray, np.ndarray]:
        try:
            return joint_state_by_name(msg, JOINT_NAMES, what='/joint_states')
        except JointOrderError as exc:
            raise ImpedanceError(str(exc)) from exc

    def _on_synced(self, stamp_ns: int, msgs: dict) -> None:
        core = self.core
        try:
            q, dq = self._joint_state(msgs[JOINT_STATES])
            inputs = ImpedanceInputs(q=q, dq=dq)
            if VE_WRENCH in msgs:
                inputs.f_env = _vec2(msgs[VE_WRENCH].wrench.force)
            if SENSOR_WRENCH in msgs:
                inputs.f_meas = _vec2(msgs[SENSOR_WRENCH].wrench.force)
            if VE_STATE in msgs:
                inputs.xdd_desired = _vec2(msgs[VE_STATE].desired_acceleration)
            out = core.update(inputs)
        except (ImpedanceError, IndexError) as exc:
            self.get_logger().error(f'sample {stamp_ns} ns: {exc}; zero torque sent')
            self._publish_torque(stamp_ns, np.zeros(2))
            return
        torque, passive = self.passivity.apply(msgs[JOINT_STATES], q, dq, out.torque,
                                               1.0 / core.params.sample_rate)
        self._publish_torque(stamp_ns, torque)
        latency = time.perf_counter() - self._newest_arrival
        if out.singularity_guard:
            now = time.monotonic()
            if now - self._last_warning >= WARN_PERIOD_S:
                self._last_warning = now
                self.get_logger().warning(
                    f'near a singularity (theta2 = {q[1]:.4f} rad, sigma_min = '
                    f'{out.sigma_min:.2e} m): damped least-squares inverse of J active')
        if not self.pub_state.get_subscription_count():
            return  # diagnostics are built only when someone subscribes to ~/state
        st = ControllerState()
        st.header.stamp = ns_to_stamp(stamp_ns)
        st.header.frame_id = 'base_link'
        st.variant = core.params.variant
        st.joint_names = list(JOINT_NAMES)
        st.torque_computed = out.torque.tolist()
        st.torque_sent = torque.tolist()
        NodePassivity.fill(st, passive)
        st.term_names = list(out.terms)
        st.terms = np.concatenate(list(out.terms.values())).tolist()
        st.force_command = Vector3(x=float(out.force_command[0]), y=float(out.force_command[1]))
        st.saturation_predicted = [bool(s) for s in out.saturation]
        now_ns = self.get_clock().now().nanoseconds
        st.input_age_samples = int(round((now_ns - stamp_ns) * 1e-9 * core.params.sample_rate))
        st.jacobian_sigma_min = out.sigma_min
        st.singularity_guard_active = out.singularity_guard
        st.condition_names = list(out.conditions)
        st.condition_holds = [bool(v) for v in out.conditions.values()]
        st.loop_latency = latency
        self.pub_state.publish(st)

    def _publish_torque(self, stamp_ns: int, torque: np.ndarray) -> None:
        self.pub_torque.publish(self._torque_msg(stamp_ns, torque))


def main(args=None) -> None:
    """Run the node (``ros2 run haptic_controllers impedance_node``)."""
    run_node(ImpedanceNode, args)


if __name__ == '__main__':
    main()
