"""Small rclpy helpers shared by the workstation's nodes: stamps, parameter descriptors, main()."""

from __future__ import annotations

import fnmatch
import gc
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import rclpy
import yaml
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import (
    InvalidParameterValueException,
    NameValidationException,
    ParameterException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

from haptic_common.joints import JointOrderError, joint_state_by_name
from haptic_common.messages import build, header

# Longest time the spin loop waits before it looks at signals again [s].
SPIN_PERIOD_S = 0.1
# The executor ``run_node`` spins a node process on: ``events`` (rclpy's EventsExecutor, the
# default where rclpy has it) or ``single`` (SingleThreadedExecutor), chosen by this variable.
EXECUTOR_ENV = 'HAPTIC_EXECUTOR'
EXECUTORS = ('events', 'single')
# At shutdown, wall time a node waits for its readers to acknowledge what it published [s].
SHUTDOWN_DELIVERY_S = 2.0
# History depth of the loop's publishers [messages]. Their QoS is reliable keep-last: a writer
# drops its oldest sample once that many are unacknowledged, so a reader in a slower process (the
# recorder of a `--processes` run on a loaded machine) loses samples when it falls that far
# behind; 1000 is the recorder's own subscription depth (with 200, some runs at load 4 to 5 lost
# a few samples on the way to the recorder). The subscriptions of the loop keep their own,
# shallow depth, so no node works through a backlog.
PUBLISHER_DEPTH = 1000

__all__ = [
    'PUBLISHER_DEPTH',
    'JointOrderError',
    'joint_state_by_name',
    'joint_effort_msg',
    'load_params_file',
    'params_section_matches',
    'params_file_values',
    'flatten_params',
    'stamp_to_ns',
    'clock_now_ns',
    'ns_to_stamp',
    'set_stamp',
    'TorqueCommand',
    'descriptor',
    'refuse_unnamed_parameters',
    'deliver_published',
    'run_node',
    'node_executor',
    'EXECUTOR_ENV',
    'start_error_line',
    'START_ERRORS',
]


def stamp_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def clock_now_ns(clock) -> int:
    """``clock.now().nanoseconds`` of an rclpy ``Clock``, without building the ``rclpy.time.Time``.

    ``Clock.now()`` reads the time under the clock's handle, then wraps it in a ``Time`` whose
    constructor checks its arguments: most of the cost when only the integer is wanted.
    """
    handle = clock.handle
    with handle:
        return handle.get_now().nanoseconds


def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds -> builtin_interfaces/Time."""
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def set_stamp(stamp: Time, ns: int) -> Time:
    """Write integer nanoseconds into an existing builtin_interfaces/Time (a reused header)."""
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)
    return stamp


class TorqueCommand:
    """Torque commands of fixed joint names: :func:`joint_effort_msg` with the names kept.

    Each call gives a new message: an in-process subscriber holds what was published
    (:mod:`haptic_common.intra`).
    """

    def __init__(self, names: Sequence[str]) -> None:
        self.names = [str(n) for n in names]

    def __call__(self, stamp_ns: int, effort: Sequence[float]) -> JointState:
        """The message stamped ``stamp_ns`` with ``effort`` [Nm]."""
        return build(JointState, header=header(stamp_ns), name=self.names, position=[],
                     velocity=[], effort=list(map(float, effort)))


def joint_effort_msg(stamp_ns: int, names: Sequence[str], effort: Sequence[float]) -> JointState:
    """A torque command: sensor_msgs/JointState with ``name`` and ``effort`` [Nm], stamped."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.name = list(names)
    msg.effort = [float(t) for t in effort]
    return msg


def descriptor(
    description: str,
    *,
    read_only: bool = False,
    float_range: tuple[float, float] | None = None,
    int_range: tuple[int, int] | None = None,
    additional_constraints: str = '',
) -> ParameterDescriptor:
    """ParameterDescriptor with a description (state the unit in it) and an optional range."""
    d = ParameterDescriptor(
        description=description,
        read_only=read_only,
        additional_constraints=additional_constraints,
    )
    if float_range is not None:
        d.floating_point_range = [
            FloatingPointRange(from_value=float(float_range[0]), to_value=float(float_range[1]))
        ]
    if int_range is not None:
        d.integer_range = [
            IntegerRange(from_value=int(int_range[0]), to_value=int(int_range[1]), step=1)
        ]
    return d


def refuse_unnamed_parameters(node: Node) -> None:
    """Refuse a parameter with an empty name (call right after ``Node.__init__``).

    rclpy's check of undeclared names tests ``any(names)``, so an empty name passes it and
    ``ros2 param set NODE '' VALUE`` would declare a parameter named ''. Every other undeclared
    name is refused by rclpy itself.
    """

    def check(params: list[Parameter]) -> SetParametersResult:
        if any(not p.name for p in params):
            return SetParametersResult(successful=False,
                                       reason='a parameter needs a name (empty name given)')
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)


