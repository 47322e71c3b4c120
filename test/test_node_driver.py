"""
The driver: its ROS-free servo loop (lockstep, realtime, watchdog) and the node's services.

The first part drives :class:`ServoLoop` with a simulated backend and hand-made times (fast, no
ROS graph); the second runs the ``driver`` executable and calls its services as
``ros2 service call`` would.
"""

import math
import re

from friction_drive_axis.core.config.driver import watchdog_timeout_s
from friction_drive_axis.core.control.playout import CATCHUP_PERIODS
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.errors import BackendError, BackendStateError, BackendTimeoutError
from friction_drive_axis.hardware.sim_backend import SimBackend
from friction_drive_axis.interface import LOOP_STATUS
from friction_drive_axis.nodes.driver.servo_loop import FIRST_COMMAND_S, REPUBLISH_S, ServoLoop
import node_helpers as nh
import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters
from sensor_msgs.msg import JointState

PERIOD_NS = 500_000


class Harness:
    """A ServoLoop on a SimBackend, recording what it publishes."""

    def __init__(self, lockstep: bool = True, **overrides) -> None:
        if 'driver.watchdog_timeout_s' in overrides:  # the same timeout in both clock modes
            overrides.setdefault('driver.lockstep_watchdog_timeout_s',
                                 overrides['driver.watchdog_timeout_s'])
        self.config = nh.axis_config({'shared.clock_mode': 'lockstep' if lockstep
                                      else 'realtime', **overrides})
        self.backend = SimBackend(self.config.shared, self.config.driver)
        self.backend.open()
        self.states = []
        self.enabled = []
        self.clock_ns = 10_000_000_000
        self.loop = ServoLoop(self.backend, lockstep, lambda: self.clock_ns,
                              lambda t, fb: self.states.append((t, fb)), self.enabled.append)


def test_lockstep_applies_each_command_for_one_period_and_publishes_the_next_state():
    h = Harness()
    plant = FrictionDrivePlant(h.config.driver.plant, h.config.shared)
    h.loop.start(0.0, enable=True)
    assert h.enabled == [True] and h.loop.waiting and not h.loop.timer_needed
    forces = [0.5, -0.25, 1.0, 0.0, 3.0]
    for k, force in enumerate(forces):
        t, fb = h.states[-1]
        assert t == k * PERIOD_NS and fb.tick == k
        assert fb.position_m == plant.output()
        assert h.loop.command(t, force, 0.001 * k, h.loop.token)
        plant.apply(force)
    t, fb = h.states[-1]
    assert (t, fb.position_m, fb.applied_force_n) == (len(forces) * PERIOD_NS, plant.output(),
                                                      plant.applied_force_n)


def test_lockstep_ignores_commands_for_other_stamps_and_cycles_while_waiting():
    h = Harness()
    h.loop.start(0.0, enable=True)
    # answers a state not yet published
    assert not h.loop.command(PERIOD_NS, 1.0, 0.0, h.loop.token)
    h.loop.cycle(0.0)                                     # the wall timer must not tick now
    assert len(h.states) == 1 and h.loop.tick == 0
    assert h.loop.command(0, 1.0, 0.0, h.loop.token)
    assert not h.loop.command(0, 1.0, 0.0, h.loop.token)                # duplicate answer
    assert h.loop.tick == 1 and h.loop.counters['ignored_commands'] == 2


def test_lockstep_free_runs_with_zero_force_while_disabled_and_waits_after_enable():
    h = Harness()
    h.loop.start(0.0, enable=False)
    assert h.enabled == [False] and not h.loop.waiting and h.loop.timer_needed
    assert not h.loop.command(0, 5.0, 0.0, h.loop.token)
    for k in range(3):
        h.loop.cycle(0.0005 * k)
    assert [t for t, _ in h.states] == [0, PERIOD_NS, 2 * PERIOD_NS, 3 * PERIOD_NS]
    assert all(fb.applied_force_n == 0.0 for _, fb in h.states)
    assert h.loop.enable(0.01)
    # enabled published first, then one zero-force tick and the state it waits an answer for
    assert h.enabled == [False, True] and h.loop.waiting
    assert h.states[-1][0] == 4 * PERIOD_NS
    assert not h.loop.enable(0.01)  # already enabled


