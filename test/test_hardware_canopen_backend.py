"""The CANopen backend with the simulated CiA 402 drive: the sim backend's run, bit for bit."""

import time

from backend_contract import assert_follows_the_plant
import can
from can_helpers import closed_loop, fresh_channel
import canopen
from canopen_helpers import canopen_driver, FINE
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.steps.plans import make_plan
from friction_drive_axis.errors import BackendError, ConfigurationError
from friction_drive_axis.hardware.cia402 import pdo_layout
from friction_drive_axis.hardware.cia402.backend import CanopenBackend, SHIPPED_EDS
from friction_drive_axis.hardware.cia402.drive_link import interpolation_period
from friction_drive_axis.hardware.cia402.sim_drive import SimulatedDrive402
from friction_drive_axis.hardware.registry import make_backend
from friction_drive_axis.hardware.sim_backend import SimBackend
from friction_drive_axis.share import config_path
import pytest

EDS = str(config_path(SHIPPED_EDS))
#: the 11-bit DAC model that one code of 0x6071 (per mille of 30 N) is
PER_MILLE_DAC = {'shared.dac_bits': 11, 'shared.current_max_a': 3.072}


def axis_config(target: str = 'manufacturer', **overrides) -> AxisConfig:
    """Return the defaults with the CANopen backend (friction and 16 nm encoder noise on)."""
    values = dict(FINE) if target == 'manufacturer' else {'target': 'torque'}
    flat = {'driver.backend': 'canopen', 'driver.canopen.channel': fresh_channel()}
    flat.update({f'driver.canopen.{k}': v for k, v in values.items()})
    if target == 'torque':
        flat.update(PER_MILLE_DAC)
    flat.update(overrides)
    return with_overrides(AxisConfig(), flat)


def test_the_shipped_eds_has_what_cst_needs():
    od = canopen.import_od(EDS, 5)
    for index in (0x1000, 0x1001, 0x1005, 0x1006, 0x1017, 0x1018, 0x1400, 0x1600, 0x1800,
                  0x1A00, 0x2000, 0x603F, 0x6040, 0x6041, 0x605A, 0x6060, 0x6061, 0x6064,
                  0x6065, 0x6071, 0x6076, 0x6077, 0x607C, 0x60C2, 0x6502):
        assert index in od, hex(index)
    assert od[0x6071].data_type == canopen.objectdictionary.INTEGER16
    assert od[0x6064].data_type == canopen.objectdictionary.INTEGER32
    assert od[0x1800][1].default == 0x40000185    # $NODEID resolved, RTR not allowed
    assert od[0x1400][1].default == 0x205
    assert od[0x6041].pdo_mappable and not od[0x6041].writable
    assert od[0x1000].default == 0x00020192       # CiA 402 servo drive


def test_registry_builds_the_canopen_backend_and_the_shipped_file_loads():
    backend = make_backend(SharedConfig(), canopen_driver())
    assert isinstance(backend, CanopenBackend) and backend.name == 'canopen'
    assert isinstance(backend.drive, SimulatedDrive402)
    config = load_params_file(config_path('axis_canopen_sim.yaml'))
    assert config.driver.backend == 'canopen' and config.driver.canopen.target_index == 0x2000
    CanopenBackend(config.shared, config.driver)   # its scaling matches the DAC model


@pytest.mark.parametrize('target, encoder', [('manufacturer', '16nm'), ('manufacturer', '1nm'),
                                             ('torque', '16nm')])
def test_closed_loop_over_canopen_equals_simulate_and_the_sim_backend_bit_for_bit(
        target, encoder):
    """The lockstep order of core.simulation.closed_loop, with each backend as the plant."""
    config = axis_config(target, **{'shared.encoder.preset': encoder})
    plan = make_plan([25e-9, 25e-9, -50e-9], dwell_s=0.08, start_s=0.02)
    reference = simulate(config, plan)
    runs = {}
    for cls in (SimBackend, CanopenBackend):
        with cls(config.shared, config.driver) as backend:
            backend.enable()
            runs[cls.name] = closed_loop(backend, config, plan)
            if cls is CanopenBackend:
                assert backend.drive.counters['inexact_current'] == 0
                assert backend.counters['canopen_feedback_timeouts'] == 0
    co_run, sim_run = runs['canopen'], runs['sim']
    assert co_run['y_m'] == reference.y_m.tolist()
    assert co_run['command_n'] == reference.command_n.tolist()
    assert co_run['applied_n'] == reference.applied_n.tolist()
    assert co_run == sim_run                      # counts (increments) and ticks included
    assert co_run['tick'] == list(range(reference.ticks))
    assert max(co_run['y_m']) > 40e-9 and len(set(co_run['counts'])) > 10


