"""The axis I/O codec on literal bytes: layout, checksum, scaling, range checks, other DBCs."""

from friction_drive_axis.core.config.can import CanConfig, check_can
from friction_drive_axis.core.config.schema import from_flat
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.actuator import ForceDac
from friction_drive_axis.core.plant.encoder import Encoder
from friction_drive_axis.errors import BackendError, ConfigurationError
from friction_drive_axis.hardware.can.codec import AxisIoCodec, Command, FrameError
from friction_drive_axis.hardware.can.crc import crc8_sae_j1850
from friction_drive_axis.hardware.can.dbc import load_database
from friction_drive_axis.hardware.can.layout import frame_bits_worst_case, frame_layout_markdown
import pytest

OTHER_DBC = """VERSION ""
NS_ :
BS_:
BU_: HOST DRIVE
BO_ 2164261378 DRIVE_SETPOINT: 4 HOST
 SG_ Current_Raw : 7|16@0- (1,0) [-32768|32767] "" DRIVE
 SG_ Power_On : 16|1@1+ (1,0) [0|1] "" DRIVE
 SG_ Alive : 24|4@1+ (1,0) [0|15] "" DRIVE
 SG_ Crc : 28|4@1+ (1,0) [0|15] "" DRIVE
BO_ 1056 DRIVE_POSITION: 7 DRIVE
 SG_ Pos_Raw : 0|40@1- (0.001,0) [-549755813.888|549755813.887] "um" HOST
 SG_ Alive_Fb : 40|4@1+ (1,0) [0|15] "" HOST
 SG_ Err : 44|1@1+ (1,0) [0|1] "" HOST
 SG_ Reserved : 48|8@1+ (1,0) [0|255] "" HOST
"""


def codec(shared=None, **can_flat):
    return AxisIoCodec(shared or SharedConfig(), from_flat(CanConfig, can_flat))


