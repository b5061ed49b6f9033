"""torque_guard node in one process: each fault gives the safe output within one sample."""

import math
import signal
import sys
import threading
from pathlib import Path

import pytest
from haptic_msgs.msg import GuardStatus
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from haptic_common.ros_util import load_params_file, ns_to_stamp, stamp_to_ns
from haptic_common.testing import NodeHarness, RosProcess
from haptic_device_sim.arm import urdf_torque_limits
from hil_bridge.torque_guard_node import TorqueGuardNode

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'torque_guard.yaml'
MS = 1_000_000
JOINTS = ['joint1', 'joint2']
TIMEOUT = 4


class Harness(NodeHarness):
    """Plays the device (/joint_states, one per sample) and the controller (/torque_cmd)."""

    def setup(self, overrides=()):
        params = load_params_file(CONFIG, 'torque_guard') + [
            Parameter('watchdog_timeout_samples', value=TIMEOUT)] + list(overrides)
        self.node = self.add(TorqueGuardNode, parameter_overrides=params)
        self.js = self.publisher(JointState, '/joint_states')
        self.cmd = self.publisher(JointState, '/torque_cmd')
        self.out = self.record(JointState, '/device/torque_cmd')
        self.status = self.record(GuardStatus, '/torque_guard/status')
        self.wait_for_matched(self.js, self.cmd, self.node._pub, self.node._status_pub)

    def sample(self, k, effort=None, names=JOINTS, expect=1):
        """Device publishes sample k; the controller answers with effort (None = silent)."""
        n = len(self.out)
        js = JointState(name=JOINTS, position=[0.0, 0.0], velocity=[0.0, 0.0], effort=[0.0, 0.0])
        js.header.stamp = ns_to_stamp(k * MS)
        self.js.publish(js)
        if effort is not None:
            self.spin_for(0.002)
            cmd = JointState(name=list(names), effort=list(effort))
            cmd.header.stamp = js.header.stamp
            self.cmd.publish(cmd)
        if expect:
            self.spin_until(
                lambda: len(self.out) >= n + expect and len(self.status) >= len(self.out))
        else:
            self.spin_for(0.03)
        return self.out[n:]


@pytest.fixture
def h():
    with Harness() as harness:
        yield harness


def _effort(msg):
    return list(msg.effort)


def test_startup_zero_then_forward_with_stamp(h):
    assert h.sample(0, expect=0) == []  # first sample: the controller's command is awaited
    for k in range(1, 3):
        (out,) = h.sample(k)
        assert _effort(out) == [0.0, 0.0] and stamp_to_ns(out.header.stamp) == k * MS
        assert h.status[-1].intervention == 'startup'
    assert h.status[-1].count_startup == 2
    # a valid command on sample 3: the tick of 3 is still 'startup' (sent first), then the command
    outs = h.sample(3, [5.0, -1.0], expect=2)
    assert [o.effort.tolist() for o in outs] == [[0.0, 0.0], [5.0, -1.0]]
    assert all(stamp_to_ns(o.header.stamp) == 3 * MS for o in outs)
    (out,) = h.sample(4, [6.0, -1.0])
    assert _effort(out) == [6.0, -1.0] and h.status[-1].intervention == 'none'
    assert list(out.name) == JOINTS


@pytest.mark.parametrize(
    ('effort', 'names', 'kind', 'counter'),
    [
        ([math.nan, 1.0], JOINTS, 'nan', 'count_nan'),
        ([1.0, math.inf], JOINTS, 'inf', 'count_inf'),
        ([1.0, 1.0], ['joint1', 'wrist'], 'names', 'count_names'),
        ([1.0], ['joint1'], 'length', 'count_length'),
        ([100.0, -20.0], JOINTS, 'clip', 'count_clip'),
    ],
)
def test_each_command_fault_within_the_sample(h, effort, names, kind, counter):
    h.sample(0, expect=0)
    h.sample(1, [1.0, 1.0], expect=2)
    h.sample(2, [1.0, 1.0])
    before = getattr(h.status[-1], counter)
    (out,) = h.sample(3, effort, names)
    assert stamp_to_ns(out.header.stamp) == 3 * MS
    st = h.status[-1]
    assert st.intervention == kind
    assert getattr(st, counter) == before + 1
    if kind == 'clip':
        lim = urdf_torque_limits()  # the node's default limits
        assert _effort(out) == [lim[0], -lim[1]]
        assert list(st.torque_requested) == [100.0, -20.0]
        assert list(st.torque_sent) == [lim[0], -lim[1]]
    else:
        assert _effort(out) == [0.0, 0.0]


