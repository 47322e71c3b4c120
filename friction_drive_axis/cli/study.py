"""
``study``: sweep configuration values through ``simulate`` and tabulate the step metrics.

Usage::

    study [--config FILE] --set KEY=V1,V2,... [--set ...] [--seeds 1-4] [--step 25e-9]
          [--pattern reverse] [--steps 4] [--dwell 0.4] [--controller pid+imc]
          [--workers N | --scheduler tcp://HOST:8786] [--json] [--csv FILE] [--plot FILE]

Every combination of the ``--set`` values (dotted configuration keys such as
``controller.imc.cutoff_hz`` or ``shared.dac_bits``, or the plan's ``step_m``, ``pattern``,
``steps``, ``dwell_s``, ``controller``) and seed (``driver.plant.seed``) is one case, simulated
with the frictionless run for Delta-t; the metrics are the package's step metrics (medians over
the plan's steps) and the true position's jitter at rest. The cases run on a local process pool
(one process per core), or on an existing Dask distributed cluster with ``--scheduler``; the
results do not depend on where a case ran.
"""

import argparse
import csv
import math
from pathlib import Path
import statistics
import sys
import time
from typing import Any, Dict, List, Optional, Sequence

from friction_drive_axis.cli.common import (closed_pipe_is_quiet, dump_json, EXIT_OK, fail,
                                            load_config)
from friction_drive_axis.cli.sweep_runner import run_sweep
from friction_drive_axis.core.simulation.sweep import METRICS, parse_axis, PLAN_KEYS, Sweep
from friction_drive_axis.errors import AxisError

PROG = 'study'
#: how the table shows each metric: (heading, scale, decimals)
_SHOWN = {'median_delay_s': ('dt ms', 1e3, 1), 'median_t50_s': ('t50 ms', 1e3, 1),
          'median_settling_time_s': ('settle ms', 1e3, 1),
          'median_overshoot_m': ('over nm', 1e9, 2),
          'median_steady_state_error_rms_m': ('ss rms nm', 1e9, 2),
          'true_jitter_m': ('jitter nm', 1e9, 2), 'resolved_fraction': ('resolved', 100.0, 0)}


def parse_seeds(text: str) -> List[int]:
    """Parse ``1-4`` or ``1,3,7``."""
    if '-' in text and ',' not in text:
        a, b = text.split('-', 1)
        return list(range(int(a), int(b) + 1))
    return [int(v) for v in text.split(',') if v.strip()]


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.strip().splitlines()[0])
    p.add_argument('--config', action='append',
                   help='parameters file(s), later ones win (default: config/axis_sim.yaml)')
    p.add_argument('--set', action='append', default=[], metavar='KEY=V1,V2',
                   help='values to sweep (repeat for more axes)')
    p.add_argument('--seeds', default='1', help='encoder-noise seeds, e.g. 1-4 (default: 1)')
    p.add_argument('--step', type=float, default=25e-9, help='step size [m] (default: 25e-9)')
    p.add_argument('--pattern', default='reverse', help='step pattern (default: reverse)')
    p.add_argument('--steps', type=int, default=4, help='steps per case (default: 4)')
    p.add_argument('--dwell', type=float, default=0.4, help='dwell per step [s] (default: 0.4)')
    p.add_argument('--controller', default='pid+imc', help='pid or pid+imc (default)')
    run = p.add_mutually_exclusive_group()
    run.add_argument('--workers', type=int, help='local pool processes (default: the cores; '
                     '1: serially)')
    run.add_argument('--scheduler', help='address of an existing Dask scheduler')
    p.add_argument('--json', action='store_true', help='print the results as JSON (SI)')
    p.add_argument('--csv', metavar='FILE', help='write the results as CSV (SI)')
    p.add_argument('--plot', metavar='FILE', help='write a PNG of the metrics over the first axis')
    return p


def make_sweep(args: argparse.Namespace) -> Sweep:
    """Return the sweep the arguments describe (seeds as the last axis)."""
    axes = [parse_axis(text) for text in args.set]
    seeds = parse_seeds(args.seeds)
    if not any(name == 'driver.plant.seed' for name, _ in axes):
        axes.append(('driver.plant.seed', tuple(seeds)))
    plan = {'step_m': args.step, 'pattern': args.pattern, 'steps': args.steps,
            'dwell_s': args.dwell, 'controller': args.controller}
    sweep = Sweep(load_config(args.config), tuple(axes), plan)
    sweep.check()
    return sweep


