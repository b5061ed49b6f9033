"""The haptic_device node in one process: lockstep, determinism, faults, realtime, parameters."""

from pathlib import Path

import numpy as np
import pytest
import rclpy
from haptic_msgs.msg import AnalogReading, DeviceGroundTruth, LoopTiming
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from haptic_common.lockstep import LockstepDevice, LockstepGraph, LockstepHold
from haptic_common.ros_util import load_params_file, stamp_to_ns
from haptic_common.testing import private_context
from haptic_device_sim.arm import urdf_torque_limits
from haptic_device_sim.device import DeviceSimulator
from haptic_device_sim.device_node import DeviceNode
from haptic_device_sim.errors import DeviceSimError

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'device.yaml'
TAU = (1.0, 0.1)


@pytest.fixture
def ctx():
    with private_context() as context:
        yield context


def params(**extra):
    out = load_params_file(CONFIG, 'haptic_device')
    out += [Parameter(k.replace('__', '.'), value=v) for k, v in extra.items()]
    return out


class Responder(Node):
    """Answers every /joint_states with the commands ``make(msg)`` returns (same stamp)."""

    def __init__(self, make, **kwargs):
        super().__init__('responder', **kwargs)
        self.make = make
        self.pub = self.create_publisher(JointState, 'device/torque_cmd', 10)
        self.create_subscription(JointState, 'joint_states', self.on_state, 10)

    def on_state(self, msg):
        for cmd in self.make(msg):
            self.pub.publish(cmd)


def command(stamp, effort=TAU, names=('joint1', 'joint2')):
    cmd = JointState()
    cmd.header.stamp.sec, cmd.header.stamp.nanosec = stamp.sec, stamp.nanosec
    cmd.name = list(names)
    cmd.effort = [float(e) for e in effort]
    return cmd


def echo(msg):
    return [command(msg.header.stamp)]


def run_graph(ctx, n, make=echo, topics=(), **extra):
    device = DeviceNode(context=ctx, parameter_overrides=params(**extra))
    nodes = [device] + ([Responder(make, context=ctx)] if make is not None else [])
    try:
        with LockstepGraph(nodes, context=ctx) as graph:
            records = {t: graph.probe(t, ty) for t, ty in topics}
            graph.wait_for_matched(10.0)
            graph.run(n, timeout=60.0)
            return device, records, device.sim.config
    finally:
        for node in nodes:
            node.destroy_node()


TOPICS = (
    ('/joint_states', JointState),
    ('/force_sensor/raw', AnalogReading),
    ('/device/ground_truth', DeviceGroundTruth),
    ('/device/timing', LoopTiming),
    ('/clock', Clock),
)


def test_lockstep_constant_torque_equals_core_bit_for_bit(ctx):
    n = 400
    device, rec, config = run_graph(ctx, n, topics=TOPICS)
    js, raw, truth = rec['/joint_states'], rec['/force_sensor/raw'], rec['/device/ground_truth']
    assert len(js) == len(raw) == len(truth) == len(rec['/clock']) == n
    stamps = [s for s, _ in js]
    assert stamps == [k * 1_000_000 for k in range(1, n + 1)]  # t_1 = 1 / sample_rate
    assert [s for s, _ in rec['/clock']] == stamps
    sim = DeviceSimulator(config)
    s = sim.reset(t0=1e-3)
    for k in range(n):
        if k:
            s = sim.update(np.array(TAU), 1e-3)
        m = js[k][1]
        assert list(m.position) == s.position.tolist()
        assert list(m.velocity) == s.velocity.tolist()
        assert list(m.effort) == s.effort.tolist()
        assert list(raw[k][1].voltage) == s.volts.tolist()
        assert list(raw[k][1].counts) == s.counts.tolist()
        assert list(truth[k][1].position) == s.true_position.tolist()
        assert truth[k][1].interaction_force.x == s.interaction_force[0]
    timing = rec['/device/timing']
    assert timing[-1][1].sample == n and timing[-1][1].missed_commands == 0
    assert timing[-1][1].command_age_samples == 0 and timing[0][1].command_age_samples == -1
    assert device.refused_commands == 0


def test_two_identical_runs_give_identical_messages(ctx):
    def digest(rec):
        out = []
        for topic, items in sorted(rec.items()):
            for stamp, m in items:
                fields = [getattr(m, f) for f in m.get_fields_and_field_types() if f != 'header']
                out.append((topic, stamp, repr(fields)))
        return out

    topics = TOPICS[:4]
    _, a, _ = run_graph(ctx, 200, topics=topics, operator__profile='sinusoid')
    _, b, _ = run_graph(ctx, 200, topics=topics, operator__profile='sinusoid')
    assert digest(a) == digest(b)
    assert len(digest(a)) == 4 * 200


