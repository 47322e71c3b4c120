"""
Step metrics: the measured position (what a bag holds) and, where known, the true position.

Every step is timed from its set-point change and measured relative to the pre-step position
(the mean of the last ``baseline_s`` before the step):

* ``t10_s``, ``t50_s``, ``t90_s``: first sample at or past 10/50/90 % of the commanded step;
  ``rise_time_s = t90 - t10``;
* ``settling_time_s``: last exit from the band ``settling_band_m`` (``control.step_info``'s
  rule, :mod:`~friction_drive_axis.core.steps.settling`); nan with ``settling_note`` saying why;
* ``in_position_s``: first time from which the position stays inside the in-position window
  (``in_position_window_m``) for ``in_position_dwell_s`` -- what a single step waits for;
* ``overshoot_m`` / ``overshoot_pct``: largest excursion past the target in the step's direction;
* steady state over the last ``steady_state_fraction`` of the dwell: mean, error mean and RMS
  against the target, standard deviation;
* ``shift_m`` (the move: steady-state mean minus the mean before, the previous step's steady
  state or the ``before_window_s`` before a plan's first step), ``shift_se_m``, ``p_value``,
  ``significant`` (the move is real), ``accurate`` (the steady state is where the step was
  sent) and ``resolved = significant and accurate``
  (:mod:`~friction_drive_axis.core.steps.resolution`);
* ``delay_s`` (Delta-t): ``t50 - t50`` of the same controller on the frictionless plant, when a
  nominal run is supplied.

The ``true_*`` fields are the same measures on the true carriage position, when it is known (a
simulation, a bag of the sim backend with ``~/sim/true_state``): ``true_t50_s``,
``true_delay_s``, ``true_overshoot_m``/``_pct``, ``true_settling_time_s`` (band ``max(10 %,
true_settle_window_m)``, raw samples), the true steady-state error and ``true_jitter_rms_m``
(:func:`~friction_drive_axis.core.steps.rest.jitter_at_rest_m`). Missing values are ``nan``.

One rule everywhere: the transient metrics of the measured position (crossings, settling,
in position, overshoot) are taken after a centred moving average of ``transient_smoothing_s``
(5 ms by default); the steady state and the resolution test use the raw samples. With the 16 nm
encoder (sigma = 2.67 nm) the raw first crossing of 50 % of a 25 nm step fires on noise: on the
slow pre-rolling creep of PID alone it comes ~150 ms before the true position gets there, which
would hide most of Delta-t. A 5 ms window (11 samples at 2 kHz) cuts the noise by ~3.3 and
leaves the t50 of the true position within a few ms. ``transient_smoothing_s = 0`` gives the raw
rule.
"""

from dataclasses import asdict, dataclass, fields, replace
import math
from typing import Dict, List, Optional, Sequence, Tuple

from friction_drive_axis.core.config.sequencer import MetricsConfig
from friction_drive_axis.core.steps.resolution import (accuracy_tolerance_m, shift_test,
                                                       window_mean, WindowMean)
from friction_drive_axis.core.steps.rest import jitter_at_rest_m
from friction_drive_axis.core.steps.settling import (BAND_TOO_WIDE, first_entry_held,
                                                     last_exit_settling, settling_band_m)
import numpy as np

#: ``true_settling_note`` of a step whose true position is not known
TRUTH_UNKNOWN = 'true position unknown'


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
    settling_band_m: float
    settling_note: str
    in_position_s: float
    in_position_window_m: float
    overshoot_m: float
    overshoot_pct: float
    steady_state_mean_m: float
    steady_state_error_mean_m: float
    steady_state_error_rms_m: float
    steady_state_std_m: float
    shift_m: float
    shift_se_m: float
    p_value: float
    significant: bool
    accurate: bool
    resolved: bool
    delay_s: float = math.nan
    true_t50_s: float = math.nan
    true_delay_s: float = math.nan
    true_overshoot_m: float = math.nan
    true_overshoot_pct: float = math.nan
    true_settling_time_s: float = math.nan
    true_settling_note: str = TRUTH_UNKNOWN
    true_steady_state_error_mean_m: float = math.nan
    true_jitter_rms_m: float = math.nan

    def as_dict(self) -> Dict[str, object]:
        """Return the metrics as a plain dict (JSON-ready)."""
        return asdict(self)


#: the fields measured on the true position (not known to the live sequencer)
TRUE_FIELDS = tuple(f.name for f in fields(StepMetrics) if f.name.startswith('true_'))


def timed(m: StepMetrics) -> bool:
    """
    Tell whether a step's crossings, Delta-t and overshoot (measured) mean something.

    The move must be significant and the settling band's noise floor narrower than half the
    step (``settling_note`` is not :data:`~.settling.BAND_TOO_WIDE`): a 2 nm step inside the
    16 nm encoder's 2.4 nm smoothed noise has a significant mean shift over 200 ms, but its 50 %
    crossing is timed by noise.
    """
    return m.significant and m.settling_note != BAND_TOO_WIDE


