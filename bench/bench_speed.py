"""The 1 kHz loop's cost per sample against its transport floor, and the workstation in realtime.

One run prints a table and writes ``bench/results.json`` (docs/speed.md explains the cases):

- ``floor``: a chain of rclpy nodes in one process (EventsExecutor, a reused JointState) with the
  loop's number of message deliveries per sample;
- ``cores``: the loop's cores (device, force sensor, VE, controller, guard) called as plain
  functions in the loop's order, with the graph's parameters;
- ``floor``, in process: the same chain handed over in process (:mod:`haptic_common.intra`);
- ``graph``: the whole graph in one process, lockstep, recorder off and on, with the loop's
  in-process delivery and with every topic over DDS (the loop before it: before/after in one run);
- ``processes``: one process per node, lockstep (recorder on, as ``haptic_experiment``, and off), with
  the CPU time of all processes per sample; for impedance also as before its changes
  (SingleThreadedExecutor, ``/clock`` to every node) and with the events executor only; and
  in realtime at a few sample rates, with the highest rate at which deadline misses stay
  <= 1 % and the command age p99 <= 2 samples;
- ``workstation``: the ``workstation`` executable in realtime (deadline misses, command age median
  and p99, samples published / stepped) at 1 kHz and 2 kHz, normal scheduling and SCHED_FIFO, and
  at 1 kHz with the CPUs' wake-up latency held at 0 (``cpu_latency_us``);
- the ratios graph / (floor + cores).

The in-process graph and the workstation cases run ``--repeats`` times each, interleaved (the
shared machine's speed varies from one minute to the next); the table gives the run of the median
(per sample for the graph, deadline misses for the workstation) and the range of the runs.

Both controllers: impedance (open loop on M-B-K) and admittance (VE object driven by the force).

    python bench/bench_speed.py [--seconds 3] [--realtime-seconds 10] [--repeats 3]
                                [--skip-processes] [--skip-realtime]
                                [--process-rates 100,250,500,1000] [--process-seconds 3]
                                [--process-samples 1000]
                                [--out bench/results.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# Deliveries per sample of the in-process graph without recorder: /joint_states to force_sensor,
# virtual_env, controller and guard (4), /force_sensor/raw (1), /force_sensor/wrench to VE and
# controller (2), /virtual_env/wrench (1), /virtual_env/state (1), /torque_cmd (1),
# /device/torque_cmd (1).
LOOP_DELIVERIES = 11
WARMUP_SAMPLES = 100


def median_run(runs: list[dict], key: str) -> dict:
    """The run whose ``key`` is the median of ``runs`` (the lower one of an even count).

    Every run's ``key`` is kept as ``<key>_runs``, the errors of failed runs as ``failed_runs``.
    """
    ok = [r for r in runs if key in r]
    if not ok:
        return runs[-1]
    chosen = dict(sorted(ok, key=lambda r: r[key])[(len(ok) - 1) // 2])
    chosen[f'{key}_runs'] = [r[key] for r in ok]
    if len(ok) < len(runs):  # a failed run is said, not hidden behind the others
        chosen['failed_runs'] = [r.get('error', 'failed') for r in runs if key not in r]
    return chosen


def spread(r: dict, key: str, fmt: str = '{:.0f}') -> str:
    """`` (runs a-b)`` from a :func:`median_run` result, empty for a single run."""
    runs = r.get(f'{key}_runs', [])
    if len(runs) < 2:
        return ''
    return f' (runs {fmt.format(min(runs))}-{fmt.format(max(runs))})'


def _context():
    try:
        from haptic_common.isolation import init_context

        return init_context(None, 'OFF')
    except ImportError:  # code before the isolation module
        import rclpy

        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        return ctx


def _point(controller: str, seconds: float, sample_rate: float = 1000.0):
    from hil_bridge.workbench.scenario import RunPoint

    params = {'virtual_env': {'model': 'mbk', 'K': 200.0, 'B': 40.0, 'M': 2.0}}
    if controller == 'impedance':
        params['impedance_controller'] = {'variant': 'open_loop'}
    else:
        params['admittance_controller'] = {'virtual_dynamics_source': 'virtual_env'}
    return RunPoint(
        index=0, label='bench', sample_rate=sample_rate, params=params,
        operator={'profile': 'sinusoid', 'amplitude': 0.02, 'frequency_hz': 0.5,
                  'direction': [1.0, 0.0]},
        duration=seconds, settle_s=0.1, theory='ve_wrench', controller=controller)


# --- transport floor -----------------------------------------------------------------------------

def bench_floor(n: int, hops: int = LOOP_DELIVERIES, intra: bool = False) -> tuple[float, float]:
    """Wall and CPU microseconds per sample of ``hops`` deliveries along a chain of nodes.

    Over DDS (rclpy's publishers and subscriptions), or with ``intra`` handed over in process
    (:mod:`haptic_common.intra`, as the loop's nodes do).
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState

    from haptic_common import intra as bus

    if intra:
        def publisher(node, topic):
            return bus.create_publisher(node, JointState, topic, 10)

        def subscribe(node, topic, cb):
            bus.create_subscription(node, JointState, topic, cb, 10)
    else:
        def publisher(node, topic):
            return node.create_publisher(JointState, topic, 10)

        def subscribe(node, topic, cb):
            node.create_subscription(JointState, topic, cb, 10)

    ctx = _context()
    nodes, executor = [], EventsExecutor(context=ctx)
    state = {'k': 0}
    try:
        msg = JointState()
        msg.name = ['joint1', 'joint2']
        msg.position = [0.0, 0.0]
        pubs = []
        for i in range(hops):
            node = rclpy.create_node(f'hop{i}', context=ctx)
            nodes.append(node)
            pubs.append(publisher(node, f'/hop{i}'))
        for i, node in enumerate(nodes):
            nxt = (i + 1) % hops
            if nxt == 0:
                def cb(m, pub=pubs[0]):
                    state['k'] += 1
                    m.header.stamp.nanosec = state['k'] % 1_000_000_000
                    pub.publish(m)
            else:
                def cb(m, pub=pubs[nxt]):
                    pub.publish(m)
            subscribe(node, f'/hop{i}', cb)
            executor.add_node(node)
        deadline = time.monotonic() + 10.0
        while any(p.get_subscription_count() < 1 for p in pubs) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)

        def run(count: int) -> tuple[float, float]:
            target = state['k'] + count
            t0, c0 = time.perf_counter(), time.process_time()
            pubs[0].publish(msg)
            while state['k'] < target:
                executor.spin_once(timeout_sec=0.1)
            return time.perf_counter() - t0, time.process_time() - c0

        run(WARMUP_SAMPLES)
        # One sample in flight at a time: the chain stops when it reaches the target.
        wall, cpu = run(n)
        return wall / n * 1e6, cpu / n * 1e6
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)


