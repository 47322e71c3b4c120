"""Bags written by Recording read back with rosbags (an independent reader) and mcap."""

from pathlib import Path
import warnings

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from friction_drive_axis.bag.bag_folder import (file_name, header_stamp_ns, new_bag_dir, Recording,
                                                StampCheck)
from friction_drive_axis.bag.message_definitions import MessageDefinitions
from friction_drive_axis.bag.metadata_yaml import parse_offered_qos_profiles, QosProfile
from friction_drive_axis.bag.reader import BagReader
from friction_drive_axis.core.config.recorder import RecorderConfig
from mcap.reader import make_reader
import pytest
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
import yaml

PERIOD = 500_000
LOOP = QosProfile('unknown', 0, 'reliable', 'volatile')
LATCHED = QosProfile('unknown', 0, 'reliable', 'transient_local')


class FakeClock:
    """A monotonic clock the test moves by hand."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def state(k, y=0.0):
    msg = JointState(name=['axis'], position=[y], velocity=[0.0], effort=[0.5])
    msg.header.stamp = Time(sec=k * PERIOD // 10**9, nanosec=k * PERIOD % 10**9)
    return bytes(serialize_message(msg))


def write_bag(bag_dir, n=200, **settings):
    """Write n ticks of joint_states + /clock, a latched Bool and two diagnostics."""
    rec = Recording(bag_dir, RecorderConfig(**settings), clock=FakeClock())
    js = rec.add_topic('/axis/joint_states', 'sensor_msgs/msg/JointState', [LOOP],
                       period_ns=PERIOD)
    clock = rec.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [LOOP])
    enabled = rec.add_topic('/axis/enabled', 'std_msgs/msg/Bool', [LATCHED])
    diag = rec.add_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', [LOOP, LOOP])
    rec.add_metadata('friction_drive_axis/params_file', {'path': 'x.yaml', 'text': 'a: 1'})
    rec.write(enabled, bytes(serialize_message(Bool(data=True))), 1_000)
    for k in range(n):
        rec.write(js, state(k, k * 1e-9), 10**9 + k * PERIOD)
        clk = Clock(clock=Time(sec=0, nanosec=k * PERIOD))
        rec.write(clock, bytes(serialize_message(clk)), 10**9 + k * PERIOD + 1)
        if k % 100 == 0:
            status = DiagnosticStatus(name='d', values=[KeyValue(key='k', value=str(k))])
            array = DiagnosticArray(status=[status])
            array.header.stamp = Time(sec=7, nanosec=k)
            rec.write(diag, bytes(serialize_message(array)), 10**9 + k * PERIOD + 2)
    rec.close()
    return rec


def expected_counts(n):
    return {'/axis/joint_states': n, '/clock': n, '/axis/enabled': 1,
            '/diagnostics': len(range(0, n, 100))}


@pytest.mark.parametrize('compression', ['none', 'zstd', 'lz4'])
def test_rosbags_reads_file_and_folder_without_warnings(tmp_path, compression):
    rec = write_bag(tmp_path / 'bag', compression=compression)
    (path,) = rec.paths
    for target in (path, tmp_path / 'bag'):
        with warnings.catch_warnings():
            warnings.simplefilter('error')
            with AnyReader([target]) as reader:
                counts = {}
                for conn, _, raw in reader.messages():
                    msg = reader.deserialize(raw, conn.msgtype)
                    counts[conn.topic] = counts.get(conn.topic, 0) + 1
                    if conn.topic == '/axis/joint_states':
                        assert msg.name == ['axis'] and list(msg.effort) == [0.5]
                assert counts == expected_counts(200)
                assert {c.topic: c.msgcount for c in reader.connections} == counts


def test_schema_channel_metadata_and_rosbag2_record(tmp_path):
    rec = write_bag(tmp_path / 'bag')
    with open(rec.paths[0], 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        defs = MessageDefinitions()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert len(schemas) == 4  # one per type
        for name, schema in schemas.items():
            assert schema.encoding == 'ros2msg'
            assert schema.data.decode() == defs.full_text(name)
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            qos = parse_offered_qos_profiles(channel.metadata['offered_qos_profiles'])
            assert qos[0].reliability == 'reliable'
            assert channel.metadata['topic_type_hash'] == defs.type_hash(
                summary.schemas[channel.schema_id].name)
        enabled = next(c for c in summary.channels.values() if c.topic == '/axis/enabled')
        assert parse_offered_qos_profiles(enabled.metadata['offered_qos_profiles']) == [LATCHED]
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        meta = yaml.safe_load(records['rosbag2']['serialized_metadata'])
        assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
        assert meta['message_count'] == sum(expected_counts(200).values())
        assert {t['topic_metadata']['name']: t['message_count']
                for t in meta['topics_with_message_count']} == expected_counts(200)
        assert records['friction_drive_axis/params_file'] == {'path': 'x.yaml', 'text': 'a: 1'}
        # log time = receive time, publish time = header stamp (receive time without header)
        times = {}
        for _, channel, message in reader.iter_messages():
            times.setdefault(channel.topic, (message.log_time, message.publish_time))
        assert times['/axis/joint_states'] == (10**9, 0)
        assert times['/diagnostics'] == (10**9 + 2, 7 * 10**9)
        assert times['/clock'] == (10**9 + 1, 10**9 + 1)


def test_split_by_size_and_duration(tmp_path):
    by_size = write_bag(tmp_path / 'a', n=2000, max_bag_size_bytes=20_000, chunk_size_bytes=4096,
                        compression='none')
    assert len(by_size.paths) > 3
    assert [p.name for p in by_size.paths[:2]] == ['a_0.mcap', 'a_1.mcap']
    meta = yaml.safe_load((tmp_path / 'a' / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == [p.name for p in by_size.paths]
    assert sum(f['message_count'] for f in info['files']) == sum(expected_counts(2000).values())
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        reader = Rosbag2Reader(tmp_path / 'a')
        reader.open()
        assert {c.topic: c.msgcount for c in reader.connections} == expected_counts(2000)
        assert sum(1 for _ in reader.messages()) == sum(expected_counts(2000).values())
        reader.close()
    with BagReader(tmp_path / 'a') as ours:
        for _ in ours.messages():
            pass
        assert {n: t.count for n, t in ours.topics.items()} == expected_counts(2000)
        # every file carries the configuration records
        assert len(ours.metadata_records('friction_drive_axis/params_file')) == len(
            by_size.paths)
    by_time = write_bag(tmp_path / 'b', n=2000, max_bag_duration_s=0.25, file_name='run.mcap')
    # the latched Bool at 1 us, then 1 s of ticks from t = 1 s: 1 + 4 files of < 0.25 s
    assert [p.name for p in by_time.paths] == ['run.mcap'] + [f'run_{k}.mcap'
                                                              for k in range(1, 5)]
    assert all(f.duration_ns < 250_000_000 for f in by_time.files)
    assert sum(f.message_count for f in by_time.files) == sum(expected_counts(2000).values())


def test_flush_interval_bounds_what_a_kill_loses(tmp_path):
    clock = FakeClock()
    rec = Recording(tmp_path / 'bag', RecorderConfig(flush_interval_s=0.5), clock=clock)
    js = rec.add_topic('/axis/joint_states', 'sensor_msgs/msg/JointState', [LOOP])
    for k in range(3000):  # 1.5 s at 2 kHz
        clock.now = k / 2000.0
        rec.write(js, state(k), k * PERIOD)
        if k % 200 == 0:
            rec.maintain()
    # "kill": copy the file as it is on disk now, without closing the recording
    copy = tmp_path / 'killed.mcap'
    copy.write_bytes(rec.paths[0].read_bytes())
    with pytest.warns(UserWarning, match='truncated'):
        with BagReader(copy) as reader:
            n = sum(1 for _ in reader.messages())
    assert 3000 - n <= 0.5 * 2000 + 1  # at most flush_interval_s of samples lost
    assert n >= 2000
    clock.now = 10.0
    rec.maintain()  # an idle recording flushes too
    copy.write_bytes(rec.paths[0].read_bytes())
    with pytest.warns(UserWarning, match='truncated'):
        with BagReader(copy) as reader:
            assert sum(1 for _ in reader.messages()) == 3000
    rec.close()


def test_stamp_check_counts_gaps_backwards_and_jitter():
    check = StampCheck(PERIOD)
    for t in (0, 1, 2, 5, 5, 4, 6):
        check.add(t * PERIOD)
    check.add(6 * PERIOD + 1000)
    # 0-1-2 regular, 2->5 two missing, 5->5 a duplicate, 5->4 backwards, 4->6 one missing,
    # then jitter
    assert (check.regular, check.gaps, check.missing, check.duplicates, check.backwards,
            check.irregular) == (2, 2, 3, 1, 1, 1)
    assert not check.ok and StampCheck(PERIOD).ok


def test_a_republished_state_is_a_duplicate_not_a_stamp_error():
    check = StampCheck(PERIOD)
    for t in (0, 1, 1, 2):  # the lockstep driver published tick 1 again (unanswered)
        check.add(t * PERIOD)
    assert (check.duplicates, check.backwards, check.gaps) == (1, 0, 0) and check.ok


def test_names_and_stamps():
    assert header_stamp_ns(state(3)) == 3 * PERIOD
    assert header_stamp_ns(b'\x00\x01') is None
    assert file_name('{bag}_{index}.mcap', 'b', 2) == 'b_2.mcap'
    assert file_name('campaign.mcap', 'b', 0) == 'campaign.mcap'
    assert file_name('campaign.mcap', 'b', 1) == 'campaign_1.mcap'


def test_new_bag_dir_never_reuses_a_folder(tmp_path):
    first = new_bag_dir(tmp_path, 'run_{stamp}')
    first.mkdir()
    second = new_bag_dir(tmp_path, first.name)
    assert second != first and second.name.startswith(first.name)
    with pytest.raises(FileExistsError):
        Recording(Path(first), RecorderConfig())
