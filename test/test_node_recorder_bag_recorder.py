"""The recorder's ROS-free core: topic decisions, QoS rule, bags, configuration records."""

import logging

from builtin_interfaces.msg import Time
from friction_drive_axis.bag.metadata_yaml import QosProfile
from friction_drive_axis.bag.reader import BagReader
from friction_drive_axis.bag.run_config import (CONFIG_RECORD, NODE_PARAMETERS_RECORD,
                                                PARAMS_FILE_RECORD)
from friction_drive_axis.core.config.recorder import RecorderConfig
from friction_drive_axis.nodes.recorder.bag_recorder import (BagRecorder, gap_text,
                                                             params_files_from_argv,
                                                             subscription_profile)
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

PERIOD = 500_000
JS = '/axis/joint_states'
RELIABLE = QosProfile('keep_last', 10, 'reliable', 'volatile')
LATCHED = QosProfile('keep_last', 1, 'reliable', 'transient_local')
BEST_EFFORT = QosProfile('keep_last', 10, 'best_effort', 'volatile')


def state(k):
    msg = JointState(name=['axis'], position=[0.0], velocity=[0.0], effort=[0.0])
    msg.header.stamp = Time(sec=0, nanosec=k * PERIOD)
    return bytes(serialize_message(msg))


def test_subscription_qos_follows_rosbag2():
    assert subscription_profile([RELIABLE, RELIABLE], 100) == QosProfile(
        'keep_last', 100, 'reliable', 'volatile')
    assert subscription_profile([LATCHED], 0) == QosProfile('keep_all', 1, 'reliable',
                                                            'transient_local')
    mixed = subscription_profile([RELIABLE, LATCHED, BEST_EFFORT], 5)
    assert (mixed.reliability, mixed.durability) == ('best_effort', 'volatile')
    assert subscription_profile([], 5).reliability == 'best_effort'


def test_params_files_from_argv():
    argv = ['recorder', '--ros-args', '--params-file', 'a.yaml', '-r', 'x:=y',
            '--params-file', 'b.yaml', '--params-file']
    assert params_files_from_argv(argv) == ['a.yaml', 'b.yaml']


def test_topics_bags_and_records(tmp_path, caplog):
    params = tmp_path / 'axis.yaml'
    params.write_text('/**:\n  ros__parameters:\n    rate_hz: 2000.0\n', encoding='utf-8')
    config = RecorderConfig(output_dir=str(tmp_path / 'runs'), bag_name='bag')
    log = logging.getLogger('rec')
    refusing = BagRecorder(config, PERIOD, [JS], log)
    assert refusing.choose('/a', ['std_msgs/msg/Bool', 'std_msgs/msg/String'], [RELIABLE]) is None
    assert refusing.choose('/b', ['no_pkg/msg/Nothing'], [RELIABLE]) is None
    assert refusing.topics == {'/a': ('std_msgs/msg/Bool', (), False),
                               '/b': ('no_pkg/msg/Nothing', (), False)}
    bag = BagRecorder(config, PERIOD, [JS], log, ['x', '--params-file', str(params)])
    type_name, cls, qos = bag.choose(JS, ['sensor_msgs/msg/JointState'], [RELIABLE])
    assert (type_name, cls, qos.depth) == ('sensor_msgs/msg/JointState', JointState, 10000)
    bag.add_topic(JS, type_name, (RELIABLE,))
    assert bag.status() == ('ok', 'stopped') and bag.recording is None
    with caplog.at_level(logging.INFO, logger='rec'):
        recording = bag.start('/axis/mcap_recorder', {'rate_hz': 2000.0})
    assert 'stored the parameters of /axis/mcap_recorder' in caplog.text
    for k in (0, 1, 2, 5):
        recording.write(bag.states[JS], state(k), 10**9 + k * PERIOD)
    assert bag.status() == ('warn', 'recording bag_0.mcap: stamp gaps')
    values = dict(bag.diagnostic_values())
    assert (values['subscribed'], values[f'count {JS}'], values[f'missing {JS}']) == (
        '1', '4', '2')
    assert gap_text(recording) == f'; STAMP GAPS {JS}: 2 missing in 1 gaps, 0 backwards'
    assert bag.stop() is recording and bag.stop() is None
    with BagReader(recording.paths[0]) as reader:
        assert len(list(reader.messages([JS]))) == 4
        assert [r['path'] for r in reader.metadata_records(PARAMS_FILE_RECORD)] == [str(params)]
        assert len(reader.metadata_records(NODE_PARAMETERS_RECORD)) == 1
        assert 'params file' in reader.metadata_records(CONFIG_RECORD)[-1]['sources']


def test_a_refused_topic_stays_out_of_every_later_bag(tmp_path):
    config = RecorderConfig(output_dir=str(tmp_path / 'runs'), bag_name='bag')
    bag = BagRecorder(config, PERIOD, [JS, '/b'], logging.getLogger('rec'))
    assert bag.choose('/b', ['no_pkg/msg/Nothing'], [RELIABLE]) is None  # not installed
    type_name, _, _ = bag.choose(JS, ['sensor_msgs/msg/JointState'], [RELIABLE])
    bag.add_topic(JS, type_name, (RELIABLE,))
    for _ in range(2):  # ~/start after ~/stop: the refused topic must not be added
        bag.start('/axis/mcap_recorder', {})
        assert set(bag.states) == {JS}
        bag.stop()
