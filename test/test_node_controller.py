"""
The controller: its ROS-free sample handling, then live changes through the node over DDS.

The ROS test runs a lockstep loop (exact, so every effect can be located to its tick) and, in
one run: a gain inside its descriptor range but rejected by the core's cross-field rule (the
run stays equal to the unchanged simulation: the old setting still acts), an accepted change,
``~/set_imc`` and ``~/reset``. Each accepted change must be applied at a sample boundary: the
whole run equals an offline loop with the same changes applied before one tick each.
"""

import math
from typing import Optional

from friction_drive_axis.core.config.controller import CONTROLLER_MODES
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
from friction_drive_axis.interface import CONTROLLER_STATE_FIELDS
from friction_drive_axis.nodes.controller.control_loop import ControlLoop
import node_helpers as nh
import numpy as np
import pytest
from sensor_msgs.msg import JointState

PERIOD_NS = 500_000
TARGET = CONTROLLER_STATE_FIELDS.index('target_m')
OUTPUT = CONTROLLER_STATE_FIELDS.index('output_n')


class Harness:
    """A ControlLoop answering into a list, optionally closing the loop over a plant."""

    def __init__(self, **overrides) -> None:
        self.config = nh.axis_config(overrides)
        self.answers = []
        self.loop = ControlLoop(self.config.shared, self.config.controller,
                                lambda t, u, v: self.answers.append((t, u, v)))
        self.plant = FrictionDrivePlant(self.config.driver.plant, self.config.shared)
        self.k = 0

    def tick(self, now_s: float = 0.0, y_offset: float = 0.0,
             limit_n: Optional[float] = None, report_limit: bool = True) -> float:
        """Send the plant's sample k, apply the answer (clamped to ``limit_n``), return it."""
        n = len(self.answers)
        reported = {'force_limit_n': limit_n} if report_limit and limit_n is not None else {}
        self.loop.on_sample(self.k * PERIOD_NS, self.plant.output() + y_offset, now_s,
                            None, **reported)
        assert len(self.answers) == n + 1
        force = self.answers[-1][1]
        if limit_n is not None:  # the driver's clamp
            force = max(-limit_n, min(limit_n, force))
        self.plant.apply(force)
        self.k += 1
        return force


def test_lockstep_loop_equals_simulate_exactly():
    h = Harness(**{'driver.plant.seed': 3})
    plan = make_plan(step_sizes('updown', 25e-9, 1), 0.1, start_s=0.02)
    for step in plan.steps:
        h.loop.on_setpoint(step.time_ns, step.target_m)
    h.loop.on_enabled(True)
    sim = simulate(h.config, plan)
    forces = [h.tick() for _ in range(sim.ticks)]
    assert np.array_equal(forces, sim.command_n)
    assert nh.first_difference(nh.reference_run(h.config, plan)['command_n'],
                               sim.command_n) is None


def test_samples_wait_for_the_driver_state_and_duplicates_are_answered_again():
    h = Harness()
    h.loop.on_sample(0, 1e-9, 0.0)
    assert h.answers == [] and h.loop.counters['deferred'] == 1
    h.loop.on_enabled(True)
    assert [a[0] for a in h.answers] == [0]
    state = (h.loop.ctrl.pid.integral, h.loop.ctrl.imc.a_meas)
    h.loop.on_sample(0, 5e-9, 0.1)                  # a re-published state: same answer
    assert h.answers[1] == h.answers[0]
    assert (h.loop.ctrl.pid.integral, h.loop.ctrl.imc.a_meas) == state
    h.loop.on_sample(PERIOD_NS, 2e-9, 0.2)
    h.loop.on_sample(0, 2e-9, 0.3)                  # older than the last: a new time base
    assert len(h.answers) == 4 and h.loop.counters['timebase_resets'] == 1


