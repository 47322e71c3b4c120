"""
Configuration of the MCAP recorder node (``mcap_recorder``).

The recorder writes one bag folder per recording (``output_dir/<bag_name>/``) holding one or more
``.mcap`` files (split by size or duration) and a ``metadata.yaml``, the layout of
``ros2 bag record -s mcap``. Writer settings (chunk size, compression, split limits, names) take
effect at the next file; ``flush_interval_s`` at once.
"""

from dataclasses import dataclass

from friction_drive_axis.core.config.schema import param, Section, StrTuple
from friction_drive_axis.errors import ConfigurationError
from friction_drive_axis.interface import RECORDED_TOPICS

#: everything the axis publishes (relative names resolve in the recorder's namespace)
DEFAULT_TOPICS = StrTuple(RECORDED_TOPICS)
#: the chunk compressions of MCAP (the writer maps each name to mcap's CompressionType)
COMPRESSIONS = ('none', 'zstd', 'lz4')


@dataclass(frozen=True)
class RecorderConfig(Section):
    """The MCAP recorder node (``mcap_recorder``)."""

    output_dir: str = param('runs', 'Directory of the bags')
    bag_name: str = param('{stamp}', 'Name of the bag folder made under output_dir by each '
                          'recording; {stamp} = local start time YYYYmmdd_HHMMSS')
    file_name: str = param('{bag}_{index}.mcap', 'Name of each .mcap file of a bag; {bag} = the '
                           'bag folder name, {index} = split number from 0 (without {index}, '
                           'files after the first get _1, _2, ... before the suffix)')
    topics: StrTuple = param(DEFAULT_TOPICS, 'Topics to record (relative names are resolved in '
                             'the node namespace); each is subscribed when a publisher appears',
                             read_only=True)
    autostart: bool = param(True, 'Start recording at start-up (else wait for ~/start)')
    chunk_size_bytes: int = param(786432, 'Uncompressed size at which an MCAP chunk is closed',
                                  unit='B', low=1024, high=2**30)
    compression: str = param('zstd', 'Chunk compression', choices=COMPRESSIONS)
    flush_interval_s: float = param(0.25, 'Longest time a message waits in memory before its '
                                    'chunk is written to the file: bounds what a SIGKILL loses',
                                    unit='s', low=0.01, high=60.0)
    max_bag_size_bytes: int = param(0, 'Split to a new file when the file reaches this size '
                                    '(0 = never)', unit='B', low=0, high=2**62)
    max_bag_duration_s: float = param(0.0, 'Split to a new file after this much receive time '
                                      '(0 = never)', unit='s', low=0.0, high=1e6)
    queue_depth: int = param(10000, 'Depth of each subscription queue (reliable keep-last; '
                                    '0 = keep-all); 10000 = 5 s at 2 kHz', low=0, high=10**7)
    discovery_period_s: float = param(0.2, 'Period of the search for publishers of the topics '
                                      'and for the nodes of the namespace', unit='s', low=0.01,
                                      high=10.0)
    diagnostics_period_s: float = param(1.0, 'Period of the per-topic counts on /diagnostics',
                                        unit='s', low=0.05, high=60.0)
    capture_parameters: bool = param(True, 'Store the parameters of every node of the '
                                     'namespace in the bag (needed to re-simulate a run)')
    params_file: str = param('', 'Parameters file stored in the bag; empty = the --params-file '
                             'this node was started with')
    write_metadata_yaml: bool = param(True, 'Write metadata.yaml beside the .mcap files, as '
                                      'ros2 bag record does')

    def check(self) -> None:
        """Names must be usable as one path component and the topic list non-empty."""
        for name, keys in (('bag_name', ('stamp',)), ('file_name', ('bag', 'index'))):
            value = getattr(self, name)
            try:
                expanded = value.format(stamp='20260101_000000', bag='bag', index=0)
            except (KeyError, IndexError, ValueError):
                raise ConfigurationError(name, value, 'a name whose only placeholders are '
                                         + ', '.join('{' + k + '}' for k in keys)) from None
            if not expanded or '/' in expanded or expanded in ('.', '..'):
                raise ConfigurationError(name, value, 'a non-empty name without "/"')
        if not self.file_name.endswith('.mcap'):
            raise ConfigurationError('file_name', self.file_name, 'a name ending in ".mcap"')
        if not self.topics or any(not t for t in self.topics):
            raise ConfigurationError('topics', list(self.topics), 'at least one topic, none '
                                     'empty')
        if len(set(self.topics)) != len(self.topics):
            raise ConfigurationError('topics', list(self.topics), 'topics without repeats')
