"""
Issue 18: the modes with every command one sample late (``shared.clock_mode: realtime``).

Usage: ``nice -n 10 python bench/study_quiet_modes_realtime.py``. ``simulate`` applies each
command one servo period late in realtime mode (the driver's playout of a late command); per
mode and encoder, reverse and staircase 25 nm (6 x 1 s): the median Delta-t removed (of PID's,
PID in the same mode), the median true jitter at rest, and the at-rest RMS error with a 0.5 N,
10 Hz load, and whether every run stayed within 1.5 steps of its targets at rest.
"""

from pathlib import Path
import sys

from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.simulation.study import run_case
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
from friction_drive_axis.core.steps.summary import compare_controllers

sys.path.insert(0, str(Path(__file__).resolve().parent))
from study_quiet_modes import CONFIG, load_job  # noqa: E402

MODES = ('pid', 'pid+imc', 'pid+friction')


def main() -> None:
    base = with_overrides(CONFIG, {'shared.clock_mode': 'realtime'})
    print(f'{"mode":12s} {"enc":5s} {"pattern":9s} | {"dt ms":>6s} {"removed":>7s} '
          f'{"jit nm":>6s} {"xPID":>5s} {"end dev":>7s}')
    for enc in ('16nm', '1nm'):
        cfg = with_overrides(base, {'shared.encoder.preset': enc})
        for pattern in ('staircase', 'reverse'):
            plan = make_plan(step_sizes(pattern, 25e-9, 6), 1.0, start_s=0.2)
            cases = {m: run_case(cfg, plan, m) for m in MODES}
            pid = cases['pid'].summary
            for m, c in cases.items():
                s = c.summary
                removed = compare_controllers(pid, s)['delay_removed_fraction']
                last = c.result.t_s > plan.duration_s - 0.5
                dev = float(max(abs(c.result.x_true_m[last] - c.result.target_m[last]))) / 25e-9
                print(f'{m:12s} {enc:5s} {pattern:9s} | {s["median_delay_s"] * 1e3:6.1f} '
                      f'{removed * 100:6.1f}% {s["median_true_jitter_rms_m"] * 1e9:6.2f} '
                      f'{s["median_true_jitter_rms_m"] / pid["median_true_jitter_rms_m"]:5.2f} '
                      f'{dev:7.2f}')
    print('\nload 0.5 N at 10 Hz, at-rest RMS of the true error (reverse 25 nm, realtime):')
    import study_quiet_modes
    study_quiet_modes.CONFIG = base
    for m in MODES:
        row = [load_job(((m, e), m, e))[1] for e in ('16nm', '1nm')]
        print(f'  {m:12s} ' + ' / '.join(f'{v * 1e9:6.1f} nm' for v in row))


if __name__ == '__main__':
    main()