# --- cores as plain functions --------------------------------------------------------------------

def bench_cores(controller: str, n: int) -> tuple[float, float]:
    """Wall and CPU microseconds per sample of the loop's cores in the loop's order (no ROS)."""
    import rclpy

    from haptic_common.filters import ButterworthLowPass
    from hil_bridge.loop_nodes import node_classes
    from hil_bridge.workbench import experiment

    point = _point(controller, n / 1000.0)
    params = experiment.graph_params(point, False)
    classes = node_classes()
    ctx = _context()
    nodes = {}
    try:
        for name, values in params.items():
            nodes[name] = classes[name](context=ctx,
                                        parameter_overrides=experiment._overrides(values))
        sim = nodes['haptic_device'].sim
        fs = nodes['force_sensor']
        cal = fs._calibration
        fs_params = fs.params.values
        filt = ButterworthLowPass(int(fs_params['filter_order']), float(fs_params['cutoff_hz']),
                                  float(fs_params['sample_rate']), n_channels=2)
        ve = nodes['virtual_env']
        arm, env = ve.arm, ve.core
        ctrl = nodes[f'{controller}_controller'].core
        guard = nodes['torque_guard'].guard
        names = tuple(guard.joint_names)
        period = 1_000_000
        dt = period * 1e-9
        sim.reset(t0=dt)
        s = sim.sample
        first = True

        def step(k: int, s):
            nonlocal first
            q, dq = s.position, s.velocity
            f_tool = cal.force(s.volts)
            if first:
                filt.reset(f_tool)
                first = False
            f = filt.update(f_tool)
            c, sn = np.cos(q[0] + q[1]), np.sin(q[0] + q[1])
            f_meas = np.array([c * f[0] - sn * f[1], sn * f[0] + c * f[1]])
            x = arm.forward_kinematics(q)
            xd = arm.jacobian(q) @ dq
            tool = env.impedance(x, xd, dt)
            stamp = (k + 1) * period
            guard.tick(stamp)
            if controller == 'impedance':
                from haptic_controllers.impedance import ImpedanceInputs

                out = ctrl.update(ImpedanceInputs(q=q, dq=dq, f_env=np.asarray(tool.force[:2]),
                                                  f_meas=f_meas))
            else:
                vs = env.admittance(-f_meas, tool, dt)
                out = ctrl.update(q, dq, -f_meas, dt,
                                  (np.asarray(vs.position[:2]), np.asarray(vs.velocity[:2])))
            g = guard.command(names, [float(t) for t in out.torque], stamp)
            return sim.update(np.asarray(g.effort, dtype=float), dt)

        for k in range(WARMUP_SAMPLES):
            s = step(k, s)
        t0, c0 = time.perf_counter(), time.process_time()
        for k in range(WARMUP_SAMPLES, WARMUP_SAMPLES + n):
            s = step(k, s)
        return (time.perf_counter() - t0) / n * 1e6, (time.process_time() - c0) / n * 1e6
    finally:
        for node in nodes.values():
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)