def deliver_published(node: Node, timeout_s: float = SHUTDOWN_DELIVERY_S) -> bool:
    """Wait (at most ``timeout_s`` in all) until every reader acknowledged what ``node`` published.

    A reliable writer destroyed before its readers acknowledged its last samples takes them with
    it: a device stopped right after its last sample would leave that sample out of a recording
    still running. ``run_node`` calls this before it destroys the node. True when all were acked.
    """
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    acked = True
    for pub in list(node.publishers):
        left = max(0.0, deadline - time.monotonic())
        try:
            acked = pub.wait_for_all_acked(Duration(seconds=left)) and acked
        except (RCLError, RuntimeError):  # context already shut down: nothing to deliver to
            return False
    return acked


def node_executor(context=None, kind: str | None = None):
    """The executor a node process spins on: ``kind``, else ``$HAPTIC_EXECUTOR``, else ``events``.

    ``events`` is rclpy's EventsExecutor (``rclpy.experimental``; SingleThreadedExecutor where
    rclpy has none): it takes the middleware's events in C++ instead of building a wait set of
    every entity of the node at each ``spin_once``, which in a process of one node was about half
    of the node's time per sample (docs/speed.md). ``single`` is rclpy's SingleThreadedExecutor.
    """
    if kind is None:
        kind = os.environ.get(EXECUTOR_ENV, '').strip() or 'events'
    if kind not in EXECUTORS:
        raise ValueError(f'{EXECUTOR_ENV}={kind!r} refused: allowed {", ".join(EXECUTORS)}')
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            pass
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


# What a node raises at start on a bad parameter or argument: the project's errors (ValueError
# subclasses), rclpy's refusals of a declared value (range, type, read-only) and of a name, and
# rcl's of the command line (e.g. a params file that does not parse).
START_ERRORS = (ValueError, TypeError, ParameterException, NameValidationException, RCLError)


def start_error_line(program: str, exc: BaseException) -> str:
    """One line saying what was refused at start and what is allowed (no traceback)."""
    line = str(exc) or type(exc).__name__
    if isinstance(exc, ParameterException) and ': ' in line:
        body, name = line.rsplit(': ', 1)  # rclpy appends the parameter's name
        line = f'parameter {name}: {body}'
        if isinstance(exc, InvalidParameterValueException) and 'Reason: ' in body:
            value = body.split('(', 1)[-1].split(') for parameter', 1)[0]
            line = f'parameter {name} = {value} refused: {body.split("Reason: ", 1)[1]}'
    return f'{program}: {" ".join(line.split())}'


def run_node(
    node_factory: Callable[[], Node],
    args: Sequence[str] | None = None,
    on_shutdown: Callable[[Node], None] | None = None,
    sim_clock_topic: str | None = None,
) -> None:
    """Jazzy main(): init, spin until SIGINT/SIGTERM, call ``on_shutdown(node)``, clean up.

    ``sim_clock_topic`` (a loop node's ``joint_states``): with ``use_sim_time`` the node's clock
    is set from that subscription's stamps instead of ``/clock``
    (:mod:`haptic_common.stamp_clock`; ``HAPTIC_STAMP_CLOCK=0`` keeps ``/clock``).

    rclpy's own signal handlers are not installed: SIGINT and SIGTERM raise KeyboardInterrupt
    while the node is built, and once it spins they end the spin loop (within ``SPIN_PERIOD_S``,
    never inside a callback), so that ``on_shutdown`` (e.g. the torque guard's zero-torque
    command) runs while the context is still valid and can still publish. The executor is
    :func:`node_executor`'s (``$HAPTIC_EXECUTOR``).

    A bad parameter or argument at start (``START_ERRORS``, an unknown ``$HAPTIC_EXECUTOR``
    included) ends the process with one line on stderr saying what was refused and what is
    allowed, and exit status 1 (no traceback).
    """
    argv = list(args if args is not None else sys.argv)
    program = Path(argv[0]).name if argv else 'node'
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except START_ERRORS as exc:
        print(start_error_line(program, exc), file=sys.stderr, flush=True)
        raise SystemExit(1) from None
    node = None
    failed = None
    spin = {'on': False, 'stop': False}

    def on_signal(signum, frame):  # noqa: ARG001
        if not spin['on']:  # building the node: abandon it
            raise KeyboardInterrupt
        spin['stop'] = True  # spinning: the loop ends after the callback running now

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    executor = None
    try:
        try:
            # The start's objects out of the cyclic garbage collector's reach (gc.freeze): its
            # full collections would scan them all with the loop stopped (docs/speed.md, "The
            # garbage collector"); the imports collected once first, before the node's clock runs.
            gc.collect()
            gc.freeze()
            node = node_factory()
            executor = node_executor()
            gc.freeze()
        except START_ERRORS as exc:
            failed = start_error_line(program, exc)
            return
        if sim_clock_topic is not None:
            from haptic_common.stamp_clock import attach_stamp_clock, stamp_clock_enabled

            if stamp_clock_enabled():
                attach_stamp_clock(node, sim_clock_topic)
        executor.add_node(node)
        spin['on'] = True
        while not spin['stop'] and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if node is not None:
            if on_shutdown is not None:
                on_shutdown(node)
            deliver_published(node)
            if executor is not None:
                executor.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
        if failed is not None:
            print(failed, file=sys.stderr, flush=True)
            raise SystemExit(1)


