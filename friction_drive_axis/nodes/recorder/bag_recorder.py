"""
The recorder node's core without ROS: what is recorded, the bag open now, the run's configuration.

:class:`BagRecorder` decides whether and how a discovered topic is recorded (one message type,
an installed definition, the QoS ``ros2 bag record`` would choose), opens one
:class:`~friction_drive_axis.bag.bag_folder.Recording` per bag folder with every topic seen so far
in it (per-tick topics with a stamp check), stores the run's configuration as Metadata records
(:mod:`~friction_drive_axis.bag.run_config`) and says what the diagnostics report. The node only
discovers, subscribes, serves and hands in the serialized messages with their receive times.
"""

import os
from pathlib import Path
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

from friction_drive_axis.bag.bag_folder import new_bag_dir, Recording, TopicState
from friction_drive_axis.bag.message_definitions import (DefinitionNotFoundError, message_class,
                                                         MessageDefinitions)
from friction_drive_axis.bag.metadata_yaml import QosProfile
from friction_drive_axis.bag.run_config import (CONFIG_RECORD, config_record,
                                                effective_params_tree, NODE_PARAMETERS_RECORD,
                                                node_parameters_record, PARAMS_FILE_RECORD,
                                                params_file_record)
from friction_drive_axis.core.config.recorder import RecorderConfig
from friction_drive_axis.errors import ConfigurationError
from friction_drive_axis.interface import (CONTROLLER_STATE, JOINT_COMMAND, JOINT_STATES,
                                           SIM_TRUE_STATE_IN_NAMESPACE)

#: topics whose stamps advance by one servo period per message
PER_TICK_TOPICS = (JOINT_STATES, JOINT_COMMAND, CONTROLLER_STATE, SIM_TRUE_STATE_IN_NAMESPACE)


def offered_profile(qos: Any) -> QosProfile:
    """Turn an rclpy QoSProfile (of a TopicEndpointInfo) into the profile rosbag2 records."""
    return QosProfile(qos.history.name.lower(), int(qos.depth), qos.reliability.name.lower(),
                      qos.durability.name.lower(), qos.deadline.nanoseconds,
                      qos.lifespan.nanoseconds, qos.liveliness.name.lower(),
                      qos.liveliness_lease_duration.nanoseconds,
                      bool(qos.avoid_ros_namespace_conventions))


def subscription_profile(offers: Sequence[QosProfile], depth: int) -> QosProfile:
    """
    Return the QoS that matches every offer (rosbag2's rule) with a deep queue.

    Reliable when all offers are, transient-local when all are; keep-all for ``depth`` 0, else
    keep-last ``depth``.
    """
    reliable = bool(offers) and all(o.reliability == 'reliable' for o in offers)
    latched = bool(offers) and all(o.durability == 'transient_local' for o in offers)
    return QosProfile(history='keep_all' if depth == 0 else 'keep_last', depth=max(depth, 1),
                      reliability='reliable' if reliable else 'best_effort',
                      durability='transient_local' if latched else 'volatile')


def params_files_from_argv(argv: Sequence[str]) -> List[str]:
    """Return the ``--params-file`` paths of a ROS command line, in order."""
    out = []
    for k, arg in enumerate(argv[:-1]):
        if arg == '--params-file':
            out.append(argv[k + 1])
    return out


def gap_text(recording: Recording) -> str:
    """Return ``'; STAMP GAPS ...'`` naming the per-tick topics with gaps ('' when none)."""
    bad = [f'{t.name}: {t.check.missing} missing in {t.check.gaps} gaps, '
           f'{t.check.backwards} backwards' for t in recording.topics.values()
           if t.check is not None and not t.check.ok]
    return ('; STAMP GAPS ' + '; '.join(bad)) if bad else ''


