"""
Read a rosbag2 MCAP bag without ROS: a ``.mcap`` file or a bag folder (``metadata.yaml``).

Records are read sequentially, in file order, so a file whose writer was killed (no summary, no
footer, a last record cut short) is read up to its last complete chunk with a warning; nothing
needs the summary. An empty file, a file without MCAP magic, or an MCAP file of another profile
raises :class:`~friction_drive_axis.errors.BagError` with one sentence.

Records are read with the ``mcap`` package's StreamReader (chunks emitted whole, decompressed and
CRC-checked by mcap); inside chunks the hot Message records are sliced with ``struct``, several
times faster than a record object per message (``bench/bench_analyze.py`` measures both). Payloads
are decoded on request: ``sensor_msgs/msg/JointState`` by :mod:`friction_drive_axis.cdr` (a fast
path checked against mcap_ros2 in the tests), every other type by ``mcap_ros2``'s decoder.
"""

from dataclasses import dataclass, field
import io
import os
from pathlib import Path
import struct
from typing import Any, BinaryIO, Callable, Dict, Iterator, List, Optional, Sequence, Tuple
import warnings

from friction_drive_axis.cdr import JointStateDecoder
from friction_drive_axis.errors import BagError
from friction_drive_axis.interface import JOINT_STATES, TOPIC_TYPES
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream, StreamReader
from mcap.writer import MCAP0_MAGIC
from mcap_ros2.decoder import DecoderFactory
import yaml

_HEAD = struct.Struct('<BQ')
_MSG = struct.Struct('<HIQQ')  # channel id, sequence, log time, publish time
Progress = Callable[[int, int], None]

try:  # zstandard's error is a plain Exception: a corrupt chunk, not a bug
    from zstandard import ZstdError as _ZstdError
except ImportError:  # pragma: no cover - mcap then refuses zstd chunks itself
    class _ZstdError(Exception):  # type: ignore[no-redef]
        """Never raised: zstandard is not installed."""


class BagWarning(UserWarning):
    """A bag was readable only in part (truncated file, bad chunk, unlisted file)."""


@dataclass
class TopicInfo:
    """One topic of a bag: type, message count, schema text and the channel metadata."""

    name: str
    type_name: str
    schema_text: str
    schema_encoding: str
    message_encoding: str
    offered_qos_profiles: str = ''
    type_hash: str = ''
    count: int = 0
    decoder: Optional[Callable[[bytes], Any]] = field(default=None, repr=False)


def bag_files(path: Path) -> Tuple[List[Path], List[str]]:
    """
    Return the ``.mcap`` files of a bag path and warnings about them.

    A file is itself; a folder is read as rosbag2 does, from ``metadata.yaml``'s
    ``relative_file_paths`` (in order), plus any ``.mcap`` file it does not list (a recording
    that was killed before it rewrote ``metadata.yaml``), in name order.

    :raises BagError: for a missing path or a folder without any ``.mcap`` file.
    """
    path = Path(path)
    if path.is_file():
        return [path], []
    if not path.is_dir():
        raise BagError(f'{path} does not exist.')
    found = sorted(p for p in path.glob('*.mcap') if p.is_file())
    notes: List[str] = []
    listed: List[Path] = []
    meta = path / 'metadata.yaml'
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text(encoding='utf-8'))['rosbag2_bagfile_information']
            listed = [path / Path(p).name for p in info.get('relative_file_paths', [])]
        except (yaml.YAMLError, KeyError, TypeError, AttributeError, UnicodeDecodeError) as err:
            notes.append(f'{meta} is not valid rosbag2 metadata ({err}); reading the .mcap '
                         'files of the folder')
    missing = [p for p in listed if not p.is_file()]
    if missing:
        notes.append(f'{meta} lists files that are missing: {[p.name for p in missing]}')
    files = [p for p in listed if p.is_file()]
    extra = [p for p in found if p not in files]
    if extra and listed:
        notes.append(f'{meta} does not list {[p.name for p in extra]} (recording not closed); '
                     'reading them too')
    files += extra
    if not files:
        raise BagError(f'{path} is a folder without any .mcap file.')
    return files, notes