def test_a_restarted_driver_is_picked_up_bumplessly():
    # issue 13 finding 1: a restarted driver counts from 0 again; the controller dropped all
    # its states as out of order and the enabled axis froze without commands
    h = Harness()
    h.loop.on_enabled(True)
    h.loop.on_setpoint(20 * PERIOD_NS, 1e-6)
    h.loop.on_setpoint(10**9, 2e-6)                  # still queued at the restart
    for _ in range(400):
        h.tick()
    assert h.loop.ctrl.target_m == 1e-6
    h.plant.apply(0.0)                               # the restart: time passes, axis moves
    h.k = 0                                          # the new driver's tick 0
    y = h.plant.output()
    forces = [h.tick(y_offset=0.3e-6) for _ in range(2000)]
    assert h.loop.counters['timebase_resets'] == 1 and len(h.answers) == 2400
    assert h.loop.ctrl.target_m == pytest.approx(y + 0.3e-6, abs=20e-9)  # measured position
    assert max(abs(f) for f in forces) < 2.0         # bumpless: no pull back to 1 um
    assert h.loop.schedule.pending == 0              # the old driver's queue is gone


def test_disabled_driver_gets_zero_and_enable_starts_at_the_measured_position():
    h = Harness(**{'driver.plant.initial_position_m': 2e-6})
    h.loop.on_setpoint(0, 0.0)                      # would pull the axis 2 um
    h.loop.on_enabled(False)
    forces = [h.tick() for _ in range(20)]
    assert forces == [0.0] * 20
    assert h.answers[-1][2][TARGET] == pytest.approx(2e-6, abs=20e-9)  # follows the axis
    h.loop.on_enabled(True)
    forces = [h.tick() for _ in range(200)]
    assert max(abs(f) for f in forces) < 2.0       # no 2 um step: bumpless start
    assert h.loop.ctrl.target_m == pytest.approx(2e-6, abs=20e-9)
    assert h.loop.counters['enable_resets'] == 1


def test_late_setpoint_is_refused_with_a_reason_and_not_latched():
    # issue 13 finding 6: a past stamp was applied at once and latched a 'late' fault forever
    for mode in ('lockstep', 'realtime'):
        h = Harness(**{'shared.clock_mode': mode})
        h.loop.on_enabled(True)
        h.tick()
        h.tick()
        assert h.loop.on_setpoint(2 * PERIOD_NS, 1e-8) is None  # on time: the next tick
        h.tick()
        assert h.loop.ctrl.target_m == 1e-8
        reason = h.loop.on_setpoint(PERIOD_NS, 2e-8)           # already computed: refused
        assert 'in the past' in reason and h.loop.counters['late_setpoints'] == 1
        h.tick()
        assert h.loop.ctrl.target_m == 1e-8                    # never applied
        assert 'refused' in h.loop.refusals_to_report()
        assert h.loop.refusals_to_report() is None             # reported once, not latched
        assert h.loop.on_setpoint(h.k * PERIOD_NS, 3e-8) is None
        h.tick()
        assert h.loop.ctrl.target_m == 3e-8 and h.loop.refusals_to_report() is None


def test_a_future_setpoint_does_not_survive_estop_reset_and_enable():
    # issue 13 finding 6: a set-point stamped 8 s ahead fired 8 s after a re-enable
    h = Harness()
    h.loop.on_enabled(True)
    for _ in range(10):
        h.tick()
    ahead = h.k * PERIOD_NS + 8 * 10**9
    assert h.loop.on_setpoint(ahead, 2e-6) is None
    assert h.loop.schedule.pending == 1
    h.loop.on_enabled(False)                                    # estop (or a fault)
    assert h.loop.schedule.pending == 0 and h.loop.counters['scope_dropped'] == 1
    assert 'disabled' in h.loop.on_setpoint(ahead, 2e-6)        # sent while disabled: refused
    for _ in range(10):
        h.tick()
    h.loop.on_enabled(True)                                     # reset_fault + enable
    while h.k * PERIOD_NS <= ahead + PERIOD_NS:
        h.tick()
    assert h.loop.ctrl.target_m == pytest.approx(0.0, abs=20e-9)  # no 2 um jump 8 s later


