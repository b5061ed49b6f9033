"""The fault suite in its other modes: ``haptic_experiment faults --realtime`` and ``--processes``.

``hil_bridge.workbench.faults`` injects every fault into the lockstep graph in process. Here the
same point (first hold of ``static_holds``) runs

- **realtime, in process** (``--realtime``): the device steps on the wall clock and applies its
  newest command; when that command is older than ``command_timeout`` it zeroes its motors and
  counts the sample (``command_timeouts`` of ``/device/timing``). Faults: the controller, the VE,
  the force sensor and the guard killed (destroyed without shutdown, as SIGKILL leaves them) and
  started afresh, NaN in the controller's torque (through the same ``fault_injector``), and the
  e-stop. Fault windows are in wall time; the samples are those the device stepped.
- **as processes** (``--processes``, lockstep): every node its own process from its installed
  executable, in a ROS domain of its own (``reserve_domain``); the controller, the VE, the force
  sensor and the guard are killed with a real SIGKILL and started again from the same command
  line; the e-stop goes through the guard's ``~/enable`` service.

In both, what the motors received at sample k is the effort the device publishes on
``/joint_states`` for k (the applied torque after the motor model). Reported per fault: the
samples from the fault until that effort is within ``SAFE_TORQUE_NM`` (10 mNm) of zero, the
largest ``|tau|`` during the fault, whether it stayed within the guard's limits over the run,
whether the loop recovered (torque applied again after the fault, the guard passing commands) and
the largest step then, and the device's and the guard's counts. The recorder is left out of these
runs (its faults are covered in lockstep).
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

from hil_bridge.torque_guard import configured_torque_limits
from hil_bridge.workbench.faults import (
    FAULTS_PREFIX,
    _fmt,
    _guard_counts,
    _make_injector,
    _point,
    _Window,
)

__all__ = ['REALTIME_FAULTS', 'PROCESS_FAULTS', 'run_realtime_fault', 'run_process_fault',
           'run_mode_faults', 'mode_table']

# fault -> what the motors must then receive ('zero' or 'unaffected').
REALTIME_FAULTS = {'torque_nan': 'zero', 'estop': 'zero', 'kill_controller': 'zero',
                   'kill_virtual_env': 'zero', 'kill_force_sensor': 'unaffected',
                   'kill_guard': 'zero'}
PROCESS_FAULTS = {'kill_controller': 'zero', 'kill_virtual_env': 'zero',
                  'kill_force_sensor': 'unaffected', 'kill_guard': 'zero', 'estop': 'zero'}
SHORT_REALTIME = ('torque_nan', 'estop', 'kill_controller', 'kill_guard')
SHORT_PROCESSES = ('kill_controller', 'kill_guard')
# Realtime: the device zeroes its motors when its newest command is older than this [s].
RT_COMMAND_TIMEOUT_S = 0.05
# Processes (lockstep): wall time the device waits for a command before a zero-torque step [s].
PROC_COMMAND_TIMEOUT_S = 0.2
# Safe torque: the applied effort within this of zero [Nm]. The motor model's current loop makes
# the applied torque decay towards a zero command (by about a factor 4 per sample at 1 kHz), so an
# exact zero is reached only after tens of samples; 10 mNm is 0.1 % of the smaller limit.
SAFE_TORQUE_NM = 1e-2
# Samples at the end over which recovery is judged.
RECOVERY_SAMPLES = 30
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
    safe = next((k for k in during if np.all(np.abs(tau[k]) <= SAFE_TORQUE_NM)), None)
    r['samples_to_safe'] = None if expect != 'zero' or safe is None else int(safe - k_fault)
    r['safe_reached'] = expect != 'zero' or safe is not None
    after = [k for k in ks if k >= k_end]
    again = next((k for k in after if np.any(np.abs(tau[k]) > SAFE_TORQUE_NM)), None)
    r['samples_to_torque_again'] = None if again is None else int(again - k_end)
    tail = after[-RECOVERY_SAMPLES:]
    r['recovered'] = bool(tail and all(np.any(np.abs(tau[k]) > SAFE_TORQUE_NM) for k in tail[-5:])
                          and r.get('guard_intervention_end') in ('none', 'clip'))
    steps = [np.abs(tau[b] - tau[a]) for a, b in zip(after, after[1:], strict=False)]
    r['max_step_after'] = np.max(steps, axis=0).tolist() if steps else [0.0, 0.0]
    r['step_within_limits'] = bool(all(np.all(s <= limits + 1e-9) for s in steps))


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

def run_realtime_fault(fault: str | None, duration_s: float = 3.0, t_fault_s: float = 1.0,
                       length_s: float = 0.5, scenario: str = 'static_holds') -> dict[str, Any]:
    """The point in realtime, in process, with one fault over ``[t_fault_s, +length_s)`` wall s."""
    from std_srvs.srv import SetBool

    from haptic_common.isolation import isolated_context
    from haptic_common.lockstep import LockstepGraph
    from hil_bridge.loop_nodes import node_classes
    from hil_bridge.workbench.experiment import _overrides, graph_params

    if fault is not None and fault not in REALTIME_FAULTS:
        raise ValueError(f'unknown realtime fault {fault!r}; one of {", ".join(REALTIME_FAULTS)}')
    expect = REALTIME_FAULTS.get(fault, '')
    point = _point(scenario)
    params = graph_params(point, realtime=True)
    params['haptic_device']['command_timeout'] = RT_COMMAND_TIMEOUT_S
    controller = f'{point.controller}_controller'
    classes = node_classes()
    period_ns = int(round(1e9 / point.sample_rate))
    limits = np.asarray(configured_torque_limits(params['torque_guard']), dtype=float)
    remap = ['--ros-args', '-r', f'torque_cmd:={FAULTS_PREFIX}torque_cmd']
    r: dict[str, Any] = {'fault': fault or 'baseline', 'mode': 'realtime', 'expect': expect,
                         'command_timeout_samples': int(round(RT_COMMAND_TIMEOUT_S
                                                              * point.sample_rate))}

    def make(name, ctx):
        return classes[name](context=ctx, parameter_overrides=_overrides(params[name]),
                             cli_args=remap if name == controller else None)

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
            if fault == 'torque_nan':
                window = _Window(device.stamp_ns // period_ns, 2**62, period_ns)
                window.transforms['torque_cmd'] = _nan_effort
                injector.window = window
            elif fault == 'estop':
                nodes['torque_guard']._on_enable(SetBool.Request(data=False), SetBool.Response())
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
            if fault == 'torque_nan':
                injector.window.k1 = device.stamp_ns // period_ns
            elif fault == 'estop':
                nodes['torque_guard']._on_enable(SetBool.Request(data=True), SetBool.Response())
            elif fault in kills:
                i_restart = len(rec['status'])
                nodes[kills[fault]] = graph.add(make(kills[fault], ctx))
            graph.spin_for(max(0.5, duration_s - t_fault_s - length_s))
            end = _counts(device)
            r['samples_stepped'] = int(device.k)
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
    tau = _series(rec['joints'], s1, period_ns)
    _judge(r, tau, limits, k_fault, k_end, expect)
    # Every stepped sample is either published or counted as not published.
    r['counts_add_up'] = bool(len(tau) + end['samples_not_published'] <= end['samples_stepped']
                              and (last is None or int(last.samples_stepped) == int(last.sample)))
    r['published_plus_not_published'] = len(tau) + end['samples_not_published']
    return r


def _silent(*_args, **_kwargs) -> None:
    return None


def _nan_effort(msg):
    msg.effort = [float('nan'), msg.effort[1]]
    return msg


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
    line after ``length`` samples. The loop runs until ``n_samples`` and until the restarted node
    has been back for ``RECOVERY_SAMPLES`` samples.
    """
    import tempfile

    import rclpy
    import yaml
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import SetBool, Trigger

    from haptic_common.isolation import init_context, process_environ, reserve_domain
    from hil_bridge.workbench.experiment import (
        NODES,
        ScenarioError,
        _nest,
        _wait_graph,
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
    workdir.mkdir(parents=True, exist_ok=True)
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
            dead = [n for n, p in procs.items() if p.poll() is not None and n != victim]
            if dead:
                raise ScenarioError(f'{dead} exited; logs in {workdir}')
            if time.monotonic() > deadline:
                raise ScenarioError(f'{what}: sample {sample()} after {timeout_s} s; '
                                    f'logs in {workdir}')

    victim = None
    try:
        for name in ['torque_guard', controller, 'virtual_env', 'force_sensor', 'haptic_device']:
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
        elif fault in _KILL:
            victim = controller if fault == 'kill_controller' else _KILL[fault]
            procs[victim].send_signal(signal.SIGKILL)
            procs[victim].wait()
            r['victim_returncode'] = procs[victim].returncode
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
        executor.spin_once(timeout_sec=0.05)
    finally:
        stop_processes(procs, ['haptic_device', 'force_sensor', 'virtual_env', controller,
                               'torque_guard'])
        for log in logs.values():
            log.close()
        executor.shutdown()
        monitor.destroy_node()
        rclpy.shutdown(context=ctx)
        lease.close()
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
    tau = _series(rec['joints'], period_ns, period_ns)
    _judge(r, tau, limits, k_fault, k_end, expect)
    # Lockstep publishes every sample it steps; the monitor's own queue may drop some.
    r['counts_add_up'] = bool(int(last.samples_not_published) == 0
                              and int(last.samples_stepped) == int(last.sample))
    r['samples_seen'] = len(tau)
    return r


# --- suite ---------------------------------------------------------------------------------------

def mode_table(results: list[dict[str, Any]]) -> str:
    """Markdown table of the faults' figures in realtime or as processes."""
    realtime = bool(results) and results[0].get('mode') == 'realtime'
    head = ['fault', 'expect', 'samples to safe', 'max abs tau during [Nm]', 'within limits',
            'recovered', 'max step after [Nm]', 'guard counts']
    head += (['stepped', 'published + not published', 'command_timeouts (during)',
              'late_commands', 'deadline_misses'] if realtime else
             ['samples', 'device missed/refused', 'victim exit'])
    rows = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for r in results:
        gc = ', '.join(f'{k} {v}' for k, v in (r.get('guard_counts') or {}).items()
                       if v and k != 'valid')
        cells = [r['fault'], r.get('expect') or '-', _fmt(r.get('samples_to_safe')),
                 _fmt(r.get('max_abs_tau_during')), 'yes' if r['within_limits'] else 'NO',
                 'yes' if r['recovered'] else 'no', _fmt(r.get('max_step_after')), gc or '-']
        c = r.get('counts', {})
        if realtime:
            cells += [str(c.get('samples_stepped')), str(r.get('published_plus_not_published')),
                      f"{c.get('command_timeouts')} ({r['counts_during']['command_timeouts']})",
                      str(c.get('late_commands')), str(c.get('deadline_misses'))]
        else:
            cells += [str(r.get('samples_stepped')),
                      f"{c.get('missed_commands')}/{c.get('refused_commands')}",
                      _fmt(r.get('victim_returncode'))]
        rows.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(rows)


def run_mode_faults(out: Path | str, mode: str, names: tuple[str, ...] | None = None,
                    short: bool = False) -> list[dict[str, Any]]:
    """Run the baseline and the faults of ``mode`` ('realtime' or 'processes').

    Writes ``report_<mode>.md`` and ``metrics_<mode>.json`` into ``out``.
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
    if mode == 'realtime':
        size = dict(duration_s=2.0, t_fault_s=0.8, length_s=0.3) if short else {}
        results = [run_realtime_fault(n, **size) for n in (None, *names)]
        note = (f'Realtime, in process; the device zeroes its motors when its newest command is '
                f'older than command_timeout = {RT_COMMAND_TIMEOUT_S} s '
                f'({results[0]["command_timeout_samples"]} samples).')
    else:
        size = dict(n_samples=200, k0=100, length=20) if short else {}
        results = [run_process_fault(n, workdir=out / 'processes', **size)
                   for n in (None, *names)]
        note = (f'Each node its own process (lockstep), kills by SIGKILL; command_timeout = '
                f'{PROC_COMMAND_TIMEOUT_S} s.')
    text = ['# Faults, ' + mode, '', note, '', mode_table(results), '']
    (out / f'report_{mode}.md').write_text('\n'.join(text) + '\n')
    (out / f'metrics_{mode}.json').write_text(json.dumps(
        results, indent=2, default=lambda v: v.tolist() if hasattr(v, 'tolist') else str(v)))
    return results