def crc8_bitwise(data: bytes) -> int:
    """Independent reference: CRC-8 SAE J1850 one bit at a time."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def test_crc8_matches_the_catalogue_check_value_and_a_bitwise_reference():
    assert crc8_sae_j1850(b'123456789') == 0x4B  # CRC-8/SAE-J1850 check value
    for data in (b'', b'\x00', bytes(range(40)), b'\xff' * 7):
        assert crc8_sae_j1850(data) == crc8_bitwise(data)


def test_crc8_equals_crccheck():
    # the table-driven CRC stays because it is ~18x faster than crccheck per frame
    # (bench/bench_can.py); crccheck, installed with cantools, is the reference
    from crccheck.crc import Crc8SaeJ1850
    for data in (b'', b'123456789', bytes(range(256)), b'\x5a' * 13):
        assert crc8_sae_j1850(data) == Crc8SaeJ1850.calc(data)


def test_command_frame_literal_bytes():
    c = codec()
    data = c.encode_command(-1234, True, 257)
    # DAC -1234 = 0xFFFB2E (int24, little endian), ENABLE bit 24, counter 257 % 256 = 1,
    # CRC over ID 0x201 (01 02) and the payload with the checksum byte zeroed
    assert data == bytes.fromhex('2efbff0101') + bytes([crc8_bitwise(
        bytes.fromhex('0102' + '2efbff010100'))])
    assert data.hex() == '2efbff010198'
    assert c.decode_command(data) == Command(-1234, True, 1)
    assert c.encode_command(0, False, 0)[:5] == bytes(5)
    assert c.command.frame_id == 0x201 and c.command.dlc == 6 and not c.command.is_extended


def test_feedback_frame_literal_bytes():
    c = codec()
    data = bytes.fromhex('fbffffff03037011')
    s = c.decode_feedback(data)
    assert s.counts == -5
    assert s.enabled is True
    assert s.faults == ('FB_FAULT',)
    assert s.warnings == ()
    assert s.counter == 3
    assert s.timestamp == 0x1170
    assert c.encode_feedback(-5, 3, True, ['FB_FAULT'], [], 70000) == data
    warn = c.decode_feedback(bytes.fromhex('00e1f505_18_ff_0000'.replace('_', '')))
    assert warn.counts == 100_000_000 and warn.enabled is False
    # the module zeroed its output / rejected a command: faults by default (issue 13)
    assert warn.faults == ('FB_CMD_TIMEOUT', 'FB_CMD_ERROR') and warn.warnings == ()
    assert warn.counter == 255
    assert c.feedback.frame_id == 0x181 and c.feedback.dlc == 8


def test_wrong_length_and_bad_checksum_are_frame_errors():
    c = codec()
    good = c.encode_command(7, True, 9)
    with pytest.raises(FrameError) as err:
        c.decode_command(good[:-1])
    assert err.value.kind == 'dlc' and isinstance(err.value, BackendError)
    with pytest.raises(FrameError) as err:
        c.decode_feedback(bytes(9))
    assert err.value.kind == 'dlc'
    bad = bytearray(good)
    bad[0] ^= 0x01
    with pytest.raises(FrameError) as err:
        c.decode_command(bytes(bad))
    assert err.value.kind == 'checksum'


def test_checksum_off_writes_zero_and_verifies_nothing():
    c = codec(checksum=False)
    data = c.encode_command(7, True, 9)
    assert data[5] == 0
    assert c.decode_command(data[:5] + b'\x55').code == 7


def test_scaling_is_the_plant_quantisation():
    shared = SharedConfig()
    c = codec(shared)
    dac = ForceDac(shared.dac_bits, shared.current_max_a, shared.force_constant_n_per_a)
    enc = Encoder(*shared.encoder.effective, seed=1)
    for f in (0.0, 1e-4, -2.5, 29.9999, 1e3, -1e3):
        code = c.code_from_force(f)
        assert code == dac.code(f)
        assert c.decode_command(c.encode_command(code, True, 0)).code == code
    for counts in (0, 1, -1, 123_456_789, -(2 ** 31)):
        fb = c.decode_feedback(c.encode_feedback(counts, 0))
        assert fb.counts == counts
        assert c.position_m(fb.counts) == enc.position_m(counts)


def test_full_dac_range_and_signs():
    shared = from_flat(SharedConfig, {'dac_bits': 24})
    c = codec(shared)
    for code in (-(2 ** 23), 2 ** 23 - 1):
        assert c.decode_command(c.encode_command(code, True, 1)).code == code
    with pytest.raises(ConfigurationError, match='can.command.dac_signal'):
        codec(shared, **{'command.dac_sign': -1})   # -(-2^23) needs a 25th bit
    flipped = codec(**{'command.dac_sign': -1, 'feedback.counts_sign': -1})
    data = flipped.encode_command(5, True, 1)
    assert data[:3] == bytes.fromhex('fbffff')      # -5 on the wire
    assert flipped.decode_command(data).code == 5
    fb = flipped.encode_feedback(5, 0)
    assert fb[:4] == bytes.fromhex('fbffffff')
    assert flipped.decode_feedback(fb).counts == 5


def test_counts_signal_must_cover_the_travel_at_the_resolution():
    fine = {'encoder.preset': '1nm'}    # 0.1 nm counts
    ok = from_flat(SharedConfig, fine)  # +-0.1 m = +-1e9 counts: fits int32 (> 2^30 needed)
    assert codec(ok).resolution_m == 0.1e-9
    wide = from_flat(SharedConfig, dict(fine, position_min_m=-0.25, position_max_m=0.25))
    with pytest.raises(ConfigurationError, match='can.feedback.counts_signal.*32-bit'):
        codec(wide)


def test_names_not_in_the_dbc_are_configuration_errors():
    with pytest.raises(ConfigurationError, match='can.command.frame.*AXIS_DAC_CMD'):
        codec(**{'command.frame': 'NOPE'})
    with pytest.raises(ConfigurationError, match='can.feedback.counts_signal'):
        codec(**{'feedback.counts_signal': 'NOPE'})
    with pytest.raises(ConfigurationError, match='1-bit'):
        codec(**{'feedback.fault_signals': ['FB_COUNTER']})
    with pytest.raises(ConfigurationError, match='byte-aligned'):
        codec(**{'command.checksum_signal': 'ENABLE'})
    with pytest.raises(ConfigurationError, match='dbc_file'):
        codec(dbc_file='/nonexistent/axis.dbc')
    with pytest.raises(ConfigurationError, match='frame_id'):
        from_flat(CanConfig, {'command.frame_id': 0x181, 'feedback.frame_id': 0x181})


def test_ids_are_parameters_and_extended_ids_cover_four_id_bytes():
    c = codec(**{'command.frame_id': 0x18FF0102, 'feedback.frame_id': 0x281})
    assert c.command.frame_id == 0x18FF0102 and c.command.is_extended
    assert c.feedback.frame_id == 0x281 and not c.feedback.is_extended
    data = c.encode_command(1, True, 2)
    assert data[5] == crc8_bitwise(bytes.fromhex('0201ff18') + data[:5] + b'\x00')


def test_another_modules_dbc_through_parameters_only(tmp_path):
    """Big-endian 16-bit DAC, 4-bit counters, 40-bit counts, no timestamp, no checksum."""
    path = tmp_path / 'drive.dbc'
    path.write_text(OTHER_DBC)
    flat = {'dbc_file': str(path), 'checksum': False,
            'command.frame': 'DRIVE_SETPOINT', 'command.dac_signal': 'Current_Raw',
            'command.enable_signal': 'Power_On', 'command.counter_signal': 'Alive',
            'command.checksum_signal': '',
            'feedback.frame': 'DRIVE_POSITION', 'feedback.counts_signal': 'Pos_Raw',
            'feedback.counter_signal': 'Alive_Fb', 'feedback.enabled_signal': '',
            'feedback.fault_signals': ['Err'], 'feedback.warning_signals': [],
            'feedback.timestamp_signal': ''}
    shared = from_flat(SharedConfig, {'encoder.preset': '1nm', 'position_min_m': -5.0,
                                      'position_max_m': 5.0})
    c = codec(shared, **flat)
    assert c.command.is_extended and c.command.frame_id == 2164261378 & 0x1FFFFFFF
    assert c.command_counter_modulus == 16 and c.feedback_counter_modulus == 16
    data = c.encode_command(-2, True, 17)
    assert data == bytes.fromhex('fffe0101')     # big endian int16, Power_On, Alive 1
    assert c.decode_command(data).code == -2
    fb = c.decode_feedback(bytes.fromhex('00e40b5402' '1b' '00'))   # 1e10 counts = 1 m
    assert fb.counts == 10_000_000_000 and fb.counter == 11 and fb.faults == ('Err',)
    assert fb.enabled is None and fb.timestamp is None
    assert c.position_m(fb.counts) == 10_000_000_000 * 0.1e-9


def test_lockstep_clock_needs_a_lockstep_module():
    check_can('realtime', from_flat(CanConfig, {'mode': 'free_running'}))
    check_can('lockstep', CanConfig())
    with pytest.raises(ConfigurationError, match='can.mode'):
        check_can('lockstep', from_flat(CanConfig, {'mode': 'free_running'}))


def test_layout_table_is_generated_from_the_dbc():
    db = load_database()
    table = frame_layout_markdown(db, rate_hz=2000.0, bitrate=1000000)
    for msg in db.messages:
        assert f'| {msg.name} | 0x{msg.frame_id:03X} | {msg.length} |' in table
        for sig in msg.signals:
            assert f'| {sig.name} |' in table
    assert '| ENC_COUNTS | 0..31 | int32 |' in table
    # worst-case stuffed lengths of standard frames: 6 bytes 115 bit, 8 bytes 135 bit
    assert frame_bits_worst_case(6) == 115 and frame_bits_worst_case(8) == 135
    assert '250 bit per period, 50 %' in table
