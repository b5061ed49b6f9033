"""Admittance control of the simulated arm, whole graph in one process, in lockstep.

haptic_device (operator's hand: m_h 1 kg, b_h 10 Ns/m, k_h 300 N/m, moving its voluntary
position) -> force_sensor -> admittance_controller -> torque_guard -> haptic_device. The rendered
dynamics are measured from the device's ground truth: the force of the hand on the device (the
negative of the interaction force, i.e. what the sensor measures) against the tool's motion.

Figures (printed with -s; Keemink et al. 2018 = Keemink et al. 2018):

* pure virtual damping b_v = 40 Ns/m (m_v = 0.05 kg): at constant speed F / v = b_v; the same
  with the virtual environment's M-B-K object as the virtual dynamics (virtual_env in the graph);
* pure virtual stiffness k_v = 200 N/m (m_v = 0.2 kg): the apparent stiffness is Keemink et al.'s
  k_app = (1/k_v + 1/k_i)^-1 (section 5.4), about 9 % below k_v with Table 1's k_i = 2000 N/m
  and 2 % below with k_i = 10000 N/m;
* virtual inertia m_v = 2 kg (Table 1) along y, where the arm's Cartesian inertia is 6.79 kg:
  apparent inertia at 1 Hz with feedback only and with the feed-forward of guideline 1, against
  the single-DOF discrete model of Keemink et al. 2018 with the arm's inertia.
"""

from pathlib import Path

import numpy as np
import pytest
import rclpy
from graph_util import params as graph_params
from haptic_msgs.msg import ControllerState, DeviceGroundTruth, GuardStatus
from rclpy.parameter import Parameter

from haptic_common.lockstep import LockstepGraph
from haptic_common.ros_util import load_params_file
from haptic_controllers.admittance import AdmittanceParams
from haptic_controllers.admittance_model import (
    SingleDofPlant,
    discrete_admittance,
    frequency_response,
)
from haptic_controllers.admittance_node import AdmittanceNode
from haptic_controllers.passivity import AxisModel, arm_axis_models, k_app
from haptic_device_sim.arm import ArmModel
from haptic_device_sim.device_node import DeviceNode
from hil_bridge.force_sensor_node import ForceSensorNode
from hil_bridge.torque_guard_node import TorqueGuardNode
from virtual_env.ve_node import VirtualEnvNode

SRC = Path(__file__).resolve().parents[1] / 'src'
DEVICE = SRC / 'haptic_device_sim' / 'config' / 'device.yaml'
SENSOR = SRC / 'hil_bridge' / 'config' / 'force_sensor.yaml'
GUARD = SRC / 'hil_bridge' / 'config' / 'torque_guard.yaml'
ADMITTANCE = SRC / 'haptic_controllers' / 'config' / 'admittance.yaml'
VE = SRC / 'virtual_env' / 'config' / 've.yaml'
SIM_TIME = [Parameter('use_sim_time', value=True)]
DT = 1e-3
Q0 = np.array([0.0, np.pi / 2])  # device.yaml's initial position
ARM = ArmModel()
X0 = ARM.forward_kinematics(Q0)
JOINT_DAMPING = [0.05, 0.005]  # device.yaml friction.viscous


def _params(values):
    return [Parameter(k, value=v) for k, v in values.items()]


def run_graph(admittance, operator, n_samples, sensor=(), ve=None):
    """Run the graph for ``n_samples``; return ground-truth arrays, last state and guard status.

    With ``ve`` (parameters of virtual_env), the virtual environment node is in the graph too.
    """
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = []
    try:
        nodes = [
            DeviceNode(context=ctx, parameter_overrides=graph_params(
                'haptic_device', sim_time=False) + _params(operator)),
            ForceSensorNode(context=ctx, parameter_overrides=load_params_file(
                SENSOR, 'force_sensor') + SIM_TIME + _params(dict(sensor))),
            AdmittanceNode(context=ctx, parameter_overrides=load_params_file(
                ADMITTANCE, 'admittance_controller') + SIM_TIME + _params(admittance)),
            TorqueGuardNode(context=ctx, parameter_overrides=load_params_file(
                GUARD, 'torque_guard') + SIM_TIME),
        ]
        if ve is not None:
            nodes.append(VirtualEnvNode(context=ctx, parameter_overrides=load_params_file(
                VE, 'virtual_env') + SIM_TIME + _params(ve)))
        with LockstepGraph(nodes, context=ctx) as graph:
            truth = graph.probe('/device/ground_truth', DeviceGroundTruth)
            state = graph.probe('/admittance_controller/state', ControllerState)
            guard = graph.probe('/torque_guard/status', GuardStatus)
            graph.wait_for_matched(timeout=20.0)
            assert graph.run(n_samples, timeout=300.0) == n_samples
            out = {
                'x': np.array([[m.tool_position.x, m.tool_position.y] for _, m in truth]),
                'v': np.array([[m.tool_velocity.x, m.tool_velocity.y] for _, m in truth]),
                'f': -np.array([[m.interaction_force.x, m.interaction_force.y]
                                for _, m in truth]),
                'state': state[-1][1],
                'guard': guard[-1][1],
                'n_state': len(state),
            }
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert out['n_state'] >= n_samples - 1
    assert out['guard'].count_nan == 0 and out['guard'].count_stale == 0
    return out


