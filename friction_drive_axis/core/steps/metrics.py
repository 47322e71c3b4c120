"""
Step metrics on the *measured* position, the signal a bag holds.

Every step is timed from its set-point change and measured relative to the pre-step position
(the mean of the last ``baseline_s`` before the step):

* ``t10_s``, ``t50_s``, ``t90_s``: first sample at or past 10/50/90 % of the commanded step;
* ``rise_time_s = t90 - t10``;
* ``settling_time_s``: first time from which the position stays within
  ``max(10 % of the step, settle_window_m)`` of the target for ``settle_dwell_s``;
* ``overshoot_m`` / ``overshoot_pct``: largest excursion past the target, in the step's direction;
* steady state over the last ``steady_state_fraction`` of the dwell: mean, error mean and RMS
  against the target, standard deviation;
* ``resolved``: the steady-state mean moved from the previous one (the pre-step mean for the
  first step) in the step's direction by more than ``resolved_sigma`` pooled noise sigmas;
* ``delay_s`` (Delta-t): ``t50 - t50`` of the same controller on the frictionless plant, when a
  nominal run is supplied. Missing values are ``nan``.

One rule everywhere: the transient metrics (crossings, settling, overshoot) are taken on the
measured position after a centred moving average of ``transient_smoothing_s`` (5 ms by default);
the steady state and the resolution test use the raw samples. With the 16 nm encoder
(sigma = 2.67 nm) the raw first crossing of 50 % of a 25 nm step fires on noise: on the slow
pre-rolling creep of PID alone it comes ~150 ms before the true position gets there, which would
hide most of Delta-t. A 5 ms window (11 samples at 2 kHz) cuts the noise by ~3.3 and leaves the
t50 of the true position within a few ms. ``transient_smoothing_s = 0`` gives the raw rule.
"""

from dataclasses import asdict, dataclass, replace
import math
from typing import Dict, List, Optional, Sequence, Tuple

