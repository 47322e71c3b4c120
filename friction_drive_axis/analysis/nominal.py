"""
Delta-t of recorded steps: each plan re-simulated on the frictionless plant.

The plan (the same controller, steps and windows) is shifted to start at :data:`NOMINAL_START_S`
and run without friction with :func:`~friction_drive_axis.core.simulation.closed_loop.simulate`;
``delay_s = t50 - t50(nominal)``, as ``simulate`` computes it (and ``true_delay_s`` from the
true positions, where the bag has them).
"""

from typing import Dict, List, Sequence

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.simulation.closed_loop import simulate
from friction_drive_axis.core.simulation.study import frictionless, with_controller
from friction_drive_axis.core.steps.metrics import analyze_steps, StepMetrics, StepWindow
from friction_drive_axis.core.steps.plans import PlannedStep, StepPlan
from friction_drive_axis.core.steps.report import StepReport
from friction_drive_axis.timebase import NS_PER_S, ns_to_s
import numpy as np

#: time of the first step of a nominal re-simulation (as ``simulate``'s default --start) [s]
NOMINAL_START_S = 0.2


def nominal_metrics(config: AxisConfig, controller: str, reports: Sequence[StepReport],
                    cache: Dict[tuple, List[StepMetrics]]) -> List[StepMetrics]:
    """
    Return the metrics of the plan of ``reports`` re-simulated without friction.

    :param cache: results by configuration and plan shape (controller, start, relative steps
        and windows); a plan already simulated is not simulated again.
    """
    ordered = sorted(reports, key=lambda r: r.step_id)
    t0 = ordered[0].command_stamp_ns
    shift = round(NOMINAL_START_S * NS_PER_S) - t0
    start_m = ordered[0].target_m - ordered[0].size_m
    key = (config, controller, start_m, tuple((r.command_stamp_ns - t0, r.size_m, r.target_m,
                                               r.window_end_ns - t0) for r in ordered))
    if key in cache:
        return cache[key]
    cfg = frictionless(with_controller(config, controller))
    if -10.0 <= start_m <= 10.0:
        cfg = with_overrides(cfg, {'driver.plant.initial_position_m': float(start_m)})
    steps = tuple(PlannedStep(k, r.command_stamp_ns + shift, r.size_m, r.target_m)
                  for k, r in enumerate(ordered))
    last = ordered[-1]
    plan = StepPlan(start_m, last.window_end_ns - last.command_stamp_ns, steps)
    result = simulate(cfg, plan)
    shifted = [StepWindow(ns_to_s(r.command_stamp_ns + shift), r.size_m, r.target_m,
                          ns_to_s(r.window_end_ns + shift)) for r in ordered]
    t_s = ns_to_s(np.arange(result.ticks, dtype=np.int64) * cfg.shared.period_ns)
    metrics = analyze_steps(t_s, result.y_m, shifted, cfg.sequencer.metrics,
                            cfg.shared.encoder.effective[0], x_true=result.x_true_m)
    cache[key] = metrics
    return metrics