def format_results(sweep: Sweep, results: Sequence[Dict[str, Any]]) -> str:
    """Render the results, one line per case, in nm and ms."""
    keys = [name for name, _ in sweep.axes]
    head = ' | '.join(f'{k.rsplit(".", 1)[-1]:>12}' for k in keys) + ' | ' + ' '.join(
        f'{_SHOWN[m][0]:>10}' for m in METRICS)
    lines = [head]
    for r in results:
        cells = [f'{str(r[k]):>12}' for k in keys]
        values = [f'{r[m] * _SHOWN[m][1]:>10.{_SHOWN[m][2]}f}' if math.isfinite(r[m])
                  else f'{"-":>10}' for m in METRICS]
        lines.append(' | '.join(cells) + ' | ' + ' '.join(values))
    return '\n'.join(lines)


def write_csv(path: Path, sweep: Sweep, results: Sequence[Dict[str, Any]]) -> None:
    """Write one row per case (SI units)."""
    names = [name for name, _ in sweep.axes] + list(METRICS)
    with open(path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.DictWriter(stream, fieldnames=names)
        writer.writeheader()
        for r in results:
            writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in r.items()})


def write_plot(path: Path, sweep: Sweep, results: Sequence[Dict[str, Any]]) -> None:
    """Plot the median over the seeds of each metric against the first axis, one line per rest."""
    from matplotlib.figure import Figure
    first, values = sweep.axes[0]
    others = [name for name, _ in sweep.axes[1:] if name != 'driver.plant.seed']
    groups: Dict[tuple, Dict[Any, List[Dict[str, Any]]]] = {}
    for r in results:
        groups.setdefault(tuple(r[k] for k in others), {}).setdefault(r[first], []).append(r)
    shown = ('median_delay_s', 'median_settling_time_s', 'true_jitter_m',
             'median_steady_state_error_rms_m')
    fig = Figure(figsize=(10, 6.5), layout='constrained')
    axes = fig.subplots(2, 2)
    numeric = all(isinstance(v, (int, float)) for v in values)
    for ax, metric in zip(axes.ravel(), shown):
        heading, scale, _ = _SHOWN[metric]
        for key, by_value in groups.items():
            xs = list(by_value)
            ys = [statistics.median(r[metric] for r in rs) * scale
                  for rs in by_value.values()]
            label = ', '.join(f'{k.rsplit(".", 1)[-1]}={v}' for k, v in zip(others, key)) or None
            ax.plot(xs if numeric else range(len(xs)), ys, marker='o', label=label)
        ax.set_xlabel(first)
        ax.set_ylabel(heading)
        ax.grid(True, alpha=0.3)
        if not numeric:
            ax.set_xticks(range(len(values)), [str(v) for v in values])
    if any(others):
        axes[0, 0].legend(fontsize=7)
    fig.suptitle(f'study: {len(results)} cases (median over seeds)')
    fig.savefig(path, dpi=110)


@closed_pipe_is_quiet
def main(argv: Optional[List[str]] = None) -> int:
    """Run a study; return the exit code."""
    args = build_parser().parse_args(argv)
    try:
        sweep = make_sweep(args)
    except (AxisError, OSError, ValueError) as err:
        return fail(PROG, str(err).rstrip('.') + '.')
    cases = len(sweep.cases())
    where = f'the Dask cluster at {args.scheduler}' if args.scheduler else (
        'this process' if args.workers == 1 else 'a local process pool')
    print(f'{PROG}: {cases} cases on {where}', file=sys.stderr)
    started = time.monotonic()
    last = [0.0]

    def progress(done: int, total: int) -> None:
        now = time.monotonic()
        if now - last[0] >= 2.0 or done == total:
            last[0] = now
            print(f'{PROG}: {done}/{total} cases, {now - started:.0f} s', file=sys.stderr)
    try:
        results = run_sweep(sweep, args.scheduler, args.workers, progress)
    except (OSError, ValueError, AxisError) as err:
        return fail(PROG, f'the sweep failed: {err}', 1)
    if args.csv:
        write_csv(Path(args.csv), sweep, results)
    if args.plot:
        write_plot(Path(args.plot), sweep, results)
    if args.json:
        print(dump_json({'axes': [[k, list(v)] for k, v in sweep.axes], 'plan': dict(sweep.plan),
                         'plan_keys': list(PLAN_KEYS), 'metrics': list(METRICS),
                         'results': results}))
    else:
        print(format_results(sweep, results))
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
