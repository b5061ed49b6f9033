"""``haptic_experiment``: run a scenario on the simulated rig, record it, analyse it, report it.

Commands::

    haptic_experiment list
    haptic_experiment run SCENARIO [--processes] [--realtime] [--short] [--out DIR]
    haptic_experiment demo [--out DIR] [--short]
    haptic_experiment isotropic [--short] [--out DIR]    (hil_bridge.workbench.isotropic_study)
    haptic_experiment faults [--out DIR] [--short] [--only NAME,...] [--realtime | --processes]
    haptic_experiment recover BAG [--out DIR]
    haptic_experiment map MAP [--short | --demo] [--out DIR] [--workers N] [--dask ADDRESS]

In-process (default) every node (device, force_sensor, virtual_env, the controller, torque_guard,
recorder) lives in one process and is spun by one EventsExecutor in lockstep
(:class:`haptic_common.lockstep.LockstepGraph`): results do not depend on the machine.
``--processes`` starts each node as its own process from its installed executable
(``<prefix>/lib/<pkg>/<exe>`` found through the ament index, which is what ``ros2 run`` does) with
a generated params file, waits until every node answers ``~/ready`` (its subscriptions and
publishers matched: :mod:`haptic_common.readiness`), then starts the device with its ``~/start``
service. ``--realtime`` runs the device on the wall clock (``clock_mode: realtime``) instead of
in lockstep.

The output folder of a scenario holds one bag per run point (``bags/<label>``), ``metrics.json``,
``report.md`` and the PNG plots (:mod:`hil_bridge.workbench.report`).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hil_bridge.loop_nodes import node_classes, shipped_params
from hil_bridge.torque_guard import configured_torque_limits
from hil_bridge.workbench.analysis import (
    acceleration_estimate,
    fit_impedance,
    hold_table,
    load_bag,
    motion_error,
    saturation_count,
    signal_range,
)
from hil_bridge.workbench.bag_recovery import RecoveryError, recover_bag
from hil_bridge.workbench.finite import ZERO_REFERENCE, finite_metrics, free_space_error
from hil_bridge.workbench.scenario import (
    NODES,
    RunPoint,
    Scenario,
    ScenarioError,
    list_scenarios,
    load_scenario,
    run_points,
)

__all__ = [
    'DEMO_SCENARIOS',
    'analyse_point',
    'check_namespace',
    'graph_params',
    'main',
    'run_point',
    'run_scenario',
]

# The default selection of `haptic_experiment demo` (fits in < 5 min on 2 cores).
DEMO_SCENARIOS = (
    'static_holds',
    'slow_motion',
    'noise_filter',
    'mb_sweep',
    'sampling_rate',
    'extremes',
    'admittance_static',
    'admittance_mb_sweep',
)
# Samples per LockstepGraph.run() call: the progress bar's step.
CHUNK_S = 0.25
# Fraction of each hold averaged (its end) for the Table 5.2 measures.
HOLD_AVERAGE_FRACTION = 0.4
# Motor torque limits of the device [Nm] (NSK Megatorque, thesis 4.2.1), when no parameter says.
# Thesis cut-off of the acceleration estimate's Butterworth filter [Hz] (section 4.6).
ACC_CUTOFF_HZ = 20.0
# Standard deviation of the tool motion along an axis below which no impedance is fitted [m].
MIN_FIT_MOTION_M = 1e-3
# Topics the analysis reads.
ANALYSIS_TOPICS = (
    '/device/ground_truth',
    '/force_sensor/wrench',
    '/virtual_env/wrench',
    '/joint_states',
    '/impedance_controller/state',
    '/admittance_controller/state',
    '/torque_guard/status',
    '/device/timing',
)
# Wall time a processes run waits for every node to answer ~/ready (its endpoints matched) [s].
PROCESS_STARTUP_TIMEOUT_S = 60.0


# --- parameters ----------------------------------------------------------------------------------

def _ve_force(ve: dict[str, Any], x: np.ndarray) -> np.ndarray:
    """Static force of the VE at ``x`` (two-spring or M-B-K), for the hand's aim point [N].

    ``ve``: every parameter of the VE (:func:`graph_params`: its shipped ones, the scenario's).
    """
    model = ve['model']
    x0 = np.asarray(ve['x0'], dtype=float)
    if model == 'two_spring':
        from virtual_env.models import TwoSpring

        env = TwoSpring(float(ve['spring_K']), float(ve['spring_rest_length']),
                        float(ve['spring_angle_deg']), x0)
        return env.force(x)
    if model == 'mbk' and x0.size == 2:
        return -np.asarray(ve['K'], dtype=float) * (x - x0)
    return np.zeros(2)


#: The lockstep device's wall-clock wait for a command in in-process runs [s].
IN_PROCESS_COMMAND_TIMEOUT_S = 60.0


def graph_params(point: RunPoint, realtime: bool = False) -> dict[str, dict[str, Any]]:
    """Parameters of every node of a run point: shipped config, scenario, operator, sample rate.

    Every node's full set: :func:`hil_bridge.loop_nodes.shipped_params` (the shipped file over
    the declared defaults), then the point's values; the analysis reads them from here.
    """
    from haptic_device_sim.arm import ArmModel

    nodes = ['haptic_device', 'force_sensor', 'virtual_env',
             f'{point.controller}_controller', 'torque_guard']
    out: dict[str, dict[str, Any]] = {}
    for node in nodes:
        values = shipped_params(node)
        values.update(point.params.get(node, {}))
        values['sample_rate'] = float(point.sample_rate)
        if node != 'haptic_device':
            values['use_sim_time'] = not realtime
        out[node] = values
    device = out['haptic_device']
    device['autostart'] = False
    device['clock_mode'] = 'realtime' if realtime else 'lockstep'
    op = point.operator
    arm = ArmModel()
    k_h = float(device['operator.k_h'])
    if op['profile'] == 'hold':
        points = np.asarray(op['points'], dtype=float)
        aims = []
        for p in points:
            aim = p - _ve_force(out['virtual_env'], p) / k_h if op.get('compensate') else p
            aims.append(aim)
        device['operator.profile'] = 'hold'
        device['operator.hold_points'] = np.asarray(aims).reshape(-1).tolist()
        device['operator.hold_durations'] = [float(op['hold_s'])] * len(points)
        start = points[0]
    elif op['profile'] == 'sinusoid':
        device['operator.profile'] = 'sinusoid'
        device['operator.sinusoid_amplitude'] = float(op.get('amplitude', 0.02))
        device['operator.sinusoid_frequency'] = float(op.get('frequency_hz', 0.5))
        device['operator.sinusoid_direction'] = [float(v) for v in op.get('direction', [1, 0])]
        start = np.asarray(op['start'], dtype=float) if 'start' in op else None
    else:
        device['operator.profile'] = 'waypoints'
        device['operator.waypoints'] = np.asarray(op['points'], dtype=float).reshape(-1).tolist()
        device['operator.speed'] = float(op.get('speed', 0.02))
        start = np.asarray(op['start'], dtype=float) if 'start' in op else None
    if start is not None:
        device['initial_position'] = arm.inverse_kinematics(start, elbow=1).tolist()
    return out


# --- running -------------------------------------------------------------------------------------

class Progress:
    """A one-line progress bar over simulated time and sweep points (stderr)."""

    def __init__(self, name: str, n_points: int, enabled: bool = True) -> None:
        self.name = name
        self.n_points = n_points
        self.enabled = enabled and n_points > 0
        self.t0 = time.monotonic()

    def update(self, point: int, label: str, sim_s: float, total_s: float) -> None:
        """Show point ``point`` (0-based) at ``sim_s`` of ``total_s`` simulated seconds."""
        if not self.enabled:
            return
        frac = (point + min(1.0, sim_s / total_s if total_s else 1.0)) / self.n_points
        width = 24
        bar = '#' * int(frac * width) + '-' * (width - int(frac * width))
        wall = time.monotonic() - self.t0
        sys.stderr.write(
            f'\r{self.name:<20} [{bar}] point {point + 1}/{self.n_points} {label[:18]:<18} '
            f'{sim_s:5.2f}/{total_s:.2f} s sim  {wall:6.1f} s wall'
        )
        sys.stderr.flush()

    def done(self) -> None:
        """End the line."""
        if self.enabled:
            sys.stderr.write('\n')
            sys.stderr.flush()


def _overrides(values: dict[str, Any]) -> list:
    from rclpy.parameter import Parameter

    return [Parameter(k, value=v) for k, v in values.items() if not (
        isinstance(v, (list, tuple)) and len(v) == 0)]


def _recorder_params(bag: Path, realtime: bool) -> dict[str, Any]:
    values = shipped_params('recorder')
    values['output'] = str(bag)
    values['use_sim_time'] = not realtime
    return values


def run_in_process(point: RunPoint, bag: Path, realtime: bool = False,
                   progress: Progress | None = None, record: bool = True,
                   namespace: str | None = None) -> dict[str, Any]:
    """Run one point with every node in this process (lockstep unless ``realtime``).

    ``record=False`` leaves the recorder out (benchmarks only: nothing to analyse then).
    ``namespace``: every node in it (``/arm1/joint_states``; the bag's topics too).
    """
    from haptic_common.isolation import isolated_context
    from haptic_common.lockstep import LockstepGraph

    params = graph_params(point, realtime)
    if not realtime and 'command_timeout' not in point.params.get('haptic_device', {}):
        # In one process nothing is lost, only late: a loaded machine must not turn a slow
        # answer into a missed command, which would silently change a lockstep result.
        params['haptic_device']['command_timeout'] = IN_PROCESS_COMMAND_TIMEOUT_S
    if record:
        params['recorder'] = _recorder_params(bag, realtime)
    classes = node_classes()
    nodes = []
    wall0 = time.monotonic()
    info: dict[str, Any] = {}
    ns = {} if namespace is None else {'namespace': namespace}
    # Discovery off: the graph hears no other graph on this machine (a concurrent experiment,
    # a test run, a lab graph), whatever their domain.
    with isolated_context() as ctx:
        try:
            for name, values in params.items():
                nodes.append(classes[name](context=ctx, parameter_overrides=_overrides(values),
                                           **ns))
            recorder = nodes[-1] if record else None
            device = nodes[0]
            with LockstepGraph(nodes, context=ctx) as graph:
                graph.wait_for_matched(timeout=30.0)
                names = [n.get_fully_qualified_name() for n in nodes]
                deadline = time.monotonic() + 10.0
                while (recorder is not None and not recorder.snapshot_complete(names)
                       and time.monotonic() < deadline):
                    recorder.request_snapshots()
                    graph.spin_for(0.02)
                t_run = time.monotonic()
                n_total = point.n_samples
                chunk = max(1, int(CHUNK_S * point.sample_rate))
                if realtime:
                    graph.start()
                    # Until the device has stepped the scenario's samples: on a loaded machine
                    # it skips samples after a long stall, and its time then lags the wall clock.
                    limit = time.monotonic() + 3.0 * point.duration + 10.0
                    while device.k < n_total and time.monotonic() < limit:
                        graph.spin_for(CHUNK_S)
                        if progress:
                            progress.update(point.index_in_run, point.label,
                                            device.k / point.sample_rate, point.duration)
                else:
                    done = 0
                    while done < n_total:
                        step = min(chunk, n_total - done)
                        graph.run(step, timeout=120.0)
                        done += step
                        if progress:
                            progress.update(point.index_in_run, point.label,
                                            done / point.sample_rate, point.duration)
                info['run_wall_s'] = time.monotonic() - t_run
                info['missed_commands'] = int(getattr(device, 'missed_commands', 0))
                info['samples'] = int(device.k)
            if recorder is not None:
                info['recorder'] = recorder.close_bag()
        finally:
            for node in nodes:
                node.destroy_node()
    info['wall_s'] = time.monotonic() - wall0
    return info


def _nest(values: dict[str, Any]) -> dict[str, Any]:
    tree: dict[str, Any] = {}
    for name, value in values.items():
        if isinstance(value, (list, tuple)) and len(value) == 0:
            continue  # params files cannot hold an empty array: the node's default applies
        parts = name.split('.')
        node = tree
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = list(value) if isinstance(value, tuple) else value
    return tree


def executable(package: str, exe: str) -> Path:
    """``<prefix>/lib/<package>/<exe>`` through the ament index, as ``ros2 run`` finds it."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError as exc:
        raise ScenarioError(f'package {package} is not installed (source install/setup)') from exc
    path = prefix / 'lib' / package / exe
    if not os.access(path, os.X_OK):
        raise ScenarioError(f'{path} is not an executable: build the workspace')
    return path


def run_processes(point: RunPoint, bag: Path, realtime: bool = False,
                  progress: Progress | None = None, record: bool = True) -> dict[str, Any]:
    """Run one point with every node as its own process (``ros2 run`` layout, params files).

    ``record``: with the recorder's process, writing ``bag`` (False: the loop's processes only,
    ``bag`` names the folder of the params files and logs; of the diagnostics, only
    ``/device/timing``, which this run reads, is built then).
    """
    import rclpy
    from haptic_msgs.msg import LoopTiming
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_srvs.srv import Trigger

    from haptic_common.isolation import init_context, process_environ, reserve_domain
    from haptic_common.ros_util import node_executor

    params = graph_params(point, realtime)
    if record:
        params['recorder'] = _recorder_params(bag, realtime)
    workdir = bag.parent.parent / 'params' / bag.name  # params files and logs of the processes
    workdir.mkdir(parents=True, exist_ok=True)
    procs: dict[str, subprocess.Popen] = {}
    logs = {}
    wall0 = time.monotonic()
    # A ROS domain of this run's own, leased for as long as its processes run: a concurrent run
    # (a sweep worker, a second experiment, a test session) never shares it.
    lease = reserve_domain()
    env = process_environ(lease.domain_id)
    ctx = init_context(lease.domain_id, env['ROS_AUTOMATIC_DISCOVERY_RANGE'])
    node = rclpy.create_node('haptic_experiment', context=ctx)
    executor = node_executor(context=ctx)
    executor.add_node(node)
    timing: dict[str, Any] = {'sample': 0, 'missed': 0}

    def on_timing(msg) -> None:
        timing['sample'] = int(msg.sample)
        timing['missed'] = int(msg.missed_commands)

    # Only the newest /device/timing matters here (how far the run is); best effort, depth 1: the
    # device keeps no acknowledgement state for this reader, and a lost message is made good by
    # the next sample's (the device steps on until it is stopped). The recorder keeps them all.
    node.create_subscription(LoopTiming, 'device/timing', on_timing,
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    info: dict[str, Any] = {}
    try:
        order = ['recorder'] * record + ['torque_guard', f'{point.controller}_controller',
                                         'virtual_env', 'force_sensor', 'haptic_device']
        for name in order:
            package, exe, _ = NODES[name]
            path = workdir / f'{name}.yaml'
            path.write_text(yaml.safe_dump({name: {'ros__parameters': _nest(params[name])}}))
            logs[name] = open(workdir / f'{name}.log', 'w')  # noqa: SIM115 (closed in finally)
            procs[name] = subprocess.Popen(
                [str(executable(package, exe)), '--ros-args', '--params-file', str(path)],
                stdout=logs[name], stderr=subprocess.STDOUT, env=env,
            )
        ready = _wait_graph(node, executor, procs, workdir)
        info['ready_wall_s'], info['ready_rounds'] = ready['wall_s'], ready['rounds']
        client = node.create_client(Trigger, 'haptic_device/start')
        if not client.wait_for_service(timeout_sec=10.0):
            raise ScenarioError('the device has no ~/start service')
        future = client.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        t_run = time.monotonic()
        cpu0 = {n: process_cpu_s(p.pid) for n, p in procs.items()}
        cpu0['haptic_experiment'] = time.process_time()
        n_total = point.n_samples
        limit = t_run + max(120.0, 20.0 * point.duration)
        checked = 0.0
        while timing['sample'] < n_total:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() - checked < 0.05:
                continue  # a message per sample: the checks below 20 times a second
            checked = time.monotonic()
            if progress:
                progress.update(point.index_in_run, point.label,
                                timing['sample'] / point.sample_rate, point.duration)
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead:
                raise ScenarioError(f'{dead} exited early; logs in {workdir}')
            if time.monotonic() > limit:
                raise ScenarioError(f'sample {timing["sample"]} of {n_total} after '
                                    f'{limit - t_run:.0f} s; logs in {workdir}')
        info['run_wall_s'] = time.monotonic() - t_run
        cpu1 = {n: process_cpu_s(p.pid) for n, p in procs.items()}
        cpu1['haptic_experiment'] = time.process_time()
        # CPU time of each process while the device ran (DDS threads included; None: no /proc)
        info['run_cpu_s'] = {n: (cpu1[n] - cpu0[n]) if None not in (cpu0[n], cpu1[n]) else None
                             for n in cpu1}
        info['missed_commands'] = timing['missed']
        info['samples'] = timing['sample']
    finally:
        stop_processes(procs, ['haptic_device', 'force_sensor', 'virtual_env',
                               f'{point.controller}_controller', 'torque_guard', 'recorder'])
        close_process_graph(logs, executor, node, ctx, lease)
    info['domain_id'] = lease.domain_id
    info['returncodes'] = {n: p.returncode for n, p in procs.items()}
    info['wall_s'] = time.monotonic() - wall0
    info['params_dir'] = str(workdir)
    return info


def close_process_graph(logs: dict, executor, node, ctx, lease) -> None:
    """The end of a run of processes (after :func:`stop_processes`): logs, harness, domain.

    The logs are closed, the harness's ``node`` and executor gone, its context shut down and its
    ROS domain released.
    """
    import rclpy

    for log in logs.values():
        log.close()
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    lease.close()


def process_cpu_s(pid: int) -> float | None:
    """User + system CPU time [s] the process ``pid`` used so far (Linux /proc), or None."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def stop_processes(procs: dict[str, subprocess.Popen], order: list[str]) -> None:
    """SIGINT each running process of ``procs`` in ``order``; kill it when it lasts 20 s more."""
    for name in order:
        proc = procs.get(name)
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=20.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _wait_graph(node, executor, procs, workdir: Path) -> dict[str, Any]:
    """Wait until every node of ``procs`` answers ``~/ready`` (haptic_common.readiness).

    Each node reports whether its own subscriptions and publishers have matched the graph the
    nodes' answers make (``node``'s, the harness's, included), so the device is started only when
    no reader can miss its first samples.

    Returns:
        The readiness wait's figures (rounds, wall_s, graph).
    """
    from haptic_common.readiness import ReadinessError, wait_until_ready

    def check() -> None:
        dead = [n for n, p in procs.items() if p.poll() is not None]
        if dead:
            raise ScenarioError(f'{dead} exited at start; logs in {workdir}')

    try:
        return wait_until_ready(node, list(procs), lambda t: executor.spin_once(timeout_sec=t),
                                PROCESS_STARTUP_TIMEOUT_S, check=check)
    except ReadinessError as exc:
        raise ScenarioError(f'{exc}; logs in {workdir}') from None


def run_point(point: RunPoint, bag: Path, processes: bool = False, realtime: bool = False,
              progress: Progress | None = None, namespace: str | None = None) -> dict[str, Any]:
    """Run one point, in process or as processes; returns run information (wall time, counts).

    ``namespace``: in-process runs only (:func:`run_in_process`).
    """
    bag.parent.mkdir(parents=True, exist_ok=True)
    if processes:
        if namespace is not None:
            raise ScenarioError('a namespace is for in-process runs; --processes runs lease a '
                                'ROS domain of their own instead')
        return run_processes(point, bag, realtime, progress)
    return run_in_process(point, bag, realtime, progress, namespace=namespace)


def check_namespace(namespace: str | None) -> str | None:
    """``namespace`` as a node takes it (``arm1`` -> ``/arm1``), or a ScenarioError saying why."""
    if namespace is None:
        return None
    from rclpy.exceptions import InvalidNamespaceException
    from rclpy.validate_namespace import validate_namespace

    full = '/' + namespace.strip().lstrip('/')
    try:
        validate_namespace(full)
    except InvalidNamespaceException as exc:
        raise ScenarioError(f'namespace {namespace!r} refused: {exc}') from None
    return full


def _without_namespace(rec, namespace: str | None):
    """The recording's topics as in no namespace: ``/arm1/joint_states`` -> ``/joint_states``."""
    prefix = (namespace or '').rstrip('/')
    if prefix:
        for attr in ('topics', 'types', 'counts', 'messages'):
            setattr(rec, attr, {k[len(prefix):] if k.startswith(prefix + '/') else k: v
                                for k, v in getattr(rec, attr).items()})
    return rec


# --- analysis ------------------------------------------------------------------------------------

def _xy(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=float)[:, :2]


def analyse_point(point: RunPoint, bag: Path, params: dict[str, dict[str, Any]],
                  namespace: str | None = None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Metrics of one run from its bag, and the aligned series used by the plots.

    ``namespace``: the run's (its topics are read under it).
    """
    prefix = (namespace or '').rstrip('/')
    rec = _without_namespace(load_bag(bag, [prefix + t for t in ANALYSIS_TOPICS]), namespace)
    truth = rec['/device/ground_truth']
    sensor = rec['/force_sensor/wrench']
    ve = rec['/virtual_env/wrench']
    n_max = point.n_samples
    common = np.intersect1d(np.intersect1d(truth['stamp'], sensor['stamp']), ve['stamp'])
    common = common[:n_max]
    if len(common) < 10:
        raise ScenarioError(f'{bag}: only {len(common)} samples with truth, sensor and VE force')
    it = np.searchsorted(truth['stamp'], common)
    t = common * 1e-9
    t = t - t[0] + 1.0 / point.sample_rate
    x = _xy(truth['tool_position'][it])
    v = _xy(truth['tool_velocity'][it])
    a = _xy(truth['tool_acceleration'][it])
    f_int = _xy(truth['interaction_force'][it])
    f_meas = _xy(sensor['wrench.force'][np.searchsorted(sensor['stamp'], common)])
    f_ve = _xy(ve['wrench.force'][np.searchsorted(ve['stamp'], common)])
    ve_params = params['virtual_env']
    f_theory = f_ve.copy()
    if point.theory == 'mbk':
        f_theory = f_ve - np.asarray(ve_params['M'], dtype=float) * a
    series = {'t': t, 'x': x, 'v': v, 'a': a, 'f_meas': f_meas, 'f_theory': f_theory,
              'f_true': f_int}
    metrics: dict[str, Any] = {'label': point.label, 'sample_rate': point.sample_rate,
                               'duration': point.duration, 'samples': int(len(common))}
    metrics.update({k: v for k, v in point.extra.items() if isinstance(v, (int, float, str))})
    metrics['null_reasons'] = {}
    if point.operator['profile'] == 'hold':
        hold = float(point.operator['hold_s'])
        avg = HOLD_AVERAGE_FRACTION * hold
        windows = [((i + 1) * hold - avg, (i + 1) * hold - 0.5 / point.sample_rate)
                   for i in range(len(point.operator['points']))]
        rows = hold_table(t, x, f_meas, f_theory, windows)
        for row, target in zip(rows, point.operator['points'], strict=True):
            row['x_target'], row['y_target'] = float(target[0]), float(target[1])
        metrics['holds'] = rows
        errors = [r['error_percent'] for r in rows if r['error_percent'] is not None]
        for i, r in enumerate(rows):
            if r['error_percent'] is None:
                metrics.setdefault('null_reasons', {})[f'holds[{i}].error_percent'] = (
                    ZERO_REFERENCE.format(absolute=f'holds[{i}].vector_error'))
        metrics['hold_error_mean_percent'] = float(np.mean(errors)) if errors else None
        metrics['hold_error_max_percent'] = float(np.max(errors)) if errors else None
        if not errors:
            metrics['null_reasons']['hold_error_mean_percent'] = metrics['null_reasons'][
                'hold_error_max_percent'] = 'the theoretical force is zero at every hold'
    moving = t > point.settle_s
    reasons = metrics['null_reasons']
    if np.sum(moving) > 10:
        if np.sqrt(np.mean(np.sum(f_theory[moving] ** 2, axis=1))) > 0:
            err = motion_error(f_meas[moving], f_theory[moving])
            metrics['motion_error_percent'] = err['nrmse_percent']
        else:  # free space: no relative error, the absolute one (finite.py)
            err = free_space_error(f_meas[moving], f_theory[moving])
            metrics['motion_error_percent'] = None
            reasons['motion_error_percent'] = ZERO_REFERENCE.format(absolute='motion_rmse_n')
        metrics['motion_rmse_n'] = err['rmse']
        metrics['motion_max_error_n'] = err['max_abs']
        metrics['force_rms_theory_n'] = err['rms_theory']
        # Absolute: the interaction force is zero with the grip released.
        metrics['sensor_error_n'] = free_space_error(f_meas[moving], f_int[moving])['rmse']
        try:
            single = point.operator['profile'] == 'sinusoid'
            # One frequency: a = -w^2 x, so M and K are not separable; fit B and the dynamic
            # stiffness K - M w^2 instead.
            fit = fit_impedance(x[moving], v[moving], a[moving], f_int[moving],
                                terms=('B', 'K') if single else ('M', 'B', 'K'))
            if single:
                fit['M'] = [None, None]
                fit['dynamic_stiffness_hz'] = float(point.operator.get('frequency_hz', 0.5))
                reasons['fit.M'] = ('one frequency of motion (a = -w^2 x): M and K are not '
                                    'separable; fit.K is the dynamic stiffness K - M w^2')
            for j in range(2):  # an axis without motion says nothing about M, B, K
                if np.std(x[moving, j]) < MIN_FIT_MOTION_M:
                    for key in ('M', 'B', 'K', 'offset', 'r2'):
                        fit[key][j] = None
                        reasons[f'fit.{key}[{j}]'] = (
                            f'no motion along this axis (standard deviation below '
                            f'{MIN_FIT_MOTION_M * 1000:g} mm): nothing to fit')
            metrics['fit'] = fit
        except np.linalg.LinAlgError:
            pass
    joints = rec['/joint_states']
    jt = joints['t']
    if len(jt) > 3:
        acc_raw = acceleration_estimate(jt, joints['velocity'])
        acc_f = acceleration_estimate(jt, joints['velocity'], cutoff_hz=min(
            ACC_CUTOFF_HZ, 0.45 * point.sample_rate))
        skip = jt - jt[0] > min(point.settle_s, 0.1)
        metrics['acc_raw_peak'] = signal_range(acc_raw[skip])['peak']
        metrics['acc_filtered_peak'] = signal_range(acc_f[skip])['peak']
        series['jt'] = jt - jt[0]
        series['acc_raw'] = acc_raw
        series['acc_filtered'] = acc_f
    ctrl_topic = f'/{point.controller}_controller/state'
    limits = list(configured_torque_limits(params['torque_guard']))
    if rec.counts.get(ctrl_topic):
        state = rec[ctrl_topic]
        tau_c = np.asarray(state['torque_computed'], dtype=float)
        metrics['saturation_samples'] = saturation_count(tau_c, limits)
        metrics['torque_computed_peak'] = np.max(np.abs(tau_c), axis=0).tolist()
        series['ct'] = state['t'] - state['t'][0]
        series['tau_computed'] = tau_c
        acc_law = _law_acceleration(state, joints)
        if acc_law is not None:
            skip = series['ct'] > min(point.settle_s, 0.1)
            metrics['acc_law_peak'] = signal_range(acc_law[skip])['peak']
            series['acc_law'] = acc_law
        series['tau_sent'] = np.asarray(state['torque_sent'], dtype=float)
    if rec.counts.get('/torque_guard/status'):
        guard = rec['/torque_guard/status']
        metrics['guard_clips'] = int(guard['count_clip'][-1])
        metrics['guard_nan'] = int(guard['count_nan'][-1])
        series['gt'] = guard['t'] - guard['t'][0]
        series['tau_guard'] = np.asarray(guard['torque_sent'], dtype=float)
    metrics['f_theory_peak_n'] = float(np.max(np.linalg.norm(f_theory, axis=1)))
    metrics['f_meas_peak_n'] = float(np.max(np.linalg.norm(f_meas, axis=1)))
    metrics['motion_peak_m'] = float(np.max(np.linalg.norm(x - x[0], axis=1)))
    metrics['stable'] = bool(np.all(np.isfinite(f_meas)) and metrics['f_meas_peak_n'] < 1e4)
    if point.theory == 'mbk':  # chapter 5: three errors side by side, the law's linear model
        from hil_bridge.workbench.chapter5 import chapter5_metrics

        more, more_series = chapter5_metrics(point, rec, common, series, params)
        metrics.update(more)
        series.update(more_series)
    return metrics, series


def _law_acceleration(state: dict, joints: dict) -> np.ndarray | None:
    """Joint acceleration the law asked for, ``I(q)^-1`` times its ``inertia`` term [rad/s^2].

    The model-based law's ``inertia`` term is ``I(q) qdd_d`` (thesis eq 3.18 with the errata);
    ``q`` comes from /joint_states of the same stamp.
    """
    from haptic_device_sim.arm import ArmModel

    names = state.get('term_names')
    if not names or 'inertia' not in names[0] or not len(joints.get('stamp', [])):
        return None
    i = list(names[0]).index('inertia')
    terms = state['terms']
    if not isinstance(terms, np.ndarray) or terms.ndim != 2:
        return None
    n_joints = 2
    inertia = terms[:, i * n_joints:(i + 1) * n_joints]
    index = np.searchsorted(joints['stamp'], state['stamp'])
    index = np.clip(index, 0, len(joints['stamp']) - 1)
    q = np.asarray(joints['position'], dtype=float)[index]
    arm = ArmModel()
    return np.array([np.linalg.solve(arm.mass_matrix(qk), tk) for qk, tk in zip(q, inertia,
                                                                               strict=True)])


# --- scenarios -----------------------------------------------------------------------------------

def _slug(label: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', label).strip('_') or 'run'


def run_scenario(
    scenario: Scenario | str | Path,
    out: Path | str,
    processes: bool = False,
    realtime: bool = False,
    short: bool = False,
    progress: bool = True,
    plots: bool = True,
    form: str | None = None,
    namespace: str | None = None,
) -> dict[str, Any]:
    """Run every point of a scenario, analyse, write ``metrics.json``, ``report.md``, plots.

    ``form`` (``'full'``, ``'short'``, ``'demo'``) overrides ``short``
    (:func:`hil_bridge.workbench.scenario.run_points`). ``namespace``: every node of an
    in-process run in it (results identical to a run in none).
    """
    from hil_bridge.workbench import report

    namespace = check_namespace(namespace)
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    form = form or ('short' if short else 'full')
    points = run_points(scenario, form=form)
    bar = Progress(scenario.name, len(points), enabled=progress)
    results = []
    series = []
    wall0 = time.monotonic()
    for i, point in enumerate(points):
        point.index_in_run = i
        bag = out / 'bags' / _slug(f'{i:02d}_{point.label}')
        if bag.exists():
            import shutil

            shutil.rmtree(bag)
        info = run_point(point, bag, processes=processes, realtime=realtime, progress=bar,
                         namespace=namespace)
        metrics, data = analyse_point(point, bag, graph_params(point, realtime), namespace)
        metrics['run'] = {k: v for k, v in info.items() if k != 'recorder'}
        metrics['run']['sim_per_wall'] = point.duration / max(info['run_wall_s'], 1e-9)
        rstats = info.get('recorder') or {}
        metrics['recorder_dropped'] = int(rstats.get('total_dropped', 0))
        metrics['bag'] = str(bag.relative_to(out))
        results.append(finite_metrics(metrics))
        series.append(data)
    bar.done()
    summary = {
        'scenario': scenario.name,
        'title': scenario.title,
        'reference': scenario.reference,
        'controller': scenario.controller,
        'mode': ('processes' if processes else 'in-process') + (', realtime' if realtime else ''),
        'form': form,
        'short': form == 'short',
        'wall_s': time.monotonic() - wall0,
        'points': results,
    }
    summary['headline'] = report.headline(scenario, summary)
    (out / 'metrics.json').write_text(json.dumps(summary, indent=2, default=_json_default,
                                                 allow_nan=False))
    figures = report.plot(scenario, results, series, out) if plots else []
    report.write_report(scenario, summary, figures, out)
    return summary


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f'{type(value)} is not JSON serializable')


def run_demo(out: Path, short: bool = False, processes: bool = False) -> list[dict[str, Any]]:
    """Run the default selection, print a summary table and where the report is."""
    from hil_bridge.workbench import report

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    summaries = []
    for name in DEMO_SCENARIOS:
        summaries.append(run_scenario(name, out / name, processes=processes,
                                      form='short' if short else 'demo'))
    from hil_bridge.workbench.maps import run_demo_maps

    map_text = run_demo_maps(out, short=short)  # one Z-width and one ez-width map
    wall = time.monotonic() - t0
    table = report.demo_table(summaries)
    text = report.demo_report(summaries, wall)
    (out / 'report.md').write_text(text + '\n' + map_text)
    print(table)
    print('\n' + map_text)
    print(f'\n{len(summaries)} scenarios in {wall:.0f} s wall. Report: {out / "report.md"}')
    return summaries


# --- command line ---------------------------------------------------------------------------

def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='haptic_experiment',
        description='Run the thesis experiments on the simulated haptic workstation.',
    )
    sub = parser.add_subparsers(dest='command', required=True)
    sub.add_parser('list', help='list the shipped scenarios')
    run = sub.add_parser('run', help='run one scenario (shipped name or YAML path)')
    run.add_argument('scenario')
    run.add_argument('--processes', action='store_true',
                     help='each node as its own process from its installed executable')
    run.add_argument('--realtime', action='store_true', help='device on the wall clock')
    run.add_argument('--short', action='store_true', help="the scenario's short form")
    run.add_argument('--out', default=None, help='output folder (default results/<scenario>)')
    run.add_argument('--no-plots', action='store_true', help='metrics and report only')
    run.add_argument('--namespace', default=None,
                     help='in-process runs: every node in this namespace (e.g. /arm1)')
    faults = sub.add_parser('faults', help='inject the faults one at a time; table and plots')
    faults.add_argument('--out', default='results/faults')
    faults.add_argument('--short', action='store_true', help='shorter runs, one fault per kind')
    faults.add_argument('--only', default='', help='comma-separated fault names')
    faults.add_argument('--no-plots', action='store_true')
    faults.add_argument('--realtime', action='store_true', help='device on the wall clock')
    faults.add_argument('--processes', action='store_true', help='each node a process; SIGKILL')
    recover = sub.add_parser('recover', help='make the bag of a killed recorder readable')
    recover.add_argument('bag', help='bag folder (or its .mcap file)')
    recover.add_argument('--out', default=None, help='new bag folder (default <bag>.recovered)')
    from hil_bridge.workbench import bagplot

    bagplot.add_arguments(sub.add_parser(
        'plot', help='standard plots of any recording (forces, tool path, torques, timing)'))
    demo = sub.add_parser('demo', help='run the default selection and print a summary')
    demo.add_argument('--out', default='results')
    demo.add_argument('--short', action='store_true')
    demo.add_argument('--processes', action='store_true')
    sub.add_parser('isotropic', add_help=False,
                   help='isotropic force control study (Lee et al. 2004): identification, '
                   'MIMO and SISO force loops, isotropic bandwidth (isotropic --help)')
    from hil_bridge.workbench.maps import add_map_parser

    add_map_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``haptic_experiment``."""
    import matplotlib

    matplotlib.use('Agg')
    from hil_bridge.workbench import report

    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ['isotropic']:
        from hil_bridge.workbench.isotropic_study import main as isotropic_main

        return isotropic_main(argv[1:])
    args = _parser().parse_args(argv)
    try:
        if args.command == 'list':
            for path in list_scenarios():
                sc = load_scenario(path)
                n = len(sc.sweep)
                print(f'{sc.name:<22} {sc.controller:<11} {n:>2} run(s)  {sc.title}'
                      f'{"  [" + sc.reference + "]" if sc.reference else ""}')
            return 0
        if args.command == 'run':
            sc = load_scenario(args.scenario)
            out = Path(args.out) if args.out else Path('results') / sc.name
            summary = run_scenario(sc, out, processes=args.processes, realtime=args.realtime,
                                   short=args.short, plots=not args.no_plots,
                                   namespace=args.namespace)
            print(report.scenario_table(summary))
            print(f'\n{summary["headline"]}\nwall {summary["wall_s"]:.1f} s. '
                  f'Report: {out / "report.md"}')
            return 0
        if args.command == 'faults':
            from hil_bridge.workbench.faults import print_tables, run_faults

            only = tuple(n for n in args.only.split(',') if n) or None
            if args.realtime or args.processes:
                from hil_bridge.workbench.faults_modes import mode_tables, run_mode_faults

                mode = 'realtime' if args.realtime else 'processes'
                results = run_mode_faults(Path(args.out), mode, only, short=args.short,
                                          plots=not args.no_plots)
                print(mode_tables(results) + f'\nReport: {Path(args.out) / f"report_{mode}.md"}')
                return 0 if all(r['within_limits'] and r.get('bag_ok', True)
                                for r in results) else 1
            results = run_faults(Path(args.out), only, short=args.short,
                                 plots=not args.no_plots)
            print_tables(results)
            print(f'\nReport: {Path(args.out) / "report.md"}')
            return 0 if all(r['within_limits'] and r.get('bag_ok', True)
                            for r in results) else 1
        if args.command == 'recover':
            print(recover_bag(args.bag, args.out).summary())
            return 0
        if args.command == 'map':
            from hil_bridge.workbench.maps import map_command

            return map_command(args)
        if args.command == 'plot':
            from hil_bridge.workbench import bagplot

            return bagplot.main(args)
        run_demo(Path(args.out), short=args.short, processes=args.processes)
        return 0
    except (ScenarioError, RecoveryError) as exc:
        print(f'haptic_experiment: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
