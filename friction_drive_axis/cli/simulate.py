"""
``simulate``: run the closed loop offline (no ROS) and print the step metrics.

Usage::

    simulate [--config FILE] [--controller pid|pid+imc|pid+friction|...]
             [--pattern staircase|reverse|updown]
             [--step 25e-9] [--steps 6] [--dwell 1.0] [--rate 2000] [--encoder 16nm|1nm]
             [--friction on|off] [--seed 1] [--late P2,P3 [--late-seed 12]]
             [--command-delay D] [--no-nominal] [--no-compare] [--json] [--out FILE.npz|.csv]

The run calls exactly what the ROS nodes call (the plant's tick and the controller's update,
in the lockstep order), so a lockstep ROS run of the same file and seed reproduces ``--out``
bit for bit. With friction on, the same controller also runs on the frictionless plant to
give Delta-t per step. Every metric is given on the measured position and, next to it, on the
true carriage position (``T`` columns). With PID + IMC, PID alone runs the same plan too, so
the summary shows the IMC's gain next to its price (Delta-t removed, true jitter at rest).

``--late 0.3,0.05`` runs ``clock_mode: realtime`` with late commands: 30 % of them reach the
driver two periods after their state, 5 % three, the rest one (seeded by ``--late-seed``, the
same delays in the frictionless run and in PID's); the driver plays them out
``command_delay_samples`` late (``--command-delay``; 2 unless the file sets it) and pays a later
one back.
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
from friction_drive_axis.core.simulation.closed_loop import LateCommands
from friction_drive_axis.core.simulation.study import (CaseResult, compare, CONTROLLERS,
                                                       FRICTION_MODEL_OFF, run_case,
                                                       with_controller)
from friction_drive_axis.core.steps.plans import make_plan, PATTERNS, step_sizes
from friction_drive_axis.core.steps.summary import format_comparison, metrics_floor
from friction_drive_axis.errors import AxisError

PROG = 'simulate'


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser."""
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.strip().splitlines()[0])
    p.add_argument('--config', help='ROS 2 parameters file (default: config/axis_sim.yaml)')
    p.add_argument('--controller', choices=CONTROLLERS, default='pid+friction',
                   help='controller mode (default: pid+friction, the shipped default)')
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
    p.add_argument('--late', metavar='P2,P3',
                   help='realtime with late commands: fractions two and three periods late')
    p.add_argument('--late-seed', type=int, default=12, help='seed of the late commands')
    p.add_argument('--command-delay', type=int, metavar='D',
                   help='command_delay_samples: periods from a state to its command (realtime)')
    p.add_argument('--no-nominal', action='store_true',
                   help='skip the frictionless run (no Delta-t)')
    p.add_argument('--no-compare', action='store_true',
                   help='skip the run of PID alone (no gain and price line)')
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
        if args.friction == 'off':  # the stiffness integrator needs the pre-rolling spring
            overrides.update(FRICTION_MODEL_OFF)
    if args.seed is not None:
        overrides['driver.plant.seed'] = args.seed
    if args.late is not None:
        overrides['shared.clock_mode'] = 'realtime'
    if args.command_delay is not None:
        overrides['shared.command_delay_samples'] = args.command_delay
    return with_overrides(config, overrides)


def late_commands(args: argparse.Namespace) -> Optional[LateCommands]:
    """
    Return the delay model of ``--late P2,P3`` (None without it).

    :raises ValueError: not two fractions that add up to at most one.
    """
    if args.late is None:
        return None
    parts = args.late.split(',')
    try:
        two, three = (float(v) for v in parts)
    except ValueError:
        raise ValueError(f'--late needs two fractions P2,P3 (e.g. 0.3,0.05), got '
                         f'{args.late!r}') from None
    return LateCommands(two, three, args.late_seed)


