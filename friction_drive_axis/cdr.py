"""
The CDR wire form of ``sensor_msgs/JointState`` (and ``rosgraph_msgs/Clock``), fast.

Every per-tick topic of the axis is a JointState: joint_states, joint_command, setpoint and
controller_state. rclpy's generic serialiser costs 70-130 us per message here and mcap_ros2's
generic decoder ~20 us (~50 us for a 15-value controller_state), which would cap the lockstep
loop and the bag analysis far below their goals; the nodes publish and subscribe these topics as
serialised bytes (``publish(bytes)``, ``raw=True``) and the bag reader slices them, through this
one codec (a few microseconds). The bytes are exactly what rmw_fastrtps writes: plain CDR
(XCDR1), little endian (encapsulation ``00 01 00 00``), 4-byte alignment for counts and
strings, 8-byte alignment for doubles, both counted from the end of the encapsulation header::

    stamp.sec int32, stamp.nanosec uint32, frame_id string,
    name string[], position float64[], velocity float64[], effort float64[]

so every other reader -- rclpy, a recorder, ``ros2 topic echo``, rosbags -- sees ordinary
messages. The tests compare the bytes with rclpy's serialiser and mcap_ros2's decoder. ROS-free.
"""

import struct
from typing import NamedTuple, Optional, Sequence, Tuple

from friction_drive_axis.errors import MessageError
from friction_drive_axis.timebase import NS_PER_S

#: plain CDR, little endian (what rmw_fastrtps writes on x86)
ENCAPSULATION_LE = b'\x00\x01\x00\x00'
_ENDIAN = {b'\x00\x01': '<', b'\x00\x00': '>'}


# -- encoding ---------------------------------------------------------------------------------
def _pad(offset: int, align: int) -> int:
    return (-offset) % align


def _encode_string(text: str, offset: int) -> Tuple[bytes, int]:
    """Return the CDR bytes of a string starting at a 4-aligned ``offset``, and the new offset."""
    raw = text.encode('utf-8') + b'\x00'
    return struct.pack('<I', len(raw)) + raw, offset + 4 + len(raw)


def encode_names(names: Sequence[str], frame_id: str = '') -> Tuple[bytes, int]:
    """Return the CDR bytes from ``frame_id`` through ``name`` (body offset 8), and the end."""
    out, offset = _encode_string(frame_id, 8)
    pad = _pad(offset, 4)
    out += b'\x00' * pad + struct.pack('<I', len(names))
    offset += pad + 4
    for name in names:
        pad = _pad(offset, 4)
        chunk, offset = _encode_string(name, offset + pad)
        out += b'\x00' * pad + chunk
    return out, offset


def _double_sequence(values: Sequence[float], offset: int) -> Tuple[bytes, int]:
    pad = _pad(offset, 4)
    out = b'\x00' * pad + struct.pack('<I', len(values))
    offset += pad + 4
    if values:
        pad = _pad(offset, 8)
        out += b'\x00' * pad + struct.pack(f'<{len(values)}d', *values)
        offset += pad + 8 * len(values)
    return out, offset


class JointStateEncoder:
    """
    Encode JointStates whose ``name`` (and ``frame_id``) never change, e.g. one joint per tick.

    :param names: the joint names (controller_state: the field names).
    :param frame_id: header frame id.
    """

    def __init__(self, names: Sequence[str], frame_id: str = '') -> None:
        self._middle, self._offset = encode_names(names, frame_id)
        self._tails = {}

    def _tail(self, lengths: Tuple[int, int, int]) -> struct.Struct:
        # layout of the three double sequences after the names, for these lengths
        fmt = '<'
        offset = self._offset
        for n in lengths:
            pad = _pad(offset, 4)
            fmt += f'{pad}xI'
            offset += pad + 4
            if n:
                pad = _pad(offset, 8)
                fmt += f'{pad}x{n}d'
                offset += pad + 8 * n
        return struct.Struct(fmt)

    def encode(self, t_ns: int, position: Sequence[float] = (), velocity: Sequence[float] = (),
               effort: Sequence[float] = ()) -> bytes:
        """Return the serialised message stamped ``t_ns`` [ns]."""
        lengths = (len(position), len(velocity), len(effort))
        tail = self._tails.get(lengths)
        if tail is None:
            tail = self._tails[lengths] = self._tail(lengths)
        sec, nanosec = divmod(t_ns, NS_PER_S)
        return (ENCAPSULATION_LE + struct.pack('<iI', sec, nanosec) + self._middle
                + tail.pack(lengths[0], *position, lengths[1], *velocity, lengths[2], *effort))


def encode_joint_state(t_ns: int, names: Sequence[str], position: Sequence[float] = (),
                       velocity: Sequence[float] = (), effort: Sequence[float] = (),
                       frame_id: str = '') -> bytes:
    """Return one serialised JointState (the general form of :class:`JointStateEncoder`)."""
    return JointStateEncoder(names, frame_id).encode(t_ns, position, velocity, effort)


def encode_clock(t_ns: int) -> bytes:
    """Return a serialised ``rosgraph_msgs/Clock`` at ``t_ns``."""
    sec, nanosec = divmod(t_ns, NS_PER_S)
    return ENCAPSULATION_LE + struct.pack('<iI', sec, nanosec)


