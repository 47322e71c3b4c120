"""
The axis I/O frames as data: a pure codec over a cantools database (no bus, no clock).

Two frames (``config/axis_io.dbc``; names, IDs and signal names from ``can.*``):

* the DAC command (driver -> module): signed DAC code, enable bit, rolling counter and an
  optional CRC-8 checksum;
* the encoder feedback (module -> driver): signed encoder counts, status bits, rolling counter
  and an optional wrapping device timestamp.

Signals carry raw integers (``scaling=False``): the DBC's factor is not used. Counts become
metres with the shared encoder resolution and forces become DAC codes with the one quantiser,
:class:`~friction_drive_axis.core.plant.actuator.ForceDac`, so the CAN path reproduces the
simulated axis bit for bit. The same codec serves both ends (the backend and the simulated module).
Loading the DBC and checking it against the parameters is
:mod:`~friction_drive_axis.hardware.can.dbc`; the checksum is
:mod:`~friction_drive_axis.hardware.can.crc`.
"""

from dataclasses import dataclass
from typing import Dict, Optional, Sequence, Tuple, Union

import cantools
from cantools.database.can import Database

from friction_drive_axis.core.config.can import CanConfig
from friction_drive_axis.core.config.shared import SharedConfig
from friction_drive_axis.core.plant.actuator import ForceDac
from friction_drive_axis.errors import BackendError, ConfigurationError
from friction_drive_axis.hardware.can.dbc import check_fits, DbcFrame, load_database, raw_range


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

        #: the command frame: ``frame_id``, ``is_extended``, ``dlc`` on the wire
        cmd = self.command = DbcFrame(self.database, cc.frame, cc.frame_id, 'command')
        self._dac_name = cc.dac_signal
        dac = cmd.signal('dac_signal', cc.dac_signal)
        check_fits('command.dac_signal', dac,
                   (self.dac_sign * self.dac.code_min, self.dac_sign * self.dac.code_max),
                   f'the {shared.dac_bits}-bit DAC codes')
        self._enable_name = cmd.flag('enable_signal', cc.enable_signal)
        self._cmd_counter_name = cc.counter_signal
        self.command_counter_modulus = cmd.counter_modulus(cc.counter_signal)
        if cc.checksum_signal:
            cmd.use_checksum(cc.checksum_signal)

        #: the feedback frame, likewise
        fb = self.feedback = DbcFrame(self.database, fc.frame, fc.frame_id, 'feedback')
        if fb.frame_id == cmd.frame_id:
            raise ConfigurationError('can.feedback.frame_id', fb.frame_id,
                                     f"an ID other than the command frame's ({cmd.frame_id})")
        self.feedback_signals = frozenset(s.name for s in fb.message.signals)
        self._counts_name = fc.counts_signal
        counts = fb.signal('counts_signal', fc.counts_signal)
        travel = tuple(self.counts_sign * round(p / self.resolution_m)
                       for p in (shared.position_min_m, shared.position_max_m))
        check_fits('feedback.counts_signal', counts, travel,
                   f'the travel [{shared.position_min_m!r}, {shared.position_max_m!r}] m '
                   f'at {self.resolution_m!r} m per count')
        self._counts_range = raw_range(counts)
        self._fb_counter_name = fc.counter_signal
        self.feedback_counter_modulus = fb.counter_modulus(fc.counter_signal)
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

    @property
    def fault_names(self) -> Tuple[str, ...]:
        """Return the feedback's fault bits (``can.feedback.fault_signals``)."""
        return self._fault_names

    @property
    def command_has_checksum(self) -> bool:
        """Tell whether command frames carry a checksum that is written and verified."""
        return self.command.checksum_byte is not None and self.checksum_enabled

    def corrupt_command_checksum(self, data: Union[bytes, bytearray]) -> bytes:
        """Return a command payload with every bit of its checksum flipped (fault injection)."""
        out = bytearray(data)
        i = self.command.checksum_byte
        if i is not None and i < len(out):
            out[i] ^= 0xFF
        return bytes(out)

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
        values = dict(self.command.template)
        values[self._dac_name] = self.dac_sign * code
        values[self._enable_name] = 1 if enable else 0
        values[self._cmd_counter_name] = counter % self.command_counter_modulus
        return self._encode(self.command, values)

    def decode_command(self, data: Union[bytes, bytearray]) -> Command:
        """
        Decode one DAC command (the module's side).

        :returns: the code in the plant's sense (``dac_sign`` undone), enable and counter.
        :raises FrameError: wrong length, checksum mismatch or an undecodable payload.
        """
        values = self._decode(self.command, data)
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
        values = dict(self.feedback.template)
        values[self._counts_name] = self.counts_sign * counts
        values[self._fb_counter_name] = counter % self.feedback_counter_modulus
        if self._enabled_name:
            values[self._enabled_name] = 1 if enabled else 0
        for name in tuple(faults) + tuple(warnings):
            if name not in values:
                raise ValueError(f'{name!r} is not a signal of {self.feedback.message.name}')
            values[name] = 1
        if self._timestamp_name:
            values[self._timestamp_name] = timestamp % self.timestamp_modulus
        return self._encode(self.feedback, values)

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
        values = self._decode(self.feedback, data)
        get = values.get
        return Sample(
            self.counts_sign * int(values[self._counts_name]),
            int(values[self._fb_counter_name]),
            bool(values[self._enabled_name]) if self._enabled_name else None,
            tuple(n for n in self._fault_names if get(n)),
            tuple(n for n in self._warning_names if get(n)),
            int(values[self._timestamp_name]) if self._timestamp_name else None)

    # -- helpers -------------------------------------------------------------------------------
    def _encode(self, frame: DbcFrame, values: Dict[str, int]) -> bytes:
        try:
            data = frame.message.encode(values, scaling=False, strict=False)
        except (OverflowError, ValueError, cantools.database.EncodeError) as err:
            raise FrameError('encode', f'cannot encode {frame.message.name}: {err}') from err
        if frame.checksum_byte is not None and self.checksum_enabled:
            data = bytearray(data)
            data[frame.checksum_byte] = frame.checksum(data)
            data = bytes(data)
        return data

    def _decode(self, frame: DbcFrame, data: Union[bytes, bytearray]) -> Dict[str, int]:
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
