"""CAN faults, each injected, counted in diagnostics, handled; unsafe ones trip; none crashes."""

import time

import can
from can_fault_bus import FaultInjectingBus
from can_helpers import can_driver, cut_by_an_estop
from friction_drive_axis.core.config.schema import from_flat
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.errors import BackendError, BackendStateError, BackendTimeoutError
from friction_drive_axis.hardware.can.backend import CanBackend
import pytest

STALE = 3


class Rig:
    """A lockstep CAN backend with the simulated module, a wrapped bus and a reference plant."""

    def __init__(self, **can_values):
        values = {'stale_periods': STALE, 'feedback_timeout_s': 0.05}
        values.update(can_values)
        self.shared = SharedConfig()
        driver = can_driver(**values)
        self.bus = None
        self.backend = CanBackend(self.shared, driver, wrap_bus=self._wrap)
        self.device = self.backend.device
        self.reference = FrictionDrivePlant(driver.plant, self.shared)
        self.backend.open()
        self.backend.enable()
        self.last = self.check(self.backend.read())

    def _wrap(self, bus):
        self.bus = FaultInjectingBus(bus)
        return self.bus

    def write(self, force_n=1.0):
        """Command one period (the module applies it, and so does the reference plant)."""
        applied = self.backend.write_command(force_n, 0.0)
        self.reference.apply(applied)
        return applied

    def check(self, fb):
        assert fb.counts == self.reference.output_counts()
        assert fb.tick == self.reference.tick
        return fb

    def step(self, force_n=1.0):
        """One lockstep period: write, then read the sample that ends it (checked)."""
        self.write(force_n)
        self.last = self.check(self.backend.read())
        return self.last

    def counter(self, name):
        return int(self.backend.diagnostics().get(name, '0'))

    def close(self):
        self.backend.close()


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def assert_output_zeroed(rig):
    """Tripped: fault latched, writes apply 0 N, and the module holds ENABLE = 0."""
    b = rig.backend
    assert b.fault is not None and not b.enabled
    assert b.write_command(5.0, 0.0) == 0.0
    b.read()
    assert rig.device.held_command[1] is False and b.read().applied_force_n == 0.0


def test_wrong_dlc_is_dropped_counted_and_the_lockstep_recovers(rig):
    for _ in range(5):
        rig.step()
    rig.device.send_wrong_dlc(1)
    rig.write()
    with pytest.raises(BackendTimeoutError):
        rig.backend.read()      # this period's frame was one byte short
    assert rig.counter('can_bad_dlc') == 1
    assert '7 data bytes, expected 8' in rig.backend.diagnostics()['can_last_frame_error']
    assert rig.backend.fault is None
    rig.check(rig.backend.read())   # asks for the sample again: same tick, same counts
    for _ in range(5):
        rig.step()
    assert rig.counter('can_remote_requests') == 2


def test_unknown_ids_are_counted_and_ignored(rig):
    rig.device.send_unknown_id(3, frame_id=0x555)
    for _ in range(6):
        rig.step()
    assert rig.counter('can_unknown_id') == 3
    assert rig.backend.fault is None and rig.backend.enabled


def test_small_counter_jump_is_counted_and_velocity_spans_the_gap(rig):
    a = rig.step()
    rig.device.jump_counter(STALE - 1)
    rig.write(0.0)
    b = rig.backend.read()
    assert b.tick == a.tick + STALE
    assert b.counts == rig.reference.output_counts()
    assert b.velocity_m_s == (b.position_m - a.position_m) / (STALE * rig.shared.dt_s)
    assert rig.counter('can_counter_jumps') == 1
    assert rig.counter('can_lost_frames') == STALE - 1
    assert rig.backend.fault is None
    rig.write(0.0)
    assert rig.backend.read().tick == b.tick + 1    # continues from the new counter


def test_counter_jump_of_stale_periods_trips(rig):
    rig.step()
    rig.device.jump_counter(STALE)
    rig.write()
    rig.backend.read()
    assert rig.backend.fault == f'feedback counter jump ({STALE} samples lost)'
    assert rig.counter('faults') == 1
    assert_output_zeroed(rig)


