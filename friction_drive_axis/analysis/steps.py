"""
The steps of a recorded run and their metrics, recomputed from the recorded signals.

Steps come from ``step_events`` (what the sequencer reported: plan, window, controller, its live
metrics; :mod:`~friction_drive_axis.analysis.event_steps`) or, without events or with
``ignore_events``, from the set-point changes
(:mod:`~friction_drive_axis.analysis.setpoint_steps`), within each time base of the recording
(:mod:`~friction_drive_axis.analysis.time_bases`). Either way the metrics are recomputed on the
recorded ``joint_states`` with the function ``simulate`` and the sequencer use,
:func:`~friction_drive_axis.core.steps.metrics.analyze_steps`, over the windows the sequencer uses
(:func:`~friction_drive_axis.core.steps.report.windows_of`), one call per plan (``resolved`` and
``first_after_reversal`` depend on the previous step of the same plan), with the configuration
stored in the bag and the live parameter changes recorded before the plan
(:mod:`~friction_drive_axis.analysis.parameter_changes`). So on a bag holding every sample the
recomputed metrics equal the live ones bit for bit. Delta-t comes from each plan re-simulated
without friction (:mod:`~friction_drive_axis.analysis.nominal`). A bag of the simulated
backend holds the carriage's true state too: the ``true_*`` metrics come from it (the live
sequencer does not know them).

What a summary leaves out is counted (:func:`~friction_drive_axis.core.steps.summary.summarize`):
steps cut short (``aborted`` on their event) and steps during which the driver's output was off
or faulted (``faulted``: from the recorded ``enabled``), and the Delta-t removal is flagged when
few steps are behind it or when the PID and PID + IMC plans ran with other parameters.
"""

from dataclasses import dataclass, field, fields
import math
from typing import Dict, List, Optional, Sequence, Tuple

from friction_drive_axis import interface
from friction_drive_axis.analysis.event_steps import plans_from_events
from friction_drive_axis.analysis.nominal import nominal_metrics
from friction_drive_axis.analysis.parameter_changes import config_at, relevant_changes
from friction_drive_axis.analysis.recorded import RecordedRun
from friction_drive_axis.analysis.setpoint_steps import plans_from_setpoints
from friction_drive_axis.analysis.time_bases import segments, Signals
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.simulation.study import CONTROLLERS, with_controller
from friction_drive_axis.core.steps.metrics import analyze_steps, StepMetrics, TRUE_FIELDS
from friction_drive_axis.core.steps.report import StepReport, windows_of
from friction_drive_axis.core.steps.summary import compare_controllers, summarize
from friction_drive_axis.errors import BagError
from friction_drive_axis.timebase import NS_PER_S
import numpy as np

#: metric fields that the live and recomputed values are compared on (the sequencer knows
#: neither the nominal run nor the true position)
COMPARED_FIELDS = tuple(f.name for f in fields(StepMetrics)
                        if f.name not in ('index', 'delay_s') + TRUE_FIELDS)


@dataclass(frozen=True)
class AnalyzedStep:
    """One step: what was commanded, its window, the recomputed and the live metrics."""

    plan_id: int
    step_id: int
    kind: str
    controller: str
    time_ns: int
    window_end_ns: int
    size_m: float
    target_m: float
    metrics: StepMetrics
    live: Optional[StepMetrics] = None
    segment: int = 0
    aborted: bool = False    #: cut short (~/abort, output off, stalled input), or timed out
    faulted: bool = False    #: the driver's output was off or faulted during the window

    def mismatches(self, rel: float = 0.0) -> List[str]:
        """Return the metric fields where the recomputed value differs from the live one."""
        if self.live is None:
            return []
        out = []
        for name in COMPARED_FIELDS:
            a, b = getattr(self.metrics, name), getattr(self.live, name)
            if isinstance(a, float) and isinstance(b, float):
                if math.isnan(a) and math.isnan(b):
                    continue
                if not (a == b or abs(a - b) <= rel * max(abs(a), abs(b))):
                    out.append(name)
            elif a != b:
                out.append(name)
        return out


