"""
The step_sequencer node on the simulated axis: driver + controller + sequencer processes.

Lockstep at 2 kHz, PID + IMC, friction and the 16 nm encoder (the shipped file), the driver
enabled at start. The test client calls the services as ``ros2 service call`` does.
"""

import math
import re

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from friction_drive_axis.core.config.params_file import (dump_params_file, load_params_file,
                                                         with_overrides)
from friction_drive_axis.core.steps.report import (parse_step_event, STEP_RESULT_FIELDS,
                                                   step_result_values)
from friction_drive_axis.nodes.messages import diagnostic_values, stamp_to_ns
from friction_drive_axis.nodes.qos import SETPOINT_QOS
from friction_drive_axis.share import config_path
import numpy as np
import pytest
from ros_harness import RosGraph
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

pytestmark = [pytest.mark.ros, pytest.mark.slow]

NS = '/axis'
SEQ = f'{NS}/step_sequencer'
PERIOD_NS = 500_000
NOISE_STD_M = 2.67e-9
REPLY = re.compile(r'^([+-]\d+\.\d) nm \(target (-?\d+\.\d+) nm\): in position (\d+\.\d) ms, '
                   r't90 (\d+\.\d) ms, (settled \d+\.\d ms \(last exit from \+-\d+\.\d+ nm\)|'
                   r'not settled inside the window \(band \+-\d+\.\d+ nm\)), '
                   r'ss error [+-]\d+\.\d+ nm, ss RMS \d+\.\d+ nm, '
                   r'resolved \(moved [+-]\d+\.\d+ nm \+- \d+\.\d+ nm\)$')


class Axis:
    """The three processes and a client with joint_states, setpoint and step_events readers."""

    def __init__(self, graph: RosGraph) -> None:
        cfg = with_overrides(load_params_file(config_path('axis_sim.yaml')), {
            'driver.start_enabled': True, 'sequencer.lead_s': 0.1, 'sequencer.dwell_s': 0.3,
            # this test is about the sequencer: wall-time stalls of a loaded machine must not
            # fault the loop (the watchdog and stale tests live with the driver/controller)
            'driver.watchdog_timeout_s': 2.0, 'controller.stale_timeout_s': 1.0})
        params = graph.work_dir / 'axis.yaml'
        dump_params_file(cfg, params)
        self.graph = graph
        self.procs = {name: graph.spawn(name, params=params, namespace=NS)
                      for name in ('driver', 'controller', 'step_sequencer')}
        self.client = client = graph.client('sequencer_test')
        self.setpoints = []
        client.node.create_subscription(JointState, f'{NS}/setpoint', self.setpoints.append,
                                        SETPOINT_QOS)
        self.events = client.subscribe(DiagnosticArray, f'{NS}/step_events', depth=100)
        self.results = client.subscribe(JointState, f'{NS}/step_results', depth=100)
        self.diagnostics = client.subscribe(DiagnosticArray, '/diagnostics', depth=100)
        for service in ('run', 'step_forward', 'abort'):
            client.wait_for_service(Trigger, f'{SEQ}/{service}', timeout_s=30.0)
        client.wait_for_publishers(f'{NS}/joint_states', timeout_s=30.0)
        # the loop partners found each other: the sequencer's set-points reach the controller
        # and the samples reach the sequencer (discovery takes seconds on a loaded host)
        client.wait_for_subscribers(f'{NS}/setpoint', 2, timeout_s=30.0)  # controller, test
        for _ in range(30):  # /diagnostics at 1 Hz
            if int(self.latest_status(SEQ).get('samples_received', 0)) > 0:
                break
        else:
            raise AssertionError('the step sequencer receives no joint_states')

    def call(self, service: str, timeout_s: float = 30.0) -> Trigger.Response:
        return self.client.call_service(Trigger, f'{SEQ}/{service}', Trigger.Request(),
                                        timeout_s=timeout_s)

    def recent_positions(self, count: int, since_ns: int = 0,
                         timeout_s: float = 20.0) -> np.ndarray:
        """
        Positions of ``count`` samples published from now on, stamped at or after ``since_ns``.

        A fresh reader for each call: a long-lived one would hand out the samples queued while
        the test did not spin, from before the call.
        """
        got = []
        node = self.client.node
        sub = node.create_subscription(
            JointState, f'{NS}/joint_states',
            lambda m: got.append(m) if stamp_to_ns(m.header.stamp) >= since_ns else None,
            2 * count)
        try:
            self.client.wait_for_messages(got, count, timeout_s)
        finally:
            node.destroy_subscription(sub)
        return np.array([m.position[0] for m in got[:count]])

    def latest_status(self, name: str, timeout_s: float = 10.0) -> dict:
        """Key/values of the next /diagnostics status called ``name``."""
        self.diagnostics.clear()
        found = []
        self.client.spin_until(lambda: found.extend(
            diagnostic_values(st) for msg in self.diagnostics for st in msg.status
            if st.name == name) or bool(found), timeout_s)
        assert found, f'no /diagnostics status {name}'
        return found[-1]

    def settle_client(self, seconds: float = 0.3) -> None:
        self.client.spin_until(lambda: False, seconds)

    def logs(self) -> str:
        return '\n'.join(f'--- {name}\n{self.graph.output(p)[-3000:]}'
                         for name, p in self.procs.items())