def test_silence_shorter_than_stale_periods_raises_timeouts_then_recovers(rig):
    rig.step()
    rig.device.silence(STALE - 1)
    timeouts = 0
    for _ in range(STALE - 1):
        rig.write()
        try:
            rig.check(rig.backend.read())
        except BackendTimeoutError:
            timeouts += 1   # after a timeout the next read asks again with a remote frame
    assert timeouts >= 1
    assert rig.counter('can_feedback_timeouts') == timeouts
    assert rig.counter('can_module_silenced') == STALE - 1
    assert rig.backend.fault is None
    rig.check(rig.backend.read())   # the module applied every command: lockstep intact
    for _ in range(3):
        rig.step()


def test_stale_feedback_for_stale_periods_trips(rig):
    rig.step()
    rig.device.silence(1000)
    for k in range(STALE):
        rig.write()
        with pytest.raises(BackendTimeoutError):
            rig.backend.read()
        assert (rig.backend.fault is None) == (k < STALE - 1)
    assert rig.backend.fault == 'stale feedback'
    assert rig.counter('can_stale_trips') == 1
    assert rig.counter('can_feedback_timeouts') == STALE
    assert rig.backend.write_command(5.0, 0.0) == 0.0
    rig.device.silence(0)     # the module answers again
    assert rig.backend.read().applied_force_n == 0.0
    assert rig.device.held_command[1] is False


def test_a_starved_simulated_module_is_late_not_silent():
    """The module's thread stalls longer than the timeout: the backend waits, nothing lost."""
    buses = []

    def wrap(bus):
        buses.append(FaultInjectingBus(bus))
        return buses[-1]
    shared = SharedConfig()
    driver = can_driver(feedback_timeout_s=0.02)
    reference = FrictionDrivePlant(driver.plant, shared)
    with CanBackend(shared, driver, wrap_device_bus=wrap) as backend:
        backend.enable()
        backend.read()
        buses[0].stall(0.2)
        time.sleep(0.06)    # its idle receive (0.05 s) ended: the module is in the stall
        reference.apply(backend.write_command(1.0, 0.0))
        fb = backend.read()
        assert fb.counts == reference.output_counts() and fb.tick == reference.tick == 1
        assert backend.counters['can_module_late'] >= 1
        assert backend.counters['can_feedback_timeouts'] == 0 and backend.fault is None


def test_free_running_stale_feedback_trips_on_wall_time():
    shared = from_flat(SharedConfig, {'rate_hz': 500.0, 'clock_mode': 'realtime'})
    backend = CanBackend(shared, can_driver(mode='free_running', stale_periods=10))
    with backend:
        backend.enable()
        backend.read()
        backend.device.silence(10_000)
        time.sleep(0.08)        # 40 periods of 2 ms
        with pytest.raises(BackendTimeoutError):
            for _ in range(3):  # the first read may still take samples queued before
                backend.read()
        assert backend.fault == 'stale feedback'
        assert backend.counters['can_stale_trips'] == 1
        assert backend.write_command(1.0, time.monotonic()) == 0.0
        with pytest.raises(BackendTimeoutError):
            backend.read()
        assert backend.counters['can_stale_trips'] == 1     # one trip, not one per read


def test_send_error_wraps_the_python_can_error_and_trips(rig):
    rig.step()
    rig.bus.fail_sends(1)
    with pytest.raises(BackendError) as err:
        rig.backend.write_command(1.0, 0.0)
    assert isinstance(err.value.__cause__, can.CanOperationError)
    assert rig.backend.fault == 'CAN bus error'
    assert rig.counter('can_bus_errors') == 1
    rig.backend.read()
    assert_output_zeroed(rig)
    rig.backend.reset_fault()
    rig.backend.enable()
    assert rig.backend.write_command(1.0, 0.0) == rig.backend.dac.applied_force_n(1.0)


def test_receive_error_wraps_the_python_can_error_and_trips(rig):
    rig.step()
    rig.write()
    rig.bus.fail_receives(1)
    with pytest.raises(BackendError) as err:
        rig.backend.read()
    assert isinstance(err.value.__cause__, can.CanOperationError)
    assert rig.backend.fault == 'CAN bus error'
    assert_output_zeroed(rig)


def test_error_frames_are_counted_bus_off_trips(rig):
    rig.step()
    rig.bus.error_frame()
    rig.step()
    assert rig.counter('can_error_frames') == 1 and rig.backend.fault is None
    rig.bus.bus_off()
    rig.backend.read()      # the controller reports bus-off with an error frame
    assert rig.backend.fault == 'CAN bus-off'
    assert rig.counter('can_bus_off') == 1
    assert rig.backend.diagnostics()['can_bus_state'] == 'ERROR'
    assert rig.counter('can_stop_send_errors') == 1     # the zero frame could not go out
    with pytest.raises(BackendError):
        rig.backend.write_command(1.0, 0.0)             # every send fails while bus-off
    rig.bus.recover()
    rig.backend.reset_fault()
    rig.backend.enable()
    assert rig.backend.write_command(1.0, 0.0) != 0.0