@pytest.mark.parametrize('target', ['manufacturer', 'torque'])
def test_noise_stream_survives_reopen_estop_and_reset_like_the_sim_backend(target):
    config = axis_config(target)
    plant = FrictionDrivePlant(config.driver.plant, config.shared)
    backend = CanopenBackend(config.shared, config.driver)
    backend.open()
    backend.enable()
    try:
        assert_follows_the_plant(backend, plant, [0.5 * ((k * 37) % 11 - 5) for k in range(300)])
    finally:
        backend.close()
    assert backend.drive.counters['inexact_current'] == 0


def test_the_start_up_writes_the_drive_settings_and_the_mapping():
    driver = canopen_driver(quick_stop_option=5, home_offset=-7, heartbeat_ms=50,
                            following_error_window=1000)
    backend = CanopenBackend(SharedConfig(), driver)
    with backend:
        fb = backend.read()   # (after NMT start: the drive has read its mapping back)
        drive = backend.drive
        assert drive.mode == 10
        assert [drive._stored(i) for i in (0x605A, 0x607C, 0x1017, 0x6065, 0x1006)] == \
            [5, -7, 50, 1000, 0]                            # 0x1006: no SYNC supervision
        assert (drive._stored(0x60C2, 1), drive._stored(0x60C2, 2)) == (5, -4)   # 500 us
        assert drive.sm.quick_stop_option == 5
        rpdo, tpdo = drive.node.rpdo[1], drive.node.tpdo[1]
        assert pdo_layout.entries(rpdo) == [(0x6040, 0, 16), (0x2000, 0, 32)]
        assert pdo_layout.entries(tpdo) == [(0x6041, 0, 16), (0x6064, 0, 32), (0x6077, 0, 16)]
        assert fb.counts == drive.plant.output_counts() - 7    # the home offset, in the drive
        assert backend.diagnostics()['canopen_state'] == 'switched on'


def test_without_torque_actual_the_tpdo_has_two_objects():
    with CanopenBackend(SharedConfig(), canopen_driver(map_torque_actual=False)) as backend:
        backend.read()
        assert pdo_layout.entries(backend.drive.node.tpdo[1]) == [(0x6041, 0, 16),
                                                                  (0x6064, 0, 32)]
        backend.enable()
        backend.write_command(1.0, 0.0)
        assert backend.read().applied_force_n == backend.dac.applied_force_n(1.0)


def test_the_struct_layout_decodes_as_canopen_does():
    with CanopenBackend(SharedConfig(), canopen_driver()) as backend:
        tpdo = backend.link.node.tpdo[1]
        layout = pdo_layout.layout(tpdo)
        for values in ((0x1237, -123456, -17), (0x0218, 2**31 - 1, 1000), (0, -2**31, -1000)):
            tpdo.data = bytearray(layout.pack(*values))
            assert tuple(var.raw for var in tpdo) == values
        rpdo = backend.link.node.rpdo[1]
        rpdo[0].raw = 0x000F
        rpdo[1].raw = -32768
        assert pdo_layout.layout(rpdo).pack(0x000F, -32768) == bytes(rpdo.data)


def test_frames_on_the_wire_are_rpdo_then_sync_answered_by_the_tpdo():
    backend = CanopenBackend(SharedConfig(), canopen_driver())
    spy = can.Bus(interface='virtual', channel=backend.config.channel, ignore_config=True)
    try:
        with backend:
            backend.enable()
            backend.read()
            while spy.recv(0.05) is not None:
                pass
            backend.write_command(1.0, 0.0)
            backend.read()
            frames = []
            deadline = time.monotonic() + 2.0
            while len(frames) < 3 and time.monotonic() < deadline:
                msg = spy.recv(0.1)
                if msg is not None:
                    frames.append(msg)
    finally:
        spy.shutdown()
    code = backend.dac.code(1.0)
    assert [m.arbitration_id for m in frames] == [0x205, 0x080, 0x185]
    assert bytes(frames[0].data) == (0x000F).to_bytes(2, 'little') + code.to_bytes(
        4, 'little', signed=True)
    assert len(frames[1].data) == 0 and len(frames[2].data) == 8


