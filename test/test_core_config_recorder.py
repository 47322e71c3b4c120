"""The recorder's configuration section and the string-array leaf type it brought."""

from friction_drive_axis import interface
from friction_drive_axis.core.config.params_file import parse_params
from friction_drive_axis.core.config.recorder import DEFAULT_TOPICS, RecorderConfig
from friction_drive_axis.core.config.schema import from_flat, leaves, StrTuple, to_flat
from friction_drive_axis.errors import ConfigurationError
from friction_drive_axis.nodes.parameters import descriptor
import pytest
from rcl_interfaces.msg import ParameterType


def test_default_topics_are_everything_the_axis_publishes():
    assert set(DEFAULT_TOPICS) == set(interface.TOPIC_TYPES)


def test_string_array_leaf_types_and_round_trip():
    cfg = from_flat(RecorderConfig, {'topics': ['joint_states', '/clock']})
    assert cfg.topics == ('joint_states', '/clock') and isinstance(cfg.topics, StrTuple)
    assert to_flat(cfg)['topics'] == ['joint_states', '/clock']
    with pytest.raises(ConfigurationError, match='a list of strings'):
        RecorderConfig(topics=('joint_states', 3))
    with pytest.raises(ConfigurationError, match='a list of strings'):
        RecorderConfig(topics='joint_states')
    leaf = next(leaf for leaf in leaves(RecorderConfig) if leaf.name == 'topics')
    d = descriptor(leaf)
    assert d.type == ParameterType.PARAMETER_STRING_ARRAY and d.read_only


def test_checks():
    with pytest.raises(ConfigurationError, match='without repeats'):
        RecorderConfig(topics=StrTuple(('a', 'a')))
    with pytest.raises(ConfigurationError, match='at least one topic'):
        RecorderConfig(topics=StrTuple(()))
    with pytest.raises(ConfigurationError, match='only placeholders'):
        RecorderConfig(bag_name='{date}')
    with pytest.raises(ConfigurationError, match='without "/"'):
        RecorderConfig(file_name='a/{index}.mcap')
    with pytest.raises(ConfigurationError, match='ending in ".mcap"'):
        RecorderConfig(file_name='{bag}.db3')
    with pytest.raises(ConfigurationError, match='compression'):
        RecorderConfig(compression='gzip')


def test_parameters_file_section():
    tree = {'/**/mcap_recorder': {'ros__parameters': {
        'output_dir': '/tmp/x', 'topics': ['joint_states'], 'compression': 'lz4',
        'max_bag_size_bytes': 1000000, 'flush_interval_s': 0.1}}}
    cfg = parse_params(tree).recorder
    assert (cfg.output_dir, cfg.topics, cfg.compression, cfg.max_bag_size_bytes,
            cfg.flush_interval_s) == ('/tmp/x', ('joint_states',), 'lz4', 1000000, 0.1)
