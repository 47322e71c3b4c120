"""
A recording session: one bag folder, files split by size or duration, every message counted.

This is the recorder node's core, with no ROS in it: the node hands in serialized messages and
receive times, :class:`Recording` writes them (:class:`~friction_drive_axis.bag.mcap_file.
BagFileWriter`), takes ``publish_time`` from the header stamp of stamped types, checks that the
stamps of per-tick topics advance by exactly one servo period, splits files, flushes on time and
writes ``metadata.yaml``.

Flush policy (what a SIGKILL can lose): a chunk is closed and written when it reaches
``chunk_size_bytes`` or when its oldest message is ``flush_interval_s`` old (checked on every
message and by :meth:`Recording.maintain`, which the node calls from a timer), so at most
``flush_interval_s`` plus one maintenance period of received data is only in memory.
"""

from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
import struct
import time
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from friction_drive_axis.bag.mcap_file import BagFileWriter
from friction_drive_axis.bag.message_definitions import MessageDefinitions
from friction_drive_axis.bag.metadata_yaml import (bag_metadata_tree, dump_metadata_yaml,
                                                   FileRecord, QosProfile, TopicRecord)
from friction_drive_axis.core.config.recorder import RecorderConfig
from friction_drive_axis.timebase import NS_PER_S

_STAMP_LE = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')
METADATA_FILE = 'metadata.yaml'


def header_stamp_ns(data: bytes) -> Optional[int]:
    """
    Return the header stamp of a serialized message whose first field is a std_msgs/Header.

    CDR puts the 4-byte encapsulation header first, then ``stamp.sec`` (int32) and
    ``stamp.nanosec`` (uint32), aligned, at bytes 4 to 12. None for a too-short buffer.
    """
    if len(data) < 12:
        return None
    sec, nanosec = (_STAMP_LE if data[1] & 1 else _STAMP_BE).unpack_from(data, 4)
    return sec * NS_PER_S + nanosec


def new_bag_dir(output_dir: Path, pattern: str, now: Optional[datetime] = None) -> Path:
    """
    Return a bag folder path ``output_dir/<pattern>`` that does not exist yet.

    ``{stamp}`` expands to the local time ``YYYYmmdd_HHMMSS``; a taken name gets ``_1``, ``_2``...
    """
    stamp = (now or datetime.now()).strftime('%Y%m%d_%H%M%S')
    base = Path(output_dir) / pattern.format(stamp=stamp)
    candidate, k = base, 0
    while candidate.exists():
        k += 1
        candidate = base.with_name(f'{base.name}_{k}')
    return candidate


def file_name(pattern: str, bag: str, index: int) -> str:
    """Expand a file-name pattern; without ``{index}``, split files get ``_<index>``."""
    name = pattern.format(bag=bag, index=index)
    if '{index}' not in pattern and index > 0:
        stem, _, suffix = name.rpartition('.')
        name = f'{stem}_{index}.{suffix}'
    return name


@dataclass
class StampCheck:
    """
    Checks that a per-tick topic's stamps advance by exactly one period.

    A step of n periods is a gap of n - 1 missing samples; a step that is not a whole number of
    periods is irregular (jitter on a realtime clock); a step of 0 is a duplicate (the lockstep
    driver publishes an unanswered state again, with its stamp; harmless, the analysis keeps
    one); a step < 0 goes backwards.
    """

    period_ns: int
    last_ns: Optional[int] = None
    regular: int = 0
    gaps: int = 0
    missing: int = 0
    irregular: int = 0
    duplicates: int = 0
    backwards: int = 0

    def add(self, stamp_ns: int) -> None:
        """Account for the next stamp."""
        last, self.last_ns = self.last_ns, stamp_ns
        if last is None:
            return
        delta = stamp_ns - last
        if delta == self.period_ns:
            self.regular += 1
        elif delta == 0:
            self.duplicates += 1
        elif delta < 0:
            self.backwards += 1
        else:
            n = round(delta / self.period_ns)
            if n >= 2:
                self.gaps += 1
                self.missing += n - 1
            if delta != n * self.period_ns:
                self.irregular += 1

    @property
    def ok(self) -> bool:
        """Return True when no sample is missing and nothing went backwards."""
        return self.gaps == 0 and self.backwards == 0


