"""
The axis I/O DBC: loading it, and the frames and signals the parameters name, checked.

Every check raises :class:`~friction_drive_axis.errors.ConfigurationError` naming the
``can.*`` parameter, so a DBC that does not match the parameters fails at construction, not on
the bus: names not in the DBC, flags that are not 1 bit, counters and checksums of the wrong
shape, signals too narrow for the values they must carry.
"""

from pathlib import Path
from typing import Any, Optional, Tuple, Union

import cantools
from cantools.database.can import Database, Message, Signal

from friction_drive_axis.errors import ConfigurationError
from friction_drive_axis.hardware.can.crc import crc8_sae_j1850
from friction_drive_axis.share import config_path

#: the DBC shipped in ``config/`` (used when ``can.dbc_file`` is empty)
SHIPPED_DBC = 'axis_io.dbc'

_STANDARD_ID_MAX = 0x7FF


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


def raw_range(signal: Signal) -> Tuple[int, int]:
    """Return the raw integer range a signal's bits can hold."""
    if signal.is_signed:
        return -(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1
    return 0, (1 << signal.length) - 1


def check_fits(parameter: str, signal: Signal, values: Tuple[int, int], what: str) -> None:
    """
    Check that a signal's raw range holds ``values``.

    :param parameter: the ``can.*`` parameter that named the signal (without ``can.``).
    :param what: what the values are, for the message.
    :raises ConfigurationError: the signal is too narrow.
    """
    lo, hi = raw_range(signal)
    if min(values) < lo or max(values) > hi:
        raise ConfigurationError(f'can.{parameter}', signal.name,
                                 f'a signal wide enough for {what}: raw '
                                 f'{min(values)}..{max(values)} does not fit the '
                                 f'{signal.length}-bit signal ({lo}..{hi})')


class DbcFrame:
    """
    One message of the database with its identity on the wire and the signals the codec uses.

    :param db: the cantools database.
    :param frame: the message name (``can.<role>.frame``).
    :param frame_id: the CAN ID; negative: the DBC's.
    :param role: ``'command'`` or ``'feedback'`` (the parameter group, for messages).
    :raises ConfigurationError: the message is not in the DBC.
    """

    def __init__(self, db: Database, frame: str, frame_id: int, role: str) -> None:
        try:
            self.message: Message = db.get_message_by_name(frame)
        except KeyError:
            names = ', '.join(m.name for m in db.messages)
            raise ConfigurationError(f'can.{role}.frame', frame,
                                     f'a frame of the DBC ({names})') from None
        self.role = role
        #: CAN ID of the frame
        self.frame_id = self.message.frame_id if frame_id < 0 else frame_id
        #: whether the frame uses a 29-bit ID
        self.is_extended = self.message.is_extended_frame or self.frame_id > _STANDARD_ID_MAX
        #: payload length [bytes]
        self.dlc = self.message.length
        self.template = {s.name: 0 for s in self.message.signals}
        self.id_bytes = self.frame_id.to_bytes(4 if self.is_extended else 2, 'little')
        #: index of the checksum byte in the payload, None: no checksum signal
        self.checksum_byte: Optional[int] = None

    def carries(self, msg: Any) -> bool:
        """Tell whether a received ``can.Message`` has this frame's identity (ID and format)."""
        return msg.arbitration_id == self.frame_id and msg.is_extended_id == self.is_extended

    def signal(self, parameter: str, name: str) -> Signal:
        """Return the signal ``name`` that ``can.<role>.<parameter>`` names."""
        try:
            return self.message.get_signal_by_name(name)
        except KeyError:
            names = ', '.join(s.name for s in self.message.signals)
            raise ConfigurationError(f'can.{self.role}.{parameter}', name,
                                     f'a signal of {self.message.name} ({names})') from None

    def flag(self, parameter: str, name: str) -> str:
        """Return ``name`` after checking that it is a 1-bit signal."""
        sig = self.signal(parameter, name)
        if sig.length != 1:
            raise ConfigurationError(f'can.{self.role}.{parameter}', name,
                                     f'a 1-bit signal (it has {sig.length} bits)')
        return name

    def counter_modulus(self, name: str) -> int:
        """Return the modulus of the rolling counter ``name`` (unsigned, at least 2 bits)."""
        sig = self.signal('counter_signal', name)
        if sig.is_signed or sig.length < 2:
            raise ConfigurationError(f'can.{self.role}.counter_signal', name,
                                     'an unsigned counter of at least 2 bits')
        return 1 << sig.length

    def use_checksum(self, name: str) -> None:
        """Make ``name`` (an unsigned, byte-aligned 8-bit signal) the checksum byte."""
        sig = self.signal('checksum_signal', name)
        if sig.length != 8 or sig.is_signed or sig.start % 8 or sig.byte_order != 'little_endian':
            raise ConfigurationError(f'can.{self.role}.checksum_signal', name,
                                     'an unsigned, byte-aligned 8-bit signal')
        self.checksum_byte = sig.start // 8

    def checksum(self, data: Union[bytes, bytearray]) -> int:
        """Return the CRC-8 over the ID bytes and ``data`` with the checksum byte zeroed."""
        i = self.checksum_byte
        return crc8_sae_j1850(self.id_bytes + bytes(data[:i]) + b'\x00' + bytes(data[i + 1:]))
