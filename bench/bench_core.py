"""
Core speed: controller update, plant period, offline closed loop (prints figures).

Usage: ``python bench/bench_core.py [--repeat 5]``. Each figure is the median over repeats.
Goals: controller update <= 5 us; offline >= 20x real time at 10 kHz. ``make bench``
runs it twice: on the .py sources, and with ``PYTHONPATH=build/compiled`` on the optional
mypyc build of the same modules (``make compiled``).
"""

import argparse
import statistics
import time

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.config.schema import to_flat
from friction_drive_axis.core.control.controller import AxisController
from friction_drive_axis.core.control.tuning import tuned_pid
from friction_drive_axis.core.plant import model as plant_module
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.steps.plans import make_plan, step_sizes


def config_at(rate: float, imc: bool = True) -> AxisConfig:
    overrides = {'shared.rate_hz': rate, 'controller.imc.enabled': imc}
    overrides.update({f'controller.pid.{k}': v for k, v in to_flat(tuned_pid(rate)).items()})
    return with_overrides(AxisConfig(), overrides)


def per_call_us(fn, n: int) -> float:
    start = time.perf_counter()
    fn(n)
    return (time.perf_counter() - start) / n * 1e6


def controller_us(imc: bool, n: int = 200_000) -> float:
    cfg = config_at(2000.0, imc)
    ctrl = AxisController(cfg.shared, cfg.controller)
    ys = [1e-9 * (k % 7) for k in range(1000)]

    def run(count):
        update = ctrl.update
        for k in range(count):
            update(ys[k % 1000], 25e-9)
    return per_call_us(run, n)


def plant_us(rate: float, n: int = 100_000) -> float:
    cfg = config_at(rate)
    plant = FrictionDrivePlant(cfg.driver.plant, cfg.shared)
    forces = [0.01 * (k % 9 - 4) for k in range(1000)]

    def run(count):
        apply = plant.apply
        for k in range(count):
            apply(forces[k % 1000])
    return per_call_us(run, n)


def offline_speed(rate: float) -> float:
    cfg = config_at(rate)
    plan = make_plan(step_sizes('reverse', 25e-9, 4), 0.5, start_s=0.1)
    start = time.perf_counter()
    simulate(cfg, plan)
    return plan.duration_s / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--repeat', type=int, default=5)
    args = parser.parse_args()

    compiled = plant_module.__file__.endswith('.so')
    print('core: ' + ('mypyc-compiled' if compiled else 'interpreted (.py)'))

    def med(fn, *a):
        return statistics.median(fn(*a) for _ in range(args.repeat))
    print(f'controller update, PID:        {med(controller_us, False):6.2f} us (goal <= 5)')
    print(f'controller update, PID + IMC:  {med(controller_us, True):6.2f} us (goal <= 5)')
    for rate in (2000.0, 10000.0):
        print(f'plant servo period at {rate / 1e3:4.0f} kHz:  {med(plant_us, rate):6.2f} us')
    for rate in (2000.0, 10000.0):
        print(f'offline closed loop at {rate / 1e3:3.0f} kHz: {med(offline_speed, rate):6.1f} x '
              f'real time' + (' (goal >= 20)' if rate == 10000.0 else ''))


if __name__ == '__main__':
    main()
