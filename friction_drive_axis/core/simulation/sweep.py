"""
Parameter studies: configuration values swept through the offline closed loop, one case each.

A :class:`Sweep` is a base configuration, a step plan and axes of values; its cases are the
Cartesian product of the axes. An axis is a dotted configuration key (``controller.imc.cutoff_hz``,
``shared.dac_bits``, ``driver.plant.seed``...) or one of the plan's own keys (:data:`PLAN_KEYS`:
the step size, pattern, number of steps and dwell, and the controller). :func:`run_case` is a pure
function of the sweep and the case's values: it builds the case's configuration and plan,
simulates it with :func:`~friction_drive_axis.core.simulation.study.run_case` (with the
frictionless run for Delta-t) and returns its metrics, computed with the package's step metrics
(:func:`~friction_drive_axis.core.steps.summary.summarize`; the *true* position's jitter at rest is
the median of the steps' ``true_jitter_rms_m``, the package's one jitter-at-rest definition in
:mod:`~friction_drive_axis.core.steps.rest`). So a case gives the same numbers bit for bit
wherever it runs: in this process, in a process pool, or on a Dask worker.
"""

from dataclasses import dataclass, field
import itertools
from typing import Any, Dict, List, Mapping, Sequence, Tuple

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import with_overrides
from friction_drive_axis.core.simulation.study import CONTROLLERS, run_case as run_plan
from friction_drive_axis.core.steps.plans import make_plan, PATTERNS, step_sizes
from friction_drive_axis.core.steps.summary import summarize
from friction_drive_axis.errors import ConfigurationError

#: keys of a case that set the plan, not the configuration
PLAN_KEYS = ('step_m', 'pattern', 'steps', 'dwell_s', 'controller')
#: the metrics of a case, in table order (SI)
METRICS = ('median_delay_s', 'median_t50_s', 'median_settling_time_s', 'median_overshoot_m',
           'median_steady_state_error_rms_m', 'true_jitter_m', 'resolved_fraction')


@dataclass(frozen=True)
class Sweep:
    """A base configuration, a plan and the values to sweep."""

    config: AxisConfig
    axes: Tuple[Tuple[str, Tuple[Any, ...]], ...]
    plan: Mapping[str, Any] = field(default_factory=lambda: {
        'step_m': 25e-9, 'pattern': 'reverse', 'steps': 4, 'dwell_s': 0.4,
        'controller': 'pid+imc'})
    start_s: float = 0.1

    def cases(self) -> List[Dict[str, Any]]:
        """Return every case: one value per axis, in product order (the last axis fastest)."""
        names = [name for name, _ in self.axes]
        return [dict(zip(names, values))
                for values in itertools.product(*(v for _, v in self.axes))]

    def check(self) -> None:
        """
        Build every case's configuration once, so that a bad value fails before any runs.

        :raises ConfigurationError: an unknown key or a value the schema refuses.
        """
        for case in self.cases():
            case_setup(self, case)


def parse_axis(text: str) -> Tuple[str, Tuple[Any, ...]]:
    """
    Parse ``key=v1,v2,...`` (numbers as int or float as written, else strings).

    :raises ConfigurationError: no ``=`` or no value.
    """
    key, sep, values = text.partition('=')
    items = [v.strip() for v in values.split(',') if v.strip()]
    if not sep or not key.strip() or not items:
        raise ConfigurationError('--set', text, 'KEY=V1,V2,... (e.g. controller.imc.cutoff_hz='
                                 '100.0,300.0)')
    return key.strip(), tuple(_value(v) for v in items)


def _value(text: str) -> Any:
    if text in ('true', 'false'):
        return text == 'true'
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def case_setup(sweep: Sweep, case: Mapping[str, Any]) -> Tuple[AxisConfig, Any, str]:
    """Return the case's configuration, plan and controller."""
    plan_args = dict(sweep.plan)
    overrides = {}
    for key, value in case.items():
        if key in PLAN_KEYS:
            plan_args[key] = value
        else:
            overrides[key] = float(value) if isinstance(value, int) and _is_float(
                sweep.config, key) else value
    config = with_overrides(sweep.config, overrides) if overrides else sweep.config
    controller = plan_args['controller']
    if controller not in CONTROLLERS:
        raise ConfigurationError('controller', controller, f'one of {CONTROLLERS}')
    if plan_args['pattern'] not in PATTERNS:
        raise ConfigurationError('pattern', plan_args['pattern'], f'one of {PATTERNS}')
    plan = make_plan(step_sizes(plan_args['pattern'], float(plan_args['step_m']),
                                int(plan_args['steps'])), float(plan_args['dwell_s']),
                     start_s=sweep.start_s)
    return config, plan, controller


def _is_float(config: AxisConfig, key: str) -> bool:
    node: Any = config
    for part in key.split('.'):
        node = getattr(node, part, None)
    return isinstance(node, float)


def run_case(sweep: Sweep, case: Mapping[str, Any]) -> Dict[str, Any]:
    """
    Simulate one case and return its values and metrics (a pure function of its arguments).

    :returns: the case's values, then :data:`METRICS` (nan where undefined).
    """
    config, plan, controller = case_setup(sweep, case)
    result = run_plan(config, plan, controller)
    summary = summarize(result.metrics)
    out: Dict[str, Any] = dict(case)
    for name in METRICS:
        out[name] = summary['median_true_jitter_rms_m' if name == 'true_jitter_m' else name]
    return out


def run_serial(sweep: Sweep, cases: Sequence[Mapping[str, Any]]) -> List[Dict[str, Any]]:
    """Run the cases one after the other in this process."""
    return [run_case(sweep, case) for case in cases]