# --- the graph in one process --------------------------------------------------------------------

def bench_graph(controller: str, n: int, record: bool, intra: bool = True) -> dict:
    """The whole graph in one process, lockstep, ``n`` samples timed after a warm-up.

    ``intra=False``: every topic over DDS (``HAPTIC_INTRA_PROCESS=0``, the loop as it was before
    the in-process delivery), for the before/after figures of one run.
    """
    previous = os.environ.get('HAPTIC_INTRA_PROCESS')
    os.environ['HAPTIC_INTRA_PROCESS'] = '1' if intra else '0'
    try:
        return _bench_graph(controller, n, record)
    finally:
        if previous is None:
            del os.environ['HAPTIC_INTRA_PROCESS']
        else:
            os.environ['HAPTIC_INTRA_PROCESS'] = previous


def _bench_graph(controller: str, n: int, record: bool) -> dict:
    import rclpy

    from haptic_common.lockstep import LockstepGraph
    from hil_bridge.loop_nodes import node_classes
    from hil_bridge.workbench import experiment

    point = _point(controller, n / 1000.0)
    params = experiment.graph_params(point, False)
    tmp = tempfile.TemporaryDirectory()
    if record:
        params['recorder'] = experiment._recorder_params(Path(tmp.name) / 'bag', False)
    classes = node_classes()
    ctx = _context()
    nodes = []
    out: dict = {}
    try:
        for name, values in params.items():
            nodes.append(classes[name](context=ctx,
                                       parameter_overrides=experiment._overrides(values)))
        recorder = nodes[-1] if record else None
        with LockstepGraph(nodes, context=ctx) as graph:
            graph.wait_for_matched(timeout=60.0)
            if recorder is not None:
                names = ['/' + k for k in params]
                deadline = time.monotonic() + 10.0
                while not recorder.snapshot_complete(names) and time.monotonic() < deadline:
                    recorder.request_snapshots()
                    graph.spin_for(0.02)
            graph.run(WARMUP_SAMPLES, timeout=120.0)
            w0, c0 = time.perf_counter(), time.process_time()
            graph.run(n, timeout=600.0)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            out['missed_commands'] = int(nodes[0].missed_commands)
        if recorder is not None:
            info = recorder.close_bag()
            out['recorder_dropped'] = int((info or {}).get('total_dropped', 0))
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        tmp.cleanup()
    # graph.run() ends with a fixed settle (lockstep.SETTLE_S) that is no cost of the samples
    from haptic_common import lockstep

    wall -= lockstep.SETTLE_S
    out.update(us_per_sample=wall / n * 1e6, cpu_us_per_sample=cpu / n * 1e6,
               sim_s_per_wall_s=(n / 1000.0) / wall)
    return out


# A hop of the ring of processes: take ``ring{i-1}``, publish the same bytes on ``ring{i}``, on the
# executor the loop's node processes use (haptic_common.ros_util.node_executor).
RING_HOP = """
import sys, rclpy
from sensor_msgs.msg import JointState
from haptic_common.ros_util import node_executor
i = int(sys.argv[1])
rclpy.init()
node = rclpy.create_node(f'ring{i}')
pub = node.create_publisher(JointState, f'ring{i}', 10)
node.create_subscription(JointState, f'ring{i - 1}', pub.publish, 10, raw=True)
executor = node_executor()
executor.add_node(node)
try:
    while rclpy.ok():
        executor.spin_once(timeout_sec=0.1)
except KeyboardInterrupt:
    pass
"""


