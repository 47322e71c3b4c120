"""
The axis signals of a bag as numpy arrays, ready for step analysis and figures.

One pass over the bag (:class:`~friction_drive_axis.bag.reader.BagReader`) decodes the topics
of one axis namespace (``friction_drive_axis.interface``): ``joint_states``, ``joint_command``,
``setpoint``, ``controller_state``, ``enabled``, ``step_events``, the simulated backend's
``axis_driver/sim/true_state`` (when the bag has it), ``/diagnostics`` and
``/parameter_events`` (:mod:`~friction_drive_axis.analysis.parameter_changes`). Times are
integer nanoseconds: ``stamp_ns`` the header stamp (what the analysis times everything by),
``log_ns`` the recorder's receive time. The run's configuration comes from the bag's own
records (:func:`~friction_drive_axis.bag.run_config.config_from_records`).
"""

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

from friction_drive_axis import interface
from friction_drive_axis.analysis.parameter_changes import changes_of_event, ParameterChange
from friction_drive_axis.bag.reader import BagReader, Progress, TopicInfo
from friction_drive_axis.bag.run_config import config_from_records
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.errors import BagError
from friction_drive_axis.timebase import NS_PER_S
import numpy as np
import yaml


@dataclass
class Series:
    """Time-stamped samples of one topic: ``values[i, j]`` is column ``names[j]`` of sample i."""

    stamp_ns: np.ndarray
    log_ns: np.ndarray
    values: np.ndarray
    names: Tuple[str, ...]

    def __len__(self) -> int:
        """Return the number of samples."""
        return len(self.stamp_ns)

    def column(self, name: str) -> np.ndarray:
        """Return one column by name."""
        return self.values[:, self.names.index(name)]

    @classmethod
    def empty(cls, names: Sequence[str]) -> 'Series':
        """Return a series without samples."""
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64),
                   np.zeros((0, len(names))), tuple(names))


@dataclass(frozen=True)
class StatusRecord:
    """One DiagnosticStatus of a DiagnosticArray (step event or /diagnostics)."""

    stamp_ns: int
    log_ns: int
    name: str
    level: int
    message: str
    hardware_id: str
    values: Dict[str, str]


@dataclass
class RecordedRun:
    """What a bag holds about one axis."""

    path: Path
    namespace: str
    topics: Dict[str, TopicInfo]
    joint_states: Series
    joint_command: Series
    setpoints: Series
    controller_state: Series
    enabled: Series
    step_events: List[StatusRecord]
    diagnostics: List[StatusRecord]
    config: Optional[AxisConfig]
    config_source: str
    metadata: List[Tuple[str, Dict[str, str]]] = field(default_factory=list)
    warnings: List[str] = field(default_factory=list)
    truncated: bool = False
    size_bytes: int = 0
    parameter_changes: List[ParameterChange] = field(default_factory=list)
    #: the carriage's true state (a simulated backend's ~/sim/true_state; empty: not known)
    true_state: Series = field(default_factory=lambda: Series.empty(TRUE_STATE_COLUMNS))

    @property
    def rosbag2_metadata(self) -> Optional[Dict[str, Any]]:
        """Return the last ``rosbag2`` metadata record parsed (None: the bag was not closed)."""
        records = [d for n, d in self.metadata if n == 'rosbag2' and 'serialized_metadata' in d]
        return yaml.safe_load(records[-1]['serialized_metadata']) if records else None

    def topic(self, name: str) -> Optional[TopicInfo]:
        """Return the info of an axis topic by its relative name (None when not in the bag)."""
        return self.topics.get(resolve(self.namespace, name))


def resolve(namespace: str, name: str) -> str:
    """Return the full name of an interface topic in ``namespace``."""
    return name if name.startswith('/') else f'{namespace.rstrip("/")}/{name}'


def find_namespace(topics: Sequence[str], namespace: Optional[str] = None) -> str:
    """
    Return the namespace of the axis recorded in a bag.

    :param topics: the bag's topic names.
    :param namespace: the one asked for (checked), or None to take the only one present.
    :raises BagError: no joint_states topic, the asked one is missing, or several axes and none
        chosen.
    """
    suffix = '/' + interface.JOINT_STATES
    found = sorted(t[:-len(suffix)] or '/' for t in topics if t.endswith(suffix))
    if namespace is not None:
        ns = '/' + namespace.strip('/') if namespace.strip('/') else '/'
        if ns not in found:
            raise BagError(f'the bag has no {resolve(ns, interface.JOINT_STATES)} (axes in it: '
                           f'{", ".join(found) or "none"}).')
        return ns
    if not found:
        raise BagError('the bag has no joint_states topic, so it holds no axis run.')
    if len(found) > 1:
        raise BagError(f'the bag holds several axes ({", ".join(found)}): choose one with '
                       '--namespace.')
    return found[0]


class _Columns:
    """Growable columns of one topic."""

    def __init__(self, width: int) -> None:
        self.stamp: List[int] = []
        self.log: List[int] = []
        self.rows: List[Sequence[float]] = []
        self.width = width
        self.names: Tuple[str, ...] = ()

    def add(self, stamp: int, log: int, row: Sequence[float]) -> None:
        self.stamp.append(stamp)
        self.log.append(log)
        self.rows.append(row)

    def series(self, names: Sequence[str]) -> Series:
        if not self.stamp:
            return Series.empty(names)
        values = np.array(self.rows, dtype=float).reshape(len(self.rows), len(names))
        return Series(np.array(self.stamp, np.int64), np.array(self.log, np.int64), values,
                      tuple(names))


def _first(values: Sequence[float]) -> float:
    return values[0] if values else float('nan')


