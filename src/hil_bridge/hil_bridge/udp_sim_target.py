"""udp_sim_target: a simulated real-time I/O target behind the UDP protocol (no ROS).

It runs the simulated device's core (:class:`haptic_device_sim.device.DeviceSimulator`, the one
``device_node`` runs) and speaks the target's side of :mod:`hil_bridge.udp_protocol`, so that
``udp_rig_node`` can be tested and demonstrated on loopback exactly as it would run against a
lab's target. It sends its state frames to the address of the newest command frame it received.

- ``lockstep`` (default): a command frame answering the current state applies its D/A codes over
  one sample period (zero torque when its enable flag is clear), the device steps and the next
  state is sent at once. A hello (state sequence 0xFFFFFFFF) is answered with the current state.
  When no command comes within ``command_timeout`` seconds the step is taken with zero torque
  and counted as missed, as ``device_node`` does.
- ``realtime``: steps on the wall clock at ``sample_rate``, applying the newest command; when
  that command is older than ``command_timeout`` seconds (the rig, the link or the graph fell
  silent) it steps with zero torque and counts the sample (``stale_commands``), as a real
  amplifier's watchdog does.

It speaks protocol version 1, or version 2 (HMAC-SHA256 under a shared key) when given a key
(``--auth-key-file``): then command frames without a valid tag are refused and counted
(``corrupt_frames``) and never move the motors. For tests it can drop and duplicate frames at
given rates (seeded), in both directions (:class:`FaultyLink`, which a relay between two processes
can apply on the wire as well), and record the D/A codes it applied at every step (``--record``).

Usage::

    udp_sim_target --params-file share/haptic_device_sim/config/device.yaml --port 47800
"""

from __future__ import annotations

import argparse
import math
import socket
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hil_bridge.udp_protocol import (
    FLAG_ENABLE,
    FLAG_ENABLED,
    FLAG_LOCKSTEP,
    NO_SEQUENCE,
    EncoderUnwrapper,
    FrameError,
    StateFrame,
    decode_command,
    encode_state,
    load_key,
)

__all__ = ['DeviceTargetModel', 'SimTarget', 'TargetSample', 'LinkFaults', 'FaultyLink', 'main',
           'device_config_from_params_file']

DEFAULT_PORT = 47800
MODES = ('lockstep', 'realtime')
MAX_DATAGRAM = 2048
# Longest block on the socket before the loop looks at its deadlines and stop request [s].
POLL_S = 0.005


@dataclass(frozen=True)
class TargetSample:
    """What the target's boards read at one sample."""

    time_ns: int
    encoder_counts: tuple[int, int]
    adc_counts: tuple[int, int]


@dataclass(frozen=True)
class LinkFaults:
    """Faults injected on the link: probabilities per frame, seeded."""

    drop_rate: float = 0.0
    duplicate_rate: float = 0.0
    seed: int = 0
    corrupt_rate: float = 0.0  # state frames with one byte flipped
    reorder_rate: float = 0.0  # state frames held back and sent after the next one


class FaultyLink:
    """What a link with :class:`LinkFaults` does to datagrams (one seeded random stream).

    :meth:`outgoing` gives the datagrams that leave for one frame sent (none when it is lost or
    held back to be sent after the next one; two for a duplicate; a byte flipped when corrupt);
    :meth:`drop_incoming` says whether a frame received is lost. ``faults`` may be replaced while
    the link runs (a fault window); the random stream goes on. The target uses it on its own
    socket; a relay between two processes on the wire between them.
    """

    def __init__(self, faults: LinkFaults | None = None) -> None:
        self.faults = faults or LinkFaults()
        self._rng = np.random.default_rng(self.faults.seed)
        self._held: bytes | None = None
        self.frames_dropped = 0
        self.frames_duplicated = 0
        self.frames_corrupted = 0
        self.frames_reordered = 0
        self.commands_dropped = 0

    def outgoing(self, data: bytes) -> list[bytes]:
        """The datagrams to send now for the frame ``data``."""
        f = self.faults
        if f.drop_rate and self._rng.random() < f.drop_rate:
            self.frames_dropped += 1
            return []
        if f.corrupt_rate and self._rng.random() < f.corrupt_rate:
            i = int(self._rng.integers(0, len(data)))
            data = data[:i] + bytes([data[i] ^ 0x10]) + data[i + 1:]
            self.frames_corrupted += 1
        if f.reorder_rate and self._held is None and self._rng.random() < f.reorder_rate:
            self._held = data  # sent after the next frame
            self.frames_reordered += 1
            return []
        copies = 2 if (f.duplicate_rate and self._rng.random() < f.duplicate_rate) else 1
        self.frames_duplicated += copies - 1
        out = [data] * copies
        if self._held is not None:
            out.append(self._held)
            self._held = None
        return out

    def drop_incoming(self) -> bool:
        """True when a frame received is lost (counted in ``commands_dropped``)."""
        if self.faults.drop_rate and self._rng.random() < self.faults.drop_rate:
            self.commands_dropped += 1
            return True
        return False


