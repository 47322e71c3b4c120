"""The recorder node on a real DDS graph: nothing lost at 2 kHz, SIGTERM/SIGKILL, services."""

import json
import signal
import time
import warnings

from diagnostic_msgs.msg import DiagnosticArray
from friction_drive_axis.analysis.recorded import load_run
from friction_drive_axis.analysis.steps import COMPARED_FIELDS
from friction_drive_axis.bag.metadata_yaml import parse_offered_qos_profiles
from friction_drive_axis.bag.reader import BagReader
from friction_drive_axis.bag.run_config import NODE_PARAMETERS_RECORD, read_node_parameters
from friction_drive_axis.cli import analyze_bag
from friction_drive_axis.cli.common import jsonable
from friction_drive_axis.core.config.params_file import (dump_params_file, load_params_file,
                                                         with_overrides)
from friction_drive_axis.core.steps.report import parse_step_event
from friction_drive_axis.share import config_path
from friction_drive_axis.timebase import ns_to_s
import pytest
from recorder_helpers import (NAMESPACE, RECORDER, recorder_params, recorder_status, spawn_fixture,
                              subscribe_diagnostics, wait_for_output)
from rosbags.highlevel import AnyReader
from std_srvs.srv import Trigger
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]
RATE = 2000
JS = f'{NAMESPACE}/joint_states'


def only_bag(root):
    (bag,) = [p for p in root.iterdir() if p.is_dir()]
    return bag