def test_silence_zero_after_watchdog_timeout(h):
    h.sample(0, expect=0)
    h.sample(1, [2.0, 1.0], expect=2)
    # samples 2 .. 1 + TIMEOUT: 1 .. TIMEOUT samples without a valid command, nothing sent
    for k in range(2, 2 + TIMEOUT):
        assert h.sample(k, expect=0) == []
    # sample 2 + TIMEOUT: more than TIMEOUT samples without a valid command -> zero, its stamp
    (out,) = h.sample(2 + TIMEOUT)
    assert _effort(out) == [0.0, 0.0]
    assert stamp_to_ns(out.header.stamp) == (2 + TIMEOUT) * MS
    assert h.status[-1].intervention == 'stale'
    assert h.status[-1].count_stale == 1
    assert h.status[-1].samples_since_valid == TIMEOUT + 1
    (out,) = h.sample(3 + TIMEOUT)
    assert _effort(out) == [0.0, 0.0] and h.status[-1].count_stale == 2
    # valid commands return: forwarded again (after the stale zero of that sample's tick)
    outs = h.sample(4 + TIMEOUT, [3.0, 1.0], expect=2)
    assert _effort(outs[-1]) == [3.0, 1.0]
    assert h.sample(5 + TIMEOUT, [3.0, 1.0]) and _effort(h.out[-1]) == [3.0, 1.0]


def test_emergency_stop_service(h):
    h.sample(0, expect=0)
    h.sample(1, [2.0, 1.0], expect=2)
    h.sample(2, [2.0, 1.0])
    assert h.call(SetBool, '/torque_guard/enable', SetBool.Request(data=False)).success
    (out,) = h.sample(3, [2.0, 1.0])
    assert _effort(out) == [0.0, 0.0] and h.status[-1].intervention == 'disabled'
    assert h.status[-1].count_disabled == 1 and not h.status[-1].enabled
    h.call(SetBool, '/torque_guard/enable', SetBool.Request(data=True))
    (out,) = h.sample(4, [2.0, 1.0])
    assert _effort(out) == [2.0, 1.0]


def test_limits_are_read_only(h):
    result = h.node.set_parameters([Parameter('torque_limits', value=[200.0, 50.0])])[0]
    assert not result.successful
    assert h.node.guard.torque_limits == (88.2, 9.8)
    assert not h.node.set_parameters(
        [Parameter('watchdog_timeout_samples', value=0)])[0].successful


def test_shutdown_hook_sends_acknowledged_zero(h):
    h.sample(0, expect=0)
    h.sample(1, [2.0, 1.0], expect=2)
    n = len(h.out)
    assert h.node.send_shutdown_zero()
    h.spin_until(lambda: len(h.out) > n)
    assert _effort(h.out[-1]) == [0.0, 0.0]
    assert stamp_to_ns(h.out[-1].header.stamp) == MS
    h.spin_until(lambda: h.status[-1].intervention == 'shutdown')
    assert h.status[-1].count_shutdown == 1


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_process_sends_zero_on_signal(h, sig):
    """The executable: a last zero-torque command leaves before the process exits."""
    code = 'from hil_bridge.torque_guard_node import main; main()'
    with RosProcess([sys.executable, '-c', code], ros_args=[
            '-r', '__node:=guard_proc', '-p', f'watchdog_timeout_samples:={TIMEOUT}']) as proc:
        # both guards matched both ways: the process's outputs reach this harness too
        h.spin_until(lambda: h.cmd.get_subscription_count() >= 2
                     and h.js.get_subscription_count() >= 2
                     and h.out.subscription.get_publisher_count() >= 2
                     and h.status.subscription.get_publisher_count() >= 2, timeout=30.0)
        # drive it with a running controller until both guards answer the same sample: matching
        # seen from this side does not yet mean the process's writers have matched this reader
        for k in range(500):
            h.sample(k, [4.0, 1.0], expect=0)
            stamps = [stamp_to_ns(m.header.stamp) for m in h.status]
            if stamps.count(k * MS) >= 2:
                break
        else:
            raise AssertionError('the guard process never answered a sample')
        assert any(_effort(m) == [4.0, 1.0] for m in h.out)
        n = len(h.out)
        # keep this side spinning while the process shuts down, as a running graph would
        codes = []
        stopper = threading.Thread(target=lambda: codes.append(proc.stop(sig, timeout=20.0)))
        stopper.start()
        h.spin_until(lambda: not stopper.is_alive(), timeout=30.0)
        stopper.join()
        assert codes == [0], proc.output
        assert 'not acknowledged' not in proc.output, proc.output
    # acknowledged before the process went away: already here, to be taken from the queue
    h.spin_until(lambda: any(m.intervention == 'shutdown' for m in h.status))
    h.spin_until(lambda: any(_effort(m) == [0.0, 0.0] for m in h.out[n:]))
