"""
The steps of a recorded run found from its set-point changes, with the sequencer's windows.

For a run without step events (or analyzed with ``ignore_events``): a set-point that differs
from the one before it is a step. The steps of a plan (``~/run``) are those one configured dwell
apart; their windows are exactly the sequencer's. An isolated step (``~/step_forward``,
``~/move_to``) gets the sequencer's single-step window, replayed from the samples: the
in-position check every ``SETTLE_CHECK_S`` of sample time, the window then ending once its
steady-state part starts after the step was confirmed in position (at most
``settle_timeout_s``). Step sizes are the
configured ones when the set-points agree with them to 1e-15 m (they differ only by rounding).
"""

import math
from typing import Dict, List, Optional, Sequence, Tuple

from friction_drive_axis.analysis.recorded import RecordedRun
from friction_drive_axis.analysis.time_bases import segment_of, Signals
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.control.reference import move_profile_ns
from friction_drive_axis.core.steps.metrics import empty_metrics, in_position_time_s, StepWindow
from friction_drive_axis.core.steps.report import StepReport
from friction_drive_axis.core.steps.windows import (close_after_ns, HOLD_MEAN_S,
                                                    in_position_window_end_ns, lead_ns,
                                                    SETTLE_CHECK_S)
from friction_drive_axis.timebase import NS_PER_S, ns_to_s
import numpy as np

#: set-points that differ from a configured step size by less than this are that size [m]
SIZE_SNAP_M = 1e-15
#: the first step of a time base is the configured size when within this fraction of it
FIRST_STEP_SNAP = 0.25


def _snap(size: float, candidates: Sequence[float], rel: float = 0.0) -> float:
    for c in candidates:
        if abs(size - c) <= max(SIZE_SNAP_M, rel * abs(c)):
            return c
    return size


def plans_from_setpoints(run: RecordedRun, config: AxisConfig, signals: Sequence[Signals],
                         notes: List[str]) -> List[Tuple[int, List[StepReport]]]:
    """
    Return ``(time base, the plan's step reports)`` per plan found in the set-points.

    The reports carry the step, its window and ``controller='unknown'``; their metrics are
    empty (to be computed on the samples).

    :param notes: gets a sentence for every set-point skipped or step size taken as configured.
    """
    sp = run.setpoints
    if len(sp) == 0:
        notes.append('no set-points in the bag: no steps')
        return []
    lead = lead_ns(config.sequencer, config.shared.period_ns)
    period = config.shared.period_ns
    c = config.sequencer
    dwell_ns = max(1, round(round(c.dwell_s * NS_PER_S) / period)) * period
    candidates = sorted({c.step_size_m, -c.step_size_m, *c.custom_steps_m}, key=abs)
    # per time base: the target in effect from each stamp on (a repeated stamp: the last wins)
    per_segment: Dict[int, Dict[int, float]] = {}
    profiles: Dict[Tuple[int, int], Tuple[float, float]] = {}  # a profiled move's limits
    for stamp, log, target, v_max, a_max in zip(
            sp.stamp_ns.tolist(), sp.log_ns.tolist(), *sp.values.T.tolist()):
        seg = segment_of(signals, stamp, log)
        if seg is None:
            continue  # takes effect outside the recorded samples
        per_segment.setdefault(seg, {})[stamp] = target
        profiles[(seg, stamp)] = (v_max, a_max)
    plans: List[Tuple[int, List[StepReport]]] = []
    next_id = 1
    for seg in sorted(per_segment):
        sig = signals[seg]
        prev: Optional[float] = None
        steps: List[Tuple[int, float, float]] = []
        for stamp in sorted(per_segment[seg]):
            target = per_segment[seg][stamp]
            if prev is None:
                now = stamp - lead  # the sequencer's latest sample when it planned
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
                limits = profiles.get((seg, group[0][0]), (0.0, 0.0))
                end = _single_step_end(sig, config, group[0], limits)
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
    return StepReport(step_id, plan_id, kind, size, target, stamp, end_ns,
                      empty_metrics(ns_to_s(stamp), size, target), 0, 0, controller='unknown')


def _single_step_end(sig: Signals, config: AxisConfig, step: Tuple[int, float, float],
                     limits: Tuple[float, float] = (0.0, 0.0)) -> int:
    """
    Replay the sequencer's in-position check of a single step; return its window end [ns].

    :param limits: a profiled move's velocity and acceleration limits (its timeout starts
        when the profile ends); (0, 0): a step.
    """
    stamp, size, target = step
    period = config.shared.period_ns
    m_cfg = config.sequencer.metrics
    timeout = stamp + move_profile_ns(size, limits, period) + math.ceil(
        round(config.sequencer.settle_timeout_s * NS_PER_S) / period) * period
    check_ns = round(SETTLE_CHECK_S * NS_PER_S)
    noise = config.shared.encoder.effective[0]
    close_after = close_after_ns(m_cfg, config.shared)
    now = stamp + period
    last = int(sig.stamp_ns[-1])
    # the samples the sequencer holds at each check: from before the step to the latest one
    begin = int(np.searchsorted(sig.stamp_ns, stamp - close_after - period))
    while now <= last:
        final = now - close_after + period
        if final > stamp:
            window = StepWindow(ns_to_s(stamp), size, target, ns_to_s(final + 1))
            end = int(np.searchsorted(sig.stamp_ns, now, side='right'))
            t_ip = in_position_time_s(sig.t_s[begin:end], sig.y_m[begin:end], window, m_cfg,
                                      noise)
            if math.isfinite(t_ip):
                return in_position_window_end_ns(stamp, t_ip, m_cfg, period, timeout)
        if now >= timeout:
            return timeout
        now += check_ns
    return min(timeout, last + period)
