"""impedance_controller node in one process, driven by small test publishers."""

from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from haptic_msgs.msg import ControllerState, Grip, VirtualEnvState
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from haptic_common.params import plain
from haptic_common.ros_util import load_params_file, ns_to_stamp, params_file_values, stamp_to_ns
from haptic_common.testing import NodeHarness
from haptic_controllers.impedance import ImpedanceController, ImpedanceInputs
from haptic_controllers.impedance_node import ImpedanceNode
from haptic_controllers.params import IMPEDANCE
from haptic_device_sim.arm import ArmModel

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'impedance.yaml'
MS = 1_000_000
Q = [0.3, 1.2]
DQ = [0.1, -0.2]


class Harness(NodeHarness):
    """Plays the device, the VE and the force sensor; records /torque_cmd and ~/state."""

    def setup(self, overrides=()):
        params = load_params_file(CONFIG, 'impedance_controller') + list(overrides)
        self.node = self.add(ImpedanceNode, parameter_overrides=params)
        self.js = self.publisher(JointState, '/joint_states')
        self.ve = self.publisher(WrenchStamped, '/virtual_env/wrench')
        self.fs = self.publisher(WrenchStamped, '/force_sensor/wrench')
        self.vs = self.publisher(VirtualEnvState, '/virtual_env/state')
        self.grip = self.publisher(Grip, '/grip')
        self.torque = self.record(JointState, '/torque_cmd')
        self.state = self.record(ControllerState, '/impedance_controller/state')
        self.wait_for_matched(self.js, self.ve, self.fs, self.vs, self.grip,
                              self.node.pub_torque, self.node.pub_state)

    def publish(self, k, ve=None, sensor=None, xdd=None, q=Q, dq=DQ):
        stamp = ns_to_stamp(k * MS)
        js = JointState(name=['joint1', 'joint2'], position=list(q), velocity=list(dq))
        js.header.stamp = stamp
        self.js.publish(js)
        for pub, f in ((self.ve, ve), (self.fs, sensor)):
            if f is not None:
                w = WrenchStamped()
                w.header.stamp = stamp
                w.header.frame_id = 'base_link'
                w.wrench.force.x, w.wrench.force.y = float(f[0]), float(f[1])
                pub.publish(w)
        if xdd is not None:
            s = VirtualEnvState()
            s.header.stamp = stamp
            s.desired_acceleration.x, s.desired_acceleration.y = float(xdd[0]), float(xdd[1])
            self.vs.publish(s)

    def sample(self, k, expect=True, **kw):
        n = len(self.torque)
        self.publish(k, **kw)
        if expect:
            self.spin_until(lambda: len(self.torque) > n and len(self.state) > n)
            return self.torque[n], self.state[n]
        self.spin_for(0.05)
        assert len(self.torque) == n
        return None, None

    def set_grip(self, k, grip):
        """The handle switch of sample ``k``; waits until the node has it."""
        msg = Grip(grip=grip)
        msg.header.stamp = ns_to_stamp(k * MS)
        self.grip.publish(msg)
        self.spin_until(lambda: self.node.core.grip == grip)

    def set(self, **values):
        return self.node.set_parameters_atomically(
            [Parameter(k, value=v) for k, v in values.items()])


@pytest.fixture
def h():
    with Harness() as harness:
        yield harness


@pytest.fixture(scope='module')
def arm():
    return ArmModel()


def test_open_loop_publishes_jt_fe_with_the_input_stamp(h, arm):
    f_e = np.array([2.0, -3.0])
    cmd, st = h.sample(7, ve=f_e)
    assert stamp_to_ns(cmd.header.stamp) == 7 * MS
    assert list(cmd.name) == ['joint1', 'joint2']
    np.testing.assert_allclose(cmd.effort, arm.jacobian(np.array(Q)).T @ f_e, atol=1e-12)
    assert st.variant == 'open_loop' and list(st.term_names) == ['environment']
    np.testing.assert_allclose(st.terms, cmd.effort)
    np.testing.assert_allclose(st.torque_sent, cmd.effort)
    assert stamp_to_ns(st.header.stamp) == 7 * MS
    assert 0.0 < st.loop_latency < 1.0
    assert st.saturation_predicted == [False, False]


def test_force_feedback_waits_for_the_sensor_of_the_same_stamp(h, arm):
    assert h.set(variant='force_feedback', K_F=2.0).successful
    f_e, f_m = np.array([1.0, 1.0]), np.array([0.5, 1.5])
    h.sample(1, ve=f_e, expect=False)  # applies the change; no sensor -> no output
    # Sensor of another stamp does not complete the set either.
    h.publish(2, ve=f_e)
    w = WrenchStamped()
    w.header.stamp = ns_to_stamp(3 * MS)
    h.fs.publish(w)
    h.spin_for(0.05)
    assert not h.torque
    cmd, st = h.sample(4, ve=f_e, sensor=f_m)
    assert stamp_to_ns(cmd.header.stamp) == 4 * MS
    jac = arm.jacobian(np.array(Q))
    np.testing.assert_allclose(cmd.effort, jac.T @ (f_e + 2.0 * (f_e - f_m)), atol=1e-12)
    assert list(st.term_names) == ['environment', 'force_feedback']
    np.testing.assert_allclose(st.terms[2:], jac.T @ (2.0 * (f_e - f_m)), atol=1e-12)


