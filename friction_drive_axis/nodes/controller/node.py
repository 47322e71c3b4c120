"""
The PID + IMC controller node ``axis_controller``.

Thin glue around :class:`~friction_drive_axis.nodes.controller.control_loop.ControlLoop`
(sample handling) and the core ``AxisController``:

* subscribes ``enabled`` (the driver's latched state), ``setpoint`` (position = target [m],
  stamp = effective time; reliable, keep-all, transient-local) and ``joint_states``;
* publishes ``joint_command`` (exactly one per state sample, stamped with it, effort = force
  [N]), ``controller_state`` (one record per sample, names = CONTROLLER_STATE_FIELDS) and
  ``/diagnostics`` at 1 Hz;
* services ``~/set_imc`` (SetBool; sets the ``imc.enabled`` parameter), ``~/reset``
  (Trigger: bumpless, reference := measured position, set-point queue cleared) and
  ``~/excite`` (SetBool: start / fade out the ``excitation.*`` signal; refused with the reason
  while the output is off or the reference moves);
* parameters: the shared section (fixed at start-up) and the controller section (live:
  validated by the core's rules, applied at the next sample boundary; ``realtime.*`` fixed).

In realtime the samples do not go through the executor: joint_states is a subscription the
servo path takes from itself (:mod:`friction_drive_axis.nodes.realtime`). In a process of its
own the controller waits for each sample on a servo thread of its own under its
``realtime.*`` options; built with ``composed=True`` (the ``axis_container``) the container's
servo thread calls :meth:`AxisControllerNode.servo_poll` right after the driver's cycle.
Everything else stays on the executor; one lock keeps the threads out of the loop together.
"""

import sys
import time
from typing import List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from friction_drive_axis import cdr
from friction_drive_axis.core.config.controller import ControllerConfig, transport_delay_samples
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.control.loop_check import margin_shortfall
from friction_drive_axis.errors import AxisError
from friction_drive_axis.interface import (CONTROLLER_NODE, CONTROLLER_STATE,
                                           CONTROLLER_STATE_FIELDS, DIAGNOSTICS, ENABLED,
                                           JOINT_COMMAND, JOINT_STATES, LOOP_STATUS,
                                           SETPOINT)
from friction_drive_axis.nodes import messages
from friction_drive_axis.nodes.controller.control_loop import ControlLoop
from friction_drive_axis.nodes.controller.live_gains import LiveGainCheck
from friction_drive_axis.nodes.parameters import NodeConfig, refuse_shared_changes
from friction_drive_axis.nodes.qos import (DIAGNOSTICS_QOS, ENABLED_QOS, LOOP_QOS, RECORD_QOS,
                                           SETPOINT_QOS)
from friction_drive_axis.nodes.realtime.servo_attachment import ServoAttachment
from friction_drive_axis.nodes.realtime.servo_process import ServoProcess
from friction_drive_axis.nodes.realtime.take_only import SampleWait, TakeOnlySubscription
from friction_drive_axis.nodes.spin import spin_node
from friction_drive_axis.timebase import s_to_ns
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger

#: period of /diagnostics [s]
DIAGNOSTICS_PERIOD_S = 1.0
#: the stale check runs this many times per stale_timeout_s
STALE_CHECKS = 5
#: controller parameters fixed at start-up (applied to the process when it starts)
FIXED_PREFIX = 'realtime.'


