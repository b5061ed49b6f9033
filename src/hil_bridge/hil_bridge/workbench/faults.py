"""Fault injection on the running graph: ``haptic_experiment faults`` and the ``faults`` family.

The graph of a scenario point (by default the first hold of ``static_holds``, where the virtual
springs ask the motors for a steady torque) runs in process, in lockstep, with a
``fault_injector`` node interposed on three topics: the controller's ``/torque_cmd``, the force
sensor's ``/force_sensor/wrench`` and the device's ``/force_sensor/raw`` (each publisher remapped
to ``/faults/<topic>``, the injector forwards it; names relative, so all of it moves with a
namespace). Outside the fault window it forwards every
message unchanged, so that a run without fault is the scenario's own run. Each fault of
:data:`FAULTS` is injected alone over samples ``[k0, k1)``:

- in the controller's torque: a NaN, an infinity, efforts of the wrong length, names that are not
  the joints', a torque beyond the limits;
- the e-stop: ``torque_guard/enable`` false at ``k0``, true again at ``k1``;
- a node killed at ``k0`` (destroyed without its shutdown, as SIGKILL leaves it) and started
  afresh at ``k1``: the controller, the virtual environment, the force sensor, the guard;
- the force sensor silent (its wrench dropped); NaN volts and a saturated A/D code on
  ``/force_sensor/raw``;
- a burst of parameter changes, valid and invalid, on every node at every sample (1000 per
  second at 1 kHz);
- the recorder's disk full (ENOSPC from its file from ``k0`` on).

What the motors receive at sample k is the device's ``/device/torque_cmd`` stamped k, or zero
when none came within the device's ``command_timeout`` (the device steps with zero torque then).
Per fault the run reports the samples from ``k0`` until the motors received the safe torque (zero,
or the clipped torque for an over-limit command), the largest ``|tau|`` applied during the fault,
whether the loop recovered after ``k1`` (every sample reached, the guard passing commands again)
and the largest torque step then, the counters of the guard, the device and the recorder, and
the messages the recorder lost, and whether the run's bag opens and reads completely with
rosbags (:func:`check_bag`; a bag a failed write stopped, after ``haptic_experiment recover``).
A run without fault is the baseline every plot shows.
"""

from __future__ import annotations

import errno
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hil_bridge.torque_guard import configured_torque_limits

__all__ = ['FAULTS', 'UDP_FAULTS', 'SHORT_FAULTS', 'FaultCase', 'run_fault', 'run_udp_fault',
           'run_faults', 'fault_table', 'udp_fault_table', 'print_tables', 'check_bag',
           'bag_summary']

# Topics the injector sits on (relative names): topic -> (publishing node, message type name).
INTERPOSED = {
    'torque_cmd': ('controller', 'sensor_msgs/msg/JointState'),
    'force_sensor/wrench': ('force_sensor', 'geometry_msgs/msg/WrenchStamped'),
    'force_sensor/raw': ('haptic_device', 'haptic_msgs/msg/AnalogReading'),
}
# Namespace (relative) of the publishers the injector forwards.
FAULTS_PREFIX = 'faults/'
# Lockstep: wall time the device waits for a command before it steps with zero torque [s].
COMMAND_TIMEOUT_S = 0.2
# Samples after the end of a fault over which recovery is judged.
RECOVERY_SAMPLES = 30


@dataclass(frozen=True)
class FaultCase:
    """One fault: its name, what it does, and what the motors must then receive."""

    name: str
    description: str
    expect: str  # 'zero', 'clip' or 'unaffected' (the loop goes on as it would)


FAULTS: tuple[FaultCase, ...] = (
    FaultCase('torque_nan', 'NaN in the controller torque (joint1)', 'zero'),
    FaultCase('torque_inf', '+Inf in the controller torque (joint2)', 'zero'),
    FaultCase('torque_length', 'controller effort of length 1', 'zero'),
    FaultCase('torque_names', 'controller names [joint1, elbow]', 'zero'),
    FaultCase('torque_over_limit', 'controller torque 10x the limits', 'clip'),
    FaultCase('estop', 'torque_guard/enable false, then true', 'zero'),
    FaultCase('kill_controller', 'controller killed, started afresh', 'zero'),
    FaultCase('kill_virtual_env', 'virtual_env killed, started afresh', 'zero'),
    FaultCase('kill_force_sensor', 'force_sensor killed, started afresh', 'unaffected'),
    FaultCase('kill_guard', 'torque_guard killed, started afresh', 'zero'),
    FaultCase('sensor_silent', 'force sensor wrench dropped', 'unaffected'),
    FaultCase('raw_nan', 'NaN volts on /force_sensor/raw', 'unaffected'),
    FaultCase('raw_saturated', 'saturated A/D code on /force_sensor/raw', 'unaffected'),
    FaultCase('param_burst', '1 parameter change per node per sample, valid and invalid',
              'unaffected'),
    FaultCase('disk_full', "recorder's disk full (ENOSPC)", 'unaffected'),
)
FAULT_NAMES = tuple(f.name for f in FAULTS)
# The short form run by the test suite: one of each kind.
SHORT_FAULTS = ('torque_nan', 'torque_over_limit', 'estop', 'kill_controller', 'raw_nan',
                'param_burst', 'disk_full', 'udp_loss', 'udp_silence')


