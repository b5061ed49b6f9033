"""ROS 2 node ``haptic_device``: the simulated NSK arm, its sensors, the operator, the loop clock.

A thin adapter around :class:`haptic_device_sim.device.DeviceSimulator` (docs/architecture.md,
"Time"):

- ``clock_mode: lockstep``: after ``~/start`` (or with ``autostart``) the node publishes
  ``/clock``, ``joint_states``, ``force_sensor/raw``, ``device/ground_truth`` and ``device/timing``
  for sample k (stamp ``t_k``; the first sample is k = 1 at ``t_1 = 1 / sample_rate``), then waits
  for ``device/torque_cmd`` stamped ``t_k``. On it, it integrates ``[t_k, t_k+1)`` and publishes
  sample k+1 from inside that callback. A command with another stamp, wrong joint names or a wrong
  length is refused and counted. A command that does not arrive within ``command_timeout`` wall-
  clock seconds is a counted fault: the step is taken with zero torque and the loop goes on.
- ``clock_mode: realtime``: the node steps on the wall clock at ``sample_rate`` and applies the
  newest valid command; it publishes the lateness of every step, its deadline misses and the age
  of the command it applied. No ``/clock``. A tick that has to catch up after a stall steps every
  due sample but publishes only the newest: the others are counted in ``device/timing``
  (``samples_not_published``), as are the samples whose applied command was late
  (``late_commands``). When the newest command is older than ``command_timeout`` the motors are
  zeroed and the sample is counted (``command_timeouts``).

The operator's grip (``operator.grip``) goes out on ``grip`` (haptic_msgs/Grip, as a handle switch
reports it) with the first sample and with the first sample of each change, before that sample's
``joint_states``.

Stamps are integer nanoseconds, ``t_k+1 = t_k + round(1e9 / sample_rate)`` (exact for 1000, 800,
500 and 200 Hz).
"""

from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import PointStamped, WrenchStamped
from haptic_msgs.msg import AnalogReading, DeviceGroundTruth, Grip, LoopTiming
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from haptic_common import intra
from haptic_common.joints import JointOrderError, joint_state_by_name
from haptic_common.linalg import all_finite
from haptic_common.lockstep import LockstepHold
from haptic_common.messages import build, header, point, vector3
from haptic_common.messages import time as time_msg
from haptic_common.params import ParameterError
from haptic_common.readiness import add_ready_service
from haptic_common.ros_params import NodeParameters
from haptic_common.ros_util import (
    PUBLISHER_DEPTH,
    refuse_unnamed_parameters,
    run_node,
    stamp_to_ns,
)
from haptic_common.timing import period_ns
from haptic_device_sim.arm import JOINT_NAMES, TOOL_FRAME, ArmModel
from haptic_device_sim.device import DeviceConfig, DeviceSimulator
from haptic_device_sim.errors import DeviceSimError
from haptic_device_sim.params import DEVICE, FIELDS, OPTIONAL_ARRAYS

__all__ = ['DeviceNode', 'main']

NODE_NAME = 'haptic_device'
CHANNEL_NAMES = ('fx', 'fy')
# Realtime: most samples taken in one timer callback to catch up after a stall.
MAX_CATCH_UP = 50
# Realtime: recent stamps remembered to compute the age of a command [samples].
STAMP_MEMORY = 1000
# Lockstep: the missing-command watchdog looks this many times per timeout.
WATCHDOG_CHECKS_PER_TIMEOUT = 4


def _planar(v, kind=point):
    """A Point (or, with ``kind=vector3``, a Vector3) in the base_link plane from a 2-vector."""
    x, y = v.tolist()
    return kind(x, y)


