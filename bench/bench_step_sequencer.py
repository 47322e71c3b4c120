"""
Step sequencer cost and step reply times on the lockstep axis (driver + controller + sequencer).

Usage: ``python bench/bench_step_sequencer.py [--pairs 5] [--windows 3] [--lead 0.1]``.

1. driver + controller alone: lockstep ticks/s (the driver's ``loop_rate_hz`` diagnostics,
   median over ``--windows`` 1 s windows);
2. the same with the sequencer running idle: ticks/s and the sequencer's CPU per sample (from
   ``/proc/PID/stat``), i.e. what taking every joint_states sample costs the loop;
3. ``--pairs`` x (``~/step_forward`` + ``~/step_reverse``) of 25 nm: wall time of each reply
   (lead + window ~0.1 s of axis time, at the lockstep speed), samples missing, and the
   controller's late set-points (must stay 0: a fault in lockstep).

Needs ``make venv``; runs on a leased ROS domain with the loopback profile like the tests.
"""

import argparse
from pathlib import Path
import statistics
import sys
import tempfile
import time
from typing import Dict, List

from diagnostic_msgs.msg import DiagnosticArray
from friction_drive_axis.core.config.params_file import (dump_params_file, load_params_file,
                                                         with_overrides)
from friction_drive_axis.nodes.messages import diagnostic_values
from friction_drive_axis.share import config_path
from std_srvs.srv import Trigger

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))
import node_helpers as nh  # noqa: E402, I100
from ros_harness import RosClient, RosGraph  # noqa: E402, I100

NS = '/axis'


def statuses(client: RosClient, received: List[DiagnosticArray], name: str, count: int,
             timeout_s: float = 30.0) -> List[Dict[str, str]]:
    """Collect the next ``count`` /diagnostics statuses called ``name``."""
    received.clear()
    found: List[Dict[str, str]] = []

    def enough() -> bool:
        while received:
            for status in received.pop(0).status:
                if status.name == name:
                    found.append(diagnostic_values(status))
        return len(found) >= count
    client.spin_until(enough, timeout_s)
    return found


def tick_rate(client: RosClient, diags: List[DiagnosticArray], windows: int) -> float:
    """Median lockstep ticks/s over ``windows`` driver diagnostics windows."""
    found = statuses(client, diags, f'{NS}/axis_driver', windows + 1)
    return statistics.median(float(s['loop_rate_hz']) for s in found[1:])


def main() -> int:
    """Run the three phases and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--pairs', type=int, default=5)
    parser.add_argument('--windows', type=int, default=3)
    parser.add_argument('--lead', type=float, default=0.1, help='sequencer lead_s [s]')
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix='bench_step_sequencer_'))
    cfg = with_overrides(load_params_file(config_path('axis_sim.yaml')),
                         {'driver.start_enabled': True, 'sequencer.lead_s': args.lead,
                          # wall-time stalls of a shared machine must not fault the loop here
                          'driver.watchdog_timeout_s': 2.0, 'controller.stale_timeout_s': 1.0})
    params = work / 'axis.yaml'
    dump_params_file(cfg, params)
    with RosGraph(work) as graph:
        for name in ('driver', 'controller'):
            graph.spawn(name, params=params, namespace=NS)
        client = graph.client('bench')
        diags = client.subscribe(DiagnosticArray, '/diagnostics', depth=100)
        alone = tick_rate(client, diags, args.windows)
        print(f'lockstep, driver + controller:           {alone:7.0f} ticks/s')

        seq = graph.spawn('step_sequencer', params=params, namespace=NS)
        client.wait_for_service(Trigger, f'{NS}/step_sequencer/step_forward', 30.0)
        statuses(client, diags, f'{NS}/step_sequencer', 1)  # it takes samples by now
        c0, s0 = nh.cpu_s(seq.pid), statuses(client, diags, f'{NS}/axis_driver', 1)[0]
        with_seq = tick_rate(client, diags, args.windows)
        c1, s1 = nh.cpu_s(seq.pid), statuses(client, diags, f'{NS}/axis_driver', 1)[0]
        samples = int(s1['ticks']) - int(s0['ticks'])
        print(f'lockstep, + step_sequencer (idle):       {with_seq:7.0f} ticks/s '
              f'({100.0 * (with_seq / alone - 1.0):+.0f} %)')
        print(f'step_sequencer CPU per sample:           {1e6 * (c1 - c0) / samples:7.1f} us '
              f'({samples} samples)')

        walls, lines = [], []
        for _ in range(args.pairs):
            for service in ('step_forward', 'step_reverse'):
                t0 = time.monotonic()
                reply = client.call_service(Trigger, f'{NS}/step_sequencer/{service}',
                                            Trigger.Request(), 60.0)
                walls.append(time.monotonic() - t0)
                lines.append(reply.message)
        seq_status = statuses(client, diags, f'{NS}/step_sequencer', 1)[0]
        ctrl_status = statuses(client, diags, f'{NS}/axis_controller', 1)[0]
        print(f'step reply wall time (25 nm, {len(walls)} steps): median '
              f'{1e3 * statistics.median(walls):.0f} ms, max {1e3 * max(walls):.0f} ms')
        print(f'samples missing: {seq_status["samples_missing"]}, set-points re-timed: '
              f'{seq_status["setpoints_retimed"]}, late at the controller: '
              f'{ctrl_status["late_setpoints"]}')
        print('last replies:\n  ' + '\n  '.join(lines[-2:]))
    return 0


if __name__ == '__main__':
    sys.exit(main())
