"""ROS 2 node ``impedance_controller``: the impedance laws of :mod:`haptic_controllers.impedance`.

Subscribes ``/joint_states``, ``/virtual_env/wrench``, ``/force_sensor/wrench`` and
``/virtual_env/state``; the inputs the current ``variant`` needs are synchronised by exact stamp
(``haptic_common.timing.ExactTimeSync``), and when all of one stamp have arrived the torque
is computed and published on ``/torque_cmd`` (sensor_msgs/JointState, effort, same stamp) with the
controller's state on ``~/state`` (haptic_msgs/ControllerState). Purely event-driven: no timer in
the loop path, so it runs in lockstep with the simulated device.

The grip switch arrives on ``grip`` (haptic_msgs/Grip, from the device or a rig's handle switch;
stamped, so that in one process it reaches the controller before the sample it belongs to): while
released the force loops (``force_feedback``, ``isotropic_force``, ``siso_force``) command zero
force and restart their states. Until a message has come the hand is taken as gripping.

Parameters are validated in the on-set callback (the reason of a refusal says what is allowed)
and applied at the next sample; a change of ``variant`` resets the filters.
"""

from __future__ import annotations

import time
from functools import partial

import numpy as np
from geometry_msgs.msg import WrenchStamped
from haptic_msgs.msg import ControllerState, Grip, VirtualEnvState
from rclpy.node import Node
from sensor_msgs.msg import JointState

from haptic_common import intra
from haptic_common.joints import JointOrderError, joint_state_by_name
from haptic_common.messages import build, header, vector3_xy
from haptic_common.readiness import add_ready_service
from haptic_common.ros_params import NodeParameters
from haptic_common.ros_util import (
    PUBLISHER_DEPTH,
    TorqueCommand,
    clock_now_ns,
    refuse_unnamed_parameters,
    run_node,
    stamp_to_ns,
)
from haptic_common.timing import ExactTimeSync
from haptic_controllers.impedance import (
    JOINT_STATES,
    SENSOR_WRENCH,
    VE_STATE,
    VE_WRENCH,
    ImpedanceController,
    ImpedanceError,
    ImpedanceInputs,
    ImpedanceParams,
    required_inputs,
)
from haptic_controllers.params import IMPEDANCE, IMPEDANCE_LAW
from haptic_controllers.passivity_port import NodePassivity
from haptic_device_sim.arm import JOINT_NAMES, ArmModel

__all__ = ['ImpedanceNode', 'main']

NODE_NAME = 'impedance_controller'
# Loop topics: reliable, keep-last (rclpy default QoS), depth as everywhere in the graph.
QOS_DEPTH = 10
# Smallest interval between two singularity warnings [s].
WARN_PERIOD_S = 1.0

# The ImpedanceParams fields among the node's parameters (haptic_controllers.params).
_LAW = tuple(spec.name for spec in IMPEDANCE_LAW)
_ARRAYS = ('viscous_friction', 'coulomb_friction', 'torque_limits', 'siso_gains')


def _vec2(v) -> np.ndarray:
    return np.array([v.x, v.y], dtype=float)



