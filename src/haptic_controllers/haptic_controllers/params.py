"""Parameter declarations of the controller nodes (ROS-free; :mod:`haptic_common.params`).

``impedance_controller`` and ``admittance_controller``: the single source of their defaults,
ranges and descriptions. The laws' own rules (gains >= 0, cut-offs below Nyquist, the stability
limit of the compensated mass, ...) are checked by the cores (``ImpedanceParams`` with
``ImpedanceController.check``, ``AdmittanceParams.validate``) in their words; the specs carry them
as ``constraint`` for the tables. Both nodes hold the device-port passivity observer/controller
(:mod:`haptic_controllers.passivity_port`), whose two parameters are :data:`PASSIVITY`.
"""

from __future__ import annotations

from haptic_common.params import (
    BOOL,
    DOUBLE,
    DOUBLE_ARRAY,
    INTEGER,
    STRING,
    NodeParams,
    ParamSpec,
)
from haptic_common.timing import MAX_SAMPLE_RATE, MIN_SAMPLE_RATE
from haptic_controllers.impedance import INERTIA_REDUCTION_MODES, VARIANTS
from haptic_controllers.tdpa import DEFAULT_DAMPING_MAX
from haptic_device_sim.arm import urdf_torque_limits

__all__ = ['ADMITTANCE', 'ADMITTANCE_LAW', 'IMPEDANCE', 'IMPEDANCE_LAW', 'PASSIVITY', 'SOURCES']

# Sources of the admittance controller's virtual dynamics.
SOURCES = ('internal', 'virtual_env')
# Motor torque limits of the NSK arm [Nm]: the URDF's effort limits (one place, the URDF).
_TORQUE_LIMITS = [float(x) for x in urdf_torque_limits()]
_NONNEG = '>= 0'


def _rate(text: str) -> ParamSpec:
    return ParamSpec('sample_rate', DOUBLE, 1000.0, unit='Hz', description=text,
                     minimum=MIN_SAMPLE_RATE, maximum=MAX_SAMPLE_RATE)


def _pair(name: str, default: list[float], unit: str, text: str, constraint: str = _NONNEG,
          axes: str = 'joint1, joint2') -> ParamSpec:
    return ParamSpec(name, DOUBLE_ARRAY, default, unit=unit, length=2, constraint=constraint,
                     description=f'{text} [{axes}]')


PASSIVITY = (
    ParamSpec('passivity_control', BOOL, False,
              description='time-domain passivity controller at the device port (Hannaford and '
                          'Ryu 2002): variable joint damping while the observed energy is '
                          'negative'),
    ParamSpec('passivity_damping_max', DOUBLE, DEFAULT_DAMPING_MAX, unit='N m s/rad',
              constraint='> 0', description='largest damping of the passivity controller'),
)

_SYNC_QUEUE = ParamSpec('sync_queue_size', INTEGER, 50, unit='-', read_only=True,
                        description='pending stamps kept by the exact-time synchronisation')

