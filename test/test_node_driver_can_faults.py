"""
The driver over the DBC (CAN) backend at ROS level: each fault of the simulated module injected.

The driver runs with ``backend: can`` from ``config/axis_can_sim.yaml`` (the simulated I/O module
in-process on python-can's ``virtual`` bus), lockstep, with the controller holding position. The
faults go into the running driver through its ``sim.fault`` parameter (the module's
:class:`~friction_drive_axis.hardware.fault_injection.FaultMenu`): each one ends safe - the fault
latched with its reason on ``/diagnostics``, ``enabled`` false, every later state's effort
exactly zero - and ``~/reset_fault`` + ``~/enable`` recover once the module is healed.

The estop test drops every feedback frame so that the driver's executor sits in the lockstep
wait for feedback (``can.feedback_timeout_s``): ``~/estop`` must act during that wait (served
between its slices, so before the feedback timeout and before sim time reaches the next tick),
checked on what the driver did (``waits_cut``, the fault, the output), never on wall time,
which is printed with the same-run baseline (an estop while the loop runs).
"""

import statistics
import time

from driver_fault_rig import DRIVER, FaultRig
from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.share import config_path
import node_helpers as nh
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def can_config(overrides):
    """Return config/axis_can_sim.yaml, lockstep, started enabled, guards for a loaded host."""
    values = {'shared.clock_mode': 'lockstep', 'driver.start_enabled': True,
              'driver.watchdog_timeout_s': 2.0, 'controller.stale_timeout_s': 2.0,
              'driver.diagnostics_period_s': 0.1}
    values.update(overrides)
    return with_overrides(load_params_file(config_path('axis_can_sim.yaml')), values)


#: each fault of the module's menu, and the reason the driver latches
FAULTS = [('fault_bit', 'module fault: FB_FAULT'),
          ('fault_bit FB_ENCODER_ERROR', 'module fault: FB_ENCODER_ERROR'),
          ('cmd_timeout', 'module fault: FB_CMD_TIMEOUT'),
          ('bad_checksum 3', 'module fault: FB_CMD_ERROR'),
          ('bus_off', 'CAN bus-off'),
          ('drop_feedback 40', 'stale feedback')]


def test_module_faults_injected_into_the_running_can_driver(ros_graph):
    rig = FaultRig(ros_graph, can_config({}), 'can_faults.yaml')
    result = rig.set_fault('bogus 1')
    assert not result.successful and 'drop_feedback N' in result.reason  # the module's menu
    result = rig.set_fault('fault_bit FB_CMD_ERROR')
    assert not result.successful and 'one of the DBC fault bits' in result.reason
    for fault, reason in FAULTS:
        status = rig.expect_fault(fault, reason)
        assert status['fault'] == reason, fault
        assert status['backend.injected_faults'] != '0'
        rig.recover()
    status = rig.diagnostics.wait(DRIVER, lambda v: v['backend.enabled'] == 'True')
    assert int(status['backend.can_status_fb_cmd_timeout']) >= 1
    assert int(status['backend.can_status_fb_cmd_error']) >= 1
    assert int(status['backend.can_bus_off']) >= 1
    assert rig.driver.poll() is None and 'Traceback' not in rig.graph.output(rig.driver)


def _timeouts(status) -> int:
    return int(status.get('backend.can_feedback_timeouts', '0'))


def _estop(rig):
    """Call ~/estop; return its wall time [s] and the reply."""
    t0 = time.monotonic()
    reply = nh.trigger(rig.client, f'{DRIVER}/estop')
    return time.monotonic() - t0, reply


def test_estop_during_a_lockstep_feedback_wait_acts_within_the_feedback_timeout(ros_graph):
    timeout_s = 0.5   # a long wait, so that an estop served only after it would show
    config = can_config({'driver.can.feedback_timeout_s': timeout_s,
                         'driver.can.stale_periods': 50,
                         'driver.lockstep_watchdog_timeout_s': 30.0})
    rig = FaultRig(ros_graph, config, 'can_estop.yaml')
    waiting, running = [], []
    for served in range(1, 6):
        # baseline: estop while the loop runs (no wait blocks the executor)
        wall_s, reply = _estop(rig)
        assert reply.success
        running.append(wall_s)
        assert rig.client.spin_until(lambda: rig.enabled[-1] is False, 5.0), rig.log()
        rig.recover()
        # the module goes silent: every read waits timeout_s for a frame that never comes
        before = _timeouts(rig.diagnostics.latest(DRIVER))
        since = time.monotonic()
        rig.inject('drop_feedback 1000000')
        rig.diagnostics.wait(DRIVER, lambda v: _timeouts(v) > before, 30.0, since)
        # that status went out between two waits: call in the middle of the next one
        nh.spin_for(rig.client, 0.3 * timeout_s)
        since = time.monotonic()
        wall_s, reply = _estop(rig)
        assert reply.success, reply.message
        waiting.append(wall_s)
        status = rig.diagnostics.wait(DRIVER, lambda v: v['fault'] != '', 10.0, since)
        assert status['fault'] == 'estop'          # the estop acted, not the stale trip
        # ... inside the wait for tick k's feedback (served between its slices: the wait was
        # cut), so before sim time reached tick k + 1: the stop frame replaced tick k's command
        assert int(status['backend.waits_cut']) == served
        assert rig.client.spin_until(lambda: rig.enabled[-1] is False, 5.0), rig.log()
        rig.inject('')
        start = len(rig.states)
        assert rig.client.spin_until(lambda: len(rig.states) > start + 50, 20.0), rig.log()
        assert all(e == 0.0 for e in rig.states.column('effort', start)[1])
        rig.recover()
    print(f'\n~/estop wall time, median of {len(waiting)}: during a {timeout_s} s lockstep CAN '
          f'wait {1e3 * statistics.median(waiting):.1f} ms (max {1e3 * max(waiting):.1f}); '
          f'baseline while running {1e3 * statistics.median(running):.1f} ms '
          f'(max {1e3 * max(running):.1f})')