def test_targets_are_checked_in_machine_coordinates():
    # issue 13 finding 3: the driver trips in machine coordinates (encoder + zero offset), the
    # controller checked targets against the same numbers in encoder coordinates
    h = Harness()
    h.loop.on_enabled(True)
    h.tick()
    h.loop.zero_offset_m = 0.05                      # ~/set_zero at 50 mm
    reason = h.loop.on_setpoint(h.k * PERIOD_NS, 0.06)
    assert reason is not None and 'outside the travel limits' in reason
    assert h.loop.on_setpoint(h.k * PERIOD_NS, -0.14) is None  # machine -0.09 m: inside


def test_setpoints_beyond_the_horizon_are_refused():
    h = Harness(**{'controller.setpoint_horizon_s': 1.0})
    h.loop.on_enabled(True)
    h.tick()
    assert h.loop.on_setpoint(10**9, 1e-8) is None              # 1 s ahead: inside
    assert 'horizon' in h.loop.on_setpoint(10**9 + 2 * PERIOD_NS, 1e-8)
    assert h.loop.counters['far_setpoints'] == 1 and h.loop.schedule.pending == 1


def overshoot_after_a_zero_force_limit(report_limit: bool) -> float:
    """Hold the force limit at 0 for 2 s with a 1 um target pending, restore it; overshoot."""
    h = Harness()
    h.loop.on_enabled(True)
    for _ in range(100):
        h.tick(limit_n=30.0, report_limit=report_limit)
    h.loop.on_setpoint(h.k * PERIOD_NS, 1e-6)
    for _ in range(4000):                            # the driver's force_limit_n: 0
        h.tick(limit_n=0.0, report_limit=report_limit)
    ys = []
    for _ in range(4000):                            # back to 30 N
        h.tick(limit_n=30.0, report_limit=report_limit)
        ys.append(h.plant.output())
    return max(ys) - 1e-6


def test_the_clamp_follows_the_drivers_live_force_limit():
    # issue 13 finding 5: the integrator wound up against a clamp it could not see and kicked
    # the axis when the limit came back (7.1 um after 20 s at 0 N)
    reference = Harness()
    reference.loop.on_enabled(True)
    reference.loop.on_setpoint(0, 1e-6)
    ys = []
    for _ in range(4000):
        reference.tick(limit_n=30.0)
        ys.append(reference.plant.output())
    plain_step = max(ys) - 1e-6                      # the same step, never clamped
    overshoot = overshoot_after_a_zero_force_limit(report_limit=True)
    # (the old controller, blind to the limit: 31 um here)
    assert overshoot < max(2 * plain_step, 0.1e-6), (overshoot, plain_step)


def test_a_restarted_controller_ignores_setpoint_history():
    h = Harness(**{'driver.plant.initial_position_m': 1e-6})
    h.loop.on_setpoint(PERIOD_NS, 0.0)            # history: before the first sample (t = 2T)
    h.loop.on_setpoint(5 * PERIOD_NS, 1.05e-6)    # still ahead: kept
    h.loop.on_enabled(True)
    h.k = 2
    h.tick()
    assert h.loop.ctrl.target_m == pytest.approx(1e-6, abs=20e-9)  # the measured position
    h.loop.on_setpoint(0, 0.0)                    # more history, arriving after the start
    for _ in range(4):
        h.tick()
    assert h.loop.ctrl.target_m == 1.05e-6
    assert h.loop.counters['history_dropped'] == 2 and h.loop.counters['late_setpoints'] == 0


def test_stale_feedback_freezes_and_resumes_without_a_jump():
    h = Harness(**{'shared.clock_mode': 'realtime', 'controller.stale_timeout_s': 0.05})
    h.loop.on_enabled(True)
    h.loop.on_setpoint(0, 0.0)
    for k in range(400):
        h.tick(now_s=k * 5e-4)
    assert not h.loop.check_stale(0.2 + 0.04)
    assert h.loop.check_stale(0.2 + 0.06)
    # the axis moved 1 um meanwhile (e.g. pushed): resume at the measured position
    force = h.tick(now_s=0.5, y_offset=1e-6)
    assert abs(force) < 1.0 and not h.loop.stale
    assert h.loop.ctrl.target_m == pytest.approx(h.plant.output() + 1e-6, abs=20e-9)
    assert h.loop.counters['stale_resets'] == 1
    # lockstep: the next stamp after a wall-time gap means sim time did not run: no reset
    h = Harness()
    h.loop.on_enabled(True)
    for _ in range(10):
        h.tick()
    assert h.loop.check_stale(10.0)
    h.tick(now_s=10.0)
    assert h.loop.counters['stale_resets'] == 0