def test_watchdog_arms_at_enable_and_trips_on_wall_time():
    h = Harness(**{'driver.watchdog_timeout_s': 0.1})
    h.loop.start(99.9999, enable=True)
    # armed at the enable: the first command is due within FIRST_COMMAND_S
    assert h.loop.watchdog_deadline_s == pytest.approx(99.9999 + FIRST_COMMAND_S)
    assert not h.loop.check_watchdog(100.0)
    h.loop.command(0, 1.0, 100.0, h.loop.token)
    # fed with the publish time of the state answered (the next one goes out at 100.0)
    assert h.loop.watchdog_deadline_s == pytest.approx(100.0999)
    h.loop.command(PERIOD_NS, 1.0, 100.0001, h.loop.token)
    assert h.loop.watchdog_deadline_s == pytest.approx(100.1)
    assert not h.loop.check_watchdog(100.09)
    assert h.loop.check_watchdog(100.1006)
    assert h.backend.fault == 'watchdog' and h.enabled == [True, False]
    assert h.loop.watchdog_overrun_s == pytest.approx(0.0006)
    assert h.loop.fault_at_s == 100.1006
    assert not h.loop.waiting and h.loop.timer_needed   # free-runs with zero force now
    h.loop.cycle(100.2)
    assert h.states[-1][1].applied_force_n == 0.0
    with pytest.raises(BackendStateError, match='reset_fault'):
        h.loop.enable(100.3)
    assert h.loop.reset_fault(100.3) == 'watchdog' and not h.backend.enabled
    assert h.loop.enable(100.4)
    assert h.loop.watchdog_deadline_s == pytest.approx(100.4 + FIRST_COMMAND_S)


def test_an_enabled_driver_that_gets_no_command_trips_its_watchdog():
    # issue 13 finding 1: a restarted driver, enabled at start, whose controller drops its
    # states, reported "enabled, OK" forever: the watchdog armed only at a first command
    for lockstep in (True, False):
        h = Harness(lockstep=lockstep, **{'driver.watchdog_timeout_s': 0.1})
        h.loop.start(10.0, enable=True)
        assert not h.loop.check_watchdog(10.0 + FIRST_COMMAND_S - 0.01)
        assert h.loop.check_watchdog(10.0 + FIRST_COMMAND_S + 0.01)
        assert h.backend.fault == 'watchdog' and h.enabled == [True, False]
        # and after a re-enable, too (a realtime driver enabled at start-up, before
        # discovery, may arm at the first command instead)
        h.loop.reset_fault(20.0)
        assert h.loop.enable(20.0)
        assert h.loop.check_watchdog(20.0 + FIRST_COMMAND_S + 0.01)
    h = Harness(lockstep=False)
    h.loop.start(10.0, enable=True, arm=False)     # realtime start-up, before discovery
    assert h.loop.watchdog_deadline_s is None and not h.loop.check_watchdog(100.0)


def test_answers_older_than_the_timeout_do_not_keep_the_output_alive():
    h = Harness(lockstep=False, **{'driver.watchdog_timeout_s': 0.1})
    h.loop.start(0.0, enable=True)
    stamps = []
    for k in range(400):  # 0.2 s of states; the controller answers nothing meanwhile
        h.clock_ns += PERIOD_NS
        h.loop.cycle(k * 5e-4)
        stamps.append(h.states[-1][0])
    # a backlog of answers arrives at once: answers to states older than 0.1 s are stale, and
    # of the younger ones only those the playout can still apply count (the newest few)
    now = 0.2
    accepted = [h.loop.command(t, 0.1, now, h.loop.token) for t in stamps]
    window = h.loop.playout.delay_samples + CATCHUP_PERIODS
    assert not any(accepted[:-window]) and all(accepted[-window:])
    stale, too_late = h.loop.counters['stale_commands'], h.loop.counters['too_late_commands']
    assert stale > 190 and stale + too_late == len(stamps) - window
    assert h.loop.watchdog_deadline_s == pytest.approx(0.1995 + 0.1)


