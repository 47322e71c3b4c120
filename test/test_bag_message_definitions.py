"""ros2msg schema texts as rosbag2 builds them, type hashes, header detection."""

import json
from pathlib import Path
import sys

from friction_drive_axis.bag.message_definitions import (ament_prefixes, DefinitionNotFoundError,
                                                         first_field_type, MessageDefinitions,
                                                         parse_dependencies, SEPARATOR,
                                                         split_type_name)
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
import pytest
from rosbags.typesys import get_types_from_msg

SHARE = Path(sys.prefix) / 'share'


def msg(pkg, name):
    return (SHARE / pkg / 'msg' / f'{name}.msg').read_text(encoding='utf-8')


def block(dep, text):
    return f'\n{SEPARATOR}\nMSG: {dep}\n{text}'


def test_joint_state_text_is_msg_then_dependencies_depth_first():
    text = MessageDefinitions().full_text('sensor_msgs/msg/JointState')
    expected = (msg('sensor_msgs', 'JointState')
                + block('std_msgs/Header', msg('std_msgs', 'Header'))
                + block('builtin_interfaces/Time', msg('builtin_interfaces', 'Time')))
    assert text == expected
    assert len(SEPARATOR) == 80 and set(SEPARATOR) == {'='}


def test_dependencies_sorted_and_written_once():
    text = MessageDefinitions().full_text('diagnostic_msgs/msg/DiagnosticArray')
    heads = [line for line in text.splitlines() if line.startswith('MSG: ')]
    # DiagnosticArray needs DiagnosticStatus (-> KeyValue) and Header (-> Time), sorted
    assert heads == ['MSG: diagnostic_msgs/DiagnosticStatus', 'MSG: diagnostic_msgs/KeyValue',
                     'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    assert text.count(SEPARATOR) == 4


def test_texts_parse_with_independent_readers():
    defs = MessageDefinitions()
    for k, name in enumerate(('sensor_msgs/msg/JointState', 'diagnostic_msgs/msg/DiagnosticArray',
                              'rosgraph_msgs/msg/Clock', 'std_msgs/msg/Bool'), start=1):
        text = defs.full_text(name)
        schema = Schema(id=k, name=name, encoding='ros2msg', data=text.encode())
        assert DecoderFactory().decoder_for('cdr', schema) is not None
        types = get_types_from_msg(text.split(f'\n{SEPARATOR}\n')[0], name)
        assert name in types


def test_type_hash_from_the_installed_json():
    path = SHARE / 'sensor_msgs' / 'msg' / 'JointState.json'
    hashes = {h['type_name']: h['hash_string']
              for h in json.loads(path.read_text())['type_hashes']}
    got = MessageDefinitions().type_hash('sensor_msgs/msg/JointState')
    assert got == hashes['sensor_msgs/msg/JointState'] and got.startswith('RIHS01_')


def test_header_detection():
    defs = MessageDefinitions()
    assert defs.has_header('sensor_msgs/msg/JointState')
    assert defs.has_header('diagnostic_msgs/msg/DiagnosticArray')
    assert not defs.has_header('rosgraph_msgs/msg/Clock')
    assert not defs.has_header('std_msgs/msg/Bool')
    assert first_field_type('# c\nuint8 OK=0\nKeyValue[] values\n', 'pkg') == 'pkg/KeyValue'


def test_dependency_parsing_skips_comments_constants_and_primitives():
    text = ('# std_msgs/Header in a comment\nbyte OK=0\nstring[] names\n'
            'Foo[3] foos  # local type\n  geometry_msgs/Point p\nfloat64 x\n')
    assert parse_dependencies(text, 'pkg') == ['geometry_msgs/Point', 'pkg/Foo']


def test_missing_type_and_bad_names_raise():
    defs = MessageDefinitions(prefixes=[Path('/nonexistent')])
    with pytest.raises(DefinitionNotFoundError, match='no .msg file for sensor_msgs/msg/Joint'):
        defs.full_text('sensor_msgs/msg/JointState')
    assert defs.type_hash('sensor_msgs/msg/JointState') == ''
    with pytest.raises(DefinitionNotFoundError, match='not a ROS message type name'):
        split_type_name('JointState')
    assert split_type_name('std_msgs/Header') == ('std_msgs', 'msg', 'Header')


def test_prefixes_come_from_ament_prefix_path_then_this_python():
    prefixes = ament_prefixes({'AMENT_PREFIX_PATH': '/a:/b'})
    assert prefixes[:2] == [Path('/a'), Path('/b')] and prefixes[-1] == Path(sys.prefix)
