"""
Drive faults as a CiA 402 drive reports them, injected through the simulated drive's fault menu.

Each fault trips the axis with its reason (and the drive's error code in the diagnostics), the
output is zero afterwards, and nothing raises but the documented BackendError / timeout.
"""

import time

from can_helpers import cut_by_an_estop
from canopen_helpers import canopen_driver
from friction_drive_axis.core.config.driver import DriverConfig
from friction_drive_axis.core.config.schema import from_flat
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.errors import (BackendError, BackendStateError, BackendTimeoutError,
                                        ConfigurationError)
from friction_drive_axis.hardware.cia402.backend import CanopenBackend
from friction_drive_axis.hardware.sim_backend import SimBackend
import pytest


def _backend(**values) -> CanopenBackend:
    return CanopenBackend(SharedConfig(), canopen_driver(**values))


@pytest.fixture
def running():
    """Yield an enabled backend that has applied a force (20 ms heartbeat, 0.3 s timeout)."""
    b = _backend(heartbeat_ms=20, heartbeat_timeout_s=0.3)
    b.open()
    b.enable()
    b.read()
    assert b.write_command(1.0, 0.0) != 0.0
    assert b.read().applied_force_n != 0.0
    yield b
    b.close()


def _tick(b: CanopenBackend, force_n: float = 1.0):
    applied = b.write_command(force_n, 0.0)
    return applied, b.read()


def _assert_output_zero(b: CanopenBackend) -> None:
    assert not b.enabled
    applied, fb = _tick(b)
    assert applied == 0.0 and fb.applied_force_n == 0.0
    assert b.drive._code == 0   # the drive's power stage applies nothing


def test_emcy_trips_with_the_error_code(running):
    running.inject_fault('emcy', '0x2310')
    deadline = time.monotonic() + 2.0   # the EMCY arrives in the master's notifier thread
    while not running.link.emcy and time.monotonic() < deadline:
        time.sleep(0.001)
    _tick(running)
    assert running.fault.startswith('drive EMCY 0x2310')
    d = running.diagnostics()
    assert d['canopen_error_code'] == '0x2310' and d['canopen_emcy'] == '1'
    assert '0x2310' in d['canopen_last_emcy']
    _assert_output_zero(running)


def test_the_fault_bit_alone_trips_with_the_error_code_and_a_fault_reset_recovers(running):
    running.inject_fault('fault_bit', '0x8611')
    _tick(running)
    assert running.fault == 'drive fault 0x8611 (statusword 0x0218)'
    assert running.diagnostics()['canopen_error_code'] == '0x8611'
    _assert_output_zero(running)
    running.reset_fault()
    running.enable()   # fault reset edge 0x0080, then 0x0006, 0x0007, 0x000F
    assert running.drive.error_code == 0
    assert _tick(running)[1].applied_force_n != 0.0


def test_lost_sync_answers_time_out_then_trip_and_the_loop_resumes(running):
    running.inject_fault('lost_sync', '10')
    for _ in range(3):
        running.write_command(1.0, 0.0)
        with pytest.raises(BackendTimeoutError, match='no TPDO'):
            running.read()
    assert running.fault == 'drive not answering SYNC'
    assert running.counters['canopen_feedback_timeouts'] == 3
    running.inject_fault('', '')   # heal: the drive answers again
    applied, fb = _tick(running, 0.0)
    assert applied == 0.0 and fb.tick == running.drive.plant.tick


def test_realtime_trips_when_the_answers_stop_for_stale_periods():
    shared = SharedConfig(clock_mode='realtime', rate_hz=1000.0)
    b = CanopenBackend(shared, canopen_driver(stale_periods=3))
    with b:
        b.enable()
        b.read()
        b.inject_fault('lost_sync', '1000000')
        deadline = time.monotonic() + 5.0
        while b.fault is None and time.monotonic() < deadline:
            b.write_command(1.0, 0.0)
            time.sleep(0.002)
            try:
                b.read()
            except BackendTimeoutError:
                pass
        assert b.fault == 'drive not answering SYNC'
        assert b.counters['canopen_stale_reads'] >= 1
        _assert_output_zero_realtime(b)


def _assert_output_zero_realtime(b: CanopenBackend) -> None:
    assert not b.enabled and b.write_command(1.0, 0.0) == 0.0


