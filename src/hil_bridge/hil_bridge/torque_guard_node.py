"""torque_guard node: ``/torque_cmd`` -> checks -> ``/device/torque_cmd`` (Wen, thesis, 4.7).

The rules are those of :class:`hil_bridge.torque_guard.TorqueGuard`. Every command is answered at
once with a command of the same stamp on ``/device/torque_cmd`` (the command itself, clipped to
the limits, or zero torque when it is unusable or the emergency stop is engaged). The loop clock
is the stamp of ``/joint_states``: before the first valid command (from the second sample on),
and when more than
``watchdog_timeout_samples`` samples have passed without one, zero torque is sent stamped with
the current ``/joint_states`` stamp. On shutdown (SIGINT, SIGTERM) a last zero-torque command is
sent and acknowledged before the node goes away. Each command sent is followed by a
``/torque_guard/status`` (haptic_msgs/GuardStatus) with the counters; in lockstep that is every
sample. ``~/enable`` (std_srvs/SetBool) is the software emergency stop.
"""

from __future__ import annotations

from haptic_msgs.msg import GuardStatus
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from haptic_common import intra
from haptic_common.messages import build, header
from haptic_common.readiness import add_ready_service
from haptic_common.ros_params import NodeParameters
from haptic_common.ros_util import (
    PUBLISHER_DEPTH,
    refuse_unnamed_parameters,
    run_node,
)
from hil_bridge.errors import SignalLayerError
from hil_bridge.params import TORQUE_GUARD
from hil_bridge.torque_guard import GuardOutput, TorqueGuard, default_torque_limits

__all__ = ['TorqueGuardNode', 'main', 'SHUTDOWN_ACK_TIMEOUT_S']

NODE_NAME = 'torque_guard'
# Longest wait for the subscribers to acknowledge the shutdown zero-torque command [s]. A reliable
# FastDDS writer may learn of an acknowledgement only at its next heartbeat, 3 s by default.
SHUTDOWN_ACK_TIMEOUT_S = 5.0


class TorqueGuardNode(Node):
    """Torque limits, NaN/Inf and name checks, watchdog, emergency stop, zero on shutdown."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        refuse_unnamed_parameters(self)
        add_ready_service(self)  # ~/ready: haptic_common.readiness
        self.params = NodeParameters(self, TORQUE_GUARD, defaults={
            'torque_limits': [float(x) for x in default_torque_limits()]})
        self.guard = TorqueGuard(
            tuple(self.params['joint_names']),
            tuple(float(x) for x in self.params['torque_limits']),
            int(self.params['watchdog_timeout_samples']),
        )
        self._joint_names = list(self.guard.joint_names)
        self._pub = intra.create_publisher(self, JointState, 'device/torque_cmd', PUBLISHER_DEPTH)
        self._status_pub = intra.create_publisher(
            self, GuardStatus, 'torque_guard/status', PUBLISHER_DEPTH)
        intra.create_subscription(self, JointState, 'torque_cmd', self._on_command, 10,
                                  stamped=True)
        intra.create_subscription(self, JointState, 'joint_states', self._on_joint_states, 10,
                                  stamped=True)
        self.create_service(SetBool, '~/enable', self._on_enable)

    def _apply_pending(self) -> None:
        update = self.params.take()
        if update is not None and update.given('watchdog_timeout_samples'):
            self.guard.set_params(
                watchdog_timeout_samples=int(update.values['watchdog_timeout_samples']))

    def _send(self, out: GuardOutput, status_always: bool = False) -> None:
        # The status is built only when someone subscribes to it (or for the final zero, whose
        # delivery is awaited). The efforts and limits are tuples of floats: each message makes
        # its own array('d') of them.
        cmd = build(JointState, header=header(out.stamp_ns), name=self._joint_names,
                    position=[], velocity=[], effort=out.effort)
        self._pub.publish(cmd)
        if not (status_always or self._status_pub.get_subscription_count()):
            return
        c = self.guard.counts
        self._status_pub.publish(build(
            GuardStatus, header=header(out.stamp_ns), joint_names=cmd.name,
            enabled=self.guard.enabled, intervention=out.intervention,
            torque_requested=out.requested, torque_sent=out.effort,
            torque_limit=self.guard.torque_limits, count_clip=c.clip, count_nan=c.nan,
            count_inf=c.inf, count_names=c.names, count_length=c.length, count_stale=c.stale,
            count_disabled=c.disabled, count_startup=c.startup, count_shutdown=c.shutdown,
            count_valid=c.valid,
            samples_since_valid=min(self.guard.samples_since_valid, 2**32 - 1)))

    def _on_joint_states(self, msg: JointState, stamp: int) -> None:  # noqa: ARG002
        self._apply_pending()
        out = self.guard.tick(stamp)
        if out is not None:
            self._send(out)

    def _on_command(self, msg: JointState, stamp: int) -> None:
        self._apply_pending()
        try:
            out = self.guard.command(msg.name, msg.effort, stamp)
        except (SignalLayerError, TypeError, ValueError) as exc:
            self.get_logger().error(f'command refused: {exc}', throttle_duration_sec=1.0)
            return
        if out.intervention not in ('none', 'clip'):
            self.get_logger().warning(
                f'command {out.stamp_ns} ns replaced by zero torque: {out.intervention}',
                throttle_duration_sec=1.0)
        self._send(out)

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response):
        out = self.guard.set_enabled(request.data)
        if out is not None:
            self._send(out)
        response.success = True
        response.message = 'torque enabled' if request.data else 'emergency stop: zero torque'
        self.get_logger().warning(response.message)
        return response

    def send_shutdown_zero(self) -> bool:
        """Send the final zero-torque command; True when every subscriber acknowledged it."""
        self._send(self.guard.shutdown(), status_always=True)
        timeout = Duration(seconds=SHUTDOWN_ACK_TIMEOUT_S)
        acked = self._pub.wait_for_all_acked(timeout)
        return self._status_pub.wait_for_all_acked(timeout) and acked


def _on_shutdown(node: TorqueGuardNode) -> None:
    acked = node.send_shutdown_zero()
    if not acked:
        node.get_logger().error('shutdown zero-torque command not acknowledged in time')


def main(args: list[str] | None = None) -> None:
    """Run the torque_guard node until SIGINT or SIGTERM, then send zero torque."""
    run_node(TorqueGuardNode, args, on_shutdown=_on_shutdown, sim_clock_topic='joint_states')


if __name__ == '__main__':
    main()
