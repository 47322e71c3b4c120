"""The YAML rosbag2 stores: offered_qos_profiles and the bag metadata, as yaml-cpp writes them."""

from friction_drive_axis.bag.metadata_yaml import (bag_metadata_tree, dump_metadata_yaml,
                                                   dump_offered_qos_profiles, dump_yaml,
                                                   FileRecord, parse_offered_qos_profiles,
                                                   QosProfile, TopicRecord)
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosbags.rosbag2.metadata import parse_qos
import yaml

# what rosbag2 (Jazzy) writes for a reliable, volatile publisher seen through discovery
EXPECTED_QOS = """- history: unknown
  depth: 0
  reliability: reliable
  durability: volatile
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: automatic
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false"""


def test_offered_qos_text_is_what_rosbag2_writes():
    assert dump_offered_qos_profiles([QosProfile()]) == EXPECTED_QOS


def test_qos_round_trip_and_rosbags_reads_it():
    profiles = [QosProfile('keep_last', 1000, 'reliable', 'transient_local', 1_500_000_000),
                QosProfile('keep_all', 0, 'best_effort', 'volatile')]
    text = dump_offered_qos_profiles(profiles)
    assert parse_offered_qos_profiles(text) == profiles
    parsed = parse_qos(text)
    assert parsed[0].history == QosHistory.KEEP_LAST and parsed[0].depth == 1000
    assert parsed[0].durability == QosDurability.TRANSIENT_LOCAL
    assert parsed[0].deadline.sec == 1 and parsed[0].deadline.nsec == 500_000_000
    assert parsed[1].reliability == QosReliability.BEST_EFFORT


def test_v8_integer_policies_parse():
    tree = [{'history': 1, 'depth': 5, 'reliability': 2, 'durability': 1,
             'deadline': {'sec': 0, 'nsec': 0}, 'liveliness': 1}]
    p = parse_offered_qos_profiles(tree)[0]
    assert (p.history, p.depth, p.reliability, p.durability) == ('keep_last', 5, 'best_effort',
                                                                 'transient_local')


def test_metadata_yaml_layout_and_round_trip():
    topics = [TopicRecord('/axis/joint_states', 'sensor_msgs/msg/JointState', [QosProfile()],
                          'RIHS01_ab', 10)]
    files = [FileRecord('20260101_000000_0.mcap', 100, 50, 6),
             FileRecord('20260101_000000_1.mcap', 160, 30, 4)]
    tree = bag_metadata_tree(topics, files)
    assert tree['duration'] == {'nanoseconds': 90} and tree['message_count'] == 10
    assert tree['starting_time'] == {'nanoseconds_since_epoch': 100}
    text = dump_metadata_yaml(tree)
    assert text.startswith('rosbag2_bagfile_information:\n  version: 9\n'
                           '  storage_identifier: mcap\n')
    assert '  relative_file_paths:\n    - 20260101_000000_0.mcap\n' in text
    assert '  compression_format: ""\n' in text and '  custom_data: ~\n' in text
    assert '        offered_qos_profiles:\n          - history: unknown\n' in text
    assert yaml.safe_load(text)['rosbag2_bagfile_information'] == tree


def test_scalars_are_quoted_only_when_needed():
    text = dump_yaml({'a': '', 'b': 'true', 'c': '12', 'd': 'x: y', 'e': 'plain/name_1.mcap',
                      'f': None, 'g': [], 'h': {}})
    assert yaml.safe_load(text) == {'a': '', 'b': 'true', 'c': '12', 'd': 'x: y',
                                    'e': 'plain/name_1.mcap', 'f': None, 'g': [], 'h': {}}
    assert 'e: plain/name_1.mcap' in text and 'b: "true"' in text
