"""JointState values put in the arm's joint order by name, with a reason when they cannot be."""

from __future__ import annotations

import numpy as np
import pytest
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