def true_timed(m: StepMetrics) -> bool:
    """
    Tell whether a step's true crossings, Delta-t and overshoot mean something.

    The move must be significant, the true position known and three times the carriage's
    jitter at rest narrower than half the step (PID + IMC jitters by 1.9 nm RMS with the 16 nm
    encoder: the true 50 % crossing of a 5 nm step is timed by that jitter).
    """
    return (m.significant and math.isfinite(m.true_jitter_rms_m)
            and 3.0 * m.true_jitter_rms_m < 0.5 * abs(m.size_m))


def in_position_measurable(m: StepMetrics) -> bool:
    """Tell whether the in-position window is narrower than half the step (else trivial)."""
    return m.in_position_window_m < 0.5 * abs(m.size_m)


def empty_metrics(time_s: float, size_m: float, target_m: float) -> StepMetrics:
    """Return the metrics of a step not measured yet: every value nan, every verdict False."""
    values = {f.name: math.nan for f in fields(StepMetrics) if f.type in (float, 'float')}
    values.update(index=0, step_time_s=time_s, size_m=size_m, target_m=target_m,
                  direction=1 if size_m >= 0.0 else -1, first_after_reversal=False,
                  settling_note='', significant=False, accurate=False, resolved=False)
    return StepMetrics(**values)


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


def _select(t: np.ndarray, begin_s: float, end_s: float) -> slice:
    """Return the samples with ``begin <= t < end`` (to 1e-12 s) as a slice of sorted ``t``."""
    eps = 1e-12
    i, j = np.searchsorted(t, [begin_s - eps, end_s - eps])
    return slice(int(i), int(j))


def _overshoot(direction: int, x: np.ndarray, target_m: float) -> float:
    return max(float(np.max(direction * (x - target_m))), 0.0) if x.size else math.nan


@dataclass(frozen=True)
class _Context:
    """What every step of one call shares: the signals and the bands."""

    t: np.ndarray
    y: np.ndarray
    y_smooth: np.ndarray
    x_true: Optional[np.ndarray]
    config: MetricsConfig
    noise_floor_m: float
    in_position_m: float
    min_batch: int


def step_metrics(ctx: _Context, step: StepWindow, before: Optional[WindowMean]
                 ) -> Tuple[StepMetrics, WindowMean]:
    """
    Compute the metrics of one step (``index`` 0, ``first_after_reversal`` False).

    :param ctx: signals and bands.
    :param step: the step's time, commanded size, target and end of its dwell.
    :param before: the window the shift is measured from (the previous step's steady state);
        None: the ``before_window_s`` before the step (a plan's first step).
    :returns: the metrics and the steady-state window of this step (the next one's before).
    """
    config = ctx.config
    t = ctx.t
    pre = _select(t, step.time_s - config.baseline_s, step.time_s)
    seg = _select(t, step.time_s, step.end_s)
    ts, ys, zs = t[seg] - step.time_s, ctx.y[seg], ctx.y_smooth[seg]
    nan = math.nan
    batches = config.significance_batches
    baseline = window_mean(ctx.y[pre], batches, ctx.min_batch)
    y0 = baseline.mean
    size = step.size_m
    direction = 1 if size >= 0.0 else -1
    if size != 0.0:
        z = (zs - y0) / size
        t10, t50, t90 = (_first_crossing(ts, z, level) for level in (0.1, 0.5, 0.9))
    else:
        t10 = t50 = t90 = nan
    err = zs - step.target_m
    band = settling_band_m(size, ctx.noise_floor_m)
    settle, note = last_exit_settling(ts, err, band, size)
    window = min(band, ctx.in_position_m)
    in_position = first_entry_held(ts, err, window, config.in_position_dwell_s)
    over = _overshoot(direction, zs, step.target_m)
    length = step.end_s - step.time_s
    ss = slice(int(np.searchsorted(ts, length * (1.0 - config.steady_state_fraction) - 1e-12)),
               len(ts))
    steady = window_mean(ys[ss], batches, ctx.min_batch)
    if steady.samples:
        e = ys[ss] - step.target_m
        ss_vals = (steady.mean, steady.mean - step.target_m, float(np.sqrt(np.mean(e * e))),
                   float(np.std(ys[ss])))
    else:
        ss_vals = (nan, nan, nan, nan)
    if before is None:
        before = window_mean(_before_samples(ctx, step.time_s), batches, ctx.min_batch)
    test = shift_test(before, steady, direction, config.significance_alpha)
    tolerance = accuracy_tolerance_m(size, steady, config.accuracy_fraction,
                                     config.accuracy_standard_errors)
    # where it was sent: the steady-state mean against the target (the commanded position)
    accurate = bool(abs(steady.mean - step.target_m) <= tolerance)
    metrics = StepMetrics(
        0, step.time_s, size, direction, False, y0, step.target_m, t10, t50, t90, t90 - t10,
        settle, band, note, in_position, window, over,
        100.0 * over / abs(size) if size else nan, *ss_vals, test.shift_m,
        test.standard_error_m, test.p_value, test.significant, accurate,
        test.significant and accurate)
    if ctx.x_true is not None:
        metrics = _true_metrics(metrics, ctx, step, pre, seg, ss)
    return metrics, steady