def test_missing_command_is_a_counted_fault_and_the_loop_goes_on(ctx):
    device, rec, _ = run_graph(
        ctx, 4, make=None, topics=TOPICS[3:4] + TOPICS[:1], command_timeout=0.05
    )
    timing = [m for _, m in rec['/device/timing']]
    assert [m.sample for m in timing] == [1, 2, 3, 4]
    assert [m.missed_commands for m in timing] == [0, 1, 2, 3]
    assert device.missed_commands == 3
    assert all(list(m.effort) == [0.0, 0.0] for _, m in rec['/joint_states'])


def test_wrong_stamp_names_or_length_are_refused_and_counted(ctx):
    def bad_then_good(msg):
        t = msg.header.stamp
        later = command(t)
        later.header.stamp.nanosec += 1
        return [
            later,                                   # a stamp the device did not ask for
            command(t, names=('joint1', 'elbow')),   # wrong names
            command(t, effort=(1.0, 2.0, 3.0)),      # wrong length
            command(t, names=()),                    # no names
            command(t, effort=(5.0, 0.5)),           # the valid one
        ]

    device, rec, _ = run_graph(ctx, 5, make=bad_then_good, topics=TOPICS[:1])
    # 4 bad commands before the good one of samples 1-4; at the held sample 5 the device keeps
    # the commands of its stamp for the next run and refuses only the wrong stamp
    assert device.refused_commands == 4 * 4 + 1
    assert device.pending_command
    assert device.missed_commands == 0
    lsb = 2 * urdf_torque_limits()[0] / 4096
    assert rec['/joint_states'][-1][1].effort[0] == pytest.approx(5.0, abs=lsb)


def test_reordered_joint_names_are_mapped(ctx):
    def swapped(msg):
        return [command(msg.header.stamp, effort=(0.1, 1.0), names=('joint2', 'joint1'))]

    device, rec, _ = run_graph(ctx, 50, make=swapped, topics=TOPICS[:1])
    assert device.refused_commands == 0
    effort = rec['/joint_states'][-1][1].effort
    assert effort[0] == pytest.approx(1.0, abs=0.05) and effort[1] == pytest.approx(0.1, abs=0.01)


def test_start_service_and_parameters(ctx):
    device = DeviceNode(context=ctx, parameter_overrides=params())
    client_node = rclpy.create_node('client', context=ctx)
    try:
        with LockstepGraph([device, client_node], context=ctx) as graph:
            client = client_node.create_client(Trigger, '/haptic_device/start')
            assert client.wait_for_service(timeout_sec=5.0)
            for expected in (True, False):
                future = client.call_async(Trigger.Request())
                while not future.done():
                    graph.executor.spin_once(timeout_sec=0.05)
                assert future.result().success is expected
            assert device.started and device.k == 1

            def refused(name, value):
                result = device.set_parameters([Parameter(name, value=value)])[0]
                return not result.successful and result.reason

            assert refused('sample_rate', 20.0)
            assert refused('operator.m_h', -1.0)
            assert refused('friction.viscous', [0.1])
            assert refused('operator.profile', 'dance')
            assert device.set_parameters([Parameter('use_sim_time', value=False)])[0].successful
            ok = device.set_parameters([Parameter('operator.k_h', value=500.0)])[0]
            assert ok.successful and device.sim.hand.k_h == 500.0
            ok = device.set_parameters([Parameter('sample_rate', value=800.0)])[0]
            assert ok.successful and device._period_ns == 1_250_000
    finally:
        client_node.destroy_node()
        device.destroy_node()


def test_read_only_parameters(ctx):
    with pytest.raises(DeviceSimError, match='clock_mode'):
        DeviceNode(context=ctx, parameter_overrides=params(clock_mode='fast'))
    with pytest.raises(DeviceSimError, match='URDF'):
        DeviceNode(context=ctx, parameter_overrides=params(arm__link_lengths=[0.3, 0.2]))
    device = DeviceNode(context=ctx, parameter_overrides=params())
    try:
        for name, value in (('motor.torque_limits', [1.0, 1.0]), ('resolver.counts_per_rev',
                            [1, 1]), ('arm.link_lengths', [1.0, 1.0]), ('clock_mode', 'realtime')):
            assert not device.set_parameters([Parameter(name, value=value)])[0].successful
        assert list(device.get_parameter('motor.torque_limits').value) == [88.2, 9.8]
    finally:
        device.destroy_node()