@dataclass
class Analysis:
    """The analyzed steps of a run and their summaries."""

    run: RecordedRun
    source: str
    steps: List[AnalyzedStep]
    segments: List[Tuple[int, int]]
    notes: List[str] = field(default_factory=list)
    #: per plan id, the part of its configuration a comparison of controllers assumes equal
    #: (shared section, plant, controller but imc.enabled, metric settings)
    plan_configs: Dict[int, tuple] = field(default_factory=dict)

    def by_controller(self) -> Dict[str, List[AnalyzedStep]]:
        """Return the steps per controller, in step order."""
        out: Dict[str, List[AnalyzedStep]] = {}
        for s in self.steps:
            out.setdefault(s.controller, []).append(s)
        return out

    def summaries(self) -> Dict[str, Dict[str, float]]:
        """Return ``core.steps.summary.summarize`` per controller and over all steps."""
        def summary(steps: Sequence[AnalyzedStep]) -> Dict[str, float]:
            return summarize([s.metrics for s in steps], [s.aborted for s in steps],
                             [s.faulted for s in steps])
        out = {c: summary(steps) for c, steps in self.by_controller().items()}
        out['all'] = summary(self.steps)
        return out

    def comparison(self) -> Optional[Dict[str, object]]:
        """
        Return the IMC's gain and price (``compare_controllers``), flagged; None without both.

        Flagged, besides too few steps: PID and PID + IMC plans measured with different
        parameters (other than ``imc.enabled``), e.g. a gain changed between them.
        """
        s = self.summaries()
        if 'pid' not in s or 'pid+imc' not in s:
            return None
        flags = []
        if len(set(self.plan_configs.values())) > 1:
            flags.append('the PID and PID + IMC plans ran with different parameters (besides '
                         'imc.enabled): the removal compares different axes')
        return compare_controllers(s['pid'], s['pid+imc'], flags)

    def delay_removed_fraction(self) -> float:
        """Return the fraction of PID's median Delta-t that PID + IMC removes (nan if n/a)."""
        c = self.comparison()
        return c['delay_removed_fraction'] if c is not None else math.nan


def analyze_run(run: RecordedRun, ignore_events: bool = False, nominal: bool = True
                ) -> Analysis:
    """
    Find the steps of a run and compute their metrics from the recorded signals.

    :param run: the loaded bag.
    :param ignore_events: find the steps from the set-points even when step events exist.
    :param nominal: re-simulate each plan on the frictionless plant for Delta-t.
    :raises BagError: when the bag has no configuration record (the metric settings, the
        encoder noise and the servo period come from it).
    """
    config = run.config
    if config is None:
        raise BagError(f'{run.path} holds no usable configuration ({run.config_source}), so its '
                       'steps cannot be analyzed.')
    if len(run.joint_states) == 0:
        raise BagError(f'{run.path} has no joint_states samples.')
    bounds = segments(run.joint_states.stamp_ns)
    signals = [Signals(run, b, e) for b, e in bounds]
    notes: List[str] = []
    if len(signals) > 1:
        notes.append(f'the driver time base restarted {len(signals) - 1} time(s): '
                     f'{len(signals)} segments analyzed separately')
    use_events = bool(run.step_events) and not ignore_events
    plans = plans_from_events(run, signals, notes) if use_events else []
    if use_events and not plans:  # e.g. a bag of an older sequencer: other event keys
        notes.append('no step event could be read: the steps are found from the set-points')
        use_events = False
    if use_events:
        source = interface.STEP_EVENTS
    else:
        plans = plans_from_setpoints(run, config, signals, notes)
        source = 'setpoints'
    steps: List[AnalyzedStep] = []
    plan_configs: Dict[int, tuple] = {}
    cache: Dict[tuple, List[StepMetrics]] = {}
    changes = relevant_changes(run.namespace, run.parameter_changes)
    for seg, reports in plans:
        controller = reports[0].controller
        if controller not in CONTROLLERS:
            controller = _infer_controller(run, config, reports, signals[seg])
        windows = windows_of(reports)
        sig = signals[seg]
        plan_config = config
        if changes:  # the parameters in effect when the plan's first step was commanded
            start_log, end_log = _log_span(sig, reports)
            plan_config = config_at(config, changes, start_log, notes)
            during = sorted({c.name for c, _ in changes if start_log < c.log_ns <= end_log})
            if during:
                notes.append(f'plan {reports[0].plan_id} ran while {", ".join(during)} changed: '
                             'measured with the values at its start')
        plan_configs[reports[0].plan_id] = _compared_part(plan_config)
        reference = nominal_metrics(plan_config, controller, reports, cache) if (
            nominal and plan_config.driver.plant.friction.model != 'none') else None
        metrics = analyze_steps(sig.t_s, sig.y_m, windows, plan_config.sequencer.metrics,
                                plan_config.shared.encoder.effective[0], reference,
                                sig.x_true_m)
        for report, m in zip(sorted(reports, key=lambda r: r.step_id), metrics):
            live = report.metrics if use_events else None
            steps.append(AnalyzedStep(report.plan_id, report.step_id, report.kind, controller,
                                      report.command_stamp_ns, report.window_end_ns,
                                      report.size_m, report.target_m, m, live, seg,
                                      report.aborted or report.timed_out,
                                      _output_off(run, sig, report)))
    return Analysis(run, source, steps, bounds, notes, plan_configs)


