"""
``simulate``: run the closed loop offline (no ROS) and print the step metrics.

Usage::

    simulate [--config FILE] [--controller pid|pid+imc] [--pattern staircase|reverse|updown]
             [--step 25e-9] [--steps 6] [--dwell 1.0] [--rate 2000] [--encoder 16nm|1nm]
             [--friction on|off] [--seed 1] [--json] [--out FILE.npz|.csv]

The run calls exactly what the ROS nodes call (the plant's tick and the controller's update,
in the lockstep order), so a lockstep ROS run of the same file and seed reproduces ``--out``
bit for bit. With friction on, the same controller also runs on the frictionless plant to
give Delta-t per step.
"""

import argparse
import sys
import time
from typing import Any, Dict, List, Optional

from friction_drive_axis.analysis.step_table import metrics_table
from friction_drive_axis.cli.common import (closed_pipe_is_quiet, dump_json, EXIT_OK, fail,
                                            load_config)
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.config.schema import to_flat
from friction_drive_axis.core.control.tuning import TUNED_PID
from friction_drive_axis.core.simulation.study import CONTROLLERS, run_case
from friction_drive_axis.core.steps.plans import make_plan, PATTERNS, step_sizes
from friction_drive_axis.errors import AxisError

PROG = 'simulate'


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.strip().splitlines()[0])
    p.add_argument('--config', help='ROS 2 parameters file (default: config/axis_sim.yaml)')
    p.add_argument('--controller', choices=CONTROLLERS, default='pid+imc')
    p.add_argument('--pattern', choices=PATTERNS, help='step pattern (default: from config)')
    p.add_argument('--step', type=float, help='step size [m], e.g. 25e-9')
    p.add_argument('--steps', type=int, help='number of steps (updown: up, then as many down)')
    p.add_argument('--dwell', type=float, help='time between steps [s]')
    p.add_argument('--start', type=float, default=0.2, help='time of the first step [s]')
    p.add_argument('--rate', type=float, choices=sorted(TUNED_PID),
                   help='servo rate [Hz]; applies the PID tuned for it')
    p.add_argument('--encoder', choices=('16nm', '1nm'), help='encoder preset')
    p.add_argument('--friction', choices=('on', 'off'), help='pre-rolling friction')
    p.add_argument('--seed', type=int, help='encoder-noise seed')
    p.add_argument('--no-nominal', action='store_true',
                   help='skip the frictionless run (no Delta-t)')
    p.add_argument('--json', action='store_true', help='print JSON instead of a table')
    p.add_argument('--out', help='write the per-tick arrays to FILE.npz or FILE.csv')
    return p


def apply_arguments(config: AxisConfig, args: argparse.Namespace) -> AxisConfig:
    """Return the config with the command-line overrides applied."""
    overrides: Dict[str, Any] = {}
    if args.pattern is not None:
        overrides['sequencer.pattern'] = args.pattern
    if args.step is not None:
        overrides['sequencer.step_size_m'] = float(args.step)
    if args.steps is not None:
        overrides['sequencer.steps'] = args.steps
    if args.dwell is not None:
        overrides['sequencer.dwell_s'] = float(args.dwell)
    if args.rate is not None:
        overrides['shared.rate_hz'] = float(args.rate)
        overrides.update({f'controller.pid.{k}': v
                          for k, v in to_flat(TUNED_PID[float(args.rate)]).items()})
    if args.encoder is not None:
        overrides['shared.encoder.preset'] = args.encoder
    if args.friction is not None:
        overrides['driver.plant.friction.model'] = 'dahl' if args.friction == 'on' else 'none'
    if args.seed is not None:
        overrides['driver.plant.seed'] = args.seed
    return with_overrides(config, overrides)


def config_summary(config: AxisConfig, controller: str) -> Dict[str, Any]:
    """Return the few settings a reader of the output needs."""
    noise, resolution = config.shared.encoder.effective
    return {
        'controller': controller, 'rate_hz': config.shared.rate_hz,
        'clock_mode': config.shared.clock_mode, 'dac_bits': config.shared.dac_bits,
        'encoder_noise_std_m': noise, 'encoder_resolution_m': resolution,
        'friction': config.driver.plant.friction.model, 'seed': config.driver.plant.seed,
        'imc_cutoff_hz': config.controller.imc.cutoff_hz, 'imc_order': config.controller.imc.order,
        'pattern': config.sequencer.pattern, 'step_size_m': config.sequencer.step_size_m,
        'steps': config.sequencer.steps, 'dwell_s': config.sequencer.dwell_s,
    }


@closed_pipe_is_quiet
def main(argv: Optional[List[str]] = None) -> int:
    """Run the simulation; return the exit code."""
    args = build_parser().parse_args(argv)
    try:
        config = apply_arguments(load_config(args.config), args)
        seq = config.sequencer
        sizes = step_sizes(seq.pattern, seq.step_size_m, seq.steps, seq.custom_steps_m)
        plan = make_plan(sizes, seq.dwell_s, start_s=args.start,
                         limits=(config.shared.position_min_m, config.shared.position_max_m))
        if not args.json:
            print(f'{PROG}: {args.controller}, {len(sizes)} steps, {plan.duration_s:.2f} s at '
                  f'{config.shared.rate_hz:.0f} Hz ...', file=sys.stderr)
        wall = time.perf_counter()
        case = run_case(config, plan, args.controller, with_nominal=not args.no_nominal)
        wall = time.perf_counter() - wall
        if args.out:
            case.result.save(args.out)
    except (AxisError, OSError, ValueError) as err:
        return fail(PROG, str(err))
    if args.json:
        print(dump_json({'config': config_summary(config, args.controller),
                         'steps': [m.as_dict() for m in case.metrics],
                         'summary': case.summary, 'wall_time_s': wall}))
    else:
        print(metrics_table(case.metrics, f'{"step":>4}',
                            [f'{m.index + 1:>4}' for m in case.metrics]))
        s = case.summary
        print(f'median t50 {s["median_t50_s"] * 1e3:.1f} ms, median dt '
              f'{s["median_delay_s"] * 1e3:.1f} ms, median ss RMS '
              f'{s["median_steady_state_error_rms_m"] * 1e9:.2f} nm, resolved '
              f'{s["resolved_fraction"] * 100:.0f} % ({wall:.2f} s wall)')
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
