"""DDS stays on 127.0.0.1: the UDP sockets of a node process, read from /proc, are all loopback."""

from pathlib import Path
import socket
import sys

import process_inspection
import pytest
from std_srvs.srv import Trigger

FIXTURE_NODE = [sys.executable, str(Path(__file__).with_name('fixture_service_node.py'))]


def test_decode_proc_net_addresses():
    assert process_inspection.decode_proc_net_address('0100007F:1CEB') == ('127.0.0.1', 7403)
    assert process_inspection.decode_proc_net_address('00000000:0035') == ('0.0.0.0', 53)
    assert process_inspection.decode_proc_net_address(
        '00000000000000000000000001000000:1F90') == ('::1', 8080)
    assert process_inspection.decode_proc_net_address(
        '00000000000000000000000000000000:0000') == ('::', 0)


@pytest.mark.parametrize('family, address', [(socket.AF_INET, '0.0.0.0'),
                                             (socket.AF_INET6, '::')])
def test_check_flags_a_socket_on_all_interfaces(family, address):
    with socket.socket(family, socket.SOCK_DGRAM) as wildcard, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as loopback:
        wildcard.bind((address, 0))  # bound, nothing sent
        loopback.bind(('127.0.0.1', 0))
        port = wildcard.getsockname()[1]
        loopback_port = loopback.getsockname()[1]
        found = process_inspection.udp_sockets()
        assert (address, port) in found
        assert ('127.0.0.1', loopback_port) in found
        flagged = process_inspection.off_loopback(found)
        assert (address, port) in flagged
        assert ('127.0.0.1', loopback_port) not in flagged


@pytest.mark.ros
def test_node_process_uses_loopback_only(ros_graph):
    proc = ros_graph.spawn(FIXTURE_NODE)
    client = ros_graph.client()
    # Discovered and answering: the node has opened its DDS transports by now.
    client.wait_for_service(Trigger, '/fixture/report')
    assert client.call_service(Trigger, '/fixture/report', Trigger.Request()).success
    sockets = process_inspection.udp_sockets(proc.pid)
    assert sockets, f'no UDP socket found for PID {proc.pid}'
    assert process_inspection.off_loopback(sockets) == [], sockets
    # The in-test client runs on the same profile (set by conftest.py).
    own = process_inspection.udp_sockets()
    assert own and process_inspection.off_loopback(own) == [], own
