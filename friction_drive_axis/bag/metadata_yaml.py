"""
The YAML texts rosbag2 (Jazzy, metadata version 9) stores in a bag, written as yaml-cpp does.

* ``offered_qos_profiles`` (channel metadata of every topic): a sequence of QoS profiles with the
  policies as lower-case strings (``reliable``, ``transient_local``, ...) and durations as
  ``{sec, nsec}``; rmw's "infinite" is ``{sec: 9223372036, nsec: 854775807}``.
* the bag metadata (``metadata.yaml``, and the ``serialized_metadata`` of the ``rosbag2``
  metadata record in each file): version, storage, duration, start, counts per topic, files.

yaml-cpp's ``YAML::Dump`` style is reproduced: block mappings and sequences, two-space indents,
sequences inside a mapping indented under their key, ``""`` for an empty string, ``~`` for null,
no trailing newline. Reading uses PyYAML (any YAML reader accepts the texts).
"""

from dataclasses import dataclass
import json
import re
from typing import Any, Dict, List, Mapping, Optional, Sequence

from friction_drive_axis.timebase import NS_PER_S
import yaml

#: rosbag2 metadata version written (Jazzy)
METADATA_VERSION = 9
#: rmw's infinite duration (RMW_DURATION_INFINITE), in nanoseconds
INFINITE_NS = 9223372036854775807

HISTORY = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
DURABILITY = ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available')
LIVELINESS = ('system_default', 'automatic', 'manual_by_topic', 'unknown', 'best_available')