class AxisControllerNode(ServoAttachment, Node):
    """The ``axis_controller`` node: PID + IMC over joint_states -> joint_command."""

    def __init__(self, composed: bool = False, **kwargs) -> None:
        """
        Build the node: PID + IMC from its parameters.

        In realtime in a process of its own, a servo thread waits for each joint_states sample
        and answers it at once; in the ``axis_container`` the container's servo thread calls
        :meth:`servo_poll` right after the driver's cycle.

        :param composed: run in the ``axis_container`` (its real-time options apply).
        """
        self._waiter: Optional[SampleWait] = None
        self._states: Optional[TakeOnlySubscription] = None
        self._init_servo_attachment(composed)
        super().__init__(CONTROLLER_NODE, **kwargs)
        # parameters
        self._gain_check = LiveGainCheck()  # the core's rules + the loop's stability
        self.params = NodeConfig(self, ControllerConfig, self._gain_check)
        self._gain_check.current = self.params.section
        shortfall = margin_shortfall(self.params.shared, self.params.section)
        if shortfall is not None:  # started as configured; live changes may not make it worse
            self.get_logger().warning(
                f'the configured loop is short of margin: {shortfall}, with a transport delay of '
                f'{transport_delay_samples(self.params.shared, self.params.section.imc)} '
                'period(s) (expect a jitter at rest; fewer periods of delay, e.g. the '
                'axis_container, or lower gains give more)')
        self.add_on_set_parameters_callback(refuse_shared_changes)
        self.add_on_set_parameters_callback(_refuse_realtime_changes)
        self.params.on_change(self._on_config)
        shared: SharedConfig = self.params.shared
        config: ControllerConfig = self.params.section
        self.shared = shared
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # core objects
        self.loop = ControlLoop(shared, config, self._publish_answer)
        self._command_codec = cdr.JointStateEncoder([shared.joint_name, LOOP_STATUS])
        #: the enable token of the driver's state being answered (echoed with the command)
        self._token = 0.0
        self._state_decoder = cdr.JointStateDecoder()
        self._record_codec = cdr.JointStateEncoder(CONTROLLER_STATE_FIELDS)
        # publishers
        self._command_pub = self.create_publisher(JointState, JOINT_COMMAND, LOOP_QOS)
        self._record_pub = self.create_publisher(JointState, CONTROLLER_STATE, RECORD_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._recorded = self.loop.record_state = False
        # subscriptions (enabled first: the executor then takes it before a state sample)
        self.create_subscription(Bool, ENABLED, self._on_enabled, ENABLED_QOS)
        self.create_subscription(JointState, SETPOINT, self._on_setpoint, SETPOINT_QOS)
        if shared.clock_mode == 'lockstep':
            self.create_subscription(JointState, JOINT_STATES, self._on_state, LOOP_QOS,
                                     raw=True)
        else:  # taken by the servo path (servo_poll)
            self._states = TakeOnlySubscription(self, JointState, JOINT_STATES, LOOP_QOS)
        # services
        self.create_service(SetBool, '~/set_imc', self._on_set_imc)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/excite', self._on_excite)
        # timers
        self._stale_timer = self.create_timer(config.stale_timeout_s / STALE_CHECKS,
                                              self._on_stale_timer, clock=steady)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=steady)
        self.get_logger().info(f'{shared.clock_mode} at {shared.rate_hz:g} Hz; '
                               f'{self.loop.ctrl!r}')
        if self._states is not None and not composed:
            self._start_servo(config)

    # -- the realtime sample path --------------------------------------------------------------
    def _start_servo(self, config: ControllerConfig) -> None:
        """Start this process's servo thread: wait for each sample, answer it at once."""
        waiter = self._waiter = SampleWait(self, self._states)

        def wait() -> int:
            waiter.wait()
            return time.monotonic_ns()
        log = self.get_logger()
        servo = ServoProcess(config.realtime, wait, [('controller', self.servo_poll)],
                             log.info, log.warning, self.servo_failed, wake=waiter.wake)
        if config.realtime.gc == 'freeze':
            self.create_timer(config.realtime.gc_period_s, servo.collect_garbage,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.attach_servo(servo, own=True)
        servo.start()

    def servo_poll(self, now_s: float = 0.0) -> None:
        """Take every joint_states sample that arrived and answer each, in order (realtime)."""
        take = self._states.take
        got = take()
        while got is not None:
            self._on_state(got[0])
            got = take()

    def destroy_node(self) -> None:
        """Stop this node's servo thread and destroy what the servo path took from."""
        self._stop_own_servo()
        if self._waiter is not None:
            self._waiter.destroy()
        if self._states is not None:
            self._states.destroy()
        super().destroy_node()

    # -- callbacks -----------------------------------------------------------------------------
    def _publish_answer(self, stamp_ns: int, force_n: float, values: Sequence[float]) -> None:
        # serialised by the fast codec: rclpy's generic serialiser costs ~10x more per sample
        self._command_pub.publish(self._command_codec.encode(
            stamp_ns, (), (), (force_n, self._token)))
        if self._recorded and values:  # someone listens (checked every stale-timer period)
            self._record_pub.publish(self._record_codec.encode(stamp_ns, values))

    def _on_state(self, data: bytes) -> None:
        try:
            state = self._state_decoder(data)
        except AxisError:
            state = None
        with self._lock:
            if state is None or not state.position:
                self.loop.counters['bad_samples'] += 1
                return
            status = len(state.position) > 1 and len(state.effort) > 1  # the LOOP_STATUS entry
            self._token = state.position[1] if status else 0.0
            if status and len(state.velocity) > 1:
                self.loop.zero_offset_m = state.velocity[1]
            self.loop.on_sample(state.stamp_ns, state.position[0], time.monotonic(),
                                state.effort[0] if state.effort else None,
                                state.effort[1] if status else None)

    def _on_enabled(self, msg: Bool) -> None:
        with self._lock:
            self.loop.on_enabled(msg.data)

    def _on_setpoint(self, msg: JointState) -> None:
        try:
            stamp_ns, target, max_v, max_a = messages.read_setpoint(msg)
        except AxisError as err:
            self.loop.counters['rejected_setpoints'] += 1
            self.get_logger().warning(f'set-point rejected: {err}')
            return
        with self._lock:
            refused = self.loop.on_setpoint(stamp_ns, target, max_v, max_a)
        if refused is not None:
            self.get_logger().warning(f'set-point refused: {refused}')

    def _on_stale_timer(self) -> None:
        self._recorded = self._record_pub.get_subscription_count() > 0
        loop = self.loop
        with self._lock:
            loop.record_state = self._recorded
            was = loop.stale
            stale = loop.check_stale(time.monotonic())
        if stale and not was:
            self.get_logger().warning(
                f'stale feedback: no joint_states for {loop.config.stale_timeout_s:g} s; '
                'frozen until samples resume')

    # -- services ------------------------------------------------------------------------------
    def _on_set_imc(self, request: SetBool.Request, response: SetBool.Response):
        result = self.set_parameters([Parameter('imc.enabled', Parameter.Type.BOOL,
                                                bool(request.data))])[0]
        response.success = result.successful
        response.message = (f'IMC {"engaged" if request.data else "disengaged"} from the next '
                            'sample' if result.successful else f'refused: {result.reason}')
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        with self._lock:
            self.loop.request_reset()
        response.success = True
        response.message = ('reset at the next sample: reference := measured position, '
                            'held force kept, set-point queue cleared')
        return response

    def _on_excite(self, request: SetBool.Request, response: SetBool.Response):
        reason = self.loop.request_excitation(bool(request.data))
        exc = self.loop.config.excitation
        response.success = not reason
        if reason:
            response.message = f'refused: {reason}'
        elif request.data:
            amplitude = (f'{exc.force_amplitude_n:g} N on the force output'
                         if exc.injection == 'force'
                         else f'{exc.reference_amplitude_m:g} m on the reference')
            response.message = (f'excitation from the next sample: {exc.signal} {amplitude}, '
                                f'{exc.f_min_hz:g}-{exc.f_max_hz:g} Hz, {exc.duration_s:g} s')
        else:
            response.message = 'excitation fades out from the next sample'
        return response

    # -- parameters ----------------------------------------------------------------------------
    def _on_config(self, shared: SharedConfig, config: ControllerConfig) -> None:
        with self._lock:
            self._gain_check.current = config
            self.loop.reconfigure(config)
        period = config.stale_timeout_s / STALE_CHECKS
        if self._stale_timer.timer_period_ns != s_to_ns(period):
            self._stale_timer.timer_period_ns = s_to_ns(period)

    # -- diagnostics ---------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        loop = self.loop
        with self._lock:
            values = list(loop.diagnostic_values())
            refused = loop.refusals_to_report()
        values.append(('composed', str(self.composed)))
        if self.servo is not None:
            values += self.servo.diagnostic_values()
        if loop.fault is not None:
            level, message = 'error', loop.fault
        elif refused is not None:
            level, message = 'warn', refused
        elif loop.stale:
            level, message = 'warn', 'stale feedback: no joint_states'
        elif loop.driver_enabled is None:
            level, message = 'warn', 'waiting for the driver'
        elif not loop.driver_enabled:
            level, message = 'ok', 'driver disabled: commanding zero'
        else:
            level, message = 'ok', 'controlling'
        self._diag_pub.publish(messages.diagnostic_array(
            self.get_clock().now().nanoseconds, self.get_fully_qualified_name(), 'pid_imc',
            level, message, values))


def _refuse_realtime_changes(params: List[Parameter]) -> SetParametersResult:
    """Refuse a live change of ``realtime.*`` (applied to the process at start-up)."""
    fixed = [p.name for p in params if p.name.startswith(FIXED_PREFIX)]
    if fixed:
        return SetParametersResult(
            successful=False, reason=f'{", ".join(fixed)}: fixed at start-up (the process\'s '
            'scheduling); restart the controller to change it')
    return SetParametersResult(successful=True)


def main(args=None) -> int:
    """Run the controller until SIGINT/SIGTERM."""
    return spin_node(AxisControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
