"""
The step sequencer node ``step_sequencer``: step plans and single steps through services.

Thin glue around the ROS-free
:class:`~friction_drive_axis.nodes.sequencer.sequencer.StepSequencer`:

* publishes ``setpoint`` (position = target [m], stamp = the time it takes effect, on a servo
  tick of the driver's time base; reliable, keep-all, transient-local; each one ``lead_s`` ahead
  of that time), ``step_events`` (one DiagnosticArray per step, stamped with the step time,
  key/values: STEP_EVENT_KEYS, STEP_EVENT_WINDOW_KEYS and every StepMetrics field), its
  numeric twin ``step_results`` (a JointState with the same stamp, names = STEP_RESULT_FIELDS:
  what Foxglove and PlotJuggler plot) and ``/diagnostics`` at 1 Hz;
* subscribes ``joint_states`` (every sample: the metrics need the whole step window; received
  and missing samples are counted), ``enabled`` (the driver's output state: requests are
  refused while it is off, a job is aborted when it goes off) and ``/parameter_events`` (the
  controller's ``imc.enabled``);
* services (std_srvs/Trigger): ``~/run`` (the configured plan; replies at once), ``~/step_forward``
  and ``~/step_reverse`` (one step of ``step_size_m``; reply when settled or timed out),
  ``~/move_to`` (to ``target_m``; same), ``~/abort``.

Threads: the joint_states subscription lives on a hidden companion node (``_<name>_feed``) spun
by an EventsExecutor in the main thread, because the sequencer must take every one of 2-3.5 k
samples/s and rclpy's other Python executors cost 4-13x more CPU per message (EventsExecutor
~75 us, SingleThreadedExecutor ~290 us with losses, MultiThreadedExecutor ~990 us, on a 2-vCPU
VM); the samples are taken as raw CDR and decoded by :mod:`friction_drive_axis.cdr` (a few us
instead of rclpy's ~40 us deserialisation). The node itself (services, parameters, timers) runs
on a MultiThreadedExecutor in a second thread, so a waiting ``~/step_forward`` never holds up
samples, ``~/abort`` or parameter calls. One lock serialises every call into the core.
"""

import sys
import threading
import time
from typing import Callable, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from friction_drive_axis import cdr
from friction_drive_axis.core.config.controller import controller_mode_name, MODE_KEYS
from friction_drive_axis.core.config.sequencer import SequencerConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.steps.report import (format_step_reply, in_position_text,
                                                   step_event_values, STEP_RESULT_FIELDS,
                                                   step_result_values, StepReport)
from friction_drive_axis.errors import AxisError, CommandRejectedError
from friction_drive_axis.interface import (CONTROLLER_NODE, DIAGNOSTICS, ENABLED, JOINT_STATES,
                                           PARAMETER_EVENTS, SEQUENCER_NODE, SETPOINT, STEP_EVENTS,
                                           STEP_RESULTS)
from friction_drive_axis.nodes import messages, stop_flag
from friction_drive_axis.nodes.parameters import NodeConfig, refuse_shared_changes
from friction_drive_axis.nodes.qos import (DEEP_READER_QOS, DIAGNOSTICS_QOS, ENABLED_QOS,
                                           SETPOINT_QOS, STEP_EVENTS_QOS)
from friction_drive_axis.nodes.sequencer.jobs import (Action, JobFinished, JobStarted,
                                                      SetpointCommand)
from friction_drive_axis.nodes.sequencer.sequencer import StepSequencer
from friction_drive_axis.nodes.sequencer.stall import StallWatch
from friction_drive_axis.nodes.spin import run_node, spin_events
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import GetParameters
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import qos_profile_parameter_events
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

#: name of the single status in a step event
STEP_EVENT_NAME = 'step_sequencer: step'
#: a running job is aborted when sim time did not advance for this long (wall time) [s]
STALL_TIMEOUT_S = 1.0
#: period of /diagnostics [s]
DIAGNOSTICS_PERIOD_S = 1.0
#: period of the stall check (a later call means this process was paused) [s]
STALL_CHECK_S = 0.1
#: longest wait for the controller's imc.enabled parameter at a job start [s]
MODE_QUERY_TIMEOUT_S = 0.5
#: a request right after start-up waits this long for the first joint_states sample and for a
#: controller subscribed to setpoint (discovery takes up to a few seconds here) [s]
FIRST_SAMPLE_WAIT_S = 10.0
#: threads of the service executor (a waiting step reply holds one)
SERVICE_THREADS = 4


