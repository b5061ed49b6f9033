"""The lockstep-device protocol: what LockstepGraph needs of a device, and who provides it."""

from __future__ import annotations

import pytest

from haptic_common.lockstep import LockstepDevice, LockstepError, LockstepGraph, LockstepHold
from haptic_common.testing import private_context


class _Held(LockstepHold):
    def __init__(self, k, pause_at):
        self.k, self.pause_at = k, pause_at


@pytest.mark.parametrize(('k', 'pause_at', 'paused'),
                         [(3, None, False), (2, 3, False), (3, 3, True), (4, 3, True)])
def test_hold_at_the_sample(k, pause_at, paused):
    assert _Held(k, pause_at).paused is paused


def test_a_node_without_the_hooks_is_not_a_device():
    import rclpy

    with private_context() as ctx:
        node = rclpy.create_node('not_a_device', context=ctx)
        try:
            assert not isinstance(node, LockstepDevice)
            with LockstepGraph([node], context=ctx) as graph, \
                    pytest.raises(LockstepError, match='no device node'):
                graph.device  # noqa: B018
        finally:
            node.destroy_node()


def test_a_graph_keeps_its_start_out_of_the_garbage_collector_until_closed():
    """gc.freeze while a graph is open (no full collection of the whole heap stops its loop);
    overlapping graphs: the last one closed unfreezes."""
    import gc

    import rclpy

    with private_context() as ctx:
        node = rclpy.create_node('frozen_start', context=ctx)
        try:
            first = LockstepGraph([node], context=ctx)
            assert gc.get_freeze_count() > 0
            second = LockstepGraph([], context=ctx)
            first.close()
            assert gc.get_freeze_count() > 0  # the second graph is still open
            second.close()
            second.close()  # closing twice changes nothing
            assert gc.get_freeze_count() == 0
        finally:
            node.destroy_node()