def test_leaving_the_travel_limits_trips_a_fault():
    h = Harness(**{'shared.position_max_m': 1e-6, 'driver.plant.initial_position_m': 0.9e-6})
    h.loop.start(0.0, enable=True)
    k = 0
    while h.backend.enabled and k < 2000:  # push toward +x with 1 N
        h.loop.command(h.loop.pending_ns, 1.0, 1e-4 * k, h.loop.token)
        k += 1
    assert h.backend.fault.startswith('travel limit') and h.enabled == [True, False]
    assert h.states[-1][1].position_m > 1e-6 and h.loop.timer_needed


def run_into_the_limit(lockstep: bool):
    """Push at 10 N through a limit 1 mm away, then let the loop run 2 s; the harness."""
    h = Harness(lockstep=lockstep, **{'shared.position_max_m': 1e-3})
    h.loop.start(0.0, enable=True)
    for k in range(6000):
        now = 1e-4 * k
        if lockstep and h.loop.waiting:
            h.loop.command(h.loop.pending_ns, 10.0, now, h.loop.token)
        else:
            if not lockstep and h.loop.pending_ns is not None:
                h.loop.command(h.loop.pending_ns, 10.0, now, h.loop.token)
            h.clock_ns += PERIOD_NS
            h.loop.cycle(now)
    return h


@pytest.mark.parametrize('lockstep', [True, False])
def test_a_travel_limit_brakes_the_carriage_to_rest_then_disables(lockstep):
    # issue 13 finding 3: the limit zeroed the force and the carriage coasted 0.37 m past it
    h = run_into_the_limit(lockstep)
    assert h.backend.fault.startswith('travel limit') and not h.backend.enabled
    assert h.loop.brake.braked_periods > 10 and h.loop.counters['braking_stops'] == 1
    assert h.loop.brake.start_velocity_m_s > 0.03           # it crossed at speed
    ys = [fb.position_m for _, fb in h.states]
    # braked at 30 N: ~0.35 mm past the limit; at rest from then on (output zero)
    assert max(ys) < 1e-3 + 0.5e-3, max(ys)
    assert abs(h.states[-1][1].velocity_m_s) < 1e-3
    assert all(fb.applied_force_n == 0.0 for _, fb in h.states[-100:])


def test_travel_limits_stay_in_machine_coordinates_after_set_zero():
    # zeroed at 0.9 um: the limit at +1 um (machine) is 0.1 um away, not 1 um
    h = Harness(**{'shared.position_max_m': 1e-6, 'driver.plant.initial_position_m': 0.9e-6})
    h.loop.start(0.0, enable=False)
    h.loop.set_zero()
    h.loop.enable(0.0)
    k = 0
    while h.backend.enabled and k < 2000:  # push toward +x with 1 N
        h.loop.command(h.loop.pending_ns, 1.0, 1e-4 * k, h.loop.token)
        k += 1
    assert h.backend.fault.startswith('travel limit')
    assert 0.1e-6 < h.states[-1][1].position_m < 0.3e-6  # the reading, relative to the zero


def test_enabling_outside_the_travel_limits_is_refused_and_nothing_waits():
    h = Harness(**{'shared.position_max_m': 1e-6, 'driver.plant.initial_position_m': 0.9e-6})
    h.loop.start(0.0, enable=True)
    k = 0
    while h.backend.enabled and k < 2000:  # push past the limit: it trips
        h.loop.command(h.loop.pending_ns, 1.0, 1e-4 * k, h.loop.token)
        k += 1
    assert h.states[-1][1].position_m > 1e-6  # still outside
    h.backend.reset_fault()
    with pytest.raises(BackendStateError, match='tripped on enabling: travel limit'):
        h.loop.enable(0.5)
    assert not h.loop.enabled and not h.loop.waiting and h.enabled[-1] is False