def test_realtime_reports_deadline_misses_and_command_age(ctx):
    device = DeviceNode(
        context=ctx,
        parameter_overrides=params(clock_mode='realtime', autostart=False),
    )
    responder = Responder(echo, context=ctx)
    try:
        with LockstepGraph([device, responder], context=ctx) as graph:
            timing = graph.probe('/device/timing', LoopTiming)
            graph.wait_for_matched(10.0)
            graph.start()
            graph.spin_for(2.0)
        msgs = [m for _, m in timing]
        assert len(msgs) > 100
        # A catch-up publishes only its newest sample; the others are counted, so that every
        # stepped sample is either published or counted as not published.
        samples = [m.sample for m in msgs]
        assert samples[0] == 1 and samples == sorted(set(samples))
        for i, m in enumerate(msgs):
            assert m.samples_stepped == m.sample
            assert (i + 1) + m.samples_not_published == m.samples_stepped
            assert m.late_commands <= m.sample and m.command_timeouts == 0
        assert all(m.clock_mode == 'realtime' for m in msgs)
        misses = [m.deadline_misses for m in msgs]
        assert misses == sorted(misses)
        ages = [m.command_age_samples for m in msgs]
        first = next(i for i, age in enumerate(ages) if age >= 0)  # once a command arrived,
        ages = ages[first:]
        assert min(ages) >= 0  # the newest one is applied (its age grows until the next)
        stamps = [stamp_to_ns(m.header.stamp) for m in msgs]
        steps = np.diff(stamps)
        assert np.all(steps == 1_000_000 * np.diff(samples))
        late = np.array([m.lateness for m in msgs])
        print(
            f'\nrealtime 1 kHz: {len(msgs)} samples in 2 s wall, deadline misses '
            f'{msgs[-1].deadline_misses}, lateness median {np.median(late) * 1e3:.3f} ms, '
            f'p99 {np.percentile(late, 99) * 1e3:.3f} ms, command age max {max(ages)} samples'
        )
    finally:
        responder.destroy_node()
        device.destroy_node()


def test_a_run_cut_into_pieces_equals_one_run(ctx):
    def run(pieces):
        device = DeviceNode(context=ctx, parameter_overrides=params(operator__profile='sinusoid'))
        responder = Responder(echo, context=ctx)
        try:
            with LockstepGraph([device, responder], context=ctx) as graph:
                js = graph.probe('/joint_states', JointState)
                graph.wait_for_matched(10.0)
                for n in pieces:
                    graph.run(n)
                return [(s, list(m.position), list(m.velocity)) for s, m in js]
        finally:
            responder.destroy_node()
            device.destroy_node()

    whole = run([150])
    assert len(whole) == 150
    assert run([1, 49, 100]) == whole


def test_operator_topics_follow_target_and_extra_force(ctx):
    from geometry_msgs.msg import PointStamped, WrenchStamped

    device = DeviceNode(
        context=ctx,
        parameter_overrides=params(operator__profile='follow', force_sensor__noise_std_v=0.0),
    )
    responder = Responder(lambda m: [command(m.header.stamp, effort=(0.0, 0.0))], context=ctx)
    driver = rclpy.create_node('operator_driver', context=ctx)
    target_pub = driver.create_publisher(PointStamped, 'operator/target', 10)
    wrench_pub = driver.create_publisher(WrenchStamped, 'operator/wrench', 10)
    try:
        with LockstepGraph([device, responder, driver], context=ctx) as graph:
            truth = graph.probe('/device/ground_truth', DeviceGroundTruth)
            graph.wait_for_matched(10.0)
            graph.run(1)
            start = truth[-1][1].tool_position
            target = PointStamped()
            target.point.x, target.point.y = start.x + 0.01, start.y
            target_pub.publish(target)
            graph.spin_for(0.05)
            graph.run(1500)
            gt = truth[-1][1]
            assert gt.hand_target.x == pytest.approx(start.x + 0.01)
            assert gt.tool_position.x - start.x > 0.002  # the hand pulled the tool along +x
            device.set_parameters([Parameter('operator.grip', value=False)])
            wrench = WrenchStamped()
            wrench.wrench.force.x = 4.0
            wrench_pub.publish(wrench)
            graph.spin_for(0.05)
            graph.run(2)
            assert truth[-1][1].interaction_force.x == pytest.approx(-4.0)
            assert not truth[-1][1].grip
    finally:
        driver.destroy_node()
        responder.destroy_node()
        device.destroy_node()


@pytest.mark.parametrize('rate', [800.0, 200.0])
def test_stamps_at_other_thesis_rates(ctx, rate):
    _, rec, _ = run_graph(ctx, 10, topics=TOPICS[:1], sample_rate=rate)
    period = round(1e9 / rate)
    assert [s for s, _ in rec['/joint_states']] == [k * period for k in range(1, 11)]


