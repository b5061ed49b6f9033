"""ROS 2 node ``virtual_env``: the virtual environment in impedance and admittance causality.

A thin adapter around :class:`virtual_env.environment.VirtualEnvironment`:

- on every ``/joint_states`` sample (stamp t_k): tool position by forward kinematics and tool
  velocity ``J(q) q_dot`` (``haptic_device_sim.arm.ArmModel``, the device's URDF), the model's
  force for them, published on ``/virtual_env/wrench`` (impedance causality; the force the
  device must apply to the hand, base_link), stamped t_k;
- when ``/force_sensor/wrench`` of the same stamp is there too (``ExactTimeSync``): the virtual
  object driven by the hand's force ``F_hand = -`` (the sensor's wrench), the desired acceleration
  ``M^-1 (F_hand + F_e)`` at the tool's state, the energies and the wall contact, published on
  ``/virtual_env/state`` (haptic_msgs/VirtualEnvState), stamped t_k.

Purely event-driven (no timer): in lockstep it runs as fast as the device steps. Parameters are
validated when they are set (a refused value keeps the old one and the reason says what is
allowed) and take effect at the next sample. Service ``~/reset`` (std_srvs/Trigger): from the next
sample, the virtual object restarts at rest at the tool, the wall damper's history is forgotten
and an automatic ``x0`` is taken again.
"""

from __future__ import annotations

import array
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, Vector3, WrenchStamped
from haptic_msgs.msg import VirtualEnvState
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from haptic_common.joints import JointOrderError, joint_state_by_name
from haptic_common.ros_util import (
    PUBLISHER_DEPTH,
    descriptor,
    ns_to_stamp,
    refuse_unnamed_parameters,
    run_node,
    set_stamp,
    stamp_to_ns,
)
from haptic_common.timing import MAX_SAMPLE_RATE, MIN_SAMPLE_RATE, ExactTimeSync
from haptic_device_sim.arm import BASE_FRAME, JOINT_NAMES, ArmModel
from virtual_env.environment import ToolSample, VirtualEnvironment
from virtual_env.models import colgate_passivity_damping
from virtual_env.params import MODELS, VirtualEnvError, VirtualEnvParameterError, VirtualEnvParams

__all__ = ['VirtualEnvNode', 'main']

NODE_NAME = 'virtual_env'
QOS_DEPTH = 10
JOINT_STATES = 'joint_states'
SENSOR_WRENCH = 'wrench'
# A gap between consecutive stamps that differs from 1 / sample_rate by more than this fraction
# is reported (the VE integrates with the nominal period) [-].
PERIOD_TOLERANCE = 0.01
# Shortest interval between two warnings of the same kind [s].
WARN_PERIOD_S = 2.0

# ROS parameter -> (default, description with unit). Per-axis values take a scalar or [x, y]
# (dynamically typed).
_AXIS_PARAMS = {
    'M': (1.0, 'virtual object mass per axis [kg], > 0: a number or [x, y]'),
    'B': (0.0, 'viscous damping per axis [N s/m], >= 0: a number or [x, y] (mbk; damping of '
               'the two-spring block)'),
    'K': (0.0, 'stiffness per axis [N/m], >= 0: a number or [x, y] (mbk)'),
}
_FLOAT_PARAMS = {
    'spring_K': (458.0, 'stiffness of each of the two springs [N/m], >= 0 (thesis 5.3.1)'),
    'spring_rest_length': (0.10, 'rest length of each spring [m], > 0 (thesis 5.3.1)'),
    'spring_angle_deg': (60.0, 'angle of each spring to the base_link x axis [deg], (0, 90]'),
    'wall_K': (2000.0, 'wall stiffness [N/m], >= 0'),
    'wall_B': (0.0, "wall damping of Colgate's discrete damper B (z - 1) / (T z) [N s/m], >= 0"),
    'wall_velocity_cutoff_hz': (0.0, 'first-order low-pass of the wall damper velocity [Hz], '
                                     '>= 0; 0 = backward difference unfiltered'),
}
_PAIR_PARAMS = {
    'wall_position': ([0.30, 0.0], 'a point of the wall surface, base_link [m] [x, y]'),
    'wall_normal': ([-1.0, 0.0], 'outward wall normal (wall -> free space), base_link [x, y], '
                                 'non-zero, normalised'),
}


def _plain(value: Any) -> Any:
    """A ROS parameter value with arrays as lists (bytes arrays too: ``[]`` comes as one)."""
    if isinstance(value, array.array | tuple | bytes):
        return list(value)
    if isinstance(value, list):
        return list(value)
    return value


def _vec3(v: Sequence[float]) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=0.0)


