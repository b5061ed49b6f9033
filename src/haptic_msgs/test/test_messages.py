"""haptic_common.messages.build: the same message as rclpy's constructor, without its defaults."""

from __future__ import annotations

import array

import pytest
from geometry_msgs.msg import Point, Vector3, Wrench, WrenchStamped
from haptic_msgs.msg import (
    AnalogReading,
    ControllerState,
    DeviceGroundTruth,
    GuardStatus,
    LoopTiming,
    VirtualEnvState,
)
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from haptic_common import messages
from haptic_common.messages import build, header, point, time, vector3

NS = 12_345_678_901


def _cases():
    """(type, fields) of every message the loop's nodes build with ``build``."""
    return [
        (Clock, {'clock': time(NS)}),
        (JointState, {'header': header(NS), 'name': ['joint1', 'joint2'],
                      'position': [0.1, -0.2], 'velocity': [1.5, 2.5], 'effort': [0.0, -0.0]}),
        (JointState, {'header': header(NS), 'name': ['joint1', 'joint2'], 'position': [],
                      'velocity': [], 'effort': [0.25, float('inf')]}),
        (AnalogReading, {'header': header(NS, 'tool'), 'channel_names': ['fx', 'fy'],
                         'full_scale_v': 10.0, 'resolution_bits': 16,
                         'voltage': [0.5, -0.25], 'counts': [1638, -819]}),
        (WrenchStamped, {'header': header(NS, 'base_link'),
                         'wrench': build(Wrench, force=Vector3(x=1.0, y=-2.0),
                                         torque=Vector3())}),
        (VirtualEnvState, {'header': header(NS, 'base_link'), 'model': 'mbk',
                           'position': Point(x=0.3, y=0.1, z=0.0),
                           'velocity': Vector3(x=0.01), 'desired_acceleration': Vector3(y=2.0),
                           'force': Vector3(x=-3.0), 'kinetic_energy': 0.5,
                           'potential_energy': 1.5, 'contact': True, 'penetration': 0.002}),
        (LoopTiming, {'header': header(NS), 'clock_mode': 'lockstep', 'sample': 7,
                      'missed_commands': 0, 'deadline_misses': 1, 'lateness': 1e-4,
                      'command_age_samples': -1, 'refused_commands': 2, 'samples_stepped': 7,
                      'samples_not_published': 0, 'late_commands': 3, 'command_timeouts': 4}),
        (DeviceGroundTruth, {'header': header(NS, 'base_link'),
                             'joint_names': ['joint1', 'joint2'], 'position': [0.1, 0.2],
                             'velocity': [0.0, 0.1], 'acceleration': [1.0, 2.0],
                             'motor_torque': [0.5, 0.6], 'friction_torque': [0.0, 0.01],
                             'tool_position': Point(x=0.35, y=0.1), 'tool_velocity': Vector3(),
                             'tool_acceleration': Vector3(x=1.0), 'interaction_force': Vector3(),
                             'hand_target': Point(x=0.3), 'grip': True}),
        (ControllerState, {'header': header(NS, 'base_link'), 'variant': 'open_loop',
                           'joint_names': ['joint1', 'joint2'], 'torque_computed': [0.1, 0.2],
                           'torque_sent': [0.1, 0.2], 'term_names': ['a', 'b'],
                           'terms': [1.0, 2.0, 3.0, 4.0], 'force_command': Vector3(x=1.0),
                           'saturation_predicted': [False, True], 'loop_latency': 1e-5,
                           'input_age_samples': 0, 'jacobian_sigma_min': 0.1,
                           'singularity_guard_active': False, 'condition_names': ['c'],
                           'condition_holds': [True], 'passivity_energy': 0.0,
                           'passivity_control_active': False, 'passivity_damping': 0.0,
                           'passivity_dissipated_energy': 0.0}),
        (GuardStatus, {'header': header(NS), 'joint_names': ['joint1', 'joint2'],
                       'enabled': True, 'intervention': 'clip', 'torque_requested': [100.0, 0.5],
                       'torque_sent': [88.2, 0.5], 'torque_limit': [88.2, 9.8],
                       'count_clip': 1, 'count_nan': 2, 'count_inf': 3, 'count_names': 4,
                       'count_length': 5, 'count_stale': 6, 'count_disabled': 7,
                       'count_startup': 8, 'count_shutdown': 9, 'count_valid': 10,
                       'samples_since_valid': 11}),
    ]