def config_summary(config: AxisConfig, controller: str) -> Dict[str, Any]:
    """Return the settings a reader of the output needs: gains, IMC, encoder, rate, plan."""
    noise, resolution = config.shared.encoder.effective
    mode = with_controller(config, controller).controller
    pid, imc, fr = mode.pid, mode.imc, mode.friction
    return {
        'controller': controller, 'rate_hz': config.shared.rate_hz,
        'clock_mode': config.shared.clock_mode, 'dac_bits': config.shared.dac_bits,
        'encoder_preset': config.shared.encoder.preset,
        'command_delay_samples': config.shared.command_delay,
        'encoder_noise_std_m': noise, 'encoder_resolution_m': resolution,
        'friction': config.driver.plant.friction.model, 'seed': config.driver.plant.seed,
        'kp_n_per_m': pid.kp_n_per_m, 'ki_n_per_m_s': pid.ki_n_per_m_s,
        'kd_n_s_per_m': pid.kd_n_s_per_m,
        'imc_cutoff_hz': imc.cutoff_hz, 'imc_order': imc.order,
        'imc_model_input': imc.model_input, 'imc_enabled': imc.enabled,
        'imc_rest_cutoff_hz': imc.rest_cutoff_hz,
        'friction_feedforward': fr.feedforward,
        'stiffness_integral_gain_n_per_m_s': fr.integral_gain_n_per_m_s,
        'model_sigma0_n_per_m': fr.stiffness_n_per_m,
        'model_rolling_resistance_n': fr.rolling_resistance_n,
        'dac_noise_shaping': mode.dac_noise_shaping,
        'pattern': config.sequencer.pattern, 'step_size_m': config.sequencer.step_size_m,
        'steps': config.sequencer.steps, 'dwell_s': config.sequencer.dwell_s,
    }


def _modes(c: Dict[str, Any]) -> str:
    """Return the IMC and the friction model's settings in use, for people."""
    parts = [f'IMC order {c["imc_order"]} at {c["imc_cutoff_hz"]:g} Hz'
             + (f' ({c["imc_rest_cutoff_hz"]:g} Hz at rest)' if c['imc_rest_cutoff_hz'] else '')
             + f' ({c["imc_model_input"]})' if c['imc_enabled'] else 'IMC off']
    if c['friction_feedforward'] or c['stiffness_integral_gain_n_per_m_s']:
        parts.append(f'friction model sigma0 {c["model_sigma0_n_per_m"] * 1e-6:.3g} N/um, F_r '
                     f'{c["model_rolling_resistance_n"]:.3g} N (feed-forward '
                     f'{"on" if c["friction_feedforward"] else "off"}, stiffness integrator '
                     f'{c["stiffness_integral_gain_n_per_m_s"]:.3g} N/(m s))')
    if c['dac_noise_shaping']:
        parts.append('DAC noise shaping')
    return ', '.join(parts)


def format_config(c: Dict[str, Any]) -> str:
    """Return the run's configuration as one line for people."""
    return (f'{c["controller"]} at {c["rate_hz"]:g} Hz ({c["clock_mode"]}), Kp '
            f'{c["kp_n_per_m"] * 1e-6:.3g} N/um, Ki {c["ki_n_per_m_s"] * 1e-6:.3g} N/(um s), '
            f'Kd {c["kd_n_s_per_m"] * 1e-3:.3g} kN s/m, {_modes(c)}, encoder '
            f'{c["encoder_preset"]} '
            f'(sigma {c["encoder_noise_std_m"] * 1e9:.3g} nm, counts '
            f'{c["encoder_resolution_m"] * 1e9:g} nm), {c["dac_bits"]}-bit DAC, friction '
            f'{c["friction"]}, seed {c["seed"]}' + _late_text(c))


def _late_text(c: Dict[str, Any]) -> str:
    """Return the realtime command delay and the late commands of the run ('' in lockstep)."""
    if c['clock_mode'] != 'realtime':
        return ''
    late = c.get('late_commands')
    return (f', commands played out {c["command_delay_samples"]} periods late'
            + (f', {late["two"]:g} of them 2 and {late["three"]:g} 3 periods late (seed '
               f'{late["seed"]})' if late else ''))


def resolution_floor(config: AxisConfig, case: CaseResult) -> Dict[str, float]:
    """
    Return the resolution floor of the plan: configured (encoder noise alone) and measured.

    Both are the step the test detects half of the time between two steady-state windows of
    the plan's dwell: ``configured_m`` on white encoder noise, ``measured_m`` with the median
    standard error of the shifts this run measured (encoder noise and the carriage's jitter).
    """
    floor = metrics_floor(config.sequencer.metrics, config.shared, config.sequencer.dwell_s)
    return {'configured_m': floor.configured_m,
            'measured_m': floor.measured_m(case.summary['median_shift_se_m']),
            'window_samples': float(floor.window_samples), 'alpha': floor.alpha}


