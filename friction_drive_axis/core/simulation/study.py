"""
Delta-t studies: a controller on the configured plant against the same on the frictionless one.

The paper's headline in numbers: PID alone shows the pre-rolling delay Delta-t (``t50`` minus the
``t50`` of the same controller on the frictionless plant); PID + IMC removes most of it.
"""

from dataclasses import dataclass
from typing import Dict, List, Optional

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.controller import CONTROLLER_MODES
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.simulation.closed_loop import (LateCommands, simulate,
                                                             SimulationResult)
from friction_drive_axis.core.steps.metrics import analyze_steps, StepMetrics, windows_from_steps
from friction_drive_axis.core.steps.plans import StepPlan
from friction_drive_axis.core.steps.summary import compare_controllers, summarize

#: the controller modes a study can run (``CONTROLLER_MODES``)
CONTROLLERS = tuple(CONTROLLER_MODES)

#: the controller settings of a frictionless plant (no friction model)
FRICTION_MODEL_OFF = {'controller.friction.feedforward': False,
                      'controller.friction.integral_gain_n_per_m_s': 0.0}


@dataclass
class CaseResult:
    """One controller on one plan: the run, its step metrics and their medians."""

    controller: str
    result: SimulationResult
    metrics: List[StepMetrics]
    summary: Dict[str, float]


def with_controller(config: AxisConfig, controller: str) -> AxisConfig:
    """Return ``config`` with the controller set to the mode ``controller`` (CONTROLLERS)."""
    if controller not in CONTROLLERS:
        raise ValueError(f'controller must be one of {CONTROLLERS}, got {controller!r}')
    return with_overrides(config, {f'controller.{k}': v
                                   for k, v in CONTROLLER_MODES[controller].items()})


def frictionless(config: AxisConfig) -> AxisConfig:
    """
    Return ``config`` on the frictionless plant (the nominal run for Delta-t).

    The controller's own friction model is switched off too: its stiffness integrator needs the
    pre-rolling spring (it is unstable without it), and the controller configured for a
    frictionless plant has no friction model.
    """
    return with_overrides(config, {'driver.plant.friction.model': 'none',
                                   **FRICTION_MODEL_OFF})


def plan_metrics(config: AxisConfig, plan: StepPlan, result: SimulationResult,
                 nominal: List[StepMetrics] = None) -> List[StepMetrics]:
    """Compute the step metrics of a run of ``plan``: measured position, and the true one."""
    windows = windows_from_steps([(s.time_s, s.size_m, s.target_m) for s in plan.steps],
                                 plan.duration_s)
    return analyze_steps(result.t_s, result.y_m, windows, config.sequencer.metrics,
                         config.shared.encoder.effective[0], nominal, result.x_true_m)


def run_case(config: AxisConfig, plan: StepPlan, controller: str,
             with_nominal: bool = True, late: Optional[LateCommands] = None) -> CaseResult:
    """
    Simulate ``controller`` on ``plan``; with ``with_nominal`` also on the frictionless plant.

    :param late: late commands (realtime), the same delays in the nominal run.
    :returns: the run on the configured plant, with ``delay_s`` filled in when a nominal run
        was made and the configured plant has friction.
    """
    cfg = with_controller(config, controller)
    nominal = None
    if with_nominal and cfg.driver.plant.friction.model != 'none':
        nom_cfg = frictionless(cfg)
        nominal = plan_metrics(nom_cfg, plan, simulate(nom_cfg, plan, late=late))
    result = simulate(cfg, plan, late=late)
    metrics = plan_metrics(cfg, plan, result, nominal)
    return CaseResult(controller, result, metrics, summarize(metrics))


def compare(pid: CaseResult, imc: CaseResult) -> Dict[str, object]:
    """Return the IMC's gain and price (``core.steps.summary.compare_controllers``)."""
    return compare_controllers(pid.summary, imc.summary)


def delay_removed_fraction(pid: CaseResult, imc: CaseResult) -> float:
    """Fraction of PID's median Delta-t (significant steps) that PID + IMC removes."""
    return compare(pid, imc)['delay_removed_fraction']
