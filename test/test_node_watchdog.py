"""
SIGKILL of the controller (realtime and lockstep): fault, zero output, recovery without a jump.

The driver's wall-clock watchdog zeroes the output and latches a fault; ``~/reset_fault`` +
``~/enable`` + a controller restart recover without a position jump.

The safety outcomes are asserted; the timing figures below are printed (``-s``), not gated
on: on a loaded host they measure the host, not the watchdog (issue 13 finding 9):

* the driver measures its own reaction on its monotonic clock: ``watchdog_overrun_s`` = trip
  time - (last answered state's publish time + watchdog_timeout_s). The check runs every servo
  period near the deadline, so on an idle host the overrun is below one period (the exact
  bound is proven with controlled times in test_node_driver.py). Here the tolerance adds
  :data:`STALL_S`: on this shared 2-core VM, with other suites running, a process is sometimes
  not scheduled for 0.3-0.8 s (seen in the driver's own period maxima), and a stalled driver
  trips late by that much;
* the driver also reports the monotonic time of the trip (``fault_monotonic_s``):
  CLOCK_MONOTONIC is one clock for every process of the host, so kill -> trip is measured
  without the test's own lag, with the same tolerance; in realtime the stamp of the first
  zero-force state (the driver's system clock) is checked too;
* the test's own view (``enabled: false`` arriving) includes its executor working through a
  2 kHz backlog on a loaded host: printed only, and every wait is :data:`node_helpers.WAIT_S`.

Realtime runs with the shipped ``realtime.*`` options (SCHED_FIFO servo processes), as a user
runs a realtime graph: at normal priority beside busy processes the driver or the controller
is at times not scheduled for 0.4-3 s, which the wall-clock watchdog rightly takes for a lost
controller (a trip before the kill, or a trip seconds late), and a test of that measures the
host (issue 13 finding 9).
"""

import time

from friction_drive_axis.core.config.controller import CONTROLLER_MODES
import node_helpers as nh
import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: larger than the default 0.1 s: on this shared VM a process is sometimes descheduled for more
#: than 0.1 s while other suites run, which would (correctly) trip the watchdog before the kill
WATCHDOG_S = 0.4
STALL_S = 1.0


def _positions(recorder: nh.Recorder, start: int = 0, stop=None):
    return (recorder.column('position', start, stop)[1],
            recorder.column('effort', start, stop)[1])


