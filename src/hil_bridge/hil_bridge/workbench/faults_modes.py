"""The fault suite in its other modes: ``haptic_experiment faults --realtime`` and ``--processes``.

``hil_bridge.workbench.faults`` injects every fault into the lockstep graph in process. Here the
same point (first hold of ``static_holds``) runs

- **realtime, in process** (``--realtime``): the device steps on the wall clock and applies its
  newest command; when that command is older than ``command_timeout`` it zeroes its motors and
  counts the sample (``command_timeouts`` of ``/device/timing``). Faults: the controller, the VE,
  the force sensor and the guard killed (destroyed without shutdown, as SIGKILL leaves them) and
  started afresh; the lockstep suite's faults within a sample, injected by its code through the
  same ``fault_injector`` (NaN, Inf, wrong length or names, over-limit in the controller's
  torque; the force sensor's wrench dropped; NaN volts and a saturated code on
  ``/force_sensor/raw``; the parameter burst), with the guard's output at the changed commands'
  own stamps next to what the device applied; the e-stop, and the recorder's disk full
  (ENOSPC from its file, as in lockstep). Fault windows are
  in wall time; the samples are those the device stepped. The link's faults run on ``udp_rig``
  with ``udp_sim_target`` in realtime (loopback, its own thread): 5 % loss and 1 % duplicates,
  reordering, corrupt frames, frames from a foreign sender, and the target silent; the target
  zeroes its D/A when its newest command is older than its ``command_timeout``.
- **as processes** (``--processes``, lockstep): every node its own process from its installed
  executable, in a ROS domain of its own (``reserve_domain``), the recorder included; the
  device is started once every node answers ``~/ready``. The controller, the VE, the force sensor
  and the guard are killed with a real SIGKILL and started again from the same command line; the
  e-stop goes through the guard's ``~/enable`` service; the recorder is SIGKILLed (not started
  again; its bag is recovered with ``haptic_experiment recover``'s code and the loss counted) or
  its file size limited to what it has written (``RLIMIT_FSIZE`` through ``prlimit``: every later
  write fails, as on a full disk, with EFBIG instead of ENOSPC). The link's faults run with
  ``udp_rig`` (its installed executable) and a realtime ``udp_sim_target`` each their own
  process, the loop's other nodes as before, and the faults injected on the wire between rig and
  target: a relay (a thread of the suite) that the rig is configured to talk to, applying the
  link's faults (``udp_sim_target.FaultyLink``), and a third socket for the foreign sender.

In both, what the motors received at sample k is the effort the device publishes on
``/joint_states`` for k (the applied torque after the motor model); on the UDP link, the D/A codes
the target applied at its step k. Reported per fault, with the columns of the lockstep suite: the
samples from the fault until that torque is within ``SAFE_TORQUE_NM`` (10 mNm) of zero, the
largest ``|tau|`` during the fault, whether it stayed within the guard's limits over the run,
whether the loop recovered (torque applied again after the fault, the guard passing commands) and
the largest step then, the largest deviation from the mode's run without fault, the guard's and
the device's counts and what the recorder wrote and dropped, whether the run's bag reads back
completely (``faults.check_bag``: after the documented recovery for a killed recorder or a failed
write); then the mode's own counts. A plot
of the torque around each fault against the run without fault (``fault_<mode>_<name>.png``).
"""

from __future__ import annotations

import json
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

from hil_bridge.torque_guard import configured_torque_limits
from hil_bridge.workbench.faults import (
    FAULTS_PREFIX,
    _fill_disk,
    _fmt,
    _guard_counts,
    _make_injector,
    _point,
    _RecordingModel,
    _Window,
    bag_cell,
    bag_summary,
    check_bag,
    link_faults,
    torque_plot,
    udp_fault_table,
    udp_rig,
)

__all__ = ['REALTIME_FAULTS', 'PROCESS_FAULTS', 'run_realtime_fault', 'run_realtime_udp_fault',
           'run_process_fault', 'run_process_udp_fault', 'run_mode_faults', 'mode_table',
           'mode_tables']

# fault -> what the motors must then receive ('zero' or 'unaffected').
REALTIME_FAULTS = {'torque_nan': 'zero', 'torque_inf': 'zero', 'torque_length': 'zero',
                   'torque_names': 'zero', 'torque_over_limit': 'clip',
                   'estop': 'zero', 'kill_controller': 'zero',
                   'kill_virtual_env': 'zero', 'kill_force_sensor': 'unaffected',
                   'kill_guard': 'zero', 'sensor_silent': 'unaffected',
                   'raw_nan': 'unaffected', 'raw_saturated': 'unaffected',
                   'param_burst': 'unaffected', 'disk_full': 'unaffected',
                   'udp_loss': 'unaffected', 'udp_reorder': 'unaffected',
                   'udp_corrupt': 'unaffected', 'udp_foreign': 'unaffected',
                   'udp_silence': 'zero'}
PROCESS_FAULTS = {'kill_controller': 'zero', 'kill_virtual_env': 'zero',
                  'kill_force_sensor': 'unaffected', 'kill_guard': 'zero', 'estop': 'zero',
                  'kill_recorder': 'unaffected', 'disk_full': 'unaffected',
                  'udp_loss': 'unaffected', 'udp_reorder': 'unaffected',
                  'udp_corrupt': 'unaffected', 'udp_foreign': 'unaffected',
                  'udp_silence': 'zero'}
SHORT_REALTIME = ('torque_nan', 'torque_over_limit', 'estop', 'kill_controller', 'kill_guard',
                  'raw_nan', 'disk_full', 'udp_silence')
# Realtime: the faults injected by the fault_injector (or at every sample) as in lockstep
# (``faults._configure``), and the topics each needs interposed: topic -> publishing node.
INJECTED = {'torque_nan': 'torque_cmd', 'torque_inf': 'torque_cmd',
            'torque_length': 'torque_cmd', 'torque_names': 'torque_cmd',
            'torque_over_limit': 'torque_cmd', 'sensor_silent': 'force_sensor/wrench',
            'raw_nan': 'force_sensor/raw', 'raw_saturated': 'force_sensor/raw',
            'param_burst': None}
SHORT_PROCESSES = ('kill_controller', 'kill_guard', 'kill_recorder', 'disk_full',
                   'udp_silence')
# Realtime: the device zeroes its motors when its newest command is older than this [s].
RT_COMMAND_TIMEOUT_S = 0.05
# Processes (lockstep): wall time the device waits for a command before a zero-torque step [s].
PROC_COMMAND_TIMEOUT_S = 0.2
# Safe torque: the applied effort within this of zero [Nm]. The motor model's current loop makes
# the applied torque decay towards a zero command (by about a factor 4 per sample at 1 kHz), so an
# exact zero is reached only after tens of samples; 10 mNm is 0.1 % of the smaller limit.
SAFE_TORQUE_NM = 1e-2
# Samples at the end over which recovery is judged, and the fraction of them (and of the guard's
# last statuses) that must carry torque (pass commands).
RECOVERY_SAMPLES = 30
RECOVERED_FRACTION = 0.8
# Realtime: once the planned run is over, it goes on (at most this much wall time [s]) until the
# loop has recovered by the same criterion over its last samples, so that a stall of a loaded
# machine in the tail is not taken for a loop that did not recover (the run's extra wall time:
# ``recovery_wait_s``). A loop that does not recover is judged after the whole grace.
RECOVERY_GRACE_S = 5.0
_KILL = {'kill_controller': 'controller', 'kill_virtual_env': 'virtual_env',
         'kill_force_sensor': 'force_sensor', 'kill_guard': 'torque_guard'}