def flatten_params(tree: dict[str, Any], prefix: str = '',
                   out: dict[str, Any] | None = None) -> dict[str, Any]:
    """A params file's nested ``ros__parameters`` as dotted names: ``{'a': {'b': 1}}``: ``a.b``."""
    out = {} if out is None else out
    for key, value in tree.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, dict):
            flatten_params(value, name, out)
        else:
            out[name] = value
    return out


def _tokens(name: str) -> list[str]:
    return [t for t in name.split('/') if t]


def _match(pattern: list[str], name: list[str]) -> bool:
    if not pattern:
        return not name
    if pattern[0] == '**':
        return any(_match(pattern[1:], name[i:]) for i in range(len(name) + 1))
    return bool(name) and fnmatch.fnmatchcase(name[0], pattern[0]) and _match(pattern[1:],
                                                                               name[1:])


def params_section_matches(section: str, node_name: str, namespace: str = '/') -> bool:
    """True when a params file's ``section`` applies to the node ``namespace/node_name``.

    As ROS 2 reads a params file: a section is a fully qualified node name, in which ``*``
    stands for one token and ``**`` for any number of them (none too); a name without a leading
    ``/`` is taken from the root (``haptic_device`` is ``/haptic_device``, a node in no
    namespace). So ``/**`` applies to every node, ``/**/haptic_device`` to ``haptic_device`` in
    any namespace, ``/arm1/haptic_device`` to it in ``/arm1`` only.
    """
    return _match(_tokens(section), _tokens(namespace) + [node_name])


def load_params_file(path: str | Path, node_name: str, namespace: str = '/') -> list[Parameter]:
    """Parameters a ROS 2 params file gives the node ``namespace/node_name``.

    Every section that applies to the node (:func:`params_section_matches`: ``/**``,
    ``/**/node_name``, ``/<namespace>/node_name``, a bare ``node_name`` in no namespace, ...)
    in the order of the file, a later one winning, as ``ros2 run ... --ros-args --params-file``
    reads it; in one process the list is passed as ``parameter_overrides`` to the node's
    constructor.
    """
    data = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f'{path}: a params file maps node names to {{ros__parameters: ...}}')
    merged: dict[str, Any] = {}
    for section, body in data.items():
        if params_section_matches(str(section), node_name, namespace):
            flatten_params((body or {}).get('ros__parameters') or {}, '', merged)
    return [Parameter(name, value=value) for name, value in merged.items()]


def params_file_values(
    path: str | Path,
    declaration: Any,
    namespace: str = '/',
    *,
    node_name: str | None = None,
    defaults: dict[str, Any] | None = None,
    leave_out: Sequence[str] = (),
) -> dict[str, Any]:
    """Every parameter a node starts with from the params file ``path`` (flattened names).

    The overlay of the file on the node's declared defaults, the single source of them:
    ``declaration`` (a :class:`haptic_common.params.NodeParams`) gives every default, ``defaults``
    replaces those the node computes at start (as ``NodeParameters(defaults=...)`` does), and
    every value of the file's sections for ``namespace/node_name`` (:func:`load_params_file`;
    ``node_name`` defaults to the declaration's node) is laid over them. Left out: parameters
    declared without a value (unset) and ``leave_out`` unless the file sets them. Lists are new
    lists: the caller may change them.
    """
    name = node_name or declaration.node
    unknown = sorted(set(defaults or {}) - set(declaration.names()))
    if unknown:
        raise KeyError(f'{declaration.node}: defaults for undeclared parameters {unknown}')
    values = {n: v for n, v in declaration.defaults().items()
              if v is not None and n not in leave_out}
    values.update(defaults or {})
    values.update({p.name: p.value for p in load_params_file(path, name, namespace)})
    return {n: list(v) if isinstance(v, list | tuple) else v for n, v in values.items()}
