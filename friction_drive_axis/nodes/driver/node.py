"""
The hardware driver node ``axis_driver``: a backend behind joint_states / joint_command.

Thin glue around :class:`~friction_drive_axis.nodes.driver.servo_loop.ServoLoop` (the tick logic)
and the backend from ``hardware.make_backend`` (``sim`` or ``can``: this file does not change
between them). Topics, services and clock modes are documented in the README; in short:

* publishes ``joint_states`` (one per tick), ``enabled`` (latched, on every change), ``/clock``
  (lockstep: t_k of the tick just published), ``/diagnostics`` and, for a simulated backend with
  ``publish_true_state``, ``~/sim/true_state`` (the carriage's true state, one per tick);
* subscribes ``joint_command`` (effort = force [N], stamp = the state it answers);
* services ``~/enable`` (SetBool), ``~/estop``, ``~/reset_fault``, ``~/set_zero`` (Trigger);
  every refusal is a clean response with ``success = False`` and the reason;
* parameter ``sim.fault``: a fault injected into the backend's simulated device, at start-up
  (before the backend opens) and on every set (``AxisBackend.inject_fault``); refused with the
  reason by a backend without one. A backend that cannot open ends the process with one
  sentence and exit code 1.

In lockstep the first tick waits until the loop partners are matched - the controller's
joint_command publisher, a subscriber of ``enabled``, ``start_subscribers`` joint_states
subscribers (the controller, plus a recorder or a test that must see t = 0) and every discovered
joint_states (and ``~/sim/true_state``) subscriber - and the match has been stable for
:data:`DISCOVERY_SETTLE_S`. Sim time
does not run before tick 0, so waiting costs nothing. (Discovery between a new process and one
that started earlier can take one Fast DDS announcement period, ~3 s: without
``start_subscribers`` an earlier reader could miss the first ticks.)
"""

import math
import sys
import time
from typing import List, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from friction_drive_axis import cdr
from friction_drive_axis.core.config.driver import (check_driver, DriverConfig, split_fault,
                                                    watchdog_timeout_s)
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.errors import AxisError, BackendError
from friction_drive_axis.hardware.backend import Feedback
from friction_drive_axis.hardware.registry import make_backend
from friction_drive_axis.interface import (CLOCK, DIAGNOSTICS, DRIVER_NODE, ENABLED, JOINT_COMMAND,
                                           JOINT_STATES, LOOP_STATUS, SIM_TRUE_STATE)
from friction_drive_axis.nodes import messages
from friction_drive_axis.nodes.closing import ClosingNode
from friction_drive_axis.nodes.driver.commander import read_command
from friction_drive_axis.nodes.driver.servo_loop import ServoLoop
from friction_drive_axis.nodes.parameters import NodeConfig
from friction_drive_axis.nodes.qos import (CLOCK_QOS, DIAGNOSTICS_QOS, ENABLED_QOS, LOOP_QOS,
                                           TRUE_STATE_QOS)
from friction_drive_axis.nodes.spin import spin_node
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger

#: period of the housekeeping timer: discovery, coarse watchdog, re-publish, diagnostics [s]
HOUSEKEEPING_S = 0.01
#: lockstep: the match must be stable this long before tick 0 [s]
DISCOVERY_SETTLE_S = 0.3
#: driver parameters that may change while running; every other one is fixed at start-up
LIVE_PARAMETERS = ('watchdog_timeout_s', 'lockstep_watchdog_timeout_s', 'force_limit_n',
                   'diagnostics_period_s', 'sim.fault')
#: the parameter that injects a fault into a simulated device
FAULT_PARAMETER = 'sim.fault'
#: loop counters always present in the diagnostics
LOOP_COUNTERS = ('commands', 'late_commands', 'stale_commands', 'ignored_commands',
                 'foreign_commands', 'bad_commands', 'republished', 'backend_errors')