def test_variant_change_between_the_inputs_of_one_sample_loses_no_sample(h, arm):
    f_e, f_m = np.array([1.0, -1.0]), np.array([0.2, 0.3])
    h.publish(5, sensor=f_m)  # joint state and sensor of sample 5, VE force not yet there
    h.spin_for(0.05)
    assert not h.torque
    assert h.set(variant='force_feedback', K_F=1.5).successful
    w = WrenchStamped()
    w.header.stamp = ns_to_stamp(5 * MS)
    w.wrench.force.x, w.wrench.force.y = f_e
    h.ve.publish(w)
    h.spin_until(lambda: h.torque and h.state)
    assert stamp_to_ns(h.torque[0].header.stamp) == 5 * MS
    assert h.state[0].variant == 'force_feedback'
    np.testing.assert_allclose(
        h.torque[0].effort, arm.jacobian(np.array(Q)).T @ (f_e + 1.5 * (f_e - f_m)), atol=1e-12)


def test_model_based_uses_ve_state_and_sensor(h, arm):
    assert h.set(variant='model_based').successful
    xdd, f_m = np.array([0.5, -0.4]), np.array([1.0, 2.0])
    cmd, st = h.sample(1, xdd=xdd, sensor=f_m)
    q, dq = np.array(Q), np.array(DQ)
    ddq = np.linalg.solve(arm.jacobian(q), xdd - arm.jacobian_dot_times_qdot(q, dq))
    cfg = params_file_values(CONFIG, IMPEDANCE)  # the shipped file over the declared defaults
    friction = np.array(cfg['viscous_friction']) * dq + np.array(cfg['coulomb_friction']) * (
        np.tanh(dq / cfg['coulomb_velocity']))
    ref = (arm.mass_matrix(q) @ ddq + arm.nonlinear_effects(q, dq) + arm.jacobian(q).T @ f_m
           + friction)
    np.testing.assert_allclose(cmd.effort, ref, atol=1e-10)
    assert list(st.term_names) == ['inertia', 'coriolis', 'hand_force', 'friction']
    assert st.variant == 'model_based' and not st.singularity_guard_active


def test_singularity_is_guarded_and_reported(h):
    assert h.set(variant='model_based').successful
    cmd, st = h.sample(1, xdd=[1.0, 0.0], sensor=[0.0, 0.0], q=[0.2, 0.0])
    assert st.singularity_guard_active and st.jacobian_sigma_min < 0.01
    assert np.all(np.isfinite(cmd.effort))


@pytest.mark.parametrize(
    ('values', 'reason'),
    [({'K_F': -0.5}, 'K_F must be a finite number >= 0'),
     ({'variant': 'pid'}, 'allowed: open_loop, model_feedforward'),
     ({'m_c': 5.0}, 'stability limit m_m + m_h'),
     ({'acceleration_cutoff_hz': 700.0}, 'Nyquist'),
     ({'viscous_friction': [0.1]}, '2 elements'),
     ({'torque_limits': [1.0, 1.0]}, 'read-only')],
)
def test_bad_changes_are_refused_with_a_reason_and_nothing_changes(h, arm, values, reason):
    result = h.set(**values)
    assert not result.successful
    assert reason in result.reason
    cmd, st = h.sample(1, ve=[1.0, 0.0])
    assert st.variant == 'open_loop'
    np.testing.assert_allclose(cmd.effort, arm.jacobian(np.array(Q)).T @ [1.0, 0.0])


def test_positive_feedback_reports_its_stability_condition(h):
    limit = h.node.core.stability_limit(0.2)
    assert not h.set(m_h=0.2, m_c=limit).successful
    assert h.set(m_h=0.2, m_c=0.9 * limit, variant='positive_feedback').successful
    _, st = h.sample(1, ve=[0.0, 0.0])
    assert st.variant == 'positive_feedback'
    assert all(st.condition_holds) and len(st.condition_names) == 2
    assert 'inertia_reduction' in st.term_names


def test_variant_change_resets_the_acceleration_estimate(h, arm):
    assert h.set(variant='model_feedforward').successful
    for k in range(1, 60):  # velocity ramp: acceleration 1 rad/s^2 on both joints
        _, st = h.sample(k, ve=[0.0, 0.0], dq=[k * 1e-3, k * 1e-3])
    inertia = np.array(st.terms[2:4])
    assert np.linalg.norm(inertia) > 0.01
    assert h.set(variant='positive_feedback', m_c=0.3).successful
    _, st = h.sample(60, ve=[0.0, 0.0], dq=[0.06, 0.06])
    # First sample after the reset: no previous velocity, zero joint acceleration estimate, so
    # the fed-back tool acceleration is Jdot qd alone (eq 3.14).
    q, dq = np.array(Q), np.array([0.06, 0.06])
    ref = arm.jacobian(q).T @ (0.3 * arm.jacobian_dot_times_qdot(q, dq))
    np.testing.assert_allclose(st.terms[2:4], ref, atol=1e-12)


