"""Reading bags: truncated files up to the last complete chunk, bad files, bag folders."""

import io
import shutil
import warnings

from friction_drive_axis.bag.bag_folder import Recording
from friction_drive_axis.bag.metadata_yaml import QosProfile
from friction_drive_axis.bag.reader import BagReader, BagWarning
from friction_drive_axis.core.config.recorder import RecorderConfig
from friction_drive_axis.errors import BagError
from mcap.reader import make_reader
from mcap.writer import Writer
import pytest
from test_bag_folder import FakeClock, state

LOOP = QosProfile()


def chunked_bag(path, n=4000, chunk=8192):
    """Write a bag of n joint_states in small chunks; return (path, [(chunk end, last t)])."""
    rec = Recording(path, RecorderConfig(chunk_size_bytes=chunk, compression='zstd'),
                    clock=FakeClock())
    js = rec.add_topic('/axis/joint_states', 'sensor_msgs/msg/JointState', [LOOP])
    for k in range(n):
        rec.write(js, state(k, k * 1e-9), k * 500_000)
    rec.close()
    with open(rec.paths[0], 'rb') as stream:
        summary = make_reader(stream).get_summary()
    chunks = [(c.chunk_start_offset + c.chunk_length, c.message_end_time)
              for c in summary.chunk_indexes]
    return rec.paths[0], chunks


def read_all(path):
    with BagReader(path) as reader:
        stamps = [log for _, log, _, _ in reader.messages()]
        return reader, stamps


def test_complete_file_reads_without_warning(tmp_path):
    path, _ = chunked_bag(tmp_path / 'bag')
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        reader, stamps = read_all(path)
    assert len(stamps) == 4000 and not reader.truncated and reader.files[0].complete
    assert stamps == sorted(stamps)


def test_truncated_file_reads_up_to_the_last_complete_chunk(tmp_path):
    path, chunks = chunked_bag(tmp_path / 'bag')
    data = path.read_bytes()
    assert len(chunks) > 5
    for end, _ in chunks[1:-1:3]:
        for cut in (end, end + 5, end + 300):  # at a chunk end, in its index, in the next
            cut_path = tmp_path / f'cut_{cut}.mcap'
            cut_path.write_bytes(data[:cut])
            with pytest.warns(BagWarning, match=r'truncated at byte \d+ of \d+'):
                reader, stamps = read_all(cut_path)
            assert reader.truncated
            # every message of every chunk that ends before the cut, none after
            full_chunks = [c for c in chunks if c[0] <= cut]
            expected = full_chunks[-1][1] // 500_000 + 1
            assert len(stamps) == expected, cut
            assert stamps == [k * 500_000 for k in range(expected)]


def test_cut_inside_the_first_chunk_gives_no_messages(tmp_path):
    path, chunks = chunked_bag(tmp_path / 'bag')
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(path.read_bytes()[:chunks[0][0] - 10])
    with pytest.warns(BagWarning):
        reader, stamps = read_all(cut)
    assert stamps == [] and reader.topics == {}


def one_sentence(err):
    text = str(err.value)
    assert '\n' not in text and text.endswith('.') and text.count('. ') == 0, text
    return text


def test_bad_files_raise_bag_error_with_one_sentence(tmp_path):
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    with pytest.raises(BagError) as err:
        BagReader(empty)
    assert 'is empty' in one_sentence(err)
    text = tmp_path / 'notes.mcap'
    text.write_text('not a bag at all\n')
    with pytest.raises(BagError) as err:
        BagReader(text)
    assert 'not an MCAP file' in one_sentence(err)
    other = tmp_path / 'other.mcap'
    buf = io.BytesIO()
    writer = Writer(buf)
    writer.start(profile='x-custom', library='test')
    writer.finish()
    other.write_bytes(buf.getvalue())
    with pytest.raises(BagError) as err:
        BagReader(other)
    assert "profile 'x-custom'" in one_sentence(err)
    with pytest.raises(BagError) as err:
        BagReader(tmp_path / 'missing.mcap')
    assert 'does not exist' in one_sentence(err)
    (tmp_path / 'empty_dir').mkdir()
    with pytest.raises(BagError) as err:
        BagReader(tmp_path / 'empty_dir')
    assert 'without any .mcap' in one_sentence(err)


def test_folder_with_unlisted_and_missing_files(tmp_path):
    rec = Recording(tmp_path / 'bag', RecorderConfig(), clock=FakeClock())
    js = rec.add_topic('/axis/joint_states', 'sensor_msgs/msg/JointState', [LOOP])
    for k in range(10):
        rec.write(js, state(k), k)
    rec.split()  # metadata.yaml now lists bag_0.mcap only
    for k in range(10, 15):
        rec.write(js, state(k), k)
    rec.flush()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        reader, stamps = read_all(tmp_path / 'bag')
    texts = [str(w.message) for w in caught if w.category is BagWarning]
    assert any('does not list' in t for t in texts)
    assert any('bag_1.mcap is truncated' in t for t in texts)  # still being written
    assert len(stamps) == 15
    rec.close()
    shutil.move(tmp_path / 'bag' / 'bag_0.mcap', tmp_path / 'elsewhere.mcap')
    with pytest.warns(BagWarning, match='missing'):
        reader, stamps = read_all(tmp_path / 'bag')
    assert len(stamps) == 5


def corrupt_first_chunk(path, out):
    """Copy the bag with the zstd frame header of its first chunk destroyed; return that chunk."""
    with open(path, 'rb') as stream:
        first = make_reader(stream).get_summary().chunk_indexes[0]
    data = bytearray(path.read_bytes())
    # chunk record: opcode, length, start, end, uncompressed size, crc, 'zstd', records length
    start = first.chunk_start_offset + 1 + 8 + 8 + 8 + 8 + 4 + (4 + 4) + 8
    data[start:start + 8] = b'\xff' * 8
    out.write_bytes(bytes(data))
    return first


def test_a_corrupt_chunk_is_skipped_and_the_summary_recovers_the_channels(tmp_path):
    path, chunks = chunked_bag(tmp_path / 'bag')
    bad = tmp_path / 'bad.mcap'
    first = corrupt_first_chunk(path, bad)
    with pytest.warns(BagWarning, match=r'chunk at byte \d+ is corrupt \(zstd'):
        reader, stamps = read_all(bad)
    lost = first.message_end_time // 500_000 + 1
    # the channel record was in the lost chunk: the summary section supplies it
    assert stamps == [k * 500_000 for k in range(lost, 4000)]
    assert reader.topics['/axis/joint_states'].count == 4000 - lost


def test_a_corrupt_first_chunk_of_an_unclosed_file_drops_its_orphans_with_a_warning(tmp_path):
    path, chunks = chunked_bag(tmp_path / 'bag')
    bad = tmp_path / 'bad.mcap'
    corrupt_first_chunk(path, bad)
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(bad.read_bytes()[:chunks[3][0]])  # no summary: a killed recorder
    with pytest.warns(BagWarning) as record:
        reader, stamps = read_all(cut)
    texts = ' '.join(str(w.message) for w in record)
    assert 'is corrupt' in texts and 'truncated' in texts
    assert 'messages on channels whose records were in a skipped chunk' in texts
    assert stamps == [] and reader.topics == {}