def format_summary(case: CaseResult) -> str:
    """Return the summary of one controller's steps, with the counts behind every median."""
    s = case.summary
    n = int(s['steps'])

    def ms(key: str) -> str:
        v = s[f'median_{key}']
        return f'{v * 1e3:.1f} ms' if v == v else 'n/a'

    def nm(key: str) -> str:
        v = s[f'median_{key}']
        return f'{v * 1e9:.2f} nm' if v == v else 'n/a'
    return (f'{case.controller}: {n} steps: {s["significant"]:.0f} significant, '
            f'{s["accurate"]:.0f} accurate, {s["resolved"]:.0f} resolved; median dt '
            f'{ms("delay_s")} ({s["n_delay_s"]:.0f} timed), true dt {ms("true_delay_s")} '
            f'({s["n_true_delay_s"]:.0f}); settled {s["n_settling_time_s"]:.0f} of {n} (median '
            f'{ms("settling_time_s")}), true {s["n_true_settling_time_s"]:.0f} of {n} '
            f'({ms("true_settling_time_s")}); in position {s["in_position"]:.0f} of {n} '
            f'({ms("in_position_s")}); true jitter at rest {nm("true_jitter_rms_m")}; ss RMS '
            f'{nm("steady_state_error_rms_m")}')


@closed_pipe_is_quiet
def main(argv: Optional[List[str]] = None) -> int:
    """Run the simulation; return the exit code."""
    args = build_parser().parse_args(argv)
    try:
        config = apply_arguments(load_config(args.config), args)
        late = late_commands(args)
        seq = config.sequencer
        sizes = step_sizes(seq.pattern, seq.step_size_m, seq.steps, seq.custom_steps_m)
        plan = make_plan(sizes, seq.dwell_s, start_s=args.start,
                         limits=(config.shared.position_min_m, config.shared.position_max_m))
        if not args.json:
            print(f'{PROG}: {args.controller}, {len(sizes)} steps, {plan.duration_s:.2f} s at '
                  f'{config.shared.rate_hz:.0f} Hz ...', file=sys.stderr)
        wall = time.perf_counter()
        case = run_case(config, plan, args.controller, with_nominal=not args.no_nominal,
                        late=late)
        wall = time.perf_counter() - wall
        reference = None
        if args.controller != 'pid' and not args.no_compare:
            reference = run_case(config, plan, 'pid', with_nominal=not args.no_nominal,
                                 late=late)
        if args.out:
            case.result.save(args.out)
    except (AxisError, OSError, ValueError) as err:
        return fail(PROG, str(err))
    summary = config_summary(config, args.controller)
    if late is not None:
        summary['late_commands'] = {'two': late.two, 'three': late.three, 'seed': late.seed}
    floor = resolution_floor(config, case)
    comparison = compare(reference, case) if reference is not None else None
    if args.json:
        out: Dict[str, Any] = {'config': summary, 'steps': [m.as_dict() for m in case.metrics],
                               'summary': case.summary, 'resolution_floor': floor,
                               'wall_time_s': wall}
        if reference is not None:
            out['pid_summary'] = reference.summary
            out['comparison'] = comparison
        print(dump_json(out))
        return EXIT_OK
    print(format_config(summary))
    print(metrics_table(case.metrics, f'{"step":>4}',
                        [f'{m.index + 1:>4}' for m in case.metrics]))
    print(format_summary(case))
    if reference is not None:
        print(format_summary(reference))
        print(format_comparison(comparison))
    print(f'resolution floor {floor["configured_m"] * 1e9:.3g} nm from the encoder noise '
          f'alone, {floor["measured_m"] * 1e9:.3g} nm with the noise this run measured '
          f'(one-sided alpha {floor["alpha"]:g}, steady-state windows of '
          f'{floor["window_samples"]:.0f} samples; {wall:.2f} s wall)')
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
