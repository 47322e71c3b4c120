"""
Issue 18: delay removal without the jitter - every controller mode against PID and today's IMC.

Usage::

    nice -n 10 python bench/study_quiet_modes.py [--workers 2] [--steps 6] [--only MODE ...]
        [--no-robust] [--no-cost]

Per mode (``core.config.controller.CONTROLLER_MODES``), both encoders, 25 and 50 nm steps,
staircase and reverse patterns, ``--steps`` steps of 1 s dwell (the shipped
``config/axis_sim.yaml`` otherwise), through ``core.simulation.study.run_case``: the step
metrics (``core.steps``) of the run against the same mode on the frictionless plant, where
the controller's own friction model is off (``study.frictionless``):

* ``dt ms``: median Delta-t (measured, the campaign's) and ``removed`` = 1 - dt / PID's dt
  (``summary.compare_controllers``); ``t90 ms`` median (measured); ``os %`` median true
  overshoot; ``jit nm`` median true jitter at rest (``core.steps.rest.jitter_at_rest_m``, the
  one definition) and ``xPID`` that over PID's; ``ss nm`` median steady-state RMS (measured);
* robustness: ``removed`` with the plant's sigma0 and F_r each at -30 % / +30 % (the controller
  keeps the configured model), against PID on the same plant; ``stable``: every such run ends
  within 1.5 steps of its targets with a true jitter below 5x the nominal one;
* ``load nm``: RMS of (true position - target) over the second half of every dwell with a 0.5 N,
  10 Hz load, reverse 25 nm, against today's IMC (``xIMC``);
* loop at rest (``core.control.rest_loop``): modulus margin min|1 + L| on sigma0, the worst over
  0.7, 1, 1.3 and 2.6 sigma0, the same with a command one sample late (realtime), and the
  smallest true stiffness (x sigma0) the loop is stable on;
* ``us/tick``: median cost of ``AxisController.update`` (pure Python), best of 7 interleaved
  rounds replaying a recorded loop.
"""

import argparse
import math
from multiprocessing import Pool
from pathlib import Path
import time
from typing import Dict, List, Tuple

from friction_drive_axis.core.config.controller import CONTROLLER_MODES
from friction_drive_axis.core.config.params_file import load_params_file, with_overrides
from friction_drive_axis.core.control.controller import AxisController
from friction_drive_axis.core.control.rest_loop import analyse, min_stable_sigma
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.simulation.study import run_case, with_controller
from friction_drive_axis.core.steps.plans import make_plan, step_sizes
from friction_drive_axis.core.steps.summary import compare_controllers
import numpy as np

CONFIG = load_params_file(Path(__file__).resolve().parent.parent / 'config' / 'axis_sim.yaml')
SIGMA0 = CONFIG.driver.plant.friction.initial_stiffness_n_per_m
FR = CONFIG.driver.plant.friction.rolling_resistance_n
DWELL = 1.0
ROBUST = {'s0-30': {'driver.plant.friction.initial_stiffness_n_per_m': 0.7 * SIGMA0},
          # (the stiffer spring needs a shorter plant sub-step: PlantConfig's own rule)
          's0+30': {'driver.plant.friction.initial_stiffness_n_per_m': 1.3 * SIGMA0,
                    'driver.plant.substep_max_s': 2.0e-4},
          'Fr-30': {'driver.plant.friction.rolling_resistance_n': 0.7 * FR},
          'Fr+30': {'driver.plant.friction.rolling_resistance_n': 1.3 * FR}}
LOAD = {'driver.plant.load.amplitude_n': 0.5, 'driver.plant.load.frequency_hz': 10.0}
CASES = [(e, p, s) for e in ('16nm', '1nm') for p in ('staircase', 'reverse')
         for s in (25e-9, 50e-9)]


def plan_for(pattern: str, size: float, steps: int):
    """Return the step plan of a case."""
    return make_plan(step_sizes(pattern, size, steps), DWELL, start_s=0.2)


def job(args) -> Tuple[tuple, Dict[str, float]]:
    """Run one mode on one case and plant; return its summary (in a worker)."""
    key, mode, enc, pattern, size, steps, plant = args
    cfg = with_overrides(CONFIG, {'shared.encoder.preset': enc, **ROBUST.get(plant, {})})
    plan = plan_for(pattern, size, steps)
    case = run_case(cfg, plan, mode)
    s = dict(case.summary)
    x, target = case.result.x_true_m, case.result.target_m
    last = case.result.t_s > plan.duration_s - 0.5 * DWELL
    s['end_dev_steps'] = float(np.max(np.abs(x[last] - target[last]))) / size
    return key, s


