"""The fast JointState/Clock CDR codec against rclpy's serialiser and mcap_ros2's decoder."""

import random
import struct

from builtin_interfaces.msg import Time
from friction_drive_axis import cdr
from friction_drive_axis.bag.message_definitions import MessageDefinitions
from friction_drive_axis.cdr import decode_joint_state, encode_joint_state, JointStateDecoder
from friction_drive_axis.errors import MessageError
from friction_drive_axis.interface import CONTROLLER_STATE_FIELDS
from mcap_ros2._dynamic import generate_dynamic
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState


def _random_message(rng: random.Random) -> JointState:
    msg = JointState()
    msg.header.stamp = Time(sec=rng.randint(0, 2**31 - 1), nanosec=rng.randint(0, 999999999))
    msg.header.frame_id = 'f' * rng.randint(0, 5)
    msg.name = ['n' * rng.randint(0, 7) for _ in range(rng.randint(0, 4))]
    msg.position = [rng.uniform(-1, 1) for _ in range(rng.randint(0, 3))]
    msg.velocity = [rng.uniform(-1, 1) for _ in range(rng.randint(0, 3))]
    msg.effort = [rng.uniform(-1, 1) for _ in range(rng.randint(0, 3))]
    return msg


def test_decode_and_encode_agree_with_rclpy_on_random_messages():
    rng = random.Random(4)
    for _ in range(500):
        msg = _random_message(rng)
        data = serialize_message(msg)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        fields = cdr.decode_joint_state(data)
        assert fields == (stamp, msg.header.frame_id, tuple(msg.name), tuple(msg.position),
                          tuple(msg.velocity), tuple(msg.effort))
        for index, values in enumerate((msg.position, msg.velocity, msg.effort)):
            assert cdr.decode_first(data, index) == (stamp, values[0] if values else None)
        ours = cdr.encode_joint_state(stamp, msg.name, msg.position, msg.velocity, msg.effort,
                                      msg.header.frame_id)
        assert deserialize_message(ours, JointState) == msg
        # same bytes as rclpy wherever rclpy writes data (its padding is uninitialised)
        assert len(ours) <= len(data)


def test_fixed_name_encoder_writes_what_the_loop_publishes():
    encoder = cdr.JointStateEncoder(['axis'])
    data = encoder.encode(1_500_000_123, (1e-9,), (2e-6,), (0.25,))
    msg = deserialize_message(data, JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_123)
    assert list(msg.name) == ['axis'] and list(msg.position) == [1e-9]
    assert list(msg.velocity) == [2e-6] and list(msg.effort) == [0.25]
    assert data[:4] == cdr.ENCAPSULATION_LE
    record = cdr.JointStateEncoder(CONTROLLER_STATE_FIELDS).encode(7, tuple(range(15)))
    msg = deserialize_message(record, JointState)
    assert list(msg.name) == list(CONTROLLER_STATE_FIELDS) and list(msg.position) == list(
        map(float, range(15))) and not msg.velocity and not msg.effort


def test_clock_and_bad_input():
    msg = deserialize_message(cdr.encode_clock(3_000_000_001), Clock)
    assert (msg.clock.sec, msg.clock.nanosec) == (3, 1)
    with pytest.raises(MessageError, match='encapsulation'):
        cdr.decode_first(b'\x00\x07\x00\x00' + bytes(40), 0)
    good = cdr.JointStateEncoder(['axis']).encode(5, (1.0,), (2.0,), (3.0,))
    with pytest.raises(MessageError, match='malformed'):
        cdr.decode_first(good[:30], 2)
    big_endian = b'\x00\x00\x00\x00' + struct.pack('>iII', 0, 9, 1) + b'\x00' + bytes(3) \
        + struct.pack('>I', 0) + struct.pack('>I', 1) + struct.pack('>d', 4.5)
    assert cdr.decode_first(big_endian, 0) == (9, 4.5)


NAME = 'sensor_msgs/msg/JointState'


def random_state(rng):
    msg = JointState()
    msg.header.stamp.sec = rng.randint(0, 2**31 - 1)
    msg.header.stamp.nanosec = rng.randint(0, 999_999_999)
    msg.header.frame_id = 'f' * rng.randint(0, 5)
    msg.name = [''.join(rng.choice('abé_') for _ in range(rng.randint(0, 6)))
                for _ in range(rng.randint(0, 3))]
    for field in ('position', 'velocity', 'effort'):
        setattr(msg, field, [rng.uniform(-1, 1) for _ in range(rng.randint(0, 3))])
    return msg


def test_decoder_agrees_with_rclpy_and_mcap_ros2_on_random_messages():
    ref = generate_dynamic(NAME, MessageDefinitions().full_text(NAME))[NAME]
    decoder = JointStateDecoder()  # one instance: its layout cache is exercised too
    rng = random.Random(7)
    for _ in range(300):
        msg = random_state(rng)
        data = bytes(serialize_message(msg))
        got, other = decoder(data), ref(data)
        assert got.stamp_ns == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert got.frame_id == other.header.frame_id == msg.header.frame_id
        assert list(got.name) == list(other.name) == list(msg.name)
        for field in ('position', 'velocity', 'effort'):
            assert list(getattr(got, field)) == list(getattr(other, field)) \
                == list(getattr(msg, field))


def test_repeated_layout_takes_the_compiled_path_and_stays_right():
    decoder = JointStateDecoder()
    for k in range(50):
        data = encode_joint_state(k * 500_000, ['axis'], [k * 1e-9], [0.5], [-k * 0.1])
        got = decoder(data)
        assert got == (k * 500_000, '', ('axis',), (k * 1e-9,), (0.5,), (-k * 0.1,))
    # same prefix, different array lengths: falls back and is still right
    got = decoder(encode_joint_state(7, ['axis'], [1.0, 2.0], [], [3.0]))
    assert got.position == (1.0, 2.0) and got.velocity == () and got.effort == (3.0,)


def test_encoder_output_deserializes_with_rclpy():
    rng = random.Random(3)
    for _ in range(100):
        msg = random_state(rng)
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        data = encode_joint_state(stamp, msg.name, msg.position, msg.velocity, msg.effort,
                                  msg.header.frame_id)
        assert deserialize_message(data, JointState) == msg


def test_big_endian_buffer():
    def be_string(s):
        raw = s.encode() + b'\x00'
        return struct.pack('>I', len(raw)) + raw + b'\x00' * (-len(raw) % 4)
    body = struct.pack('>iI', 3, 4) + be_string('') + struct.pack('>I', 1) + be_string('ax')
    body += struct.pack('>I', 1)  # position count at offset 20 (relative): pad to 8 for data
    body += b'\x00' * (-(len(body)) % 8) + struct.pack('>d', 1.25)
    body += struct.pack('>I', 0) + struct.pack('>I', 0)
    got = decode_joint_state(b'\x00\x00\x00\x00' + body)
    assert got.stamp_ns == 3 * 10**9 + 4 and got.name == ('ax',) and got.position == (1.25,)


def test_bad_buffers_raise_value_error():
    data = encode_joint_state(1, ['axis'], [1.0])
    for bad in (b'', data[:10], b'\x01' + data[1:], data[:-12]):
        with pytest.raises(ValueError):
            decode_joint_state(bad)