class DeviceTargetModel:
    """The simulated device stepped as the target's I/O boards see it.

    Args:
        simulator: a :class:`haptic_device_sim.device.DeviceSimulator`.
        sample_rate: sample rate [Hz]; sample 1 is at ``t_1 = 1 / sample_rate`` as in device_node.
    """

    def __init__(self, simulator, sample_rate: float = 1000.0) -> None:
        self.sim = simulator
        self.period_ns = int(round(1e9 / sample_rate))
        self.dac_lsb = np.asarray(simulator.motor.dac_lsb, dtype=float)
        self.resolution = np.asarray(simulator.joints.resolution, dtype=float)
        self.time_ns = 0

    def _read(self, s) -> TargetSample:
        counts = np.rint(np.asarray(s.position) / self.resolution).astype(np.int64)
        return TargetSample(self.time_ns, (int(counts[0]), int(counts[1])),
                            (int(s.counts[0]), int(s.counts[1])))

    def reset(self) -> TargetSample:
        """Initial state, sample 1."""
        self.time_ns = self.period_ns
        return self._read(self.sim.reset(t0=self.time_ns * 1e-9))

    def step(self, dac_codes: Sequence[int] | None) -> TargetSample:
        """Apply the D/A codes (None = zero torque) over one period; the next sample."""
        tau = None if dac_codes is None else np.asarray(dac_codes, dtype=float) * self.dac_lsb
        s = self.sim.update(tau, self.period_ns * 1e-9)
        self.time_ns += self.period_ns
        return self._read(s)