@dataclass
class TopicState:
    """One recorded topic: what it is, how many messages, its stamp check."""

    name: str
    type_name: str
    offered_qos: Sequence[QosProfile]
    type_hash: str
    stamped: bool
    check: Optional[StampCheck] = None
    count: int = 0
    size_bytes: int = 0
    channel: Dict[int, int] = field(default_factory=dict)  # file index -> channel id


class Recording:
    """
    Writes one bag folder.

    :param bag_dir: the folder to create (must not exist).
    :param config: file names, chunking, compression, split limits, flush interval.
    :param definitions: message definitions (default: the installed ones).
    :param ros_distro: written into the bag metadata.
    :param clock: monotonic clock [s] for the flush policy (injected by tests).
    """

    def __init__(self, bag_dir: Path, config: RecorderConfig,
                 definitions: Optional[MessageDefinitions] = None, ros_distro: str = 'jazzy',
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.bag_dir = Path(bag_dir)
        self.config = config
        self._definitions = definitions or MessageDefinitions()
        self._ros_distro = ros_distro
        self._clock = clock
        self.topics: Dict[str, TopicState] = {}
        self._metadata: List[Tuple[str, Dict[str, str]]] = []
        self.files: List[FileRecord] = []
        self.paths: List[Path] = []
        self.bag_dir.mkdir(parents=True, exist_ok=False)
        self._writer: Optional[BagFileWriter] = None
        self._file_index = -1
        self._file_first_log: Optional[int] = None
        self._unflushed_since: Optional[float] = None
        self._open_next()

    # -- files ------------------------------------------------------------------------------
    @property
    def current_path(self) -> Optional[Path]:
        """Return the file being written (None after :meth:`close`)."""
        return self._writer.path if self._writer is not None else None

    @property
    def closed(self) -> bool:
        """Return True after :meth:`close`."""
        return self._writer is None

    def _open_next(self) -> None:
        self._file_index += 1
        name = file_name(self.config.file_name, self.bag_dir.name, self._file_index)
        self._writer = BagFileWriter(self.bag_dir / name, self.config.chunk_size_bytes,
                                     self.config.compression, self._definitions)
        self.paths.append(self._writer.path)
        self._file_first_log = None
        for name_, data in self._metadata:
            self._writer.add_metadata(name_, data)
        for topic in self.topics.values():
            topic.channel[self._file_index] = self._writer.add_topic(
                topic.name, topic.type_name, topic.offered_qos, topic.type_hash)
        self._unflushed_since = None

    def _close_current(self) -> None:
        writer = self._writer
        if writer is None:
            return
        first = writer.first_log_ns or 0
        last = writer.last_log_ns or first
        self.files.append(FileRecord(writer.path.name, first, last - first,
                                     writer.message_count))
        writer.close(self.bag_metadata())
        self._writer = None
        if self.config.write_metadata_yaml:
            self.write_metadata_yaml()

    def split(self) -> Path:
        """Close the current file and continue in the next one; return the new file's path."""
        self._close_current()
        self._open_next()
        return self._writer.path

    def close(self) -> None:
        """Close the last file (metadata record, summary) and write ``metadata.yaml``."""
        self._close_current()

    # -- topics and metadata ----------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, offered_qos: Sequence[QosProfile] = (),
                  type_hash: Optional[str] = None, period_ns: Optional[int] = None
                  ) -> TopicState:
        """
        Register a topic; it is written into every file from now on.

        :param name: fully qualified topic name.
        :param type_name: ``pkg/msg/Type``.
        :param offered_qos: QoS profiles of its publishers.
        :param type_hash: RIHS01 hash (default: from the installed ``.json``).
        :param period_ns: servo period for a per-tick stamped topic (gap check); None: no check.
        :raises DefinitionNotFoundError: when the type's definition is not installed.
        """
        if name in self.topics:
            return self.topics[name]
        stamped = self._definitions.has_header(type_name)
        if type_hash is None:
            type_hash = self._definitions.type_hash(type_name)
        topic = TopicState(name, type_name, tuple(offered_qos), type_hash, stamped,
                           StampCheck(period_ns) if period_ns and stamped else None)
        if self._writer is not None:
            topic.channel[self._file_index] = self._writer.add_topic(
                name, type_name, topic.offered_qos, type_hash)
        self.topics[name] = topic
        return topic

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a Metadata record now and into every later file of the bag."""
        record = (name, {str(k): str(v) for k, v in data.items()})
        self._metadata.append(record)
        if self._writer is not None:
            self._writer.add_metadata(*record)

    # -- messages -----------------------------------------------------------------------------
    def write(self, topic: TopicState, data: bytes, log_time_ns: int) -> None:
        """
        Write one serialized message received at ``log_time_ns`` (the node's clock).

        ``publish_time`` is the header stamp for stamped types, else the receive time.
        """
        writer = self._writer
        if writer is None:
            return
        config = self.config
        if (config.max_bag_duration_s > 0.0 and self._file_first_log is not None
                and log_time_ns - self._file_first_log >= config.max_bag_duration_s * NS_PER_S):
            self.split()
            writer = self._writer
        publish = log_time_ns
        if topic.stamped:
            stamp = header_stamp_ns(data)
            if stamp is not None:
                publish = stamp
                if topic.check is not None:
                    topic.check.add(stamp)
        if publish < 0:
            publish = log_time_ns
        topic.count += 1
        topic.size_bytes += len(data)
        writer.write(topic.channel[self._file_index], data, max(log_time_ns, 0), publish,
                     topic.count)
        if self._file_first_log is None:
            self._file_first_log = log_time_ns
        now = self._clock()
        if self._unflushed_since is None:
            self._unflushed_since = now
        if config.max_bag_size_bytes and writer.size_bytes >= config.max_bag_size_bytes:
            self.split()
        elif now - self._unflushed_since >= config.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Write the open chunk to the file now."""
        if self._writer is not None:
            self._writer.flush()
        self._unflushed_since = None

    def maintain(self) -> None:
        """Flush when a message waited ``flush_interval_s``; call periodically (idle topics)."""
        if self._unflushed_since is not None and \
                self._clock() - self._unflushed_since >= self.config.flush_interval_s:
            self.flush()

    # -- summaries ----------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        """Messages written so far, all topics."""
        return sum(t.count for t in self.topics.values())

    @property
    def size_bytes(self) -> int:
        """Bytes of all files so far (the open one as far as written)."""
        done = sum(p.stat().st_size for p in self.paths[:-1] if p.exists())
        return done + (self._writer.size_bytes if self._writer is not None else
                       (self.paths[-1].stat().st_size if self.paths else 0))

    def bag_metadata(self) -> dict:
        """Return the BagMetadata mapping of the bag so far."""
        topics = [TopicRecord(t.name, t.type_name, t.offered_qos, t.type_hash, t.count)
                  for t in self.topics.values()]
        return bag_metadata_tree(topics, self.files, ros_distro=self._ros_distro)

    def write_metadata_yaml(self) -> Path:
        """Write ``metadata.yaml`` (the finished files) into the bag folder."""
        path = self.bag_dir / METADATA_FILE
        tmp = path.with_suffix('.yaml.tmp')
        tmp.write_text(dump_metadata_yaml(self.bag_metadata()), encoding='utf-8')
        tmp.replace(path)
        return path

    def counts(self) -> Dict[str, int]:
        """Return the messages written per topic."""
        return {name: t.count for name, t in self.topics.items()}