def _or_zero(values: Sequence[float]) -> float:
    return values[0] if values else 0.0


def _status_records(msg: Any, log: int) -> List[StatusRecord]:
    stamp = msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec
    out = []
    for s in msg.status:
        level = s.level if isinstance(s.level, int) else int.from_bytes(bytes(s.level), 'little')
        out.append(StatusRecord(stamp, log, s.name, level, s.message, s.hardware_id,
                                {kv.key: kv.value for kv in s.values}))
    return out


def load_run(path: Path, namespace: Optional[str] = None,
             progress: Optional[Progress] = None) -> RecordedRun:
    """
    Read the axis of a bag into arrays.

    :param path: a ``.mcap`` file or a bag folder.
    :param namespace: the axis namespace (default: the only one in the bag).
    :param progress: called with (bytes read, total bytes) after every chunk.
    :raises BagError: unreadable bag, no axis, or several axes and none chosen.
    """
    with BagReader(path) as reader:
        return _load(reader, namespace, progress)


_AXIS_TOPICS = ((interface.JOINT_STATES, 3), (interface.JOINT_COMMAND, 1),
                (interface.SETPOINT, 3), (interface.CONTROLLER_STATE, 0),
                (interface.ENABLED, 1), (interface.STEP_EVENTS, 0),
                (interface.SIM_TRUE_STATE_IN_NAMESPACE, 3))
#: the columns of :attr:`RecordedRun.true_state`
TRUE_STATE_COLUMNS = ('position', 'velocity', 'friction')
#: the columns of :attr:`RecordedRun.setpoints` (the limits are 0 for a step)
SETPOINT_COLUMNS = ('target', 'max_velocity', 'max_acceleration')


class _Axis:
    """The decoded topics of one namespace."""

    def __init__(self) -> None:
        self.cols = {name: _Columns(width) for name, width in _AXIS_TOPICS}
        self.events: List[StatusRecord] = []
        self.state_names: Optional[Tuple[str, ...]] = None


def _role(name: str) -> Tuple[Optional[str], Optional[str]]:
    """Return (namespace, interface topic) of a topic name ((None, None): not an axis topic)."""
    if name in (interface.DIAGNOSTICS, interface.PARAMETER_EVENTS):
        return None, name
    for rel, _ in _AXIS_TOPICS:
        if name.endswith('/' + rel):
            return name[:-len(rel) - 1] or '/', rel
    return None, None


def _load(reader: BagReader, namespace: Optional[str], progress: Optional[Progress]
          ) -> RecordedRun:
    axes: Dict[str, _Axis] = {}
    diagnostics: List[StatusRecord] = []
    changes: List[ParameterChange] = []
    roles: Dict[str, Tuple[Optional[str], Optional[str]]] = {}
    for topic, log, _, data in reader.messages(progress=progress):
        found = roles.get(topic.name)
        if found is None:
            found = roles[topic.name] = _role(topic.name)
        prefix, rel = found
        if rel is None:
            continue
        if topic.decoder is None:
            raise BagError(f'{topic.name} has no ros2msg schema, so it cannot be decoded.')
        msg = topic.decoder(data)
        if rel == interface.DIAGNOSTICS:
            diagnostics.extend(_status_records(msg, log))
            continue
        if rel == interface.PARAMETER_EVENTS:
            changes.extend(changes_of_event(msg, log))
            continue
        axis = axes.get(prefix)
        if axis is None:
            axis = axes[prefix] = _Axis()
        _take(rel, msg, log, axis)
    ns = find_namespace(list(reader.topics), namespace)
    axis = axes.get(ns) or _Axis()
    config, source = config_from_records(reader.metadata)
    cols = axis.cols
    js = cols[interface.JOINT_STATES].series(('position', 'velocity', 'effort'))
    return RecordedRun(
        Path(reader.path), ns, dict(reader.topics), js,
        cols[interface.JOINT_COMMAND].series(('effort',)),
        cols[interface.SETPOINT].series(SETPOINT_COLUMNS),
        cols[interface.CONTROLLER_STATE].series(axis.state_names or ()),
        cols[interface.ENABLED].series(('enabled',)),
        sorted(axis.events, key=lambda e: e.log_ns), diagnostics, config, source,
        list(reader.metadata), list(reader.warnings), reader.truncated, reader.size_bytes,
        changes, cols[interface.SIM_TRUE_STATE_IN_NAMESPACE].series(TRUE_STATE_COLUMNS))


def _take(role: str, msg: Any, log: int, axis: _Axis) -> None:
    cols = axis.cols
    if role in (interface.JOINT_STATES, interface.SIM_TRUE_STATE_IN_NAMESPACE):
        cols[role].add(msg.stamp_ns, log, (_first(msg.position), _first(msg.velocity),
                                           _first(msg.effort)))
    elif role == interface.JOINT_COMMAND:
        cols[role].add(msg.stamp_ns, log, (_first(msg.effort),))
    elif role == interface.SETPOINT:
        cols[role].add(msg.stamp_ns, log, (_first(msg.position), _or_zero(msg.velocity),
                                           _or_zero(msg.effort)))
    elif role == interface.CONTROLLER_STATE:
        if axis.state_names is None:
            axis.state_names = msg.name
        if msg.name == axis.state_names:
            cols[role].add(msg.stamp_ns, log, msg.position)
        else:  # a differently laid-out record: map it by name
            index = dict(zip(msg.name, msg.position))
            cols[role].add(msg.stamp_ns, log, tuple(index.get(n, float('nan'))
                                                    for n in axis.state_names))
    elif role == interface.ENABLED:
        cols[role].add(log, log, (float(bool(msg.data)),))
    else:
        axis.events.extend(_status_records(msg, log))