@pytest.fixture(scope='module')
def axis(tmp_path_factory):
    with RosGraph(tmp_path_factory.mktemp('sequencer')) as graph:
        yield Axis(graph)


def is_still(y: np.ndarray) -> bool:
    half = len(y) // 2
    return abs(np.mean(y[:half]) - np.mean(y[half:])) < 3e-9 and np.std(y) < 2 * NOISE_STD_M


def assert_still(axis: Axis, count: int = 100) -> float:
    y = axis.recent_positions(count)
    assert is_still(y), y
    return float(np.mean(y))


def wait_still(axis: Axis, count: int = 100, attempts: int = 20) -> None:
    for _ in range(attempts):
        if is_still(axis.recent_positions(count)):
            return
    raise AssertionError('the axis did not come to rest')


def test_step_forward_then_reverse_land_within_5_nm(axis):
    # the in-position rule the replies follow is stated in the log at start
    assert ('in position: within 2.42 nm of the target for 50 ms (3 sigma_enc / sqrt(11)'
            in axis.graph.output(axis.procs['step_sequencer']))
    axis.events.clear()
    for service, sign in (('step_forward', +1), ('step_reverse', -1)):
        before = assert_still(axis)
        count = len(axis.setpoints)
        reply = axis.call(service)
        assert reply.success, reply.message + axis.logs()
        match = REPLY.match(reply.message)
        assert match, reply.message
        assert float(match.group(1)) == sign * 25.0
        axis.settle_client(0.1)
        assert len(axis.setpoints) == count + 1
        target = axis.setpoints[-1].position[0]
        assert abs(target - (before + sign * 25e-9)) < 5e-9
        assert abs(float(match.group(2)) - target * 1e9) <= 0.05 + 1e-9
        [event] = axis.client.wait_for_messages(axis.events, 1)
        axis.events.clear()
        report = parse_step_event(diagnostic_values(event.status[0]))
        assert report.size_m == sign * 25e-9 and report.kind == 'step'
        after = axis.recent_positions(100, since_ns=report.window_end_ns)  # after the step
        assert abs(np.mean(after) - target) < 5e-9, (after, target)
        assert stamp_to_ns(axis.setpoints[-1].header.stamp) % PERIOD_NS == 0


