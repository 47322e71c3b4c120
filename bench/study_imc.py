"""
The IMC cut-off and DAC trade-offs on the simulated axis (prints tables).

Usage: ``python bench/study_imc.py``. Reverse plan of 6 x 25 nm, 1 s dwell, shipped defaults
otherwise. "jitter" is the jitter at rest of the *true* carriage position (what a metrology
user feels: ``core.steps.rest.jitter_at_rest_m``, the one definition, median over the steps),
"removed" the fraction of PID's Delta-t that PID + IMC removes, "settle" the settling time by
the last exit (measured, and of the true position: ``(k)`` steps settled of 6), "res" the
resolved steps.
"""

from pathlib import Path

from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.simulation.study import run_case
from friction_drive_axis.core.steps.plans import make_plan, step_sizes

CONFIG = load_params_file(Path(__file__).resolve().parent.parent / 'config' / 'axis_sim.yaml')
PLAN = make_plan(step_sizes('reverse', 25e-9, 6), 1.0, start_s=0.2)


def settle(s: dict, key: str) -> str:
    """Return a median settling time in ms with the steps that settled."""
    return f'{s["median_" + key] * 1e3:7.1f} ({s["n_" + key]:.0f})'


def row(label: str, overrides: dict, pid_delay: float) -> None:
    cfg = with_overrides(CONFIG, overrides)
    imc = run_case(cfg, PLAN, 'pid+imc')
    s = imc.summary
    removed = 1.0 - s['median_delay_s'] / pid_delay
    print(f'{label:>28} | {s["median_delay_s"] * 1e3:7.1f} {removed * 100:7.1f} % '
          f'{settle(s, "settling_time_s")} {settle(s, "true_settling_time_s")} '
          f'{s["median_true_jitter_rms_m"] * 1e9:8.2f} '
          f'{s["median_steady_state_error_rms_m"] * 1e9:9.2f} {s["resolved"]:3.0f}/6')


def main() -> None:
    pid = run_case(CONFIG, PLAN, 'pid')
    pid_delay = pid.summary['median_delay_s']
    print(f'PID alone: Delta-t {pid_delay * 1e3:.1f} ms, true jitter at rest '
          f'{pid.summary["median_true_jitter_rms_m"] * 1e9:.2f} nm')
    head = (f'{"PID + IMC":>28} | {"dt ms":>7} {"removed":>9} {"settle ms":>11} '
            f'{"T settle ms":>11} {"jitter":>8} {"ss rms nm":>9} {"res":>5}')
    print(head)
    for order in (1, 2):
        for cutoff in (5.0, 20.0, 50.0, 100.0, 170.0, 300.0, 450.0):
            row(f'order {order}, {cutoff:5.0f} Hz', {'controller.imc.order': order,
                                                     'controller.imc.cutoff_hz': cutoff},
                pid_delay)
    print('one sample of transport delay (realtime clock mode):')
    row('order 2, 300 Hz, realtime', {'shared.clock_mode': 'realtime',
                                      'shared.command_delay_samples': 1}, pid_delay)
    print('DAC resolution (order 2, 300 Hz):')
    for bits in (12, 14, 16):
        row(f'{bits}-bit DAC', {'shared.dac_bits': bits}, pid_delay)
    print('1 nm encoder (order 2, 300 Hz):')
    row('1nm encoder', {'shared.encoder.preset': '1nm'}, pid_delay)


if __name__ == '__main__':
    main()