def test_realtime_zeroes_the_motors_when_the_newest_command_is_too_old(ctx):
    """Realtime staleness check: once the controller falls silent, every sample after
    ``command_timeout`` is stepped with zero torque and counted in ``command_timeouts``."""
    answered = []

    def first_samples(msg):
        if len(answered) >= 50:
            return []
        answered.append(msg)
        return [command(msg.header.stamp)]

    device = DeviceNode(context=ctx, parameter_overrides=params(
        clock_mode='realtime', autostart=False, command_timeout=0.02))
    responder = Responder(first_samples, context=ctx)
    try:
        with LockstepGraph([device, responder], context=ctx) as graph:
            timing = graph.probe('/device/timing', LoopTiming)
            states = graph.probe('/joint_states', JointState)
            graph.wait_for_matched(10.0)
            graph.start()
            graph.spin_for(0.6)
        last = timing[-1][1]
        assert len(answered) == 50
        # the step from sample k to k + 1 zeroes the motors when k - k_cmd > 20 (20 ms at 1 kHz):
        # samples k_cmd + 22 ... are timeouts, none before
        newest = max(stamp_to_ns(m.header.stamp) for m in answered)
        first = timing[0][1]
        assert first.sample == 1  # the first sample is always published
        k_newest = 1 + (newest - stamp_to_ns(first.header.stamp)) // 1_000_000
        assert last.command_timeouts == last.sample - k_newest - 21
        assert last.command_timeouts > 100
        # the motors were zeroed: the applied torque of the last sample is zero
        assert list(states[-1][1].effort) == pytest.approx([0.0, 0.0], abs=1e-9)
    finally:
        responder.destroy_node()
        device.destroy_node()


def test_the_device_node_is_a_lockstep_device(ctx):
    # LockstepGraph finds the device of a graph by the protocol; the simulator's node provides it.
    device = DeviceNode(context=ctx, parameter_overrides=params())
    try:
        assert isinstance(device, LockstepDevice) and isinstance(device, LockstepHold)
        with LockstepGraph([device], context=ctx) as graph:
            assert graph.device is device
    finally:
        device.destroy_node()


def test_a_sequence_of_changes_never_ends_the_node_in_its_sample_callback(ctx):
    # docs/faults.md, gap 12: the node fuzzing met a state that had become non-finite through
    # earlier accepted changes (then the A/D conversion raised in the sample callback, which ends
    # the node); the shrunk case's last change, command_delay_steps = 12, was innocent. The
    # change that drove it, a viscous friction of 8.5e14 Nm s/rad, is refused with what the
    # integration takes; a hand too stiff for its damping too; a lower rate with either as well.
    device = DeviceNode(context=ctx, parameter_overrides=params(initial_velocity=[0.1, -0.2]))
    try:
        device.start()

        def sample():
            cmd = JointState(name=['joint1', 'joint2'], effort=[0.1, 0.01])
            cmd.header.stamp.sec, cmd.header.stamp.nanosec = divmod(device.stamp_ns, 10**9)
            k = device.k
            device._on_command(cmd)
            assert device.k == k + 1
            s = device.sim.sample
            assert np.isfinite(s.position).all() and np.isfinite(s.volts).all()

        def change(name, value):
            result = device.set_parameters([Parameter(name, value=value)])[0]
            sample()
            return result

        sample()
        refused = change('friction.viscous', [8.5e14, 8.5e14])
        assert not refused.successful and 'substeps' in refused.reason
        assert 'at most' in refused.reason
        assert device.sim.config.viscous_friction == (0.05, 0.005)
        refused = change('operator.k_h', 1e6)
        assert not refused.successful and 'operator.k_h' in refused.reason
        assert change('friction.viscous', [0.05, 25.0]).successful
        refused = change('sample_rate', 50.0)
        assert not refused.successful and 'friction.viscous' in refused.reason
        assert change('substeps', 30).successful and change('sample_rate', 50.0).successful
        assert change('command_delay_steps', 12).successful
        # A divergence anyway (a value forced past the checks) restarts the arm, counted.
        device.sim.set_params(viscous_friction=(8.5e14, 8.5e14))
        sample()
        sample()
        assert device.sim.restarts >= 1
    finally:
        device.destroy_node()


def test_parameters_the_integration_cannot_take_fail_at_start(ctx):
    with pytest.raises(DeviceSimError, match='operator.b_h'):
        DeviceNode(context=ctx, parameter_overrides=params(operator__b_h=9000.0))