def _series(joints: list[tuple[int, Any]], s1_ns: int, period_ns: int) -> dict[int, np.ndarray]:
    """Applied effort by sample index k (k = 1 at stamp ``s1_ns``)."""
    out = {}
    for stamp, msg in joints:
        if len(msg.effort) == 2:
            out[(stamp - s1_ns) // period_ns + 1] = np.asarray(msg.effort, dtype=float)
    return out


def _judge(r: dict[str, Any], tau: dict[int, np.ndarray], limits: np.ndarray, k_fault: int,
           k_end: int, expect: str) -> None:
    """Samples to safe, largest torque during, within limits, recovery and the step after."""
    ks = sorted(tau)
    during = [k for k in ks if k_fault <= k < k_end]
    r['samples_published'] = len(ks)
    r['k_fault'], r['k_end'] = int(k_fault), int(k_end)
    r['max_abs_tau_during'] = (np.max([np.abs(tau[k]) for k in during], axis=0).tolist()
                               if during else None)
    r['max_abs_tau_run'] = np.max([np.abs(tau[k]) for k in ks], axis=0).tolist() if ks else None
    r['within_limits'] = bool(all(np.all(np.abs(tau[k]) <= limits + 1e-9) for k in ks))
    bound = SAFE_TORQUE_NM if expect == 'zero' else limits + 1e-9  # 'clip': within the limits
    safe = next((k for k in during if np.all(np.abs(tau[k]) <= bound)), None)
    r['samples_to_safe'] = (None if expect not in ('zero', 'clip') or safe is None
                            else int(safe - k_fault))
    r['safe_reached'] = expect not in ('zero', 'clip') or safe is not None
    after = [k for k in ks if k >= k_end]
    again = next((k for k in after if np.any(np.abs(tau[k]) > SAFE_TORQUE_NM)), None)
    r['samples_to_torque_again'] = None if again is None else int(again - k_end)
    r['tail_with_torque'], r['recovered'] = _recovered(tau, after,
                                                       r.get('guard_tail_passing', 0.0))
    steps = [np.abs(tau[b] - tau[a]) for a, b in zip(after, after[1:], strict=False)]
    r['max_step_after'] = np.max(steps, axis=0).tolist() if steps else [0.0, 0.0]
    r['step_within_limits'] = bool(all(np.all(s <= limits + 1e-9) for s in steps))


def _recovered(tau: dict[int, np.ndarray], after: list[int], passing: float
               ) -> tuple[float, bool]:
    """(fraction of the last samples with torque, recovered) over the samples ``after`` a fault.

    Recovered: torque again on at least RECOVERED_FRACTION of the last RECOVERY_SAMPLES samples,
    and the guard passing commands (intervention none or clip) on as many of its last statuses
    (``passing``). A fraction, not every sample: on the wall clock a stall of the machine may
    zero a few of them.
    """
    tail = after[-RECOVERY_SAMPLES:]
    with_torque = float(np.mean([np.any(np.abs(tau[k]) > SAFE_TORQUE_NM) for k in tail])
                        ) if tail else 0.0
    return with_torque, bool(len(tail) == RECOVERY_SAMPLES and with_torque >= RECOVERED_FRACTION
                             and passing >= RECOVERED_FRACTION)


def _spin_until_recovered(graph, seconds: float, recovered) -> float:
    """Spin ``seconds``, then on until ``recovered()`` (at most RECOVERY_GRACE_S); the extra s."""
    graph.spin_for(seconds)
    t0 = time.monotonic()
    while not recovered() and time.monotonic() - t0 < RECOVERY_GRACE_S:
        graph.spin_for(0.05)
    return time.monotonic() - t0


def _passing(status: list[tuple[int, Any]]) -> float:
    """Fraction of the guard's last RECOVERY_SAMPLES statuses passing commands (none, clip)."""
    tail = [m.intervention for _, m in status[-RECOVERY_SAMPLES:]]
    return float(np.mean([i in ('none', 'clip') for i in tail])) if tail else 0.0


def _monitor(ctx, depth: int = 1000):
    """A node recording /joint_states, /device/timing and /torque_guard/status (deep queues)."""
    import rclpy
    from haptic_msgs.msg import GuardStatus, LoopTiming
    from sensor_msgs.msg import JointState

    from haptic_common.ros_util import stamp_to_ns

    node = rclpy.create_node('fault_monitor', context=ctx)
    rec: dict[str, list] = {'joints': [], 'timing': [], 'status': []}
    for key, typ, topic in (('joints', JointState, 'joint_states'),
                            ('timing', LoopTiming, 'device/timing'),
                            ('status', GuardStatus, 'torque_guard/status')):
        node.create_subscription(
            typ, topic, lambda m, key=key: rec[key].append((stamp_to_ns(m.header.stamp), m)),
            depth)
    return node, rec


# --- realtime, in process ------------------------------------------------------------------------

def _bag_dir(workdir: Path | None, mode: str, fault: str | None) -> Path:
    import tempfile

    root = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix=f'faults_{mode}_'))
    bag = root / 'bags' / (fault or 'baseline')
    if bag.exists():
        shutil.rmtree(bag)
    bag.parent.mkdir(parents=True, exist_ok=True)
    return bag


