"""
The YAML texts rosbag2 (Jazzy, metadata version 9) stores in a bag, written as yaml-cpp does.

* ``offered_qos_profiles`` (channel metadata of every topic): a sequence of QoS profiles with the
  policies as lower-case strings (``reliable``, ``transient_local``, ...) and durations as
  ``{sec, nsec}``; rmw's "infinite" is ``{sec: 9223372036, nsec: 854775807}``.
* the bag metadata (``metadata.yaml``, and the ``serialized_metadata`` of the ``rosbag2``
  metadata record in each file): version, storage, duration, start, counts per topic, files.

Written with PyYAML in yaml-cpp's ``YAML::Dump`` layout (block mappings and sequences, two-space
indents, sequences inside a mapping indented under their key, ``""`` for an empty string, ``~``
for null, no trailing newline), so the texts equal rosbag2's; any YAML reader accepts them.
"""

from dataclasses import dataclass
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


class _YamlCppStyle(yaml.SafeDumper):
    """PyYAML's dumper with yaml-cpp's layout: sequences indented under their key."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        """Never write an indentless sequence (PyYAML's default inside a mapping)."""
        super().increase_indent(flow, False)


def _represent_str(dumper: yaml.SafeDumper, text: str) -> yaml.ScalarNode:
    # plain when it reads back as the same string, else double-quoted ("" for empty), as
    # yaml-cpp writes it
    plain = bool(text) and dumper.resolve(yaml.ScalarNode, text, (True, False)) == \
        'tag:yaml.org,2002:str' and dumper.analyze_scalar(text).allow_block_plain
    return dumper.represent_scalar('tag:yaml.org,2002:str', text, style=None if plain else '"')


_YamlCppStyle.add_representer(str, _represent_str)
_YamlCppStyle.add_representer(type(None), lambda d, _: d.represent_scalar(
    'tag:yaml.org,2002:null', '~'))
_YamlCppStyle.add_representer(tuple, yaml.SafeDumper.represent_list)


def dump_yaml(tree: Any) -> str:
    """Return ``tree`` (mappings, sequences, scalars) laid out as yaml-cpp's ``YAML::Dump``."""
    return yaml.dump(tree, Dumper=_YamlCppStyle, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=1 << 30).rstrip('\n')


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
