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
  reason by a backend without one.

A managed (lifecycle) node (:mod:`.managed_node`): rclpy's ``LifecycleNode`` serves
``~/change_state``, ``~/get_state`` and the rest as ``ros2 lifecycle`` calls them, and each
transition hands over to :class:`~friction_drive_axis.nodes.driver.lifecycle.DriverLifecycle`
(configure opens the backend, activate enables the output through the path ``~/enable true``
takes, deactivate disables, cleanup closes, shutdown and error processing zero the output and
close). A failed
transition is logged at ERROR and on ``/diagnostics`` with its reason, and nothing moves.
``lifecycle.autostart`` (default) configures and activates at start; a backend that cannot
open then ends the process with one sentence and exit code 1. While the backend is closed the
loop still ticks (``joint_states`` without a reading, zero force; ``/clock`` in lockstep).

In realtime the loop runs on a servo thread at absolute deadlines (:mod:`friction_drive_axis.
nodes.realtime`): at each deadline it takes every command that arrived from a ``joint_command``
subscription no executor waits on, then runs the servo cycle; services, parameters, the 100 Hz
housekeeping and ``/diagnostics`` stay on the executor thread, and one lock keeps the two
threads out of the loop at the same time. In a process of its own the driver applies its
``realtime.*`` options; built with ``composed=True`` (the ``axis_container``) it leaves the
servo thread and the scheduling to the container, which calls :meth:`AxisDriverNode.servo_cycle`.