def bench_process_floor(n: int, processes: int = 6) -> dict:
    """A message around a ring of ``processes`` processes (this one and ``processes - 1`` hops).

    The loop's critical path as processes is six hops per sample (device, force sensor, VE,
    controller, guard, device); each hop here is one delivery to one reader, no work. Wall and
    CPU time (all processes) per hop.
    """
    import rclpy
    from sensor_msgs.msg import JointState

    from haptic_common.ros_util import node_executor
    from hil_bridge.workbench.experiment import process_cpu_s

    ctx = rclpy.Context()
    rclpy.init(context=ctx)  # the domain and discovery range tools/bench.py leased
    hops = [subprocess.Popen([sys.executable, '-c', RING_HOP, str(i)])
            for i in range(1, processes)]
    node = rclpy.create_node('ring0', context=ctx)
    executor = node_executor(context=ctx)
    executor.add_node(node)
    back: list = []
    pub = node.create_publisher(JointState, 'ring0', 10)
    node.create_subscription(JointState, f'ring{processes - 1}', back.append, 10, raw=True)
    msg = JointState(name=['joint1', 'joint2'], position=[0.1, 0.2], velocity=[0.0, 0.0],
                     effort=[0.0, 0.0])
    try:
        end = time.monotonic() + 60.0
        while not back and time.monotonic() < end:  # until the whole ring is matched
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.2)
        if not back:
            return {'error': 'the ring did not close in 60 s'}
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        cpu0 = sum(process_cpu_s(p.pid) or 0.0 for p in hops) + time.process_time()
        t0 = time.perf_counter()
        for _ in range(n):
            back.clear()
            pub.publish(msg)
            while not back:
                executor.spin_once(timeout_sec=1.0)
        wall = time.perf_counter() - t0
        cpu = sum(process_cpu_s(p.pid) or 0.0 for p in hops) + time.process_time() - cpu0
    finally:
        for p in hops:
            p.send_signal(2)
        for p in hops:
            try:
                p.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                p.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return {'processes': processes, 'round_trips': n,
            'us_per_hop': wall / (n * processes) * 1e6,
            'cpu_us_per_hop': cpu / (n * processes) * 1e6,
            'us_per_round_trip': wall / n * 1e6}


# The one-process-per-node cases: (key, label, environment of the node processes). The first
# two are the layout before its changes (SingleThreadedExecutor, /clock to every node) and with the
# events executor only, measured in the same run as the layout as it is (docs/speed.md).
PROCESS_CASES = [
    ('processes_before', 'single executor, /clock',
     {'HAPTIC_EXECUTOR': 'single', 'HAPTIC_STAMP_CLOCK': '0'}),
    ('processes_events_clock', 'events executor, /clock',
     {'HAPTIC_EXECUTOR': 'events', 'HAPTIC_STAMP_CLOCK': '0'}),
    ('processes', 'events executor, stamp clock', {}),
]


def bench_processes(controller: str, seconds: float, env: dict | None = None,
                    record: bool = True) -> dict:
    """One process per node, lockstep, recorder on (``haptic_experiment --processes``) or off.

    ``env``: variables set for the node processes (``HAPTIC_EXECUTOR``, ``HAPTIC_STAMP_CLOCK``).
    """
    from hil_bridge.workbench import experiment

    saved = {k: os.environ.get(k) for k in (env or {})}
    os.environ.update(env or {})
    try:
        with tempfile.TemporaryDirectory() as tmp:
            info = experiment.run_processes(_point(controller, seconds),
                                            Path(tmp) / 'runs' / 'bag', record=record)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    samples = max(1, info['samples'])
    cpu = {n: c / samples * 1e6 for n, c in info['run_cpu_s'].items() if c is not None}
    return {'sim_s_per_wall_s': seconds / info['run_wall_s'],
            'us_per_sample': info['run_wall_s'] / samples * 1e6,
            'cpu_us_per_sample': sum(cpu.values()) if cpu else None,
            'cpu_us_per_sample_by_process': cpu,
            'env': dict(env or {}), 'recorder': record,
            'missed_commands': info['missed_commands']}


