"""
The cyclic fast path: a PDO's payload as one ``struct.Struct``, built from canopen's mapping.

canopen configures and reads back the PDO mapping; per tick, packing and unpacking through its
``PdoVariable.raw`` costs 6-47 us per PDO on this machine (each access formats a debug string),
against 0.1-0.4 us for a ``struct.Struct`` of the same layout (the measurement that earns this
module its place, ``bench/bench_can.py``). The layout is derived from the read-back mapping,
so it is the drive's, and it is tested against canopen's own decoding of the same bytes
(``test/test_hardware_canopen_backend.py``). CiA 402 maps whole 8/16/32-bit objects,
byte-aligned; anything else is refused.
"""

import struct
from typing import List, Tuple

from canopen.objectdictionary import SIGNED_TYPES
from canopen.pdo.base import PdoMap

_FORMATS = {(8, True): 'b', (16, True): 'h', (32, True): 'i',
            (8, False): 'B', (16, False): 'H', (32, False): 'I'}


def entries(pdo: PdoMap) -> List[Tuple[int, int, int]]:
    """Return the mapped objects of a PDO as ``(index, subindex, length in bits)``."""
    return [(var.index, var.subindex, var.length) for var in pdo]


def layout(pdo: PdoMap) -> struct.Struct:
    """
    Return the little-endian ``struct`` layout of a PDO's mapped objects, in order.

    :raises ValueError: an entry that is not a byte-aligned 8, 16 or 32-bit integer.
    """
    fmt = '<'
    for var in pdo:
        kind = (var.length, var.od.data_type in SIGNED_TYPES)
        if var.offset % 8 or kind not in _FORMATS:
            raise ValueError(f'{pdo.name}: entry 0x{var.index:04X}:{var.subindex} is not a '
                             f'byte-aligned 8/16/32-bit integer')
        fmt += _FORMATS[kind]
    return struct.Struct(fmt)