def test_shipped_config_loads_and_declares_every_parameter():
    values = params_file_values(CONFIG, IMPEDANCE)
    with Harness() as harness:
        declared = set(harness.node._parameters)
        assert set(values) <= declared, set(values) - declared
        assert {n: plain(harness.node.get_parameter(n).value) for n in values} == values
        assert harness.node.get_parameter('variant').value == 'open_loop'


# The grip switch (the force loops with no hand: docs/isotropic_force.md, "Grip released").
GRIP_LAWS = {
    'isotropic_force': dict(variant='isotropic_force',
                            isotropic_model_file='isotropic_models.yaml',
                            force_loop_gain=7.18, force_loop_lag_zero_hz=14.0,
                            force_loop_lag_pole_hz=2.0, force_loop_lowpass_hz=150.0),
    'force_feedback': dict(variant='force_feedback', K_F=4.75),
}


@pytest.mark.parametrize('law', sorted(GRIP_LAWS))
def test_grip_released_commands_zero_and_regrip_restarts_from_rest(h, arm, law):
    assert h.set(**GRIP_LAWS[law]).successful
    f_e, f_m = np.array([1.0, -0.5]), np.array([0.2, -0.1])
    h.sample(1, ve=f_e, sensor=f_m)  # applies the change
    params = h.node.core.params
    limits = np.asarray(params.torque_limits)
    # No grip message yet: gripping, the node computes what the core does.
    ref = ImpedanceController(params, arm=arm)
    ref.update(ImpedanceInputs(q=np.array(Q), dq=np.array(DQ), f_env=f_e, f_meas=f_m))
    for k in range(2, 6):
        cmd, st = h.sample(k, ve=f_e, sensor=f_m)
        out = ref.update(ImpedanceInputs(q=np.array(Q), dq=np.array(DQ), f_env=f_e, f_meas=f_m))
        np.testing.assert_allclose(cmd.effort, out.torque, rtol=1e-12, atol=1e-12)
        assert np.any(np.abs(cmd.effort) > 1e-3)
    # Released: zero force command, zero torque, with the desired force still there.
    h.set_grip(6, False)
    for k in range(6, 11):
        cmd, st = h.sample(k, ve=f_e, sensor=np.zeros(2))
        assert np.all(np.asarray(cmd.effort) == 0.0)
        assert (st.force_command.x, st.force_command.y) == (0.0, 0.0)
    # Gripped again: the loop restarts from rest (as a new controller would), its first
    # torques within the guard's limits (no jump from a state wound up while released).
    h.set_grip(11, True)
    fresh = ImpedanceController(params, arm=arm)
    previous = np.zeros(2)
    for k in range(11, 21):
        cmd, st = h.sample(k, ve=f_e, sensor=f_m)
        out = fresh.update(ImpedanceInputs(q=np.array(Q), dq=np.array(DQ), f_env=f_e,
                                           f_meas=f_m))
        np.testing.assert_allclose(cmd.effort, out.torque, rtol=1e-12, atol=1e-12)
        assert np.all(np.abs(cmd.effort) < limits)
        assert np.all(np.abs(np.asarray(cmd.effort) - previous) < limits)
        previous = np.asarray(cmd.effort)


def test_grip_released_leaves_the_laws_without_a_force_loop_alone(h, arm):
    f_e = np.array([2.0, -3.0])
    h.set_grip(1, False)
    cmd, _ = h.sample(2, ve=f_e)
    np.testing.assert_allclose(cmd.effort, arm.jacobian(np.array(Q)).T @ f_e, atol=1e-12)


def test_notch_stages_of_g_are_parameters(h):
    # Lee et al. 2004, 5.3: shallow notches (Q 0.5, depth 0.3) in the scalar compensator g.
    assert h.set(variant='siso_force', force_loop_lowpass_hz=150.0,
                 force_loop_notch_hz=[17.0, 55.0], force_loop_notch_q=[0.5, 0.5],
                 force_loop_notch_depth=[0.3, 0.3]).successful
    h.sample(1, ve=[1.0, 0.0], sensor=[0.0, 0.0])
    assert h.node.core._force_loop.g.notches == ((17.0, 0.5, 0.3), (55.0, 0.5, 0.3))
    result = h.set(force_loop_notch_q=[0.5])
    assert not result.successful and 'one value per notch' in result.reason
    result = h.set(force_loop_notch_depth=[0.3, 1.5])
    assert not result.successful and 'force_loop_notch_depth' in result.reason