# The fields of ImpedanceParams, in the node's order.
IMPEDANCE_LAW = (
    _rate('loop rate; designs the acceleration filters'),
    ParamSpec('variant', STRING, 'open_loop', constraint=f'one of {", ".join(VARIANTS)}',
              description='impedance law'),
    ParamSpec('K_F', DOUBLE, 0.0, unit='-', constraint=_NONNEG,
              description='force-feedback gain K_F: tau = J^T (F_e + K_F (F_e - F_meas))'),
    ParamSpec('force_feedback_feedforward', BOOL, False,
              description='force_feedback: add the model feed-forward I qdd_hat + N + friction'),
    ParamSpec('inertia_compensation', DOUBLE, 0.5, unit='-', minimum=0.0, maximum=1.0,
              description='fraction of I(q) qdd_hat fed forward; the lag of the acceleration '
                          'estimate turns it into negative damping, 0.9 and above break the '
                          'rendering'),
    _pair('viscous_friction', [0.0, 0.0], 'N m s/rad', 'viscous friction estimate per joint'),
    _pair('coulomb_friction', [0.0, 0.0], 'N m', 'Coulomb friction estimate per joint'),
    ParamSpec('coulomb_velocity', DOUBLE, 0.01, unit='rad/s', constraint='> 0',
              description='velocity scale of the smoothed sign tanh(qd / v)'),
    ParamSpec('acceleration_cutoff_hz', DOUBLE, 20.0, unit='Hz',
              constraint='< sample_rate / 2',
              description='Butterworth cut-off of the acceleration estimate'),
    ParamSpec('acceleration_filter_order', INTEGER, 2, unit='-', minimum=1, maximum=8,
              description='order of the acceleration filters'),
    ParamSpec('desired_acceleration_cutoff_hz', DOUBLE, 0.0, unit='Hz',
              description='model_based: low-pass of the VE desired acceleration; 0 = unfiltered'),
    ParamSpec('inertia_reduction', STRING, 'feedback',
              constraint=f'one of {", ".join(INERTIA_REDUCTION_MODES)}',
              description='positive_feedback mode'),
    ParamSpec('m_c', DOUBLE, 0.0, unit='kg', constraint='< m_m + m_h',
              description='positive feedback Z_c = m_c s^2: compensated mass'),
    ParamSpec('m_h', DOUBLE, 0.0, unit='kg', constraint=_NONNEG,
              description='hand mass assumed in the stability limit m_c < m_m + m_h'),
    ParamSpec('K_f', DOUBLE, 0.0, unit='-', constraint=_NONNEG,
              description='feed-forward inertia reduction: force-sensor gain K_f'),
    ParamSpec('scale_environment', BOOL, True,
              description='feed-forward inertia reduction: environment times 1 + K_f'),
    ParamSpec('singularity_sigma_min', DOUBLE, 0.01, unit='m', constraint='> 0',
              description='smallest singular value of J below which J^-1 is damped'),
    ParamSpec('singularity_damping', DOUBLE, 0.01, unit='m', constraint='> 0',
              description='damping of the pseudo-inverse at the singularity'),
    # Force loops isotropic_force / siso_force (Lee et al. 2004; haptic_controllers.isotropic).
    ParamSpec('isotropic_model_file', STRING, '',
              description='isotropic_force: identified models (YAML of haptic_experiment '
                          'isotropic identify)'),
    ParamSpec('force_loop_gain', DOUBLE, 1.0, unit='-', constraint='> 0',
              description='isotropic_force: gain K of g(z)'),
    ParamSpec('force_loop_lag_zero_hz', DOUBLE, 0.0, unit='Hz',
              description='force loops: lag-stage zero; 0 and 0 = no lag'),
    ParamSpec('force_loop_lag_pole_hz', DOUBLE, 0.0, unit='Hz', constraint='< zero',
              description='force loops: lag-stage pole'),
    ParamSpec('force_loop_lowpass_hz', DOUBLE, 0.0, unit='Hz',
              description='force loops: corner of the low-pass stages; 0 = none'),
    ParamSpec('force_loop_lowpass_order', INTEGER, 1, unit='-', minimum=0, maximum=4,
              description='force loops: first-order low-pass stages'),
    _pair('siso_gains', [1.0, 1.0], '-', 'siso_force: gain per Cartesian axis',
          constraint='> 0', axes='K_x, K_y'),
    ParamSpec('force_loop_notch_hz', DOUBLE_ARRAY, None, unit='Hz',
              constraint='< sample_rate / 2',
              description='force loops: notch stages of g (Lee et al. 2004, 5.3), one frequency '
                          'per notch; unset = none'),
    ParamSpec('force_loop_notch_q', DOUBLE_ARRAY, None, unit='-',
              constraint='> 0, one per notch',
              description='force loops: Q of each notch (-3 dB width of a full notch = f / Q; '
                          'the paper 0.5)'),
    ParamSpec('force_loop_notch_depth', DOUBLE_ARRAY, None, unit='-', minimum=0.0,
              maximum=1.0, constraint='one per notch',
              description='force loops: |g| at each notch relative to its DC gain (0 = full '
                          'notch; the paper 0.3)'),
    ParamSpec('force_loop_sections', DOUBLE_ARRAY, None, unit='Hz, -',
              constraint='4 per stage; Hz < sample_rate / 2, dampings > 0',
              description='force loops: second-order stages of g of unit DC gain, four values '
                          'each: zero Hz, zero damping, pole Hz, pole damping (e.g. a lead over '
                          'the force filter); unset = none'),
    ParamSpec('force_loop_imc_q', DOUBLE_ARRAY, None, unit='-',
              description='isotropic_force: FIR taps of Q; when set g = Q / (1 - H Q) (internal '
                          'model) replaces the gain, lag, low-pass, notch and section stages; '
                          'unset = none'),
    ParamSpec('force_loop_imc_model_b', DOUBLE_ARRAY, None, unit='-',
              constraint='first value 0 (a sample of delay)',
              description='isotropic_force: numerator of the internal model H(z^-1) of the '
                          'common lags (delay, torque loop, force filter)'),
    ParamSpec('force_loop_imc_model_a', DOUBLE_ARRAY, None, unit='-', constraint='stable',
              description='isotropic_force: denominator of the internal model H(z^-1)'),
    ParamSpec('torque_limits', DOUBLE_ARRAY, list(_TORQUE_LIMITS), unit='N m', read_only=True,
              description='motor torque limits per joint (saturation prediction)'),
)
IMPEDANCE = NodeParams('impedance_controller', IMPEDANCE_LAW + (_SYNC_QUEUE,) + PASSIVITY)

