"""
The step sequencer's own cost, ROS-free: its core fed the simulated axis in the lockstep order.

Usage: ``python bench/bench_sequencer_core.py [--repeats 3]``. A reverse plan of 6 x 25 nm
steps of 1 s, then 6 single 25 nm steps (``~/step_forward`` / ``~/step_reverse``, each waiting
for in position), PID + IMC and the 16 nm encoder as shipped. Printed: the CPU time the
sequencer's core spends per sample and per step (taking samples, handing out set-points,
checking a single step for in position every 5 ms, measuring each step), median over
``--repeats`` runs; what rclpy adds per sample is measured by ``bench_step_sequencer.py``.
"""

import argparse
from pathlib import Path
import statistics
import time
from typing import Tuple

from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.control.controller import AxisController
from friction_drive_axis.core.control.setpoints import SetpointSchedule
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.nodes.sequencer.jobs import JobFinished, SetpointCommand
from friction_drive_axis.nodes.sequencer.sequencer import StepSequencer

CONFIG = Path(__file__).resolve().parent.parent / 'config' / 'axis_sim.yaml'
#: single steps measured
SINGLES = 6


def run(config, kind: str) -> Tuple[float, int, int]:
    """Return (sequencer CPU [s], samples, steps) of one plan ('run') or of the single steps."""
    plant = FrictionDrivePlant(config.driver.plant, config.shared)
    ctrl = AxisController(config.shared, config.controller)
    seq = StepSequencer(config.shared, config.sequencer)
    schedule = SetpointSchedule()
    period = config.shared.period_ns
    cost, k, steps, started = 0.0, 0, 0, 0
    while True:
        t_ns = k * period
        y = plant.output()
        if k == 0:
            ctrl.reset(y)
        c0 = time.process_time()
        actions = list(seq.on_sample(t_ns, y))
        if k >= 400 and not seq.busy and (started < (1 if kind == 'run' else SINGLES)):
            _, more = seq.start_run() if kind == 'run' else seq.start_step(
                +1 if started % 2 == 0 else -1)
            actions += more
            started += 1
        cost += time.process_time() - c0
        finished = False
        for action in actions:
            if isinstance(action, SetpointCommand):
                schedule.push(action.time_ns, action.target_m, action.max_velocity_m_s,
                              action.max_acceleration_m_s2)
            elif isinstance(action, JobFinished):
                steps += len(action.reports)
                finished = kind == 'run' or started == SINGLES
        target = schedule.advance(t_ns)
        ctrl.set_move_limits(*schedule.current_limits)
        plant.apply(ctrl.update(y, ctrl.target_m if target is None else target))
        k += 1
        if finished and not seq.busy:
            return cost, k, steps


def main() -> None:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args()
    config = with_overrides(load_params_file(CONFIG), {
        'sequencer.pattern': 'reverse', 'sequencer.steps': 6, 'sequencer.dwell_s': 1.0})
    for kind, label in (('run', 'plan of 6 steps'), ('single', f'{SINGLES} single steps')):
        runs = [run(config, kind) for _ in range(args.repeats)]
        cost = statistics.median(r[0] for r in runs)
        _, samples, steps = runs[0]
        print(f'{label}: {samples} samples, {steps} steps: sequencer core {cost * 1e3:.1f} ms '
              f'CPU, {cost / samples * 1e6:.1f} us per sample, {cost / steps * 1e3:.2f} ms per '
              f'step (median of {args.repeats})')


if __name__ == '__main__':
    main()
