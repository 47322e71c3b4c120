"""
Realtime (``clock_mode: realtime``) with the shipped controller, PID + IMC, on the wall clock.

Outcomes, not timing figures (those live in ``bench/bench_realtime.py``): in the
``axis_container`` (``bringup --compose``, the layout the README gives for realtime), 25 nm
steps forward and reverse through the sequencer's services are resolved (the core's
definition), and at rest for 10 s every 20 ms mean of the measured position stays within
+-20 nm of the target. It runs the shipped defaults, the container's ``realtime.*`` included
(SCHED_FIFO 80 for the servo thread, 79 for the process's other threads, gc frozen): a test of
what the scheduling options buy. At normal priority the same test fails beside two busy
processes on this 2-core host (a stall of the servo thread of 0.1-0.7 s: hundreds of
deadlines skipped, the step windows cut short). Where the OS refuses SCHED_FIFO the container
warns and runs on at normal priority, and this test then needs a quiet machine.

The scheduling options themselves: applied as asked when the OS allows it (root here), and
when it refuses (the driver started without CAP_SYS_NICE / CAP_IPC_LOCK) one warning names
what was refused and the driver runs on.
"""

import os
import re
import shutil
import time

from friction_drive_axis.analysis.recorded import load_run
from friction_drive_axis.cli.processes import find_executable
from friction_drive_axis.core.config.controller import CONTROLLER_MODES
from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.share import config_path
import node_helpers as nh
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

pytestmark = [pytest.mark.ros]

DRIVER = f'{nh.NS}/axis_driver'
CONTROLLER = f'{nh.NS}/axis_controller'
SEQUENCER = f'{nh.NS}/step_sequencer'
RECORDER = f'{nh.NS}/mcap_recorder'
REST_S = 10.0
BIN_S = 0.02
BOUND_M = 20e-9


def _config(**overrides):
    return nh.axis_config({
        'shared.clock_mode': 'realtime', 'driver.start_enabled': False,
        # a stall of a loaded machine must not end the test: the watchdog
        # and the stale timeout are tested elsewhere (test_node_watchdog.py)
        'driver.watchdog_timeout_s': 1.0, 'controller.stale_timeout_s': 0.5,
        'sequencer.settle_timeout_s': 3.0, **overrides})


@pytest.mark.slow
def test_realtime_pid_imc_resolves_25nm_steps_and_holds_every_20ms_mean(ros_graph):
    shipped = load_params_file(config_path('axis_sim.yaml')).container.realtime
    # PID + IMC, the mode this issue is about (the shipped default is pid+friction since issue
    # 18; its realtime behaviour on a loaded host is not characterised yet)
    imc = {f'controller.{k}': v for k, v in CONTROLLER_MODES['pid+imc'].items()}
    config = _config(**{'container.realtime.priority': shipped.priority, **imc})
    assert config.container.realtime == shipped and shipped.priority > 0
    assert config.controller.imc.enabled and config.sequencer.step_size_m == 25e-9
    params = nh.write_config(config, ros_graph.work_dir / 'realtime.yaml')
    procs = [ros_graph.spawn('axis_container', params, namespace=nh.NS)]
    client = ros_graph.client()
    diagnostics = nh.Diagnostics(client)
    enabled = nh.subscribe_enabled(client)
    try:
        diagnostics.wait(CONTROLLER, lambda v: int(v['samples']) > 200, 60.0)
        client.wait_for_service(Trigger, f'{SEQUENCER}/step_forward', 30.0)
        assert nh.set_bool(client, f'{DRIVER}/enable', True).success
        assert client.spin_until(lambda: enabled and enabled[-1], 10.0)
        nh.spin_for(client, 0.5)
        replies = [nh.trigger(client, f'{SEQUENCER}/{name}')
                   for name in ('step_forward', 'step_reverse')]
        for reply in replies:  # (a skipped cycle is reported as a missing sample after it)
            # success: in position and resolved (core.steps.report.StepReport.succeeded)
            assert reply.success and re.search(r', resolved \(moved ', reply.message), (
                reply.message)
        assert re.match(r'^\+25\.0 nm', replies[0].message), replies[0].message
        assert re.match(r'^-25\.0 nm', replies[1].message), replies[1].message
        target = float(diagnostics.wait(CONTROLLER, lambda v: True, 5.0,
                                        since=time.monotonic())['target_m'])
        # recorded by the package's recorder in its own process, as a user records a run (a
        # client in this process falls behind a SCHED_FIFO loop on a loaded machine)
        bags = ros_graph.work_dir / 'rest_bags'
        rec_params = nh.write_config(with_overrides(config, {
            'recorder.output_dir': str(bags), 'recorder.topics': ('joint_states',)}),
            ros_graph.work_dir / 'rest_recorder.yaml')
        procs.append(ros_graph.spawn('recorder', rec_params, namespace=nh.NS))
        diagnostics.wait(RECORDER, lambda v: int(v.get(f'count {nh.NS}/joint_states', 0))
                         > 100, 60.0)
        nh.spin_for(client, REST_S + 0.5)
        values = diagnostics.wait(DRIVER, lambda v: True, 5.0, since=time.monotonic())
        assert ros_graph.stop(procs[-1]) == 0
    finally:
        logs = ''.join(ros_graph.output(p)[-1500:] for p in procs)
    (bag,) = [p for p in bags.iterdir() if p.is_dir()]
    states = load_run(bag, nh.NS).joint_states
    stamps, y = states.stamp_ns, states.column('position')
    assert (stamps[-1] - stamps[0]) * 1e-9 > REST_S, logs
    assert enabled[-1] and values['fault'] == '', logs
    t = (stamps - stamps[0]) * 1e-9
    rest = t < REST_S
    assert rest.sum() > 0.5 * REST_S * config.shared.rate_hz  # the loop ran (most cycles)
    bins = np.floor(t[rest] / BIN_S).astype(int)
    means = np.bincount(bins, y[rest]) / np.maximum(np.bincount(bins), 1)
    means = means[np.bincount(bins) > 0]
    worst = float(np.max(np.abs(means - target)))
    assert worst <= BOUND_M, (f'a 20 ms mean {worst * 1e9:.1f} nm from the target '
                              f'(driver: late cycles {values["total.late"]}, commands late '
                              f'{values["late_commands"]})')


