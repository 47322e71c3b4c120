"""Prove the process harness on a minimal node: params file, discovery, services, teardown."""

import os
from pathlib import Path
import re
import signal
import sys

import process_inspection
import pytest
from rcl_interfaces.msg import SetParametersResult
from ros_harness import lease_domain_id, RosGraph, write_params_file
from std_msgs.msg import String
from std_srvs.srv import Trigger
import yaml

FIXTURE_NODE = [sys.executable, str(Path(__file__).with_name('fixture_service_node.py'))]

pytestmark = pytest.mark.ros


def _alive(pid: int) -> bool:
    return Path(f'/proc/{pid}').exists()


def test_params_file_is_ros_yaml(tmp_path):
    path = write_params_file(tmp_path / 'p.yaml', {'answer': 'x', 'gain': 2.0})
    assert yaml.safe_load(path.read_text()) == {
        '/**': {'ros__parameters': {'answer': 'x', 'gain': 2.0}}}


def test_domain_leases_are_exclusive():
    first, first_fd = lease_domain_id()
    second, second_fd = lease_domain_id()
    try:
        assert first != second
        assert 1 <= first <= 101 and 1 <= second <= 101
    finally:
        os.close(first_fd)
        os.close(second_fd)


def test_service_topic_and_parameters(ros_graph):
    proc = ros_graph.spawn(FIXTURE_NODE, params={'answer': 'from params file', 'gain': 2.5})
    ns_proc = ros_graph.spawn(FIXTURE_NODE, params={'answer': 'namespaced'},
                              namespace='/axis_b')
    client = ros_graph.client()

    reply = client.call_service(Trigger, '/fixture/report', Trigger.Request())
    assert (reply.success, reply.message) == (True, 'from params file'), ros_graph.output(proc)
    reply = client.call_service(Trigger, '/axis_b/fixture/report', Trigger.Request())
    assert reply.message == 'namespaced', ros_graph.output(ns_proc)

    assert client.wait_for_publishers('/fixture/chatter') == 1
    messages = client.subscribe(String, '/fixture/chatter')
    client.wait_for_messages(messages, 3)
    assert {msg.data for msg in messages} == {'from params file'}

    results = client.set_parameters('/fixture', {'answer': 'changed'})
    assert [r.successful for r in results] == [True]
    assert client.get_parameters('/fixture', ['answer', 'gain']) == {
        'answer': 'changed', 'gain': 2.5}
    with pytest.raises(KeyError):
        client.get_parameters('/fixture', ['answer', 'nonexistent'])
    assert client.call_service(Trigger, '/fixture/report', Trigger.Request()).message == 'changed'
    # The namespaced node kept its own value.
    assert client.get_parameters('/axis_b/fixture', ['answer']) == {'answer': 'namespaced'}


def test_parameter_type_and_range_are_enforced(ros_graph):
    ros_graph.spawn(FIXTURE_NODE, params={'gain': 2.5})
    client = ros_graph.client()
    results = client.set_parameters('/fixture', {'gain': 'not a number'})
    assert isinstance(results[0], SetParametersResult)
    assert not results[0].successful and results[0].reason
    assert not client.set_parameters('/fixture', {'gain': 11.0})[0].successful  # out of range
    assert not client.set_parameters('/fixture', {'period_s': 1.0})[0].successful  # read-only
    assert client.set_parameters('/fixture', {'gain': 7.0})[0].successful
    assert client.get_parameters('/fixture', ['gain']) == {'gain': 7.0}


def _leaked(owned: set) -> list:
    """
    Return the files of ``owned`` that are still there and held by no live process.

    A concurrent run may have reopened a machine-wide port number meanwhile: it holds the lock.
    """
    locks = process_inspection.shm_locks()
    return sorted(path for path in owned if path.exists() and not locks.get(path))


def test_teardown_leaves_no_process_and_no_shm_file(tmp_path):
    with RosGraph(tmp_path) as graph:
        proc = graph.spawn(FIXTURE_NODE)
        graph.client().wait_for_service(Trigger, '/fixture/report')
        owned = process_inspection.shm_owned(proc.pid)
        assert any(path.name.startswith('fastrtps_port') for path in owned), owned
    assert proc.returncode == 0, graph.output(proc)
    assert not _alive(proc.pid)
    assert _leaked(owned) == []


def test_sigkill_after_grace_and_shm_clean(tmp_path):
    with RosGraph(tmp_path, grace_s=1.0) as graph:
        proc = graph.spawn(FIXTURE_NODE + ['--ignore-sigint'])
        graph.client().wait_for_service(Trigger, '/fixture/report')
        owned = process_inspection.shm_owned(proc.pid)
        data = {path for path in owned if re.fullmatch('fastrtps_[0-9a-f]{16}', path.name)}
        assert data, owned
        assert graph.stop(proc) == -signal.SIGKILL
        assert not _alive(proc.pid)
        # A killed process cannot remove its files: they stay, unlocked, until the clean-up.
        assert _leaked(owned) == sorted(owned)
    assert _leaked(owned) == []
    # Ports of the domain that lost their lock file when the client closed are gone too.
    ports = {f'fastrtps_port{port}' for port in process_inspection.domain_ports(graph.domain_id)}
    assert sorted(path.name for path in process_inspection.SHM_DIR.glob('fastrtps_port*')
                  if path.name in ports and path not in process_inspection.shm_locks()) == []
