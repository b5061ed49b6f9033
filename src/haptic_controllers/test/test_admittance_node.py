"""admittance_controller node in one process, driven by small test publishers."""

from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from haptic_msgs.msg import ControllerState, VirtualEnvState
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from haptic_common.ros_util import load_params_file, ns_to_stamp, stamp_to_ns
from haptic_common.testing import NodeHarness
from haptic_controllers.admittance_node import AdmittanceNode
from haptic_device_sim.arm import ArmModel

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'admittance.yaml'
MS = 1_000_000
Q = [0.3, 1.2]


class Harness(NodeHarness):
    """Plays the device, the force sensor and the VE; records /torque_cmd and ~/state."""

    def setup(self, overrides=()):
        params = load_params_file(CONFIG, 'admittance_controller') + list(overrides)
        self.node = self.add(AdmittanceNode, parameter_overrides=params)
        self.js = self.publisher(JointState, '/joint_states')
        self.fs = self.publisher(WrenchStamped, '/force_sensor/wrench')
        self.vs = self.publisher(VirtualEnvState, '/virtual_env/state')
        self.torque = self.record(JointState, '/torque_cmd')
        self.state = self.record(ControllerState, '/admittance_controller/state')
        self.wait_for_matched(self.js, self.fs, self.vs, self.node.pub_torque, self.node.pub_state)

    def send_joints(self, stamp_ns, q=Q, dq=(0.0, 0.0)):
        m = JointState()
        m.header.stamp = ns_to_stamp(stamp_ns)
        m.name = ['joint1', 'joint2']
        m.position, m.velocity, m.effort = list(q), list(dq), [0.0, 0.0]
        self.js.publish(m)

    def send_wrench(self, stamp_ns, fx, fy):
        m = WrenchStamped()
        m.header.stamp = ns_to_stamp(stamp_ns)
        m.header.frame_id = 'base_link'
        m.wrench.force.x, m.wrench.force.y = float(fx), float(fy)
        self.fs.publish(m)

    def send_ve(self, stamp_ns, x, v):
        m = VirtualEnvState()
        m.header.stamp = ns_to_stamp(stamp_ns)
        m.position.x, m.position.y = float(x[0]), float(x[1])
        m.velocity.x, m.velocity.y = float(v[0]), float(v[1])
        self.vs.publish(m)

    def step(self, k, fx=0.0, fy=0.0, ve=None):
        n = len(self.torque)
        self.send_joints(k * MS)
        self.send_wrench(k * MS, fx, fy)
        if ve is not None:
            self.send_ve(k * MS, *ve)
        self.spin_until(lambda: len(self.torque) > n and len(self.state) > n)
        return self.torque[-1], self.state[-1]


@pytest.fixture
def harness():
    with Harness() as h:
        yield h


def test_output_has_the_input_stamp_and_the_state(harness):
    torque, state = harness.step(1)
    assert stamp_to_ns(torque.header.stamp) == MS
    assert stamp_to_ns(state.header.stamp) == MS
    assert list(torque.name) == ['joint1', 'joint2']
    assert state.variant == 'admittance'
    assert state.loop_latency >= 0.0
    assert len(state.terms) == len(state.term_names) * 2
    # Table 1 baseline gains: eq 8 fails (k_i > 0, b_r > 0).
    conds = dict(zip(state.condition_names, state.condition_holds, strict=True))
    assert conds['x.m_v_positive'] and conds['y.m_v_positive']
    assert not conds['x.eq8_c_m2']


def test_waits_for_both_inputs_of_one_stamp(harness):
    harness.send_joints(5 * MS)
    harness.send_wrench(6 * MS, 0.0, 0.0)
    harness.spin_for(0.2)
    assert harness.torque == []
    harness.send_wrench(5 * MS, 0.0, 0.0)
    harness.spin_until(lambda: len(harness.torque) == 1)
    assert stamp_to_ns(harness.torque[0].header.stamp) == 5 * MS


def test_hand_force_is_the_negative_of_the_sensor_wrench(harness):
    # The sensor wrench is the force on the hand: -5 N in x means the hand pushes +5 N in x.
    # The admittance then moves the tool along +x: the commanded Cartesian force is along +x.
    harness.step(1)
    _, state = harness.step(2, fx=-5.0)
    assert state.force_command.x > 0.0
    assert abs(state.force_command.y) < 0.2 * state.force_command.x
    # Proportional term: J^T k_p (v_ref - v), v_ref = T F / m_v after one sample (eq 4, 6).
    arm = ArmModel()
    expected = arm.jacobian(np.array(Q)).T @ (100.0 * np.array([5.0 * 1e-3 / 2.0, 0.0]))
    np.testing.assert_allclose(state.terms[0:2], expected, rtol=1e-6)


