"""force_sensor node: raw strain-gauge voltages -> calibrated, filtered force in base_link.

Per sample t_k, when ``/force_sensor/raw`` and ``/joint_states`` of that stamp have both arrived
(exact-time synchronisation):

1. ``F_m,i = (v_i - offset_v_i) / gain_v_per_n_i`` per channel (Wen's thesis, section 5.2), in the
   tool frame; it is the force the device applies to the hand (the project's sign convention);
2. Butterworth low-pass of order ``filter_order`` (0 = off) and cut-off ``cutoff_hz`` at
   ``sample_rate`` (thesis section 4.6, eq 4.12, Tables 4.1 and 5.4), started at steady state on
   the first sample;
3. rotation tool -> base_link with ``theta1 + theta2`` (eq 5.7 and eq 5.8 with its erratum):
   ``F_x = F_mx cos(phi) - F_my sin(phi)``, ``F_y = F_mx sin(phi) + F_my cos(phi)``,
   ``phi = theta1 + theta2``;
4. ``/force_sensor/wrench`` (geometry_msgs/WrenchStamped, frame ``base_link``, stamp t_k).

Services: ``~/tare`` (std_srvs/Trigger): offsets = mean voltage of the last ``tare_samples``
readings, which must have been taken unloaded; ``~/calibrate`` (haptic_msgs/srv/Calibrate):
least-squares fit of known loads and mean readings, applied, optionally saved as a params file
that the ``calibration_file`` parameter (or ``--params-file``) loads next time.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from geometry_msgs.msg import Wrench, WrenchStamped
from haptic_msgs.msg import AnalogReading
from haptic_msgs.srv import Calibrate
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from haptic_common import intra
from haptic_common.filters import (
    ButterworthLowPass,
    FilterConfigError,
    validate_filter_params,
)
from haptic_common.joints import JointOrderError, joint_state_by_name
from haptic_common.linalg import all_finite
from haptic_common.messages import build, header, vector3
from haptic_common.readiness import add_ready_service
from haptic_common.ros_params import NodeParameters
from haptic_common.ros_util import (
    PUBLISHER_DEPTH,
    refuse_unnamed_parameters,
    run_node,
)
from haptic_common.timing import ExactTimeSync
from haptic_device_sim.arm import BASE_FRAME, JOINT_NAMES
from hil_bridge.calibration import (
    Calibration,
    fit_calibration,
    load_calibration,
    save_calibration,
)
from hil_bridge.errors import SignalLayerError
from hil_bridge.params import FORCE_SENSOR

__all__ = ['ForceSensorNode', 'main']

NODE_NAME = 'force_sensor'
SYNC_INPUTS = ('raw', 'joint_states')


class ForceSensorNode(Node):
    """Calibration, Butterworth filter and tool->base_link rotation of the force sensor."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        refuse_unnamed_parameters(self)
        add_ready_service(self)  # ~/ready: haptic_common.readiness
        try:
            self.params = NodeParameters(self, FORCE_SENSOR, check=self._check)
            path = self.params['calibration_file']
            if path:
                loaded = load_calibration(path)
                for result in self.set_parameters([
                    Parameter('calibration.gain_v_per_n', value=list(loaded.gain_v_per_n)),
                    Parameter('calibration.offset_v', value=list(loaded.offset_v)),
                ]):
                    if not result.successful:
                        raise SignalLayerError(f'{path}: {result.reason}')
                self.params.take()  # no sample yet: the loaded calibration applies at once
                self.get_logger().info(f'calibration loaded from {path}')
        except SignalLayerError as exc:
            raise SignalLayerError(f'force_sensor: invalid parameters: {exc}') from exc
        values = self.params.values
        self._calibration = self._make_calibration(values)
        self._filter: ButterworthLowPass | None = None
        self._recent: deque[np.ndarray] = deque(maxlen=int(values['tare_samples']))
        self._channel_names: tuple[str, ...] = ()
        self._channel_names_seen = None  # the list they were made of

        self._pub = intra.create_publisher(self, WrenchStamped, 'force_sensor/wrench',
                                           PUBLISHER_DEPTH)
        self._sync = ExactTimeSync(SYNC_INPUTS, self._on_sample)
        intra.create_subscription(self, AnalogReading, 'force_sensor/raw', self._on_raw, 10,
                                  stamped=True)
        intra.create_subscription(self, JointState, 'joint_states', self._on_joint_states, 10,
                                  stamped=True)
        self.create_service(Trigger, '~/tare', self._on_tare)
        self.create_service(Calibrate, '~/calibrate', self._on_calibrate)
        self.samples = 0
        self.dropped = 0

    # -- parameters ----------------------------------------------------------------------------

    @staticmethod
    def _make_calibration(values: dict) -> Calibration:
        return Calibration(
            tuple(float(g) for g in values['calibration.gain_v_per_n']),
            tuple(float(o) for o in values['calibration.offset_v']),
        )

    def _check(self, values: dict, changes: dict) -> None:  # noqa: ARG002
        """Refuse filter settings beyond Nyquist and a calibration that cannot be inverted."""
        try:
            validate_filter_params(
                int(values['filter_order']), float(values['cutoff_hz']),
                float(values['sample_rate']))
            self._make_calibration(values)
        except (FilterConfigError, TypeError) as exc:
            raise SignalLayerError(str(exc)) from exc

    def _apply_pending(self) -> None:
        update = self.params.take()
        if update is None:
            return
        values = update.values
        self._calibration = self._make_calibration(values)
        if self._filter is not None and update.changed('filter_order', 'cutoff_hz',
                                                       'sample_rate'):
            self._filter.set_params(
                int(values['filter_order']), float(values['cutoff_hz']),
                float(values['sample_rate']))
        if update.changed('tare_samples'):
            self._recent = deque(self._recent, maxlen=int(values['tare_samples']))

    # -- loop ----------------------------------------------------------------------------------

    def _on_raw(self, msg: AnalogReading, stamp: int) -> None:
        self._sync.add('raw', stamp, msg)

    def _on_joint_states(self, msg: JointState, stamp: int) -> None:
        self._sync.add('joint_states', stamp, msg)

    def _joint_angles(self, msg: JointState) -> np.ndarray | None:
        try:
            return joint_state_by_name(msg, JOINT_NAMES, ('position',))[0]
        except JointOrderError:
            return None

    def _on_sample(self, stamp_ns: int, inputs: dict) -> None:
        self._apply_pending()
        raw: AnalogReading = inputs['raw']
        volts = np.asarray(raw.voltage, dtype=float)
        q = self._joint_angles(inputs['joint_states'])
        cal = self._calibration
        if q is None or volts.size != cal.n_channels or not all_finite(volts):
            self.dropped += 1
            self.get_logger().error(
                f'sample {stamp_ns} ns dropped: {volts.size} channels for a calibration of '
                f'{cal.n_channels}, finite={bool(np.isfinite(volts).all())}, joint angles '
                f'{"missing" if q is None else "ok"}', throttle_duration_sec=1.0)
            return
        if raw.channel_names != self._channel_names_seen:  # the ~/calibrate check's names
            self._channel_names_seen = list(raw.channel_names)
            self._channel_names = tuple(raw.channel_names)
        self._recent.append(volts)
        force_tool = cal.force(volts)
        if self._filter is None or self._filter.n_channels != force_tool.size:
            self._filter = ButterworthLowPass(
                int(self.params['filter_order']), float(self.params['cutoff_hz']),
                float(self.params['sample_rate']), n_channels=force_tool.size)
            self._filter.reset(force_tool)
        f = self._filter.update(force_tool).tolist()
        fx, fy = f[0], f[1]
        phi = float(q[0] + q[1])
        c, s = math.cos(phi), math.sin(phi)
        force = vector3(c * fx - s * fy,  # eq 5.7
                        s * fx + c * fy)  # eq 5.8 (erratum: sin with F_mx, cos with F_my)
        self._pub.publish(build(WrenchStamped, header=header(stamp_ns, BASE_FRAME),
                                wrench=build(Wrench, force=force, torque=vector3())))
        self.samples += 1

    # -- services ------------------------------------------------------------------------------

    def _on_tare(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        n = int(self.params['tare_samples'])
        if len(self._recent) < n:
            response.success = False
            response.message = (
                f'tare needs the last {n} readings (tare_samples), only {len(self._recent)} '
                'received so far')
            return response
        tared = self._calibration.tared(np.array(self._recent))
        result = self.set_parameters(
            [Parameter('calibration.offset_v', value=list(tared.offset_v))])[0]
        response.success = result.successful
        response.message = (
            f'offsets set to {list(tared.offset_v)} V from the mean of {n} readings'
            if result.successful else result.reason)
        return response

    def _on_calibrate(
        self, request: Calibrate.Request, response: Calibrate.Response
    ) -> Calibrate.Response:
        names = list(request.channel_names)
        n_channels = len(names) or self._calibration.n_channels
        try:
            if self._channel_names and names and tuple(names) != self._channel_names:
                raise SignalLayerError(
                    f'channel names {names} differ from the sensor\'s {list(self._channel_names)}')
            if n_channels != self._calibration.n_channels:
                raise SignalLayerError(
                    f'{n_channels} channels given, the sensor has {self._calibration.n_channels}')
            cal = fit_calibration(
                list(request.known_force_n), list(request.mean_voltage_v),
                channel_names=names, n_channels=n_channels)
        except SignalLayerError as exc:
            response.success = False
            response.message = str(exc)
            return response
        result = self.set_parameters([
            Parameter('calibration.gain_v_per_n', value=list(cal.gain_v_per_n)),
            Parameter('calibration.offset_v', value=list(cal.offset_v)),
        ])
        refused = [r.reason for r in result if not r.successful]
        response.gain_v_per_n = list(cal.gain_v_per_n)
        response.offset_v = list(cal.offset_v)
        response.r_squared = list(cal.r_squared)
        if refused:
            response.success = False
            response.message = '; '.join(refused)
            return response
        response.success = True
        response.message = 'calibration applied'
        if request.save_path:
            try:
                path = save_calibration(cal, request.save_path, self.get_name())
            except SignalLayerError as exc:
                response.success = False
                response.message = f'calibration applied but not saved: {exc}'
                return response
            response.message = f'calibration applied and written to {path}'
        return response


def main(args: list[str] | None = None) -> None:
    """Run the force_sensor node until SIGINT or SIGTERM."""
    run_node(ForceSensorNode, args, sim_clock_topic='joint_states')


if __name__ == '__main__':
    main()