def test_module_fault_bit_trips_and_is_counted_once(rig):
    rig.step()
    rig.device.set_fault('FB_FAULT')
    rig.write()
    rig.backend.read()
    assert rig.backend.fault == 'module fault: FB_FAULT'
    for _ in range(3):
        rig.backend.write_command(0.0, 0.0)
        rig.backend.read()
    assert rig.counter('can_status_fb_fault') == 1
    assert_output_zeroed(rig)


def test_a_corrupt_command_is_rejected_by_the_module_reported_and_trips(rig):
    rig.step()
    intruder = can.Bus(interface='virtual', channel=rig.backend.can_config.channel,
                       ignore_config=True)
    try:
        data = bytearray(rig.backend.codec.encode_command(1000, True, 99))
        data[0] ^= 0xFF     # breaks the checksum
        intruder.send(can.Message(arbitration_id=0x201, data=data, is_extended_id=False))
        deadline = time.monotonic() + 2.0
        while not rig.device.counters['rejected_checksum'] and time.monotonic() < deadline:
            time.sleep(0.001)
    finally:
        intruder.shutdown()
    assert rig.device.counters['rejected_checksum'] == 1
    rig.step()      # the corrupt command was not applied: still equal to the reference
    assert rig.counter('can_status_fb_cmd_error') == 1
    # the module rejected a command: FB_CMD_ERROR is a fault (a command was lost)
    assert rig.backend.fault == 'module fault: FB_CMD_ERROR'
    assert_output_zeroed(rig)


@pytest.mark.parametrize('fault, reason', [
    ('cmd_timeout', 'module fault: FB_CMD_TIMEOUT'),
    ('bad_checksum 2', 'module fault: FB_CMD_ERROR'),
    ('fault_bit', 'module fault: FB_FAULT'),
    ('fault_bit FB_ENCODER_ERROR', 'module fault: FB_ENCODER_ERROR'),
    ('bus_off', 'CAN bus-off'),
    ('drop_feedback 50', 'stale feedback'),
])
def test_each_fault_of_the_modules_menu_trips_with_its_reason(rig, fault, reason):
    rig.step()
    rig.backend.inject_fault(*fault.partition(' ')[::2])
    for _ in range(2 * STALE + 2):
        try:
            rig.write()
            rig.backend.read()
        except BackendError:
            pass
        if rig.backend.fault is not None:
            break
    assert rig.backend.fault == reason
    rig.backend.inject_fault('')    # healed: the axis' fault stays latched
    assert_output_zeroed(rig)
    rig.backend.reset_fault()
    rig.backend.enable()
    rig.backend.write_command(0.0, 0.0)
    assert rig.backend.read() is not None and rig.backend.enabled


def test_the_modules_menu_refuses_what_it_cannot_do(rig):
    menu = rig.backend.fault_menu()
    assert 'drop_feedback N' in menu.describe() and 'bus_off' in menu.describe()
    for text, why in (('fault_bit FB_CMD_ERROR', 'one of the DBC fault bits'),
                      ('drop_feedback 0', 'an integer in'), ('cmd_timeout 3', 'takes no value')):
        with pytest.raises(ValueError, match=why):
            rig.backend.check_fault(*text.partition(' ')[::2])


def test_a_lockstep_wait_is_cut_by_an_estop_served_between_its_slices(rig):
    rig.step()
    calls = cut_by_an_estop(rig.backend)
    rig.device.silence(100)     # the sample this read waits for never comes
    rig.write()
    with pytest.raises(BackendStateError, match=r'wait ended: fault latched \(estop\)'):
        rig.backend.read()
    # three slices of the 50 ms wait, not the whole timeout: no feedback timeout counted
    assert len(calls) == 3 and rig.backend.fault == 'estop'
    assert rig.counter('waits_cut') == 1 and rig.counter('can_feedback_timeouts') == 0
    deadline = time.monotonic() + 2.0   # the module's thread takes the stop frame
    while rig.device.held_command[1] and time.monotonic() < deadline:
        time.sleep(0.001)
    assert rig.device.held_command == (0, False)
