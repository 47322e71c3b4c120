"""
The driver as a managed (lifecycle) node: the ROS-free transitions, then the node over DDS.

The first part drives :class:`DriverLifecycle` over a :class:`ServoLoop` on a simulated
backend with hand-made times; the second starts the ``driver`` executable with
``lifecycle.autostart: false`` and changes its state through ``~/change_state`` and
``~/get_state`` (``lifecycle_msgs``), as ``ros2 lifecycle set`` / ``get`` call them.
"""

import math
import re

from diagnostic_msgs.msg import DiagnosticStatus
from friction_drive_axis.core.config.driver import check_driver
from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.errors import BackendError, ConfigurationError
from friction_drive_axis.hardware.cia402.state_machine import State
from friction_drive_axis.hardware.sim_backend import SimBackend
from friction_drive_axis.nodes.driver.lifecycle import (ACTIVE, DriverLifecycle, FINALIZED,
                                                        INACTIVE, UNCONFIGURED)
from friction_drive_axis.nodes.driver.servo_loop import FIRST_COMMAND_S, ServoLoop
from friction_drive_axis.nodes.messages import stamp_to_ns
from friction_drive_axis.share import config_path
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
import node_helpers as nh
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

DRIVER = f'{nh.NS}/axis_driver'


class Harness:
    """A DriverLifecycle over a ServoLoop on a closed SimBackend, recording what it publishes."""

    def __init__(self, lockstep: bool = True, backend_class=SimBackend) -> None:
        self.config = nh.axis_config({'shared.clock_mode': 'lockstep' if lockstep
                                      else 'realtime'})
        self.backend = backend_class(self.config.shared, self.config.driver)
        self.states = []
        self.enabled = []
        self.loop = ServoLoop(self.backend, lockstep, lambda: 10_000_000_000,
                              lambda t, fb: self.states.append((t, fb)), self.enabled.append)
        self.lifecycle = DriverLifecycle(self.loop, DRIVER)

    def tick(self, now_s: float, n: int = 3):
        """Free-run ``n`` lockstep ticks; return their feedback."""
        start = len(self.states)
        for k in range(n):
            self.loop.cycle(now_s + k * 5e-4)
        return [fb for _, fb in self.states[start:]]


class _NoBus(SimBackend):
    """A backend whose bus is not there."""

    def _open(self) -> None:
        raise BackendError('no such bus: can9')


def test_the_loop_ticks_unread_while_unconfigured_and_each_transition_does_its_part():
    h = Harness()
    life = h.lifecycle
    assert life.state == UNCONFIGURED and not h.backend.is_open
    h.loop.start(0.0, life.enable_at_start)
    unread = h.tick(0.001)
    # a closed backend cannot be read: position and velocity unknown, zero force, time runs
    assert [t for t, _ in h.states] == [0, 500_000, 1_000_000, 1_500_000]
    assert all(math.isnan(fb.position_m) and math.isnan(fb.velocity_m_s)
               and fb.applied_force_n == 0.0 for fb in unread)
    assert h.backend.plant.tick == 0                      # nothing written to the plant
    refusal = life.enable_refusal()
    assert 'unconfigured' in refusal and f'ros2 lifecycle set {DRIVER} configure' in refusal
    assert life.configure().ok and life.state == INACTIVE and h.backend.is_open
    read = h.tick(0.01)
    assert all(math.isfinite(fb.position_m) and fb.applied_force_n == 0.0 for fb in read)
    assert h.backend.plant.tick == 3                      # the plant runs, at zero force
    refusal = life.enable_refusal()
    assert 'inactive' in refusal and f'ros2 lifecycle set {DRIVER} activate' in refusal
    # activate = ~/enable true: a new token, the watchdog armed, the loop waits for commands
    assert life.activate(0.02).ok and life.state == ACTIVE and life.enable_refusal() is None
    assert h.enabled == [False, True] and h.loop.token != 0 and h.loop.waiting
    first_s = max(FIRST_COMMAND_S, h.backend.watchdog_timeout_s)   # lockstep: 2 s
    assert h.loop.watchdog_deadline_s == pytest.approx(0.02 + first_s)
    assert h.loop.command(h.loop.pending_ns, 1.5, 0.021, h.loop.token)
    assert h.states[-1][1].applied_force_n != 0.0
    # deactivate = ~/enable false: output zero, the loop free-runs
    assert life.deactivate(0.03).ok and life.state == INACTIVE
    assert h.enabled[-1] is False and not h.loop.waiting
    assert all(fb.applied_force_n == 0.0 for fb in h.tick(0.04)[1:])
    # cleanup closes: unread again
    assert life.cleanup(0.05).ok and life.state == UNCONFIGURED and not h.backend.is_open
    assert all(math.isnan(fb.position_m) for fb in h.tick(0.06))
    # shutdown from active: output off and the backend closed
    assert life.configure().ok and life.activate(0.07).ok and h.enabled[-1] is True
    assert life.shutdown(0.08).ok and life.state == FINALIZED
    assert h.enabled[-1] is False and not h.backend.is_open
    assert 'finalized' in life.enable_refusal()