# -- decoding ---------------------------------------------------------------------------------
class JointStateData(NamedTuple):
    """A decoded JointState (stamp in integer nanoseconds, arrays as tuples)."""

    stamp_ns: int
    frame_id: str
    name: Tuple[str, ...]
    position: Tuple[float, ...]
    velocity: Tuple[float, ...]
    effort: Tuple[float, ...]


_U32 = {'<': struct.Struct('<I'), '>': struct.Struct('>I')}
_STAMP = {'<': struct.Struct('<iI'), '>': struct.Struct('>iI')}


def _string(data: bytes, off: int, u32: struct.Struct) -> Tuple[str, int]:
    off += -(off - 4) % 4
    (n,) = u32.unpack_from(data, off)
    off += 4
    return data[off:off + n - 1].decode('utf-8') if n else '', off + n


class JointStateDecoder:
    """
    Decodes serialized JointStates; use one per topic.

    A topic's messages nearly always share one layout (same frame_id, names and array lengths).
    After a message has been decoded field by field, its layout is compiled into a single
    ``struct`` format; the next messages whose bytes up to the first array match are unpacked
    with that one call (array lengths checked), everything else takes the field-by-field path.
    """

    def __init__(self) -> None:
        self._prefix = b''
        self._layout: Optional[struct.Struct] = None
        self._counts: Tuple[int, int, int] = (0, 0, 0)
        self._frame_id = ''
        self._names: Tuple[str, ...] = ()
        self._order = ''

    def __call__(self, data: bytes) -> JointStateData:
        """
        Decode one message.

        :raises MessageError: for a buffer that is too short or not CDR.
        """
        layout = self._layout
        if layout is not None and data[12:12 + len(self._prefix)] == self._prefix \
                and len(data) >= layout.size + 4 and data[1] & 1 == (self._order == '<'):
            values = layout.unpack_from(data, 4)
            npos, nvel, neff = self._counts
            i = 3 + npos
            j = i + 1 + nvel
            if values[2] == npos and values[i] == nvel and values[j] == neff:
                return JointStateData(values[0] * NS_PER_S + values[1], self._frame_id,
                                      self._names, values[3:i], values[i + 1:j],
                                      values[j + 1:j + 1 + neff])
        return self._slow(data)

    def _slow(self, data: bytes) -> JointStateData:
        if len(data) < 16 or data[0] != 0:
            raise MessageError('not a CDR-encoded JointState')
        order = '<' if data[1] & 1 else '>'
        u32 = _U32[order]
        try:
            sec, nanosec = _STAMP[order].unpack_from(data, 4)
            frame_id, off = _string(data, 12, u32)
            off += -(off - 4) % 4
            (count,) = u32.unpack_from(data, off)
            off += 4
            names = []
            for _ in range(count):
                name, off = _string(data, off, u32)
                names.append(name)
            prefix_end = off
            fmt = f'{order}iI'
            at = 12
            arrays = []
            for _ in range(3):
                off += -(off - 4) % 4
                (n,) = u32.unpack_from(data, off)
                fmt += f'{off - at}xI'
                off += 4
                at = off
                if n:
                    off += -(off - 4) % 8
                    fmt += f'{off - at}x{n}d'
                    arrays.append(struct.unpack_from(f'{order}{n}d', data, off))
                    off += 8 * n
                    at = off
                else:
                    arrays.append(())
        except struct.error as err:
            raise MessageError(f'truncated JointState: {err}') from None
        self._prefix = data[12:prefix_end]
        self._layout = struct.Struct(fmt)
        self._counts = tuple(len(a) for a in arrays)
        self._frame_id, self._names, self._order = frame_id, tuple(names), order
        return JointStateData(sec * NS_PER_S + nanosec, frame_id, tuple(names), *arrays)


def decode_joint_state(data: bytes) -> JointStateData:
    """Decode one serialized JointState (see :class:`JointStateDecoder`)."""
    return JointStateDecoder()(data)


_F64 = {'<': struct.Struct('<d').unpack_from, '>': struct.Struct('>d').unpack_from}


def decode_first(data: bytes, field: int) -> Tuple[int, Optional[float]]:
    """
    Return ``(stamp_ns, value)`` with element 0 of one array of a serialised JointState.

    ``field``: 0 = position, 1 = velocity, 2 = effort; the value is None when that array is
    empty. The per-tick fast path: names are skipped, not decoded.

    :raises MessageError: not plain CDR, or truncated.
    """
    endian = _ENDIAN.get(data[:2])
    if endian is None:
        raise MessageError(f'unsupported CDR encapsulation {bytes(data[:4]).hex()}')
    u32 = _U32[endian].unpack_from
    try:
        sec, nanosec = _STAMP[endian].unpack_from(data, 4)
        offset = 12 + u32(data, 12)[0] + 4   # frame_id; offsets below are absolute (+4)
        offset += (-offset) % 4
        count = u32(data, offset)[0]
        offset += 4
        for _ in range(count):
            offset += (-offset) % 4
            offset += 4 + u32(data, offset)[0]
        for index in range(field + 1):
            offset += (-offset) % 4
            count = u32(data, offset)[0]
            offset += 4
            if count:
                offset += (-(offset - 4)) % 8
                if index == field:
                    return sec * NS_PER_S + nanosec, _F64[endian](data, offset)[0]
                offset += 8 * count
    except struct.error as err:
        raise MessageError(f'malformed JointState: {err}') from None
    return sec * NS_PER_S + nanosec, None