from friction_drive_axis.core.config.sequencer import MetricsConfig
import numpy as np


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of one step (SI units; ``nan`` where undefined)."""

    index: int
    step_time_s: float
    size_m: float
    direction: int
    first_after_reversal: bool
    initial_m: float
    target_m: float
    t10_s: float
    t50_s: float
    t90_s: float
    rise_time_s: float
    settling_time_s: float
    overshoot_m: float
    overshoot_pct: float
    steady_state_mean_m: float
    steady_state_error_mean_m: float
    steady_state_error_rms_m: float
    steady_state_std_m: float
    resolved: bool
    delay_s: float = math.nan

    def as_dict(self) -> Dict[str, object]:
        """Return the metrics as a plain dict (JSON-ready)."""
        return asdict(self)


@dataclass(frozen=True)
class StepWindow:
    """Where one step lies in a recording: time, commanded size and target, end of dwell."""

    time_s: float
    size_m: float
    target_m: float
    end_s: float


def centred_average(y: np.ndarray, samples: int) -> np.ndarray:
    """Centred moving average over an odd number of samples, edges padded with end values."""
    half = samples // 2
    if half < 1 or len(y) == 0:
        return y
    kernel = np.full(2 * half + 1, 1.0 / (2 * half + 1))
    return np.convolve(np.pad(y, half, mode='edge'), kernel, mode='valid')


def _first_crossing(t: np.ndarray, z: np.ndarray, level: float) -> float:
    idx = np.flatnonzero(z >= level)
    return float(t[idx[0]]) if idx.size else math.nan


def _settling(t: np.ndarray, err: np.ndarray, window: float, dwell_s: float) -> float:
    """First time from which ``|err| <= window`` holds for ``dwell_s``; nan if never."""
    outside = np.flatnonzero(np.abs(err) > window)
    # candidate starts: the first sample, and every sample right after an outside one
    starts = np.concatenate(([0], outside + 1))
    ends = np.concatenate((outside, [len(t)]))  # first outside sample at or after each start
    for s, e in zip(starts, ends):
        if s < len(t) and e > s and t[e - 1] - t[s] >= dwell_s - 1e-12:
            return float(t[s])
    return math.nan


def step_metrics(t: np.ndarray, y: np.ndarray, y_smooth: np.ndarray, step: StepWindow,
                 config: MetricsConfig, settle_window_m: float) -> Tuple[StepMetrics, float]:
    """
    Compute the metrics of one step (``resolved`` False; :func:`analyze_steps` decides it).

    :param t: sample times [s], increasing.
    :param y: measured positions [m].
    :param y_smooth: ``y`` after the transient smoothing.
    :param step: the step's time, commanded size, target and end of its dwell.
    :param config: windows and thresholds.
    :param settle_window_m: settling half-window floor [m].
    :returns: the metrics and the variance of the pre-step window.
    """
    eps = 1e-12
    pre = (t >= step.time_s - config.baseline_s - eps) & (t < step.time_s - eps)
    seg = (t >= step.time_s - eps) & (t < step.end_s - eps)
    ts, ys, zs = t[seg] - step.time_s, y[seg], y_smooth[seg]
    nan = math.nan
    y0 = float(np.mean(y[pre])) if pre.any() else nan
    pre_var = float(np.var(y[pre])) if pre.any() else nan
    size = step.size_m
    direction = 1 if size > 0 else -1
    z = (zs - y0) / size
    t10, t50, t90 = (_first_crossing(ts, z, level) for level in (0.1, 0.5, 0.9))
    window = max(0.1 * abs(size), settle_window_m)
    settle = _settling(ts, zs - step.target_m, window, config.settle_dwell_s)
    over = max(float(np.max(direction * (zs - step.target_m))), 0.0) if zs.size else nan
    ss = ts >= (step.end_s - step.time_s) * (1.0 - config.steady_state_fraction) - eps
    yss = ys[ss]
    if yss.size:
        mean = float(np.mean(yss))
        err = yss - step.target_m
        ss_vals = (mean, mean - step.target_m, float(np.sqrt(np.mean(err * err))),
                   float(np.std(yss)))
    else:
        ss_vals = (nan, nan, nan, nan)
    metrics = StepMetrics(0, step.time_s, size, direction, False, y0, step.target_m, t10, t50,
                          t90, t90 - t10, settle, over, 100.0 * over / abs(size), *ss_vals,
                          resolved=False)
    return metrics, pre_var


def analyze_steps(t: np.ndarray, y: np.ndarray, steps: Sequence[StepWindow],
                  config: MetricsConfig, encoder_noise_std_m: float,
                  nominal: Optional[Sequence[StepMetrics]] = None) -> List[StepMetrics]:
    """
    Compute the metrics of every step of a recording.

    :param t: sample times [s] (uniform servo ticks).
    :param y: measured positions [m].
    :param steps: the steps, in time order.
    :param config: windows and thresholds.
    :param encoder_noise_std_m: encoder noise sigma, for the default settling window.
    :param nominal: metrics of the same plan and controller on the frictionless plant; gives
        ``delay_s`` step by step.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    y_smooth = centred_average(y, round(config.transient_smoothing_s / dt))
    window = config.settle_window_m or 3.0 * encoder_noise_std_m
    out: List[StepMetrics] = []
    prev_dir = 0
    for k, step in enumerate(steps):
        m, pre_var = step_metrics(t, y, y_smooth, step, config, window)
        if k == 0:
            prev_mean, prev_var = m.initial_m, pre_var
        pooled = math.sqrt(0.5 * (prev_var + m.steady_state_std_m ** 2))
        moved = (m.steady_state_mean_m - prev_mean) * m.direction
        delay = m.t50_s - nominal[k].t50_s if nominal is not None and k < len(nominal) \
            else math.nan
        m = replace(m, index=k, first_after_reversal=bool(prev_dir and m.direction != prev_dir),
                    resolved=bool(moved > config.resolved_sigma * pooled), delay_s=delay)
        out.append(m)
        prev_mean, prev_var, prev_dir = (m.steady_state_mean_m, m.steady_state_std_m ** 2,
                                         m.direction)
    return out


def windows_from_steps(steps: Sequence[Tuple[float, float, float]], end_s: float
                       ) -> List[StepWindow]:
    """
    Build step windows from ``(time_s, size_m, target_m)`` triples; each ends at the next.

    :param steps: the steps in time order.
    :param end_s: end of the last step's dwell.
    """
    out = []
    for k, (t, size, target) in enumerate(steps):
        end = steps[k + 1][0] if k + 1 < len(steps) else end_s
        out.append(StepWindow(t, size, target, end))
    return out


def summarize(metrics: Sequence[StepMetrics]) -> Dict[str, float]:
    """Return the medians of the main metrics and the fraction of resolved steps."""
    def median(name: str) -> float:
        values = [getattr(m, name) for m in metrics if not math.isnan(getattr(m, name))]
        return float(np.median(values)) if values else math.nan
    keys = ('t50_s', 't90_s', 'rise_time_s', 'settling_time_s', 'overshoot_m',
            'steady_state_error_mean_m', 'steady_state_error_rms_m', 'steady_state_std_m',
            'delay_s')
    out = {f'median_{k}': median(k) for k in keys}
    out['resolved_fraction'] = (sum(m.resolved for m in metrics) / len(metrics)
                                if metrics else math.nan)
    out['steps'] = float(len(metrics))
    return out
