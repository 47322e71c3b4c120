"""
The steps of a recorded run and their metrics, recomputed from the recorded signals.

Steps come from ``step_events`` (what the sequencer reported: plan, window, controller, its
live metrics) or, without events or with ``ignore_events``, from the set-point changes. Either
way the metrics are recomputed on the recorded ``joint_states`` with the function ``simulate``
and the sequencer use, :func:`~friction_drive_axis.core.metrics.analyse_steps`, over the windows
the sequencer uses (:func:`~friction_drive_axis.core.step_report.windows_of`), one call per plan
(``resolved`` and ``first_after_reversal`` depend on the previous step of the same plan), with
the configuration stored in the bag. So on a bag holding every sample the recomputed metrics
equal the live ones bit for bit.

Windows from set-points: the steps of a plan (``~/run``) are those one configured dwell apart;
their windows are exactly the sequencer's. An isolated step (``~/step_forward``, ``~/move_to``)
gets the sequencer's single-step window, replayed from the samples: the settle check every
``SETTLE_CHECK_S`` of sample time, the window then ending once its steady-state part starts after
the settle was confirmed (at most ``settle_timeout_s``). Step sizes are the configured ones when
the set-points agree with them to 1e-15 m (they differ only by rounding).

Delta-t: each plan is re-simulated (:func:`~friction_drive_axis.core.simulation.simulate`) on the
frictionless plant with the same controller, steps and windows, shifted to start at
:data:`NOMINAL_START_S`; ``delay_s = t50 - t50(nominal)``, as ``simulate`` computes it.
"""

from dataclasses import dataclass, field, fields
import math
from typing import Dict, List, Optional, Sequence, Tuple

from friction_drive_axis.bag.recorded import RecordedRun
from friction_drive_axis.core.config import AxisConfig
from friction_drive_axis.core.errors import BagError
from friction_drive_axis.core.metrics import analyse_steps, StepMetrics, StepWindow, summarize
from friction_drive_axis.core.params_file import with_overrides
from friction_drive_axis.core.plans import PlannedStep, StepPlan
from friction_drive_axis.core.sequencing import HOLD_MEAN_S, SETTLE_CHECK_S, StepSequencer
from friction_drive_axis.core.simulation import simulate
from friction_drive_axis.core.step_report import parse_step_event, StepReport, windows_of
from friction_drive_axis.core.study import CONTROLLERS, frictionless, with_controller
from friction_drive_axis.core.timebase import ns_to_s
import numpy as np

NS_PER_S = 1_000_000_000
#: time of the first step of a nominal re-simulation (as ``simulate``'s default --start) [s]
NOMINAL_START_S = 0.2
#: set-points that differ from a configured step size by less than this are that size [m]
SIZE_SNAP_M = 1e-15
#: the first step of a time base is the configured size when within this fraction of it
FIRST_STEP_SNAP = 0.25
#: metric fields that the live and recomputed values are compared on
COMPARED_FIELDS = tuple(f.name for f in fields(StepMetrics)
                        if f.name not in ('index', 'delay_s'))


@dataclass(frozen=True)
class AnalysedStep:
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
    """The analysed steps of a run and their summaries."""

    run: RecordedRun
    source: str
    steps: List[AnalysedStep]
    segments: List[Tuple[int, int]]
    notes: List[str] = field(default_factory=list)

    def by_controller(self) -> Dict[str, List[AnalysedStep]]:
        """Return the steps per controller, in step order."""
        out: Dict[str, List[AnalysedStep]] = {}
        for s in self.steps:
            out.setdefault(s.controller, []).append(s)
        return out

    def summaries(self) -> Dict[str, Dict[str, float]]:
        """Return :func:`~friction_drive_axis.core.metrics.summarize` per controller and all."""
        out = {c: summarize([s.metrics for s in steps])
               for c, steps in self.by_controller().items()}
        out['all'] = summarize([s.metrics for s in self.steps])
        return out

    def delay_removed_fraction(self) -> float:
        """Return the fraction of PID's median Delta-t that PID + IMC removes (nan if n/a)."""
        s = self.summaries()
        if 'pid' not in s or 'pid+imc' not in s:
            return math.nan
        pid, imc = s['pid']['median_delay_s'], s['pid+imc']['median_delay_s']
        if not (math.isfinite(pid) and math.isfinite(imc)) or pid == 0.0:
            return math.nan
        return 1.0 - imc / pid