def test_run_of_a_reverse_plan_publishes_four_step_events(axis):
    results = axis.client.set_parameters(SEQ, {'pattern': 'reverse', 'steps': 4})
    assert all(r.successful for r in results), results
    axis.events.clear()
    axis.results.clear()
    reply = axis.call('run')
    assert reply.success and reply.message.startswith('accepted: 4 steps (reverse, 25.0 nm'), \
        reply.message
    axis.client.wait_for_messages(axis.events, 4, timeout_s=40.0)
    axis.client.wait_for_messages(axis.results, 4, timeout_s=10.0)
    reports = []
    for msg in axis.events:
        [status] = msg.status
        assert status.name == 'step_sequencer: step'
        report = parse_step_event(diagnostic_values(status))
        assert stamp_to_ns(msg.header.stamp) == report.command_stamp_ns
        assert status.level == DiagnosticStatus.OK, status.message
        reports.append(report)
    assert [r.size_m for r in reports] == [25e-9, -25e-9, 25e-9, -25e-9]
    # the numeric twin: one record per event, same stamp, the event's numbers by name
    assert len(axis.results) == 4
    for record, report in zip(axis.results, reports):
        assert stamp_to_ns(record.header.stamp) == report.command_stamp_ns
        assert list(record.name) == list(STEP_RESULT_FIELDS)
        assert not record.velocity and not record.effort
        assert np.array_equal(record.position, step_result_values(report), equal_nan=True)
    assert [r.direction for r in reports] == [1, -1, 1, -1]
    assert len({r.plan_id for r in reports}) == 1 and {r.kind for r in reports} == {'run'}
    assert [r.step_id for r in reports] == list(range(reports[0].step_id,
                                                      reports[0].step_id + 4))
    stamps = [r.command_stamp_ns for r in reports]
    assert np.all(np.diff(stamps) == 600 * PERIOD_NS)
    assert [r.window_end_ns for r in reports] == stamps[1:] + [stamps[-1] + 600 * PERIOD_NS]
    for r in reports:
        assert r.controller == 'pid+friction'  # the shipped default, named by its parameters
        assert r.metrics.resolved and r.in_position and not (r.timed_out or r.aborted)
        assert math.isfinite(r.metrics.settling_time_s)
        assert (r.samples, r.missing_samples) == (600, 0)  # every sample of every window
        assert abs(r.metrics.steady_state_error_mean_m) < 5e-9
        assert math.isfinite(r.metrics.t90_s) and r.metrics.t90_s < 0.1
    assert reports[0].target_m - reports[0].size_m == pytest.approx(reports[1].target_m)
    # every set-point reached the controller before its effective tick (a fault in lockstep)
    controller = axis.latest_status(f'{NS}/axis_controller')
    assert controller['late_setpoints'] == '0', controller
    sequencer = axis.latest_status(SEQ)
    assert (sequencer['samples_missing'], sequencer['setpoints_retimed']) == ('0', '0'), \
        sequencer


def test_rejections_move_nothing(axis):
    client = axis.client
    results = client.set_parameters(SEQ, {'pattern': 'staircase', 'steps': 2, 'dwell_s': 20.0})
    assert all(r.successful for r in results), results
    assert_still(axis)
    axis.events.clear()
    reply = axis.call('run')
    assert reply.success, reply.message
    axis.settle_client(0.1)
    count = len(axis.setpoints)
    for service in ('step_forward', 'step_reverse', 'move_to', 'run'):
        reply = axis.call(service)
        assert not reply.success and reply.message.startswith('rejected: busy: plan'), \
            reply.message
    axis.settle_client(0.2)
    assert len(axis.setpoints) == count  # nothing new while the run holds its first step
    reply = axis.call('abort')
    assert reply.success and reply.message.startswith('aborted plan'), reply.message
    assert axis.call('abort').message == 'idle: nothing to abort'
    [event] = axis.client.wait_for_messages(axis.events, 1)
    status = event.status[0]
    assert status.level == DiagnosticStatus.WARN
    assert parse_step_event(diagnostic_values(status)).aborted

    wait_still(axis)  # the step in effect when aborted completes
    held = assert_still(axis)
    count = len(axis.setpoints)
    # outside the travel limits: a move, a plan
    assert client.set_parameters(SEQ, {'target_m': 0.5})[0].successful
    reply = axis.call('move_to')
    assert not reply.success and 'outside the travel limits' in reply.message, reply.message
    assert all(r.successful for r in client.set_parameters(
        SEQ, {'step_size_m': 0.01, 'steps': 20, 'dwell_s': 0.3}))
    reply = axis.call('run')
    assert not reply.success and 'outside the travel limits' in reply.message, reply.message
    # zero and non-finite steps are refused as parameters already, with the core's reason
    for value in ([25e-9, 0.0], [25e-9, math.nan]):
        [result] = client.set_parameters(SEQ, {'custom_steps_m': value})
        assert not result.successful and 'custom_steps_m' in result.reason, result
    [result] = client.set_parameters(SEQ, {'step_size_m': 0.0})
    assert not result.successful
    axis.settle_client(0.2)
    assert len(axis.setpoints) == count
    assert abs(assert_still(axis) - held) < 3e-9
    # the driver's output off: refused with the reason (the unpowered axis relaxes meanwhile)
    assert client.call_service(SetBool, f'{NS}/axis_driver/enable',
                               SetBool.Request(data=False)).success
    for _ in range(5):  # the sequencer learns it from the driver's latched enabled topic
        if axis.latest_status(SEQ)['output_enabled'] == 'False':
            break
    reply = axis.call('step_forward')
    assert not reply.success and 'output is disabled' in reply.message, reply.message
    assert client.call_service(SetBool, f'{NS}/axis_driver/enable',
                               SetBool.Request(data=True)).success
    axis.settle_client(0.2)
    assert len(axis.setpoints) == count