def _compared_part(config: AxisConfig) -> tuple:
    """Return what must not change between plans whose controllers are compared."""
    normal = with_controller(config, 'pid+imc')  # the modes compared differ in these only
    return (normal.shared, normal.driver.plant, normal.controller, normal.sequencer.metrics)


def _output_off(run: RecordedRun, sig: Signals, report: StepReport) -> bool:
    """Tell whether the driver's output was off at any time in the step's window."""
    enabled = run.enabled
    if len(enabled) == 0 or len(sig.log_ns) == 0:
        return False
    start, end = _log_span(sig, [report])
    log, on = enabled.log_ns, enabled.values[:, 0]
    i = int(np.searchsorted(log, start, side='right'))
    state_at_start = on[i - 1] if i > 0 else 1.0
    j = int(np.searchsorted(log, end, side='right'))
    return bool(state_at_start == 0.0 or np.any(on[i:j] == 0.0))


def disabled_spans(run: RecordedRun, sig: Signals) -> List[Tuple[int, int]]:
    """Return the ``[begin, end)`` stamps [ns] of one time base during which the output was off."""
    enabled = run.enabled
    if len(enabled) == 0 or len(sig.log_ns) == 0:
        return []
    out: List[Tuple[int, int]] = []
    off_since: Optional[int] = None
    for log, on in zip(enabled.log_ns.tolist(), enabled.values[:, 0].tolist()):
        k = min(int(np.searchsorted(sig.log_ns, log)), len(sig.stamp_ns) - 1)
        stamp = int(sig.stamp_ns[k])
        if on == 0.0 and off_since is None:
            off_since = stamp
        elif on != 0.0 and off_since is not None:
            out.append((off_since, stamp))
            off_since = None
    if off_since is not None:
        out.append((off_since, int(sig.stamp_ns[-1])))
    return [(b, e) for b, e in out if e > b]


def _log_span(sig: Signals, reports: Sequence[StepReport]) -> Tuple[int, int]:
    """Return the receive times of the samples at a plan's first step and window end."""
    start = min(r.command_stamp_ns for r in reports)
    end = max(r.window_end_ns for r in reports)
    i, j = np.searchsorted(sig.stamp_ns, [start, end])
    last = len(sig.log_ns) - 1
    return int(sig.log_ns[min(i, last)]), int(sig.log_ns[min(j, last)])


def _infer_controller(run: RecordedRun, config: AxisConfig, reports: Sequence[StepReport],
                      sig: Signals) -> str:
    """PID + IMC when the IMC compensation is non-zero in the plan's windows."""
    cs = run.controller_state
    if len(cs) and 'imc_compensation_n' in cs.names and len(sig.log_ns):
        begin = min(r.command_stamp_ns for r in reports)
        end = max(r.window_end_ns for r in reports)
        # records of this time base: received while its samples were
        inside = ((cs.stamp_ns >= begin) & (cs.stamp_ns < end) & (cs.log_ns >= sig.log_ns[0])
                  & (cs.log_ns <= sig.log_ns[-1] + NS_PER_S // 10))
        if inside.any():
            comp = cs.column('imc_compensation_n')[inside]
            return 'pid+imc' if np.any(np.abs(comp) > 0.0) else 'pid'
    return 'pid+imc' if config.controller.imc.enabled else 'pid'