def test_activate_is_refused_while_a_fault_is_latched_and_reported_until_a_success():
    h = Harness(lockstep=False)
    life = h.lifecycle
    h.loop.start(0.0, False)
    assert life.configure().ok
    h.loop.estop(0.01)
    outcome = life.activate(0.02)
    assert not outcome.ok and life.state == INACTIVE and not h.backend.enabled
    assert 'fault latched (estop)' in outcome.reason and f'{DRIVER}/reset_fault' in outcome.reason
    assert life.status('error', 'fault latched: estop') == (
        'error', f'fault latched: estop; {outcome.reason}')
    h.loop.reset_fault(0.03)
    assert life.status('ok', 'disabled') == ('error', outcome.reason)   # still the last word
    assert life.activate(0.04).ok and h.backend.enabled and life.failure == ''
    assert life.status('ok', 'enabled') == ('ok', 'enabled')
    assert life.deactivate(0.05).ok
    assert life.status('ok', 'disabled') == ('ok', 'lifecycle inactive: output off')


def test_error_processing_zeroes_the_output_and_closes_the_backend():
    h = Harness(lockstep=False)
    life = h.lifecycle
    h.loop.start(0.0, False)
    assert life.configure().ok and life.activate(0.01).ok and h.backend.enabled
    assert life.error(0.02).ok and life.state == UNCONFIGURED
    assert h.enabled == [False, True, False] and not h.backend.is_open
    h.loop.cycle(0.03)
    assert h.loop.held_n == 0.0 and math.isnan(h.states[-1][1].position_m)


def test_a_backend_that_cannot_open_fails_configure_and_stays_closed():
    h = Harness(backend_class=_NoBus)
    outcome = h.lifecycle.configure()
    assert not outcome.ok and outcome.cause == 'no such bus: can9'
    assert 'configure failed' in outcome.reason and 'no such bus' in outcome.reason
    assert h.lifecycle.state == UNCONFIGURED and not h.backend.is_open
    assert h.lifecycle.status('ok', 'disabled')[0] == 'error'


def test_an_activation_before_the_first_tick_is_left_to_the_tick_as_start_enabled_was():
    for enable in (True, False):
        h = Harness()
        life = h.lifecycle
        assert life.configure().ok and life.activate(0.0, enable_output=enable).ok
        assert life.state == ACTIVE and not h.backend.enabled      # nothing before tick 0
        assert life.enable_at_start is enable
        h.loop.start(1.0, life.enable_at_start)
        assert h.enabled == [enable] and h.loop.waiting is enable
        if enable:
            first_s = max(FIRST_COMMAND_S, h.backend.watchdog_timeout_s)
            assert h.loop.watchdog_deadline_s == pytest.approx(1.0 + first_s)