class FlakyBackend(SimBackend):
    """A sim backend whose reads or writes fail on demand, as a CAN bus can."""

    fail_reads = 0
    fail_writes = 0

    def _read(self):
        if self.fail_reads:
            self.fail_reads -= 1
            raise BackendTimeoutError('no feedback frame within 2 ms')
        return super()._read()

    def _write_command(self, force_n):
        if self.fail_writes:
            self.fail_writes -= 1
            raise BackendError('bus error: transmit buffer full')
        return super()._write_command(force_n)


def test_backend_errors_are_counted_and_never_escape_the_loop():
    h = Harness()
    h.backend = FlakyBackend(h.config.shared, h.config.driver)
    h.backend.open()
    h.loop = ServoLoop(h.backend, True, lambda: h.clock_ns,
                       lambda t, fb: h.states.append((t, fb)), h.enabled.append)
    h.loop.start(0.0, enable=True)
    assert h.loop.waiting
    h.backend.fail_reads = 2
    # applied; reading the next state fails
    assert h.loop.command(0, 1.0, 0.001, h.loop.token)
    assert not h.loop.waiting and h.loop.timer_needed  # the wall timer retries the read
    h.loop.cycle(0.0015)                            # fails again: counted, nothing published
    assert h.loop.counters['backend_errors'] == 2 and 'no feedback' in h.loop.last_backend_error
    h.loop.cycle(0.002)                             # the bus is back: a state, then waiting
    assert h.loop.waiting and h.states[-1][1].tick == h.backend.plant.tick
    h.backend.fail_writes = 1
    assert h.loop.command(h.states[-1][0], 1.0, 0.0025, h.loop.token)
    assert h.loop.counters['backend_errors'] == 3 and 'bus error' in h.loop.last_backend_error


def test_republish_repeats_the_waiting_state_with_its_stamp():
    h = Harness()
    h.loop.start(0.0, enable=True)
    assert not h.loop.republish_due(REPUBLISH_S / 2)
    assert h.loop.republish_due(REPUBLISH_S * 1.01)
    h.loop.republish(REPUBLISH_S * 1.01)
    assert [t for t, _ in h.states] == [0, 0] and h.states[0][1] == h.states[1][1]
    assert not h.loop.republish_due(REPUBLISH_S * 1.5)
    # a (restarted) controller answering the re-published state is fresh: no trip
    assert h.loop.command(0, 0.0, REPUBLISH_S * 1.5, h.loop.token) and h.backend.enabled
    assert h.loop.watchdog_deadline_s == pytest.approx(
        REPUBLISH_S * 1.01 + h.backend.watchdog_timeout_s)


def test_realtime_plays_commands_out_with_a_fixed_delay_and_drops_stale_ones_after_enable():
    h = Harness(lockstep=False, **{'shared.command_delay_samples': 2})
    h.loop.start(0.0, enable=False)
    h.loop.cycle(0.0)
    old_stamp = h.states[-1][0]
    assert not h.loop.command(old_stamp, 2.0, 0.0001, h.loop.token)     # disabled: ignored
    h.clock_ns += PERIOD_NS
    assert h.loop.enable(0.001)
    # answers a state from before enable
    assert not h.loop.command(old_stamp, 2.0, 0.0011, h.loop.token)
    assert h.loop.counters['ignored_commands'] == 2
    forces = [1.5, -0.5, 0.75, 0.25]
    applied = []
    for k, force in enumerate(forces + [0.0, 0.0]):
        h.clock_ns += PERIOD_NS
        h.loop.cycle(0.0015 + k * 5e-4)                   # publishes state k, writes a force
        applied.append(h.loop.held_n)
        if k < len(forces):                               # the answer arrives within the period
            assert h.loop.command(h.states[-1][0], force, 0.0017 + k * 5e-4, h.loop.token)
    # the command answering state k acts over period k + 2 (command_delay_samples 2)
    assert applied == [0.0, 0.0] + forces
    assert h.loop.playout.counters['on_time'] == len(forces)
    assert h.loop.counters['late_commands'] == 0
    # a command that answers a state older than the playout keeps nothing alive
    assert not h.loop.command(h.states[0][0], 1.0, 0.01, h.loop.token)
    h.loop.disable(0.011)
    assert h.loop.held_n == 0.0 and h.enabled == [False, True, False]


