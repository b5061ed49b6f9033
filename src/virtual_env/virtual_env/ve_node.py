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

import math
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import Wrench, WrenchStamped
from haptic_msgs.msg import VirtualEnvState
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from haptic_common import intra
from haptic_common.joints import JointOrderError, joint_state_by_name
from haptic_common.messages import build, header, point_xy, vector3, vector3_xy
from haptic_common.readiness import add_ready_service
from haptic_common.ros_params import NodeParameters
from haptic_common.ros_util import (
    PUBLISHER_DEPTH,
    refuse_unnamed_parameters,
    run_node,
)
from haptic_common.timing import ExactTimeSync
from haptic_device_sim.arm import BASE_FRAME, JOINT_NAMES, ArmModel
from virtual_env.environment import ToolSample, VirtualEnvironment
from virtual_env.models import colgate_passivity_damping
from virtual_env.params import VIRTUAL_ENV, VirtualEnvError, VirtualEnvParams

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



class VirtualEnvNode(Node):
    """Virtual environment node (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        refuse_unnamed_parameters(self)
        add_ready_service(self)  # ~/ready: haptic_common.readiness
        self.params = NodeParameters(self, VIRTUAL_ENV, check=_check)
        self.arm = ArmModel()
        params = self.params.checked
        self.core = VirtualEnvironment(params)
        self.sample_rate = float(self.params['sample_rate'])
        self._reset_requested = False
        self._last_joint_stamp: int | None = None
        self._last_warning: dict[str, float] = {}
        # counters, for diagnostics and tests
        self.refused_joint_states = 0
        self.refused_wrenches = 0
        self.period_mismatches = 0
        self._sync = ExactTimeSync((JOINT_STATES, SENSOR_WRENCH), self._on_synced)

        self.pub_wrench = intra.create_publisher(
            self, WrenchStamped, 'virtual_env/wrench', PUBLISHER_DEPTH)
        self.pub_state = intra.create_publisher(
            self, VirtualEnvState, 'virtual_env/state', PUBLISHER_DEPTH)
        intra.create_subscription(
            self, JointState, 'joint_states', self._on_joint_states, QOS_DEPTH, stamped=True)
        intra.create_subscription(
            self, WrenchStamped, 'force_sensor/wrench', self._on_sensor_wrench, QOS_DEPTH,
            stamped=True)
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
        update = self.params.take()
        if update is None:
            return
        if update.given('sample_rate'):
            self.sample_rate = float(update.values['sample_rate'])
        if update.given(*VirtualEnvParams.names()):
            pending = update.checked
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

    def _on_joint_states(self, msg: JointState, stamp: int) -> None:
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
        fx, fy = tool.force.tolist()
        self.pub_wrench.publish(build(WrenchStamped, header=header(stamp, BASE_FRAME),
                                      wrench=build(Wrench, force=vector3(fx, fy),
                                                   torque=vector3())))
        self._sync.add(JOINT_STATES, stamp, tool)

    def _on_sensor_wrench(self, msg: WrenchStamped, stamp: int) -> None:
        if msg.header.frame_id not in ('', BASE_FRAME):
            self.refused_wrenches += 1
            self._warn('frame', f'/force_sensor/wrench in frame {msg.header.frame_id!r} ignored:'
                                f' {BASE_FRAME} expected')
            return
        self._sync.add(SENSOR_WRENCH, stamp, msg)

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
        self.pub_state.publish(build(
            VirtualEnvState, header=header(stamp_ns, BASE_FRAME), model=s.model,
            position=point_xy(s.position), velocity=vector3_xy(s.velocity),
            desired_acceleration=vector3_xy(s.desired_acceleration),
            force=vector3_xy(s.force), kinetic_energy=float(s.kinetic_energy),
            potential_energy=float(s.potential_energy), contact=bool(s.contact),
            penetration=float(s.penetration)))


def _check(values: dict[str, Any], changes: dict[str, Any]) -> VirtualEnvParams:  # noqa: ARG001
    """The validated VE parameters of a candidate set (VirtualEnvParams' rules and words)."""
    return VirtualEnvParams.from_values({name: values[name] for name in VirtualEnvParams.names()})


def main(args=None) -> None:
    """Run the node (``ros2 run virtual_env ve_node``)."""
    run_node(VirtualEnvNode, args, sim_clock_topic='joint_states')


if __name__ == '__main__':
    main()