def test_changes_wait_for_the_next_sample_boundary():
    h = Harness(**{f'controller.{k}': v for k, v in CONTROLLER_MODES['pid+imc'].items()})
    h.loop.on_enabled(True)
    h.tick()
    new = h.config.controller.replace(pid=h.config.controller.pid.replace(kp_n_per_m=1e5))
    h.loop.reconfigure(new)
    h.loop.set_imc(False)
    h.loop.request_reset()
    assert h.loop.ctrl.config.pid.kp_n_per_m == 2.36e5 and h.loop.ctrl.imc.enabled
    h.tick()
    assert h.loop.ctrl.config.pid.kp_n_per_m == 1e5 and not h.loop.ctrl.imc.enabled
    assert h.loop.counters['resets'] == 1


# -- the node, over DDS ---------------------------------------------------------------------------
@pytest.mark.ros
@pytest.mark.slow
def test_rejected_gain_keeps_the_old_one_and_live_changes_land_on_a_tick(ros_graph):
    config = nh.axis_config({
        **{f'controller.{k}': v for k, v in CONTROLLER_MODES['pid+imc'].items()},
        'shared.clock_mode': 'lockstep', 'driver.start_enabled': True,
        'driver.watchdog_timeout_s': 5.0, 'driver.plant.seed': 11})
    plan = make_plan(step_sizes('reverse', 25e-9, 4), 0.5, start_s=0.1)
    ticks = plan.end_ns // PERIOD_NS
    params = nh.write_config(config, ros_graph.work_dir / 'controller.yaml')
    client = ros_graph.client()
    diagnostics = nh.Diagnostics(client)
    nh.publish_plan(client, f'{nh.NS}/setpoint', plan)
    ros_graph.spawn('controller', params, namespace=nh.NS)
    node = f'{nh.NS}/axis_controller'
    diagnostics.wait(node, lambda v: v['setpoints_pending'] == str(len(plan.steps)), 30.0)
    commands = nh.Recorder(client, JointState, f'{nh.NS}/joint_command')
    records = nh.Recorder(client, JointState, f'{nh.NS}/controller_state')
    assert client.spin_until(lambda: commands.sub.get_publisher_count() > 0
                             and records.sub.get_publisher_count() > 0, 30.0)
    ros_graph.spawn('driver', params, namespace=nh.NS)

    def after(samples: int) -> None:
        target = len(commands) + samples
        assert client.spin_until(lambda: len(commands) >= target, 30.0)

    after(600)
    # 1. in the descriptor range (0.1 .. 1e5 Hz) but against the core's rule (< rate_hz / 4)
    rejected_at = len(commands)
    result = client.set_parameters(node, {'imc.cutoff_hz': 600.0})[0]
    assert not result.successful
    assert 'imc.cutoff_hz' in result.reason and 'rate_hz / 4 = 500.0' in result.reason
    assert client.get_parameters(node, ['imc.cutoff_hz'])['imc.cutoff_hz'] == 300.0
    # in the descriptor range but an unstable loop (issue 13 finding 2: a +-1.4 um oscillation)
    result = client.set_parameters(node, {'pid.kd_n_s_per_m': 27200.0})[0]
    assert not result.successful and 'unstable' in result.reason, result.reason
    # a quiet mode's parameter against the core's rule: the stiffness integrator's pole
    result = client.set_parameters(node, {'friction.integral_gain_n_per_m_s': 3e9})[0]
    assert not result.successful and 'friction.integral_gain_n_per_m_s' in result.reason
    after(400)
    # 2. an accepted change of the same parameter; 3. ~/set_imc; 4. ~/reset
    assert client.set_parameters(node, {'imc.cutoff_hz': 200.0})[0].successful
    after(600)
    reply = nh.set_bool(client, f'{node}/set_imc', False)
    assert reply.success, reply.message
    assert client.get_parameters(node, ['imc.enabled'])['imc.enabled'] is False
    after(600)
    reply = nh.trigger(client, f'{node}/reset')
    assert reply.success, reply.message
    last_ns = (ticks - 1) * PERIOD_NS
    assert client.spin_until(lambda: all((rec.last_stamp_ns() or -1) >= last_ns
                                         for rec in (commands, records)), 60.0)

    period_ns = config.shared.period_ns
    command = nh.tick_arrays(commands.messages(), period_ns, ticks, 'effort')
    cut200 = config.controller.replace(imc=config.controller.imc.replace(cutoff_hz=200.0))
    no_imc = cut200.replace(imc=cut200.imc.replace(enabled=False))
    changes = [lambda c, s, y: c.reconfigure(cut200),
               lambda c, s, y: c.reconfigure(no_imc),
               lambda c, s, y: (c.reset(y, c.held_force_n()), s.clear())]
    events = []
    for change in changes:  # locate each change: the first tick the run departs from the model
        ref = nh.reference_run(config, plan, events)['command_n']
        tick = nh.first_difference(command, ref)
        assert tick is not None, f'change {len(events) + 1} had no effect'
        events.append((tick, change))
    ticks_at = [t for t, _ in events]
    # the rejected value never acted: the run follows the unchanged model well past it
    assert ticks_at[0] > rejected_at + 300
    assert ticks_at == sorted(ticks_at)
    final = nh.reference_run(config, plan, events)
    assert nh.first_difference(command, final['command_n']) is None
    # ~/reset was bumpless: no output step beyond the noise-driven sample-to-sample change
    k = ticks_at[2]
    indexed = nh.by_stamp(records.messages())
    table = np.array([indexed[t * period_ns].position for t in range(ticks)])
    assert abs(command[k] - command[k - 1]) < 1.0
    assert math.isclose(table[k, TARGET], final['y_m'][k], abs_tol=1e-15)
    assert np.ptp(final['y_m'][k:k + 200]) < 30e-9


