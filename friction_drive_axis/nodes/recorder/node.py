"""
The MCAP recorder node ``mcap_recorder``: rosbag2-compatible bags of the axis topics.

Thin glue around the ROS-free :class:`~friction_drive_axis.nodes.recorder.bag_recorder.BagRecorder`
(which opens a :class:`~friction_drive_axis.bag.bag_folder.Recording` per bag):

* every topic of the ``topics`` parameter is subscribed with ``raw=True`` once a publisher is
  discovered, with the QoS adapted to the publishers' offers as ``ros2 bag record`` does
  (reliable when all offer reliable, transient-local when all offer it) and a deep queue
  (``queue_depth``, keep-last; 0 = keep-all), so nothing is lost at 2 kHz; the serialized CDR
  goes to the file untouched, ``log_time`` = receive time on this node's clock;
* the run's configuration goes into the bag as Metadata records
  (:mod:`friction_drive_axis.bag.run_config`): the parameters file and the parameters of every
  node of the namespace (ListParameters / GetParameters when the node is first seen), and the
  effective configuration as a parameters file, so the bag alone can be re-simulated;
* per-topic counts and stamp checks (per-tick topics must advance by exactly one period) are
  published on ``/diagnostics`` and logged when a bag closes;
* services (std_srvs/Trigger) ``~/start`` (a new bag folder), ``~/stop`` (close it), ``~/split``
  (continue in the next file); SIGINT/SIGTERM close the bag properly.

SIGKILL: a chunk is written when it is ``flush_interval_s`` old (0.25 s), so a killed recorder
loses at most ``flush_interval_s`` + one maintenance period (0.1 s) of received data.
"""

from functools import partial
from pathlib import Path
import sys
import time
from typing import Any, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from friction_drive_axis.bag.bag_folder import Recording
from friction_drive_axis.core.config.recorder import RecorderConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.errors import ConfigurationError
from friction_drive_axis.interface import DIAGNOSTICS, RECORDER_NODE
from friction_drive_axis.nodes import messages
from friction_drive_axis.nodes.closing import ClosingNode
from friction_drive_axis.nodes.parameters import NodeConfig, refuse_shared_changes
from friction_drive_axis.nodes.qos import DIAGNOSTICS_QOS
from friction_drive_axis.nodes.recorder.bag_recorder import (BagRecorder, gap_text,
                                                             offered_profile, PER_TICK_TOPICS)
from friction_drive_axis.nodes.spin import spin_node
from friction_drive_axis.timebase import ns_to_s, s_to_ns
from rcl_interfaces.msg import ListParametersResult
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

#: period of the flush check [s] (adds to flush_interval_s in the SIGKILL bound)
MAINTAIN_PERIOD_S = 0.1
#: longest wait for a node's parameter services before trying again [s]
PARAMETER_CALL_TIMEOUT_S = 2.0
#: a node whose parameter services never answer is given up after this many calls
PARAMETER_CALL_ATTEMPTS = 5


class _Capture:
    """The parameter capture of one remote node: its two clients and the call in flight."""

    def __init__(self, node: Node, fqn: str) -> None:
        self.fqn = fqn
        self.list_client = node.create_client(ListParameters, f'{fqn}/list_parameters')
        self.get_client = node.create_client(GetParameters, f'{fqn}/get_parameters')
        self.busy_since: Optional[float] = None
        self.pending: Optional[Tuple[Any, Any]] = None  # (client, future) of the call
        self.attempts = 0
        self.done = False

    def cancel(self) -> None:
        """Forget the call in flight (it timed out)."""
        if self.pending is not None:
            client, future = self.pending
            client.remove_pending_request(future)
            self.pending = None


