"""
``tune``: PID gains, D filter, anti-windup time and IMC cut-off for a goal, as an overlay file.

Usage::

    tune [BAG] (--crossover HZ | --phase-margin DEG | --fastest DEG) [--config FILE]
         [--out tuned.yaml] [--seeds 1-2] [--workers N | --scheduler ADDR] [--no-study] [--json]

From a bag (its configuration, the Dahl sigma0 and F_r identified from its reverse steps, the
encoder noise measured at rest, and the measured plant when it holds an excitation) or from the
model (``--config``, the shipped file by default). The PID family of
:mod:`~friction_drive_axis.core.control.autotune` is solved for the goal on the design loop (the
PID on the rigid plant); the IMC cut-off candidates come from the friction and the noise, and a
study (the ``study`` sweep: reverse 25 nm steps on the identified axis, on a local process pool or
a Dask cluster) picks the one with the smallest Delta-t, preferring less jitter among those within
10 % of it. Writes ``/**/axis_controller`` parameters that ``bringup --params axis.yaml --params
tuned.yaml`` loads after the main file, and states the predicted margins (design loop, and the
small-signal loop at the force input that a nanometre ``~/excite`` measures) and Delta-t.
"""

import argparse
import math
from pathlib import Path
import sys
from typing import Any, Dict, List, Optional

from friction_drive_axis.cli.common import dump_json, EXIT_OK, fail, load_config
from friction_drive_axis.cli.study import parse_seeds
from friction_drive_axis.cli.sweep_runner import run_sweep
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.config.schema import to_flat
from friction_drive_axis.core.control.autotune import (cutoff_candidates, design_margins, Goal,
                                                       noise_force_n, scaled_pid,
                                                       small_signal_margins, solve_scale,
                                                       tuned_controller)
from friction_drive_axis.core.control.loop_model import force_input_loop, margins
from friction_drive_axis.core.simulation.sweep import Sweep
from friction_drive_axis.errors import AxisError
import numpy as np
import yaml

PROG = 'tune'
#: candidates whose Delta-t is within this fraction of the best count as equally fast
DELAY_TIE = 0.10
#: a measured response counts as small-signal below this RMS motion [m]
SMALL_MOTION_M = 100e-9


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.strip().splitlines()[0])
    p.add_argument('bag', nargs='?', help='a bag to tune from (default: the model)')
    goal = p.add_mutually_exclusive_group(required=True)
    goal.add_argument('--crossover', type=float, metavar='HZ', help='crossover frequency')
    goal.add_argument('--phase-margin', type=float, metavar='DEG', help='phase margin')
    goal.add_argument('--fastest', type=float, metavar='DEG',
                      help='fastest crossover with at least this phase margin')
    p.add_argument('--config', action='append', help='parameters file(s) of the model (default: '
                   "the bag's configuration, else config/axis_sim.yaml)")
    p.add_argument('--out', default='tuned.yaml', help='overlay to write (default: tuned.yaml)')
    p.add_argument('--seeds', default='1-2', help='seeds of the candidate study (default: 1-2)')
    run = p.add_mutually_exclusive_group()
    run.add_argument('--workers', type=int, help='local pool processes (default: the cores)')
    run.add_argument('--scheduler', help='address of an existing Dask scheduler')
    p.add_argument('--no-study', action='store_true',
                   help='take the middle IMC candidate without simulating (no Delta-t)')
    p.add_argument('--json', action='store_true', help='print the result as JSON (SI)')
    return p


def _goal(args: argparse.Namespace) -> Goal:
    if args.crossover is not None:
        return Goal('crossover', args.crossover)
    if args.phase_margin is not None:
        return Goal('phase_margin', args.phase_margin)
    return Goal('fastest', args.fastest)


