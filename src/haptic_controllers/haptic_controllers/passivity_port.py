"""The passivity observer and controller of :mod:`haptic_controllers.tdpa` in a controller node.

Both controller nodes hold one :class:`NodePassivity`: it checks the parameters
``passivity_control`` (bool, default false: observe only) and ``passivity_damping_max``
[N m s/rad] of the node's declaration, applies their changes at the next sample, adds the
controller's torque to the law's and fills the ``passivity_*`` fields of ``~/state``
(haptic_msgs/ControllerState).
"""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import JointState

from haptic_common.joints import JointOrderError, joint_state_by_name
from haptic_controllers.tdpa import PassivityState, PortPassivity
from haptic_device_sim.arm import JOINT_NAMES

__all__ = ['NodePassivity']


class NodePassivity:
    """State and message fields of the device-port passivity observer/controller.

    Its parameters (:data:`haptic_controllers.params.PASSIVITY`) are part of the node's
    declaration: the node's :class:`haptic_common.ros_params.NodeParameters` validates them with
    :meth:`check` and hands them over with :meth:`apply_update` at the next sample.
    """

    def __init__(self, node) -> None:
        self._node = node
        self.core: PortPassivity | None = None

    @staticmethod
    def _args(values) -> tuple[bool, float]:
        return bool(values['passivity_control']), float(values['passivity_damping_max'])

    def check(self, values) -> None:
        """Raise TdpaError (a ValueError) when the passivity parameters of ``values`` are bad."""
        PortPassivity(*self._args(values))

    def configure(self, values) -> None:
        """Build the observer/controller from the node's start values."""
        self.core = PortPassivity(*self._args(values))

    def apply_update(self, update) -> None:
        """Apply changed passivity parameters (a :class:`haptic_common.ros_params.Update`)."""
        if update.given('passivity_control', 'passivity_damping_max'):
            self.core.set_params(*self._args(update.values))

    def apply(self, msg: JointState, q: np.ndarray, dq: np.ndarray, torque: np.ndarray,
              dt: float) -> tuple[np.ndarray, PassivityState]:
        """Observe the sample of ``msg`` and return the torque with the controller's added."""
        try:
            (effort,) = joint_state_by_name(msg, JOINT_NAMES, ('effort',))
        except JointOrderError:
            effort = None  # no measured torque this sample
        state = self.core.update(q, dq, effort, dt, torque)
        return torque + state.torque_added, state

    @staticmethod
    def fields(state: PassivityState) -> dict:
        """The passivity fields of a ControllerState."""
        return {'passivity_energy': float(state.energy),
                'passivity_control_active': bool(state.active),
                'passivity_damping': float(state.damping),
                'passivity_dissipated_energy': float(state.dissipated)}