def test_estop_latches_and_set_zero_is_refused_while_enabled():
    h = Harness(**{'driver.plant.initial_position_m': 1e-3})
    h.loop.start(0.0, enable=True)
    with pytest.raises(BackendStateError, match='disable'):
        h.loop.set_zero()
    h.loop.estop(0.01)
    assert h.backend.fault == 'estop' and not h.loop.enabled
    h.loop.set_zero()                                     # allowed once disabled
    h.loop.cycle(0.02)
    assert h.states[-1][1].position_m == pytest.approx(0.0, abs=20e-9)


# -- the node, over DDS ---------------------------------------------------------------------------
@pytest.mark.ros
def test_driver_services_refuse_cleanly_and_latch_faults(ros_graph):
    config = nh.axis_config({'shared.clock_mode': 'realtime', 'driver.start_enabled': False})
    params = nh.write_config(config, ros_graph.work_dir / 'driver.yaml')
    driver = ros_graph.spawn('driver', params, namespace=nh.NS)
    client = ros_graph.client()
    enabled = nh.subscribe_enabled(client)  # a late joiner: gets the latched state
    node = f'{nh.NS}/axis_driver'

    assert client.spin_until(lambda: enabled and enabled[-1] is False, 20.0)
    reply = nh.trigger(client, f'{node}/set_zero')
    assert reply.success, reply.message                   # disabled: allowed
    reply = nh.set_bool(client, f'{node}/enable', True)
    assert reply.success and client.spin_until(lambda: enabled[-1], 5.0)
    reply = nh.trigger(client, f'{node}/set_zero')
    assert not reply.success and 'disable' in reply.message
    reply = nh.trigger(client, f'{node}/estop')
    assert reply.success and client.spin_until(lambda: not enabled[-1], 5.0)
    reply = nh.set_bool(client, f'{node}/enable', True)
    assert not reply.success and 'fault latched (estop)' in reply.message
    assert not enabled[-1]
    # a fault is logged as an error (a plain disable as info)
    assert client.spin_until(lambda: re.search(r'\[ERROR\].*output disabled \(fault: estop\)',
                                               ros_graph.output(driver)), 5.0), \
        ros_graph.output(driver)[-2000:]
    reply = nh.trigger(client, f'{node}/reset_fault')
    assert reply.success and 'estop' in reply.message
    assert nh.set_bool(client, f'{node}/enable', True).success
    assert client.spin_until(lambda: enabled[-1], 5.0)
    # every parameter reads back in one call, as ros2 param dump and the recorder read them
    # (a read-only array declared empty used to stay uninitialised and fail the whole call)
    names = client.call_service(ListParameters, f'{node}/list_parameters',
                                ListParameters.Request()).result.names
    values = client.call_service(GetParameters, f'{node}/get_parameters',
                                 GetParameters.Request(names=names)).values
    assert len(values) == len(names) > 50
    empty = values[names.index('can.feedback.warning_signals')]
    assert empty.type == ParameterType.PARAMETER_STRING_ARRAY and empty.string_array_value == []
    result = client.set_parameters(node, {'can.feedback.warning_signals': ['FB_FAULT']})[0]
    assert not result.successful
    # parameters: start-up ones are refused with a reason, live ones accepted
    result = client.set_parameters(node, {'plant.carriage_mass_kg': 12.0})[0]
    assert not result.successful and 'fixed at start-up' in result.reason
    result = client.set_parameters(node, {'force_limit_n': 40.0})[0]
    assert not result.successful and 'force_limit_n' in result.reason   # core rule: DAC max
    assert client.set_parameters(node, {'watchdog_timeout_s': 0.5})[0].successful
    # the live force limit travels with the state (issue 13 finding 5), LOOP_STATUS entry
    assert client.set_parameters(node, {'force_limit_n': 12.5})[0].successful
    states = client.subscribe(JointState, f'{nh.NS}/joint_states')
    assert client.spin_until(lambda: len(states) > 10, 10.0)
    assert all(math.isfinite(m.position[0]) and m.name == ['axis', LOOP_STATUS]
               and m.effort[1] == 12.5 for m in states)
    # the sim backend publishes the true state by default, on its private topic
    truth = client.subscribe(JointState, f'{node}/sim/true_state')
    assert client.spin_until(lambda: len(truth) > 10, 10.0)
    assert all(abs(m.position[0] - 0.0) < 1e-6 and m.name == ['axis'] for m in truth)


