"""
The figures of a bag report (matplotlib ``Figure`` objects, no pyplot: no display needed).

* :func:`run_figure`: measured position and set-point over the run, like the paper's figs. 14
  and 15, with the encoder noise band (+-3 sigma around the set-point) shaded and the periods
  when the driver's output was off or faulted marked;
* :func:`overlay_figure`: every step aligned at its step time, direction-normalised, per
  controller, with their mean;
* :func:`compare_figure`: mean aligned response and Delta-t per controller (and per bag, with
  ``--compare``): PID against PID + IMC;
* :func:`imc_figure`: the IMC's internals over time from ``controller_state`` (disturbance
  estimate, compensation, command; predicted and measured acceleration);
* :func:`timing_figure`: histograms of the servo period and of the command latency.

Lengths in nm and times in ms or s, as people read them; every function returns a Figure.
"""

import math
from typing import Dict, List, Optional, Sequence, Tuple

from friction_drive_axis.analysis.steps import Analysis, AnalyzedStep, disabled_spans
from friction_drive_axis.analysis.time_bases import Signals
from friction_drive_axis.analysis.timing import RecordedTiming
from friction_drive_axis.core.steps.metrics import centred_average, timed
from friction_drive_axis.timebase import NS_PER_S, ns_to_s
from matplotlib.figure import Figure
import numpy as np