class BagRecorder:
    """
    The recorder across its bags (see the module docstring).

    :param config: the recorder settings (replace with :meth:`set_config`).
    :param period_ns: the servo period, which per-tick stamps advance by.
    :param per_tick: fully qualified names of the per-tick topics (stamp-checked).
    :param logger: where to report (``info``, ``warning``, ``error``: the node's logger).
    :param argv: the command line, for its ``--params-file`` when ``config.params_file`` is
        empty.
    :param ros_distro: written into the bag metadata (default: ``$ROS_DISTRO`` or jazzy).
    """

    def __init__(self, config: RecorderConfig, period_ns: int, per_tick: Iterable[str],
                 logger: Any, argv: Sequence[str] = (), ros_distro: Optional[str] = None
                 ) -> None:
        self.config = config
        self.definitions = MessageDefinitions()
        self.recording: Optional[Recording] = None
        #: topic -> its state in the open recording
        self.states: Dict[str, TopicState] = {}
        #: every topic decided on: type, offered QoS, whether it is subscribed
        self.topics: Dict[str, Tuple[str, Tuple[QosProfile, ...], bool]] = {}
        #: fully qualified node -> its parameters, for the open recording
        self.node_params: Dict[str, Dict[str, Any]] = {}
        self._period_ns = period_ns
        self._per_tick = frozenset(per_tick)
        self._log = logger
        self._ros_distro = ros_distro or os.environ.get('ROS_DISTRO', 'jazzy')
        self.params_file = self._read_params_file(argv)

    def set_config(self, config: RecorderConfig) -> None:
        """Apply new settings: flush_interval_s at once, file settings from the next file on."""
        self.config = config
        if self.recording is not None:
            self.recording.config = config

    def _read_params_file(self, argv: Sequence[str]) -> Optional[Tuple[str, str]]:
        paths = ([self.config.params_file] if self.config.params_file
                 else params_files_from_argv(argv))
        if not paths:
            return None
        path = paths[-1]
        try:
            return path, Path(path).read_text(encoding='utf-8')
        except OSError as err:
            self._log.warning(f'cannot read the parameters file {path}: {err}')
            return None

    # -- topics ----------------------------------------------------------------------------------
    def choose(self, topic: str, type_names: Sequence[str], offers: Sequence[QosProfile]
               ) -> Optional[Tuple[str, Any, QosProfile]]:
        """
        Decide whether and how a topic with publishers is recorded.

        :param type_names: the type of each publisher.
        :param offers: the QoS each publisher offers.
        :returns: ``(type name, message class, subscription QoS)``; None when the topic is not
            recorded (its publishers disagree on the type, or the type is not installed): that
            is logged, and the topic counts as decided.
        """
        types = sorted(set(type_names))
        if len(types) != 1:
            self._log.warning(f'{topic} has publishers of several types {types}; not recorded')
            self.topics[topic] = (types[0], (), False)
            return None
        type_name = types[0]
        try:
            self.definitions.full_text(type_name)
            cls = message_class(type_name)
        except (DefinitionNotFoundError, ImportError, AttributeError, ValueError) as err:
            self._log.error(f'cannot record {topic} ({type_name}): {err}')
            self.topics[topic] = (type_name, (), False)
            return None
        return type_name, cls, subscription_profile(offers, self.config.queue_depth)

    def add_topic(self, topic: str, type_name: str, offers: Tuple[QosProfile, ...]) -> None:
        """Record a subscribed topic, in the open bag and in every later one."""
        self.topics[topic] = (type_name, offers, True)
        if self.recording is not None:
            self._add_to_recording(topic, type_name, offers)

    def _add_to_recording(self, topic: str, type_name: str,
                          offers: Tuple[QosProfile, ...]) -> None:
        period = self._period_ns if topic in self._per_tick else None
        self.states[topic] = self.recording.add_topic(topic, type_name, offers,
                                                      period_ns=period)

    # -- bags ------------------------------------------------------------------------------------
    def start(self, node: str, parameters: Dict[str, Any]) -> Recording:
        """
        Open a new bag folder with the run's configuration and every topic seen so far.

        :param node: the recorder's fully qualified name.
        :param parameters: its parameters now.
        """
        config = self.config
        bag_dir = new_bag_dir(Path(config.output_dir), config.bag_name)
        self.recording = Recording(bag_dir, config, self.definitions, self._ros_distro)
        self.states = {}
        if self.params_file is not None:
            self.recording.add_metadata(PARAMS_FILE_RECORD, params_file_record(*self.params_file))
        # parameters as they are at the start of this recording
        self.node_params = {}
        self.store_parameters(node, parameters)
        for topic, (type_name, offers, subscribed) in self.topics.items():
            if subscribed:  # a refused topic (several types, type not installed) stays out
                self._add_to_recording(topic, type_name, offers)
        self._log.info(f'recording to {self.recording.current_path}')
        return self.recording

    def stop(self) -> Optional[Recording]:
        """Close the bag (metadata record, summary, metadata.yaml); return it."""
        recording, self.recording = self.recording, None
        if recording is None:
            return None
        recording.close()
        self.states = {}
        counts = ', '.join(f'{name} {n}' for name, n in recording.counts().items())
        self._log.info(f'closed {recording.bag_dir}: {recording.message_count} messages '
                       f'in {len(recording.paths)} file(s) ({counts}){gap_text(recording)}')
        return recording

    def maintain(self) -> None:
        """Flush the open bag when a message waited ``flush_interval_s``."""
        if self.recording is not None:
            self.recording.maintain()

    def store_parameters(self, node: str, parameters: Dict[str, Any]) -> None:
        """Store one node's parameters and the effective configuration in the open bag."""
        self.node_params[node] = parameters
        recording = self.recording
        if recording is None:
            return
        recording.add_metadata(NODE_PARAMETERS_RECORD, node_parameters_record(node, parameters))
        text = self.params_file[1] if self.params_file is not None else None
        try:
            tree, sources = effective_params_tree(text, list(self.node_params.items()))
        except ConfigurationError as err:
            self._log.warning(f'configuration of the run is not valid: {err}')
            return
        recording.add_metadata(CONFIG_RECORD, config_record(tree, sources))
        self._log.info(f'stored the parameters of {node}')

    # -- diagnostics -----------------------------------------------------------------------------
    def diagnostic_values(self) -> List[Tuple[str, str]]:
        """Return the key/values of the recorder's diagnostics (counts, gaps, file)."""
        recording = self.recording
        values = [('recording', str(recording is not None)),
                  ('subscribed', str(sum(1 for v in self.topics.values() if v[2])))]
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
                           (f'duplicates {topic.name}', str(c.duplicates)),
                           (f'irregular {topic.name}', str(c.irregular))]
        return values

    def status(self) -> Tuple[str, str]:
        """Return the diagnostics level and message: stopped, recording, or stamp gaps."""
        recording = self.recording
        if recording is None:
            return 'ok', 'stopped'
        if any(t.check is not None and not t.check.ok for t in recording.topics.values()):
            return 'warn', f'recording {recording.current_path.name}: stamp gaps'
        return 'ok', f'recording {recording.current_path.name}'
