"""bringup: the three processes come up from one file, and go down together."""

import os
from pathlib import Path
import re
import signal
import time

from friction_drive_axis.cli import bringup, launcher, processes
from friction_drive_axis.cli.common import default_config_path, EXIT_USAGE
from friction_drive_axis.core.config.params_file import (dump_params_file, load_params_file,
                                                         with_overrides)
from friction_drive_axis.nodes.graph_client import GraphClient
import pytest
from ros_harness import lease_domain_id
from std_srvs.srv import SetBool, Trigger

NS = '/axis_bringup'
STARTED = re.compile(r'^\[bringup\]\s+(\w+): (\S+) started, pid (\d+)', re.MULTILINE)
SERVICES = ((Trigger, f'{NS}/step_sequencer/run'), (SetBool, f'{NS}/axis_driver/enable'),
            (SetBool, f'{NS}/axis_controller/set_imc'), (Trigger, f'{NS}/mcap_recorder/split'))


def alive(pid: int) -> bool:
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as stat:
            return stat.read().split(') ', 1)[1][0] != 'Z'
    except FileNotFoundError:
        return False


def wait_until(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


class Bringup:
    """bringup as a process of the test graph; its children's PIDs from its output."""

    def __init__(self, graph, tmp_path: Path, extra=(), own_group: bool = False) -> None:
        cfg = with_overrides(load_params_file(default_config_path()),
                             {'driver.start_enabled': True,
                              'recorder.output_dir': str(tmp_path / 'runs')})
        params = tmp_path / 'axis.yaml'
        dump_params_file(cfg, params)
        self.graph = graph
        self.tmp_path = tmp_path
        self.proc = graph.spawn([processes.find_executable('bringup'), '--params', str(params),
                                 '--namespace', NS, '--localhost', '--grace', '10',
                                 '--log-dir', str(tmp_path / 'logs'), *extra],
                                own_group=own_group)
        client = graph.client('bringup_test')
        for srv_type, name in SERVICES:
            if ('step_sequencer' in name and '--no-sequencer' in extra
                    or 'mcap_recorder' in name and '--no-record' in extra):
                continue
            ready = client.node.create_client(srv_type, name).service_is_ready
            assert client.spin_until(lambda: ready() or self.proc.poll() is not None, 30.0), \
                f'no {name} after 30 s:\n{self.output()}'
            assert self.proc.poll() is None, f'bringup exited:\n{self.output()}'
        self.children = {m.group(1): int(m.group(3))
                         for m in STARTED.finditer(self.output())}

    def output(self) -> str:
        return self.graph.output(self.proc)

    def kill_leftovers(self) -> None:
        for pid in self.children.values():
            if alive(pid):
                os.kill(pid, signal.SIGKILL)


@pytest.fixture
def started(ros_graph, tmp_path, request):
    run = Bringup(ros_graph, tmp_path, getattr(request, 'param', ()))
    yield run
    run.kill_leftovers()


@pytest.mark.ros
def test_ctrl_c_stops_every_process(started):
    assert set(started.children) == {'driver', 'controller', 'sequencer', 'recorder'}, \
        started.output()
    assert all(alive(pid) for pid in started.children.values())
    for name in started.children:  # each node's own log lines, prefixed with its name
        line = re.compile(rf'^\[{name}\]\s+\[INFO\]', re.MULTILINE)
        assert wait_until(lambda: line.search(started.output()), 10.0), started.output()
    started.proc.send_signal(signal.SIGINT)
    assert started.proc.wait(timeout=20) == 0, started.output()
    assert not any(alive(pid) for pid in started.children.values())
    assert re.search(r'exit codes: driver 0, controller 0, sequencer 0, recorder 0$',
                     started.output(), re.MULTILINE), started.output()
    (bag,) = (started.tmp_path / 'runs').iterdir()  # recorded by default, closed on Ctrl-C
    assert (bag / 'metadata.yaml').is_file()


@pytest.mark.ros
@pytest.mark.parametrize('started', [('--no-sequencer', '--no-record')], indirect=True)
def test_a_dead_child_stops_the_others_and_fails(started):
    assert set(started.children) == {'driver', 'controller'}, started.output()
    os.kill(started.children['controller'], signal.SIGKILL)
    assert started.proc.wait(timeout=20) == 1, started.output()
    assert not any(alive(pid) for pid in started.children.values())
    assert 'controller exited with code -9: stopping the others' in started.output()
    # an exit bringup did not cause is not reported as one it caused
    assert 'ended by SIGKILL, which it was not sent by its parent' in started.output()
    assert 'killed after' not in started.output() and 'killed with SIGKILL' not in \
        started.output(), started.output()


@pytest.mark.ros
def test_a_terminal_ctrl_c_reaches_bringup_alone_and_it_stops_the_children_once(
        ros_graph, tmp_path):
    # a terminal sends Ctrl-C to its foreground process group: bringup's, not its children's
    run = Bringup(ros_graph, tmp_path, ('--no-record',), own_group=True)
    try:
        group = os.getpgid(run.proc.pid)
        assert group == run.proc.pid
        assert all(os.getpgid(pid) != group for pid in run.children.values()), run.output()
        os.killpg(group, signal.SIGINT)
        assert run.proc.wait(timeout=20) == 0, run.output()
        assert not any(alive(pid) for pid in run.children.values())
        assert re.search(r'exit codes: driver 0, controller 0, sequencer 0$', run.output(),
                         re.MULTILINE), run.output()
    finally:
        run.kill_leftovers()


def test_usage_errors_start_nothing(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    rate_hz: 2000\n', encoding='utf-8')
    assert bringup.main(['--params', str(bad)]) == EXIT_USAGE
    assert 'rate_hz' in capsys.readouterr().err
    assert bringup.main(['--params', str(tmp_path / 'missing.yaml')]) == EXIT_USAGE
    assert bringup.main(['--namespace', 'axis']) == EXIT_USAGE
    assert 'must be absolute' in capsys.readouterr().err
    assert bringup.main(['--domain-id', '233']) == EXIT_USAGE
    assert '--domain-id must be in 0..232' in capsys.readouterr().err


def test_a_domain_id_from_the_environment_is_checked_before_anything_starts(
        tmp_path, capsys, monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '271')
    monkeypatch.setenv('TMPDIR', str(tmp_path))  # nothing may be created there either
    assert bringup.main(['--localhost']) == EXIT_USAGE
    assert 'ROS_DOMAIN_ID must be in 0..232, got 271' in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_environment_keeps_or_replaces_discovery(tmp_path):
    base = {'ROS_DOMAIN_ID': '7', 'ROS_LOCALHOST_ONLY': '1', 'PATH': os.environ['PATH']}
    env = launcher.make_env(True, None, tmp_path, base)
    assert env['ROS_DOMAIN_ID'] == '7' and 'ROS_LOCALHOST_ONLY' not in env
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('fastdds_loopback.xml')
    env = launcher.make_env(False, 9, tmp_path, base)
    assert (env['ROS_DOMAIN_ID'], env['ROS_LOCALHOST_ONLY']) == ('9', '1')
    assert 'FASTRTPS_DEFAULT_PROFILES_FILE' not in env
    assert env['ROS_LOG_DIR'] == str(tmp_path)


@pytest.mark.ros
def test_a_domain_id_above_101_is_accepted_with_a_warning(ros_graph, tmp_path):
    # ROS 2 allows 0..232; 102..232 only risk a collision with Linux's ephemeral ports
    domain, lease = lease_domain_id(range(150, 160))
    try:
        proc = ros_graph.spawn([processes.find_executable('bringup'), '--localhost',
                                '--domain-id', str(domain), '--no-sequencer', '--no-record',
                                '--namespace', NS, '--log-dir', str(tmp_path / 'logs')],
                               own_group=True)
        client = GraphClient(domain, 'domain_check')
        try:
            ready = client.node.create_client(SetBool, f'{NS}/axis_driver/enable').service_is_ready
            assert client.spin_until(lambda: ready() or proc.poll() is not None, 40.0), \
                ros_graph.output(proc)
            assert proc.poll() is None, ros_graph.output(proc)
        finally:
            client.close()
        text = ros_graph.output(proc)
        assert f'ROS_DOMAIN_ID {domain}' in text and 'is above 101' in text, text
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=30) == 0, ros_graph.output(proc)
    finally:
        os.close(lease)