class SimTarget:
    """The target's loop on a UDP socket; :meth:`run` blocks, :meth:`start` runs it in a thread.

    Args:
        model: object with ``reset() -> TargetSample`` and ``step(codes | None) -> TargetSample``.
        port: UDP port to listen on (0 = any free port, see ``port`` after construction).
        mode: 'lockstep' or 'realtime'.
        sample_rate: realtime step rate [Hz].
        command_timeout: lockstep: wait for a command before stepping without one [s];
            realtime: age of the newest command beyond which the step is taken at zero torque.
        counter_bits: width of the encoder counters sent [bits].
        faults: injected drops and duplicates.
        address: local address to bind.
        key: shared key of protocol version 2 (None: version 1).
        record: keep, for every step, its wall time (``time.monotonic()``), the D/A codes
            applied (None: zero torque) and the ``stale_commands`` and ``missed_commands``
            counted so far in ``applied_log``.
    """

    def __init__(
        self,
        model,
        port: int = DEFAULT_PORT,
        mode: str = 'lockstep',
        sample_rate: float = 1000.0,
        command_timeout: float = 1.0,
        counter_bits: int = 24,
        faults: LinkFaults | None = None,
        address: str = '127.0.0.1',
        key: bytes | None = None,
        record: bool = False,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
        if not command_timeout > 0.0:
            raise ValueError(f'command_timeout must be > 0 s, got {command_timeout}')
        self.model = model
        self.key = key
        self.mode = mode
        self.period_s = 1.0 / float(sample_rate)
        self.command_timeout = float(command_timeout)
        self.wrap = EncoderUnwrapper(counter_bits).wrap
        self.link = FaultyLink(faults)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((address, port))
        self.sock.settimeout(POLL_S)
        self.port = self.sock.getsockname()[1]
        self.host: tuple[str, int] | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.sequence = 0
        self.sample = model.reset()
        self.applied = NO_SEQUENCE
        self.missed_commands = 0
        self.steps = 0
        self.commands_received = 0
        self.commands_ignored = 0
        self.corrupt_frames = 0
        self.frames_sent = 0
        self.applied_log: list[tuple[float, tuple[int, int] | None, int, int]] | None = (
            [] if record else None)
        self.enabled = False
        self._latest: tuple[int, tuple[int, int], bool] | None = None
        self._latest_at = 0.0  # realtime: wall time the newest command came [s, monotonic]
        self.stale_commands = 0
        self._taken = NO_SEQUENCE  # realtime: the newest command at the last step [sequence]

    @property
    def faults(self) -> LinkFaults:
        """The faults injected on this target's socket (may be replaced while it runs)."""
        return self.link.faults

    @faults.setter
    def faults(self, faults: LinkFaults) -> None:
        self.link.faults = faults

    frames_dropped = property(lambda self: self.link.frames_dropped)
    frames_duplicated = property(lambda self: self.link.frames_duplicated)
    frames_corrupted = property(lambda self: self.link.frames_corrupted)
    frames_reordered = property(lambda self: self.link.frames_reordered)
    commands_dropped = property(lambda self: self.link.commands_dropped)

    # --- link --------------------------------------------------------------------------------
    def _send_state(self) -> None:
        if self.host is None:
            return
        flags = (FLAG_ENABLED if self.enabled else 0) | (
            FLAG_LOCKSTEP if self.mode == 'lockstep' else 0)
        s = self.sample
        data = encode_state(StateFrame(
            self.sequence, s.time_ns, (self.wrap(s.encoder_counts[0]),
                                       self.wrap(s.encoder_counts[1])),
            s.adc_counts, self.applied, self.missed_commands, flags), self.key)
        for datagram in self.link.outgoing(data):
            try:
                self.sock.sendto(datagram, self.host)
                self.frames_sent += 1
            except OSError:
                return

    def _receive(self, timeout: float):
        """One command frame (or None) within ``timeout`` [s]."""
        self.sock.settimeout(max(timeout, 1e-4))
        try:
            data, addr = self.sock.recvfrom(MAX_DATAGRAM)
        except (TimeoutError, BlockingIOError):
            return None
        except OSError:
            return None
        try:
            frame = decode_command(data, self.key)
        except FrameError:
            self.corrupt_frames += 1
            return None
        if self.link.drop_incoming():
            return None
        self.host = addr
        self.commands_received += 1
        return frame

    def _step(self, codes: tuple[int, int] | None, answered: int) -> None:
        if self.applied_log is not None:
            self.applied_log.append((time.monotonic(), None if codes is None else (
                int(codes[0]), int(codes[1])), self.stale_commands, self.missed_commands))
        self.sample = self.model.step(codes)
        self.applied = answered
        self.sequence = (self.sequence + 1) % 2**32
        self.steps += 1
        self._send_state()

    # --- loops -------------------------------------------------------------------------------
    def _run_lockstep(self) -> None:
        waiting_since = time.monotonic()
        while not self._stop.is_set():
            frame = self._receive(POLL_S)
            if frame is None:
                if self.host is not None and (
                        time.monotonic() - waiting_since > self.command_timeout):
                    self.missed_commands += 1
                    self._step(None, NO_SEQUENCE)
                    waiting_since = time.monotonic()
                continue
            self.enabled = bool(frame.flags & FLAG_ENABLE)
            if frame.state_sequence == NO_SEQUENCE:
                self._send_state()
                waiting_since = time.monotonic()
                continue
            if frame.state_sequence != self.sequence:
                self.commands_ignored += 1
                continue
            self._step(frame.dac_counts if self.enabled else None, frame.state_sequence)
            waiting_since = time.monotonic()

    def _run_realtime(self) -> None:
        deadline = time.monotonic() + self.period_s
        while not self._stop.is_set():
            frame = self._receive(max(0.0, min(POLL_S, deadline - time.monotonic())))
            if frame is not None:
                self.enabled = bool(frame.flags & FLAG_ENABLE)
                if frame.state_sequence == NO_SEQUENCE:
                    continue
                ahead = (self.sequence - frame.state_sequence) % 2**32
                if self._latest is None or ahead < 2**31:
                    self._latest = (frame.state_sequence, frame.dac_counts, self.enabled)
                    self._latest_at = time.monotonic()
            now = time.monotonic()
            if now < deadline:
                continue
            deadline += self.period_s
            if self._latest is not None and self._latest[0] == self._taken:
                self.missed_commands += 1
            stale = self._latest is not None and now - self._latest_at > self.command_timeout
            if stale:
                self.stale_commands += 1
            # A step at zero torque (no command yet, disabled, stale) reports no command applied,
            # so that the rig's effort is what the motors got.
            if self._latest is None or not self.enabled or stale:
                self._step(None, NO_SEQUENCE)
            else:
                self._step(self._latest[1], self._latest[0])
            self._taken = NO_SEQUENCE if self._latest is None else self._latest[0]
            if now - deadline > 10 * self.period_s:
                deadline = now + self.period_s

    def run(self) -> None:
        """Serve until :meth:`stop`."""
        if self.mode == 'lockstep':
            self._run_lockstep()
        else:
            self._run_realtime()

    def start(self) -> SimTarget:
        """Serve in a background thread; returns self."""
        self._thread = threading.Thread(target=self.run, name='udp_sim_target', daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close the socket."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.sock.close()

    def counts(self) -> dict[str, int]:
        """Counters of the target since start."""
        return {
            'steps': self.steps, 'missed_commands': self.missed_commands,
            'commands_received': self.commands_received,
            'commands_ignored': self.commands_ignored, 'commands_dropped': self.commands_dropped,
            'frames_sent': self.frames_sent, 'frames_dropped': self.frames_dropped,
            'frames_duplicated': self.frames_duplicated, 'corrupt_frames': self.corrupt_frames,
            'frames_corrupted': self.frames_corrupted, 'frames_reordered': self.frames_reordered,
            'stale_commands': self.stale_commands,
        }


def device_config_from_params_file(path: str | None, node_name: str = 'haptic_device'):
    """DeviceConfig and sample rate of a device params file (what device_node would be given).

    The file over the device's declared defaults (:data:`haptic_device_sim.params.DEVICE`, the
    torque limits the shipped URDF's, as the node's); no file: the defaults alone.
    """
    from haptic_common.ros_util import params_file_values
    from haptic_device_sim.device import DeviceConfig
    from haptic_device_sim.params import DEVICE, FIELDS  # parameter name -> DeviceConfig field

    if not path:
        values = {n: v for n, v in DEVICE.defaults().items() if v is not None}
    else:
        values = params_file_values(path, DEVICE, node_name=node_name)
    fields = {FIELDS[name]: tuple(value) if isinstance(value, list) else value
              for name, value in values.items() if name in FIELDS}
    return DeviceConfig(**{**DeviceConfig().__dict__, **fields}), float(values['sample_rate'])


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog='udp_sim_target', description=__doc__.splitlines()[0])
    ap.add_argument('--params-file', default='', help='device params file (haptic_device)')
    ap.add_argument('--address', default='127.0.0.1', help='local address to bind')
    ap.add_argument('--port', type=int, default=DEFAULT_PORT, help='UDP port to listen on')
    ap.add_argument('--mode', choices=MODES, default='lockstep')
    ap.add_argument('--sample-rate', type=float, default=None, help='[Hz] (default: params file)')
    ap.add_argument('--command-timeout', type=float, default=1.0,
                    help='lockstep: wait for a command [s]; realtime: zero torque when the '
                         'newest command is older [s]')
    ap.add_argument('--counter-bits', type=int, default=24, help='encoder counter width [bits]')
    ap.add_argument('--drop-rate', type=float, default=0.0, help='probability per frame')
    ap.add_argument('--duplicate-rate', type=float, default=0.0, help='probability per frame')
    ap.add_argument('--seed', type=int, default=0, help='seed of the injected faults')
    ap.add_argument('--auth-key-file', default='',
                    help='shared key file: protocol version 2 (HMAC-SHA256); default version 1')
    ap.add_argument('--record', default='',
                    help='on exit, write every step as a row of a .npy file: its wall time '
                         '(CLOCK_MONOTONIC) [s], 1 when D/A codes were applied (0: zero torque), '
                         'the two codes, stale_commands and missed_commands so far')
    args = ap.parse_args(list(argv))
    for name in ('drop_rate', 'duplicate_rate'):
        if not 0.0 <= getattr(args, name) < 1.0 or math.isnan(getattr(args, name)):
            ap.error(f'--{name.replace("_", "-")} must be in [0, 1)')
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Run the simulated target until SIGINT or SIGTERM."""
    import signal

    from haptic_device_sim.device import DeviceSimulator

    args = _parse(sys.argv[1:] if argv is None else argv)
    try:
        key = load_key(args.auth_key_file) if args.auth_key_file else None
    except FrameError as exc:
        print(f'udp_sim_target: {exc}', file=sys.stderr)
        return 1
    config, rate = device_config_from_params_file(args.params_file)
    rate = args.sample_rate or rate
    target = SimTarget(
        DeviceTargetModel(DeviceSimulator(config), rate), args.port, args.mode, rate,
        args.command_timeout, args.counter_bits,
        LinkFaults(args.drop_rate, args.duplicate_rate, args.seed), args.address, key,
        record=bool(args.record))
    signal.signal(signal.SIGTERM, lambda *_: target._stop.set())
    # SIGINT too, explicitly: a process started from a shell's background job inherits SIGINT
    # ignored, and Python then raises no KeyboardInterrupt (stop_processes sends SIGINT)
    signal.signal(signal.SIGINT, lambda *_: target._stop.set())
    version = 1 if key is None else 2
    print(f'udp_sim_target: {args.mode} at {rate:g} Hz on {args.address}:{target.port}, '
          f'protocol version {version}',
          flush=True)
    try:
        target.run()
    except KeyboardInterrupt:
        pass
    finally:
        target.stop()
        if args.record:
            np.save(args.record, np.array(
                [(t, 0, 0, 0, s, m) if c is None else (t, 1, *c, s, m)
                 for t, c, s, m in target.applied_log], dtype=float).reshape(-1, 6))
        print(f'udp_sim_target: {target.counts()}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
