"""Parameter declarations of the signal layer's nodes (ROS-free; :mod:`haptic_common.params`).

``force_sensor``, ``torque_guard``, ``udp_rig``, ``recorder`` and ``workstation``: the single
source of their defaults, ranges and descriptions; the nodes declare them with
:class:`haptic_common.ros_params.NodeParameters`, the documentation's tables are generated from
them (``python -m haptic_common.params_doc``).
"""

from __future__ import annotations

from haptic_common.filters import MAX_FILTER_ORDER
from haptic_common.params import (
    BOOL,
    DOUBLE,
    DOUBLE_ARRAY,
    INTEGER,
    INTEGER_ARRAY,
    STRING,
    STRING_ARRAY,
    NodeParams,
    ParamSpec,
)
from haptic_common.timing import MAX_SAMPLE_RATE, MIN_SAMPLE_RATE
from hil_bridge.calibration import THESIS_GAIN_V_PER_N, THESIS_ZERO_LOAD_V
from hil_bridge.recorder import DEFAULT_TOPICS
from hil_bridge.torque_guard import DEFAULT_WATCHDOG_TIMEOUT_SAMPLES, default_torque_limits

__all__ = ['FORCE_SENSOR', 'RECORDER', 'TORQUE_GUARD', 'UDP_RIG', 'WORKSTATION',
           'DEFAULT_TARE_SAMPLES', 'MAX_TARE_SAMPLES', 'MAX_WATCHDOG_SAMPLES',
           'DEFAULT_TARGET_PORT', 'DEFAULT_HOST_PORT', 'DEVICES', 'CONTROLLERS']

# Thesis section 5.2: each calibration point is the mean of 500 readings.
DEFAULT_TARE_SAMPLES = 500
MAX_TARE_SAMPLES = 100_000
MAX_WATCHDOG_SAMPLES = 100_000
DEFAULT_TARGET_PORT = 47800
DEFAULT_HOST_PORT = 47801
# Joint names of the arm (haptic_device_sim.arm.JOINT_NAMES, the URDF's).
_JOINT_NAMES = ['joint1', 'joint2']
# The motors' torque limits [Nm]: the URDF's effort limits (one place, the URDF).
_TORQUE_LIMITS = [float(x) for x in default_torque_limits()]
# The workstation's choices of device and controller nodes.
DEVICES = ('haptic_device', 'udp_rig')
CONTROLLERS = ('impedance', 'admittance')


def _rate(text: str) -> ParamSpec:
    return ParamSpec('sample_rate', DOUBLE, 1000.0, unit='Hz', description=text,
                     minimum=MIN_SAMPLE_RATE, maximum=MAX_SAMPLE_RATE)


FORCE_SENSOR = NodeParams('force_sensor', (
    _rate('Sample rate of the loop; the filter is designed for it'),
    ParamSpec('cutoff_hz', DOUBLE, 20.0, unit='Hz',
              description='Cut-off frequency of the Butterworth low-pass',
              constraint='> 0 and < sample_rate / 2'),
    ParamSpec('filter_order', INTEGER, 2, unit='-',
              description='Order of the Butterworth low-pass, 0 = no filtering',
              minimum=0, maximum=MAX_FILTER_ORDER),
    ParamSpec('calibration.gain_v_per_n', DOUBLE_ARRAY, list(THESIS_GAIN_V_PER_N), unit='V/N',
              description='Sensitivity per channel (thesis 5.2: 0.0165, 0.0183 V/lb)',
              constraint='nonzero, one per channel'),
    ParamSpec('calibration.offset_v', DOUBLE_ARRAY, list(THESIS_ZERO_LOAD_V), unit='V',
              description='Output at zero load per channel (thesis Table 5.1: 0.0903, 0.0902)',
              constraint='one per gain'),
    ParamSpec('calibration_file', STRING, '', read_only=True,
              description="Calibration params file to load at start ('' = use the parameters)"),
    ParamSpec('tare_samples', INTEGER, DEFAULT_TARE_SAMPLES, unit='samples',
              description='Number of latest readings averaged by ~/tare',
              minimum=1, maximum=MAX_TARE_SAMPLES),
))

TORQUE_GUARD = NodeParams('torque_guard', (
    _rate('Sample rate of the loop (the watchdog counts /joint_states samples)'),
    ParamSpec('joint_names', STRING_ARRAY, list(_JOINT_NAMES), read_only=True,
              description='Guarded joints, in the order of /device/torque_cmd'),
    ParamSpec('torque_limits', DOUBLE_ARRAY, list(_TORQUE_LIMITS), unit='Nm',
              read_only=True, constraint='> 0, one per joint',
              description='Per-joint torque limit (thesis 4.2.2: NSK motors 88.2, 9.8 Nm)'),
    ParamSpec('watchdog_timeout_samples', INTEGER, DEFAULT_WATCHDOG_TIMEOUT_SAMPLES,
              unit='samples', minimum=1, maximum=MAX_WATCHDOG_SAMPLES,
              description='Samples of the loop clock without a valid command before zero torque'),
))

