"""``workstation``: the loop's nodes in one process on one executor (a component container).

    ros2 run hil_bridge workstation --ros-args --params-file FILE

runs ``haptic_device`` (simulated) or ``udp_rig`` (a rig's I/O target over UDP), ``force_sensor``,
``virtual_env``, the impedance or the admittance controller, ``torque_guard`` and optionally the
recorder, each as its own node (own name, parameters, services and topics, exactly as with one
process per node: ``ros2 param set /virtual_env K 500``, ``ros2 service call /haptic_device/start
std_srvs/srv/Trigger`` and ``ros2 topic hz /joint_states`` work the same), spun together by one
``EventsExecutor``. Which nodes run comes from the ``workstation`` section of the params file::

    workstation:
      ros__parameters:
        device: haptic_device        # haptic_device | udp_rig
        controller: impedance        # impedance | admittance
        recorder: false              # true: the recorder node too (its section names the bag)

Every other section of the file is a node's, as for ``ros2 run``; it is merged over the node's
shipped ``config/<node>.yaml`` (the values the per-node executables start from), so the file need
only say what differs. The clock mode is the device's (``haptic_device.clock_mode``; a UDP rig
follows its target). In lockstep the nodes' simulated clocks are set by the device directly
(:mod:`haptic_common.shared_clock`), not over ``/clock``.

SIGINT or SIGTERM: the guard sends its final zero-torque command and waits until every subscriber
(the device or the rig) acknowledged it, the executor runs a little longer so the device takes it,
then the nodes are destroyed (``udp_rig`` disables the target's amplifiers). The exit code is 0
when the zero was acknowledged, 1 when it was not.

Namespace: ``--ros-args -r __ns:=/arm1`` (or ``Workstation(..., namespace='/arm1')`` in process)
puts every node in ``/arm1``: ``/arm1/joint_states``, ``/arm1/haptic_device/start``; ``/clock``
stays global. The file's sections still name the nodes without the namespace.

Shipped params files: ``config/workstation_realtime.yaml`` (simulated device on the wall clock at
1 kHz, open-loop impedance on the two springs, hand moving) and ``config/workstation_udp_rig.yaml``
(the UDP rig, e.g. with ``udp_sim_target``).
"""

from __future__ import annotations

import gc
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from haptic_common.params import ParameterError
from haptic_common.ros_params import NodeParameters
from haptic_common.ros_util import START_ERRORS, load_params_file, start_error_line
from haptic_common.shared_clock import SharedSimClock
from hil_bridge import realtime
from hil_bridge.loop_nodes import node_classes, shipped_params
from hil_bridge.params import CONTROLLERS, DEVICES, WORKSTATION

__all__ = ['DEVICES', 'CONTROLLERS', 'Workstation', 'main', 'params_files']

NODE_NAME = 'workstation'
# Executor period between checks for SIGINT/SIGTERM [s].
SPIN_PERIOD_S = 0.1
# After the final zero: spin this long so that the device or the rig takes it [s].
SHUTDOWN_SPIN_S = 0.1


class WorkstationError(ValueError):
    """The workstation's selection of nodes is invalid."""


def params_files(args: Sequence[str]) -> list[Path]:
    """The ``--params-file`` paths of a command line's ``--ros-args`` part."""
    out, inside = [], False
    args = list(args)
    for i, arg in enumerate(args):
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg == '--params-file' and i + 1 < len(args):
            out.append(Path(args[i + 1]))
    return out