def test_an_external_drive_on_the_bus_is_just_another_node():
    shared = SharedConfig()
    driver = canopen_driver(simulated_drive=False)
    backend = CanopenBackend(shared, driver)
    assert backend.drive is None and backend.fault_menu() is None
    drive = SimulatedDrive402(EDS, 5, FrictionDrivePlant(driver.plant, shared),
                              fine_unit_a=3.0 / 32768, channel=driver.canopen.channel)
    drive.start()
    try:
        with backend:
            backend.enable()
            first = backend.read()
            for _ in range(10):
                backend.write_command(3.0, 0.0)
                backend.read()
            fb = backend.read()
            assert fb.tick == first.tick + 10 and fb.applied_force_n != 0.0
            assert backend.diagnostics()['canopen_drive'] == 'external'
            assert drive.counters['syncs'] == 10
    finally:
        drive.stop()


def test_a_rated_torque_that_differs_from_the_drive_is_refused_and_nothing_stays_open():
    config = axis_config('torque', **{'driver.canopen.rated_torque_mnm': 300})
    backend = CanopenBackend(config.shared, config.driver)
    backend.drive.node.sdo[0x6076].raw = 400           # the drive's own rating
    with pytest.raises(ConfigurationError, match="400 .the drive's 0x6076"):
        backend.open()
    assert not backend.is_open and backend.link.network is None and not backend.drive.running


def test_a_drive_with_another_identity_is_refused():
    backend = CanopenBackend(SharedConfig(), canopen_driver())
    backend.drive.node.sdo[0x1018][2].raw = 0x9999    # a different product code
    with pytest.raises(BackendError, match='identity 0x1018:2'):
        backend.open()
    assert not backend.is_open


def test_realtime_takes_the_latest_answer_and_sends_one_sync_per_cycle():
    shared = SharedConfig(clock_mode='realtime', rate_hz=1000.0)
    with CanopenBackend(shared, canopen_driver()) as backend:
        backend.enable()
        backend.read()
        seen = []
        for k in range(50):
            backend.write_command(0.5, 0.0)
            time.sleep(0.001)
            seen.append(backend.read().tick)
        assert seen == sorted(seen) and seen[-1] == 50
        deadline = time.monotonic() + 2.0
        while backend.drive.counters['syncs'] < 50 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert backend.drive.counters['syncs'] == 50
        assert backend.drive._stored(0x1006) == 1000     # SYNC supervision: the period [us]


def test_realtime_with_a_periodic_sync_counts_the_answers():
    shared = SharedConfig(clock_mode='realtime', rate_hz=500.0)
    with CanopenBackend(shared, canopen_driver(sync_source='periodic')) as backend:
        backend.enable()
        backend.read()
        deadline = time.monotonic() + 5.0
        ticks = []
        while time.monotonic() < deadline and (not ticks or ticks[-1] < 20):
            backend.write_command(0.5, 0.0)     # RPDO only: the SYNC comes on its own
            time.sleep(0.004)
            ticks.append(backend.read().tick)
        assert ticks == sorted(ticks) and ticks[-1] >= 20
        assert backend.drive.counters['syncs'] >= 20 and backend.fault is None


def test_the_interpolation_period_0x60c2():
    assert interpolation_period(1e-3) == (1, -3)
    assert interpolation_period(5e-4) == (5, -4)
    assert interpolation_period(1e-4) == (1, -4)
    assert interpolation_period(2.5e-4) == (25, -5)
    with pytest.raises(ConfigurationError, match='0x60C2'):
        interpolation_period(1.0 / 3000.0)
    with pytest.raises(ConfigurationError, match='0x60C2'):
        CanopenBackend(SharedConfig(rate_hz=3000.0), canopen_driver())
