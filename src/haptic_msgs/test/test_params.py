"""The parameter pattern: declarations, refusals with the reason, pending until the next sample.

The ROS-free half (:mod:`haptic_common.params`) and the rclpy helper
(:mod:`haptic_common.ros_params`) on a small node whose "core" records what it is handed at each
sample. Every node of the workstation uses this helper; the node tests check their cores' rules.
"""

import math

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from haptic_common.params import (
    BOOL,
    DOUBLE,
    DOUBLE_ARRAY,
    INTEGER,
    NUMBER_OR_PAIR,
    STRING,
    NodeParams,
    ParameterError,
    ParamSpec,
)
from haptic_common.params_doc import render, table
from haptic_common.ros_params import NodeParameters, ros_descriptor
from haptic_common.testing import NodeHarness

DECL = NodeParams('probe', (
    ParamSpec('rate', DOUBLE, 1000.0, unit='Hz', minimum=50.0, maximum=10000.0,
              description='loop rate'),
    ParamSpec('K', NUMBER_OR_PAIR, 0.0, unit='N/m', minimum=0.0, dynamic=True,
              description='stiffness per axis'),
    ParamSpec('gain', DOUBLE, 1.0, unit='-', minimum=0.0, min_exclusive=True,
              constraint='< limit', description='gain'),
    ParamSpec('limit', DOUBLE, 10.0, unit='-', description='largest gain'),
    ParamSpec('order', INTEGER, 2, minimum=0, maximum=8, description='filter order'),
    ParamSpec('mode', STRING, 'a', choices=('a', 'b'), description='mode'),
    ParamSpec('friction', DOUBLE_ARRAY, [0.0, 0.0], unit='Nm', length=2, minimum=0.0,
              description='friction per joint'),
    ParamSpec('points', DOUBLE_ARRAY, None, unit='m', multiple_of=2, description='x, y pairs'),
    ParamSpec('limits', DOUBLE_ARRAY, [88.2, 9.8], unit='Nm', read_only=True,
              description='torque limits'),
    ParamSpec('enabled', BOOL, True, description='on'),
))


@pytest.mark.parametrize(('name', 'value', 'reason'), [
    ('K', -5.0, 'K = -5.0 refused: a finite number >= 0 [N/m], or a list of 2 such numbers'),
    ('K', [1.0, 2.0, 3.0], 'list of 2'),
    ('K', math.nan, 'finite'),
    ('gain', 0.0, 'gain = 0.0 refused: a finite number > 0'),
    ('rate', 20.0, '>= 50 and <= 10000 [Hz]'),
    ('rate', 1000, 'a finite number'),  # a static double takes no integer (as rclpy)
    ('order', 2.0, 'an integer'),
    ('mode', 'c', "mode = 'c' refused: one of a, b"),
    ('friction', [0.1], 'a list of 2 elements, each a finite number >= 0 [Nm]'),
    ('friction', [0.1, -0.1], '>= 0'),
    ('points', [0.1, 0.2, 0.3], 'multiple of 2'),
    ('enabled', 1, 'true or false'),
])
def test_a_bad_value_is_refused_with_what_is_allowed(name, value, reason):
    got = DECL.check(name, value)
    assert reason in got, got
    assert got.startswith(f'{name} = ')
    with pytest.raises(ParameterError, match='refused'):
        DECL.validate({name: value})


@pytest.mark.parametrize(('name', 'value'), [
    ('K', 5), ('K', [1.0, 2.0]), ('gain', 1e-9), ('rate', 50.0), ('rate', 10000.0),
    ('order', 0), ('mode', 'b'), ('friction', [0.0, 3.0]), ('points', None), ('points', []),
    ('points', [0.1, 0.2]), ('enabled', False), ('gain', 20.0),  # 'gain < limit': the core's
])
def test_an_allowed_value_passes(name, value):
    assert DECL.check(name, value) == ''


def test_declaration_order_defaults_and_unknown_names():
    assert DECL.names()[:3] == ('rate', 'K', 'gain')
    assert DECL.defaults()['friction'] == [0.0, 0.0]
    assert DECL.validate({'K': [1, 2]})['K'] == [1, 2]
    with pytest.raises(ParameterError, match='not a parameter of probe'):
        DECL.validate({'stiffness': 1.0})
    with pytest.raises(ValueError, match='declared twice'):
        NodeParams('x', (DECL['rate'], DECL['rate']))
    with pytest.raises(ValueError, match='default of rate = 1.0 refused'):
        ParamSpec('rate', DOUBLE, 1.0, minimum=50.0)


def test_descriptor_carries_description_unit_range_and_read_only():
    d = ros_descriptor(DECL['rate'])
    assert d.description == 'loop rate [Hz]' and not d.read_only
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (
        50.0, 10000.0)
    assert ros_descriptor(DECL['order']).integer_range[0].to_value == 8
    assert ros_descriptor(DECL['limits']).read_only
    assert ros_descriptor(DECL['K']).dynamic_typing
    assert not ros_descriptor(DECL['gain']).floating_point_range  # one-sided: the spec checks it
    assert ros_descriptor(DECL['mode']).additional_constraints == 'a | b'