def test_heartbeat_loss_trips(running):
    running.inject_fault('heartbeat_loss')
    deadline = time.monotonic() + 5.0
    while running.fault is None and time.monotonic() < deadline:
        time.sleep(0.05)
        _tick(running)
    assert running.fault.startswith('drive heartbeat lost')
    assert running.counters['canopen_heartbeat_timeouts'] == 1
    _assert_output_zero(running)


def test_an_nmt_state_change_of_the_drive_trips(running):
    deadline = time.monotonic() + 2.0
    while not running.supervisor.seen_operational and time.monotonic() < deadline:
        time.sleep(0.02)
        _tick(running)
    running.drive.node.nmt.state = 'PRE-OPERATIONAL'   # the drive left operational by itself
    deadline = time.monotonic() + 2.0
    while running.fault is None and time.monotonic() < deadline:
        time.sleep(0.02)
        try:
            _tick(running)
        except BackendTimeoutError:
            pass
    assert running.fault in ('drive NMT state PRE-OPERATIONAL', 'drive not answering SYNC')


def test_an_sdo_abort_at_start_up_fails_open_cleanly():
    b = _backend()
    b.inject_fault('sdo_abort', '0x1A00:3 0x06040041')
    with pytest.raises(BackendError, match='PDO mapping: SDO abort Code 0x06040041'):
        b.open()
    assert not b.is_open and b.link.network is None and not b.drive.running
    b.inject_fault('')             # healed: the next configuration goes through
    with b:
        assert b.read().tick == 0


def test_a_drive_that_refuses_operation_enabled():
    b = _backend(state_timeout_s=0.1)
    b.inject_fault('refuse_enable')
    b.open()
    try:
        with pytest.raises(BackendError, match='statusword 0x0233'):
            b.enable()
        assert b.fault.startswith('enable refused: drive did not reach operation enabled')
        _assert_output_zero(b)
        # the trip's quick stop took the refusing drive from switched on (transition 10)
        assert b.diagnostics()['canopen_state'] == 'switch on disabled'
        assert b.drive.sm.transitions[-1][0] == 10
    finally:
        b.close()


def test_a_silent_drive_times_out_by_sdo():
    b = _backend(sdo_timeout_s=0.05)
    b.open()
    try:
        b.inject_fault('mute')
        with pytest.raises(BackendTimeoutError, match='no SDO answer for 0x6041'):
            b.enable()
        assert b.fault.startswith('enable refused')
    finally:
        b.close()


def test_estop_is_the_drives_quick_stop():
    b = _backend()
    with b:
        b.enable()
        _tick(b)
        b.estop()
        assert b.drive.sm.state.value in ('quick stop active', 'switch on disabled')
        _tick(b, 0.0)  # one zero-torque SYNC completes the quick stop (0x605A = 2)
        assert b.drive.sm.state.value == 'switch on disabled'
        assert [n for n, _, _ in b.drive.sm.transitions[-2:]] == [11, 12]
        _assert_output_zero(b)


def test_fault_injection_is_validated_and_refused_without_a_simulated_device():
    b = _backend()
    for text, reason in ((('emcy', 'x'), 'an integer'), (('bogus', ''), 'emcy CODE'),
                         (('lost_sync', '0'), 'an integer'), (('mute', '1'), 'no value'),
                         (('sdo_abort', '0x1A00'), 'INDEX:SUB')):
        with pytest.raises(ConfigurationError, match=reason) as err:
            b.check_fault(*text)
        assert err.value.field == 'sim.fault'
    sim = SimBackend(SharedConfig(), from_flat(DriverConfig, {}))
    sim.check_fault('')
    with pytest.raises(ConfigurationError, match='no simulated device'):
        sim.inject_fault('emcy', '0x2310')
    external = _backend(simulated_drive=False)
    with pytest.raises(ConfigurationError, match='canopen backend has no simulated device'):
        external.check_fault('emcy', '0x2310')


def test_a_lockstep_wait_for_the_tpdo_is_cut_by_an_estop_served_between_its_slices(running):
    calls = cut_by_an_estop(running)
    running.inject_fault('lost_sync', '100')
    with pytest.raises(BackendStateError, match=r'wait ended: fault latched \(estop\)'):
        _tick(running)
    assert len(calls) == 3 and running.fault == 'estop'
    d = running.diagnostics()
    assert d['waits_cut'] == '1' and d.get('canopen_feedback_timeouts', '0') == '0'
    running.inject_fault('')
    assert running.drive.sm.state.value in ('quick stop active', 'switch on disabled')
