"""The isotropic MIMO force loop (Lee et al. 2004) on the whole simulated rig, lockstep.

Graph: haptic_device -> force_sensor -> virtual_env (an M-B-K spring) -> impedance_controller
(variant ``isotropic_force``, models from a file) -> torque_guard -> haptic_device; the hand moves
the tool sinusoidally along the arm's heavy direction. The MIMO loop must track the VE force far
better than open-loop impedance control and run every sample without a missed command.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import WrenchStamped
from graph_util import impedance_graph, run_recorded
from haptic_msgs.msg import ControllerState, GuardStatus

from haptic_common.isolation import isolated_context
from haptic_controllers.isotropic import ImpedanceModel, ModelSchedule, save_models
from haptic_device_sim.arm import ArmModel

N = 1500
SETTLE = 500
Q0 = (0.0, np.pi / 2)
# A gain and compensator of the kind the study designs for the 20 Hz force filter.
LOOP = {'force_loop_gain': 7.0, 'force_loop_lag_zero_hz': 14.0, 'force_loop_lag_pole_hz': 2.0,
        'force_loop_lowpass_hz': 150.0, 'force_loop_lowpass_order': 1}


def _run(controller, device):
    with isolated_context() as ctx:
        nodes = []
        try:
            nodes = impedance_graph(
                ctx, device, ve={'model': 'mbk', 'M': 0.1, 'B': 0.0, 'K': 300.0},
                controller=controller)
            return run_recorded(ctx, nodes, {
                'sensor': ('/force_sensor/wrench', WrenchStamped),
                've': ('/virtual_env/wrench', WrenchStamped),
                'state': ('/impedance_controller/state', ControllerState),
                'guard': ('/torque_guard/status', GuardStatus)}, N)
        finally:
            for node in nodes:
                node.destroy_node()


def _forces(rec):
    stamps = sorted(set(rec['sensor']) & set(rec['ve']))[SETTLE:]
    f = np.array([[rec['sensor'][s].wrench.force.x, rec['sensor'][s].wrench.force.y]
                  for s in stamps])
    fe = np.array([[rec['ve'][s].wrench.force.x, rec['ve'][s].wrench.force.y] for s in stamps])
    return f, fe


def test_isotropic_force_variant_on_the_graph_tracks_the_ve_force(tmp_path):
    arm = ArmModel()
    arm.set_tool_payload(1.0)
    q = np.array(Q0)
    jinv = np.linalg.inv(arm.jacobian(q))
    eye = np.eye(2)
    # The simulator's own linearised models at q0 (device.yaml: m_h 1, b_h 10, k_h 300).
    hand = ImpedanceModel(eye, 10 * eye, 300 * eye)
    total = ImpedanceModel(arm.cartesian_inertia(q),
                           jinv.T @ np.diag([0.05, 0.005]) @ jinv + 10 * eye, 300 * eye)
    path = save_models(tmp_path / 'models.yaml', ModelSchedule([Q0], [total], hand), 1000.0)
    w, u = np.linalg.eigh(arm.cartesian_inertia(q))
    device = {'operator.profile': 'sinusoid', 'operator.sinusoid_frequency': 1.5,
              'operator.sinusoid_amplitude': 0.01,
              'operator.sinusoid_direction': u[:, 1].tolist()}
    errors = {}
    for variant, extra in (('open_loop', {}), ('isotropic_force', {
            **LOOP, 'isotropic_model_file': str(path)})):
        rec, missed = _run({'variant': variant, **extra}, device)
        assert missed == 0, (variant, missed)
        last = rec['guard'][max(rec['guard'])]
        assert last.count_nan == last.count_inf == last.count_clip == 0
        assert all(s.variant == variant for s in rec['state'].values())
        f, fe = _forces(rec)
        errors[variant] = float(np.sqrt(np.mean(np.sum((f - fe) ** 2, axis=1))))
        print(f'{variant}: rms force error {errors[variant]:.3f} N, VE force rms '
              f'{np.sqrt(np.mean(np.sum(fe**2, axis=1))):.3f} N')
    # At 1.5 Hz along the 7.8 kg direction the open loop shows the arm's inertia and friction;
    # the MIMO loop (isotropic bandwidth about 4 Hz with the 20 Hz filter) removes most of it.
    assert errors['isotropic_force'] < 0.3 * errors['open_loop']