class McapRecorderNode(ClosingNode):
    """The ``mcap_recorder`` node (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(RECORDER_NODE, **kwargs)
        # parameters
        self.params = NodeConfig(self, RecorderConfig)
        self.add_on_set_parameters_callback(refuse_shared_changes)  # its stamp check uses them
        self.params.on_change(self._on_config)
        shared: SharedConfig = self.params.shared
        config: RecorderConfig = self.params.section
        # core objects
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._clock = self.get_clock()
        self._sim_time = self._clock.ros_time_is_active
        self._wanted = [self.resolve_topic_name(t) for t in config.topics]
        self.bag = BagRecorder(config, shared.period_ns,
                               [self.resolve_topic_name(t) for t in PER_TICK_TOPICS],
                               self.get_logger(), sys.argv)
        self._captures: Dict[str, _Capture] = {}
        # publishers
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        # services
        self.create_service(Trigger, '~/start', self._on_start)
        self.create_service(Trigger, '~/stop', self._on_stop)
        self.create_service(Trigger, '~/split', self._on_split)
        # timers
        self._discovery_timer = self.create_timer(config.discovery_period_s, self._discover,
                                                  clock=self._steady)
        self.create_timer(MAINTAIN_PERIOD_S, self._maintain, clock=self._steady)
        self._diag_timer = self.create_timer(config.diagnostics_period_s,
                                             self._publish_diagnostics, clock=self._steady)
        if config.autostart:
            self.start()
        self._discover()

    # -- configuration -------------------------------------------------------------------------
    @property
    def config(self) -> RecorderConfig:
        """Return the current recorder settings."""
        return self.params.section

    def _on_config(self, shared: SharedConfig, config: RecorderConfig) -> None:
        self._discovery_timer.timer_period_ns = s_to_ns(config.discovery_period_s)
        self._diag_timer.timer_period_ns = s_to_ns(config.diagnostics_period_s)
        self.bag.set_config(config)

    # -- recording -------------------------------------------------------------------------------
    @property
    def recording(self) -> Optional[Recording]:
        """Return the open bag; None when stopped."""
        return self.bag.recording

    def start(self) -> Path:
        """Open a new bag folder and start writing; return the folder."""
        recording = self.bag.start(self.get_fully_qualified_name(), self._own_parameters())
        for capture in self._captures.values():  # every node's parameters again, for this bag
            capture.cancel()
            capture.done = False
            capture.busy_since = None
            capture.attempts = 0
        return recording.bag_dir

    def stop(self) -> Optional[Recording]:
        """Close the bag (metadata record, summary, metadata.yaml); return it."""
        return self.bag.stop()

    close = stop  # SIGINT, SIGTERM, shutdown: the bag is closed before the node is destroyed

    def _on_message(self, topic: str, data: bytes) -> None:
        state = self.bag.states.get(topic)
        if state is not None:
            # the node clock is the system clock unless sim time is on (time_ns: 25x cheaper)
            now = self._clock.now().nanoseconds if self._sim_time else time.time_ns()
            self.bag.recording.write(state, data, now)

    def _maintain(self) -> None:
        self._sim_time = self._clock.ros_time_is_active  # use_sim_time may change
        self.bag.maintain()

    # -- discovery: topics and nodes -------------------------------------------------------------
    def _discover(self) -> None:
        for topic in self._wanted:
            if topic not in self.bag.topics:
                self._try_subscribe(topic)
        if self.config.capture_parameters and self.bag.recording is not None:
            self._capture_parameters()

    def _try_subscribe(self, topic: str) -> None:
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return
        offers = tuple(offered_profile(info.qos_profile) for info in infos)
        chosen = self.bag.choose(topic, [info.topic_type for info in infos], offers)
        if chosen is None:
            return
        type_name, cls, want = chosen
        qos = QoSProfile(history=HistoryPolicy[want.history.upper()], depth=want.depth,
                         reliability=ReliabilityPolicy[want.reliability.upper()],
                         durability=DurabilityPolicy[want.durability.upper()])
        self.create_subscription(cls, topic, partial(self._on_message, topic), qos, raw=True)
        self.bag.add_topic(topic, type_name, offers)
        self.get_logger().info(
            f'recording {topic} ({type_name}, {len(infos)} publisher(s), '
            f'{want.reliability}, {want.durability})')

    def _own_parameters(self) -> Dict[str, Any]:
        names = self.list_parameters([], 0).names
        return {p.name: p.value for p in self.get_parameters(names)}

    def _capture_parameters(self) -> None:
        ns = self.get_namespace()
        now = ns_to_s(self._steady.now().nanoseconds)
        for name, namespace in self.get_node_names_and_namespaces():
            if namespace != ns or name.startswith('_'):
                continue
            fqn = f'{ns.rstrip("/")}/{name}'
            if fqn == self.get_fully_qualified_name():
                continue
            capture = self._captures.get(fqn)
            if capture is None:
                capture = self._captures[fqn] = _Capture(self, fqn)
            if capture.done:
                continue
            if capture.busy_since is not None:
                if now - capture.busy_since < PARAMETER_CALL_TIMEOUT_S:
                    continue
                capture.cancel()
                if capture.attempts >= PARAMETER_CALL_ATTEMPTS:
                    capture.done = True
                    self.get_logger().warning(f'{fqn} does not answer parameter requests; '
                                              'its parameters are not in the bag')
                    continue
            if capture.list_client.service_is_ready() and capture.get_client.service_is_ready():
                capture.busy_since = now
                capture.attempts += 1
                future = capture.list_client.call_async(ListParameters.Request(depth=0))
                capture.pending = (capture.list_client, future)
                future.add_done_callback(partial(self._on_list, capture))

    def _on_list(self, capture: _Capture, future: Any) -> None:
        response = future.result()
        if response is None or self.bag.recording is None:
            capture.busy_since = None
            return
        result: ListParametersResult = response.result
        names = sorted(result.names)
        request = GetParameters.Request(names=names)
        future = capture.get_client.call_async(request)
        capture.pending = (capture.get_client, future)
        future.add_done_callback(partial(self._on_get, capture, names))

    def _on_get(self, capture: _Capture, names: List[str], future: Any) -> None:
        response = future.result()
        capture.busy_since = None
        capture.pending = None
        if (response is None or len(response.values) != len(names)
                or self.bag.recording is None):
            return
        values = {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}
        capture.done = True
        self.bag.store_parameters(capture.fqn, values)

    # -- services --------------------------------------------------------------------------------
    def _on_start(self, request: Trigger.Request, response: Trigger.Response):
        if self.bag.recording is not None:
            response.success = False
            response.message = f'already recording to {self.bag.recording.current_path}'
            return response
        try:
            bag_dir = self.start()
        except (OSError, ConfigurationError) as err:
            response.success, response.message = False, f'cannot start: {err}'
            return response
        response.success, response.message = True, f'recording to {bag_dir}'
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response):
        recording = self.stop()
        if recording is None:
            response.success, response.message = False, 'not recording'
            return response
        response.success = True
        response.message = (f'closed {recording.bag_dir}: {recording.message_count} messages in '
                            f'{len(recording.paths)} file(s){gap_text(recording)}')
        return response

    def _on_split(self, request: Trigger.Request, response: Trigger.Response):
        if self.bag.recording is None:
            response.success, response.message = False, 'not recording'
            return response
        path = self.bag.recording.split()
        response.success, response.message = True, f'now writing {path}'
        return response

    # -- diagnostics -----------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        level, message = self.bag.status()
        self._diag_pub.publish(messages.diagnostic_array(
            self.get_clock().now().nanoseconds, self.get_fully_qualified_name(),
            'mcap_recorder', level, message, self.bag.diagnostic_values()))


def main(args=None) -> int:
    """Run the recorder until SIGINT/SIGTERM."""
    return spin_node(McapRecorderNode, args)


if __name__ == '__main__':
    sys.exit(main())