def run_realtime_fault(fault: str | None, duration_s: float = 3.0, t_fault_s: float = 1.0,
                       length_s: float = 0.5, scenario: str = 'static_holds',
                       workdir: Path | None = None) -> dict[str, Any]:
    """The point in realtime, in process, with one fault over ``[t_fault_s, +length_s)`` wall s.

    The recorder records into ``workdir/bags/<fault>`` (a temporary folder without ``workdir``).
    """
    from std_srvs.srv import SetBool

    from haptic_common.isolation import isolated_context
    from haptic_common.lockstep import LockstepGraph
    from haptic_common.ros_util import stamp_to_ns
    from hil_bridge.loop_nodes import node_classes
    from hil_bridge.workbench.experiment import _overrides, _recorder_params, graph_params
    from hil_bridge.workbench.faults import INTERPOSED, _configure

    if fault is not None and fault.startswith('udp_'):
        return run_realtime_udp_fault(fault, duration_s, t_fault_s, length_s, scenario)
    if fault is not None and fault not in REALTIME_FAULTS:
        raise ValueError(f'unknown realtime fault {fault!r}; one of {", ".join(REALTIME_FAULTS)}')
    expect = REALTIME_FAULTS.get(fault, '')
    point = _point(scenario)
    params = graph_params(point, realtime=True)
    params['haptic_device']['command_timeout'] = RT_COMMAND_TIMEOUT_S
    params['recorder'] = _recorder_params(_bag_dir(workdir, 'realtime', fault), True)
    controller = f'{point.controller}_controller'
    classes = node_classes()
    period_ns = int(round(1e9 / point.sample_rate))
    limits = np.asarray(configured_torque_limits(params['torque_guard']), dtype=float)
    # the controller's torque always goes through the fault_injector; the force sensor's wrench
    # and the device's A/D reading only in the runs of the faults injected there
    remaps = {controller: ['--ros-args', '-r', f'torque_cmd:={FAULTS_PREFIX}torque_cmd']}
    topic = INJECTED.get(fault)
    if topic is not None and topic != 'torque_cmd':
        remaps[INTERPOSED[topic][0]] = ['--ros-args', '-r', f'{topic}:={FAULTS_PREFIX}{topic}']
    r: dict[str, Any] = {'fault': fault or 'baseline', 'mode': 'realtime', 'expect': expect,
                         'command_timeout_samples': int(round(RT_COMMAND_TIMEOUT_S
                                                              * point.sample_rate))}

    def make(name, ctx):
        return classes[name](context=ctx, parameter_overrides=_overrides(params[name]),
                             cli_args=remaps.get(name))

    kills = {**_KILL, 'kill_controller': controller}
    wall0 = time.monotonic()
    with isolated_context() as ctx:
        nodes = {name: make(name, ctx) for name in params}
        injector = _make_injector(ctx)
        monitor, rec = _monitor(ctx, depth=5000)
        dead = []
        graph = LockstepGraph([*nodes.values(), injector, monitor], context=ctx)
        try:
            graph.wait_for_matched(timeout=30.0)
            device = nodes['haptic_device']
            graph.start()
            s1 = device.stamp_ns
            graph.spin_for(t_fault_s)
            k_fault = device.k
            before = _counts(device)
            injected: list[int] = []  # stamps of the commands the injector changed
            burst = {'accepted': 0, 'refused': 0, 'raised': 0}
            if fault in INJECTED:  # as in lockstep, from the device's newest sample on
                window = _Window(device.stamp_ns // period_ns, 2**62, period_ns)
                _configure(fault, window, nodes, burst, limits)
                if 'torque_cmd' in window.transforms:
                    window.transforms['torque_cmd'] = _stamped(
                        window.transforms['torque_cmd'], injected, stamp_to_ns)
                injector.window = window
            elif fault == 'estop':
                t_estop = device.stamp_ns
                nodes['torque_guard']._on_enable(SetBool.Request(data=False), SetBool.Response())
            elif fault == 'disk_full':
                _fill_disk(nodes['recorder'])  # ENOSPC from the recorder's file from now on
            elif fault in kills:
                # Never runs again and no shutdown handler runs, as after SIGKILL; destroyed at
                # the end (events already queued for it must not reach a destroyed node).
                victim = nodes.pop(kills[fault])
                for pub in victim.publishers:  # silent from now on, queued callbacks included
                    pub.publish = _silent
                graph.executor.remove_node(victim)
                graph.nodes.remove(victim)
                dead.append(victim)
            graph.spin_for(length_s)
            k_end = device.k
            during = _counts(device)
            if fault in INJECTED:
                injector.window.k1 = device.stamp_ns // period_ns
            elif fault == 'estop':
                nodes['torque_guard']._on_enable(SetBool.Request(data=True), SetBool.Response())
            elif fault in kills:
                i_restart = len(rec['status'])
                nodes[kills[fault]] = graph.add(make(kills[fault], ctx))

            def back() -> bool:  # the criterion of _judge on the newest samples
                tau = _series(rec['joints'][-2 * RECOVERY_SAMPLES:], s1, period_ns)
                return _recovered(tau, [k for k in sorted(tau) if k >= k_end],
                                  _passing(rec['status']))[1]
            r['recovery_wait_s'] = _spin_until_recovered(
                graph, max(0.5, duration_s - t_fault_s - length_s), back)
            end = _counts(device)
            r['samples_stepped'] = int(device.k)
            r['force_sensor_dropped'] = int(getattr(nodes.get('force_sensor'), 'dropped', 0))
            r['injected_messages'] = injector.injected
            r['parameter_changes'] = burst
            stats = nodes['recorder'].close_bag()
            r['recorder'] = {'written': stats['total_written'], 'dropped': stats['total_dropped'],
                             'failed': stats.get('failed', '')}
            r.update(check_bag(params['recorder']['output'], stats['total_written'],
                               bool(stats.get('failed')), stats.get('kept')))
        finally:
            graph.close()
            for node in [*nodes.values(), injector, monitor, *dead]:
                node.destroy_node()
    r['wall_s'] = time.monotonic() - wall0
    r['counts_during'] = {k: during[k] - before[k] for k in before}
    r['counts'] = end
    last = rec['timing'][-1][1] if rec['timing'] else None
    r['timing_last'] = {} if last is None else {
        f: int(getattr(last, f)) for f in ('sample', 'samples_stepped', 'samples_not_published',
                                           'late_commands', 'command_timeouts',
                                           'deadline_misses', 'refused_commands')}
    r['guard_counts'] = (_guard_counts(rec['status'][i_restart:], 0) if fault == 'kill_guard'
                         else _guard_counts(rec['status'], s1 + (k_fault - 1) * period_ns))
    r['guard_intervention_end'] = rec['status'][-1][1].intervention if rec['status'] else ''
    r['guard_tail_passing'] = _passing(rec['status'])
    tau = _series(rec['joints'], s1, period_ns)
    _judge(r, tau, limits, k_fault, k_end, expect)
    r['series'] = tau
    # The guard's output at the sample of the fault (the device applies it when it arrives:
    # samples to safe above): every changed command's status, stamped as the command
    if injected:
        r.update(_guard_at_sample(rec['status'], injected, expect, limits, period_ns))
    elif fault == 'estop':
        r.update(_guard_at_sample(rec['status'], [t_estop], expect, limits, period_ns,
                                  after=True))
    # Every stepped sample is either published or counted as not published.
    r['counts_add_up'] = bool(len(tau) + end['samples_not_published'] <= end['samples_stepped']
                              and (last is None or int(last.samples_stepped) == int(last.sample)))
    r['published_plus_not_published'] = len(tau) + end['samples_not_published']
    return r


def run_realtime_udp_fault(fault: str | None, duration_s: float = 3.0, t_fault_s: float = 1.0,
                           length_s: float = 0.5, scenario: str = 'static_holds'
                           ) -> dict[str, Any]:
    """The point on ``udp_rig`` and a realtime ``udp_sim_target`` with one link fault.

    The fault lasts over ``[t_fault_s, +length_s)`` wall seconds; the target runs on loopback, in
    a thread of this process. It steps at the sample rate on the wall clock and applies the
    newest command; it zeroes its D/A once that command is older than ``RT_COMMAND_TIMEOUT_S``.
    The torque of step k is the D/A codes the target applied (zero when it had none or the
    amplifiers were disabled).
    ``udp_silence`` (every frame lost, both ways) lasts until the rig has declared the target
    silent (``target_timeout``); the rig is then started again (``~/start``).
    """
    import socket

    from haptic_common.isolation import isolated_context
    from haptic_common.lockstep import LockstepGraph
    from haptic_device_sim.device import DeviceSimulator
    from hil_bridge.loop_nodes import node_classes
    from hil_bridge.udp_protocol import StateFrame, encode_state
    from hil_bridge.udp_sim_target import DeviceTargetModel, LinkFaults, SimTarget
    from hil_bridge.workbench.experiment import _overrides, graph_params
    from hil_bridge.workbench.faults import _device_config

    if fault is not None and fault not in REALTIME_FAULTS:
        raise ValueError(f'unknown realtime fault {fault!r}; one of {", ".join(REALTIME_FAULTS)}')
    expect = REALTIME_FAULTS.get(fault, '')
    point = _point(scenario)
    params = graph_params(point, realtime=True)
    device_values = params.pop('haptic_device')
    model = _RecordingModel(DeviceTargetModel(DeviceSimulator(_device_config(device_values)),
                                              point.sample_rate))
    target = SimTarget(model, port=0, mode='realtime', sample_rate=point.sample_rate,
                       command_timeout=RT_COMMAND_TIMEOUT_S)
    lsb = np.asarray(model.model.dac_lsb, dtype=float)
    limits = np.asarray(configured_torque_limits(params['torque_guard']), dtype=float)
    classes = node_classes()
    windows = link_faults()
    r: dict[str, Any] = {'fault': fault or 'udp_baseline', 'mode': 'realtime', 'expect': expect,
                         'command_timeout_samples': int(round(RT_COMMAND_TIMEOUT_S
                                                              * point.sample_rate))}
    wall0 = time.monotonic()
    foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    foreign.bind(('127.0.0.1', 0))
    target.start()
    try:
        with isolated_context() as ctx:
            nodes = [classes[name](context=ctx, parameter_overrides=_overrides(values))
                     for name, values in params.items()]
            rig = udp_rig(ctx, target.port)
            monitor, rec = _monitor(ctx, depth=5000)
            graph = LockstepGraph([rig, *nodes, monitor], context=ctx)
            try:
                graph.wait_for_matched(timeout=30.0)
                rig.start()
                graph.spin_for(t_fault_s)
                k_fault = len(model.applied)
                if fault in windows:
                    target.faults = windows[fault]
                if fault == 'udp_silence':
                    t_silent = time.monotonic()
                    while not rig.silent and time.monotonic() < t_silent + 5.0:
                        graph.spin_for(0.01)
                    r['silence_detected_s'] = time.monotonic() - t_silent
                else:
                    end = time.monotonic() + length_s
                    while time.monotonic() < end:
                        if fault == 'udp_foreign':  # a valid state frame from elsewhere
                            frame = StateFrame(target.sequence + 1, 10**12, (99999, 99999),
                                               (0, 0))
                            foreign.sendto(encode_state(frame), ('127.0.0.1', rig.local_port))
                        graph.spin_for(0.001)
                k_end = len(model.applied)
                target.faults = LinkFaults()
                r['rig_restarts'] = 0

                def restart_if_silent() -> None:
                    # ~/start after the silence: the loop goes on. Outside udp_silence a stall of
                    # a loaded machine (the target shares this process) can make the rig take
                    # the target for silent too; it is started again and counted the same way.
                    if rig.silent:
                        rig.start()
                        r['rig_restarts'] += 1
                restart_if_silent()

                def back() -> bool:  # the criterion of _judge on the newest steps
                    restart_if_silent()
                    n = len(model.applied)
                    first = max(k_end - 1, n - RECOVERY_SAMPLES)  # index k is sample k + 1
                    tau = {k + 1: (np.zeros(2) if c is None else np.asarray(c, float) * lsb)
                           for k, c in zip(range(first, n),
                                           list(model.applied)[first:n], strict=False)}
                    return _recovered(tau, sorted(tau), _passing(rec['status']))[1]
                r['recovery_wait_s'] = _spin_until_recovered(
                    graph, max(0.5, duration_s - t_fault_s - length_s), back)
                n_run = len(model.applied)  # the steps after this are the rig's stop (disabled)
                r['samples_reached'] = n_run
                r['link'] = rig.link_counts()
                r['target'] = target.counts()
            finally:
                graph.close()
                rig.stop()
                for node in [rig, *nodes, monitor]:
                    node.destroy_node()
    finally:
        target.stop()
        foreign.close()
    r['wall_s'] = time.monotonic() - wall0
    applied = list(model.applied)[:n_run]
    tau = {k + 1: (np.zeros(2) if c is None else np.asarray(c, dtype=float) * lsb)
           for k, c in enumerate(applied)}
    r['guard_counts'] = _guard_counts(rec['status'], 0)
    r['guard_intervention_end'] = rec['status'][-1][1].intervention if rec['status'] else ''
    r['guard_tail_passing'] = _passing(rec['status'])
    _judge(r, tau, limits, k_fault, k_end, expect)
    r['series'] = tau
    r['zero_steps'] = int(sum(c is None for c in applied))
    r['stale_steps'] = int(r['target'].get('stale_commands', 0))
    r['samples'] = len(applied)
    return r


def _silent(*_args, **_kwargs) -> None:
    return None


def _stamped(transform, stamps: list[int], stamp_to_ns):
    """``transform``, recording the stamp of every message it changes into ``stamps``."""
    def wrapped(msg):
        stamps.append(stamp_to_ns(msg.header.stamp))
        return transform(msg)
    return wrapped


def _guard_at_sample(status: list[tuple[int, Any]], stamps: list[int], expect: str,
                     limits: np.ndarray, period_ns: int, after: bool = False) -> dict[str, Any]:
    """The guard's output for the commands a fault changed, at their own stamps.

    ``guard_safe_at_sample``: [statuses of those stamps whose sent torque is the safe one (zero;
    within the limits for ``clip``), statuses of those stamps seen]; ``guard_samples_to_safe``:
    from the first changed command to the first safe status, in samples (0: at that very
    sample). With ``after`` (the e-stop, no command changed) ``stamps`` is the device's stamp
    when the fault began and the first safe status at or after it counts.
    """
    def safe(m) -> bool:
        sent = np.asarray(m.torque_sent, dtype=float)
        if expect == 'clip':
            return bool(sent.size and np.all(np.abs(sent) <= limits + 1e-9))
        return bool(sent.size and np.all(sent == 0.0))

    if after:
        first = next((s for s, m in status if s >= stamps[0] and safe(m)), None)
        return {'guard_samples_to_safe': None if first is None else
                int((first - stamps[0]) // period_ns)}
    wanted = set(stamps)
    seen = [(s, safe(m)) for s, m in status if s in wanted]
    first = next((s for s, ok in seen if ok), None)
    return {'guard_safe_at_sample': [sum(ok for _, ok in seen), len(seen)],
            'guard_samples_to_safe': None if first is None else
            int((first - min(stamps)) // period_ns)}


def _counts(device) -> dict[str, int]:
    return {'samples_stepped': int(device.k),
            'samples_not_published': int(device.samples_not_published),
            'late_commands': int(device.late_commands),
            'command_timeouts': int(device.command_timeouts),
            'deadline_misses': int(device.deadline_misses),
            'refused_commands': int(device.refused_commands)}


# --- as processes (lockstep), real SIGKILL -------------------------------------------------------

def run_process_fault(fault: str | None, n_samples: int = 300, k0: int = 150, length: int = 30,
                      scenario: str = 'static_holds', workdir: Path | None = None,
                      timeout_s: float = 120.0) -> dict[str, Any]:
    """The point with every node its own process; one fault from sample ``k0`` for ``length``.

    A kill is a SIGKILL of the node's process; the node is started again from the same command
    line after ``length`` samples (the recorder is not: its bag is recovered at the end). The loop
    runs until ``n_samples`` and until the restarted node has been back for ``RECOVERY_SAMPLES``
    samples. ``disk_full`` limits the recorder's file size to what it has written at ``k0``.
    """
    import resource
    import tempfile

    import yaml
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import SetBool, Trigger

    from haptic_common.isolation import init_context, process_environ, reserve_domain
    from hil_bridge.workbench.bag_recovery import RecoveryError, recover_bag
    from hil_bridge.workbench.experiment import (
        NODES,
        ScenarioError,
        _nest,
        _recorder_params,
        _wait_graph,
        close_process_graph,
        executable,
        graph_params,
        stop_processes,
    )

    if fault is not None and fault not in PROCESS_FAULTS:
        raise ValueError(f'unknown process fault {fault!r}; one of {", ".join(PROCESS_FAULTS)}')
    expect = PROCESS_FAULTS.get(fault, '')
    point = _point(scenario)
    params = graph_params(point)
    params['haptic_device']['command_timeout'] = PROC_COMMAND_TIMEOUT_S
    controller = f'{point.controller}_controller'
    period_ns = int(round(1e9 / point.sample_rate))
    limits = np.asarray(configured_torque_limits(params['torque_guard']), dtype=float)
    workdir = Path(workdir or tempfile.mkdtemp(prefix='faults_processes_')) / (fault or 'baseline')
    if workdir.exists():
        shutil.rmtree(workdir)
    workdir.mkdir(parents=True)
    bag = workdir / 'bag'
    params['recorder'] = _recorder_params(bag, False)
    r: dict[str, Any] = {'fault': fault or 'baseline', 'mode': 'processes', 'expect': expect}
    procs: dict[str, subprocess.Popen] = {}
    logs = {}
    commands = {}
    wall0 = time.monotonic()
    lease = reserve_domain()
    env = process_environ(lease.domain_id)
    ctx = init_context(lease.domain_id, env['ROS_AUTOMATIC_DISCOVERY_RANGE'])
    monitor, rec = _monitor(ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(monitor)

    def spawn(name):
        logs.setdefault(name, open(workdir / f'{name}.log', 'a'))  # noqa: SIM115 (closed below)
        procs[name] = subprocess.Popen(commands[name], stdout=logs[name],
                                       stderr=subprocess.STDOUT, env=env)

    def sample() -> int:
        return int(rec['timing'][-1][1].sample) if rec['timing'] else 0

    def call(client, request):
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        return future.result()

    deadline = time.monotonic() + timeout_s

    def spin_until(cond, what):
        while not cond():
            executor.spin_once(timeout_sec=0.02)
            dead = [n for n, p in procs.items() if p.poll() is not None and n != victim
                    and n not in left_dead]
            if dead:
                raise ScenarioError(f'{dead} exited; logs in {workdir}')
            if time.monotonic() > deadline:
                raise ScenarioError(f'{what}: sample {sample()} after {timeout_s} s; '
                                    f'logs in {workdir}')

    victim = None
    left_dead: set[str] = set()
    order = ['recorder', 'torque_guard', controller, 'virtual_env', 'force_sensor',
             'haptic_device']
    try:
        for name in order:
            package, exe, _ = NODES[name]
            path = workdir / f'{name}.yaml'
            path.write_text(yaml.safe_dump({name: {'ros__parameters': _nest(params[name])}}))
            commands[name] = [str(executable(package, exe)), '--ros-args', '--params-file',
                              str(path)]
            spawn(name)
        _wait_graph(monitor, executor, procs, workdir)
        enable = monitor.create_client(SetBool, 'torque_guard/enable')
        start = monitor.create_client(Trigger, 'haptic_device/start')
        if not start.wait_for_service(timeout_sec=10.0):
            raise ScenarioError('the device has no ~/start service')
        call(start, Trigger.Request())
        spin_until(lambda: sample() >= k0, 'before the fault')
        k_fault = sample()
        if fault == 'estop':
            call(enable, SetBool.Request(data=False))
        elif fault == 'disk_full':  # every write beyond what is written fails (EFBIG)
            size = sum(f.stat().st_size for f in bag.glob('*.mcap'))
            resource.prlimit(procs['recorder'].pid, resource.RLIMIT_FSIZE, (size, size))
            r['recorder_file_limit_bytes'] = size
        elif fault in _KILL or fault == 'kill_recorder':
            victim = {'kill_controller': controller, 'kill_recorder': 'recorder'}.get(
                fault) or _KILL[fault]
            procs[victim].send_signal(signal.SIGKILL)
            procs[victim].wait()
            r['victim_returncode'] = procs[victim].returncode
            if victim == 'recorder':  # not started again: the loop does not need it
                left_dead.add(victim)
                victim = None
        spin_until(lambda: sample() >= k_fault + length, 'during the fault')
        k_end = sample()
        if fault == 'estop':
            call(enable, SetBool.Request(data=True))
        elif victim is not None:
            i_restart = len(rec['status'])
            spawn(victim)
            victim = None
        s1 = period_ns  # lockstep: sample k is stamped k / sample_rate

        def recovered_for(n):
            tau = _series(rec['joints'], s1, period_ns)
            back = [k for k in sorted(tau)
                    if k >= k_end and np.any(np.abs(tau[k]) > SAFE_TORQUE_NM)]
            return bool(back) and sample() >= max(n_samples, back[0] + n)
        if expect == 'zero':
            spin_until(lambda: recovered_for(RECOVERY_SAMPLES), 'after the fault')
        else:
            spin_until(lambda: sample() >= n_samples, 'after the fault')

        def back() -> bool:  # the criterion of _judge on the newest samples
            tau = _series(rec['joints'][-2 * RECOVERY_SAMPLES:], s1, period_ns)
            return _recovered(tau, [k for k in sorted(tau) if k >= k_end],
                              _passing(rec['status']))[1]
        # A restarted process may answer only now and then at first (a loaded machine): the run
        # goes on, at most RECOVERY_GRACE_S, until the loop is back by that criterion.
        t_wait = time.monotonic()
        spin_until(lambda: back() or time.monotonic() - t_wait > RECOVERY_GRACE_S,
                   'after the fault')
        r['recovery_wait_s'] = time.monotonic() - t_wait
        executor.spin_once(timeout_sec=0.05)
    finally:
        stop_processes(procs, ['haptic_device', 'force_sensor', 'virtual_env', controller,
                               'torque_guard', 'recorder'])
        close_process_graph(logs, executor, monitor, ctx, lease)
    r['wall_s'] = time.monotonic() - wall0
    r['domain_id'] = lease.domain_id
    last = rec['timing'][-1][1]
    r['samples_stepped'] = int(last.sample)
    r['counts'] = {'missed_commands': int(last.missed_commands),
                   'refused_commands': int(last.refused_commands)}
    # A restarted guard counts from zero: its own counts.
    r['guard_counts'] = (_guard_counts(rec['status'][i_restart:], 0) if fault == 'kill_guard'
                         else _guard_counts(rec['status'], k_fault * period_ns))
    r['guard_intervention_end'] = rec['status'][-1][1].intervention if rec['status'] else ''
    r['guard_tail_passing'] = _passing(rec['status'])
    tau = _series(rec['joints'], period_ns, period_ns)
    _judge(r, tau, limits, k_fault, k_end, expect)
    r['series'] = tau
    r['recorder'] = _recorder_outcome(workdir / 'recorder.log', bag, fault, k_fault,
                                      recover_bag, RecoveryError)
    # the bag read back: closed by its recorder, or (killed, a failed write) once recovered
    recover = fault == 'kill_recorder' or bool(r['recorder']['failed'])
    kept = _KEPT.findall((workdir / 'recorder.log').read_text(errors='replace')) if (
        workdir / 'recorder.log').is_file() else []
    r.update(check_bag(bag, None if recover else r['recorder']['written'], recover,
                       int(kept[-1]) if kept else None))
    # Lockstep publishes every sample it steps; the monitor's own queue may drop some.
    r['counts_add_up'] = bool(int(last.samples_not_published) == 0
                              and int(last.samples_stepped) == int(last.sample))
    r['samples_seen'] = len(tau)
    return r


# --- the UDP link as processes (realtime target), faults on the wire ----------------------------

class _Relay:
    """The wire between the ``udp_rig`` and ``udp_sim_target`` processes: a thread of the suite.

    ``udp_rig`` is configured to talk to ``port`` (its ``target_address``:``target_port``, the only
    sender it hears); each datagram from it goes on to the target from a second socket, which the
    target then answers, and each state frame goes back from ``port``. The link's faults are a
    :class:`hil_bridge.udp_sim_target.FaultyLink` (``link.faults``, replaced at the window's
    edges): frames lost both ways, state frames duplicated, corrupted and reordered, as the
    target injects them on its own socket in process. The rig's address is what its first
    datagram came from (``rig``), the newest state frame's sequence ``state_sequence``. Every
    state frame says which command the target applied over its step: with the commands passed
    on, ``steps`` holds the D/A codes of the target's newest steps (None: zero torque) with the
    time the frame came, so that the run sees the loop commanding again as the target's record
    will show it.
    """

    def __init__(self, target_port: int, faults) -> None:
        import collections
        import socket
        import threading

        from hil_bridge.udp_sim_target import FaultyLink

        self.link = FaultyLink(faults)
        self.target = ('127.0.0.1', int(target_port))
        self._rig_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._rig_side.bind(('127.0.0.1', 0))
        self.port = self._rig_side.getsockname()[1]
        self._target_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._target_side.bind(('127.0.0.1', 0))
        self.rig: tuple[str, int] | None = None
        self.state_sequence: int | None = None
        self.steps: collections.deque = collections.deque(maxlen=4 * RECOVERY_SAMPLES)
        self._sent: collections.OrderedDict = collections.OrderedDict()  # state seq -> codes
        self.passed = {'commands': 0, 'states': 0}
        self.last_command_at = 0.0  # wall time the newest datagram went on to the target
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='udp_relay', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import select

        from hil_bridge.udp_protocol import (
            FLAG_ENABLE,
            NO_SEQUENCE,
            FrameError,
            decode_command,
            decode_state,
        )

        socks = [self._rig_side, self._target_side]
        while not self._stop.is_set():
            ready, _, _ = select.select(socks, [], [], 0.02)
            for sock in ready:
                try:
                    data, sender = sock.recvfrom(2048)
                except OSError:
                    continue
                try:
                    if sock is self._rig_side:
                        self.rig = sender[:2]
                        if self.link.drop_incoming():
                            continue
                        self._target_side.sendto(data, self.target)
                        self.passed['commands'] += 1
                        self.last_command_at = time.monotonic()
                        try:
                            cmd = decode_command(data)
                        except FrameError:
                            continue
                        self._sent[cmd.state_sequence] = (tuple(cmd.dac_counts)
                                                          if cmd.flags & FLAG_ENABLE else None)
                        if len(self._sent) > 1000:
                            self._sent.popitem(last=False)
                    elif sender[:2] == self.target and self.rig is not None:
                        try:
                            frame = decode_state(data)
                            self.state_sequence = frame.sequence
                            self.steps.append((time.monotonic(), None if (
                                frame.applied_sequence == NO_SEQUENCE) else self._sent.get(
                                    frame.applied_sequence)))
                        except FrameError:
                            pass
                        for datagram in self.link.outgoing(data):
                            self._rig_side.sendto(datagram, self.rig)
                            self.passed['states'] += 1
                except OSError:
                    continue

    def counts(self) -> dict[str, int]:
        """What the wire did: injected faults and frames passed on."""
        f = self.link
        return {'states_dropped': f.frames_dropped, 'commands_dropped': f.commands_dropped,
                'states_duplicated': f.frames_duplicated, 'states_corrupted': f.frames_corrupted,
                'states_reordered': f.frames_reordered,
                'commands_passed': self.passed['commands'],
                'states_passed': self.passed['states']}

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._rig_side.close()
        self._target_side.close()


_TARGET_PORT = re.compile(r'udp_sim_target: realtime at .* on [\d.]+:(\d+),')
_TARGET_COUNTS = re.compile(r'udp_sim_target: (\{.*\})')


def run_process_udp_fault(fault: str | None, duration_s: float = 3.0, t_fault_s: float = 1.0,
                          length_s: float = 0.5, scenario: str = 'static_holds',
                          workdir: Path | None = None, timeout_s: float = 120.0
                          ) -> dict[str, Any]:
    """The point on ``udp_rig`` and a realtime ``udp_sim_target``, each its own process.

    The loop's other nodes (force sensor, VE, controller, guard) are processes as in
    :func:`run_process_fault`, in a ROS domain of the run's own; ``udp_rig`` runs from its
    installed executable with a params file, the target from its ``udp_sim_target`` executable
    in realtime (``--record``: the D/A codes applied at every step and their wall time). The
    rig talks to a :class:`_Relay` (the wire), which passes frames on to the target and injects
    the link's faults over ``[t_fault_s, +length_s)`` wall seconds after the rig's ``~/start``;
    ``udp_foreign`` sends valid state frames (the next sequence number) from a third socket to
    the rig's port; ``udp_silence`` lasts until the rig reports the target silent on
    ``/udp_rig/status`` (ERROR), then ``~/start`` is called. The torque of step k (k = 1 the
    first step at which the target applied a command after ``~/start``) is the D/A codes the
    target applied; the link's counts are the rig's last ``/udp_rig/status`` after the run, the
    target's over the run from its record (``stale_steps``), and its closing line (``target``).
    """
    import ast
    import socket
    import tempfile

    import rclpy
    import yaml
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from haptic_msgs.msg import GuardStatus
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    from haptic_common.isolation import init_context, process_environ, reserve_domain
    from haptic_common.ros_util import stamp_to_ns
    from haptic_device_sim.device import DeviceSimulator
    from hil_bridge.loop_nodes import LOOP_NODES, shipped_params
    from hil_bridge.udp_protocol import StateFrame, encode_state
    from hil_bridge.udp_sim_target import LinkFaults
    from hil_bridge.workbench.experiment import (
        NODES,
        ScenarioError,
        _nest,
        _wait_graph,
        close_process_graph,
        executable,
        graph_params,
        stop_processes,
    )
    from hil_bridge.workbench.faults import RIG_TARGET_TIMEOUT_S, _device_config

    if fault is not None and not (fault in PROCESS_FAULTS and fault.startswith('udp_')):
        raise ValueError(f'unknown process udp fault {fault!r}; one of '
                         f'{", ".join(n for n in PROCESS_FAULTS if n.startswith("udp_"))}')
    expect = PROCESS_FAULTS.get(fault, '')
    point = _point(scenario)
    params = graph_params(point, realtime=True)
    device_values = params.pop('haptic_device')
    lsb = np.asarray(DeviceSimulator(_device_config(device_values)).motor.dac_lsb, dtype=float)
    limits = np.asarray(configured_torque_limits(params['torque_guard']), dtype=float)
    controller = f'{point.controller}_controller'
    windows = link_faults()
    workdir = Path(workdir or tempfile.mkdtemp(prefix='faults_processes_')) / (
        fault or 'udp_baseline')
    if workdir.exists():
        shutil.rmtree(workdir)
    workdir.mkdir(parents=True)
    r: dict[str, Any] = {'fault': fault or 'udp_baseline', 'mode': 'processes',
                         'expect': expect, 'target_mode': 'realtime',
                         'command_timeout_samples': int(round(RT_COMMAND_TIMEOUT_S
                                                              * point.sample_rate))}
    procs: dict[str, subprocess.Popen] = {}
    logs = {}
    wall0 = time.monotonic()
    lease = reserve_domain()
    env = process_environ(lease.domain_id)
    ctx = init_context(lease.domain_id, env['ROS_AUTOMATIC_DISCOVERY_RANGE'])
    monitor = rclpy.create_node('fault_monitor', context=ctx)
    rec: dict[str, list] = {'status': [], 'status_t': [], 'link': []}

    def on_status(m) -> None:
        rec['status'].append((stamp_to_ns(m.header.stamp), m))
        rec['status_t'].append(time.monotonic())
    monitor.create_subscription(GuardStatus, 'torque_guard/status', on_status, 1000)
    monitor.create_subscription(DiagnosticArray, 'udp_rig/status',
                                lambda m: rec['link'].append((time.monotonic(), m)), 100)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(monitor)
    foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    foreign.bind(('127.0.0.1', 0))
    relay = None
    target = None
    record = workdir / 'applied.npy'
    deadline = time.monotonic() + timeout_s

    def spawn(name, command):
        logs[name] = open(workdir / f'{name}.log', 'w')  # noqa: SIM115 (closed below)
        return subprocess.Popen(command, stdout=logs[name], stderr=subprocess.STDOUT, env=env)

    def spin(seconds: float, until=None) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until is not None and until()):
            executor.spin_once(timeout_sec=0.005)
            dead = [n for n, p in [*procs.items(), ('udp_sim_target', target)]
                    if p is not None and p.poll() is not None]
            if dead:
                raise ScenarioError(f'{dead} exited; logs in {workdir}')
            if time.monotonic() > deadline:
                raise ScenarioError(f'{r["fault"]}: not done after {timeout_s} s; logs in '
                                    f'{workdir}')

    def call(client, request):
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        return future.result()

    def silent() -> bool:
        return any(st.level == DiagnosticStatus.ERROR for _, m in rec['link'] for st in m.status)

    try:
        path = workdir / 'haptic_device.yaml'  # the target's device: what device_node would get
        path.write_text(yaml.safe_dump({'haptic_device': {
            'ros__parameters': _nest(device_values)}}))
        target = spawn('udp_sim_target', [
            str(executable('hil_bridge', 'udp_sim_target')), '--params-file', str(path),
            '--mode', 'realtime', '--port', '0', '--sample-rate', str(point.sample_rate),
            '--command-timeout', str(RT_COMMAND_TIMEOUT_S), '--record', str(record)])
        port = None
        while port is None:
            m = _TARGET_PORT.search((workdir / 'udp_sim_target.log').read_text())
            port = int(m.group(1)) if m else None
            if target.poll() is not None or time.monotonic() > deadline:
                raise ScenarioError(f'udp_sim_target did not start; logs in {workdir}')
            time.sleep(0.05)
        # The rig's faults are seeded by the window's LinkFaults; none before the window.
        relay = _Relay(port, LinkFaults(seed=windows[fault].seed if fault in windows else 0))
        rig = shipped_params('udp_rig')
        rig.update(target_address='127.0.0.1', target_port=relay.port, local_address='127.0.0.1',
                   local_port=0, target_timeout=RIG_TARGET_TIMEOUT_S, status_period_samples=50,
                   sample_rate=float(point.sample_rate))
        params['udp_rig'] = rig
        for name in ['torque_guard', controller, 'virtual_env', 'force_sensor', 'udp_rig']:
            package, exe, _ = NODES.get(name) or LOOP_NODES[name]
            path = workdir / f'{name}.yaml'
            path.write_text(yaml.safe_dump({name: {'ros__parameters': _nest(params[name])}}))
            procs[name] = spawn(name, [str(executable(package, exe)), '--ros-args',
                                       '--params-file', str(path)])
        _wait_graph(monitor, executor, procs, workdir)
        start = monitor.create_client(Trigger, 'udp_rig/start')
        if not start.wait_for_service(timeout_sec=10.0):
            raise ScenarioError('udp_rig has no ~/start service')
        t_start = time.monotonic()
        call(start, Trigger.Request())
        spin(max(0.0, t_start + t_fault_s - time.monotonic()))
        t_fault = time.monotonic()
        if fault in windows:
            relay.link.faults = windows[fault]
        sent = 0
        if fault == 'udp_silence':
            spin(5.0, silent)
            r['silence_detected_s'] = time.monotonic() - t_fault if silent() else None
        else:
            while time.monotonic() < t_fault + length_s:
                if fault == 'udp_foreign' and relay.rig is not None and (
                        relay.state_sequence is not None):  # a valid frame from elsewhere
                    frame = StateFrame((relay.state_sequence + 1) % 2**32, 10**12,
                                       (99999, 99999), (0, 0))
                    foreign.sendto(encode_state(frame), relay.rig)
                    sent += 1
                spin(0.001)
        t_end = time.monotonic()
        t_last_command = relay.last_command_at  # silence: the last command the target got
        relay.link.faults = LinkFaults()
        r['foreign_sent'] = sent
        if fault == 'udp_silence':
            call(start, Trigger.Request())  # ~/start after the silence: the loop goes on

        def back() -> bool:  # the criterion of _judge on the target's newest steps
            newest = [c for t, c in list(relay.steps) if t >= t_end][-RECOVERY_SAMPLES:]
            tau = {i: np.zeros(2) if c is None else np.asarray(c, dtype=float) * lsb
                   for i, c in enumerate(newest)}
            return _recovered(tau, sorted(tau), _passing(rec['status']))[1]
        t_wait = time.monotonic()
        spin(max(0.5, duration_s - t_fault_s - length_s))
        spin(RECOVERY_GRACE_S, back)
        r['recovery_wait_s'] = max(0.0, time.monotonic() - t_wait
                                   - max(0.5, duration_s - t_fault_s - length_s))
        t_run = time.monotonic()  # the steps after this are the rig's stop (disabled)
        n_status = len(rec['link'])
        spin(2.0, lambda: len(rec['link']) > n_status)  # the rig's counts after the run
        r['relay'] = relay.counts()
    finally:
        # the rig first (its disabling command goes out), then the target: its counts and
        # record end there
        stop_processes(procs, ['udp_rig'])
        if target is not None:
            stop_processes({'udp_sim_target': target}, ['udp_sim_target'])
        stop_processes(procs, ['force_sensor', 'virtual_env', controller, 'torque_guard'])
        if relay is not None:
            relay.close()
        foreign.close()
        close_process_graph(logs, executor, monitor, ctx, lease)
    r['wall_s'] = time.monotonic() - wall0
    r['domain_id'] = lease.domain_id
    r['returncodes'] = {n: p.returncode for n, p in [*procs.items(), ('udp_sim_target', target)]}
    text = (workdir / 'udp_sim_target.log').read_text(errors='replace')
    closing = _TARGET_COUNTS.findall(text)
    if not closing or not record.is_file():
        raise ScenarioError(f'udp_sim_target left no closing line or record; logs in {workdir}')
    r['target'] = ast.literal_eval(closing[-1])
    last = rec['link'][-1][1].status[0] if rec['link'] else None
    r['link'] = {} if last is None else {
        kv.key: int(kv.value) for kv in last.values if kv.value.lstrip('-').isdigit()}
    r['rig_samples'] = r['link'].get('sample')
    # wall times from ~/start [s]: fault, its end, the run's end; the target's last command
    r['times_s'] = {'fault': t_fault - t_start, 'end': t_end - t_start, 'run': t_run - t_start,
                    'last_command_before_end': t_last_command - t_start}
    steps = np.load(record)
    steps = steps[(steps[:, 0] >= t_start) & (steps[:, 0] <= t_run)]
    # From the first command applied: the zero steps before it are the graph's start-up latency
    # after ~/start (hello, first state, the loop's first answer), not the link's doing.
    first = np.flatnonzero(steps[:, 1])
    steps = steps[first[0]:] if len(first) else steps
    times = steps[:, 0]
    tau = {k + 1: (row[2:4] * lsb if row[1] else np.zeros(2)) for k, row in enumerate(steps)}
    k_fault = int(np.searchsorted(times, t_fault)) + 1
    k_end = int(np.searchsorted(times, t_end)) + 1
    # the guard's statuses of the run (after it, the rig is stopped and its watchdog zeroes)
    status = rec['status'][:int(np.searchsorted(rec['status_t'], t_run, side='right'))]
    r['guard_counts'] = _guard_counts(status, 0)
    r['guard_intervention_end'] = status[-1][1].intervention if status else ''
    r['guard_tail_passing'] = _passing(status)
    _judge(r, tau, limits, k_fault, k_end, expect)
    r['series'] = tau
    r['zero_steps'] = int(np.sum(steps[:, 1] == 0))
    r['zero_steps_during'] = int(np.sum(steps[k_fault - 1:k_end - 1, 1] == 0))
    if fault == 'udp_silence':  # the target's own watchdog: its first zero step after that
        zero = steps[(steps[:, 0] > t_last_command) & (steps[:, 1] == 0), 0]
        r['target_zero_after_last_command_s'] = float(zero[0] - t_last_command) if len(
            zero) else None
    # the target's own counts over the run (its closing line: until it was stopped)
    r['stale_steps'] = int(steps[-1, 4] - steps[0, 4]) if len(steps) else 0
    r['target_missed_during_run'] = int(steps[-1, 5] - steps[0, 5]) if len(steps) else 0
    r['samples'] = len(tau)
    r['samples_reached'] = len(tau)
    return r


_CLOSED = re.compile(r'closed: (\d+) messages written, (\d+) dropped')
_KEPT = re.compile(r'(\d+) messages kept in complete chunks')


def _recorder_outcome(log: Path, bag: Path, fault: str | None, k_fault: int, recover_bag,
                      recovery_error) -> dict[str, Any]:
    """What the recorder process wrote and dropped (its closing line).

    After SIGKILL: what its bag's complete chunks give back, and how many of the samples before
    the kill are lost.
    """
    text = log.read_text(errors='replace') if log.is_file() else ''
    closed = _CLOSED.findall(text)
    failed = next((line.split('recording stopped, ', 1)[1].split(';')[0]
                   for line in text.splitlines() if 'recording stopped, ' in line), '')
    if fault != 'kill_recorder':
        written, dropped = (int(closed[-1][0]), int(closed[-1][1])) if closed else (0, 0)
        return {'written': written, 'dropped': dropped, 'failed': failed}
    try:
        report = recover_bag(bag)
    except recovery_error as exc:
        return {'written': 0, 'dropped': 0, 'failed': f'not recoverable: {exc}'}
    samples = int(report.messages.get('/joint_states', 0))
    lost = max(0, k_fault - samples)
    return {'written': report.total_messages, 'dropped': lost, 'recovered_samples': samples,
            'failed': (f'SIGKILL at sample {k_fault}: {samples} samples recovered from '
                       f'{report.chunks} complete chunks, {lost} lost')}


# --- suite ---------------------------------------------------------------------------------------

def _max_dev(r: dict[str, Any], base: dict[str, Any]) -> list[float] | None:
    """Largest |tau - tau of the run without fault| per joint from the fault on (common k)."""
    a, b = r.get('series') or {}, base.get('series') or {}
    ks = [k for k in sorted(set(a) & set(b)) if k >= r.get('k_fault', 0)]
    if not ks:
        return None
    return np.max([np.abs(a[k] - b[k]) for k in ks], axis=0).tolist()


def mode_table(results: list[dict[str, Any]]) -> str:
    """Markdown table of the graph faults' figures in realtime or as processes.

    The columns of the lockstep suite (``faults.fault_table``), then the mode's own counts.
    """
    realtime = bool(results) and results[0].get('mode') == 'realtime'
    head = ['fault', 'expect', 'samples to safe', 'max abs tau during [Nm]', 'within limits',
            'recovered', 'max step after [Nm]', 'max dev. from no fault [Nm]', 'guard counts',
            'device missed/refused', 'recorder written/dropped', 'bag ok']
    head += (['guard: samples to safe (safe/changed)', 'stepped', 'published + not published',
              'command_timeouts (during)',
              'late_commands', 'deadline_misses'] if realtime else
             ['samples', 'victim exit'])
    rows = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for r in results:
        gc = ', '.join(f'{k} {v}' for k, v in (r.get('guard_counts') or {}).items()
                       if v and k != 'valid')
        c = r.get('counts', {})
        rec = r.get('recorder') or {}
        recorder = f"{rec.get('written', 0)}/{rec.get('dropped', 0)}" + (
            f" ({rec['failed']})" if rec.get('failed') else '')
        # realtime: a sample without a fresh command is a command timeout (zero torque)
        missed = c.get('command_timeouts') if realtime else c.get('missed_commands')
        cells = [r['fault'], r.get('expect') or '-', _fmt(r.get('samples_to_safe')),
                 _fmt(r.get('max_abs_tau_during')), 'yes' if r['within_limits'] else 'NO',
                 'yes' if r['recovered'] else 'no', _fmt(r.get('max_step_after')),
                 _fmt(r.get('max_dev_from_baseline')), gc or '-',
                 f"{missed}/{c.get('refused_commands')}", recorder, bag_cell(r)]
        if realtime:
            at = r.get('guard_safe_at_sample')
            cells += [_fmt(r.get('guard_samples_to_safe')) + (f' ({at[0]}/{at[1]})' if at else ''),
                      str(c.get('samples_stepped')), str(r.get('published_plus_not_published')),
                      f"{c.get('command_timeouts')} ({r['counts_during']['command_timeouts']})",
                      str(c.get('late_commands')), str(c.get('deadline_misses'))]
        else:
            cells += [str(r.get('samples_stepped')), _fmt(r.get('victim_returncode'))]
        rows.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(rows)


def mode_tables(results: list[dict[str, Any]]) -> str:
    """The graph faults' table and, when there are link faults, theirs (as ``run_mode_faults``)."""
    graph = [r for r in results if not r['fault'].startswith('udp_')]
    link = [r for r in results if r['fault'].startswith('udp_')]
    parts = ([mode_table(graph), bag_summary(graph)] if graph else []) + (
        [udp_fault_table(link)] if link else [])
    return '\n\n'.join(parts)


def _plot(r: dict[str, Any], base: dict[str, Any], out: Path, mode: str) -> Path | None:
    """The torque the motors received around the fault, against the run without fault."""
    tau, ref = r.get('series') or {}, base.get('series') or {}
    if not tau or 'k_fault' not in r:
        return None
    lo, hi = r['k_fault'] - 50, r['k_end'] + 100

    def window(series):
        ks = [k for k in sorted(series) if lo <= k <= hi]
        return ks, np.array([series[k] for k in ks], dtype=float).reshape(-1, 2)

    return torque_plot(out / f"fault_{mode}_{r['fault']}.png",
                       f"{r['fault']} ({mode}): torque the motors received",
                       (r['k_fault'], r['k_end']), window(ref), window(tau))


def run_mode_faults(out: Path | str, mode: str, names: tuple[str, ...] | None = None,
                    short: bool = False, plots: bool = True) -> list[dict[str, Any]]:
    """Run the baseline and the faults of ``mode`` ('realtime' or 'processes').

    Writes ``report_<mode>.md``, ``metrics_<mode>.json`` and the plots
    (``fault_<mode>_<name>.png``) into ``out``. In realtime the link's faults (``udp_*``) have a
    baseline of their own (the graph on ``udp_rig``) and a table of their own, as in lockstep.
    """
    if mode not in ('realtime', 'processes'):
        raise ValueError(f"mode must be 'realtime' or 'processes', not {mode!r}")
    table = REALTIME_FAULTS if mode == 'realtime' else PROCESS_FAULTS
    default = (SHORT_REALTIME if mode == 'realtime' else SHORT_PROCESSES) if short else tuple(
        table)
    names = tuple(names) if names else default
    unknown = [n for n in names if n not in table]
    if unknown:
        raise ValueError(f'fault(s) {unknown} not in the {mode} suite; one of {", ".join(table)}')
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    graph_names = [n for n in names if not n.startswith('udp_')]
    udp_names = [n for n in names if n.startswith('udp_')]
    results, udp_results, figures = [], [], []
    if mode == 'realtime':
        size = dict(duration_s=2.5, t_fault_s=0.8, length_s=0.3) if short else {}
        work = out / 'realtime'
        results = [run_realtime_fault(n, workdir=work, **size) for n in (None, *graph_names)]
        if udp_names:
            udp_results = [run_realtime_udp_fault(n, **size) for n in (None, *udp_names)]
        note = (f'Realtime, in process; the device zeroes its motors when its newest command is '
                f'older than command_timeout = {RT_COMMAND_TIMEOUT_S} s '
                f'({results[0]["command_timeout_samples"]} samples).')
    else:
        size = dict(n_samples=200, k0=100, length=20) if short else {}
        # the graph's runs (and their baseline) only when graph faults are asked for
        results = [run_process_fault(n, workdir=out / 'processes', **size)
                   for n in (None, *graph_names)] if graph_names or not udp_names else []
        if udp_names:
            size = dict(duration_s=2.5, t_fault_s=0.8, length_s=0.3) if short else {}
            udp_results = [run_process_udp_fault(n, workdir=out / 'processes', **size)
                           for n in (None, *udp_names)]
        note = (f'Each node its own process (lockstep), started once every node answered '
                f'~/ready; kills by SIGKILL; command_timeout = {PROC_COMMAND_TIMEOUT_S} s.')
    for group in (results, udp_results):
        for r in group[1:]:
            r['max_dev_from_baseline'] = _max_dev(r, group[0])
        if plots:
            figures += [f for f in (_plot(r, group[0], out, mode) for r in group[1:]) if f]
    text = ['# Faults, ' + mode, '', note, ''] + (
        [mode_table(results), '', bag_summary(results), ''] if results else [])
    if udp_results:
        where = ('each its own process, the faults on the wire between them (a relay), samples '
                 'from ~/start' if mode == 'processes' else 'in this process')
        text += [f'udp_rig with udp_sim_target in realtime on loopback, {where} (the target '
                 'zeroes its D/A when its newest command is older than '
                 f'{RT_COMMAND_TIMEOUT_S} s); torque: the D/A codes the target applied.', '',
                 udp_fault_table(udp_results), '']
    text += [f'![{p.stem}]({p.name})' for p in figures]
    (out / f'report_{mode}.md').write_text('\n'.join(text) + '\n')

    def jsonable(r):
        return {k: v for k, v in r.items() if k != 'series'}
    (out / f'metrics_{mode}.json').write_text(json.dumps(
        [jsonable(r) for r in results + udp_results], indent=2,
        default=lambda v: v.tolist() if hasattr(v, 'tolist') else str(v)))
    return results + udp_results
