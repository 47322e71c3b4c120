"""
One ``.mcap`` file written as rosbag2_storage_mcap writes it, from serialized CDR messages.

Profile ``ros2``; one Schema record per message type (encoding ``ros2msg``, the text from
:mod:`friction_drive_axis.bag.message_definitions`); one Channel per topic with message encoding
``cdr`` and the metadata ``offered_qos_profiles`` and ``topic_type_hash``; chunked, optionally
compressed (zstd or lz4), with message indexes and a summary; at close a Metadata record
``rosbag2`` whose ``serialized_metadata`` is the bag's metadata YAML. Nothing here imports ROS.

Durability: the mcap Writer keeps the open chunk in memory. :meth:`BagFileWriter.flush` closes
it and hands everything to the operating system, so a process killed afterwards loses nothing
written before the flush (the page cache survives the process; only a power cut needs fsync).
"""

from pathlib import Path
from typing import BinaryIO, Dict, Mapping, Optional, Sequence

from friction_drive_axis import __version__
from friction_drive_axis.bag.message_definitions import MessageDefinitions
from friction_drive_axis.bag.metadata_yaml import dump_offered_qos_profiles, dump_yaml, QosProfile
from friction_drive_axis.core.config.recorder import COMPRESSIONS
from mcap import __version__ as MCAP_VERSION
from mcap.writer import CompressionType, Writer

PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
ROSBAG2_METADATA = 'rosbag2'
LIBRARY = f'friction_drive_axis {__version__}; mcap-python {MCAP_VERSION}'
COMPRESSION = {name: CompressionType[name.upper()] for name in COMPRESSIONS}


class BagFileWriter:
    """
    Writes one rosbag2-compatible MCAP file.

    :param path: the file to create (never overwritten: an existing file is an error).
    :param chunk_size_bytes: uncompressed size at which a chunk is closed.
    :param compression: ``'none'``, ``'zstd'`` or ``'lz4'``.
    :param definitions: where the message definitions come from (default: installed ones).
    :raises FileExistsError: when ``path`` exists.
    :raises ValueError: for an unknown compression.
    """

    def __init__(self, path: Path, chunk_size_bytes: int, compression: str,
                 definitions: Optional[MessageDefinitions] = None) -> None:
        if compression not in COMPRESSION:
            raise ValueError(f'compression must be one of {sorted(COMPRESSION)}, '
                             f'got {compression!r}')
        self.path = Path(path)
        self.compression = compression
        self._definitions = definitions or MessageDefinitions()
        self._stream: Optional[BinaryIO] = open(self.path, 'xb')
        self._writer = Writer(self._stream, chunk_size=chunk_size_bytes,
                              compression=COMPRESSION[compression])
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._schemas: Dict[str, int] = {}
        self._channels: Dict[str, int] = {}
        self.message_count = 0
        self.first_log_ns: Optional[int] = None
        self.last_log_ns: Optional[int] = None
        self._pending = 0

    @property
    def closed(self) -> bool:
        """Return True once :meth:`close` ran."""
        return self._stream is None

    def add_topic(self, topic: str, type_name: str, offered_qos: Sequence[QosProfile] = (),
                  type_hash: Optional[str] = None) -> int:
        """
        Register a topic (once; the schema of its type once per file); return its channel id.

        :param topic: fully qualified topic name.
        :param type_name: ``pkg/msg/Type``.
        :param offered_qos: the QoS profiles its publishers offered.
        :param type_hash: RIHS01 hash; default: from the installed ``.json``.
        :raises DefinitionNotFoundError: when the type's definition is not installed.
        """
        if topic in self._channels:
            return self._channels[topic]
        if type_name not in self._schemas:
            text = self._definitions.full_text(type_name)
            self._schemas[type_name] = self._writer.register_schema(
                type_name, SCHEMA_ENCODING, text.encode('utf-8'))
        if type_hash is None:
            type_hash = self._definitions.type_hash(type_name)
        metadata = {'offered_qos_profiles': dump_offered_qos_profiles(offered_qos),
                    'topic_type_hash': type_hash}
        channel = self._writer.register_channel(topic, MESSAGE_ENCODING,
                                                self._schemas[type_name], metadata)
        self._channels[topic] = channel
        return channel

    def write(self, channel_id: int, data: bytes, log_time_ns: int, publish_time_ns: int,
              sequence: int = 0) -> None:
        """Append one serialized message to the open chunk."""
        self._writer.add_message(channel_id, log_time_ns, data, publish_time_ns, sequence)
        self.message_count += 1
        self._pending += len(data) + 31  # record overhead of a Message in a chunk
        if self.first_log_ns is None or log_time_ns < self.first_log_ns:
            self.first_log_ns = log_time_ns
        if self.last_log_ns is None or log_time_ns > self.last_log_ns:
            self.last_log_ns = log_time_ns

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a Metadata record (outside the chunks, so it is on disk at once)."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
        self._stream.flush()

    def flush(self) -> None:
        """Close the open chunk and hand all bytes to the operating system."""
        self._writer.flush()
        self._pending = 0

    @property
    def has_unflushed(self) -> bool:
        """Return True when messages wait in the open chunk."""
        return self._pending > 0

    @property
    def size_bytes(self) -> int:
        """Bytes written to the file so far plus the open chunk (uncompressed)."""
        return (self._stream.tell() if self._stream is not None else 0) + self._pending

    def close(self, bag_metadata: Optional[Mapping] = None) -> None:
        """
        Finish the file: the ``rosbag2`` metadata record, indexes, summary and footer.

        :param bag_metadata: the BagMetadata mapping
            (:func:`~friction_drive_axis.bag.metadata_yaml.bag_metadata_tree`); none is written
            when None.
        """
        if self._stream is None:
            return
        self._writer.flush()
        if bag_metadata is not None:
            self._writer.add_metadata(ROSBAG2_METADATA,
                                      {'serialized_metadata': dump_yaml(bag_metadata)})
        self._writer.finish()
        self._stream.close()
        self._stream = None
        self._pending = 0