def bench_processes_realtime(sample_rate: float, seconds: float) -> dict:
    """One process per node in realtime (impedance, recorder on): figures of ``/device/timing``.

    Read from the recorded bag (every published sample): deadline misses and samples not
    published over the samples stepped, and the command age of the published samples, up to the
    run's last sample (the device steps on until it is stopped).
    """
    from hil_bridge.workbench import experiment
    from hil_bridge.workbench.analysis import load_bag

    point = _point('impedance', seconds, sample_rate=sample_rate)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'runs' / 'bag'
        info = experiment.run_processes(point, bag, realtime=True)
        timing = load_bag(bag, ['/device/timing'])['/device/timing']
    keep = np.asarray(timing['sample']) <= point.n_samples
    if not keep.any():
        return {'sample_rate': sample_rate, 'error': 'no /device/timing recorded'}
    ages = np.asarray(timing['command_age_samples'])[keep]
    ages = ages[ages >= 0]
    last = int(np.flatnonzero(keep)[-1])
    stepped = int(timing['samples_stepped'][last])
    misses = int(timing['deadline_misses'][last])
    return {
        'sample_rate': sample_rate, 'seconds': seconds,
        'samples_stepped': stepped,
        'samples_not_published': int(timing['samples_not_published'][last]),
        'deadline_misses': misses,
        'deadline_miss_percent': 100.0 * misses / max(1, stepped),
        'late_commands': int(timing['late_commands'][last]),
        'command_timeouts': int(timing['command_timeouts'][last]),
        'command_age_median': float(np.median(ages)) if ages.size else None,
        'command_age_p99': float(np.percentile(ages, 99)) if ages.size else None,
        'cpu_us_per_sample': sum(c for c in info['run_cpu_s'].values() if c is not None)
        / max(1, info['samples']) * 1e6,
    }


def meets_realtime(r: dict) -> bool:
    """Issue 11's realtime bounds: deadline misses <= 1 % and command age p99 <= 2 samples."""
    return ('error' not in r and r['command_age_p99'] is not None
            and r['deadline_miss_percent'] <= 1.0 and r['command_age_p99'] <= 2.0)


# --- the workstation in realtime -----------------------------------------------------------------

