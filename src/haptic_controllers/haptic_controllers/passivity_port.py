"""The passivity observer and controller of :mod:`haptic_controllers.tdpa` in a controller node.

Both controller nodes hold one :class:`NodePassivity`: it declares the parameters
``passivity_control`` (bool, default false: observe only) and ``passivity_damping_max``
[N m s/rad], validates changes (applied at the next sample), adds the controller's torque to the
law's and fills the ``passivity_*`` fields of ``~/state`` (haptic_msgs/ControllerState).
"""

from __future__ import annotations

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import JointState

from haptic_common.joints import JointOrderError, joint_state_by_name
from haptic_common.ros_util import descriptor
from haptic_controllers.tdpa import DEFAULT_DAMPING_MAX, PassivityState, PortPassivity, TdpaError
from haptic_device_sim.arm import JOINT_NAMES

__all__ = ['NodePassivity']


class NodePassivity:
    """Parameters, state and message fields of the device-port passivity observer/controller."""

    def __init__(self, node) -> None:
        node.declare_parameter('passivity_control', False, descriptor(
            'time-domain passivity controller at the device port (Hannaford and Ryu 2002): '
            'variable joint damping while the observed energy is negative'))
        node.declare_parameter('passivity_damping_max', DEFAULT_DAMPING_MAX, descriptor(
            'largest damping of the passivity controller [N m s/rad] (> 0)'))
        self.core = PortPassivity(bool(node.get_parameter('passivity_control').value),
                                  float(node.get_parameter('passivity_damping_max').value))
        self._pending: tuple[bool, float] | None = None
        self._node = node
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, parameters) -> SetParametersResult:
        control, cap = self._pending or (self.core.control, self.core.damping_max)
        seen = False
        for p in parameters:
            if p.name == 'passivity_control':
                control, seen = bool(p.value), True
            elif p.name == 'passivity_damping_max':
                cap, seen = p.value, True
        if not seen:
            return SetParametersResult(successful=True)
        try:
            PortPassivity(control, float(cap))
        except (TdpaError, TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending = (control, float(cap))
        return SetParametersResult(successful=True)

    def apply(self, msg: JointState, q: np.ndarray, dq: np.ndarray, torque: np.ndarray,
              dt: float) -> tuple[np.ndarray, PassivityState]:
        """Observe the sample of ``msg`` and return the torque with the controller's added."""
        if self._pending is not None:
            self.core.set_params(*self._pending)
            self._pending = None
        try:
            (effort,) = joint_state_by_name(msg, JOINT_NAMES, ('effort',))
        except JointOrderError:
            effort = None  # no measured torque this sample
        state = self.core.update(q, dq, effort, dt, torque)
        return torque + state.torque_added, state

    @staticmethod
    def fill(st, state: PassivityState) -> None:
        """Set the passivity fields of a ControllerState."""
        st.passivity_energy = float(state.energy)
        st.passivity_control_active = bool(state.active)
        st.passivity_damping = float(state.damping)
        st.passivity_dissipated_energy = float(state.dissipated)
