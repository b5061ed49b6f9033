"""JointState values put in the arm's joint order by name, with a reason when they cannot be."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import JointState

from haptic_common import ros_util
from haptic_common.joints import JointOrderError, joint_state_by_name, values_by_name

ARM = ('joint1', 'joint2')


def test_arm_order_passes_and_other_orders_are_reordered():
    msg = JointState(name=['joint2', 'joint1'], position=[0.2, 0.1], velocity=[-2.0, -1.0])
    q, dq = joint_state_by_name(msg, ARM)
    np.testing.assert_array_equal(q, [0.1, 0.2])
    np.testing.assert_array_equal(dq, [-1.0, -2.0])
    msg = JointState(name=list(ARM), position=[0.1, 0.2], velocity=[1.0, 2.0], effort=[3.0, 4.0])
    (effort,) = joint_state_by_name(msg, ARM, ('effort',))
    np.testing.assert_array_equal(effort, [3.0, 4.0])


def test_extra_joints_are_skipped_unless_exact():
    names, values = ['gripper', 'joint2', 'joint1'], [9.0, 2.0, 1.0]
    np.testing.assert_array_equal(values_by_name(names, values, ARM), [1.0, 2.0])
    with pytest.raises(JointOrderError, match=r"does not have, \['gripper'\]"):
        values_by_name(names, values, ARM, exact=True)


@pytest.mark.parametrize(
    ('names', 'values', 'word'),
    [
        (['joint1', 'joint1'], [1.0, 2.0], 'more than once'),
        (['joint1', 'elbow'], [1.0, 2.0], r"lacks the joints \['joint2'\]"),
        (['joint1', 'joint2'], [1.0], '1 effort for 2 joints'),
        ([], [1.0, 2.0], 'lacks the joints'),
    ],
)
def test_bad_names_or_lengths_are_refused_with_reason(names, values, word):
    with pytest.raises(JointOrderError, match=word):
        values_by_name(names, values, ARM, field='effort', exact=True)


def test_no_names_mean_the_arm_order_when_allowed():
    np.testing.assert_array_equal(values_by_name([], [1.0, 2.0], ARM, unnamed=True), [1.0, 2.0])
    with pytest.raises(JointOrderError, match='3 values for 2 joints'):
        values_by_name([], [1.0, 2.0, 3.0], ARM, unnamed=True)


def test_ros_util_offers_the_same_helper():
    assert ros_util.joint_state_by_name is joint_state_by_name
    assert ros_util.JointOrderError is JointOrderError


_value = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10**6, 10**6)


@settings(max_examples=80, deadline=None)
@given(n=st.integers(1, 4), data=st.data(), as_message=st.booleans())
def test_the_arm_order_fast_path_gives_the_general_paths_arrays(n, data, as_message):
    # A message already in the arm's order is read without computing a reordering; the arrays
    # must be those of values_by_name (the general path): the same float64 bits, fresh copies.
    arm = tuple(f'joint{i + 1}' for i in range(n))
    fields = {f: data.draw(st.lists(_value, min_size=n, max_size=n)) for f in
              ('position', 'velocity', 'effort')}
    if as_message and n == 2:  # a JointState holds array('d')
        msg = JointState(name=list(arm), **{f: [float(v) for v in vs]
                                            for f, vs in fields.items()})
    else:  # anything with the fields (lists, ints included)
        msg = SimpleNamespace(name=list(arm), **fields)
    got = joint_state_by_name(msg, arm, ('position', 'velocity', 'effort'))
    for f, array in zip(('position', 'velocity', 'effort'), got, strict=True):
        expected = values_by_name(msg.name, getattr(msg, f), arm, field=f)
        assert array.dtype == np.float64 and array.shape == (n,)
        assert array.tobytes() == expected.tobytes()
        assert not np.shares_memory(array, np.asarray(getattr(msg, f)))


def test_the_arm_order_with_a_short_array_is_refused_as_by_the_general_path():
    msg = JointState(name=list(ARM), position=[0.1, 0.2], velocity=[1.0])
    with pytest.raises(JointOrderError, match='1 velocity for 2 joints'):
        joint_state_by_name(msg, ARM)