class McapFile:
    """
    One MCAP file read sequentially with mcap's StreamReader: records in file order.

    :param path: the file.
    :raises BagError: empty, not MCAP, or not profile ``ros2``.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.size = self.path.stat().st_size
        if self.size == 0:
            raise BagError(f'{self.path} is empty (0 bytes).')
        self._stream: BinaryIO = open(self.path, 'rb')
        # a record longer than the file is a cut or corrupt length: never allocate for it
        self._records = StreamReader(self._stream, emit_chunks=True,
                                     record_size_limit=self.size).records
        try:
            self.header = self._read_header()
        except BaseException:
            self._stream.close()
            raise
        self.schemas: Dict[int, Schema] = {}
        self.channels: Dict[int, Channel] = {}
        self.metadata: List[Tuple[str, Dict[str, str]]] = []
        self.truncated_at: Optional[int] = None
        #: why reading stopped at :attr:`truncated_at`: ``'cut short'`` or ``'corrupt'``
        self.truncation = ''
        self.complete = False
        self.messages = 0
        self.skipped_chunks = 0
        self.notes: List[str] = []
        self._summary_read = False

    def _read_header(self) -> Header:
        try:
            header = next(self._records)
        except (McapError, ValueError, struct.error, UnicodeDecodeError, OverflowError,
                MemoryError, StopIteration):
            header = None
        if not isinstance(header, Header):
            self._stream.seek(0)
            if self._stream.read(len(MCAP0_MAGIC)) != MCAP0_MAGIC:
                raise BagError(f'{self.path} is not an MCAP file (it does not start with the '
                               'MCAP magic bytes).')
            raise BagError(f'{self.path} is not a valid MCAP file (no complete header record).')
        if header.profile != 'ros2':
            raise BagError(f'{self.path} is an MCAP file with profile {header.profile!r}, not '
                           "a ROS 2 bag (profile 'ros2').")
        return header

    def close(self) -> None:
        """Close the file."""
        self._stream.close()

    def records(self, progress: Optional[Progress] = None, offset: int = 0,
                total: int = 0) -> Iterator[Tuple[int, int, int, bytes]]:
        """
        Yield ``(channel_id, log_time_ns, publish_time_ns, data)`` of every message, in order.

        Schemas, channels and metadata records are collected on the way; a record cut short or
        unreadable ends the iteration and sets :attr:`truncated_at`; a chunk that does not
        decompress or fails its CRC is skipped with a note.

        :param progress: called with (bytes read, total bytes) after every chunk.
        :param offset: bytes of earlier files, for the progress figures.
        :param total: total bytes of all files, for the progress figures.
        """
        total = total or self.size
        while True:
            pos = self._stream.tell()
            try:
                record = next(self._records)
            except StopIteration:
                return
            except (McapError, ValueError, struct.error, UnicodeDecodeError, OverflowError,
                    MemoryError):
                # a record cut short by the end of the file (the writer was killed), or one
                # whose header is corrupt: nothing after it can be located
                self.truncated_at = pos
                self.truncation = 'cut short' if self._reaches_past_end(pos) else 'corrupt'
                return
            if isinstance(record, Chunk):
                data = self._chunk_data(record, pos)
                if data is not None:
                    yield from self._chunk_messages(data)
                if progress is not None:
                    progress(offset + self._stream.tell(), total)
            elif isinstance(record, Message):
                self.messages += 1
                yield record.channel_id, record.log_time, record.publish_time, record.data
            elif isinstance(record, (Schema, Channel, Metadata)):
                self._meta_record(record)
            elif isinstance(record, Footer):
                self.complete = True
                return

    def _reaches_past_end(self, pos: int) -> bool:
        """Tell whether the record at ``pos`` is cut short by the end of the file."""
        head = os.pread(self._stream.fileno(), 9, pos)
        return len(head) < 9 or pos + 9 + int.from_bytes(head[1:], 'little') > self.size

    def _chunk_data(self, chunk: Chunk, pos: int) -> Optional[bytes]:
        """Return the chunk's records decompressed and CRC-checked; None (noted) if corrupt."""
        try:
            stream, length = get_chunk_data_stream(chunk, validate_crc=True)
            return stream.read(length)
        except McapError as err:  # a compression this environment cannot decompress
            raise BagError(f'{self.path}: {err}') from None
        except (ValueError, RuntimeError, OSError, OverflowError, MemoryError, _ZstdError,
                EndOfFile) as err:
            what = str(err) if isinstance(err, CRCValidationError) else (
                f'{chunk.compression or "uncompressed"}: {err}')
            self.notes.append(f'{self.path}: chunk at byte {pos} is corrupt ({what}); skipped')
            if not self.skipped_chunks:
                self.summary_records()  # the schemas/channels it may have held
            self.skipped_chunks += 1
            return None

    def summary_records(self) -> None:
        """Take the schemas and channels from the summary section, when the file has one."""
        if self._summary_read:
            return
        self._summary_read = True
        try:
            with open(self.path, 'rb') as fh:
                summary = SeekingReader(fh).get_summary()
        except (McapError, ValueError, OSError, struct.error, UnicodeDecodeError, OverflowError,
                MemoryError):
            summary = None
        if summary is None:
            return
        for schema in summary.schemas.values():
            self.schemas.setdefault(schema.id, schema)
        for channel in summary.channels.values():
            self.channels.setdefault(channel.id, channel)

    def _meta_record(self, record: Any) -> None:
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.channels[record.id] = record
        else:
            self.metadata.append((record.name, dict(record.metadata)))

    def _chunk_messages(self, data: bytes) -> Iterator[Tuple[int, int, int, bytes]]:
        """
        Yield the messages of decompressed chunk records, slicing Message records in place.

        mcap's ``breakup_chunk`` builds a record object per message; slicing the records with
        ``struct`` is several times faster (``bench/bench_analyze.py`` prints both), so only the
        rare Schema and Channel records inside a chunk go through mcap's parser.
        """
        pos, end = 0, len(data)
        unpack_head, unpack_msg = _HEAD.unpack_from, _MSG.unpack_from
        message = Opcode.MESSAGE
        count = 0
        while pos + 9 <= end:
            op, length = unpack_head(data, pos)
            body = pos + 9
            if op == message:
                cid, _, log, pub = unpack_msg(data, body)
                count += 1
                yield cid, log, pub, data[body + 22:body + length]
            elif op in (Opcode.SCHEMA, Opcode.CHANNEL):
                stream = ReadDataStream(io.BytesIO(data[body:body + length]))
                self._meta_record(Schema.read(stream) if op == Opcode.SCHEMA
                                  else Channel.read(stream))
            pos = body + length
        self.messages += count