def test_start_enabled_needs_autostart():
    config = nh.axis_config({'driver.lifecycle.autostart': False})
    check_driver(config.shared, config.driver)
    with pytest.raises(ConfigurationError, match='lifecycle.autostart'):
        nh.axis_config({'driver.start_enabled': True, 'driver.lifecycle.autostart': False})
    assert nh.axis_config({}).driver.lifecycle.autostart       # the default: as before


# -- the node, over DDS ---------------------------------------------------------------------------
class Latest(nh.Recorder):
    """
    A raw reader that keeps up: reliable, keep-last 50, so it holds the newest samples.

    A deep (keep-all) reader of the 2 kHz loop falls behind by minutes on a loaded host (the
    client takes one sample per spin); this one drops the oldest instead, and what it keeps
    stays in order, which is all the checks below need.
    """

    def __init__(self, client, msg_type, topic: str) -> None:
        self.msg_type = msg_type
        self.raw = []
        self.sub = client.node.create_subscription(
            msg_type, topic, lambda data: self.raw.append((0.0, data)), 50, raw=True)


def change_state(client, transition_id: int, node: str = DRIVER) -> bool:
    """Call ``~/change_state`` as ``ros2 lifecycle set`` does; return its success."""
    request = ChangeState.Request(transition=Transition(id=transition_id))
    return client.call_service(ChangeState, f'{node}/change_state', request).success


def get_state(client, node: str = DRIVER, timeout_s: float = 60.0) -> str:
    """Call ``~/get_state`` as ``ros2 lifecycle get`` does; return the state's label."""
    return client.call_service(GetState, f'{node}/get_state', GetState.Request(),
                               timeout_s).current_state.label


def since_first(client, states, start: int, predicate, count: int = 20, timeout_s: float = 60.0,
                log=lambda: ''):
    """
    Wait for ``count`` samples from the first one (at index ``start`` or later) that matches.

    A transition's reply can overtake the samples published before it (and on a loaded machine
    the test's reader lags the 2 kHz stream by seconds), so a test looks for where the stream
    changes instead of counting from the reply.

    :param predicate: of one JointState sample.
    :param log: returns what to show on failure (the processes' output).
    :returns: the samples from that first match on.
    """
    found = {'next': start, 'at': None}

    def enough() -> bool:
        if found['at'] is None:
            for k, msg in enumerate(states.messages(found['next']), found['next']):
                if predicate(msg):
                    found['at'] = k
                    break
            else:
                found['next'] = len(states)
                return False
        return len(states) >= found['at'] + count
    assert client.spin_until(enough, timeout_s), (
        f'{count} samples from a match since {start}: match at {found["at"]}, '
        f'{len(states)} received\n{log()}')
    return states.messages(found['at'])


def error_levels(diagnostics, text: str) -> set:
    """Return the levels of the driver's statuses whose message holds ``text``."""
    return {s.level for _, s in diagnostics.statuses if s.name == DRIVER and text in s.message}


def token(msg: JointState) -> float:
    """Return the enable token a driver state carries (0: output disabled)."""
    return msg.position[1]