@pytest.mark.parametrize(('cls', 'fields'), _cases(), ids=lambda c: getattr(c, '__name__', ''))
def test_build_equals_the_constructor_and_serializes_the_same(cls, fields):
    built = build(cls, **fields)
    plain = cls(**fields)
    assert built == plain
    data = serialize_message(built)
    assert len(data) == len(serialize_message(plain))
    assert deserialize_message(data, cls) == plain
    for name, kind in cls.get_fields_and_field_types().items():
        if kind.startswith('sequence<') and kind[9:-1] in ('double', 'int32'):
            assert isinstance(getattr(built, name), array.array)  # as the setter makes it


@pytest.mark.parametrize(('cls', 'fields'), _cases(), ids=lambda c: getattr(c, '__name__', ''))
def test_build_stores_each_field_as_the_types_setter_does(cls, fields):
    # build() sets the slots as the generated setters store them with their checks off (learnt
    # from the setters): the same stored objects' types, typecodes and values as setattr.
    built = build(cls, **fields)
    ref = cls.__new__(cls)
    ref._check_fields = False
    for name, value in fields.items():
        setattr(ref, name, value)
    for name in fields:
        got, expected = getattr(built, '_' + name), getattr(ref, '_' + name)
        assert type(got) is type(expected), name
        assert getattr(got, 'typecode', None) == getattr(expected, 'typecode', None), name
        assert got == expected, name
        if isinstance(expected, array.array):  # a copy, as the setter makes one
            assert got is not fields[name]


def test_time_header_and_vectors_store_what_the_setters_store():
    t = type(time(0)).__new__(type(time(0)))
    t._check_fields = False
    t.sec, t.nanosec = 12, 345_678_901
    assert (time(NS)._sec, time(NS)._nanosec) == (t._sec, t._nanosec)
    assert type(time(NS)._sec) is int
    assert header(NS, 'tool')._frame_id == 'tool'
    assert (vector3(1.0, 2.0, 3.0)._x, vector3(1.0, 2.0, 3.0)._z) == (1.0, 3.0)


def test_time_and_header():
    assert time(NS) == type(time(0))(sec=12, nanosec=345_678_901)
    h = header(NS, 'base_link')
    assert (h.stamp.sec, h.stamp.nanosec, h.frame_id) == (12, 345_678_901, 'base_link')


@pytest.mark.parametrize('make, cls', [(vector3, Vector3), (point, Point)])
def test_vector3_and_point_equal_the_constructor(make, cls, monkeypatch):
    for args in ((), (1.5,), (1.5, -2.25), (1.5, -2.25, 1e300)):
        fields = dict(zip('xyz'[:len(args)], args, strict=True))
        built = make(*args)
        assert built == cls(**fields)
        assert serialize_message(built) == serialize_message(cls(**fields))
    calls = []  # ROS_PYTHON_CHECK_FIELDS=1: the (checking) constructor
    init = cls.__init__
    monkeypatch.setattr(cls, '__init__', lambda self, **kw: calls.append(kw) or init(self, **kw))
    monkeypatch.setattr(messages, '_CHECK_FIELDS', True)
    assert make(1.0, 2.0) == cls(x=1.0, y=2.0)
    assert calls[0] == {'x': 1.0, 'y': 2.0, 'z': 0.0}


def test_a_missing_or_unknown_field_is_refused():
    with pytest.raises(TypeError, match=r"missing \['effort'\]"):
        build(JointState, header=header(0), name=[], position=[], velocity=[])
    with pytest.raises(TypeError, match=r"not fields \['torque'\]"):
        build(Vector3, x=0.0, y=0.0, z=0.0, torque=1.0)


def test_check_fields_uses_the_checking_constructor(monkeypatch):
    # ROS_PYTHON_CHECK_FIELDS=1: rclpy's constructor, which then checks every field
    calls = []
    init = Vector3.__init__
    monkeypatch.setattr(Vector3, '__init__',
                        lambda self, **kw: calls.append(kw) or init(self, **kw))
    monkeypatch.setattr(messages, '_CHECK_FIELDS', True)
    assert build(Vector3, x=1.0, y=2.0, z=3.0) == Vector3(x=1.0, y=2.0, z=3.0)
    assert calls[0] == {'x': 1.0, 'y': 2.0, 'z': 3.0}
    monkeypatch.setattr(messages, '_CHECK_FIELDS', False)
    calls.clear()
    build(Vector3, x=1.0, y=2.0, z=3.0)
    assert calls == []


def test_xy_vectors_take_the_first_two_entries_as_floats():
    import numpy as np

    from haptic_common.messages import point_xy, vector3_xy

    assert vector3_xy(np.array([1.5, -2.0, 9.0])) == Vector3(x=1.5, y=-2.0, z=0.0)
    assert vector3_xy((np.float64(3.0), 4)) == Vector3(x=3.0, y=4.0, z=0.0)
    p = point_xy([0.25, 0.5])
    assert p == Point(x=0.25, y=0.5, z=0.0) and type(p.x) is float