NM = 1e9
MS = 1e3
#: most points drawn per line; longer series are reduced to per-bin min and max
MAX_POINTS = 20000
#: window of the centred mean drawn over the IMC's noisy internals [s]
SMOOTH_S = 0.02
COLORS = {'pid': '#d62728', 'pid+imc': '#1f77b4', 'pid+friction': '#2ca02c',
          'pid+sched': '#9467bd', 'ff+dob': '#8c564b', 'ff+ki': '#e377c2', 'unknown': '#7f7f7f'}


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS
             ) -> Tuple[np.ndarray, np.ndarray]:
    """Reduce a long series to min/max pairs per bin, keeping its envelope visible (to the end)."""
    n = len(t)
    if n <= max_points:
        return t, y
    size = -(-n // (max_points // 2))  # ceil: every sample lands in a bin
    bins = n // size
    m = bins * size
    tb = t[:m].reshape(bins, size)
    yb = y[:m].reshape(bins, size)
    lo, hi = yb.argmin(axis=1), yb.argmax(axis=1)
    rows = np.arange(bins)
    first = np.minimum(lo, hi)
    second = np.maximum(lo, hi)
    tt = np.column_stack((tb[rows, first], tb[rows, second])).ravel()
    yy = np.column_stack((yb[rows, first], yb[rows, second])).ravel()
    if m < n:  # the last, shorter bin
        tail = sorted((m + int(np.argmin(y[m:])), m + int(np.argmax(y[m:]))))
        tt, yy = np.concatenate((tt, t[tail])), np.concatenate((yy, y[tail]))
    return tt, yy


def _time_base(analysis: Analysis) -> Tuple[int, int]:
    """Return (begin, end) of the longest time base of the recording."""
    return max(analysis.segments, key=lambda b: b[1] - b[0])


def run_figure(analysis: Analysis, title: str = '') -> Figure:
    """Plot position and set-point over the run, noise band shaded (longest time base)."""
    run = analysis.run
    begin, end = _time_base(analysis)
    stamp = run.joint_states.stamp_ns[begin:end]
    y = run.joint_states.values[begin:end, 0]
    t0 = int(stamp[0]) if len(stamp) else 0
    t = ns_to_s(stamp - t0)
    fig = Figure(figsize=(11, 4.2), constrained_layout=True)
    ax = fig.add_subplot()
    tt, yy = decimate(t, y * NM)
    ax.plot(tt, yy, lw=0.5, color='0.35', label='measured position', rasterized=True)
    sig = Signals(run, begin, end)
    if sig.x_true_m is not None:
        tt, yy = decimate(ns_to_s(sig.stamp_ns - t0), sig.x_true_m * NM)
        ax.plot(tt, yy, lw=0.6, color='tab:blue', label='true position (simulated axis)',
                rasterized=True)
    sp = run.setpoints
    noise = run.config.shared.encoder.effective[0] if run.config else 0.0
    if len(sp):
        inside = (sp.stamp_ns >= t0) & (sp.stamp_ns <= (int(stamp[-1]) if len(stamp) else 0))
        st = ns_to_s(sp.stamp_ns[inside] - t0)
        sv = sp.values[inside, 0] * NM
        order = np.argsort(st, kind='stable')
        st, sv = st[order], sv[order]
        if len(st):
            st = np.concatenate((st, [t[-1]]))
            sv = np.concatenate((sv, [sv[-1]]))
            ax.step(st, sv, where='post', color='k', lw=1.0, label='set-point')
            if noise > 0:
                edges = np.repeat(st, 2)[1:]
                band = np.repeat(sv, 2)[:-1]
                ax.fill_between(edges, band - 3 * noise * NM, band + 3 * noise * NM,
                                color='tab:orange', alpha=0.25, lw=0,
                                label=f'encoder noise band (+-3 sigma = {3 * noise * NM:.1f} nm)')
    segment = analysis.segments.index((begin, end)) if (begin, end) in analysis.segments else 0
    for s in analysis.steps:
        if s.segment == segment:
            ax.axvline(ns_to_s(s.time_ns - t0), color=COLORS.get(s.controller, 'k'), lw=0.4,
                       alpha=0.5)
    if len(stamp):
        for k, (b, e) in enumerate(disabled_spans(run, sig)):
            ax.axvspan(ns_to_s(b - t0), ns_to_s(e - t0), color='tab:red', alpha=0.15, lw=0,
                       label='output off or faulted' if k == 0 else None)
    ax.set_xlabel('time [s]')
    ax.set_ylabel('position [nm]')
    ax.set_title(title or 'Position and set-point')
    ax.grid(alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    return fig


def _aligned(t_ns: np.ndarray, y: np.ndarray, step: AnalyzedStep, span_ns: int
             ) -> Tuple[np.ndarray, np.ndarray]:
    i, j = np.searchsorted(t_ns, [step.time_ns, min(step.window_end_ns,
                                                    step.time_ns + span_ns)])
    rel = ns_to_s(t_ns[i:j] - step.time_ns)
    y0 = step.metrics.initial_m if math.isfinite(step.metrics.initial_m) else (
        y[i] if j > i else 0.0)
    return rel, (y[i:j] - y0) * step.metrics.direction


def _span(steps: Sequence[AnalyzedStep]) -> int:
    windows = [s.window_end_ns - s.time_ns for s in steps]
    return int(np.median(windows)) if windows else 0


def overlay_figure(analysis: Analysis, title: str = '') -> Figure:
    """Every step aligned at its step time (direction-normalised), one panel per controller."""
    groups = analysis.by_controller()
    fig = Figure(figsize=(11, 3.8 * max(1, len(groups))), constrained_layout=True)
    run = analysis.run
    for k, (controller, steps) in enumerate(sorted(groups.items())):
        ax = fig.add_subplot(max(1, len(groups)), 1, k + 1)
        span = _span(steps)
        for s in steps:
            begin, end = analysis.segments[s.segment]
            t_ns = run.joint_states.stamp_ns[begin:end]
            y = run.joint_states.values[begin:end, 0]
            rel, dy = _aligned(t_ns, y, s, span)
            ax.plot(rel * MS, dy * NM, lw=0.5, alpha=0.35, color=COLORS.get(controller, 'k'),
                    rasterized=True)
        sizes = sorted({abs(s.size_m) for s in steps})
        if run.config is not None and len(sizes) == 1:
            t, mean = _mean_response(analysis, steps, span, run.config.shared.period_ns)
            ax.plot(t * MS, mean * sizes[0] * NM, lw=1.5, color='k', label='mean')
        for size in sizes:
            ax.axhline(size * NM, color='k', lw=0.8, ls='--')
        t50 = [s.metrics.t50_s for s in steps
               if timed(s.metrics) and math.isfinite(s.metrics.t50_s)]
        if t50:
            ax.axvline(np.median(t50) * MS, color='k', lw=0.8, ls=':',
                       label=f'median t50 {np.median(t50) * MS:.1f} ms')
        delays = [s.metrics.delay_s for s in steps
                  if timed(s.metrics) and math.isfinite(s.metrics.delay_s)]
        if delays:
            ax.plot([], [], ' ', label=f'median delta-t {np.median(delays) * MS:.1f} ms')
        ax.set_title(f'{controller}: {len(steps)} steps aligned at the step time')
        ax.set_xlabel('time since the step [ms]')
        ax.set_ylabel('displacement in step direction [nm]')
        ax.grid(alpha=0.3)
        ax.legend(loc='lower right', fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def _mean_response(analysis: Analysis, steps: Sequence[AnalyzedStep], span_ns: int,
                   period_ns: int) -> Tuple[np.ndarray, np.ndarray]:
    n = max(1, span_ns // max(period_ns, 1))
    acc = np.zeros(n)
    cnt = np.zeros(n)
    run = analysis.run
    for s in steps:
        begin, end = analysis.segments[s.segment]
        t_ns = run.joint_states.stamp_ns[begin:end]
        y = run.joint_states.values[begin:end, 0]
        rel, dy = _aligned(t_ns, y, s, span_ns)
        idx = np.round(rel * NS_PER_S / period_ns).astype(int)
        ok = (idx >= 0) & (idx < n)
        np.add.at(acc, idx[ok], dy[ok] / abs(s.size_m))
        np.add.at(cnt, idx[ok], 1)
    with np.errstate(invalid='ignore'):
        return ns_to_s(np.arange(n) * period_ns), acc / cnt


def compare_figure(groups: Sequence[Tuple[str, Analysis, List[AnalyzedStep]]],
                   title: str = '') -> Figure:
    """Mean normalised response and Delta-t of each (label, analysis, steps) group."""
    fig = Figure(figsize=(11, 4.2), constrained_layout=True)
    ax, bx = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    labels, delays, t50s = [], [], []
    for label, analysis, steps in groups:
        if not steps or analysis.run.config is None:
            continue
        period = analysis.run.config.shared.period_ns
        span = _span(steps)  # the whole step window: PID's delayed steps end late
        t, mean = _mean_response(analysis, steps, span, period)
        color = COLORS.get(steps[0].controller, None)
        ax.plot(t * MS, mean, lw=1.2, label=label, color=color)
        labels.append(label)
        d = [s.metrics.delay_s for s in steps
             if timed(s.metrics) and math.isfinite(s.metrics.delay_s)]
        delays.append(np.median(d) * MS if d else math.nan)
        v = [s.metrics.t50_s for s in steps
             if timed(s.metrics) and math.isfinite(s.metrics.t50_s)]
        t50s.append(np.median(v) * MS if v else math.nan)
    ax.axhline(1.0, color='k', lw=0.8, ls='--')
    ax.axhline(0.5, color='k', lw=0.5, ls=':')
    ax.set_xlabel('time since the step [ms]')
    ax.set_ylabel('displacement / step size')
    ax.set_title('mean aligned response')
    ax.set_xscale('symlog', linthresh=50.0)  # the first 50 ms linear, then the slow tail
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    x = np.arange(len(labels))
    for offset, values, label in ((-0.2, t50s, 'median t50'),
                                  (0.2, delays, 'median delta-t (vs frictionless)')):
        bars = bx.bar(x + offset, values, 0.4, label=label)
        bx.bar_label(bars, labels=[f'{v:.1f}' if math.isfinite(v) else 'n/a' for v in values],
                     fontsize=8, padding=2)
    bx.set_xticks(x, labels, fontsize=8)
    bx.set_ylabel('[ms]')
    bx.set_title('delay')
    bx.grid(alpha=0.3, axis='y')
    bx.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


#: what the IMC's controller_state fields are, for people (and the panel they go in)
IMC_FORCES = {'imc_estimate_n': 'disturbance estimate', 'imc_compensation_n':
              'IMC compensation (added to the PID output)', 'output_n': 'force command'}
IMC_ACCELERATIONS = {'imc_a_meas_m_s2': 'measured (encoder, twice differentiated, filtered)',
                     'imc_a_pred_m_s2': 'predicted by the model for the command',
                     'imc_error_filtered_m_s2': 'difference, filtered'}


def _imc_spans(analysis: Analysis, t0_ns: int) -> List[Tuple[float, float]]:
    """Return the times [s from t0] the IMC was on: its steps' windows, merged."""
    spans: List[Tuple[float, float]] = []
    for s in sorted(analysis.steps, key=lambda s: s.time_ns):
        if 'imc' not in s.controller:
            continue
        begin, end = ns_to_s(s.time_ns - t0_ns), ns_to_s(s.window_end_ns - t0_ns)
        if spans and begin <= spans[-1][1] + 1e-9:
            spans[-1] = (spans[-1][0], max(end, spans[-1][1]))
        else:
            spans.append((begin, end))
    return spans


def imc_figure(analysis: Analysis) -> Optional[Figure]:
    """Plot the IMC's disturbance estimate, compensation and accelerations (None: no record)."""
    cs = analysis.run.controller_state
    if len(cs) == 0 or not any(n in cs.names for n in IMC_FORCES):
        return None
    t = ns_to_s(cs.stamp_ns - cs.stamp_ns[0])
    spans = _imc_spans(analysis, int(cs.stamp_ns[0]))
    fig = Figure(figsize=(11, 6), constrained_layout=True)
    ax = fig.add_subplot(2, 1, 1)
    bx = fig.add_subplot(2, 1, 2, sharex=ax)
    period = analysis.run.config.shared.dt_s if analysis.run.config else 5e-4
    smooth = max(1, round(SMOOTH_S / period))
    for axis, fields in ((ax, IMC_FORCES), (bx, IMC_ACCELERATIONS)):
        for name, label in fields.items():
            if name not in cs.names:
                continue
            values = cs.column(name)
            tt, yy = decimate(t, values)  # the raw samples, faint: the noise is the encoder's
            line, = axis.plot(tt, yy, lw=0.3, alpha=0.15, rasterized=True)
            tt, yy = decimate(t, centred_average(values, smooth))
            axis.plot(tt, yy, lw=1.2, color=line.get_color(),
                      label=f'{label} ({SMOOTH_S * MS:g} ms mean)', rasterized=True)
        for k, (begin, end) in enumerate(spans):
            axis.axvspan(begin, end, color='tab:green', alpha=0.07,
                         label='IMC on (its steps)' if k == 0 else None)
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8, loc='upper right')
    ax.set_ylabel('force [N]')
    ax.set_title('IMC: disturbance estimate and compensation (shaded: IMC on)')
    bx.set_xlabel('time [s]')
    bx.set_ylabel('acceleration [m/s^2]')
    return fig


def timing_figure(timing: RecordedTiming, period_s: Optional[float],
                  lockstep: bool = False) -> Figure:
    """
    Histograms of the servo period and, in real time, of the command latency.

    In lockstep the loop runs on simulated time: its period is exact by construction and what
    the recorder's wall-clock receive times measure is the host's speed, so the right panel
    shows the real-time factor (simulated seconds per wall second) instead of a latency.
    """
    fig = Figure(figsize=(11, 3.8), constrained_layout=True)
    ax, bx = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    stamps = 'joint_states stamps' + (' (sim time)' if lockstep else '')
    series = [(timing.period_stamp_s, stamps)]
    if not lockstep:
        series.append((timing.period_received_s, 'received at the recorder'))
    for values, label in series:
        if len(values):
            ax.hist(values * MS, bins=120, histtype='step', log=True, label=label)
    if period_s:
        ax.axvline(period_s * MS, color='k', lw=0.8, ls='--', label=f'{period_s * MS:g} ms')
    ax.set_xlabel('period [ms]')
    ax.set_ylabel('samples')
    ax.set_title('servo period' + (' (lockstep: simulated time)' if lockstep else ''))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if lockstep:
        factor = timing.realtime_factor
        if len(factor):
            bx.hist(factor, bins=60, color='tab:green')
            bx.set_title(f'lockstep speed: median {np.median(factor):.2f} x real time (the '
                         'host, not the loop)', fontsize=9)
        else:
            bx.set_title('lockstep speed: too few samples')
        bx.set_xlabel('simulated s per wall s (blocks of 1000 samples, at the recorder)')
    elif len(timing.latency_s):
        bx.hist(timing.latency_s * MS, bins=120, log=True, color='tab:green')
        p50, p99 = np.percentile(timing.latency_s, [50, 99])
        bx.set_title(f'command latency (p50 {p50 * MS:.3f} ms, p99 {p99 * MS:.3f} ms)')
        bx.set_xlabel('joint_command received - joint_states received [ms] (< 0: the '
                      'recorder got the command first)')
    else:
        bx.set_title('command latency: no joint_command in the bag')
    bx.grid(alpha=0.3)
    return fig


def figures(analysis: Analysis, timing: RecordedTiming, title: str = '',
            compare: Optional[Sequence[Tuple[str, Analysis, List[AnalyzedStep]]]] = None
            ) -> Dict[str, Figure]:
    """Return every figure of a report by file stem (``run``, ``steps``, ``imc``, ...)."""
    out: Dict[str, Figure] = {'run': run_figure(analysis, title)}
    if analysis.steps:
        out['steps'] = overlay_figure(analysis, title)
    groups = compare
    if groups is None and len(analysis.by_controller()) > 1:
        groups = [(c, analysis, s) for c, s in sorted(analysis.by_controller().items())]
    if groups:
        out['compare'] = compare_figure(groups, title)
    imc = imc_figure(analysis)
    if imc is not None:
        out['imc'] = imc
    config = analysis.run.config
    period = config.shared.dt_s if config else None
    lockstep = config is not None and config.shared.clock_mode == 'lockstep'
    out['timing'] = timing_figure(timing, period, lockstep)
    return out