def _threads(pid: int):
    """Yield (name, policy, rt_priority, allowed CPUs) of each thread of ``pid``."""
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{tid}/stat', encoding='ascii') as stat:
                head, rest = stat.read().rsplit(') ', 1)
            fields = rest.split()
            cpus = os.sched_getaffinity(int(tid))
        except (FileNotFoundError, ProcessLookupError):
            continue
        # fields after the name: state is [0]; rt_priority is stat field 40, policy 41
        yield head.split(' (', 1)[1], int(fields[38]), int(fields[37]), cpus


@pytest.mark.skipif(os.geteuid() != 0, reason='SCHED_FIFO needs CAP_SYS_NICE (root here)')
def test_scheduling_options_are_applied_to_every_thread_and_reported(ros_graph):
    cpu = min(os.sched_getaffinity(0))
    config = _config(**{'driver.realtime.priority': 10, 'driver.realtime.cpu': cpu})
    params = nh.write_config(config, ros_graph.work_dir / 'fifo.yaml')
    driver = ros_graph.spawn('driver', params, namespace=nh.NS)
    client = ros_graph.client()
    diagnostics = nh.Diagnostics(client)
    values = diagnostics.wait(DRIVER, lambda v: int(v['servo.cycles']) > 100, 30.0)
    threads = list(_threads(driver.pid))
    assert values['rt.priority'] == 'SCHED_FIFO 10 (servo thread)'
    assert values['rt.process_priority'].startswith('SCHED_FIFO 9 ')
    assert values['rt.cpu'] == str(cpu) and values['rt.refused'] == ''
    assert values['rt.gc'].startswith('frozen')
    servo = [t for t in threads if t[0] == 'servo']
    assert servo == [('servo', 1, 10, {cpu})]  # SCHED_FIFO = 1
    others = [t for t in threads if t[0] != 'servo']
    assert others and all(policy == 1 and prio == 9 for _, policy, prio, _ in others), others
    ros_graph.stop(driver)


@pytest.mark.skipif(shutil.which('setpriv') is None, reason='needs setpriv (util-linux)')
def test_a_refused_option_is_one_warning_and_the_driver_runs_on(ros_graph):
    config = _config(**{'driver.realtime.priority': 10, 'driver.realtime.lock_memory': True})
    params = nh.write_config(config, ros_graph.work_dir / 'refused.yaml')
    # without CAP_SYS_NICE and CAP_IPC_LOCK (and with the rtprio limit at 0) the OS refuses
    driver = ros_graph.spawn(['setpriv', '--bounding-set', '-sys_nice,-ipc_lock',
                              'prlimit', '--rtprio=0', find_executable('driver')],
                             params, namespace=nh.NS)
    client = ros_graph.client()
    diagnostics = nh.Diagnostics(client)
    values = diagnostics.wait(DRIVER, lambda v: int(v['servo.cycles']) > 500, 30.0)
    states = client.subscribe(JointState, f'{nh.NS}/joint_states')
    assert client.spin_until(lambda: len(states) > 100, 10.0)  # runs on
    assert not [t for t in _threads(driver.pid) if t[1] == 1]  # none at SCHED_FIFO
    ros_graph.stop(driver)
    log = ros_graph.output(driver)
    warnings = [line for line in log.splitlines() if '[WARN]' in line]
    assert len(warnings) == 1 and 'refused by the OS' in warnings[0], log[-3000:]
    assert 'realtime.priority 10' in warnings[0] and 'realtime.lock_memory' in warnings[0]
    assert values['rt.priority'].startswith('refused by the OS')
    assert values['rt.lock_memory'].startswith('refused by the OS')