class DeviceNode(LockstepHold, Node):
    """The ``haptic_device`` node (module docstring); keyword arguments go to ``Node``."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        refuse_unnamed_parameters(self)
        add_ready_service(self)  # ~/ready: haptic_common.readiness
        arm = ArmModel(None)
        try:
            self.params = NodeParameters(
                self, DEVICE, check=self._check, immediate=DEVICE.names(),
                on_immediate=self._on_set, defaults={
                    'motor.torque_limits': [float(v) for v in arm.torque_limits],
                    'arm.link_lengths': list(arm.link_lengths),
                    'arm.link_masses': list(arm.link_masses)})
        except ParameterError as err:
            raise DeviceSimError(f'{NODE_NAME}: {err}') from err
        base = DeviceConfig(torque_limits=tuple(arm.torque_limits.tolist()))
        config = DeviceConfig(**{**base.__dict__, **self._fields(self.params.values, FIELDS)})
        self._check_arm(config)
        try:
            self.sim = DeviceSimulator(config)
            self.sim.check_step(1.0 / float(self.params['sample_rate']))
        except DeviceSimError as err:
            raise DeviceSimError(f'{NODE_NAME}: bad parameters: {err}') from err
        self.clock_mode = self.params['clock_mode']
        self.sample_rate = float(self.params['sample_rate'])
        self.command_timeout = float(self.params['command_timeout'])
        self._period_ns = period_ns(self.sample_rate)

        self._pub_clock = intra.create_publisher(self, ClockMsg, '/clock', PUBLISHER_DEPTH)
        self._pub_joints = intra.create_publisher(self, JointState, 'joint_states',
                                                  PUBLISHER_DEPTH)
        self._pub_raw = intra.create_publisher(self, AnalogReading, 'force_sensor/raw',
                                               PUBLISHER_DEPTH)
        self._pub_truth = intra.create_publisher(self, DeviceGroundTruth, 'device/ground_truth',
                                                 PUBLISHER_DEPTH)
        self._pub_timing = intra.create_publisher(self, LoopTiming, 'device/timing',
                                                  PUBLISHER_DEPTH)
        # The handle switch: published on change (haptic_msgs/Grip; the controllers' grip input).
        self._pub_grip = intra.create_publisher(self, Grip, 'grip', PUBLISHER_DEPTH)
        self._grip_sent: bool | None = None
        self._sub_cmd = intra.create_subscription(
            self, JointState, 'device/torque_cmd', self._on_command, 10, stamped=True)
        self._sub_target = intra.create_subscription(
            self, PointStamped, 'operator/target', self._on_target, 10)
        self._sub_wrench = intra.create_subscription(
            self, WrenchStamped, 'operator/wrench', self._on_wrench, 10)
        self._srv_start = self.create_service(Trigger, '~/start', self._on_start)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.started = False
        self.k = 0
        self.stamp_ns = 0
        self.missed_commands = 0
        self.refused_commands = 0
        self.deadline_misses = 0
        self.samples_not_published = 0
        self.late_commands = 0
        self.command_timeouts = 0
        self._waiting = False
        self._wait_since = 0.0
        self._lateness = 0.0
        self._age = -1
        self._timer = None
        self._latest_cmd: tuple[int, np.ndarray] | None = None
        self._stamp_to_k: dict[int, int] = {}
        self.pause_at: int | None = None
        self._pending: list[JointState] = []
        # Lockstep: called with the stamp of each sample before it is published (the in-process
        # graph's shared simulated clock, haptic_common.shared_clock).
        self.clock_listeners: list = []
        self._make_messages()
        if self.params['autostart']:
            self.start()

    # --- parameters ------------------------------------------------------------------------------
    @staticmethod
    def _fields(values: dict, names) -> dict:
        """DeviceConfig fields of the named parameters (both hold lists when one is named)."""
        names = set(names) & set(FIELDS)
        if names & {'operator.hold_points', 'operator.hold_durations'}:
            names |= {'operator.hold_points', 'operator.hold_durations'}
        fields = {}
        for name in names:
            value = values[name]
            if isinstance(value, list):
                value = tuple(value)
            elif value is None and name in OPTIONAL_ARRAYS:
                value = ()
            fields[FIELDS[name]] = value
        return fields

    def _check(self, values: dict, changes: dict) -> None:
        """Refuse a change the simulator refuses (checked here, applied once accepted)."""
        sim = getattr(self, 'sim', None)
        if sim is None:
            return  # at start the constructor builds the simulator from the values
        applied = self.params.values
        names = [n for n in FIELDS if not DEVICE[n].read_only
                 and (n in changes or values[n] != applied[n])]
        fields = self._fields(values, names)
        sim.check_params(**fields)
        sim.check_step(1.0 / float(values['sample_rate']), **fields)  # what RK4 can take

    def _on_set(self, changes: dict) -> None:
        """Accepted changes go to the simulator at once: it holds them until its next step.

        The loop rate and the command timeout change the timers at once.
        """
        fields = self._fields(self.params.values, changes)
        if fields:
            self.sim.set_params(**fields)
        if 'sample_rate' in changes:
            self.sample_rate = float(changes['sample_rate'])
            self._period_ns = period_ns(self.sample_rate)
            if self._timer is not None and self.clock_mode == 'realtime':
                self._restart_realtime_timer()
        if 'command_timeout' in changes:
            self.command_timeout = float(changes['command_timeout'])
            if self._timer is not None and self.clock_mode == 'lockstep':
                self._restart_watchdog()

    def _check_arm(self, config: DeviceConfig) -> None:
        arm = ArmModel(config.urdf_path or None)
        for name, actual in (('arm.link_lengths', arm.link_lengths),
                             ('arm.link_masses', arm.link_masses)):
            given = self.params[name]
            if len(given) != 2 or not np.allclose(given, actual, rtol=0, atol=1e-9):
                raise DeviceSimError(
                    f'{NODE_NAME}: {name} = {list(given)} differs from the URDF '
                    f'{arm.urdf_path} ({list(actual)}); change the URDF instead'
                )

    # --- messages --------------------------------------------------------------------------------
    def _make_messages(self) -> None:
        # The constant fields of the published messages; each sample gets new messages (the
        # in-process subscribers hold them, haptic_common.intra).
        self._joint_names = list(JOINT_NAMES)
        self._channel_names = list(CHANNEL_NAMES)
        self._full_scale_v = float(self.sim.gauge.full_scale_v)
        self._resolution_bits = int(self.sim.gauge.adc_bits)

    def _publish(self) -> None:
        # A topic without subscribers is not built (a later subscriber gets the next sample).
        s = self.sim.sample
        ns = self.stamp_ns
        if self.clock_mode == 'lockstep':
            for listener in self.clock_listeners:
                listener(ns)
            if self._pub_clock.get_subscription_count():
                self._pub_clock.publish(build(ClockMsg, clock=time_msg(ns)))
        if s.grip != self._grip_sent:
            self._publish_grip(bool(s.grip), ns)
        if self._pub_joints.get_subscription_count():
            self._pub_joints.publish(build(
                JointState, header=header(ns), name=self._joint_names,
                position=s.position.tolist(), velocity=s.velocity.tolist(),
                effort=s.effort.tolist()))
        if self._pub_raw.get_subscription_count():
            self._pub_raw.publish(build(
                AnalogReading, header=header(ns, TOOL_FRAME), channel_names=self._channel_names,
                full_scale_v=self._full_scale_v, resolution_bits=self._resolution_bits,
                voltage=s.volts.tolist(), counts=s.counts.tolist()))
        if self._pub_truth.get_subscription_count():
            self._publish_truth(s, ns)
        if self._pub_timing.get_subscription_count():
            self._pub_timing.publish(build(
                LoopTiming, header=header(ns), clock_mode=self.clock_mode, sample=self.k,
                missed_commands=self.missed_commands, deadline_misses=self.deadline_misses,
                lateness=self._lateness, command_age_samples=self._age,
                refused_commands=self.refused_commands, samples_stepped=self.k,
                samples_not_published=self.samples_not_published,
                late_commands=self.late_commands, command_timeouts=self.command_timeouts))

    def _publish_grip(self, grip: bool, ns: int) -> None:
        self._pub_grip.publish(build(Grip, header=header(ns), grip=grip))
        self._grip_sent = grip

    def _publish_truth(self, s, ns: int) -> None:
        self._pub_truth.publish(build(
            DeviceGroundTruth, header=header(ns, 'base_link'), joint_names=self._joint_names,
            position=s.true_position.tolist(), velocity=s.true_velocity.tolist(),
            acceleration=s.true_acceleration.tolist(), motor_torque=s.effort.tolist(),
            friction_torque=s.friction_torque.tolist(), tool_position=_planar(s.tool_position),
            tool_velocity=_planar(s.tool_velocity, vector3),
            tool_acceleration=_planar(s.tool_acceleration, vector3),
            interaction_force=_planar(s.interaction_force, vector3),
            hand_target=_planar(s.hand_target), grip=bool(s.grip)))

    # --- loop ------------------------------------------------------------------------------------
    def start(self) -> bool:
        """Publish sample 1 and begin stepping; False if already started."""
        if self.started:
            return False
        self.started = True
        self.k = 1
        self.stamp_ns = self._period_ns
        if self.clock_mode == 'realtime':
            self.stamp_ns = Clock(clock_type=ClockType.SYSTEM_TIME).now().nanoseconds
        self.sim.reset(t0=self.stamp_ns * 1e-9)
        self._remember_stamp()
        self._age = -1
        if self.clock_mode == 'lockstep':
            self._waiting = True
            self._wait_since = time.monotonic()
            self._publish()
            self._restart_watchdog()
        else:
            self._publish()
            self._restart_realtime_timer()
            # The deadlines are the timer's own grid: set after it exists (publishing and
            # creating it would otherwise put every tick that much past its deadline).
            self._next_deadline = time.monotonic_ns() + self._period_ns
        return True

    def _on_start(self, request: Trigger.Request, response: Trigger.Response):  # noqa: ARG002
        response.success = self.start()
        response.message = (
            f'{self.clock_mode} loop started at {self.sample_rate:g} Hz'
            if response.success else 'already started'
        )
        return response

    def _restart_watchdog(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
        self._timer = self.create_timer(
            self.command_timeout / WATCHDOG_CHECKS_PER_TIMEOUT, self._on_watchdog,
            clock=self._steady,
        )

    def _restart_realtime_timer(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
        self._timer = self.create_timer(
            self._period_ns * 1e-9, self._on_realtime_tick, clock=self._steady
        )

    def _remember_stamp(self) -> None:
        self._stamp_to_k[self.stamp_ns] = self.k
        if len(self._stamp_to_k) > STAMP_MEMORY:
            self._stamp_to_k.pop(next(iter(self._stamp_to_k)))

    def _step(self, tau: np.ndarray | None, command_sample: int | None = None,
              publish: bool = True) -> None:
        # Sample k of the node is sample k - 1 of the simulator (whose reset() is sample 0).
        restarts = self.sim.restarts
        s = self.sim.update(tau, self._period_ns * 1e-9, command_sample)
        if self.sim.restarts != restarts:
            self.get_logger().error(
                f'sample {self.k + 1}: the simulated arm diverged (restarts: '
                f'{self.sim.restarts}); it restarts at rest at its initial position',
                throttle_duration_sec=5.0)
        self.k += 1
        self.stamp_ns += self._period_ns
        self._age = s.applied_command_age
        if publish:
            self._publish()
        else:
            self.samples_not_published += 1

    def _valid_command(self, msg: JointState) -> np.ndarray | None:
        try:
            (effort,) = joint_state_by_name(msg, JOINT_NAMES, ('effort',), exact=True)
        except JointOrderError:
            self.refused_commands += 1
            return None
        if not all_finite(effort):
            self.refused_commands += 1  # a NaN or an infinity would poison the arm's state
            return None
        return effort

    def _on_command(self, msg: JointState, stamp: int | None = None) -> None:
        if stamp is None:  # a command given directly (a paused sample's, tests)
            stamp = stamp_to_ns(msg.header.stamp)
        if self.clock_mode == 'lockstep':
            if not self._waiting or stamp != self.stamp_ns:
                self.refused_commands += 1
                return
            if self.paused:
                self._pending.append(msg)
                return
            tau = self._valid_command(msg)
            if tau is None:
                return
            self._waiting = False
            self._step(tau)
            self._waiting = True
            self._wait_since = time.monotonic()
        else:
            k_cmd = self._stamp_to_k.get(stamp)
            if k_cmd is None:
                self.refused_commands += 1
                return
            tau = self._valid_command(msg)
            if tau is not None and (self._latest_cmd is None or k_cmd > self._latest_cmd[0]):
                self._latest_cmd = (k_cmd, tau)

    @property
    def pending_command(self) -> bool:
        """Lockstep: True when the command of the held sample arrived during a pause."""
        return bool(self._pending)

    def resume(self, pause_at: int | None = None) -> None:
        """Lockstep: go on stepping, up to sample ``pause_at`` (None: without end).

        While paused, the commands stamped with the held sample are kept and handled here in
        their order, so a run that is paused and resumed gives the same samples as one that is not.
        """
        self.pause_at = pause_at
        if self._pending and not self.paused:
            pending, self._pending = self._pending, []
            self._wait_since = time.monotonic()
            for msg in pending:
                self._on_command(msg)

    def _on_watchdog(self) -> None:
        if self.paused:
            self._wait_since = time.monotonic()
            return
        if self._waiting and time.monotonic() - self._wait_since > self.command_timeout:
            self.missed_commands += 1
            self.get_logger().warning(
                f'no torque command for t = {self.stamp_ns} ns within {self.command_timeout} s '
                f'(missed: {self.missed_commands}); stepping with zero torque',
                throttle_duration_sec=5.0,
            )
            self._waiting = False
            self._step(None)
            self._waiting = True
            self._wait_since = time.monotonic()

    def _on_realtime_tick(self) -> None:
        now = time.monotonic_ns()
        steps = 0
        while now >= self._next_deadline and steps < MAX_CATCH_UP:
            lateness_ns = now - self._next_deadline
            self._lateness = lateness_ns * 1e-9
            if lateness_ns > self._period_ns:
                self.deadline_misses += 1
            # Only the newest due sample is published: the graph answers the newest state, an
            # older one published now would only be answered too late.
            publish = now < self._next_deadline + self._period_ns or steps == MAX_CATCH_UP - 1
            if self._latest_cmd is None:
                self._step(None, publish=publish)
            else:
                k_cmd, tau = self._latest_cmd
                if (self.k - k_cmd) * self._period_ns * 1e-9 > self.command_timeout:
                    self.command_timeouts += 1
                    self._step(None, publish=publish)
                else:
                    self._step(tau, command_sample=k_cmd - 1, publish=publish)
                    if self._age > 0:
                        self.late_commands += 1
            self._remember_stamp()
            self._next_deadline += self._period_ns
            steps += 1
            now = time.monotonic_ns()
        if now >= self._next_deadline + self._period_ns * MAX_CATCH_UP:
            skipped = (now - self._next_deadline) // self._period_ns
            self.deadline_misses += int(skipped)
            self._next_deadline += int(skipped) * self._period_ns

    def _on_target(self, msg: PointStamped) -> None:
        try:
            self.sim.set_operator_target((msg.point.x, msg.point.y))
        except DeviceSimError as err:
            self.get_logger().warning(f'operator/target refused: {err}')

    def _on_wrench(self, msg: WrenchStamped) -> None:
        try:
            self.sim.set_operator_force((msg.wrench.force.x, msg.wrench.force.y))
        except DeviceSimError as err:
            self.get_logger().warning(f'operator/wrench refused: {err}')


def main(args=None) -> None:
    """Entry point of ``device_node``."""
    run_node(lambda: DeviceNode(), args)


if __name__ == '__main__':
    main()
