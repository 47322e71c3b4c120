"""
The paper's headline on the simulated axis: Delta-t and resolution per case (prints a table).

Usage: ``python bench/headline_table.py [--config FILE]``. Both controllers, 25 and 50 nm,
staircase and reverse, both encoder presets; medians over 6 steps of 1 s each.
"""

import argparse
from pathlib import Path

from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.simulation.study import delay_removed_fraction, run_case
from friction_drive_axis.core.steps.plans import make_plan, step_sizes

CONFIG = Path(__file__).resolve().parent.parent / 'config' / 'axis_sim.yaml'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--config', default=str(CONFIG))
    args = parser.parse_args()
    base = load_params_file(args.config)
    print(f'{"encoder":>7} {"pattern":>9} {"step":>5} | {"PID dt ms":>9} {"t50 ms":>7} '
          f'{"res":>4} | {"IMC dt ms":>9} {"t50 ms":>7} {"res":>4} {"ss err nm":>9} '
          f'{"ss rms nm":>9} | removed')
    for encoder in ('16nm', '1nm'):
        cfg = with_overrides(base, {'shared.encoder.preset': encoder})
        for pattern in ('staircase', 'reverse'):
            for size in (25e-9, 50e-9):
                plan = make_plan(step_sizes(pattern, size, 6), 1.0, start_s=0.2)
                pid = run_case(cfg, plan, 'pid')
                imc = run_case(cfg, plan, 'pid+imc')
                p, i = pid.summary, imc.summary
                worst = max(abs(m.steady_state_error_mean_m) for m in imc.metrics)
                print(f'{encoder:>7} {pattern:>9} {size * 1e9:>3.0f}nm | '
                      f'{p["median_delay_s"] * 1e3:>9.1f} {p["median_t50_s"] * 1e3:>7.1f} '
                      f'{p["resolved_fraction"] * 6:>2.0f}/6 | '
                      f'{i["median_delay_s"] * 1e3:>9.1f} {i["median_t50_s"] * 1e3:>7.1f} '
                      f'{i["resolved_fraction"] * 6:>2.0f}/6 {worst * 1e9:>9.2f} '
                      f'{i["median_steady_state_error_rms_m"] * 1e9:>9.2f} | '
                      f'{delay_removed_fraction(pid, imc) * 100:5.1f} %')
    print('dt: median Delta-t = t50 - t50 of the same controller on the frictionless plant; '
          'ss err: worst |steady-state mean error| of PID + IMC; ss rms: median RMS error.')


if __name__ == '__main__':
    main()
