"""
The bags read back with the MCAP TypeScript library that Foxglove uses, and its ROS 2 decoder.

``test/mcap_ts/read_mcap.mjs`` reads a file with ``@mcap/core``'s stream reader (CRCs checked,
zstd and lz4 through ``@mcap/support``) and decodes messages with ``@foxglove/rosmsg`` and
``@foxglove/rosmsg2-serialization`` from the schema text the bag carries. Per topic it must see
what :class:`~friction_drive_axis.bag.reader.BagReader` sees: the same schema and encodings,
the same number of messages with the same bytes, and the same values. (rosbags, the other
independent reader, is in ``test_bag_folder.py``.) ``make test`` installs the Node packages from
the lock file (``npm ci``).
"""

import hashlib
import json
from pathlib import Path
import shutil
import subprocess

from friction_drive_axis.bag.reader import BagReader
from friction_drive_axis.cli.common import load_config
from friction_drive_axis.core.config.recorder import RecorderConfig
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
from friction_drive_axis.interface import CONTROLLER_STATE_FIELDS
import pytest
from simulated_bag import write_simulated_bag

TS_DIR = Path(__file__).resolve().parent / 'mcap_ts'
NODE = shutil.which('node')

pytestmark = pytest.mark.skipif(
    NODE is None or not (TS_DIR / 'node_modules' / '@mcap' / 'core').is_dir(),
    reason='needs node and test/mcap_ts/node_modules (make test runs npm ci there)')


def read_with_typescript(path: Path) -> dict:
    """Return what the TypeScript reader prints for one .mcap file."""
    result = subprocess.run([NODE, str(TS_DIR / 'read_mcap.mjs'), str(path)], cwd=TS_DIR,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout)


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_typescript_reader_sees_what_bag_reader_sees(tmp_path, compression):
    plan = make_plan(step_sizes('reverse', 25e-9, 2), 0.3, start_s=0.1)
    write_simulated_bag(tmp_path / 'bag', load_config(None), plan, 'pid+imc',
                        recorder=RecorderConfig(compression=compression, chunk_size_bytes=50000))
    (mcap,) = (tmp_path / 'bag').glob('*.mcap')
    theirs = read_with_typescript(mcap)
    assert theirs['profile'] == 'ros2' and theirs['footer']
    ours, digests, first = {}, {}, {}
    with BagReader(mcap) as reader:
        for topic, _, _, data in reader.messages():
            digests.setdefault(topic.name, hashlib.md5()).update(data)
            first.setdefault(topic.name, reader.decode(topic, data))
        ours = reader.topics
        assert theirs['metadata'] == [name for name, _ in reader.metadata]
    assert set(theirs['topics']) == set(ours)
    for name, topic in ours.items():
        seen = theirs['topics'][name]
        assert (seen['schema'], seen['schema_encoding'], seen['message_encoding']) == (
            topic.type_name, topic.schema_encoding, topic.message_encoding)
        assert seen['metadata'] == ['offered_qos_profiles', 'topic_type_hash']
        assert seen['count'] == topic.count > 0
        assert seen['md5'] == digests[name].hexdigest(), name
    js = theirs['topics']['/axis/joint_states']['first']
    mine = first['/axis/joint_states']
    assert js['name'] == list(mine.name) and js['position'] == list(mine.position)
    assert js['header']['stamp'] == {'sec': 0, 'nanosec': 0}
    state = theirs['topics']['/axis/controller_state']['last']
    assert len(state['name']) == len(state['position']) == len(CONTROLLER_STATE_FIELDS)
    event = theirs['topics']['/axis/step_events']['last']['status'][0]
    assert {kv['key']: kv['value'] for kv in event['values']}['size_m'] == repr(-25e-9)