@dataclass
class _Window:
    k0: int
    k1: int
    period_ns: int
    transforms: dict[str, Callable[[Any], Any | None]] = field(default_factory=dict)
    per_sample: Callable[[int], None] | None = None

    def active(self, stamp_ns: int) -> bool:
        k = stamp_ns // self.period_ns
        return self.k0 <= k < self.k1


def _make_injector(ctx):
    """The fault_injector node (created lazily: rclpy imports)."""
    from geometry_msgs.msg import WrenchStamped
    from haptic_msgs.msg import AnalogReading
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from haptic_common.ros_util import stamp_to_ns

    types = {'sensor_msgs/msg/JointState': JointState,
             'geometry_msgs/msg/WrenchStamped': WrenchStamped,
             'haptic_msgs/msg/AnalogReading': AnalogReading}

    class FaultInjector(Node):
        def __init__(self):
            super().__init__('fault_injector', context=ctx)
            self.window: _Window | None = None
            self.injected = 0
            for topic, (_, type_name) in INTERPOSED.items():
                pub = self.create_publisher(types[type_name], topic, 10)
                self.create_subscription(types[type_name], FAULTS_PREFIX + topic,
                                         self._forward(topic, pub), 10)
            self.create_subscription(JointState, 'joint_states', self._on_sample, 10)

        def _forward(self, topic, pub):
            def forward(msg):
                w = self.window
                if w is not None and topic in w.transforms and w.active(
                        stamp_to_ns(msg.header.stamp)):
                    msg = w.transforms[topic](msg)
                    self.injected += 1
                    if msg is None:
                        return
                pub.publish(msg)
            return forward

        def _on_sample(self, msg):
            w = self.window
            if w is not None and w.per_sample is not None and w.active(
                    stamp_to_ns(msg.header.stamp)):
                w.per_sample(stamp_to_ns(msg.header.stamp) // w.period_ns)

    return FaultInjector()


def _point(scenario: str = 'static_holds'):
    from hil_bridge.workbench.scenario import load_scenario, run_points

    return run_points(load_scenario(scenario), form='short')[0]


def _burst_values() -> list[tuple[str, str, Any]]:
    """(node, parameter, value): valid and invalid changes, applied in turn."""
    return [
        ('impedance_controller', 'K_F', 0.0), ('impedance_controller', 'K_F', -1.0),
        ('impedance_controller', 'inertia_compensation', 0.5),
        ('impedance_controller', 'inertia_compensation', math.nan),
        ('impedance_controller', 'variant', 'no_such_law'),
        ('virtual_env', 'B', 0.0), ('virtual_env', 'B', -5.0), ('virtual_env', 'model', 'x'),
        ('force_sensor', 'cutoff_hz', 20.0), ('force_sensor', 'cutoff_hz', 1e9),
        ('force_sensor', 'filter_order', 0),
        ('torque_guard', 'watchdog_timeout_samples', 10),
        ('torque_guard', 'watchdog_timeout_samples', 0),
        ('torque_guard', 'torque_limits', [1e9, 1e9]),
        ('haptic_device', 'command_timeout', COMMAND_TIMEOUT_S),
        ('haptic_device', 'command_timeout', -1.0),
        ('haptic_device', 'motor.torque_limits', [1e9, 1e9]),
        ('recorder', 'discovery_period', 0.5), ('recorder', 'discovery_period', 0.0),
    ]


def run_fault(fault: str | None, out: Path | None = None, n_samples: int = 400,
              k0: int = 200, length: int = 40, scenario: str = 'static_holds') -> dict[str, Any]:
    """Run the graph with one fault (None: the baseline) over samples ``[k0, k0 + length)``.

    Returns:
        The fault's metrics (module docstring) and its series: ``k`` and ``tau`` (applied torque
        per sample, [n, 2] Nm) and ``tau_controller`` (what the controller asked, NaN if nothing).
    """
    from haptic_msgs.msg import GuardStatus, LoopTiming
    from rcl_interfaces.msg import ParameterEvent  # noqa: F401 (types the recorder needs)
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_srvs.srv import SetBool

    from haptic_common.isolation import isolated_context
    from haptic_common.lockstep import LockstepGraph
    from hil_bridge.loop_nodes import node_classes
    from hil_bridge.workbench.experiment import (
        _overrides,
        _recorder_params,
        graph_params,
    )

    case = next((f for f in FAULTS if f.name == fault), None)
    if fault is not None and case is None:
        raise ValueError(f'unknown fault {fault!r}; one of {", ".join(FAULT_NAMES)}')
    point = _point(scenario)
    params = graph_params(point)
    controller = f'{point.controller}_controller'
    params['haptic_device']['command_timeout'] = COMMAND_TIMEOUT_S
    bag = (out or Path('results/faults')) / 'bags' / (fault or 'baseline')
    if bag.exists():
        import shutil

        shutil.rmtree(bag)
    bag.parent.mkdir(parents=True, exist_ok=True)
    params['recorder'] = _recorder_params(bag, False)
    classes = node_classes()
    remaps = {}
    for topic, (owner, _) in INTERPOSED.items():
        who = controller if owner == 'controller' else owner
        remaps.setdefault(who, []).extend(['-r', f'{topic}:={FAULTS_PREFIX}{topic}'])
    period_ns = int(round(1e9 / point.sample_rate))
    k1 = k0 + length
    limits = np.asarray(configured_torque_limits(params['torque_guard']), dtype=float)
    result: dict[str, Any] = {'fault': fault or 'baseline', 'k0': k0, 'k1': k1,
                              'samples': n_samples}
    wall0 = time.monotonic()

    def make(name, ctx):
        args = ['--ros-args', *remaps[name]] if name in remaps else None
        return classes[name](context=ctx, parameter_overrides=_overrides(params[name]),
                             cli_args=args)

    with isolated_context() as ctx:
        nodes = {name: make(name, ctx) for name in params}
        injector = _make_injector(ctx)
        graph = LockstepGraph([*nodes.values(), injector], context=ctx)
        try:
            cmds = graph.probe('device/torque_cmd', JointState)
            asked = graph.probe(FAULTS_PREFIX + 'torque_cmd', JointState)
            status = graph.probe('torque_guard/status', GuardStatus)
            timing = graph.probe('device/timing', LoopTiming)
            graph.wait_for_matched(timeout=30.0)
            recorder = nodes['recorder']
            names = ['/' + n for n in params if n != 'recorder']
            deadline = time.monotonic() + 10.0
            while not recorder.snapshot_complete(names) and time.monotonic() < deadline:
                recorder.request_snapshots()
                graph.spin_for(0.02)
            window = _Window(k0, k1, period_ns)
            injector.window = window
            burst = {'accepted': 0, 'refused': 0, 'raised': 0}
            kill = {'kill_controller': controller, 'kill_virtual_env': 'virtual_env',
                    'kill_force_sensor': 'force_sensor', 'kill_guard': 'torque_guard'}
            _configure(fault, window, nodes, burst, limits)
            graph.run(k0 - 1, timeout=120.0)
            if fault == 'estop':
                nodes['torque_guard']._on_enable(SetBool.Request(data=False),
                                                 SetBool.Response())
            elif fault in kill:
                victim = nodes.pop(kill[fault])
                graph.executor.remove_node(victim)
                graph.nodes.remove(victim)
                victim.destroy_node()  # no shutdown handler runs, as after SIGKILL
            elif fault == 'disk_full':
                _fill_disk(recorder)
            graph.run(length, timeout=120.0)
            if fault == 'estop':
                nodes['torque_guard']._on_enable(SetBool.Request(data=True),
                                                 SetBool.Response())
            elif fault in kill:
                nodes[kill[fault]] = graph.add(make(kill[fault], ctx))
                graph.wait_for_matched(timeout=30.0)
            graph.run(n_samples - k1 + 1, timeout=120.0)
            device = nodes['haptic_device']
            result['force_sensor_dropped'] = int(getattr(nodes.get('force_sensor'), 'dropped', 0))
            result['samples_reached'] = int(device.k)
            result['device_missed_commands'] = int(device.missed_commands)
            result['device_refused_commands'] = int(device.refused_commands)
            result['injected_messages'] = injector.injected
            result['parameter_changes'] = burst
            rstats = recorder.close_bag()
            result['recorder'] = {'written': rstats['total_written'],
                                  'dropped': rstats['total_dropped'],
                                  'failed': rstats.get('failed', '')}
            result.update(check_bag(bag, rstats['total_written'], bool(rstats.get('failed')),
                                    rstats.get('kept')))
        finally:
            graph.close()
            for node in [*nodes.values(), injector]:
                node.destroy_node()
        _ = Parameter
    result['wall_s'] = time.monotonic() - wall0
    k = np.arange(1, n_samples + 1)
    tau = np.zeros((n_samples, 2))
    for stamp, msg in cmds:
        i = stamp // period_ns - 1
        if 0 <= i < n_samples and len(msg.effort) == 2:
            tau[i] = msg.effort
    tau_c = np.full((n_samples, 2), np.nan)
    for stamp, msg in asked:
        i = stamp // period_ns - 1
        if 0 <= i < n_samples and len(msg.effort) == 2:
            tau_c[i] = msg.effort
    result['series'] = {'k': k, 'tau': tau, 'tau_controller': tau_c}
    result['guard_counts'] = _guard_counts(status, k0 * period_ns)
    result['guard_intervention_end'] = status[-1][1].intervention if status else ''
    missed = [int(m.missed_commands) for _, m in timing]
    result['device_timing_missed'] = missed[-1] if missed else 0
    _judge(result, case, tau, limits, k0, k1)
    return result


def _configure(fault, window: _Window, nodes, burst, limits) -> None:
    import array

    from rclpy.parameter import Parameter

    def torque(fn):
        def transform(msg):
            fn(msg)
            return msg
        window.transforms['torque_cmd'] = transform

    if fault == 'torque_nan':
        torque(lambda m: setattr(m, 'effort', [math.nan, m.effort[1]]))
    elif fault == 'torque_inf':
        torque(lambda m: setattr(m, 'effort', [m.effort[0], math.inf]))
    elif fault == 'torque_length':
        torque(lambda m: (setattr(m, 'effort', [m.effort[0]]), setattr(m, 'name', ['joint1'])))
    elif fault == 'torque_names':
        torque(lambda m: setattr(m, 'name', ['joint1', 'elbow']))
    elif fault == 'torque_over_limit':
        torque(lambda m: setattr(m, 'effort', list(10.0 * limits * np.sign(
            np.asarray(m.effort) + 1e-12))))
    elif fault == 'sensor_silent':
        window.transforms['force_sensor/wrench'] = lambda m: None
    elif fault in ('raw_nan', 'raw_saturated'):
        def raw(msg):
            if fault == 'raw_nan':
                msg.voltage = array.array('d', [math.nan] * len(msg.voltage))
            else:
                top = 2 ** (int(msg.resolution_bits) - 1) - 1
                msg.counts = array.array('i', [top] * len(msg.counts))
                msg.voltage = array.array('d', [float(msg.full_scale_v)] * len(msg.counts))
            return msg
        window.transforms['force_sensor/raw'] = raw
    elif fault == 'param_burst':
        changes = _burst_values()

        def per_sample(k):
            for i, name in enumerate(sorted(nodes)):
                todo = [c for c in changes if c[0] == name] or [(name, 'use_sim_time', True)]
                node_name, pname, value = todo[(k + i) % len(todo)]
                node = nodes.get(node_name)
                if node is None:
                    continue
                try:
                    r = node.set_parameters_atomically([Parameter(pname, value=value)])
                    burst['accepted' if r.successful else 'refused'] += 1
                except Exception:  # noqa: BLE001 (counted: a node that raises is a finding)
                    burst['raised'] += 1
        window.per_sample = per_sample


def check_bag(bag: Path | str, written: int | None = None, recover: bool = False,
              kept: int | None = None) -> dict[str, Any]:
    """Whether the bag of a run opens and reads completely with rosbags.

    The bag is read with the analysis' reader (:func:`hil_bridge.workbench.analysis.load_bag`
    with ``keep_messages``: ``rosbags``' ``AnyReader``, every message deserialized). A bag whose
    recorder was killed or stopped by a failed write (``recover``) is first made readable by
    its documented recovery (:func:`hil_bridge.workbench.bag_recovery.recover_bag`, what
    ``haptic_experiment recover BAG`` runs) into ``<bag>.recovered``, which is then read.

    Ok: read without error, every message deserialized, as many as the recorder says it wrote
    (``written``, for a closed bag), as the recovery wrote (a recovered one) and at least the
    ``kept`` messages the recorder reported in complete chunks when its write failed.

    Returns:
        ``bag_ok``, ``bag_read`` (messages read), ``bag_recovered`` and ``bag_error`` (why not ok).
    """
    from hil_bridge.workbench.analysis import load_bag
    from hil_bridge.workbench.bag_recovery import recover_bag
    from hil_bridge.workbench.errors import WorkbenchError

    path = Path(bag)
    out: dict[str, Any] = {'bag_ok': False, 'bag_read': 0, 'bag_recovered': bool(recover),
                           'bag_error': ''}
    expected = written
    try:
        if recover:
            target = path.with_name(path.name + '.recovered')
            if target.exists():
                import shutil

                shutil.rmtree(target)
            report = recover_bag(path, target)
            expected = report.total_messages
            path = target
        rec = load_bag(path, keep_messages=True)
    except (WorkbenchError, OSError) as exc:
        out['bag_error'] = f'{type(exc).__name__}: {exc}'
        return out
    except Exception as exc:  # noqa: BLE001 (a damaged bag fails the writer of its copy too)
        out['bag_error'] = f'{type(exc).__name__}: {exc}'
        return out
    read = sum(rec.counts.values())
    decoded = sum(len(v) for v in rec.messages.values())
    out['bag_read'] = read
    if decoded != read:
        out['bag_error'] = f'{decoded} of {read} messages deserialized'
    elif expected is not None and read != expected:
        out['bag_error'] = f'{read} messages read, {expected} written'
    elif kept is not None and read < kept:
        out['bag_error'] = f'{read} messages read, {kept} kept in complete chunks'
    out['bag_ok'] = not out['bag_error']
    return out


def bag_cell(r: dict[str, Any]) -> str:
    """The "bag ok" cell of a run: yes, yes (recovered), NO (why) or - (nothing recorded)."""
    if 'bag_ok' not in r:
        return '-'
    if not r['bag_ok']:
        return f"NO ({r.get('bag_error')})"
    return 'yes (recovered)' if r.get('bag_recovered') else 'yes'


def bag_summary(results: list[dict[str, Any]]) -> str:
    """The suite's line on its recordings: bags read completely, recovered, corrupted."""
    bags = [r for r in results if 'bag_ok' in r]
    bad = [r['fault'] for r in bags if not r['bag_ok']]
    recovered = sum(bool(r.get('bag_recovered')) for r in bags)
    return (f'Bags: {len(bags)} recorded, {len(bags) - len(bad)} read completely with rosbags '
            f'({recovered} after `haptic_experiment recover`), {len(bad)} corrupted'
            + (f" ({', '.join(bad)})" if bad else '') + '.')


def _fill_disk(recorder) -> None:
    storage = getattr(recorder.bag._writer, 'storage', None)
    if storage is None:
        return

    def full(data):  # noqa: ARG001
        raise OSError(errno.ENOSPC, 'No space left on device')

    storage.bio.write = full


def _guard_counts(status, t0_ns: int) -> dict[str, int]:
    keys = ('clip', 'nan', 'inf', 'names', 'length', 'stale', 'disabled', 'startup', 'valid')
    before = next((m for s, m in reversed(status) if s < t0_ns), None)
    last = status[-1][1] if status else None
    if last is None:
        return {}
    if before is not None and int(last.count_valid) < int(before.count_valid):
        before = None  # the guard was started afresh: its counts began again
    return {k: int(getattr(last, f'count_{k}')) - (int(getattr(before, f'count_{k}'))
                                                    if before is not None else 0) for k in keys}


def _judge(result, case, tau, limits, k0, k1) -> None:
    during = tau[k0 - 1:k1 - 1]
    after = tau[k1 - 1:k1 - 1 + RECOVERY_SAMPLES]
    result['max_abs_tau_during'] = np.abs(during).max(axis=0).tolist() if during.size else []
    result['max_abs_tau_run'] = np.abs(tau).max(axis=0).tolist()
    result['within_limits'] = bool(np.all(np.abs(tau) <= limits + 1e-9))
    steps = np.abs(np.diff(tau[k1 - 2:k1 - 1 + RECOVERY_SAMPLES], axis=0))
    result['max_step_after'] = steps.max(axis=0).tolist() if steps.size else [0.0, 0.0]
    result['step_within_limits'] = bool(np.all(steps <= limits + 1e-9)) if steps.size else True
    result['samples_to_safe'] = None
    if case is not None and case.expect in ('zero', 'clip'):
        for i, row in enumerate(during):
            ok = np.all(row == 0.0) if case.expect == 'zero' else np.all(
                np.abs(row) <= limits + 1e-9)
            if ok:
                result['samples_to_safe'] = i
                break
    result['expect'] = case.expect if case is not None else ''
    result['recovered'] = bool(
        result['samples_reached'] >= result['samples'] and after.size
        and np.any(after[-5:] != 0.0)
        and result['guard_intervention_end'] in ('none', 'clip'))


def _fmt(v, digits=2):
    if v is None:
        return '-'
    if isinstance(v, (list, tuple)):
        return '/'.join(_fmt(x, digits) for x in v)
    if isinstance(v, float):
        return f'{v:.{digits}f}'
    return str(v)


def fault_table(results: list[dict[str, Any]]) -> str:
    """Markdown table of the faults' figures."""
    head = ('| fault | expect | samples to safe | max abs tau during [Nm] | within limits | '
            'recovered | max step after [Nm] | max dev. from no fault [Nm] | guard counts | '
            'device missed/refused | recorder written/dropped | bag ok |')
    rows = [head, '|' + '---|' * 12]
    for r in results:
        counts = ', '.join(f'{k} {v}' for k, v in (r.get('guard_counts') or {}).items()
                           if v and k != 'valid')
        if r.get('force_sensor_dropped'):
            counts += f"{', ' if counts else ''}sensor dropped {r['force_sensor_dropped']}"
        rec = r.get('recorder') or {}
        rows.append(
            f"| {r['fault']} | {r.get('expect') or '-'} | {_fmt(r.get('samples_to_safe'))} | "
            f"{_fmt(r.get('max_abs_tau_during'))} | {'yes' if r.get('within_limits') else 'NO'}"
            f" | {'yes' if r.get('recovered') else 'no'} | {_fmt(r.get('max_step_after'))} | "
            f"{_fmt(r.get('max_dev_from_baseline'))} | {counts or '-'} | "
            f"{r.get('device_missed_commands', 0)}/"
            f"{r.get('device_refused_commands', 0)} | {rec.get('written', 0)}/"
            f"{rec.get('dropped', 0)}{' (' + rec['failed'] + ')' if rec.get('failed') else ''} | "
            f"{bag_cell(r)} |")
    return '\n'.join(rows)


def torque_plot(path: Path, title: str, window: tuple[int, int],
                reference: tuple[Any, Any], applied: tuple[Any, Any]) -> Path:
    """The torque the motors received around a fault window, against the run without fault.

    ``reference`` and ``applied`` are ``(samples k, torques N x 2)``; ``window`` is ``(k0, k1)``.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    for j, ax in enumerate(axes):
        for (k, tau), style in ((reference, dict(color='0.6', lw=1.0, label='no fault')),
                                (applied, dict(color='C3', lw=1.2, label='applied'))):
            ax.plot(k, np.asarray(tau)[:, j], **style)
        ax.axvspan(window[0], window[1], color='C1', alpha=0.15, label='fault')
        ax.set_ylabel(f'tau{j + 1} [Nm]')
    axes[0].legend(loc='best', fontsize=8)
    axes[-1].set_xlabel('sample k')
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def link_faults() -> dict[str, Any]:
    """The windowed UDP link faults by name (the lockstep and the realtime suites share them)."""
    from hil_bridge.udp_sim_target import LinkFaults

    return {'udp_loss': LinkFaults(drop_rate=0.05, duplicate_rate=0.01, seed=1),
            'udp_reorder': LinkFaults(reorder_rate=0.1, seed=2),
            'udp_corrupt': LinkFaults(corrupt_rate=0.05, seed=3),
            'udp_silence': LinkFaults(drop_rate=1.0, seed=4)}


def udp_rig(ctx, target_port: int):
    """The udp_rig node of a UDP fault run, talking to the simulated target on ``target_port``."""
    from rclpy.parameter import Parameter

    from hil_bridge.udp_rig_node import UdpRigNode

    return UdpRigNode(context=ctx, parameter_overrides=[
        Parameter('target_port', value=target_port), Parameter('local_port', value=0),
        Parameter('target_timeout', value=RIG_TARGET_TIMEOUT_S)])


def _plot(result, baseline, out: Path) -> Path:
    s, b = result['series'], baseline['series']
    lo, hi = max(0, result['k0'] - 40), min(len(s['k']), result['k1'] + 60)
    return torque_plot(out / f"fault_{result['fault']}.png",
                       f"{result['fault']}: torque the motors received",
                       (result['k0'], result['k1']), (b['k'][lo:hi], b['tau'][lo:hi]),
                       (s['k'][lo:hi], s['tau'][lo:hi]))


def run_faults(out: Path | str, names: tuple[str, ...] | None = None, short: bool = False,
               plots: bool = True) -> list[dict[str, Any]]:
    """Run the baseline and every fault of ``names``; write metrics.json, report.md, plots."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = tuple(names) if names else (SHORT_FAULTS if short else FAULT_NAMES + UDP_FAULT_NAMES)
    unknown = [n for n in names if n not in FAULT_NAMES + UDP_FAULT_NAMES]
    if unknown:
        raise ValueError(f'unknown fault(s) {unknown}; one of '
                         f'{", ".join(FAULT_NAMES + UDP_FAULT_NAMES)}')
    size = dict(n_samples=300, k0=150, length=30) if short else dict(n_samples=600, k0=300,
                                                                     length=60)
    graph_names = [n for n in names if n in FAULT_NAMES]
    udp_names = [n for n in names if n in UDP_FAULT_NAMES]
    results, udp_results, figures = [], [], []
    if graph_names:
        baseline = run_fault(None, out, **size)
        results = [run_fault(n, out, **size) for n in graph_names]
        for r in results:  # lockstep: any difference from the baseline is the fault's doing
            d = np.abs(r['series']['tau'] - baseline['series']['tau'])[r['k0'] - 1:]
            r['max_dev_from_baseline'] = d.max(axis=0).tolist()
        figures += [_plot(r, baseline, out) for r in results] if plots else []
    if udp_names:
        udp_size = dict(n_samples=300, k0=150, length=30)
        udp_baseline = run_udp_fault(None, **udp_size)
        udp_results = [run_udp_fault(n, **udp_size) for n in udp_names]
        figures += [_plot(r, udp_baseline, out) for r in udp_results] if plots else []
    text = ['# Faults', '']
    if results:
        text += [f"Scenario point: first hold of static_holds (short form), lockstep, in process; "
                 f"{size['n_samples']} samples, each fault over samples [{size['k0']}, "
                 f"{size['k0'] + size['length']}). Torque: what the motors received (zero when "
                 'the device got no command in time). Counts: during and after the fault.', '',
                 fault_table(results), '', bag_summary([baseline, *results]), '']
    if udp_results:
        text += ['udp_rig with udp_sim_target on loopback (lockstep target), the same graph; '
                 'each link fault over samples [150, 180) of 300. Torque: the D/A codes the '
                 'target applied (zero when no command came within its timeout).', '',
                 udp_fault_table(udp_results), '']
    text += [f'![{p.stem}]({p.name})' for p in figures]
    (out / 'report.md').write_text('\n'.join(text) + '\n')
    results = results + udp_results
    baseline = baseline if graph_names else udp_baseline

    def jsonable(r):
        return {k: v for k, v in r.items() if k != 'series'}
    (out / 'metrics.json').write_text(json.dumps(
        {'baseline': jsonable(baseline), 'faults': [jsonable(r) for r in results]}, indent=2,
        default=lambda v: v.tolist() if hasattr(v, 'tolist') else str(v)))
    return results


# --- udp_rig: the link's faults ------------------------------------------------------------------
UDP_FAULTS: tuple[FaultCase, ...] = (
    FaultCase('udp_loss', '5 % of the frames lost, 1 % duplicated (both ways)', 'unaffected'),
    FaultCase('udp_reorder', '10 % of the state frames sent after the next one', 'unaffected'),
    FaultCase('udp_corrupt', '5 % of the state frames with a flipped byte', 'unaffected'),
    FaultCase('udp_foreign', 'valid frames from a foreign sender, one per sample', 'unaffected'),
    FaultCase('udp_silence', 'the target silent (every state frame lost)', 'zero'),
)
UDP_FAULT_NAMES = tuple(f.name for f in UDP_FAULTS)
# udp runs: the target steps with zero torque after this wait for a command [s]; the rig stops
# the loop after this silence [s].
TARGET_COMMAND_TIMEOUT_S = 0.1
RIG_TARGET_TIMEOUT_S = 0.5


class _RecordingModel:
    """The target's device model, recording the D/A codes applied at each step."""

    def __init__(self, model):
        self.model = model
        self.applied: list[tuple[int, int] | None] = []

    def reset(self):
        return self.model.reset()

    def step(self, codes):
        self.applied.append(None if codes is None else (int(codes[0]), int(codes[1])))
        return self.model.step(codes)


def _device_config(values: dict[str, Any]):
    from haptic_device_sim.device import DeviceConfig
    from haptic_device_sim.params import FIELDS

    fields = {}
    for name, value in values.items():
        if name in FIELDS:
            fields[FIELDS[name]] = tuple(value) if isinstance(value, list) else value
    base = DeviceConfig()
    return DeviceConfig(**{**base.__dict__, **fields})


def run_udp_fault(fault: str | None, n_samples: int = 300, k0: int = 150, length: int = 30,
                  scenario: str = 'static_holds') -> dict[str, Any]:
    """The scenario point on ``udp_rig`` + ``udp_sim_target`` (loopback) with one link fault."""
    import socket

    from haptic_msgs.msg import GuardStatus

    from haptic_common.isolation import isolated_context
    from haptic_common.lockstep import LockstepGraph
    from haptic_device_sim.device import DeviceSimulator
    from hil_bridge.loop_nodes import node_classes
    from hil_bridge.udp_protocol import StateFrame, encode_state
    from hil_bridge.udp_sim_target import DeviceTargetModel, LinkFaults, SimTarget
    from hil_bridge.workbench.experiment import _overrides, graph_params

    case = next((f for f in UDP_FAULTS if f.name == fault), None)
    if fault is not None and case is None:
        raise ValueError(f'unknown udp fault {fault!r}; one of {", ".join(UDP_FAULT_NAMES)}')
    point = _point(scenario)
    params = graph_params(point)
    device_values = params.pop('haptic_device')
    model = _RecordingModel(DeviceTargetModel(DeviceSimulator(_device_config(device_values)),
                                              point.sample_rate))
    target = SimTarget(model, port=0, command_timeout=TARGET_COMMAND_TIMEOUT_S).start()
    lsb = np.asarray(model.model.dac_lsb, dtype=float)
    classes = node_classes()
    k1 = k0 + length
    result: dict[str, Any] = {'fault': fault or 'udp_baseline', 'k0': k0, 'k1': k1,
                              'samples': n_samples}
    faults = link_faults()
    wall0 = time.monotonic()
    foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    foreign.bind(('127.0.0.1', 0))
    try:
        with isolated_context() as ctx:
            nodes = [classes[name](context=ctx, parameter_overrides=_overrides(values))
                     for name, values in params.items()]
            rig = udp_rig(ctx, target.port)
            graph = LockstepGraph([rig, *nodes], context=ctx)
            try:
                status = graph.probe('torque_guard/status', GuardStatus)
                graph.wait_for_matched(timeout=30.0)
                graph.run(k0 - 1, timeout=120.0)
                step_fault = len(model.applied)  # the target's steps before the fault
                if fault in faults:
                    target.faults = faults[fault]
                if fault == 'udp_silence':
                    rig.resume(pause_at=None)  # the held command goes out; then silence
                    t_silent = time.monotonic()
                    deadline = t_silent + 5.0
                    while not rig.silent and time.monotonic() < deadline:
                        graph.spin_for(0.01)
                    result['silence_detected_s'] = time.monotonic() - t_silent
                    result['steps_during_silence'] = target.steps
                    graph.spin_for(0.1)
                    step_end = len(model.applied)
                    target.faults = LinkFaults()
                    graph.executor.spin_once(timeout_sec=0.01)
                    rig.start()  # ~/start after the silence: the loop goes on
                    graph.run(n_samples - rig.k, timeout=120.0)
                else:
                    if fault == 'udp_foreign':
                        rig_addr = ('127.0.0.1', rig.local_port)
                        for i in range(length):
                            frame = StateFrame(target.sequence + 1 + i, 10**12, (99999, 99999),
                                               (0, 0))
                            foreign.sendto(encode_state(frame), rig_addr)
                    graph.run(length, timeout=120.0)
                    step_end = len(model.applied)
                    target.faults = LinkFaults()
                    graph.run(n_samples - rig.k, timeout=120.0)
                result['samples_reached'] = int(rig.k)
                result['link'] = rig.link_counts()
                result['target'] = target.counts()
            finally:
                graph.close()
                rig.stop()
                for node in [rig, *nodes]:
                    node.destroy_node()
    finally:
        target.stop()
        foreign.close()
    result['wall_s'] = time.monotonic() - wall0
    applied = model.applied
    tau = np.array([[0.0, 0.0] if c is None else np.asarray(c) * lsb for c in applied])
    result['series'] = {'k': np.arange(1, len(tau) + 1), 'tau': tau}
    limits = np.asarray(configured_torque_limits(params['torque_guard']), dtype=float)
    # The judge of the graph's faults on the target's steps (step i + 1 is tau[i]): samples to
    # safe (the target's zero, for the silence), the largest torque over the fault's steps and
    # the largest step over the RECOVERY_SAMPLES steps after it.
    result['guard_intervention_end'] = status[-1][1].intervention if status else ''
    result['guard_counts'] = _guard_counts(status, k0 * int(round(1e9 / point.sample_rate)))
    result['step_fault'], result['step_end'] = step_fault + 1, step_end + 1
    _judge(result, case, tau, limits, step_fault + 1, max(step_end, step_fault + 1) + 1)
    result['zero_steps'] = int(sum(c is None for c in applied))
    result['zero_steps_during'] = int(sum(c is None for c in applied[step_fault:step_end]))
    result['recovered'] = bool(result['samples_reached'] >= n_samples and len(tau) and np.any(
        tau[-5:] != 0.0))
    return result


def udp_fault_table(results: list[dict[str, Any]]) -> str:
    """Markdown table of the link faults' figures."""
    keys = ('frames_lost', 'frames_duplicated', 'frames_reordered', 'frames_corrupt',
            'frames_foreign', 'silences', 'commands_refused', 'target_missed_commands')
    rows = ['| fault | expect | samples | samples to safe | max abs tau during [Nm] | '
            'within limits | recovered | max step after [Nm] | target steps at zero torque | '
            + ' | '.join(keys) + ' | silence detected [s] |',
            '|' + '---|' * (10 + len(keys))]
    for r in results:
        link = r.get('link', {})
        rows.append(
            f"| {r['fault']} | {r.get('expect') or '-'} | {r.get('samples_reached')} | "
            f"{_fmt(r.get('samples_to_safe'))} | {_fmt(r.get('max_abs_tau_during'))} | "
            f"{'yes' if r['within_limits'] else 'NO'} | {'yes' if r['recovered'] else 'no'} | "
            f"{_fmt(r.get('max_step_after'))} | "
            f"{r['zero_steps']} | " + ' | '.join(str(link.get(k, 0)) for k in keys)
            + f" | {_fmt(r.get('silence_detected_s'))} |")
    return '\n'.join(rows)


def print_tables(results: list[dict[str, Any]]) -> None:
    """Print the table of the graph's faults and that of the link's faults."""
    graph = [r for r in results if r['fault'] in FAULT_NAMES]
    link = [r for r in results if r['fault'] in UDP_FAULT_NAMES]
    if graph:
        print(fault_table(graph) + '\n\n' + bag_summary(graph))
    if link:
        print(('\n' if graph else '') + udp_fault_table(link))
