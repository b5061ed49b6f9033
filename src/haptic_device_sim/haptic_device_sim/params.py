"""Parameter declaration of the ``haptic_device`` node (ROS-free; :mod:`haptic_common.params`).

The device's parameters map to :class:`haptic_device_sim.device.DeviceConfig` fields
(:data:`FIELDS`); their defaults are the config's, so the simulator and the node cannot disagree.
The URDF's values (motor torque limits, link lengths and masses) are given by the node at start
from the URDF in use; the defaults here are the shipped URDF's (thesis 4.2.1, Appendix A).
"""

from __future__ import annotations

from haptic_common.params import (
    BOOL,
    DOUBLE,
    DOUBLE_ARRAY,
    INTEGER,
    INTEGER_ARRAY,
    STRING,
    NodeParams,
    ParamSpec,
)
from haptic_common.timing import MAX_SAMPLE_RATE, MIN_SAMPLE_RATE
from haptic_device_sim.arm import urdf_torque_limits
from haptic_device_sim.device import DeviceConfig
from haptic_device_sim.operator import PROFILES

__all__ = ['CLOCK_MODES', 'DEVICE', 'FIELDS', 'OPTIONAL_ARRAYS']

CLOCK_MODES = ('lockstep', 'realtime')
# The shipped URDF's motor peak torques [Nm] (its effort limits), link lengths [m], masses [kg].
URDF_TORQUE_LIMITS = [float(x) for x in urdf_torque_limits()]
URDF_LINK_LENGTHS = [0.2207, 0.1603]
URDF_LINK_MASSES = [12.88, 2.5]

_C = DeviceConfig()


def _field(name: str, field: str, type_: str, unit: str, text: str, **kwargs) -> ParamSpec:
    default = kwargs.pop('default', getattr(_C, field))
    if isinstance(default, tuple):
        default = list(default) if default else None
    return ParamSpec(name, type_, default, unit=unit, description=text, **kwargs)