class _Waiter:
    """A service call waiting for its job to finish."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.finished: Optional[JobFinished] = None


class StepSequencerNode(Node):
    """The ``step_sequencer`` node (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(SEQUENCER_NODE, **kwargs)
        # parameters
        self.params = NodeConfig(self, SequencerConfig)
        self.add_on_set_parameters_callback(refuse_shared_changes)
        self.params.on_change(self._on_config)
        shared: SharedConfig = self.params.shared
        # core objects
        self._lock = threading.Lock()
        self.core = StepSequencer(shared, self.params.section)
        self._joint_name = shared.joint_name
        self._waiters: Dict[int, _Waiter] = {}
        self._stall = StallWatch(STALL_TIMEOUT_S)
        self._state_decoder = cdr.JointStateDecoder()
        self._stalled: Optional[str] = 'no joint_states received yet'
        self._first_sample = threading.Event()
        self._controller_answered = False  # a parameter call reached the controller
        self._mode_values: Dict[str, object] = {}  # the controller's MODE_KEYS, as last known
        self._answer_wait_over = False
        self._bad_samples = 0
        ns = self.get_namespace().rstrip('/')
        self._controller = f'{ns}/{CONTROLLER_NODE}'
        group = ReentrantCallbackGroup()
        # publishers
        self._setpoint_pub = self.create_publisher(JointState, SETPOINT, SETPOINT_QOS)
        self._events_pub = self.create_publisher(DiagnosticArray, STEP_EVENTS, STEP_EVENTS_QOS)
        self._results_pub = self.create_publisher(JointState, STEP_RESULTS, STEP_EVENTS_QOS)
        self._results_codec = cdr.JointStateEncoder(STEP_RESULT_FIELDS)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        # subscriptions: joint_states on the companion node (see the module docstring)
        self.feed = Node(f'_{self.get_name()}_feed', namespace=self.get_namespace(),
                         context=self.context, use_global_arguments=False,
                         start_parameter_services=False, enable_rosout=False)
        self.feed.create_subscription(JointState, self.resolve_topic_name(JOINT_STATES),
                                      self._on_state, DEEP_READER_QOS, raw=True)
        self.create_subscription(Bool, ENABLED, self._on_enabled, ENABLED_QOS,
                                 callback_group=group)
        self.create_subscription(ParameterEvent, PARAMETER_EVENTS, self._on_parameter_event,
                                 qos_profile_parameter_events, callback_group=group)
        self._mode_client = self.create_client(GetParameters,
                                               f'{self._controller}/get_parameters',
                                               callback_group=group)
        # services
        for name, handler in (('~/run', self._on_run), ('~/step_forward', self._on_forward),
                              ('~/step_reverse', self._on_reverse),
                              ('~/move_to', self._on_move_to), ('~/abort', self._on_abort)):
            self.create_service(Trigger, name, handler, callback_group=group)
        # timers
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_timer, clock=steady,
                          callback_group=group)
        self.create_timer(STALL_CHECK_S, self._on_stall_timer, clock=steady,
                          callback_group=group)
        self.get_logger().info(
            f'ready: {shared.clock_mode} at {shared.rate_hz:g} Hz, lead '
            f'{self.core.lead_ns / 1e6:g} ms, controller {self._controller}; '
            + in_position_text(self.params.section.metrics, shared))

    # -- samples (companion node, EventsExecutor thread) -----------------------------------
    def _on_state(self, data: bytes) -> None:
        try:
            state = self._state_decoder(data)  # raw CDR: rclpy's deserialiser costs ~10x
        except AxisError:
            state = None
        if state is None or not state.position:
            self._bad_samples += 1
            return
        t_ns, y = state.stamp_ns, state.position[0]
        with self._lock:
            if len(state.velocity) > 1:  # the LOOP_STATUS entry: the driver's zero offset
                self.core.zero_offset_m = state.velocity[1]
            self._stall.on_sample(t_ns, time.monotonic())
            actions = self.core.on_sample(t_ns, y)
            if actions:
                self._dispatch(actions)
        if not self._first_sample.is_set():
            self._first_sample.set()

    def _on_enabled(self, msg: Bool) -> None:
        with self._lock:
            self._dispatch(self.core.set_output_enabled(msg.data))

    # -- actions (called with the lock held) -----------------------------------------------
    def _dispatch(self, actions: List[Action]) -> None:
        for action in actions:
            if isinstance(action, SetpointCommand):
                self._setpoint_pub.publish(messages.setpoint(
                    action.time_ns, action.target_m, self._joint_name, action.max_velocity_m_s,
                    action.max_acceleration_m_s2))
            elif isinstance(action, StepReport):
                self._publish_event(action)
            elif isinstance(action, JobFinished):
                line = f'plan {action.plan_id} ({action.kind}) finished: {action.message}'
                if action.success:
                    self.get_logger().info(line)
                else:
                    self.get_logger().warning(line)
                waiter = self._waiters.pop(action.plan_id, None)
                if waiter is not None:
                    waiter.finished = action
                    waiter.event.set()

    def _publish_event(self, report: StepReport) -> None:
        line = format_step_reply(report)
        self._events_pub.publish(messages.diagnostic_array(
            report.command_stamp_ns, STEP_EVENT_NAME, self.get_fully_qualified_name(),
            'ok' if report.ok else 'warn', line, step_event_values(report)))
        self._results_pub.publish(self._results_codec.encode(report.command_stamp_ns,
                                                             step_result_values(report)))
        self.get_logger().info(f'step {report.step_id} (plan {report.plan_id}, '
                               f'{report.kind} {report.metrics.index + 1}): {line}')

    # -- services --------------------------------------------------------------------------
    def _start(self, start: Callable[[], Tuple[JobStarted, List[Action]]], wait: bool
               ) -> Tuple[Optional[JobStarted], Optional[_Waiter], str]:
        if not self._wait_ready(FIRST_SAMPLE_WAIT_S):  # just started: discovery may lag
            message = ('rejected: no controller subscribes to setpoint yet: is the controller '
                       'running?')
            self.get_logger().warning(message)
            return None, None, message
        self._refresh_controller_mode()
        with self._lock:
            try:
                started, actions = start()
            except CommandRejectedError as err:
                self.get_logger().warning(f'rejected: {err}')
                return None, None, f'rejected: {err}'
            waiter = None
            if wait:
                waiter = self._waiters[started.plan_id] = _Waiter()
            self._dispatch(actions)
        self.get_logger().info(started.message)
        return started, waiter, started.message

    def _wait_ready(self, timeout_s: float) -> bool:
        """
        Wait until a sample arrived and a controller listens to ``setpoint``.

        Discovery between processes can take a few seconds: a set-point published
        before the controller matched would reach it late (transient-local history), after its
        effective time. False when no controller subscribed within ``timeout_s``; a missing
        sample is left to the core, which rejects with its own reason.
        """
        deadline = time.monotonic() + timeout_s
        self._first_sample.wait(timeout_s)
        while self._setpoint_pub.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        # that count is this writer's view; the controller's reader may match it later (seen:
        # 0.8 s, so the first set-point arrived late). A parameter call the controller
        # answers proves its side of discovery: it learnt this node's request writer, which
        # was announced after the setpoint writer (created first), so it knows that one too.
        while not self._controller_answered and not self._answer_wait_over:
            self._refresh_controller_mode()
            if time.monotonic() > deadline:
                self._answer_wait_over = True  # a controller without parameter services
                self.get_logger().warning(f'{self._controller} does not answer parameter '
                                          'requests: the first set-point may arrive late')
            elif not self._controller_answered:
                time.sleep(0.02)
        return True

    def _reply_when_done(self, start: Callable[[], Tuple[JobStarted, List[Action]]],
                         response: Trigger.Response) -> Trigger.Response:
        started, waiter, message = self._start(start, wait=True)
        if waiter is None:
            response.success, response.message = False, message
            return response
        while not waiter.event.wait(0.1):
            if not self.context.ok():
                response.success, response.message = False, 'shutting down'
                return response
        response.success = waiter.finished.success
        response.message = waiter.finished.message
        return response

    def _on_run(self, request: Trigger.Request, response: Trigger.Response):
        started, _, message = self._start(self.core.start_run, wait=False)
        response.success, response.message = started is not None, message
        return response

    def _on_forward(self, request: Trigger.Request, response: Trigger.Response):
        return self._reply_when_done(lambda: self.core.start_step(+1), response)

    def _on_reverse(self, request: Trigger.Request, response: Trigger.Response):
        return self._reply_when_done(lambda: self.core.start_step(-1), response)

    def _on_move_to(self, request: Trigger.Request, response: Trigger.Response):
        return self._reply_when_done(
            lambda: self.core.start_move(self.core.config.target_m), response)

    def _on_abort(self, request: Trigger.Request, response: Trigger.Response):
        with self._lock:
            busy = self.core.busy
            what = self.core.describe()
            self._dispatch(self.core.abort())
        response.success = True
        response.message = f'aborted {what}' if busy else 'idle: nothing to abort'
        return response

    # -- the controller's mode -------------------------------------------------------------
    def _refresh_controller_mode(self) -> None:
        if not self._mode_client.service_is_ready():
            return
        done = threading.Event()
        future = self._mode_client.call_async(GetParameters.Request(names=list(MODE_KEYS)))
        future.add_done_callback(lambda _: done.set())
        if not done.wait(MODE_QUERY_TIMEOUT_S):
            self._mode_client.remove_pending_request(future)
            return
        values = future.result().values if future.result() is not None else []
        if future.result() is not None:
            self._controller_answered = True
        if len(values) == len(MODE_KEYS):
            self._set_mode({k: parameter_value_to_python(v) for k, v in zip(MODE_KEYS, values)})

    def _on_parameter_event(self, event: ParameterEvent) -> None:
        if event.node != self._controller:
            return
        changed = {p.name: parameter_value_to_python(p.value)
                   for p in list(event.new_parameters) + list(event.changed_parameters)
                   if p.name in MODE_KEYS}
        if changed:
            self._set_mode(changed)

    def _set_mode(self, values: Dict[str, object]) -> None:
        """Follow the controller's mode parameters (``MODE_KEYS``); name the mode they make."""
        with self._lock:
            self._mode_values.update(values)
            if len(self._mode_values) == len(MODE_KEYS):
                self.core.controller_mode = controller_mode_name(self._mode_values)

    # -- parameters ------------------------------------------------------------------------
    def _on_config(self, shared: SharedConfig, config: SequencerConfig) -> None:
        with self._lock:
            self.core.configure(shared, config)

    # -- timer: stall check and diagnostics ------------------------------------------------
    def _on_stall_timer(self) -> None:
        with self._lock:
            self._stalled = self._stall.check(time.monotonic(), STALL_CHECK_S)
            if self.core.busy and self._stalled is not None:
                self._dispatch(self.core.abort(self._stalled))

    def _on_timer(self) -> None:
        with self._lock:
            stalled = self._stalled
            status = self.core.status()
            busy = self.core.busy
        status['bad_samples'] = str(self._bad_samples)
        status['self_paused'] = str(self._stall.self_paused)
        level, message = (('warn', stalled) if stalled is not None
                          else ('ok', 'running' if busy else 'idle'))
        self._diag_pub.publish(messages.diagnostic_array(
            self.get_clock().now().nanoseconds, self.get_fully_qualified_name(),
            'step_sequencer', level, message, sorted(status.items())))

    def destroy_node(self) -> None:
        """Destroy the companion node, then this one."""
        self.feed.destroy_node()
        super().destroy_node()


