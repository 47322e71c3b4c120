"""The CAN backend with the simulated I/O module: the sim backend's run, bit for bit, and modes."""

import math
import time

from backend_contract import assert_follows_the_plant
import can
from can_helpers import can_driver, closed_loop, fresh_channel
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.driver import DriverConfig
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.config.schema import from_flat
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.steps.plans import make_plan
from friction_drive_axis.errors import BackendError, BackendTimeoutError, ConfigurationError
from friction_drive_axis.hardware.can.backend import CanBackend
from friction_drive_axis.hardware.can.sim_device import SimulatedCanDevice
from friction_drive_axis.hardware.registry import make_backend
from friction_drive_axis.hardware.sim_backend import SimBackend
import pytest


def axis_config(**can_values) -> AxisConfig:
    """Return the defaults with the CAN backend (friction and 16 nm encoder noise on)."""
    flat = {'driver.' + k: v for k, v in {'backend': 'can', 'can.channel': fresh_channel()}
            .items()}
    flat.update({f'driver.can.{k}': v for k, v in can_values.items()})
    return with_overrides(AxisConfig(), flat)


def test_registry_builds_the_can_backend():
    backend = make_backend(SharedConfig(), can_driver())
    assert isinstance(backend, CanBackend) and backend.name == 'can'
    assert isinstance(backend.device, SimulatedCanDevice)


@pytest.mark.parametrize('encoder', ['16nm', '1nm'])
def test_closed_loop_over_can_equals_simulate_and_the_sim_backend_bit_for_bit(encoder):
    """The lockstep order of core.simulation.closed_loop, with each backend as the plant."""
    config = with_overrides(axis_config(), {'shared.encoder.preset': encoder})
    plan = make_plan([25e-9, 25e-9, -50e-9], dwell_s=0.08, start_s=0.02)
    reference = simulate(config, plan)
    runs = {}
    for cls in (SimBackend, CanBackend):
        with cls(config.shared, config.driver) as backend:
            backend.enable()
            runs[cls.name] = closed_loop(backend, config, plan)
    can_run, sim_run = runs['can'], runs['sim']
    assert can_run['y_m'] == reference.y_m.tolist()
    assert can_run['command_n'] == reference.command_n.tolist()
    assert can_run['applied_n'] == reference.applied_n.tolist()
    assert can_run == sim_run
    assert can_run['tick'] == list(range(reference.ticks))
    # both simulated backends hand the true state along with each sample (publish_true_state)
    assert can_run['x_true_m'] == reference.x_true_m.tolist()
    # the run moved: 25 nm steps resolved, noise and friction on
    assert max(can_run['y_m']) > 40e-9 and len(set(can_run['counts'])) > 10


def test_noise_stream_survives_reopen_estop_and_reset_like_the_sim_backend():
    shared = SharedConfig()
    driver = can_driver()
    plant = FrictionDrivePlant(driver.plant, shared)
    backend = CanBackend(shared, driver)
    backend.open()
    backend.enable()
    assert_follows_the_plant(backend, plant, [0.2 * ((k * 7) % 11 - 5) for k in range(300)])
    backend.close()


def test_velocity_uses_the_counter_gap():
    with CanBackend(SharedConfig(), can_driver()) as backend:
        backend.enable()
        a = backend.read()
        backend.write_command(5.0, 0.0)
        b = backend.read()
        assert b.tick == a.tick + 1
        assert b.velocity_m_s == (b.position_m - a.position_m) / backend.shared.dt_s


def test_device_timestamp_unwraps_past_the_16_bit_range():
    with CanBackend(SharedConfig(), can_driver()) as backend:
        for _ in range(300):   # 150 ms at 2 kHz > 65.536 ms of a 16-bit microsecond stamp
            backend.read()
            backend.write_command(0.0, 0.0)
        fb = backend.read()
        assert backend.device_time_s == pytest.approx(fb.tick * backend.shared.dt_s, abs=1e-6)
        assert backend.diagnostics()['can_device_time_s'] != ''


def test_an_external_module_on_the_bus_is_just_another_sender():
    """simulated_device false: the backend only moves frames; the module lives elsewhere."""
    shared = SharedConfig()
    driver = can_driver(simulated_device=False)
    backend = CanBackend(shared, driver)
    assert backend.device is None
    module = SimulatedCanDevice(backend.codec, FrictionDrivePlant(driver.plant, shared),
                                mode='lockstep', period_ns=shared.period_ns,
                                channel=driver.can.channel)
    module.start()
    try:
        with backend:
            backend.enable()
            first = backend.read()
            for _ in range(10):
                backend.write_command(3.0, 0.0)
            fb = backend.read()
            assert fb.tick == first.tick + 10 and fb.applied_force_n != 0.0
            assert backend.diagnostics()['can_module'] == 'external'
            assert module.counters['commands'] == 10
    finally:
        module.stop()


