"""
The parameter study's local process pool against a serial run of the same cases (prints figures).

Usage: ``python bench/bench_study.py [--repeats 3] [--workers 2]``. 200 cases (IMC cut-off x DAC
bits x step size x seeds; 2 reverse steps of 0.2 s each, with the frictionless run for
Delta-t), run serially in this process and on the pool, alternating, ``--repeats`` times; prints
the wall times, their medians and the speed-up, checks that both gave the same results, and
``/proc/loadavg`` before and after (the machine is shared: the figures move with its load).
"""

import argparse
import math
import statistics
import time

from friction_drive_axis.cli.sweep_runner import run_pool
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.simulation.sweep import run_serial, Sweep
from threadpoolctl import threadpool_limits

SWEEP = Sweep(AxisConfig(), (
    ('controller.imc.cutoff_hz', (50.0, 100.0, 170.0, 300.0, 450.0)),
    ('shared.dac_bits', (14, 16)),
    ('step_m', (25e-9, 50e-9)),
    ('driver.plant.seed', tuple(range(1, 11)))),
    {'step_m': 25e-9, 'pattern': 'reverse', 'steps': 2, 'dwell_s': 0.2, 'controller': 'pid+imc'})


def loadavg() -> str:
    with open('/proc/loadavg', encoding='ascii') as stream:
        return stream.read().strip()


def same(a, b) -> bool:
    def eq(u, v):
        return u == v or (isinstance(u, float) and math.isnan(u) and math.isnan(v))
    return all(x.keys() == y.keys() and all(eq(x[k], y[k]) for k in x) for x, y in zip(a, b))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument('--repeats', type=int, default=3)
    p.add_argument('--workers', type=int, default=2)
    args = p.parse_args()
    cases = SWEEP.cases()
    print(f'{len(cases)} cases; loadavg before: {loadavg()}')
    serial_s, pool_s = [], []
    for k in range(args.repeats):
        t = time.perf_counter()
        with threadpool_limits(1):  # the best serial baseline (BLAS threads only contend)
            a = run_serial(SWEEP, cases)
        serial_s.append(time.perf_counter() - t)
        t = time.perf_counter()
        b = run_pool(SWEEP, cases, args.workers)
        pool_s.append(time.perf_counter() - t)
        assert same(a, b), 'the pool gave other results than the serial run'
        print(f'repeat {k + 1}: serial {serial_s[-1]:.2f} s, pool ({args.workers} processes) '
              f'{pool_s[-1]:.2f} s, speed-up {serial_s[-1] / pool_s[-1]:.2f}x')
    s, q = statistics.median(serial_s), statistics.median(pool_s)
    print(f'median: serial {s:.2f} s ({s / len(cases) * 1e3:.1f} ms per case), pool {q:.2f} s; '
          f'speed-up {s / q:.2f}x (goal >= 1.6x); results identical')
    print(f'loadavg after: {loadavg()}')


if __name__ == '__main__':
    main()