UDP_RIG = NodeParams('udp_rig', (
    _rate('Sample rate of the loop (the target sets the time; used for reports)'),
    ParamSpec('target_address', STRING, '127.0.0.1', read_only=True,
              description='IPv4 address of the I/O target'),
    ParamSpec('target_port', INTEGER, DEFAULT_TARGET_PORT, read_only=True, minimum=1,
              maximum=65535, description='UDP port of the I/O target'),
    ParamSpec('local_address', STRING, '', read_only=True,
              description='Local address the state frames arrive at (empty = the address of '
                          'the route to the target; 0.0.0.0 = every interface)'),
    ParamSpec('auth_key_file', STRING, '', read_only=True,
              description='File of the key shared with the target (protocol version 2, '
                          'HMAC-SHA256; mode 600, >= 16 bytes); empty = version 1, '
                          'unauthenticated'),
    ParamSpec('local_port', INTEGER, DEFAULT_HOST_PORT, read_only=True, minimum=0,
              maximum=65535,
              description='Local UDP port the state frames arrive at (0 = any free port)'),
    ParamSpec('autostart', BOOL, False, read_only=True,
              description='Start the loop at construction (else on ~/start)'),
    ParamSpec('target_timeout', DOUBLE, 0.5, unit='s', read_only=True, minimum=0.01,
              maximum=60.0,
              description='Wall-clock silence of the target after which the loop stops safely'),
    ParamSpec('status_period_samples', INTEGER, 100, unit='samples', read_only=True,
              minimum=1, maximum=1_000_000,
              description='Samples between two /udp_rig/status reports'),
    ParamSpec('motor.torque_limits', DOUBLE_ARRAY, list(_TORQUE_LIMITS), unit='Nm',
              read_only=True, constraint='> 0, one per joint',
              description='Torque range of the D/A per motor (thesis 4.2.1: 88.2, 9.8), as the '
                          'device'),
    ParamSpec('motor.dac_bits', INTEGER, 12, unit='bits', read_only=True, minimum=2,
              maximum=32, description='D/A resolution over [-limit, +limit] (DS2101)'),
    ParamSpec('resolver.counts_per_rev', INTEGER_ARRAY, [614400, 409600], unit='counts/rev',
              read_only=True, constraint='> 0, one per joint',
              description='Resolver resolution per joint (thesis 4.2.3)'),
    ParamSpec('resolver.counter_bits', INTEGER, 24, unit='bits', read_only=True, minimum=2,
              maximum=32, description="Width of the target's encoder counters, which wrap "
                                      'around (DS3001: 24)'),
    ParamSpec('force_sensor.adc_bits', INTEGER, 16, unit='bits', read_only=True, minimum=2,
              maximum=32, description='A/D resolution (DS2002: 16)'),
    ParamSpec('force_sensor.adc_full_scale_v', DOUBLE, 5.0, unit='V', read_only=True,
              minimum=0.001, maximum=100.0,
              description='A/D input range +- (thesis 4.4: -5 V..+5 V)'),
))

# The recorder's output default depends on the start time: the node gives it at start.
RECORDER_OUTPUT_DEFAULT = 'recording_<YYYYmmdd_HHMMSS>'

RECORDER = NodeParams('recorder', (
    ParamSpec('topics', STRING_ARRAY, list(DEFAULT_TOPICS), read_only=True,
              description='Topics to record (relative names resolve in the node namespace). Types '
                          'of topics outside the loop are looked up in the graph.'),
    ParamSpec('output', STRING, RECORDER_OUTPUT_DEFAULT, read_only=True, unit='path',
              description='Bag folder to create (must not exist); default: the start time'),
    ParamSpec('storage', STRING, 'mcap', read_only=True, constraint='mcap or sqlite3',
              description='Storage plugin'),
    ParamSpec('queue_size', INTEGER, 100_000, unit='messages', read_only=True, minimum=1,
              maximum=10_000_000,
              description='Messages held at most between reception and the disk; more are '
                          'dropped and counted'),
    ParamSpec('subscription_depth', INTEGER, 1000, unit='messages', read_only=True, minimum=1,
              maximum=100_000,
              description='History depth of the recording subscriptions (reliable, keep last)'),
    ParamSpec('discovery_period', DOUBLE, 0.5, unit='s', minimum=0.01, maximum=60.0,
              description='Wall-clock period of the look for new topics and nodes (applied at '
                          'once)'),
))

WORKSTATION = NodeParams('workstation', (
    ParamSpec('device', STRING, 'haptic_device', choices=DEVICES, read_only=True,
              description='device node'),
    ParamSpec('controller', STRING, 'impedance', choices=CONTROLLERS, read_only=True,
              description='controller'),
    ParamSpec('recorder', BOOL, False, read_only=True, description='run the recorder node too'),
    ParamSpec('realtime_priority', INTEGER, 0, unit='-', minimum=0, maximum=99, read_only=True,
              description='SCHED_FIFO priority of the executor thread (1-99; 0 = the normal '
                          "scheduler); needs CAP_SYS_NICE or an rtprio limit, else a warning"),
    ParamSpec('cpus', INTEGER_ARRAY, None, unit='-', minimum=0, read_only=True,
              description='CPUs the executor thread may run on (unset = any), e.g. a core '
                          'isolated for the loop'),
    ParamSpec('cpu_latency_us', INTEGER, -1, unit='us', minimum=-1, maximum=1_000_000,
              read_only=True,
              description='CPU wake-up latency asked of the power management while the '
                          'workstation runs (/dev/cpu_dma_latency; 0 = idle CPUs poll; -1 = '
                          'leave it); needs write access to that file, else a warning'),
))