class Workstation:
    """The nodes of one workstation in ``context`` (module docstring).

    Args:
        context: an initialised rclpy context.
        files: params files (later ones win); each node's section is merged over its shipped one.
        overrides: ``{node: {param: value}}`` applied last (tests, benchmarks).
        namespace: namespace of every node (default: none, or the command line's ``__ns``).
    """

    def __init__(self, context: Context, files: Sequence[Path] = (),
                 overrides: dict[str, dict[str, Any]] | None = None,
                 namespace: str | None = None) -> None:
        overrides = overrides or {}
        ns = {} if namespace is None else {'namespace': namespace}
        self.node = Node(NODE_NAME, context=context, parameter_overrides=self._params(
            NODE_NAME, files, overrides, shipped=False), **ns)
        try:
            values = NodeParameters(self.node, WORKSTATION).values
            self.realtime_priority, self.cpus = realtime.check(values['realtime_priority'],
                                                               values['cpus'] or ())
            self.cpu_latency_us = int(values['cpu_latency_us'])
        except ParameterError as exc:
            self.node.destroy_node()
            raise WorkstationError(f'workstation.{exc}') from exc
        except ValueError as exc:
            self.node.destroy_node()
            raise WorkstationError(str(exc)) from exc
        except START_ERRORS:
            self.node.destroy_node()
            raise
        device, controller, recorder = values['device'], values['controller'], values['recorder']
        self.names = [device, 'force_sensor', 'virtual_env', f'{controller}_controller',
                      'torque_guard'] + (['recorder'] if recorder else [])
        self.nodes: list[Node] = []
        try:
            classes = node_classes()
            for name in self.names:
                params = self._params(name, files, overrides)
                self.nodes.append(classes[name](context=context, parameter_overrides=params, **ns))
        except Exception:
            self.destroy()
            raise
        self.device = self.nodes[0]
        self.guard = self.nodes[4]
        self.recorder = self.nodes[5] if recorder else None
        self.sim_clock = SharedSimClock()
        if getattr(self.device, 'clock_mode', '') == 'lockstep':
            for node in self.nodes[1:]:
                self.sim_clock.attach(node)
            self.device.clock_listeners.append(self.sim_clock)

    @staticmethod
    def _params(name: str, files: Sequence[Path], overrides: dict[str, dict[str, Any]],
                shipped: bool = True) -> list[Parameter]:
        values = shipped_params(name) if shipped else {}
        for path in files:
            values.update({q.name: q.value for q in load_params_file(path, name)})
        values.update(overrides.get(name, {}))
        return [Parameter(k, value=v) for k, v in values.items()
                if not (isinstance(v, (list, tuple)) and len(v) == 0)]

    def add_to(self, executor) -> None:
        """Add the workstation's nodes to ``executor``."""
        executor.add_node(self.node)
        for node in self.nodes:
            executor.add_node(node)

    def shutdown_zero(self, executor) -> bool:
        """Send the guard's final zero torque; True when every subscriber acknowledged it."""
        acked = self.guard.send_shutdown_zero()
        end = time.monotonic() + SHUTDOWN_SPIN_S
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        return acked

    def destroy(self) -> None:
        """Destroy every node (the recorder closes its bag, udp_rig disables the target)."""
        for node in reversed(self.nodes):
            if node is getattr(self, 'recorder', None) and hasattr(node, 'close_bag'):
                node.close_bag()
            node.destroy_node()
        self.nodes = []
        self.node.destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the workstation until SIGINT or SIGTERM, then zero torque (exit 1 if not acked)."""
    from rclpy.experimental import EventsExecutor

    argv = list(sys.argv if args is None else args)
    context = Context()
    rclpy.init(args=argv, context=context, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []
    # The handlers only note the signal (raising inside a callback would cut a sample short);
    # the loop below ends within SPIN_PERIOD_S.
    signal.signal(signal.SIGINT, lambda signum, frame: stop.append(signum))
    signal.signal(signal.SIGTERM, lambda signum, frame: stop.append(signum))
    station = None
    code = 0
    executor = None
    latency = None  # the held PM QoS request (realtime.hold_cpu_latency), withdrawn at the end
    try:
        # The objects of the imports and of the nodes are kept out of the cyclic garbage
        # collector (gc.freeze): a full collection would scan all of them, some 60 ms with the
        # loop stopped on the development machine. The imports first, collected before the
        # device's clock runs (autostart), then the nodes.
        node_classes()
        gc.collect()
        gc.freeze()
        station = Workstation(context, params_files(argv))
        gc.freeze()
        station.node.get_logger().info(
            f'{gc.get_freeze_count()} objects of the start kept out of the garbage collector')
        if station.realtime_priority or station.cpus:
            # Before the executor exists: its timer thread, which wakes the loop, inherits it
            # (the nodes' DDS threads, started already, keep the normal scheduler).
            try:
                how = realtime.apply(station.realtime_priority, station.cpus)
                station.node.get_logger().info(f'executor thread: {how}')
            except realtime.RealtimeError as exc:
                station.node.get_logger().warning(f'{exc}; the loop runs with normal scheduling')
        if station.cpu_latency_us >= 0:
            try:
                latency = realtime.hold_cpu_latency(station.cpu_latency_us)
                station.node.get_logger().info(
                    f'CPU wake-up latency held at {station.cpu_latency_us} us')
            except realtime.RealtimeError as exc:
                station.node.get_logger().warning(f'{exc}; the CPUs keep their idle states')
        executor = EventsExecutor(context=context)
        station.add_to(executor)
        station.node.get_logger().info(
            f'nodes {", ".join(station.names)} on one executor, '
            f'{getattr(station.device, "clock_mode", "rig")} clock')
        while context.ok() and not stop:
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
    except KeyboardInterrupt:
        pass
    except START_ERRORS as exc:  # a bad selection or a node's bad parameter: one line
        print(start_error_line('workstation', exc), file=sys.stderr)
        code = 2
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if executor is not None and station is not None and station.nodes:
            if not station.shutdown_zero(executor):
                station.node.get_logger().error(
                    'shutdown zero-torque command not acknowledged in time')
                code = 1
            else:
                station.node.get_logger().info('shutdown: zero torque acknowledged')
        if station is not None and station.nodes:
            station.destroy()
        if executor is not None:
            executor.shutdown()
        if latency is not None:
            latency.close()
        rclpy.try_shutdown(context=context)
    return code


def entry() -> None:
    """Console-script entry point."""
    sys.exit(main())


if __name__ == '__main__':
    entry()