def segments(stamp_ns: np.ndarray) -> List[Tuple[int, int]]:
    """Split samples (receive order) into time bases: a new one where the stamp goes back."""
    if len(stamp_ns) == 0:
        return []
    cuts = np.flatnonzero(np.diff(stamp_ns) < 0) + 1
    bounds = [0, *cuts.tolist(), len(stamp_ns)]
    return list(zip(bounds[:-1], bounds[1:]))


class _Signals:
    """One time base of the recording: stamps, times and positions, duplicates dropped."""

    def __init__(self, run: RecordedRun, begin: int, end: int) -> None:
        stamp = run.joint_states.stamp_ns[begin:end]
        y = run.joint_states.values[begin:end, 0]
        keep = np.concatenate(([True], np.diff(stamp) > 0)) if len(stamp) else stamp > 0
        self.stamp_ns = stamp[keep]
        self.t_s = ns_to_s(self.stamp_ns)
        self.y_m = y[keep]
        self.log_ns = run.joint_states.log_ns[begin:end][keep]

    def contains(self, t_ns: int) -> bool:
        return len(self.stamp_ns) > 0 and self.stamp_ns[0] <= t_ns <= self.stamp_ns[-1]

    def mean_between(self, begin_ns: int, end_ns: int) -> Optional[float]:
        i, j = np.searchsorted(self.stamp_ns, [begin_ns, end_ns + 1])
        return float(np.mean(self.y_m[i:j])) if j > i else None


def analyse_run(run: RecordedRun, ignore_events: bool = False, nominal: bool = True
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
                       'steps cannot be analysed.')
    if len(run.joint_states) == 0:
        raise BagError(f'{run.path} has no joint_states samples.')
    bounds = segments(run.joint_states.stamp_ns)
    signals = [_Signals(run, b, e) for b, e in bounds]
    notes: List[str] = []
    if len(signals) > 1:
        notes.append(f'the driver time base restarted {len(signals) - 1} time(s): '
                     f'{len(signals)} segments analysed separately')
    use_events = bool(run.step_events) and not ignore_events
    if use_events:
        plans = _plans_from_events(run, signals, notes)
        source = 'step_events'
    else:
        plans = _plans_from_setpoints(run, config, signals, notes)
        source = 'setpoints'
    steps: List[AnalysedStep] = []
    cache: Dict[tuple, List[StepMetrics]] = {}
    for seg, reports in plans:
        controller = reports[0].controller
        if controller not in CONTROLLERS:
            controller = _infer_controller(run, config, reports, signals[seg])
        windows = windows_of(reports)
        sig = signals[seg]
        nominal_metrics = _nominal(config, controller, reports, cache) if (
            nominal and config.driver.plant.friction.model != 'none') else None
        metrics = analyse_steps(sig.t_s, sig.y_m, windows, config.sequencer.metrics,
                                config.shared.encoder.effective[0], nominal_metrics)
        for report, m in zip(sorted(reports, key=lambda r: r.step_id), metrics):
            live = report.metrics if use_events else None
            steps.append(AnalysedStep(report.plan_id, report.step_id, report.kind, controller,
                                      report.command_stamp_ns, report.window_end_ns,
                                      report.size_m, report.target_m, m, live, seg))
    return Analysis(run, source, steps, bounds, notes)


# -- steps from step_events ---------------------------------------------------------------------
def _segment_of(signals: Sequence[_Signals], t_ns: int, log_ns: int) -> Optional[int]:
    """Return the time base of a stamp: the latest started before ``log_ns`` that holds it."""
    candidates = [k for k, s in enumerate(signals) if s.contains(t_ns)]
    if not candidates:
        return None
    started = [k for k in candidates if signals[k].log_ns[0] <= log_ns]
    return (started or candidates)[-1]


