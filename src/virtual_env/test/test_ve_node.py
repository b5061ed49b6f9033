"""virtual_env node in one process: driven by test publishers, and with the device in lockstep."""

from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from haptic_msgs.msg import VirtualEnvState
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from haptic_common.ros_util import load_params_file, ns_to_stamp, stamp_to_ns
from haptic_common.testing import NodeHarness
from haptic_device_sim.arm import ArmModel
from virtual_env.models import zoh_second_order
from virtual_env.ve_node import VirtualEnvNode

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 've.yaml'
MS = 1_000_000
ARM = ArmModel()
X0 = (0.30, 0.10)


def _xy(v):
    return np.array([v.x, v.y])


class Harness(NodeHarness):
    """Plays the device and the force sensor; records the VE's wrench and state."""

    def setup(self, overrides=()):
        params = load_params_file(CONFIG, 'virtual_env') + list(overrides)
        self.node = self.add(VirtualEnvNode, parameter_overrides=params)
        self.js = self.publisher(JointState, '/joint_states')
        self.fs = self.publisher(WrenchStamped, '/force_sensor/wrench')
        self.wrench = self.record(WrenchStamped, '/virtual_env/wrench')
        self.state = self.record(VirtualEnvState, '/virtual_env/state')
        self.wait_for_matched(self.js, self.fs, self.node.pub_wrench, self.node.pub_state)

    def publish(self, k, x, v=(0.0, 0.0), sensor=None):
        """Sample k (stamp k ms) with the tool at ``x`` [m] moving at ``v`` [m/s]."""
        q = ARM.inverse_kinematics(np.array(x))
        dq = np.linalg.solve(ARM.jacobian(q), np.array(v))
        stamp = ns_to_stamp(k * MS)
        js = JointState(name=['joint1', 'joint2'], position=q.tolist(), velocity=dq.tolist())
        js.header.stamp = stamp
        n_w, n_s = len(self.wrench), len(self.state)
        self.js.publish(js)
        if sensor is not None:
            w = WrenchStamped()
            w.header.stamp = stamp
            w.header.frame_id = 'base_link'
            w.wrench.force.x, w.wrench.force.y = float(sensor[0]), float(sensor[1])
            self.fs.publish(w)
        self.spin_until(lambda: len(self.wrench) > n_w
                        and (sensor is None or len(self.state) > n_s))

    def set(self, **values):
        return self.node.set_parameters([Parameter(k, value=v) for k, v in values.items()])[0]


@pytest.fixture
def harness():
    with Harness([Parameter('x0', value=list(X0))]) as h:
        yield h


def test_impedance_wrench_has_the_input_stamp_and_the_mbk_force(harness):
    """/virtual_env/wrench from /joint_states alone: F = K (x0 - x) - B x_d (eq 3.10, ve.yaml).

    ve.yaml: M = 2 kg, B = 40 N s/m, K = 200 N/m; x0 = (0.30, 0.10) m. By hand:
    x = (0.31, 0.08), v = 0: F = 200 * (-0.01, 0.02) = (-2, 4) N;
    x = (0.29, 0.12), v = (0.05, -0.1): F = 200 * (0.01, -0.02) - 40 * (0.05, -0.1) = (0, 0) N.
    """
    harness.publish(1, (0.31, 0.08))
    harness.publish(2, (0.29, 0.12), v=(0.05, -0.1))
    assert [stamp_to_ns(w.header.stamp) for w in harness.wrench] == [1 * MS, 2 * MS]
    assert all(w.header.frame_id == 'base_link' for w in harness.wrench)
    np.testing.assert_allclose(_xy(harness.wrench[0].wrench.force), [-2.0, 4.0], atol=1e-9)
    np.testing.assert_allclose(_xy(harness.wrench[1].wrench.force), [0.0, 0.0], atol=1e-9)
    assert harness.state == []   # no /force_sensor/wrench: no admittance output


