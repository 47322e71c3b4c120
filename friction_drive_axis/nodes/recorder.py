"""
The MCAP recorder node ``mcap_recorder``: rosbag2-compatible bags of the axis topics.

Thin glue around the ROS-free :class:`~friction_drive_axis.bag.recording.Recording`:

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
import importlib
import os
from pathlib import Path
import sys
import time
from typing import Any, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from friction_drive_axis.bag.recording import new_bag_dir, Recording
from friction_drive_axis.bag.rosbag2_yaml import QosProfile
from friction_drive_axis.bag.run_config import (CONFIG_RECORD, config_record,
                                                effective_params_tree, NODE_PARAMETERS_RECORD,
                                                node_parameters_record, PARAMS_FILE_RECORD,
                                                params_file_record)
from friction_drive_axis.bag.schemas import DefinitionNotFoundError, MessageDefinitions
from friction_drive_axis.core.config import SharedConfig
from friction_drive_axis.core.errors import ConfigurationError
from friction_drive_axis.core.recorder_config import RecorderConfig
from friction_drive_axis.interface import (CONTROLLER_STATE, DIAGNOSTICS, JOINT_COMMAND,
                                           JOINT_STATES, RECORDER_NODE)
from friction_drive_axis.nodes import messages
from friction_drive_axis.nodes.parameters import NodeConfig
from friction_drive_axis.nodes.qos import DIAGNOSTICS_QOS
from friction_drive_axis.nodes.spin import spin_node
from rcl_interfaces.msg import ListParametersResult
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

#: topics whose stamps advance by one servo period per message
PER_TICK_TOPICS = (JOINT_STATES, JOINT_COMMAND, CONTROLLER_STATE)
#: period of the flush check [s] (adds to flush_interval_s in the SIGKILL bound)
MAINTAIN_PERIOD_S = 0.1
#: longest wait for a node's parameter services before trying again [s]
PARAMETER_CALL_TIMEOUT_S = 2.0
#: a node whose parameter services never answer is given up after this many calls
PARAMETER_CALL_ATTEMPTS = 5


def message_class(type_name: str) -> Any:
    """Import the Python class of ``pkg/msg/Type``."""
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def offered_profile(qos: Any) -> QosProfile:
    """Turn an rclpy QoSProfile (of a TopicEndpointInfo) into the profile rosbag2 records."""
    return QosProfile(qos.history.name.lower(), int(qos.depth), qos.reliability.name.lower(),
                      qos.durability.name.lower(), qos.deadline.nanoseconds,
                      qos.lifespan.nanoseconds, qos.liveliness.name.lower(),
                      qos.liveliness_lease_duration.nanoseconds,
                      bool(qos.avoid_ros_namespace_conventions))


def subscription_qos(offers: List[QosProfile], depth: int) -> QoSProfile:
    """Return the QoS that matches every offer (rosbag2's rule) with a deep queue."""
    reliable = bool(offers) and all(o.reliability == 'reliable' for o in offers)
    latched = bool(offers) and all(o.durability == 'transient_local' for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if depth == 0 else HistoryPolicy.KEEP_LAST,
        depth=max(depth, 1),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def params_files_from_argv(argv: List[str]) -> List[str]:
    """Return the ``--params-file`` paths of a ROS command line, in order."""
    out = []
    for k, arg in enumerate(argv[:-1]):
        if arg == '--params-file':
            out.append(argv[k + 1])
    return out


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


class McapRecorder(Node):
    """The ``mcap_recorder`` node (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(RECORDER_NODE, **kwargs)
        # parameters
        self.params = NodeConfig(self, RecorderConfig)
        self.params.on_change(self._on_config)
        shared: SharedConfig = self.params.shared
        config: RecorderConfig = self.params.section
        # core objects
        self._definitions = MessageDefinitions()
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._clock = self.get_clock()
        self._sim_time = self._clock.ros_time_is_active
        self._period_ns = shared.period_ns
        self._wanted = [self.resolve_topic_name(t) for t in config.topics]
        self._per_tick = {self.resolve_topic_name(t) for t in PER_TICK_TOPICS}
        self._subscribed: Dict[str, Tuple[str, Tuple[QosProfile, ...], Any]] = {}
        self._states: Dict[str, Any] = {}  # topic -> TopicState of the open recording
        self._recording: Optional[Recording] = None
        self._captures: Dict[str, _Capture] = {}
        self._node_params: Dict[str, Dict[str, Any]] = {}
        self._params_file = self._read_params_file(config)
        self._ros_distro = os.environ.get('ROS_DISTRO', 'jazzy')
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
        self._discovery_timer.timer_period_ns = round(config.discovery_period_s * 1e9)
        self._diag_timer.timer_period_ns = round(config.diagnostics_period_s * 1e9)
        if self._recording is not None:
            # flush_interval_s applies now; file settings from the next file on
            self._recording.config = config

    def _read_params_file(self, config: RecorderConfig) -> Optional[Tuple[str, str]]:
        paths = [config.params_file] if config.params_file else params_files_from_argv(sys.argv)
        if not paths:
            return None
        path = paths[-1]
        try:
            return path, Path(path).read_text(encoding='utf-8')
        except OSError as err:
            self.get_logger().warning(f'cannot read the parameters file {path}: {err}')
            return None

    # -- recording -------------------------------------------------------------------------------
    @property
    def recording(self) -> Optional[Recording]:
        """Return the open bag; None when stopped."""
        return self._recording

    def start(self) -> Path:
        """Open a new bag folder and start writing; return the folder."""
        config = self.config
        bag_dir = new_bag_dir(Path(config.output_dir), config.bag_name)
        self._recording = Recording(bag_dir, config, self._definitions, self._ros_distro)
        self._states = {}
        if self._params_file is not None:
            self._recording.add_metadata(PARAMS_FILE_RECORD,
                                         params_file_record(*self._params_file))
        # parameters as they are at the start of this recording
        self._node_params = {self.get_fully_qualified_name(): self._own_parameters()}
        for capture in self._captures.values():
            capture.cancel()
            capture.done = False
            capture.busy_since = None
            capture.attempts = 0
        self._write_node_records(self.get_fully_qualified_name())
        for topic, (type_name, offers, _) in self._subscribed.items():
            self._add_to_recording(topic, type_name, offers)
        self.get_logger().info(f'recording to {self._recording.current_path}')
        return bag_dir

    def stop(self) -> Optional[Recording]:
        """Close the bag (metadata record, summary, metadata.yaml); return it."""
        recording, self._recording = self._recording, None
        if recording is None:
            return None
        recording.close()
        self._states = {}
        counts = ', '.join(f'{name} {n}' for name, n in recording.counts().items())
        gaps = self._gap_text(recording)
        self.get_logger().info(f'closed {recording.bag_dir}: {recording.message_count} messages '
                               f'in {len(recording.paths)} file(s) ({counts}){gaps}')
        return recording

    def _gap_text(self, recording: Recording) -> str:
        bad = [f'{t.name}: {t.check.missing} missing in {t.check.gaps} gaps, '
               f'{t.check.backwards} backwards' for t in recording.topics.values()
               if t.check is not None and not t.check.ok]
        return ('; STAMP GAPS ' + '; '.join(bad)) if bad else ''

    def _add_to_recording(self, topic: str, type_name: str,
                          offers: Tuple[QosProfile, ...]) -> None:
        period = self._period_ns if topic in self._per_tick else None
        self._states[topic] = self._recording.add_topic(topic, type_name, offers,
                                                        period_ns=period)

    def _on_message(self, topic: str, data: bytes) -> None:
        state = self._states.get(topic)
        if state is not None:
            # the node clock is the system clock unless sim time is on (time_ns: 25x cheaper)
            now = self._clock.now().nanoseconds if self._sim_time else time.time_ns()
            self._recording.write(state, data, now)

    def _maintain(self) -> None:
        self._sim_time = self._clock.ros_time_is_active  # use_sim_time may change
        if self._recording is not None:
            self._recording.maintain()

    # -- discovery: topics and nodes -------------------------------------------------------------
    def _discover(self) -> None:
        for topic in self._wanted:
            if topic not in self._subscribed:
                self._try_subscribe(topic)
        if self.config.capture_parameters and self._recording is not None:
            self._capture_parameters()

    def _try_subscribe(self, topic: str) -> None:
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return
        types = sorted({info.topic_type for info in infos})
        if len(types) != 1:
            self.get_logger().warning(f'{topic} has publishers of several types {types}; '
                                      'not recorded')
            self._subscribed[topic] = (types[0], (), None)
            return
        type_name = types[0]
        offers = tuple(offered_profile(info.qos_profile) for info in infos)
        try:
            self._definitions.full_text(type_name)
            cls = message_class(type_name)
        except (DefinitionNotFoundError, ImportError, AttributeError, ValueError) as err:
            self.get_logger().error(f'cannot record {topic} ({type_name}): {err}')
            self._subscribed[topic] = (type_name, (), None)
            return
        qos = subscription_qos(list(offers), self.config.queue_depth)
        sub = self.create_subscription(cls, topic, partial(self._on_message, topic), qos,
                                       raw=True)
        self._subscribed[topic] = (type_name, offers, sub)
        if self._recording is not None:
            self._add_to_recording(topic, type_name, offers)
        self.get_logger().info(
            f'recording {topic} ({type_name}, {len(infos)} publisher(s), '
            f'{qos.reliability.name.lower()}, {qos.durability.name.lower()})')

    def _own_parameters(self) -> Dict[str, Any]:
        names = self.list_parameters([], 0).names
        return {p.name: p.value for p in self.get_parameters(names)}

    def _capture_parameters(self) -> None:
        ns = self.get_namespace()
        now = self._steady.now().nanoseconds * 1e-9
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
        if response is None or self._recording is None:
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
        if response is None or len(response.values) != len(names) or self._recording is None:
            return
        values = {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}
        capture.done = True
        self._node_params[capture.fqn] = values
        self._write_node_records(capture.fqn)

    def _write_node_records(self, fqn: str) -> None:
        recording = self._recording
        if recording is None:
            return
        recording.add_metadata(NODE_PARAMETERS_RECORD,
                               node_parameters_record(fqn, self._node_params[fqn]))
        text = self._params_file[1] if self._params_file is not None else None
        try:
            tree, sources = effective_params_tree(text, list(self._node_params.items()))
        except ConfigurationError as err:
            self.get_logger().warning(f'configuration of the run is not valid: {err}')
            return
        recording.add_metadata(CONFIG_RECORD, config_record(tree, sources))
        self.get_logger().info(f'stored the parameters of {fqn}')

    # -- services --------------------------------------------------------------------------------
    def _on_start(self, request: Trigger.Request, response: Trigger.Response):
        if self._recording is not None:
            response.success = False
            response.message = f'already recording to {self._recording.current_path}'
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
                            f'{len(recording.paths)} file(s){self._gap_text(recording)}')
        return response

    def _on_split(self, request: Trigger.Request, response: Trigger.Response):
        if self._recording is None:
            response.success, response.message = False, 'not recording'
            return response
        path = self._recording.split()
        response.success, response.message = True, f'now writing {path}'
        return response

    # -- diagnostics -----------------------------------------------------------------------------
    def diagnostic_values(self) -> List[Tuple[str, str]]:
        """Return the key/values of the recorder's diagnostics (counts, gaps, file)."""
        recording = self._recording
        values = [('recording', str(recording is not None)),
                  ('subscribed', str(sum(1 for v in self._subscribed.values() if v[2])))]
        if recording is None:
            return values
        values += [('bag', str(recording.bag_dir)), ('file', str(recording.current_path)),
                   ('files', str(len(recording.paths))),
                   ('messages', str(recording.message_count)),
                   ('bytes', str(recording.size_bytes))]
        for topic in recording.topics.values():
            values.append((f'count {topic.name}', str(topic.count)))
            if topic.check is not None:
                c = topic.check
                values += [(f'missing {topic.name}', str(c.missing)),
                           (f'gaps {topic.name}', str(c.gaps)),
                           (f'backwards {topic.name}', str(c.backwards)),
                           (f'irregular {topic.name}', str(c.irregular))]
        return values

    def _publish_diagnostics(self) -> None:
        recording = self._recording
        if recording is None:
            level, message = 'ok', 'stopped'
        elif any(t.check is not None and not t.check.ok for t in recording.topics.values()):
            level, message = 'warn', f'recording {recording.current_path.name}: stamp gaps'
        else:
            level, message = 'ok', f'recording {recording.current_path.name}'
        self._diag_pub.publish(messages.diagnostic_array(
            self.get_clock().now().nanoseconds, self.get_fully_qualified_name(),
            'mcap_recorder', level, message, self.diagnostic_values()))

    def destroy_node(self) -> None:
        """Close the bag (SIGINT, SIGTERM, shutdown), then destroy the node."""
        try:
            self.stop()
        finally:
            super().destroy_node()


def main(args=None) -> int:
    """Run the recorder until SIGINT/SIGTERM."""
    return spin_node(McapRecorder, args)


if __name__ == '__main__':
    sys.exit(main())