class VirtualEnvNode(Node):
    """Virtual environment node (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        refuse_unnamed_parameters(self)
        dyn = {'dynamic_typing': True}
        self.declare_parameter(
            'model', 'mbk',
            descriptor(f'VE model, one of {", ".join(MODELS)}',
                       additional_constraints=f'one of {MODELS}'))
        for name, (default, text) in _AXIS_PARAMS.items():
            self.declare_parameter(name, default, _dynamic(descriptor(text), **dyn))
        self.declare_parameter(
            'x0', [], _dynamic(descriptor(
                'rest position of the mbk spring and start point of the two springs, base_link '
                '[m] [x, y]; [] = the tool position at the first sample'), **dyn))
        # Dynamically typed so that integers (`wall_K: 5000`) are accepted; validated below.
        for name, (default, text) in {**_FLOAT_PARAMS, **_PAIR_PARAMS}.items():
            self.declare_parameter(name, default, _dynamic(descriptor(text), **dyn))
        self.declare_parameter(
            'sample_rate', 1000.0,
            descriptor('loop sample rate [Hz]; the VE integrates with the period 1 / sample_rate',
                       float_range=(MIN_SAMPLE_RATE, MAX_SAMPLE_RATE)))
        self.arm = ArmModel()
        values = {name: _plain(self.get_parameter(name).value)
                  for name in VirtualEnvParams.names()}
        try:
            params = VirtualEnvParams.from_values(values)
        except VirtualEnvParameterError as exc:
            raise VirtualEnvParameterError(
                exc.name, exc.value, f'{exc.allowed} (node {self.get_name()}, at start)') from exc
        self.core = VirtualEnvironment(params)
        self.sample_rate = float(self.get_parameter('sample_rate').value)
        self._pending: VirtualEnvParams | None = None
        self._pending_rate: float | None = None
        self._reset_requested = False
        self._last_joint_stamp: int | None = None
        self._last_warning: dict[str, float] = {}
        # counters, for diagnostics and tests
        self.refused_joint_states = 0
        self.refused_wrenches = 0
        self.period_mismatches = 0
        self._sync = ExactTimeSync((JOINT_STATES, SENSOR_WRENCH), self._on_synced)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._wrench_msg = WrenchStamped()
        self._wrench_msg.header.frame_id = BASE_FRAME
        self.pub_wrench = self.create_publisher(
            WrenchStamped, 'virtual_env/wrench', PUBLISHER_DEPTH)
        self.pub_state = self.create_publisher(
            VirtualEnvState, 'virtual_env/state', PUBLISHER_DEPTH)
        self.create_subscription(JointState, 'joint_states', self._on_joint_states, QOS_DEPTH)
        self.create_subscription(
            WrenchStamped, 'force_sensor/wrench', self._on_sensor_wrench, QOS_DEPTH)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._log_model(params)

    # Parameters -------------------------------------------------------------------------------

    def _log_model(self, p: VirtualEnvParams) -> None:
        text = f'model {p.model}'
        if p.model == 'wall':
            b = colgate_passivity_damping(p.wall_K, p.wall_B, 1.0 / self.sample_rate)
            text += (f': K = {p.wall_K:g} N/m, B = {p.wall_B:g} N s/m at {self.sample_rate:g} Hz '
                     f'is passive on a device with physical damping b > {b:.4g} N s/m '
                     '(Colgate and Schenkel 1997)')
        self.get_logger().info(text)

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        changes: dict[str, Any] = {}
        rate = None
        for p in parameters:
            if p.name == 'sample_rate':
                rate = float(p.value)
            elif p.name in VirtualEnvParams.names():
                changes[p.name] = _plain(p.value)
        if rate is not None and not (MIN_SAMPLE_RATE <= rate <= MAX_SAMPLE_RATE):
            return SetParametersResult(
                successful=False,
                reason=f'sample_rate = {rate} refused: allowed {MIN_SAMPLE_RATE:g}..'
                       f'{MAX_SAMPLE_RATE:g} Hz')
        candidate = None
        if changes:
            base = self._pending or self.core.params
            try:
                candidate = base.replace(**changes)
            except VirtualEnvError as exc:
                self.get_logger().warning(f'parameter change refused: {exc}')
                return SetParametersResult(successful=False, reason=str(exc))
        if candidate is not None:
            self._pending = candidate
        if rate is not None:
            self._pending_rate = rate
        return SetParametersResult(successful=True)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):  # noqa: ARG002
        self._reset_requested = True
        response.success = True
        response.message = ('at the next sample: the virtual object restarts at rest at the '
                            'tool, the wall damper forgets its history'
                            + (', x0 becomes the tool position' if self.core.params.x0 is None
                               else ''))
        return response

    def _apply_pending(self) -> None:
        if self._reset_requested:
            self._reset_requested = False
            self.core.reset()
        if self._pending_rate is not None:
            self.sample_rate, self._pending_rate = self._pending_rate, None
        if self._pending is not None:
            pending, self._pending = self._pending, None
            old_model = self.core.params.model
            self.core.set_params(pending)
            if pending.model != old_model or pending.model == 'wall':
                self._log_model(pending)

    # Loop -------------------------------------------------------------------------------------

    def _warn(self, kind: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_warning.get(kind, -math.inf) >= WARN_PERIOD_S:
            self._last_warning[kind] = now
            self.get_logger().warning(text)

    def _joint_state(self, msg: JointState) -> tuple[np.ndarray, np.ndarray]:
        try:
            return joint_state_by_name(msg, JOINT_NAMES, what='/joint_states')
        except JointOrderError as exc:
            raise VirtualEnvError(str(exc)) from exc

    def _on_joint_states(self, msg: JointState) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        if self._last_joint_stamp is not None and stamp <= self._last_joint_stamp:
            self.refused_joint_states += 1
            self._warn('stamp', f'/joint_states stamp {stamp} ns not after the previous '
                                f'{self._last_joint_stamp} ns: ignored')
            return
        self._apply_pending()
        dt = 1.0 / self.sample_rate
        try:
            q, dq = self._joint_state(msg)
            x = self.arm.forward_kinematics(q)
            xd = self.arm.jacobian(q) @ dq
            tool = self.core.impedance(x, xd, dt)
        except (VirtualEnvError, ValueError) as exc:
            self.refused_joint_states += 1
            self._warn('joint_states', f'sample {stamp} ns ignored: {exc}')
            return
        if self._last_joint_stamp is not None:
            gap = (stamp - self._last_joint_stamp) * 1e-9
            if abs(gap - dt) > PERIOD_TOLERANCE * dt:
                self.period_mismatches += 1
                self._warn('period', f'{gap * 1e3:.3f} ms between samples, sample_rate '
                                     f'{self.sample_rate:g} Hz: the VE integrates with '
                                     f'{dt * 1e3:.3f} ms')
        self._last_joint_stamp = stamp
        out = self._wrench_msg  # reused: publish serializes it
        set_stamp(out.header.stamp, stamp)
        force = out.wrench.force
        force.x, force.y = float(tool.force[0]), float(tool.force[1])
        self.pub_wrench.publish(out)
        self._sync.add(JOINT_STATES, stamp, tool)

    def _on_sensor_wrench(self, msg: WrenchStamped) -> None:
        if msg.header.frame_id not in ('', BASE_FRAME):
            self.refused_wrenches += 1
            self._warn('frame', f'/force_sensor/wrench in frame {msg.header.frame_id!r} ignored:'
                                f' {BASE_FRAME} expected')
            return
        self._sync.add(SENSOR_WRENCH, stamp_to_ns(msg.header.stamp), msg)

    def _on_synced(self, stamp_ns: int, msgs: dict) -> None:
        tool: ToolSample = msgs[JOINT_STATES]
        force = msgs[SENSOR_WRENCH].wrench.force
        f_hand = -np.array([force.x, force.y], dtype=float)
        restarts = self.core.object_restarts
        try:
            s = self.core.admittance(f_hand, tool, 1.0 / self.sample_rate)
        except VirtualEnvError as exc:
            self.refused_wrenches += 1
            self._warn('wrench', f'sample {stamp_ns} ns: no state: {exc}')
            return
        if self.core.object_restarts != restarts:
            self._warn('restart', f'sample {stamp_ns} ns: the virtual object diverged (M too '
                                  'small for the stiffness at this sample rate?); it restarts at '
                                  'the tool')
        if not self.pub_state.get_subscription_count():
            return  # the state is built only when someone subscribes to it
        out = VirtualEnvState()
        out.header.stamp = ns_to_stamp(stamp_ns)
        out.header.frame_id = BASE_FRAME
        out.model = s.model
        out.position = Point(x=float(s.position[0]), y=float(s.position[1]), z=0.0)
        out.velocity = _vec3(s.velocity)
        out.desired_acceleration = _vec3(s.desired_acceleration)
        out.force = _vec3(s.force)
        out.kinetic_energy = float(s.kinetic_energy)
        out.potential_energy = float(s.potential_energy)
        out.contact = bool(s.contact)
        out.penetration = float(s.penetration)
        self.pub_state.publish(out)


def _dynamic(d: ParameterDescriptor, dynamic_typing: bool) -> ParameterDescriptor:
    d.dynamic_typing = dynamic_typing
    return d


def main(args=None) -> None:
    """Run the node (``ros2 run virtual_env ve_node``)."""
    run_node(VirtualEnvNode, args)


if __name__ == '__main__':
    main()