class AxisDriverNode(ClosingNode):
    """The ``axis_driver`` node: one axis backend, ticked in lockstep or in real time."""

    def __init__(self, **kwargs) -> None:
        super().__init__(DRIVER_NODE, **kwargs)
        # parameters
        self.params = NodeConfig(self, DriverConfig, check_driver)
        self._fixed = set(self.params.parameter_values()) - set(LIVE_PARAMETERS)
        self.add_on_set_parameters_callback(self._refuse_fixed)
        self.params.on_change(self._on_config)
        shared: SharedConfig = self.params.shared
        config: DriverConfig = self.params.section
        self.shared = shared
        self.lockstep = shared.clock_mode == 'lockstep'
        self._diag_period_s = config.diagnostics_period_s
        self._start_enabled = config.start_enabled
        self._start_subscribers = config.start_subscribers
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        # core objects
        self.backend = make_backend(shared, config)
        self.backend.inject_fault(*split_fault(config.sim.fault))  # before the device starts
        self.add_on_set_parameters_callback(self._check_fault)
        self.add_post_set_parameters_callback(self._inject_fault)
        self.backend.open()
        self.loop = ServoLoop(self.backend, self.lockstep, self._now_ns, self._publish_state,
                              self._publish_enabled)
        self._state_codec = cdr.JointStateEncoder([shared.joint_name])
        self._loop_codec = cdr.JointStateEncoder([shared.joint_name, LOOP_STATUS])
        self._command_decoder = cdr.JointStateDecoder()
        self._settled_since = None
        self._fine_active = False
        self._clock_listeners = False
        self._truth_listeners = False
        self._next_diag_s = time.monotonic() + self._diag_period_s
        self._diag_tick = 0
        self._diag_s = time.monotonic()
        # publishers
        self._state_pub = self.create_publisher(JointState, JOINT_STATES, LOOP_QOS)
        self._enabled_pub = self.create_publisher(Bool, ENABLED, ENABLED_QOS)
        self._clock_pub = (self.create_publisher(ClockMsg, CLOCK, CLOCK_QOS)
                           if self.lockstep else None)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._truth_pub = (self.create_publisher(JointState, SIM_TRUE_STATE, TRUE_STATE_QOS)
                           if self.backend.publishes_truth else None)
        # subscriptions
        self._command_sub = self.create_subscription(JointState, JOINT_COMMAND,
                                                     self._on_command, LOOP_QOS, raw=True)
        # services
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.create_service(Trigger, '~/estop', self._on_estop)
        self.create_service(Trigger, '~/reset_fault', self._on_reset_fault)
        self.create_service(Trigger, '~/set_zero', self._on_set_zero)
        # timers (steady clock: wall time that never jumps)
        self._servo_timer = self.create_timer(shared.dt_s, self._on_servo_timer,
                                              clock=self._steady, autostart=False)
        self._watchdog_timer = self.create_timer(shared.dt_s, self._on_fine_watchdog,
                                                 clock=self._steady, autostart=False)
        self.create_timer(HOUSEKEEPING_S, self._on_housekeeping, clock=self._steady)
        self.get_logger().info(
            f'{self.backend.name} backend, {shared.clock_mode} at {shared.rate_hz:g} Hz, '
            f'watchdog {self.backend.watchdog_timeout_s:g} s'
            + (f', true state on {self._truth_pub.topic_name}' if self._truth_pub else '')
            + (', waiting for the controller' if self.lockstep else ''))
        if not self.lockstep:
            self._start()

    # -- clock and publishing ------------------------------------------------------------------
    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _publish_state(self, t_ns: int, fb: Feedback) -> None:
        # serialised by the fast codec: rclpy's generic serialiser costs ~10x more per tick
        self._state_pub.publish(self._loop_codec.encode(
            t_ns, (fb.position_m, float(self.loop.token)),
            (fb.velocity_m_s, self.backend.zero_offset_m),
            (fb.applied_force_n, self.backend.force_limit_n)))
        truth = fb.truth
        if truth is not None and self._truth_listeners:  # like /clock: only when listened to
            self._truth_pub.publish(self._state_codec.encode(
                t_ns, (truth.position_m,), (truth.velocity_m_s,), (truth.friction_n,)))
        if self._clock_listeners:  # /clock only when someone listens (checked every 10 ms)
            self._clock_pub.publish(cdr.encode_clock(t_ns))

    def _publish_enabled(self, enabled: bool) -> None:
        self._enabled_pub.publish(Bool(data=enabled))
        fault = self.backend.fault
        if fault:  # a fault (watchdog, estop, limit, device) is an error a user must see
            self.get_logger().error(f'output disabled (fault: {fault})')
        else:
            self.get_logger().info('output enabled' if enabled else 'output disabled')

    def _update_timers(self) -> None:
        """Run the servo timer exactly when the loop needs it."""
        needed = self.loop.timer_needed
        if needed and self._servo_timer.is_canceled():
            self._servo_timer.reset()
        elif not needed and not self._servo_timer.is_canceled():
            self._servo_timer.cancel()

    # -- start-up ------------------------------------------------------------------------------
    def _partners_matched(self) -> bool:
        states = self._state_pub.get_subscription_count()
        truth = self._truth_pub
        return (self._command_sub.get_publisher_count() >= 1
                and states >= self._start_subscribers
                and self._enabled_pub.get_subscription_count() >= 1
                and states >= self.count_subscribers(JOINT_STATES)
                and (truth is None or truth.get_subscription_count()
                     >= self.count_subscribers(truth.topic_name)))

    def _start(self) -> None:
        now = time.monotonic()
        self.loop.start(now, self._start_enabled, arm=self.lockstep)
        self._update_timers()
        self.get_logger().info(f'tick 0 ({self.shared.clock_mode})')

    # -- callbacks -----------------------------------------------------------------------------
    def _on_servo_timer(self) -> None:
        now = time.monotonic()
        self.loop.cycle(now)
        if not self.lockstep and now >= self._next_diag_s:
            self._publish_diagnostics(now)
        self._update_timers()

    def _on_command(self, data: bytes) -> None:
        command = read_command(self._command_decoder, data)
        if command is None:
            self.loop.counters['bad_commands'] += 1
            return
        self.loop.command(*command[:2], time.monotonic(), command[2])
        if self.lockstep and self.loop.waiting is False:
            self._update_timers()

    def _on_housekeeping(self) -> None:
        now = time.monotonic()
        loop = self.loop
        self._clock_listeners = (self._clock_pub is not None
                                 and self._clock_pub.get_subscription_count() > 0)
        self._truth_listeners = (self._truth_pub is not None
                                 and self._truth_pub.get_subscription_count() > 0)
        if not loop.started:
            if self._partners_matched():
                if self._settled_since is None:
                    self._settled_since = now
                elif now - self._settled_since >= DISCOVERY_SETTLE_S:
                    self._start()
            else:
                self._settled_since = None
            return
        deadline = loop.watchdog_deadline_s
        if deadline is not None and deadline - now < 2.0 * HOUSEKEEPING_S:
            if not self._fine_active:  # check every servo period near the deadline
                self._fine_active = True
                self._watchdog_timer.reset()
        loop.check_watchdog(now)
        if loop.republish_due(now):
            loop.republish(now)
        if (self.lockstep or self._servo_timer.is_canceled()) and now >= self._next_diag_s:
            self._publish_diagnostics(now)
        self._update_timers()

    def _on_fine_watchdog(self) -> None:
        now = time.monotonic()
        loop = self.loop
        loop.check_watchdog(now)
        deadline = loop.watchdog_deadline_s
        if deadline is None or deadline - now >= 2.0 * HOUSEKEEPING_S:
            self._fine_active = False
            self._watchdog_timer.cancel()
        self._update_timers()

    # -- services ------------------------------------------------------------------------------
    def _on_enable(self, request: SetBool.Request, response: SetBool.Response):
        now = time.monotonic()
        try:
            if request.data:
                changed = self.loop.enable(now)
                response.message = 'enabled' if changed else 'already enabled'
            else:
                self.loop.disable(now)
                response.message = 'disabled'
            response.success = True
        except AxisError as err:
            response.success = False
            response.message = f'refused: {err}'
        self._update_timers()
        return response

    def _on_estop(self, request: Trigger.Request, response: Trigger.Response):
        self.loop.estop(time.monotonic())
        self._update_timers()
        response.success = True
        response.message = 'estop: output zero, fault latched (call ~/reset_fault, ~/enable)'
        return response

    def _on_reset_fault(self, request: Trigger.Request, response: Trigger.Response):
        fault = self.loop.reset_fault(time.monotonic())
        self._update_timers()
        response.success = True
        response.message = (f'fault {fault!r} cleared; output disabled until ~/enable' if fault
                            else 'no fault latched')
        return response

    def _on_set_zero(self, request: Trigger.Request, response: Trigger.Response):
        try:
            offset = self.loop.set_zero()
            response.success = True
            response.message = f'encoder zero set; zero offset {offset!r} m'
        except AxisError as err:
            response.success = False
            response.message = f'refused: {err}'
        return response

    # -- parameters ----------------------------------------------------------------------------
    def _refuse_fixed(self, params: List[Parameter]) -> SetParametersResult:
        fixed = [p.name for p in params if p.name in self._fixed]
        if fixed:
            return SetParametersResult(
                successful=False, reason=f'{", ".join(fixed)}: fixed at start-up (live: '
                f'{", ".join(LIVE_PARAMETERS)}); restart the driver to change it')
        return SetParametersResult(successful=True)

    def _check_fault(self, params: List[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == FAULT_PARAMETER:
                try:
                    self.backend.check_fault(*split_fault(p.value))
                except AxisError as err:
                    return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _inject_fault(self, params: List[Parameter]) -> None:
        for p in params:
            if p.name == FAULT_PARAMETER:
                self.backend.inject_fault(*split_fault(p.value))
                self.get_logger().warning(f'injected into the simulated device: {p.value!r}')

    def _on_config(self, shared: SharedConfig, config: DriverConfig) -> None:
        backend = self.backend
        backend.watchdog_timeout_s = watchdog_timeout_s(shared, config)
        backend.force_limit_n = min(config.force_limit_n, backend.dac.force_max_n)
        self._diag_period_s = config.diagnostics_period_s

    # -- diagnostics ---------------------------------------------------------------------------
    def diagnostic_values(self, now_s: float) -> List[Tuple[str, str]]:
        """Return the key/values of the driver's diagnostics status (window since the last)."""
        loop = self.loop
        elapsed = now_s - self._diag_s
        rate = (loop.tick - self._diag_tick) / elapsed if elapsed > 0.0 else math.nan
        self._diag_s, self._diag_tick = now_s, loop.tick
        values = [('clock_mode', self.shared.clock_mode), ('rate_hz', repr(self.shared.rate_hz)),
                  ('started', str(loop.started)), ('waiting', str(loop.waiting)),
                  ('ticks', str(loop.tick)), ('loop_rate_hz', repr(rate))]
        window = loop.timing.take_window()
        values += [(k, repr(v)) for k, v in window.items()]
        values += [('total.' + k, repr(v)) for k, v in loop.timing.summary().items()]
        values += [(k, repr(v)) for k, v in loop.latency.take_window().items()]
        values += [('total.' + k, repr(v)) for k, v in loop.latency.summary().items()]
        values += [('fault', self.backend.fault or ''),
                   ('joint_command_publishers', str(self._command_sub.get_publisher_count())),
                   ('force_limit_n', repr(self.backend.force_limit_n)),
                   ('fault_monotonic_s', repr(loop.fault_at_s)),
                   ('watchdog_trips', str(self.backend.counters['watchdog_trips'])),
                   ('watchdog_timeout_s', repr(self.backend.watchdog_timeout_s)),
                   ('watchdog_overrun_s', repr(loop.watchdog_overrun_s)),
                   ('watchdog_overrun_max_s', repr(loop.watchdog_overrun_max_s))]
        values += [(k, str(loop.counters[k])) for k in LOOP_COUNTERS]
        values.append(('unmatched_commands', str(loop.latency.unmatched)))
        values.append(('last_backend_error', loop.last_backend_error))
        fb = loop.last_feedback
        if fb is not None:
            values += [('position_m', repr(fb.position_m)),
                       ('applied_force_n', repr(fb.applied_force_n))]
        values += [('backend.' + k, v) for k, v in self.backend.diagnostics().items()]
        return values

    def _publish_diagnostics(self, now_s: float) -> None:
        self._next_diag_s = now_s + self._diag_period_s
        backend = self.backend
        commanders = self._command_sub.get_publisher_count()
        if backend.fault:
            level, message = 'error', f'fault latched: {backend.fault}'
        elif commanders > 1:
            level, message = 'error', (f'{commanders} publishers on {JOINT_COMMAND}: one '
                                       'commander only (commands without the enable token '
                                       f'ignored: {self.loop.counters["foreign_commands"]})')
        elif not self.loop.started:
            level, message = 'warn', 'waiting for the loop partners (lockstep tick 0)'
        elif backend.enabled:
            level, message = 'ok', 'enabled'
        else:
            level, message = 'ok', 'disabled'
        self._diag_pub.publish(messages.diagnostic_array(
            self._now_ns(), self.get_fully_qualified_name(), backend.name, level, message,
            self.diagnostic_values(now_s)))

    def close(self) -> None:
        """Zero the output and close the backend (before the node is destroyed)."""
        self.backend.close()


def main(args=None) -> int:
    """Run the driver until SIGINT/SIGTERM (exit code 1 when the backend cannot start)."""
    try:
        return spin_node(AxisDriverNode, args)
    except BackendError as err:
        print(f'{DRIVER_NODE}: the backend did not start: {err}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