def measured_axis(bag: str, config: Optional[AxisConfig]) -> Dict[str, Any]:
    """Return what a bag says about the axis: configuration, friction, noise, plant FRF."""
    from friction_drive_axis.analysis.frf import frf_of_run
    from friction_drive_axis.analysis.identify import friction_of_run
    from friction_drive_axis.analysis.recorded import load_run
    from friction_drive_axis.analysis.steps import analyze_run
    from friction_drive_axis.errors import BagError
    run = load_run(Path(bag))
    config = config or run.config
    if config is None:
        raise BagError(f'{bag} holds no configuration; give --config.')
    out: Dict[str, Any] = {'config': config, 'notes': []}
    try:
        out['friction'] = friction_of_run(run, config)
    except BagError as err:
        out['notes'].append(f'friction not identified: {err}')
    try:
        steps = analyze_run(run, nominal=False).steps
        stds = sorted(s.metrics.steady_state_std_m for s in steps
                      if math.isfinite(s.metrics.steady_state_std_m))
        if stds:
            out['noise_std_m'] = stds[len(stds) // 2]
    except BagError as err:
        out['notes'].append(f'noise not measured: {err}')
    try:
        # the nanometre ones (the regime the small-signal loop describes), all bands
        frfs = [r for r in frf_of_run(run, config)
                if r.injection == 'force' and r.motion_rms_m < SMALL_MOTION_M]
        if frfs:
            out['frf'] = frfs
    except BagError as err:
        out['notes'].append(f'no measured plant: {err}')
    return out


def tune(config: AxisConfig, goal: Goal, sigma0: float, f_r: float, noise_std_m: float,
         seeds: List[int], study: bool = True, scheduler: Optional[str] = None,
         workers: Optional[int] = None) -> Dict[str, Any]:
    """
    Solve the goal, compare the IMC candidates, return the chosen settings and predictions.

    :param sigma0: pre-rolling stiffness of the axis (identified or configured) [N/m].
    :param f_r: rolling resistance of the axis [N].
    :param noise_std_m: encoder noise sigma [m].
    """
    c = config.controller
    shared, plant = config.shared, config.driver.plant
    scale = solve_scale(goal, c.pid, c, shared, plant)
    pid = scaled_pid(c.pid, scale)
    candidates = cutoff_candidates(pid, shared, sigma0, noise_std_m)
    axis = with_overrides(config, {
        'driver.plant.friction.initial_stiffness_n_per_m': float(sigma0),
        'driver.plant.friction.rolling_resistance_n': float(f_r),
        **{f'controller.pid.{k}': v for k, v in to_flat(pid).items()}})
    rows: List[Dict[str, Any]] = []
    if study:
        sweep = Sweep(axis, (('controller.imc.cutoff_hz', tuple(candidates)),
                             ('driver.plant.seed', tuple(seeds))))
        results = run_sweep(sweep, scheduler, workers)
        for f in candidates:
            mine = [r for r in results if r['controller.imc.cutoff_hz'] == f]
            rows.append({'cutoff_hz': f, **{k: _median([r[k] for r in mine]) for k in
                                            ('median_delay_s', 'true_jitter_m',
                                             'median_settling_time_s',
                                             'median_steady_state_error_rms_m')}})
        best = min(r['median_delay_s'] for r in rows)
        fast = [r for r in rows if r['median_delay_s'] <= best * (1.0 + DELAY_TIE)]
        chosen = min(fast, key=lambda r: r['true_jitter_m'])
        cutoff = chosen['cutoff_hz']
    else:
        cutoff, chosen = candidates[len(candidates) // 2], {}
    ctrl = tuned_controller(c, pid, cutoff)
    small = small_signal_margins(ctrl, shared, plant, sigma0, ctrl.imc.enabled)
    return {'goal': goal.describe(), 'scale': scale, 'pid': to_flat(pid), 'imc_cutoff_hz': cutoff,
            'design_margins': design_margins(pid, ctrl, shared, plant).as_dict(),
            'small_signal_margins': small.as_dict(), 'sigma0_n_per_m': sigma0,
            'rolling_resistance_n': f_r, 'noise_std_m': noise_std_m,
            'imc_noise_force_n': noise_force_n(shared, noise_std_m, cutoff),
            'candidates': rows, 'predicted': chosen, 'controller': ctrl}


def _median(values: List[float]) -> float:
    finite = sorted(v for v in values if math.isfinite(v))
    return finite[len(finite) // 2] if finite else math.nan


def overlay_tree(result: Dict[str, Any]) -> Dict[str, Any]:
    """Return the parameters-file overlay: the tuned ``/**/axis_controller`` parameters."""
    params = {f'pid.{k}': v for k, v in result['pid'].items()
              if k in ('kp_n_per_m', 'ki_n_per_m_s', 'kd_n_s_per_m', 'derivative_filter_s',
                       'tracking_time_s')}
    params['imc.cutoff_hz'] = float(result['imc_cutoff_hz'])
    return {'/**/axis_controller': {'ros__parameters': params}}


def format_result(result: Dict[str, Any]) -> str:
    """Render the tuning result for people."""
    p, d, s = result['pid'], result['design_margins'], result['small_signal_margins']
    lines = [f'goal: {result["goal"]}',
             f'PID: Kp {p["kp_n_per_m"] / 1e6:.4g} N/um, Ki {p["ki_n_per_m_s"] / 1e6:.4g} '
             f'N/(um s), Kd {p["kd_n_s_per_m"] / 1e3:.4g} kN s/m, D filter '
             f'{p["derivative_filter_s"] * 1e3:.3g} ms, Tt {p["tracking_time_s"] * 1e3:.3g} ms '
             f'(scale {result["scale"]:.4f} of the shipped set)',
             f'IMC cut-off {result["imc_cutoff_hz"]:g} Hz (noise force '
             f'{result["imc_noise_force_n"] * 1e3:.0f} mN at sigma '
             f'{result["noise_std_m"] * 1e9:.2f} nm; sigma0 {result["sigma0_n_per_m"] / 1e6:.3g} '
             f'N/um, F_r {result["rolling_resistance_n"]:.3g} N)',
             f'predicted, design loop (PID on the rigid plant): crossover '
             f'{d["crossover_hz"]:.1f} Hz, phase margin {d["phase_margin_deg"]:.1f} deg, gain '
             f'margin {d["gain_margin_db"]:.1f} dB',
             f'predicted, small-signal loop at the force input (sigma0 spring, IMC as set): '
             f'crossover {s["crossover_hz"]:.1f} Hz, phase margin {s["phase_margin_deg"]:.1f} deg']
    for r in result['candidates']:
        mark = ' <-' if r['cutoff_hz'] == result['imc_cutoff_hz'] else ''
        lines.append(f'  IMC {r["cutoff_hz"]:7.1f} Hz: Delta-t {r["median_delay_s"] * 1e3:6.2f} '
                     f'ms, settling {r["median_settling_time_s"] * 1e3:6.1f} ms, true jitter '
                     f'{r["true_jitter_m"] * 1e9:5.2f} nm, ss RMS '
                     f'{r["median_steady_state_error_rms_m"] * 1e9:5.2f} nm{mark}')
    return '\n'.join(lines)


def main(argv: Optional[List[str]] = None) -> int:
    """Run the tuner; return the exit code."""
    args = build_parser().parse_args(argv)
    try:
        config = load_config(args.config) if args.config or not args.bag else None
        measured: Dict[str, Any] = {'notes': []}
        if args.bag:
            measured = measured_axis(args.bag, config)
            config = measured['config']
        assert config is not None
        friction = measured.get('friction')
        fc = config.driver.plant.friction
        sigma0 = friction.sigma0_n_per_m if friction else fc.initial_stiffness_n_per_m
        f_r = (friction.rolling_resistance_n if friction and friction.rolling_resistance_identified
               else fc.rolling_resistance_n)
        noise = measured.get('noise_std_m', config.shared.encoder.effective[0])
        result = tune(config, _goal(args), sigma0, f_r, noise, parse_seeds(args.seeds),
                      not args.no_study, args.scheduler, args.workers)
    except (AxisError, OSError, ValueError) as err:
        return fail(PROG, str(err).rstrip('.') + '.')
    frfs = measured.get('frf')
    if frfs:  # the new loop on the measured plant, at the measured lines of every band
        freqs = np.concatenate([r.freqs_hz for r in frfs])
        plant = np.concatenate([r.responses['plant'].values for r in frfs])
        order = np.argsort(freqs)
        lm = force_input_loop(result['controller'], config.shared, plant[order], freqs[order],
                              result['controller'].imc.enabled)
        result['measured_plant_margins'] = margins(freqs[order], lm).as_dict()
    out = Path(args.out)
    out.write_text(f'# tune: {result["goal"]}\n'
                   + yaml.safe_dump(overlay_tree(result), sort_keys=False), encoding='utf-8')
    result['overlay'] = str(out)
    result['notes'] = measured['notes']
    del result['controller']
    if args.json:
        print(dump_json(result))
    else:
        print(format_result(result))
        if 'measured_plant_margins' in result:
            m = result['measured_plant_margins']
            print(f"the new loop on the measured plant (the bag's nanometre excitations, "
                  f'{m["crossover_hz"]:.1f} Hz first crossover in their band): phase margin '
                  f'{m["phase_margin_deg"]:.1f} deg')
        for note in measured['notes']:
            print(f'note: {note}')
        print(f'overlay: {out} (bringup --params AXIS.yaml --params {out})')
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
