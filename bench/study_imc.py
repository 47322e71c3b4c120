"""
The IMC cut-off and DAC trade-offs on the simulated axis (prints tables).

Usage: ``python bench/study_imc.py``. Reverse plan of 6 x 25 nm, 1 s dwell, shipped defaults
otherwise. "jitter" is the RMS of the *true* carriage position about its mean over the last
20 % of each dwell (what a metrology user feels), "removed" the fraction of PID's Delta-t that
PID + IMC removes.
"""

from pathlib import Path

from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.simulation.study import run_case
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
import numpy as np

CONFIG = load_params_file(Path(__file__).resolve().parent.parent / 'config' / 'axis_sim.yaml')
PLAN = make_plan(step_sizes('reverse', 25e-9, 6), 1.0, start_s=0.2)


def true_jitter_m(case) -> float:
    r = case.result
    out = []
    for s in PLAN.steps:
        t0, t1 = s.time_s + 0.8, s.time_s + 1.0
        seg = (r.t_s >= t0) & (r.t_s < t1)
        out.append(np.std(r.x_true_m[seg]))
    return float(np.median(out))


def row(label: str, overrides: dict, pid_delay: float) -> None:
    cfg = with_overrides(CONFIG, overrides)
    imc = run_case(cfg, PLAN, 'pid+imc')
    s = imc.summary
    removed = 1.0 - s['median_delay_s'] / pid_delay
    print(f'{label:>28} | {s["median_delay_s"] * 1e3:7.1f} {removed * 100:7.1f} % '
          f'{s["median_settling_time_s"] * 1e3:9.1f} {true_jitter_m(imc) * 1e9:8.2f} '
          f'{s["median_steady_state_error_rms_m"] * 1e9:9.2f} {s["resolved_fraction"] * 6:3.0f}/6')


def main() -> None:
    pid = run_case(CONFIG, PLAN, 'pid')
    pid_delay = pid.summary['median_delay_s']
    print(f'PID alone: Delta-t {pid_delay * 1e3:.1f} ms, true jitter '
          f'{true_jitter_m(pid) * 1e9:.2f} nm')
    head = (f'{"PID + IMC":>28} | {"dt ms":>7} {"removed":>9} {"settle ms":>9} {"jitter":>8} '
            f'{"ss rms nm":>9} {"res":>5}')
    print(head)
    for order in (1, 2):
        for cutoff in (5.0, 20.0, 50.0, 100.0, 170.0, 300.0, 450.0):
            row(f'order {order}, {cutoff:5.0f} Hz', {'controller.imc.order': order,
                                                     'controller.imc.cutoff_hz': cutoff},
                pid_delay)
    print('one sample of transport delay (realtime clock mode):')
    row('order 2, 300 Hz, realtime', {'shared.clock_mode': 'realtime'}, pid_delay)
    print('DAC resolution (order 2, 300 Hz):')
    for bits in (12, 14, 16):
        row(f'{bits}-bit DAC', {'shared.dac_bits': bits}, pid_delay)
    print('1 nm encoder (order 2, 300 Hz):')
    row('1nm encoder', {'shared.encoder.preset': '1nm'}, pid_delay)


if __name__ == '__main__':
    main()