class BagReader:
    """
    A bag (one ``.mcap`` or a rosbag2 folder) read in one sequential pass.

    After :meth:`messages` has run, :attr:`topics` holds every topic with its count,
    :attr:`metadata` every Metadata record, and :attr:`warnings` what could not be read (each
    warning is also issued as a :class:`BagWarning`).

    :param path: a ``.mcap`` file or a bag folder.
    :raises BagError: the path does not exist, a file is empty, not MCAP, or not ``ros2``.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        files, notes = bag_files(self.path)
        self.files: List[McapFile] = []
        try:
            for f in files:
                self.files.append(McapFile(f))
        except BaseException:
            self.close()
            raise
        self.topics: Dict[str, TopicInfo] = {}
        self.metadata: List[Tuple[str, Dict[str, str]]] = []
        self.warnings: List[str] = []
        self._factory = DecoderFactory()
        for note in notes:
            self._warn(note)

    def __enter__(self) -> 'BagReader':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Close every file."""
        for f in self.files:
            f.close()

    @property
    def size_bytes(self) -> int:
        """Total size of the bag's files."""
        return sum(f.size for f in self.files)

    @property
    def truncated(self) -> bool:
        """Return True when a file ended inside a record (read up to its last complete chunk)."""
        return any(f.truncated_at is not None for f in self.files)

    def _warn(self, text: str) -> None:
        self.warnings.append(text)
        warnings.warn(text, BagWarning, stacklevel=3)

    def _topic(self, f: McapFile, channel_id: int) -> TopicInfo:
        channel = f.channels.get(channel_id)
        if channel is None:
            raise BagError(f'{f.path} has a message on channel {channel_id} before the channel '
                           'record.')
        topic = self.topics.get(channel.topic)
        if topic is None:
            schema = f.schemas.get(channel.schema_id)
            topic = TopicInfo(channel.topic, schema.name if schema else '',
                              schema.data.decode('utf-8', 'replace') if schema else '',
                              schema.encoding if schema else '', channel.message_encoding,
                              channel.metadata.get('offered_qos_profiles', ''),
                              channel.metadata.get('topic_type_hash', ''))
            topic.decoder = self._decoder(schema, channel.message_encoding)
            self.topics[channel.topic] = topic
        return topic

    def _decoder(self, schema: Optional[Schema], encoding: str
                 ) -> Optional[Callable[[bytes], Any]]:
        if schema is None or encoding != 'cdr' or schema.encoding != 'ros2msg':
            return None
        if schema.name == TOPIC_TYPES[JOINT_STATES]:
            return JointStateDecoder()
        return self._factory.decoder_for(encoding, schema)

    def messages(self, topics: Optional[Sequence[str]] = None,
                 progress: Optional[Progress] = None) -> Iterator[
                     Tuple[TopicInfo, int, int, bytes]]:
        """
        Yield ``(topic, log_time_ns, publish_time_ns, data)`` of every message, file by file.

        Every message is counted in :attr:`topics`, also those of topics not selected.

        :param topics: topic names to yield (all when None).
        :param progress: called with (bytes read, total bytes) after every chunk.
        """
        wanted = set(topics) if topics is not None else None
        total = self.size_bytes
        offset = 0
        for f in self.files:
            cache: Dict[int, Tuple[TopicInfo, bool]] = {}
            orphans = 0
            for cid, log, pub, data in f.records(progress, offset, total):
                entry = cache.get(cid)
                if entry is None:
                    if cid not in f.channels:
                        f.summary_records()  # its channel record was in an unreadable part
                    if cid not in f.channels:
                        orphans += 1
                        continue
                    topic = self._topic(f, cid)
                    entry = cache[cid] = (topic, wanted is None or topic.name in wanted)
                entry[0].count += 1
                if entry[1]:
                    yield entry[0], log, pub, data
            self.metadata.extend(f.metadata)
            for note in f.notes:
                self._warn(note)
            if orphans:
                self._warn(f'{f.path}: {orphans} messages on channels whose records were in a '
                           'skipped chunk or an unreadable part (and the file has no summary): '
                           'dropped')
            if f.truncation == 'cut short':
                self._warn(f'{f.path} is truncated at byte {f.truncated_at} of {f.size} (the '
                           'recording was not closed): read up to its last complete chunk')
            elif f.truncation == 'corrupt':
                self._warn(f'{f.path} has a corrupt record at byte {f.truncated_at} of {f.size}: '
                           'read up to it (nothing after it can be located)')
            offset += f.size
        if progress is not None:
            progress(total, total)

    def decode(self, topic: TopicInfo, data: bytes) -> Any:
        """
        Decode one message of ``topic``.

        :raises BagError: when the topic has no ros2msg schema to decode with.
        """
        if topic.decoder is None:
            raise BagError(f'topic {topic.name} has no ros2msg schema to decode its messages '
                           'with.')
        return topic.decoder(data)

    def metadata_records(self, name: str) -> List[Dict[str, str]]:
        """Return the Metadata records called ``name``, in file order (after :meth:`messages`)."""
        return [data for n, data in self.metadata if n == name]