def bench_workstation(case: str, sample_rate: float, seconds: float, priority: int = 0,
                      cpu_latency_us: int = -1) -> dict:
    """The ``workstation`` executable in realtime; figures from its ``/device/timing``.

    ``priority`` > 0: its executor thread at that ``SCHED_FIFO`` priority (``realtime_priority``;
    where the OS refuses, the run says so in ``scheduling``). ``cpu_latency_us`` >= 0: the CPUs'
    wake-up latency it asks of the power management (``cpu_latency_us``; said in ``cpu_latency``).
    """
    import rclpy
    import yaml
    from haptic_msgs.msg import LoopTiming
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile

    from hil_bridge.workbench.experiment import executable

    data = yaml.safe_load((ROOT / 'src' / 'hil_bridge' / 'config' /
                           'workstation_realtime.yaml').read_text())
    data['/**']['ros__parameters']['sample_rate'] = float(sample_rate)
    dev = data['/**/haptic_device']['ros__parameters']
    dev['autostart'] = False
    dev['command_timeout'] = 10.0 / sample_rate
    data['/**/workstation']['ros__parameters']['realtime_priority'] = int(priority)
    data['/**/workstation']['ros__parameters']['cpu_latency_us'] = int(cpu_latency_us)
    if case == 'model_based_mbk':
        data['/**/virtual_env']['ros__parameters'] = {'model': 'mbk', 'K': 200.0, 'B': 40.0,
                                                      'M': 2.0}
        data['/**/impedance_controller'] = {'ros__parameters': {'variant': 'model_based'}}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'workstation.yaml'
        path.write_text(yaml.safe_dump(data))
        ctx = rclpy.Context()
        rclpy.init(context=ctx)  # the domain and discovery range tools/bench.py leased
        node = rclpy.create_node('bench_workstation', context=ctx)
        executor = EventsExecutor(context=ctx)
        executor.add_node(node)
        # Taken raw, in bursts twice a second: the observer does no work per sample while the
        # workstation runs on this 2-core machine (the reader's history holds what arrives
        # meanwhile; FastDDS keeps at most 5000 samples per reader by default).
        raw: list = []
        node.create_subscription(LoopTiming, 'device/timing', raw.append,
                                 QoSProfile(depth=100_000), raw=True)
        proc = subprocess.Popen([str(executable('hil_bridge', 'workstation')), '--ros-args',
                                 '--params-file', str(path)],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            from std_srvs.srv import Trigger

            client = node.create_client(Trigger, '/haptic_device/start')
            if not client.wait_for_service(timeout_sec=30.0):
                raise RuntimeError('workstation: no /haptic_device/start')
            end = time.monotonic() + 3.0  # let the subscriptions match
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
            future = client.call_async(Trigger.Request())
            executor.spin_until_future_complete(future, timeout_sec=10.0)
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                time.sleep(min(0.5, max(0.0, end - time.monotonic())))
                for _ in range(20_000):  # what the reader holds now, then sleep again
                    before = len(raw)
                    executor.spin_once(timeout_sec=0.0)
                    if len(raw) == before:
                        break
        finally:
            proc.send_signal(2)
            try:
                output = proc.communicate(timeout=20.0)[0]
            except subprocess.TimeoutExpired:
                proc.kill()
                output = proc.communicate()[0]
            quiet_until = time.monotonic() + 1.0  # take what the reader holds
            while time.monotonic() < quiet_until:
                before = len(raw)
                executor.spin_once(timeout_sec=0.1)
                if len(raw) != before:
                    quiet_until = time.monotonic() + 1.0
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
    from rclpy.serialization import deserialize_message

    msgs = [deserialize_message(data, LoopTiming) for data in raw]
    if not msgs:
        return {'error': 'no /device/timing received', 'output': output[-2000:]}
    last = msgs[-1]
    ages = [m.command_age_samples for m in msgs if m.command_age_samples >= 0]
    lateness_us = np.array([m.lateness for m in msgs]) * 1e6
    stepped = int(last.samples_stepped)
    return {
        'sample_rate': sample_rate, 'seconds': seconds,
        'samples_stepped': stepped,
        'samples_published': stepped - int(last.samples_not_published),
        'samples_not_published': int(last.samples_not_published),
        'deadline_misses': int(last.deadline_misses),
        'deadline_miss_percent': 100.0 * last.deadline_misses / max(1, stepped),
        'late_commands': int(last.late_commands),
        'command_timeouts': int(last.command_timeouts),
        'command_age_median': float(statistics.median(ages)) if ages else None,
        'command_age_p99': float(np.percentile(ages, 99)) if ages else None,
        # lateness of the published samples' ticks [us]: what the misses are made of
        'lateness_us_median': float(np.median(lateness_us)),
        'lateness_us_p99': float(np.percentile(lateness_us, 99)),
        'lateness_us_max': float(lateness_us.max()),
        'timing_messages_received': len(msgs),
        'zero_torque_acknowledged': 'zero torque acknowledged' in output,
        'scheduling': next((line.split('executor thread: ', 1)[1] for line in output.splitlines()
                            if 'executor thread: ' in line),
                           next((line for line in output.splitlines()
                                 if 'normal scheduling' in line), 'normal')),
        'cpu_latency': next((line.split(']: ', 1)[-1] for line in output.splitlines()
                             if 'CPU wake-up latency' in line), 'idle states left alone'),
        'exit_code': proc.returncode,
    }


# --- main ----------------------------------------------------------------------------------------

def main() -> int:
    """Run every case, print the table, write the JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=3.0, help='simulated s per lockstep case')
    ap.add_argument('--realtime-seconds', type=float, default=10.0)
    ap.add_argument('--repeats', type=int, default=3,
                    help='runs of each in-process graph and workstation case (median reported)')
    ap.add_argument('--skip-processes', action='store_true')
    ap.add_argument('--skip-realtime', action='store_true')
    ap.add_argument('--rates', default='1000,2000', help='workstation sample rates [Hz]')
    ap.add_argument('--realtime-priority', type=int, default=80,
                    help='the workstation runs again with this SCHED_FIFO priority (0: not)')
    ap.add_argument('--process-rates', default='100,250,500,1000',
                    help='sample rates of the one-process-per-node realtime search [Hz]')
    ap.add_argument('--process-seconds', type=float, default=3.0,
                    help='wall s per rate of the one-process-per-node realtime search')
    ap.add_argument('--process-samples', type=int, default=1000,
                    help='at least this many samples per rate of that search (longer runs at '
                         'low rates, so that 1 %% of misses is 10 samples)')
    ap.add_argument('--out', default=str(ROOT / 'bench' / 'results.json'))
    args = ap.parse_args()
    n = int(args.seconds * 1000)
    res: dict = {'machine': {'cpus': os.cpu_count(), 'load_average_start': os.getloadavg()},
                 'seconds': args.seconds}
    rows = []

    def row(name: str, us: float | None, extra: str = '') -> None:
        fig = f'{us:8.0f} us  {1e3 / us:6.2f} sim-s/wall-s' if us else ' ' * 31
        rows.append(f'{name:<44} {fig}  {extra}')
        print(rows[-1], flush=True)

    res['floor_us'], res['floor_cpu_us'] = bench_floor(n)
    row(f'floor: chain of {LOOP_DELIVERIES} DDS deliveries, one process', res['floor_us'],
        f'cpu {res["floor_cpu_us"]:.0f} us')
    res['intra_floor_us'], res['intra_floor_cpu_us'] = bench_floor(n, intra=True)
    row(f'floor: chain of {LOOP_DELIVERIES} in-process deliveries', res['intra_floor_us'],
        f'cpu {res["intra_floor_cpu_us"]:.0f} us')
    for controller in ('impedance', 'admittance'):
        c = res[controller] = {}
        c['cores_us'], c['cores_cpu_us'] = bench_cores(controller, n)
        row(f'{controller}: cores as plain functions', c['cores_us'],
            f'cpu {c["cores_cpu_us"]:.0f} us')
        cases = ((False, False), (False, True), (True, False), (True, True))
        graph_runs: dict = {case: [] for case in cases}
        for i in range(max(1, args.repeats)):  # interleaved; DDS only once (the before)
            for intra, record in cases:
                if intra or i == 0:
                    graph_runs[(intra, record)].append(
                        bench_graph(controller, n, record, intra=intra))
        for intra, record in cases:
            key = ('graph_recorder_on' if record else 'graph_recorder_off') + (
                '' if intra else '_dds')
            c[key] = median_run(graph_runs[(intra, record)], 'us_per_sample')
            extra = (f'cpu {c[key]["cpu_us_per_sample"]:.0f} us'
                     + spread(c[key], 'us_per_sample'))
            if record:
                drops = [r['recorder_dropped'] for r in graph_runs[(intra, record)]]
                extra += f', recorder drops {max(drops)}' + (
                    ' (most of any run)' if len(drops) > 1 else '')
            row(f'{controller}: graph in process, {"in-process" if intra else "DDS only"}, '
                f'recorder {"on" if record else "off"}', c[key]['us_per_sample'], extra)
        c['ratio_graph_to_floor_plus_cores'] = (
            c['graph_recorder_off']['us_per_sample'] / (res['floor_us'] + c['cores_us']))
        c['cpu_ratio_graph_to_floor_plus_cores'] = (
            c['graph_recorder_off']['cpu_us_per_sample']
            / (res['floor_cpu_us'] + c['cores_cpu_us']))
        c['ratio_graph_to_intra_floor_plus_cores'] = (
            c['graph_recorder_off']['us_per_sample'] / (res['intra_floor_us'] + c['cores_us']))
        c['speedup_intra_over_dds'] = (c['graph_recorder_off_dds']['us_per_sample']
                                       / c['graph_recorder_off']['us_per_sample'])
        row(f'{controller}: ratio graph / (DDS floor + cores)', None,
            f'{c["ratio_graph_to_floor_plus_cores"]:.2f} (cpu '
            f'{c["cpu_ratio_graph_to_floor_plus_cores"]:.2f}); / (in-process floor + cores) '
            f'{c["ratio_graph_to_intra_floor_plus_cores"]:.2f}; in-process / DDS only '
            f'{c["speedup_intra_over_dds"]:.2f}x')
        if not args.skip_processes:
            if controller == 'impedance':
                r = res['process_floor'] = bench_process_floor(min(n, 2000))
                if 'error' in r:
                    row('floor: ring of processes', None, r['error'])
                else:
                    row(f'floor: ring of {r["processes"]} processes', None,
                        f'{r["us_per_hop"]:.0f} us per hop, cpu {r["cpu_us_per_hop"]:.0f} us '
                        f'(all processes); round trip {r["us_per_round_trip"]:.0f} us')
            cases = PROCESS_CASES if controller == 'impedance' else PROCESS_CASES[-1:]
            for key, label, env in cases:
                c[key] = bench_processes(controller, min(args.seconds, 1.0), env)
                cpu = c[key]['cpu_us_per_sample']
                row(f'{controller}: one process per node, {label}', c[key]['us_per_sample'],
                    f'cpu {cpu:.0f} us (all processes)' if cpu else '')
            r = c['processes_recorder_off'] = bench_processes(controller, min(args.seconds, 1.0),
                                                              record=False)
            row(f'{controller}: one process per node, recorder off', r['us_per_sample'],
                f'cpu {r["cpu_us_per_sample"]:.0f} us (all processes)'
                if r['cpu_us_per_sample'] else '')
    if not args.skip_processes and not args.skip_realtime:
        res['processes_realtime'] = {}
        for rate in [float(r) for r in args.process_rates.split(',')]:
            seconds = max(args.process_seconds, args.process_samples / rate)
            r = res['processes_realtime'][f'{rate:.0f}Hz'] = bench_processes_realtime(
                rate, seconds)
            if 'error' in r:
                row(f'processes realtime {rate:.0f} Hz', None, r['error'])
                continue
            r['meets_bounds'] = meets_realtime(r)
            row(f'processes realtime {rate:.0f} Hz, impedance', None,
                f'misses {r["deadline_miss_percent"]:.1f} %, age median '
                f'{r["command_age_median"]:.0f} p99 {r["command_age_p99"]:.0f}, not published '
                f'{r["samples_not_published"]}/{r["samples_stepped"]}, cpu '
                f'{r["cpu_us_per_sample"]:.0f} us/sample, '
                f'{"meets" if r["meets_bounds"] else "fails"}')
        ok = [r['sample_rate'] for r in res['processes_realtime'].values()
              if r.get('meets_bounds')]
        res['processes_realtime_highest_rate'] = max(ok) if ok else None
        row('processes realtime: highest rate within bounds', None,
            f'{max(ok):.0f} Hz (misses <= 1 %, age p99 <= 2)' if ok else
            'none of the rates tried (misses <= 1 %, age p99 <= 2)')
    if not args.skip_realtime:
        res['workstation'] = {}
        # (case, rate, SCHED_FIFO priority, CPU wake-up latency [us], -1: idle states as they
        # are); the latency held at 0 at the first rate only
        rates = [float(r) for r in args.rates.split(',')]
        runs = [(case, rate, prio, latency)
                for latency in (-1, 0)
                for prio in sorted({0, args.realtime_priority})
                for case in ('open_loop_two_springs', 'model_based_mbk')
                for rate in (rates if latency < 0 else rates[:1])]
        results: dict = {run: [] for run in runs}
        for _ in range(max(1, args.repeats)):  # interleaved
            for run in runs:
                results[run].append(bench_workstation(run[0], run[1], args.realtime_seconds,
                                                      run[2], run[3]))
        for run in runs:
            case, rate, prio, latency = run
            key = (f'{case}@{rate:.0f}Hz' + (f', SCHED_FIFO {prio}' if prio else '')
                   + (f', CPU latency {latency} us' if latency >= 0 else ''))
            r = res['workstation'][key] = median_run(results[run], 'deadline_miss_percent')
            if 'error' in r:
                row(f'workstation realtime {key}', None, r['error'])
                continue
            row(f'workstation realtime {key}', None,
                f'misses {r["deadline_miss_percent"]:.1f} %'
                f'{spread(r, "deadline_miss_percent", "{:.1f}")}, age median '
                f'{r["command_age_median"]:.0f} p99 {r["command_age_p99"]:.0f}, published '
                f'{r["samples_published"]}/{r["samples_stepped"]}, late '
                f'{r["late_commands"]}, lateness p99 {r["lateness_us_p99"]:.0f} max '
                f'{r["lateness_us_max"]:.0f} us, zero acked {r["zero_torque_acknowledged"]}'
                + ('' if not prio else f'; {r["scheduling"]}')
                + ('' if latency < 0 else f'; {r["cpu_latency"]}')
                + (f'; {len(r["failed_runs"])} run(s) failed' if 'failed_runs' in r else ''))
    res['machine']['load_average_end'] = os.getloadavg()
    res['table'] = rows
    Path(args.out).write_text(json.dumps(res, indent=2, default=float) + '\n')
    print(f'load average {res["machine"]["load_average_start"][0]:.2f} -> '
          f'{res["machine"]["load_average_end"][0]:.2f}; written {args.out}')
    return 0


if __name__ == '__main__':
    t0 = time.monotonic()
    code = main()
    print(f'bench_speed: {time.monotonic() - t0:.0f} s')
    sys.exit(code)