@pytest.mark.ros
@pytest.mark.slow
def test_lockstep_driver_goes_through_its_lifecycle_as_ros2_lifecycle_set_drives_it(ros_graph):
    config = nh.axis_config({'shared.clock_mode': 'lockstep',
                             'driver.lifecycle.autostart': False,
                             'driver.start_subscribers': 2})
    params = nh.write_config(config, ros_graph.work_dir / 'managed.yaml')
    client = ros_graph.client()
    diagnostics = nh.Diagnostics(client)
    enabled = nh.subscribe_enabled(client)
    states = Latest(client, JointState, f'{nh.NS}/joint_states')
    clock = Latest(client, Clock, '/clock')   # while unconfigured, and after shutdown
    controller = ros_graph.spawn('controller', params, namespace=nh.NS)
    driver = ros_graph.spawn('driver', params, namespace=nh.NS)

    def log() -> str:
        return ros_graph.output(driver)[-3000:] + ros_graph.output(controller)[-2000:]

    assert get_state(client) == UNCONFIGURED
    # unconfigured: the graph ticks (joint_states and /clock), unread, at zero force
    assert client.spin_until(lambda: len(states) > 200 and len(clock) > 200, 60.0), log()
    unread = states.messages()
    assert all(math.isnan(m.position[0]) and m.effort[0] == 0.0 for m in unread)
    assert stamp_to_ns(unread[-1].header.stamp) > stamp_to_ns(unread[0].header.stamp)
    client.node.destroy_subscription(clock.sub)   # a reader less to keep up with
    reply = nh.set_bool(client, f'{DRIVER}/enable', True)
    assert not reply.success and 'unconfigured' in reply.message
    assert f'ros2 lifecycle set {DRIVER} configure' in reply.message
    # a transition that is not allowed from here is refused (by id as by label: rclpy alone
    # raised on the id and the driver died); the state does not change
    assert not change_state(client, Transition.TRANSITION_ACTIVATE)
    assert not client.call_service(ChangeState, f'{DRIVER}/change_state', ChangeState.Request(
        transition=Transition(label='deactivate'))).success
    assert get_state(client) == UNCONFIGURED and driver.poll() is None
    # configure: inactive, read, still zero force, ~/enable still refused
    mark = len(states)
    assert change_state(client, Transition.TRANSITION_CONFIGURE), log()
    assert get_state(client) == INACTIVE
    read = since_first(client, states, mark, lambda m: math.isfinite(m.position[0]), log=log)
    assert all(math.isfinite(m.position[0]) and m.effort[0] == 0.0 and token(m) == 0.0
               for m in read)
    reply = nh.set_bool(client, f'{DRIVER}/enable', True)
    assert not reply.success and 'inactive' in reply.message and 'activate' in reply.message
    assert enabled[-1] is False
    # a latched fault refuses the activation, with its reason at ERROR and on /diagnostics
    assert nh.trigger(client, f'{DRIVER}/estop').success
    assert not change_state(client, Transition.TRANSITION_ACTIVATE)
    assert get_state(client) == INACTIVE and enabled[-1] is False
    status = diagnostics.wait(DRIVER, lambda v: 'activate failed' in v['_message'], 15.0)
    assert status['lifecycle'] == INACTIVE
    assert error_levels(diagnostics, 'activate failed') == {DiagnosticStatus.ERROR}
    assert re.search(r'\[ERROR\].*activate failed: fault latched \(estop\)',
                     ros_graph.output(driver)), log()
    assert nh.trigger(client, f'{DRIVER}/reset_fault').success
    # activate: the output follows the controller (a step moves the axis)
    assert change_state(client, Transition.TRANSITION_ACTIVATE), log()
    assert get_state(client) == ACTIVE
    since_first(client, states, mark, lambda m: token(m) != 0.0, log=log)  # enabled
    assert True in enabled
    mark = len(states)
    # the controller acts once its answers carry force (it has seen the enable)
    acting = states.find('effort', lambda f: f != 0.0, mark)
    assert client.spin_until(lambda: acting() is not None, 20.0), log()
    last = states.messages(len(states) - 1)[0]
    start_m = last.position[0]
    target = start_m + 1e-6
    # stamped ahead of the sim time this client saw (it lags on a loaded host): the second one
    # is for a lag beyond the first's lead, a no-op after the first
    stamp = stamp_to_ns(last.header.stamp)
    setpoints = [(stamp + 2_000_000_000, target), (stamp + 8_000_000_000, target)]
    nh.publish_setpoints(client, f'{nh.NS}/setpoint', setpoints)
    moved = states.find('position', lambda y: y > start_m + 0.7e-6, len(states))
    assert client.spin_until(lambda: moved() is not None, 60.0), log()
    # deactivate = ~/enable false: output zero from the next period on (token 0: disabled)
    mark = len(states)
    assert change_state(client, Transition.TRANSITION_DEACTIVATE)
    assert get_state(client) == INACTIVE
    off = since_first(client, states, mark, lambda m: token(m) == 0.0, log=log)
    assert all(m.effort[0] == 0.0 and token(m) == 0.0 and math.isfinite(m.position[0])
               for m in off)
    # cleanup: unconfigured, unread again
    mark = len(states)
    assert change_state(client, Transition.TRANSITION_CLEANUP)
    assert get_state(client) == UNCONFIGURED
    closed = since_first(client, states, mark, lambda m: math.isnan(m.position[0]), log=log)
    assert all(math.isnan(m.position[0]) and m.effort[0] == 0.0 for m in closed)
    # shutdown from active: output zero, finalized, the clock goes on
    mark = len(states)
    assert change_state(client, Transition.TRANSITION_CONFIGURE)
    assert change_state(client, Transition.TRANSITION_ACTIVATE)
    on = since_first(client, states, mark, lambda m: token(m) != 0.0, count=1, log=log)
    mark = len(states) - len(on) + 1   # the sample after the first enabled one
    assert change_state(client, Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert get_state(client) == FINALIZED
    off = since_first(client, states, mark, lambda m: token(m) == 0.0 and math.isnan(
        m.position[0]), log=log)
    assert all(m.effort[0] == 0.0 and math.isnan(m.position[0]) for m in off)
    assert client.spin_until(lambda: enabled[-1] is False, 10.0)
    clock = Latest(client, Clock, '/clock')
    assert client.spin_until(lambda: len(clock) > 20, 30.0)
    assert driver.poll() is None and controller.poll() is None


@pytest.mark.ros
def test_realtime_driver_ticks_unconfigured_and_autostart_reaches_active(ros_graph):
    config = nh.axis_config({'shared.clock_mode': 'realtime',
                             'driver.lifecycle.autostart': False,
                             'driver.watchdog_timeout_s': 0.1})
    params = nh.write_config(config, ros_graph.work_dir / 'managed_rt.yaml')
    client = ros_graph.client()
    diagnostics = nh.Diagnostics(client)
    enabled = nh.subscribe_enabled(client)
    states = Latest(client, JointState, f'{nh.NS}/joint_states')
    driver = ros_graph.spawn('driver', params, namespace=nh.NS)

    def log() -> str:
        return ros_graph.output(driver)[-3000:]

    # the shipped default in another namespace: configured and active at start
    other = nh.write_config(nh.axis_config({'shared.clock_mode': 'realtime'}),
                            ros_graph.work_dir / 'default_rt.yaml')
    ros_graph.spawn('driver', other, namespace='/other')
    assert get_state(client, '/other/axis_driver') == ACTIVE

    # unconfigured: the servo thread runs, output zero, nothing read
    assert client.spin_until(lambda: len(states) > 200, 30.0), ros_graph.output(driver)[-2000:]
    assert get_state(client) == UNCONFIGURED
    assert all(math.isnan(m.position[0]) and m.effort[0] == 0.0 for m in states.messages())
    mark = len(states)
    assert change_state(client, Transition.TRANSITION_CONFIGURE)
    read = since_first(client, states, mark, lambda m: math.isfinite(m.position[0]), log=log)
    assert all(math.isfinite(m.position[0]) for m in read)
    # active without a controller: the watchdog trips and latches; the state stays active
    assert change_state(client, Transition.TRANSITION_ACTIVATE)
    status = diagnostics.wait(DRIVER, lambda v: v['fault'] == 'watchdog', 20.0)
    assert client.spin_until(lambda: enabled[-1] is False, 10.0)
    assert status['lifecycle'] == ACTIVE and get_state(client) == ACTIVE
    mark = len(states)
    assert change_state(client, Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert get_state(client) == FINALIZED
    closed = since_first(client, states, mark, lambda m: math.isnan(m.position[0]), log=log)
    assert all(math.isnan(m.position[0]) and m.effort[0] == 0.0 for m in closed)
    assert driver.poll() is None


@pytest.mark.ros
@pytest.mark.slow
def test_canopen_configure_is_the_sdo_set_up_and_activate_operation_enabled(ros_graph):
    config = with_overrides(load_params_file(config_path('axis_canopen_sim.yaml')), {
        **nh.NORMAL_PRIORITY, 'shared.clock_mode': 'lockstep',
        'driver.lifecycle.autostart': False, 'controller.stale_timeout_s': 2.0,
        'driver.sim.fault': 'sdo_abort 0x1A00:3 0x06040041'})
    params = nh.write_config(config, ros_graph.work_dir / 'managed_canopen.yaml')
    client = ros_graph.client()
    diagnostics = nh.Diagnostics(client)
    enabled = nh.subscribe_enabled(client)
    controller = ros_graph.spawn('controller', params, namespace=nh.NS)
    driver = ros_graph.spawn('driver', params, namespace=nh.NS)
    assert get_state(client) == UNCONFIGURED
    diagnostics.wait(DRIVER, lambda v: v['started'] == 'True', 60.0)   # ticking, unread
    # the SDO set-up fails: FAILURE, still unconfigured, the reason at ERROR and on /diagnostics
    assert not change_state(client, Transition.TRANSITION_CONFIGURE)
    assert get_state(client) == UNCONFIGURED
    status = diagnostics.wait(DRIVER, lambda v: 'configure failed' in v['_message'], 20.0)
    assert 'drive refused PDO mapping: SDO abort' in status['_message']
    assert status['backend.open'] == 'False' and status['lifecycle'] == UNCONFIGURED
    assert error_levels(diagnostics, 'configure failed') == {DiagnosticStatus.ERROR}
    assert re.search(r'\[ERROR\].*configure failed: the canopen backend did not open: drive '
                     r'refused PDO mapping', ros_graph.output(driver))
    # healed, configure runs the set-up to NMT operational, the drive switched on
    assert client.set_parameters(DRIVER, {'sim.fault': ''})[0].successful
    assert change_state(client, Transition.TRANSITION_CONFIGURE), ros_graph.output(driver)[-2000:]
    diagnostics.wait(DRIVER, lambda v: v['lifecycle'] == INACTIVE
                     and v['backend.canopen_state'] == State.SWITCHED_ON.value
                     and v['backend.canopen_nmt'] == 'OPERATIONAL', 20.0)   # (its heartbeat)
    # a drive that refuses operation enabled fails the activation, the fault latched
    assert client.set_parameters(DRIVER, {'sim.fault': 'refuse_enable'})[0].successful
    assert not change_state(client, Transition.TRANSITION_ACTIVATE)
    assert get_state(client) == INACTIVE and True not in enabled
    status = diagnostics.wait(DRIVER, lambda v: 'activate failed' in v['_message'], 20.0)
    assert status['fault'].startswith('enable refused')
    # healed and reset: activate reaches operation enabled; deactivate leaves it
    assert client.set_parameters(DRIVER, {'sim.fault': ''})[0].successful
    assert nh.trigger(client, f'{DRIVER}/reset_fault').success
    assert change_state(client, Transition.TRANSITION_ACTIVATE), ros_graph.output(driver)[-2000:]
    assert client.spin_until(lambda: True in enabled, 10.0)
    diagnostics.wait(DRIVER, lambda v: v['lifecycle'] == ACTIVE and v['backend.canopen_state']
                     == State.OPERATION_ENABLED.value, 20.0)
    assert change_state(client, Transition.TRANSITION_DEACTIVATE)
    diagnostics.wait(DRIVER, lambda v: v['lifecycle'] == INACTIVE and v['backend.canopen_state']
                     == State.SWITCHED_ON.value, 20.0)
    assert change_state(client, Transition.TRANSITION_CLEANUP)
    diagnostics.wait(DRIVER, lambda v: v['backend.open'] == 'False', 20.0)
    assert driver.poll() is None and controller.poll() is None