def impedance_at(run, axis, freq_hz, skip):
    """Complex F / v [Ns/m] at the excitation frequency, over whole periods after ``skip``."""
    per = int(round(1.0 / (freq_hz * DT)))
    n = ((len(run['f']) - skip) // per) * per
    t = DT * np.arange(skip, skip + n)
    e = np.exp(-2j * np.pi * freq_hz * t)
    return np.sum(run['f'][skip:skip + n, axis] * e) / np.sum(run['v'][skip:skip + n, axis] * e)


def conditions(state):
    return dict(zip(state.condition_names, state.condition_holds, strict=True))


def test_pure_virtual_damping():
    # Accommodation Y_v = 1 / b_v (section 5.4; m_v > 0 is required, 0.05 kg corner at 127 Hz).
    # The operator moves its hand at 0.05 m/s along x and back: on the constant-speed parts the
    # hand's force is b_v v.
    b_v, speed = 40.0, 0.05
    run = run_graph(
        {'m_v': [0.05, 0.05], 'b_v': [b_v, b_v]},
        {'operator.profile': 'waypoints', 'operator.speed': speed,
         'operator.waypoints': [X0[0] + 0.05, X0[1], X0[0], X0[1]]},
        2500)
    v, f = run['v'][:, 0], run['f'][:, 0]
    steady = np.abs(np.abs(v) - speed) < 0.05 * speed
    assert np.count_nonzero(steady) > 500
    b_app = float(np.mean(f[steady] / v[steady]))
    err = b_app / b_v - 1.0
    print(f'\npure damping: b_v = {b_v} Ns/m, rendered {b_app:.3f} Ns/m (error {err:+.2%}) '
          f'over {np.count_nonzero(steady)} samples at |v| = {speed} m/s')
    assert abs(err) < 0.02


def test_damping_of_the_virtual_environment():
    # virtual_dynamics_source: virtual_env: the VE's M-B-K object (M = 0.05 kg, B = 40 Ns/m,
    # K = 0) gives the velocity reference; the same constant-speed check as above.
    b_ve, speed = 40.0, 0.05
    run = run_graph(
        {'virtual_dynamics_source': 'virtual_env'},
        {'operator.profile': 'waypoints', 'operator.speed': speed,
         'operator.waypoints': [X0[0] + 0.05, X0[1], X0[0], X0[1]]},
        2500, ve={'model': 'mbk', 'M': 0.05, 'B': b_ve, 'K': 0.0})
    v, f = run['v'][:, 0], run['f'][:, 0]
    steady = np.abs(np.abs(v) - speed) < 0.05 * speed
    assert np.count_nonzero(steady) > 500
    b_app = float(np.mean(f[steady] / v[steady]))
    print(f'\nVE damping: B = {b_ve} Ns/m, rendered {b_app:.3f} Ns/m '
          f'(error {b_app / b_ve - 1.0:+.2%})')
    assert b_app == pytest.approx(b_ve, rel=0.02)


@pytest.mark.parametrize('k_i', [2000.0, 10000.0])
def test_pure_virtual_stiffness(k_i):
    # Y_v = s / (m_v s^2 + k_v) with a small m_v; the operator moves its hand 20 mm along x at
    # 0.5 Hz. Stiffness from the in-quadrature part of F/v: k = -w Im{Z} (the virtual mass adds
    # m_v w^2 = 2 N/m, 1 %). The force sensor's filter is off (guideline 2).
    k_v, m_v, freq = 200.0, 0.2, 0.5
    run = run_graph(
        {'m_v': [m_v, m_v], 'k_v': [k_v, k_v], 'k_i': k_i},
        {'operator.profile': 'sinusoid', 'operator.sinusoid_frequency': freq,
         'operator.sinusoid_amplitude': 0.02, 'operator.sinusoid_direction': [1.0, 0.0]},
        3000, sensor={'filter_order': 0})
    z = impedance_at(run, 0, freq, skip=1000)
    w = 2.0 * np.pi * freq
    k_rendered = -w * z.imag
    expected = k_app(AxisModel(k_v=k_v, k_i=k_i))
    print(f'\npure stiffness (k_i = {k_i:g} N/m): k_v = {k_v} N/m, rendered {k_rendered:.1f} N/m '
          f'(error {k_rendered / k_v - 1.0:+.2%}); Keemink et al. k_app = (1/k_v + 1/k_i)^-1 = '
          f'{expected:.1f} N/m (rendered vs k_app {k_rendered / expected - 1.0:+.2%}); '
          f'in-phase part {z.real:.2f} Ns/m')
    assert k_rendered == pytest.approx(expected, rel=0.03)
    assert abs(z.real) < 0.05 * k_rendered / w
    assert np.ptp(run['x'][1000:, 0]) > 0.01  # the hand did move the handle


def test_virtual_inertia_below_the_arms():
    # m_v = 2 kg along y, where the arm's Cartesian inertia at q0 is 6.79 kg (the hand's 1 kg is
    # beyond the sensor, part of the operator). The operator moves its hand 10 mm along y at
    # 1 Hz; apparent inertia Im{Z}/w and damping Re{Z}. Compared with the single-DOF discrete
    # model of Keemink et al. 2018 (m_r = Lambda_yy, b_r = (J^-T B J^-1)_yy, m_ps = 0, the force
    # sensor's 2nd-order 20 Hz Butterworth), feedback only and with guideline 1's feed-forward.
    m_v, freq = 2.0, 1.0
    w = 2.0 * np.pi * freq
    lam_yy = ARM.cartesian_inertia(Q0)[1, 1]
    assert lam_yy > 3.0 * m_v
    cases = {
        'feedback only (Table 1 gains)': {},
        'feed-forward G_f = 1, mu_ff = 4 kg, beta_ff = 2 Ns/m': {
            'G_f': 1.0, 'mu_ff': 4.0, 'beta_ff': 2.0},
    }
    found = {}
    print()
    for label, options in cases.items():
        ros = {k: [v, v] if k in ('mu_ff', 'beta_ff') else v for k, v in options.items()}
        run = run_graph(
            {'m_v': [m_v, m_v], **ros},
            {'operator.profile': 'sinusoid', 'operator.sinusoid_frequency': freq,
             'operator.sinusoid_amplitude': 0.01, 'operator.sinusoid_direction': [0.0, 1.0]},
            3000)
        z = impedance_at(run, 1, freq, skip=1000)
        params = AdmittanceParams(m_v=m_v, filter_order=2, cutoff_hz=20.0, **options)
        axis = arm_axis_models(ARM, Q0, params, [0.0, 0.0], JOINT_DAMPING)[1]
        y_a = discrete_admittance(
            params, SingleDofPlant(m_r=axis.m_r, m_ps=0.0, b_r=axis.b_r), DT)
        z_model = 1.0 / frequency_response(y_a, np.array([w]), DT)[0]
        m_app_1hz = z.imag / w
        found[label] = (m_app_1hz, run['state'])
        print(f'inertia, {label}: m_v = {m_v} kg, arm {lam_yy:.2f} kg; rendered at {freq} Hz '
              f'{m_app_1hz:.3f} kg ({m_app_1hz / m_v - 1.0:+.1%}), damping {z.real:+.2f} Ns/m; '
              f'single-DOF model {z_model.imag / w:.3f} kg, {z_model.real:+.2f} Ns/m '
              f'(|dZ|/|Z| = {abs(z - z_model) / abs(z_model):.1%}); guard clips '
              f'{run["guard"].count_clip}')
        assert abs(z - z_model) < 0.15 * abs(z_model)
        assert m_app_1hz < lam_yy / 3.0
        assert m_app_1hz == pytest.approx(m_v, rel=0.1)
    (m_fb, st_fb), (m_ff, st_ff) = found.values()
    # Feed-forward brings the rendered inertia closer to m_v (guideline 1).
    assert abs(m_ff - m_v) < abs(m_fb - m_v)
    # The node's passivity report (Keemink et al. 2018, eqs 7-10, y axis with the arm's inertia):
    # feedback only violates eqs 7 and 8; the feed-forward case meets eqs 9 and 10.
    c_fb, c_ff = conditions(st_fb), conditions(st_ff)
    assert not c_fb['y.eq7_c_m1'] and not c_fb['y.eq8_c_m2']
    assert c_ff['y.eq9_g1'] and c_ff['y.eq10_g2']
    assert c_fb['y.discrete_stable'] and c_ff['y.discrete_stable']