@pytest.mark.parametrize(
    ('name', 'value', 'reason'),
    [
        ('m_v', [0.0, 2.0], 'm_v must be > 0'),
        ('k_p', -1.0, 'k_p must be'),
        ('b_v', [1.0], '2 elements'),
        ('cutoff_hz', 600.0, None),
        ('virtual_dynamics_source', 'elsewhere', 'virtual_dynamics_source must be one of'),
    ],
)
def test_invalid_changes_are_refused_with_a_reason(harness, name, value, reason):
    if name == 'cutoff_hz':
        harness.node.set_parameters([Parameter('filter_order', value=2)])
        reason = 'Nyquist'
    result = harness.node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful
    assert reason in result.reason
    assert harness.node.get_parameter(name).value != value


def test_read_only_torque_limits(harness):
    result = harness.node.set_parameters([Parameter('torque_limits', value=[1.0, 1.0])])[0]
    assert not result.successful


def test_change_breaking_passivity_is_accepted_and_reported(harness):
    harness.step(1)
    # k_i = 0 and a large m_v: eq 7 and eq 8 hold on both axes.
    ok = harness.node.set_parameters(
        [Parameter('k_i', value=0.0), Parameter('m_v', value=[30.0, 30.0])])
    assert all(r.successful for r in ok)
    _, state = harness.step(2)
    conds = dict(zip(state.condition_names, state.condition_holds, strict=True))
    assert conds['x.eq7_c_m1'] and conds['y.eq7_c_m1'] and conds['x.eq8_c_m2']
    # A small virtual inertia breaks eq 7: accepted, and the state says which condition fails.
    result = harness.node.set_parameters([Parameter('m_v', value=[0.2, 0.2])])[0]
    assert result.successful
    _, state = harness.step(3)
    conds = dict(zip(state.condition_names, state.condition_holds, strict=True))
    assert not conds['x.eq7_c_m1'] and not conds['y.eq7_c_m1']


def test_virtual_env_source_uses_the_virtual_object_velocity():
    with Harness([Parameter('virtual_dynamics_source', value='virtual_env')]) as h:
        arm = ArmModel()
        x = arm.forward_kinematics(np.array(Q))
        h.send_joints(1 * MS)
        h.send_wrench(1 * MS, 0.0, 0.0)
        h.spin_for(0.2)
        assert h.torque == []  # waits for /virtual_env/state of the same stamp
        h.send_ve(1 * MS, x, (0.0, 0.0))
        h.spin_until(lambda: len(h.torque) == 1)
        _, state = h.step(2, ve=(x, (0.01, 0.0)))
        # No hand force, but the virtual object moves at +0.01 m/s: the command pushes along +x.
        expected = arm.jacobian(np.array(Q)).T @ np.array([100.0 * 0.01, 0.0])
        np.testing.assert_allclose(state.terms[0:2], expected, rtol=1e-6)


def test_discrete_instability_is_reported(harness):
    # Fig. 8's feed-forward with a 2 kg post-sensor mass: the sampled loop is unstable
    # (m_ps (G_f + mu_ff / m_v) = 20 kg > m_r + m_ps); accepted, reported per axis.
    _, state = harness.step(1)
    conds = dict(zip(state.condition_names, state.condition_holds, strict=True))
    assert conds['x.discrete_stable'] and conds['y.discrete_stable']
    result = harness.node.set_parameters([
        Parameter('G_f', value=5.0), Parameter('mu_ff', value=[10.0, 10.0]),
        Parameter('beta_ff', value=[2.0, 2.0]), Parameter('model.m_ps', value=[2.0, 2.0])])
    assert all(r.successful for r in result)
    _, state = harness.step(2)
    conds = dict(zip(state.condition_names, state.condition_holds, strict=True))
    assert not conds['x.discrete_stable'] and not conds['y.discrete_stable']


def test_damping_that_overflows_the_exact_model_is_refused_not_raised(harness):
    # Found by the node fuzz test: b_v = 6.8e41 overflowed the closed loop's exact polynomial
    # while the conditions were evaluated; it is now refused with what is allowed (b_v T / m_v
    # <= 1e30), without raising or stopping the loop.
    result = harness.node.set_parameters([Parameter('b_v', value=[0.0, 6.8e41])])[0]
    assert not result.successful and 'b_v <= [2e+33, 2e+33]' in result.reason  # m_v = 2 kg
    torque, state = harness.step(1)
    assert np.all(np.isfinite(state.terms))