def test_no_true_state_topic_when_switched_off(ros_graph):
    config = nh.axis_config({'shared.clock_mode': 'realtime', 'driver.start_enabled': False,
                             'driver.publish_true_state': False})
    params = nh.write_config(config, ros_graph.work_dir / 'quiet.yaml')
    ros_graph.spawn('driver', params, namespace=nh.NS)
    client = ros_graph.client()
    states = client.subscribe(JointState, f'{nh.NS}/joint_states')
    assert client.spin_until(lambda: len(states) > 10, 20.0)
    topics = dict(client.node.get_topic_names_and_types())
    assert f'{nh.NS}/joint_states' in topics
    assert f'{nh.NS}/axis_driver/sim/true_state' not in topics


@pytest.mark.parametrize('lockstep', [True, False])
def test_commands_without_the_enable_token_neither_act_nor_feed_the_watchdog(lockstep):
    # issue 13 finding 4: any publisher answering a state's stamp commanded the axis
    h = Harness(lockstep=lockstep, **{'driver.watchdog_timeout_s': 0.1})
    h.loop.start(10.0, enable=True)
    token = h.loop.token
    assert token != 0 and h.states
    stamp = h.loop.pending_ns
    assert not h.loop.command(stamp, 3.0, 10.01, 0.0)           # a rogue: no token
    assert not h.loop.command(stamp, 3.0, 10.01, float(token + 1))
    assert h.loop.counters['foreign_commands'] == 2 and h.loop.counters['commands'] == 0
    assert h.loop.check_watchdog(10.0 + FIRST_COMMAND_S + 0.01)  # never fed: trips
    h.loop.reset_fault(11.5)
    assert h.loop.enable(11.5) and h.loop.token not in (0, token)  # a new token per enable
    if not lockstep:  # a fresh state to answer
        h.clock_ns += PERIOD_NS
        h.loop.cycle(11.505)
    assert h.loop.command(h.loop.pending_ns, 1.0, 11.51, float(h.loop.token))


def test_the_shipped_lockstep_watchdog_does_not_measure_the_host():
    # issue 13 finding 9: 0.1 s of wall time tripped an idle lockstep graph on a loaded host
    lockstep = nh.axis_config({})
    realtime = nh.axis_config({'shared.clock_mode': 'realtime'})
    assert watchdog_timeout_s(lockstep.shared, lockstep.driver) == 2.0
    assert watchdog_timeout_s(realtime.shared, realtime.driver) == 0.1
    backend = SimBackend(lockstep.shared, lockstep.driver)
    assert backend.watchdog_timeout_s == 2.0
