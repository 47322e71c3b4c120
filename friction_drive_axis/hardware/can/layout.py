"""
The axis I/O frames for people: frame lengths on the wire and the layout table of a DBC.

:func:`frame_bits_worst_case` also sizes the bus load the CAN backend checks at construction.
"""

from typing import Optional

from cantools.database.can import Database

from friction_drive_axis.hardware.can.dbc import load_database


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