def _plans_from_events(run: RecordedRun, signals: Sequence[_Signals], notes: List[str]
                       ) -> List[Tuple[int, List[StepReport]]]:
    groups: Dict[Tuple[int, int, int], List[StepReport]] = {}
    generation, last_id = 0, 0
    for event in run.step_events:  # in receive order
        try:
            report = parse_step_event(event.values)
        except (ValueError, TypeError) as err:
            notes.append(f'step event at {event.stamp_ns} ns not understood ({err}); skipped')
            continue
        if report.step_id <= last_id:
            generation += 1  # the sequencer restarted: its plan ids start again
        last_id = report.step_id
        seg = _segment_of(signals, report.command_stamp_ns, event.log_ns)
        if seg is None:
            notes.append(f'step {report.step_id} (plan {report.plan_id}) lies outside the '
                         'recorded joint_states; skipped')
            continue
        groups.setdefault((seg, generation, report.plan_id), []).append(report)
    out = []
    for (seg, _, _), reports in sorted(groups.items(), key=lambda kv: min(
            r.command_stamp_ns for r in kv[1])):
        reports.sort(key=lambda r: r.step_id)
        ids = [r.step_id for r in reports]
        if ids != list(range(ids[0], ids[0] + len(ids))):
            notes.append(f'plan {reports[0].plan_id}: step events missing (steps {ids}); the '
                         'step after a missing one is measured as a first step')
        out.append((seg, reports))
    return out


# -- steps from set-points ----------------------------------------------------------------------
def _snap(size: float, candidates: Sequence[float], rel: float = 0.0) -> float:
    for c in candidates:
        if abs(size - c) <= max(SIZE_SNAP_M, rel * abs(c)):
            return c
    return size


def _plans_from_setpoints(run: RecordedRun, config: AxisConfig, signals: Sequence[_Signals],
                          notes: List[str]) -> List[Tuple[int, List[StepReport]]]:
    sp = run.setpoints
    if len(sp) == 0:
        notes.append('no set-points in the bag: no steps')
        return []
    seq = StepSequencer(config.shared, config.sequencer)
    period = config.shared.period_ns
    c = config.sequencer
    dwell_ns = max(1, round(round(c.dwell_s * NS_PER_S) / period)) * period
    candidates = sorted({c.step_size_m, -c.step_size_m, *c.custom_steps_m}, key=abs)
    # per time base: the target in effect from each stamp on (a repeated stamp: the last wins)
    per_segment: Dict[int, Dict[int, float]] = {}
    for stamp, log, target in zip(sp.stamp_ns.tolist(), sp.log_ns.tolist(),
                                  sp.values[:, 0].tolist()):
        seg = _segment_of(signals, stamp, log)
        if seg is None:
            continue  # takes effect outside the recorded samples
        per_segment.setdefault(seg, {})[stamp] = target
    plans: List[Tuple[int, List[StepReport]]] = []
    next_id = 1
    for seg in sorted(per_segment):
        sig = signals[seg]
        prev: Optional[float] = None
        steps: List[Tuple[int, float, float]] = []
        for stamp in sorted(per_segment[seg]):
            target = per_segment[seg][stamp]
            if prev is None:
                now = stamp - seq.lead_ns  # the sequencer's latest sample when it planned
                prev = sig.mean_between(now - round(HOLD_MEAN_S * NS_PER_S) + 1, now)
                if prev is None:
                    notes.append(f'set-point at {stamp} ns has no samples before it; its step '
                                 'size is unknown; skipped')
                    prev = target
                    continue
            if target != prev:
                size = _snap(target - prev, candidates)
                if not steps and size not in candidates:
                    # not planned by the sequencer from the held position: the configured size
                    # when it is close (the start is then target - size)
                    size = _snap(size, candidates, FIRST_STEP_SNAP)
                    if size in candidates:
                        notes.append(f'first step at {stamp} ns: size taken as the configured '
                                     f'{size!r} m (set-point minus held position differs)')
                steps.append((stamp, size, target))
            prev = target
        groups: List[List[Tuple[int, float, float]]] = []
        for step in steps:
            if groups and step[0] - groups[-1][-1][0] == dwell_ns:
                groups[-1].append(step)
            else:
                groups.append([step])
        for k, group in enumerate(groups):
            plan_id = len(plans) + 1
            if len(group) > 1:
                reports = [_report(next_id + i, plan_id, 'run', s, (
                    group[i + 1][0] if i + 1 < len(group) else s[0] + dwell_ns))
                    for i, s in enumerate(group)]
            else:
                end = _single_step_end(sig, config, seq, group[0])
                limit = groups[k + 1][0][0] if k + 1 < len(groups) else None
                if limit is not None and end > limit:
                    end = limit
                reports = [_report(next_id, plan_id, 'step', group[0], end)]
            next_id += len(reports)
            plans.append((seg, reports))
    return plans


