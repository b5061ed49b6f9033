"""ROS 2 node ``admittance_controller``: the law of :mod:`haptic_controllers.admittance`.

Input: the force of the hand on the device, i.e. the negative of ``/force_sensor/wrench`` (which
carries the force the device applies to the hand), synchronised by exact stamp with
``/joint_states`` (and with ``/virtual_env/state`` when ``virtual_dynamics_source`` is
``virtual_env``: then the virtual object's position and velocity replace the node's own virtual
dynamics). When all inputs of one stamp have arrived the torque is published on ``/torque_cmd``
(sensor_msgs/JointState, effort, same stamp) and the controller's state on ``~/state``
(haptic_msgs/ControllerState) with the passivity conditions of Keemink et al. 2018 (Keemink et al.
2018,
eqs 7-12, Table 2) for each Cartesian axis at the current configuration. Purely event-driven.

Parameter changes are validated in the on-set callback (``m_v > 0``, gains ``>= 0``, cutoff below
Nyquist, ...) and applied at the next sample without resetting the state. A change that breaks a
passivity condition is accepted and logged with the condition that fails.
"""

from __future__ import annotations

import time
from functools import partial

import numpy as np
from geometry_msgs.msg import WrenchStamped
from haptic_msgs.msg import ControllerState, VirtualEnvState
from rclpy.node import Node
from sensor_msgs.msg import JointState

from haptic_common import intra
from haptic_common.joints import joint_state_by_name
from haptic_common.linalg import all_finite
from haptic_common.messages import build, header, vector3_xy
from haptic_common.readiness import add_ready_service
from haptic_common.ros_params import NodeParameters
from haptic_common.ros_util import (
    PUBLISHER_DEPTH,
    TorqueCommand,
    clock_now_ns,
    refuse_unnamed_parameters,
    run_node,
)
from haptic_common.timing import ExactTimeSync
from haptic_controllers.admittance import (
    TERM_NAMES,
    AdmittanceController,
    AdmittanceError,
    AdmittanceParams,
)
from haptic_controllers.admittance_model import SingleDofPlant, is_discrete_stable
from haptic_controllers.params import ADMITTANCE, ADMITTANCE_LAW, PASSIVITY, SOURCES
from haptic_controllers.passivity import arm_axis_models, closed_form_conditions
from haptic_controllers.passivity_port import NodePassivity
from haptic_device_sim.arm import JOINT_NAMES, ArmModel

__all__ = ['AdmittanceNode', 'main', 'NODE_NAME']

NODE_NAME = 'admittance_controller'
QOS_DEPTH = 10
AXES = ('x', 'y')
JOINT_STATES, WRENCH, VE_STATE = 'joint_states', 'wrench', 've_state'
# Smallest interval between two warnings of the same kind [s].
WARN_PERIOD_S = 1.0

# The AdmittanceParams fields among the node's parameters, and the [x, y] / joint pairs.
_LAW = tuple(spec.name for spec in ADMITTANCE_LAW)
_ARRAYS2 = tuple(spec.name for spec in ADMITTANCE if spec.length == 2)
# The parameters of the law and of this node (the passivity port's are its own).
_NODE = tuple(name for name in ADMITTANCE.names() if name not in {s.name for s in PASSIVITY})


def _vec2(v) -> np.ndarray:
    return np.array([v.x, v.y], dtype=float)



