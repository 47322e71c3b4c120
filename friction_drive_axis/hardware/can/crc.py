"""The CRC-8 SAE J1850 that guards the axis I/O frames (table-driven, pure)."""

from typing import Tuple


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