_PLAIN = re.compile(r'^[A-Za-z0-9_/.][A-Za-z0-9_/.\-+]*$')


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile as rosbag2 records it (durations in integer nanoseconds)."""

    history: str = 'unknown'
    depth: int = 0
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def as_tree(self) -> Dict[str, Any]:
        """Return the mapping rosbag2 writes for this profile (keys in rosbag2's order)."""
        def duration(ns: int) -> Dict[str, int]:
            sec, nsec = divmod(ns, NS_PER_S)
            return {'sec': sec, 'nsec': nsec}
        return {
            'history': self.history, 'depth': self.depth, 'reliability': self.reliability,
            'durability': self.durability, 'deadline': duration(self.deadline_ns),
            'lifespan': duration(self.lifespan_ns), 'liveliness': self.liveliness,
            'liveliness_lease_duration': duration(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_tree(cls, tree: Mapping[str, Any]) -> 'QosProfile':
        """Read a profile mapping (policy names or rosbag2 v8 integers)."""
        def policy(key: str, names: Sequence[str], default: str) -> str:
            value = tree.get(key, default)
            if isinstance(value, int) and 0 <= value < len(names):
                return names[value]
            return str(value).lower()

        def duration(key: str) -> int:
            value = tree.get(key) or {}
            return int(value.get('sec', 0)) * NS_PER_S + int(value.get('nsec', 0))
        return cls(policy('history', HISTORY, 'unknown'), int(tree.get('depth', 0)),
                   policy('reliability', RELIABILITY, 'reliable'),
                   policy('durability', DURABILITY, 'volatile'), duration('deadline'),
                   duration('lifespan'), policy('liveliness', LIVELINESS, 'automatic'),
                   duration('liveliness_lease_duration'),
                   bool(tree.get('avoid_ros_namespace_conventions', False)))


def _scalar(value: Any) -> str:
    if value is None:
        return '~'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (int, float)):
        return repr(value)
    text = str(value)
    if _PLAIN.match(text) and yaml.safe_load(text) == text:
        return text  # plain when it reads back as the same string (not a number, bool, null)
    return json.dumps(text)


def _emit(value: Any, indent: int, lines: List[str], prefix: str) -> None:
    """Append ``value`` as block YAML; ``prefix`` is the text already on the current line."""
    pad = ' ' * indent
    if isinstance(value, Mapping) and value:
        first = True
        for key, item in value.items():
            head = (prefix if first else pad) + f'{_scalar(key)}:'
            first = False
            if isinstance(item, Mapping) and item:
                lines.append(head)
                _emit(item, indent + 2, lines, ' ' * (indent + 2))
            elif isinstance(item, (list, tuple)) and item:
                lines.append(head)
                _emit(item, indent + 2, lines, ' ' * (indent + 2))
            else:
                lines.append(f'{head} {_inline(item)}')
    elif isinstance(value, (list, tuple)) and value:
        first = True
        for item in value:
            head = (prefix if first else pad) + '- '
            first = False
            if isinstance(item, (Mapping, list, tuple)) and item:
                _emit(item, indent + 2, lines, head)
            else:
                lines.append(head + _inline(item))
    else:
        lines.append(prefix + _inline(value))


def _inline(value: Any) -> str:
    if isinstance(value, Mapping):
        return '{}'
    if isinstance(value, (list, tuple)):
        return '[]'
    return _scalar(value)


def dump_yaml(tree: Any) -> str:
    """Return ``tree`` (mappings, sequences, scalars) as yaml-cpp's ``YAML::Dump`` writes it."""
    lines: List[str] = []
    _emit(tree, 0, lines, '')
    return '\n'.join(lines)


def dump_offered_qos_profiles(profiles: Sequence[QosProfile]) -> str:
    """Return the ``offered_qos_profiles`` channel metadata for ``profiles``."""
    return dump_yaml([p.as_tree() for p in profiles])


def parse_offered_qos_profiles(text: Any) -> List[QosProfile]:
    """Parse ``offered_qos_profiles`` (YAML text, or the parsed list of metadata.yaml)."""
    tree = yaml.safe_load(text) if isinstance(text, str) else text
    if not tree:
        return []
    return [QosProfile.from_tree(item) for item in tree]


@dataclass(frozen=True)
class TopicRecord:
    """One topic of the bag metadata."""

    name: str
    type_name: str
    offered_qos_profiles: Sequence[QosProfile]
    type_description_hash: str
    message_count: int


@dataclass(frozen=True)
class FileRecord:
    """One file of the bag metadata (times are receive times, ns)."""

    path: str
    starting_time_ns: int
    duration_ns: int
    message_count: int


def bag_metadata_tree(topics: Sequence[TopicRecord], files: Sequence[FileRecord],
                      compression_format: str = '', ros_distro: str = 'jazzy',
                      custom_data: Optional[Mapping[str, str]] = None) -> Dict[str, Any]:
    """
    Return rosbag2's BagMetadata (version 9) as a mapping, in rosbag2's key order.

    Chunk compression is a storage setting, not rosbag2 compression, so ``compression_mode``
    stays empty (rosbag2 refuses ``message`` mode with MCAP).
    """
    starts = [f.starting_time_ns for f in files if f.message_count]
    ends = [f.starting_time_ns + f.duration_ns for f in files if f.message_count]
    start = min(starts) if starts else 0
    duration = max(ends) - start if ends else 0
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.message_count for f in files),
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': t.name, 'type': t.type_name, 'serialization_format': 'cdr',
                'offered_qos_profiles': [p.as_tree() for p in t.offered_qos_profiles],
                'type_description_hash': t.type_description_hash,
            },
            'message_count': t.message_count,
        } for t in topics],
        'compression_format': compression_format,
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [{
            'path': f.path,
            'starting_time': {'nanoseconds_since_epoch': f.starting_time_ns},
            'duration': {'nanoseconds': f.duration_ns},
            'message_count': f.message_count,
        } for f in files],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ros_distro,
    }


def dump_metadata_yaml(tree: Mapping[str, Any]) -> str:
    """Return the ``metadata.yaml`` text for a BagMetadata mapping (ends with a newline)."""
    return dump_yaml({'rosbag2_bagfile_information': tree}) + '\n'