def test_every_message_recorded_and_closed_by_sigterm(ros_graph, tmp_path):
    """4000 ticks of three topics at 2 kHz: all of them, readable by rosbags, file complete."""
    recorder = ros_graph.spawn('recorder', recorder_params(ros_graph, tmp_path / 'runs'),
                               namespace=NAMESPACE)
    fixture = spawn_fixture(ros_graph, '--count', '4000', '--all-topics')
    wait_for_output(ros_graph, fixture, 'published 4000')
    client = ros_graph.client()
    status = recorder_status(client, subscribe_diagnostics(client), f'count {JS}', 4000)
    assert status[f'missing {JS}'] == '0' and status[f'backwards {JS}'] == '0'
    recorder.send_signal(signal.SIGTERM)
    assert recorder.wait(timeout=20) == 0
    log = ros_graph.output(recorder)
    assert f'{JS} 4000' in log and 'STAMP GAPS' not in log
    bag = only_bag(tmp_path / 'runs')
    (mcap,) = bag.glob('*.mcap')
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # an independent reader, without a single warning
        with AnyReader([bag]) as reader:
            counts = {c.topic: c.msgcount for c in reader.connections}
            seen = {}
            for conn, _, raw in reader.messages():
                reader.deserialize(raw, conn.msgtype)
                seen[conn.topic] = seen.get(conn.topic, 0) + 1
    for topic in ('joint_states', 'joint_command', 'controller_state'):
        assert counts[f'{NAMESPACE}/{topic}'] == seen[f'{NAMESPACE}/{topic}'] == 4000
    with BagReader(mcap) as ours:
        stamps = [pub for t, _, pub, _ in ours.messages([JS])]
        assert ours.files[0].complete and not ours.truncated
        assert stamps == [k * 500_000 for k in range(4000)]  # publish_time = header stamp
        meta = yaml.safe_load(ours.metadata_records('rosbag2')[-1]['serialized_metadata'])
        assert {t['topic_metadata']['name']: t['message_count']
                for t in meta['topics_with_message_count']}[JS] == 4000
        topic = ours.topics[JS]
        assert topic.schema_text.startswith('# This is a message that holds data')
        assert 'MSG: std_msgs/Header' in topic.schema_text
        assert topic.type_hash.startswith('RIHS01_')
        qos = parse_offered_qos_profiles(topic.offered_qos_profiles)
        assert [q.reliability for q in qos] == ['reliable']
        own = [read_node_parameters(r) for r in ours.metadata_records(NODE_PARAMETERS_RECORD)]
        assert any(node == RECORDER and values['output_dir'] == str(tmp_path / 'runs')
                   for node, values in own)
    assert yaml.safe_load((bag / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['relative_file_paths'] == [mcap.name]


def test_sigkill_loses_at_most_a_second(ros_graph, tmp_path, capsys):
    """T s of 2 kHz, SIGKILL: analyze_bag recovers at least (T - 1 s) x 2000 samples."""
    recorder = ros_graph.spawn('recorder', recorder_params(ros_graph, tmp_path / 'runs'),
                               namespace=NAMESPACE)
    fixture = spawn_fixture(ros_graph, '--count', '0')  # starts once the recorder subscribed
    wait_for_output(ros_graph, fixture, 'publishing at')
    started = time.monotonic()
    time.sleep(3.0)
    recorder.send_signal(signal.SIGKILL)
    recorder.wait(timeout=10)
    elapsed = time.monotonic() - started
    code = analyze_bag.main([str(only_bag(tmp_path / 'runs')), '--json', '--no-nominal'])
    out, err = capsys.readouterr()
    assert code == 0 and 'truncated' in err
    report = json.loads(out)
    assert report['bag']['truncated'] and not report['bag']['closed']
    recovered = report['bag']['joint_states_samples']
    print(f'SIGKILL after {elapsed:.2f} s: {recovered} samples recovered, '
          f'{elapsed * RATE - recovered:.0f} short of T x rate')
    assert recovered >= (elapsed - 1.0) * RATE, (recovered, elapsed)


def test_services_start_stop_split(ros_graph, tmp_path):
    params = recorder_params(ros_graph, tmp_path / 'runs', autostart=False,
                             file_name='part_{index}.mcap', bag_name='bag_{stamp}')
    ros_graph.spawn('recorder', params, namespace=NAMESPACE)
    client = ros_graph.client()
    call = (lambda name: client.call_service(Trigger, f'{RECORDER}/{name}', Trigger.Request()))
    stopped = call('stop')
    assert not stopped.success and stopped.message == 'not recording'
    assert not call('split').success
    # the shared section is fixed at start-up, as on every node (its stamp check uses rate_hz)
    refused = client.set_parameters(RECORDER, {'rate_hz': 5000.0})[0]
    assert not refused.successful and 'fixed at start-up' in refused.reason
    started = call('start')
    assert started.success and 'recording to' in started.message
    assert not call('start').success  # already recording
    spawn_fixture(ros_graph, '--count', '1000')
    diagnostics = subscribe_diagnostics(client)
    recorder_status(client, diagnostics, f'count {JS}', 1000)
    split = call('split')
    assert split.success and split.message.endswith('part_1.mcap')
    closed = call('stop')
    assert closed.success and 'in 2 file(s)' in closed.message
    bag = only_bag(tmp_path / 'runs')
    assert bag.name.startswith('bag_')
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == ['part_0.mcap', 'part_1.mcap']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert counts[JS] == 1000
    assert call('start').success  # a second bag folder
    assert len([p for p in (tmp_path / 'runs').iterdir() if p.is_dir()]) == 2


def test_lockstep_run_recomputed_from_the_bag_equals_the_live_metrics(
        ros_graph, tmp_path, capsys):
    """
    THE integration test: driver + controller + sequencer + recorder, lockstep, one plan.

    ``analyze_bag --json --ignore-events`` recomputes every step's metrics from the recorded
    joint_states and set-points alone, with the configuration stored in the bag: they must
    equal the metrics the sequencer published live, bit for bit.
    """
    config = with_overrides(load_params_file(config_path('axis_sim.yaml')), {
        'driver.start_enabled': True,
        'driver.start_subscribers': 3,  # controller, sequencer and recorder see t = 0
        # wall-time stalls of a loaded machine must not fault the loop: not under test here
        'driver.watchdog_timeout_s': 5.0, 'controller.stale_timeout_s': 2.0,
        'sequencer.pattern': 'reverse', 'sequencer.steps': 4, 'sequencer.dwell_s': 0.3,
        'sequencer.lead_s': 0.1, 'recorder.output_dir': str(tmp_path / 'runs')})
    params = tmp_path / 'axis.yaml'
    dump_params_file(config, params)
    client = ros_graph.client()
    events = client.subscribe(DiagnosticArray, f'{NAMESPACE}/step_events', depth=100)
    recorder = ros_graph.spawn('recorder', params, namespace=NAMESPACE)
    nodes = [ros_graph.spawn(name, params, namespace=NAMESPACE)
             for name in ('controller', 'step_sequencer', 'driver')]
    client.wait_for_service(Trigger, f'{NAMESPACE}/step_sequencer/run', timeout_s=60.0)
    client.wait_for_publishers(f'{NAMESPACE}/step_events', timeout_s=30.0)
    reply = client.call_service(Trigger, f'{NAMESPACE}/step_sequencer/run', Trigger.Request(),
                                timeout_s=60.0)
    logs = '\n'.join(ros_graph.output(p)[-2000:] for p in [recorder, *nodes])
    assert reply.success, reply.message + logs
    assert client.spin_until(lambda: len(events) >= 4, 60.0), logs
    live = [parse_step_event({kv.key: kv.value for kv in e.status[0].values}) for e in events]
    diagnostics = subscribe_diagnostics(client)
    counted = recorder_status(client, diagnostics, f'count {NAMESPACE}/step_events', 4)
    # a live parameter change (after the plan) goes into the bag on /parameter_events
    before = int(counted.get('count /parameter_events', '0') or 0)
    controller = f'{NAMESPACE}/axis_controller'
    assert client.set_parameters(controller, {'stale_timeout_s': 2.5})[0].successful
    recorder_status(client, diagnostics, 'count /parameter_events', before + 1)
    assert ros_graph.stop(recorder) == 0
    (bag,) = (tmp_path / 'runs').iterdir()
    changes = [(c.node, c.name, c.value) for c in load_run(bag).parameter_changes]
    assert (controller, 'stale_timeout_s', 2.5) in changes

    code = analyze_bag.main([str(bag), '--json', '--ignore-events'])
    out, err = capsys.readouterr()
    assert code == 0, err
    report = json.loads(out)
    assert report['bag']['step_source'] == 'setpoints' and report['bag']['closed']
    assert 'parameters of axis_driver' in report['bag']['config_source']
    recomputed = report['steps']
    assert len(recomputed) == len(live) == 4
    for got, want in zip(recomputed, sorted(live, key=lambda r: r.step_id)):
        # (seconds as everything times samples: ns_to_s, not ns * 1e-9, which differs in the
        # last bit for some stamps)
        assert (got['time_s'], got['window_end_s']) == (ns_to_s(want.command_stamp_ns),
                                                        ns_to_s(want.window_end_ns))
        expected = jsonable(want.metrics.as_dict())
        for name in COMPARED_FIELDS:
            assert got[name] == expected[name], (name, got[name], expected[name])
        # Delta-t re-simulated (the default pid+friction removes it: |dt| of a sample or two)
        assert got['delay_s'] is not None and abs(got['delay_s']) < 0.005
    # from the events too: every step matches what the sequencer reported
    assert analyze_bag.main([str(bag), '--json', '--no-nominal']) == 0
    events_report = json.loads(capsys.readouterr().out)
    assert events_report['live_comparison'] == {'steps_with_live_metrics': 4,
                                                'steps_matching': 4}
