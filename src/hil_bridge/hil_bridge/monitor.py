"""``haptic_monitor``: a live terminal view of a running graph, with keys for the lab.

Shows, a few times per second: the loop's achieved rate (device samples per wall second), the
age of the applied command, lateness, deadline misses, missed and refused commands
(``/device/timing``); the guard's state, its last intervention and its counters
(``/torque_guard/status``); the VE's model and parameters (``/virtual_env/state`` and the
parameter events); the controller's variant and predicted saturation (``~/state`` of either
controller); the rendered (VE) against the measured force and their difference.

It only subscribes, best effort, to what the loop already publishes, so the loop does not wait
for it and publishes nothing for it; it works with any graph of the workstation's nodes (one
process, one process per node, ``udp_rig`` on a rig). Keys: ``s`` start the loop (``~/start`` of
``haptic_device`` or ``udp_rig``, once every node with ``~/ready`` answers ready, as
``haptic_ctl start``: the view waits for it, at most ``READY_TIMEOUT_S``; ``--no-wait-ready``
starts at once), ``e`` e-stop (``torque_guard ~/enable false``), ``n`` enable
again, ``p`` set a parameter (``NODE NAME VALUE``, e.g. ``virtual_env K 300``), ``q`` quit. A
refusal is shown with the node's reason.

Under a namespace (``haptic_monitor --namespace /arm1``, or a node created in one) the topics and
the nodes are those of that namespace: relative names resolve in it, parameter events of nodes
elsewhere are ignored; ``/parameter_events`` is global.

The view is a pure function of :class:`LoopView` (:func:`render`), so it is tested without a
terminal; ``haptic_monitor --once S`` prints one frame after S seconds (scripts, a quick look).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ['LoopView', 'MonitorNode', 'main', 'parse_set_command', 'render']

# Refreshes of the terminal per second.
REFRESH_HZ = 4.0
# Wall time after which a source that stopped publishing is shown as silent [s].
STALE_S = 1.0
# Window of the achieved rate and of the force difference [s].
WINDOW_S = 1.0
VE_PARAMS = ('model', 'M', 'B', 'K')
CONTROLLER_PARAMS = {'impedance_controller': ('variant', 'K_F'),
                     'admittance_controller': ('variant',)}
COUNTERS = ('clip', 'nan', 'inf', 'names', 'length', 'stale', 'disabled', 'startup', 'shutdown')
# Longest wait for the graph's readiness before a start [s] (haptic_common.readiness).
READY_TIMEOUT_S = 10.0


@dataclass
class LoopView:
    """What the monitor knows about the graph (filled from messages; ROS-free)."""

    device: str = ''
    clock_mode: str = ''
    sample: int = 0
    deadline_misses: int = 0
    missed_commands: int = 0
    refused_commands: int = 0
    lateness_s: float = 0.0
    command_age: int = 0
    rate_window: deque = field(default_factory=lambda: deque(maxlen=4096))
    guard_enabled: bool | None = None
    intervention: str = ''
    counts: dict = field(default_factory=dict)
    torque_requested: list = field(default_factory=list)
    torque_sent: list = field(default_factory=list)
    torque_limit: list = field(default_factory=list)
    ve_model: str = ''
    ve_params: dict = field(default_factory=dict)
    controller: str = ''
    controller_params: dict = field(default_factory=dict)
    variant: str = ''
    saturation: list = field(default_factory=list)
    f_ve: list = field(default_factory=list)
    f_meas: list = field(default_factory=list)
    f_diff: deque = field(default_factory=lambda: deque(maxlen=20000))
    seen: dict = field(default_factory=dict)
    message: str = ''
    prompt: str | None = None

    def on_timing(self, wall: float, msg) -> None:
        """``/device/timing`` (haptic_msgs/LoopTiming)."""
        self.clock_mode = msg.clock_mode
        self.sample = int(msg.sample)
        self.deadline_misses = int(msg.deadline_misses)
        self.missed_commands = int(msg.missed_commands)
        self.refused_commands = int(msg.refused_commands)
        self.lateness_s = float(msg.lateness)
        self.command_age = int(msg.command_age_samples)
        self.rate_window.append((wall, self.sample))
        self.seen['timing'] = wall

    def on_guard(self, wall: float, msg) -> None:
        """``/torque_guard/status`` (haptic_msgs/GuardStatus)."""
        self.guard_enabled = bool(msg.enabled)
        self.intervention = msg.intervention
        self.counts = {name: int(getattr(msg, f'count_{name}')) for name in COUNTERS}
        self.torque_requested = list(msg.torque_requested)
        self.torque_sent = list(msg.torque_sent)
        self.torque_limit = list(msg.torque_limit)
        self.seen['guard'] = wall

    def on_ve_state(self, wall: float, msg) -> None:
        """``/virtual_env/state`` (haptic_msgs/VirtualEnvState)."""
        self.ve_model = msg.model
        self.seen['ve'] = wall

    def on_controller(self, wall: float, name: str, msg) -> None:
        """``/<name>/state`` (haptic_msgs/ControllerState)."""
        self.controller = name
        self.variant = msg.variant
        self.saturation = [bool(v) for v in msg.saturation_predicted]
        self.seen['controller'] = wall

    def on_force(self, wall: float, which: str, stamp_ns: int, force) -> None:
        """A force sample, ``which`` = ``'ve'`` or ``'meas'`` [N, base_link]."""
        value = [float(force.x), float(force.y)]
        if which == 've':
            self.f_ve, self._ve_stamp = value, stamp_ns
        else:
            self.f_meas, self._meas_stamp = value, stamp_ns
        if getattr(self, '_ve_stamp', None) == getattr(self, '_meas_stamp', -1):
            d = math.hypot(self.f_meas[0] - self.f_ve[0], self.f_meas[1] - self.f_ve[1])
            self.f_diff.append((wall, d))
        self.seen[f'force_{which}'] = wall

    def on_parameters(self, node: str, values: dict[str, Any]) -> None:
        """Parameter values of a node (from a parameter event or a get)."""
        name = node.rsplit('/', 1)[-1]
        if name == 'virtual_env':
            self.ve_params.update({k: v for k, v in values.items() if k in VE_PARAMS})
        elif name in CONTROLLER_PARAMS:
            keep = CONTROLLER_PARAMS[name]
            self.controller_params.setdefault(name, {}).update(
                {k: v for k, v in values.items() if k in keep})

    def rate_hz(self, now: float) -> float | None:
        """Device samples per wall second over the last :data:`WINDOW_S`."""
        recent = [(w, k) for w, k in self.rate_window if now - w <= WINDOW_S]
        if len(recent) < 2 or recent[-1][0] <= recent[0][0]:
            return None
        return (recent[-1][1] - recent[0][1]) / (recent[-1][0] - recent[0][0])

    def force_rms(self, now: float) -> float | None:
        """RMS of ``|F_meas - F_VE|`` at common stamps over the last :data:`WINDOW_S` [N]."""
        d = [v for w, v in self.f_diff if now - w <= WINDOW_S]
        return float(np.sqrt(np.mean(np.square(d)))) if d else None


def _vec(values, digits=2, unit='') -> str:
    if not values:
        return '-'
    return '[' + ', '.join(f'{v:{digits + 5}.{digits}f}' for v in values) + ']' + unit


def _num(value) -> str:
    if isinstance(value, float):
        return f'{value:g}'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_num(v) for v in value) + ']'
    return str(value)


def render(view: LoopView, now: float, width: int = 100) -> str:
    """One frame of the monitor as text (``width`` columns)."""
    def silent(key):
        seen = view.seen.get(key)
        return seen is None or now - seen > STALE_S

    lines = []
    head = f'haptic_monitor  {view.device or "(no device found)"}'
    if view.clock_mode:
        head += f'  {view.clock_mode}'
    head += f'  sample {view.sample}'
    lines.append(head)
    lines.append('keys: s start  e e-stop  n enable  p set parameter  q quit')
    rate = view.rate_hz(now)
    if silent('timing'):
        since = ('yet' if 'timing' not in view.seen
                 else f'for {now - view.seen["timing"]:.1f} s')
        lines.append(f'LOOP   silent: no /device/timing {since} (not started? press s)')
    else:
        lines.append(f'LOOP   rate {rate:.1f} Hz' if rate is not None else 'LOOP   rate -')
        lines[-1] += (f'   command age {view.command_age} samples   lateness '
                      f'{1e3 * view.lateness_s:.2f} ms   deadline misses {view.deadline_misses}'
                      f'   missed commands {view.missed_commands}   refused '
                      f'{view.refused_commands}')
    if view.guard_enabled is None:
        lines.append('GUARD  no /torque_guard/status')
    else:
        state = 'ENABLED' if view.guard_enabled else 'E-STOP (torque zero)'
        counts = '  '.join(f'{k} {v}' for k, v in view.counts.items() if v or k in (
            'clip', 'nan', 'stale'))
        lines.append(f'GUARD  {state}   last intervention {view.intervention or "none"}   '
                     f'{counts}{"   (silent)" if silent("guard") else ""}')
        lines.append(f'       torque requested {_vec(view.torque_requested)} Nm   sent '
                     f'{_vec(view.torque_sent)} Nm   limits {_num(view.torque_limit)} Nm')
    params = '  '.join(f'{k} {_num(view.ve_params[k])}' for k in VE_PARAMS[1:]
                       if k in view.ve_params)
    model = view.ve_model or view.ve_params.get('model', '-')
    lines.append(f'VE     model {model}   {params}{"   (silent)" if silent("ve") else ""}')
    if view.controller:
        cparams = view.controller_params.get(view.controller, {})
        extra = '  '.join(f'{k} {_num(v)}' for k, v in cparams.items() if k != 'variant')
        sat = ', '.join(f'joint{j + 1} {"SATURATED" if s else "ok"}'
                        for j, s in enumerate(view.saturation)) or '-'
        lines.append(f'CTRL   {view.controller}  variant {view.variant}  {extra}   '
                     f'saturation predicted: {sat}')
    else:
        lines.append('CTRL   no controller state')
    rms = view.force_rms(now)
    diff = ''
    if view.f_ve and view.f_meas:
        d = math.hypot(view.f_meas[0] - view.f_ve[0], view.f_meas[1] - view.f_ve[1])
        diff = f'   |meas - VE| {d:.2f} N'
        if rms is not None:
            diff += f'   RMS ({WINDOW_S:g} s) {rms:.2f} N'
    lines.append(f'FORCE  rendered (VE) {_vec(view.f_ve, unit=" N")}   measured '
                 f'{_vec(view.f_meas, unit=" N")}{diff}')
    if view.prompt is not None:
        lines.append(f'set> {view.prompt}_   (NODE NAME VALUE, Enter to send, Esc to cancel)')
    elif view.message:
        lines.append(f'> {view.message}')
    return '\n'.join(line[:width] for line in lines)


def parse_set_command(text: str) -> tuple[str, str, str]:
    """``NODE NAME VALUE`` of the ``p`` key (the value may contain spaces, e.g. a list).

    Raises:
        ValueError: fewer than three words.
    """
    parts = text.strip().split(None, 2)
    if len(parts) < 3:
        raise ValueError('type NODE NAME VALUE, e.g. virtual_env K 300')
    return parts[0], parts[1], parts[2]


class MonitorNode:
    """The monitor's rclpy node: subscriptions that fill a :class:`LoopView`, async actions.

    Args:
        node: an rclpy node to put the subscriptions and clients on (spun by the caller).
        spin_once: ``spin_once(timeout_s)`` of the caller's executor, for the readiness wait
            before a start (the wait spins the node while it asks the nodes' ``~/ready``).
        wait_ready: wait for the graph's readiness before a start (False: start at once).
    """

    def __init__(self, node, spin_once=None, wait_ready: bool = True):
        from geometry_msgs.msg import WrenchStamped
        from haptic_msgs.msg import ControllerState, GuardStatus, LoopTiming, VirtualEnvState
        from rcl_interfaces.msg import ParameterEvent
        from rclpy.qos import qos_profile_parameter_events, qos_profile_sensor_data

        # Imported here, not in a callback: its imports (scipy) take seconds on a busy machine.
        from hil_bridge import graph_client

        self._device_nodes = graph_client.DEVICE_NODES
        self._ready_type = graph_client.READY_TYPE
        self.node = node
        self._spin_once = spin_once
        self.wait_ready = wait_ready
        self._namespace = node.get_namespace()
        self.view = LoopView()
        self._param_clients: dict = {}
        self._asked: set = set()
        qos = qos_profile_sensor_data  # best effort: the loop never waits for the monitor
        wall = time.monotonic
        sub = node.create_subscription
        self._subs = [
            sub(LoopTiming, 'device/timing', lambda m: self.view.on_timing(wall(), m), qos),
            sub(GuardStatus, 'torque_guard/status', lambda m: self.view.on_guard(wall(), m),
                qos),
            sub(VirtualEnvState, 'virtual_env/state',
                lambda m: self.view.on_ve_state(wall(), m), qos),
            sub(WrenchStamped, 'virtual_env/wrench', lambda m: self._force('ve', m), qos),
            sub(WrenchStamped, 'force_sensor/wrench', lambda m: self._force('meas', m), qos),
            sub(ParameterEvent, '/parameter_events', self._on_event,
                qos_profile_parameter_events),
        ] + [sub(ControllerState, f'{name}/state',
                 lambda m, n=name: self.view.on_controller(wall(), n, m), qos)
             for name in CONTROLLER_PARAMS]
        self._timer = node.create_timer(0.5, self._discover)

    def _force(self, which: str, msg) -> None:
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        self.view.on_force(time.monotonic(), which, stamp, msg.wrench.force)

    def _on_event(self, msg) -> None:
        from rclpy.parameter import parameter_value_to_python

        if msg.node.rsplit('/', 1)[0] != self._namespace.rstrip('/'):
            return  # a node of another namespace (the events topic is global)
        values = {p.name: parameter_value_to_python(p.value)
                  for p in list(msg.new_parameters) + list(msg.changed_parameters)}
        self.view.on_parameters(msg.node, values)

    def _client(self, node: str):
        from rclpy.parameter_client import AsyncParameterClient

        node = self._qualified(node)
        if node not in self._param_clients:
            self._param_clients[node] = AsyncParameterClient(self.node, node)
        return self._param_clients[node]

    def _qualified(self, node: str) -> str:
        """Fully qualified name of ``node``: relative names resolve in the monitor's namespace."""
        return node if node.startswith('/') else self._namespace.rstrip('/') + '/' + node

    def _discover(self) -> None:
        """Find the device node and read the VE's and controllers' parameters once."""
        names = {(ns.rstrip('/') + '/' + n) for n, ns in
                 self.node.get_node_names_and_namespaces() if ns == self._namespace}
        if not self.view.device:
            for name in sorted(names):
                if name.rsplit('/', 1)[-1] in self._device_nodes:
                    self.view.device = name
        for name in sorted(names):
            short = name.rsplit('/', 1)[-1]
            wanted = VE_PARAMS if short == 'virtual_env' else CONTROLLER_PARAMS.get(short)
            if wanted and name not in self._asked:
                client = self._client(name)
                if client.services_are_ready():
                    self._asked.add(name)
                    self._get(name, list(wanted))

    def _get(self, node: str, names: list[str]) -> None:
        from rcl_interfaces.msg import ParameterType
        from rclpy.parameter import parameter_value_to_python

        future = self._client(node).get_parameters(names)

        def done(f):
            if f.exception() is None:
                values = {n: parameter_value_to_python(v) for n, v in
                          zip(names, f.result().values, strict=True)
                          if v.type != ParameterType.PARAMETER_NOT_SET}
                self.view.on_parameters(node, values)
        future.add_done_callback(done)

    def _service(self, name: str, srv_type, request, describe) -> None:
        client = self.node.create_client(srv_type, name)
        if not client.service_is_ready() and not client.wait_for_service(timeout_sec=0.5):
            self.view.message = f'{name} is not available'
            self.node.destroy_client(client)
            return
        future = client.call_async(request)

        def done(f):
            if f.exception() is not None:
                self.view.message = f'{name}: {f.exception()}'
            else:
                self.view.message = describe(f.result())
            self.node.destroy_client(client)
        future.add_done_callback(done)

    def start(self) -> None:
        """``~/start`` of the device or rig."""
        from std_srvs.srv import Trigger

        if not self.view.device:
            self.view.message = 'no haptic_device or udp_rig node found: nothing to start'
            return
        if self.wait_ready:
            refused = self._wait_ready()
            if refused:
                self.view.message = f'start refused, graph not ready: {refused}'
                return
        self._service(f'{self.view.device}/start', Trigger, Trigger.Request(),
                      lambda r: f'start: {r.message}' if r.success
                      else f'start refused: {r.message}')

    def _wait_ready(self) -> str:
        """Wait until every node of the namespace with ``~/ready`` answers ready ('' then).

        Returns why not, otherwise (no such node, not ready within ``READY_TIMEOUT_S``).
        """
        from haptic_common.readiness import ReadinessError, wait_until_ready

        namespace = self._namespace.rstrip('/')
        names = sorted(owner for name, types in self.node.get_service_names_and_types()
                       for owner, _, leaf in [name.rpartition('/')]
                       if leaf == 'ready' and self._ready_type in types
                       and owner.rpartition('/')[0] == namespace)
        if not names:
            return 'no node with a ~/ready service found (haptic_monitor --no-wait-ready ' \
                   'starts without)'
        if self._spin_once is None:
            return 'no executor to wait with (MonitorNode(spin_once=...))'
        try:
            wait_until_ready(self.node, names, self._spin_once, READY_TIMEOUT_S)
        except ReadinessError as exc:
            return str(exc)
        return ''

    def enable(self, on: bool) -> None:
        """``torque_guard/enable`` of the monitor's namespace: false is the e-stop."""
        from std_srvs.srv import SetBool

        self._service(self._qualified('torque_guard/enable'), SetBool,
                      SetBool.Request(data=bool(on)),
                      lambda r: r.message if r.success else f'refused: {r.message}')

    def set_parameter(self, text: str) -> None:
        """``NODE NAME VALUE``: read the current value (for its type), then set it.

        The node's answer, or its refusal with the reason, goes to the message line.
        """
        from rcl_interfaces.msg import ParameterType
        from rclpy.parameter import Parameter, parameter_value_to_python

        from hil_bridge.graph_client import GraphClientError, coerce_value

        try:
            node, name, raw = parse_set_command(text)
        except ValueError as exc:
            self.view.message = str(exc)
            return
        client = self._client(node)
        if not client.services_are_ready():
            self.view.message = f'node {node} does not answer parameter requests'
            return

        def got(f):
            if f.exception() is not None:
                self.view.message = f'{node}: {f.exception()}'
                return
            (value,) = f.result().values
            if value.type == ParameterType.PARAMETER_NOT_SET:
                self.view.message = f'refused: {node} has no parameter {name!r}'
                return
            current = parameter_value_to_python(value)
            try:
                new = raw if isinstance(current, str) else coerce_value(raw, current)
            except GraphClientError as exc:
                self.view.message = f'refused: {exc}'
                return
            try:
                param = Parameter(name, value=new)
            except (TypeError, ValueError) as exc:
                self.view.message = f'refused: {exc}'
                return
            client.set_parameters([param]).add_done_callback(
                lambda s: self._set_done(s, node, name, new))
        client.get_parameters([name]).add_done_callback(got)

    def _set_done(self, future, node, name, value) -> None:
        if future.exception() is not None:
            self.view.message = f'{node}: {future.exception()}'
            return
        (res,) = future.result().results
        if res.successful:
            self.view.message = f'{node} {name} = {_num(value)}'
            self.view.on_parameters(node, {name: value})
        else:
            self.view.message = f'refused: {res.reason}'

    def key(self, ch: str) -> bool:
        """Handle one key press; False to quit."""
        view = self.view
        if view.prompt is not None:
            if ch in ('\n', '\r'):
                text, view.prompt = view.prompt, None
                self.set_parameter(text)
            elif ch == '\x1b':
                view.prompt = None
            elif ch in ('\x7f', '\b'):
                view.prompt = view.prompt[:-1]
            elif ch.isprintable():
                view.prompt += ch
            return True
        if ch == 'q':
            return False
        if ch == 's':
            self.start()
        elif ch == 'e':
            self.enable(False)
        elif ch == 'n':
            self.enable(True)
        elif ch == 'p':
            view.prompt = ''
        return True


def _curses_loop(monitor: MonitorNode, executor) -> None:
    import curses

    def run(screen):
        curses.curs_set(0)
        screen.nodelay(True)
        next_draw = 0.0
        while True:
            executor.spin_once(timeout_sec=0.02)
            try:
                code = screen.get_wch()
            except curses.error:
                code = None
            if code is not None:
                ch = code if isinstance(code, str) else {
                    curses.KEY_BACKSPACE: '\b', curses.KEY_ENTER: '\n'}.get(code, '')
                if ch and not monitor.key(ch):
                    return
            now = time.monotonic()
            if now >= next_draw:
                next_draw = now + 1.0 / REFRESH_HZ
                height, width = screen.getmaxyx()
                screen.erase()
                for i, line in enumerate(render(monitor.view, now, width - 1).splitlines()):
                    if i < height:
                        screen.addstr(i, 0, line)
                screen.refresh()

    curses.wrapper(run)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``haptic_monitor``."""
    parser = argparse.ArgumentParser(prog='haptic_monitor', description=__doc__.splitlines()[0])
    parser.add_argument('--once', type=float, default=None, metavar='SECONDS',
                        help='print one frame after SECONDS and exit (no terminal UI)')
    parser.add_argument('--width', type=int, default=160, help='columns of a --once frame')
    parser.add_argument('--namespace', default='/',
                        help='namespace of the graph to watch (default /)')
    parser.add_argument('--no-wait-ready', action='store_true',
                        help="s calls ~/start without asking the nodes' ~/ready first")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    rclpy.init()
    node = Node('haptic_monitor', namespace=args.namespace, start_parameter_services=False)
    executor = SingleThreadedExecutor()
    monitor = MonitorNode(node, lambda t: executor.spin_once(timeout_sec=t),
                          wait_ready=not args.no_wait_ready)
    executor.add_node(node)
    try:
        if args.once is not None:
            end = time.monotonic() + args.once
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
            print(render(monitor.view, time.monotonic(), args.width))
        elif not sys.stdout.isatty():
            print('haptic_monitor: not a terminal; use --once SECONDS for one frame',
                  file=sys.stderr)
            return 2
        else:
            _curses_loop(monitor, executor)
    except KeyboardInterrupt:
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