def test_frames_on_the_wire_follow_the_dbc():
    """A third node on the bus sees the command frames the DBC describes."""
    shared = SharedConfig()
    backend = CanBackend(shared, can_driver())
    spy = can.Bus(interface='virtual', channel=backend.can_config.channel, ignore_config=True)
    try:
        with backend:
            backend.enable()
            backend.read()
            backend.write_command(1.0, 0.0)
            frames = []
            while True:
                msg = spy.recv(0.2)
                if msg is None:
                    break
                frames.append(msg)
    finally:
        spy.shutdown()
    remote, command, sample = frames[0], frames[2], frames[3]
    assert remote.is_remote_frame and remote.arbitration_id == 0x181
    assert command.arbitration_id == 0x201 and not command.is_extended_id
    decoded = backend.codec.decode_command(command.data)
    assert decoded.code == backend.dac.code(1.0) and decoded.enable and decoded.counter == 1
    assert sample.arbitration_id == 0x181 and len(sample.data) == 8


def test_free_running_module_samples_on_its_own_clock():
    shared = from_flat(SharedConfig, {'rate_hz': 500.0, 'clock_mode': 'realtime'})
    driver = can_driver(mode='free_running', stale_periods=50)
    with CanBackend(shared, driver) as backend:
        backend.enable()
        first = backend.read()
        t_end = time.monotonic() + 0.2
        while time.monotonic() < t_end:
            backend.write_command(2.0, time.monotonic())
            time.sleep(0.002)
        fb = backend.read()
        # about 100 periods went by; the held 2 N moved the carriage forward
        assert 10 <= fb.tick - first.tick <= 150    # ~100, fewer on a loaded machine
        assert fb.position_m > first.position_m
        assert fb.applied_force_n == backend.dac.applied_force_n(2.0)


@pytest.mark.parametrize('mode', ['lockstep', 'free_running'])
def test_the_force_reported_with_a_sample_is_the_one_that_acted_before_it(mode):
    # lockstep: the module answers the last command with the sample that ends its period;
    # free-running: the module latches a command at its next sample, so the last command sent
    # acts after the sample now arriving, the one before it acted before
    shared = from_flat(SharedConfig, {'rate_hz': 500.0, 'clock_mode': (
        'lockstep' if mode == 'lockstep' else 'realtime')})
    with CanBackend(shared, can_driver(mode=mode, stale_periods=50)) as backend:
        backend.enable()
        backend.read()
        seen = []
        backend.write_command(1.0, time.monotonic())
        if mode == 'free_running':
            backend.write_command(2.0, time.monotonic())
        backend.monitor.handle = lambda msg, applied_n: seen.append(applied_n) or False
        backend._handle(None)
        assert seen == [backend.dac.applied_force_n(1.0)]


def test_free_running_module_under_a_lockstep_clock_is_refused():
    driver = can_driver(mode='free_running')
    with pytest.raises(ConfigurationError, match='can.mode'):
        CanBackend(SharedConfig(), driver)


def test_simulated_module_needs_the_virtual_bus():
    with pytest.raises(ConfigurationError, match='can.simulated_device'):
        CanBackend(SharedConfig(), can_driver(interface='socketcan'))


def test_a_bitrate_too_low_for_the_servo_rate_is_refused():
    driver = can_driver(interface='socketcan', channel='can0', simulated_device=False,
                        bitrate=250000)
    with pytest.raises(ConfigurationError, match='can.bitrate.*200 %'):
        CanBackend(SharedConfig(), driver)
    ok = CanBackend(SharedConfig(), can_driver(interface='socketcan', channel='can0',
                                               simulated_device=False))
    assert ok.bus_load == pytest.approx(0.5)    # (115 + 135) bit * 2 kHz / 1 Mbit/s


def test_an_interface_that_cannot_open_is_a_backend_error():
    driver = can_driver(interface='socketcan', channel='nocan0', simulated_device=False)
    backend = CanBackend(SharedConfig(), driver)
    with pytest.raises(BackendError) as err:
        backend.open()
    assert isinstance(err.value.__cause__, (can.CanError, OSError, ImportError, ValueError))
    assert not backend.is_open


def test_lockstep_without_remote_requests_takes_the_first_reply():
    with CanBackend(SharedConfig(), can_driver(remote_request=False,
                                               feedback_timeout_s=0.02)) as backend:
        with pytest.raises(BackendTimeoutError):
            backend.read()      # nothing asks the module for a sample before a command
        backend.write_command(0.0, 0.0)
        assert backend.read().tick == 1


def test_diagnostics_report_the_transport():
    with CanBackend(SharedConfig(), can_driver()) as backend:
        backend.read()
        backend.write_command(0.0, 0.0)
        backend.read()
        d = backend.diagnostics()
    assert d['backend'] == 'can' and d['can_interface'] == 'virtual'
    assert d['can_mode'] == 'lockstep' and d['can_module'] == 'simulated'
    assert d['can_bus_state'] == 'ACTIVE'
    assert d['can_samples'] == '2' and d['can_module_commands'] == '1'
    assert all(isinstance(v, str) for v in d.values())
    assert math.isfinite(float(d['can_device_time_s']))


def test_closing_zeroes_the_module_output():
    backend = CanBackend(SharedConfig(), can_driver())
    with backend:
        backend.enable()
        backend.read()
        backend.write_command(5.0, 0.0)
        backend.read()
    device = backend.device
    assert device.counters['replaced_commands'] == 1    # the zero frame at close
    assert device.held_command == (0, False)
    assert not device.running
    assert DriverConfig().can.simulated_device   # the default runs here without hardware