class AdmittanceNode(Node):
    """Admittance controller node (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        refuse_unnamed_parameters(self)
        add_ready_service(self)  # ~/ready: haptic_common.readiness
        self.arm = ArmModel()
        self.passivity = NodePassivity(self)  # observer/controller at the device port
        self._q: np.ndarray | None = None
        self._discrete_stable: list[bool] | None = None
        try:
            self.params = NodeParameters(self, ADMITTANCE, check=self._check)
        except AdmittanceError as exc:
            raise AdmittanceError(f'{NODE_NAME}: invalid parameters at start: {exc}') from exc
        values = self.params.values
        self.passivity.configure(values)
        self.core = AdmittanceController(
            self._law(values), self.arm,
            sigma_min=values['singularity_sigma_min'], damping=values['singularity_damping'])
        self._newest_arrival = 0.0
        self._last_warning: dict[str, float] = {}
        self._conditions: tuple[list[str], list[bool]] = ([], [])
        self._samples_since_check = 0
        self._make_sync()

        self._torque_msg = TorqueCommand(JOINT_NAMES)
        self.pub_torque = intra.create_publisher(self, JointState, 'torque_cmd', PUBLISHER_DEPTH)
        self.pub_state = intra.create_publisher(self, ControllerState, '~/state', PUBLISHER_DEPTH)
        # Each input's callback gets (msg, stamp_ns): _on_input(name, msg, stamp_ns).
        for msg_type, topic, name in ((JointState, 'joint_states', JOINT_STATES),
                                      (WrenchStamped, 'force_sensor/wrench', WRENCH),
                                      (VirtualEnvState, 'virtual_env/state', VE_STATE)):
            intra.create_subscription(self, msg_type, topic, partial(self._on_input, name),
                                      QOS_DEPTH, stamped=True)
        self.get_logger().info(
            f'virtual dynamics {values["virtual_dynamics_source"]}, m_v {values["m_v"]} kg, '
            f'b_v {values["b_v"]} Ns/m, k_v {values["k_v"]} N/m, k_p {values["k_p"]} Ns/m, '
            f'k_i {values["k_i"]} N/m')

    # Parameters ---------------------------------------------------------------------------

    @property
    def values(self) -> dict:
        """The applied parameter values (name -> value)."""
        return self.params.values

    def _law(self, values: dict) -> AdmittanceParams:
        fields = {name: values[name] for name in _LAW}
        for name in fields:
            if name in _ARRAYS2:
                fields[name] = [float(v) for v in fields[name]]
        return AdmittanceParams(
            **fields,
            x0=None if values['rest_at_start'] else [float(v) for v in values['rest_position']],
            torque_limits=[float(v) for v in values['torque_limits']],
        )

    def _error(self, values: dict) -> str:
        """Empty string when ``values`` are valid, else what is allowed."""
        for name in _ARRAYS2:
            if len(values[name]) != 2:
                return f'{name} must have 2 elements [x, y], got {list(values[name])}'
        if values['virtual_dynamics_source'] not in SOURCES:
            return (f'virtual_dynamics_source must be one of {SOURCES}, got '
                    f'{values["virtual_dynamics_source"]!r}')
        for name in ('passivity_period', 'singularity_sigma_min', 'singularity_damping'):
            if not values[name] > 0.0:
                return f'{name} must be > 0, got {values[name]}'
        for name in ('model.m_ps', 'model.joint_damping'):
            if any(v < 0.0 for v in values[name]):
                return f'{name} must be >= 0, got {list(values[name])}'
        try:
            self.passivity.check(values)
            self._law(values).validate(2, float(values['sample_rate']))
        except (AdmittanceError, TypeError, ValueError) as exc:
            return str(exc)
        return ''

    def _check(self, values: dict, changes: dict) -> None:
        """Refuse a candidate set the law does not allow; report failing passivity conditions."""
        error = self._error(values)
        if error:
            raise AdmittanceError(error)
        if not hasattr(self, 'core') or not any(n in _NODE for n in changes):
            return  # at start: the conditions are evaluated at the first sample
        names, holds = self._evaluate(values, discrete=True, keep=False)
        failing = [name for name, ok in zip(names, holds, strict=True) if not ok]
        if failing:
            self.get_logger().warning(
                f'parameter change accepted; passivity conditions that fail at the current '
                f'configuration: {", ".join(failing)}')

    def _apply_pending(self) -> None:
        update = self.params.take()
        if update is None:
            return
        pending = update.values
        self.passivity.apply_update(update)
        if not update.given(*_NODE):
            return
        source_changed = update.changed('virtual_dynamics_source')
        self.core.sigma_min = pending['singularity_sigma_min']
        self.core.damping = pending['singularity_damping']
        self.core.set_params(self._law(pending))
        if source_changed:
            self._make_sync()
        self._samples_since_check = 0
        self._conditions = self._evaluate(self.values, discrete=True)

    def _evaluate(
        self, values: dict, discrete: bool = False, keep: bool = True
    ) -> tuple[list[str], list[bool]]:
        """Keemink et al. 2018 passivity conditions of each axis at the current configuration.

        The closed forms are cheap and re-evaluated as the arm moves; the stability of the sampled
        single-DOF loop (``discrete_stable``, which needs the discrete closed loop) only when
        ``discrete`` is set (start and parameter changes), else the last result is reused.
        ``keep`` stores that result.
        """
        q = self._q if self._q is not None else np.array([0.0, np.pi / 2])
        try:
            models = arm_axis_models(
                self.arm, q, self._law(values), values['model.m_ps'],
                values['model.joint_damping'], values['singularity_sigma_min'],
                values['singularity_damping'])
        except (AdmittanceError, ValueError, np.linalg.LinAlgError) as exc:
            self.get_logger().warning(f'passivity conditions not evaluated: {exc}')
            return [], []
        law = self._law(values)
        stable = self._discrete_stable
        if discrete or stable is None:
            dt = 1.0 / float(values['sample_rate'])
            stable = []
            for i, model in enumerate(models):
                axis_law = AdmittanceParams(**{
                    **law.__dict__,
                    **{k: np.atleast_1d(getattr(law, k))[i % np.size(getattr(law, k))]
                       for k in ('m_v', 'b_v', 'k_v', 'mu_ff', 'beta_ff', 'mu_c')},
                    'x0': None})
                plant = SingleDofPlant(m_r=model.m_r, m_ps=model.m_ps, b_r=model.b_r)
                try:
                    stable.append(is_discrete_stable(axis_law, plant, dt))
                except (AdmittanceError, ValueError, ZeroDivisionError, OverflowError) as exc:
                    # Values the loop accepts can still overflow the exact closed-loop
                    # polynomial (e.g. b_v = 1e41): not proven stable, and said so.
                    self.get_logger().warning(f'{AXES[i]}.discrete_stable not evaluated: {exc}')
                    stable.append(False)
            if keep:
                self._discrete_stable = stable
        names, holds = [], []
        for i, (axis, model) in enumerate(zip(AXES, models, strict=True)):
            for cond in closed_form_conditions(model):
                names.append(f'{axis}.{cond.name}')
                holds.append(cond.holds)
            names.append(f'{axis}.discrete_stable')
            holds.append(bool(stable[i]))
        return names, holds

    def _make_sync(self) -> None:
        names = (JOINT_STATES, WRENCH)
        if self.values['virtual_dynamics_source'] == 'virtual_env':
            names += (VE_STATE,)
        self._sync = ExactTimeSync(
            names, self._on_synced, queue_size=int(self.params['sync_queue_size']))

    # Loop ---------------------------------------------------------------------------------

    def _on_input(self, name: str, msg, stamp: int) -> None:
        arrival = time.perf_counter()
        self._apply_pending()
        if name not in self._sync.names:
            return
        self._newest_arrival = arrival
        self._sync.add(name, stamp, msg)

    def _warn(self, kind: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_warning.get(kind, -np.inf) >= WARN_PERIOD_S:
            self._last_warning[kind] = now
            self.get_logger().warning(text)

    @staticmethod
    def _joint_state(msg: JointState) -> tuple[np.ndarray, np.ndarray]:
        return joint_state_by_name(msg, JOINT_NAMES, what='/joint_states')

    def _on_synced(self, stamp_ns: int, msgs: dict) -> None:
        try:
            q, dq = self._joint_state(msgs[JOINT_STATES])
            # The wrench topic carries the force on the hand; the hand's force on the device is
            # its negative (the project's sign convention).
            f_hand = -_vec2(msgs[WRENCH].wrench.force)
            external = None
            if VE_STATE in msgs:
                ve = msgs[VE_STATE]
                external = (np.array([ve.position.x, ve.position.y]), _vec2(ve.velocity))
            restarts = self.core.restarts
            out = self.core.update(q, dq, f_hand, 1.0 / self.values['sample_rate'], external)
        except (AdmittanceError, ValueError, IndexError) as exc:
            self.get_logger().error(f'sample {stamp_ns} ns: {exc}; zero torque sent')
            self._publish_torque(stamp_ns, np.zeros(2))
            return
        if self.core.restarts != restarts:
            self._warn('restart', f'sample {stamp_ns} ns: the law left the finite numbers '
                       f'(restarts: {self.core.restarts}); it restarts at rest at the tool')
        torque, passive = self.passivity.apply(msgs[JOINT_STATES], q, dq, out.torque,
                                               1.0 / self.values['sample_rate'])
        if not all_finite(torque):  # never sent: the guard would refuse it anyway
            self.get_logger().error(f'sample {stamp_ns} ns: torque {torque.tolist()} not '
                                    'finite; zero torque sent')
            torque = np.zeros(2)
        self._publish_torque(stamp_ns, torque)
        latency = time.perf_counter() - self._newest_arrival
        first = self._q is None
        self._q = q
        self._samples_since_check += 1
        period = self.values['passivity_period'] * self.values['sample_rate']
        if first or self._samples_since_check >= period:
            self._samples_since_check = 0
            self._conditions = self._evaluate(self.values, discrete=first)
        if out.guard_active:
            self._warn('singularity', f'near a singularity (theta2 = {q[1]:.4f} rad, sigma_min '
                       f'= {out.sigma_min:.2e} m): damped least-squares inverse of J active')
        if np.asarray(out.saturated).any():
            self._warn('saturation', f'torque {out.torque_computed.round(2).tolist()} Nm beyond '
                       'the limits: clipped, integral frozen on the saturated joints')
        if not self.pub_state.get_subscription_count():
            return  # diagnostics are built only when someone subscribes to ~/state
        now_ns = clock_now_ns(self.get_clock())
        names, holds = self._conditions
        self.pub_state.publish(build(
            ControllerState, header=header(stamp_ns, 'base_link'), variant='admittance',
            joint_names=list(JOINT_NAMES), torque_computed=out.torque_computed.tolist(),
            torque_sent=torque.tolist(), term_names=list(TERM_NAMES),
            terms=out.terms.reshape(-1).tolist(),
            force_command=vector3_xy(out.force_command),
            saturation_predicted=[bool(s) for s in np.asarray(out.saturated).tolist()],
            loop_latency=latency,
            input_age_samples=int(round((now_ns - stamp_ns) * 1e-9
                                        * self.values['sample_rate'])),
            jacobian_sigma_min=out.sigma_min, singularity_guard_active=bool(out.guard_active),
            condition_names=names, condition_holds=holds, **NodePassivity.fields(passive)))

    def _publish_torque(self, stamp_ns: int, torque: np.ndarray) -> None:
        self.pub_torque.publish(self._torque_msg(stamp_ns, torque))


def main(args=None) -> None:
    """Run the node (``ros2 run haptic_controllers admittance_node``)."""
    run_node(AdmittanceNode, args, sim_clock_topic='joint_states')


if __name__ == '__main__':
    main()