@pytest.mark.parametrize('mode', ['realtime', 'lockstep'])
def test_controller_sigkill_faults_the_axis_and_it_recovers_without_a_jump(ros_graph, mode):
    config = nh.axis_config({'shared.clock_mode': mode, 'driver.start_enabled': True,
                             'driver.watchdog_timeout_s': WATCHDOG_S,
                             'driver.lockstep_watchdog_timeout_s': WATCHDOG_S,
                             'driver.plant.initial_position_m': 1e-6,
                             # realtime on this host (not real-time): 25-60 % of the commands
                             # act 2 or more samples late, which leaves PID + IMC 10-30 nm RMS
                             # (README, defaults per mode); PID alone holds to ~4 nm. This
                             # test is about the watchdog, so realtime runs the PID alone.
                             # (and the default pid+friction: issue 18, its realtime is open)
                             **{f'controller.{k}': v for k, v in CONTROLLER_MODES[
                                 'pid+imc' if mode == 'lockstep' else 'pid'].items()}},
                            shipped_realtime=True)
    period_s = config.shared.dt_s
    noise_m = config.shared.encoder.effective[0]
    loop = nh.start_loop(ros_graph, config, mode)
    params, client, diagnostics = loop.params, loop.client, loop.diagnostics
    enabled, states, controller = loop.enabled, loop.states, loop.controller
    driver = loop.driver
    driver_name = f'{nh.NS}/axis_driver'
    # the controller too must be controlling (its own discovery of joint_states can lag this
    # client's by seconds): a set-point stamped before its first sample would be history
    diagnostics.wait(f'{nh.NS}/axis_controller', lambda v: v['driver_enabled'] == 'True'
                     and int(v['samples']) > 1000, nh.WAIT_S)
    # a step of +100 nm first: the restarted controller will be handed this set-point again
    # (transient-local history) and must not pull the axis back to it
    target = 1.1e-6
    # (a set-point stamped before the controller's last sample is refused as in the past: on a
    # loaded host this process's clock reading and publish reach the controller seconds late
    # in realtime - 100 ms was refused -, and in lockstep it reads the 2 kHz states that late)
    lead_ns = 2_000_000_000 if mode == 'realtime' else 4_000_000_000
    now_ns = (client.node.get_clock().now().nanoseconds if mode == 'realtime'
              else int(states.column('position', len(states) - 1)[0][-1]))
    controller_name = f'{nh.NS}/axis_controller'
    if mode == 'realtime':  # what the OS granted (a refusal runs on at normal priority)
        for name in (driver_name, controller_name):
            values = diagnostics.wait(name, lambda v: 'rt.priority' in v, nh.WAIT_S)
            print(f'realtime: {name}: {nh.realtime_report(values)}')
    n_step = len(states)
    setpoints = nh.publish_setpoints(client, f'{nh.NS}/setpoint', [(now_ns + lead_ns, target)])
    diagnostics.wait(controller_name, lambda v: float(v['target_m']) == target, nh.WAIT_S)
    arrived = states.find('position', lambda y: abs(y - target) < 5e-9, n_step)
    assert client.spin_until(lambda: arrived() is not None
                             and len(states) > arrived() + 1000, nh.WAIT_S)
    before, _ = _positions(states, arrived() + 400, arrived() + 1000)  # settled at the target
    print(f'{mode}: settled {(np.mean(before) - target) * 1e9:.1f} nm from the target')
    if mode == 'lockstep':  # (realtime on a loaded host: a timing figure, reported only)
        assert abs(np.mean(before) - target) < 25e-9

    # the loop ran on until the kill: a trip before it is a failure of this test's premise
    # (on a loaded host: a servo process descheduled for longer than the watchdog timeout)
    assert enabled[-1], ('the watchdog tripped before the kill: '
                         f'{diagnostics.latest(driver_name)}')
    killed_at, killed_ns = time.monotonic(), time.time_ns()
    controller.kill()  # SIGKILL
    controller.wait()
    n_kill = len(states)
    assert client.spin_until(lambda: enabled and not enabled[-1], nh.WAIT_S), 'no trip'
    disabled_seen = enabled.times[-1]
    nh.spin_for(client, 0.3)
    values = diagnostics.wait(driver_name, lambda v: v['backend.fault'] == 'watchdog', nh.WAIT_S)
    # the safety outcome is asserted (the trip, the zero output, no jump); the timing is
    # reported: on a loaded host it measures the host (issue 13 finding 9)
    overrun = float(values['watchdog_overrun_s'])
    tripped_after = float(values['fault_monotonic_s']) - killed_at
    assert overrun >= 0.0 and tripped_after > 0.0, (overrun, tripped_after)
    print(f'{mode}: watchdog {WATCHDOG_S:g} s; tripped {tripped_after:.3f} s after the kill '
          f'(overrun {overrun * 1e3:.1f} ms, one period {period_s * 1e3:g} ms, bound without '
          f'a stall {(WATCHDOG_S + period_s + STALL_S):.3f} s); enabled: false seen here '
          f'{disabled_seen - killed_at:.3f} s after it')
    # a loaded test process receives the 2 kHz states late: wait for the first one published
    # with the output off (its enable token is 0) and some after it, instead of judging a
    # backlog that still ends before the trip. (Not "the first zero effort": at rest the
    # controlled force often quantises to exactly 0.0 on the 16-bit DAC.)
    off = states.find('position', lambda token: token == 0.0, n_kill, entry=1)
    assert client.spin_until(lambda: off() is not None and len(states) > off() + 200,
                             nh.WAIT_S), 'no state with the output off'
    n_off = len(states)
    stamps, effort = states.column('effort', n_kill, n_off)
    tokens = states.tokens(n_kill, n_off)
    first_off = off() - n_kill
    # latched off, and exactly zero from the first period that started after the trip (the
    # first state with the output off still reports the period written before it)
    assert np.all(tokens[first_off:] == 0.0), 'the output came back on by itself'
    assert np.all(effort[first_off + 1:] == 0.0), (
        f'the output is not exactly zero after the trip: {effort[first_off:][:20]}')
    print(f'{mode}: output off from state {first_off} after the kill on (its effort '
          f'{effort[first_off]:g} N, the period before the trip), exactly zero for the '
          f'{len(effort) - first_off - 1} states after it')
    if mode == 'realtime':  # stamps are the driver's clock (system time): when the zero came
        print(f'realtime: first output-off state stamped '
              f'{(stamps[first_off] - killed_ns) * 1e-9:.3f} s after the kill')
    # latched: enabling is refused until the fault is reset
    reply = nh.set_bool(client, f'{driver_name}/enable', True)
    assert not reply.success and 'watchdog' in reply.message
    # while faulted (disabled) the encoder zero may be set: the axis now reads ~0, and the old
    # target (+1.1 um in the old frame) would be a 1.1 um jump
    reply = nh.trigger(client, f'{driver_name}/set_zero')
    assert reply.success, reply.message
    nh.spin_for(client, 0.3)  # free-running states in the new frame (lockstep waits once enabled)
    # recovery: reset the fault, restart the controller, enable once it answers the
    # (free-running) states - the disabled -> enabled change resets it at the measured
    # position. The watchdog arms at the enable: enabling with no controller running would
    # trip it again after FIRST_COMMAND_S. (Realtime also waits until the new Python process
    # keeps up: late commands upset a 2 kHz loop.)
    reply = nh.trigger(client, f'{driver_name}/reset_fault')
    assert reply.success and 'watchdog' in reply.message
    restarted = ros_graph.spawn('controller', params, namespace=nh.NS)
    diagnostics.wait(controller_name, lambda v: int(v['samples']) > 2000, nh.WAIT_S,
                     since=time.monotonic())
    n_reset = len(states)
    assert nh.set_bool(client, f'{driver_name}/enable', True).success

    controlling = states.find('effort', lambda f: f != 0.0, n_reset)
    assert client.spin_until(lambda: controlling() is not None, nh.WAIT_S), (
        f'{diagnostics.latest(driver_name)}\n{diagnostics.latest(controller_name)}\n'
        f'{ros_graph.output(driver)[-1500:]}\n{ros_graph.output(restarted)[-1500:]}')
    first = controlling()
    assert client.spin_until(lambda: len(states) > first + 1000, nh.WAIT_S)
    held, _ = _positions(states, first - 100, first)  # disabled, just before
    after, _ = _positions(states, first, first + 1000)
    assert len(held) > 50 and enabled[-1] and setpoints.get_subscription_count() > 0
    assert abs(np.mean(held)) < 200e-9   # the new zero, but for the released friction spring
    values = diagnostics.wait(controller_name, lambda v: int(v['samples']) > 0, nh.WAIT_S,
                              since=time.monotonic())
    # the old set-point came back (transient-local history) and was not taken: dropped as
    # history, or refused while the driver was disabled (issue 13: set-points belong to an
    # enable period)
    assert int(values['history_dropped']) + int(values['disabled_setpoints']) >= 1
    assert values['late_setpoints'] == '0'
    # no jump when control resumes: a stale target would be a 1.1 um step. The excursion stays
    # within twice the band the settled loop showed before the kill (never tighter than the
    # encoder noise band: a restarted loop also passes the IMC warm-up and engage) plus the
    # motion the disabled axis already had (released with zero force, the carriage relaxes on
    # the pre-rolling spring and rings at its ~70 Hz mode).
    ringing = np.max(np.abs(held - np.mean(held)))
    band = max(6.0 * noise_m + 10e-9, 2.0 * np.max(np.abs(before - np.mean(before)))) + ringing
    shift = np.median(after) - np.mean(held)
    assert abs(shift) < band / 2, f'settled {shift * 1e9:.1f} nm away (band {band * 1e9:.1f})'
    if mode == 'lockstep':
        # the whole excursion too. (Not in realtime: on a loaded host a restarted loop whose
        # commands act 3+ samples late is upset for a while by the timing alone; the recovery
        # logic is the same code in both modes, and lockstep is immune to the host's load.)
        jump = np.max(np.abs(after - np.mean(held)))
        assert jump < band, f'position jump {jump * 1e9:.1f} nm (band {band * 1e9:.1f} nm)'