def _spin_services(executor: MultiThreadedExecutor, node: Node, failed: List[bool]) -> None:
    """Spin the service executor; a callback that raises ends the process, loudly."""
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as err:  # noqa: B902 - any error must stop the node, not hang it
        if not node.context.ok():
            # SIGINT/SIGTERM shut the context down while the executor was building its wait
            # set ("the given context is not valid"): an orderly stop, not a failure
            return
        failed.append(True)
        node.get_logger().fatal(f'service thread failed, shutting down: {err!r}')
        rclpy.try_shutdown()
        raise


def spin_services(node: StepSequencerNode, failed: List[bool]
                  ) -> Tuple[MultiThreadedExecutor, threading.Thread]:
    """
    Spin the node itself (services, parameters, timers) on its executor in a thread of its own.

    The caller spins ``node.feed`` (this process's main thread, or the axis_container's
    executor) and shuts the returned executor down at the end, then joins the thread.

    :param failed: gets an element when a callback raised (the process must end with 1).
    """
    services = MultiThreadedExecutor(num_threads=SERVICE_THREADS)
    services.add_node(node)
    thread = threading.Thread(target=_spin_services, args=(services, node, failed),
                              name='services', daemon=True)
    thread.start()
    return services, thread


def _spin(node: StepSequencerNode, failed: List[bool]) -> None:
    """Spin the services in a second thread and the companion node here; stop both after."""
    if not node.context.ok():  # SIGINT while the node was built: an executor would not build
        return
    services, thread = spin_services(node, failed)
    try:
        spin_events(node.feed)
    finally:
        services.shutdown(timeout_sec=2.0)
        thread.join(timeout=2.0)


def main(args=None) -> int:
    """Run the sequencer until SIGINT/SIGTERM; 1 when a callback failed."""
    rclpy.init(args=args)  # rclpy's signal handlers from here on
    if stop_flag.STOP:  # asked to stop during start-up
        rclpy.try_shutdown()
        return 0
    failed: List[bool] = []
    run_node(StepSequencerNode, lambda node: _spin(node, failed))
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