# (ROS parameter, DeviceConfig field, spec); order as the node declares them.
_DEVICE = (
    ('substeps', 'substeps', INTEGER, '-',
     "RK4 substeps per sample; the hand's force is held over a substep: raise it for very "
     'stiff hands (k_h h^2 / m_h << 1)',
     {'minimum': 1, 'maximum': 1000}),
    ('command_delay_steps', 'command_delay_steps', INTEGER, 'samples',
     'samples between the stamp of a torque command and the sample it is applied at (0: the '
     'command of t_k acts over [t_k, t_k+1))',
     {'minimum': 0, 'maximum': 10000}),
    ('urdf_path', 'urdf_path', STRING, '', "URDF of the arm; '' = share/haptic_device_sim/urdf",
     {'read_only': True}),
    ('initial_position', 'initial_position', DOUBLE_ARRAY, 'rad',
     'joint angles at start (joint1, joint2); tool at (0.2207, 0.1603) m',
     {'read_only': True, 'length': 2}),
    ('initial_velocity', 'initial_velocity', DOUBLE_ARRAY, 'rad/s', 'joint velocities at start',
     {'read_only': True, 'length': 2}),
    ('motor.torque_limits', 'torque_limits', DOUBLE_ARRAY, 'Nm',
     "peak torque of the NSK motors, physical saturation (thesis 4.2.1); default: the URDF's",
     {'read_only': True, 'length': 2, 'minimum': 0.0, 'min_exclusive': True,
      'default': URDF_TORQUE_LIMITS}),
    ('motor.dac_bits', 'dac_bits', INTEGER, 'bits', 'DS2101 D/A (thesis 4.4.1) over [-limit, '
     "+limit]: steps 0.0431 and 0.00479 Nm; two's complement, so the largest positive torque is "
     'one step below the limit', {'read_only': True, 'minimum': 0, 'maximum': 32}),
    ('motor.bandwidth_hz', 'motor_bandwidth_hz', DOUBLE_ARRAY, 'Hz',
     'bandwidth of the first-order torque loop per motor. The thesis gives no figure; 200 Hz '
     '(time constant 0.8 ms) is typical of a current-controlled direct-drive amplifier in '
     'torque mode',
     {'length': 2, 'minimum': 0.0, 'min_exclusive': True}),
    ('friction.viscous', 'viscous_friction', DOUBLE_ARRAY, 'Nm s/rad',
     'viscous friction per joint', {'length': 2, 'minimum': 0.0,
                                    'constraint': 'h rho(M^-1 B) <= 2.785 (RK4, h the substep)'}),
    ('friction.coulomb', 'coulomb_friction', DOUBLE_ARRAY, 'Nm', 'Coulomb friction per joint',
     {'length': 2, 'minimum': 0.0}),
    ('resolver.counts_per_rev', 'resolver_counts_per_rev', INTEGER_ARRAY, 'counts/rev',
     'resolver resolution per joint (thesis 4.2.3)',
     {'read_only': True, 'length': 2, 'minimum': 0, 'min_exclusive': True}),
    ('force_sensor.gain_v_per_lb', 'gain_v_per_lb', DOUBLE_ARRAY, 'V/lbf',
     'strain-gauge sensitivity per channel (tool x, y) (thesis 5.2)', {'length': 2}),
    ('force_sensor.zero_load_v', 'zero_load_v', DOUBLE_ARRAY, 'V',
     'output at zero load per channel', {'length': 2}),
    ('force_sensor.noise_std_v', 'noise_std_v', DOUBLE, 'V',
     'Gaussian voltage noise, standard deviation (0.001 V: about 0.27 N on channel 1)',
     {'minimum': 0.0, 'maximum': 5.0}),
    ('force_sensor.adc_bits', 'adc_bits', INTEGER, 'bits',
     'DS2002 A/D resolution (thesis 4.3, 4.4.1): at +-5 V a step of 0.153 mV, about 0.041 N',
     {'read_only': True, 'minimum': 2, 'maximum': 32}),
    ('force_sensor.adc_full_scale_v', 'adc_full_scale_v', DOUBLE, 'V', 'A/D input range +-',
     {'read_only': True, 'minimum': 0.001, 'maximum': 100.0}),
    ('seed', 'seed', INTEGER, '-',
     'seed of the sensor noise: identical runs give identical messages',
     {'read_only': True, 'minimum': 0, 'maximum': 2**31 - 1}),
    ('operator.m_h', 'm_h', DOUBLE, 'kg',
     'hand and forearm mass moving with the handle while gripping',
     {'minimum': 0.0, 'maximum': 100.0}),
    ('operator.b_h', 'b_h', DOUBLE, 'N s/m', 'damping of the operator hand',
     {'minimum': 0.0, 'maximum': 10000.0,
      'constraint': "< 2 m / h (m: the arm's smallest Cartesian inertia + m_h)"}),
    ('operator.k_h', 'k_h', DOUBLE, 'N/m', 'hand stiffness, towards the voluntary position',
     {'minimum': 0.0, 'maximum': 1e6, 'constraint': '<= 2 b_h / h'}),
    ('operator.grip', 'grip', BOOL, '',
     'false releases the handle (no hand mass, spring or damper)', {}),
    ('operator.profile', 'profile', STRING, '',
     'voluntary motion (follow: the points of /operator/target)', {'choices': PROFILES}),
    ('operator.hold_points', 'hold_points', DOUBLE_ARRAY, 'm',
     'hold points x1, y1, x2, y2, ... base_link; unset: hold the start', {'multiple_of': 2}),
    ('operator.hold_durations', 'hold_durations', DOUBLE_ARRAY, 's', 'time at each hold point',
     {'constraint': 'one per hold point'}),
    ('operator.waypoints', 'waypoints', DOUBLE_ARRAY, 'm',
     'waypoints x1, y1, ... base_link: straight segments from the start at a constant speed, '
     'then hold', {'multiple_of': 2}),
    ('operator.speed', 'waypoint_speed', DOUBLE, 'm/s', 'speed along the waypoints',
     {'minimum': 1e-6, 'maximum': 10.0}),
    ('operator.sinusoid_amplitude', 'sinusoid_amplitude', DOUBLE, 'm',
     'sinusoid amplitude, around the start position',
     {'minimum': 0.0, 'maximum': 1.0}),
    ('operator.sinusoid_frequency', 'sinusoid_frequency', DOUBLE, 'Hz', 'sinusoid frequency',
     {'minimum': 0.0, 'maximum': 100.0}),
    ('operator.sinusoid_direction', 'sinusoid_direction', DOUBLE_ARRAY, '-',
     'sinusoid direction [x, y] base_link', {'length': 2}),
)
# ROS parameter -> DeviceConfig field.
FIELDS = {name: field for name, field, *_ in _DEVICE}
# Arrays declared without a value (empty: rclpy cannot type an empty list).
OPTIONAL_ARRAYS = ('operator.hold_points', 'operator.hold_durations', 'operator.waypoints')

DEVICE = NodeParams('haptic_device', (
    ParamSpec('sample_rate', DOUBLE, 1000.0, unit='Hz',
              description='loop sample rate; the thesis ran 1000, 800, 500, 200 S/s (the stamp '
                          'periods are exact for these)',
              minimum=MIN_SAMPLE_RATE, maximum=MAX_SAMPLE_RATE),
    ParamSpec('clock_mode', STRING, 'lockstep', choices=CLOCK_MODES, read_only=True,
              description='time base'),
    ParamSpec('autostart', BOOL, False, read_only=True,
              description='start stepping at construction (else on ~/start)'),
    ParamSpec('command_timeout', DOUBLE, 1.0, unit='s', minimum=1e-3, maximum=3600.0,
              description='lockstep: wall-clock time to wait for the torque command of a sample '
                          'before it is counted missing; realtime: age of the newest command '
                          'beyond which the motors are zeroed'),
) + tuple(_field(name, field, type_, unit, text, **kwargs)
          for name, field, type_, unit, text, kwargs in _DEVICE) + (
    ParamSpec('arm.link_lengths', DOUBLE_ARRAY, list(URDF_LINK_LENGTHS), unit='m',
              read_only=True, length=2, constraint="the URDF's",
              description="L1, L2 of the URDF (thesis Appendix A: 0.2207, 0.1603); default: "
                          "the URDF's"),
    ParamSpec('arm.link_masses', DOUBLE_ARRAY, list(URDF_LINK_MASSES), unit='kg',
              read_only=True, length=2, constraint="the URDF's",
              description="m1, m2 of the URDF (thesis Appendix A: 12.88, 2.5); default: the "
                          "URDF's"),
))