@pytest.mark.ros
@pytest.mark.slow
def test_excite_is_refused_while_a_step_runs_then_recorded_in_controller_state(ros_graph):
    config = nh.axis_config({
        'shared.clock_mode': 'lockstep', 'driver.start_enabled': True,
        'driver.watchdog_timeout_s': 5.0, 'controller.excitation.duration_s': 0.5})
    plan = make_plan(step_sizes('reverse', 25e-9, 2), 0.3, start_s=0.1)
    run = nh.start_lockstep_run(ros_graph, config, plan, 'excite.yaml', ('controller_state',))
    client, records = run.client, run.recorders['controller_state']
    node = f'{nh.NS}/axis_controller'
    assert client.spin_until(lambda: len(records) > 0, 60.0)
    reply = nh.set_bool(client, f'{node}/excite', True)  # the plan's steps are still to come
    assert not reply.success
    assert 'refused: the reference is moving' in reply.message, reply.message
    last_step_ns = plan.steps[-1].time_ns
    quiet_ns = round(config.controller.excitation.quiet_s * 1e9)
    assert client.spin_until(
        lambda: (records.last_stamp_ns() or 0) > last_step_ns + quiet_ns + 50_000_000, 60.0)
    reply = nh.set_bool(client, f'{node}/excite', True)
    assert reply.success, reply.message
    assert 'multisine' in reply.message
    exc = CONTROLLER_STATE_FIELDS.index('excitation_n')
    cursor = {'at': len(records), 'found': False}

    def excited() -> bool:  # every record since the reply: it may have played out already
        new = records.messages(cursor['at'])
        cursor['at'] += len(new)
        cursor['found'] = cursor['found'] or any(m.position[exc] != 0.0 for m in new)
        return cursor['found']
    assert client.spin_until(excited, 60.0), (
        f'no excitation recorded; controller: {run.diagnostics.latest(node)}\n'
        + ros_graph.output(run.controller)[-2000:] + ros_graph.output(run.driver)[-2000:])
