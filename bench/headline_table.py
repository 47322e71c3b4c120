"""
The headline on the simulated axis, by the step metrics' own rules (prints a Markdown table).

Usage: ``python bench/headline_table.py [--config FILE] [--steps 6] [--dwell 1.0]``. Both
encoder presets, reverse plans of 1, 2, 5, 10, 25, 50 nm and 1 um, PID and PID + IMC, medians
over ``--steps`` steps of ``--dwell`` each. Per row: significant / accurate / resolved counts;
Delta-t, overshoot and settling time, measured and true (``T``); the true jitter at rest; and
for PID + IMC the fraction of PID's Delta-t it removes. A median over fewer than all steps
says how many it took ``(k)``; ``n.s.``: no step was significant, ``n/m``: not measurable (the
step is not wider than twice its noise or settling band), ``never``: no step settled inside
its dwell.
"""

import argparse
import math
from pathlib import Path
import time

from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.simulation.study import compare, run_case
from friction_drive_axis.core.steps.plans import make_plan, step_sizes

CONFIG = Path(__file__).resolve().parent.parent / 'config' / 'axis_sim.yaml'
SIZES = (1e-9, 2e-9, 5e-9, 10e-9, 25e-9, 50e-9, 1e-6)


def cell(summary, key: str, scale: float, digits: int, steps: int, why: str) -> str:
    """Return a median with its count when it is not over every step, else why there is none."""
    n = int(summary[f'n_{key}'])
    value = summary[f'median_{key}']
    if n == 0 or not math.isfinite(value):
        return why
    return f'{value * scale:.{digits}f}' + ('' if n == steps else f' ({n})')


def why_not_timed(summary, true: bool = False) -> str:
    """Return why no step of a row has a crossing: none significant, or none measurable."""
    if summary['significant'] == 0:
        return 'n.s.'
    return 'n/m' if not true else ('n/m' if summary['median_true_jitter_rms_m'] > 0 else '-')


def why_not_settled(summary, true: bool = False) -> str:
    """Return why no step of a row has a settling time: never settled, or not measurable."""
    return 'never' if summary['true_unsettled' if true else 'unsettled'] else 'n/m'


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--config', default=str(CONFIG))
    parser.add_argument('--steps', type=int, default=6)
    parser.add_argument('--dwell', type=float, default=1.0)
    args = parser.parse_args()
    base = load_params_file(args.config)
    n = args.steps
    wall = time.perf_counter()
    print('| encoder | step | controller | sig / acc / res | dt ms | T dt ms | over % | '
          'T over % | settle ms | T settle ms | T jitter nm | dt removed |')
    print('|---|---|---|---|---|---|---|---|---|---|---|---|')
    for encoder in ('16nm', '1nm'):
        cfg = with_overrides(base, {'shared.encoder.preset': encoder})
        for size in SIZES:
            plan = make_plan(step_sizes('reverse', size, n), args.dwell, start_s=0.2)
            cases = {c: run_case(cfg, plan, c) for c in ('pid', 'pid+imc')}
            removed = compare(cases['pid'], cases['pid+imc'])['delay_removed_fraction']
            for controller, case in cases.items():
                s = case.summary
                step = f'{size * 1e9:g} nm' if size < 1e-6 else f'{size * 1e6:g} um'
                gain = (f'{removed * 100:.1f} %' if math.isfinite(removed) else '-') \
                    if controller == 'pid+imc' else ''
                print(f'| {encoder} | {step} | {"PID" if controller == "pid" else "PID + IMC"} '
                      f'| {s["significant"]:.0f} / {s["accurate"]:.0f} / {s["resolved"]:.0f} '
                      f'| {cell(s, "delay_s", 1e3, 1, n, why_not_timed(s))} '
                      f'| {cell(s, "true_delay_s", 1e3, 1, n, why_not_timed(s, True))} '
                      f'| {cell(s, "overshoot_pct", 1.0, 0, n, why_not_timed(s))} '
                      f'| {cell(s, "true_overshoot_pct", 1.0, 0, n, why_not_timed(s, True))} '
                      f'| {cell(s, "settling_time_s", 1e3, 1, n, why_not_settled(s))} '
                      f'| {cell(s, "true_settling_time_s", 1e3, 1, n, why_not_settled(s, True))} '
                      f'| {cell(s, "true_jitter_rms_m", 1e9, 2, n, "-")} | {gain} |')
    print(f'\n{n} reverse steps of {args.dwell:g} s per row; medians over the steps they can be '
          f'taken of, (k) when fewer than {n}; {time.perf_counter() - wall:.0f} s wall.')


if __name__ == '__main__':
    main()
