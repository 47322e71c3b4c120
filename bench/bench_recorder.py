"""
Bench: the recorder's sustained write rate with nothing dropped.

For each tick rate, a stand-in axis (``test/fixture_axis_publisher.py``: joint_states,
joint_command and controller_state per tick, exact stamps) publishes ``--seconds`` of ticks to a
recorder process on a leased domain (loopback DDS). The recorder's own counts (its /diagnostics)
are compared with what was published: a rate counts as sustained when every message arrived
and no stamp gap was detected. Prints messages per second, received / published, and the CPU
the recorder used. The publisher is Python too, so the highest rate shown can be the
publisher's limit rather than the recorder's (the table says which rate was reached).

Run: ``.venv/bin/python bench/bench_recorder.py [--seconds 5] [--rates 2000 4000 8000]``.
"""

import argparse
import os
from pathlib import Path
import re
import sys
import tempfile
import time

TEST_DIR = Path(__file__).resolve().parent.parent / 'test'
sys.path.insert(0, str(TEST_DIR))

from friction_drive_axis.cli.processes import ros_env  # noqa: E402
import ros_harness  # noqa: E402


def main() -> int:
    """Run the rates; print the table."""
    parser = argparse.ArgumentParser()
    parser.add_argument('--seconds', type=float, default=5.0)
    parser.add_argument('--rates', type=float, nargs='+', default=[2000.0, 4000.0, 8000.0])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        domain, lease = ros_harness.lease_domain_id()
        os.environ.update(ros_env(domain, Path(tmp) / 'log'))
        os.close(lease)
        import node_helpers as nh  # after the environment: rclpy reads it at init
        import recorder_helpers as rh
        print(f'{"tick rate":>10} {"reached":>9} {"msgs/s":>9} {"received":>19} '
              f'{"missing":>8} {"recorder CPU":>13}')
        for rate in args.rates:
            count = int(rate * args.seconds)
            with ros_harness.RosGraph(Path(tmp) / f'r{rate:g}') as graph:
                out = graph.work_dir / 'runs'
                recorder = graph.spawn('recorder', rh.recorder_params(graph, out),
                                       namespace=rh.NAMESPACE)
                fixture = rh.spawn_fixture(graph, '--rate', str(rate), '--count', str(count),
                                           '--all-topics')
                rh.wait_for_output(graph, fixture, 'publishing at', 60.0)
                cpu0 = nh.cpu_s(recorder.pid)
                text = rh.wait_for_output(graph, fixture, 'published', 120.0 + 3 * args.seconds)
                wall = float(re.search(r'published \d+ in ([0-9.]+) s', text).group(1))
                client = graph.client()
                diagnostics = rh.subscribe_diagnostics(client)
                key = f'count {rh.NAMESPACE}/joint_states'
                try:
                    status = rh.recorder_status(client, diagnostics, key, count, 20.0)
                except TimeoutError:
                    status = rh.recorder_status(client, diagnostics, key, 0, 5.0)
                cpu = nh.cpu_s(recorder.pid) - cpu0
                received = sum(int(status.get(f'count {rh.NAMESPACE}/{t}', 0))
                               for t in ('joint_states', 'joint_command', 'controller_state'))
                missing = int(status.get(f'missing {rh.NAMESPACE}/joint_states', 0))
                print(f'{rate:>10.0f} {count / wall:>9.0f} {received / wall:>9.0f} '
                      f'{received:>9}/{3 * count:<9} {missing:>8} '
                      f'{100.0 * cpu / wall:>11.0f} %', flush=True)
                graph.stop(recorder)
                time.sleep(0.2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
