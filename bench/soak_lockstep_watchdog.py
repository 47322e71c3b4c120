"""
Soak: the shipped watchdog settings on a stepping lockstep graph beside busy processes.

Usage: ``python bench/soak_lockstep_watchdog.py [--minutes 10] [--busy 2] [--step-every 5]``.
Goal (issue 13 finding 9): no watchdog trip in ``--minutes`` of a lockstep graph (driver,
controller, step sequencer; the shipped ``config/axis_sim.yaml``, nothing overridden but
``start_enabled``) stepping +-25 nm every ``--step-every`` s while ``--busy`` processes
(``yes > /dev/null``) load the host; then a SIGKILLed controller must still trip it.

Prints the trips seen (``enabled`` going false), the steps that succeeded, the load average
before and after, and the kill -> trip time (the driver's ``fault_monotonic_s``).
"""

import argparse
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

from friction_drive_axis.core.config.params_file import (dump_params_file, load_params_file,
                                                         with_overrides)
from friction_drive_axis.share import config_path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'test'))
import node_helpers as nh  # noqa: E402, I100
from ros_harness import RosGraph  # noqa: E402

NS = nh.NS


def loadavg() -> str:
    """Return /proc/loadavg's first three figures."""
    with open('/proc/loadavg') as f:
        return ' '.join(f.read().split()[:3])


def soak(minutes: float, step_every_s: float) -> int:
    """Run the graph; return the number of watchdog trips while stepping."""
    work = Path(tempfile.mkdtemp(prefix='soak_watchdog_'))
    try:
        config = with_overrides(load_params_file(config_path('axis_sim.yaml')),
                                {'shared.clock_mode': 'lockstep', 'driver.start_enabled': True})
        params = work / 'axis.yaml'
        dump_params_file(config, params)
        with RosGraph(work) as graph:
            client = graph.client()
            diagnostics = nh.Diagnostics(client)
            enabled = nh.subscribe_enabled(client)
            controller = graph.spawn('controller', params, namespace=NS)
            graph.spawn('driver', params, namespace=NS)
            graph.spawn('step_sequencer', params, namespace=NS)
            driver = f'{NS}/axis_driver'
            values = diagnostics.wait(driver, lambda v: v['started'] == 'True', 120.0)
            print(f'watchdog in effect: {values["watchdog_timeout_s"]} s; load {loadavg()}')
            end = time.monotonic() + minutes * 60.0
            steps = ok = 0
            direction = 'step_forward'
            while time.monotonic() < end:
                reply = nh.trigger(client, f'{NS}/step_sequencer/{direction}')
                steps += 1
                ok += bool(reply.success)
                direction = 'step_reverse' if direction == 'step_forward' else 'step_forward'
                nh.spin_for(client, step_every_s)
            trips = sum(1 for v in enabled if v is False)
            values = diagnostics.wait(driver, lambda v: True, 10.0, since=time.monotonic())
            print(f'{minutes:g} min: {steps} steps ({ok} succeeded), enabled went false '
                  f'{trips} times, driver watchdog_trips {values["watchdog_trips"]}, fault '
                  f'{values["fault"]!r}; load {loadavg()}')
            killed = time.monotonic()
            controller.kill()
            controller.wait()
            values = diagnostics.wait(driver, lambda v: v['fault'] == 'watchdog', 60.0)
            print(f'killed controller: watchdog tripped '
                  f'{float(values["fault_monotonic_s"]) - killed:.3f} s after the kill')
            return int(values['watchdog_trips']) - 1
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main() -> int:
    """Run the soak beside ``--busy`` busy processes (ended by their PIDs)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--minutes', type=float, default=10.0)
    parser.add_argument('--busy', type=int, default=2, help='yes > /dev/null processes')
    parser.add_argument('--step-every', type=float, default=5.0, help='seconds between steps')
    args = parser.parse_args()
    busy = [subprocess.Popen(['yes'], stdout=subprocess.DEVNULL) for _ in range(args.busy)]
    print(f'busy processes: {[p.pid for p in busy]} (pid {os.getpid()})')
    try:
        trips = soak(args.minutes, args.step_every)
    finally:
        for p in busy:
            p.kill()
            p.wait()
    print('PASS' if trips == 0 else f'FAIL: {trips} trips while stepping')
    return 0 if trips == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