# The fields of AdmittanceParams (Keemink et al. 2018): per-axis values are [x, y] of base_link.
ADMITTANCE_LAW = (
    _pair('m_v', [2.0, 2.0], 'kg', 'virtual inertia per axis, Keemink et al. 2018, eq 4',
          constraint='>= 1e-6', axes='x, y'),
    _pair('b_v', [0.0, 0.0], 'Ns/m', 'virtual damping per axis, guideline 4', axes='x, y',
          constraint='>= 0, b_v T / m_v <= 1e30'),
    _pair('k_v', [0.0, 0.0], 'N/m', 'virtual stiffness per axis, section 5.4', axes='x, y',
          constraint='>= 0, k_v T^2 / m_v <= 1e30'),
    ParamSpec('k_p', DOUBLE, 100.0, unit='Ns/m', constraint=_NONNEG,
              description='proportional velocity gain, eq 6'),
    ParamSpec('k_i', DOUBLE, 2000.0, unit='N/m', constraint=_NONNEG,
              description='integral velocity gain, eq 6'),
    ParamSpec('k_d', DOUBLE, 0.0, unit='kg', constraint=_NONNEG,
              description='derivative velocity gain, guideline 6'),
    ParamSpec('tau_d', DOUBLE, 0.0, unit='s', constraint=_NONNEG,
              description='time constant of the band-limited derivative'),
    ParamSpec('G_f', DOUBLE, 0.0, unit='-', constraint=_NONNEG,
              description='force gain on the measured force, guideline 1'),
    _pair('mu_ff', [0.0, 0.0], 'kg', 'inertia feed-forward per axis, guideline 1', axes='x, y'),
    _pair('beta_ff', [0.0, 0.0], 'Ns/m', 'damping feed-forward per axis, guideline 1',
          axes='x, y'),
    ParamSpec('filter_order', INTEGER, 0, unit='-', minimum=0, maximum=8,
              description='Butterworth force filter order, 0 = off, guideline 2'),
    ParamSpec('cutoff_hz', DOUBLE, 100.0, unit='Hz', constraint='< sample_rate / 2',
              description='force filter cutoff'),
    _pair('mu_c', [0.0, 0.0], 'kg', 'post-sensor inertia compensation per axis, guideline 3',
          axes='x, y'),
    ParamSpec('tau_c', DOUBLE, 0.0, unit='s', constraint=_NONNEG,
              description='low-pass time constant of the compensation'),
    ParamSpec('k_a', DOUBLE, 0.0, unit='s', constraint=_NONNEG,
              description='phase lead on the velocity reference, guideline 5'),
)
ADMITTANCE = NodeParams('admittance_controller', ADMITTANCE_LAW + (
    _rate('loop rate; discretises the law'),
    ParamSpec('virtual_dynamics_source', STRING, 'internal',
              constraint=f'one of {", ".join(SOURCES)}',
              description='internal: this node integrates m_v, b_v, k_v; virtual_env: the '
                          'virtual object of /virtual_env/state gives the velocity reference'),
    ParamSpec('rest_at_start', BOOL, True,
              description='virtual spring rest position = tool position at the first sample'),
    _pair('rest_position', [0.0, 0.0], 'm', 'virtual spring rest position in base_link (used '
          'when rest_at_start is false)', constraint='', axes='x, y'),
    _pair('model.m_ps', [0.0, 0.0], 'kg', 'post-sensor inertia per axis for the passivity '
          'conditions', axes='x, y'),
    _pair('model.joint_damping', [0.05, 0.005], 'Nms/rad', 'joint viscous friction for the '
          'passivity conditions'),
    ParamSpec('passivity_period', DOUBLE, 0.1, unit='s', constraint='> 0',
              description='interval between evaluations of the passivity conditions at the '
                          'current configuration'),
    ParamSpec('singularity_sigma_min', DOUBLE, 0.02, unit='m', constraint='> 0',
              description='smallest singular value of J below which J^-1 is damped'),
    ParamSpec('singularity_damping', DOUBLE, 0.02, unit='m', constraint='> 0',
              description='damping of the pseudo-inverse at the singularity'),
    ParamSpec('torque_limits', DOUBLE_ARRAY, list(_TORQUE_LIMITS), unit='Nm', read_only=True,
              description='motor torque limits per joint for the anti-windup'),
    _SYNC_QUEUE,
) + PASSIVITY)