def load_job(args) -> Tuple[tuple, float]:
    """RMS of the true at-rest error with the periodic load (in a worker)."""
    key, mode, enc = args
    cfg = with_overrides(with_controller(CONFIG, mode), {'shared.encoder.preset': enc, **LOAD})
    plan = plan_for('reverse', 25e-9, 3)
    r = simulate(cfg, plan)
    t, x, target = r.t_s, r.x_true_m, r.target_m
    err2 = []
    for i, s in enumerate(plan.steps):
        end = plan.steps[i + 1].time_s if i + 1 < len(plan.steps) else plan.duration_s
        rest = (t >= s.time_s + 0.5 * DWELL) & (t < end)
        err2.append(np.mean((x[rest] - target[rest]) ** 2))
    return key, float(math.sqrt(np.mean(err2)))


def per_tick_costs_us(modes: List[str], ticks: int = 4000, rounds: int = 7) -> Dict[str, float]:
    """Return the median cost of ``AxisController.update`` per tick [us] for each mode."""
    recs = {}
    for n in modes:
        cfg = with_controller(CONFIG, n)
        plant = FrictionDrivePlant(cfg.driver.plant, cfg.shared)
        ctrl = AxisController(cfg.shared, cfg.controller)
        ctrl.reset(plant.output())
        rec = []
        for k in range(ticks):
            target = 25e-9 * ((k // 1000) % 2)
            y, acted = plant.output(), plant.applied_force_n
            rec.append((y, target, acted))
            plant.apply(ctrl.update(y, target, acted))
        recs[n] = (cfg, rec)
    best = {n: np.full(ticks, np.inf) for n in modes}
    clock = time.perf_counter_ns
    for _ in range(rounds):
        for n, (cfg, rec) in recs.items():
            ctrl = AxisController(cfg.shared, cfg.controller)
            ctrl.reset(rec[0][0])
            update = ctrl.update
            spent = np.empty(ticks)
            for k, (y, target, acted) in enumerate(rec):
                t0 = clock()
                update(y, target, acted)
                spent[k] = clock() - t0
            best[n] = np.minimum(best[n], spent)
    return {n: float(np.median(v)) / 1e3 for n, v in best.items()}


def loop_row(mode: str) -> str:
    """Return the linearised loop at rest: margins and the smallest stable stiffness."""
    cfg = with_controller(CONFIG, mode)
    lams = (0.0, 1.0) if cfg.controller.imc.enabled and cfg.controller.imc.rest_cutoff_hz else (
        1.0,)
    parts = []
    for lam in lams:
        res = [analyse(cfg, s * SIGMA0, lam) for s in (0.7, 1.0, 1.3, 2.6)]
        late = analyse(cfg, SIGMA0, lam, delay_samples=1)
        smin = min_stable_sigma(cfg, 2.6 * SIGMA0, lam) / SIGMA0
        tag = '' if len(lams) == 1 else ('rest ' if lam == 0.0 else 'move ')
        parts.append(f'{tag}{"stable" if all(r["stable"] for r in res) else "UNSTABLE"} '
                     f's_m {res[1]["modulus_margin"]:.2f} (PM >= {res[1]["pm_deg"]:.0f} deg), '
                     f'worst {min(r["modulus_margin"] for r in res):.2f}; 1 late: '
                     f'{"stable" if late["stable"] else "UNSTABLE"} s_m '
                     f'{late["modulus_margin"]:.2f}; stable for sigma >= {smin:.2f} sigma0')
    return ' | '.join(parts)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--workers', type=int, default=2)
    p.add_argument('--steps', type=int, default=6)
    p.add_argument('--only', nargs='+', choices=list(CONTROLLER_MODES),
                   help='modes (pid and pid+imc always run)')
    p.add_argument('--no-robust', action='store_true')
    p.add_argument('--no-cost', action='store_true')
    args = p.parse_args()
    modes = ['pid', 'pid+imc'] + [m for m in CONTROLLER_MODES if m not in ('pid', 'pid+imc')
                                  and (not args.only or m in args.only)]
    plants = [''] + ([] if args.no_robust else list(ROBUST))
    jobs = [((m, c, pl), m, c[0], c[1], c[2], args.steps, pl)
            for m in modes for c in CASES for pl in plants]
    loads = [((m, e), m, e) for m in modes for e in ('16nm', '1nm')]
    t0 = time.time()
    with Pool(args.workers) as pool:
        res = dict(pool.map(job, jobs, chunksize=1))
        load = dict(pool.map(load_job, loads, chunksize=1))
    print(f'{len(jobs)} cases + {len(loads)} load runs in {time.time() - t0:.0f} s '
          f'({args.workers} workers)\n')
    print(f'{"mode":12s} {"enc":5s} {"pattern":9s} {"nm":>3s} | {"dt ms":>6s} {"removed":>7s} '
          f'{"t90 ms":>6s} {"os %":>5s} {"jit nm":>6s} {"xPID":>5s} {"ss nm":>6s} | '
          + ' '.join(f'{k:>7s}' for k in ROBUST) + ' stable')
    worst: Dict[str, Dict[str, float]] = {m: {'removed': 1.0, 'xpid': 0.0, 'robust': 1.0,
                                              'stable': 1.0} for m in modes}
    for c in CASES:
        pid = res[('pid', c, '')]
        for m in modes:
            s = res[(m, c, '')]
            cmp = compare_controllers(pid, s)
            removed = cmp['delay_removed_fraction']
            xpid = s['median_true_jitter_rms_m'] / pid['median_true_jitter_rms_m']
            row = (f'{m:12s} {c[0]:5s} {c[1]:9s} {c[2] * 1e9:3.0f} | '
                   f'{s["median_delay_s"] * 1e3:6.1f} {removed * 100:6.1f}% '
                   f'{s["median_t90_s"] * 1e3:6.1f} {s["median_true_overshoot_pct"]:5.1f} '
                   f'{s["median_true_jitter_rms_m"] * 1e9:6.2f} {xpid:5.2f} '
                   f'{s["median_steady_state_error_rms_m"] * 1e9:6.2f} |')
            w = worst[m]
            w['removed'] = min(w['removed'], removed)
            w['xpid'] = max(w['xpid'], xpid)
            ok = True
            for pl in plants[1:]:
                rs, rp = res[(m, c, pl)], res[('pid', c, pl)]
                rr = compare_controllers(rp, rs)['delay_removed_fraction']
                row += f' {rr * 100:6.1f}%'
                w['robust'] = min(w['robust'], rr)
                ok = ok and rs['end_dev_steps'] < 1.5 and (
                    rs['median_true_jitter_rms_m'] < 5.0 * s['median_true_jitter_rms_m'])
            w['stable'] = min(w['stable'], float(ok))
            print(row + (f' {"yes" if ok else "NO"}' if plants[1:] else ''))
    costs = {} if args.no_cost else per_tick_costs_us(modes)
    print('\nsummary over the 8 cases (removal and jitter: worst case; load: 0.5 N at 10 Hz, '
          "at-rest RMS, x today's IMC):")
    print(f'{"mode":12s} {"min removed":>11s} {"max xPID":>8s} {"min rem +-30%":>13s} '
          f'{"stable":>6s} {"load 16/1 nm":>14s} {"xIMC 16/1":>10s} {"us/tick":>7s}')
    for m in modes:
        w = worst[m]
        l16, l1 = load[(m, '16nm')], load[(m, '1nm')]
        i16, i1 = load[('pid+imc', '16nm')], load[('pid+imc', '1nm')]
        print(f'{m:12s} {w["removed"] * 100:10.1f}% {w["xpid"]:8.2f} '
              f'{w["robust"] * 100 if plants[1:] else math.nan:12.1f}% '
              f'{"yes" if w["stable"] else "NO":>6s} {l16 * 1e9:6.1f}/{l1 * 1e9:6.1f} '
              f'{l16 / i16:4.2f}/{l1 / i1:4.2f} {costs.get(m, math.nan):7.2f}')
    print('\nloop at rest (linearised on the pre-rolling spring):')
    for m in modes:
        print(f'  {m:12s} {loop_row(m)}')


if __name__ == '__main__':
    main()
