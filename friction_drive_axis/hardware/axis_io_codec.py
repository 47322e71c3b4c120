"""
The axis I/O frames as data: a pure codec over a cantools database (no bus, no clock).

Two frames (``config/axis_io.dbc``; names, IDs and signal names from ``can.*``):

* the DAC command (driver -> module): signed DAC code, enable bit, rolling counter and an
  optional CRC-8 checksum;
* the encoder feedback (module -> driver): signed encoder counts, status bits, rolling counter
  and an optional wrapping device timestamp.

Signals carry raw integers (``scaling=False``): the DBC's factor is not used. Counts become
metres with the shared encoder resolution and forces become DAC codes with the one quantiser,
:class:`~friction_drive_axis.core.actuator.ForceDac`, so the CAN path reproduces the simulated
axis bit for bit. The same codec serves both ends (the backend and the simulated module).
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Optional, Sequence, Tuple, Union

import cantools
from cantools.database.can import Database, Message, Signal

from friction_drive_axis.core.actuator import ForceDac
from friction_drive_axis.core.can_config import CanConfig
from friction_drive_axis.core.config import SharedConfig
from friction_drive_axis.core.errors import BackendError, ConfigurationError
from friction_drive_axis.share import config_path

#: the DBC shipped in ``config/`` (used when ``can.dbc_file`` is empty)
SHIPPED_DBC = 'axis_io.dbc'

_STANDARD_ID_MAX = 0x7FF


class FrameError(BackendError):
    """
    A received frame cannot be used (length, checksum or content).

    :param kind: ``'dlc'``, ``'checksum'`` or ``'decode'`` (the diagnostics counter it feeds).
    :param message: one sentence for the log.
    """

    def __init__(self, kind: str, message: str) -> None:
        self.kind = kind
        super().__init__(message)


@dataclass(frozen=True)
class Command:
    """One decoded DAC command frame (raw values as on the wire)."""

    code: int
    enable: bool
    counter: int


@dataclass(frozen=True)
class Sample:
    """One decoded feedback frame; ``counts`` already carry ``counts_sign``."""

    counts: int
    counter: int
    enabled: Optional[bool]          # None: the frame has no enabled bit
    faults: Tuple[str, ...]          # names of the fault bits that are set
    warnings: Tuple[str, ...]        # names of the warning bits that are set
    timestamp: Optional[int]         # raw wrapping device timestamp, None: no such signal


def _crc8_table() -> Tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8 = _crc8_table()


def crc8_sae_j1850(data: bytes) -> int:
    """Return the CRC-8 SAE J1850 of ``data`` (poly 0x1D, init 0xFF, xor-out 0xFF)."""
    crc = 0xFF
    for byte in data:
        crc = _CRC8[crc ^ byte]
    return crc ^ 0xFF


def raw_range(signal: Signal) -> Tuple[int, int]:
    """Return the raw integer range a signal's bits can hold."""
    if signal.is_signed:
        return -(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1
    return 0, (1 << signal.length) - 1


def load_database(dbc_file: str = '') -> Database:
    """
    Load a DBC with cantools (strict: overlapping signals are an error).

    :param dbc_file: path of the DBC; ``''`` = the shipped ``config/axis_io.dbc``.
    :raises ConfigurationError: the file is missing or not a valid DBC.
    """
    try:
        path = Path(dbc_file) if dbc_file else config_path(SHIPPED_DBC)
        return cantools.database.load_file(str(path), database_format='dbc', strict=True)
    except (OSError, cantools.database.Error, ValueError) as err:
        raise ConfigurationError('can.dbc_file', dbc_file, f'a readable DBC file ({err})') from err


class _Frame:
    """One message of the database with the signals the codec uses."""

    def __init__(self, db: Database, frame: str, frame_id: int, role: str) -> None:
        try:
            self.message: Message = db.get_message_by_name(frame)
        except KeyError:
            names = ', '.join(m.name for m in db.messages)
            raise ConfigurationError(f'can.{role}.frame', frame,
                                     f'a frame of the DBC ({names})') from None
        self.role = role
        self.frame_id = self.message.frame_id if frame_id < 0 else frame_id
        self.is_extended = self.message.is_extended_frame or self.frame_id > _STANDARD_ID_MAX
        self.dlc = self.message.length
        self.template = {s.name: 0 for s in self.message.signals}
        self.id_bytes = self.frame_id.to_bytes(4 if self.is_extended else 2, 'little')
        self.checksum_byte: Optional[int] = None

    def signal(self, parameter: str, name: str) -> Signal:
        try:
            return self.message.get_signal_by_name(name)
        except KeyError:
            names = ', '.join(s.name for s in self.message.signals)
            raise ConfigurationError(f'can.{self.role}.{parameter}', name,
                                     f'a signal of {self.message.name} ({names})') from None

    def flag(self, parameter: str, name: str) -> str:
        sig = self.signal(parameter, name)
        if sig.length != 1:
            raise ConfigurationError(f'can.{self.role}.{parameter}', name,
                                     f'a 1-bit signal (it has {sig.length} bits)')
        return name

    def use_checksum(self, name: str) -> None:
        sig = self.signal('checksum_signal', name)
        if sig.length != 8 or sig.is_signed or sig.start % 8 or sig.byte_order != 'little_endian':
            raise ConfigurationError(f'can.{self.role}.checksum_signal', name,
                                     'an unsigned, byte-aligned 8-bit signal')
        self.checksum_byte = sig.start // 8

    def checksum(self, data: Union[bytes, bytearray]) -> int:
        i = self.checksum_byte
        return crc8_sae_j1850(self.id_bytes + bytes(data[:i]) + b'\x00' + bytes(data[i + 1:]))


class AxisIoCodec:
    """
    Encode and decode the command and feedback frames; scale counts and forces.

    :param shared: encoder resolution, DAC and travel (the scaling and the range checks).
    :param can: frame and signal names, IDs, signs, checksum.
    :param database: the cantools database; ``None`` loads ``can.dbc_file``.
    :raises ConfigurationError: a name not in the DBC, or a signal too narrow for the DAC
        range or for the travel at the encoder resolution.
    """

    def __init__(self, shared: SharedConfig, can: CanConfig,
                 database: Optional[Database] = None) -> None:
        self.database = database if database is not None else load_database(can.dbc_file)
        self.dac = ForceDac(shared.dac_bits, shared.current_max_a, shared.force_constant_n_per_a)
        self.resolution_m = shared.encoder.effective[1]
        cc, fc = can.command, can.feedback
        self.dac_sign = cc.dac_sign
        self.counts_sign = fc.counts_sign
        self.checksum_enabled = can.checksum

        cmd = self._cmd = _Frame(self.database, cc.frame, cc.frame_id, 'command')
        self._dac_name = cc.dac_signal
        dac = cmd.signal('dac_signal', cc.dac_signal)
        self._check_fits('command.dac_signal', dac,
                         (self.dac_sign * self.dac.code_min, self.dac_sign * self.dac.code_max),
                         f'the {shared.dac_bits}-bit DAC codes')
        self._enable_name = cmd.flag('enable_signal', cc.enable_signal)
        self._cmd_counter_name = cc.counter_signal
        self.command_counter_modulus = self._counter_modulus(cmd, cc.counter_signal)
        if cc.checksum_signal:
            cmd.use_checksum(cc.checksum_signal)

        fb = self._fb = _Frame(self.database, fc.frame, fc.frame_id, 'feedback')
        if fb.frame_id == cmd.frame_id:
            raise ConfigurationError('can.feedback.frame_id', fb.frame_id,
                                     f"an ID other than the command frame's ({cmd.frame_id})")
        self.feedback_signals = frozenset(s.name for s in fb.message.signals)
        self._counts_name = fc.counts_signal
        counts = fb.signal('counts_signal', fc.counts_signal)
        travel = tuple(self.counts_sign * round(p / self.resolution_m)
                       for p in (shared.position_min_m, shared.position_max_m))
        self._check_fits('feedback.counts_signal', counts, travel,
                         f'the travel [{shared.position_min_m!r}, {shared.position_max_m!r}] m '
                         f'at {self.resolution_m!r} m per count')
        self._counts_range = raw_range(counts)
        self._fb_counter_name = fc.counter_signal
        self.feedback_counter_modulus = self._counter_modulus(fb, fc.counter_signal)
        self._enabled_name = fb.flag('enabled_signal', fc.enabled_signal) \
            if fc.enabled_signal else None
        self._fault_names = tuple(fb.flag('fault_signals', n) for n in fc.fault_signals)
        self._warning_names = tuple(fb.flag('warning_signals', n) for n in fc.warning_signals)
        self._timestamp_name = fc.timestamp_signal or None
        self.timestamp_modulus: Optional[int] = None
        self.timestamp_lsb_s = fc.timestamp_lsb_s
        if self._timestamp_name:
            ts = fb.signal('timestamp_signal', fc.timestamp_signal)
            if ts.is_signed:
                raise ConfigurationError('can.feedback.timestamp_signal', ts.name,
                                         'an unsigned signal')
            self.timestamp_modulus = 1 << ts.length
        if fc.checksum_signal:
            fb.use_checksum(fc.checksum_signal)

    # -- frame identities ----------------------------------------------------------------------
    @property
    def command_id(self) -> int:
        """CAN ID of the command frame."""
        return self._cmd.frame_id

    @property
    def feedback_id(self) -> int:
        """CAN ID of the feedback frame."""
        return self._fb.frame_id

    @property
    def command_extended(self) -> bool:
        """Whether the command frame uses a 29-bit ID."""
        return self._cmd.is_extended

    @property
    def feedback_extended(self) -> bool:
        """Whether the feedback frame uses a 29-bit ID."""
        return self._fb.is_extended

    @property
    def command_dlc(self) -> int:
        """Payload length of the command frame [bytes]."""
        return self._cmd.dlc

    @property
    def feedback_dlc(self) -> int:
        """Payload length of the feedback frame [bytes]."""
        return self._fb.dlc

    # -- scaling -------------------------------------------------------------------------------
    def code_from_force(self, force_n: float) -> int:
        """Return the DAC code the plant would apply for ``force_n`` (no sign, no wire)."""
        return self.dac.code(force_n)

    def position_m(self, counts: int) -> float:
        """Convert encoder counts (sign applied) to metres, exactly as the simulated encoder."""
        return counts * self.resolution_m

    # -- the command frame ---------------------------------------------------------------------
    def encode_command(self, code: int, enable: bool, counter: int) -> bytes:
        """
        Encode one DAC command.

        :param code: DAC code in the plant's sense (``dac_sign`` is applied here).
        :param enable: output enable.
        :param counter: rolling counter (taken modulo the signal's range).
        """
        values = dict(self._cmd.template)
        values[self._dac_name] = self.dac_sign * code
        values[self._enable_name] = 1 if enable else 0
        values[self._cmd_counter_name] = counter % self.command_counter_modulus
        return self._encode(self._cmd, values)

    def decode_command(self, data: Union[bytes, bytearray]) -> Command:
        """
        Decode one DAC command (the module's side).

        :returns: the code in the plant's sense (``dac_sign`` undone), enable and counter.
        :raises FrameError: wrong length, checksum mismatch or an undecodable payload.
        """
        values = self._decode(self._cmd, data)
        return Command(self.dac_sign * int(values[self._dac_name]),
                       bool(values[self._enable_name]), int(values[self._cmd_counter_name]))

    # -- the feedback frame --------------------------------------------------------------------
    def encode_feedback(self, counts: int, counter: int, enabled: bool = False,
                        faults: Sequence[str] = (), warnings: Sequence[str] = (),
                        timestamp: int = 0) -> bytes:
        """
        Encode one feedback frame (the module's side).

        :param counts: encoder counts in the position's sense (``counts_sign`` applied here).
        :param counter: rolling sample counter (taken modulo the signal's range).
        :param enabled: the output was enabled over the period that ended at this sample.
        :param faults: names of the fault bits to set.
        :param warnings: names of the warning bits to set.
        :param timestamp: device timestamp in LSBs (taken modulo the signal's range).
        :raises FrameError: the counts do not fit the signal.
        """
        values = dict(self._fb.template)
        values[self._counts_name] = self.counts_sign * counts
        values[self._fb_counter_name] = counter % self.feedback_counter_modulus
        if self._enabled_name:
            values[self._enabled_name] = 1 if enabled else 0
        for name in tuple(faults) + tuple(warnings):
            if name not in values:
                raise ValueError(f'{name!r} is not a signal of {self._fb.message.name}')
            values[name] = 1
        if self._timestamp_name:
            values[self._timestamp_name] = timestamp % self.timestamp_modulus
        return self._encode(self._fb, values)

    def saturate_counts(self, counts: int) -> int:
        """Clamp counts (position sense) to what the counts signal can carry."""
        lo, hi = self._counts_range
        if self.counts_sign < 0:
            lo, hi = -hi, -lo
        return lo if counts < lo else hi if counts > hi else counts

    def decode_feedback(self, data: Union[bytes, bytearray]) -> Sample:
        """
        Decode one feedback frame.

        :raises FrameError: wrong length, checksum mismatch or an undecodable payload.
        """
        values = self._decode(self._fb, data)
        get = values.get
        return Sample(
            self.counts_sign * int(values[self._counts_name]),
            int(values[self._fb_counter_name]),
            bool(values[self._enabled_name]) if self._enabled_name else None,
            tuple(n for n in self._fault_names if get(n)),
            tuple(n for n in self._warning_names if get(n)),
            int(values[self._timestamp_name]) if self._timestamp_name else None)

    # -- helpers -------------------------------------------------------------------------------
    def _encode(self, frame: _Frame, values: Dict[str, int]) -> bytes:
        try:
            data = frame.message.encode(values, scaling=False, strict=False)
        except (OverflowError, ValueError, cantools.database.EncodeError) as err:
            raise FrameError('encode', f'cannot encode {frame.message.name}: {err}') from err
        if frame.checksum_byte is not None and self.checksum_enabled:
            data = bytearray(data)
            data[frame.checksum_byte] = frame.checksum(data)
            data = bytes(data)
        return data

    def _decode(self, frame: _Frame, data: Union[bytes, bytearray]) -> Dict[str, int]:
        if len(data) != frame.dlc:
            raise FrameError('dlc', f'{frame.message.name} (0x{frame.frame_id:X}) with '
                             f'{len(data)} data bytes, expected {frame.dlc}')
        if frame.checksum_byte is not None and self.checksum_enabled:
            expected = frame.checksum(data)
            if data[frame.checksum_byte] != expected:
                raise FrameError('checksum', f'{frame.message.name} checksum '
                                 f'0x{data[frame.checksum_byte]:02X}, expected 0x{expected:02X}')
        try:
            return frame.message.decode_simple(bytes(data), decode_choices=False, scaling=False)
        except (ValueError, cantools.database.DecodeError) as err:
            raise FrameError('decode', f'cannot decode {frame.message.name}: {err}') from err

    @staticmethod
    def _counter_modulus(frame: _Frame, name: str) -> int:
        sig = frame.signal('counter_signal', name)
        if sig.is_signed or sig.length < 2:
            raise ConfigurationError(f'can.{frame.role}.counter_signal', name,
                                     'an unsigned counter of at least 2 bits')
        return 1 << sig.length

    @staticmethod
    def _check_fits(parameter: str, signal: Signal, values: Tuple[int, int], what: str) -> None:
        lo, hi = raw_range(signal)
        if min(values) < lo or max(values) > hi:
            raise ConfigurationError(f'can.{parameter}', signal.name,
                                     f'a signal wide enough for {what}: raw '
                                     f'{min(values)}..{max(values)} does not fit the '
                                     f'{signal.length}-bit signal ({lo}..{hi})')


# -- documentation: the frame layout table, generated from the DBC -------------------------------
def frame_bits_worst_case(dlc: int, extended: bool = False) -> int:
    """Return the worst-case length of a classic CAN data frame with bit stuffing [bit]."""
    if extended:
        return 8 * dlc + 67 + (54 + 8 * dlc - 1) // 4
    return 8 * dlc + 47 + (34 + 8 * dlc - 1) // 4


def frame_layout_markdown(database: Optional[Database] = None, rate_hz: float = 2000.0,
                          bitrate: int = 1000000) -> str:
    """
    Return the frame layout of a DBC as a markdown table, plus the bus load at ``rate_hz``.

    :param database: the cantools database (default: the shipped DBC).
    :param rate_hz: one frame of each message per servo period.
    :param bitrate: CAN bit rate for the bus-load line.
    """
    db = database if database is not None else load_database()
    lines = ['| frame | ID | DLC | signal | bits | type | unit | meaning |',
             '|---|---|---|---|---|---|---|---|']
    bits = 0
    for msg in db.messages:
        bits += frame_bits_worst_case(msg.length, msg.is_extended_frame)
        for i, sig in enumerate(sorted(msg.signals, key=lambda s: s.start)):
            head = f'{msg.name} | 0x{msg.frame_id:03X} | {msg.length}' if i == 0 else ' | |'
            kind = ('int' if sig.is_signed else 'uint') + str(sig.length)
            if sig.byte_order != 'little_endian':
                kind += ' (big endian)'
            span = f'{sig.start}..{sig.start + sig.length - 1}' if sig.length > 1 \
                else f'{sig.start}'
            comment = (sig.comment or '').replace('|', '/')
            lines.append(f'| {head} | {sig.name} | {span} | {kind} | {sig.unit or ""} '
                         f'| {comment} |')
    load = bits * rate_hz / bitrate
    lines.append('')
    lines.append(f'Worst-case bus load with one frame of each kind per period at {rate_hz:g} Hz '
                 f'and {bitrate / 1e3:g} kbit/s: {bits} bit per period, {100.0 * load:.0f} %.')
    return '\n'.join(lines)