def test_table_and_markers():
    text = table(DECL)
    assert text.splitlines()[0].startswith('| Name | Type | Default | Unit | Range / choices')
    assert '| `rate` | double | `1000.0` | Hz | 50 .. 10000 |  | loop rate |' in text
    assert '| `gain` | double | `1.0` | - | > 0; < limit |' in text
    assert '| `points` | double[] | `(unset)` |' in text
    assert '| `limits` | double[] | `[88.2, 9.8]` | Nm |  | yes |' in text
    doc = 'a\n<!-- params:begin probe -->\nold\n<!-- params:end probe -->\nb\n'
    new = render(doc, {'probe': DECL})
    assert new == ('a\n<!-- params:begin probe -->\n' + text + '<!-- params:end probe -->\nb\n')
    assert render(new, {'probe': DECL}) == new
    with pytest.raises(KeyError, match='no such node'):
        render(doc.replace('probe', 'other'), {'probe': DECL})


class ProbeNode(Node):
    """A node whose core is a list of what it was handed, sample by sample."""

    def __init__(self, **kwargs) -> None:
        super().__init__('probe', **kwargs)
        self.params = NodeParameters(self, DECL, check=self._check)
        self.core = dict(self.params.values)
        self.handed: list[dict] = []

    @staticmethod
    def _check(values, changes):  # noqa: ARG004
        if values['gain'] >= values['limit']:
            raise ValueError(f'gain must be < limit ({values["limit"]}), got {values["gain"]}')
        return values['gain'] / values['limit']

    def sample(self) -> None:
        update = self.params.take()
        if update is not None:
            self.core.update(update.changes)
            self.handed.append(dict(update.changes))


@pytest.fixture
def node():
    with NodeHarness() as h:
        yield h.add(ProbeNode)


def _set(node, **values):
    return node.set_parameters([Parameter(k, value=v) for k, v in values.items()])


def test_accepted_values_are_pending_until_the_next_sample(node):
    assert all(r.successful for r in _set(node, gain=2.0, friction=[0.1, 0.2]))
    assert node.get_parameter('gain').value == 2.0
    assert node.core['gain'] == 1.0 and node.params['gain'] == 1.0  # not applied yet
    assert node.params.pending
    assert all(r.successful for r in _set(node, gain=3.0))
    node.sample()
    assert node.handed == [{'gain': 3.0, 'friction': [0.1, 0.2]}]  # once, the newest value
    assert node.core['gain'] == 3.0 and node.params['gain'] == 3.0
    assert not node.params.pending
    node.sample()
    assert len(node.handed) == 1  # nothing new: nothing handed


def test_a_refused_value_gives_the_reason_and_keeps_the_old_one(node):
    (result,) = _set(node, K=-5.0)
    assert not result.successful
    assert result.reason.startswith('K = -5.0 refused: a finite number >= 0 [N/m]')
    (result,) = _set(node, gain=20.0)  # the node's own rule, checked on the candidate set
    assert not result.successful and result.reason == 'gain must be < limit (10.0), got 20.0'
    assert node.get_parameter('gain').value == 1.0 and node.get_parameter('K').value == 0.0
    node.sample()
    assert node.handed == [] and not node.params.pending
    assert _set(node, limit=30.0)[0].successful  # the candidate set includes the pending value
    assert _set(node, gain=20.0)[0].successful
    node.sample()
    assert node.core['gain'] == 20.0 and node.params.take() is None


def test_the_check_result_is_handed_over(node):
    assert _set(node, gain=5.0)[0].successful
    node.sample()
    assert node.params.values['gain'] == 5.0
    assert _set(node, limit=20.0)[0].successful
    update = node.params.take()
    assert update.checked == pytest.approx(0.25) and update.changed('limit')
    assert not update.changed('gain') and update.previous['limit'] == 10.0


def test_read_only_is_refused(node):
    (result,) = _set(node, limits=[1.0, 1.0])
    assert not result.successful and 'read-only' in result.reason
    assert node.params['limits'] == [88.2, 9.8] and not node.params.pending


def test_other_parameters_of_the_node_are_left_alone(node):
    assert _set(node, use_sim_time=False)[0].successful
    assert not node.params.pending


def test_bad_start_values_are_refused_with_the_reason():
    with NodeHarness() as h:
        with pytest.raises(ParameterError, match='K = -2.0 refused'):
            h.add(ProbeNode, parameter_overrides=[Parameter('K', value=-2.0)])
        with pytest.raises(ValueError, match='gain must be < limit'):
            h.add(ProbeNode, parameter_overrides=[Parameter('gain', value=11.0)])
        node = h.add(ProbeNode, parameter_overrides=[Parameter('points', value=[0.1, 0.2])])
        assert node.params['points'] == [0.1, 0.2] and node.params['K'] == 0.0


def test_immediate_parameters_are_applied_when_set():
    seen = []

    class Timed(Node):
        def __init__(self, **kwargs):
            super().__init__('timed', **kwargs)
            self.params = NodeParameters(self, DECL, immediate=('rate',),
                                         on_immediate=seen.append)

    with NodeHarness() as h:
        node = h.add(Timed)
        assert _set(node, rate=500.0, gain=2.0)[0].successful
        assert seen == [{'rate': 500.0}] and node.params['rate'] == 500.0
        update = node.params.take()
        assert update.changes == {'gain': 2.0} and update.values['rate'] == 500.0
