"""
The host's timing floor: a bare 2 kHz loop with the servo loop's deadlines and scheduling.

Usage: ``python bench/host_floor.py [--seconds 10] [--rate 2000] [--priority 80] [--json]``.

What the driver's servo thread does minus everything but waiting: the same
:class:`~friction_drive_axis.nodes.realtime.deadlines.Deadlines` on the monotonic clock, the same
``realtime.*`` applied by :class:`~friction_drive_axis.nodes.realtime.scheduling.
RealtimeScheduling` (the shipped container section, priority overridable), no ROS, no work per
cycle. Its late cycles (period > 1.5 T, > 3 T) are what the host alone costs a loop of this
period: the figure of a servo loop cannot be better than this one measured in the same stretch
(``bench_realtime.py`` prints it before and after its variants). A refused priority is said on
stderr and the loop runs at normal priority.
"""

import argparse
import json
import sys
import threading
import time
from typing import Dict

from friction_drive_axis.core.config.params_file import load_params_file
from friction_drive_axis.nodes.realtime.deadlines import Deadlines
from friction_drive_axis.nodes.realtime.scheduling import RealtimeScheduling
from friction_drive_axis.share import config_path
import numpy as np


def measure(seconds: float, rate_hz: float, priority: int) -> Dict[str, float]:
    """Run the bare loop for ``seconds``; return its period figures."""
    shipped = load_params_file(config_path('axis_sim.yaml')).container.realtime
    scheduling = RealtimeScheduling(shipped.replace(priority=priority))
    scheduling.apply_process()
    period_ns = int(round(1e9 / rate_hz))
    cycles = int(seconds * rate_hz)
    wakes = np.zeros(cycles, dtype=np.int64)

    def loop() -> None:
        scheduling.apply_servo_thread(threading.get_native_id())
        scheduling.name_this_thread('floor')
        deadlines = Deadlines(period_ns)
        for k in range(cycles):
            wakes[k] = deadlines.wait()

    thread = threading.Thread(target=loop)
    thread.start()
    thread.join()
    if scheduling.refusals():
        print(scheduling.warning(), file=sys.stderr)
    periods = np.diff(wakes) * 1e-9
    period_s = period_ns * 1e-9
    return {'cycles_per_s': (cycles - 1) / ((wakes[-1] - wakes[0]) * 1e-9),
            'p50_ms': float(np.percentile(periods, 50)) * 1e3,
            'p99_ms': float(np.percentile(periods, 99)) * 1e3,
            'p999_ms': float(np.percentile(periods, 99.9)) * 1e3,
            'max_ms': float(periods.max()) * 1e3,
            'late15_pct': 100.0 * float(np.mean(periods > 1.5 * period_s)),
            'late3_pct': 100.0 * float(np.mean(periods > 3.0 * period_s)),
            'priority': float(priority if not scheduling.refusals() else 0)}


def main() -> int:
    """Print the floor (one line, or ``--json``)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--rate', type=float, default=2000.0, help='loop rate [Hz]')
    parser.add_argument('--priority', type=int, default=80, help='SCHED_FIFO (0: normal)')
    parser.add_argument('--json', action='store_true', help='print the figures as JSON')
    args = parser.parse_args()
    t0 = time.monotonic()
    figures = measure(args.seconds, args.rate, args.priority)
    if args.json:
        print(json.dumps(figures))
        return 0
    print(f'host floor, bare loop at {args.rate:g} Hz, priority {figures["priority"]:.0f}, '
          f'{time.monotonic() - t0:.1f} s: {figures["cycles_per_s"]:.0f} cycles/s, period p50 '
          f'{figures["p50_ms"]:.3f} / p99 {figures["p99_ms"]:.3f} / p99.9 '
          f'{figures["p999_ms"]:.3f} / max {figures["max_ms"]:.2f} ms, late > 1.5 T '
          f'{figures["late15_pct"]:.3f} %, > 3 T {figures["late3_pct"]:.3f} %')
    return 0


if __name__ == '__main__':
    sys.exit(main())