def _report(step_id: int, plan_id: int, kind: str, step: Tuple[int, float, float],
            end_ns: int) -> StepReport:
    stamp, size, target = step
    empty = StepMetrics(0, ns_to_s(stamp), size, 1 if size > 0 else -1, False, math.nan, target,
                        *([math.nan] * 11), resolved=False)
    return StepReport(step_id, plan_id, kind, size, target, stamp, end_ns, empty, 0, 0,
                      controller='unknown')


def _single_step_end(sig: _Signals, config: AxisConfig, seq: StepSequencer,
                     step: Tuple[int, float, float]) -> int:
    """Replay the sequencer's settle check of a single step; return its window end [ns]."""
    stamp, size, target = step
    period = config.shared.period_ns
    m_cfg = config.sequencer.metrics
    timeout = stamp + math.ceil(round(config.sequencer.settle_timeout_s * NS_PER_S) / period) \
        * period
    check_ns = round(SETTLE_CHECK_S * NS_PER_S)
    noise = config.shared.encoder.effective[0]
    now = stamp + period
    last = int(sig.stamp_ns[-1])
    f = m_cfg.steady_state_fraction
    while now <= last:
        final = now - seq.close_after_ns + period
        if final > stamp:
            window = StepWindow(ns_to_s(stamp), size, target, ns_to_s(final + 1))
            m = analyse_steps(sig.t_s, sig.y_m, [window], m_cfg, noise)[0]
            if math.isfinite(m.settling_time_s):
                confirmed = m.settling_time_s + m_cfg.settle_dwell_s
                length = max(confirmed / (1.0 - f) if f < 1.0 else confirmed,
                             m_cfg.baseline_s / f)
                ticks = math.ceil(round(length * NS_PER_S) / period)
                return min(stamp + ticks * period, timeout)
        if now >= timeout:
            return timeout
        now += check_ns
    return min(timeout, last + period)


def _infer_controller(run: RecordedRun, config: AxisConfig, reports: Sequence[StepReport],
                      sig: _Signals) -> str:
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


# -- Delta-t ------------------------------------------------------------------------------------
def _nominal(config: AxisConfig, controller: str, reports: Sequence[StepReport],
             cache: Dict[tuple, List[StepMetrics]]) -> List[StepMetrics]:
    """Return the metrics of the plan of ``reports`` re-simulated without friction."""
    ordered = sorted(reports, key=lambda r: r.step_id)
    t0 = ordered[0].command_stamp_ns
    shift = round(NOMINAL_START_S * NS_PER_S) - t0
    start_m = ordered[0].target_m - ordered[0].size_m
    key = (controller, start_m, tuple((r.command_stamp_ns - t0, r.size_m, r.target_m,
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
    metrics = analyse_steps(t_s, result.y_m, shifted, cfg.sequencer.metrics,
                            cfg.shared.encoder.effective[0])
    cache[key] = metrics
    return metrics
