"""
Bench: how fast a bag is read and decoded, against rosbags on the same file.

Writes a bag of a simulated lockstep run (``--seconds`` of 2 kHz: joint_states, joint_command,
controller_state and /clock per tick, set-points and step events) and times, on the same file:

* the raw pass of :class:`~friction_drive_axis.bag.reader.BagReader` (records, no decoding),
  against mcap's StreamReader parsing every record inside the chunks itself (what the reader's
  in-chunk slicer replaces);
* BagReader + decoding every message (JointState fast path, mcap_ros2 for the others);
* ``load_run`` (the axis topics into arrays) and the whole ``analyze_bag --json`` (with the
  frictionless re-simulation);
* mcap + mcap_ros2's own reader (``iter_decoded_messages``), the generic decoder on everything;
* rosbags: raw messages, and messages + ``deserialize``.

Prints messages per second. Run: ``.venv/bin/python bench/bench_analyze.py [--seconds 30]``.
"""

import argparse
import contextlib
import io
from pathlib import Path
import sys
import tempfile
import time

TEST_DIR = Path(__file__).resolve().parent.parent / 'test'
sys.path.insert(0, str(TEST_DIR))  # the simulated bag writer is test scaffolding

from friction_drive_axis.analysis.recorded import load_run  # noqa: E402
from friction_drive_axis.bag.reader import BagReader  # noqa: E402
from friction_drive_axis.cli import analyze_bag  # noqa: E402
from friction_drive_axis.cli.common import load_config  # noqa: E402
from friction_drive_axis.core.steps.plans import make_plan, step_sizes  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.records import Message  # noqa: E402
from mcap.stream_reader import StreamReader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from simulated_bag import write_simulated_bag  # noqa: E402


def timed(label: str, count: int, fn) -> float:
    """Run ``fn`` once; print and return messages per second."""
    start = time.perf_counter()
    n = fn()
    wall = time.perf_counter() - start
    rate = (n if n is not None else count) / wall
    print(f'{label:<58} {wall:7.2f} s  {rate / 1e3:8.1f} k msgs/s')
    return rate


def main() -> int:
    """Write the bag, time the readers, print the figures."""
    parser = argparse.ArgumentParser()
    parser.add_argument('--seconds', type=float, default=30.0, help='length of the run [s]')
    args = parser.parse_args()
    config = load_config(None)
    dwell = 1.0
    steps = max(1, int(args.seconds / dwell) - 1)
    plan = make_plan(step_sizes('reverse', 25e-9, steps), dwell, start_s=0.5)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'bench_bag'
        start = time.perf_counter()
        write_simulated_bag(bag, config, plan, 'pid+imc')
        (mcap,) = bag.glob('*.mcap')
        with BagReader(bag) as reader:
            count = sum(1 for _ in reader.messages())
        print(f'bag: {plan.duration_s:.0f} s at 2 kHz, {count} messages, '
              f'{mcap.stat().st_size / 1e6:.1f} MB zstd (written in '
              f'{time.perf_counter() - start:.1f} s)')

        def ours_raw():
            with BagReader(mcap) as reader:
                return sum(1 for _ in reader.messages())

        def mcap_stream_raw():
            with open(mcap, 'rb') as stream:
                return sum(1 for r in StreamReader(stream).records if isinstance(r, Message))

        def ours_decoded():
            with BagReader(mcap) as reader:
                n = 0
                for topic, _, _, data in reader.messages():
                    topic.decoder(data)
                    n += 1
                return n

        def mcap_ros2_decoded():
            with open(mcap, 'rb') as stream:
                reader = make_reader(stream, decoder_factories=[DecoderFactory()])
                return sum(1 for _ in reader.iter_decoded_messages())

        def rosbags_raw():
            with AnyReader([mcap]) as reader:
                return sum(1 for _ in reader.messages())

        def rosbags_decoded():
            with AnyReader([mcap]) as reader:
                n = 0
                for conn, _, raw in reader.messages():
                    reader.deserialize(raw, conn.msgtype)
                    n += 1
                return n

        def analyze():
            with contextlib.redirect_stdout(io.StringIO()):
                assert analyze_bag.main([str(bag), '--json']) == 0
            return count

        sliced = timed('BagReader, records only (in-chunk slicer)', count, ours_raw)
        parsed = timed('mcap StreamReader, records only (mcap parses the chunks)', count,
                       mcap_stream_raw)
        print(f'in-chunk slicer / mcap record parsing: {sliced / parsed:.2f}x')
        ours = timed('BagReader + decode all (JointState fast path)', count, ours_decoded)
        timed('load_run (axis topics into arrays)', count, lambda: (load_run(bag), count)[1])
        timed('analyze_bag --json (incl. frictionless re-simulation)', count, analyze)
        timed('mcap + mcap_ros2 iter_decoded_messages (generic decoder)', count,
              mcap_ros2_decoded)
        timed('rosbags AnyReader, raw', count, rosbags_raw)
        theirs = timed('rosbags AnyReader + deserialize', count, rosbags_decoded)
        print(f'decode rate, ours / rosbags: {ours / theirs:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
