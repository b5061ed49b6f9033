"""udp_rig node: the graph's side of a real rig's real-time I/O target, over UDP.

It replaces ``device_node`` (node ``haptic_device``) on hardware and publishes the same loop
topics, so that the rest of the graph cannot tell which one runs. For every new state frame
(protocol of :mod:`hil_bridge.udp_protocol`, hil_bridge README, "UDP frame"):

- ``/clock`` (when the target reports lockstep stepping), ``/joint_states`` (resolver counts
  unwrapped and converted to [rad]; velocity as the DSP estimates it, the backward difference of
  the quantized position over the target's time step; effort = the torque of the D/A command the
  target applied over the previous step), ``/force_sensor/raw`` (A/D codes and their voltages),
  ``/device/timing`` (haptic_msgs/LoopTiming: sample, commands the target missed, commands
  refused here, age of the applied command), all stamped with the target's time t_k;
- each ``/device/torque_cmd`` stamped t_k is converted to D/A codes and sent back at once.

Only datagrams from the configured target (``target_address``:``target_port``) are taken; others
are counted (``frames_foreign``) and logged with their sender. With ``auth_key_file`` the link
speaks protocol version 2: every frame carries an HMAC-SHA256 tag under the shared key, and frames
without a valid one are refused and counted (``frames_unauthenticated``). The socket binds by
default to the local address of the route to the target (``local_address`` empty), not to every
interface. Frames lost, duplicated, reordered or corrupted are detected by sequence number and CRC
(or tag), counted, and reported on ``/udp_rig/status`` (diagnostic_msgs/DiagnosticArray) every
``status_period_samples`` samples. When the target stays silent for ``target_timeout`` seconds
while it owes a frame (a realtime target always; a lockstep target once its newest state has been
answered, counted from that answer) the loop stops safely: a disabling command (enable = 0,
D/A at zero) is sent, the status turns to ERROR, and nothing is published until ``~/start`` is
called again. On shutdown the same disabling command is sent. The node also offers what
:class:`haptic_common.lockstep.LockstepGraph` needs of a device: it is a
:class:`haptic_common.lockstep.LockstepDevice` (``start()``, ``k``, ``pause_at``, ``resume()``,
``pending_command``).

A receiver thread blocks on the socket and publishes; commands are sent from the executor.
"""

from __future__ import annotations

import array
import socket
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from haptic_msgs.msg import AnalogReading, LoopTiming
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from haptic_common import intra
from haptic_common.joints import JointOrderError, joint_state_by_name
from haptic_common.lockstep import LockstepHold
from haptic_common.readiness import add_ready_service
from haptic_common.ros_params import NodeParameters
from haptic_common.ros_util import (
    PUBLISHER_DEPTH,
    ns_to_stamp,
    refuse_unnamed_parameters,
    run_node,
    stamp_to_ns,
)
from haptic_device_sim.arm import JOINT_NAMES, TOOL_FRAME, urdf_torque_limits
from hil_bridge.errors import SignalLayerError
from hil_bridge.params import DEFAULT_HOST_PORT, DEFAULT_TARGET_PORT, UDP_RIG
from hil_bridge.udp_protocol import (
    FLAG_ENABLE,
    FLAG_LOCKSTEP,
    NO_SEQUENCE,
    CommandFrame,
    EncoderUnwrapper,
    FrameError,
    RigConversion,
    SequenceTracker,
    decode_state,
    encode_command,
    load_key,
)

__all__ = ['UdpRigNode', 'main', 'route_address', 'DEFAULT_TARGET_PORT', 'DEFAULT_HOST_PORT']

NODE_NAME = 'udp_rig'
CHANNEL_NAMES = ('fx', 'fy')
# Receiver thread: longest block on the socket before it looks at silence and stop requests [s].
RECV_POLL_S = 0.02
# A "hello" is repeated at this period until the target answers [s].
HELLO_PERIOD_S = 0.1
# Stamps of recent samples remembered to accept a command of one of them [samples].
STAMP_MEMORY = 1000
MAX_DATAGRAM = 2048


