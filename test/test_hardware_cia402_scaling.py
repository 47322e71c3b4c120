"""CiA 402 target scaling against the DAC model, the eq. 8/9 statement, canopen.* refusals."""

import math

from canopen_helpers import canopen_driver
from friction_drive_axis.core.config.canopen import CanopenConfig, check_canopen
from friction_drive_axis.core.config.driver import check_driver, split_fault
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.design import dac_force_increment_n, minimum_stiffness_n_per_m
from friction_drive_axis.core.plant.actuator import ForceDac
from friction_drive_axis.errors import ConfigurationError
from friction_drive_axis.hardware.cia402.backend import CanopenBackend
from friction_drive_axis.hardware.cia402.scaling import (force_resolution, per_mille_force_n,
                                                         TargetScaling)
import pytest

K_T = 110e6


def test_per_mille_of_a_30_n_rating_is_30_mn_and_the_16_bit_dac_model_refuses_it():
    s = TargetScaling.per_mille(300, 0.01)   # 0.3 N m over a 10 mm roller: 30 N rated
    assert (s.index, s.subindex, s.type_name) == (0x6071, 0, 'int16')
    assert s.force_per_code_n == pytest.approx(0.030, rel=1e-12)
    with pytest.raises(ConfigurationError, match=r'3\.072 A with dac_bits 11') as err:
        s.check_against(ForceDac(16, 3.0, 10.0))
    assert err.value.field == 'current_max_a'
    s.check_against(ForceDac(11, 3.072, 10.0))   # the 11-bit DAC it amounts to


def test_a_manufacturer_current_object_in_dac_units_is_the_16_bit_dac():
    s = TargetScaling.current(0x2000, 0, 'int32', 3.0 / 32768, 10.0)
    s.check_against(ForceDac(16, 3.0, 10.0))
    assert s.force_per_code_n == ForceDac(16, 3.0, 10.0).lsb_n
    with pytest.raises(ConfigurationError, match='dac_bits'):
        TargetScaling.current(0x2000, 0, 'int16', 3.0 / 2 ** 23, 10.0).check_against(
            ForceDac(24, 3.0, 10.0))   # an INT16 cannot carry a 24-bit code range


def test_the_force_resolution_follows_eqs_8_and_9_and_warns_below_14_bits():
    dac11 = ForceDac(11, 3.072, 10.0)
    per_mille = force_resolution(TargetScaling.per_mille(300, 0.01), dac11, K_T)
    assert per_mille.force_per_code_n == pytest.approx(0.03)
    # eq. 8 with the equivalent resolution gives the step back; eq. 9 the stiffness
    assert dac_force_increment_n(2 * dac11.force_max_n, per_mille.equivalent_bits) == \
        pytest.approx(0.03, rel=1e-12)
    assert per_mille.equivalent_bits == pytest.approx(11.0)
    assert per_mille.stiffness_needed_n_per_m == pytest.approx(
        minimum_stiffness_n_per_m(2 * dac11.force_max_n, 11, 1e-9))
    assert per_mille.deformation_m == pytest.approx(0.03 / K_T)
    assert per_mille.coarse and 'coarser than the 14 bits' in per_mille.statement
    assert '30 mN' in per_mille.statement and '11.0-bit' in per_mille.statement
    fine = force_resolution(TargetScaling.current(0x2000, 0, 'int32', 3.0 / 32768, 10.0),
                            ForceDac(16, 3.0, 10.0), K_T)
    assert fine.equivalent_bits == pytest.approx(16.0) and not fine.coarse
    assert 'coarser' not in fine.statement


def test_torque_actual_per_mille_in_newton():
    assert per_mille_force_n(100, 300, 0.01) == pytest.approx(3.0)
    assert math.copysign(1, per_mille_force_n(-1, 300, 0.01)) == -1


def test_the_backend_refuses_a_target_the_dac_model_does_not_match():
    with pytest.raises(ConfigurationError, match='current_max_a'):
        CanopenBackend(SharedConfig(), canopen_driver(target='torque'))
    b = CanopenBackend(SharedConfig(dac_bits=11, current_max_a=3.072),
                       canopen_driver(target='torque'))
    assert b.resolution.coarse and b.diagnostics()['canopen_target'] == '0x6071'


def test_the_backend_warns_of_a_coarse_target(caplog):
    with caplog.at_level('WARNING', logger='friction_drive_axis.hardware.cia402.backend'):
        CanopenBackend(SharedConfig(dac_bits=11, current_max_a=3.072),
                       canopen_driver(target='torque'))
    assert any('coarser than the 14 bits' in r.getMessage() for r in caplog.records)


def test_a_simulated_drive_needs_the_virtual_bus_and_a_bus_that_fits_the_cycle():
    with pytest.raises(ConfigurationError, match='simulated_drive'):
        CanopenBackend(SharedConfig(), canopen_driver(interface='socketcan'))
    slow = canopen_driver(interface='socketcan', simulated_drive=False, bitrate=125000)
    with pytest.raises(ConfigurationError, match='bitrate'):
        CanopenBackend(SharedConfig(), slow)


def test_realtime_rate_is_limited_by_the_drives_minimum_sync_period():
    cfg = CanopenConfig()
    check_canopen(SharedConfig(clock_mode='realtime', rate_hz=1000.0), cfg)
    with pytest.raises(ConfigurationError, match='1000 Hz') as err:
        check_canopen(SharedConfig(clock_mode='realtime', rate_hz=2000.0), cfg)
    assert err.value.field == 'rate_hz'
    check_canopen(SharedConfig(clock_mode='realtime', rate_hz=2000.0),
                  cfg.replace(min_cycle_s=5e-4))
    check_canopen(SharedConfig(rate_hz=2000.0), cfg)   # lockstep: no wall-clock SYNC period
    with pytest.raises(ConfigurationError, match='sync_source'):
        check_canopen(SharedConfig(), cfg.replace(sync_source='periodic'))
    shared = SharedConfig(clock_mode='realtime', rate_hz=2000.0)
    with pytest.raises(ConfigurationError, match='rate_hz'):
        check_driver(shared, canopen_driver())


def test_canopen_section_refusals():
    with pytest.raises(ConfigurationError, match='heartbeat_timeout_s'):
        CanopenConfig(heartbeat_ms=500, heartbeat_timeout_s=0.4)
    with pytest.raises(ConfigurationError, match='node_id'):
        CanopenConfig(node_id=128)
    with pytest.raises(ConfigurationError, match='target_index'):
        CanopenConfig(target_index=0x6071)
    with pytest.raises(ConfigurationError, match='channel'):
        CanopenConfig(channel=' ')


def test_fault_text_is_name_and_value():
    assert split_fault('') == ('', '') and split_fault('none') == ('', '')
    assert split_fault(' emcy  0x2310 ') == ('emcy', '0x2310')
    assert split_fault('sdo_abort 0x1A00:3 0x06040041') == ('sdo_abort', '0x1A00:3 0x06040041')
    with pytest.raises(ConfigurationError, match='NAME'):
        split_fault('EMCY 0x2310')