class ImpedanceNode(Node):
    """Impedance controller node (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        refuse_unnamed_parameters(self)
        add_ready_service(self)  # ~/ready: haptic_common.readiness
        self.arm = ArmModel()
        self.passivity = NodePassivity(self)  # observer/controller at the device port
        try:
            self.params = NodeParameters(self, IMPEDANCE, check=self._check)
            params = self.params.checked
            self.core = ImpedanceController(params, arm=self.arm)
        except ImpedanceError as exc:
            raise ImpedanceError(f'{self.get_name()}: invalid parameters at start: {exc}') from exc
        self.passivity.configure(self.params.values)
        # Newest message of each input, so that a change of the synchronised set mid-sample
        # does not lose the inputs of that sample already there: name -> (stamp_ns, msg).
        self._latest: dict[str, tuple[int, object]] = {}
        self._newest_arrival = 0.0
        self._last_warning = -np.inf
        self._sync: ExactTimeSync | None = None
        self._make_sync()

        self._torque_msg = TorqueCommand(JOINT_NAMES)
        self.pub_torque = intra.create_publisher(self, JointState, 'torque_cmd', PUBLISHER_DEPTH)
        self.pub_state = intra.create_publisher(self, ControllerState, '~/state', PUBLISHER_DEPTH)
        # Each input's callback gets (msg, stamp_ns): _on_input(name, msg, stamp_ns).
        for msg_type, topic, name in ((JointState, 'joint_states', JOINT_STATES),
                                      (WrenchStamped, 'virtual_env/wrench', VE_WRENCH),
                                      (WrenchStamped, 'force_sensor/wrench', SENSOR_WRENCH),
                                      (VirtualEnvState, 'virtual_env/state', VE_STATE)):
            intra.create_subscription(self, msg_type, topic, partial(self._on_input, name),
                                      QOS_DEPTH, stamped=True)
        intra.create_subscription(self, Grip, 'grip', self._on_grip, QOS_DEPTH)
        self.get_logger().info(
            f'variant {params.variant}, inputs {", ".join(self._sync.names)}; positive-feedback '
            f'stability limit m_m + m_h = {self.core.stability_limit():.4f} kg'
        )

    # Parameters ---------------------------------------------------------------------------

    @staticmethod
    def _law(values: dict) -> ImpedanceParams:
        """ImpedanceParams of a set of the node's values (not validated)."""
        fields = {name: values[name] for name in _LAW}
        for name in _ARRAYS:
            fields[name] = np.asarray(fields[name], dtype=float)
        return ImpedanceParams(**fields)

    def _check(self, values: dict, changes: dict) -> ImpedanceParams:  # noqa: ARG002
        """The validated law of a candidate set (the core's rules and words)."""
        self.passivity.check(values)
        law = self._law(values)
        core = getattr(self, 'core', None)  # at start the constructor validates
        return core.check(law) if core is not None else law

    def _apply_pending(self) -> None:
        update = self.params.take()
        if update is None:
            return
        self.passivity.apply_update(update)
        if not update.given(*_LAW):
            return
        pending = update.checked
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
            queue_size=int(self.params['sync_queue_size']))
        # Carry the inputs of a sample not yet computed over to the new set (applied at the
        # next input, a change can fall between the inputs of one sample).
        for name in self._sync.names:
            if name in self._latest:
                stamp, msg = self._latest[name]
                if last is None or stamp > last:
                    self._sync.add(name, stamp, msg)

    def _on_grip(self, msg: Grip) -> None:
        """The handle switch: the core's grip state, for every sample computed after."""
        grip = bool(msg.grip)
        if grip != self.core.grip:
            self.core.set_grip(grip)
            self.get_logger().info(
                f'grip {"on" if grip else "released: force loops command zero"} '
                f'(stamp {stamp_to_ns(msg.header.stamp)} ns)')

    # Loop ---------------------------------------------------------------------------------

    def _on_input(self, name: str, msg, stamp: int) -> None:
        arrival = time.perf_counter()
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
        now_ns = clock_now_ns(self.get_clock())
        self.pub_state.publish(build(
            ControllerState, header=header(stamp_ns, 'base_link'), variant=core.params.variant,
            joint_names=list(JOINT_NAMES), torque_computed=out.torque.tolist(),
            torque_sent=torque.tolist(), term_names=list(out.terms),
            terms=[t for term in out.terms.values() for t in np.asarray(term).tolist()],
            force_command=vector3_xy(out.force_command),
            saturation_predicted=[bool(s) for s in out.saturation.tolist()],
            loop_latency=latency,
            input_age_samples=int(round((now_ns - stamp_ns) * 1e-9 * core.params.sample_rate)),
            jacobian_sigma_min=out.sigma_min, singularity_guard_active=out.singularity_guard,
            condition_names=list(out.conditions),
            condition_holds=[bool(v) for v in out.conditions.values()],
            **NodePassivity.fields(passive)))

    def _publish_torque(self, stamp_ns: int, torque: np.ndarray) -> None:
        self.pub_torque.publish(self._torque_msg(stamp_ns, torque))


def main(args=None) -> None:
    """Run the node (``ros2 run haptic_controllers impedance_node``)."""
    run_node(ImpedanceNode, args, sim_clock_topic='joint_states')


if __name__ == '__main__':
    main()