In lockstep the first tick waits until the loop partners are matched - the controller's
joint_command publisher, a subscriber of ``enabled``, ``start_subscribers`` joint_states
subscribers (the controller, plus a recorder or a test that must see t = 0) and every discovered
joint_states (and ``~/sim/true_state``) subscriber - and the match has been stable for
:data:`DISCOVERY_SETTLE_S`. Sim time
does not run before tick 0, so waiting costs nothing. (Discovery between a new process and one
that started earlier can take one Fast DDS announcement period, ~3 s: without
``start_subscribers`` an earlier reader could miss the first ticks.)
"""

import sys
import time
from typing import List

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
from friction_drive_axis.nodes.driver.diagnostics import DriverDiagnostics, TakenStatus
from friction_drive_axis.nodes.driver.estop_during_wait import EstopDuringWait
from friction_drive_axis.nodes.driver.lifecycle import DriverLifecycle
from friction_drive_axis.nodes.driver.managed_node import ManagedDriver
from friction_drive_axis.nodes.driver.servo_loop import ServoLoop
from friction_drive_axis.nodes.parameters import NodeConfig
from friction_drive_axis.nodes.qos import (CLOCK_QOS, DIAGNOSTICS_QOS, ENABLED_QOS, LOOP_QOS,
                                           TRUE_STATE_QOS)
from friction_drive_axis.nodes.realtime.deadlines import Deadlines
from friction_drive_axis.nodes.realtime.servo_attachment import ServoAttachment
from friction_drive_axis.nodes.realtime.servo_process import ServoProcess
from friction_drive_axis.nodes.realtime.take_only import TakeOnlySubscription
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


class AxisDriverNode(ServoAttachment, ClosingNode, ManagedDriver):
    """The ``axis_driver`` managed node: one axis backend, ticked in lockstep or in real time."""

    def __init__(self, composed: bool = False, **kwargs) -> None:
        """
        Build the node (autostart: configured and active); in realtime start its servo thread.

        :param composed: in the ``axis_container``: the container runs :meth:`servo_cycle`
            and applies the process's real-time options.
        """
        self._init_servo_attachment(composed)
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
        self._start_subscribers = config.start_subscribers
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        # core objects
        self.backend = make_backend(shared, config)
        self.backend.inject_fault(*split_fault(config.sim.fault))  # before the device starts
        self.add_on_set_parameters_callback(self._check_fault)
        self.add_post_set_parameters_callback(self._inject_fault)
        # realtime stamps: the node clock is the system clock unless use_sim_time (read once)
        stamp = (self._now_ns if self.lockstep or self.get_parameter('use_sim_time').value
                 else time.time_ns)
        self.loop = ServoLoop(self.backend, self.lockstep, stamp, self._publish_state,
                              self._publish_enabled)
        self._state_codec = cdr.JointStateEncoder([shared.joint_name])
        self._loop_codec = cdr.JointStateEncoder([shared.joint_name, LOOP_STATUS])
        self._command_decoder = cdr.JointStateDecoder()
        self._settled_since = None
        self._fine_active = False
        self._clock_listeners = False
        self._truth_listeners = False
        self._next_diag_s = time.monotonic() + self._diag_period_s
        self._diagnostics = DriverDiagnostics(self.loop, self.backend, shared.clock_mode,
                                              shared.rate_hz, time.monotonic())
        self._init_managed(DriverLifecycle(self.loop, self.get_fully_qualified_name()),
                           config.start_enabled)
        # publishers
        self._state_pub = self.create_publisher(JointState, JOINT_STATES, LOOP_QOS)
        self._enabled_pub = self.create_publisher(Bool, ENABLED, ENABLED_QOS)
        self._clock_pub = (self.create_publisher(ClockMsg, CLOCK, CLOCK_QOS)
                           if self.lockstep else None)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._truth_pub = None  # created at the first configure (the backend says if it can)
        # subscriptions (realtime: taken by the servo thread at each deadline)
        if self.lockstep:
            self._command_sub = self.create_subscription(JointState, JOINT_COMMAND,
                                                         self._on_command, LOOP_QOS, raw=True)
        else:
            self._command_sub = TakeOnlySubscription(self, JointState, JOINT_COMMAND, LOOP_QOS)
        # services
        self.create_service(SetBool, '~/enable', self._on_enable)
        estop = self.create_service(Trigger, '~/estop', self._on_estop)
        self.backend.wait_hook = EstopDuringWait(estop, self._estop)  # served in a CAN wait
        self.create_service(Trigger, '~/reset_fault', self._on_reset_fault)
        self.create_service(Trigger, '~/set_zero', self._on_set_zero)
        # timers (steady clock: wall time that never jumps); lockstep: the free-run timer and
        # the fine watchdog (in realtime every servo cycle checks the watchdog)
        if self.lockstep:
            self._servo_timer = self.create_timer(shared.dt_s, self._on_servo_timer,
                                                  clock=self._steady, autostart=False)
            self._watchdog_timer = self.create_timer(shared.dt_s, self._on_fine_watchdog,
                                                     clock=self._steady, autostart=False)
        self.create_timer(HOUSEKEEPING_S, self._on_housekeeping, clock=self._steady)
        if config.lifecycle.autostart:
            self._autostart()
        self.get_logger().info(
            f'{self.backend.name} backend, {shared.clock_mode} at {shared.rate_hz:g} Hz, '
            f'watchdog {self.backend.watchdog_timeout_s:g} s, lifecycle {self.lifecycle.state}'
            + (f', true state on {self._truth_pub.topic_name}' if self._truth_pub else '')
            + (', waiting for the controller' if self.lockstep else
               f', commands played out {_periods(shared.command_delay)} after their state'))
        if not self.lockstep:
            self._start()
            if not composed:
                self._start_servo(config)

    # -- the realtime servo loop ---------------------------------------------------------------
    def _start_servo(self, config: DriverConfig) -> None:
        """Start this process's servo thread at absolute deadlines, under ``realtime.*``."""
        deadlines = Deadlines(self.shared.period_ns)
        log = self.get_logger()
        servo = ServoProcess(config.realtime, deadlines.wait, [('driver', self.servo_cycle)],
                             log.info, log.warning, self.servo_failed, deadlines=deadlines)
        if config.realtime.gc == 'freeze':
            self.create_timer(config.realtime.gc_period_s, servo.collect_garbage,
                              clock=self._steady)
        self.attach_servo(servo, own=True)
        servo.start()

    def servo_cycle(self, now_s: float) -> None:
        """
        One realtime servo cycle at the deadline ``now_s`` (monotonic, from the servo thread).

        Every command that arrived since the last deadline goes to the loop first (their
        arrival time is the middleware's reception stamp), then the cycle: read, publish the
        state, write the force the playout picks.
        """
        take = self._command_sub.take
        with self._lock:
            got = take()
            while got is not None:
                self._take_command(got, now_s)
                got = take()
            self.loop.cycle(now_s)

    def _take_command(self, got, now_s: float) -> None:
        data, info = got
        command = read_command(self._command_decoder, data)
        if command is None:
            self.loop.counters['bad_commands'] += 1
            return
        stamp_ns, force_n, token = command
        waited_s = (time.time_ns() - info['received_timestamp']) * 1e-9
        self.loop.command(stamp_ns, force_n, now_s - waited_s if waited_s > 0.0 else now_s,
                          token)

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
        """Run the servo timer exactly when the loop needs it (lockstep; realtime: no timer)."""
        if not self.lockstep:
            return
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
        self.loop.start(now, self.lifecycle.enable_at_start, arm=self.lockstep)
        self._update_timers()
        self.get_logger().info(f'tick 0 ({self.shared.clock_mode})')

    # -- callbacks -----------------------------------------------------------------------------
    def _on_servo_timer(self) -> None:
        with self._lock:
            self.loop.cycle(time.monotonic())
            self._update_timers()

    def _on_command(self, data: bytes) -> None:
        command = read_command(self._command_decoder, data)
        with self._lock:
            if command is None:
                self.loop.counters['bad_commands'] += 1
                return
            self.loop.command(*command[:2], time.monotonic(), command[2])
            if self.loop.waiting is False:
                self._update_timers()

    def _on_housekeeping(self) -> None:
        now = time.monotonic()
        with self._lock:
            self._housekeeping(now)
            taken = self._diagnostics.take(now) if now >= self._next_diag_s else None
        if taken is not None:  # built outside the lock: the servo thread runs on meanwhile
            self._publish_diagnostics(taken)

    def _housekeeping(self, now: float) -> None:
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
        if self.lockstep and deadline is not None and deadline - now < 2.0 * HOUSEKEEPING_S:
            if not self._fine_active:  # check every servo period near the deadline
                self._fine_active = True
                self._watchdog_timer.reset()
        loop.check_watchdog(now)
        if loop.republish_due(now):
            loop.republish(now)
        self._update_timers()

    def _on_fine_watchdog(self) -> None:
        now = time.monotonic()
        with self._lock:
            loop = self.loop
            loop.check_watchdog(now)
            deadline = loop.watchdog_deadline_s
            if deadline is None or deadline - now >= 2.0 * HOUSEKEEPING_S:
                self._fine_active = False
                self._watchdog_timer.cancel()
            self._update_timers()

    # -- lifecycle hooks (the transitions: managed_node.py) -----------------------------------
    def _configured(self) -> None:
        """Create the true-state publisher at the first configure (the open backend tells)."""
        if self._truth_pub is None and self.backend.publishes_truth:
            self._truth_pub = self.create_publisher(JointState, SIM_TRUE_STATE, TRUE_STATE_QOS)

    def _diagnostics_soon(self) -> None:
        """Publish /diagnostics at the next housekeeping (a transition's outcome)."""
        self._next_diag_s = 0.0

    # -- services (under the loop's lock: the servo thread runs meanwhile) -------------------
    def _on_enable(self, request: SetBool.Request, response: SetBool.Response):
        now = time.monotonic()
        with self._lock:
            refusal = self.lifecycle.enable_refusal() if request.data else None
            try:
                if refusal is not None:  # disabling is never refused: the output is off
                    raise AxisError(refusal)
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
        with self._lock:
            return self._estop(request, response)

    def _estop(self, request: Trigger.Request, response: Trigger.Response):
        """Stop (the loop's lock held: a service callback, or a backend wait's slice)."""
        self.loop.estop(time.monotonic())
        self._update_timers()
        response.success = True
        response.message = 'estop: output zero, fault latched (call ~/reset_fault, ~/enable)'
        return response

    def _on_reset_fault(self, request: Trigger.Request, response: Trigger.Response):
        with self._lock:
            fault = self.loop.reset_fault(time.monotonic())
            self._update_timers()
        response.success = True
        response.message = (f'fault {fault!r} cleared; output disabled until ~/enable' if fault
                            else 'no fault latched')
        return response

    def _on_set_zero(self, request: Trigger.Request, response: Trigger.Response):
        try:
            with self._lock:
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
                with self._lock:
                    self.backend.inject_fault(*split_fault(p.value))
                self.get_logger().warning(f'injected into the simulated device: {p.value!r}')

    def _on_config(self, shared: SharedConfig, config: DriverConfig) -> None:
        backend = self.backend
        with self._lock:
            backend.watchdog_timeout_s = watchdog_timeout_s(shared, config)
            backend.force_limit_n = min(config.force_limit_n, backend.dac.force_max_n)
        self._diag_period_s = config.diagnostics_period_s

    # -- diagnostics ---------------------------------------------------------------------------
    def _publish_diagnostics(self, taken: TakenStatus) -> None:
        self._next_diag_s = taken.now_s + self._diag_period_s
        values = self._diagnostics.values(taken)
        values.append(('composed', str(self.composed)))
        values.append(('lifecycle', self.lifecycle.state))
        if self.servo is not None:
            values += self.servo.diagnostic_values()
        commanders = self._command_sub.get_publisher_count()
        values.append(('joint_command_publishers', str(commanders)))
        level, message = self.lifecycle.status(taken.level, taken.message)
        if level != 'error' and commanders > 1:  # one commander only (a token per enable)
            level, message = 'error', (f'{commanders} publishers on {JOINT_COMMAND}: one '
                                       'commander only (commands without the enable token '
                                       f'ignored: {self.loop.counters["foreign_commands"]})')
        self._diag_pub.publish(messages.diagnostic_array(
            self._now_ns(), self.get_fully_qualified_name(), self.backend.name, level, message,
            values))

    def close(self) -> None:
        """Stop this node's servo thread, zero the output and close the backend."""
        self._stop_own_servo()
        with self._lock:
            self.backend.close()
        if not self.lockstep:
            self._command_sub.destroy()


def _periods(n: int) -> str:
    return f'{n} period' + ('' if n == 1 else 's')


def main(args=None) -> int:
    """Run the driver until SIGINT/SIGTERM (exit code 1: the backend or the servo loop failed)."""
    try:
        return spin_node(AxisDriverNode, args)
    except BackendError as err:
        print(f'{DRIVER_NODE}: the backend did not start: {err}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