class UdpRigNode(LockstepHold, Node):
    """The ``udp_rig`` node (module docstring). Keyword arguments go to ``rclpy.node.Node``."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        refuse_unnamed_parameters(self)
        add_ready_service(self)  # ~/ready: haptic_common.readiness
        self.params = NodeParameters(self, UDP_RIG, defaults={
            'motor.torque_limits': [float(x) for x in urdf_torque_limits()]})
        p = self.get_parameter
        try:
            self.conversion = RigConversion(
                counts_per_rev=tuple(int(n) for n in p('resolver.counts_per_rev').value),
                adc_bits=int(p('force_sensor.adc_bits').value),
                adc_full_scale_v=float(p('force_sensor.adc_full_scale_v').value),
                dac_bits=int(p('motor.dac_bits').value),
                torque_limits=tuple(float(x) for x in p('motor.torque_limits').value),
            )
            self._unwrap = [EncoderUnwrapper(int(p('resolver.counter_bits').value))
                            for _ in JOINT_NAMES]
            key_file = str(p('auth_key_file').value)
            self.key = load_key(key_file) if key_file else None
        except FrameError as exc:
            raise SignalLayerError(f'{NODE_NAME}: invalid parameters: {exc}') from exc
        self.target = (_resolve(str(p('target_address').value)), int(p('target_port').value))
        self.target_timeout = float(p('target_timeout').value)
        self.status_period = int(p('status_period_samples').value)

        self._pub_clock = intra.create_publisher(self, ClockMsg, '/clock', PUBLISHER_DEPTH)
        # Published from the receive thread; in process the subscribers get them on their
        # executor's thread (haptic_common.intra).
        self._pub_joints = intra.create_publisher(self, JointState, 'joint_states',
                                                  PUBLISHER_DEPTH)
        self._pub_raw = intra.create_publisher(self, AnalogReading, 'force_sensor/raw',
                                               PUBLISHER_DEPTH)
        self._pub_timing = intra.create_publisher(self, LoopTiming, 'device/timing',
                                                  PUBLISHER_DEPTH)
        self._pub_status = intra.create_publisher(
            self, DiagnosticArray, 'udp_rig/status', PUBLISHER_DEPTH)
        intra.create_subscription(self, JointState, 'device/torque_cmd', self._on_command, 10)
        self.create_service(Trigger, '~/start', self._on_start)

        self._lock = threading.RLock()
        self.tracker = SequenceTracker()
        self.corrupt_frames = 0
        self.foreign_frames = 0
        self.unauthenticated_frames = 0
        self.refused_commands = 0
        self.commands_sent = 0
        self.target_missed_commands = 0
        self.late_commands = 0  # samples whose applied command was older than the previous one
        self.silences = 0
        self.started = False
        self.silent = False
        self.k = 0
        self.stamp_ns = 0
        self.pause_at: int | None = None
        self._pending: JointState | None = None
        self._cmd_seq = 0
        self._last_seq: int | None = None
        self._commanded_seq: int | None = None
        self._stamp_to_seq: dict[int, int] = {}
        self._sent_torque: dict[int, np.ndarray] = {}
        self._prev: tuple[int, np.ndarray] | None = None
        self._last_rx = 0.0
        self._last_hello = 0.0
        self._last_cmd_time = 0.0
        self._lockstep = False

        local = str(p('local_address').value) or route_address(self.target)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((local, int(p('local_port').value)))
        except OSError as exc:
            self._sock.close()
            raise SignalLayerError(
                f'{NODE_NAME}: cannot bind {local}:{p("local_port").value}: {exc.strerror} '
                '(local_address must be an address of this host, local_port a free port)') from exc
        self._sock.settimeout(RECV_POLL_S)
        self.local_address, self.local_port = self._sock.getsockname()[:2]
        self._running = True
        self._thread = threading.Thread(target=self._receive_loop, name='udp_rig_rx', daemon=True)
        self._thread.start()
        if p('autostart').value:
            self.start()

    # --- LockstepGraph's view of a device --------------------------------------------------------
    def start(self) -> bool:
        """Register with the target and begin publishing its samples; False if running."""
        with self._lock:
            if self.started and not self.silent:
                return False
            self.started = True
            self.silent = False
            self._last_rx = time.monotonic()
            self._send_hello()
        return True

    def _on_start(self, request: Trigger.Request, response: Trigger.Response):  # noqa: ARG002
        response.success = self.start()
        response.message = (f'exchanging frames with {self.target[0]}:{self.target[1]}'
                            if response.success else 'already started')
        return response

    @property
    def pending_command(self) -> bool:
        """True when the command of the held sample arrived during a pause."""
        return self._pending is not None

    def resume(self, pause_at: int | None = None) -> None:
        """Go on, up to sample ``pause_at`` (None: without end); sends a held command."""
        with self._lock:
            self.pause_at = pause_at
            msg = None
            if self._pending is not None and not self.paused:
                msg, self._pending = self._pending, None
        if msg is not None:
            self._on_command(msg)

    # --- link ------------------------------------------------------------------------------------
    def link_counts(self) -> dict[str, int]:
        """Counters of the link since start."""
        t = self.tracker
        return {
            'frames_received': t.received, 'frames_lost': t.lost,
            'frames_duplicated': t.duplicated, 'frames_reordered': t.reordered,
            'frames_corrupt': self.corrupt_frames, 'frames_foreign': self.foreign_frames,
            'frames_unauthenticated': self.unauthenticated_frames,
            'commands_sent': self.commands_sent,
            'commands_refused': self.refused_commands,
            'target_missed_commands': self.target_missed_commands, 'silences': self.silences,
        }

    def _send(self, frame: CommandFrame) -> None:
        try:
            self._sock.sendto(encode_command(frame, self.key), self.target)
        except OSError as exc:
            self.get_logger().error(f'cannot send to {self.target}: {exc}',
                                    throttle_duration_sec=1.0)

    def _next_cmd_seq(self) -> int:
        seq = self._cmd_seq
        self._cmd_seq = (self._cmd_seq + 1) % 2**32
        return seq

    def _send_hello(self) -> None:
        self._last_hello = time.monotonic()
        self._send(CommandFrame(self._next_cmd_seq(), NO_SEQUENCE, 0, (0, 0), FLAG_ENABLE))

    def _send_disable(self) -> None:
        state = self._last_seq if self._last_seq is not None else NO_SEQUENCE
        self._send(CommandFrame(self._next_cmd_seq(), state, self.stamp_ns, (0, 0), 0))

    def _receive_loop(self) -> None:
        while self._running:
            try:
                data, sender = self._sock.recvfrom(MAX_DATAGRAM)
            except TimeoutError:
                self._check_silence()
                continue
            except OSError:
                if not self._running:
                    return
                time.sleep(RECV_POLL_S)
                continue
            if sender[:2] != self.target:
                self.foreign_frames += 1
                self.get_logger().warning(
                    f'datagram from {sender[0]}:{sender[1]} refused: only the target '
                    f'{self.target[0]}:{self.target[1]} is heard', throttle_duration_sec=1.0)
                continue
            try:
                frame = decode_state(data, self.key)
            except FrameError as exc:
                if self.key is not None:  # the tag cannot tell noise from a forger
                    self.unauthenticated_frames += 1
                else:
                    self.corrupt_frames += 1
                self.get_logger().warning(f'frame refused: {exc}', throttle_duration_sec=1.0)
                continue
            with self._lock:
                if not self.started or self.silent:
                    continue
                self._last_rx = time.monotonic()
                if not self.tracker.accept(frame.sequence):
                    continue
                self._on_state(frame)
            self._check_silence()

    def _check_silence(self) -> None:
        with self._lock:
            if not self.started or self.silent:
                return
            now = time.monotonic()
            if self._last_seq is None and now - self._last_hello > HELLO_PERIOD_S:
                self._send_hello()
            reference = self._last_rx
            if self._lockstep and self._last_seq is not None:
                if self._commanded_seq != self._last_seq:
                    return  # the target waits for our command: it owes us nothing yet
                reference = max(reference, self._last_cmd_time)
            if now - reference <= self.target_timeout:
                return
            self.silent = True
            self.silences += 1
            self._send_disable()
        self.get_logger().error(
            f'target {self.target[0]}:{self.target[1]} silent for {self.target_timeout} s: '
            'loop stopped, amplifiers disabled; call ~/start to resume')
        self._publish_status()

    def _on_state(self, frame) -> None:
        counts = [u.update(c) for u, c in zip(self._unwrap, frame.encoder_counts, strict=True)]
        q = self.conversion.position(counts)
        t = int(frame.time_ns)
        if self._prev is None or t <= self._prev[0]:
            v = np.zeros(len(JOINT_NAMES))
        else:
            v = (q - self._prev[1]) / ((t - self._prev[0]) * 1e-9)
        self._prev = (t, q)
        if frame.applied_sequence == NO_SEQUENCE:
            effort, age = np.zeros(len(JOINT_NAMES)), -1
        else:
            effort = self._sent_torque.get(frame.applied_sequence, np.zeros(len(JOINT_NAMES)))
            age = (frame.sequence - frame.applied_sequence - 1) % 2**32
        self.target_missed_commands = frame.missed_commands
        self._lockstep = bool(frame.flags & FLAG_LOCKSTEP)
        self._last_seq = frame.sequence
        self.stamp_ns = t
        self._stamp_to_seq[t] = frame.sequence
        if len(self._stamp_to_seq) > STAMP_MEMORY:
            self._stamp_to_seq.pop(next(iter(self._stamp_to_seq)))
        stamp = ns_to_stamp(t)
        if frame.flags & FLAG_LOCKSTEP:
            self._pub_clock.publish(ClockMsg(clock=stamp))
        js = JointState()
        js.header.stamp = stamp
        js.name = list(JOINT_NAMES)
        js.position = array.array('d', q.tolist())
        js.velocity = array.array('d', v.tolist())
        js.effort = array.array('d', effort.tolist())
        raw = AnalogReading()
        raw.header.stamp = stamp
        raw.header.frame_id = TOOL_FRAME
        raw.channel_names = list(CHANNEL_NAMES)
        raw.counts = array.array('i', [int(c) for c in frame.adc_counts])
        raw.voltage = array.array('d', self.conversion.voltage(frame.adc_counts).tolist())
        raw.full_scale_v = float(self.conversion.adc_full_scale_v)
        raw.resolution_bits = int(self.conversion.adc_bits)
        tm = LoopTiming()
        tm.header.stamp = stamp
        tm.clock_mode = 'lockstep' if frame.flags & FLAG_LOCKSTEP else 'realtime'
        self.k += 1
        tm.sample = self.k
        tm.missed_commands = frame.missed_commands
        tm.refused_commands = self.refused_commands
        tm.command_age_samples = age
        if age > 0:
            self.late_commands += 1
        # State frames lost on the link are samples the target stepped that were not published.
        tm.samples_not_published = self.tracker.lost
        tm.samples_stepped = self.k + self.tracker.lost
        tm.late_commands = self.late_commands
        self._pub_joints.publish(js)
        self._pub_raw.publish(raw)
        self._pub_timing.publish(tm)
        if self.k % self.status_period == 0:
            self._publish_status()

    def _publish_status(self) -> None:
        counts = self.link_counts()
        st = DiagnosticStatus()
        st.name = f'{self.get_name()}: UDP link to {self.target[0]}:{self.target[1]}'
        st.hardware_id = f'{self.target[0]}:{self.target[1]}'
        if self.silent:
            st.level, st.message = DiagnosticStatus.ERROR, 'target silent: loop stopped'
        elif counts['frames_lost'] or counts['frames_corrupt'] or counts['target_missed_commands']:
            st.level, st.message = DiagnosticStatus.WARN, 'frames lost or commands missed'
        else:
            st.level, st.message = DiagnosticStatus.OK, 'running'
        st.values = [KeyValue(key=k, value=str(v)) for k, v in counts.items()]
        st.values.append(KeyValue(key='sample', value=str(self.k)))
        msg = DiagnosticArray()
        msg.header.stamp = ns_to_stamp(self.stamp_ns)
        msg.status = [st]
        self._pub_status.publish(msg)

    # --- commands --------------------------------------------------------------------------------
    def _valid_effort(self, msg: JointState) -> np.ndarray | None:
        try:
            (effort,) = joint_state_by_name(msg, JOINT_NAMES, ('effort',), exact=True,
                                            unnamed=True)
        except JointOrderError:
            return None
        return effort if np.isfinite(effort).all() else None

    def _on_command(self, msg: JointState) -> None:
        with self._lock:
            stamp = stamp_to_ns(msg.header.stamp)
            seq = self._stamp_to_seq.get(stamp)
            tau = self._valid_effort(msg)
            stale = seq is not None and self._commanded_seq is not None and (
                (seq - self._commanded_seq) % 2**32 == 0
                or (seq - self._commanded_seq) % 2**32 >= 2**31)
            if seq is None or tau is None or stale or not self.started or self.silent:
                self.refused_commands += 1
                return
            if self.paused and seq == self._last_seq:
                self._pending = msg
                return
            codes = self.conversion.dac_codes(tau)
            self._commanded_seq = seq
            self._sent_torque[seq] = self.conversion.torque(codes)
            if len(self._sent_torque) > STAMP_MEMORY:
                self._sent_torque.pop(next(iter(self._sent_torque)))
            self._send(CommandFrame(self._next_cmd_seq(), seq, stamp, codes, FLAG_ENABLE))
            self._last_cmd_time = time.monotonic()
            self.commands_sent += 1

    # --- teardown --------------------------------------------------------------------------------
    def stop(self) -> None:
        """Disable the target's amplifiers and stop the receiver thread."""
        with self._lock:
            if self.started and self._running:
                self._send_disable()
            self.started = False
        self._running = False
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=1.0)
        self._sock.close()

    def destroy_node(self) -> None:
        """Send the disabling command, stop the thread, then destroy the node."""
        if self._running:
            self.stop()
        super().destroy_node()


def _resolve(host: str) -> str:
    try:
        return socket.gethostbyname(host)
    except OSError as exc:
        raise SignalLayerError(f'{NODE_NAME}: target_address {host!r} does not resolve: '
                               f'{exc}') from exc


def route_address(target: tuple[str, int]) -> str:
    """Local IPv4 address of the route to ``target`` (what the kernel would send from)."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.connect(target)  # UDP connect sends nothing: it only picks the route
        return probe.getsockname()[0]
    except OSError as exc:
        raise SignalLayerError(f'{NODE_NAME}: no route to the target {target[0]}:{target[1]}: '
                               f'{exc.strerror}') from exc
    finally:
        probe.close()


def main(args: list[str] | None = None) -> None:
    """Run the udp_rig node until SIGINT or SIGTERM (the target is disabled on the way out)."""
    run_node(UdpRigNode, args, on_shutdown=lambda node: node.stop())


if __name__ == '__main__':
    main()