def test_state_only_for_stamps_with_a_wrench_and_hand_force_sign(harness):
    """/virtual_env/state when both inputs of one stamp are there; F_hand = -sensor wrench.

    At x0 at rest with the sensor reading (1, -2) N (device pushes the hand with it), the hand
    pushes the tool with (-1, 2) N: x_dd_d = M^-1 (F_hand - B xd - K (x - x0)) = (-0.5, 1) m/s^2.
    """
    for k in range(1, 6):
        harness.publish(k, X0, sensor=(1.0, -2.0) if k in (2, 4) else None)
    assert [stamp_to_ns(s.header.stamp) for s in harness.state] == [2 * MS, 4 * MS]
    assert len(harness.wrench) == 5
    s = harness.state[0]
    assert s.model == 'mbk' and s.header.frame_id == 'base_link'
    np.testing.assert_allclose(_xy(s.desired_acceleration), [-0.5, 1.0], atol=1e-9)
    # the object starts at rest at the tool (x0) and is advanced one period with F_hand held:
    # exact ZOH, x = x0 + Gamma_x F_hand, v = Gamma_v F_hand
    gamma = zoh_second_order(2.0, 40.0, 200.0, 1e-3)[1]
    np.testing.assert_allclose(_xy(s.position), np.array(X0) + gamma[0] * np.array([-1.0, 2.0]),
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(_xy(s.velocity), gamma[1] * np.array([-1.0, 2.0]), atol=1e-15)
    # one sample of the object later, it has moved along F_hand
    dv = _xy(harness.state[1].velocity)
    assert dv[0] < 0.0 < dv[1]


def test_bad_parameters_are_refused_with_a_reason_and_the_old_value_kept(harness):
    cases = [
        ({'M': 0.0}, '> 0'),
        ({'M': [2.0, -1.0]}, '> 0'),
        ({'B': -3.0}, '>= 0'),
        ({'K': [1.0, 2.0, 3.0]}, 'list of 2'),
        ({'model': 'spring'}, 'one of mbk, two_spring, wall'),
        ({'x0': [0.3]}, 'list of 2'),
        ({'wall_normal': [0.0, 0.0]}, 'non-zero'),
        ({'spring_rest_length': -0.1}, '> 0'),
        ({'sample_rate': 20000.0}, ''),
        ({'wall_K': 'stiff'}, 'finite number'),
        ({'wall_position': [0.3, 0.0, 0.0]}, 'list of 2'),
    ]
    for values, allowed in cases:
        result = harness.set(**values)
        assert not result.successful, values
        assert allowed in result.reason and result.reason, (values, result.reason)
    assert harness.node.get_parameter('M').value == 2.0
    assert harness.node.get_parameter('model').value == 'mbk'
    assert harness.node.get_parameter('sample_rate').value == 1000.0
    harness.publish(1, (0.31, 0.08))
    np.testing.assert_allclose(_xy(harness.wrench[-1].wrench.force), [-2.0, 4.0], atol=1e-9)


def test_parameter_and_model_changes_take_effect_at_the_next_sample(harness):
    harness.publish(1, (0.31, 0.08))
    assert harness.set(K=[100, 300]).successful   # integers are accepted too
    harness.publish(2, (0.31, 0.08))
    np.testing.assert_allclose(_xy(harness.wrench[-1].wrench.force), [-1.0, 6.0], atol=1e-9)
    # wall at x = 0.305 m, free space at smaller x: the tool at x = 0.31 is 5 mm deep
    assert harness.set(model='wall', wall_position=[0.305, 0.0], wall_K=1000).successful
    harness.publish(3, (0.31, 0.08), sensor=(0.0, 0.0))
    np.testing.assert_allclose(_xy(harness.wrench[-1].wrench.force), [-5.0, 0.0], atol=1e-9)
    s = harness.state[-1]
    assert s.model == 'wall' and s.contact and s.penetration == pytest.approx(0.005)
    harness.publish(4, (0.29, 0.08), sensor=(0.0, 0.0))
    np.testing.assert_array_equal(_xy(harness.wrench[-1].wrench.force), [0.0, 0.0])
    assert not harness.state[-1].contact
    assert harness.set(model='two_spring', x0=[0.34, 0.08]).successful
    harness.publish(5, (0.29, 0.08), sensor=(0.0, 0.0))
    # test_models: displacement (-0.05, 0) from the start point gives (22.35691, 0) N
    np.testing.assert_allclose(_xy(harness.wrench[-1].wrench.force), [22.35691, 0.0], atol=1e-4)
    for s in harness.state:
        assert np.all(np.isfinite([s.position.x, s.velocity.x, s.desired_acceleration.x,
                                   s.kinetic_energy, s.potential_energy]))


def test_reset_service_restarts_the_object_at_the_tool(harness):
    for k in range(1, 4):
        harness.publish(k, X0, sensor=(1.0, -2.0))
    moved = harness.state[-1]
    assert moved.velocity.x < 0.0 < moved.velocity.y
    assert harness.call(Trigger, '/virtual_env/reset', Trigger.Request()).success
    harness.publish(4, (0.31, 0.08), sensor=(0.0, 0.0))
    s = harness.state[-1]
    # restarted at rest at the tool, e = x - x0 = (0.01, -0.02), then one free period:
    # x = x0 + Phi_xx e, v = Phi_vx e (exact ZOH of ve.yaml's M, B, K)
    phi = zoh_second_order(2.0, 40.0, 200.0, 1e-3)[0]
    e = np.array([0.01, -0.02])
    np.testing.assert_allclose(_xy(s.position), np.array(X0) + phi[0, 0] * e, atol=1e-15)
    np.testing.assert_allclose(_xy(s.velocity), phi[1, 0] * e, atol=1e-15)
    # x0 was given explicitly: it is kept, F = K (x0 - x) = (-2, 4) N
    np.testing.assert_allclose(_xy(s.force), [-2.0, 4.0], atol=1e-9)


def test_x0_defaults_to_the_first_tool_position():
    with Harness() as h:
        h.publish(1, (0.31, 0.08))
        h.publish(2, (0.32, 0.07))
        np.testing.assert_allclose(_xy(h.wrench[0].wrench.force), [0.0, 0.0], atol=1e-9)
        np.testing.assert_allclose(_xy(h.wrench[1].wrench.force), [-2.0, 2.0], atol=1e-9)


def test_bad_config_at_start_is_refused():
    with NodeHarness() as h, pytest.raises(ValueError, match='M = -2.0 refused'):
        h.add(VirtualEnvNode, parameter_overrides=[Parameter('M', value=-2.0)])