def _before_samples(ctx: _Context, time_s: float) -> np.ndarray:
    """Return the measured samples of the ``before_window_s`` before a plan's first step."""
    return ctx.y[_select(ctx.t, time_s - ctx.config.before_window_s, time_s)]


def _true_metrics(m: StepMetrics, ctx: _Context, step: StepWindow, pre: slice, seg: slice,
                  ss: slice) -> StepMetrics:
    """Fill in the ``true_*`` fields from the true position."""
    x = ctx.x_true
    xs = x[seg]
    ts = ctx.t[seg] - step.time_s
    if not (xs.size and np.all(np.isfinite(xs))):
        return m
    x0 = float(np.mean(x[pre])) if pre.stop > pre.start else math.nan
    size = step.size_m
    t50 = _first_crossing(ts, (xs - x0) / size, 0.5) if size else math.nan
    over = _overshoot(m.direction, xs, step.target_m)
    band = settling_band_m(size, ctx.config.true_settle_window_m)
    settle, note = last_exit_settling(ts, xs - step.target_m, band, size)
    xss = xs[ss]
    return replace(m, true_t50_s=t50, true_overshoot_m=over,
                   true_overshoot_pct=100.0 * over / abs(size) if size else math.nan,
                   true_settling_time_s=settle, true_settling_note=note,
                   true_steady_state_error_mean_m=float(np.mean(xss)) - step.target_m
                   if xss.size else math.nan,
                   true_jitter_rms_m=jitter_at_rest_m(ctx.t, x, step.time_s, step.end_s))


def context(t: np.ndarray, y: np.ndarray, config: MetricsConfig, encoder_noise_std_m: float,
            x_true: Optional[np.ndarray] = None) -> _Context:
    """Return the shared signals and bands of one call of :func:`analyze_steps`."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    y_smooth = centred_average(y, config.smoothing_samples(dt))
    truth = None if x_true is None else np.asarray(x_true, dtype=float)
    return _Context(t, y, y_smooth, truth, config, config.noise_floor_m(encoder_noise_std_m, dt),
                    config.in_position_m(encoder_noise_std_m, dt), config.min_batch_samples(dt))


def analyze_steps(t: np.ndarray, y: np.ndarray, steps: Sequence[StepWindow],
                  config: MetricsConfig, encoder_noise_std_m: float,
                  nominal: Optional[Sequence[StepMetrics]] = None,
                  x_true: Optional[np.ndarray] = None) -> List[StepMetrics]:
    """
    Compute the metrics of every step of a recording.

    :param t: sample times [s] (uniform servo ticks).
    :param y: measured positions [m].
    :param steps: the steps, in time order.
    :param config: windows and thresholds.
    :param encoder_noise_std_m: encoder noise sigma, for the settling band's noise floor.
    :param nominal: metrics of the same plan and controller on the frictionless plant; gives
        ``delay_s`` (and ``true_delay_s``) step by step.
    :param x_true: the true carriage position at the same times, when known (``true_*``).
    """
    ctx = context(t, y, config, encoder_noise_std_m, x_true)
    out: List[StepMetrics] = []
    prev_dir = 0
    before: Optional[WindowMean] = None
    for k, step in enumerate(steps):
        m, before = step_metrics(ctx, step, before)
        delay = true_delay = math.nan
        if nominal is not None and k < len(nominal):
            delay = m.t50_s - nominal[k].t50_s
            true_delay = m.true_t50_s - nominal[k].true_t50_s
        m = replace(m, index=k, first_after_reversal=bool(prev_dir and m.direction != prev_dir),
                    delay_s=delay, true_delay_s=true_delay)
        out.append(m)
        prev_dir = m.direction
    return out


def in_position_time_s(t: np.ndarray, y: np.ndarray, step: StepWindow, config: MetricsConfig,
                       encoder_noise_std_m: float) -> float:
    """
    Return a step's ``in_position_s`` alone (what :func:`analyze_steps` gives, cheaper).

    What a single step's window waits for; the step sequencer checks it live and the analysis
    of a recording replays it.
    """
    ctx = context(t, y, config, encoder_noise_std_m)
    seg = _select(ctx.t, step.time_s, step.end_s)
    window = min(settling_band_m(step.size_m, ctx.noise_floor_m), ctx.in_position_m)
    return first_entry_held(ctx.t[seg] - step.time_s, ctx.y_smooth[seg] - step.target_m,
                            window, config.in_position_dwell_s)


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
